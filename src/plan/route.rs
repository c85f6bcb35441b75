//! Minimum-energy route through the candidate clouds (paper eq. 9-10):
//! `CE_l(U) = min_V |U - V|^2 + CE_{l-1}(V)`, then backtracking.
//!
//! Ties: every stage also pays `TIE_WEIGHT * |U - w_l|^2`, so that among
//! routes of equal energy the one nearest the warped path wins (and exact
//! ties in that go to the first candidate generated). The weight is small
//! enough that it never trades away real energy: the whole route's penalty
//! stays below `TIE_WEIGHT * p * r^2`.
//!
//! Speed: the relaxation keeps the candidates `U` of a stage in SIMD lanes and
//! broadcasts the candidates `V` of the stage before. The index of `V` rides in
//! the low bits of the (non-negative) cost, so the inner loop is a plain
//! minimum with no compare-and-select chain; the few low bits it costs are far
//! below the tie weight, and the route's energy is recomputed exactly from the
//! path. Written out in AVX-512 and AVX2 lanes (`route_avx512`, `route_avx2`)
//! besides this portable pass, and chosen at run time.

use multiversion::multiversion;

use super::cloud::{Clouds, LANES, MAX_CLOUD};
use super::warp::Point;

/// Weight of the distance to the warped point in a stage's cost.
pub const TIE_WEIGHT: f64 = 1e-6;

/// Stages the backtrack loads ahead of itself.
const AHEAD: usize = 8;

/// Low mantissa bits that carry a candidate's index inside its cost.
const INDEX_BITS: u32 = MAX_CLOUD.trailing_zeros();
pub(super) const INDEX_MASK: u64 = (1 << INDEX_BITS) - 1;
const _: () = assert!(MAX_CLOUD.is_power_of_two());

#[derive(Clone, Debug, Default)]
pub struct Router {
    cost: Vec<f64>,
    back: Vec<u32>,
    /// A stage's predecessor terms and centred coordinates.
    scratch: Vec<f64>,
    /// The candidates the ways back from a stage have reached (see [`Router::merged`]).
    ways: Vec<u32>,
}

impl Router {
    /// Writes the chosen candidate of every stage into `path` and returns the
    /// route's energy `sum |m'_l - m'_{l-1}|^2`.
    #[cfg(test)]
    pub fn route<const D: usize>(&mut self, clouds: &Clouds<D>, warped: &[Point<D>], path: &mut Vec<Point<D>>) -> f64 {
        self.route_by(Pass::best_here(), clouds, warped, path)
    }

    /// [`Router::route`] by one pass (which the CPU must run).
    #[cfg(test)]
    fn route_by<const D: usize>(&mut self, pass: Pass, clouds: &Clouds<D>, warped: &[Point<D>], path: &mut Vec<Point<D>>) -> f64 {
        self.relax_by(pass, clouds, warped, 1);
        self.backtrack(clouds, path)
    }

    /// Relaxes the stages from `from` (at least 1) to the last filled, those
    /// before already relaxed (by this router, over these clouds as they were
    /// then): the costs come out as if every stage were relaxed in one pass.
    pub fn relax<const D: usize>(&mut self, clouds: &Clouds<D>, warped: &[Point<D>], from: usize) {
        self.relax_by(Pass::best_here(), clouds, warped, from)
    }

    fn relax_by<const D: usize>(&mut self, pass: Pass, clouds: &Clouds<D>, warped: &[Point<D>], from: usize) {
        // Every entry a plan reads, `forward` writes first: grown, never cleared.
        let total = clouds.len();
        if self.cost.len() < total {
            self.cost.resize(total, 0.0);
            self.back.resize(total, 0);
        }
        let from = from.max(1);
        if clouds.stages() == 0 || (from > 1 && from >= clouds.stages()) {
            return;
        }
        self.scratch.resize(2 * (D + 1) * MAX_CLOUD, 0.0);
        let (cost, back, scratch) = (&mut self.cost, &mut self.back, &mut self.scratch);
        match pass {
            // SAFETY: `Pass::best_here` and the tests' `Pass::here` choose only what the CPU has.
            #[cfg(target_arch = "x86_64")]
            Pass::Avx512 => unsafe { super::route_avx512::forward(clouds, warped, from, cost, back, scratch) },
            #[cfg(target_arch = "x86_64")]
            Pass::Avx2 => unsafe { super::route_avx2::forward(clouds, warped, from, cost, back, scratch) },
            Pass::Portable => forward(clouds, warped, from, cost, back, scratch),
        }
    }

