//! What stands between a plan and the arm: a workspace box, a largest step
//! between waypoints and a top Cartesian speed. A path that would leave them is
//! refused with the reason, never clipped; the pace of streaming is the
//! demonstrated one, slowed where the speed limit demands, never faster; and a
//! watchdog says which source (frames, the arm's state, the planner) went
//! silent. Pure: time comes in as numbers.

use std::fmt;

use crate::plan::Num;

/// The most any setting may allow for a step between waypoints (m) and for the
/// speed along a path (m/s): well beyond an arm's careful motion, well short of
/// what would let a bad plan through.
pub const MAX_STEP: f64 = 0.2;
pub const MAX_SPEED: f64 = 1.0;
/// The slowest speed limit (m/s): below it a move of a few centimetres takes hours.
pub const MIN_SPEED: f64 = 0.001;
/// The farthest a workspace box may reach from the root frame's origin (m), each
/// way: twice an arm's length, so that a box in the wrong unit is refused.
pub const MAX_BOX: f64 = 2.0;

/// The limits a path to the arm must keep, in the root frame (m, m/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// The workspace box's lowest and highest corner.
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    /// The longest step from one waypoint to the next.
    pub max_step: f64,
    /// The top speed along the path.
    pub max_speed: f64,
}

impl Default for Limits {
    /// In front of an iCub's left arm at table height, 5 cm steps, 0.2 m/s.
    fn default() -> Self {
        Limits { lo: [-0.45, -0.35, -0.15], hi: [-0.10, 0.10, 0.35], max_step: 0.05, max_speed: 0.2 }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum Refusal {
    Empty,
    NotFinite { index: usize },
    OutsideBox { index: usize, at: [f64; 3], lo: [f64; 3], hi: [f64; 3] },
    StepTooLong { index: usize, step: f64, max: f64 },
    BadLimits(String),
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Refusal::Empty => write!(f, "the path is empty"),
            Refusal::NotFinite { index } => write!(f, "waypoint {index} is not a finite point"),
            Refusal::OutsideBox { index, at, lo, hi } => write!(f, "waypoint {index} at {at:?} leaves the workspace box {lo:?} to {hi:?}"),
            Refusal::StepTooLong { index, step, max } => write!(f, "the step to waypoint {index} is {step:.4} m, over the limit of {max} m"),
            Refusal::BadLimits(why) => write!(f, "bad safety limits: {why}"),
        }
    }
}

impl Limits {
    pub fn validate(&self) -> Result<(), Refusal> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !(finite(&self.lo) && finite(&self.hi) && (0..3).all(|k| self.lo[k] < self.hi[k])) {
            return Err(Refusal::BadLimits(format!("the box {:?} to {:?} is empty or not finite", self.lo, self.hi)));
        }
        if self.lo.iter().chain(&self.hi).any(|v| v.abs() > MAX_BOX) {
            return Err(Refusal::BadLimits(format!("the box {:?} to {:?} reaches past {MAX_BOX} m from the root frame's origin", self.lo, self.hi)));
        }
        if !(self.max_step > 0.0 && self.max_step <= MAX_STEP) {
            return Err(Refusal::BadLimits(format!("max_step {}: above 0 and at most {MAX_STEP} m", Num(self.max_step, None))));
        }
        if !(MIN_SPEED..=MAX_SPEED).contains(&self.max_speed) {
            return Err(Refusal::BadLimits(format!("max_speed {}: {MIN_SPEED} to {MAX_SPEED} m/s", Num(self.max_speed, None))));
        }
        Ok(())
    }

    /// Checks every waypoint of `path` and every step between them, the first
    /// one from `from` (where the hand is).
    pub fn check(&self, from: &[f64; 3], path: &[[f64; 3]]) -> Result<(), Refusal> {
        self.validate()?;
        if path.is_empty() {
            return Err(Refusal::Empty);
        }
        let mut last = *from;
        for (index, p) in path.iter().enumerate() {
            if !p.iter().all(|x| x.is_finite()) {
                return Err(Refusal::NotFinite { index });
            }
            if (0..3).any(|k| p[k] < self.lo[k] || p[k] > self.hi[k]) {
                return Err(Refusal::OutsideBox { index, at: *p, lo: self.lo, hi: self.hi });
            }
            let step = distance(&last, p);
            if step > self.max_step {
                return Err(Refusal::StepTooLong { index, step, max: self.max_step });
            }
            last = *p;
        }
        Ok(())
    }

    /// When to send each waypoint, in seconds from the first move: each step takes
    /// its demonstrated time (`times`, one per waypoint, from the demonstration's
    /// start; `None`: none known, so the speed limit alone), or longer where it
    /// would otherwise pass `max_speed`. Never faster than demonstrated.
    pub fn pace(&self, from: &[f64; 3], path: &[[f64; 3]], times: Option<&[f64]>) -> Vec<f64> {
        let mut out = Vec::with_capacity(path.len());
        let (mut t, mut last) = (0.0, *from);
        for (i, p) in path.iter().enumerate() {
            let shown = match times {
                Some(ts) if i > 0 && i < ts.len() => (ts[i] - ts[i - 1]).max(0.0),
                _ => 0.0,
            };
            t += shown.max(distance(&last, p) / self.max_speed);
            out.push(t);
            last = *p;
        }
        out
    }
}

