//! The route's forward pass (`route::forward`) written out in AVX-512 lanes.
//! Left to itself the compiler vectorises the portable pass's pair loop along
//! the wrong axis as soon as it changes shape; here every lane is a candidate
//! of the stage and each predecessor a broadcast.
//!
//! What a stage waits on is cut to the keys of the stage before:
//! - a key's minimum is one integer `min` (a key is a non-negative float, whose
//!   bits order as its value), so no compare waits on the one before;
//! - a stage's floor is the least cost of the stage three before, no more than
//!   the stage just before's (a route's cost never falls), so no minimum over
//!   the stage just finished stands in the way;
//! - the largest `|U - w|^2` is the clouds' bound, not a maximum taken here;
//! - the predecessors' keys of a stage are made as the stage before finishes,
//!   from its costs still in registers.
//!
//! Multiply-adds round once here, so a route can differ from the portable
//! pass's only between candidates whose energies agree to rounding.

#![allow(clippy::needless_range_loop)] // coordinates index several arrays together

use std::arch::x86_64::*;

use super::cloud::{Clouds, LANES, MAX_CLOUD};
use super::route::{grown, seed, INDEX_MASK, TIE_WEIGHT};
use super::warp::Point;

/// Every candidate index, to broadcast from.
static INDEX: [i64; MAX_CLOUD] = {
    let mut t = [0; MAX_CLOUD];
    let mut i = 0;
    while i < MAX_CLOUD {
        t[i] = i as i64;
        i += 1;
    }
    t
};

type Terms<const D: usize> = super::route::Terms<__m512d, D>;
type Stage<'a, const D: usize> = super::route::Stage<'a, __m512d, D>;

/// # Safety
/// The CPU must have AVX-512F.
#[target_feature(enable = "avx512f")]
pub unsafe fn forward<const D: usize>(clouds: &Clouds<D>, warped: &[Point<D>], from: usize, cost: &mut [f64], back: &mut [u32], scratch: &mut [f64]) {
    let coords = clouds.coords();
    let stages = clouds.stages();
    if from == 1 {
        seed(clouds, warped, cost);
    }
    if stages <= from {
        return;
    }
    let (mut keys, mut next) = scratch.split_at_mut((D + 1) * MAX_CLOUD);
    // Each stage's least cost lane by lane, kept as the stage is relaxed; a
    // stage's floor is the least lane of the stage three before (ring of 4).
    // The stages before `from` give theirs from their costs (whose padding is
    // +inf): the same least lane.
    let mut least = [_mm512_set1_pd(f64::INFINITY); 4];
    for k in from.saturating_sub(3)..from {
        let (s, n) = clouds.span(k);
        for at in (s..s + n).step_by(LANES) {
            least[k % 4] = _mm512_min_pd(least[k % 4], load(cost, at));
        }
    }
    // Stage `l`'s terms, its floor from stage `lagged` (written out here: a
    // function would not be inlined, a closure does not run with AVX-512).
    macro_rules! terms {
        ($l:expr, $lagged:expr) => {{
            let mut w = [_mm512_setzero_pd(); D];
            for d in 0..D {
                w[d] = _mm512_set1_pd(warped[$l][d]);
            }
            let floor = _mm512_reduce_min_pd(least[$lagged % 4]);
            let m = clouds.reach2($l);
            Terms { w, m: _mm512_set1_pd(grown(m, floor)), floor: _mm512_set1_pd(floor) }
        }};
    }
    // stage `from`'s keys, from the stage before's costs, as a stage's relaxation makes them
    let mut here = terms!(from, from.saturating_sub(3));
    let (ps, pn) = clouds.span(from - 1);
    for j in (0..pn).step_by(LANES) {
        let mut n = _mm512_setzero_pd();
        for d in 0..D {
            let t = _mm512_sub_pd(load(coords[d], ps + j), here.w[d]);
            store(keys, (d + 1) * MAX_CLOUD + j, t);
            n = _mm512_fmadd_pd(t, t, n);
        }
        store(keys, j, _mm512_add_pd(_mm512_add_pd(_mm512_sub_pd(load(cost, ps + j), here.floor), n), here.m));
    }
    for l in from..stages {
        let (ps, pn) = clouds.span(l - 1);
        let (cs, cn) = clouds.span(l);
        let clen = cn.div_ceil(LANES) * LANES;
        let there = if l + 1 < stages { Some(terms!(l + 1, l.saturating_sub(2))) } else { None };
        least[l % 4] = _mm512_set1_pd(f64::INFINITY);
        let mut stage = Stage { here, there, keys, next, pn, ps, cs, least: &mut least[l % 4] };
        let mut k = cs;
        while k + 2 * LANES <= cs + clen {
            relax::<D, 2>(&mut stage, &coords, k, cost, back);
            k += 2 * LANES;
        }
        if k < cs + clen {
            relax::<D, 1>(&mut stage, &coords, k, cost, back);
        }
        cost[cs + cn..cs + clen].fill(f64::INFINITY);
        let Some(there) = there else { break };
        here = there;
        std::mem::swap(&mut keys, &mut next);
    }
}

