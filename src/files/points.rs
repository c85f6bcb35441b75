//! A path from any file `mimic score` accepts: a JSON plan or template (its
//! `path`), or CSV with one point a row (an optional header row).

use super::{parse_versioned, FileError};

/// Points of one dimension, as read.
#[derive(Debug, Clone, PartialEq)]
pub struct Points {
    pub dim: usize,
    pub coords: Vec<Vec<f64>>,
}

#[derive(serde::Deserialize)]
struct WithPath {
    path: Vec<Vec<f64>>,
}

/// Reads a path from `text`; JSON when it starts with `{`, CSV otherwise.
pub fn read_points(file: &str, text: &str) -> Result<Points, FileError> {
    let coords = if text.trim_start().starts_with('{') {
        parse_versioned::<WithPath>(file, text)?.path
    } else {
        read_csv(file, text)?
    };
    let Some(first) = coords.first() else {
        return Err(FileError::new(file, "path", "empty path"));
    };
    let dim = first.len();
    if dim != 2 && dim != 3 {
        return Err(FileError::new(file, "path[0]", format!("{dim} coordinates: expected 2 or 3")));
    }
    for (i, p) in coords.iter().enumerate() {
        if p.len() != dim {
            return Err(FileError::new(file, format!("path[{i}]"), format!("{} coordinates where path[0] has {dim}", p.len())));
        }
        if p.iter().any(|v| !v.is_finite()) {
            return Err(FileError::new(file, format!("path[{i}]"), "coordinates must be finite"));
        }
    }
    Ok(Points { dim, coords })
}

fn read_csv(file: &str, text: &str) -> Result<Vec<Vec<f64>>, FileError> {
    let mut reader = csv::ReaderBuilder::new().has_headers(false).flexible(true).trim(csv::Trim::All).from_reader(text.as_bytes());
    let mut rows = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let record = record.map_err(|e| FileError::new(file, format!("row {}", i + 1), e.to_string()))?;
        let parsed: Result<Vec<f64>, _> = record.iter().map(str::parse::<f64>).collect();
        match parsed {
            Ok(row) => rows.push(row),
            Err(_) if i == 0 => continue,
            Err(e) => return Err(FileError::new(file, format!("row {}", i + 1), format!("not a number: {e}"))),
        }
    }
    Ok(rows)
}
