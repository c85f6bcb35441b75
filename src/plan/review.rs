//! What a plan's inputs and result say that is legal but likely a mistake: a
//! template feature the task lacks, a waypoint or plan far outside the scene.
//! Each is a warning with its figures; a strict caller makes it an error.

use std::fmt;

use super::{bounds, extent, Feature, Plan, Point};

#[derive(Clone, Debug, PartialEq)]
pub enum Warning {
    /// A template feature no task feature matches: the warp does without it.
    MissingFeature { name: String },
    /// A forced waypoint farther outside the scene than the scene is large.
    WaypointOutside { index: usize, at: Vec<f64>, distance: f64, extent: f64 },
    /// A planned point farther outside the scene (and its waypoints) than the scene is large.
    PlanOutside { index: usize, at: Vec<f64>, distance: f64, extent: f64 },
    /// Control points too nearly on a line (a plane in 3-D) or too close together for
    /// a thin-plate spline: the warp is the least-squares similarity instead.
    IllConditioned { condition: f64 },
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Warning::MissingFeature { name } => write!(f, "template feature {name:?} is not in the task: the warp does without it"),
            Warning::WaypointOutside { index, at, distance, extent } => {
                write!(f, "waypoint {index} at {at:?} lies {distance:.4} outside the scene, which is {extent:.4} across")
            }
            Warning::PlanOutside { index, at, distance, extent } => {
                write!(f, "planned point {index} at {at:?} lies {distance:.4} outside the scene, which is {extent:.4} across")
            }
            Warning::IllConditioned { condition } => write!(
                f,
                "the control points' condition is {condition:.3e}, over {:.0e} (nearly on a line, or nearly coincident): the warp is the least-squares similarity, which does not pass through them",
                crate::plan::warp::CONDITION_LIMIT
            ),
        }
    }
}

/// How far `p` lies outside the box `[lo, hi]` (0 inside).
fn outside<const D: usize>(p: &Point<D>, lo: &[f64; D], hi: &[f64; D]) -> f64 {
    (0..D).map(|d| (lo[d] - p[d]).max(p[d] - hi[d]).max(0.0).powi(2)).sum::<f64>().sqrt()
}

/// The warnings for planning `template` (its path and features) into a scene
/// of `features` with the arm at `start` and `waypoints` forced, given `plan`.
/// The scene is the box around the start and the task's features; it is as large
/// as its diagonal, or as the demonstrated movement's box when that is larger: the
/// demonstration itself, moved to the start, never lies outside by more.
pub fn review<const D: usize>(
    template: &[Point<D>],
    template_features: &[Feature<D>],
    features: &[Feature<D>],
    start: &Point<D>,
    waypoints: &[Point<D>],
    plan: &Plan<D>,
) -> Vec<Warning> {
    let mut out: Vec<Warning> =
        template_features.iter().filter(|t| features.iter().all(|f| f.name != t.name)).map(|t| Warning::MissingFeature { name: t.name.clone() }).collect();
    if plan.warp.condition > crate::plan::warp::CONDITION_LIMIT {
        out.push(Warning::IllConditioned { condition: plan.warp.condition });
    }
    let scene: Vec<&Point<D>> = features.iter().map(|f| &f.pos).chain([start]).collect();
    let size = extent(scene.iter().copied()).max(extent(template.iter()));
    if size <= 0.0 {
        return out;
    }
    let (lo, hi) = bounds(scene.iter().copied());
    for (index, w) in waypoints.iter().enumerate() {
        let distance = outside(w, &lo, &hi);
        if distance > size {
            out.push(Warning::WaypointOutside { index, at: w.iter().copied().collect(), distance, extent: size });
        }
    }
    let (lo, hi) = bounds(scene.iter().copied().chain(waypoints));
    let worst = plan.path.iter().enumerate().map(|(i, p)| (i, outside(p, &lo, &hi))).max_by(|a, b| a.1.total_cmp(&b.1));
    if let Some((index, distance)) = worst.filter(|w| w.1 > size) {
        out.push(Warning::PlanOutside { index, at: plan.path[index].iter().copied().collect(), distance, extent: size });
    }
    out
}
