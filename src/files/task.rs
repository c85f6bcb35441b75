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

/// A disc (2-D) or sphere (3-D) the path keeps clear of by `margin`.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObstacle {
    center: Vec<f64>,
    radius: f64,
    #[serde(default)]
    margin: f64,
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
        Ok(Task {
            start: point(file, "start", &self.start)?,
            features: features(file, &self.features)?,
            waypoints: points(file, "waypoints", &self.waypoints)?,
            obstacles: self
                .obstacles
                .iter()
                .enumerate()
                .map(|(i, o)| {
                    let centre = point(file, format!("obstacles[{i}].center"), &o.center)?;
                    if !(o.radius.is_finite() && o.radius > 0.0) {
                        return Err(FileError::new(file, format!("obstacles[{i}].radius"), format!("must be a positive number, got {}", o.radius)));
                    }
                    if !(o.margin.is_finite() && o.margin >= 0.0) {
                        return Err(FileError::new(file, format!("obstacles[{i}].margin"), format!("must be 0 or more, got {}", o.margin)));
                    }
                    Ok(Obstacle { centre, radius: o.radius, margin: o.margin })
                })
                .collect::<Result<_, _>>()?,
            params,
            units,
        })
    }
}
