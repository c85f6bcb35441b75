//! Camera inputs: one thread a camera that waits only on its frame source
//! (iceoryx2 shared memory, or a YARP image port's inbox), tracks each frame
//! where it lies, hands the observation on without blocking (a full channel
//! drops it, counted) and writes it on `<name>/tracks:o` when someone reads.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TrySendError};
use mimic_ipc::frames::FrameSubscriber;
use mimic_ipc::header::{monotonic_ns, PixelFormat};
use mimic_protocol::bottle::{Bottle, Value};
use mimic_protocol::image::{ImageHeader, PixelCode, HEADER_LEN};
use mimic_protocol::port::{Incoming, Port};

use super::tracking::{Observation, TrackStage, MAX_MARKERS};
use crate::vision::{ImageView, Layout};

/// Where one camera's frames come from.
pub enum FrameSource {
    /// The iceoryx2 service `mimic/frames/<name>`; `spin`: wait for frames spinning;
    /// `lag`: how far behind a queued frame may be and still be tracked in turn.
    Iceoryx2 { service: String, spin: bool, lag: Duration },
    /// What a YARP image port receives, bridged from its inbox.
    Yarp(Receiver<Incoming>),
}

/// What a camera thread counts; read by `status`.
#[derive(Debug, Default)]
pub struct CameraStats {
    pub frames: AtomicU64,
    /// Frames the source or the channel dropped.
    pub dropped: AtomicU64,
    /// Frames that were not images the tracker reads.
    pub malformed: AtomicU64,
    /// Median tracking time of the last 64 frames, ns.
    pub track_p50_ns: AtomicU64,
    /// Frames the tracker searched the whole of.
    pub whole_frame: AtomicU64,
}

pub struct Camera {
    pub name: String,
    pub stage: TrackStage,
    pub names: Vec<String>,
    /// The thread's nice value (`cameras.nice`; 0: left as it is).
    pub nice: i32,
    /// Its SCHED_FIFO priority (`cameras.realtime`; 0: not realtime).
    pub realtime: i32,
    /// The frame size the camera was calibrated at (`icubEyes.ini`'s `w h`), when given.
    pub calibrated: Option<(u32, u32)>,
}

const WAIT: Duration = Duration::from_millis(100);

/// How often a camera whose frames cannot be subscribed to is tried again.
const RETRY: Duration = Duration::from_secs(1);

/// The subscriber of `service`, tried again every [`RETRY`] while it cannot be
/// made (every slot taken, another user's leftovers in the way), each new reason
/// logged once; `None` once `quit` is set.
fn open(camera: &str, service: &str, quit: &AtomicBool) -> Option<FrameSubscriber> {
    let mut said = String::new();
    while !quit.load(Ordering::Relaxed) {
        match FrameSubscriber::open(service) {
            Ok(s) => return Some(s),
            Err(e) if e.to_string() != said => {
                said = e.to_string();
                tracing::error!("camera {camera}: {said}; trying again every {} s", RETRY.as_secs());
            }
            Err(_) => {}
        }
        for _ in 0..RETRY.as_millis() / WAIT.as_millis() {
            if quit.load(Ordering::Relaxed) {
                return None;
            }
            std::thread::sleep(WAIT);
        }
    }
    None
}

