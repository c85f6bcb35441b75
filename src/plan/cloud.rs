//! Candidate clouds: for each warped template point, the lattice points within
//! the relaxation radius (the paper relaxes the sub-pixel mapping to
//! neighbouring pixels). Stored flat so that re-planning reuses the memory.

use super::error::PlanError;
use super::warp::Point;

/// Most lattice points one cloud may hold; bounds memory and route time.
pub const MAX_CLOUD: usize = 4096;

#[derive(Clone, Debug, Default)]
pub struct Clouds<const D: usize> {
    points: Vec<Point<D>>,
    ends: Vec<usize>,
}

/// The largest cloud that `radius` over `lattice` can give, checked before any point is made.
pub fn check_size<const D: usize>(radius: f64, lattice: f64) -> Result<(), PlanError> {
    let estimate = (2.0 * radius / lattice + 1.0).powi(D as i32);
    if estimate > MAX_CLOUD as f64 {
        return Err(PlanError::CloudTooLarge { radius, lattice, estimate, limit: MAX_CLOUD });
    }
    Ok(())
}

impl<const D: usize> Clouds<D> {
    /// Fills one cloud per warped point. Stage 0 is exactly `start`; a pinned stage
    /// (`pins` sorted by stage) is exactly its waypoint.
    pub fn build(
        &mut self,
        warped: &[Point<D>],
        start: &Point<D>,
        pins: &[(usize, Point<D>)],
        lattice: f64,
        radius: f64,
    ) -> Result<(), PlanError> {
        check_size::<D>(radius, lattice)?;
        self.points.clear();
        self.ends.clear();
        let mut pins = pins.iter().peekable();
        for (l, w) in warped.iter().enumerate() {
            while pins.peek().is_some_and(|p| p.0 < l) {
                pins.next();
            }
            if l == 0 {
                self.points.push(*start);
            } else if let Some((_, b)) = pins.peek().filter(|p| p.0 == l) {
                self.points.push(*b);
            } else {
                self.push_lattice(l, w, lattice, radius)?;
            }
            self.ends.push(self.points.len());
        }
        Ok(())
    }

    fn push_lattice(&mut self, index: usize, w: &Point<D>, h: f64, r: f64) -> Result<(), PlanError> {
        const LIMIT: f64 = (1u64 << 52) as f64;
        let mut lo = [0.0; D];
        let mut hi = [0.0; D];
        for d in 0..D {
            lo[d] = ((w[d] - r) / h).ceil();
            hi[d] = ((w[d] + r) / h).floor();
            if !(lo[d].abs() < LIMIT && hi[d].abs() < LIMIT) {
                return Err(PlanError::OffLattice { index, at: w.iter().copied().collect(), lattice: h });
            }
        }
        let before = self.points.len();
        let r2 = r * r;
        let mut n = lo;
        'odometer: loop {
            let q = Point::<D>::from_fn(|d, _| n[d] * h);
            if (q - w).norm_squared() <= r2 {
                self.points.push(q);
            }
            for d in 0..D {
                n[d] += 1.0;
                if n[d] <= hi[d] {
                    continue 'odometer;
                }
                n[d] = lo[d];
            }
            break;
        }
        if self.points.len() == before {
            self.points.push(w.map(|v| (v / h).round() * h));
        }
        Ok(())
    }

    pub fn stages(&self) -> usize {
        self.ends.len()
    }

    /// The flat index range of stage `l`.
    pub fn range(&self, l: usize) -> std::ops::Range<usize> {
        let start = if l == 0 { 0 } else { self.ends[l - 1] };
        start..self.ends[l]
    }

    #[cfg(test)]
    pub fn stage(&self, l: usize) -> &[Point<D>] {
        &self.points[self.range(l)]
    }

    pub fn points(&self) -> &[Point<D>] {
        &self.points
    }
}
