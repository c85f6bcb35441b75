//! The fake robot's hand: a point with an orientation that follows targets as
//! the iCub Cartesian controller does, along minimum-jerk profiles over the
//! trajectory time, inside the sphere the arm can reach. Pure: time comes in.
//!
//! A new target while moving starts a quintic from the hand's present
//! position, velocity and acceleration, so that targets streamed faster than
//! the trajectory time blend into one smooth movement, as on the robot.

use mimic_protocol::cartesian::Pose;
use nalgebra::{Unit, UnitQuaternion, Vector3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// The shoulder in the root frame (m).
    pub shoulder: [f64; 3],
    /// The farthest the hand gets from the shoulder (m).
    pub reach: f64,
    /// The shortest trajectory time (s): 10 controller periods, as iKin clamps it.
    pub min_time: f64,
}

impl Default for Limits {
    fn default() -> Self {
        // the iCub's left shoulder, roughly, and an arm's length with the hand
        Limits { shoulder: [-0.02, -0.11, 0.15], reach: 0.45, min_time: 0.1 }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HandEvent {
    Onset,
    Done,
}

/// One coordinate's quintic from (p0, v0, a0) to (p1, 0, 0) over `t` seconds.
#[derive(Clone, Copy, Debug, Default)]
struct Quintic([f64; 6]);

impl Quintic {
    fn new(p0: f64, v0: f64, a0: f64, p1: f64, t: f64) -> Self {
        let d = p1 - p0;
        Quintic([
            p0,
            v0,
            a0 / 2.0,
            (20.0 * d - 12.0 * v0 * t - 3.0 * a0 * t * t) / (2.0 * t.powi(3)),
            (-30.0 * d + 16.0 * v0 * t + 3.0 * a0 * t * t) / (2.0 * t.powi(4)),
            (12.0 * d - 6.0 * v0 * t - a0 * t * t) / (2.0 * t.powi(5)),
        ])
    }

    /// Position, velocity and acceleration at `s` seconds in.
    fn at(&self, s: f64) -> (f64, f64, f64) {
        let c = &self.0;
        let p = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))));
        let v = c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5])));
        let a = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5]));
        (p, v, a)
    }
}

/// What the hand is doing.
#[derive(Clone, Debug)]
enum Motion {
    Still,
    Moving { start: f64, duration: f64, path: [Quintic; 3], target: [f64; 3], from: UnitQuaternion<f64>, to: UnitQuaternion<f64> },
    Velocity { twist: Pose },
}

#[derive(Clone, Debug)]
pub struct Hand {
    pub limits: Limits,
    position: [f64; 3],
    velocity: [f64; 3],
    acceleration: [f64; 3],
    orientation: UnitQuaternion<f64>,
    motion: Motion,
    /// The trajectory time a `go` without one uses (s).
    pub trajectory_time: f64,
    last: f64,
}

fn quaternion(pose: &Pose) -> UnitQuaternion<f64> {
    match unit_axis(pose[3], pose[4], pose[5]) {
        Some(axis) => UnitQuaternion::from_axis_angle(&axis, pose[6]),
        None => UnitQuaternion::identity(),
    }
}

/// The direction of an axis of any finite length: scaled by its largest part
/// first, so that a length past 1e154 (whose square overflows) keeps its direction.
/// None for an axis shorter than 1e-12, which has none.
fn unit_axis(x: f64, y: f64, z: f64) -> Option<Unit<Vector3<f64>>> {
    let v = Vector3::new(x, y, z);
    let most = v.amax();
    if !(most.is_finite() && most * v.unscale(most).norm() >= 1e-12) {
        return None;
    }
    Some(Unit::new_normalize(v.unscale(most)))
}

impl Hand {
    pub fn new(start: &Pose, limits: Limits) -> Self {
        Hand {
            limits,
            position: [start[0], start[1], start[2]],
            velocity: [0.0; 3],
            acceleration: [0.0; 3],
            orientation: quaternion(start),
            motion: Motion::Still,
            trajectory_time: 2.0,
            last: 0.0,
        }
    }

    /// The pose now: position and axis-angle (a unit axis; angle in [0, pi]).
    pub fn pose(&self) -> Pose {
        let (axis, angle) = self.orientation.axis_angle().map_or(([0.0, 0.0, 1.0], 0.0), |(a, t)| ([a.x, a.y, a.z], t));
        [self.position[0], self.position[1], self.position[2], axis[0], axis[1], axis[2], angle]
    }

