//! Template files: a demonstrated path, its units, frame and timing, and the
//! scene's features at its start.

use super::{check_dim, features, parse_versioned, points, units, FileError, Kind, RawFeature};
use crate::plan::{Feature, Point, Units};

#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TemplateFile {
    #[allow(dead_code)]
    version: u64,
    pub name: String,
    pub dim: usize,
    #[serde(default)]
    units: Option<String>,
    #[serde(default)]
    frame: Option<String>,
    #[serde(default)]
    dt: Option<f64>,
    #[serde(default)]
    t: Option<Vec<f64>>,
    path: Vec<Vec<f64>>,
    #[serde(default)]
    features: Vec<RawFeature>,
    /// What experiment of a set the demonstration belongs to (`mimic eval`).
    #[serde(default)]
    experiment: Option<String>,
    /// Forced waypoints of the demonstration's scene, for when it serves as a task (`mimic eval`).
    #[serde(default)]
    waypoints: Vec<Vec<f64>>,
}

/// When each point of a path was demonstrated, so that it can be replayed at the
/// demonstrated pace.
/// The longest a template's movement may take, seconds (a day).
pub const MAX_DURATION: f64 = 86_400.0;

#[derive(Debug, Clone, PartialEq)]
pub enum Timing {
    /// Not known.
    None,
    /// A fixed interval, seconds.
    Dt(f64),
    /// Each point's time, seconds from the first (which is 0), increasing.
    T(Vec<f64>),
}

impl Timing {
    /// The `dt` or `t` field of a file, or nothing.
    pub fn json_field(&self) -> Option<(&'static str, serde_json::Value)> {
        match self {
            Timing::None => None,
            Timing::Dt(dt) => Some(("dt", serde_json::Value::from(*dt))),
            Timing::T(t) => Some(("t", serde_json::Value::from(t.clone()))),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Template<const D: usize> {
    pub name: String,
    pub units: Units,
    /// The frame the coordinates are in (`root`, `left`, ...), when the file says.
    pub frame: Option<String>,
    pub timing: Timing,
    /// The demonstrated path; its first point is the template's start.
    pub path: Vec<Point<D>>,
    pub features: Vec<Feature<D>>,
}

impl TemplateFile {
    /// Parses and checks everything that does not depend on the dimension.
    pub fn parse(file: &str, text: &str) -> Result<Self, FileError> {
        let raw: TemplateFile = parse_versioned(file, text, Some(Kind::Template))?;
        check_dim(file, raw.dim)?;
        units(file, raw.dim, raw.units.as_deref())?;
        if raw.path.is_empty() {
            return Err(FileError::new(file, "path", "empty path: a template needs at least its start point"));
        }
        raw.timing(file)?;
        Ok(raw)
    }

    /// The frame the template says it is in.
    pub fn frame(&self) -> Option<&str> {
        self.frame.as_deref()
    }

    /// The experiment the demonstration belongs to, if the file says.
    pub fn experiment(&self) -> Option<&str> {
        self.experiment.as_deref()
    }

    /// The forced waypoints of the demonstration's scene.
    pub fn waypoints<const D: usize>(&self, file: &str) -> Result<Vec<Point<D>>, FileError> {
        points(file, "waypoints", &self.waypoints)
    }

    /// The units the template gives, if it gives them.
    pub fn declared_units(&self) -> Option<&str> {
        self.units.as_deref()
    }

    fn timing(&self, file: &str) -> Result<Timing, FileError> {
        match (self.dt, &self.t) {
            (Some(_), Some(_)) => Err(FileError::new(file, "t", "give dt or t, not both")),
            // the last point's time too must be a number a clock holds (a day at most)
            (Some(dt), None) if dt > 0.0 && dt * self.path.len().saturating_sub(1) as f64 <= MAX_DURATION => Ok(Timing::Dt(dt)),
            (Some(dt), None) => Err(FileError::new(
                file,
                "dt",
                format!("must be a positive number of seconds that puts the last of {} points within {MAX_DURATION} s, got {dt:e}", self.path.len()),
            )),
            (None, Some(t)) => {
                if t.len() != self.path.len() {
                    return Err(FileError::new(file, "t", format!("{} times for {} path points", t.len(), self.path.len())));
                }
                if t.first().is_some_and(|&t0| t0 != 0.0) {
                    return Err(FileError::new(file, "t[0]", format!("{:e}: times are seconds from the first point, which is at 0", t[0])));
                }
                if let Some(i) = t.iter().position(|&v| v > MAX_DURATION) {
                    return Err(FileError::new(file, format!("t[{i}]"), format!("{:e} s is past a day ({MAX_DURATION} s)", t[i])));
                }
                if let Some(i) = (1..t.len()).find(|&i| t[i] <= t[i - 1] || !t[i].is_finite()) {
                    return Err(FileError::new(file, format!("t[{i}]"), format!("{} does not come after {}: times must increase", t[i], t[i - 1])));
                }
                Ok(Timing::T(t.clone()))
            }
            (None, None) => Ok(Timing::None),
        }
    }

    pub fn typed<const D: usize>(&self, file: &str) -> Result<Template<D>, FileError> {
        Ok(Template {
            name: self.name.clone(),
            units: units(file, self.dim, self.units.as_deref())?,
            frame: self.frame.clone(),
            timing: self.timing(file)?,
            path: points(file, "path", &self.path)?,
            features: features(file, &self.features)?,
        })
    }
}

impl<const D: usize> Template<D> {
    /// The template file of version 1, one path point a line; reads back with
    /// [`TemplateFile::parse`].
    pub fn to_json(&self) -> String {
        let point = |p: &Point<D>| serde_json::Value::from(p.iter().copied().collect::<Vec<f64>>()).to_string();
        let path: Vec<String> = self.path.iter().map(|p| format!("\n    {}", point(p))).collect();
        let features: Vec<String> =
            self.features.iter().map(|f| format!("\n    {{\"name\": {}, \"pos\": {}}}", serde_json::Value::from(f.name.as_str()), point(&f.pos))).collect();
        let mut head = format!("  \"units\": \"{}\",\n", self.units.as_str());
        if let Some(frame) = &self.frame {
            head.push_str(&format!("  \"frame\": {},\n", serde_json::Value::from(frame.as_str())));
        }
        if let Some((key, value)) = self.timing.json_field() {
            head.push_str(&format!("  \"{key}\": {value},\n"));
        }
        format!(
            "{{\n  \"version\": {},\n  \"name\": {},\n  \"dim\": {D},\n{head}  \"path\": [{}\n  ],\n  \"features\": [{}\n  ]\n}}\n",
            super::VERSION,
            serde_json::Value::from(self.name.as_str()),
            path.join(","),
            features.join(","),
        )
    }
}
