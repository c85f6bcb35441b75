//! A frame service per camera: a publish-subscribe service of `[u8]` pixels
//! with a [`FrameHeader`], and an event service of the same name so that a
//! subscriber sleeps until a frame is sent instead of polling.

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

use crate::header::{monotonic_ns, BadFrame, FrameHeader, PixelFormat};
use crate::IpcError;

/// Frames a subscriber's queue holds; the publisher overwrites the oldest when
/// it is full, so a slow subscriber loses frames instead of stalling anyone.
/// 16 ms at 1 kHz: at 1,000 stereo pairs/s for 10 minutes on 2 cores, 4 lost
/// 7 and 1 frames of 1,200,000 in two runs to a reader held up for up to 8 ms,
/// 16 none.
pub const QUEUE: usize = 16;
/// Most samples one take looks at: a queue's worth from each publisher, twice.
const TAKE_BUDGET: usize = 2 * QUEUE * MAX_PUBLISHERS;
/// Publishers one camera service admits (one live, plus room for a restarted one
/// while a dead one's slot is being reclaimed).
pub const MAX_PUBLISHERS: usize = 2;
pub const MAX_SUBSCRIBERS: usize = 16;

/// The service name of a camera: `mimic/frames/<camera>`.
pub fn service_name(camera: &str) -> Result<ServiceName, IpcError> {
    format!("{}{camera}", crate::PREFIX).as_str().try_into().map_err(|e| IpcError::new(format!("{camera:?} is not a camera name: {e:?}")))
}

/// A node that cleans up after dead nodes first, and leaves signals to its owner.
pub fn node() -> Result<Node<ipc::Service>, IpcError> {
    crate::inspect::remove_dead_nodes()?;
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| IpcError::new(format!("cannot create an iceoryx2 node: {e:?}")))
}

pub(crate) type FrameService = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [u8], FrameHeader>;
pub(crate) type EventService = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

pub(crate) fn open_services(node: &Node<ipc::Service>, camera: &str) -> Result<(FrameService, EventService), IpcError> {
    let name = service_name(camera)?;
    let frames = node
        .service_builder(&name)
        .publish_subscribe::<[u8]>()
        .user_header::<FrameHeader>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(QUEUE)
        .history_size(0)
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .open_or_create()
        .map_err(|e| IpcError::new(format!("{name}: cannot open the frame service: {e:?}")))?;
    let events = node.service_builder(&name).event().open_or_create().map_err(|e| IpcError::new(format!("{name}: cannot open the event service: {e:?}")))?;
    Ok((frames, events))
}

/// Publishes one camera's frames.
pub struct FramePublisher {
    publisher: Publisher<ipc::Service, [u8], FrameHeader>,
    notifier: Notifier<ipc::Service>,
    sequence: u64,
    _frames: FrameService,
    _events: EventService,
    _node: Node<ipc::Service>,
}

impl FramePublisher {
    /// Opens (or creates) the service of `camera` for frames of up to `max_bytes`
    /// (larger ones make the publisher grow its memory, once).
    pub fn open(camera: &str, max_bytes: usize) -> Result<Self, IpcError> {
        let node = node()?;
        let (frames, events) = open_services(&node, camera)?;
        let publisher = frames
            .publisher_builder()
            .initial_max_slice_len(max_bytes.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| IpcError::new(format!("{camera}: cannot create a publisher: {e:?}")))?;
        let notifier = events.notifier_builder().create().map_err(|e| IpcError::new(format!("{camera}: cannot create a notifier: {e:?}")))?;
        Ok(FramePublisher { publisher, notifier, sequence: 0, _frames: frames, _events: events, _node: node })
    }

    /// Loans shared memory for one frame described by `header`, lets `fill` write
    /// the pixels in place, stamps the sequence number (and, if `header` has no
    /// capture time, the time of sending), sends it and wakes the subscribers.
    /// Returns the sequence number.
    pub fn publish(&mut self, header: FrameHeader, fill: impl FnOnce(&mut [u8])) -> Result<u64, IpcError> {
        self.publish_pixels(header, Pixels::Fill(fill))
    }

    /// As [`FramePublisher::publish`], with the pixels copied from `pixels`, which
    /// must be as long as the header says: one pass over the frame where a fill
    /// writes over one zeroed first (a frame from a driver's buffer, a capture
    /// time in its header, is that much sooner with its subscribers).
    pub fn publish_copy(&mut self, header: FrameHeader, pixels: &[u8]) -> Result<u64, IpcError> {
        self.publish_pixels(header, Pixels::<fn(&mut [u8])>::Copy(pixels))
    }

