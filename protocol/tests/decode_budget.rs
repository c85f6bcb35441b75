//! Decoding a Bottle never holds more than `EXPANSION` times its wire size plus
//! `FLOOR`: measured by a global allocator of this test binary's own that keeps
//! the peak of live bytes. One test, so that nothing else allocates meanwhile.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use bytes::{BufMut, BytesMut};
use mimic_protocol::bottle::{tag, Bottle, Limits, Value, EXPANSION, FLOOR};
use mimic_protocol::WireError;

struct Peak;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

/// What an allocation of `size` bytes takes from glibc's malloc: the size and an
/// 8-byte header rounded up to 16, 32 at least.
fn chunk(size: usize) -> usize {
    ((size + 8 + 15) & !15).max(32)
}

unsafe impl GlobalAlloc for Peak {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let live = LIVE.fetch_add(chunk(layout.size()), Ordering::Relaxed) + chunk(layout.size());
        PEAK.fetch_max(live, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(chunk(layout.size()), Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Peak = Peak;

/// The most bytes live at once while `f` runs, beyond those live before it.
fn peak_during<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let before = LIVE.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let out = f();
    (out, PEAK.load(Ordering::Relaxed) - before)
}

fn specialised(unit: i32, count: usize, item: &[u8]) -> Vec<u8> {
    let mut b = BytesMut::new();
    b.put_i32_le(tag::LIST | unit);
    b.put_i32_le(count as i32);
    for _ in 0..count {
        b.put_slice(item);
    }
    b.to_vec()
}

/// Text lines, as `yarp write` and a text connection send them, held to the same bound.
fn text_lines_hold_a_small_multiple_of_their_size() {
    let flat = "a ".repeat(1 << 19);
    let nested = format!("{}{}", "(a ".repeat(31), ")".repeat(31)).repeat(1 << 12);
    let quoted = format!("\"{}\"", "é".repeat(1 << 19));
    for (what, line, parses) in [("a million one-letter words", flat, false), ("lists 31 deep", nested, true), ("a quoted word of 1 MiB", quoted, true)] {
        let (got, peak) = peak_during(|| mimic_protocol::text::from_text(&line));
        assert_eq!(got.is_ok(), parses, "{what}: {:?}", got.as_ref().err());
        if let Err(e) = &got {
            assert!(matches!(e, WireError::TooLong { .. }), "{what}: {e}");
        }
        assert!(peak <= EXPANSION * line.len() + FLOOR, "{what}: {peak} bytes live for a line of {}", line.len());
        eprintln!("{what}: a line of {} bytes, {peak} bytes at the peak", line.len());
    }
}

#[test]
fn decoding_holds_a_small_multiple_of_the_wire_size() {
    text_lines_hold_a_small_multiple_of_their_size();
    let limits = Limits::default();
    let strings = Bottle((0..20_000).map(|i| Value::String(format!("s{i}"))).collect()).to_bytes();
    let nested = Bottle((0..20_000).map(|_| Value::List(vec![])).collect()).to_bytes();
    let cases: Vec<(&str, Vec<u8>, bool)> = vec![
        ("16 million int8", specialised(tag::INT8, 16_000_000, &[7]), false),
        ("4 million int16", specialised(tag::INT16, 4_000_000, &[7, 0]), false),
        ("1 million int32", specialised(tag::INT32, 1_000_000, &[7, 0, 0, 0]), true),
        ("a Vector of 1 million float64", specialised(tag::FLOAT64, 1_000_000, &1.5f64.to_le_bytes()), true),
        ("20,000 short strings", strings, true),
        // 5 bytes on the wire each, a 32-byte chunk of memory each besides its Value
        ("524,000 one-byte strings", specialised(tag::STRING, 524_000, &[1, 0, 0, 0, b'a']), false),
        ("20,000 empty lists", nested, true),
        ("a 4 MB blob", Bottle(vec![Value::Blob(vec![1; 4 << 20])]).to_bytes(), true),
        ("1,000 int8", specialised(tag::INT8, 1000, &[7]), true),
    ];
    for (what, wire, accepted) in cases {
        let bound = EXPANSION * wire.len() + FLOOR;
        let (result, peak) = peak_during(|| Bottle::decode(&wire, &limits).map(|b| b.0.len()));
        assert!(peak <= bound, "{what}: {peak} bytes held decoding {} wire bytes (bound {bound})", wire.len());
        match result {
            Ok(_) => assert!(accepted, "{what} was decoded"),
            Err(WireError::TooLong { what: "decoded bottle", .. }) => assert!(!accepted, "{what} was refused"),
            Err(e) => panic!("{what}: {e}"),
        }
        eprintln!("{what}: {} wire bytes, peak {peak} bytes ({:.1}x)", wire.len(), peak as f64 / wire.len() as f64);
        // skimming is bounded the same way
        let (_, peak) = peak_during(|| mimic_protocol::bottle::skim(&wire, &limits).map(|(items, _)| items.len()));
        assert!(peak <= bound, "{what}: skim held {peak} bytes");
    }
}
