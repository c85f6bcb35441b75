//! The connections a server serves, and which one makes room when a new one
//! comes at the limit: the one silent longest, one waiting for its answer only
//! when every other is. Refusing newcomers instead would let a crowd of silent
//! peers lock everyone out, a `stop` sent to the daemon included.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::Notify;

/// The connections being served, at most `max` of them.
pub struct Crowd {
    max: usize,
    start: Instant,
    seats: Mutex<Vec<Arc<Seat>>>,
    next: AtomicU64,
}

/// One connection's place in the crowd.
pub struct Seat {
    id: u64,
    pub peer: SocketAddr,
    start: Instant,
    /// When a byte last came, or an answer went, in ms since the crowd began.
    last: AtomicU64,
    /// Waiting for its answer: let go last.
    waiting: AtomicBool,
    asked: AtomicBool,
    leave: Notify,
}

/// The connection a newcomer took the place of.
pub struct MadeRoom {
    pub peer: SocketAddr,
    pub silent: Duration,
}

impl Crowd {
    pub fn new(max: usize) -> Arc<Crowd> {
        Arc::new(Crowd { max, start: Instant::now(), seats: Mutex::new(Vec::new()), next: AtomicU64::new(0) })
    }

    /// Seats `peer`. At the limit, the seat silent longest is asked to leave and
    /// named; with no room to make (a limit of 0), `None`.
    pub fn seat(self: &Arc<Self>, peer: SocketAddr) -> Option<(Seated, Option<MadeRoom>)> {
        let mut seats = self.seats.lock().ok()?;
        let mut made = None;
        let staying = seats.iter().filter(|s| !s.asked.load(Ordering::Relaxed)).count();
        if staying >= self.max {
            let stalest = seats
                .iter()
                .filter(|s| !s.asked.load(Ordering::Relaxed))
                .min_by_key(|s| (s.waiting.load(Ordering::Relaxed), s.last.load(Ordering::Relaxed)))?;
            stalest.asked.store(true, Ordering::Relaxed);
            stalest.leave.notify_one();
            made = Some(MadeRoom { peer: stalest.peer, silent: stalest.silent() });
        }
        let seat = Arc::new(Seat {
            id: self.next.fetch_add(1, Ordering::Relaxed),
            peer,
            start: self.start,
            last: AtomicU64::new(0),
            waiting: AtomicBool::new(false),
            asked: AtomicBool::new(false),
            leave: Notify::new(),
        });
        seat.touch();
        seats.push(seat.clone());
        Some((Seated { crowd: self.clone(), seat }, made))
    }

    /// Connections being served (those asked to leave, until they have).
    pub fn len(&self) -> usize {
        self.seats.lock().map(|s| s.len()).unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl Seat {
    /// The connection did something: it is not silent.
    pub fn touch(&self) {
        self.last.store(self.start.elapsed().as_millis() as u64, Ordering::Relaxed);
    }

    fn silent(&self) -> Duration {
        self.start.elapsed().saturating_sub(Duration::from_millis(self.last.load(Ordering::Relaxed)))
    }

    /// Marks the connection as waiting for its answer until the guard is dropped.
    pub fn waiting(&self) -> Waiting<'_> {
        self.waiting.store(true, Ordering::Relaxed);
        Waiting(self)
    }

    /// Resolves once a newcomer has taken this seat's place.
    pub async fn asked_to_leave(&self) {
        self.leave.notified().await
    }
}

/// See [`Seat::waiting`].
pub struct Waiting<'a>(&'a Seat);

impl Drop for Waiting<'_> {
    fn drop(&mut self) {
        self.0.waiting.store(false, Ordering::Relaxed);
        self.0.touch();
    }
}

/// A seat held for as long as its connection is served.
pub struct Seated {
    crowd: Arc<Crowd>,
    pub seat: Arc<Seat>,
}

impl Drop for Seated {
    fn drop(&mut self) {
        if let Ok(mut seats) = self.crowd.seats.lock() {
            seats.retain(|s| s.id != self.seat.id);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn peer(n: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], n))
    }

    #[test]
    fn the_newcomer_takes_the_place_of_the_one_silent_longest_and_one_waiting_last() {
        let crowd = Crowd::new(3);
        let pause = || std::thread::sleep(Duration::from_millis(5));
        let a = crowd.seat(peer(1)).expect("a").0;
        pause();
        let b = crowd.seat(peer(2)).expect("b").0;
        pause();
        let c = crowd.seat(peer(3)).expect("c").0;
        pause();
        a.seat.touch();
        let _waiting = b.seat.waiting();
        pause();
        // a spoke last, b waits for its answer: c, silent longest of those not waiting
        let (_d, made) = crowd.seat(peer(4)).expect("d");
        assert_eq!(made.map(|m| m.peer), Some(peer(3)));
        assert!(c.seat.asked.load(Ordering::Relaxed));
        pause();
        // c has not gone yet, and is not asked twice: a is next
        let (_e, made) = crowd.seat(peer(5)).expect("e");
        assert_eq!(made.map(|m| m.peer), Some(peer(1)));
        // b still waits: d, newer than b, goes before it
        let (_f, made) = crowd.seat(peer(6)).expect("f");
        assert_eq!(made.map(|m| m.peer), Some(peer(4)));
        drop((a, c));
        assert_eq!(crowd.len(), 4, "those asked stay until they have gone");
    }

    #[test]
    fn one_waiting_goes_when_every_other_waits_too() {
        let crowd = Crowd::new(1);
        let a = crowd.seat(peer(1)).expect("a").0;
        let _waiting = a.seat.waiting();
        let (_b, made) = crowd.seat(peer(2)).expect("b");
        assert_eq!(made.map(|m| m.peer), Some(peer(1)));
    }

    #[test]
    fn a_crowd_of_none_seats_no_one() {
        assert!(Crowd::new(0).seat(peer(1)).is_none());
    }
}
