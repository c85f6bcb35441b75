//! The route's forward pass (`route::forward`) written out in AVX2 lanes, for
//! the CPUs without AVX-512 (most desktop ones): the same pass as
//! `route_avx512`, whose notes hold here, on vectors of four lanes, so that a
//! cloud's chunk of eight is two of them. AVX2 has no 64-bit integer minimum,
//! but a key is a non-negative float, which orders as its bits: a float
//! minimum takes the same key.

#![allow(clippy::needless_range_loop)] // coordinates index several arrays together

use std::arch::x86_64::*;

use super::cloud::{Clouds, LANES, MAX_CLOUD};
use super::route::{grown, seed, INDEX_MASK, TIE_WEIGHT};
use super::warp::Point;

/// Lanes a vector.
const W: usize = 4;
/// Vectors relaxed together: a cloud's chunk.
const G: usize = LANES / W;

/// Every candidate index as the float with those bits, to broadcast from.
static INDEX: [f64; MAX_CLOUD] = {
    let mut t = [0.0; MAX_CLOUD];
    let mut i = 0;
    while i < MAX_CLOUD {
        t[i] = f64::from_bits(i as u64);
        i += 1;
    }
    t
};

type Terms<const D: usize> = super::route::Terms<__m256d, D>;
type Stage<'a, const D: usize> = super::route::Stage<'a, __m256d, D>;

/// # Safety
/// The CPU must have AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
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
    // as in `route_avx512`: the stages before `from` give their least lanes from their costs
    let mut least = [_mm256_set1_pd(f64::INFINITY); 4];
    for k in from.saturating_sub(3)..from {
        let (s, n) = clouds.span(k);
        for at in (s..s + n.div_ceil(LANES) * LANES).step_by(W) {
            least[k % 4] = _mm256_min_pd(least[k % 4], load(cost, at));
        }
    }
    macro_rules! terms {
        ($l:expr, $lagged:expr) => {{
            let mut w = [_mm256_setzero_pd(); D];
            for d in 0..D {
                w[d] = _mm256_set1_pd(warped[$l][d]);
            }
            let floor = least_of(least[$lagged % 4]);
            let m = clouds.reach2($l);
            Terms { w, m: _mm256_set1_pd(grown(m, floor)), floor: _mm256_set1_pd(floor) }
        }};
    }
    // stage `from`'s keys, from the stage before's costs
    let mut here = terms!(from, from.saturating_sub(3));
    let (ps, pn) = clouds.span(from - 1);
    for j in (0..pn.div_ceil(LANES) * LANES).step_by(W) {
        let mut n = _mm256_setzero_pd();
        for d in 0..D {
            let t = _mm256_sub_pd(load(coords[d], ps + j), here.w[d]);
            store(keys, (d + 1) * MAX_CLOUD + j, t);
            n = _mm256_fmadd_pd(t, t, n);
        }
        store(keys, j, _mm256_add_pd(_mm256_add_pd(_mm256_sub_pd(load(cost, ps + j), here.floor), n), here.m));
    }
    for l in from..stages {
        let (ps, pn) = clouds.span(l - 1);
        let (cs, cn) = clouds.span(l);
        let end = cs + cn.div_ceil(LANES) * LANES;
        let there = if l + 1 < stages { Some(terms!(l + 1, l.saturating_sub(2))) } else { None };
        least[l % 4] = _mm256_set1_pd(f64::INFINITY);
        let mut stage = Stage { here, there, keys, next, pn, ps, cs, least: &mut least[l % 4] };
        // a chunk (two vectors) at a time: four were no faster in 2-D, and in 3-D
        // their factors and minima would not fit in the sixteen registers; a last
        // chunk of four candidates or fewer, one vector (its other lanes are padding)
        for k in (cs..end).step_by(LANES) {
            if cs + cn - k <= W {
                relax::<D, 1>(&mut stage, &coords, k, cost, back);
            } else {
                relax::<D, G>(&mut stage, &coords, k, cost, back);
            }
        }
        cost[cs + cn..end].fill(f64::INFINITY);
        let Some(there) = there else { break };
        here = there;
        std::mem::swap(&mut keys, &mut next);
    }
}

