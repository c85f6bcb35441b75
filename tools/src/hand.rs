//! The fake robot's hand: a point with an orientation that follows targets as
//! the iCub Cartesian controller does, inside the sphere the arm can reach.
//! Pure: time comes in.
//!
//! The controller (iKin's `MultiRefMinJerkCtrl`) drives the arm with a
//! minimum-jerk velocity law; for an ideal plant its closed loop is the linear
//! filter a / (s^3 + c s^2 + b s + a) from target to position, its gains set by
//! the trajectory time T so that a step is 90 % done at T and over by 1.5 T.
//! Its step response never overshoots, so targets streamed faster than T blend
//! into one smooth movement that is never faster, over the time between two of
//! them, than the targets themselves. As on the robot, the hand stops where it
//! is once within `tolerance` of its target (the in-target check, motion-done),
//! and the next target starts it from rest: with the default 1 cm, a stream
//! slow enough to be followed that closely goes stop and start.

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

/// The closed loop's gains for trajectory time `t`: jerk = a (r - p) - b v - c acc.
#[derive(Clone, Copy, Debug)]
struct Gains {
    a: f64,
    b: f64,
    c: f64,
}

impl Gains {
    /// iCub's ctrlLib constants (90 % of a step at T, transient over at 1.5 T).
    fn of(t: f64) -> Self {
        Gains { a: 150.765868956161 / t.powi(3), b: 84.9812819469538 / t.powi(2), c: 15.9669610709384 / t }
    }

    /// One coordinate's (position, velocity, acceleration) after `h` s towards `r` (RK4).
    fn advance(&self, s: [f64; 3], r: f64, h: f64) -> [f64; 3] {
        let f = |s: [f64; 3]| [s[1], s[2], self.a * (r - s[0]) - self.b * s[1] - self.c * s[2]];
        let along = |s: [f64; 3], k: [f64; 3], w: f64| [s[0] + w * k[0], s[1] + w * k[1], s[2] + w * k[2]];
        let k1 = f(s);
        let k2 = f(along(s, k1, h / 2.0));
        let k3 = f(along(s, k2, h / 2.0));
        let k4 = f(along(s, k3, h));
        std::array::from_fn(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }
}

/// Integration steps at most this long: a hundredth of the shortest trajectory
/// time, well inside RK4's stability for the filter's fastest pole.
const SUBSTEP: f64 = 1e-3;
/// A gap longer than this (a suspended process) ends the movement at once.
const LONGEST_GAP: f64 = 60.0;
/// Closer than this to the target, and slower, the hand has settled.
const SETTLED: f64 = 1e-7;

/// What the hand is doing.
#[derive(Clone, Debug)]
enum Motion {
    Still,
    /// Towards `target`, turning from `from` to `to` along `turn` (the same filter from 0 to 1).
    Moving {
        target: [f64; 3],
        from: UnitQuaternion<f64>,
        to: UnitQuaternion<f64>,
        turn: [f64; 3],
    },
    Velocity {
        twist: Pose,
    },
}

#[derive(Clone, Debug)]
pub struct Hand {
    pub limits: Limits,
    position: [f64; 3],
    velocity: [f64; 3],
    acceleration: [f64; 3],
    orientation: UnitQuaternion<f64>,
    motion: Motion,
    /// The trajectory time (s): what a `go` without one uses.
    pub trajectory_time: f64,
    /// How close to the target is in target (m): motion done.
    pub tolerance: f64,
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
            tolerance: 0.01,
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
        // with no orientation asked, a turn under way goes on as it was
        let (from, goal, turn) = match (&self.motion, orientation) {
            (Motion::Moving { from, to, turn, .. }, None) => (*from, *to, *turn),
            _ => (self.orientation, orientation.map_or(self.orientation, quaternion), [0.0; 3]),
        };
        self.motion = Motion::Moving { target: to, from, to: goal, turn };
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
        let ended = self.step(now);
        self.halt().or(ended)
    }

