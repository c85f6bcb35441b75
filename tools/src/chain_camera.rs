//! The chain's camera: stereo pairs of plain discs, or of a rendered scene
//! (`--scene`), sent into the daemon over iceoryx2 or YARP.

use std::time::Duration;

use bytes::{BufMut, Bytes, BytesMut};
use mimic_ipc::frames::FramePublisher;
use mimic_ipc::header::{monotonic_ns, FrameHeader, PixelFormat};
use mimic_protocol::image::{ImageHeader, PixelCode, HEADER_LEN};
use mimic_protocol::name::NameServer;
use mimic_protocol::port::{Port, PortOptions};
use nalgebra::Point3;
use tokio::runtime::Runtime;

use crate::scene::{circle_demo, render, Ball, Rig, SceneFile, View, CORNERS, HAND};

/// A stereo pair as YARP image messages (header, then rgb8 pixels); iceoryx2
/// takes the pixels after the header. Made once, outside the timed sending.
pub type Pair = [Bytes; 2];

/// What the camera shows.
pub struct Frames {
    pub width: usize,
    pub height: usize,
    scene: Option<(SceneFile, Rig)>,
}

impl Frames {
    /// Plain discs of `size` (WxH, default 640x480), or the scene in `scene`
    /// at its cameras' size (a `size` that differs is refused).
    pub fn new(size: Option<&str>, scene: Option<&std::path::Path>) -> Result<Frames, String> {
        let parsed = match size {
            Some(s) => {
                Some(s.split_once('x').and_then(|(w, h)| Some((w.parse::<usize>().ok()?, h.parse::<usize>().ok()?))).ok_or("--size: WxH, e.g. 640x480")?)
            }
            None => None,
        };
        let scene = match scene {
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|e| format!("--scene {}: {e}", path.display()))?;
                let scene = SceneFile::parse(&text).map_err(|e| format!("--scene {}: {e}", path.display()))?;
                let rig = scene.rig();
                Some((scene, rig))
            }
            None => None,
        };
        let (width, height) = match (&scene, parsed) {
            (Some((_, rig)), Some((w, h))) if (w, h) != (rig.width as usize, rig.height as usize) => {
                return Err(format!("--size {w}x{h}: the scene's cameras are {}x{}", rig.width, rig.height));
            }
            (Some((_, rig)), _) => (rig.width as usize, rig.height as usize),
            (None, size) => size.unwrap_or((640, 480)),
        };
        if width == 0 || height == 0 || width > 16384 || height > 16384 {
            return Err("the size must be 1 to 16384 a side".into());
        }
        Ok(Frames { width, height, scene })
    }

    /// The scene, when the pairs are rendered from one.
    pub fn scene(&self) -> Option<&SceneFile> {
        self.scene.as_ref().map(|(s, _)| s)
    }

    /// The scene's scripted demonstration at `rate` pairs a second: the hand's
    /// positions, and the board cell it is drawn in.
    pub fn demonstration(&self, rate: f64) -> Option<(Vec<Point3<f64>>, usize)> {
        let scene = self.scene()?;
        let demo = scene.demo.as_ref()?;
        let board = scene.board_named(demo.board.as_deref())?;
        Some((circle_demo(&board, demo.cell, rate, 0.001).into_iter().map(|(p, _)| p).collect(), demo.cell))
    }

    /// The pair with the hand at `hand` (root frame, m; scenes only). Discs: the
    /// hand and four corner markers, the right camera's shifted left as by disparity.
    pub fn pair(&self, hand: Option<Point3<f64>>) -> Pair {
        let (w, h) = (self.width, self.height);
        let header = ImageHeader { code: PixelCode::Rgb, width: w, height: h, quantum: 1 };
        let image = |fill: &dyn Fn(&mut [u8])| {
            let mut msg = BytesMut::with_capacity(HEADER_LEN + w * h * 3);
            header.encode(&mut msg);
            msg.put_bytes(0, w * h * 3);
            fill(&mut msg[HEADER_LEN..]);
            msg.freeze()
        };
        match &self.scene {
            Some((scene, rig)) => {
                let shown = scene.demo.as_ref().and_then(|d| d.board.clone());
                let mut view = View { balls: scene.still_of(shown.as_deref()), ink: Vec::new() };
                view.balls.extend(hand.map(|p| Ball { center: p, radius: 0.008, color: HAND }));
                [&rig.left, &rig.right].map(|cam| image(&|px| render(cam, rig.width, rig.height, &view, scene.background, px)))
            }
            None => [0.0, 20.0].map(|shift| image(&|px| discs(w, h, shift, px))),
        }
    }
}

