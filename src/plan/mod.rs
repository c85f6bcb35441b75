//! The planner of Wu & Demiris (ICRA 2010): warp the demonstrated path through
//! invariant control points, relax each warped point to a cloud of lattice
//! candidates, take the minimum-energy route, and adjust the plan until every
//! forced waypoint lies on it. Pure code: no I/O, no threads.

mod cloud;
mod correspond;
mod error;
mod kernel;
mod lazy_route;
mod review;
mod route;
#[cfg(target_arch = "x86_64")]
mod route_avx2;
#[cfg(target_arch = "x86_64")]
mod route_avx512;
mod warp;

pub use cloud::MAX_CLOUD;

/// Whether one candidate cloud of `radius` over `lattice` in `D` dimensions
/// fits [`MAX_CLOUD`]: for settings checked before any plan is asked for.
pub fn cloud_fits<const D: usize>(radius: f64, lattice: f64) -> Result<(), PlanError> {
    cloud::check_size::<D>(radius, lattice, 1).map(|_| ())
}
pub use correspond::{correspond, Feature};
pub use error::{Label, Num, PlanError, Unmet};
pub use review::{review, Warning};
pub use warp::{Control, KernelCache, Point, Warp, WarpKind, CONDITION_LIMIT};

use lazy_route::LazyRoute;
use multiversion::multiversion;

/// What coordinates are measured in. Each has planner defaults of its own, so
/// that settings sized for pixels never meet a path in metres.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Units {
    /// Pixels of one camera (2-D).
    Px,
    /// Metres (3-D, the iCub's root frame).
    M,
    /// Millimetres (3-D).
    Mm,
}

impl Units {
    pub fn parse(s: &str) -> Option<Self> {
        [Units::Px, Units::M, Units::Mm].into_iter().find(|u| u.as_str() == s)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Units::Px => "px",
            Units::M => "m",
            Units::Mm => "mm",
        }
    }

    /// What a file of dimension `dim` is in when it does not say: pixels in 2-D, metres in 3-D.
    pub fn default_for(dim: usize) -> Self {
        if dim == 3 {
            Units::M
        } else {
            Units::Px
        }
    }
}

/// Planner settings; the defaults are the paper's (2 px relaxation, lambda 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Params {
    /// Radius `r` of a candidate cloud around each warped point.
    pub relax_radius: f64,
    /// Spacing `h` of the candidate lattice.
    pub lattice: f64,
    /// Thin-plate-spline regularisation; 0 interpolates the control points exactly.
    pub lambda: f64,
    /// How close the path must pass to a forced waypoint; `None` means `relax_radius`.
    pub waypoint_tolerance: Option<f64>,
}

impl Default for Params {
    fn default() -> Self {
        Params::defaults(Units::Px)
    }
}

impl Params {
    /// The defaults for coordinates in `units`: the paper's 2 px radius over a 1 px
    /// lattice in images; 5 mm over 2.5 mm in space (125 candidates a point).
    pub fn defaults(units: Units) -> Self {
        let (relax_radius, lattice) = match units {
            Units::Px => (2.0, 1.0),
            Units::M => (0.005, 0.0025),
            Units::Mm => (5.0, 2.5),
        };
        Params { relax_radius, lattice, lambda: 0.0, waypoint_tolerance: None }
    }

    pub fn tolerance(&self) -> f64 {
        self.waypoint_tolerance.unwrap_or(self.relax_radius)
    }

    pub fn validate(&self) -> Result<(), PlanError> {
        let checks = [
            ("relax_radius", self.relax_radius, "positive"),
            ("lattice", self.lattice, "positive"),
            ("lambda", self.lambda, "non-negative"),
            ("waypoint_tolerance", self.tolerance(), "non-negative"),
        ];
        for (name, value, want) in checks {
            let ok = value.is_finite() && (value > 0.0 || (value == 0.0 && want == "non-negative"));
            if !ok {
                return Err(PlanError::BadParam { name, value, want });
            }
        }
        Ok(())
    }
}

/// One planning problem: a demonstrated path and what is known of the new scene.
#[derive(Clone, Debug)]
pub struct Problem<'a, const D: usize> {
    /// The demonstrated path `m_1..m_p`; `m_1` is the template's start.
    pub template: &'a [Point<D>],
    /// Where the arm is in the task scene.
    pub start: Point<D>,
    /// Matched scene features (template position -> task position).
    pub features: &'a [Control<D>],
    /// Points the path must pass through.
    pub waypoints: &'a [Point<D>],
    pub params: Params,
}

