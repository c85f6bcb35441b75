//! How close two paths are (paper eq. 12-13): mean squared difference and the
//! correlation coefficient R (not squared), after the shorter path has been
//! resampled by natural cubic spline to the longer one's length.

use crate::plan::Point;

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Score {
    pub msd: f64,
    /// `None` when either path has no spread (a single point): R is undefined there.
    pub r: Option<f64>,
    /// Points compared, the longer path's length.
    pub n: usize,
}

#[derive(Debug, PartialEq, thiserror::Error)]
pub enum MetricsError {
    #[error("the {0} path is empty")]
    Empty(&'static str),
    #[error("{which} path point {index} is not finite")]
    NonFinite { which: &'static str, index: usize },
    #[error("the mean squared difference overflows: the paths lie too far apart to score (of the order of 1e154 and more)")]
    Overflow,
}

/// The power of two at or above the largest coordinate of `paths` (1 for none):
/// dividing by it is exact, and keeps every sum of squares below overflow.
fn power_of_two_above<'a, const D: usize>(paths: impl Iterator<Item = &'a Point<D>>) -> f64 {
    let most = paths.flat_map(|p| p.iter().map(|v| v.abs())).fold(0.0f64, f64::max);
    if most > 0.0 {
        2f64.powi(most.log2().ceil() as i32)
    } else {
        1.0
    }
}

/// MSD and R of `candidate` against `reference`.
pub fn score<const D: usize>(reference: &[Point<D>], candidate: &[Point<D>]) -> Result<Score, MetricsError> {
    for (which, path) in [("reference", reference), ("candidate", candidate)] {
        if path.is_empty() {
            return Err(MetricsError::Empty(which));
        }
        if let Some(index) = path.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
            return Err(MetricsError::NonFinite { which, index });
        }
    }
    let n = reference.len().max(candidate.len());
    // both paths in units of one power of two, so that no square overflows (1e160 would)
    let unit = power_of_two_above(reference.iter().chain(candidate));
    let scaled = |path: &[Point<D>]| path.iter().map(|p| p / unit).collect::<Vec<_>>();
    let a = resample(&scaled(reference), n);
    let b = resample(&scaled(candidate), n);
    let msd = a.iter().zip(&b).map(|(p, q)| (p - q).norm_squared()).sum::<f64>() / n as f64 * unit * unit;
    if !msd.is_finite() {
        return Err(MetricsError::Overflow);
    }

    // R does not change with either path's scale: each centred in its own units,
    // so that one path far smaller than the other does not vanish below the smallest float
    let centred = |path: &[Point<D>]| {
        let mean = path.iter().sum::<Point<D>>() / n as f64;
        let d: Vec<Point<D>> = path.iter().map(|p| p - mean).collect();
        let own = power_of_two_above(d.iter());
        d.into_iter().map(|v| v / own).collect::<Vec<_>>()
    };
    let (da, db) = (centred(&a), centred(&b));
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for (p, q) in da.iter().zip(&db) {
        ab += p.dot(q);
        aa += p.norm_squared();
        bb += q.norm_squared();
    }
    let denom = aa.sqrt() * bb.sqrt();
    let r = (denom > 0.0).then(|| (ab / denom).clamp(-1.0, 1.0));
    Ok(Score { msd, r, n })
}

/// `path` resampled to `n` points by a natural cubic spline through its points
/// at parameters 0, 1, .., len-1. A path of `n` points comes back unchanged.
pub fn resample<const D: usize>(path: &[Point<D>], n: usize) -> Vec<Point<D>> {
    let len = path.len();
    if len == n || len < 2 {
        let fill = path.first().copied().unwrap_or_else(Point::zeros);
        return if len == n { path.to_vec() } else { vec![fill; n] };
    }
    let m = second_derivatives(path);
    let span = (len - 1) as f64;
    (0..n)
        .map(|j| {
            let t = if n > 1 { j as f64 * span / (n - 1) as f64 } else { 0.0 };
            let i = (t.floor() as usize).min(len - 2);
            let u = t - i as f64;
            let v = 1.0 - u;
            path[i] * v + path[i + 1] * u + m[i] * ((v * v * v - v) / 6.0) + m[i + 1] * ((u * u * u - u) / 6.0)
        })
        .collect()
}