/// A grey frame with the hand and the four corner markers as discs, shifted
/// left by `shift` pixels.
fn discs(w: usize, h: usize, shift: f64, px: &mut [u8]) {
    px.fill(90);
    let mut discs = vec![(w as f64 * 0.45 - shift, h as f64 * 0.5, HAND)];
    for (k, (_, c)) in CORNERS.iter().enumerate() {
        let (cx, cy) = (if k == 0 || k == 3 { 0.25 } else { 0.65 }, if k < 2 { 0.3 } else { 0.7 });
        discs.push((w as f64 * cx - shift, h as f64 * cy, *c));
    }
    for (x0, y0, c) in discs {
        for y in 0..h {
            for x in 0..w {
                if (x as f64 - x0).powi(2) + (y as f64 - y0).powi(2) <= 36.0 {
                    px[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&c);
                }
            }
        }
    }
}

/// Where the pairs go.
pub enum Camera {
    /// Image ports connected to `<daemon>/cam/{left,right}:i`.
    Yarp(Vec<Port>),
    /// `mimic/frames/<left>` and `<right>`, one capture stamp a pair.
    Iceoryx2(Box<[FramePublisher; 2]>, FrameHeader),
}

impl Camera {
    pub fn open(rt: &Runtime, yarp: bool, ns: &NameServer, daemon: &str, pair: &str, frames: &Frames) -> Result<Camera, String> {
        if yarp {
            return rt.block_on(async {
                let mut out = Vec::new();
                for side in ["left", "right"] {
                    let name = format!("/mimic-latency/{}/cam/{side}", std::process::id());
                    let (p, _) = Port::open(&name, ns.clone(), PortOptions::default()).await.map_err(|e| e.to_string())?;
                    p.connect(&format!("{daemon}/cam/{side}:i")).await.map_err(|e| e.to_string())?;
                    out.push(p);
                }
                Ok(Camera::Yarp(out))
            });
        }
        let (l, r) = pair.split_once(',').ok_or("--pair LEFT,RIGHT")?;
        let len = frames.width * frames.height * 3;
        let publishers = [FramePublisher::open(l, len).map_err(|e| e.to_string())?, FramePublisher::open(r, len).map_err(|e| e.to_string())?];
        // time for the daemon's subscribers to see the new publishers
        std::thread::sleep(Duration::from_millis(300));
        Ok(Camera::Iceoryx2(Box::new(publishers), FrameHeader::new(frames.width as u32, frames.height as u32, None, PixelFormat::Rgb8, 0)))
    }

    /// Sends pair number `sent`, stamped as it goes: over YARP the envelope
    /// (`sent`, the wall clock), over iceoryx2 the capture time (monotonic).
    pub fn send(&mut self, rt: &Runtime, pair: &Pair, sent: u64) -> Result<(), String> {
        match self {
            Camera::Yarp(ports) => {
                let envelope = format!("{sent} {:.6}", mimic_protocol::latency::now());
                // as a camera would: a frame waits for the one before it to be taken
                // (flat out, the pace of the ports, not of queueing what they drop)
                for (p, image) in ports.iter().zip(pair) {
                    rt.block_on(p.write_bytes_waiting(image.clone(), Some(envelope.clone())));
                }
            }
            Camera::Iceoryx2(publishers, header) => {
                let mut hd = *header;
                hd.capture_ns = monotonic_ns();
                for (p, image) in publishers.iter_mut().zip(pair) {
                    p.publish_copy(hd, &image[HEADER_LEN..]).map_err(|e| e.to_string())?;
                }
            }
        }
        Ok(())
    }

    pub fn close(self, rt: &Runtime) {
        if let Camera::Yarp(ports) = self {
            rt.block_on(async {
                for p in ports {
                    let _ = p.close().await;
                }
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_scenes_that_cannot_be_sent_are_refused_with_the_reason() {
        let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/board.scene.json");
        for (size, why) in [("640", "WxH"), ("640xé", "WxH"), ("0x480", "1 to 16384"), ("20000x10", "1 to 16384"), ("-1x5", "WxH")] {
            let e = Frames::new(Some(size), None).err().unwrap_or_default();
            assert!(e.contains(why), "{size}: {e}");
        }
        let e = Frames::new(Some("320x240"), Some(&scene)).err().unwrap_or_default();
        assert!(e.contains("the scene's cameras are 640x480"), "{e}");
        let e = Frames::new(None, Some(std::path::Path::new("/nonexistent/scene.json"))).err().unwrap_or_default();
        assert!(e.starts_with("--scene /nonexistent/scene.json"), "{e}");
        // a scene's size, its pair rendered, and its demonstration ending where the hand rests
        let f = Frames::new(Some("640x480"), Some(&scene)).expect("the board scene");
        assert_eq!((f.width, f.height), (640, 480));
        let pair = f.pair(None);
        assert!(pair.iter().all(|img| img.len() == HEADER_LEN + 640 * 480 * 3));
        let (path, cell) = f.demonstration(20.0).expect("the scene's demonstration");
        assert!(cell == 4 && path.len() > 100, "{cell}, {} points", path.len());
        assert!(Frames::new(None, None).is_ok_and(|f| f.demonstration(20.0).is_none()));
    }
}