pub(super) fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// What can go silent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    Frames,
    ArmState,
    Planner,
}

/// Deadlines per source, each armed by the source's first message (a source
/// never heard from is not yet late) and renewed by every one after it.
#[derive(Clone, Debug)]
pub struct Watchdog {
    pub timeout: f64,
    last: [Option<f64>; 3],
}

impl Watchdog {
    pub fn new(timeout: f64) -> Self {
        Watchdog { timeout, last: [None; 3] }
    }

    fn slot(s: Source) -> usize {
        s as usize
    }

    /// `source` spoke at `now` (seconds on a monotonic clock).
    pub fn fed(&mut self, source: Source, now: f64) {
        self.last[Self::slot(source)] = Some(now);
    }

    /// Forgets `source`: its deadline waits for its next first message.
    pub fn disarm(&mut self, source: Source) {
        self.last[Self::slot(source)] = None;
    }

    /// The first source silent for longer than the timeout at `now`.
    pub fn silent(&self, now: f64) -> Option<Source> {
        [Source::Frames, Source::ArmState, Source::Planner].into_iter().find(|s| self.last[Self::slot(*s)].is_some_and(|t| now - t > self.timeout))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HOME: [f64; 3] = [-0.3, -0.1, 0.1];

    #[test]
    fn a_path_that_leaves_the_limits_is_refused_with_the_waypoint_named() {
        let l = Limits::default();
        let ok: Vec<[f64; 3]> = (0..10).map(|i| [-0.3 + 0.01 * i as f64, -0.1, 0.1]).collect();
        assert_eq!(l.check(&HOME, &ok), Ok(()));
        let mut out = ok.clone();
        out[6][2] = 0.5;
        assert!(matches!(l.check(&HOME, &out), Err(Refusal::OutsideBox { index: 6, .. })), "{:?}", l.check(&HOME, &out));
        let mut jump = ok.clone();
        jump[4] = [-0.2, 0.05, 0.1];
        assert!(matches!(l.check(&HOME, &jump), Err(Refusal::StepTooLong { index: 4, .. })));
        let mut nan = ok.clone();
        nan[2][1] = f64::NAN;
        assert_eq!(l.check(&HOME, &nan), Err(Refusal::NotFinite { index: 2 }));
        assert_eq!(l.check(&HOME, &[]), Err(Refusal::Empty));
        // the first step is from where the hand is
        assert!(matches!(l.check(&[-0.44, 0.09, 0.3], &ok), Err(Refusal::StepTooLong { index: 0, .. })));
        for bad in [
            Limits { max_speed: 0.0, ..l },
            Limits { max_speed: MAX_SPEED * 1.01, ..l },
            Limits { max_speed: f64::NAN, ..l },
            Limits { max_step: MAX_STEP * 1.01, ..l },
            Limits { max_step: f64::INFINITY, ..l },
        ] {
            assert!(matches!(bad.check(&HOME, &ok), Err(Refusal::BadLimits(_))), "{bad:?}");
        }
        assert_eq!(Limits { max_step: MAX_STEP, max_speed: MAX_SPEED, ..l }.check(&HOME, &ok), Ok(()));
        let empty = Limits { lo: [0.0; 3], hi: [0.0; 3], ..l };
        assert!(matches!(empty.check(&HOME, &ok), Err(Refusal::BadLimits(_))));
    }

    #[test]
    fn the_pace_is_the_demonstrated_one_slowed_never_hurried() {
        let l = Limits { max_speed: 0.1, ..Limits::default() };
        let path: Vec<[f64; 3]> = (1..=4).map(|i| [-0.3 + 0.01 * i as f64, -0.1, 0.1]).collect();
        // demonstrated at 0.5 s a step: slower than the limit, kept
        let slow = l.pace(&HOME, &path, Some(&[0.0, 0.5, 1.0, 1.5]));
        assert!((slow[3] - (0.1 + 1.5)).abs() < 1e-12, "{slow:?}");
        // demonstrated at 10 ms a step (1 m/s): slowed to 0.1 m/s, 0.1 s a step
        let fast = l.pace(&HOME, &path, Some(&[0.0, 0.01, 0.02, 0.03]));
        assert!(fast.windows(2).all(|w| (w[1] - w[0] - 0.1).abs() < 1e-12), "{fast:?}");
        // no timing: the limit alone
        assert_eq!(l.pace(&HOME, &path, None).len(), 4);
        for (w, p) in l.pace(&HOME, &path, None).windows(2).zip(path.windows(2)) {
            assert!(distance(&p[0], &p[1]) / (w[1] - w[0]) <= 0.1 + 1e-12);
        }
    }

    #[test]
    fn the_watchdog_waits_for_a_first_message_then_names_who_went_silent() {
        let mut w = Watchdog::new(0.2);
        assert_eq!(w.silent(100.0), None, "nothing heard yet: nobody is late");
        w.fed(Source::Frames, 1.0);
        w.fed(Source::ArmState, 1.0);
        assert_eq!(w.silent(1.19), None);
        w.fed(Source::Frames, 1.15);
        assert_eq!(w.silent(1.21), Some(Source::ArmState));
        w.fed(Source::ArmState, 1.3);
        assert_eq!(w.silent(1.36), Some(Source::Frames));
        w.disarm(Source::Frames);
        assert_eq!(w.silent(1.36), None);
    }
}