/// Runs one camera until `quit`.
pub fn run(mut cam: Camera, source: FrameSource, out: Sender<Observation>, tracks: Arc<Port>, stats: Arc<CameraStats>, quit: Arc<AtomicBool>) {
    schedule(&cam.name, cam.nice, cam.realtime);
    let mut times = [0u64; 64];
    let mut n = 0usize;
    let calibrated = cam.calibrated;
    // a frame of another size than the calibration's comes back as the reason it is not tracked
    let mut handle = |img: &ImageView, stamp_ns: u64, sequence: u64| -> Result<(), String> {
        if let Some(why) = misfit(calibrated, img) {
            return Err(why);
        }
        let t0 = monotonic_ns();
        let obs = match cam.stage.process(img, stamp_ns, sequence, monotonic_ns) {
            Ok(o) => o,
            Err(e) => {
                stats.malformed.fetch_add(1, Ordering::Relaxed);
                tracing::debug!("camera {}: {e}", cam.name);
                return Ok(());
            }
        };
        times[n % 64] = obs.tracked_ns.saturating_sub(t0);
        n += 1;
        if n.is_multiple_of(64) {
            let mut sorted = times;
            sorted.sort_unstable();
            stats.track_p50_ns.store(sorted[32], Ordering::Relaxed);
        }
        stats.frames.fetch_add(1, Ordering::Relaxed);
        stats.whole_frame.store(cam.stage.whole_frame, Ordering::Relaxed);
        if out.try_send(obs).is_err() {
            stats.dropped.fetch_add(1, Ordering::Relaxed);
        }
        if tracks.output_count() > 0 {
            tracks.write(&track_bottle(&cam.name, &obs, &cam.names, t0), None);
        }
        Ok(())
    };
    let mut unread = Unread::default();
    match source {
        FrameSource::Iceoryx2 { service, spin, lag } => {
            let Some(mut sub) = open(&cam.name, &service, &quit) else { return };
            tracing::info!("camera {}: reading {}{service}{}", cam.name, mimic_ipc::PREFIX, if spin { ", spinning" } else { "" });
            let mut lost = (0, 0);
            while !quit.load(Ordering::Relaxed) {
                let frame = if spin { sub.next_spinning(WAIT, lag) } else { sub.next(WAIT, lag) };
                match frame {
                    Ok(Some(f)) => {
                        let h = *f.header();
                        let layout = match f.format() {
                            PixelFormat::Rgb8 => Layout::Rgb8,
                            PixelFormat::Bgr8 => Layout::Bgr8,
                            PixelFormat::Mono8 => Layout::Mono8,
                            PixelFormat::Rgba8 => {
                                unread.count(&cam.name, &stats, "rgba8 frames are not tracked: send rgb8, bgr8 or mono8");
                                continue;
                            }
                        };
                        match ImageView::new(f.pixels(), h.width as usize, h.height as usize, h.stride as usize, layout) {
                            Ok(img) => {
                                if let Err(why) = handle(&img, h.capture_ns, h.sequence) {
                                    unread.count(&cam.name, &stats, &why);
                                }
                            }
                            Err(e) => unread.count(&cam.name, &stats, &format!("a frame that cannot be read: {e}")),
                        }
                    }
                    Ok(None) => {}
                    Err(e) => {
                        tracing::warn!("camera {}: {e}", cam.name);
                        std::thread::sleep(WAIT);
                    }
                }
                // what the subscriber passed over, and what it refused (a header that disagrees with its payload)
                let s = sub.stats();
                if s.dropped != lost.0 {
                    stats.dropped.fetch_add(s.dropped - lost.0, Ordering::Relaxed);
                }
                if s.malformed != lost.1 {
                    unread.count_n(&cam.name, &stats, s.malformed - lost.1, "frames whose header disagrees with their pixels");
                }
                lost = (s.dropped, s.malformed);
            }
        }
        FrameSource::Yarp(inbox) => {
            let mut sequence = 0;
            while !quit.load(Ordering::Relaxed) {
                let m = match inbox.recv_timeout(WAIT) {
                    Ok(m) => m,
                    Err(RecvTimeoutError::Timeout) => continue,
                    Err(RecvTimeoutError::Disconnected) => break,
                };
                let stamp = m.stamp().map(|(_, t)| t).filter(|t| *t >= 0.0).map(|t| (t * 1e9) as u64).unwrap_or_else(monotonic_ns);
                sequence += 1;
                match yarp_view(&m.payload) {
                    Some(img) => {
                        if let Err(why) = handle(&img, stamp, sequence) {
                            unread.count(&cam.name, &stats, &why);
                        }
                    }
                    None => unread.count(&cam.name, &stats, "a message that is not an image this daemon tracks (rgb8, bgr8 or mono8)"),
                }
            }
        }
    }
    tracing::info!("camera {}: stopped", cam.name);
}

