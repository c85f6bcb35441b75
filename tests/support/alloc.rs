//! A global allocator that counts, for the tests that prove a path allocates
//! nothing: a test binary installs it with
//! `#[global_allocator] static GLOBAL: support::alloc::Counting = support::alloc::Counting;`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

pub struct Counting;

thread_local! {
    /// Allocations made so far by this thread. Only this thread's: the test
    /// harness's own thread allocates now and then while a test runs (a loaded
    /// machine's run counted 4 in a tracking loop that made none).
    static MINE: Cell<u64> = const { Cell::new(0) };
    /// Bytes those allocations asked for.
    static MINE_BYTES: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // a constant thread-local without a destructor: reading it allocates nothing
        let _ = MINE.try_with(|n| n.set(n.get() + 1));
        let _ = MINE_BYTES.try_with(|n| n.set(n.get() + layout.size() as u64));
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = MINE.try_with(|n| n.set(n.get() + 1));
        let _ = MINE_BYTES.try_with(|n| n.set(n.get() + new_size as u64));
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations this thread has made so far.
pub fn allocations() -> u64 {
    MINE.with(Cell::get)
}

/// Bytes this thread's allocations have asked for so far (a reallocation counts its new size).
#[allow(dead_code)] // not every test binary that counts asks for bytes
pub fn bytes() -> u64 {
    MINE_BYTES.with(Cell::get)
}