    fn publish_pixels(&mut self, mut header: FrameHeader, pixels: Pixels<'_, impl FnOnce(&mut [u8])>) -> Result<u64, IpcError> {
        let len = usize::try_from(header.payload_len()).map_err(|_| IpcError::new("frame too large"))?;
        header.sequence = self.sequence;
        let stamp = header.capture_ns == 0;
        self.send(header, len, pixels, stamp)?;
        self.sequence = self.sequence.wrapping_add(1);
        Ok(header.sequence)
    }

    /// Sends `header` as it is with a payload of `len` bytes, whatever the header
    /// says; the sequence number does not advance. For testing what subscribers do
    /// with a lying header.
    pub fn publish_raw(&mut self, header: FrameHeader, len: usize, fill: impl FnOnce(&mut [u8])) -> Result<(), IpcError> {
        self.send(header, len, Pixels::Fill(fill), false)
    }

    fn send(&mut self, header: FrameHeader, len: usize, pixels: Pixels<'_, impl FnOnce(&mut [u8])>, stamp: bool) -> Result<(), IpcError> {
        if let Pixels::Copy(from) = &pixels {
            if from.len() != len {
                return Err(IpcError::new(format!("the header says {len} bytes of pixels, {} were given", from.len())));
            }
        }
        let mut sample = self.publisher.loan_slice_uninit(len).map_err(|e| IpcError::new(format!("cannot loan {len} bytes: {e:?}")))?;
        *sample.user_header_mut() = header;
        let mut sample = match pixels {
            // `len` long, checked above (`write_from_slice` would panic)
            Pixels::Copy(from) => sample.write_from_slice(from),
            Pixels::Fill(fill) => {
                // Shared memory is zeroed by nothing: write every byte before it is read.
                for b in sample.payload_mut().iter_mut() {
                    b.write(0);
                }
                // SAFETY: every byte was just initialised.
                let mut sample = unsafe { sample.assume_init() };
                fill(sample.payload_mut());
                sample
            }
        };
        if stamp {
            sample.user_header_mut().capture_ns = monotonic_ns();
        }
        sample.send().map_err(|e| IpcError::new(format!("send failed: {e:?}")))?;
        self.notifier.notify().map_err(|e| IpcError::new(format!("notify failed: {e:?}")))?;
        Ok(())
    }
}

/// Where a frame's pixels come from: written by a fill into zeroed memory, or copied.
enum Pixels<'a, F> {
    Fill(F),
    Copy(&'a [u8]),
}

/// What a subscriber has seen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SubscriberStats {
    /// Frames handed to the caller.
    pub delivered: u64,
    /// Frames never handed over: overwritten in the queue or skipped for a newer
    /// one (counted from gaps in the sequence numbers).
    pub dropped: u64,
    /// Frames whose header disagreed with itself or with the payload.
    pub malformed: u64,
    /// Times the sequence number went back: a publisher restarted, or two
    /// publishers share the camera (then their gaps are not counted as drops).
    pub sequence_restarts: u64,
}

/// One frame, pixels still in shared memory: valid while it is held.
pub struct Frame {
    sample: Sample<ipc::Service, [u8], FrameHeader>,
    format: PixelFormat,
}

impl Frame {
    pub fn header(&self) -> &FrameHeader {
        self.sample.user_header()
    }

    pub fn format(&self) -> PixelFormat {
        self.format
    }

    pub fn pixels(&self) -> &[u8] {
        self.sample.payload()
    }
}

/// Subscribes to one camera with "latest frame" semantics.
pub struct FrameSubscriber {
    camera: String,
    subscriber: Subscriber<ipc::Service, [u8], FrameHeader>,
    listener: Listener<ipc::Service>,
    stats: SubscriberStats,
    last: Option<u64>,
    /// Sequence restarts since the last 100 frames in order, and those frames.
    recent_restarts: u32,
    forward: u32,
    _frames: FrameService,
    _events: EventService,
    _node: Node<ipc::Service>,
}

