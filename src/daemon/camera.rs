//! Camera inputs: one thread a camera that waits only on its frame source
//! (iceoryx2 shared memory, or a YARP image port's inbox), tracks each frame
//! where it lies, hands the observation on without blocking (a full channel
//! drops it, counted) and writes it on `<name>/tracks:o` when someone reads.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};
use mimic_ipc::frames::FrameSubscriber;
use mimic_ipc::header::{monotonic_ns, PixelFormat};
use mimic_protocol::bottle::{Bottle, Value};
use mimic_protocol::image::{ImageHeader, PixelCode, HEADER_LEN};
use mimic_protocol::port::{Incoming, Port};

use super::tracking::{Observation, TrackStage};
use crate::vision::{ImageView, Layout};

/// Where one camera's frames come from.
pub enum FrameSource {
    /// The iceoryx2 service `mimic/frames/<name>`; `spin`: wait for frames spinning.
    Iceoryx2 { service: String, spin: bool },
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
}

pub struct Camera {
    pub name: String,
    pub stage: TrackStage,
    pub names: Vec<String>,
}

const WAIT: Duration = Duration::from_millis(100);

/// Runs one camera until `quit`.
pub fn run(mut cam: Camera, source: FrameSource, out: Sender<Observation>, tracks: Arc<Port>, stats: Arc<CameraStats>, quit: Arc<AtomicBool>) {
    let mut times = [0u64; 64];
    let mut n = 0usize;
    let mut handle = |img: &ImageView, stamp_ns: u64, sequence: u64| {
        let t0 = monotonic_ns();
        let obs = match cam.stage.process(img, stamp_ns, sequence, monotonic_ns) {
            Ok(o) => o,
            Err(e) => {
                stats.malformed.fetch_add(1, Ordering::Relaxed);
                tracing::debug!("camera {}: {e}", cam.name);
                return;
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
        if out.try_send(obs).is_err() {
            stats.dropped.fetch_add(1, Ordering::Relaxed);
        }
        if tracks.output_count() > 0 {
            tracks.write(&track_bottle(&cam.name, &obs, &cam.names), None);
        }
    };
    match source {
        FrameSource::Iceoryx2 { service, spin } => {
            let mut sub = match FrameSubscriber::open(&service) {
                Ok(s) => s,
                Err(e) => {
                    tracing::error!("camera {}: {e}", cam.name);
                    return;
                }
            };
            tracing::info!("camera {}: reading {}{service}{}", cam.name, mimic_ipc::PREFIX, if spin { ", spinning" } else { "" });
            let mut lost = 0;
            while !quit.load(Ordering::Relaxed) {
                let frame = if spin { sub.latest_spinning(WAIT) } else { sub.latest(WAIT) };
                match frame {
                    Ok(Some(f)) => {
                        let h = *f.header();
                        let layout = match f.format() {
                            PixelFormat::Rgb8 => Layout::Rgb8,
                            PixelFormat::Bgr8 => Layout::Bgr8,
                            PixelFormat::Mono8 => Layout::Mono8,
                            PixelFormat::Rgba8 => {
                                stats.malformed.fetch_add(1, Ordering::Relaxed);
                                continue;
                            }
                        };
                        match ImageView::new(f.pixels(), h.width as usize, h.height as usize, h.stride as usize, layout) {
                            Ok(img) => handle(&img, h.capture_ns, h.sequence),
                            Err(_) => {
                                stats.malformed.fetch_add(1, Ordering::Relaxed);
                            }
                        }
                    }
                    Ok(None) => {}
                    Err(e) => {
                        tracing::warn!("camera {}: {e}", cam.name);
                        std::thread::sleep(WAIT);
                    }
                }
                let s = sub.stats();
                if s.dropped + s.malformed != lost {
                    stats.dropped.fetch_add(s.dropped + s.malformed - lost, Ordering::Relaxed);
                    lost = s.dropped + s.malformed;
                }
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
                let stamp = m.envelope.as_deref().and_then(envelope_time).map(|t| (t * 1e9) as u64).unwrap_or_else(monotonic_ns);
                sequence += 1;
                match yarp_view(&m.payload) {
                    Some(img) => handle(&img, stamp, sequence),
                    None => {
                        stats.malformed.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        }
    }
    tracing::info!("camera {}: stopped", cam.name);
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

/// The time of a YARP envelope (`sequence time`), seconds.
fn envelope_time(e: &str) -> Option<f64> {
    e.split_whitespace().nth(1)?.parse::<f64>().ok().filter(|t| t.is_finite() && *t >= 0.0)
}

/// `camera sequence stamp ((name x y) ...)` with the markers seen.
fn track_bottle(camera: &str, o: &Observation, names: &[String]) -> Bottle {
    let seen =
        names.iter().zip(&o.points).filter_map(|(n, p)| p.map(|[x, y]| Value::List(vec![Value::String(n.clone()), Value::Float64(x), Value::Float64(y)])));
    Bottle(vec![Value::String(camera.into()), Value::Int64(o.sequence as i64), Value::Float64(o.stamp_ns as f64 * 1e-9), Value::List(seen.collect())])
}

/// Bridges a port's inbox into a camera's channel without waiting: a frame the
/// camera has not taken yet is replaced by nothing (the new one is dropped, counted).
pub async fn bridge(mut inbox: tokio::sync::mpsc::Receiver<Incoming>, to: Sender<Incoming>, stats: Arc<CameraStats>) {
    while let Some(m) = inbox.recv().await {
        if to.try_send(m).is_err() {
            stats.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bytes::{BufMut, BytesMut};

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
        assert_eq!(envelope_time("12 1700000000.25"), Some(1_700_000_000.25));
        assert_eq!(envelope_time("12 nan"), None);
        assert_eq!(envelope_time("12"), None);
    }
}
