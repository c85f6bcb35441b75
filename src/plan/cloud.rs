//! Candidate clouds: for each warped template point, the lattice points within
//! the relaxation radius (the paper relaxes the sub-pixel mapping to
//! neighbouring pixels). Stored flat, one coordinate array a dimension, each
//! stage padded to whole SIMD chunks, so that the route runs in vector lanes
//! and re-planning reuses the memory.

use super::error::PlanError;
use multiversion::multiversion;
use multiversion::target::match_target;

use super::warp::Point;

/// Most lattice points one cloud may hold; bounds memory and route time.
pub const MAX_CLOUD: usize = 4096;
/// Most candidates all clouds of one plan may hold: with their costs and back
/// pointers about 0.6 GB in 3-D, and well within the route's 32-bit indices.
pub const MAX_CANDIDATES: usize = 1 << 24;
/// Stages are padded to a multiple of this many candidates.
pub const LANES: usize = 8;

#[derive(Clone, Debug)]
pub struct Clouds<const D: usize> {
    /// Grown as stages are filled (doubling, so that it moves a few times a plan
    /// at most) and never shrunk: filling writes in place, and planning again
    /// touches no allocator.
    coords: [Vec<f64>; D],
    /// The most candidates one stage may hold, padding included.
    per_stage: usize,
    /// Candidates written, padding included.
    len: usize,
    /// Padded start of each stage, plus the end.
    starts: Vec<usize>,
    /// Real candidates of each stage (the rest of its chunk is padding).
    lens: Vec<usize>,
    /// Stages filled so far.
    filled: usize,
    /// No less than each stage's largest `|U - w|^2`, `w` its warped point.
    reach2: Vec<f64>,
    /// Lattice points along an axis of a 2-D cloud's box, at most.
    side: usize,
    /// The box's offsets in steps, `x` then `y`, in the order `disc` makes
    /// points, padded to whole chunks with +inf (2-D only).
    offsets: [Vec<f64>; 2],
}

impl<const D: usize> Default for Clouds<D> {
    fn default() -> Self {
        Clouds {
            coords: std::array::from_fn(|_| Vec::new()),
            per_stage: 0,
            len: 0,
            starts: vec![0],
            lens: Vec::new(),
            filled: 0,
            reach2: Vec::new(),
            side: 0,
            offsets: [Vec::new(), Vec::new()],
        }
    }
}

/// Checks, before any point is made, that clouds of `radius` over `lattice` for
/// `stages` points stay within [`MAX_CLOUD`] each and [`MAX_CANDIDATES`] in all.
/// Returns the most candidates one stage may hold, padding included.
pub fn check_size<const D: usize>(radius: f64, lattice: f64, stages: usize) -> Result<usize, PlanError> {
    let estimate = (2.0 * radius / lattice + 1.0).powi(D as i32);
    // NaN (a NaN radius or lattice) must fail too
    if estimate.is_nan() || estimate > MAX_CLOUD as f64 {
        return Err(PlanError::CloudTooLarge { radius, lattice, estimate, limit: MAX_CLOUD });
    }
    let padded = (estimate.ceil() as usize).div_ceil(LANES) * LANES;
    if stages.saturating_mul(padded) > MAX_CANDIDATES {
        return Err(PlanError::TooManyCandidates { points: stages, per_point: padded, limit: MAX_CANDIDATES });
    }
    // floor(2r / h) + 1 lattice points along an axis, one more for rounding
    let most = ((2.0 * radius / lattice).floor() + 2.0).powi(D as i32) as usize;
    Ok(most.div_ceil(LANES) * LANES)
}

impl<const D: usize> Clouds<D> {
    /// Fills one cloud per warped point. Stage 0 is exactly `start`; a pinned stage
    /// (`pins` sorted by stage) is exactly its waypoint.
    #[cfg(test)]
    pub fn build(&mut self, warped: &[Point<D>], start: &Point<D>, pins: &[(usize, Point<D>)], lattice: f64, radius: f64) -> Result<(), PlanError> {
        self.begin(warped, lattice, radius)?;
        self.extend(warped, start, pins, lattice, radius, warped.len());
        Ok(())
    }

