//! Minimum-energy route through the candidate clouds (paper eq. 9-10):
//! `CE_l(U) = min_V |U - V|^2 + CE_{l-1}(V)`, then backtracking. Exact ties go
//! to the candidate nearest the warped point, then to the first generated.

use super::cloud::Clouds;
use super::warp::Point;

#[derive(Clone, Debug, Default)]
pub struct Router {
    cost: Vec<f64>,
    back: Vec<usize>,
}

impl Router {
    /// Writes the chosen candidate of every stage into `path` and returns the route's energy.
    pub fn route<const D: usize>(&mut self, clouds: &Clouds<D>, warped: &[Point<D>], path: &mut Vec<Point<D>>) -> f64 {
        let pts = clouds.points();
        self.cost.clear();
        self.cost.resize(pts.len(), 0.0);
        self.back.clear();
        self.back.resize(pts.len(), 0);
        path.clear();
        let stages = clouds.stages();
        if stages == 0 {
            return 0.0;
        }
        for l in 1..stages {
            let prev = clouds.range(l - 1);
            let w_prev = &warped[l - 1];
            for u in clouds.range(l) {
                let p = pts[u];
                let mut best = f64::INFINITY;
                let mut best_v = prev.start;
                for v in prev.clone() {
                    let d = (p - pts[v]).norm_squared() + self.cost[v];
                    if d < best || (d == best && nearer(&pts[v], &pts[best_v], w_prev)) {
                        best = d;
                        best_v = v;
                    }
                }
                self.cost[u] = best;
                self.back[u] = best_v;
            }
        }
        let last = clouds.range(stages - 1);
        let w_last = &warped[stages - 1];
        let mut at = last.start;
        for u in last {
            if self.cost[u] < self.cost[at] || (self.cost[u] == self.cost[at] && nearer(&pts[u], &pts[at], w_last)) {
                at = u;
            }
        }
        let energy = self.cost[at];
        path.resize(stages, Point::zeros());
        for l in (0..stages).rev() {
            path[l] = pts[at];
            at = self.back[at];
        }
        energy
    }
}

/// Strictly nearer to `w` than the current choice; generation order breaks the rest.
#[inline]
fn nearer<const D: usize>(candidate: &Point<D>, current: &Point<D>, w: &Point<D>) -> bool {
    (candidate - w).norm_squared() < (current - w).norm_squared()
}
