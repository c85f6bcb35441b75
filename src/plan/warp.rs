//! Thin-plate-spline warp through control pairs (paper eq. 2-8), with the
//! degenerate cases that a real scene produces: one pair (translation), two
//! pairs or control points that cannot fix an affine map (least-squares
//! similarity).

use nalgebra::{DMatrix, SMatrix, SVector};

use super::error::{Label, PlanError};
use super::kernel::{kernel, kernel_column};

pub type Point<const D: usize> = SVector<f64, D>;

/// One invariant control point: `from` in the template maps to `to` in the task.
#[derive(Clone, Debug, PartialEq)]
pub struct Control<const D: usize> {
    pub from: Point<D>,
    pub to: Point<D>,
    pub label: Label,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WarpKind {
    Translation,
    Similarity,
    Tps,
}

impl WarpKind {
    pub fn as_str(self) -> &'static str {
        match self {
            WarpKind::Translation => "translation",
            WarpKind::Similarity => "similarity",
            WarpKind::Tps => "tps",
        }
    }
}

/// `f(x) = offset + linear x + sum_i weights_i U(|x - centres_i|)`. The spline
/// is solved in normalised coordinates (centred, unit spread), which keeps its
/// linear system well conditioned for pixel and metre scenes alike, and then
/// written back in the scene's own units, so that the basis values of a
/// template point stay the same when a control point is added.
#[derive(Clone, Debug)]
pub struct Warp<const D: usize> {
    kind: WarpKind,
    linear: SMatrix<f64, D, D>,
    offset: Point<D>,
    centres: Vec<Point<D>>,
    weights: Vec<Point<D>>,
    bending_energy: f64,
    control_points: usize,
}

/// `U(s r) = s^KERNEL_POWER U(r)` up to terms the side conditions cancel.
const fn kernel_power(d: usize) -> i32 {
    if d == 2 {
        2
    } else {
        1
    }
}

impl<const D: usize> Warp<D> {
    /// Fits the warp through `controls` with regularisation `lambda` (0: exact).
    pub fn fit(controls: &[Control<D>], lambda: f64) -> Result<Self, PlanError> {
        const { assert!(D == 2 || D == 3, "the warp is defined in 2-D and 3-D") };
        if !(lambda.is_finite() && lambda >= 0.0) {
            return Err(PlanError::BadParam { name: "lambda", value: lambda, want: "non-negative" });
        }
        if controls.is_empty() {
            return Err(PlanError::NoControlPoints);
        }
        for c in controls {
            if !all_finite(&c.from) || !all_finite(&c.to) {
                let mut values: Vec<f64> = c.from.iter().copied().collect();
                values.extend(c.to.iter());
                return Err(PlanError::NonFinite { what: format!("control point {}", c.label), values });
            }
        }
        let unique = distinct(controls)?;
        let k = unique.len();
        if k == 1 {
            let c = unique[0];
            return Ok(Self::affine(WarpKind::Translation, SMatrix::identity(), c.to - c.from, controls.len()));
        }

        let n = k as f64;
        let mean = unique.iter().map(|c| c.from).sum::<Point<D>>() / n;
        let spread = unique.iter().map(|c| (c.from - mean).norm_squared()).sum::<f64>() / n;
        let scale = spread.sqrt();
        let scatter = unique
            .iter()
            .map(|c| {
                let x = (c.from - mean) / scale;
                x * x.transpose()
            })
            .sum::<SMatrix<f64, D, D>>()
            / n;
        let eigen = dynamic(&scatter).symmetric_eigen();
        let largest = eigen.eigenvalues.max();
        let rank = eigen.eigenvalues.iter().filter(|&&e| e > 1e-12 * largest).count();

        if rank <= 1 {
            let axis = Point::from_column_slice(eigen.eigenvectors.column(eigen.eigenvalues.imax()).as_slice());
            return Ok(Self::collinear_similarity(&unique, mean, axis, controls.len()));
        }
        if rank < D {
            return Ok(Self::similarity(&unique, controls.len()));
        }
        Self::thin_plate(&unique, mean, scale, lambda, controls.len())
    }

    fn affine(kind: WarpKind, linear: SMatrix<f64, D, D>, offset: Point<D>, control_points: usize) -> Self {
        Warp {
            kind,
            linear,
            offset,
            centres: Vec::new(),
            weights: Vec::new(),
            bending_energy: 0.0,
            control_points,
        }
    }