/// The planned path and how it was made.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan<const D: usize> {
    pub path: Vec<Point<D>>,
    pub warp: WarpSummary,
    /// Template points pinned to forced waypoints.
    pub adjustments: usize,
    /// Which template point each forced waypoint was pinned to, as (waypoint, point);
    /// waypoints the path met without a pin are not listed.
    pub pinned: Vec<(usize, usize)>,
    /// The final warp's control points: the start, the features, and every pin
    /// (to a waypoint or out of an obstacle).
    pub controls: Vec<Control<D>>,
    /// The route's energy, `sum |m'_l - m'_{l-1}|^2`.
    pub cost: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WarpSummary {
    pub kind: WarpKind,
    /// The control points' condition (see [`warp::CONDITION_LIMIT`]).
    pub condition: f64,
    pub control_points: usize,
    pub bending_energy: f64,
    pub affine_distortion: f64,
}

/// What the path must keep clear of, by `margin`: a ball (a disc in 2-D, a
/// sphere in 3-D) or a box, axis-aligned or turned.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle<const D: usize> {
    pub centre: Point<D>,
    pub shape: Shape<D>,
    pub margin: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape<const D: usize> {
    Ball {
        radius: f64,
    },
    /// Half its sides along its own axes, and the rotation from its axes to the scene's.
    Box {
        half: Point<D>,
        rotation: nalgebra::SMatrix<f64, D, D>,
    },
}

impl<const D: usize> Obstacle<D> {
    pub fn ball(centre: Point<D>, radius: f64, margin: f64) -> Self {
        Obstacle { centre, shape: Shape::Ball { radius }, margin }
    }

    pub fn cuboid(centre: Point<D>, half: Point<D>, rotation: nalgebra::SMatrix<f64, D, D>, margin: f64) -> Self {
        Obstacle { centre, shape: Shape::Box { half, rotation }, margin }
    }

    /// The signed distance from `p` to the shape's surface (negative inside).
    pub fn distance(&self, p: &Point<D>) -> f64 {
        match self.shape {
            Shape::Ball { radius } => (p - self.centre).norm() - radius,
            Shape::Box { half, rotation } => {
                let q = (rotation.transpose() * (p - self.centre)).abs() - half;
                q.map(|v| v.max(0.0)).norm() + q.max().min(0.0)
            }
        }
    }

    /// How far `p` is inside the obstacle grown by its margin (negative: clear).
    pub fn depth(&self, p: &Point<D>) -> f64 {
        self.margin - self.distance(p)
    }

    /// The deepest point of the step from `a` to `b` inside the grown obstacle, and
    /// its depth (negative: the whole step is clear). A path is clear only when
    /// every step between its points is: two points either side of a thin wall are not.
    pub fn deepest_on(&self, a: &Point<D>, b: &Point<D>) -> (Point<D>, f64) {
        let (da, db) = (self.depth(a), self.depth(b));
        let step = b - a;
        let len = step.norm();
        let end = if da >= db { (*a, da) } else { (*b, db) };
        // depth changes no faster than the distance moved, so no point of the step is
        // deeper than (da + db + len) / 2: past the ends only when that allows it
        if (da + db + len) / 2.0 <= end.1 || len == 0.0 {
            return end;
        }
        let at = |t: f64| a + step * t;
        let t = match self.shape {
            // the foot of the perpendicular from the centre
            Shape::Ball { .. } => ((self.centre - a).dot(&step) / (len * len)).clamp(0.0, 1.0),
            // the depth along a line through a convex shape rises, then falls
            Shape::Box { .. } => {
                let (mut lo, mut hi) = (0.0f64, 1.0f64);
                for _ in 0..60 {
                    let (m1, m2) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
                    if self.depth(&at(m1)) < self.depth(&at(m2)) {
                        lo = m1;
                    } else {
                        hi = m2;
                    }
                }
                (lo + hi) / 2.0
            }
        };
        let q = at(t);
        let d = self.depth(&q);
        if d > end.1 {
            (q, d)
        } else {
            end
        }
    }

