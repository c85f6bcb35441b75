//! A path from any file `mimic score` accepts: a JSON plan or template (its
//! `path`), or CSV with one point a row (an optional header row).

use super::{parse_versioned, FileError};

/// Points of one dimension, as read.
#[derive(Debug, Clone, PartialEq)]
pub struct Points {
    pub dim: usize,
    pub coords: Vec<Vec<f64>>,
    /// What a JSON file says its units are (CSV files do not say).
    pub units: Option<String>,
}

#[derive(serde::Deserialize)]
struct WithPath {
    path: Vec<Vec<f64>>,
    #[serde(default)]
    units: Option<String>,
}

/// Reads a path from `text`; JSON when it starts with `{`, CSV otherwise.
pub fn read_points(file: &str, text: &str) -> Result<Points, FileError> {
    // a point is named as its file places it: path[i] in JSON, the row of a CSV file
    let (coords, units, rows) = if text.trim_start().starts_with('{') {
        let p = parse_versioned::<WithPath>(file, text, None)?;
        (p.path, p.units, None)
    } else {
        let (rows, coords) = read_csv(file, text)?.into_iter().unzip();
        (coords, None, Some(rows))
    };
    let name = |i: usize| rows.as_ref().map_or_else(|| format!("path[{i}]"), |r: &Vec<usize>| format!("row {}", r[i]));
    let Some(first) = coords.first() else {
        return Err(FileError::new(file, "path", "empty path"));
    };
    let dim = first.len();
    if dim != 2 && dim != 3 {
        return Err(FileError::new(file, name(0), format!("{dim} coordinates: expected 2 or 3")));
    }
    super::units(file, dim, units.as_deref())?;
    for (i, p) in coords.iter().enumerate() {
        if p.len() != dim {
            return Err(FileError::new(file, name(i), format!("{} coordinates where {} has {dim}", p.len(), name(0))));
        }
        if p.iter().any(|v| !v.is_finite()) {
            return Err(FileError::new(file, name(i), "coordinates must be finite"));
        }
    }
    Ok(Points { dim, coords, units })
}

/// Each data row's number (from 1, the header counted) and its coordinates.
fn read_csv(file: &str, text: &str) -> Result<Vec<(usize, Vec<f64>)>, FileError> {
    let mut reader = csv::ReaderBuilder::new().has_headers(false).flexible(true).trim(csv::Trim::All).from_reader(text.as_bytes());
    let mut rows = Vec::new();
    // Which fields are coordinates: all of them, or those a header names x, y, z.
    let mut coords: Option<Vec<usize>> = None;
    for (i, record) in reader.records().enumerate() {
        let record = record.map_err(|e| FileError::new(file, format!("row {}", i + 1), e.to_string()))?;
        // The first row is a header only when none of its fields is a number: a
        // data row with a typo is an error, never a header dropped in silence.
        if i == 0 && record.iter().all(|f| f.parse::<f64>().is_err()) {
            coords = Some(header(file, &record)?);
            continue;
        }
        let values = record
            .iter()
            .enumerate()
            .map(|(k, f)| f.parse::<f64>().map_err(|_| FileError::new(file, format!("row {}, column {}", i + 1, k + 1), format!("{f:?} is not a number"))))
            .collect::<Result<Vec<f64>, _>>()?;
        rows.push((
            i + 1,
            match &coords {
                Some(columns) => columns.iter().map(|&k| values.get(k).copied()).collect::<Option<Vec<f64>>>().ok_or_else(|| {
                    FileError::new(file, format!("row {}", i + 1), format!("{} fields where the header names {}", values.len(), columns.len()))
                })?,
                None => values,
            },
        ));
    }
    Ok(rows)
}

/// The fields of a header row that hold coordinates, in x, y, z order: a `t`
/// column is time, and any other name is an error.
fn header(file: &str, record: &csv::StringRecord) -> Result<Vec<usize>, FileError> {
    let find = |name: &str| record.iter().position(|f| f.eq_ignore_ascii_case(name));
    if let Some((k, f)) = record.iter().enumerate().find(|(_, f)| !["t", "x", "y", "z"].iter().any(|n| f.eq_ignore_ascii_case(n))) {
        return Err(FileError::new(file, format!("row 1, column {}", k + 1), format!("header {f:?} is not t, x, y or z")));
    }
    match (find("x"), find("y"), find("z")) {
        (Some(x), Some(y), z) => Ok([Some(x), Some(y), z].into_iter().flatten().collect()),
        _ => Err(FileError::new(file, "row 1", "a header must name x and y (and z in 3-D)")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_point_is_named_by_its_row_in_csv_and_its_index_in_json() {
        let e = read_points("p.csv", "1,2\n\n3,4,5\n").expect_err("a long row").to_string();
        assert!(e.contains("row 2: 3 coordinates where row 1 has 2"), "{e}");
        let e = read_points("p.json", r#"{"version": 1, "path": [[1, 2], [3]]}"#).expect_err("a short point").to_string();
        assert!(e.contains("path[1]"), "{e}");
        let e = read_points("p.json", r#"{"version": 1, "units": "furlongs", "path": [[1, 2]]}"#).expect_err("units").to_string();
        assert!(e.contains("\"furlongs\" is not px, m or mm"), "{e}");
        assert!(read_points("p.json", r#"{"version": 1, "units": "mm", "path": [[1, 2]]}"#).is_err(), "mm is 3-D");
    }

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

    #[test]
    fn a_header_names_its_columns_and_t_is_time() {
        let p = read_points("p.csv", "t,x,y\n0,1,2\n0.1,3,4\n").expect("timed 2-D");
        assert_eq!((p.dim, p.coords.clone()), (2, vec![vec![1.0, 2.0], vec![3.0, 4.0]]));
        let p = read_points("p.csv", "x,y,z\n1,2,3\n").expect("3-D");
        assert_eq!(p.dim, 3);
        let e = read_points("p.csv", "t,x,w\n0,1,2\n").expect_err("unknown column").to_string();
        assert!(e.contains("\"w\" is not t, x, y or z"), "{e}");
        let e = read_points("p.csv", "t,x,y\n0,1\n").expect_err("short row").to_string();
        assert!(e.contains("row 2"), "{e}");
    }
}
