//! The versioned file formats (docs/files.md): templates, tasks and plans as
//! JSON, paths also as CSV. Parsing works on text, so it is testable without
//! a disk; every error names the file, the field and the index.

pub mod dump;
mod plan;
mod points;
mod task;
mod template;
mod unique_keys;

pub use plan::{plan_csv, plan_json, PlanMeta};
pub use points::{read_points, Points};
pub use task::{RawParams, Task, TaskFile};
pub use template::{Template, TemplateFile, Timing};

use std::fmt;

use serde::de::DeserializeOwned;

use crate::plan::{Point, Units};

/// The one format version this build reads and writes.
pub const VERSION: u64 = 1;

#[derive(Debug, Clone, PartialEq)]
pub struct FileError {
    pub file: String,
    /// Where in the file, as `features[2].pos`; empty for the whole file.
    pub field: String,
    pub message: String,
}

impl fmt::Display for FileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.field.is_empty() {
            write!(f, "{}: {}", self.file, self.message)
        } else {
            write!(f, "{}: {}: {}", self.file, self.field, self.message)
        }
    }
}

impl std::error::Error for FileError {}

impl FileError {
    /// The message is cut to [`MAX_MESSAGE`] bytes: it may quote what the file holds,
    /// and one line on stderr must not become a hundred megabytes of it.
    pub fn new(file: &str, field: impl Into<String>, message: impl Into<String>) -> Self {
        FileError { file: file.to_string(), field: cut(field.into()), message: cut(message.into()) }
    }
}

/// The longest message (or field) a [`FileError`] carries whole.
pub const MAX_MESSAGE: usize = 400;

fn cut(s: String) -> String {
    cut_to(s, MAX_MESSAGE)
}

/// `s` whole when at most `max` bytes long, else its first `max` bytes (to a
/// character) and how long it was.
pub(crate) fn cut_to(mut s: String, max: usize) -> String {
    if s.len() <= max {
        return s;
    }
    let all = s.len();
    let end = (0..=max).rev().find(|&i| s.is_char_boundary(i)).unwrap_or(0);
    s.truncate(end);
    s.push_str(&format!("... ({all} bytes in all)"));
    s
}

/// Parses `text` as JSON of version 1 into `T`, naming the failing field; a file
/// of another kind than `want` is named for what it is.
fn parse_versioned<T: DeserializeOwned>(file: &str, text: &str, want: Option<Kind>) -> Result<T, FileError> {
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| FileError::new(file, "", format!("not valid JSON: {e}")))?;
    if !value.is_object() {
        return Err(FileError::new(file, "", "expected a JSON object"));
    }
    unique_keys::check(text).map_err(|e| FileError::new(file, "", e))?;
    if let (Some(want), Some(is)) = (want, Kind::of(&value)) {
        if want != is {
            return Err(FileError::new(file, "", format!("this is {}, not {}", is.describe(), want.describe().split(" (").next().unwrap_or_default())));
        }
    }
    match value.get("version") {
        None => return Err(FileError::new(file, "version", "missing field")),
        Some(v) if v.as_u64() == Some(VERSION) => {}
        Some(v) => return Err(FileError::new(file, "version", format!("unknown version {v} (this mimic reads version {VERSION})"))),
    }
    serde_path_to_error::deserialize(&value).map_err(|e| {
        let path = e.path().to_string();
        let field = if path == "." { String::new() } else { path };
        FileError::new(file, field, plain(e.into_inner().to_string()))
    })
}

/// A file's `units` (`px`, `m` or `mm`), checked against its dimension; when
/// absent, `px` in 2-D and `m` in 3-D.
fn units(file: &str, dim: usize, name: Option<&str>) -> Result<Units, FileError> {
    let Some(name) = name else { return Ok(Units::default_for(dim)) };
    let units = Units::parse(name).ok_or_else(|| FileError::new(file, "units", format!("{name:?} is not px, m or mm")))?;
    match (units, dim) {
        (Units::Px, 2) | (Units::M | Units::Mm, 3) => Ok(units),
        _ => Err(FileError::new(file, "units", format!("{name} with dim {dim}: pixels are 2-D, m and mm 3-D"))),
    }
}

/// The kinds of file, told apart by a field only one of them has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Template,
    Task,
    Plan,
}

