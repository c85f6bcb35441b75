//! Template files: a demonstrated path and the scene's features at its start.

use super::{check_dim, features, parse_versioned, points, FileError, RawFeature};
use crate::plan::{Feature, Point};

#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TemplateFile {
    #[allow(dead_code)]
    version: u64,
    pub name: String,
    pub dim: usize,
    path: Vec<Vec<f64>>,
    #[serde(default)]
    features: Vec<RawFeature>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Template<const D: usize> {
    pub name: String,
    /// The demonstrated path; its first point is the template's start.
    pub path: Vec<Point<D>>,
    pub features: Vec<Feature<D>>,
}

impl TemplateFile {
    /// Parses and checks everything that does not depend on the dimension.
    pub fn parse(file: &str, text: &str) -> Result<Self, FileError> {
        let raw: TemplateFile = parse_versioned(file, text)?;
        check_dim(file, raw.dim)?;
        if raw.path.is_empty() {
            return Err(FileError::new(file, "path", "empty path: a template needs at least its start point"));
        }
        Ok(raw)
    }

    pub fn typed<const D: usize>(&self, file: &str) -> Result<Template<D>, FileError> {
        Ok(Template { name: self.name.clone(), path: points(file, "path", &self.path)?, features: features(file, &self.features)? })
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
        format!(
            "{{\n  \"version\": {},\n  \"name\": {},\n  \"dim\": {D},\n  \"path\": [{}\n  ],\n  \"features\": [{}\n  ]\n}}\n",
            super::VERSION,
            serde_json::Value::from(self.name.as_str()),
            path.join(","),
            features.join(","),
        )
    }
}
