//! The scenes of the paper's Experiment A (its Fig. 2) for the fake camera: a
//! reach for a cup among three landmarks on a table, in five experiments: the
//! general case; the whole scene turned; the cup raised onto a box (3-D); a
//! general change of the scene; and the first scene with a waypoint patch the
//! hand must pass. Pure: `mimic-experiment-a` runs them through the daemon.

use nalgebra::{Point3, Rotation3, Vector3};

/// The markers' colours; the daemon is told them as `[MARKERS]` (the cup and the
/// patch are classes of their own; the landmarks are the default red, green, blue).
pub const CUP: (&str, [u8; 3]) = ("cup", [40, 200, 200]);
pub const PATCH: (&str, [u8; 3]) = ("patch", [20, 20, 20]);
const LANDMARKS: [(&str, [u8; 3]); 3] = [("red", [220, 40, 40]), ("green", [40, 200, 60]), ("blue", [40, 70, 220])];

/// Experiment `k` (1 to 5): the scene file, and the waypoint the hand passes (5 only).
pub fn scene(k: usize) -> (String, Option<Point3<f64>>) {
    let mut cup = Point3::new(-0.36, 0.03, 0.02);
    let mut landmarks = [Point3::new(-0.43, -0.14, 0.0), Point3::new(-0.27, -0.15, 0.0), Point3::new(-0.44, 0.08, 0.0)];
    let mut from = Point3::new(-0.25, -0.17, 0.06);
    let mut via = None;
    match k {
        2 => {
            // the whole set-up turned about the vertical through the table's middle
            let centre = Point3::new(-0.35, -0.05, 0.0);
            let r = Rotation3::from_axis_angle(&Vector3::z_axis(), 20f64.to_radians());
            let turn = |p: Point3<f64>| centre + r * (p - centre);
            cup = turn(cup);
            landmarks = landmarks.map(turn);
            from = turn(from);
        }
        3 => cup.z += 0.08,
        4 => {
            cup = Point3::new(-0.31, -0.02, 0.02);
            landmarks = [Point3::new(-0.45, -0.11, 0.0), Point3::new(-0.30, -0.18, 0.0), Point3::new(-0.41, 0.05, 0.0)];
            from = Point3::new(-0.23, -0.13, 0.09);
        }
        5 => via = Some(Point3::new(-0.30, -0.04, 0.11)),
        _ => {}
    }
    let marker = |name: &str, p: &Point3<f64>, color: [u8; 3], radius: f64| {
        format!(r#"{{"name": "{name}", "pos": [{:.4}, {:.4}, {:.4}], "color": [{}, {}, {}], "radius": {radius}}}"#, p.x, p.y, p.z, color[0], color[1], color[2])
    };
    let mut markers: Vec<String> = LANDMARKS.iter().zip(&landmarks).map(|((n, c), p)| marker(n, p, *c, 0.008)).collect();
    markers.push(marker(CUP.0, &cup, CUP.1, 0.015));
    if let Some(v) = &via {
        markers.push(marker(PATCH.0, v, PATCH.1, 0.01));
    }
    let via_field = via.map_or(String::new(), |v| format!(r#", "via": [{:.4}, {:.4}, {:.4}]"#, v.x, v.y, v.z));
    let text = format!(
        r#"{{"version": 1,
 "markers": [
  {}
 ],
 "reach": {{"from": [{:.4}, {:.4}, {:.4}], "to": "cup"{via_field}}}}}
"#,
        markers.join(",\n  "),
        from.x,
        from.y,
        from.z
    );
    (text, via)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::SceneFile;

    #[test]
    fn every_scene_reads_and_only_the_fifth_has_a_waypoint() {
        for k in 1..=5 {
            let (text, via) = scene(k);
            let s = SceneFile::parse(&text).unwrap_or_else(|e| panic!("scene {k}: {e}\n{text}"));
            assert_eq!(via.is_some(), k == 5);
            assert_eq!(s.markers.len(), if k == 5 { 5 } else { 4 });
            assert!(s.reach.is_some());
        }
        // the turned scene keeps its distances
        let d = |k: usize| {
            let s = SceneFile::parse(&scene(k).0).unwrap();
            let cup = s.markers.iter().find(|m| m.name == "cup").unwrap().pos;
            let from = s.reach.unwrap().from;
            ((cup[0] - from[0]).powi(2) + (cup[1] - from[1]).powi(2)).sqrt()
        };
        assert!((d(1) - d(2)).abs() < 1e-3);
    }
}