    /// The point nearest `p` that is `extra` beyond the grown obstacle's surface:
    /// where a point inside it is pinned. It goes out square to `along` (the path's
    /// step there) where it can: from a ball's very centre, and out of a box.
    pub fn push_out(&self, p: &Point<D>, extra: f64, along: &Point<D>) -> Point<D> {
        let clear = self.margin + extra;
        match self.shape {
            Shape::Ball { radius } => {
                let away = p - self.centre;
                let dir = if away.norm() > 0.0 { away / away.norm() } else { square_to(along) };
                self.centre + dir * (radius + clear)
            }
            Shape::Box { half, rotation } => {
                let mut q = rotation.transpose() * (p - self.centre);
                let outside = q.abs() - half;
                if outside.max() <= 0.0 {
                    // inside: out through the nearest face the step does not run into
                    // (leaving through the face ahead or behind would not take the path round)
                    let ahead = rotation.transpose() * along;
                    let square = |k: usize| ahead.norm() == 0.0 || ahead[k].abs() < 0.9 * ahead.norm();
                    let k = (0..D).filter(|&k| square(k)).max_by(|&i, &j| outside[i].total_cmp(&outside[j])).unwrap_or(outside.imax());
                    let side = if q[k] >= 0.0 { 1.0 } else { -1.0 };
                    q[k] = side * (half[k] + clear);
                } else {
                    // outside but within the margin: away from the nearest point of the box
                    let nearest = q.zip_map(&half, |v, h| v.clamp(-h, h));
                    let n = q - nearest;
                    q = nearest + n / n.norm() * clear;
                }
                self.centre + rotation * q
            }
        }
    }

    fn finite(&self) -> bool {
        let ok = |v: &Point<D>| v.iter().all(|x| x.is_finite());
        ok(&self.centre)
            && self.margin.is_finite()
            && self.margin >= 0.0
            && match self.shape {
                Shape::Ball { radius } => radius.is_finite() && radius > 0.0,
                Shape::Box { half, rotation } => ok(&half) && half.iter().all(|h| *h > 0.0) && rotation.iter().all(|x| x.is_finite()),
            }
    }
}

/// A unit vector square to `v`: the axis least along it, with its part along `v`
/// taken out (the first axis when `v` is zero).
fn square_to<const D: usize>(v: &Point<D>) -> Point<D> {
    let k = (0..D).min_by(|&i, &j| v[i].abs().total_cmp(&v[j].abs())).unwrap_or(0);
    let axis = Point::<D>::from_fn(|d, _| if d == k { 1.0 } else { 0.0 });
    let n2 = v.norm_squared();
    let perp = if n2 > 0.0 { axis - v * (v[k] / n2) } else { axis };
    perp / perp.norm()
}

/// The most control points a warp takes (its fit is cubic in them), and the most
/// kernel values (control points times template points, 8 bytes each) it may hold.
pub const MAX_CONTROL_POINTS: usize = 1024;
pub const MAX_KERNEL_VALUES: usize = 1 << 25;

/// Points pushed out of obstacles at most this many times an obstacle, before the
/// path counts as blocked.
const TRIES_AN_OBSTACLE: usize = 16;

/// Reusable working memory: planning again with a `Planner` allocates none of
/// it again once grown to the problem's size (the warp's kernel columns, the
/// clouds, the route); a plan allocates what it returns and the warp's small
/// solve, the same few kilobytes whatever the path's length.
#[derive(Clone, Debug, Default)]
pub struct Planner<const D: usize> {
    controls: Vec<Control<D>>,
    /// Pinned stages with their waypoints, sorted by stage (what the clouds take).
    pins: Vec<(usize, Point<D>)>,
    /// Each waypoint's pinned stage, by waypoint.
    pin_of: Vec<Option<usize>>,
    /// Where each waypoint is visited on the path just routed (its pin, or a
    /// point within the tolerance), by waypoint.
    visit: Vec<Option<usize>>,
    missed: Vec<usize>,
    kernels: KernelCache<D>,
    route: LazyRoute<D>,
}

/// Plans once with fresh working memory.
pub fn plan<const D: usize>(problem: &Problem<'_, D>) -> Result<Plan<D>, PlanError> {
    Planner::default().plan(problem)
}

impl<const D: usize> Planner<D> {
    pub fn plan(&mut self, problem: &Problem<'_, D>) -> Result<Plan<D>, PlanError> {
        self.plan_pinned(problem, &[])
    }

    /// As [`Planner::plan`], with waypoint `j` pinned to template point `at[j]` when
    /// it must be pinned (where `at` gives one): two views of one movement planned
    /// apart pin each waypoint to the same point, so that they still pair index by index.
    pub fn plan_pinned(&mut self, problem: &Problem<'_, D>, at: &[Option<usize>]) -> Result<Plan<D>, PlanError> {
        self.plan_avoiding(problem, at, &[])
    }