    pub fn done(&self) -> bool {
        matches!(self.motion, Motion::Still)
    }

    /// The point on the reachable sphere nearest `target` (itself when inside).
    pub fn reachable(&self, target: [f64; 3]) -> [f64; 3] {
        let s = Vector3::from(self.limits.shoulder);
        let d = Vector3::from(target) - s;
        let far = d.norm();
        if far <= self.limits.reach {
            return target;
        }
        // a target so far off that its distance overflows still has a direction
        let towards = if far.is_finite() { d / far } else { (d / d.amax()).normalize() };
        (s + towards * self.limits.reach).into()
    }

    /// Sets off for `target` (position, and orientation when given) at `now`; a
    /// `time` > 0 becomes the trajectory time (at least `min_time`). Returns the
    /// target actually taken, which differs when the asked one is out of reach.
    pub fn go(&mut self, now: f64, target: [f64; 3], orientation: Option<&Pose>, time: f64) -> ([f64; 3], HandEvent) {
        self.step(now);
        if time > 0.0 {
            self.trajectory_time = time.max(self.limits.min_time);
        }
        let to = self.reachable(target);
        let t = self.trajectory_time;
        let path = std::array::from_fn(|k| Quintic::new(self.position[k], self.velocity[k], self.acceleration[k], to[k], t));
        let goal = orientation.map_or(self.orientation, quaternion);
        self.motion = Motion::Moving { start: now, duration: t, path, target: to, from: self.orientation, to: goal };
        (to, HandEvent::Onset)
    }

    /// Moves at `twist` (m/s, and an axis with an angular speed) until told
    /// otherwise; all zeros stops.
    pub fn velocity(&mut self, now: f64, twist: Pose) -> Option<HandEvent> {
        self.step(now);
        if twist.iter().all(|v| *v == 0.0) {
            return self.stop(now);
        }
        self.motion = Motion::Velocity { twist };
        None
    }

    /// Halts where the hand is; `Done` when it was moving.
    pub fn stop(&mut self, now: f64) -> Option<HandEvent> {
        self.step(now);
        let was_moving = !self.done();
        self.motion = Motion::Still;
        self.velocity = [0.0; 3];
        self.acceleration = [0.0; 3];
        was_moving.then_some(HandEvent::Done)
    }

