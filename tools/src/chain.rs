//! `mimic-latency chain`: a camera that publishes stamped stereo frames with
//! markers at known places into a running daemon, timed to the tracks the
//! daemon writes on `<daemon>/tracks:o`. Over iceoryx2 the stamp is the
//! frame's capture time (CLOCK_MONOTONIC, set as it is published); over YARP
//! the envelope's time (the wall clock, as YARP stamps). With `--do`, a
//! template is performed while the pairs run (`chain_do`).

use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use mimic_ipc::header::monotonic_ns;
use mimic_protocol::admin::add_request;
use mimic_protocol::bottle::{Limits, Value};
use mimic_protocol::name::NameServer;
use mimic_protocol::port::{Port, PortOptions, RpcClient};

use crate::chain_camera::{Camera, Frames};
use crate::chain_do;
use crate::chain_plot::Sample;

/// The stages of a track's way, and what each ends with.
const STAGES: [(&str, &str); 3] = [
    ("delivery", "the frame's stamp to the daemon's camera thread having it"),
    ("tracking", "to its markers found"),
    ("out", "to the track read here (through tracks:o)"),
];

/// Samples kept for --csv and --svg at most (a 10-minute run at 1 kHz is 1.2 million).
const MOST_SAMPLES: usize = 4_000_000;

#[derive(clap::Args, Debug, Clone)]
pub struct ChainArgs {
    /// iceoryx2: frames on mimic/frames/<left>,<right> (the daemon's cameras.left and
    /// cameras.right); yarp: images on ports connected to <daemon>/cam/{left,right}:i.
    #[arg(long, default_value = "iceoryx2", value_parser = ["iceoryx2", "yarp"])]
    pub transport: String,
    /// The frame size, WxH (default 640x480; with --scene, its cameras'). The daemon's
    /// icubEyes.ini must be for this size (its w h), or it tracks none of the frames.
    #[arg(long)]
    pub size: Option<String>,
    /// Stereo pairs a second; 0: as fast as they can be sent.
    #[arg(long, default_value_t = 20.0)]
    pub rate: f64,
    /// Seconds to run.
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// The daemon's port prefix.
    #[arg(long, default_value = "/mimic")]
    pub daemon: String,
    /// The iceoryx2 cameras, as the daemon reads them.
    #[arg(long, value_name = "LEFT,RIGHT", default_value = "left,right")]
    pub pair: String,
    /// The daemon's process, for its CPU time and resident memory.
    #[arg(long)]
    pub pid: Option<u32>,
    /// One JSON object a line (each camera, stage, floor and way) instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// Every track as a row: seconds into the run, camera, microseconds.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<std::path::PathBuf>,
    /// A picture of the run: each track's latency over time and each camera's histogram.
    #[arg(long, value_name = "FILE")]
    pub svg: Option<std::path::PathBuf>,
    /// The name server (HOST:PORT); default: YARP's configuration.
    #[arg(long, value_name = "HOST:PORT")]
    pub name_server: Option<String>,
    /// Also run real YARP's `yarp latency-test` (PREFIX/bin/yarp) on the same name server
    /// for frames of this size, and print half its round trip: a frame's floor over YARP tcp.
    #[arg(long, value_name = "PREFIX")]
    pub yarp_floor: Option<std::path::PathBuf>,
    /// Render the pairs from this scene (JSON, docs/files.md) through its stereo rig instead of
    /// plain discs: the scene the daemon is calibrated for (mimic-fake-camera --scene FILE
    /// --write-calibration DIR). --do needs it.
    #[arg(long, value_name = "FILE")]
    pub scene: Option<std::path::PathBuf>,
    /// While the pairs run, `do TASK` (e.g. "circle cell 2") through <daemon>/rpc:i every
    /// --do-every seconds, each timed to its first waypoint's arrival at the robot (the
    /// motion-onset the robot writes on <controller>/events:o); a move still running at the next
    /// is stopped, and the last at the end. It moves the arm: meant for mimic-fake-robot.
    #[arg(long = "do", value_name = "TASK")]
    pub do_task: Option<String>,
    /// Seconds from one --do to the next.
    #[arg(long, default_value_t = 1.0)]
    pub do_every: f64,
    /// Before the timed run, teach the template --do names from the scene's scripted
    /// demonstration (learn NAME cell K, K the scene's demo cell).
    #[arg(long)]
    pub learn: bool,
    /// The robot's Cartesian controller, whose events:o says when a waypoint arrived.
    #[arg(long, default_value = "/icub/cartesianController/left_arm")]
    pub controller: String,
}

