//! Marker tracks: the stamped points of one camera, handed from the tracking
//! loop to whoever cuts demonstrations out of them through a lock-free ring;
//! short gaps filled by cubic interpolation, longer ones reported; smoothing by
//! Gaussian radial basis functions as in the paper.

use nalgebra::Point2;
use ringbuf::traits::{Consumer, Producer, Split};
use ringbuf::{HeapCons, HeapProd, HeapRb};

/// One frame's observation of a marker.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stamped {
    /// Capture time, nanoseconds.
    pub stamp_ns: u64,
    /// `None`: not seen in this frame.
    pub point: Option<Point2<f64>>,
}

/// The writing end, for the tracking loop: never blocks; a full ring drops the
/// new sample and counts it.
pub struct TrackWriter {
    prod: HeapProd<Stamped>,
    pub dropped: u64,
}

/// The reading end.
pub struct TrackReader {
    cons: HeapCons<Stamped>,
}

/// A single-producer, single-consumer ring of `capacity` samples.
pub fn track_ring(capacity: usize) -> (TrackWriter, TrackReader) {
    let (prod, cons) = HeapRb::new(capacity.max(1)).split();
    (TrackWriter { prod, dropped: 0 }, TrackReader { cons })
}

impl TrackWriter {
    pub fn push(&mut self, s: Stamped) {
        if self.prod.try_push(s).is_err() {
            self.dropped += 1;
        }
    }
}

impl TrackReader {
    /// Moves everything written so far onto `out`.
    pub fn drain_into(&mut self, out: &mut Vec<Stamped>) {
        out.extend(self.cons.pop_iter());
    }
}

/// Frames `[from, to)` where the marker was not seen, too many to fill in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Gap {
    pub from: usize,
    pub to: usize,
}

/// Fills runs of at most `max_gap` unseen frames by cubic Hermite interpolation
/// in time between the points on either side (tangents from their neighbours),
/// and reports longer runs, and unseen frames at either end, as gaps.
pub fn fill_gaps(samples: &[Stamped], max_gap: usize) -> (Vec<Option<Point2<f64>>>, Vec<Gap>) {
    let mut out: Vec<Option<Point2<f64>>> = samples.iter().map(|s| s.point).collect();
    let mut gaps = Vec::new();
    let mut i = 0;
    while i < samples.len() {
        if samples[i].point.is_some() {
            i += 1;
            continue;
        }
        let from = i;
        while i < samples.len() && samples[i].point.is_none() {
            i += 1;
        }
        let to = i;
        if from == 0 || to == samples.len() || to - from > max_gap {
            gaps.push(Gap { from, to });
            continue;
        }
        // Time from the stamps where they increase across the gap and its
        // neighbours; where a camera repeated or reordered stamps, from the frame
        // index, so that no interval is zero or negative.
        let (lo, hi) = (from.saturating_sub(3), (to + 2).min(samples.len() - 1));
        let increasing = (lo..hi).all(|k| samples[k + 1].stamp_ns > samples[k].stamp_ns);
        let t = |k: usize| if increasing { samples[k].stamp_ns as f64 * 1e-9 } else { k as f64 };
        let p = |k: usize| samples[k].point;
        let (a, b) = (from - 1, to);
        let (Some(pa), Some(pb)) = (p(a), p(b)) else { continue };
        // tangents from the seen frames on each side (second order where two are
        // seen, first order where one is, else the chord across the gap)
        let chord = (pb - pa) / (t(b) - t(a));
        let seen = |k: Option<usize>| k.filter(|&k| k < samples.len()).and_then(|k| p(k).map(|q| (k, q)));
        let tangent = |at: usize, q: Point2<f64>, one: Option<usize>, two: Option<usize>| match (seen(one), seen(two)) {
            (Some((k1, q1)), Some((k2, q2))) => {
                // the derivative at `at` of the parabola through the three points
                let (h1, h2) = (t(k1) - t(at), t(k2) - t(at));
                ((q1 - q) * (h2 / (h1 * (h2 - h1))) - (q2 - q) * (h1 / (h2 * (h2 - h1)))) * 1.0
            }
            (Some((k1, q1)), None) => (q1 - q) / (t(k1) - t(at)),
            _ => chord,
        };
        let ta = tangent(a, pa, a.checked_sub(1), a.checked_sub(2));
        let tb = tangent(b, pb, Some(b + 1), Some(b + 2));
        let h = t(b) - t(a);
        for (k, slot) in out.iter_mut().enumerate().take(to).skip(from) {
            let s = (t(k) - t(a)) / h;
            let (h00, h10, h01, h11) = (2.0 * s.powi(3) - 3.0 * s * s + 1.0, s.powi(3) - 2.0 * s * s + s, -2.0 * s.powi(3) + 3.0 * s * s, s.powi(3) - s * s);
            *slot = Some(Point2::from(pa.coords * h00 + ta * (h10 * h) + pb.coords * h01 + tb * (h11 * h)));
        }
    }
    (out, gaps)
}

/// The paper's smoothing parameter.
pub const SMOOTHING: f64 = 0.5;
/// The kernel's default width, in frames: wide enough that a clean arc moves by
/// under a quarter pixel, narrow enough to halve frame-to-frame jitter (see the tests).
pub const WIDTH_FRAMES: f64 = 5.0;