    /// Least-squares similarity (Umeyama) for control points that span at least a plane.
    fn similarity(pts: &[&Control<D>], count: usize) -> Self {
        let n = pts.len() as f64;
        let mx = pts.iter().map(|c| c.from).sum::<Point<D>>() / n;
        let my = pts.iter().map(|c| c.to).sum::<Point<D>>() / n;
        let sx2 = pts.iter().map(|c| (c.from - mx).norm_squared()).sum::<f64>() / n;
        let h = pts.iter().map(|c| (c.to - my) * (c.from - mx).transpose()).sum::<SMatrix<f64, D, D>>() / n;
        let Some((u, sv, v_t)) = svd(&h) else {
            return Self::affine(WarpKind::Translation, SMatrix::identity(), my - mx, count);
        };
        let mut fix = SVector::<f64, D>::repeat(1.0);
        if dynamic(&u).determinant() * dynamic(&v_t).determinant() < 0.0 {
            fix[D - 1] = -1.0;
        }
        let rotation = u * SMatrix::from_diagonal(&fix) * v_t;
        let s = sv.component_mul(&fix).sum() / sx2;
        let linear = rotation * s;
        Self::affine(WarpKind::Similarity, linear, my - linear * mx, count)
    }

    /// Least-squares similarity for control points on one line: the rotation is the
    /// smallest one that turns the line onto the targets' direction.
    fn collinear_similarity(pts: &[&Control<D>], mx: Point<D>, axis: Point<D>, count: usize) -> Self {
        let n = pts.len() as f64;
        let my = pts.iter().map(|c| c.to).sum::<Point<D>>() / n;
        let mut w = Point::<D>::zeros();
        let mut t2 = 0.0;
        for c in pts {
            let t = (c.from - mx).dot(&axis);
            w += (c.to - my) * t;
            t2 += t * t;
        }
        let len = w.norm();
        let linear = if len > 0.0 {
            minimal_rotation(&axis, &(w / len)) * (len / t2)
        } else {
            SMatrix::zeros()
        };
        Self::affine(WarpKind::Similarity, linear, my - linear * mx, count)
    }

    fn thin_plate(pts: &[&Control<D>], mean: Point<D>, scale: f64, lambda: f64, count: usize) -> Result<Self, PlanError> {
        let k = pts.len();
        let m = k + D + 1;
        let inv_scale = 1.0 / scale;
        let centres: Vec<Point<D>> = pts.iter().map(|c| (c.from - mean) * inv_scale).collect();
        let lambda_n = lambda / scale.powi(kernel_power(D));

        let mut a = DMatrix::<f64>::zeros(m, m);
        for i in 0..k {
            for j in 0..k {
                a[(i, j)] = kernel::<D>((centres[i] - centres[j]).norm_squared());
            }
            a[(i, i)] += lambda_n;
            a[(i, k)] = 1.0;
            a[(k, i)] = 1.0;
            for d in 0..D {
                a[(i, k + 1 + d)] = centres[i][d];
                a[(k + 1 + d, i)] = centres[i][d];
            }
        }
        let mut rhs = DMatrix::<f64>::zeros(m, D);
        for (i, c) in pts.iter().enumerate() {
            for d in 0..D {
                rhs[(i, d)] = c.to[d];
            }
        }
        let sol = a.clone().lu().solve(&rhs).ok_or(PlanError::Singular)?;
        if sol.iter().any(|v| !v.is_finite()) {
            return Err(PlanError::Singular);
        }
        let w_n: Vec<Point<D>> = (0..k).map(|i| Point::from_fn(|d, _| sol[(i, d)])).collect();
        let offset_n = Point::from_fn(|d, _| sol[(k, d)]);
        let linear_n = SMatrix::<f64, D, D>::from_fn(|r, c| sol[(k + 1 + c, r)]);

        let mut energy = 0.0;
        for i in 0..k {
            for j in 0..k {
                energy += a[(i, j)] * w_n[i].dot(&w_n[j]);
            }
            energy -= lambda_n * w_n[i].norm_squared();
        }

        // Back to the scene's units: U(r / s) = U(r) / s^a, plus in 2-D a term
        // -ln(s) / s^2 * sum_i w_i |x - c_i|^2 that the side conditions reduce
        // to a constant.
        let power = scale.powi(kernel_power(D));
        let weights: Vec<Point<D>> = w_n.iter().map(|w| w / power).collect();
        let linear = linear_n * inv_scale;
        let mut offset = offset_n - linear * mean;
        if D == 2 {
            let sum: Point<D> = pts.iter().zip(&w_n).map(|(c, w)| w * c.from.norm_squared()).sum();
            offset -= sum * (scale.ln() / power);
        }
        Ok(Warp {
            kind: WarpKind::Tps,
            linear,
            offset,
            centres: pts.iter().map(|c| c.from).collect(),
            weights,
            bending_energy: energy.max(0.0) / power,
            control_points: count,
        })
    }

    #[inline]
    pub fn apply(&self, x: &Point<D>) -> Point<D> {
        let mut y = self.offset + self.linear * x;
        for (c, w) in self.centres.iter().zip(&self.weights) {
            y += w * kernel::<D>((x - c).norm_squared());
        }
        y
    }

    /// Maps every point of `xs` into `out`, taking the basis values from `cache`
    /// (which must hold values for `xs` only) and adding the columns it lacks.
    pub fn apply_cached(&self, xs: &[Point<D>], cache: &mut KernelCache<D>, out: &mut Vec<Point<D>>) {
        out.clear();
        out.extend(xs.iter().map(|x| self.offset + self.linear * x));
        for (c, w) in self.centres.iter().zip(&self.weights) {
            let column = cache.column(xs, c);
            for (o, u) in out.iter_mut().zip(column) {
                *o += w * *u;
            }
        }
    }

