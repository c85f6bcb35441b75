//! Plan output: JSON (one path point a line, so that diffs and eyes can read it) and CSV.

use std::fmt::Write;

use super::Timing;
use crate::plan::{Plan, Point, Units};

/// What a plan file says beside the path: where it came from and what it is in.
pub struct PlanMeta<'a> {
    /// The name of the template that was used.
    pub template: &'a str,
    pub units: Units,
    pub frame: Option<&'a str>,
    /// The template's timing: the plan's points are the template's, index by index.
    pub timing: &'a Timing,
    pub warnings: &'a [String],
}

/// The plan file of version 1.
pub fn plan_json<const D: usize>(meta: &PlanMeta, plan: &Plan<D>) -> String {
    let warp = serde_json::json!({
        "kind": plan.warp.kind.as_str(),
        "condition": plan.warp.condition,
        "control_points": plan.warp.control_points,
        "bending_energy": plan.warp.bending_energy,
    });
    let mut out = String::with_capacity(64 + plan.path.len() * 12 * D);
    let _ = write!(out, "{{\n  \"version\": {},\n  \"template\": {},\n  \"dim\": {D},\n", super::VERSION, serde_json::Value::from(meta.template));
    let _ = writeln!(out, "  \"units\": \"{}\",", meta.units.as_str());
    if let Some(frame) = meta.frame {
        let _ = writeln!(out, "  \"frame\": {},", serde_json::Value::from(frame));
    }
    if let Some((key, value)) = meta.timing.json_field() {
        let _ = writeln!(out, "  \"{key}\": {value},");
    }
    let _ = write!(
        out,
        "  \"warp\": {warp},\n  \"adjustments\": {},\n  \"cost\": {},\n  \"warnings\": {},\n  \"path\": [",
        plan.adjustments,
        serde_json::Value::from(plan.cost),
        serde_json::Value::from(meta.warnings.to_vec()),
    );
    for (i, p) in plan.path.iter().enumerate() {
        out.push_str(if i == 0 { "\n    " } else { ",\n    " });
        out.push_str(&coords(p));
    }
    out.push_str("\n  ]\n}\n");
    out
}

/// The path as CSV with a header that names its columns: `x,y` or `x,y,z`, led by
/// `t` (seconds) when the timing is known.
pub fn plan_csv<const D: usize>(path: &[Point<D>], timing: &Timing) -> String {
    let time = |i: usize| match timing {
        Timing::None => None,
        Timing::Dt(dt) => Some(dt * i as f64),
        Timing::T(t) => t.get(i).copied(),
    };
    let mut out = if matches!(timing, Timing::None) { String::new() } else { "t,".to_string() };
    out.push_str(&["x", "y", "z"][..D].join(","));
    out.push('\n');
    for (i, p) in path.iter().enumerate() {
        let mut row: Vec<String> = time(i).map(|t| serde_json::Value::from(t).to_string()).into_iter().collect();
        row.extend(p.iter().map(|v| serde_json::Value::from(*v).to_string()));
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

fn coords<const D: usize>(p: &Point<D>) -> String {
    serde_json::Value::from(p.iter().copied().collect::<Vec<f64>>()).to_string()
}
