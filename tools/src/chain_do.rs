//! `mimic-latency chain --do`: a template performed again and again while the
//! pairs run, each `do` timed to its first waypoint's arrival at the robot:
//! the `motion-onset` that mimic-fake-robot writes on `<controller>/events:o`,
//! stamped with the wall clock as the command came in. The daemon's reply
//! gives its own part (the plan, the request to the waypoint sent) and the
//! stamp of the stereo pair it read the scene from, so that the whole way from
//! the camera is timed as well. `--learn` first teaches the template from the
//! scene's scripted demonstration.

use std::time::Duration;

use hdrhistogram::Histogram;
use mimic_protocol::bottle::{Bottle, Limits, Value};
use mimic_protocol::latency::now as wall;
use mimic_protocol::name::NameServer;
use mimic_protocol::port::{Port, PortOptions, RpcClient};
use mimic_protocol::text::{from_text, to_text};
use tokio::runtime::Runtime;
use tokio::time::{sleep_until, timeout, Instant};

use crate::chain::{histogram, subscribe};
use crate::chain_camera::{Camera, Frames};

/// The figures of a `do`, and what each is.
pub const WAYS: [(&str, &str); 4] = [
    ("do_to_robot", "the do request sent to its first waypoint at the robot"),
    ("in_daemon", "of which the daemon's: the request to the waypoint sent"),
    ("plan", "of which the plan"),
    ("pair_to_robot", "the stamp of the pair the scene was read from to the waypoint at the robot"),
];

/// How long a planned move's first waypoint may take to reach the robot.
const ARRIVAL: Duration = Duration::from_secs(2);

/// How long the daemon may take to answer a request.
const ANSWER: Duration = Duration::from_secs(10);

/// Pairs a second of the scripted demonstration (the fake camera's scene rate).
const DEMO_RATE: f64 = 20.0;

pub struct Dos {
    pub asked: u64,
    pub refused: u64,
    pub first_refusal: Option<String>,
    /// Planned, but no waypoint seen at the robot within [`ARRIVAL`].
    pub unseen: u64,
    /// Nanoseconds, in the order of [`WAYS`].
    pub hist: [Histogram<u64>; 4],
}

/// `(key value)` figure `key` of a reply.
fn figure(b: &Bottle, key: &str) -> Option<f64> {
    b.0.iter().find_map(|v| match v.as_list() {
        Some([k, v]) if k.as_str() == Some(key) => v.as_f64(),
        _ => None,
    })
}

/// `line` asked over `rpc`, answered within `limit`.
async fn ask(rpc: &mut RpcClient, line: &str, limit: Duration) -> Result<Bottle, String> {
    let request = from_text(line).map_err(|e| format!("{line}: {e}"))?;
    timeout(limit, rpc.call(&request)).await.map_err(|_| format!("{line}: no answer within {limit:?}"))?.map_err(|e| format!("{line}: {e}"))
}

fn said_ok(b: &Bottle) -> bool {
    matches!(b.0.first(), Some(Value::Vocab(v)) if *v == mimic_protocol::bottle::vocab("ok"))
}

/// When to send the dos: every `every`, and so that a `do` at a fixed phase
/// of the camera's period does not always find the scene as old, each moved
/// into the period `spread` by the golden ratio's multiples (evenly, and the
/// same each run).
pub struct Schedule {
    pub every: Duration,
    pub spread: Duration,
    pub until: Instant,
}

