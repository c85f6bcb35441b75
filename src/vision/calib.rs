//! Camera calibration in the iCub's formats, and what it is for: undistorting
//! image points and triangulating matched pairs to 3-D.
//!
//! Intrinsics come from the `[CAMERA_CALIBRATION_LEFT]` / `[CAMERA_CALIBRATION_RIGHT]`
//! groups of an `icubEyes.ini`-style file (`w h fx fy cx cy k1 k2 p1 p2`, OpenCV's
//! radial-tangential model). The extrinsics are the `HN` of `[STEREO_DISPARITY]` as
//! icub-main's stereoCalib writes it: the 4x4 row-major `[R | T]` of
//! `cv::stereoCalibrate` with the left images first, so that a point `X` in the
//! left camera's frame is `R X + T` in the right camera's, in the board's units
//! (metres on the iCub).

use nalgebra::{Matrix3, Matrix4, Point2, Point3, Vector2, Vector3, Vector4};

#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CalibError {
    #[error("[{group}]: no such group")]
    NoGroup { group: String },
    #[error("[{group}] {key}: missing")]
    Missing { group: String, key: &'static str },
    #[error("[{group}] {key}: {value:?} is not a finite number")]
    NotANumber { group: String, key: String, value: String },
    #[error("[{group}] {key}: {detail}")]
    Bad { group: String, key: &'static str, detail: String },
    #[error("calibrated for {calibrated:?} images, these are {actual:?}")]
    Size { calibrated: (u32, u32), actual: (u32, u32) },
}

/// One group of a YARP configuration file: `key value...` lines, `//` comments.
fn group<'a>(text: &'a str, name: &str) -> Result<Vec<(&'a str, &'a str)>, CalibError> {
    let (mut inside, mut found) = (false, false);
    let mut lines = Vec::new();
    for line in text.lines() {
        let line = line.split("//").next().unwrap_or("").trim();
        if let Some(g) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            inside = g.trim() == name;
            found |= inside;
        } else if inside && !line.is_empty() {
            let (key, value) = line.split_once(char::is_whitespace).unwrap_or((line, ""));
            lines.push((key, value.trim()));
        }
    }
    if !found {
        return Err(CalibError::NoGroup { group: name.to_string() });
    }
    Ok(lines)
}

fn number(group: &str, key: &str, value: &str) -> Result<f64, CalibError> {
    value.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| CalibError::NotANumber {
        group: group.to_string(),
        key: key.to_string(),
        value: value.to_string(),
    })
}

fn field(lines: &[(&str, &str)], group: &str, key: &'static str) -> Result<Option<f64>, CalibError> {
    lines.iter().find(|(k, _)| *k == key).map(|(_, v)| number(group, key, v)).transpose()
}

/// One camera: pinhole plus OpenCV's k1 k2 p1 p2 distortion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    /// The image size it was calibrated at, when the file says.
    pub size: Option<(u32, u32)>,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
}

impl Intrinsics {
    /// Reads group `name` (`CAMERA_CALIBRATION_LEFT`, say) of a configuration file.
    pub fn from_ini(text: &str, name: &str) -> Result<Self, CalibError> {
        let lines = group(text, name)?;
        let need = |key: &'static str| field(&lines, name, key)?.ok_or(CalibError::Missing { group: name.to_string(), key });
        let or_zero = |key: &'static str| field(&lines, name, key).map(|v| v.unwrap_or(0.0));
        let size = match (field(&lines, name, "w")?, field(&lines, name, "h")?) {
            (Some(w), Some(h)) if w >= 1.0 && h >= 1.0 && w.fract() == 0.0 && h.fract() == 0.0 => Some((w as u32, h as u32)),
            (None, None) => None,
            (w, h) => return Err(CalibError::Bad { group: name.to_string(), key: "w", detail: format!("image size {w:?} x {h:?}") }),
        };
        let c = Intrinsics {
            size,
            fx: need("fx")?,
            fy: need("fy")?,
            cx: need("cx")?,
            cy: need("cy")?,
            k1: or_zero("k1")?,
            k2: or_zero("k2")?,
            p1: or_zero("p1")?,
            p2: or_zero("p2")?,
        };
        for (key, f) in [("fx", c.fx), ("fy", c.fy)] {
            if f <= 0.0 {
                return Err(CalibError::Bad { group: name.to_string(), key, detail: format!("focal length {f} is not positive") });
            }
        }
        Ok(c)
    }

    /// An error unless frames of `width` x `height` are what this camera was calibrated at.
    pub fn check_size(&self, width: u32, height: u32) -> Result<(), CalibError> {
        match self.size {
            Some(s) if s != (width, height) => Err(CalibError::Size { calibrated: s, actual: (width, height) }),
            _ => Ok(()),
        }
    }

    /// Normalised, undistorted coordinates to distorted ones.
    pub fn distort(&self, u: Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (u.x, u.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
        Vector2::new(x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x), y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y)
    }

