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
    /// How ill-posed the control points make a thin-plate spline (see [`CONDITION_LIMIT`]).
    condition: f64,
}

/// Past this condition a thin-plate spline through the control points would have
/// huge weights (a wild warp): the least-squares similarity is used instead. The
/// condition is the larger of the control points' spread ratio (the largest over
/// the smallest variance of their scatter) and the square of their spread over
/// their closest pair's distance: 1e6 is axes 1000:1, or two points a thousandth
/// of the scene apart.
pub const CONDITION_LIMIT: f64 = 1e6;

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

        if rank < D {
            let fallback = if rank <= 1 {
                let axis = Point::from_column_slice(eigen.eigenvectors.column(eigen.eigenvalues.imax()).as_slice());
                Self::collinear_similarity(&unique, mean, axis, controls.len())
            } else {
                Self::similarity(&unique, controls.len())
            };
            // on a line (in 3-D, in a plane) no spline is defined: the condition is
            // infinite, unless the similarity passes through every point anyway
            // (two points, or a scene that is a similar copy of the demonstration's)
            let tol = coincidence_tolerance(controls.iter().flat_map(|c| [&c.from, &c.to])) * 1e3;
            let exact = unique.iter().all(|c| (fallback.apply(&c.from) - c.to).norm() <= tol);
            return Ok(Warp { condition: if exact { 1.0 } else { f64::INFINITY }, ..fallback });
        }
        let condition = condition(&eigen.eigenvalues, &unique, scale);
        if condition > CONDITION_LIMIT {
            return Ok(Warp { condition, ..Self::similarity(&unique, controls.len()) });
        }
        Ok(Warp { condition, ..Self::thin_plate(&unique, mean, scale, lambda, controls.len())? })
    }

    fn affine(kind: WarpKind, linear: SMatrix<f64, D, D>, offset: Point<D>, control_points: usize) -> Self {
        Warp { kind, linear, offset, centres: Vec::new(), weights: Vec::new(), bending_energy: 0.0, control_points, condition: 1.0 }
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
        let linear = if len > 0.0 { minimal_rotation(&axis, &(w / len)) * (len / t2) } else { SMatrix::zeros() };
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
            condition: 1.0,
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

    /// The control points' condition (1 at best); over [`CONDITION_LIMIT`] the warp
    /// is the least-squares similarity, which does not pass through them.
    pub fn condition(&self) -> f64 {
        self.condition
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
    Some((SMatrix::from_column_slice(u.as_slice()), SVector::from_column_slice(svd.singular_values.as_slice()), SMatrix::from_column_slice(v_t.as_slice())))
}

/// Basis values `U(|x_l - c|)` of one point set against the centres seen so far.
#[derive(Clone, Debug, Default)]
pub struct KernelCache<const D: usize> {
    centres: Vec<Point<D>>,
    /// The columns of `centres`, in order; those past them are kept for the next.
    columns: Vec<Vec<f64>>,
}

impl<const D: usize> KernelCache<D> {
    /// Forgets every column (the point set is about to change); their memory is kept.
    pub fn clear(&mut self) {
        self.centres.clear();
    }

    fn column(&mut self, xs: &[Point<D>], centre: &Point<D>) -> &[f64] {
        let i = match self.centres.iter().position(|c| c == centre) {
            Some(i) => i,
            None => {
                let i = self.centres.len();
                if i == self.columns.len() {
                    self.columns.push(Vec::new());
                }
                // every value is written: grown, never cleared
                let column = &mut self.columns[i];
                column.resize(xs.len(), 0.0);
                kernel_column(xs, centre, column);
                self.centres.push(*centre);
                i
            }
        };
        &self.columns[i]
    }
}

fn all_finite<const D: usize>(p: &Point<D>) -> bool {
    p.iter().all(|v| v.is_finite())
}

/// Two control sources closer than this share of the scene's largest coordinate are one point.
pub(crate) const COINCIDENCE: f64 = 1e-9;

/// How close two control sources of a scene of `points` may come before they are
/// one point: [`COINCIDENCE`] of its largest coordinate, or of 1 if that is less.
pub(crate) fn coincidence_tolerance<'a, const D: usize>(points: impl IntoIterator<Item = &'a Point<D>>) -> f64 {
    COINCIDENCE * points.into_iter().flat_map(|p| p.iter()).fold(1.0f64, |m, v| m.max(v.abs()))
}

/// Control points with duplicates removed; coincident sources with different targets are an error.
/// The condition of distinct control points whose normalised scatter has
/// `eigenvalues` and whose spread is `scale` (see [`CONDITION_LIMIT`]).
fn condition<const D: usize>(eigenvalues: &nalgebra::DVector<f64>, pts: &[&Control<D>], scale: f64) -> f64 {
    let spread = eigenvalues.max() / eigenvalues.min().max(f64::MIN_POSITIVE);
    let mut closest = f64::INFINITY;
    for (i, a) in pts.iter().enumerate() {
        for b in &pts[i + 1..] {
            closest = closest.min((a.from - b.from).norm_squared());
        }
    }
    spread.max(scale * scale / closest.max(f64::MIN_POSITIVE))
}