/// Performs `do TASK` on `schedule`, stopping each move before the next and
/// the last at the end. `yarp`: the pairs' stamps are the wall clock (YARP's
/// envelopes), else the monotonic clock (iceoryx2's capture time).
pub async fn perform(ns: NameServer, daemon: String, controller: String, task: String, schedule: Schedule, yarp: bool) -> Result<Dos, String> {
    let Schedule { every, spread, until } = schedule;
    let me = format!("/mimic-latency/{}/do", std::process::id());
    let (events_port, mut events) = Port::open(&format!("{me}/events"), ns.clone(), PortOptions::default()).await.map_err(|e| e.to_string())?;
    subscribe(&ns, &format!("{me}/events"), &format!("{controller}/events:o")).await.map_err(|e| format!("{e} (is the fake robot running?)"))?;
    let mut rpc = RpcClient::connect(&ns, &format!("{me}/rpc"), &format!("{daemon}/rpc:i")).await.map_err(|e| format!("{daemon}/rpc:i: {e}"))?;
    // the monotonic clock's reading in wall-clock seconds
    let mono_to_wall = wall() - mimic_ipc::header::monotonic_ns() as f64 * 1e-9;
    let mut dos = Dos { asked: 0, refused: 0, first_refusal: None, unseen: 0, hist: [histogram()?, histogram()?, histogram()?, histogram()?] };
    let limits = Limits::default();
    let first = Instant::now();
    for k in 0u32.. {
        let at = first + every * k + spread.mul_f64((f64::from(k) * 0.618_033_988_75).fract());
        let next = first + every * (k + 1);
        if at >= until {
            break;
        }
        sleep_until(at).await;
        while events.try_recv().is_ok() {}
        let sent = wall();
        let reply = ask(&mut rpc, &format!("do {task}"), ANSWER).await?;
        dos.asked += 1;
        let planned = said_ok(&reply) && figure(&reply, "plan_us").is_some();
        if !planned {
            dos.refused += 1;
            dos.first_refusal.get_or_insert_with(|| to_text(&reply));
            continue;
        }
        // the first motion-onset the robot stamped since the request
        let onset = timeout(ARRIVAL, async {
            while let Some(m) = events.recv().await {
                let Ok(b) = m.bottle(&limits) else { continue };
                if let (Some("motion-onset"), Some(t)) = (b.0.first().and_then(Value::as_str), b.0.get(1).and_then(Value::as_f64)) {
                    if t >= sent {
                        return Some(t);
                    }
                }
            }
            None
        })
        .await;
        match onset {
            Ok(Some(arrived)) => {
                let pair_stamp = figure(&reply, "pair_stamp").map(|s| if yarp { s } else { s + mono_to_wall });
                // microseconds each
                let figures = [
                    Some((arrived - sent) * 1e6),
                    figure(&reply, "do_to_first_waypoint_us"),
                    figure(&reply, "plan_us"),
                    pair_stamp.map(|p| (arrived - p) * 1e6),
                ];
                for (h, us) in dos.hist.iter_mut().zip(figures) {
                    if let Some(us) = us {
                        let _ = h.record((us * 1000.0).max(1.0) as u64);
                    }
                }
            }
            _ => dos.unseen += 1,
        }
        // the move runs until the next do (seen at the robot or not), then halts where it is
        sleep_until(next.min(until)).await;
        ask(&mut rpc, "stop", ANSWER).await?;
    }
    let _ = rpc.close().await;
    let _ = events_port.close().await;
    Ok(dos)
}

/// Teaches template `name` from the scene's scripted demonstration: a second
/// of the hand at rest, `learn NAME cell K`, the demonstration at 20 pairs a
/// second, then the hand at rest until the daemon has learnt it.
pub fn teach(rt: &Runtime, ns: &NameServer, daemon: &str, name: &str, frames: &Frames, camera: &mut Camera) -> Result<String, String> {
    let (path, cell) = frames.demonstration(DEMO_RATE).ok_or("--learn needs a --scene with a demo on one of its boards")?;
    let (first, last) = (frames.pair(path.first().copied()), frames.pair(path.last().copied()));
    let period = Duration::from_secs_f64(1.0 / DEMO_RATE);
    let mut sent = 0u64;
    let start = std::time::Instant::now();
    let mut show = |camera: &mut Camera, pair: &crate::chain_camera::Pair| -> Result<(), String> {
        camera.send(rt, pair, sent)?;
        sent += 1;
        std::thread::sleep((start + period.mul_f64(sent as f64)).saturating_duration_since(std::time::Instant::now()));
        Ok(())
    };
    // the daemon learns only from a scene in view
    for _ in 0..DEMO_RATE as usize {
        show(camera, &first)?;
    }
    let me = format!("/mimic-latency/{}/learn", std::process::id());
    let mut rpc = rt.block_on(RpcClient::connect(ns, &me, &format!("{daemon}/rpc:i"))).map_err(|e| format!("{daemon}/rpc:i: {e}"))?;
    let line = format!("learn {name} cell {cell}");
    let reply = rt.spawn(async move {
        let said = ask(&mut rpc, &line, Duration::from_secs(60)).await;
        let _ = rpc.close().await;
        said
    });
    for _ in 0..DEMO_RATE as usize / 2 {
        show(camera, &first)?;
    }
    for p in &path {
        show(camera, &frames.pair(Some(*p)))?;
    }
    let rest = std::time::Instant::now();
    while !reply.is_finished() && rest.elapsed() < Duration::from_secs(20) {
        show(camera, &last)?;
    }
    if !reply.is_finished() {
        reply.abort();
        return Err(format!("learn {name}: the daemon had not learnt it 20 s after the demonstration"));
    }
    let said = rt.block_on(reply).map_err(|e| e.to_string())??;
    let text = to_text(&said);
    if said_ok(&said) {
        Ok(text)
    } else {
        Err(format!("learn {name}: {text}"))
    }
}
