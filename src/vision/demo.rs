//! From a hand's track to a template: cut the first demonstration out, fill its
//! short gaps, smooth it, and take the scene's features as they were at onset.

use super::classes::ColorClass;
use super::markers::Marker;
use super::segment::{segments, Segment, SegmentParams};
use super::track::{fill_gaps, smooth, Stamped, SMOOTHING, WIDTH_FRAMES};
use crate::files::{Template, Timing};
use crate::plan::{Feature, Point, Units};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DemoParams {
    pub segment: SegmentParams,
    /// Longest run of unseen frames filled in.
    pub max_gap: usize,
    /// The RBF smoothing parameter; 0 leaves the path as tracked.
    pub smoothing: f64,
    pub width_frames: f64,
}

impl Default for DemoParams {
    fn default() -> Self {
        DemoParams { segment: SegmentParams::default(), max_gap: 5, smoothing: SMOOTHING, width_frames: WIDTH_FRAMES }
    }
}

#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DemoError {
    #[error("no demonstration in {frames} frames: the hand never moved for long enough")]
    None { frames: usize },
    #[error("the hand was not seen in frames {from}..{to} of the demonstration, too long a gap to fill")]
    Gap { from: usize, to: usize },
    #[error("the demonstration of {frames} frames is too short to smooth")]
    TooShort { frames: usize },
    #[error("{scene} frames of scene features for {hand} frames of the hand")]
    Mismatch { scene: usize, hand: usize },
}

/// The first demonstration in `hand` as a template named `name`, with the
/// features of `scene` (one list a frame, beside `hand`) at its onset.
pub fn template_from_track(name: &str, hand: &[Stamped], scene: &[Vec<Feature<2>>], p: &DemoParams) -> Result<(Template<2>, Segment), DemoError> {
    if scene.len() != hand.len() {
        return Err(DemoError::Mismatch { scene: scene.len(), hand: hand.len() });
    }
    let seg = *segments(hand, &p.segment).first().ok_or(DemoError::None { frames: hand.len() })?;
    Ok((template_from_segment(name, hand, scene[seg.onset].clone(), seg, p)?, seg))
}

/// The template of the demonstration `seg` of `hand`, with `features`: its gaps
/// filled, smoothed, timed by the capture stamps. Two cameras' templates of one
/// segment have as many points, index by index the same frames.
pub fn template_from_segment(name: &str, hand: &[Stamped], features: Vec<Feature<2>>, seg: Segment, p: &DemoParams) -> Result<Template<2>, DemoError> {
    let frames = hand.get(seg.onset..seg.offset).ok_or(DemoError::TooShort { frames: 0 })?;
    let (filled, gaps) = fill_gaps(frames, p.max_gap);
    if let Some(g) = gaps.first() {
        return Err(DemoError::Gap { from: seg.onset + g.from, to: seg.onset + g.to });
    }
    let path: Vec<nalgebra::Point2<f64>> = filled.into_iter().flatten().collect();
    if path.len() != frames.len() {
        return Err(DemoError::Gap { from: seg.onset, to: seg.offset });
    }
    let smoothed = if p.smoothing == 0.0 { path } else { smooth(&path, p.smoothing, p.width_frames).ok_or(DemoError::TooShort { frames: path.len() })? };
    Ok(Template {
        name: name.to_string(),
        units: Units::Px,
        frame: None,
        timing: timing(frames),
        path: smoothed.iter().map(|q| Point::<2>::new(q.x, q.y)).collect(),
        features,
    })
}

/// Each frame's time from the demonstration's first, in seconds, from the capture
/// stamps; unknown when the stamps do not increase (a camera that repeats them).
fn timing(frames: &[Stamped]) -> Timing {
    let Some(first) = frames.first() else { return Timing::None };
    if frames.windows(2).any(|w| w[1].stamp_ns <= w[0].stamp_ns) {
        return Timing::None;
    }
    Timing::T(frames.iter().map(|s| (s.stamp_ns - first.stamp_ns) as f64 * 1e-9).collect())
}

/// The scene's features from one frame's markers: every class but the hand's
/// that was seen, named by its class (the default correspondence: features of
/// the same name match across scenes).
pub fn marker_features(classes: &[ColorClass], markers: &[Option<Marker>], hand: usize) -> Vec<Feature<2>> {
    classes
        .iter()
        .zip(markers)
        .enumerate()
        .filter(|(k, _)| *k != hand)
        .filter_map(|(_, (c, m))| m.map(|m| Feature { name: c.name.clone(), pos: Point::<2>::new(m.x, m.y) }))
        .collect()
}