    pub fn kind(&self) -> WarpKind {
        self.kind
    }

    /// `trace(W^T K W)` in the scene's own units; zero for affine warps.
    pub fn bending_energy(&self) -> f64 {
        self.bending_energy
    }

    /// How many control pairs the warp was asked to pass through.
    pub fn control_points(&self) -> usize {
        self.control_points
    }

    /// The linear part of the warp in the scene's units: `f(x) ~ A x + b`.
    pub fn linear_part(&self) -> SMatrix<f64, D, D> {
        self.linear
    }

    /// How far the affine part is from a rigid motion: `|log scale| + |rotation angle|`,
    /// the last tie-break between templates.
    pub fn affine_distortion(&self) -> f64 {
        let a = self.linear_part();
        let det = dynamic(&a).determinant();
        let Some((u, _, v_t)) = svd(&a).filter(|_| det > 0.0) else {
            return f64::INFINITY;
        };
        let log_scale = det.ln() / D as f64;
        let rotation = u * v_t;
        let cos = if D == 2 { rotation[(0, 0)] } else { (rotation.trace() - 1.0) / 2.0 };
        log_scale.abs() + cos.clamp(-1.0, 1.0).acos()
    }
}

/// The small D x D decompositions run on dynamic matrices: nalgebra's static ones
/// cannot be called generically over `D`.
fn dynamic<const D: usize>(m: &SMatrix<f64, D, D>) -> DMatrix<f64> {
    DMatrix::from_column_slice(D, D, m.as_slice())
}

/// `m = U diag(s) V^T`.
fn svd<const D: usize>(m: &SMatrix<f64, D, D>) -> Option<(SMatrix<f64, D, D>, SVector<f64, D>, SMatrix<f64, D, D>)> {
    let svd = dynamic(m).svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    Some((
        SMatrix::from_column_slice(u.as_slice()),
        SVector::from_column_slice(svd.singular_values.as_slice()),
        SMatrix::from_column_slice(v_t.as_slice()),
    ))
}

/// Basis values `U(|x_l - c|)` of one point set against the centres seen so far.
#[derive(Clone, Debug, Default)]
pub struct KernelCache<const D: usize> {
    centres: Vec<Point<D>>,
    columns: Vec<Vec<f64>>,
}

impl<const D: usize> KernelCache<D> {
    /// Forgets every column (the point set is about to change).
    pub fn clear(&mut self) {
        self.centres.clear();
        self.columns.clear();
    }

    fn column(&mut self, xs: &[Point<D>], centre: &Point<D>) -> &[f64] {
        let i = match self.centres.iter().position(|c| c == centre) {
            Some(i) => i,
            None => {
                let mut column = vec![0.0; xs.len()];
                kernel_column(xs, centre, &mut column);
                self.centres.push(*centre);
                self.columns.push(column);
                self.columns.len() - 1
            }
        };
        &self.columns[i]
    }
}

fn all_finite<const D: usize>(p: &Point<D>) -> bool {
    p.iter().all(|v| v.is_finite())
}

/// Control points with duplicates removed; coincident sources with different targets are an error.
fn distinct<const D: usize>(controls: &[Control<D>]) -> Result<Vec<&Control<D>>, PlanError> {
    let extent = controls
        .iter()
        .flat_map(|c| c.from.iter().chain(c.to.iter()))
        .fold(1.0f64, |m, v| m.max(v.abs()));
    let tol = 1e-9 * extent;
    let mut unique: Vec<&Control<D>> = Vec::with_capacity(controls.len());
    for c in controls {
        match unique.iter().find(|u| (u.from - c.from).norm() <= tol) {
            Some(u) if (u.to - c.to).norm() <= tol => {}
            Some(u) => {
                return Err(PlanError::Coincident {
                    a: u.label.clone(),
                    b: c.label.clone(),
                    at: c.from.iter().copied().collect(),
                    to_a: u.to.iter().copied().collect(),
                    to_b: c.to.iter().copied().collect(),
                })
            }
            None => unique.push(c),
        }
    }
    Ok(unique)
}

/// The rotation by the smallest angle that takes unit vector `a` to unit vector `b`.
fn minimal_rotation<const D: usize>(a: &Point<D>, b: &Point<D>) -> SMatrix<f64, D, D> {
    let c = a.dot(b);
    if c > -1.0 + 1e-12 {
        let k = b * a.transpose() - a * b.transpose();
        SMatrix::identity() + k + k * k / (1.0 + c)
    } else {
        let axis = a.iamin();
        let mut e = Point::<D>::zeros();
        e[axis] = 1.0;
        let e = (e - a * a[axis]).normalize();
        SMatrix::identity() - a * a.transpose() * 2.0 - e * e.transpose() * 2.0
    }
}
