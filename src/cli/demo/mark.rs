//! How well a move drew its mark: the robot's pen-down trace against the ideal
//! mark (the demonstrated one moved by the true transform from the taught cell
//! to the played one), in the play board's plane.

use mimic_tools::scene::Board;
use nalgebra::{Point3, Vector2};

use crate::metrics;
use crate::plan::Point;

/// How close the hand must be to a board's plane for the pen to draw.
pub const PEN: f64 = 0.003;

#[derive(Clone, Debug, serde::Serialize)]
pub struct MarkScore {
    pub cell: usize,
    pub pen_down_points: usize,
    /// Share of the pen-down points inside the cell.
    pub inside: f64,
    pub r: Option<f64>,
    /// Mean squared difference, mm^2.
    pub msd_mm2: f64,
    /// The largest distance of a pen-down point from the ideal mark, mm.
    pub max_deviation_mm: f64,
}

/// A board point's position in the board's plane, metres from its centre.
fn plane(board: &Board, p: &Point3<f64>) -> Vector2<f64> {
    let (u, v, _) = board.local(p);
    Vector2::new(u * board.size, v * board.size)
}

/// The demonstrated pen-down points of `taught` cell `from`, where they would be
/// in cell `to` of `played`: the same place in the cell, scaled with the board.
pub fn ideal(demo_down: &[Point3<f64>], taught: &Board, from: usize, played: &Board, to: usize) -> Vec<Point3<f64>> {
    let offset = |k: usize| ((k % 3) as f64 / 3.0, (k / 3) as f64 / 3.0);
    let (fu, fv) = offset(from);
    let (tu, tv) = offset(to);
    demo_down
        .iter()
        .map(|p| {
            let (u, v, _) = taught.local(p);
            played.at(u - fu + tu, v - fv + tv)
        })
        .collect()
}

/// The pen-down part of a trace on `board`: points within [`PEN`] of its plane, on it.
pub fn pen_down(trace: &[Point3<f64>], board: &Board) -> Vec<Point3<f64>> {
    trace
        .iter()
        .filter(|p| {
            let (u, v, h) = board.local(p);
            h.abs() < PEN && u.abs() <= 0.5 && v.abs() <= 0.5
        })
        .copied()
        .collect()
}

pub fn score(down: &[Point3<f64>], ideal: &[Point3<f64>], board: &Board, cell: usize) -> MarkScore {
    let (ci, cj) = ((cell % 3) as f64, (cell / 3) as f64);
    let inside = down
        .iter()
        .filter(|p| {
            let (u, v, _) = board.local(p);
            let (i, j) = ((u + 0.5) * 3.0, (v + 0.5) * 3.0);
            i >= ci && i < ci + 1.0 && j >= cj && j < cj + 1.0
        })
        .count();
    let ours: Vec<Point<2>> = down.iter().map(|p| plane(board, p)).map(|q| Point::<2>::new(q.x, q.y)).collect();
    let theirs: Vec<Point<2>> = ideal.iter().map(|p| plane(board, p)).map(|q| Point::<2>::new(q.x, q.y)).collect();
    // a mark has a shape, not a timing: both compared point for point along their length
    let (r, msd) = match metrics::score(&by_length(&theirs, 200), &by_length(&ours, 200)) {
        Ok(s) => (s.r, s.msd),
        Err(_) => (None, f64::INFINITY),
    };
    // distance to the ideal polyline
    let deviation = |q: &Point<2>| {
        theirs
            .windows(2)
            .map(|w| {
                let (a, b) = (w[0], w[1]);
                let ab = b - a;
                let t = if ab.norm_squared() > 0.0 { ((q - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
                (q - (a + ab * t)).norm()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let max_dev = ours.iter().map(deviation).fold(0.0, f64::max);
    MarkScore {
        cell,
        pen_down_points: down.len(),
        inside: if down.is_empty() { 0.0 } else { inside as f64 / down.len() as f64 },
        r,
        msd_mm2: msd * 1e6,
        max_deviation_mm: if down.is_empty() { f64::INFINITY } else { max_dev * 1000.0 },
    }
}

/// `n` points evenly spaced along a polyline (its points where it dwells count once).
fn by_length(path: &[Point<2>], n: usize) -> Vec<Point<2>> {
    let total: f64 = path.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    if path.len() < 2 || total <= 0.0 {
        return path.to_vec();
    }
    let mut out = Vec::with_capacity(n);
    let (mut k, mut walked) = (0, 0.0);
    for i in 0..n {
        let at = total * i as f64 / (n - 1) as f64;
        while k + 2 < path.len() && walked + (path[k + 1] - path[k]).norm() < at {
            walked += (path[k + 1] - path[k]).norm();
            k += 1;
        }
        let seg = (path[k + 1] - path[k]).norm();
        let t = if seg > 0.0 { ((at - walked) / seg).clamp(0.0, 1.0) } else { 0.0 };
        out.push(path[k] + (path[k + 1] - path[k]) * t);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use mimic_tools::scene::circle_demo;

    #[test]
    fn the_ideal_mark_scores_perfectly_and_a_shifted_one_does_not() {
        let a = Board { center: [-0.32, -0.08, 0.0], rotation_deg: [0.0, 0.0, 20.0], size: 0.15 };
        let b = Board { center: [-0.3, -0.02, 0.2], rotation_deg: [0.0, 0.0, -10.0], size: 0.12 };
        let down: Vec<Point3<f64>> = circle_demo(&a, 4, 20.0, 0.0).into_iter().filter(|d| d.1).map(|d| d.0).collect();
        let ideal = ideal(&down, &a, 4, &b, 2);
        assert!(ideal.iter().all(|p| b.local(p).2.abs() < 1e-12), "on the played board's plane");
        let s = score(&pen_down(&ideal, &b), &ideal, &b, 2);
        assert!(s.inside == 1.0 && s.r.unwrap() > 0.9999 && s.max_deviation_mm < 1e-6, "{s:?}");
        // the same circle 1 cm off: still a circle, off by 10 mm, partly out of its 4 cm cell
        let off: Vec<Point3<f64>> = ideal.iter().map(|p| p + b.rotation() * nalgebra::Vector3::new(0.01, 0.0, 0.0)).collect();
        let s = score(&off, &ideal, &b, 2);
        assert!((s.max_deviation_mm - 10.0).abs() < 0.5 && s.msd_mm2 > 90.0, "{s:?}");
        // a mark in the wrong cell
        assert_eq!(score(&off, &ideal, &b, 0).inside, 0.0);
        // nothing drawn
        assert_eq!(score(&[], &ideal, &b, 2).max_deviation_mm, f64::INFINITY);
    }
}
