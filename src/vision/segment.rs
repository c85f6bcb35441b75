//! Cutting a demonstration out of a marker track: it starts when the hand's
//! speed stays above one threshold for a few frames and ends when it stays below
//! another; frames where the hand was not seen, if few, neither start nor end it.

use super::track::Stamped;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentParams {
    /// Speed (pixels a second) above which the hand is moving.
    pub start_speed: f64,
    /// Speed below which it has stopped (below `start_speed`, so that noise at
    /// one threshold does not start and stop it by turns).
    pub stop_speed: f64,
    /// Frames the speed must stay above `start_speed` for an onset.
    pub start_frames: usize,
    /// Frames it must stay below `stop_speed` for an offset.
    pub stop_frames: usize,
    /// Consecutive unseen frames a demonstration survives.
    pub max_dropout: usize,
    /// A speed no hand reaches (pixels a second): the marker jumped (another
    /// hand came into view, or the marker was lost and found elsewhere). A jump
    /// ends a demonstration on the frame before it, and never starts one.
    pub jump_speed: f64,
}

impl Default for SegmentParams {
    fn default() -> Self {
        SegmentParams { start_speed: 40.0, stop_speed: 15.0, start_frames: 3, stop_frames: 5, max_dropout: 5, jump_speed: 2000.0 }
    }
}

/// A demonstration: frames `[onset, offset)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Segment {
    pub onset: usize,
    pub offset: usize,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    Still { above: usize, first: usize },
    Moving { below: usize, first: usize, unseen: usize, last_seen: usize },
}

/// Cuts demonstrations out of a track one frame at a time, as a recorder that
/// watches a live camera must: [`Segmenter::push`] says when a demonstration
/// has ended, the frame it is decided on. Frames are counted from the first pushed.
#[derive(Clone, Debug)]
pub struct Segmenter {
    params: SegmentParams,
    state: State,
    onset: usize,
    /// The last frame the hand was seen: its index, time and place.
    prev: Option<(usize, f64, nalgebra::Point2<f64>)>,
    /// The index of the next frame.
    i: usize,
}

impl Segmenter {
    pub fn new(params: SegmentParams) -> Self {
        Segmenter { params, state: State::Still { above: 0, first: 0 }, onset: 0, prev: None, i: 0 }
    }

    /// Whether a demonstration has begun and not yet ended; its onset frame.
    pub fn moving_since(&self) -> Option<usize> {
        matches!(self.state, State::Moving { .. }).then_some(self.onset)
    }

    /// Takes the next frame; a demonstration that ends with it.
    pub fn push(&mut self, s: &Stamped) -> Option<Segment> {
        let (i, p) = (self.i, self.params);
        self.i += 1;
        let t = s.stamp_ns as f64 * 1e-9;
        // the speed since the last frame the hand was seen (across a drop-out)
        let speed = match (s.point, self.prev) {
            (Some(q), Some((_, tp, pp))) if t > tp => Some((q - pp).norm() / (t - tp)),
            _ => None,
        };
        let seen_before = self.prev.map_or(i.saturating_sub(1), |(k, _, _)| k);
        if let Some(q) = s.point {
            self.prev = Some((i, t, q));
        }
        let mut ended = None;
        self.state = match (self.state, speed, s.point.is_some()) {
            (State::Still { .. }, Some(v), _) if v > p.jump_speed => State::Still { above: 0, first: 0 },
            (State::Moving { .. }, Some(v), true) if v > p.jump_speed => {
                ended = Some(Segment { onset: self.onset, offset: i });
                State::Still { above: 0, first: 0 }
            }
            (State::Still { above, first }, Some(v), _) if v > p.start_speed => {
                // the hand was moving from the last frame it was seen before the
                // first fast sample: an onset is always on a frame where it was seen
                let first = if above == 0 { seen_before } else { first };
                if above + 1 >= p.start_frames {
                    self.onset = first;
                    State::Moving { below: 0, first: 0, unseen: 0, last_seen: i }
                } else {
                    State::Still { above: above + 1, first }
                }
            }
            (State::Still { .. }, Some(_), _) => State::Still { above: 0, first: 0 },
            (still @ State::Still { .. }, None, _) => still,
            (State::Moving { below, first, .. }, Some(v), true) => {
                if v < p.stop_speed {
                    let first = if below == 0 { i } else { first };
                    if below + 1 >= p.stop_frames {
                        ended = Some(Segment { onset: self.onset, offset: first });
                        State::Still { above: 0, first: 0 }
                    } else {
                        State::Moving { below: below + 1, first, unseen: 0, last_seen: i }
                    }
                } else {
                    State::Moving { below: 0, first: 0, unseen: 0, last_seen: i }
                }
            }
            (State::Moving { below, first, unseen, last_seen }, _, seen) => {
                let unseen = if seen { 0 } else { unseen + 1 };
                if unseen > p.max_dropout {
                    ended = Some(Segment { onset: self.onset, offset: last_seen + 1 });
                    self.prev = None;
                    State::Still { above: 0, first: 0 }
                } else {
                    State::Moving { below, first, unseen, last_seen: if seen { i } else { last_seen } }
                }
            }
        };
        ended
    }

    /// The end of the track: a demonstration still going ends after its last seen frame.
    pub fn finish(&mut self) -> Option<Segment> {
        let State::Moving { last_seen, .. } = self.state else { return None };
        self.state = State::Still { above: 0, first: 0 };
        Some(Segment { onset: self.onset, offset: last_seen + 1 })
    }
}

/// Every demonstration in `track`. An onset is the first frame of the run of fast
/// frames; an offset the first frame of the run of slow ones (or the frame after
/// the last one seen, when the hand vanished for longer than `max_dropout`, or
/// the end of the track).
pub fn segments(track: &[Stamped], p: &SegmentParams) -> Vec<Segment> {
    let mut seg = Segmenter::new(*p);
    let mut out: Vec<Segment> = track.iter().filter_map(|s| seg.push(s)).collect();
    out.extend(seg.finish());
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point2;

    fn at(i: u64, x: f64) -> Stamped {
        Stamped { stamp_ns: i * 50_000_000, point: Some(Point2::new(x, 100.0)) }
    }

    #[test]
    fn a_marker_that_jumps_ends_a_demonstration_before_the_jump_and_starts_none() {
        // still, a jump (another hand comes into view), still, a 5 px a frame movement, a jump away
        let mut xs: Vec<f64> = vec![0.0; 10];
        xs.extend([300.0; 10]);
        xs.extend((1..=20).map(|k| 300.0 + 5.0 * k as f64));
        xs.extend([900.0; 10]);
        let track: Vec<Stamped> = xs.iter().enumerate().map(|(i, x)| at(i as u64, *x)).collect();
        assert_eq!(segments(&track, &SegmentParams::default()), vec![Segment { onset: 19, offset: 40 }]);
        // without the rule, the jump would be part of the demonstration
        let blind = SegmentParams { jump_speed: f64::INFINITY, ..SegmentParams::default() };
        assert_eq!(segments(&track, &blind)[0].offset, 41);
    }
}
