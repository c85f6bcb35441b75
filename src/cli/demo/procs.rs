//! The demo's processes and how it talks to them: each part started as its
//! own process beside this one, watched (one that exits fails the demo), and
//! stopped at the end, on Ctrl-C or SIGTERM, or when the demo fails.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use mimic_protocol::bottle::Bottle;
use mimic_protocol::name::NameServer;
use mimic_protocol::port::RpcClient;
use mimic_protocol::text::{from_text, to_text};
use nalgebra::Point3;

use crate::daemon::config::Config;
use crate::daemon::safety::Limits;
use crate::daemon::settings::Settings;

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// What the demo says when Ctrl-C or SIGTERM ends it.
pub const INTERRUPTED_MESSAGE: &str = "interrupted (Ctrl-C or SIGTERM): every part was stopped";

pub struct Lab {
    pub out: PathBuf,
    pub ns: String,
    pub trace: PathBuf,
    pub limits: Limits,
    children: std::sync::Mutex<Vec<(&'static str, Child)>>,
}

fn beside(name: &str) -> Result<PathBuf, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let p = exe.with_file_name(name);
    if !p.exists() {
        return Err(format!("{} is missing: build the workspace first (cargo build --release --workspace)", p.display()));
    }
    Ok(p)
}

fn free_port() -> Result<u16, String> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").map_err(|e| format!("no free port: {e}"))?;
    l.local_addr().map(|a| a.port()).map_err(|e| e.to_string())
}

impl Lab {
    pub fn start(out: &Path, transport: &str, space: &str, shown: &str) -> Result<Lab, String> {
        watch_signals();
        let (camera, robot, mimic) = (beside("mimic-fake-camera")?, beside("mimic-fake-robot")?, std::env::current_exe().map_err(|e| e.to_string())?);
        for old in ["templates", "plans", "trace.csv"] {
            let p = out.join(old);
            let _ = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
        }
        let log = |name: &str| std::fs::File::create(out.join(format!("{name}.log"))).map_err(|e| format!("{}: {e}", out.display()));
        let calib = out.join("calibration");
        let status = Command::new(&camera).arg("--scene").arg(out.join("scene.json")).arg("--write-calibration").arg(&calib).stderr(Stdio::null()).status();
        if !status.map_err(|e| e.to_string())?.success() {
            return Err("mimic-fake-camera could not write the calibration".into());
        }
        let port = free_port()?;
        let ns = format!("127.0.0.1:{port}");
        let trace = out.join("trace.csv");
        let limits = Settings::from_config(&Config::defaults())?.limits;
        let mut lab = Lab { out: out.to_path_buf(), ns: ns.clone(), trace: trace.clone(), limits, children: Default::default() };
        let yarp_home = out.join("yarp-config");
        std::fs::create_dir_all(&yarp_home).map_err(|e| e.to_string())?;
        let mut server = Command::new(&mimic);
        server.args(["yarp", "server", "--socket", &port.to_string()]).env("YARP_CONFIG_HOME", &yarp_home);
        lab.spawn("the name server", server, log("name-server")?)?;
        let rt = runtime()?;
        let ns_client = NameServer::at(([127, 0, 0, 1], port).into());
        lab.until("the name server answers", Duration::from_secs(10), || rt.block_on(ns_client.list()).is_ok())?;
        let mut r = Command::new(&robot);
        r.args(["--name-server", &ns]).arg("--trace").arg(&trace);
        lab.spawn("mimic-fake-robot", r, log("robot")?)?;
        lab.until("the fake robot's ports", Duration::from_secs(10), || rt.block_on(ns_client.query(STATE_PORT)).is_ok())?;
        let id = std::process::id();
        let (l, rr) = (format!("demo-{id}-left"), format!("demo-{id}-right"));
        let mut c = Command::new(&camera);
        c.arg("--scene").arg(out.join("scene.json"));
        c.args(["--pair", &format!("{l},{rr}"), "--follow", STATE_PORT, "--demo-at", "1000000", "--show", shown, "--name-server", &ns]);
        if transport == "yarp" {
            c.args(["--transport", "yarp"]);
        }
        lab.spawn("mimic-fake-camera", c, log("camera")?)?;
        let mut d = Command::new(&mimic);
        d.args(["daemon", "--name_server", &ns, "--cameras.left", &l, "--cameras.right", &rr, "--plan.space", space]);
        d.arg("--eyes").arg(calib.join("icubEyes.ini")).arg("--camera_to_root").arg(calib.join("cameraToRoot.ini"));
        d.arg("--templates").arg(out.join("templates")).arg("--plans").arg(out.join("plans"));
        if transport == "yarp" {
            d.args(["--cameras.transport", "yarp"]);
        }
        lab.spawn("mimic daemon", d, log("daemon")?)?;
        let rpc = Rpc::new(&lab)?;
        lab.until("the daemon sees the arm and both cameras", Duration::from_secs(30), || {
            rpc.daemon("status", Duration::from_secs(2))
                .is_ok_and(|s| !s.contains("not connected") && !s.contains("(pair_age_ms never)") && s.contains("(state idle)"))
        })?;
        Ok(lab)
    }

