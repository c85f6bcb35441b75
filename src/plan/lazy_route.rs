//! A route worked out only as far as it is read. Whether the path meets a
//! waypoint, and which of its points lies nearest one, are asked of the few
//! stages near that waypoint; a stage's point is settled once the ways back
//! from every candidate of a later stage have met there, for the whole route
//! then passes through it whatever comes after. So the first route of a plan
//! with a waypoint near the middle is relaxed little past the middle before
//! the waypoint is pinned and the path warped again. Every point read is the
//! point the whole route has there.

use std::ops::Range;

use super::cloud::Clouds;
use super::error::PlanError;
use super::route::Router;
use super::warp::Point;

/// Stages relaxed past the one asked for before the ways back are traced; doubled
/// while they have not met by it. Ways back meet within 10 stages in the median
/// (the plan bench's route), 187 at the most seen.
const AHEAD: usize = 64;

#[derive(Clone, Debug)]
pub struct LazyRoute<const D: usize> {
    /// The warped template: each stage's cloud is around its point.
    pub warped: Vec<Point<D>>,
    clouds: Clouds<D>,
    router: Router,
    /// What the clouds are made with: the start, the pins (sorted by stage), `h` and `r`.
    start: Point<D>,
    pins: Vec<(usize, Point<D>)>,
    lattice: f64,
    radius: f64,
    /// No candidate of a stage that is neither the start nor a pin lies farther
    /// from its warped point.
    reach: f64,
    /// `path[..settled]` are the whole route's points.
    path: Vec<Point<D>>,
    settled: usize,
    /// The route's energy, once every stage is settled.
    energy: Option<f64>,
    /// Settles every stage at once (the plans it makes must be the same).
    #[cfg(test)]
    pub eager: bool,
}

impl<const D: usize> Default for LazyRoute<D> {
    fn default() -> Self {
        LazyRoute {
            warped: Vec::new(),
            clouds: Clouds::default(),
            router: Router::default(),
            start: Point::zeros(),
            pins: Vec::new(),
            lattice: 0.0,
            radius: 0.0,
            reach: 0.0,
            path: Vec::new(),
            settled: 0,
            energy: None,
            #[cfg(test)]
            eager: false,
        }
    }
}

impl<const D: usize> LazyRoute<D> {
    /// Starts a route through clouds around `warped` (nothing is relaxed yet).
    pub fn begin(&mut self, start: &Point<D>, pins: &[(usize, Point<D>)], lattice: f64, radius: f64) -> Result<(), PlanError> {
        self.clouds.begin(&self.warped, lattice, radius)?;
        self.start = *start;
        self.pins.clear();
        self.pins.extend_from_slice(pins);
        (self.lattice, self.radius) = (lattice, radius);
        // a lattice point within `r`, or failing one the nearest, at most half a
        // cell's diagonal away (and rounding it far from the origin can move it by
        // a few of its coordinates' ulps)
        let nearest = lattice * (D as f64).sqrt() / 2.0;
        self.reach = radius.max(nearest) * (1.0 + 1e-9);
        if radius < nearest {
            let (lo, hi) = super::bounds_of(&self.warped);
            self.reach += 1e-12 * lo.iter().chain(&hi).fold(0.0, |m: f64, v| m.max(v.abs()));
        }
        self.path.clear();
        self.path.resize(self.warped.len(), Point::zeros());
        self.settled = 0;
        self.energy = None;
        #[cfg(test)]
        if self.eager {
            self.finish();
        }
        Ok(())
    }

    /// Stages on the route.
    pub fn len(&self) -> usize {
        self.warped.len()
    }

    /// The route's point at stage `l`, relaxing and settling as far as it takes.
    pub fn at(&mut self, l: usize) -> Point<D> {
        if l >= self.settled {
            self.settle(l);
        }
        self.path[l]
    }

    /// The first of `stages` whose point lies within `tol` of `b`. A stage whose
    /// every candidate is out of reach is passed over, not settled.
    pub fn first_within(&mut self, b: &Point<D>, tol: f64, stages: Range<usize>) -> Option<usize> {
        let far2 = self.far2(tol);
        let mut pins = self.pins.partition_point(|p| p.0 < stages.start);
        for l in stages {
            let p = match self.known(l, &mut pins) {
                Some(p) => p,
                None if (self.warped[l] - b).norm_squared() > far2 => continue,
                None => self.at(l),
            };
            if (p - b).norm() <= tol {
                return Some(l);
            }
        }
        None
    }