    /// Where a point in the camera's frame lands on the image (with distortion).
    pub fn project(&self, p: &Point3<f64>) -> Point2<f64> {
        let d = self.distort(Vector2::new(p.x / p.z, p.y / p.z));
        Point2::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy)
    }

    /// The normalised, undistorted coordinates of an image point: Newton's method
    /// on the distortion model from the distorted point, to 1e-12 (far below 0.01 px).
    /// `None` if it does not converge (a point far outside the calibrated view).
    pub fn undistort(&self, pixel: Point2<f64>) -> Option<Vector2<f64>> {
        let d = Vector2::new((pixel.x - self.cx) / self.fx, (pixel.y - self.cy) / self.fy);
        let mut u = d;
        for _ in 0..50 {
            let f = self.distort(u) - d;
            if f.norm() < 1e-12 {
                return Some(u);
            }
            // the Jacobian of `distort` at u
            let (x, y) = (u.x, u.y);
            let r2 = x * x + y * y;
            let radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
            let dr = 2.0 * self.k1 + 4.0 * self.k2 * r2; // d radial / d(r2) times 2
            let j = nalgebra::Matrix2::new(
                radial + x * dr * x + 2.0 * self.p1 * y + 6.0 * self.p2 * x,
                x * dr * y + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
                y * dr * x + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
                radial + y * dr * y + 6.0 * self.p1 * y + 2.0 * self.p2 * x,
            );
            u -= j.try_inverse()? * f;
            if !u.iter().all(|v| v.is_finite()) {
                return None;
            }
        }
        None
    }
}

/// Two calibrated cameras and where the right one is seen from the left.
#[derive(Clone, Debug, PartialEq)]
pub struct Stereo {
    pub left: Intrinsics,
    pub right: Intrinsics,
    /// Left camera frame to right camera frame: `X_r = r X_l + t`.
    pub r: Matrix3<f64>,
    pub t: Vector3<f64>,
}

/// One triangulated point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangulated {
    /// In the left camera's frame.
    pub point: Point3<f64>,
    /// The larger of the two cameras' reprojection errors, in pixels.
    pub reprojection_px: f64,
}

impl Stereo {
    /// Both cameras and `[STEREO_DISPARITY] HN` from one `icubEyes.ini`-style file.
    pub fn from_ini(text: &str) -> Result<Self, CalibError> {
        let left = Intrinsics::from_ini(text, "CAMERA_CALIBRATION_LEFT")?;
        let right = Intrinsics::from_ini(text, "CAMERA_CALIBRATION_RIGHT")?;
        let g = "STEREO_DISPARITY";
        let h = Matrix4::from_row_slice(&hn(text, g)?);
        let r: Matrix3<f64> = h.fixed_view::<3, 3>(0, 0).into();
        let t: Vector3<f64> = h.fixed_view::<3, 1>(0, 3).into();
        let off_rigid = (r.transpose() * r - Matrix3::identity()).abs().max();
        if off_rigid > 1e-3 || r.determinant() < 0.0 || h.fixed_view::<1, 4>(3, 0) != Vector4::new(0.0, 0.0, 0.0, 1.0).transpose() {
            return Err(CalibError::Bad { group: g.to_string(), key: "HN", detail: format!("not a rigid transform (|RᵀR - I| = {off_rigid:.2e})") });
        }
        Ok(Stereo { left, right, r, t })
    }

    /// The point seen at `left` and `right` (pixels, as the cameras give them):
    /// linear triangulation of the undistorted rays. `None` when a point will not
    /// undistort or the rays are parallel.
    pub fn triangulate(&self, left: Point2<f64>, right: Point2<f64>) -> Option<Triangulated> {
        let (ul, ur) = (self.left.undistort(left)?, self.right.undistort(right)?);
        // rows of P_l = [I | 0] and P_r = [R | t] for the DLT system A X = 0
        let pl = nalgebra::Matrix3x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0);
        let mut pr = nalgebra::Matrix3x4::zeros();
        pr.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.r);
        pr.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.t);
        let mut a = Matrix4::zeros();
        a.set_row(0, &(ul.x * pl.row(2) - pl.row(0)));
        a.set_row(1, &(ul.y * pl.row(2) - pl.row(1)));
        a.set_row(2, &(ur.x * pr.row(2) - pr.row(0)));
        a.set_row(3, &(ur.y * pr.row(2) - pr.row(1)));
        let svd = a.svd(false, true);
        let v_t = svd.v_t?;
        let (i, _) = svd.singular_values.argmin();
        let x = v_t.row(i);
        if x[3].abs() < 1e-12 {
            return None;
        }
        let point = Point3::new(x[0] / x[3], x[1] / x[3], x[2] / x[3]);
        let in_right = Point3::from(self.r * point.coords + self.t);
        if point.z <= 0.0 || in_right.z <= 0.0 {
            return None;
        }
        let e = (self.left.project(&point) - left).norm().max((self.right.project(&in_right) - right).norm());
        Some(Triangulated { point, reprojection_px: e })
    }
}

