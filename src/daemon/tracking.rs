//! The tracking stage of one camera: a frame in, the stamped markers out, with
//! nothing allocated per frame once the tracker has warmed up. An observation
//! is a fixed array, so that it crosses a bounded channel without a heap.

use mimic_ipc::stereo::Stamped;

use crate::vision::{ColorClass, ImageView, Layout, TrackError, Tracker};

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
    classes: Vec<ColorClass>,
    tracker: Tracker,
    /// Frames the tracker refused (a size or layout it cannot read).
    pub refused: u64,
    /// Frames the tracker searched the whole of (a marker not in its window:
    /// out of view, or the first frame).
    pub whole_frame: u64,
}

impl TrackStage {
    pub fn new(camera: usize, classes: &[ColorClass]) -> Result<Self, String> {
        if classes.len() > MAX_MARKERS {
            return Err(format!("{} colour classes; the daemon tracks at most {MAX_MARKERS}", classes.len()));
        }
        let tracker = Tracker::new(classes, Layout::Rgb8).map_err(|e| e.to_string())?;
        Ok(TrackStage { camera, classes: classes.to_vec(), tracker, refused: 0, whole_frame: 0 })
    }

    pub fn process(&mut self, img: &ImageView, stamp_ns: u64, sequence: u64, now_ns: impl FnOnce() -> u64) -> Result<Observation, TrackError> {
        // a camera that sends another pixel layout (bgr8, mono8) gets a tracker of its own, once
        if img.layout() != self.tracker.layout() {
            tracing::info!("camera {}: {:?} frames: the tracker follows", self.camera, img.layout());
            self.tracker = Tracker::new(&self.classes, img.layout())?;
        }
        let before = self.tracker.full_searches;
        let markers = self.tracker.track(img).inspect_err(|_| self.refused += 1)?;
        let mut points = [None; MAX_MARKERS];
        for (p, m) in points.iter_mut().zip(markers) {
            *p = m.map(|m| [m.x, m.y]);
        }
        self.whole_frame += self.tracker.full_searches - before;
        Ok(Observation { camera: self.camera, stamp_ns, sequence, tracked_ns: now_ns(), points, classes: self.classes.len() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_camera_that_sends_bgr_is_tracked_as_bgr() {
        let classes = [ColorClass { name: "hand".into(), min: [200, 20, 200], max: [240, 60, 240], min_area: 4 }];
        let mut stage = TrackStage::new(0, &classes).unwrap();
        // a 20 x 20 frame with a magenta square: it reads the same in both orders, so what
        // is tested is that a frame of another layout is tracked, not refused
        let (w, h) = (20, 20);
        let mut px = vec![0u8; w * h * 3];
        for y in 5..10 {
            for x in 5..10 {
                px[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&[220, 40, 220]);
            }
        }
        for layout in [Layout::Bgr8, Layout::Rgb8, Layout::Bgr8] {
            let img = ImageView::new(&px, w, h, w * 3, layout).unwrap();
            let o = stage.process(&img, 1, 1, || 2).unwrap();
            assert_eq!(o.point(0).map(|p| (p.x, p.y)), Some((7.0, 7.0)), "{layout:?}");
        }
        assert_eq!(stage.refused, 0);
    }
}