    /// Checks that clouds can be made for `warped`, and empties these for them;
    /// [`Clouds::extend`] fills them.
    pub fn begin(&mut self, warped: &[Point<D>], lattice: f64, radius: f64) -> Result<(), PlanError> {
        self.per_stage = check_size::<D>(radius, lattice, warped.len())?;
        const LIMIT: f64 = (1u64 << 52) as f64;
        let off = |v: f64| {
            let steps = (v.abs() + radius) / lattice;
            steps.is_nan() || steps >= LIMIT
        };
        // `off` grows with |v|: the box's farthest corner (and any NaN) tells, and
        // the point is looked for only then (a division a coordinate took longer
        // than the rest of the checks together)
        let (lo, hi) = super::bounds_of(warped);
        let nan = warped.iter().fold(false, |n, w| n | w.iter().fold(false, |n, v| n | v.is_nan()));
        let suspect = nan || lo.iter().chain(&hi).any(|&v| off(v));
        if let Some(index) = suspect.then(|| warped.iter().position(|w| w.iter().any(|&v| off(v)))).flatten() {
            return Err(PlanError::OffLattice { index, at: warped[index].iter().copied().collect(), lattice, farthest: None });
        }
        self.len = 0;
        self.filled = 0;
        // written stage by stage (every entry): sized here, not pushed
        self.starts.resize(warped.len() + 1, 0);
        self.lens.resize(warped.len(), 0);
        self.reach2.resize(warped.len(), 0.0);
        if D == 2 {
            self.box_offsets(radius, lattice);
        }
        Ok(())
    }

    /// Fills the stages after those filled so far, up to `to`, with the same
    /// warped points and settings [`Clouds::begin`] was given.
    pub fn extend(&mut self, warped: &[Point<D>], start: &Point<D>, pins: &[(usize, Point<D>)], lattice: f64, radius: f64, to: usize) {
        let to = to.min(warped.len());
        if to > self.filled {
            fill::<D>(self, &warped[..to], self.filled, start, pins, lattice, radius);
            self.filled = to;
        }
    }

    /// The table of a 2-D box's offsets for `disc_avx512`: `side` steps an
    /// axis, as many as a span of `2 r` holds (a span that rounding makes a
    /// step longer is left to `disc`).
    fn box_offsets(&mut self, r: f64, h: f64) {
        let side = ((2.0 * r / h).floor() + 1.0) as usize;
        if side == self.side {
            return;
        }
        self.side = side;
        let [ix, iy] = &mut self.offsets;
        ix.clear();
        iy.clear();
        for i in 0..side {
            for j in 0..side {
                ix.push(i as f64);
                iy.push(j as f64);
            }
        }
        let padded = ix.len().div_ceil(LANES) * LANES;
        ix.resize(padded, f64::INFINITY);
        iy.resize(padded, f64::INFINITY);
    }

    #[inline(always)]
    fn push(&mut self, p: &[f64; D]) {
        for (c, v) in self.coords.iter_mut().zip(p) {
            c[self.len] = *v;
        }
        self.len += 1;
    }

    /// The 2-D cloud around `w`, in the order of the loops of [`fill`]: every
    /// lattice point of the box around the disc is tested, written, and kept
    /// when it is in (no branch waits on a column's length or a square root).
    #[inline(always)]
    fn disc(&mut self, w: &Point<D>, r: f64, h: f64, inv_h: f64) {
        let r2 = r * r;
        let (xs, ys) = self.coords.split_at_mut(1);
        // slices, not the vectors: a store through a vector's pointer made its length be read again
        let (xs, ys) = (&mut xs[0][..], &mut ys[0][..]);
        let mut len = self.len;
        let (mut n, hi0) = span(w[0], r, inv_h);
        let (m0, hi1) = span(w[1], r, inv_h);
        while n <= hi0 {
            let x = n * h;
            let dx2 = (x - w[0]) * (x - w[0]);
            let mut m = m0;
            while m <= hi1 {
                let y = m * h;
                xs[len] = x;
                ys[len] = y;
                len += usize::from(dx2 + (y - w[1]) * (y - w[1]) <= r2);
                m += 1.0;
            }
            n += 1.0;
        }
        self.len = len;
    }

