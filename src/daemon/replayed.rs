//! `<name>/tracks:i` in place of the cameras: a recording of `tracks:o` played
//! back. Each camera's tracks arrive as the camera threads wrote them, and a
//! `pair L R` line for each stereo pair the daemon made of them, in the order it
//! made them; the observations go to the loop pair by pair, as recorded, so that
//! the loop's pairing (which depends on the order two threads delivered in)
//! pairs exactly what it paired live. A recording without pair lines is passed
//! on as it comes.

use std::collections::VecDeque;
use std::sync::atomic::Ordering;
use std::sync::Arc;

use crossbeam_channel::Sender;
use mimic_ipc::header::monotonic_ns;
use mimic_protocol::bottle::{Bottle, Limits, Value};
use mimic_protocol::port::{Incoming, Port};

use super::camera::{observation_from, CameraStats};
use super::tracking::Observation;

/// Observations held at the start before a recording counts as one without pair lines.
const WAIT_FOR_PAIRS: usize = 16;
/// Observations (and pairs) held waiting for their match; older ones were never paired.
const HOLD: usize = 256;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    Unknown,
    Paired,
    Unpaired,
}

/// Puts a recording's observations in the order of its pairs.
#[derive(Debug)]
pub struct Matcher {
    mode: Mode,
    /// In arrival order.
    held: VecDeque<Observation>,
    pending: VecDeque<(u64, u64)>,
}

impl Default for Matcher {
    fn default() -> Self {
        Matcher { mode: Mode::Unknown, held: VecDeque::with_capacity(HOLD + 1), pending: VecDeque::with_capacity(HOLD + 1) }
    }
}

impl Matcher {
    /// One camera's observation; what may go to the loop now is pushed on `out`.
    pub fn observation(&mut self, o: Observation, out: &mut Vec<Observation>) {
        if self.mode == Mode::Unpaired {
            out.push(o);
            return;
        }
        self.held.push_back(o);
        if self.held.len() > HOLD {
            self.held.pop_front();
        }
        if self.mode == Mode::Unknown && self.held.len() >= WAIT_FOR_PAIRS {
            self.mode = Mode::Unpaired;
            out.extend(self.held.drain(..));
            return;
        }
        self.release(out);
    }

    /// The daemon paired frame `l` of the left camera with frame `r` of the right.
    pub fn pair(&mut self, l: u64, r: u64, out: &mut Vec<Observation>) {
        if self.mode == Mode::Unpaired {
            return;
        }
        self.mode = Mode::Paired;
        self.pending.push_back((l, r));
        if self.pending.len() > HOLD {
            self.pending.pop_front();
        }
        self.release(out);
    }

    fn release(&mut self, out: &mut Vec<Observation>) {
        while let Some(&(l, r)) = self.pending.front() {
            let find = |camera: usize, seq: u64| self.held.iter().position(|o| o.camera == camera && o.sequence == seq);
            let (Some(il), Some(ir)) = (find(0, l), find(1, r)) else {
                // a frame its camera has sent a later one than will never come (it was
                // before the recording began, or lost): the pair is let go, not waited on
                let gone = |camera: usize, seq: u64| find(camera, seq).is_none() && self.held.iter().any(|o| o.camera == camera && o.sequence > seq);
                if gone(0, l) || gone(1, r) {
                    self.pending.pop_front();
                    continue;
                }
                return;
            };
            let (left, right) = (self.held[il], self.held[ir]);
            // what came before them from the same camera was never paired
            self.held.retain(|o| (o.camera == 0 && o.sequence > l) || (o.camera == 1 && o.sequence > r));
            out.push(left);
            out.push(right);
            self.pending.pop_front();
        }
    }
}

/// `pair L R`, as the loop writes it on `tracks:o` for each stereo pair.
pub fn pair_bottle(l: &Observation, r: &Observation) -> Bottle {
    Bottle(vec![Value::String("pair".into()), Value::Int64(l.sequence as i64), Value::Int64(r.sequence as i64)])
}