/// Why a stereo path did not triangulate.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PathError {
    #[error("the left path has {left} points, the right {right}: they pair index by index")]
    Lengths { left: usize, right: usize },
    #[error("point {index} does not triangulate (behind the cameras, or rays that do not meet)")]
    NoPoint { index: usize },
    #[error("point {index} reprojects {error_px:.2} px off, over the limit of {limit_px} px: the two image paths disagree there")]
    Disagree { index: usize, error_px: f64, limit_px: f64 },
}

impl Stereo {
    /// The paper's stereo step: two image-space paths of the same length (pixels as
    /// the cameras give them) triangulated index by index into the root frame. A
    /// pair whose rays miss each other by more than `limit_px` of reprojection is
    /// refused with its index, never passed on.
    pub fn triangulate_path(&self, root: &RootFromCamera, left: &[Point2<f64>], right: &[Point2<f64>], limit_px: f64) -> Result<Vec<Point3<f64>>, PathError> {
        if left.len() != right.len() {
            return Err(PathError::Lengths { left: left.len(), right: right.len() });
        }
        left.iter()
            .zip(right)
            .enumerate()
            .map(|(index, (l, r))| {
                let t = self.triangulate(*l, *r).ok_or(PathError::NoPoint { index })?;
                if t.reprojection_px.is_nan() || t.reprojection_px > limit_px {
                    return Err(PathError::Disagree { index, error_px: t.reprojection_px, limit_px });
                }
                Ok(root.apply(&t.point))
            })
            .collect()
    }
}

impl Stereo {
    /// Where a point of the root frame is seen in the left and the right image;
    /// `None` when it is behind either camera.
    pub fn project_root(&self, root: &RootFromCamera, p: &Point3<f64>) -> Option<(Point2<f64>, Point2<f64>)> {
        let in_left = root.to_camera(p);
        let in_right = Point3::from(self.r * in_left.coords + self.t);
        if in_left.z <= 1e-6 || in_right.z <= 1e-6 {
            return None;
        }
        Some((self.left.project(&in_left), self.right.project(&in_right)))
    }
}

/// The `HN (16 numbers)` of group `g`: a 4x4 matrix, row-major.
fn hn(text: &str, g: &str) -> Result<Vec<f64>, CalibError> {
    let lines = group(text, g)?;
    let hn = lines.iter().find(|(k, _)| *k == "HN").ok_or(CalibError::Missing { group: g.to_string(), key: "HN" })?.1;
    let inner = hn.trim().strip_prefix('(').and_then(|s| s.strip_suffix(')')).ok_or_else(|| CalibError::Bad {
        group: g.to_string(),
        key: "HN",
        detail: "expected a list of 16 numbers in parentheses".into(),
    })?;
    let values: Vec<f64> = inner.split_whitespace().map(|v| number(g, "HN", v)).collect::<Result<_, _>>()?;
    if values.len() != 16 {
        return Err(CalibError::Bad { group: g.to_string(), key: "HN", detail: format!("{} numbers, a 4x4 matrix has 16", values.len()) });
    }
    Ok(values)
}

/// A rigid transform from a camera's frame to the robot's root frame, as configured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RootFromCamera {
    pub r: Matrix3<f64>,
    pub t: Vector3<f64>,
}

impl RootFromCamera {
    /// From 16 row-major numbers (`[CAMERA_TO_ROOT] HN`); refuses what is not a
    /// rotation and a translation. The rotation may be off by as much as the
    /// stereo one (`|RᵀR - I|` up to 1e-3, what a matrix written by hand to a few
    /// digits comes to), not more.
    pub fn from_row_major(values: &[f64]) -> Result<Self, CalibError> {
        let bad = |detail: String| CalibError::Bad { group: "CAMERA_TO_ROOT".into(), key: "HN", detail };
        if values.len() != 16 || !values.iter().all(|v| v.is_finite()) {
            return Err(bad(format!("{} values, need 16 finite numbers", values.len())));
        }
        let h = Matrix4::from_row_slice(values);
        let r: Matrix3<f64> = h.fixed_view::<3, 3>(0, 0).into();
        let off_rigid = (r.transpose() * r - Matrix3::identity()).abs().max();
        if off_rigid > 1e-3 || r.determinant() < 0.0 {
            return Err(bad(format!("the rotation part is not a rotation (|RᵀR - I| = {off_rigid:.2e}, at most 1e-3)")));
        }
        if h.fixed_view::<1, 4>(3, 0) != Vector4::new(0.0, 0.0, 0.0, 1.0).transpose() {
            return Err(bad("the last row is not 0 0 0 1".into()));
        }
        Ok(RootFromCamera { r, t: h.fixed_view::<3, 1>(0, 3).into() })
    }

    /// `[CAMERA_TO_ROOT] HN (16 numbers)`, as `mimic-fake-camera --write-calibration` writes it.
    pub fn from_ini(text: &str) -> Result<Self, CalibError> {
        Self::from_row_major(&hn(text, "CAMERA_TO_ROOT")?)
    }

    pub fn apply(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.r * p.coords + self.t)
    }

    /// The inverse: a root-frame point in the camera's frame.
    pub fn to_camera(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.r.transpose() * (p.coords - self.t))
    }
}