impl FrameSubscriber {
    pub fn open(camera: &str) -> Result<Self, IpcError> {
        let node = node()?;
        let (frames, events) = open_services(&node, camera)?;
        let subscriber =
            frames.subscriber_builder().buffer_size(QUEUE).create().map_err(|e| IpcError::new(format!("{camera}: cannot create a subscriber: {e:?}")))?;
        let listener = events.listener_builder().create().map_err(|e| IpcError::new(format!("{camera}: cannot create a listener: {e:?}")))?;
        Ok(FrameSubscriber {
            camera: camera.to_string(),
            subscriber,
            listener,
            stats: SubscriberStats::default(),
            last: None,
            recent_restarts: 0,
            forward: 0,
            _frames: frames,
            _events: events,
            _node: node,
        })
    }

    pub fn stats(&self) -> SubscriberStats {
        self.stats
    }

    /// The newest good frame, waiting up to `timeout` for one (asleep, on the event
    /// service); `None` if none came. Older queued frames are released and counted.
    pub fn latest(&mut self, timeout: Duration) -> Result<Option<Frame>, IpcError> {
        self.next(timeout, Duration::ZERO)
    }

    /// As [`FrameSubscriber::latest`], but frames are taken in order while the
    /// oldest queued one is at most `lag` past its capture: a reader held up for a
    /// moment catches up instead of losing what queued meanwhile, and one that has
    /// fallen further behind still skips to the newest.
    pub fn next(&mut self, timeout: Duration, lag: Duration) -> Result<Option<Frame>, IpcError> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(frame) = self.take(lag)? {
                return Ok(Some(frame));
            }
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            // One notification a wake, not all: taking all would end each wake with a
            // receive that finds none, after switching the socket to non-blocking and
            // back (three system calls between the frame's arrival and its reading).
            // A notification left over wakes the next wait at once, and the samples are
            // looked at again either way.
            self.listener.timed_wait_one(left).map_err(|e| IpcError::new(format!("waiting for a frame: {e:?}")))?;
        }
    }

    /// As [`FrameSubscriber::next`], but spinning on the queue instead of
    /// sleeping on the event service: a core kept busy for the wake-up's latency.
    /// The notifications are still taken, so that the publisher's never fill up.
    pub fn next_spinning(&mut self, timeout: Duration, lag: Duration) -> Result<Option<Frame>, IpcError> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(frame) = self.take(lag)? {
                self.listener.try_wait_all(|_| {}).map_err(|e| IpcError::new(format!("taking the notifications: {e:?}")))?;
                return Ok(Some(frame));
            }
            if std::time::Instant::now() >= deadline {
                return Ok(None);
            }
            std::hint::spin_loop();
        }
    }

    /// Takes queued frames, oldest first, until one is at most `lag` past its
    /// capture or none is left: the frame it stopped at, the ones before it
    /// released and counted.
    fn take(&mut self, lag: Duration) -> Result<Option<Frame>, IpcError> {
        let lag_ns = lag.as_nanos().min(u64::MAX as u128) as u64;
        let mut held: Option<Frame> = None;
        // Samples looked at in one call: publishers that send faster than they are
        // taken (or send only what is refused) cannot keep a call from returning.
        let mut budget = TAKE_BUDGET;
        while held.as_ref().is_none_or(|f| monotonic_ns().saturating_sub(f.header().capture_ns) > lag_ns) {
            let Some(next) = self.receive_good(&mut budget)? else { break };
            if held.replace(next).is_some() {
                self.stats.dropped += 1;
            }
        }
        if held.is_some() {
            self.stats.delivered += 1;
        }
        Ok(held)
    }

    /// The next queued frame whose header agrees with its pixels (the others are counted).
    fn receive_good(&mut self, budget: &mut usize) -> Result<Option<Frame>, IpcError> {
        while *budget > 0 {
            *budget -= 1;
            let Some(sample) = self.subscriber.receive().map_err(|e| IpcError::new(format!("receive failed: {e:?}")))? else { break };
            let header = *sample.user_header();
            match header.check(sample.payload().len()) {
                Ok(format) => {
                    self.count(&header);
                    return Ok(Some(Frame { sample, format }));
                }
                Err(e) => {
                    self.stats.malformed += 1;
                    log_bad(&e);
                }
            }
        }
        Ok(None)
    }

    /// Counts the frames a sequence gap says were lost. A sequence that goes back
    /// (a restarted publisher) starts the count afresh; one that keeps going back
    /// is two publishers on one camera, whose gaps are no drops: said once, loudly.
    fn count(&mut self, header: &FrameHeader) {
        if let Some(seq) = self.last {
            if header.sequence <= seq {
                self.stats.sequence_restarts += 1;
                self.recent_restarts += 1;
                if self.recent_restarts == INTERLEAVED {
                    tracing::warn!("{}: frame sequence numbers keep going back: two publishers on one camera?", self.camera);
                }
            } else {
                self.forward += 1;
                if self.forward >= 100 {
                    (self.forward, self.recent_restarts) = (0, 0);
                }
                if self.recent_restarts < INTERLEAVED {
                    self.stats.dropped = self.stats.dropped.saturating_add(lost_between(seq, header.sequence));
                }
            }
        }
        self.last = Some(header.sequence);
    }
}

