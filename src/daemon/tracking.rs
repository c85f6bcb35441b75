//! The tracking stage of one camera: a frame in, the stamped markers out, with
//! nothing allocated per frame once the tracker has warmed up. An observation
//! is a fixed array, so that it crosses a bounded channel without a heap.

use mimic_ipc::stereo::Stamped;

use crate::vision::{ImageView, TrackError, Tracker};

/// The most colour classes a daemon tracks (the hand, a board's four corners, and a few more).
pub const MAX_MARKERS: usize = 12;

/// One camera's markers in one frame: `points[k]` is class `k`'s centroid (px).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    pub camera: usize,
    /// Capture time, nanoseconds, as the camera stamped it.
    pub stamp_ns: u64,
    pub sequence: u64,
    /// When tracking finished, CLOCK_MONOTONIC ns (for latency figures).
    pub tracked_ns: u64,
    pub points: [Option<[f64; 2]>; MAX_MARKERS],
    pub classes: usize,
}

impl Stamped for Observation {
    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
}

impl Observation {
    pub fn point(&self, k: usize) -> Option<nalgebra::Point2<f64>> {
        self.points.get(k).copied().flatten().map(|[x, y]| nalgebra::Point2::new(x, y))
    }
}

pub struct TrackStage {
    pub camera: usize,
    tracker: Tracker,
    classes: usize,
    /// Frames the tracker refused (a size or layout it cannot read).
    pub refused: u64,
}

impl TrackStage {
    pub fn new(camera: usize, tracker: Tracker, classes: usize) -> Result<Self, String> {
        if classes > MAX_MARKERS {
            return Err(format!("{classes} colour classes; the daemon tracks at most {MAX_MARKERS}"));
        }
        Ok(TrackStage { camera, tracker, classes, refused: 0 })
    }

    pub fn process(&mut self, img: &ImageView, stamp_ns: u64, sequence: u64, now_ns: impl FnOnce() -> u64) -> Result<Observation, TrackError> {
        let markers = self.tracker.track(img).inspect_err(|_| self.refused += 1)?;
        let mut points = [None; MAX_MARKERS];
        for (p, m) in points.iter_mut().zip(markers) {
            *p = m.map(|m| [m.x, m.y]);
        }
        Ok(Observation { camera: self.camera, stamp_ns, sequence, tracked_ns: now_ns(), points, classes: self.classes })
    }
}