/// The least cost and best predecessor of `G` chunks of candidates from `at`,
/// and their keys for the next stage.
#[target_feature(enable = "avx512f")]
#[inline]
fn relax<const D: usize, const G: usize>(s: &mut Stage<'_, D>, coords: &[&[f64]; D], at: usize, cost: &mut [f64], back: &mut [u32]) {
    let h = s.here;
    let mut u = [[_mm512_setzero_pd(); D]; G];
    let mut a = [[_mm512_setzero_pd(); D]; G];
    for g in 0..G {
        for d in 0..D {
            u[g][d] = load(coords[d], at + g * LANES);
            a[g][d] = _mm512_mul_pd(_mm512_set1_pd(-2.0), _mm512_sub_pd(u[g][d], h.w[d]));
        }
    }
    let keep = _mm512_set1_epi64(!INDEX_MASK as i64);
    let mut best = [_mm512_set1_epi64(i64::MAX); G];
    let n = s.pn;
    let q = &s.keys[..n];
    let mut vc: [&[f64]; D] = [&[]; D];
    for d in 0..D {
        vc[d] = &s.keys[(d + 1) * MAX_CLOUD..(d + 1) * MAX_CLOUD + n];
    }
    for v in 0..n {
        let qv = _mm512_set1_pd(q[v]);
        let mut p = [_mm512_setzero_pd(); D];
        for d in 0..D {
            p[d] = _mm512_set1_pd(vc[d][v]);
        }
        // from memory: a broadcast load takes no vector port
        let index = _mm512_set1_epi64(INDEX[v]);
        for g in 0..G {
            let mut e = qv;
            for d in 0..D {
                e = _mm512_fmadd_pd(a[g][d], p[d], e);
            }
            // (bits & keep) | index
            let key = _mm512_ternarylogic_epi64::<0xEA>(_mm512_castpd_si512(e), keep, index);
            best[g] = _mm512_min_epi64(best[g], key);
        }
    }
    let mask = _mm512_set1_epi64(INDEX_MASK as i64);
    let base = _mm512_set1_epi64(s.ps as i64);
    for g in 0..G {
        let mut n = _mm512_setzero_pd();
        for d in 0..D {
            n = _mm512_fmadd_pd(a[g][d], a[g][d], n);
        }
        let n = _mm512_mul_pd(n, _mm512_set1_pd(0.25));
        let e = _mm512_castsi512_pd(_mm512_and_si512(best[g], keep));
        let c = _mm512_fmadd_pd(_mm512_set1_pd(TIE_WEIGHT), n, _mm512_add_pd(_mm512_add_pd(_mm512_sub_pd(e, h.m), n), h.floor));
        let k = at + g * LANES;
        store(cost, k, c);
        *s.least = _mm512_min_pd(*s.least, c);
        let b = _mm512_cvtepi64_epi32(_mm512_add_epi64(base, _mm512_and_si512(best[g], mask)));
        let out = &mut back[k..k + LANES];
        // SAFETY: `out` is 8 u32, the 32 bytes written.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr().cast(), b) };
        // the next stage's keys: this stage's candidates centred on its warped point
        if let Some(t) = s.there {
            let j = k - s.cs;
            let mut n = _mm512_setzero_pd();
            for d in 0..D {
                let centred = _mm512_sub_pd(u[g][d], t.w[d]);
                store(s.next, (d + 1) * MAX_CLOUD + j, centred);
                n = _mm512_fmadd_pd(centred, centred, n);
            }
            store(s.next, j, _mm512_add_pd(_mm512_add_pd(_mm512_sub_pd(c, t.floor), n), t.m));
        }
    }
}

/// Eight lanes from `s[at..at + 8]` (bounds checked).
#[target_feature(enable = "avx512f")]
#[inline]
fn load(s: &[f64], at: usize) -> __m512d {
    let s = &s[at..at + LANES];
    // SAFETY: `s` holds the 8 values read.
    unsafe { _mm512_loadu_pd(s.as_ptr()) }
}

#[target_feature(enable = "avx512f")]
#[inline]
fn store(s: &mut [f64], at: usize, v: __m512d) {
    let s = &mut s[at..at + LANES];
    // SAFETY: `s` holds the 8 values written.
    unsafe { _mm512_storeu_pd(s.as_mut_ptr(), v) }
}
