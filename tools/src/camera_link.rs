//! The fake camera's YARP side, beside its render loop: the hand it renders
//! read from a robot's `state:o` (so that the loop closes through the cameras),
//! an RPC port that changes the scene while everything runs, and the images as
//! YARP ports (`/icub/cam/left`, `/icub/cam/right`) for readers without iceoryx2.
//!
//! The ports run on a tokio runtime of their own; the render loop takes what
//! they received from a shared [`LinkState`] once a frame, and never waits.

use std::sync::{Arc, Mutex};

use bytes::{BufMut, BytesMut};
use mimic_protocol::admin::add_request;
use mimic_protocol::bottle::{vocab, Bottle, Limits, Value};
use mimic_protocol::cartesian::parse_state;
use mimic_protocol::image::{ImageHeader, PixelCode};
use mimic_protocol::name::NameServer;
use mimic_protocol::port::{Answer, Port, PortOptions, RpcClient};

/// What the RPC port asks of the scene.
#[derive(Clone, Debug, PartialEq)]
pub enum SceneRequest {
    /// Move (or add) a board: its centre, rotation (deg) and side.
    Board { name: String, center: [f64; 3], rotation_deg: [f64; 3], size: f64 },
    /// Start the scripted demonstration in `cell` of `board` (the first when absent).
    Demo { cell: usize, board: Option<String> },
    /// Wipe what has been drawn.
    Clear,
    /// Show only this board (the others leave the view).
    Show { board: String },
    /// An opponent's cross in `cell` of `board` (the shown one when absent).
    Mark { cell: usize, board: Option<String> },
    /// Person `person`'s reach, as the scene's `reach` describes it.
    Reach { person: u32 },
    /// What the port takes (answered by the port itself).
    Help,
}

/// A request from the RPC port, and where its answer goes once the render loop
/// has carried it out (or found that it cannot: no such board).
#[derive(Debug)]
pub struct Asked {
    pub request: SceneRequest,
    reply: Option<tokio::sync::oneshot::Sender<Answer>>,
}

impl Asked {
    /// Answers `[ok]`, or `[fail] "why"`.
    pub fn answer(self, outcome: Result<(), String>) {
        if let Some(r) = self.reply {
            let _ = r.send(Answer::from(&reply(outcome)));
        }
    }
}

/// What the ports have received, for the render loop to take.
#[derive(Debug, Default)]
pub struct LinkState {
    /// The robot's hand, from its `state:o`, when following one.
    pub hand: Option<[f64; 3]>,
    /// When the last pose arrived.
    pub hand_at: Option<std::time::Instant>,
    pub requests: Vec<Asked>,
}

pub struct Link {
    pub state: Arc<Mutex<LinkState>>,
    images: Option<(Port, Port)>,
    runtime: tokio::runtime::Runtime,
    _ports: Vec<Port>,
    sequence: i32,
}

const HELP: &str = "board NAME x y z roll pitch yaw size | demo CELL [BOARD] | reach PERSON | show BOARD | mark CELL [BOARD] | clear | help";

/// Farthest a board's centre may be from the root frame's origin (m), and most a
/// rotation may turn (deg): a lab bench, not the sky.
const MAX_REACH: f64 = 10.0;
const MAX_TURN: f64 = 360.0;

/// Parses one RPC request.
pub fn request(b: &Bottle) -> Result<SceneRequest, String> {
    let word = |i: usize| match b.0.get(i) {
        Some(Value::String(s)) => Some(s.clone()),
        Some(Value::Vocab(v)) => Some(mimic_protocol::bottle::vocab_str(*v)),
        _ => None,
    };
    let number = |i: usize| b.0.get(i).and_then(Value::as_f64).filter(|x| x.is_finite());
    match word(0).as_deref() {
        Some("board") => {
            let name = word(1).ok_or("board: a name first")?;
            let v: Vec<f64> = (2..9).map(number).collect::<Option<_>>().ok_or("board NAME x y z roll pitch yaw size: seven numbers")?;
            if !(v[6] > 0.0 && v[6] < 5.0) {
                return Err(format!("board {name}: size {} m is not between 0 and 5", v[6]));
            }
            if v[..3].iter().any(|c| c.abs() > MAX_REACH) || v[3..6].iter().any(|r| r.abs() > MAX_TURN) {
                return Err(format!("board {name}: its centre is at most {MAX_REACH} m from the origin on each axis, its turns at most {MAX_TURN} deg"));
            }
            Ok(SceneRequest::Board { name, center: [v[0], v[1], v[2]], rotation_deg: [v[3], v[4], v[5]], size: v[6] })
        }
        Some("demo") => {
            let cell = b.0.get(1).and_then(Value::as_i64).filter(|c| (0..9).contains(c)).ok_or("demo CELL: a cell from 0 to 8")?;
            Ok(SceneRequest::Demo { cell: cell as usize, board: word(2) })
        }
        Some("reach") => {
            let person =
                b.0.get(1).and_then(Value::as_i64).filter(|p| (0..=u32::MAX as i64).contains(p)).ok_or("reach PERSON: a person's number, 0 or more")?;
            Ok(SceneRequest::Reach { person: person as u32 })
        }
        Some("clear") => Ok(SceneRequest::Clear),
        Some("help") => Ok(SceneRequest::Help),
        Some("show") => Ok(SceneRequest::Show { board: word(1).ok_or("show BOARD: a board's name")? }),
        Some("mark") => {
            let cell = b.0.get(1).and_then(Value::as_i64).filter(|c| (0..9).contains(c)).ok_or("mark CELL: a cell from 0 to 8")?;
            Ok(SceneRequest::Mark { cell: cell as usize, board: word(2) })
        }
        _ => Err(format!("not understood; say {HELP}")),
    }
}

