//! What one stereo pair says about the scene: the named features a template or
//! a task is made of, in each camera, and the hand where both cameras see it.
//! A board's features are its cell corners through its homography; with a cell
//! named, only that cell's four corners (`c0`..`c3`), so that a mark taught in
//! one cell maps onto any other cell of any board.

use nalgebra::Point2;

use super::tracking::Observation;
use crate::plan::{Feature, Point};
use crate::vision::board::BoardView;
use crate::vision::calib::{RootFromCamera, Stereo};
use crate::vision::ColorClass;

/// What the daemon knows to read a scene with.
pub struct SceneReader<'a> {
    pub classes: &'a [ColorClass],
    pub board: Option<[usize; 4]>,
    pub stereo: &'a Stereo,
    pub root: &'a RootFromCamera,
}

const SIDES: [&str; 2] = ["left", "right"];

impl SceneReader<'_> {
    /// The features both cameras see, each camera's list in the same order.
    pub fn features(&self, pair: &(Observation, Observation), cell: Option<usize>) -> Result<(Vec<Feature<2>>, Vec<Feature<2>>), String> {
        let left = self.one(&pair.0, 0, cell)?;
        let right = self.one(&pair.1, 1, cell)?;
        // only what both saw: the stereo plans and the triangulation pair them by name
        let right: Vec<Feature<2>> = left.iter().filter_map(|f| right.iter().find(|g| g.name == f.name).cloned()).collect();
        let left: Vec<Feature<2>> = left.into_iter().filter(|f| right.iter().any(|g| g.name == f.name)).collect();
        Ok((left, right))
    }

    fn one(&self, obs: &Observation, side: usize, cell: Option<usize>) -> Result<Vec<Feature<2>>, String> {
        let lens = if side == 0 { &self.stereo.left } else { &self.stereo.right };
        let board = match self.board {
            Some(corners) => {
                let seen: Option<Vec<Point2<f64>>> = corners.iter().map(|&k| obs.point(k)).collect();
                match seen {
                    Some(c) => Some(BoardView::from_corners(&[c[0], c[1], c[2], c[3]], lens).ok_or("the board's corners are on a line: no board")?),
                    None if cell.is_some() => {
                        let missing: Vec<&str> = corners.iter().filter(|&&k| obs.point(k).is_none()).map(|&k| self.classes[k].name.as_str()).collect();
                        return Err(format!("the board's corner {} is not in view of the {} camera", missing.join(" and "), SIDES[side]));
                    }
                    None => None,
                }
            }
            None if cell.is_some() => return Err("a cell needs a board: set [BOARD] corners".into()),
            None => None,
        };
        if let Some(k) = cell {
            return board.and_then(|b| b.cell_frame(k, lens)).ok_or_else(|| format!("cell {k}: the board has cells 0 to 8"));
        }
        let mut out = Vec::new();
        for (k, class) in self.classes.iter().enumerate().skip(1) {
            // a seen board's corners are its grid's corners already
            let corner = board.is_some() && self.board.is_some_and(|c| c.contains(&k));
            if let (Some(p), false) = (obs.point(k), corner) {
                out.push(Feature { name: class.name.clone(), pos: Point::<2>::new(p.x, p.y) });
            }
        }
        if let Some(b) = board {
            out.extend(b.grid("board.", lens));
        }
        Ok(out)
    }

    /// The hand in the root frame, when both cameras see it and the rays meet.
    pub fn hand(&self, pair: &(Observation, Observation), limit_px: f64) -> Option<[f64; 3]> {
        let t = self.stereo.triangulate(pair.0.point(0)?, pair.1.point(0)?)?;
        (t.reprojection_px <= limit_px).then(|| self.root.apply(&t.point).coords.into())
    }

    /// Features of both cameras, paired by name, triangulated into the root frame.
    pub fn triangulate(&self, left: &[Feature<2>], right: &[Feature<2>], limit_px: f64) -> Result<Vec<Feature<3>>, String> {
        left.iter()
            .map(|f| {
                let g = right.iter().find(|g| g.name == f.name).ok_or_else(|| format!("feature {} is not seen by the right camera", f.name))?;
                let t = self
                    .stereo
                    .triangulate(Point2::new(f.pos.x, f.pos.y), Point2::new(g.pos.x, g.pos.y))
                    .filter(|t| t.reprojection_px <= limit_px)
                    .ok_or_else(|| format!("feature {}: the two cameras' rays do not meet within {limit_px} px", f.name))?;
                let p = self.root.apply(&t.point);
                Ok(Feature { name: f.name.clone(), pos: Point::<3>::new(p.x, p.y, p.z) })
            })
            .collect()
    }
}
