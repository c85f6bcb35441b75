//! A board seen by one camera: its four corner markers give the homography from
//! the board's plane to the image (in undistorted coordinates, where a plane maps
//! by a homography; lens distortion is put back for the pixels), and through it
//! the named scene points of its grid: the corners of its nine cells, which a
//! template and a task share by name.
//!
//! Board coordinates run from -0.5 to 0.5 along each side, the first corner at
//! (-0.5, -0.5); the corners come in the order (-,-), (+,-), (+,+), (-,+), and
//! the cells row by row from the first corner, 0 to 8, as the fake camera draws them.

use nalgebra::{Matrix3, Point2, SMatrix, Vector2, Vector3};

use super::calib::Intrinsics;
use crate::plan::{Feature, Point};

const CORNERS: [(f64, f64); 4] = [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)];

/// The homography of one board in one camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoardView {
    /// Board coordinates (u, v, 1) to undistorted normalised image coordinates.
    h: Matrix3<f64>,
}

/// The homography through four point pairs, by DLT (the caller has checked that
/// no three are on a line); `None` when it comes out singular.
fn homography(from: &[(f64, f64); 4], to: &[Vector2<f64>; 4]) -> Option<Matrix3<f64>> {
    let mut a = SMatrix::<f64, 8, 9>::zeros();
    for (i, ((x, y), p)) in from.iter().zip(to).enumerate() {
        let (u, v) = (p.x, p.y);
        a.set_row(2 * i, &SMatrix::<f64, 1, 9>::from_row_slice(&[-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u]));
        a.set_row(2 * i + 1, &SMatrix::<f64, 1, 9>::from_row_slice(&[0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]));
    }
    // the null vector: the eigenvector of AᵀA with the least eigenvalue
    let eig = (a.transpose() * a).symmetric_eigen();
    let (k, _) = eig.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let h = eig.eigenvectors.column(k);
    let m = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    (m.determinant().abs() > 1e-15 && m.iter().all(|v| v.is_finite())).then_some(m)
}

impl BoardView {
    /// From the four corner markers' pixels (as the tracker gives them) and the
    /// camera's calibration.
    pub fn from_corners(corners: &[Point2<f64>; 4], lens: &Intrinsics) -> Option<Self> {
        let mut to = [Vector2::zeros(); 4];
        for (t, c) in to.iter_mut().zip(corners) {
            *t = lens.undistort(*c)?;
        }
        // three on a line (or two in one place): no homography of a board
        let scale = (0..4).flat_map(|i| (0..4).map(move |j| (i, j))).map(|(i, j)| (to[i] - to[j]).norm_squared()).fold(0.0, f64::max);
        for i in 0..4 {
            let (a, b, c) = (to[i], to[(i + 1) % 4], to[(i + 2) % 4]);
            if (b - a).perp(&(c - a)).abs() <= 1e-6 * scale || scale == 0.0 {
                return None;
            }
        }
        Some(BoardView { h: homography(&CORNERS, &to)? })
    }

    /// The pixel where board point (u, v) is seen, lens distortion put back.
    pub fn pixel(&self, u: f64, v: f64, lens: &Intrinsics) -> Option<Point2<f64>> {
        let p = self.h * Vector3::new(u, v, 1.0);
        if p.z.abs() < 1e-12 {
            return None;
        }
        let q = lens.project(&nalgebra::Point3::new(p.x / p.z, p.y / p.z, 1.0));
        (q.x.is_finite() && q.y.is_finite()).then_some(q)
    }

    /// The grid's 16 corners, named `{prefix}{i}{j}` (i along u, j along v, 0 to 3)
    /// as scene features.
    pub fn grid(&self, prefix: &str, lens: &Intrinsics) -> Vec<Feature<2>> {
        let mut out = Vec::with_capacity(16);
        for j in 0..4 {
            for i in 0..4 {
                let (u, v) = (i as f64 / 3.0 - 0.5, j as f64 / 3.0 - 0.5);
                if let Some(p) = self.pixel(u, v, lens) {
                    out.push(Feature { name: format!("{prefix}{i}{j}"), pos: Point::<2>::new(p.x, p.y) });
                }
            }
        }
        out
    }

    /// The four corners of cell `k` (0 to 8), named `c0`..`c3` from its (-,-) corner
    /// round, as the features of a template taught in one cell.
    pub fn cell(&self, k: usize, lens: &Intrinsics) -> Option<Vec<Feature<2>>> {
        if k > 8 {
            return None;
        }
        let (i, j) = ((k % 3) as f64, (k / 3) as f64);
        let (u0, v0) = (i / 3.0 - 0.5, j / 3.0 - 0.5);
        let third = 1.0 / 3.0;
        [(u0, v0), (u0 + third, v0), (u0 + third, v0 + third), (u0, v0 + third)]
            .iter()
            .enumerate()
            .map(|(n, (u, v))| self.pixel(*u, *v, lens).map(|p| Feature { name: format!("c{n}"), pos: Point::<2>::new(p.x, p.y) }))
            .collect()
    }

    /// The cell's own frame: a 4 x 4 lattice in cell units around cell `k`, its
    /// corners and the lattice points one cell beyond them (on the board's plane,
    /// also past its edge), named `k{a}{b}` (a along u, b along v, 0 to 3; cell
    /// `k`'s corners are `k11`, `k21`, `k22`, `k12`). A mark taught in one cell
    /// keeps its shape in another when the warp is pinned over this lattice, not
    /// only at four corners that a far start point can bend between.
    pub fn cell_frame(&self, k: usize, lens: &Intrinsics) -> Option<Vec<Feature<2>>> {
        if k > 8 {
            return None;
        }
        let (u0, v0) = ((k % 3) as f64 / 3.0 - 0.5, (k / 3) as f64 / 3.0 - 0.5);
        let mut out = Vec::with_capacity(16);
        for b in 0..4 {
            for a in 0..4 {
                let p = self.pixel(u0 + (a as f64 - 1.0) / 3.0, v0 + (b as f64 - 1.0) / 3.0, lens)?;
                out.push(Feature { name: format!("k{a}{b}"), pos: Point::<2>::new(p.x, p.y) });
            }
        }
        Some(out)
    }
}