/// Why a frame is refused for its size: a camera calibrated at one size and
/// sending another (a 320x240 calibration, 640x480 frames) would put every
/// marker, and so the hand's target, in the wrong place in the room.
fn misfit(calibrated: Option<(u32, u32)>, img: &ImageView) -> Option<String> {
    let (w, h) = calibrated?;
    let (fw, fh) = (img.width(), img.height());
    (fw != w as usize || fh != h as usize).then(|| {
        format!("frames of {fw}x{fh}, but icubEyes.ini calibrates this camera at {w}x{h}: not tracked, or they would triangulate to the wrong place (calibrate at {fw}x{fh}, or send {w}x{h})")
    })
}

/// Frames a camera cannot track, counted as `malformed`; each reason is logged
/// the first time it comes (a camera in the wrong format sends nothing else).
#[derive(Default)]
struct Unread {
    said: Vec<String>,
}

impl Unread {
    fn count(&mut self, camera: &str, stats: &CameraStats, why: &str) {
        self.count_n(camera, stats, 1, why);
    }

    fn count_n(&mut self, camera: &str, stats: &CameraStats, n: u64, why: &str) {
        stats.malformed.fetch_add(n, Ordering::Relaxed);
        // the reason's first words: a frame's own figures in it must not make it new
        let kind: String = why.split(':').next().unwrap_or(why).to_string();
        if !self.said.contains(&kind) && self.said.len() < 16 {
            tracing::warn!("camera {camera}: {why}; such frames are counted in status as malformed, and this is said once");
            self.said.push(kind);
        }
    }
}

/// Sets the calling thread's nice value and, past 0, its SCHED_FIFO priority
/// (Linux keeps both a thread). Each refused (without the right to it), the thread
/// goes on as it was, and says so.
fn schedule(camera: &str, nice: i32, realtime: i32) {
    if nice != 0 {
        // SAFETY: gettid and setpriority take and give plain integers; a thread id is
        // a process id to setpriority.
        let done = unsafe { libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, nice) };
        said(camera, outcome(done), "cameras.nice", nice, &format!("nice {nice}"), "below 0 needs root, CAP_SYS_NICE or a nice limit (ulimit -e)");
    }
    if realtime != 0 {
        let param = libc::sched_param { sched_priority: realtime };
        // SAFETY: pid 0 is the calling thread; `param` outlives the call.
        let done = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        let now = format!("SCHED_FIFO priority {realtime}");
        said(camera, outcome(done), "cameras.realtime", realtime, &now, "it needs root, CAP_SYS_NICE or a realtime limit (ulimit -r)");
    }
}

/// A libc call's return as a result, its error read at once (before anything
/// else, an allocation even, can change it).
fn outcome(ret: libc::c_int) -> std::io::Result<()> {
    if ret == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Logs what the scheduling call for setting `key` (`value`) did.
fn said(camera: &str, done: std::io::Result<()>, key: &str, value: i32, now: &str, needs: &str) {
    match done {
        Ok(()) => tracing::info!("camera {camera}: thread at {now}"),
        Err(why) => tracing::warn!("camera {camera}: {key} {value} refused ({why}): {needs}; the thread goes on as it was"),
    }
}

/// A YARP image's pixels as a view, when the header and the length agree.
pub fn yarp_view(payload: &[u8]) -> Option<ImageView<'_>> {
    let h = ImageHeader::decode(payload, 64 << 20).ok()?;
    let layout = match h.code {
        PixelCode::Rgb => Layout::Rgb8,
        PixelCode::Bgr => Layout::Bgr8,
        PixelCode::Mono => Layout::Mono8,
        PixelCode::Rgba => return None,
    };
    let px = payload.get(HEADER_LEN..HEADER_LEN.checked_add(h.image_bytes())?)?;
    ImageView::new(px, h.width, h.height, h.row_bytes(), layout).ok()
}