/// Gaussian RBF smoothing of a path over its frame index: each coordinate is
/// fitted by `x(i) = Σ w_j exp(-((i - j) / width)²) + q(i)`, `q` a quadratic in
/// time, with `w` orthogonal to the quadratics and `smoothing` added to the
/// kernel's diagonal (the paper's smoothing parameter, 0.5). The quadratic carries
/// the movement's broad shape, so smoothing damps jitter from frame to frame
/// without flattening the arc. `width` is the kernel's width in frames. The kernel
/// is cut where it falls below 1e-16, so the system is banded: O(n · band²).
/// The path is extended past both ends by its point reflection (which keeps the
/// end points and the speed there), so that the ends are not pulled in.
pub fn smooth(path: &[Point2<f64>], smoothing: f64, width: f64) -> Option<Vec<Point2<f64>>> {
    let n = path.len();
    if n < 4 || !(smoothing > 0.0 && smoothing.is_finite() && width > 0.0 && width.is_finite()) || path.iter().any(|p| !p.x.is_finite() || !p.y.is_finite()) {
        return None;
    }
    let pad = ((width * 3.0).ceil() as usize).min(n - 1);
    let (first, last) = (path[0], path[n - 1]);
    let extended: Vec<Point2<f64>> = (1..=pad)
        .rev()
        .map(|k| Point2::from(2.0 * first.coords - path[k].coords))
        .chain(path.iter().copied())
        .chain((1..=pad).map(|k| Point2::from(2.0 * last.coords - path[n - 1 - k].coords)))
        .collect();
    let smoothed = fit_rbf(&extended, smoothing, width)?;
    Some(smoothed[pad..pad + n].to_vec())
}

fn fit_rbf(path: &[Point2<f64>], smoothing: f64, width: f64) -> Option<Vec<Point2<f64>>> {
    let n = path.len();
    let band = ((width * 36.8f64.sqrt()).ceil() as usize).min(n - 1); // exp(-36.8) ≈ 1e-16
    let phi = |d: usize| (-(d as f64 / width).powi(2)).exp();
    let b = BandedCholesky::new(n, band, |k| phi(k) + if k == 0 { smoothing } else { 0.0 })?;
    // The quadratics in time scaled to [0, 1], as the columns of P.
    let s = |i: usize| i as f64 / (n - 1) as f64;
    let basis = [|_: f64| 1.0, |t: f64| t, |t: f64| t * t];
    let p = nalgebra::DMatrix::from_fn(n, 3, |i, c| basis[c](s(i)));
    // Schur complement: a = (PᵀB⁻¹P)⁻¹ PᵀB⁻¹x, w = B⁻¹(x - P a).
    let mut binv_p = nalgebra::DMatrix::zeros(n, 3);
    for c in 0..3 {
        binv_p.set_column(c, &nalgebra::DVector::from_vec(b.solve(p.column(c).iter().copied().collect())));
    }
    let m_inv = (p.transpose() * &binv_p).try_inverse()?;
    let fit = |x: Vec<f64>| -> Vec<f64> {
        let x = nalgebra::DVector::from_vec(x);
        let a = &m_inv * (binv_p.transpose() * &x);
        let q = &p * a;
        let w = b.solve((&x - &q).iter().copied().collect());
        (0..n).map(|i| (i.saturating_sub(band)..=(i + band).min(n - 1)).map(|j| w[j] * phi(i.abs_diff(j))).sum::<f64>() + q[i]).collect()
    };
    let (xs, ys) = (fit(path.iter().map(|p| p.x).collect()), fit(path.iter().map(|p| p.y).collect()));
    Some(xs.into_iter().zip(ys).map(|(x, y)| Point2::new(x, y)).collect())
}

/// The Cholesky factor of a symmetric positive definite band matrix.
struct BandedCholesky {
    /// `l[i][k]` is row i, column i - k.
    l: Vec<Vec<f64>>,
    band: usize,
}

impl BandedCholesky {
    /// Factors the Toeplitz band matrix whose diagonal `k` below the main one is `entry(k)`.
    fn new(n: usize, band: usize, entry: impl Fn(usize) -> f64) -> Option<Self> {
        let mut l: Vec<Vec<f64>> = (0..n).map(|i| (0..=band).map(|k| if k <= i { entry(k) } else { 0.0 }).collect()).collect();
        for i in 0..n {
            for k in (0..=band.min(i)).rev() {
                let j = i - k;
                let mut s = l[i][k];
                for m in 1..=band.min(j).min(band - k) {
                    s -= l[i][k + m] * l[j][m];
                }
                if k == 0 {
                    if s <= 0.0 {
                        return None;
                    }
                    l[i][0] = s.sqrt();
                } else {
                    l[i][k] = s / l[j][0];
                }
            }
        }
        Some(BandedCholesky { l, band })
    }

    fn solve(&self, mut y: Vec<f64>) -> Vec<f64> {
        let (n, l, band) = (y.len(), &self.l, self.band);
        for i in 0..n {
            let s: f64 = (1..=band.min(i)).map(|k| l[i][k] * y[i - k]).sum();
            y[i] = (y[i] - s) / l[i][0];
        }
        for i in (0..n).rev() {
            let s: f64 = (1..=band.min(n - 1 - i)).map(|k| l[i + k][k] * y[i + k]).sum();
            y[i] = (y[i] - s) / l[i][0];
        }
        y
    }
}