    /// The cheapest candidate of the last stage, and the way back from it:
    /// every stage's point in `path`, and the route's energy.
    pub fn backtrack<const D: usize>(&self, clouds: &Clouds<D>, path: &mut Vec<Point<D>>) -> f64 {
        let stages = clouds.stages();
        path.clear();
        if stages == 0 {
            return 0.0;
        }
        let (ls, ln) = clouds.span(stages - 1);
        let mut at = ls;
        for u in ls + 1..ls + ln {
            if self.cost[u] < self.cost[at] {
                at = u;
            }
        }
        path.resize(stages, Point::zeros());
        self.walk(clouds, stages - 1, at, 0, path);
        // a fold from +0: an empty sum of floats is -0, which a one-point plan would report
        path.windows(2).fold(0.0, |e, s| e + (s[1] - s[0]).norm_squared())
    }

    /// Writes the way back from candidate `at` of stage `l` into `path[down_to..=l]`.
    pub fn walk<const D: usize>(&self, clouds: &Clouds<D>, l: usize, mut at: usize, down_to: usize, path: &mut [Point<D>]) {
        for l in (down_to..=l).rev() {
            // Each step waits on the load before it, from memory the forward pass
            // left in L2 long ago; the stage some steps back is loaded now, where it
            // lies whatever the route, so that the step that comes to it finds it near.
            if let Some(ahead) = l.checked_sub(AHEAD) {
                std::hint::black_box(self.back[clouds.span(ahead).0]);
            }
            path[l] = clouds.point(at);
            at = self.back[at] as usize;
        }
    }

    /// The highest stage at or above `down_to`, with its candidate, through
    /// which the way back from every candidate of the last relaxed stage `l`
    /// runs: the whole route passes there, whatever comes after `l`. `None`
    /// when the ways back have not all met by `down_to`.
    pub fn merged<const D: usize>(&mut self, clouds: &Clouds<D>, mut l: usize, down_to: usize) -> Option<(usize, usize)> {
        let (s, n) = clouds.span(l);
        let ways = &mut self.ways;
        ways.clear();
        ways.extend((s..s + n).map(|u| u as u32));
        let mut steps = 0usize;
        loop {
            if ways.iter().all(|&u| u == ways[0]) {
                return Some((l, ways[0] as usize));
            }
            if l <= down_to {
                return None;
            }
            // ways that have met go on together: now and then the set is cut to one of
            // each (sorting it at every stage took longer than the steps)
            steps += 1;
            if steps.is_multiple_of(16) {
                ways.sort_unstable();
                ways.dedup();
            }
            for u in ways.iter_mut() {
                *u = self.back[*u as usize];
            }
            l -= 1;
        }
    }
}

/// The forward passes: written out in AVX-512 or AVX2 lanes, or portable code
/// (which the compiler vectorises on its own).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Pass {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Pass {
    /// The passes this CPU runs, fastest last.
    fn here() -> Vec<Pass> {
        #[allow(unused_mut)] // on other architectures only the portable pass
        let mut passes = vec![Pass::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                passes.push(Pass::Avx2);
            }
            if std::arch::is_x86_feature_detected!("avx512f") {
                passes.push(Pass::Avx512);
            }
        }
        passes
    }

    /// The fastest pass this CPU runs, found once.
    fn best_here() -> Pass {
        static BEST: std::sync::OnceLock<Pass> = std::sync::OnceLock::new();
        *BEST.get_or_init(|| Pass::here().last().copied().unwrap_or(Pass::Portable))
    }
}