    fn spawn(&mut self, name: &'static str, mut c: Command, log: std::fs::File) -> Result<(), String> {
        c.env("MIMIC_LOG", "info").env_remove("YARP_NAMESPACE").stdin(Stdio::null()).stdout(Stdio::null()).stderr(log);
        let child = c.spawn().map_err(|e| format!("cannot start {name}: {e}"))?;
        if let Ok(mut children) = self.children.lock() {
            children.push((name, child));
        }
        Ok(())
    }

    /// Every part still running, and no Ctrl-C.
    pub fn check(&self) -> Result<(), String> {
        if INTERRUPTED.load(Ordering::Relaxed) {
            return Err(INTERRUPTED_MESSAGE.into());
        }
        let Ok(mut children) = self.children.lock() else { return Ok(()) };
        for (name, c) in children.iter_mut() {
            if let Ok(Some(status)) = c.try_wait() {
                return Err(format!("{name} exited ({status}); its log is in {}", self.out.display()));
            }
        }
        Ok(())
    }

    /// Waits for `ok`, checking the parts every 100 ms.
    pub fn until(&self, what: &str, limit: Duration, mut ok: impl FnMut() -> bool) -> Result<(), String> {
        let deadline = Instant::now() + limit;
        loop {
            if ok() {
                return Ok(());
            }
            self.check()?;
            if Instant::now() > deadline {
                return Err(format!("{what}: not within {limit:?} (logs in {})", self.out.display()));
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Stops every part: SIGTERM, then SIGKILL for what is still there after 2 s.
    pub fn stop(mut self) {
        self.stop_all();
    }

    /// Stops the parts last started first, each before the next, so that the
    /// daemon can still give the arm its settings back as it closes.
    fn stop_all(&mut self) {
        let Ok(mut children) = self.children.lock() else { return };
        for (_, c) in children.iter_mut().rev() {
            let _ = Command::new("kill").args(["-TERM", &c.id().to_string()]).stderr(Stdio::null()).status();
            let deadline = Instant::now() + Duration::from_secs(1);
            while Instant::now() < deadline && matches!(c.try_wait(), Ok(None)) {
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
        children.clear();
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        self.stop_all();
    }
}

pub const STATE_PORT: &str = "/icub/cartesianController/left_arm/state:o";

fn runtime() -> Result<tokio::runtime::Runtime, String> {
    tokio::runtime::Builder::new_current_thread().enable_all().build().map_err(|e| e.to_string())
}

/// Ctrl-C and SIGTERM end the demo (and, through `Lab`'s drop, every part).
fn watch_signals() {
    crate::cli::on_signal(|| INTERRUPTED.store(true, Ordering::Relaxed));
}

/// Ends when Ctrl-C or SIGTERM has come, so that no request outwaits it.
async fn interruption() {
    while !INTERRUPTED.load(Ordering::Relaxed) {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Requests to the daemon, the camera and the robot, as `yarp rpc` would send them.
pub struct Rpc {
    rt: tokio::runtime::Runtime,
    ns: NameServer,
}

impl Rpc {
    pub fn new(lab: &Lab) -> Result<Rpc, String> {
        let ns = NameServer::parse(&lab.ns).map_err(|e| e.to_string())?;
        Ok(Rpc { rt: runtime()?, ns })
    }

    fn call(&self, port: &str, line: &str, limit: Duration) -> Result<String, String> {
        let request = from_text(line).map_err(|e| format!("{line:?}: {e}"))?;
        let call = async {
            let me = format!("/mimic-demo/{}/rpc", std::process::id());
            let mut c = RpcClient::connect(&self.ns, &me, port).await.map_err(|e| format!("{port}: {e}"))?;
            let reply = tokio::time::timeout(limit, c.call(&request)).await.map_err(|_| format!("{port}: no answer to {line:?} within {limit:?}"))?;
            let _ = c.close().await;
            reply.map(|b: Bottle| to_text(&b)).map_err(|e| format!("{port}: {e}"))
        };
        self.rt.block_on(async {
            tokio::select! {
                reply = call => reply,
                _ = interruption() => Err(INTERRUPTED_MESSAGE.to_string()),
            }
        })
    }

    pub fn daemon(&self, line: &str, limit: Duration) -> Result<String, String> {
        self.call("/mimic/rpc:i", line, limit)
    }

    pub fn camera(&self, line: &str) -> Result<String, String> {
        self.call("/mimic-fake-camera/rpc", line, Duration::from_secs(5))
    }

    /// Moves the robot's hand to `xyz` over its controller's RPC and waits until it is there.
    pub fn park(&self, xyz: [f64; 3]) -> Result<(), String> {
        let port = "/icub/cartesianController/left_arm/rpc:i";
        self.call(port, &format!("[go] [xyz] 1.0 ({} {} {})", xyz[0], xyz[1], xyz[2]), Duration::from_secs(5))?;
        let deadline = Instant::now() + Duration::from_secs(10);
        while !self.call(port, "[get] [done]", Duration::from_secs(5))?.starts_with("[ack] [true]") {
            if INTERRUPTED.load(Ordering::Relaxed) {
                return Err(INTERRUPTED_MESSAGE.into());
            }
            if Instant::now() > deadline {
                return Err(format!("the arm did not reach its parked position ({:.3} {:.3} {:.3}) within 10 s", xyz[0], xyz[1], xyz[2]));
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        std::thread::sleep(Duration::from_millis(300));
        Ok(())
    }

    /// Waits for the move to end, drawing its progress when stderr is a terminal; the outcome.
    pub fn wait_move(&self, lab: &Lab, n: usize) -> Result<String, String> {
        let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            let s = self.daemon("status", Duration::from_secs(5))?;
            if !(s.contains("(state moving)") || s.contains("(state settling)") || s.contains("(state planning)")) {
                break;
            }
            if tty {
                if let Some((k, of)) = waypoint(&s) {
                    let bar = "#".repeat(k * 30 / of.max(1));
                    eprint!("\r\x1b[Kmove {n} [{bar:<30}] {k}/{of}");
                }
            }
            if Instant::now() > deadline {
                return Err("the move did not end within 2 minutes".into());
            }
            lab.check()?;
            std::thread::sleep(Duration::from_millis(200));
        }
        // idle: the move's outcome, as those who waited for it were answered
        self.daemon("wait", Duration::from_secs(5))
    }
}

fn waypoint(status: &str) -> Option<(usize, usize)> {
    let rest = status.split("(waypoint (").nth(1)?;
    let mut it = rest.split(')').next()?.split_whitespace().map(|v| v.parse::<usize>().ok());
    Some((it.next()??, it.next()??))
}

/// `(key value)` of a reply, as a number.
pub fn figure(reply: &str, key: &str) -> Option<f64> {
    reply.split(&format!("({key} ")).nth(1)?.split(')').next()?.trim().parse().ok()
}

/// Trace rows: t, x, y, z.
pub fn trace(path: &Path) -> Vec<[f64; 4]> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines().skip(1).filter_map(|l| l.split(',').take(4).map(|v| v.parse().ok()).collect::<Option<Vec<f64>>>()).map(|v| [v[0], v[1], v[2], v[3]]).collect()
}

/// A planned move the daemon wrote: its waypoints and their times.
pub struct PlannedMove {
    pub path: Vec<Point3<f64>>,
    pub times: Vec<f64>,
}

/// How many plans the daemon has written into `dir`.
pub fn plan_count(dir: &Path) -> usize {
    std::fs::read_dir(dir).map(|d| d.count()).unwrap_or(0)
}

pub fn last_move(dir: &Path) -> Option<PlannedMove> {
    let mut names: Vec<PathBuf> = std::fs::read_dir(dir).ok()?.filter_map(|e| e.ok()).map(|e| e.path()).collect();
    names.sort();
    let file = names.pop()?;
    let text = std::fs::read_to_string(&file).ok()?;
    let t = crate::files::TemplateFile::parse("plan", &text).ok()?.typed::<3>("plan").ok()?;
    let times = match &t.timing {
        crate::files::Timing::T(t) => t.clone(),
        _ => return None,
    };
    Some(PlannedMove { path: t.path.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect(), times })
}

/// Every waypoint inside the box, no step faster than the limit (checked on the
/// newest plan written).
pub fn safe(path: &[Point3<f64>], limits: &Limits) -> bool {
    let inside = path.iter().all(|p| (0..3).all(|k| p[k] >= limits.lo[k] && p[k] <= limits.hi[k]));
    inside && path.windows(2).all(|w| (w[1] - w[0]).norm() <= limits.max_step)
}

/// The speed check needs the times: every step at most `max_speed` (a part in a million over for rounding).
pub fn paced(m: &PlannedMove, limits: &Limits) -> bool {
    m.path.windows(2).zip(m.times.windows(2)).all(|(p, t)| (p[1] - p[0]).norm() <= limits.max_speed * (t[1] - t[0]) * (1.0 + 1e-6) + 1e-12)
}

/// The hand's top speed (m/s) over any `window` s of trace rows (t, x, y, z):
/// what the arm did, against the limit the plan was paced to.
pub fn fastest(rows: &[[f64; 4]], window: f64) -> f64 {
    let mut j = 0;
    let mut top: f64 = 0.0;
    for (i, a) in rows.iter().enumerate() {
        j = j.max(i);
        while j < rows.len() && rows[j][0] - a[0] < window {
            j += 1;
        }
        let Some(b) = rows.get(j) else { break };
        let d = ((b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2) + (b[3] - a[3]).powi(2)).sqrt();
        top = top.max(d / (b[0] - a[0]));
    }
    top
}

/// The trace's nearest approach to `p`.
pub fn nearest(rows: &[Point3<f64>], p: &Point3<f64>) -> f64 {
    rows.iter().map(|q| (q - p).norm()).fold(f64::INFINITY, f64::min)
}

/// A small seeded generator (xorshift64*), so that a seed repeats a game.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}
