//! Task files: the new scene (start, features, forced waypoints) and the planner's settings.

use super::{check_dim, features, parse_versioned, point, points, FileError, RawFeature};
use crate::plan::{Feature, Params, PlanError, Point};

#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskFile {
    #[allow(dead_code)]
    version: u64,
    pub dim: usize,
    start: Vec<f64>,
    #[serde(default)]
    features: Vec<RawFeature>,
    #[serde(default)]
    waypoints: Vec<Vec<f64>>,
    #[serde(default)]
    params: RawParams,
}

#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawParams {
    relax_radius: Option<f64>,
    lattice: Option<f64>,
    lambda: Option<f64>,
    waypoint_tolerance: Option<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Task<const D: usize> {
    pub start: Point<D>,
    pub features: Vec<Feature<D>>,
    pub waypoints: Vec<Point<D>>,
    pub params: Params,
}

impl TaskFile {
    pub fn parse(file: &str, text: &str) -> Result<Self, FileError> {
        let raw: TaskFile = parse_versioned(file, text)?;
        check_dim(file, raw.dim)?;
        Ok(raw)
    }

    pub fn typed<const D: usize>(&self, file: &str) -> Result<Task<D>, FileError> {
        let defaults = Params::default();
        let p = &self.params;
        let params = Params {
            relax_radius: p.relax_radius.unwrap_or(defaults.relax_radius),
            lattice: p.lattice.unwrap_or(defaults.lattice),
            lambda: p.lambda.unwrap_or(defaults.lambda),
            waypoint_tolerance: p.waypoint_tolerance,
        };
        if let Err(PlanError::BadParam { name, value, want }) = params.validate() {
            return Err(FileError::new(file, format!("params.{name}"), format!("must be {want}, got {value}")));
        }
        Ok(Task {
            start: point(file, "start", &self.start)?,
            features: features(file, &self.features)?,
            waypoints: points(file, "waypoints", &self.waypoints)?,
            params,
        })
    }
}