    fn halt(&mut self) -> Option<HandEvent> {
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
            Motion::Moving { .. } if dt > LONGEST_GAP => Some(self.settle()),
            Motion::Moving { target, from, to, mut turn } => {
                let (target, from, to) = (*target, *from, *to);
                let gains = Gains::of(self.trajectory_time);
                let n = (dt / SUBSTEP).ceil().max(1.0) as usize;
                let h = dt / n as f64;
                for _ in 0..n {
                    for (k, r) in target.iter().enumerate() {
                        [self.position[k], self.velocity[k], self.acceleration[k]] =
                            gains.advance([self.position[k], self.velocity[k], self.acceleration[k]], *r, h);
                    }
                    turn = gains.advance(turn, 1.0, h);
                }
                self.orientation = from.slerp(&to, turn[0].clamp(0.0, 1.0));
                self.motion = Motion::Moving { target, from, to, turn };
                let off = distance(&self.position, &target);
                let speed = self.velocity.iter().map(|v| v * v).sum::<f64>().sqrt();
                // (a tolerance of 0 is never met: the filter ends it once it has converged)
                if off < SETTLED && speed < SETTLED && (1.0 - turn[0]).abs() < SETTLED {
                    return Some(self.settle());
                }
                let turn_left = (1.0 - turn[0]).abs() * from.angle_to(&to);
                if off < self.tolerance && turn_left < self.tolerance {
                    return self.halt();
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

    /// Ends a movement exactly at its target, not a rounding away from it.
    fn settle(&mut self) -> HandEvent {
        if let Motion::Moving { target, to, .. } = self.motion {
            self.position = target;
            self.orientation = to;
        }
        self.motion = Motion::Still;
        self.velocity = [0.0; 3];
        self.acceleration = [0.0; 3];
        HandEvent::Done
    }
}

fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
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
    fn a_target_is_reached_as_the_icub_controller_reaches_it_and_held() {
        for tolerance in [0.01, 0.0] {
            let mut h = Hand::new(&START, Limits::default());
            h.tolerance = tolerance;
            let target = [-0.25, -0.05, 0.15];
            let (to, ev) = h.go(0.0, target, Some(&[0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0]), 1.0);
            assert_eq!((to, ev), (target, HandEvent::Onset));
            let whole = dist(to, &START);
            let along = |h: &Hand| 1.0 - dist(to, &h.pose()) / whole;
            let (mut done_at, mut t, mut last, mut max_step) = (None, 0.0, h.pose(), 0.0f64);
            while t < 10.0 {
                t += 0.01;
                if h.step(t) == Some(HandEvent::Done) {
                    assert!(done_at.is_none(), "one motion-done a target");
                    done_at = Some(t);
                }
                if (t - 1.0).abs() < 0.005 {
                    // 90 % of the way at the trajectory time, as ctrlLib's gains are chosen
                    assert!((along(&h) - 0.9).abs() < 0.002, "{} at T", along(&h));
                }
                if (t - 1.5).abs() < 0.005 {
                    assert!(along(&h) > 0.985, "{} at 1.5 T", along(&h));
                }
                let p = h.pose();
                max_step = max_step.max(dist([p[0], p[1], p[2]], &last));
                last = p;
            }
            let done_at = done_at.expect("done");
            assert!(h.done());
            if tolerance > 0.0 {
                // in target, the 1 rad turn the last to come within 0.01: stopped there, held
                assert!(done_at > 1.5 && done_at < 1.7, "{done_at}");
                assert!(dist(to, &h.pose()) < tolerance && dist(to, &h.pose()) > 0.0, "{:?}", h.pose());
                assert_eq!(h.pose(), last);
            } else {
                // never in target: settled exactly on it once the filter has converged
                assert!(done_at > 3.0 && done_at < 10.0, "{done_at}");
                assert_eq!(&h.pose()[..3], &to);
                assert!((h.pose()[6] - 1.0).abs() < 1e-9 && (h.pose()[4] - 1.0).abs() < 1e-9, "{:?}", h.pose());
            }
            // the filter's peak speed is 1.44 times the mean over T (minimum jerk's is 1.875)
            assert!((max_step / 0.01 / whole - 1.44).abs() < 0.01, "{}", max_step / 0.01 / whole);
        }
    }

    /// The fastest the hand went over any `window` s of a trace sampled every `dt`.
    fn fastest(trace: &[[f64; 3]], dt: f64, window: f64) -> f64 {
        let n = (window / dt).round() as usize;
        trace.windows(n + 1).map(|w| super::distance(&w[n], &w[0]) / window).fold(0.0, f64::max)
    }

    #[test]
    fn a_stream_of_targets_is_never_followed_faster_than_it_goes() {
        // the daemon's streaming: a waypoint every 50 ms at 0.2 m/s, trajectory time 0.1 s;
        // a line, a circle and a zigzag, started from rest and stopped dead
        let speed = 0.2;
        type Path = Box<dyn Fn(f64) -> [f64; 3]>;
        let paths: [(&str, Path); 3] = [
            ("a line", Box::new(|s| [-0.3 + s, -0.1, 0.1])),
            ("a circle", Box::new(|s| [-0.3 + 0.05 * (s / 0.05).sin(), -0.1 + 0.05 * (1.0 - (s / 0.05).cos()), 0.1])),
            ("a zigzag", Box::new(|s| [-0.3 + s / 2f64.sqrt(), -0.1 + 0.04 - ((s / 2f64.sqrt()) % 0.08 - 0.04).abs(), 0.1])),
        ];
        for (what, at) in paths {
            // with the tolerance mimic's daemon sets (the default 1 cm stops the hand at
            // each target it comes within 1 cm of, and the next one starts it from rest)
            let mut h = Hand::new(&START, Limits::default());
            h.tolerance = 0.001;
            let (period, every, mut trace) = (0.01, 0.05, Vec::new());
            for i in 0..300 {
                let t = i as f64 * period;
                if i % 5 == 0 && t <= 2.0 {
                    h.go(t, at(speed * t), None, 0.1);
                }
                h.step(t);
                let p = h.pose();
                trace.push([p[0], p[1], p[2]]);
            }
            let top = fastest(&trace, period, 2.0 * every);
            assert!(top <= speed * 1.005, "{what}: {top:.4} m/s over 100 ms, the stream goes at {speed}");
        }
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
