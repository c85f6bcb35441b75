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
