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
    let coords = if text.trim_start().starts_with('{') { parse_versioned::<WithPath>(file, text)?.path } else { read_csv(file, text)? };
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
        // The first row is a header only when none of its fields is a number: a
        // data row with a typo is an error, never a header dropped in silence.
        if i == 0 && record.iter().all(|f| f.parse::<f64>().is_err()) {
            continue;
        }
        let row = record
            .iter()
            .enumerate()
            .map(|(k, f)| f.parse::<f64>().map_err(|_| FileError::new(file, format!("row {}, column {}", i + 1, k + 1), format!("{f:?} is not a number"))))
            .collect::<Result<Vec<f64>, _>>()?;
        rows.push(row);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_header_is_a_row_of_names_and_a_typo_is_an_error() {
        let p = read_points("p.csv", "x,y\n1,2\n3,4\n").expect("header and two rows");
        assert_eq!(p.coords, vec![vec![1.0, 2.0], vec![3.0, 4.0]]);
        let p = read_points("p.csv", "1,2\n3,4\n").expect("two rows");
        assert_eq!(p.coords.len(), 2);
        // a typo in the first data row is not a header
        let e = read_points("p.csv", "1,2o\n3,4\n").expect_err("typo").to_string();
        assert!(e.contains("row 1, column 2") && e.contains("\"2o\""), "{e}");
        let e = read_points("p.csv", "x,y\n1,2\n3,é\n").expect_err("typo").to_string();
        assert!(e.contains("row 3, column 2"), "{e}");
    }
}