/// What a stage's largest `|U - w|^2` is grown by, relative to it (and a
/// 1024th of that relative to the floor, far above a cost's rounding), so that
/// no key rounds below zero.
#[cfg(target_arch = "x86_64")]
const HAIR: f64 = 1.0 / (1u64 << 30) as f64;

/// A stage's largest `|U - w|^2`, `m`, grown by a hair (see [`HAIR`]) against
/// its predecessors' `floor`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) fn grown(m: f64, floor: f64) -> f64 {
    m + m * HAIR + floor.abs() * (HAIR / 1024.0)
}

/// A stage's terms that do not wait on the costs before it, in the vectors `V`
/// of a pass written out in lanes (`route_avx512`, `route_avx2`).
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(super) struct Terms<V, const D: usize> {
    /// The stage's warped point, each coordinate in every lane.
    pub w: [V; D],
    /// The stage's largest `|U - w|^2`, grown by a hair.
    pub m: V,
    /// What its predecessors' costs are kept above.
    pub floor: V,
}

/// One stage's relaxation in such a pass: its terms, the next stage's (none for
/// the last), the keys its predecessors made (a row of keys, then `D` rows of
/// centred coordinates, each [`MAX_CLOUD`] long) and where it makes its own.
#[cfg(target_arch = "x86_64")]
pub(super) struct Stage<'a, V, const D: usize> {
    pub here: Terms<V, D>,
    pub there: Option<Terms<V, D>>,
    pub keys: &'a [f64],
    pub next: &'a mut [f64],
    pub pn: usize,
    pub ps: usize,
    pub cs: usize,
    /// The stage's least cost, lane by lane (padding lanes repeat a real candidate).
    pub least: &'a mut V,
}

/// Stage 0's chunk, for every pass: its one candidate, the start, at its tie
/// cost; the padding at +inf.
#[inline(always)]
pub(super) fn seed<const D: usize>(clouds: &Clouds<D>, warped: &[Point<D>], cost: &mut [f64]) {
    let (s0, _) = clouds.span(0);
    cost[s0..s0 + LANES].fill(f64::INFINITY);
    cost[s0] = TIE_WEIGHT * (clouds.point(s0) - warped[0]).norm_squared();
}