    /// Advances to `now`; `Done` when a trajectory ends.
    pub fn step(&mut self, now: f64) -> Option<HandEvent> {
        let dt = (now - self.last).max(0.0);
        self.last = now;
        match &self.motion {
            Motion::Still => None,
            Motion::Moving { start, duration, path, target, from, to } => {
                let s = (now - start).clamp(0.0, *duration);
                for (k, q) in path.iter().enumerate() {
                    (self.position[k], self.velocity[k], self.acceleration[k]) = q.at(s);
                }
                // the orientation along the same profile, by slerp
                let u = s / duration;
                let profile = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
                self.orientation = from.slerp(to, profile);
                if s >= *duration {
                    // exactly at the target, not a rounding away from it
                    self.position = *target;
                    self.orientation = *to;
                    self.motion = Motion::Still;
                    self.velocity = [0.0; 3];
                    self.acceleration = [0.0; 3];
                    return Some(HandEvent::Done);
                }
                None
            }
            Motion::Velocity { twist } => {
                let next = [0, 1, 2].map(|k| self.position[k] + twist[k] * dt);
                self.position = self.reachable(next);
                self.velocity = [twist[0], twist[1], twist[2]];
                if let Some(axis) = unit_axis(twist[3], twist[4], twist[5]) {
                    self.orientation = UnitQuaternion::from_axis_angle(&axis, twist[6] * dt) * self.orientation;
                }
                None
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const START: Pose = [-0.3, -0.1, 0.1, 0.0, 0.0, 1.0, 0.0];

    fn dist(a: [f64; 3], b: &Pose) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }

    #[test]
    fn an_axis_of_any_finite_length_keeps_its_direction() {
        for scale in [1e-6, 1.0, 1e200, f64::MAX] {
            let h = Hand::new(&[-0.3, -0.1, 0.1, scale, 0.0, 0.0, 1.0], Limits::default());
            let p = h.pose();
            assert!((p[3] - 1.0).abs() < 1e-12 && p[4].abs() < 1e-12 && (p[6] - 1.0).abs() < 1e-12, "axis of {scale}: {p:?}");
        }
        // shorter than 1e-12: no direction, no turn
        assert_eq!(Hand::new(&[-0.3, -0.1, 0.1, 1e-13, 0.0, 0.0, 1.0], Limits::default()).pose()[6], 0.0);
    }

    #[test]
    fn a_target_is_reached_in_the_trajectory_time_and_held() {
        let mut h = Hand::new(&START, Limits::default());
        let (to, ev) = h.go(0.0, [-0.25, -0.05, 0.15], Some(&[0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0]), 1.0);
        assert_eq!(ev, HandEvent::Onset);
        let mut done_at = None;
        let mut t = 0.0;
        let mut last = h.pose();
        let mut max_step: f64 = 0.0;
        while t < 1.5 {
            t += 0.01;
            if h.step(t) == Some(HandEvent::Done) {
                done_at.get_or_insert(t);
            }
            let p = h.pose();
            max_step = max_step.max(dist([p[0], p[1], p[2]], &last));
            last = p;
        }
        assert!((done_at.expect("done") - 1.0).abs() < 0.011, "{done_at:?}");
        assert!(dist(to, &h.pose()) < 1e-12);
        assert!((h.pose()[6] - 1.0).abs() < 1e-9 && (h.pose()[4] - 1.0).abs() < 1e-9, "{:?}", h.pose());
        // minimum jerk: the peak speed is 1.875 times the mean
        let mean = dist(to, &START) / 1.0;
        assert!((max_step / 0.01 / mean - 1.875).abs() < 0.01, "{}", max_step / 0.01 / mean);
        assert!(h.done());
    }

    #[test]
    fn retargeting_while_moving_keeps_position_and_velocity_continuous() {
        let mut h = Hand::new(&START, Limits::default());
        h.go(0.0, [-0.2, -0.1, 0.1], None, 0.5);
        let mut t: f64 = 0.0;
        let mut prev = h.pose();
        let mut prev_v = 0.0;
        let mut max_dv: f64 = 0.0;
        while t < 1.0 {
            t += 0.01;
            if (t * 100.0).round() as i64 % 10 == 0 {
                h.go(t, [-0.2 + 0.1 * t, -0.1 + 0.05 * t, 0.1], None, 0.5);
            }
            h.step(t);
            let p = h.pose();
            let v = dist([p[0], p[1], p[2]], &prev) / 0.01;
            max_dv = max_dv.max((v - prev_v).abs());
            (prev, prev_v) = (p, v);
        }
        assert!(max_dv < 0.05, "speed jumped by {max_dv} m/s in one cycle");
    }

    #[test]
    fn out_of_reach_targets_land_on_the_sphere_and_stop_holds() {
        let mut h = Hand::new(&START, Limits::default());
        let s = Limits::default().shoulder;
        let on_sphere = |to: [f64; 3]| ((to[0] - s[0]).powi(2) + (to[1] - s[1]).powi(2) + (to[2] - s[2]).powi(2)).sqrt();
        // one so far that its distance overflows lands on the sphere too, towards it
        let (to, _) = Hand::new(&START, Limits::default()).go(0.0, [-1e200, 0.0, 1e200], None, 0.2);
        assert!((on_sphere(to) - Limits::default().reach).abs() < 1e-12 && to[0] < s[0] && to[2] > s[2], "{to:?}");
        let (to, _) = h.go(0.0, [-5.0, 0.0, 0.0], None, 0.2);
        assert!((on_sphere(to) - Limits::default().reach).abs() < 1e-12);
        h.step(0.1);
        let held = h.pose();
        assert_eq!(h.stop(0.1), Some(HandEvent::Done));
        h.step(0.5);
        assert_eq!(h.pose(), held);
        assert_eq!(h.stop(0.6), None, "stopping a still hand is no event");
        // a trajectory time below 10 periods is clamped
        h.go(1.0, [-0.3, -0.1, 0.1], None, 0.01);
        assert_eq!(h.trajectory_time, 0.1);
    }
}
