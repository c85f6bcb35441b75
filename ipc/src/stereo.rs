//! Left and right frames paired by capture time. Pure logic over anything that
//! has a capture time, so that it is tested without shared memory.

use std::collections::VecDeque;

/// Something stamped with a capture time in nanoseconds.
pub trait Stamped {
    fn stamp_ns(&self) -> u64;
}

impl Stamped for crate::frames::Frame {
    fn stamp_ns(&self) -> u64 {
        self.header().capture_ns
    }
}

/// Most frames one side holds while their partners are awaited, whatever the
/// rate and the hold (memory for them is taken once, when the pairer is made).
pub const MOST_HELD: usize = 256;

/// Holds each side's frames (each side's come in capture order) while a partner
/// may still come: until the side's newest frame is `hold_ns` past them. A new
/// frame pairs with the other side's held frame nearest it in capture time,
/// within the tolerance; a frame that can only meet frames further than that
/// from here on is dropped and counted. A side held up for less than the hold
/// (its camera thread stalled) loses no pair when it catches up; holding more
/// than one frame also keeps a side that runs a frame ahead from pairing its
/// frames with their partners' successors when the tolerance spans more than a
/// frame period (5 ms at 1 kHz).
pub struct StereoPairer<T> {
    tolerance_ns: u64,
    hold_ns: u64,
    /// Left, right; oldest first.
    held: [VecDeque<T>; 2],
    /// Frames dropped without a partner.
    pub unmatched: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Left,
    Right,
}

impl<T: Stamped> StereoPairer<T> {
    /// `hold_ns` is raised to the tolerance where it is less.
    pub fn new(tolerance_ns: u64, hold_ns: u64) -> Self {
        let held = std::array::from_fn(|_| VecDeque::with_capacity(MOST_HELD + 1));
        StereoPairer { tolerance_ns, hold_ns: hold_ns.max(tolerance_ns), held, unmatched: 0 }
    }

    /// Offers one frame; returns `(left, right)` when it completes a pair.
    pub fn push(&mut self, side: Side, frame: T) -> Option<(T, T)> {
        let t = frame.stamp_ns();
        let tol = self.tolerance_ns;
        let [left, right] = &mut self.held;
        let (mine, other) = match side {
            Side::Left => (left, right),
            Side::Right => (right, left),
        };
        // the other side's frames too old for this one are too old for any after it
        while other.front().is_some_and(|o| o.stamp_ns().saturating_add(tol) < t) {
            other.pop_front();
            self.unmatched += 1;
        }
        let nearest = other.iter().enumerate().filter(|(_, o)| o.stamp_ns().abs_diff(t) <= tol).min_by_key(|(_, o)| o.stamp_ns().abs_diff(t)).map(|(i, _)| i);
        let Some(i) = nearest else {
            // what the other side holds is all newer than the tolerance: so is what it will send
            if !other.is_empty() {
                self.unmatched += 1;
                return None;
            }
            mine.push_back(frame);
            while mine.len() > MOST_HELD || mine.front().is_some_and(|f| f.stamp_ns().saturating_add(self.hold_ns) < t) {
                mine.pop_front();
                self.unmatched += 1;
            }
            return None;
        };
        // frames older than the pair on either side would pair across it: never
        self.unmatched += (i + mine.len()) as u64;
        other.drain(..i);
        mine.clear();
        let o = other.pop_front()?;
        Some(match side {
            Side::Left => (frame, o),
            Side::Right => (o, frame),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    impl Stamped for u64 {
        fn stamp_ns(&self) -> u64 {
            *self
        }
    }

    #[test]
    fn frames_pair_within_the_tolerance_and_strays_are_counted() {
        let mut p = StereoPairer::new(5, 0);
        assert_eq!(p.push(Side::Left, 100), None);
        assert_eq!(p.push(Side::Right, 103), Some((100, 103)));
        // a right frame with no left partner in time, then a left that is too late for it
        assert_eq!(p.push(Side::Right, 200), None);
        assert_eq!(p.push(Side::Left, 230), None);
        assert_eq!(p.unmatched, 1, "the right frame at 200 can never pair");
        assert_eq!(p.push(Side::Right, 228), Some((230, 228)));
        // two lefts in a row: the first is replaced and counted
        assert_eq!(p.push(Side::Left, 300), None);
        assert_eq!(p.push(Side::Left, 333), None);
        assert_eq!(p.push(Side::Right, 335), Some((333, 335)));
        assert_eq!(p.unmatched, 2);
    }

    #[test]
    fn a_side_a_frame_ahead_pairs_each_frame_with_its_own_partner() {
        // 1 kHz, a tolerance of 5 ms: the left side runs two frames ahead of the right
        let ms = 1_000_000;
        let mut p = StereoPairer::new(5 * ms, 0);
        assert_eq!(p.push(Side::Left, ms), None);
        assert_eq!(p.push(Side::Left, 2 * ms), None);
        assert_eq!(p.push(Side::Left, 3 * ms), None);
        for k in 1..=3 {
            assert_eq!(p.push(Side::Right, k * ms), Some((k * ms, k * ms)));
        }
        // from here in step, whichever side comes first
        for k in 4..20 {
            let (a, b) = if k % 2 == 0 { (Side::Left, Side::Right) } else { (Side::Right, Side::Left) };
            assert_eq!(p.push(a, k * ms), None);
            assert_eq!(p.push(b, k * ms), Some((k * ms, k * ms)));
        }
        assert_eq!(p.unmatched, 0);
    }

    #[test]
    fn a_side_held_up_for_less_than_the_hold_loses_no_pair() {
        // 1 kHz, a 5 ms tolerance, a 25 ms hold: the right camera stalls for 20 frames, then catches up
        let ms = 1_000_000;
        let mut p = StereoPairer::new(5 * ms, 25 * ms);
        for k in 0..20 {
            assert_eq!(p.push(Side::Left, k * ms), None);
        }
        for k in 0..20 {
            assert_eq!(p.push(Side::Right, k * ms), Some((k * ms, k * ms)), "frame {k}");
        }
        assert_eq!(p.unmatched, 0);
    }

    #[test]
    fn frames_past_the_hold_are_let_go_and_counted() {
        let ms = 1_000_000;
        let mut p = StereoPairer::new(0, 10 * ms);
        for k in 0..=30 {
            assert_eq!(p.push(Side::Right, k * ms), None);
        }
        // 0..=19 ms are more than 10 ms behind the newest, 30 ms
        assert_eq!(p.unmatched, 20);
        // a left older than every right held is dropped, the rest pair
        assert_eq!(p.push(Side::Left, 15 * ms), None);
        assert_eq!(p.unmatched, 21);
        assert_eq!(p.push(Side::Left, 20 * ms), Some((20 * ms, 20 * ms)));
        assert_eq!(p.push(Side::Left, 21 * ms), Some((21 * ms, 21 * ms)));
        assert_eq!(p.unmatched, 21);
    }

    #[test]
    fn a_side_holds_at_most_its_room_whatever_the_hold() {
        let mut p = StereoPairer::new(0, u64::MAX);
        let room = p.held[1].capacity();
        let n = MOST_HELD as u64 + 3;
        for k in 0..n {
            assert_eq!(p.push(Side::Right, k), None);
        }
        assert_eq!(p.unmatched, 3);
        assert_eq!(p.held[1].len(), MOST_HELD);
        assert_eq!(p.push(Side::Left, 2), None, "the three oldest are gone");
        assert_eq!(p.push(Side::Left, 3), Some((3, 3)));
        assert_eq!(p.held[1].capacity(), room, "no more memory than was taken at first");
    }
}