    /// The first of `stages` that `eligible` lets through whose point lies nearest
    /// `b`. A stage whose every candidate lies farther than the nearest so far is
    /// passed over, not settled.
    pub fn nearest(&mut self, b: &Point<D>, stages: Range<usize>, mut eligible: impl FnMut(usize) -> bool) -> Option<usize> {
        // the nearest so far: its stage, its squared distance, and `far2` of its distance
        let mut nearest: Option<(usize, f64, f64)> = None;
        let mut pins = self.pins.partition_point(|p| p.0 < stages.start);
        for l in stages {
            let p = match self.known(l, &mut pins) {
                Some(p) => p,
                None if nearest.is_some_and(|(_, _, far2)| (self.warped[l] - b).norm_squared() > far2) => continue,
                None => self.at(l),
            };
            // each stage's distance once (a `min_by` worked out both sides of every comparison)
            let d = (p - b).norm_squared();
            if nearest.is_none_or(|(_, e, _)| d.total_cmp(&e).is_lt()) && eligible(l) {
                nearest = Some((l, d, self.far2(d.sqrt())));
            }
        }
        nearest.map(|(l, _, _)| l)
    }

    /// Stage `l`'s point where it is known without settling it: settled, the start,
    /// or a pin (`pins` the index of the first pin at or after `l`, moved on here).
    #[inline(always)]
    fn known(&self, l: usize, pins: &mut usize) -> Option<Point<D>> {
        while self.pins.get(*pins).is_some_and(|p| p.0 < l) {
            *pins += 1;
        }
        if l < self.settled {
            Some(self.path[l])
        } else if l == 0 {
            Some(self.start)
        } else {
            self.pins.get(*pins).filter(|p| p.0 == l).map(|p| p.1)
        }
    }

    /// The least squared distance from a stage's warped point to a point
    /// beyond which its candidates all lie farther than `d` from that point
    /// (for stages that are neither the start nor a pin).
    fn far2(&self, d: f64) -> f64 {
        let far = d + self.reach;
        // grown past the rounding of the squared distances compared
        far * far * (1.0 + 1e-9)
    }

    /// The points settled so far: the route's first ones.
    pub fn settled(&self) -> &[Point<D>] {
        &self.path[..self.settled]
    }

    /// Settles every stage: the whole route, and its energy `sum |m'_l - m'_{l-1}|^2`.
    pub fn finish(&mut self) -> (&[Point<D>], f64) {
        let energy = match self.energy {
            Some(e) => e,
            None => {
                self.relax_to(self.len());
                let e = self.router.backtrack(&self.clouds, &mut self.path);
                self.settled = self.len();
                self.energy = Some(e);
                e
            }
        };
        (&self.path, energy)
    }

    /// The whole route, handed over (the next `begin` makes a new one).
    pub fn take(&mut self) -> Vec<Point<D>> {
        self.finish();
        self.settled = 0;
        std::mem::take(&mut self.path)
    }

    /// Fills and relaxes the stages up to `to`.
    fn relax_to(&mut self, to: usize) {
        let from = self.clouds.stages();
        self.clouds.extend(&self.warped, &self.start, &self.pins, self.lattice, self.radius, to);
        if self.clouds.stages() > from || from == 0 {
            self.router.relax(&self.clouds, &self.warped, from);
        }
    }

    /// Settles stage `l` and those before it.
    fn settle(&mut self, l: usize) {
        let mut ahead = AHEAD;
        loop {
            let last = l.saturating_add(ahead);
            if last + 1 >= self.len() {
                self.finish();
                return;
            }
            self.relax_to(last + 1);
            if let Some((k, at)) = self.router.merged(&self.clouds, last, l) {
                self.router.walk(&self.clouds, k, at, self.settled, &mut self.path);
                self.settled = k + 1;
                return;
            }
            ahead = ahead.saturating_mul(2);
        }
    }
}