    /// [`Clouds::disc`] in AVX-512 lanes, the same points in the same order:
    /// every lattice point of the box is tested, eight at a time, from a table
    /// of the box's offsets, and the ones in are packed to the front of the
    /// lanes (`vcompresspd`), so no store waits on the test of the point
    /// before, only on a count of the ones in. A box wider than the table
    /// (by rounding) is left to `disc`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,popcnt")]
    #[inline]
    fn disc_avx512(&mut self, w: &Point<D>, r: f64, h: f64, inv_h: f64) {
        use std::arch::x86_64::*;
        let (n0, hi0) = span(w[0], r, inv_h);
        let (m0, hi1) = span(w[1], r, inv_h);
        let side = self.side as f64;
        if hi0 - n0 >= side || hi1 - m0 >= side {
            return self.disc(w, r, h, inv_h);
        }
        let load = |s: &[f64], at: usize| {
            let s = &s[at..at + LANES];
            // SAFETY: `s` holds the 8 values read.
            unsafe { _mm512_loadu_pd(s.as_ptr()) }
        };
        let put = |s: &mut [f64], at: usize, v: __m512d| {
            let s = &mut s[at..at + LANES];
            // SAFETY: `s` holds the 8 values written.
            unsafe { _mm512_storeu_pd(s.as_mut_ptr(), v) }
        };
        let [ix, iy] = &self.offsets;
        let (xs, ys) = self.coords.split_at_mut(1);
        let (xs, ys) = (&mut xs[0][..], &mut ys[0][..]);
        let mut len = self.len;
        let (last0, last1) = (_mm512_set1_pd(hi0 - n0), _mm512_set1_pd(hi1 - m0));
        let (r2, h) = (_mm512_set1_pd(r * r), _mm512_set1_pd(h));
        for at in (0..ix.len()).step_by(LANES) {
            let (i, j) = (load(ix, at), load(iy, at));
            let real = _mm512_cmp_pd_mask::<_CMP_LE_OQ>(i, last0) & _mm512_cmp_pd_mask::<_CMP_LE_OQ>(j, last1);
            // the lattice indices, then coordinates and distance, exactly as `disc` makes them
            let x = _mm512_mul_pd(_mm512_add_pd(_mm512_set1_pd(n0), i), h);
            let y = _mm512_mul_pd(_mm512_add_pd(_mm512_set1_pd(m0), j), h);
            let (dx, dy) = (_mm512_sub_pd(x, _mm512_set1_pd(w[0])), _mm512_sub_pd(y, _mm512_set1_pd(w[1])));
            let d2 = _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy));
            let k = _mm512_mask_cmp_pd_mask::<_CMP_LE_OQ>(real, d2, r2);
            put(xs, len, _mm512_maskz_compress_pd(k, x));
            put(ys, len, _mm512_maskz_compress_pd(k, y));
            len += k.count_ones() as usize;
        }
        self.len = len;
    }

    /// Makes room for one more stage, and a chunk of padding beyond it.
    #[inline(always)]
    fn open(&mut self) {
        let need = self.len + self.per_stage + LANES;
        if self.coords[0].len() < need {
            let grown = need.max(2 * self.coords[0].len());
            for c in &mut self.coords {
                c.resize(grown, 0.0);
            }
        }
    }

    /// Closes the stage that began at `before`: pads it to whole chunks (a
    /// whole chunk of padding is written, which needs no branch on its length).
    #[inline(always)]
    fn close(&mut self, l: usize, before: usize, reach2: f64) {
        let len = self.len - before;
        let padded = before + len.div_ceil(LANES) * LANES;
        for c in &mut self.coords {
            let pad = c[before];
            c[before + len..before + len + LANES].fill(pad);
        }
        self.len = padded;
        self.lens[l] = len;
        self.starts[l + 1] = padded;
        self.reach2[l] = reach2;
    }

    /// Candidates in all stages, padding included.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Stages filled so far.
    pub fn stages(&self) -> usize {
        self.filled
    }

    /// No less than the largest `|U - w|^2` of stage `l`'s candidates `U`, `w` its warped point.
    pub fn reach2(&self, l: usize) -> f64 {
        self.reach2[l]
    }

    /// Flat start and number of real candidates of stage `l`.
    pub fn span(&self, l: usize) -> (usize, usize) {
        (self.starts[l], self.lens[l])
    }

    pub fn coords(&self) -> [&[f64]; D] {
        std::array::from_fn(|d| &self.coords[d][..self.len])
    }

    pub fn point(&self, i: usize) -> Point<D> {
        Point::from_fn(|d, _| self.coords[d][i])
    }

    /// The real candidates of stage `l`.
    #[cfg(test)]
    pub fn stage(&self, l: usize) -> Vec<Point<D>> {
        let (s, n) = self.span(l);
        (s..s + n).map(|i| self.point(i)).collect()
    }
}