/// Sequence restarts within 100 frames that mean two publishers, not one restarted.
const INTERLEAVED: u32 = 3;

/// Frames lost between sequence numbers `last` and `next`: none when `next` goes
/// back (a restart) or when `last` is the largest there is (a lying header).
fn lost_between(last: u64, next: u64) -> u64 {
    next.saturating_sub(last.saturating_add(1))
}

fn log_bad(e: &BadFrame) {
    tracing::debug!("frame dropped: {e}");
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera of this test process's own, with a publisher and a subscriber on it.
    fn camera(name: &str) -> (String, FramePublisher, FrameSubscriber) {
        let camera = format!("{name}-{}", std::process::id());
        let publisher = FramePublisher::open(&camera, 16).unwrap();
        let subscriber = FrameSubscriber::open(&camera).unwrap();
        (camera, publisher, subscriber)
    }

    #[test]
    fn two_publishers_on_one_camera_are_told_apart_from_lost_frames() {
        let camera = format!("two-publishers-{}", std::process::id());
        let (mut a, mut b) = (FramePublisher::open(&camera, 16).unwrap(), FramePublisher::open(&camera, 16).unwrap());
        let mut sub = FrameSubscriber::open(&camera).unwrap();
        b.sequence = 5000;
        let header = FrameHeader::new(4, 4, None, PixelFormat::Mono8, 0);
        for _ in 0..20 {
            a.publish(header, |px| px.fill(1)).unwrap();
            assert!(sub.latest(Duration::from_secs(1)).unwrap().is_some());
            b.publish(header, |px| px.fill(2)).unwrap();
            assert!(sub.latest(Duration::from_secs(1)).unwrap().is_some());
        }
        let s = sub.stats();
        assert!(s.sequence_restarts >= 19, "{s:?}");
        // the first gaps count before the pattern is plain; the rest do not
        assert!(s.dropped < 3 * 5000, "{s:?}");
    }

    #[test]
    fn queued_frames_are_taken_in_turn_within_the_lag_and_the_newest_past_it() {
        let (_, mut publisher, mut sub) = camera("lag");
        let send = |p: &mut FramePublisher, age: Duration| {
            let stamp = monotonic_ns() - age.as_nanos() as u64;
            let header = FrameHeader { capture_ns: stamp, ..FrameHeader::new(4, 4, None, PixelFormat::Mono8, 0) };
            p.publish(header, |px| px.fill(1)).unwrap()
        };
        let wait = Duration::from_secs(1);
        // three fresh frames: within a second's lag, each in turn
        let sent: Vec<u64> = (0..3).map(|_| send(&mut publisher, Duration::ZERO)).collect();
        let got: Vec<u64> = (0..3).map(|_| sub.next(wait, wait).unwrap().unwrap().header().sequence).collect();
        assert_eq!(got, sent);
        assert_eq!(sub.stats().dropped, 0);
        // three frames 50 ms old: past a 10 ms lag, only the newest
        let sent: Vec<u64> = (0..3).map(|_| send(&mut publisher, Duration::from_millis(50))).collect();
        assert_eq!(sub.next(wait, Duration::from_millis(10)).unwrap().unwrap().header().sequence, sent[2]);
        assert_eq!(sub.stats().dropped, 2);
        // two old frames and a fresh one: the old ones are passed over for it
        send(&mut publisher, Duration::from_millis(50));
        send(&mut publisher, Duration::from_millis(50));
        let fresh = send(&mut publisher, Duration::ZERO);
        assert_eq!(sub.next(wait, Duration::from_millis(10)).unwrap().unwrap().header().sequence, fresh);
        assert_eq!(sub.stats().dropped, 4);
        // `latest` is a lag of nothing: the newest of fresh frames
        let sent: Vec<u64> = (0..3).map(|_| send(&mut publisher, Duration::ZERO)).collect();
        assert_eq!(sub.latest(wait).unwrap().unwrap().header().sequence, sent[2]);
        assert_eq!(sub.stats().dropped, 6);
        assert!(sub.next(Duration::from_millis(20), wait).unwrap().is_none());
    }

    #[test]
    fn notifications_left_from_frames_taken_without_a_wait_neither_end_a_wait_early_nor_hide_a_frame() {
        let (camera, mut publisher, mut sub) = camera("leftover");
        let header = FrameHeader::new(4, 4, None, PixelFormat::Mono8, 0);
        // a hundred frames, each with its notification, taken in one go without a wait
        let sent: Vec<u64> = (0..100).map(|_| publisher.publish(header, |px| px.fill(1)).unwrap()).collect();
        assert_eq!(sub.latest(Duration::from_secs(1)).unwrap().unwrap().header().sequence, sent[99]);
        // the hundred notifications wake the wait at once, but it waits out its time
        let wait = Duration::from_millis(300);
        let t = std::time::Instant::now();
        assert!(sub.next(wait, wait).unwrap().is_none());
        assert!(t.elapsed() >= wait, "the wait ended after {:?}", t.elapsed());
        // and a frame sent while it waits is taken (from a publisher of its own, which
        // lives until then: one is bound to its thread, and one gone takes its frames)
        drop(publisher);
        let (done, finish) = std::sync::mpsc::channel::<()>();
        let sender = std::thread::spawn(move || {
            let mut publisher = FramePublisher::open(&camera, 16).unwrap();
            std::thread::sleep(Duration::from_millis(100));
            publisher.publish(header, |px| px.fill(2)).unwrap();
            let _ = finish.recv();
        });
        let got = sub.next(Duration::from_secs(10), wait).unwrap().map(|f| f.pixels()[0]);
        drop(done);
        sender.join().unwrap();
        assert_eq!(got, Some(2));
    }

    #[test]
    fn copied_pixels_arrive_as_given_and_a_length_the_header_does_not_say_is_refused() {
        let (_, mut publisher, mut sub) = camera("copy");
        let header = FrameHeader::new(4, 2, None, PixelFormat::Rgb8, 0);
        let pixels: Vec<u8> = (0..24).collect();
        let wait = Duration::from_secs(1);
        let sent = publisher.publish_copy(header, &pixels).unwrap();
        let frame = sub.next(wait, wait).unwrap().unwrap();
        assert_eq!((frame.header().sequence, frame.pixels()), (sent, &pixels[..]));
        assert!(frame.header().capture_ns > 0, "stamped when the header had no capture time");
        drop(frame);
        for wrong in [&pixels[..23], &[0u8; 25][..], &[][..]] {
            let e = publisher.publish_copy(header, wrong).unwrap_err().to_string();
            assert!(e.contains("the header says 24 bytes of pixels"), "{e}");
        }
        // nothing was sent for them, and the sequence went on from the frame before
        assert!(sub.next(Duration::from_millis(50), wait).unwrap().is_none());
        assert_eq!(publisher.publish_copy(header, &pixels).unwrap(), sent + 1);
        assert_eq!(sub.next(wait, wait).unwrap().unwrap().header().sequence, sent + 1);
        assert_eq!(sub.stats().dropped, 0);
    }

    #[test]
    fn a_full_queue_loses_its_oldest_frames_and_counts_them() {
        let (_, mut publisher, mut sub) = camera("full");
        let header = FrameHeader::new(4, 4, None, PixelFormat::Mono8, 0);
        let wait = Duration::from_secs(1);
        // one frame read first: the gaps after it are what count as lost
        publisher.publish(header, |px| px.fill(1)).unwrap();
        assert!(sub.next(wait, wait).unwrap().is_some());
        let sent: Vec<u64> = (0..QUEUE + 3).map(|_| publisher.publish(header, |px| px.fill(1)).unwrap()).collect();
        let got: Vec<u64> = (0..QUEUE).map(|_| sub.next(wait, wait).unwrap().unwrap().header().sequence).collect();
        assert_eq!(got, sent[3..], "the {QUEUE} newest, in turn");
        assert_eq!(sub.stats().dropped, 3);
    }

    #[test]
    fn sequence_gaps_count_lost_frames_without_overflow() {
        assert_eq!(lost_between(4, 5), 0);
        assert_eq!(lost_between(4, 9), 4);
        assert_eq!(lost_between(9, 0), 0, "a restarted publisher");
        assert_eq!(lost_between(u64::MAX, 0), 0);
        assert_eq!(lost_between(u64::MAX, u64::MAX), 0);
        assert_eq!(lost_between(0, u64::MAX), u64::MAX - 1);
    }
}