    /// As [`Planner::plan_pinned`], keeping clear of `obstacles`: when the path
    /// enters one, its deepest point is pinned to the obstacle's surface, out by
    /// the margin and the cloud's radius, and the path is warped and routed again;
    /// a path that cannot get clear is an error naming the obstacle.
    pub fn plan_avoiding(&mut self, problem: &Problem<'_, D>, at: &[Option<usize>], obstacles: &[Obstacle<D>]) -> Result<Plan<D>, PlanError> {
        let Problem { template, start, features, waypoints, params } = *problem;
        for (k, o) in obstacles.iter().enumerate() {
            if !o.finite() {
                return Err(PlanError::NonFinite { what: format!("obstacle {k}"), values: o.centre.iter().copied().chain([o.margin]).collect() });
            }
            if let Some(j) = waypoints.iter().position(|w| o.depth(w) > 0.0) {
                return Err(PlanError::WaypointInObstacle { waypoint: j, obstacle: k });
            }
            if o.depth(&start) > 0.0 {
                return Err(PlanError::StartInObstacle { obstacle: k });
            }
        }
        let mut tries = vec![0usize; obstacles.len()];
        params.validate()?;
        cloud::check_size::<D>(params.relax_radius, params.lattice, template.len())?;
        if template.is_empty() {
            return Err(PlanError::EmptyPath);
        }
        if start.iter().any(|v| !v.is_finite()) {
            return Err(PlanError::NonFinite { what: "task start".into(), values: start.iter().copied().collect() });
        }
        check_finite("template point", template)?;
        check_finite("waypoint", waypoints)?;

        self.controls.clear();
        self.controls.push(Control { from: template[0], to: start, label: Label::Start });
        self.controls.extend_from_slice(features);
        self.pins.clear();
        self.pin_of.clear();
        self.pin_of.resize(waypoints.len(), None);
        self.kernels.clear();
        let tol = params.tolerance();
        loop {
            let n = self.controls.len();
            if n > MAX_CONTROL_POINTS || n.saturating_mul(template.len()) > MAX_KERNEL_VALUES {
                return Err(PlanError::TooManyControls { controls: n, points: template.len() });
            }
            let warp = Warp::fit(&self.controls, params.lambda)?;
            let warped = &mut self.route.warped;
            warp.apply_cached(template, &mut self.kernels, warped);
            // one pass for the checks that follow (NaN leaves no mark on a box, so it has its own)
            let finite = warped.iter().fold(true, |ok, w| ok & w.iter().fold(true, |o, v| o & v.is_finite()));
            if let Some(i) = (!finite).then(|| warped.iter().position(|w| w.iter().any(|v| !v.is_finite()))).flatten() {
                let values = warped[i].iter().copied().collect();
                let (label, to) = self.farthest();
                let what = format!("warped template point {i} (the control point mapped farthest out: {label}, to {to:?})");
                return Err(PlanError::NonFinite { what, values });
            }
            let warped_box = bounds_of(warped);
            check_scale(warped_box, &params)?;
            self.route.begin(&start, &self.pins, params.lattice, params.relax_radius).map_err(|e| match e {
                PlanError::OffLattice { index, at, lattice, .. } => PlanError::OffLattice { index, at, lattice, farthest: Some(self.farthest()) },
                other => other,
            })?;
            if !obstacles.is_empty() {
                // the deepest point of a step inside an obstacle is pushed out, the path
                // point nearest it pinned there, and all is planned again
                let (path, _) = self.route.finish();
                check_near_warp(warped_box, path, &start, waypoints, &params)?;
                let deepest = (0..path.len())
                    .flat_map(|i| {
                        let (a, b) = (&path[i], &path[(i + 1).min(path.len() - 1)]);
                        obstacles.iter().enumerate().map(move |(k, o)| (k, i, o.deepest_on(a, b)))
                    })
                    .filter(|d| d.2 .1 > 0.0)
                    .max_by(|a, b| a.2 .1.total_cmp(&b.2 .1));
                if let Some((k, i, (q, depth))) = deepest {
                    tries[k] += 1;
                    let next = (i + 1).min(path.len() - 1);
                    let near = if (q - path[i]).norm() <= (q - path[next]).norm() { i } else { next };
                    let free = |l: usize| l > 0 && self.pins.iter().all(|p| p.0 != l);
                    let l = (0..path.len()).filter(|&l| free(l)).min_by_key(|&l| l.abs_diff(near));
                    let (Some(l), true) = (l, tries[k] <= TRIES_AN_OBSTACLE) else {
                        return Err(PlanError::Blocked { obstacle: k, index: i, depth, tries: tries[k] - 1 });
                    };
                    let out = obstacles[k].push_out(&q, params.relax_radius + params.lattice, &(path[next] - path[i]));
                    let at = self.pins.partition_point(|p| p.0 < l);
                    self.pins.insert(at, (l, out));
                    self.controls.push(Control { from: template[l], to: out, label: Label::Obstacle(k) });
                    continue;
                }
            }

            // what follows reads the route only near the waypoints: it is relaxed as far as that takes
            self.find_missed(waypoints, tol);
            if self.missed.is_empty() {
                let (path, cost) = self.route.finish();
                check_near_warp(warped_box, path, &start, waypoints, &params)?;
                let path = self.route.take();
                return Ok(Plan {
                    path,
                    warp: WarpSummary {
                        kind: warp.kind(),
                        condition: warp.condition(),
                        control_points: warp.control_points(),
                        bending_energy: warp.bending_energy(),
                        affine_distortion: warp.affine_distortion(),
                    },
                    adjustments: self.pins.len(),
                    pinned: self.pin_of.iter().enumerate().filter_map(|(j, l)| l.map(|l| (j, l))).collect(),
                    controls: self.controls.clone(),
                    cost,
                });
            }
            let pinned_before = self.pins.len();
            for m in 0..self.missed.len() {
                let j = self.missed[m];
                // after where those before it are visited, before the pins of those after it
                let lo = self.visit[..j].iter().chain(&self.pin_of[..j]).flatten().max().map_or(1, |l| l + 1);
                let hi = self.pin_of[j + 1..].iter().flatten().min().copied().unwrap_or(template.len());
                // leaving above it a free point for each missed one after it that must come
                // before `hi`, where there are enough (else the one that finds none is named)
                let next_pinned = (j + 1..waypoints.len()).find(|&k| self.pin_of[k].is_some()).unwrap_or(waypoints.len());
                let later = self.missed[m + 1..].iter().filter(|&&k| k < next_pinned).count();
                let free = |l: &usize| self.pins.iter().all(|p| p.0 != *l);
                let room = later.checked_sub(1).and_then(|n| (lo..hi).rev().filter(free).nth(n)).filter(|&r| (lo..r).any(|l| free(&l)));
                let hi = room.unwrap_or(hi);
                let asked = at.get(j).copied().flatten().filter(|&l| l >= lo && l < hi && self.pins.iter().all(|p| p.0 != l));
                match asked.or_else(|| self.free_stage_nearest(template, &waypoints[j], lo..hi)) {
                    Some(l) => {
                        let at = self.pins.partition_point(|p| p.0 < l);
                        self.pins.insert(at, (l, waypoints[j]));
                        self.pin_of[j] = Some(l);
                        self.controls.push(Control { from: template[l], to: waypoints[j], label: Label::Waypoint(j) });
                    }
                    // no room left between the neighbours' pins
                    None if lo > 1 || hi < template.len() => return Err(PlanError::OutOfOrder { index: j, from: lo, to: hi }),
                    None => {}
                }
            }
            check_near_warp(warped_box, self.route.settled(), &start, waypoints, &params)?;
            if self.pins.len() == pinned_before {
                let (path, _) = self.route.finish();
                let unmet = self
                    .missed
                    .iter()
                    .map(|&j| Unmet { index: j, point: waypoints[j].iter().copied().collect(), distance: distance_to_path(path, &waypoints[j]) })
                    .collect();
                return Err(PlanError::UnmetWaypoints(unmet));
            }
        }
    }

