//! Task files: the new scene (start, features, forced waypoints) and the planner's settings.

use super::{check_dim, features, parse_versioned, point, points, units, FileError, Kind, RawFeature};
use crate::plan::{Feature, Obstacle, Params, PlanError, Point, Units};

#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskFile {
    #[allow(dead_code)]
    version: u64,
    pub dim: usize,
    #[serde(default)]
    units: Option<String>,
    #[serde(default)]
    pub frame: Option<String>,
    start: Vec<f64>,
    #[serde(default)]
    features: Vec<RawFeature>,
    #[serde(default)]
    waypoints: Vec<Vec<f64>>,
    #[serde(default)]
    obstacles: Vec<RawObstacle>,
    #[serde(default)]
    params: RawParams,
}

/// A disc or sphere (`radius`), or a box (`half` its sides, turned by
/// `rotation_deg`), that the path keeps clear of by `margin`.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObstacle {
    center: Vec<f64>,
    #[serde(default)]
    radius: Option<f64>,
    #[serde(default)]
    half: Option<Vec<f64>>,
    #[serde(default)]
    rotation_deg: Vec<f64>,
    #[serde(default)]
    margin: f64,
}

impl RawObstacle {
    fn typed<const D: usize>(&self, file: &str, i: usize) -> Result<Obstacle<D>, FileError> {
        let field = |f: &str| format!("obstacles[{i}].{f}");
        let centre = point(file, field("center"), &self.center)?;
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err(FileError::new(file, field("margin"), format!("must be 0 or more, got {}", self.margin)));
        }
        match (self.radius, &self.half) {
            (Some(r), None) if r.is_finite() && r > 0.0 => Ok(Obstacle::ball(centre, r, self.margin)),
            (Some(r), None) => Err(FileError::new(file, field("radius"), format!("must be a positive number, got {r}"))),
            (None, Some(half)) => {
                let half: Point<D> = point(file, field("half"), half)?;
                if half.iter().any(|h| *h <= 0.0) {
                    return Err(FileError::new(file, field("half"), "half sides must be positive"));
                }
                Ok(Obstacle::cuboid(centre, half, rotation::<D>(file, &field("rotation_deg"), &self.rotation_deg)?, self.margin))
            }
            (Some(_), Some(_)) => Err(FileError::new(file, format!("obstacles[{i}]"), "give a radius (a disc or sphere) or half (a box), not both")),
            (None, None) => Err(FileError::new(file, format!("obstacles[{i}]"), "give a radius (a disc or sphere) or half (a box)")),
        }
    }
}

/// A box's turn: none, an angle in 2-D, or roll, pitch and yaw in 3-D (degrees, about x, y, z).
fn rotation<const D: usize>(file: &str, field: &str, deg: &[f64]) -> Result<nalgebra::SMatrix<f64, D, D>, FileError> {
    if deg.iter().any(|d| !d.is_finite()) {
        return Err(FileError::new(file, field, "angles must be finite"));
    }
    let m: nalgebra::DMatrix<f64> = match (D, deg.len()) {
        (_, 0) => nalgebra::DMatrix::identity(D, D),
        (2, 1) => nalgebra::DMatrix::from_column_slice(2, 2, nalgebra::Rotation2::new(deg[0].to_radians()).matrix().as_slice()),
        (3, 3) => {
            let r = nalgebra::Rotation3::from_euler_angles(deg[0].to_radians(), deg[1].to_radians(), deg[2].to_radians());
            nalgebra::DMatrix::from_column_slice(3, 3, r.matrix().as_slice())
        }
        (d, n) => {
            return Err(FileError::new(file, field, format!("{n} angles: a {d}-D box turns by {}", if d == 2 { "one angle" } else { "roll, pitch and yaw" })))
        }
    };
    Ok(nalgebra::SMatrix::<f64, D, D>::from_fn(|r, c| m[(r, c)]))
}

/// Planner settings as a file or a command line gives them: each may be absent.
#[derive(Debug, Clone, Copy, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawParams {
    pub relax_radius: Option<f64>,
    pub lattice: Option<f64>,
    pub lambda: Option<f64>,
    pub waypoint_tolerance: Option<f64>,
}

impl RawParams {
    /// These settings where given, `under` where not.
    pub fn over(self, under: Params) -> Params {
        Params {
            relax_radius: self.relax_radius.unwrap_or(under.relax_radius),
            lattice: self.lattice.unwrap_or(under.lattice),
            lambda: self.lambda.unwrap_or(under.lambda),
            waypoint_tolerance: self.waypoint_tolerance.or(under.waypoint_tolerance),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Task<const D: usize> {
    pub start: Point<D>,
    pub features: Vec<Feature<D>>,
    pub waypoints: Vec<Point<D>>,
    pub obstacles: Vec<Obstacle<D>>,
    pub params: Params,
    pub units: Units,
}

/// The most forced waypoints and obstacles a task may give: each may add control
/// points to the warp (an obstacle up to 16).
pub const MAX_WAYPOINTS: usize = 500;
pub const MAX_OBSTACLES: usize = 256;

impl TaskFile {
    pub fn parse(file: &str, text: &str) -> Result<Self, FileError> {
        let raw: TaskFile = parse_versioned(file, text, Some(Kind::Task))?;
        check_dim(file, raw.dim)?;
        units(file, raw.dim, raw.units.as_deref())?;
        Ok(raw)
    }

    /// The units the task gives, if it gives them.
    pub fn declared_units(&self) -> Option<&str> {
        self.units.as_deref()
    }

    /// The task for planning in `units`: the defaults of those units, under the
    /// task's `params`, under `overrides` (the command line's).
    pub fn typed<const D: usize>(&self, file: &str, units: Units, overrides: RawParams) -> Result<Task<D>, FileError> {
        let params = overrides.over(self.params.over(Params::defaults(units)));
        if let Err(PlanError::BadParam { name, value, want }) = params.validate() {
            return Err(FileError::new(file, format!("params.{name}"), format!("must be {want}, got {value}")));
        }
        super::at_most(file, "waypoints", &self.waypoints, MAX_WAYPOINTS)?;
        super::at_most(file, "obstacles", &self.obstacles, MAX_OBSTACLES)?;
        Ok(Task {
            start: point(file, "start", &self.start)?,
            features: features(file, &self.features)?,
            waypoints: points(file, "waypoints", &self.waypoints)?,
            obstacles: self.obstacles.iter().enumerate().map(|(i, o)| o.typed(file, i)).collect::<Result<_, _>>()?,
            params,
            units,
        })
    }
}