/// Has `source` connect to this tool's port `me` over fast_tcp, so that a
/// message need not wait for the acknowledgement of the one before.
pub(crate) async fn subscribe(ns: &NameServer, me: &str, source: &str) -> Result<(), String> {
    let mut admin = RpcClient::connect(ns, &format!("{me}/admin"), source).await.map_err(|e| format!("{source}: {e}"))?;
    let said = admin.admin(&add_request(&format!("fast_tcp:/{me}"))).await.map_err(|e| format!("{source}: {e}"))?;
    let _ = admin.close().await;
    match said.0.first().and_then(Value::as_i64) {
        Some(0) => Ok(()),
        _ => Err(format!("{source} would not connect to {me}")),
    }
}

/// Latencies in nanoseconds, 1 ns to 100 s, three significant digits.
pub fn histogram() -> Result<Histogram<u64>, String> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).map_err(|e| format!("histogram: {e}"))
}

/// Utime + stime (s), VmRSS and RssAnon (kB) of a process. VmRSS also counts
/// the shared frame buffers the process has read, RssAnon only its own memory.
fn usage(pid: u32) -> Option<(f64, u64, u64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb = |key: &str| status.lines().find(|l| l.starts_with(key))?.split_whitespace().nth(1)?.parse().ok();
    Some((ticks / 100.0, kb("VmRSS:")?, kb("RssAnon:")?))
}

/// Samples at the start, a quarter, half and three quarters of the run and its end, MB.
fn quarters(kb: &[u64]) -> String {
    match kb.len() {
        0 => "-".into(),
        n => (0..5).map(|q| format!("{:.1}", kb[(q * (n - 1)) / 4] as f64 / 1024.0)).collect::<Vec<_>>().join(" / "),
    }
}

