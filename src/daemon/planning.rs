//! The planning stage: a learnt template and the scene in front of the robot
//! to a path in the root frame, checked against the safety limits and paced.
//! Image space (the paper): each camera's template warped into that camera's
//! view of the task, the two plans triangulated index by index; 3-D: the
//! triangulated template warped among the triangulated task features. Pure.

use nalgebra::Point3;

use super::safety::Limits;
use super::scene::SceneReader;
use super::settings::Space;
use super::store::Learnt;
use crate::files::{Template, Timing};
use crate::plan::{correspond, Control, Feature, Obstacle, Params, Planner, Point, Problem};

/// What `do` knows of the new scene.
#[derive(Clone, Debug)]
pub struct TaskScene {
    pub left: Vec<Feature<2>>,
    pub right: Vec<Feature<2>>,
    /// Where the hand is, in the root frame (m).
    pub start: [f64; 3],
    /// Forced waypoints in the root frame (m).
    pub via: Vec<[f64; 3]>,
    /// Spheres to keep clear of: centre and radius in the root frame (m).
    pub avoid: Vec<[f64; 4]>,
}

/// A move ready to stream.
#[derive(Clone, Debug, PartialEq)]
pub struct Move {
    pub template: String,
    pub path: Vec<[f64; 3]>,
    /// When each waypoint is due, seconds from the first.
    pub times: Vec<f64>,
    /// Template points pinned to forced waypoints, over both cameras.
    pub adjustments: usize,
    pub plan_us: u64,
}

#[derive(Clone, Copy, Debug)]
pub struct PlanSettings {
    pub space: Space,
    pub image: Params,
    pub metric: Params,
    pub limit_px: f64,
    pub limits: Limits,
    pub obstacle_margin: f64,
}

/// The planners' working memory, kept from one plan to the next: a fresh
/// planner grows its buffers again (about 0.3 MB at 1,000 points), which made
/// a plan about a fifth slower (`cargo bench --bench plan`).
#[derive(Debug, Default)]
pub struct Planners {
    image: Planner<2>,
    metric: Planner<3>,
}