    /// The control point whose target lies farthest from the origin, and that target.
    fn farthest(&self) -> (Label, Vec<f64>) {
        let far = self.controls.iter().max_by(|a, b| a.to.amax().total_cmp(&b.to.amax()));
        far.map_or((Label::Start, Vec::new()), |c| (c.label.clone(), c.to.iter().copied().collect()))
    }

    /// The waypoints the path does not visit in their order: each must be passed
    /// (within `tol`, or at its pin) after the one before it.
    fn find_missed(&mut self, waypoints: &[Point<D>], tol: f64) {
        self.missed.clear();
        self.visit.clear();
        let route = &mut self.route;
        let mut from = 0;
        for (j, w) in waypoints.iter().enumerate() {
            // one not pinned is looked for only before the pins of those after it
            let until = self.pin_of[j + 1..].iter().flatten().min().map_or(route.len(), |&l| l.min(route.len()));
            let at = match self.pin_of[j] {
                Some(l) => Some(l),
                // a stage whose every candidate is out of reach is not settled to be looked at
                None => route.first_within(w, tol, from..until),
            };
            self.visit.push(at);
            match at {
                Some(i) => from = i + 1,
                None => self.missed.push(j),
            }
        }
    }

    /// The path point nearest `b` that may still be pinned: not the start, not
    /// pinned already, and not on a template point that is already a control source.
    fn free_stage_nearest(&mut self, template: &[Point<D>], b: &Point<D>, within: std::ops::Range<usize>) -> Option<usize> {
        // At least the tolerance the warp will apply once this pair joins the controls:
        // the scene's largest coordinate, the template's from its box (in lanes).
        let (lo, hi) = bounds_of(template);
        let reach = lo.iter().chain(&hi).fold(0.0f64, |m, v| m.max(v.abs()));
        let tol = warp::coincidence_tolerance(self.controls.iter().flat_map(|c| [&c.from, &c.to]).chain([b])).max(warp::COINCIDENCE * reach);
        // squared: no square root for every control at every stage
        let tol2 = tol.powi(2);
        let (pins, controls) = (&self.pins, &self.controls);
        let eligible = |l: usize| pins.iter().all(|p| p.0 != l) && controls.iter().all(|c| (c.from - template[l]).norm_squared() > tol2);
        self.route.nearest(b, within.start.max(1)..within.end.min(self.route.len()), eligible)
    }
}