impl Kind {
    fn of(value: &serde_json::Value) -> Option<Kind> {
        let has = |k: &str| value.get(k).is_some();
        if has("warp") {
            Some(Kind::Plan)
        } else if has("start") {
            Some(Kind::Task)
        } else if has("path") {
            Some(Kind::Template)
        } else {
            None
        }
    }

    fn describe(self) -> &'static str {
        match self {
            Kind::Template => "a template (it has a path and no start; give it as --template)",
            Kind::Task => "a task (it has a start; give it as --task)",
            Kind::Plan => "a plan (it has a warp: what mimic plan wrote)",
        }
    }
}

/// Makes a deserialiser's message one for people: no Rust type names.
fn plain(message: String) -> String {
    [
        ("expected usize", "expected a whole number"),
        ("expected u64", "expected a whole number"),
        ("expected u32", "expected a whole number"),
        ("expected f64", "expected a number"),
        ("expected a sequence", "expected a list"),
        ("expected a string", "expected text in quotes"),
        ("expected struct RawFeature", "expected {\"name\": .., \"pos\": [..]}"),
        ("expected struct RawParams", "expected an object of planner settings"),
        ("floating point", "number"),
        ("invalid type: ", ""),
    ]
    .iter()
    .fold(message, |m, (rust, plain)| m.replace(rust, plain))
}

/// The dimension a file declares: 2 (pixels) or 3 (metres).
fn check_dim(file: &str, dim: usize) -> Result<usize, FileError> {
    match dim {
        2 | 3 => Ok(dim),
        _ => Err(FileError::new(file, "dim", format!("{dim} is not 2 or 3"))),
    }
}

/// One point of dimension `D` from its coordinates, or an error naming `field`.
fn point<const D: usize>(file: &str, field: impl fmt::Display, coords: &[f64]) -> Result<Point<D>, FileError> {
    if coords.len() != D {
        return Err(FileError::new(file, field.to_string(), format!("expected {D} coordinates (dim {D}), got {}", coords.len())));
    }
    if coords.iter().any(|v| !v.is_finite()) {
        return Err(FileError::new(file, field.to_string(), format!("coordinates must be finite, got {coords:?}")));
    }
    Ok(Point::from_column_slice(coords))
}

fn points<const D: usize>(file: &str, field: &str, list: &[Vec<f64>]) -> Result<Vec<Point<D>>, FileError> {
    list.iter().enumerate().map(|(i, c)| point(file, format_args!("{field}[{i}]"), c)).collect()
}

#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFeature {
    name: String,
    pos: Vec<f64>,
}

/// The most features a file may list, and the longest name: each is a control
/// point of a warp whose fit is cubic in them, and a name is matched against others.
pub const MAX_FEATURES: usize = 500;
pub const MAX_NAME: usize = 256;

/// Fails when `list` holds more than `most` items.
fn at_most<T>(file: &str, field: &str, list: &[T], most: usize) -> Result<(), FileError> {
    if list.len() > most {
        return Err(FileError::new(file, field, format!("{} given; at most {most}", list.len())));
    }
    Ok(())
}

fn features<const D: usize>(file: &str, list: &[RawFeature]) -> Result<Vec<crate::plan::Feature<D>>, FileError> {
    at_most(file, "features", list, MAX_FEATURES)?;
    let mut out: Vec<crate::plan::Feature<D>> = Vec::with_capacity(list.len());
    let mut seen = std::collections::HashSet::with_capacity(list.len());
    for (i, f) in list.iter().enumerate() {
        if f.name.is_empty() {
            return Err(FileError::new(file, format!("features[{i}].name"), "empty name"));
        }
        if f.name.len() > MAX_NAME {
            return Err(FileError::new(file, format!("features[{i}].name"), format!("a name of {} bytes; at most {MAX_NAME}", f.name.len())));
        }
        if !seen.insert(f.name.as_str()) {
            return Err(FileError::new(file, format!("features[{i}].name"), format!("duplicate name {:?}", f.name)));
        }
        out.push(crate::plan::Feature { name: f.name.clone(), pos: point(file, format_args!("features[{i}].pos"), &f.pos)? });
    }
    Ok(out)
}

/// Levenshtein distance, by characters: for "did you mean" in the messages
/// about names (features, configuration keys).
pub fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diag = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let up = row[j + 1];
            row[j + 1] = (diag + usize::from(ca != *cb)).min(up + 1).min(row[j] + 1);
            diag = up;
        }
    }
    row[b.len()]
}