pub fn run(a: &ChainArgs) -> Result<(), String> {
    let frames = Frames::new(a.size.as_deref(), a.scene.as_deref())?;
    let (w, h) = (frames.width, frames.height);
    if !(a.rate >= 0.0 && a.rate.is_finite() && a.duration > 0.0 && a.duration <= 3600.0) {
        return Err("--rate must be 0 or more, --duration 0 to 3600 s".into());
    }
    if a.do_task.is_some() && (a.scene.is_none() || !(a.do_every >= 0.1 && a.do_every <= 3600.0)) {
        return Err("--do needs --scene (a scene the daemon can read its task from), and --do-every 0.1 to 3600 s".into());
    }
    if a.learn && a.do_task.is_none() {
        return Err("--learn teaches the template --do names: give --do".into());
    }
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().map_err(|e| e.to_string())?;
    let ns = NameServer::locate(a.name_server.as_deref(), None).map_err(|e| e.to_string())?;
    let yarp = a.transport == "yarp";
    let mut camera = Camera::open(&rt, yarp, &ns, &a.daemon, &a.pair, &frames)?;
    if let (true, Some(task)) = (a.learn, &a.do_task) {
        let name = task.split_whitespace().next().unwrap_or_default();
        eprintln!("mimic-latency: teaching {name} from the scene's demonstration");
        let said = chain_do::teach(&rt, &ns, &a.daemon, name, &frames, &mut camera)?;
        eprintln!("mimic-latency: {said}");
    }
    // the hand at rest where a demonstration would have left it
    let hand = frames.demonstration(20.0).and_then(|(path, _)| path.last().copied());
    let still = frames.pair(hand);

    // the reader of tracks:o
    let me = format!("/mimic-latency/{}/tracks", std::process::id());
    let (reader, mut inbox) = rt.block_on(Port::open(&me, ns.clone(), PortOptions { inbox: 4096, ..PortOptions::default() })).map_err(|e| e.to_string())?;
    let tracks = format!("{}/tracks:o", a.daemon);
    rt.block_on(subscribe(&ns, &me, &tracks)).map_err(|e| format!("{e} (is the daemon running?)"))?;
    let timed = std::sync::Arc::new(std::sync::Mutex::new((histogram()?, histogram()?, 0u64, [histogram()?, histogram()?, histogram()?])));
    let keep = a.csv.is_some() || a.svg.is_some();
    let samples = std::sync::Arc::new(std::sync::Mutex::new(Vec::<Sample>::new()));
    let began = monotonic_ns();
    let collector = {
        let timed = timed.clone();
        let samples = samples.clone();
        rt.spawn(async move {
            let limits = Limits::default();
            while let Some(m) = inbox.recv().await {
                let arrived = monotonic_ns();
                let now_mono = arrived as f64 * 1e-9;
                let now_wall = mimic_protocol::latency::now();
                let Ok(b) = m.bottle(&limits) else { continue };
                // each camera's track; the pair and hand lines are the loop's
                let (Some(cam @ ("left" | "right")), Some(stamp)) = (b.0.first().and_then(Value::as_str), b.0.get(2).and_then(Value::as_f64)) else { continue };
                let ns = (((if yarp { now_wall } else { now_mono }) - stamp) * 1e9).max(1.0) as u64;
                // the daemon's own times (monotonic, as here): the frame in its camera thread, then tracked
                let at = |i: usize| b.0.get(i).and_then(Value::as_i64).map(|t| t as u64);
                let stages = match (at(5), at(6)) {
                    (Some(got), Some(done)) if done >= got => {
                        let (tracking, out) = (done - got, arrived.saturating_sub(done).max(1));
                        Some([ns.saturating_sub(tracking + out).max(1), tracking.max(1), out])
                    }
                    _ => None,
                };
                if let Ok(mut t) = timed.lock() {
                    let _ = if cam == "left" { t.0.record(ns) } else { t.1.record(ns) };
                    t.2 += 1;
                    if let Some(s) = stages {
                        for (h, v) in t.3.iter_mut().zip(s) {
                            let _ = h.record(v);
                        }
                    }
                }
                if keep {
                    if let Ok(mut s) = samples.lock() {
                        if s.len() < MOST_SAMPLES {
                            let us = stages.map(|s| s.map(|v| v as f32 / 1000.0));
                            s.push(Sample { t: (monotonic_ns() - began) as f64 * 1e-9, camera: u8::from(cam != "left"), us: ns as f64 / 1000.0, stages: us });
                        }
                    }
                }
            }
        })
    };

    // the camera
    let before = a.pid.and_then(usage);
    let started = Instant::now();
    let period = (a.rate > 0.0).then(|| Duration::from_secs_f64(1.0 / a.rate));
    let mut sent = 0u64;
    let mut watch = Watch {
        pid: a.pid,
        started,
        duration: a.duration,
        last: started,
        rss: Vec::new(),
        anon: Vec::new(),
        terminal: std::io::IsTerminal::is_terminal(&std::io::stderr()),
    };
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(a.duration);
    let dos = a.do_task.clone().map(|task| {
        let schedule = chain_do::Schedule {
            every: Duration::from_secs_f64(a.do_every),
            spread: period.unwrap_or_default().min(Duration::from_secs_f64(a.do_every / 2.0)),
            until: deadline,
        };
        rt.spawn(chain_do::perform(ns.clone(), a.daemon.clone(), a.controller.clone(), task, schedule, yarp))
    });
    while started.elapsed().as_secs_f64() < a.duration {
        camera.send(&rt, &still, sent)?;
        sent += 1;
        watch.tick(sent);
        pace(started, period, sent);
    }
    camera.close(&rt);
    watch.done();
    let dos = match dos {
        Some(task) => Some(rt.block_on(task).map_err(|e| e.to_string())??),
        None => None,
    };
    std::thread::sleep(Duration::from_millis(500));
    let elapsed = started.elapsed().as_secs_f64();
    let after = a.pid.and_then(usage);
    collector.abort();
    let _ = rt.block_on(reader.close());
    let (hl, hr, received, stages) = timed.lock().map(|t| (t.0.clone(), t.1.clone(), t.2, t.3.clone())).map_err(|_| "lock")?;
    let cpu = match (before, after) {
        (Some(b), Some(a)) => format!("{:.0}", (a.0 - b.0) / elapsed * 100.0),
        _ => "-".into(),
    };
    let rss = after.map_or("-".to_string(), |a| format!("{:.1}", a.1 as f64 / 1024.0));
    // resident memory over the run: first, largest and last sample, MB
    let mb = |kb: u64| kb as f64 / 1024.0;
    let rss_run = match (watch.rss.first(), watch.rss.iter().max(), watch.rss.last()) {
        (Some(&f), Some(&m), Some(&l)) => format!("{:.1} / {:.1} / {:.1}", mb(f), mb(m), mb(l)),
        _ => "-".into(),
    };
    // and by quarters of the run: how it grew, and how much of that was the daemon's own
    let (rss_quarters, anon_quarters) = (quarters(&watch.rss), quarters(&watch.anon));
    let samples = samples.lock().map(|mut s| std::mem::take(&mut *s)).map_err(|_| "lock")?;
    if let Some(path) = &a.csv {
        let mut text = String::with_capacity(samples.len() * 24 + 32);
        text.push_str("t_s,camera,latency_us,delivery_us,tracking_us,out_us\n");
        for s in &samples {
            let st = s.stages.map_or(",,".to_string(), |v| format!("{:.1},{:.1},{:.1}", v[0], v[1], v[2]));
            text.push_str(&format!("{:.6},{},{:.1},{st}\n", s.t, ["left", "right"][usize::from(s.camera)], s.us));
        }
        std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    if let Some(path) = &a.svg {
        let title = format!("{} stereo pairs {w}x{h} over {} at {} Hz: frame stamp to track, per track", sent, a.transport, a.rate);
        std::fs::write(path, crate::chain_plot::svg(&samples, &title)).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    let lost = (2 * sent).saturating_sub(received);
    // the chain's figures stand without it, so a floor that cannot be had is only said
    let floor = a
        .yarp_floor
        .as_ref()
        .and_then(|prefix| yarp_floor(&rt, prefix, &ns, w * h * 3, 200).inspect_err(|e| eprintln!("mimic-latency: no YARP floor: {e}")).ok());
    if a.json {
        if let Some((p50, p99, n)) = floor {
            println!("{{\"floor\":\"yarp latency-test, half the round trip\",\"bytes\":{},\"frames\":{n},\"p50_us\":{p50:.1},\"p99_us\":{p99:.1}}}", w * h * 3);
        }
        for (cam, hist) in [("left", &hl), ("right", &hr)] {
            println!(
                "{{\"transport\":\"{}\",\"camera\":\"{cam}\",\"size\":\"{w}x{h}\",\"rate\":{},\"pairs_sent\":{sent},\"tracks\":{},{},\"daemon_cpu_percent\":\"{cpu}\",\"daemon_rss_mb\":\"{rss}\",\"daemon_rss_first_max_last_mb\":\"{rss_run}\",\"daemon_rss_quarters_mb\":\"{rss_quarters}\",\"daemon_own_quarters_mb\":\"{anon_quarters}\"}}",
                a.transport,
                a.rate,
                hist.len(),
                json_figures(hist)
            );
        }
        for (stage, hist) in STAGES.iter().zip(&stages).filter(|(_, h)| !h.is_empty()) {
            println!("{{\"transport\":\"{}\",\"stage\":\"{}\",\"tracks\":{},{}}}", a.transport, stage.0, hist.len(), json_figures(hist));
        }
        if let (Some(d), Some(task)) = (&dos, &a.do_task) {
            let refusal = d.first_refusal.as_deref().map_or("null".into(), |r| serde_json::Value::from(r).to_string());
            println!(
                "{{\"do\":{},\"asked\":{},\"refused\":{},\"first_refusal\":{refusal},\"without_arrival\":{}}}",
                serde_json::Value::from(task.as_str()),
                d.asked,
                d.refused,
                d.unseen
            );
            for (way, hist) in chain_do::WAYS.iter().zip(&d.hist).filter(|(_, h)| !h.is_empty()) {
                println!("{{\"do\":{},\"way\":\"{}\",\"dos\":{},{}}}", serde_json::Value::from(task.as_str()), way.0, hist.len(), json_figures(hist));
            }
        }
    } else {
        let pace = if a.rate > 0.0 { format!("{} Hz", a.rate) } else { format!("as fast as possible ({:.0} Hz)", sent as f64 / elapsed) };
        println!("{} stereo pairs {w}x{h} over {} at {pace}; microseconds from the frame's stamp to its track on {tracks}", sent, a.transport);
        println!("{:<7} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}", "camera", "p50", "p90", "p99", "p99.9", "max", "tracks");
        for (cam, hist) in [("left", &hl), ("right", &hr)] {
            println!("{cam:<7} {} {:>8}", columns(hist), hist.len());
        }
        if !stages[0].is_empty() {
            println!("the way, both cameras, as the daemon timed it:");
            println!("{:<9} {:>8} {:>8} {:>8} {:>8} {:>8}", "stage", "p50", "p90", "p99", "p99.9", "max");
            for (stage, hist) in STAGES.iter().zip(&stages) {
                println!("{:<9} {}  {}", stage.0, columns(hist), stage.1);
            }
        }
        if let Some((p50, p99, n)) = floor {
            println!("floor: real YARP's latency-test, {} B frames, half the round trip of {n}: p50 {p50:.1} us, p99 {p99:.1} us", w * h * 3);
        }
        println!("frames without a track (dropped on the way or skipped for a newer one): {lost}; daemon CPU {cpu}%, RSS {rss} MB after the run");
        println!(
            "daemon RSS each second, MB: first / largest / last {rss_run}; at the start, a quarter, half, three quarters and the end of the run {rss_quarters} (its own memory, RssAnon, without the shared frames it has read: {anon_quarters})"
        );
        if let (Some(d), Some(task)) = (&dos, &a.do_task) {
            println!(
                "do {task}, every {} s: {} asked, {} refused, {} planned without a waypoint at the robot within 2 s; microseconds:",
                a.do_every, d.asked, d.refused, d.unseen
            );
            println!("{:<13} {:>8} {:>8} {:>8} {:>8} {:>8} {:>5}", "way", "p50", "p90", "p99", "p99.9", "max", "dos");
            for (way, hist) in chain_do::WAYS.iter().zip(&d.hist) {
                println!("{:<13} {} {:>5}  {}", way.0, columns(hist), hist.len(), way.1);
            }
            if let Some(r) = &d.first_refusal {
                println!("the first refusal: {r}");
            }
        }
    }
    Ok(())
}

/// p50, p90, p99, p99.9 and the largest, in microseconds.
fn figures(hist: &Histogram<u64>) -> [f64; 5] {
    [0.5, 0.9, 0.99, 0.999, 1.0].map(|p| if p < 1.0 { hist.value_at_quantile(p) } else { hist.max() } as f64 / 1000.0)
}

/// [`figures`] as JSON fields.
fn json_figures(hist: &Histogram<u64>) -> String {
    let f = figures(hist);
    format!("\"p50_us\":{:.1},\"p90_us\":{:.1},\"p99_us\":{:.1},\"p999_us\":{:.1},\"max_us\":{:.1}", f[0], f[1], f[2], f[3], f[4])
}

/// [`figures`] as table columns.
fn columns(hist: &Histogram<u64>) -> String {
    figures(hist).map(|v| format!("{v:>8.1}")).join(" ")
}

/// Real YARP's `yarp latency-test`, server and client, on the name server `ns`:
/// `frames` round trips of `bytes`; half of them, p50 and p99 in us, and how many.
fn yarp_floor(rt: &tokio::runtime::Runtime, prefix: &std::path::Path, ns: &NameServer, bytes: usize, frames: usize) -> Result<(f64, f64, usize), String> {
    use std::process::{Command, Stdio};
    let dir = std::env::temp_dir().join(format!("mimic-latency-floor-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    // real YARP finds the name server through its configuration file
    std::fs::write(dir.join("yarp.conf"), format!("{} {} yarp\n", ns.addr.ip(), ns.addr.port())).map_err(|e| e.to_string())?;
    let yarp = || {
        let mut c = Command::new(prefix.join("bin/yarp"));
        c.env("LD_LIBRARY_PATH", prefix.join("lib"))
            .env("YARP_DATA_DIRS", prefix.join("share/yarp"))
            .env("YARP_CONFIG_HOME", &dir)
            .env_remove("YARP_NAMESPACE");
        c.stdout(Stdio::null()).stderr(Stdio::null());
        c
    };
    // Real YARP's client now and then never finishes (seen with large frames on a
    // busy machine), where it otherwise takes about a second: each try is bounded,
    // and a fresh server and client try again.
    const TRIES: usize = 3;
    let log = dir.join(format!("floor_{bytes}.txt"));
    let mut finished = false;
    for attempt in 1..=TRIES {
        let _ = std::fs::remove_file(&log);
        let mut server = yarp().args(["latency-test", "--server"]).spawn().map_err(|e| format!("{}: {e}", prefix.join("bin/yarp").display()))?;
        // the client gives up at once if the server's port is not yet registered, or
        // registered and not yet listening (YARP registers a name a moment before)
        let listening = || {
            let addr = rt.block_on(ns.query("/latencyTest/server")).ok().and_then(|c| c.socket_addr());
            addr.is_some_and(|a| std::net::TcpStream::connect_timeout(&a, Duration::from_secs(1)).is_ok())
        };
        let up = Instant::now() + Duration::from_secs(20);
        while !listening() && Instant::now() < up {
            std::thread::sleep(Duration::from_millis(50));
        }
        // the client exits with -1 after --customtest; what it logged is what counts
        let client = yarp()
            .args(["latency-test", "--client", "--nframes", &frames.to_string(), "--customtest", &format!("({bytes})"), "--logfile"])
            .arg(dir.join("floor_"))
            .spawn();
        let deadline = Instant::now() + Duration::from_secs(20);
        if let Ok(mut client) = client {
            while client.try_wait().ok().flatten().is_none() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(100));
            }
            // an exit with nothing logged (a client that found no server) is no run
            finished = client.try_wait().ok().flatten().is_some() && std::fs::metadata(&log).is_ok_and(|m| m.len() > 0);
            let _ = client.kill();
            let _ = client.wait();
        }
        let _ = server.kill();
        let _ = server.wait();
        if finished {
            break;
        }
        // killed, they left their names behind: the next client must not find the old server's
        for name in ["/latencyTest/server", "/latencyTest/client"] {
            let _ = rt.block_on(ns.unregister(name));
        }
        eprintln!("mimic-latency: real yarp latency-test did not log {frames} round trips of {bytes} B in 20 s (try {attempt} of {TRIES})");
    }
    if !finished {
        let _ = std::fs::remove_dir_all(&dir);
        return Err(format!("real yarp latency-test did not log {frames} round trips of {bytes} B in {TRIES} tries of 20 s"));
    }
    let text = std::fs::read_to_string(&log).map_err(|e| format!("{}: {e} (did real yarp latency-test run?)", log.display()))?;
    let _ = std::fs::remove_dir_all(&dir);
    let mut half: Vec<f64> = text.lines().filter_map(|l| l.split_whitespace().next()?.parse::<f64>().ok()).map(|ms| ms * 500.0).collect();
    if half.is_empty() {
        return Err(format!("{}: no round trip logged", log.display()));
    }
    half.sort_by(f64::total_cmp);
    let at = |p: f64| half[((p * half.len() as f64).ceil() as usize).clamp(1, half.len()) - 1];
    Ok((at(0.5), at(0.99), half.len()))
}

/// Once a second: the daemon's resident memory, and on a terminal how far the run is.
struct Watch {
    pid: Option<u32>,
    started: Instant,
    duration: f64,
    last: Instant,
    /// kB, a sample a second: VmRSS, and RssAnon
    rss: Vec<u64>,
    anon: Vec<u64>,
    terminal: bool,
}

impl Watch {
    fn tick(&mut self, sent: u64) {
        if self.last.elapsed() < Duration::from_secs(1) {
            return;
        }
        self.last = Instant::now();
        if let Some((_, rss, anon)) = self.pid.and_then(usage) {
            self.rss.push(rss);
            self.anon.push(anon);
        }
        if self.terminal {
            let t = self.started.elapsed().as_secs_f64();
            let bar = ((t / self.duration).min(1.0) * 30.0) as usize;
            eprint!("\r[{}{}] {t:.0} / {:.0} s, {sent} pairs sent", "#".repeat(bar), " ".repeat(30 - bar), self.duration);
        }
    }

    fn done(&self) {
        if self.terminal {
            eprintln!();
        }
    }
}

fn pace(started: Instant, period: Option<Duration>, sent: u64) {
    if let Some(p) = period {
        std::thread::sleep((started + p.mul_f64(sent as f64)).saturating_duration_since(Instant::now()));
    }
}