/// Every planned point lies within the bounding box of the warped path (`warped`,
/// its box), the start and the waypoints, grown by the relaxation: a candidate is
/// never farther from its warped point. A point outside is a fault, never a plan.
fn check_near_warp<const D: usize>(
    warped: ([f64; D], [f64; D]),
    path: &[Point<D>],
    start: &Point<D>,
    waypoints: &[Point<D>],
    params: &Params,
) -> Result<(), PlanError> {
    let (mut lo, mut hi) = bounds([start].into_iter().chain(waypoints));
    for d in 0..D {
        lo[d] = lo[d].min(warped.0[d]);
        hi[d] = hi[d].max(warped.1[d]);
    }
    let margin = params.relax_radius.max(params.lattice * (D as f64).sqrt() / 2.0) * (1.0 + 1e-9) + 1e-12;
    let outside = |p: &[f64; D], q: &[f64; D]| (0..D).any(|d| p[d] < lo[d] - margin || q[d] > hi[d] + margin);
    // the path's own box first (a pass in lanes), the point only when it is out
    let (plo, phi) = bounds_of(path);
    if !outside(&plo, &phi) {
        return Ok(());
    }
    let point_outside = |p: &Point<D>| {
        let p: [f64; D] = (*p).into();
        outside(&p, &p)
    };
    match path.iter().position(point_outside) {
        Some(index) => Err(PlanError::OutsideWarp { index, at: path[index].iter().copied().collect(), margin }),
        None => Ok(()),
    }
}

/// [`bounds`] of a slice: the same box (the sign of a zero aside), by `min` and
/// `max`, which skip NaN as its compares do, in four chains that do not wait on
/// each other (a single chain waits a compare and a select at every point).
#[multiversion(targets("x86_64+avx512f+avx512vl+avx512dq", "x86_64+avx2+fma"))]
pub(crate) fn bounds_of<const D: usize>(points: &[Point<D>]) -> ([f64; D], [f64; D]) {
    let mut lo = [[f64::INFINITY; D]; 4];
    let mut hi = [[f64::NEG_INFINITY; D]; 4];
    let chunks = points.chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        for k in 0..4 {
            for d in 0..D {
                lo[k][d] = lo[k][d].min(c[k][d]);
            }
        }
        for k in 0..4 {
            for d in 0..D {
                hi[k][d] = hi[k][d].max(c[k][d]);
            }
        }
    }
    // the chains hold no NaN: their corners' box is the box of what they saw
    let (mut l, mut h) = bounds(rest.iter());
    for k in 0..4 {
        for d in 0..D {
            l[d] = if lo[k][d] < l[d] { lo[k][d] } else { l[d] };
            h[d] = if hi[k][d] > h[d] { hi[k][d] } else { h[d] };
        }
    }
    (l, h)
}