/// Serves `<name>/tracks:i`: each camera's track counts as a frame of that camera,
/// goes out on `tracks:o` again as the camera threads write it, and to the loop
/// in the order of the recording's pairs; anything else is counted as malformed.
pub async fn tracks_in(
    mut inbox: tokio::sync::mpsc::Receiver<Incoming>,
    out: Sender<Observation>,
    tracks: Arc<Port>,
    stats: Vec<Arc<CameraStats>>,
    names: Vec<String>,
) {
    let limits = Limits::default();
    let mut matcher = Matcher::default();
    let mut ready = Vec::new();
    while let Some(m) = inbox.recv().await {
        let Ok(b) = m.bottle(&limits) else {
            stats[0].malformed.fetch_add(1, Ordering::Relaxed);
            continue;
        };
        match b.0.first().and_then(Value::as_str) {
            // the stereo hand is the daemon's own to make
            Some("hand") => continue,
            Some("pair") => match (b.0.get(1).and_then(Value::as_i64), b.0.get(2).and_then(Value::as_i64)) {
                (Some(l), Some(r)) if l >= 0 && r >= 0 => matcher.pair(l as u64, r as u64, &mut ready),
                _ => {
                    stats[0].malformed.fetch_add(1, Ordering::Relaxed);
                    continue;
                }
            },
            _ => match observation_from(&b, &names, monotonic_ns()) {
                Ok(o) => {
                    stats[o.camera].frames.fetch_add(1, Ordering::Relaxed);
                    if tracks.output_count() > 0 {
                        tracks.write(&b, None);
                    }
                    matcher.observation(o, &mut ready);
                }
                Err(e) => {
                    stats[0].malformed.fetch_add(1, Ordering::Relaxed);
                    tracing::debug!("tracks:i: {e}: {}", mimic_protocol::text::to_text(&b));
                    continue;
                }
            },
        }
        for o in ready.drain(..) {
            if out.try_send(o).is_err() {
                stats[o.camera].dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(camera: usize, sequence: u64) -> Observation {
        Observation { camera, stamp_ns: sequence * 50_000_000, sequence, tracked_ns: 0, points: [None; super::super::tracking::MAX_MARKERS], classes: 1 }
    }

    fn ids(out: &[Observation]) -> Vec<(usize, u64)> {
        out.iter().map(|o| (o.camera, o.sequence)).collect()
    }

    #[test]
    fn observations_go_out_in_the_order_of_the_recorded_pairs() {
        let mut m = Matcher::default();
        let mut out = Vec::new();
        // the left camera ran ahead, and its frame 1 was never paired; a pair line
        // may come before the observations it names
        for (c, s) in [(0, 1), (0, 2), (1, 1)] {
            m.observation(obs(c, s), &mut out);
        }
        m.pair(2, 1, &mut out);
        assert_eq!(ids(&out), [(0, 2), (1, 1)]);
        out.clear();
        m.pair(3, 2, &mut out);
        assert!(out.is_empty());
        m.observation(obs(1, 2), &mut out);
        m.observation(obs(0, 3), &mut out);
        assert_eq!(ids(&out), [(0, 3), (1, 2)]);
        // held frames never paired do not pile up
        for s in 10..(10 + 3 * HOLD as u64) {
            m.observation(obs(0, s), &mut out);
        }
        assert!(m.held.len() <= HOLD);
    }

    #[test]
    fn a_pair_whose_frames_came_before_the_recording_holds_up_nothing() {
        let mut m = Matcher::default();
        let mut out = Vec::new();
        // the recording began between frame 4's tracks and its pair line
        m.pair(4, 4, &mut out);
        for (c, s) in [(0, 5), (1, 5)] {
            m.observation(obs(c, s), &mut out);
        }
        m.pair(5, 5, &mut out);
        assert_eq!(ids(&out), [(0, 5), (1, 5)]);
    }

    #[test]
    fn a_recording_without_pair_lines_is_passed_on_as_it_comes() {
        let mut m = Matcher::default();
        let mut out = Vec::new();
        for s in 0..WAIT_FOR_PAIRS as u64 {
            m.observation(obs((s % 2) as usize, s / 2), &mut out);
        }
        assert_eq!(out.len(), WAIT_FOR_PAIRS, "held until it is clear there are no pairs, then all of them");
        m.observation(obs(0, 99), &mut out);
        m.pair(99, 99, &mut out);
        assert_eq!(out.len(), WAIT_FOR_PAIRS + 1);
    }
}
