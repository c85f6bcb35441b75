//! The thin-plate-spline radial basis `U`, and its evaluation for a whole path
//! at once: `r^2 log r` in 2-D (taken as `r^2 ln(r^2) / 2`), `r` in 3-D.
//!
//! The 2-D basis spends its time in the logarithm, so the path version uses a
//! branch-free logarithm (the fdlibm reduction and polynomial, within 1 ulp)
//! that the compiler can run in SIMD lanes.

use multiversion::multiversion;

use super::warp::Point;

/// `U` of a squared distance.
#[inline(always)]
pub fn kernel<const D: usize>(r2: f64) -> f64 {
    if D == 2 {
        if r2 > 0.0 {
            0.5 * r2 * r2.ln()
        } else {
            0.0
        }
    } else {
        r2.sqrt()
    }
}

/// `out[l] = U(|points[l] - centre|)` for every point.
#[multiversion(targets("x86_64+avx512f+avx512vl+avx512dq", "x86_64+avx2+fma"))]
pub fn kernel_column<const D: usize>(points: &[Point<D>], centre: &Point<D>, out: &mut [f64]) {
    for (o, p) in out.iter_mut().zip(points) {
        let mut r2 = 0.0;
        for d in 0..D {
            let t = p[d] - centre[d];
            r2 += t * t;
        }
        *o = if D == 2 {
            // Below the smallest normal the basis is 0 to every digit it has.
            let v = 0.5 * r2 * ln(r2);
            if r2 >= f64::MIN_POSITIVE {
                v
            } else {
                0.0
            }
        } else {
            r2.sqrt()
        };
    }
}

/// Natural logarithm of a positive normal `x`, branch-free (fdlibm's `e_log.c`).
#[inline(always)]
#[allow(clippy::excessive_precision)] // fdlibm's coefficients, digit for digit
pub fn ln(x: f64) -> f64 {
    const LG1: f64 = 6.666666666666735130e-01;
    const LG2: f64 = 3.999999999940941908e-01;
    const LG3: f64 = 2.857142874366239149e-01;
    const LG4: f64 = 2.222219843214978396e-01;
    const LG5: f64 = 1.818357216161805012e-01;
    const LG6: f64 = 1.531383769920937332e-01;
    const LG7: f64 = 1.479819860511658591e-01;
    const LN2_HI: f64 = 6.93147180369123816490e-01;
    const LN2_LO: f64 = 1.90821492927058770002e-10;
    const TWO52: f64 = 4503599627370496.0;

    let bits = x.to_bits();
    // The exponent as a float without an integer conversion: 2^52 + e, minus 2^52.
    let mut k = f64::from_bits((bits >> 52) | 0x4330_0000_0000_0000) - (TWO52 + 1023.0);
    let mut m = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
    let big = m > std::f64::consts::SQRT_2;
    m = if big { m * 0.5 } else { m };
    k = if big { k + 1.0 } else { k };
    let f = m - 1.0;
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (LG2 + w * (LG4 + w * LG6));
    let t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)));
    let r = t2 + t1;
    let hfsq = 0.5 * f * f;
    k * LN2_HI - ((hfsq - (s * (hfsq + r) + k * LN2_LO)) - f)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    #[test]
    fn ln_is_within_one_ulp_of_std() {
        let mut x = f64::MIN_POSITIVE;
        let mut worst = 0;
        while x < 1e300 {
            for t in [1.0, 1.0 + 1e-12, 1.3, std::f64::consts::SQRT_2, std::f64::consts::SQRT_2 + 1e-15, 1.5, 1.99999] {
                let v = x * t;
                if v.is_finite() {
                    worst = worst.max(ulps(ln(v), v.ln()));
                }
            }
            x *= 1.7;
        }
        assert!(worst <= 1, "worst error {worst} ulp");
        assert_eq!(ln(1.0), 0.0);
    }

    #[test]
    fn column_matches_scalar_kernel() {
        let pts: Vec<Point<2>> = (0..37).map(|i| Point::<2>::new(i as f64 * 0.731 - 9.0, (i * i) as f64 * 0.05)).collect();
        let c = pts[5];
        let mut out = vec![0.0; pts.len()];
        kernel_column(&pts, &c, &mut out);
        for (p, o) in pts.iter().zip(&out) {
            let want = kernel::<2>((p - c).norm_squared());
            assert!((o - want).abs() <= 1e-15 * want.abs().max(1.0), "{o} vs {want}");
        }
        assert_eq!(out[5], 0.0);
    }
}