/// The smallest box holding `points`: its lowest and highest corner.
pub(crate) fn bounds<'a, const D: usize>(points: impl Iterator<Item = &'a Point<D>>) -> ([f64; D], [f64; D]) {
    // compares, not `f64::min`: NaN is skipped either way, and these run in lanes
    points.fold(([f64::INFINITY; D], [f64::NEG_INFINITY; D]), |(mut lo, mut hi), p| {
        for d in 0..D {
            lo[d] = if p[d] < lo[d] { p[d] } else { lo[d] };
            hi[d] = if p[d] > hi[d] { p[d] } else { hi[d] };
        }
        (lo, hi)
    })
}

/// The diagonal of the smallest box holding `points` (0 for fewer than two): as
/// far apart as two of them can be.
pub fn extent<'a, const D: usize>(points: impl Iterator<Item = &'a Point<D>>) -> f64 {
    let (lo, hi) = bounds(points);
    (0..D).map(|d| (hi[d] - lo[d]).max(0.0).powi(2)).sum::<f64>().sqrt()
}

/// The longest side of a box (0 for an empty one).
fn longest_side<const D: usize>((lo, hi): ([f64; D], [f64; D])) -> f64 {
    (0..D).map(|d| hi[d] - lo[d]).fold(0.0, f64::max)
}

/// Largest lattice spacing and relaxation radius, as shares of the warped path's extent.
pub const MAX_LATTICE_SHARE: f64 = 1.0 / 8.0;
pub const MAX_RADIUS_SHARE: f64 = 1.0 / 4.0;

/// Refuses settings coarse against the path (`warped`, its box): a lattice or
/// radius of the path's own size snaps the plan onto a few lattice points
/// (settings for pixels on a path in metres put it all at the origin).
fn check_scale<const D: usize>(warped: ([f64; D], [f64; D]), params: &Params) -> Result<(), PlanError> {
    let extent = longest_side(warped);
    if extent > 0.0 && (params.lattice > extent * MAX_LATTICE_SHARE || params.relax_radius > extent * MAX_RADIUS_SHARE) {
        return Err(PlanError::Coarse { lattice: params.lattice, radius: params.relax_radius, extent });
    }
    Ok(())
}

/// Distance from `b` to the nearest point of `path`.
fn distance_to_path<const D: usize>(path: &[Point<D>], b: &Point<D>) -> f64 {
    path.iter().map(|p| (p - b).norm_squared()).fold(f64::INFINITY, f64::min).sqrt()
}