/// `CE` and the best predecessor of every candidate, stage after stage from
/// `from` (which seeds stage 0 when it is 1).
///
/// Each stage is worked in coordinates centred on its warped point `w`, where
/// `|U - V|^2 = |U|^2 + |V|^2 - 2 U.V`: the terms of a predecessor `V` are
/// gathered once into `q_V = CE(V) - least + |V|^2 + M` (`M` the stage's largest
/// `|U|^2`, which keeps every key non-negative), so that a pair costs two
/// multiply-adds, and `|U|^2` is added back after the minimum (it is also the
/// tie term's distance to `w`).
#[multiversion(targets("x86_64+avx512f+avx512vl+avx512dq", "x86_64+avx2+fma"))]
#[allow(clippy::needless_range_loop)] // lanes index several arrays together
fn forward<const D: usize>(clouds: &Clouds<D>, warped: &[Point<D>], from: usize, cost: &mut [f64], back: &mut [u32], scratch: &mut [f64]) {
    let coords = &clouds.coords();
    if from == 1 {
        seed(clouds, warped, cost);
    }
    let (q, centred) = scratch.split_at_mut(MAX_CLOUD);
    for l in from..clouds.stages() {
        let (ps, pn) = clouds.span(l - 1);
        let (cs, cn) = clouds.span(l);
        let (plen, clen) = (pn.div_ceil(LANES) * LANES, cn.div_ceil(LANES) * LANES);
        let w = warped[l];
        // Stages are short, so the work around the pairs runs in whole chunks too
        // (padding repeats a stage's first candidate and costs +inf).
        // Costs are kept relative to the stage before's least, so that the index bits
        // cost the same tiny fraction on every stage.
        let mut least = [f64::INFINITY; LANES];
        for chunk in cost[ps..ps + plen].chunks_exact(LANES) {
            for i in 0..LANES {
                least[i] = if chunk[i] < least[i] { chunk[i] } else { least[i] };
            }
        }
        let floor = least_of(least);
        let mut most = [0.0f64; LANES];
        for chunk in (cs..cs + clen).step_by(LANES) {
            let u = chunk_of(coords, chunk);
            for i in 0..LANES {
                let mut n = 0.0;
                for d in 0..D {
                    let t = u[d][i] - w[d];
                    n += t * t;
                }
                most[i] = if n > most[i] { n } else { most[i] };
            }
        }
        let m = -least_of(most.map(|v| -v));
        for chunk in (0..plen).step_by(LANES) {
            let v = chunk_of(coords, ps + chunk);
            let mut n = [0.0; LANES];
            for d in 0..D {
                let out = &mut centred[d * MAX_CLOUD + chunk..d * MAX_CLOUD + chunk + LANES];
                for i in 0..LANES {
                    let t = v[d][i] - w[d];
                    out[i] = t;
                    n[i] += t * t;
                }
            }
            let (qc, cc) = (&mut q[chunk..chunk + LANES], &cost[ps + chunk..ps + chunk + LANES]);
            for i in 0..LANES {
                qc[i] = cc[i] - floor + n[i] + m;
            }
        }
        let q = &q[..pn];
        let vc: [&[f64]; D] = std::array::from_fn(|d| &centred[d * MAX_CLOUD..d * MAX_CLOUD + pn]);
        for chunk in (cs..cs + clen).step_by(LANES) {
            let u = chunk_of(coords, chunk);
            let a: [[f64; LANES]; D] = std::array::from_fn(|d| std::array::from_fn(|i| -2.0 * (u[d][i] - w[d])));
            let mut best = [f64::INFINITY; LANES];
            for (v, &qv) in q.iter().enumerate() {
                let p: [f64; D] = std::array::from_fn(|d| vc[d][v]);
                for i in 0..LANES {
                    let mut e = qv;
                    for d in 0..D {
                        e += a[d][i] * p[d];
                    }
                    let key = f64::from_bits((e.to_bits() & !INDEX_MASK) | v as u64);
                    best[i] = if key < best[i] { key } else { best[i] };
                }
            }
            let mut c = [0.0; LANES];
            let mut b = [0u32; LANES];
            for i in 0..LANES {
                let bits = best[i].to_bits();
                let mut n = 0.0;
                for d in 0..D {
                    n += a[d][i] * a[d][i];
                }
                let n = n * 0.25;
                c[i] = f64::from_bits(bits & !INDEX_MASK) - m + n + floor + TIE_WEIGHT * n;
                b[i] = (ps as u64 + (bits & INDEX_MASK)) as u32;
            }
            cost[chunk..chunk + LANES].copy_from_slice(&c);
            back[chunk..chunk + LANES].copy_from_slice(&b);
        }
        cost[cs + cn..cs + clen].fill(f64::INFINITY);
    }
}

/// The least lane, in a tree of three steps rather than a chain of seven: each
/// stage waits on the least of the stage before.
#[inline(always)]
fn least_of(v: [f64; LANES]) -> f64 {
    const _: () = assert!(LANES == 8);
    let a = [lesser(v[0], v[4]), lesser(v[1], v[5]), lesser(v[2], v[6]), lesser(v[3], v[7])];
    lesser(lesser(a[0], a[2]), lesser(a[1], a[3]))
}

