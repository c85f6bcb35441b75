//! What can go wrong while planning, each case naming the points involved.

use std::fmt;

/// Who a control point came from, so that an error can name it.
#[derive(Clone, Debug, PartialEq)]
pub enum Label {
    /// The pair (template start -> task start).
    Start,
    /// A scene feature matched by name.
    Feature(String),
    /// A forced waypoint (index into the task's waypoints), pinned to a template point.
    Waypoint(usize),
    /// A point pushed out of an obstacle (its index), pinned to the obstacle's surface.
    Obstacle(usize),
}

impl fmt::Display for Label {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Label::Start => write!(f, "start"),
            Label::Obstacle(k) => write!(f, "obstacle {k}"),
            Label::Feature(name) => write!(f, "feature {name:?}"),
            Label::Waypoint(i) => write!(f, "waypoint {i}"),
        }
    }
}

/// A forced waypoint the plan could not pass, with how far it stayed.
#[derive(Clone, Debug, PartialEq)]
pub struct Unmet {
    pub index: usize,
    pub point: Vec<f64>,
    pub distance: f64,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlanError {
    #[error("the template path is empty")]
    EmptyPath,
    #[error("no control points")]
    NoControlPoints,
    #[error("{what} is not finite: {values:?}")]
    NonFinite { what: String, values: Vec<f64> },
    #[error("control points {a} and {b} coincide at {at:?} but map to {to_a:?} and {to_b:?}")]
    Coincident { a: Label, b: Label, at: Vec<f64>, to_a: Vec<f64>, to_b: Vec<f64> },
    #[error("the thin-plate-spline system is singular for these control points")]
    Singular,
    #[error("{name} must be {want}, got {}", num(.value))]
    BadParam { name: &'static str, value: f64, want: &'static str },
    #[error(
        "relax_radius {} over lattice {} gives up to {} candidates a point (limit {limit}): raise the lattice spacing or lower the radius",
        num(.radius), num(.lattice), num(.estimate)
    )]
    CloudTooLarge { radius: f64, lattice: f64, estimate: f64, limit: usize },
    #[error("{points} path points with up to {per_point} candidates each exceed the limit of {limit} candidates: shorten the path or coarsen the lattice")]
    TooManyCandidates { points: usize, per_point: usize, limit: usize },
    #[error("warped point {index} at {at:?} is too far out for a lattice of spacing {}{}", num(.lattice), farthest_text(.farthest))]
    OffLattice { index: usize, at: Vec<f64>, lattice: f64, farthest: Option<(Label, Vec<f64>)> },
    #[error(
        "lattice {} and relax_radius {} are coarse for a warped path {} across: the lattice may be at most 1/8 of it \
         and the radius 1/4 (the defaults: lattice 1 and relax_radius 2 in px, 0.0025 and 0.005 in m, 2.5 and 5 in mm)",
        num(.lattice), num(.radius), Num(*.extent, Some(4))
    )]
    Coarse { lattice: f64, radius: f64, extent: f64 },
    #[error("planned point {index} at {at:?} lies more than {} outside the warped path: refused", num(.margin))]
    OutsideWarp { index: usize, at: Vec<f64>, margin: f64 },
    #[error("forced waypoints not met: {}", unmet_list(.0))]
    UnmetWaypoints(Vec<Unmet>),
    #[error("forced waypoint {waypoint} lies inside obstacle {obstacle} (within its margin): the path cannot both pass it and keep clear")]
    WaypointInObstacle { waypoint: usize, obstacle: usize },
    #[error(
        "{controls} control points over a template of {points} points: the warp would take {} values, over the {} it may (and at most {} control points); \
         give fewer features, waypoints or obstacles, or a template with fewer points",
        controls * points, crate::plan::MAX_KERNEL_VALUES, crate::plan::MAX_CONTROL_POINTS
    )]
    TooManyControls { controls: usize, points: usize },
    #[error("the task's start lies inside obstacle {obstacle} (with its margin): no path from there is clear")]
    StartInObstacle { obstacle: usize },
    #[error("the path cannot get clear of obstacle {obstacle}: its step from point {index} stays {} inside it (with its margin) after {tries} tries", Num(*.depth, Some(4)))]
    Blocked { obstacle: usize, index: usize, depth: f64, tries: usize },
    #[error("forced waypoint {index} cannot be visited in its order: no free path point is left between points {from} and {to} (those of the waypoints before and after it)")]
    OutOfOrder { index: usize, from: usize, to: usize },
}

fn unmet_list(unmet: &[Unmet]) -> String {
    let parts: Vec<String> = unmet.iter().map(|u| format!("waypoint {} {:?} stays {} away", u.index, u.point, Num(u.distance, Some(3)))).collect();
    parts.join("; ")
}

/// The control point whose target lies farthest out, which a warp thrown far
/// out most often comes from.
fn farthest_text(farthest: &Option<(Label, Vec<f64>)>) -> String {
    farthest.as_ref().map_or(String::new(), |(label, to)| format!(" (the control point mapped farthest out: {label}, to {to:?})"))
}

/// A number in a message, to so many decimals or as it is: in exponent form when
/// too large or too small to read (a lattice of 1e300 is not 301 digits).
pub struct Num(pub f64, pub Option<usize>);

fn num(x: &f64) -> Num {
    Num(*x, None)
}

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let Num(x, decimals) = *self;
        let readable = x == 0.0 || (1e-4..1e9).contains(&x.abs()) || !x.is_finite();
        match (readable, decimals) {
            (true, Some(d)) => write!(f, "{x:.d$}"),
            (true, None) => write!(f, "{x}"),
            (false, Some(d)) => write!(f, "{x:.d$e}"),
            (false, None) => write!(f, "{x:e}"),
        }
    }
}
