//! Left and right frames paired by capture time. Pure logic over anything that
//! has a capture time, so that it is tested without shared memory.

/// Something stamped with a capture time in nanoseconds.
pub trait Stamped {
    fn stamp_ns(&self) -> u64;
}

impl Stamped for crate::frames::Frame {
    fn stamp_ns(&self) -> u64 {
        self.header().capture_ns
    }
}

/// Holds at most one frame per side. A new frame pairs with the other side's
/// held frame when their capture times are within the tolerance; otherwise the
/// older of the two can never be paired (times only grow) and is dropped.
pub struct StereoPairer<T> {
    tolerance_ns: u64,
    left: Option<T>,
    right: Option<T>,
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
        StereoPairer { tolerance_ns, left: None, right: None, unmatched: 0 }
    }

    /// Offers one frame; returns `(left, right)` when it completes a pair.
    pub fn push(&mut self, side: Side, frame: T) -> Option<(T, T)> {
        let (mine, other) = match side {
            Side::Left => (&mut self.left, &mut self.right),
            Side::Right => (&mut self.right, &mut self.left),
        };
        if mine.replace(frame).is_some() {
            self.unmatched += 1;
        }
        let (a, b) = (mine.as_ref()?.stamp_ns(), other.as_ref()?.stamp_ns());
        if a.abs_diff(b) <= self.tolerance_ns {
            let (m, o) = (mine.take()?, other.take()?);
            return Some(match side {
                Side::Left => (m, o),
                Side::Right => (o, m),
            });
        }
        // The older one will only ever meet newer frames: drop it.
        if a < b {
            mine.take();
        } else {
            other.take();
        }
        self.unmatched += 1;
        None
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
}
