//! How planning time grows: path length, control points and r/h, in 2-D and
//! 3-D, one factor at a time around the plan bench's point (1,000 points,
//! 5 control points, r/h = 2, no waypoint). Each row is the median of repeated
//! plans with a reused `Planner`; prints a Markdown table for docs/PERFORMANCE.md.
//!
//! `cargo bench --bench plan_sweep`

use mimic::plan::{Control, Label, Params, Planner, Point, Problem};
use std::hint::black_box;
use std::time::{Duration, Instant};

/// A reach over about 300 lattice steps, lifted in 3-D.
fn reach<const D: usize>(n: usize) -> Vec<Point<D>> {
    (0..n)
        .map(|i| {
            let t = i as f64 / (n - 1) as f64;
            let xy = [20.0 + 230.0 * t, 200.0 - 140.0 * t - 40.0 * (std::f64::consts::PI * t).sin(), 50.0 + 60.0 * (std::f64::consts::PI * t).sin()];
            Point::<D>::from_fn(|d, _| xy[d])
        })
        .collect()
}

/// The scene turned by 0.2 rad about the last axis pair, scaled by 1.1 and moved.
fn moved<const D: usize>(p: &Point<D>) -> Point<D> {
    let (c, s) = (0.2f64.cos() * 1.1, 0.2f64.sin() * 1.1);
    let mut q = *p * 1.1;
    q[0] = c * p[0] - s * p[1] + 30.0;
    q[1] = s * p[0] + c * p[1] - 40.0;
    q
}

/// `k - 1` features spread over the scene (the start is the k-th control point),
/// each moved with a little disagreement so that the spline bends.
fn features<const D: usize>(k: usize) -> Vec<Control<D>> {
    (0..k - 1)
        .map(|i| {
            // a low-discrepancy spread: no three on a line, none coincident
            let g = |j: usize| ((i as f64 + 1.0) * [0.618_033_988_75, 0.754_877_666_25, 0.569_840_290_99][j]).fract();
            let from = Point::<D>::from_fn(|d, _| [0.0, 0.0, 0.0][d] + 300.0 * g(d));
            let to = moved(&from) + Point::<D>::from_fn(|d, _| 3.0 * ((i * 7 + d * 3) % 5) as f64 / 5.0);
            Control { from, to, label: Label::Feature(format!("f{i}")) }
        })
        .collect()
}

fn median_time(mut f: impl FnMut(), budget: Duration) -> Duration {
    f();
    let mut times = Vec::new();
    let began = Instant::now();
    while times.len() < 5 || (began.elapsed() < budget && times.len() < 1000) {
        let t = Instant::now();
        f();
        times.push(t.elapsed());
    }
    times.sort();
    times[times.len() / 2]
}

fn row<const D: usize>(n: usize, k: usize, rh: f64) {
    let template = reach::<D>(n);
    let features = features::<D>(k);
    let start = moved(&template[0]) + Point::<D>::from_fn(|d, _| [-5.0, 3.0, 2.0][d]);
    let params = Params { relax_radius: rh, lattice: 1.0, lambda: 0.0, waypoint_tolerance: None };
    let problem = Problem { template: &template, start, features: &features, waypoints: &[], params };
    let mut planner = Planner::<D>::default();
    match planner.plan(&problem) {
        Err(e) => println!("| {D}-D | {n} | {k} | {rh} | refused: {e} | |"),
        Ok(_) => {
            let t = median_time(|| drop(black_box(planner.plan(black_box(&problem)))), Duration::from_secs(2));
            let us = t.as_secs_f64() * 1e6;
            println!("| {D}-D | {n} | {k} | {rh} | {us:.0} | {:.0} |", us * 1e3 / n as f64);
        }
    }
}

fn sweep<const D: usize>() {
    for n in [100, 1_000, 10_000] {
        row::<D>(n, 5, 2.0);
    }
    for k in [3, 10, 50] {
        row::<D>(1_000, k, 2.0);
    }
    for rh in [1.0, 4.0, 8.0] {
        row::<D>(1_000, 5, rh);
    }
}

fn main() {
    // `cargo bench` passes `--bench`; `cargo test --benches` passes nothing and only checks it runs
    if !std::env::args().any(|a| a == "--bench") {
        row::<2>(100, 5, 2.0);
        return;
    }
    println!("| space | path points | control points | r/h | plan (us) | per point (ns) |");
    println!("| --- | --- | --- | --- | --- | --- |");
    sweep::<2>();
    sweep::<3>();
}