/// `camera sequence stamp ((name x y) ...) stamp_ns received_ns tracked_ns` with
/// the markers seen: the capture time in seconds for YARP tools, and exactly, in
/// nanoseconds, for a replay (seconds in a float lose nanoseconds once a clock is
/// past 2^53 ns); then when the camera thread had the frame and when it had
/// tracked it (CLOCK_MONOTONIC, ns), which time the stages of the way.
fn track_bottle(camera: &str, o: &Observation, names: &[String], received_ns: u64) -> Bottle {
    let seen =
        names.iter().zip(&o.points).filter_map(|(n, p)| p.map(|[x, y]| Value::List(vec![Value::String(n.clone()), Value::Float64(x), Value::Float64(y)])));
    let ns = |t: u64| Value::Int64(t as i64);
    Bottle(vec![
        Value::String(camera.into()),
        Value::Int64(o.sequence as i64),
        Value::Float64(o.stamp_ns as f64 * 1e-9),
        Value::List(seen.collect()),
        ns(o.stamp_ns),
        ns(received_ns),
        ns(o.tracked_ns),
    ])
}

/// The observation a [`track_bottle`] carries, its classes named as in `names`
/// (a marker of a name not in `names` is left out).
pub fn observation_from(b: &Bottle, names: &[String], now_ns: u64) -> Result<Observation, String> {
    let camera = match b.0.first().and_then(Value::as_str) {
        Some("left") => 0,
        Some("right") => 1,
        _ => return Err("not a camera's track (left or right first)".into()),
    };
    let sequence = b.0.get(1).and_then(Value::as_i64).filter(|s| *s >= 0).ok_or("no frame number after the camera")?;
    let stamp = b.0.get(2).and_then(Value::as_f64).filter(|t| t.is_finite() && *t >= 0.0 && *t < 1.8e10).ok_or("no capture time after the frame number")?;
    // the exact time where the track has it, else the seconds to the nearest nanosecond
    let stamp_ns = match b.0.get(4) {
        Some(v) => v.as_i64().filter(|n| *n >= 0).ok_or("the capture time in ns is not a count")? as u64,
        None => (stamp * 1e9).round() as u64,
    };
    let seen = b.0.get(3).and_then(Value::as_list).ok_or("no list of markers after the capture time")?;
    let mut points = [None; MAX_MARKERS];
    for m in seen {
        let m = m.as_list().unwrap_or_default();
        let (Some(name), Some(x), Some(y)) = (m.first().and_then(Value::as_str), m.get(1).and_then(Value::as_f64), m.get(2).and_then(Value::as_f64)) else {
            return Err("a marker is not (name x y)".into());
        };
        if !(x.is_finite() && y.is_finite()) {
            return Err(format!("marker {name} is at ({x}, {y})"));
        }
        if let Some(k) = names.iter().position(|n| n == name).filter(|&k| k < MAX_MARKERS) {
            points[k] = Some([x, y]);
        }
    }
    Ok(Observation { camera, stamp_ns, sequence: sequence as u64, tracked_ns: now_ns, points, classes: names.len().min(MAX_MARKERS) })
}

