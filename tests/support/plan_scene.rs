//! The planner bench's scene (`benches/plan.rs`), at any length: a reach, 4
//! board corners turned, scaled and moved with a little disagreement, the start
//! a little off, and a forced waypoint off the warped path halfway along.

use mimic::plan::{Control, Label, Point};

type P2 = Point<2>;

/// The demonstrated reach, `n` points.
pub fn reach(n: usize) -> Vec<P2> {
    (0..n)
        .map(|i| {
            let t = i as f64 / (n - 1) as f64;
            P2::new(20.0 + 230.0 * t, 200.0 - 140.0 * t - 40.0 * (std::f64::consts::PI * t).sin())
        })
        .collect()
}

/// Template, start, features and waypoints.
pub fn scene(n: usize) -> (Vec<P2>, P2, Vec<Control<2>>, Vec<P2>) {
    let template = reach(n);
    let (c, s) = (0.2f64.cos() * 1.1, 0.2f64.sin() * 1.1);
    let moved = |p: P2| P2::new(c * p.x - s * p.y + 30.0, s * p.x + c * p.y - 40.0);
    let corners = [P2::new(240.0, 50.0), P2::new(260.0, 50.0), P2::new(260.0, 70.0), P2::new(240.0, 75.0)];
    let features = corners
        .iter()
        .enumerate()
        .map(|(i, &p)| Control { from: p, to: moved(p) + P2::new(0.0, 2.0 * i as f64), label: Label::Feature(format!("corner{i}")) })
        .collect();
    let start = moved(template[0]) + P2::new(-5.0, 3.0);
    let waypoint = moved(template[n / 2]) + P2::new(6.0, 6.0);
    (template, start, features, vec![waypoint])
}
