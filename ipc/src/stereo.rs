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

/// Frames one side may hold while its partners are awaited.
pub const HELD: usize = 8;

/// Holds a few frames per side (each side's come in capture order). A new
/// frame pairs with the other side's held frame nearest it in capture time,
/// within the tolerance; a frame that can only meet frames further than that
/// from here on is dropped and counted. Holding more than one frame a side
/// keeps a side that runs a frame ahead from pairing its frames with their
/// partners' successors when the tolerance spans more than a frame period
/// (5 ms at 1 kHz).
pub struct StereoPairer<T> {
    tolerance_ns: u64,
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
    pub fn new(tolerance_ns: u64) -> Self {
        StereoPairer { tolerance_ns, held: std::array::from_fn(|_| VecDeque::with_capacity(HELD + 1)), unmatched: 0 }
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
            if mine.len() > HELD {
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
        let mut p = StereoPairer::new(5);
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
        let mut p = StereoPairer::new(5 * ms);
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
    fn a_side_held_up_longer_than_its_room_loses_its_oldest_frames() {
        let mut p = StereoPairer::new(0);
        for k in 0..HELD as u64 + 3 {
            assert_eq!(p.push(Side::Right, k), None);
        }
        assert_eq!(p.unmatched, 3);
        // the three oldest rights are gone; a left older than every right held is dropped, the rest pair
        assert_eq!(p.push(Side::Left, 1), None);
        assert_eq!(p.unmatched, 4);
        assert_eq!(p.push(Side::Left, 3), Some((3, 3)));
        assert_eq!(p.push(Side::Left, 4), Some((4, 4)));
        assert_eq!(p.unmatched, 4);
    }
}
