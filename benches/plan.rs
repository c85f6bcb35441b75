//! Planner benchmarks: the warp alone and a full plan, on a 1,000-point reach
//! with 5 control points (start + 4 features) and one forced waypoint.

use criterion::{criterion_group, criterion_main, Criterion};
use mimic::plan::{Control, KernelCache, Label, Params, Planner, Point, Problem, Warp};
use std::hint::black_box;

type P2 = Point<2>;

fn reach(n: usize) -> Vec<P2> {
    (0..n)
        .map(|i| {
            let t = i as f64 / (n - 1) as f64;
            P2::new(20.0 + 230.0 * t, 200.0 - 140.0 * t - 40.0 * (std::f64::consts::PI * t).sin())
        })
        .collect()
}

fn scene() -> (Vec<P2>, P2, Vec<Control<2>>, Vec<P2>) {
    let template = reach(1000);
    let (c, s) = (0.2f64.cos() * 1.1, 0.2f64.sin() * 1.1);
    let moved = |p: P2| P2::new(c * p.x - s * p.y + 30.0, s * p.x + c * p.y - 40.0);
    let corners = [P2::new(240.0, 50.0), P2::new(260.0, 50.0), P2::new(260.0, 70.0), P2::new(240.0, 75.0)];
    let features = corners
        .iter()
        .enumerate()
        .map(|(i, &p)| Control { from: p, to: moved(p) + P2::new(0.0, 2.0 * i as f64), label: Label::Feature(format!("corner{i}")) })
        .collect();
    let start = moved(template[0]) + P2::new(-5.0, 3.0);
    let waypoint = moved(template[500]) + P2::new(6.0, 6.0);
    (template, start, features, vec![waypoint])
}

fn bench(c: &mut Criterion) {
    let (template, start, features, waypoints) = scene();
    let mut controls = features.clone();
    controls.push(Control { from: template[0], to: start, label: Label::Start });
    let warp = Warp::fit(&controls, 0.0).expect("bench scene warps");
    let mut out = Vec::with_capacity(template.len());
    let mut cache = KernelCache::default();
    c.bench_function("warp 1000 points, 5 control points", |b| {
        b.iter(|| {
            cache.clear();
            warp.apply_cached(black_box(&template), &mut cache, &mut out);
            black_box(&out);
        })
    });
    c.bench_function("fit 5 control points", |b| b.iter(|| Warp::fit(black_box(&controls), 0.0)));
    // what benches/scipy_tps.py times for scipy's RBFInterpolator
    c.bench_function("fit + warp 1000 points, 5 control points", |b| {
        b.iter(|| {
            cache.clear();
            if let Ok(warp) = Warp::fit(black_box(&controls), 0.0) {
                warp.apply_cached(&template, &mut cache, &mut out);
            }
            black_box(&out);
        })
    });

    let problem = Problem { template: &template, start, features: &features, waypoints: &waypoints, params: Params::default() };
    let mut planner = Planner::default();
    let plan = planner.plan(&problem).expect("bench scene plans");
    assert_eq!(plan.adjustments, 1, "the bench waypoint must force one adjustment");
    c.bench_function("plan 1000 points, r=2 h=1, 5 control points, 1 waypoint", |b| b.iter(|| planner.plan(black_box(&problem))));
    let no_waypoint = Problem { waypoints: &[], ..problem.clone() };
    c.bench_function("plan 1000 points, r=2 h=1, 5 control points, no waypoint", |b| b.iter(|| planner.plan(black_box(&no_waypoint))));
}

criterion_group!(benches, bench);
criterion_main!(benches);