/// Second derivatives of the natural spline at unit-spaced knots (Thomas algorithm on
/// `M_{i-1} + 4 M_i + M_{i+1} = 6 (y_{i-1} - 2 y_i + y_{i+1})`, `M_0 = M_last = 0`).
fn second_derivatives<const D: usize>(y: &[Point<D>]) -> Vec<Point<D>> {
    let len = y.len();
    let mut m = vec![Point::<D>::zeros(); len];
    if len < 3 {
        return m;
    }
    let inner = len - 2;
    let mut c = vec![0.0; inner];
    let mut d = vec![Point::<D>::zeros(); inner];
    for k in 0..inner {
        let rhs = (y[k] - y[k + 1] * 2.0 + y[k + 2]) * 6.0;
        let (prev_c, prev_d) = if k == 0 { (0.0, Point::zeros()) } else { (c[k - 1], d[k - 1]) };
        let pivot = 4.0 - prev_c;
        c[k] = 1.0 / pivot;
        d[k] = (rhs - prev_d) / pivot;
    }
    for k in (0..inner).rev() {
        m[k + 1] = d[k] - m[k + 2] * c[k];
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64) -> Point<2> {
        Point::<2>::new(x, y)
    }

    #[test]
    fn hand_computed_msd_and_r() {
        let a = [p(0.0, 0.0), p(1.0, 0.0), p(2.0, 0.0)];
        let shifted = [p(0.0, 1.0), p(1.0, 1.0), p(2.0, 1.0)];
        let s = score(&a, &shifted).unwrap();
        assert_eq!((s.msd, s.n), (1.0, 3));
        assert!((s.r.unwrap() - 1.0).abs() < 1e-12, "{s:?}");
        // coordinates whose squared spreads multiply past f64::MAX: R is still 1
        let far: Vec<Point<2>> = a.iter().map(|q| q * 1e100).collect();
        assert!((score(&far, &far).unwrap().r.unwrap() - 1.0).abs() < 1e-12);
        let reversed = [p(2.0, 0.0), p(1.0, 0.0), p(0.0, 0.0)];
        let s = score(&a, &reversed).unwrap();
        assert!((s.msd - 8.0 / 3.0).abs() < 1e-12);
        assert!((s.r.unwrap() + 1.0).abs() < 1e-12);
        // R is not squared: a right angle between the centred paths gives 0
        let up = [p(0.0, 0.0), p(0.0, 1.0), p(0.0, 2.0)];
        assert!(score(&a, &up).unwrap().r.unwrap().abs() < 1e-12);
        // a single point has no spread
        assert_eq!(score(&a, &[p(1.0, 1.0)]).unwrap().r, None);
    }

    #[test]
    fn huge_and_tiny_coordinates_score_as_their_shapes_do() {
        // spreads whose squares overflow, and a difference far below them
        let (wide, nudged) = ([p(1e160, 0.0), p(-1e160, 0.0)], [p(1e160, 1.0), p(-1e160, 0.0)]);
        let s = score(&wide, &nudged).unwrap();
        assert!((s.r.unwrap() - 1.0).abs() < 1e-12 && (s.msd - 0.5).abs() < 1e-12, "{s:?}");
        // one path 1e200 times the other's size, running the other way: R is -1
        let s = score(&[p(1e200, 0.0), p(-1e200, 0.0)], &[p(0.0, 0.0), p(-1.0, 0.0)]);
        assert!(matches!(s, Err(MetricsError::Overflow)), "{s:?}");
        let s = score(&[p(1e100, 0.0), p(-1e100, 0.0)], &[p(0.0, 0.0), p(-1.0, 0.0)]).unwrap();
        assert!((s.r.unwrap() - 1.0).abs() < 1e-12 && s.msd.is_finite(), "{s:?}");
        let s = score(&[p(1e-200, 0.0), p(-1e-200, 0.0)], &[p(-1e100, 0.0), p(1e100, 0.0)]).unwrap();
        assert!((s.r.unwrap() + 1.0).abs() < 1e-12, "{s:?}");
    }

    #[test]
    fn natural_spline_matches_hand_values() {
        // Through (0, 0), (1, 1), (2, 0): M1 = -3, so S(0.5) = 0.5 + (0.125 - 0.5)(-3)/6 = 0.6875.
        let path = [p(0.0, 0.0), p(1.0, 1.0), p(2.0, 0.0)];
        let r = resample(&path, 5);
        let want = [p(0.0, 0.0), p(0.5, 0.6875), p(1.0, 1.0), p(1.5, 0.6875), p(2.0, 0.0)];
        for (got, want) in r.iter().zip(&want) {
            assert!((got - want).norm() < 1e-12, "{got:?} vs {want:?}");
        }
    }

    #[test]
    fn resampling_keeps_lines_exact_and_curves_close() {
        let line: Vec<Point<2>> = (0..7).map(|i| p(i as f64 * 2.0, 3.0 - i as f64)).collect();
        let r = resample(&line, 25);
        for (j, q) in r.iter().enumerate() {
            let t = j as f64 * 6.0 / 24.0;
            assert!((q - p(t * 2.0, 3.0 - t)).norm() < 1e-12);
        }
        let sine = |t: f64| p(t, (t * 0.5).sin());
        let coarse: Vec<Point<2>> = (0..41).map(|i| sine(i as f64 * 0.25)).collect();
        let fine = resample(&coarse, 161);
        for (j, q) in fine.iter().enumerate() {
            // the natural end condition (zero curvature) costs accuracy near the ends only
            let tol = if (32..=128).contains(&j) { 1e-5 } else { 2e-3 };
            assert!((q - sine(j as f64 * 0.0625)).norm() < tol, "{j}");
        }
        assert_eq!(resample(&coarse, 41), coarse);
        assert_eq!(resample(&[p(1.0, 2.0)], 3), vec![p(1.0, 2.0); 3]);
    }

    #[test]
    fn bad_paths_are_errors() {
        assert_eq!(score::<2>(&[], &[p(0.0, 0.0)]), Err(MetricsError::Empty("reference")));
        assert_eq!(score(&[p(0.0, 0.0)], &[p(0.0, f64::NAN)]), Err(MetricsError::NonFinite { which: "candidate", index: 0 }));
    }
}