/// Keeps `src` (a robot's state:o) sending to `hand`: asks it to connect when no
/// pose has come for 2 s, every second, so that a robot that starts later or
/// restarts is followed again.
async fn follow_robot(ns: NameServer, src: String, hand: String, state: Arc<Mutex<LinkState>>) {
    let mut said = false;
    loop {
        let fresh = state.lock().ok().and_then(|s| s.hand_at).is_some_and(|t| t.elapsed() < std::time::Duration::from_secs(2));
        if !fresh {
            let asked = async {
                let mut admin = RpcClient::connect(&ns, &format!("{hand}/admin"), &src).await.map_err(|e| e.to_string())?;
                let said = admin.admin(&add_request(&hand)).await.map_err(|e| e.to_string())?;
                let _ = admin.close().await;
                match said.0.first().and_then(Value::as_i64) {
                    Some(0) => Ok(()),
                    _ => Err(format!("it would not connect to {hand}: {}", mimic_protocol::text::to_text(&said))),
                }
            };
            match asked.await {
                Ok(()) => {
                    tracing::info!("following {src}");
                    said = false;
                }
                Err(e) if !said => {
                    tracing::warn!("--follow {src}: {e}; trying again every second");
                    said = true;
                }
                Err(_) => {}
            }
        }
        tokio::time::sleep(std::time::Duration::from_secs(1)).await;
    }
}

fn reply(ok: Result<(), String>) -> Bottle {
    match ok {
        Ok(()) => Bottle(vec![Value::Vocab(vocab("ok"))]),
        Err(e) => Bottle(vec![Value::Vocab(vocab("fail")), Value::String(e)]),
    }
}

impl Link {
    /// Opens `<name>/rpc`, and `<name>/hand:i` connected from `follow` when given,
    /// and the image ports when `images` names them.
    pub fn start(name_server: Option<&str>, name: &str, follow: Option<&str>, images: Option<(&str, &str)>) -> Result<Link, String> {
        let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().map_err(|e| e.to_string())?;
        let ns = NameServer::locate(name_server, None).map_err(|e| e.to_string())?;
        let state = Arc::new(Mutex::new(LinkState::default()));
        let (ports, images) = runtime.block_on(async {
            let opts = PortOptions::default();
            let mut ports = Vec::new();
            let (rpc, mut inbox) = Port::open(&format!("{name}/rpc"), ns.clone(), opts.clone()).await.map_err(|e| e.to_string())?;
            ports.push(rpc);
            let s = state.clone();
            tokio::spawn(async move {
                while let Some(m) = inbox.recv().await {
                    match m.bottle(&Limits::default()).map_err(|e| e.to_string()).and_then(|b| request(&b)) {
                        Ok(SceneRequest::Help) => {
                            if let Some(r) = m.reply {
                                let _ = r.send(Answer::from(&Bottle(vec![Value::Vocab(vocab("ok")), Value::String(HELP.into())])));
                            }
                        }
                        // answered by the render loop once it has carried the request out
                        Ok(r) => {
                            tracing::info!("rpc: {r:?}");
                            if let Ok(mut s) = s.lock() {
                                s.requests.push(Asked { request: r, reply: m.reply });
                            }
                        }
                        Err(e) => {
                            if let Some(r) = m.reply {
                                let _ = r.send(Answer::from(&reply(Err(e))));
                            }
                        }
                    }
                }
            });
            if let Some(src) = follow {
                let hand = format!("{name}/hand:i");
                let (port, mut poses) = Port::open(&hand, ns.clone(), opts.clone()).await.map_err(|e| e.to_string())?;
                tokio::spawn(follow_robot(ns.clone(), src.to_string(), hand, state.clone()));
                ports.push(port);
                let s = state.clone();
                tokio::spawn(async move {
                    while let Some(m) = poses.recv().await {
                        if let Some(p) = m.bottle(&Limits::default()).ok().as_ref().and_then(parse_state) {
                            if let Ok(mut s) = s.lock() {
                                s.hand = Some([p[0], p[1], p[2]]);
                                s.hand_at = Some(std::time::Instant::now());
                            }
                        }
                    }
                });
            }
            let images = match images {
                Some((l, r)) => {
                    let (left, _) = Port::open(l, ns.clone(), opts.clone()).await.map_err(|e| e.to_string())?;
                    let (right, _) = Port::open(r, ns.clone(), opts.clone()).await.map_err(|e| e.to_string())?;
                    Some((left, right))
                }
                None => None,
            };
            Ok::<_, String>((ports, images))
        })?;
        Ok(Link { state, images, runtime, _ports: ports, sequence: 0 })
    }