/// Plans `t` into `task`; every failure is a sentence for the user.
pub fn plan_move(planners: &mut Planners, t: &Learnt, task: &TaskScene, reader: &SceneReader, s: &PlanSettings) -> Result<Move, String> {
    let started = std::time::Instant::now();
    let start = Point3::from(task.start);
    let (path, adjustments) = match s.space {
        Space::Image => {
            let (sl, sr) = reader.stereo.project_root(reader.root, &start).ok_or("the hand is behind a camera")?;
            let mut via_l = Vec::with_capacity(task.via.len());
            let mut via_r = Vec::with_capacity(task.via.len());
            for (i, v) in task.via.iter().enumerate() {
                let (l, r) = reader.stereo.project_root(reader.root, &Point3::from(*v)).ok_or_else(|| format!("waypoint {i} is behind a camera"))?;
                via_l.push(Point::<2>::new(l.x, l.y));
                via_r.push(Point::<2>::new(r.x, r.y));
            }
            // each camera would push the path out of a sphere its own way, and the two
            // plans would no longer meet: spheres are kept clear in 3-D
            if !task.avoid.is_empty() {
                return Err("avoid is planned in 3-D: set plan.space 3d (in image space each camera would push the path out of a sphere its own way)".into());
            }
            let left_controls = controls_of(&t.left, &task.left).map_err(|e| format!("left camera: {e}"))?;
            let right_controls = controls_of(&t.right, &task.right).map_err(|e| format!("right camera: {e}"))?;
            let left_problem =
                Problem { template: &t.left.path, start: Point::<2>::new(sl.x, sl.y), features: &left_controls, waypoints: &via_l, params: s.image };
            let right_problem =
                Problem { template: &t.right.path, start: Point::<2>::new(sr.x, sr.y), features: &right_controls, waypoints: &via_r, params: s.image };
            let planner = &mut planners.image;
            let left = planner.plan(&left_problem).map_err(|e| format!("left camera: {e}"))?;
            // the right camera pins each waypoint where the left did, so that the two still pair index by index
            let mut at = vec![None; via_r.len()];
            for &(j, l) in &left.pinned {
                at[j] = Some(l);
            }
            let right = planner.plan_pinned(&right_problem, &at).map_err(|e| format!("right camera: {e}"))?;
            // a waypoint the left plan met unpinned but the right had to pin: the left pins it there too
            let mut left = left;
            if right.pinned.iter().any(|(j, _)| !left.pinned.iter().any(|(k, _)| k == j)) {
                for &(j, l) in &right.pinned {
                    at[j] = Some(l);
                }
                left = planner.plan_pinned(&left_problem, &at).map_err(|e| format!("left camera: {e}"))?;
            }
            let px = |p: &Point<2>| nalgebra::Point2::new(p.x, p.y);
            let l: Vec<_> = left.path.iter().map(px).collect();
            let r: Vec<_> = right.path.iter().map(px).collect();
            let path = reader.stereo.triangulate_path(reader.root, &l, &r, s.limit_px).map_err(|e| format!("triangulating the two plans: {e}"))?;
            (path.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>(), left.adjustments + right.adjustments)
        }
        Space::ThreeD => {
            let features = reader.triangulate(&task.left, &task.right, s.limit_px)?;
            let via: Vec<Point<3>> = task.via.iter().map(|v| Point::<3>::new(v[0], v[1], v[2])).collect();
            let eye = reader.root.t;
            let mut template = t.root.clone();
            let features = match (lifted(&template.features, &eye), lifted(&features, &eye)) {
                (Some(from), Some(to)) => {
                    template.features.extend(from);
                    features.into_iter().chain(to).collect()
                }
                _ => features,
            };
            let spheres: Vec<Obstacle<3>> = task.avoid.iter().map(|a| Obstacle::ball(Point::<3>::new(a[0], a[1], a[2]), a[3], s.obstacle_margin)).collect();
            let controls = controls_of(&template, &features)?;
            let problem =
                Problem { template: &template.path, start: Point::<3>::new(start.x, start.y, start.z), features: &controls, waypoints: &via, params: s.metric };
            let plan = planners.metric.plan_avoiding(&problem, &[], &spheres).map_err(|e| e.to_string())?;
            (plan.path.iter().map(|p| [p.x, p.y, p.z]).collect(), plan.adjustments)
        }
    };
    // the plan in the root frame keeps clear of every sphere, whichever space it was made in
    for (k, a) in task.avoid.iter().enumerate() {
        let centre = Point3::new(a[0], a[1], a[2]);
        if let Some((i, p)) = path.iter().enumerate().find(|(_, p)| (Point3::from(**p) - centre).norm() < a[3] + s.obstacle_margin * 0.5) {
            return Err(format!(
                "the plan passes point {i} at {p:?} within {:.1} mm of sphere {k}'s surface: refused",
                ((Point3::from(*p) - centre).norm() - a[3]) * 1000.0
            ));
        }
    }
    s.limits.check(&task.start, &path).map_err(|e| format!("unsafe: {e}"))?;
    let shown = match &t.root.timing {
        Timing::T(t) => Some(t.clone()),
        Timing::Dt(dt) => Some((0..path.len()).map(|i| i as f64 * dt).collect()),
        Timing::None => None,
    };
    let times = s.limits.pace(&task.start, &path, shown.as_deref());
    Ok(Move { template: t.name.clone(), path, times, adjustments, plan_us: started.elapsed().as_micros() as u64 })
}

/// Coplanar features (a board) leave the warp free to shear what is above their
/// plane by whatever the start point alone says: a start moved sideways would
/// tilt the whole approach. So each feature gets a twin one extent above the
/// plane, on the side of the cameras, named `NAME^`: height above the board is
/// kept (scaled with the board). `None` when the features are not a plane.
fn lifted(features: &[Feature<3>], eye: &nalgebra::Vector3<f64>) -> Option<Vec<Feature<3>>> {
    if features.len() < 3 {
        return None;
    }
    let n = features.len() as f64;
    let centre = features.iter().fold(nalgebra::Vector3::zeros(), |a, f| a + f.pos) / n;
    let cov = features.iter().fold(nalgebra::Matrix3::zeros(), |a, f| a + (f.pos - centre) * (f.pos - centre).transpose());
    let eig = cov.symmetric_eigen();
    let (k, least) = eig.eigenvalues.argmin();
    let most = eig.eigenvalues.max();
    if most <= 0.0 || least > 1e-6 * most {
        return None;
    }
    let mut normal: nalgebra::Vector3<f64> = eig.eigenvectors.column(k).normalize();
    if normal.dot(&(eye - centre)) < 0.0 {
        normal = -normal;
    }
    let extent = (features.iter().map(|f| (f.pos - centre).norm_squared()).sum::<f64>() / n).sqrt();
    Some(features.iter().map(|f| Feature { name: format!("{}^", f.name), pos: f.pos + normal * extent }).collect())
}

/// The control points of `t` among the features of `task`; every feature of the
/// template must be in view.
fn controls_of<const D: usize>(t: &Template<D>, task: &[Feature<D>]) -> Result<Vec<Control<D>>, String> {
    let missing: Vec<&str> = t.features.iter().filter(|f| !task.iter().any(|g| g.name == f.name)).map(|f| f.name.as_str()).collect();
    if !missing.is_empty() {
        return Err(format!("the template's features {} are not in view", missing.join(", ")));
    }
    Ok(correspond(&t.features, task).0)
}
