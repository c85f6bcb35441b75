//! Planner benchmarks: the warp alone and a full plan, on a 1,000-point reach
//! with 5 control points (start + 4 features) and one forced waypoint.

use criterion::{criterion_group, criterion_main, Criterion};
use mimic::plan::{Control, KernelCache, Label, Params, Planner, Problem, Warp};
use std::hint::black_box;

#[path = "../tests/support/plan_scene.rs"]
mod plan_scene;

fn bench(c: &mut Criterion) {
    let (template, start, features, waypoints) = plan_scene::scene(1000);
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
    // what a planner that keeps no memory between plans pays (its buffers grown afresh)
    c.bench_function("plan 1000 points, 1 waypoint, a fresh planner each time", |b| b.iter(|| Planner::default().plan(black_box(&problem))));
    let no_waypoint = Problem { waypoints: &[], ..problem.clone() };
    c.bench_function("plan 1000 points, r=2 h=1, 5 control points, no waypoint", |b| b.iter(|| planner.plan(black_box(&no_waypoint))));
}

criterion_group!(benches, bench);
criterion_main!(benches);