#[inline(always)]
fn lesser(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// Candidates `at..at + LANES`, a slice a coordinate.
#[inline(always)]
fn chunk_of<'a, const D: usize>(coords: &[&'a [f64]; D], at: usize) -> [&'a [f64]; D] {
    std::array::from_fn(|d| &coords[d][at..at + LANES])
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The objective the route minimises, as the module documents it.
    fn objective(path: &[Point<2>], warped: &[Point<2>]) -> f64 {
        let energy: f64 = path.windows(2).map(|s| (s[1] - s[0]).norm_squared()).sum();
        energy + TIE_WEIGHT * path.iter().zip(warped).map(|(p, w)| (p - w).norm_squared()).sum::<f64>()
    }

    fn brute_force(clouds: &[Vec<Point<2>>], warped: &[Point<2>]) -> f64 {
        fn go(l: usize, clouds: &[Vec<Point<2>>], path: &mut Vec<Point<2>>, warped: &[Point<2>], best: &mut f64) {
            if l == clouds.len() {
                *best = best.min(objective(path, warped));
                return;
            }
            for p in &clouds[l] {
                path.push(*p);
                go(l + 1, clouds, path, warped, best);
                path.pop();
            }
        }
        let mut best = f64::INFINITY;
        go(0, clouds, &mut Vec::new(), warped, &mut best);
        best
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn the_route_is_as_good_as_brute_force(
            pts in prop::collection::vec((-20.0..20.0f64, -20.0..20.0f64), 2..5),
            r in 0.6..1.9f64,
            start in (-20.0..20.0f64, -20.0..20.0f64),
            pin in prop::option::of((1usize..4, -20.0..20.0f64, -20.0..20.0f64)),
        ) {
            let warped: Vec<Point<2>> = pts.iter().map(|&(x, y)| Point::<2>::new(x, y)).collect();
            let start = Point::<2>::new(start.0, start.1);
            let pins: Vec<(usize, Point<2>)> = pin.filter(|p| p.0 < warped.len()).map(|(l, x, y)| (l, Point::<2>::new(x, y))).into_iter().collect();
            let mut clouds = Clouds::<2>::default();
            clouds.build(&warped, &start, &pins, 1.0, r).unwrap();
            let stages: Vec<Vec<Point<2>>> = (0..clouds.stages()).map(|l| clouds.stage(l)).collect();
            for pass in Pass::here() {
                check_route(pass, &clouds, &warped, &stages)?;
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]
        #[test]
        fn three_d_routes_are_as_good_by_every_pass(
            pts in prop::collection::vec((-9.0..9.0f64, -9.0..9.0f64, -9.0..9.0f64), 2..40),
            r in 0.6..2.2f64,
        ) {
            let warped: Vec<Point<3>> = pts.iter().map(|&(x, y, z)| Point::<3>::new(x, y, z)).collect();
            let mut clouds = Clouds::<3>::default();
            clouds.build(&warped, &warped[0], &[], 1.0, r).unwrap();
            let objective = |path: &[Point<3>]| {
                let energy: f64 = path.windows(2).map(|s| (s[1] - s[0]).norm_squared()).sum();
                energy + TIE_WEIGHT * path.iter().zip(&warped).map(|(p, w)| (p - w).norm_squared()).sum::<f64>()
            };
            let got: Vec<f64> = Pass::here().into_iter().map(|pass| {
                let mut path = Vec::new();
                Router::default().route_by(pass, &clouds, &warped, &mut path);
                objective(&path)
            }).collect();
            prop_assert!(got.iter().all(|g| (g - got[0]).abs() <= 1e-9 * (1.0 + got[0])), "{got:?}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]
        /// Far from the origin, with long steps that run the costs to millions and
        /// short ones between, where a stage's keys come near zero beside them:
        /// every pass must still agree.
        #[test]
        fn long_routes_far_from_the_origin_are_as_good_by_every_pass(
            origin in (-2e5..2e5f64, -2e5..2e5f64),
            steps in prop::collection::vec((-1.0..1.0f64, -1.0..1.0f64, prop::bool::weighted(0.2)), 50..300),
            r in 0.6..2.5f64,
        ) {
            let mut at = Point::<2>::new(origin.0, origin.1);
            let warped: Vec<Point<2>> = steps
                .iter()
                .map(|&(dx, dy, long)| {
                    at += Point::<2>::new(dx, dy) * if long { 40.0 } else { 0.3 };
                    at
                })
                .collect();
            let mut clouds = Clouds::<2>::default();
            clouds.build(&warped, &warped[0], &[], 1.0, r).unwrap();
            let got: Vec<f64> = Pass::here().into_iter().map(|pass| {
                let mut path = Vec::new();
                Router::default().route_by(pass, &clouds, &warped, &mut path);
                objective(&path, &warped)
            }).collect();
            prop_assert!(got.iter().all(|g| (g - got[0]).abs() <= 1e-9 * (1.0 + got[0])), "{got:?}");
        }
    }

    /// Costs and back pointers of the real candidates, by `pass`, the clouds
    /// filled and relaxed up to each of `cuts` in turn.
    fn relaxed_in_pieces<const D: usize>(pass: Pass, warped: &[Point<D>], pins: &[(usize, Point<D>)], r: f64, cuts: &[usize]) -> (Vec<u64>, Vec<u32>) {
        let (mut clouds, mut router) = (Clouds::<D>::default(), Router::default());
        clouds.begin(warped, 1.0, r).unwrap();
        for &to in cuts.iter().chain([&warped.len()]) {
            let from = clouds.stages();
            clouds.extend(warped, &warped[0], pins, 1.0, r, to);
            router.relax_by(pass, &clouds, warped, from);
        }
        let real = (0..clouds.stages()).flat_map(|l| {
            let (s, n) = clouds.span(l);
            s..s + n
        });
        real.map(|u| (router.cost[u].to_bits(), router.back[u])).unzip()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// A route relaxed a few stages at a time, as the planner relaxes one it
        /// reads only in part, has the costs and back pointers, bit for bit, of
        /// the route relaxed in one pass: by every pass, in 2-D with pins and in 3-D.
        #[test]
        fn a_route_relaxed_in_pieces_is_the_route_relaxed_at_once(
            steps in prop::collection::vec((-1.5..1.5f64, -1.5..1.5f64, -1.5..1.5f64), 2..90),
            r in 0.6..2.6f64,
            cuts in prop::collection::vec(0usize..90, 0..5),
            pin in prop::option::of((1usize..90, -3.0..3.0f64, -3.0..3.0f64)),
        ) {
            let mut at = Point::<3>::new(40.0, -7.0, 3.0);
            let warped3: Vec<Point<3>> = steps.iter().map(|&(x, y, z)| { at += Point::<3>::new(x, y, z); at }).collect();
            let warped2: Vec<Point<2>> = warped3.iter().map(|p| Point::<2>::new(p.x, p.y)).collect();
            let pins: Vec<(usize, Point<2>)> = pin.filter(|p| p.0 < warped2.len()).map(|(l, x, y)| (l, warped2[l] + Point::<2>::new(x, y))).into_iter().collect();
            let mut cuts = cuts;
            cuts.sort();
            for pass in Pass::here() {
                prop_assert_eq!(relaxed_in_pieces(pass, &warped2, &pins, r, &cuts), relaxed_in_pieces(pass, &warped2, &pins, r, &[]), "{:?}", pass);
                prop_assert_eq!(relaxed_in_pieces(pass, &warped3, &[], r, &cuts), relaxed_in_pieces(pass, &warped3, &[], r, &[]), "{:?}", pass);
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// Where the ways back from a stage are found to meet, the whole route
        /// passes; where they are not, they reach more than one candidate.
        #[test]
        fn the_whole_route_passes_where_the_ways_back_meet(
            steps in prop::collection::vec((-1.5..1.5f64, -1.5..1.5f64), 3..200),
            r in 0.6..2.6f64,
            last in 0.0..1.0f64,
            depth in 0usize..60,
        ) {
            let mut at = Point::<2>::new(5.0, 5.0);
            let warped: Vec<Point<2>> = steps.iter().map(|&(x, y)| { at += Point::<2>::new(x, y); at }).collect();
            let mut clouds = Clouds::<2>::default();
            clouds.build(&warped, &warped[0], &[], 1.0, r).unwrap();
            let mut router = Router::default();
            let mut path = Vec::new();
            router.route(&clouds, &warped, &mut path);
            let last = ((warped.len() - 1) as f64 * last) as usize;
            let down_to = last.saturating_sub(depth);
            // the candidates the ways back reach at each stage, from `last` down
            let (s, n) = clouds.span(last);
            let mut reached = vec![(s..s + n).collect::<Vec<usize>>()];
            for _ in down_to..last {
                let mut next: Vec<usize> = reached.last().unwrap().iter().map(|&u| router.back[u] as usize).collect();
                next.sort();
                next.dedup();
                reached.push(next);
            }
            let met = reached.iter().position(|r| r.len() == 1).map(|i| (last - i, reached[i][0]));
            prop_assert_eq!(router.merged(&clouds, last, down_to), met);
            if let Some((k, u)) = met {
                prop_assert_eq!(path[k], clouds.point(u));
            }
        }
    }

    /// The route by one pass against brute force, and again by a router that
    /// planned something larger before.
    fn check_route(pass: Pass, clouds: &Clouds<2>, warped: &[Point<2>], stages: &[Vec<Point<2>>]) -> Result<(), TestCaseError> {
        let start = stages[0][0];
        let mut path = Vec::new();
        let energy = Router::default().route_by(pass, clouds, warped, &mut path);
        prop_assert_eq!(path.len(), warped.len());
        prop_assert_eq!(path[0], start);
        for (l, p) in path.iter().enumerate() {
            prop_assert!(stages[l].contains(p));
        }
        let want = brute_force(stages, warped);
        let got = objective(&path, warped);
        prop_assert!((got - want).abs() <= 1e-9 * (1.0 + want), "route {got} vs brute force {want}");
        let exact: f64 = path.windows(2).map(|s| (s[1] - s[0]).norm_squared()).sum();
        prop_assert!((energy - exact).abs() <= 1e-12 * (1.0 + exact));
        // a router that planned something larger before routes the same
        let long: Vec<Point<2>> = (0..40).map(|i| Point::<2>::new(i as f64 * 0.7, 3.0)).collect();
        let mut big = Clouds::<2>::default();
        big.build(&long, &long[0], &[], 1.0, 1.5).unwrap();
        let mut used = Router::default();
        used.route_by(pass, &big, &long, &mut Vec::new());
        let mut again = Vec::new();
        prop_assert_eq!(used.route_by(pass, clouds, warped, &mut again), energy);
        prop_assert_eq!(again, path);
        Ok(())
    }

    #[test]
    fn ties_go_to_the_candidate_nearest_the_warped_point() {
        // From (-1, 1) to (2, 1) through (0, 1) or (1, 1): energy 1 + 4 = 4 + 1 either
        // way, so only nearness to the middle warped point decides.
        let warped = [Point::<2>::new(-1.0, 1.0), Point::<2>::new(0.45, 1.0), Point::<2>::new(2.0, 1.0)];
        let mut clouds = Clouds::<2>::default();
        clouds.build(&warped, &warped[0], &[], 1.0, 0.6).unwrap();
        let mut path = Vec::new();
        Router::default().route(&clouds, &warped, &mut path);
        assert_eq!(path[1], Point::<2>::new(0.0, 1.0), "{path:?}");
        let warped = [Point::<2>::new(-1.0, 1.0), Point::<2>::new(0.55, 1.0), Point::<2>::new(2.0, 1.0)];
        clouds.build(&warped, &warped[0], &[], 1.0, 0.6).unwrap();
        Router::default().route(&clouds, &warped, &mut path);
        assert_eq!(path[1], Point::<2>::new(1.0, 1.0), "{path:?}");
    }
}