/// Bridges a port's inbox into a camera's channel without waiting: when the
/// camera has not taken what is queued, the oldest frame queued makes room for
/// the new one (counted), so that a busy camera thread next tracks the newest.
pub async fn bridge<T>(mut inbox: tokio::sync::mpsc::Receiver<T>, to: Sender<T>, queued: Receiver<T>, stats: Arc<CameraStats>) {
    while let Some(m) = inbox.recv().await {
        if let Err(TrySendError::Full(m)) = to.try_send(m) {
            if queued.try_recv().is_ok() {
                stats.dropped.fetch_add(1, Ordering::Relaxed);
            }
            if to.try_send(m).is_err() {
                stats.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bytes::{BufMut, BytesMut};

    #[test]
    fn a_busy_yarp_camera_gets_the_newest_frames() {
        let rt = tokio::runtime::Builder::new_current_thread().build().unwrap();
        let (tx, inbox) = tokio::sync::mpsc::channel(16);
        let (to, rx) = crossbeam_channel::bounded(2);
        let stats = Arc::new(CameraStats::default());
        for n in 0..5u8 {
            tx.try_send(n).unwrap();
        }
        drop(tx);
        rt.block_on(bridge(inbox, to, rx.clone(), stats.clone()));
        let got: Vec<u8> = rx.try_iter().collect();
        assert_eq!(got, [3, 4], "the two newest of five, in order");
        assert_eq!(stats.dropped.load(Ordering::Relaxed), 3);
    }

    #[test]
    fn yarp_images_are_read_in_place_and_broken_ones_refused() {
        let h = ImageHeader { code: PixelCode::Rgb, width: 4, height: 2, quantum: 1 };
        let mut out = BytesMut::new();
        h.encode(&mut out);
        out.put_slice(&[7u8; 24]);
        let img = yarp_view(&out).expect("a 4x2 image");
        assert_eq!((img.width(), img.height()), (4, 2));
        assert!(yarp_view(&out[..out.len() - 1]).is_none(), "one byte short");
        assert!(yarp_view(&out[..10]).is_none(), "a cut header");
        assert!(yarp_view(&[]).is_none());
    }

    #[test]
    fn a_track_read_back_from_its_text_is_the_observation_it_came_from() {
        let names: Vec<String> = ["hand", "red", "green"].map(String::from).to_vec();
        let mut points = [None; MAX_MARKERS];
        points[0] = Some([320.123456789, 1.0 / 3.0]);
        points[2] = Some([0.5, 479.99999]);
        // a monotonic stamp of a machine up for a year
        let o = Observation { camera: 1, stamp_ns: 31_536_000_123_456_789, sequence: 77, tracked_ns: 0, points, classes: 3 };
        let text = mimic_protocol::text::to_text(&track_bottle("right", &o, &names, 5));
        let back = observation_from(&mimic_protocol::text::from_text(&text).unwrap(), &names, 0).unwrap();
        assert_eq!(back, o, "{text}");
        // another daemon's classes: the markers it does not know are left out
        let fewer = observation_from(&mimic_protocol::text::from_text(&text).unwrap(), &names[..1], 0).unwrap();
        assert_eq!((fewer.points[0], fewer.points[2], fewer.classes), (points[0], None, 1));
        // without the count of nanoseconds, the seconds to the nearest one
        let seconds = observation_from(&mimic_protocol::text::from_text("left 1 81234.000000123 ()").unwrap(), &names, 0).unwrap();
        assert_eq!(seconds.stamp_ns, 81_234_000_000_123);
    }

    #[test]
    fn tracks_that_are_not_a_cameras_are_refused() {
        let names = vec!["hand".to_string()];
        for bad in [
            "",
            "hand 1.5 (1 2 3)",
            "middle 1 2.5 ()",
            "left -1 2.5 ()",
            "left 1 nan ()",
            "left 1 -3.0 ()",
            "left 1 1e300 ()",
            "left 1 2.5",
            "left 1 2.5 ((hand 1))",
            "left 1 2.5 ((hand nan 2))",
            "left 1 2.5 ((hand inf 2))",
            "left 1 2.5 ((3 1 2))",
            "left 1 2.5 (hand)",
            "left 1 2.5 () -5",
            "left 1 2.5 () 2.5",
        ] {
            let b = mimic_protocol::text::from_text(bad).unwrap();
            assert!(observation_from(&b, &names, 0).is_err(), "{bad:?}");
        }
    }
}
