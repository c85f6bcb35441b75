//! Plan output: JSON (one path point a line, so that diffs and eyes can read it) and CSV.

use std::fmt::Write;

use crate::plan::{Plan, Point};

/// The plan file of version 1 for a plan made from template `template`.
pub fn plan_json<const D: usize>(template: &str, plan: &Plan<D>) -> String {
    let warp = serde_json::json!({
        "kind": plan.warp.kind.as_str(),
        "control_points": plan.warp.control_points,
        "bending_energy": plan.warp.bending_energy,
    });
    let mut out = String::with_capacity(64 + plan.path.len() * 12 * D);
    let _ = write!(
        out,
        "{{\n  \"version\": {},\n  \"template\": {},\n  \"dim\": {D},\n  \"warp\": {warp},\n  \"adjustments\": {},\n  \"cost\": {},\n  \"path\": [",
        super::VERSION,
        serde_json::Value::from(template),
        plan.adjustments,
        serde_json::Value::from(plan.cost),
    );
    for (i, p) in plan.path.iter().enumerate() {
        out.push_str(if i == 0 { "\n    " } else { ",\n    " });
        out.push_str(&coords(p));
    }
    out.push_str("\n  ]\n}\n");
    out
}

/// The path as CSV with a header `x,y` or `x,y,z`.
pub fn plan_csv<const D: usize>(path: &[Point<D>]) -> String {
    let mut out = ["x", "y", "z"][..D].join(",");
    out.push('\n');
    for p in path {
        let row: Vec<String> = p.iter().map(|v| serde_json::Value::from(*v).to_string()).collect();
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

fn coords<const D: usize>(p: &Point<D>) -> String {
    serde_json::Value::from(p.iter().copied().collect::<Vec<f64>>()).to_string()
}
