//! `mimic score REFERENCE CANDIDATE`: MSD and R of one path against another.

use std::path::PathBuf;

use clap::Args;

use crate::files::{read_points, Points};
use crate::metrics::{score, Score};
use crate::plan::Point;

/// Compares two paths: prints {"msd": .., "r": .., "n": .., "msd_unit": ..}.
///
/// Each file is a JSON plan or template (its "path") or a CSV of points, one a row, with an
/// optional header. The shorter path is resampled by natural cubic spline to the longer one's
/// length; msd is the mean squared distance, r the correlation coefficient (the paper's eq. 13,
/// not squared; null when a path has no spread), n the number of points compared. msd is in
/// the square of the files' units: "px^2" in 2-D and "m^2" in 3-D unless a JSON file says
/// otherwise.
#[derive(Debug, Args)]
pub struct ScoreArgs {
    /// The reference path (e.g. a demonstration)
    pub reference: PathBuf,
    /// The path to score against it (e.g. a plan)
    pub candidate: PathBuf,
}

pub fn run(args: ScoreArgs) -> Result<(), String> {
    let load = |path: &PathBuf| -> Result<Points, String> {
        let text = super::read_text(path)?;
        read_points(&path.display().to_string(), &text).map_err(|e| e.to_string())
    };
    let (a, b) = (load(&args.reference)?, load(&args.candidate)?);
    if a.dim != b.dim {
        return Err(format!("{} has {}-D points but {} has {}-D points", args.reference.display(), a.dim, args.candidate.display(), b.dim));
    }
    if let (Some(ua), Some(ub)) = (&a.units, &b.units) {
        if ua != ub {
            return Err(format!("{} is in {ua} but {} is in {ub}", args.reference.display(), args.candidate.display()));
        }
    }
    let result = match a.dim {
        2 => score_dim::<2>(&a, &b),
        _ => score_dim::<3>(&a, &b),
    }?;
    let units = a.units.clone().or(b.units.clone()).unwrap_or_else(|| crate::plan::Units::default_for(a.dim).as_str().to_string());
    let mut out = serde_json::to_value(result).map_err(|e| e.to_string())?;
    out["msd_unit"] = serde_json::Value::from(format!("{units}^2"));
    println!("{out}");
    Ok(())
}

fn score_dim<const D: usize>(a: &Points, b: &Points) -> Result<Score, String> {
    let to_points = |p: &Points| -> Vec<Point<D>> { p.coords.iter().map(|c| Point::from_column_slice(c)).collect() };
    score(&to_points(a), &to_points(b)).map_err(|e| e.to_string())
}