/// Lattice indices `n` (as floats) with `|n h - c| <= reach`, given `1 / h`.
#[inline(always)]
fn span(c: f64, reach: f64, inv_h: f64) -> (f64, f64) {
    (((c - reach) * inv_h).ceil(), ((c + reach) * inv_h).floor())
}

/// The clouds of stages `from..`: lattice points `h n` with `|h n - w| <= r`, each
/// axis's range following from the radius the axes before it leave, so that no
/// point is made and then rejected; the nearest lattice point when none is in.
#[multiversion(targets("x86_64+avx512f+avx512vl+avx512dq+popcnt", "x86_64+avx2+fma"))]
fn fill<const D: usize>(clouds: &mut Clouds<D>, warped: &[Point<D>], from: usize, start: &Point<D>, pins: &[(usize, Point<D>)], h: f64, r: f64) {
    let r2 = r * r;
    let inv_h = 1.0 / h;
    let mut pins = pins.iter().peekable();
    for (l, w) in warped.iter().enumerate().skip(from) {
        while pins.peek().is_some_and(|p| p.0 < l) {
            pins.next();
        }
        clouds.open();
        let before = clouds.len;
        let reach2 = if l == 0 {
            clouds.push(&std::array::from_fn(|d| start[d]));
            (start - w).norm_squared()
        } else if let Some((_, b)) = pins.peek().filter(|p| p.0 == l) {
            clouds.push(&std::array::from_fn(|d| b[d]));
            (b - w).norm_squared()
        } else {
            let mut q = [0.0; D];
            let (mut n0, hi0) = span(w[0], r, inv_h);
            while D == 3 && n0 <= hi0 {
                q[0] = n0 * h;
                n0 += 1.0;
                let left0 = r2 - (q[0] - w[0]) * (q[0] - w[0]);
                if left0 < 0.0 {
                    continue;
                }
                let (mut n1, hi1) = span(w[1], left0.sqrt(), inv_h);
                while n1 <= hi1 {
                    q[1] = n1 * h;
                    n1 += 1.0;
                    let left1 = left0 - (q[1] - w[1]) * (q[1] - w[1]);
                    if left1 < 0.0 {
                        continue;
                    }
                    let (mut n2, hi2) = span(w[D - 1], left1.sqrt(), inv_h);
                    while n2 <= hi2 {
                        q[D - 1] = n2 * h;
                        n2 += 1.0;
                        clouds.push(&q);
                    }
                }
            }
            if D == 2 {
                match_target! {
                    // SAFETY: this clone of `fill` runs only on a CPU with AVX-512F and POPCNT.
                    "x86_64+avx512f+popcnt" => unsafe { clouds.disc_avx512(w, r, h, inv_h) },
                    _ => clouds.disc(w, r, h, inv_h),
                }
            }
            if clouds.len == before {
                let nearest: [f64; D] = std::array::from_fn(|d| (w[d] * inv_h).round() * h);
                clouds.push(&nearest);
                (Point::<D>::from(nearest) - w).norm_squared()
            } else {
                r2
            }
        };
        clouds.close(l, before, reach2);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Every lattice point of the box around `w` that lies within `r`, by brute force.
    fn brute(w: &Point<2>, h: f64, r: f64) -> Vec<[i64; 2]> {
        let mut out = Vec::new();
        let (cx, cy) = ((w.x / h).round() as i64, (w.y / h).round() as i64);
        let reach = (r / h).ceil() as i64 + 1;
        for x in cx - reach..=cx + reach {
            for y in cy - reach..=cy + reach {
                let q = Point::<2>::new(x as f64 * h, y as f64 * h);
                if (q - w).norm() <= r {
                    out.push([x, y]);
                }
            }
        }
        out
    }

    proptest! {
        #[test]
        fn clouds_hold_exactly_the_lattice_points_within_the_radius(
            x in -500.0..500.0f64, y in -500.0..500.0f64, h in 0.25..3.0f64, r in 0.1..6.0f64,
        ) {
            let w = Point::<2>::new(x, y);
            let start = Point::<2>::new(0.123, 4.56);
            let mut c = Clouds::<2>::default();
            c.build(&[w, w], &start, &[], h, r).unwrap();
            prop_assert_eq!(c.stage(0), vec![start]);
            let mut got: Vec<[i64; 2]> = c.stage(1).iter().map(|p| [(p.x / h).round() as i64, (p.y / h).round() as i64]).collect();
            got.sort();
            let mut want = brute(&w, h, r);
            want.sort();
            if want.is_empty() {
                // never empty: the nearest lattice point stands in
                prop_assert_eq!(got, vec![[(x / h).round() as i64, (y / h).round() as i64]]);
            } else {
                prop_assert_eq!(got, want);
            }
            prop_assert_eq!(c.len() % LANES, 0);
            // the bound on |U - w|^2 the route relies on
            for l in 0..2 {
                let most = c.stage(l).iter().map(|p| (p - w).norm_squared()).fold(0.0, f64::max);
                prop_assert!(c.reach2(l) >= most * (1.0 - 1e-12), "stage {l}: {} < {most}", c.reach2(l));
            }
        }
    }

    /// Whether this CPU runs `disc_avx512`.
    #[cfg(target_arch = "x86_64")]
    fn lanes_here() -> bool {
        std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("popcnt")
    }

    /// One 2-D cloud around `w`, by the AVX-512 disc or the scalar one, as its coordinates.
    #[cfg(target_arch = "x86_64")]
    fn disc_by(lanes: bool, w: &Point<2>, r: f64, h: f64) -> [Vec<f64>; 2] {
        let mut c = Clouds::<2> { per_stage: check_size::<2>(r, h, 1).unwrap(), ..Clouds::default() };
        c.box_offsets(r, h);
        c.open();
        if lanes {
            assert!(lanes_here());
            // SAFETY: the CPU has AVX-512F and POPCNT (asserted).
            unsafe { c.disc_avx512(w, r, h, 1.0 / h) }
        } else {
            c.disc(w, r, h, 1.0 / h)
        }
        c.coords().map(|s| s.to_vec())
    }

    #[cfg(target_arch = "x86_64")]
    proptest! {
        #[test]
        fn the_avx512_disc_makes_the_same_points_in_the_same_order(
            x in -500.0..500.0f64, y in -500.0..500.0f64, h in 0.25..3.0f64, r in 0.1..6.0f64,
        ) {
            // where the CPU has no AVX-512 there is nothing to hold to the scalar disc
            if !lanes_here() {
                return Ok(());
            }
            let w = Point::<2>::new(x, y);
            prop_assert_eq!(disc_by(true, &w, r, h), disc_by(false, &w, r, h));
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn a_box_that_rounding_widens_is_made_as_the_scalar_disc_makes_it() {
        if !lanes_here() {
            return;
        }
        // 1.3e15 steps out, 7 lattice points along x are within r of w, one more than the table's 6 (2 r / h)
        let (w, h, r) = (Point::<2>::new(125890575555691.61, 0.0), 0.1, 0.3);
        let (lo, hi) = span(w.x, r, 1.0 / h);
        assert_eq!(hi - lo + 1.0, 7.0);
        let mut c = Clouds::<2>::default();
        c.box_offsets(r, h);
        assert_eq!(c.side, 6);
        assert_eq!(disc_by(true, &w, r, h), disc_by(false, &w, r, h));
    }

    #[test]
    fn lattice_points_on_the_circle_are_in() {
        // a radius of whole steps from a lattice point: (±2, 0), (0, ±2) lie on it exactly,
        // and (±1, ±2), (±2, ±1) on a radius of sqrt(5)
        for (h, r, want) in [(1.0, 2.0, 13), (0.5, 1.0, 13), (1.0, 5f64.sqrt(), 21), (0.25, 0.75, 29)] {
            let w = Point::<2>::new(3.0 * h, -7.0 * h);
            let mut c = Clouds::<2>::default();
            c.build(&[w, w], &w, &[], h, r).unwrap();
            assert_eq!(c.stage(1).len(), want, "h {h}, r {r}");
            assert_eq!(c.stage(1).len(), brute(&w, h, r).len(), "h {h}, r {r}");
        }
    }

    #[test]
    fn three_d_clouds_are_balls() {
        let w = Point::<3>::new(0.3, -0.2, 0.45);
        let mut c = Clouds::<3>::default();
        c.build(&[w, w], &w, &[], 1.0, 2.0).unwrap();
        let pts = c.stage(1);
        assert!(pts.iter().all(|p| (p - w).norm() <= 2.0));
        let mut n = 0;
        for x in -3..=3 {
            for y in -3..=3 {
                for z in -3..=3 {
                    n += ((Point::<3>::new(x as f64, y as f64, z as f64) - w).norm() <= 2.0) as usize;
                }
            }
        }
        assert_eq!(pts.len(), n);
    }

    #[test]
    fn pinned_stages_hold_only_their_waypoint() {
        let ws: Vec<Point<2>> = (0..5).map(|i| Point::<2>::new(i as f64, 0.0)).collect();
        let b = Point::<2>::new(2.2, 7.7);
        let mut c = Clouds::<2>::default();
        c.build(&ws, &ws[0], &[(2, b)], 1.0, 2.0).unwrap();
        assert_eq!(c.stage(2), vec![b]);
        assert!(c.stage(3).len() > 1);
    }

    #[test]
    fn absurd_sizes_are_refused_before_allocating() {
        let mut c = Clouds::<2>::default();
        let w = [Point::<2>::new(0.0, 0.0); 2];
        assert!(matches!(c.build(&w, &w[0], &[], 0.001, 100.0), Err(PlanError::CloudTooLarge { .. })));
        let long = vec![Point::<2>::new(0.0, 0.0); 200_000];
        assert!(matches!(c.build(&long, &long[0], &[], 0.1, 2.0), Err(PlanError::TooManyCandidates { .. })));
        let far = [Point::<2>::new(0.0, 0.0), Point::<2>::new(1e300, 0.0)];
        assert!(matches!(c.build(&far, &far[0], &[], 1.0, 2.0), Err(PlanError::OffLattice { index: 1, .. })));
    }
}