/// The least cost and best predecessor of the `V` vectors of candidates at
/// `at`, and their keys for the next stage.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn relax<const D: usize, const V: usize>(s: &mut Stage<'_, D>, coords: &[&[f64]; D], at: usize, cost: &mut [f64], back: &mut [u32]) {
    let h = s.here;
    let mut a = [[_mm256_setzero_pd(); D]; V];
    for g in 0..V {
        for d in 0..D {
            a[g][d] = _mm256_mul_pd(_mm256_set1_pd(-2.0), _mm256_sub_pd(load(coords[d], at + g * W), h.w[d]));
        }
    }
    let keep = _mm256_castsi256_pd(_mm256_set1_epi64x(!INDEX_MASK as i64));
    let mut best = [_mm256_set1_pd(f64::INFINITY); V];
    let n = s.pn;
    let q = &s.keys[..n];
    let mut vc: [&[f64]; D] = [&[]; D];
    for d in 0..D {
        vc[d] = &s.keys[(d + 1) * MAX_CLOUD..(d + 1) * MAX_CLOUD + n];
    }
    for v in 0..n {
        let qv = _mm256_broadcast_sd(&q[v]);
        let mut p = [_mm256_setzero_pd(); D];
        for d in 0..D {
            p[d] = _mm256_broadcast_sd(&vc[d][v]);
        }
        let index = _mm256_broadcast_sd(&INDEX[v]);
        for g in 0..V {
            let mut e = qv;
            for d in 0..D {
                e = _mm256_fmadd_pd(a[g][d], p[d], e);
            }
            let key = _mm256_or_pd(_mm256_and_pd(e, keep), index);
            best[g] = _mm256_min_pd(best[g], key);
        }
    }
    let mask = _mm256_set1_epi64x(INDEX_MASK as i64);
    let base = _mm256_set1_epi64x(s.ps as i64);
    let low = _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6);
    for g in 0..V {
        let mut n = _mm256_setzero_pd();
        for d in 0..D {
            n = _mm256_fmadd_pd(a[g][d], a[g][d], n);
        }
        let n = _mm256_mul_pd(n, _mm256_set1_pd(0.25));
        let e = _mm256_and_pd(best[g], keep);
        let c = _mm256_fmadd_pd(_mm256_set1_pd(TIE_WEIGHT), n, _mm256_add_pd(_mm256_add_pd(_mm256_sub_pd(e, h.m), n), h.floor));
        let k = at + g * W;
        store(cost, k, c);
        *s.least = _mm256_min_pd(*s.least, c);
        let b = _mm256_add_epi64(base, _mm256_and_si256(_mm256_castpd_si256(best[g]), mask));
        let b = _mm256_castsi256_si128(_mm256_permutevar8x32_epi32(b, low));
        let out = &mut back[k..k + W];
        // SAFETY: `out` is 4 u32, the 16 bytes written.
        unsafe { _mm_storeu_si128(out.as_mut_ptr().cast(), b) };
        if let Some(t) = s.there {
            let j = k - s.cs;
            let mut n = _mm256_setzero_pd();
            for d in 0..D {
                let centred = _mm256_sub_pd(load(coords[d], k), t.w[d]);
                store(s.next, (d + 1) * MAX_CLOUD + j, centred);
                n = _mm256_fmadd_pd(centred, centred, n);
            }
            store(s.next, j, _mm256_add_pd(_mm256_add_pd(_mm256_sub_pd(c, t.floor), n), t.m));
        }
    }
}

/// The least of four lanes.
#[target_feature(enable = "avx2")]
#[inline]
fn least_of(v: __m256d) -> f64 {
    let m = _mm_min_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd::<1>(v));
    _mm_cvtsd_f64(_mm_min_sd(m, _mm_unpackhi_pd(m, m)))
}

/// Four lanes from `s[at..at + 4]` (bounds checked).
#[target_feature(enable = "avx2")]
#[inline]
fn load(s: &[f64], at: usize) -> __m256d {
    let s = &s[at..at + W];
    // SAFETY: `s` holds the 4 values read.
    unsafe { _mm256_loadu_pd(s.as_ptr()) }
}

#[target_feature(enable = "avx2")]
#[inline]
fn store(s: &mut [f64], at: usize, v: __m256d) {
    let s = &mut s[at..at + W];
    // SAFETY: `s` holds the 4 values written.
    unsafe { _mm256_storeu_pd(s.as_mut_ptr(), v) }
}