fn check_finite<const D: usize>(what: &str, points: &[Point<D>]) -> Result<(), PlanError> {
    match points.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
        Some(i) => Err(PlanError::NonFinite { what: format!("{what} {i}"), values: points[i].iter().copied().collect() }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn the_box_of_a_slice_is_the_box_of_its_points_one_by_one(
            pts in prop::collection::vec((prop::num::f64::ANY, prop::num::f64::ANY), 0..40),
        ) {
            let points: Vec<Point<2>> = pts.iter().map(|&(x, y)| Point::<2>::new(x, y)).collect();
            // the same values (a box of zeros may have either sign), NaN skipped by both
            prop_assert_eq!(bounds(points.iter()), bounds_of(&points));
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]
        /// A plan that reads its routes only as far as it needs is, bit for bit and
        /// error for error, the plan that settles every route whole first.
        #[test]
        fn plans_reading_routes_as_far_as_they_need_are_the_plans_of_whole_routes(
            n in 2usize..1000,
            bend in -60.0..60.0f64,
            turn in -0.5..0.5f64,
            shift in (-30.0..30.0f64, -30.0..30.0f64),
            nudge in prop::collection::vec((-3.0..3.0f64, -3.0..3.0f64), 0..4),
            ways in prop::collection::vec((0.0..1.0f64, -9.0..9.0f64, -9.0..9.0f64), 0..5),
            r in 0.6..3.0f64,
            tolerance in prop::option::of(0.0..4.0f64),
        ) {
            let curve = |t: f64| Point::<2>::new(20.0 + 230.0 * t, 200.0 - 140.0 * t - bend * (std::f64::consts::PI * t).sin());
            let template: Vec<Point<2>> = (0..n).map(|i| curve(i as f64 / (n - 1).max(1) as f64)).collect();
            let (c, s) = (turn.cos(), turn.sin());
            let moved = |p: Point<2>| Point::<2>::new(c * p.x - s * p.y + shift.0, s * p.x + c * p.y + shift.1);
            let features: Vec<Control<2>> = nudge
                .iter()
                .enumerate()
                .map(|(i, &(dx, dy))| {
                    let from = Point::<2>::new(240.0 + 20.0 * (i % 2) as f64, 50.0 + 20.0 * (i / 2) as f64);
                    Control { from, to: moved(from) + Point::<2>::new(dx, dy), label: Label::Feature(format!("f{i}")) }
                })
                .collect();
            let waypoints: Vec<Point<2>> = ways.iter().map(|&(t, dx, dy)| moved(curve(t)) + Point::<2>::new(dx, dy)).collect();
            let params = Params { relax_radius: r, waypoint_tolerance: tolerance, ..Params::default() };
            let problem = Problem { template: &template, start: moved(template[0]), features: &features, waypoints: &waypoints, params };
            let mut whole = Planner::default();
            whole.route.eager = true;
            let mut lazy = Planner::default();
            prop_assert_eq!(lazy.plan(&problem), whole.plan(&problem));
            // and again, on working memory used before
            prop_assert_eq!(lazy.plan(&problem), whole.plan(&problem));
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]
        /// The same in 3-D, where the clouds are balls.
        #[test]
        fn three_d_plans_reading_routes_as_far_as_they_need_are_the_plans_of_whole_routes(
            n in 2usize..600,
            lift in -20.0..20.0f64,
            nudge in prop::collection::vec((-2.0..2.0f64, -2.0..2.0f64, -2.0..2.0f64), 0..4),
            ways in prop::collection::vec((0.0..1.0f64, -6.0..6.0f64, -6.0..6.0f64, -6.0..6.0f64), 0..4),
            r in 0.6..1.8f64,
        ) {
            let curve = |t: f64| Point::<3>::new(20.0 + 150.0 * t, 100.0 - 60.0 * t, lift * (2.0 * std::f64::consts::PI * t).sin());
            let template: Vec<Point<3>> = (0..n).map(|i| curve(i as f64 / (n - 1).max(1) as f64)).collect();
            let features: Vec<Control<3>> = nudge
                .iter()
                .enumerate()
                .map(|(i, &(dx, dy, dz))| {
                    let from = Point::<3>::new(40.0 * i as f64, 30.0 * (i % 2) as f64, 25.0 * (i / 2) as f64);
                    Control { from, to: from + Point::<3>::new(5.0 + dx, dy, dz), label: Label::Feature(format!("f{i}")) }
                })
                .collect();
            let waypoints: Vec<Point<3>> = ways.iter().map(|&(t, dx, dy, dz)| curve(t) + Point::<3>::new(5.0 + dx, dy, dz)).collect();
            let params = Params { relax_radius: r, lattice: 1.0, ..Params::default() };
            let problem = Problem { template: &template, start: template[0] + Point::<3>::new(5.0, 0.0, 0.0), features: &features, waypoints: &waypoints, params };
            let mut whole = Planner::default();
            whole.route.eager = true;
            prop_assert_eq!(Planner::default().plan(&problem), whole.plan(&problem));
        }
    }

    #[test]
    fn the_bench_scene_settles_its_first_route_little_past_the_waypoint() {
        // the plan bench's scene: 1,000 points, the waypoint by point 500
        let curve = |t: f64| Point::<2>::new(20.0 + 230.0 * t, 200.0 - 140.0 * t - 40.0 * (std::f64::consts::PI * t).sin());
        let template: Vec<Point<2>> = (0..1000).map(|i| curve(i as f64 / 999.0)).collect();
        let waypoints = [template[500] + Point::<2>::new(6.0, 6.0)];
        let problem = Problem { template: &template, start: template[0], features: &[], waypoints: &waypoints, params: Params::default() };
        let mut planner = Planner::default();
        planner.route.warped = template.clone();
        planner.route.begin(&problem.start, &[], 1.0, 2.0).unwrap();
        planner.pin_of = vec![None];
        planner.find_missed(&waypoints, 2.0);
        assert_eq!(planner.missed, [0]);
        assert!(planner.free_stage_nearest(&template, &waypoints[0], 1..1000).is_some());
        let settled = planner.route.settled().len();
        assert!((500..700).contains(&settled), "{settled} stages settled");
    }
}
