//! A `Planner` planning again allocates only what it returns and the warp's
//! small solve, never its working memory again: counted by a global allocator
//! of this test binary's own.

mod support;

use mimic::plan::{Control, Params, Planner, Point, Problem};

#[global_allocator]
static GLOBAL: support::alloc::Counting = support::alloc::Counting;

type P2 = Point<2>;

/// Allocations and bytes of a second plan of the scene at `n` points, and the
/// bytes of what it returned.
fn second_plan(n: usize) -> (u64, u64, u64) {
    let (template, start, features, waypoints) = support::plan_scene::scene(n);
    // fine enough that the lattice, not the path, sets the clouds' size
    let params = Params { relax_radius: 2.0 * 230.0 / n as f64, lattice: 230.0 / n as f64, ..Params::default() };
    let problem = Problem { template: &template, start, features: &features, waypoints: &waypoints, params };
    let mut planner = Planner::default();
    let first = planner.plan(&problem).expect("the scene plans");
    assert_eq!(first.adjustments, 1, "the waypoint is pinned: two warps and routes a plan");
    let (calls, bytes) = (support::alloc::allocations(), support::alloc::bytes());
    let plan = planner.plan(&problem).expect("the scene plans again");
    let (calls, bytes) = (support::alloc::allocations() - calls, support::alloc::bytes() - bytes);
    assert_eq!(plan.path, first.path, "the same plan");
    let returned = plan.path.capacity() * size_of::<P2>() + plan.controls.capacity() * size_of::<Control<2>>();
    (calls, bytes, returned as u64)
}

#[test]
fn planning_again_allocates_what_it_returns_and_no_working_memory() {
    let (small, large) = (second_plan(1_000), second_plan(8_000));
    eprintln!("second plan, 1,000 points: {} allocations, {} bytes ({} returned)", small.0, small.1, small.2);
    eprintln!("second plan, 8,000 points: {} allocations, {} bytes ({} returned)", large.0, large.1, large.2);
    // no allocation a point or a stage: eight times the path, the same count
    assert_eq!(small.0, large.0, "allocations grow with the path");
    // past what it returns, a few kilobytes whatever the length (the warp's solve, labels)
    for (n, (_, bytes, returned)) in [(1_000, small), (8_000, large)] {
        assert!(bytes <= returned + 16 * 1024, "{n} points: {bytes} bytes allocated, {returned} returned");
    }
}