    /// Writes a stereo pair as YARP images, one stamp for both; a reader that
    /// cannot keep up misses frames (the port counts them).
    pub fn publish(&mut self, width: u32, height: u32, left: &[u8], right: &[u8], time: f64) {
        let Some((lp, rp)) = &self.images else { return };
        let stamp = format!("{} {time:.6}", self.sequence);
        self.sequence = self.sequence.wrapping_add(1);
        let quantum = if (width * 3).is_multiple_of(8) { 8 } else { 1 };
        let header = ImageHeader { code: PixelCode::Rgb, width: width as usize, height: height as usize, quantum };
        for (port, px) in [(lp, left), (rp, right)] {
            let mut out = BytesMut::with_capacity(mimic_protocol::image::HEADER_LEN + px.len());
            header.encode(&mut out);
            out.put_slice(px);
            port.write_bytes(out.freeze(), Some(stamp.clone()));
        }
    }

    /// Takes what arrived since the last call.
    pub fn take(&self) -> (Option<[f64; 3]>, Vec<Asked>) {
        match self.state.lock() {
            Ok(mut s) => (s.hand, std::mem::take(&mut s.requests)),
            Err(_) => (None, Vec::new()),
        }
    }

    /// Closes every port, unregistering its name.
    pub fn close(mut self) {
        let ports: Vec<Port> = self._ports.drain(..).chain(self.images.take().into_iter().flat_map(|(l, r)| [l, r])).collect();
        self.runtime.block_on(async {
            for p in ports {
                let _ = p.close().await;
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mimic_protocol::text::from_text;

    #[test]
    fn requests_parse_and_bad_ones_say_what_is_wanted() {
        assert_eq!(
            request(&from_text("board B -0.3 -0.1 0.2 0 0 30 0.12").unwrap()),
            Ok(SceneRequest::Board { name: "B".into(), center: [-0.3, -0.1, 0.2], rotation_deg: [0.0, 0.0, 30.0], size: 0.12 })
        );
        assert_eq!(request(&from_text("demo 4").unwrap()), Ok(SceneRequest::Demo { cell: 4, board: None }));
        assert_eq!(request(&from_text("demo 2 A").unwrap()), Ok(SceneRequest::Demo { cell: 2, board: Some("A".into()) }));
        assert_eq!(request(&from_text("clear").unwrap()), Ok(SceneRequest::Clear));
        assert_eq!(request(&from_text("show B").unwrap()), Ok(SceneRequest::Show { board: "B".into() }));
        assert_eq!(request(&from_text("mark 3").unwrap()), Ok(SceneRequest::Mark { cell: 3, board: None }));
        assert_eq!(request(&from_text("[demo] 3").unwrap()), Ok(SceneRequest::Demo { cell: 3, board: None }));
        assert_eq!(request(&from_text("reach 17").unwrap()), Ok(SceneRequest::Reach { person: 17 }));
        for bad in [
            "board",
            "board B 1 2 3",
            "board B 1 2 3 0 0 0 -1",
            "board B 1 2 nan 0 0 0 1",
            "board B 1e308 0 0 0 0 0 0.1",
            "board B 0 0 0 0 0 1e300 0.1",
            "demo 9",
            "demo x",
            "reach",
            "reach -1",
            "reach 1.5",
            "fly",
            "",
            "show",
            "mark 9",
            "mark",
        ] {
            assert!(request(&from_text(bad).unwrap()).is_err(), "{bad:?}");
        }
    }
}