fn distinct<const D: usize>(controls: &[Control<D>]) -> Result<Vec<&Control<D>>, PlanError> {
    // each side by its own scale: a target far out does not make the sources one point
    let tol = coincidence_tolerance(controls.iter().map(|c| &c.from));
    let tol_to = coincidence_tolerance(controls.iter().map(|c| &c.to));
    let mut unique: Vec<&Control<D>> = Vec::with_capacity(controls.len());
    for c in controls {
        match unique.iter().find(|u| (u.from - c.from).norm() <= tol) {
            Some(u) if (u.to - c.to).norm() <= tol_to => {}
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

#[cfg(test)]
mod tests {
    use super::*;

    fn ctl<const D: usize>(from: [f64; D], to: [f64; D], i: usize) -> Control<D> {
        Control { from: Point::from(from), to: Point::from(to), label: Label::Feature(format!("f{i}")) }
    }

    fn close<const D: usize>(a: &Point<D>, b: &Point<D>, tol: f64) -> bool {
        (a - b).norm() <= tol
    }

    #[test]
    fn interpolates_every_control_point_in_2d_and_3d() {
        let c2 = [
            ([10.0, 20.0], [12.0, 25.0]),
            ([200.0, 30.0], [190.0, 41.0]),
            ([120.0, 180.0], [140.0, 170.0]),
            ([60.0, 90.0], [66.0, 99.0]),
            ([250.0, 200.0], [230.0, 215.0]),
        ];
        let controls: Vec<Control<2>> = c2.iter().enumerate().map(|(i, (a, b))| ctl(*a, *b, i)).collect();
        let w = Warp::fit(&controls, 0.0).unwrap();
        assert_eq!(w.kind(), WarpKind::Tps);
        assert!(w.bending_energy() > 0.0);
        for c in &controls {
            assert!(close(&w.apply(&c.from), &c.to, 1e-9), "{:?} -> {:?}", c.from, w.apply(&c.from));
        }
        let c3 = [
            ([0.1, 0.2, 0.5], [0.12, 0.2, 0.55]),
            ([0.3, 0.0, 0.6], [0.31, 0.02, 0.6]),
            ([0.0, 0.3, 0.4], [0.0, 0.33, 0.41]),
            ([0.2, 0.2, 0.2], [0.2, 0.25, 0.22]),
            ([0.4, 0.4, 0.45], [0.42, 0.41, 0.44]),
        ];
        let controls: Vec<Control<3>> = c3.iter().enumerate().map(|(i, (a, b))| ctl(*a, *b, i)).collect();
        let w = Warp::fit(&controls, 0.0).unwrap();
        assert_eq!(w.kind(), WarpKind::Tps);
        for c in &controls {
            assert!(close(&w.apply(&c.from), &c.to, 1e-12));
        }
    }

    #[test]
    fn cached_columns_agree_with_direct_evaluation() {
        let controls: Vec<Control<2>> =
            [([10.0, 20.0], [12.0, 25.0]), ([200.0, 30.0], [190.0, 41.0]), ([120.0, 180.0], [140.0, 170.0]), ([60.0, 90.0], [66.0, 99.0])]
                .iter()
                .enumerate()
                .map(|(i, (a, b))| ctl(*a, *b, i))
                .collect();
        let w = Warp::fit(&controls, 0.5).unwrap();
        let xs: Vec<Point<2>> = (0..50).map(|i| Point::<2>::new(i as f64 * 5.0, 300.0 - i as f64 * 3.0)).collect();
        let mut cache = KernelCache::default();
        let mut out = Vec::new();
        w.apply_cached(&xs, &mut cache, &mut out);
        for (x, y) in xs.iter().zip(&out) {
            assert!(close(&w.apply(x), y, 1e-9));
        }
    }

    #[test]
    fn reproduces_an_affine_map_with_no_bending() {
        let map = |p: [f64; 2]| [1.1 * p[0] - 0.3 * p[1] + 7.0, 0.2 * p[0] + 0.9 * p[1] - 3.0];
        let froms = [[0.0, 0.0], [100.0, 0.0], [0.0, 80.0], [60.0, 50.0], [30.0, 90.0]];
        let controls: Vec<Control<2>> = froms.iter().enumerate().map(|(i, f)| ctl(*f, map(*f), i)).collect();
        let w = Warp::fit(&controls, 0.0).unwrap();
        assert!(w.bending_energy() < 1e-12, "{}", w.bending_energy());
        let x = [47.0, 13.0];
        assert!(close(&w.apply(&Point::from(x)), &Point::from(map(x)), 1e-9));
    }

    #[test]
    fn one_pair_is_a_translation() {
        let w = Warp::fit(&[ctl([1.0, 2.0], [4.0, 6.0], 0)], 0.0).unwrap();
        assert_eq!(w.kind(), WarpKind::Translation);
        assert!(close(&w.apply(&Point::<2>::new(10.0, 10.0)), &Point::<2>::new(13.0, 14.0), 1e-12));
    }

    #[test]
    fn two_pairs_are_a_similarity_through_both() {
        let controls = [ctl([0.0, 0.0], [10.0, 10.0], 0), ctl([10.0, 0.0], [10.0, 30.0], 1)];
        let w = Warp::fit(&controls, 0.0).unwrap();
        assert_eq!(w.kind(), WarpKind::Similarity);
        for c in &controls {
            assert!(close(&w.apply(&c.from), &c.to, 1e-9));
        }
        // rotation by +90 degrees and scale 2: (0, 5) -> (0, 0) - ... = (0, 10) rotated
        assert!(close(&w.apply(&Point::<2>::new(0.0, 5.0)), &Point::<2>::new(0.0, 10.0), 1e-9));
        let controls3 = [ctl([0.0, 0.0, 0.0], [1.0, 1.0, 1.0], 0), ctl([0.0, 0.0, 1.0], [1.0, 3.0, 1.0], 1)];
        let w3 = Warp::fit(&controls3, 0.0).unwrap();
        for c in &controls3 {
            assert!(close(&w3.apply(&c.from), &c.to, 1e-9));
        }
    }

    #[test]
    fn collinear_and_coplanar_controls_give_the_least_squares_similarity() {
        let controls = [ctl([0.0, 0.0], [1.0, 0.0], 0), ctl([1.0, 0.0], [2.0, 0.0], 1), ctl([2.0, 0.0], [3.0, 0.5], 2)];
        let w = Warp::fit(&controls, 0.0).unwrap();
        assert_eq!(w.kind(), WarpKind::Similarity);
        assert_eq!(w.bending_energy(), 0.0);
        let square = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]];
        let controls3: Vec<Control<3>> = square.iter().enumerate().map(|(i, p)| ctl(*p, [p[1] * 2.0, p[0] * 2.0, 5.0], i)).collect();
        let w3 = Warp::fit(&controls3, 0.0).unwrap();
        assert_eq!(w3.kind(), WarpKind::Similarity);
        // a reflection is not a similarity: the fit keeps det > 0
        assert!(dynamic(&w3.linear_part()).determinant() > 0.0);
    }

    #[test]
    fn coincident_controls_with_different_targets_are_named() {
        let controls = [
            Control { from: Point::<2>::new(1.0, 1.0), to: Point::<2>::new(0.0, 0.0), label: Label::Start },
            Control { from: Point::<2>::new(1.0, 1.0), to: Point::<2>::new(5.0, 0.0), label: Label::Feature("cup".into()) },
        ];
        let err = Warp::fit(&controls, 0.0).unwrap_err();
        assert!(matches!(&err, PlanError::Coincident { a: Label::Start, b: Label::Feature(n), .. } if n == "cup"), "{err}");
        assert!(err.to_string().contains("start") && err.to_string().contains("\"cup\""));
        // the same pair twice is not a conflict
        let same = [controls[0].clone(), Control { label: Label::Waypoint(0), ..controls[0].clone() }];
        assert_eq!(Warp::fit(&same, 0.0).unwrap().kind(), WarpKind::Translation);
    }

    #[test]
    fn non_finite_input_is_named() {
        let controls = [ctl([0.0, 0.0], [1.0, 1.0], 0), ctl([f64::NAN, 0.0], [1.0, 1.0], 1)];
        let err = Warp::fit(&controls, 0.0).unwrap_err();
        assert!(err.to_string().contains("feature \"f1\""), "{err}");
        let inf = [ctl([0.0, 0.0], [f64::INFINITY, 1.0], 0)];
        assert!(matches!(Warp::fit(&inf, 0.0), Err(PlanError::NonFinite { .. })));
        assert!(matches!(Warp::fit(&controls[..1], -1.0), Err(PlanError::BadParam { name: "lambda", .. })));
        assert!(matches!(Warp::fit(&[] as &[Control<2>], 0.0), Err(PlanError::NoControlPoints)));
    }

    #[test]
    fn affine_distortion_of_a_rigid_motion_is_its_angle() {
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        let rot = |p: [f64; 2]| [c * p[0] - s * p[1] + 5.0, s * p[0] + c * p[1]];
        let froms = [[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [7.0, 3.0]];
        let controls: Vec<Control<2>> = froms.iter().enumerate().map(|(i, f)| ctl(*f, rot(*f), i)).collect();
        let w = Warp::fit(&controls, 0.0).unwrap();
        assert!((w.affine_distortion() - 0.3).abs() < 1e-9, "{}", w.affine_distortion());
    }
}
