//! `mimic daemon` as a lab runs it, every part its own process: `mimic yarp
//! server`, the fake stereo camera rendering a board, the fake robot, and the
//! daemon, driven through its RPC port by real `yarp rpc`. Deadlines here are
//! generous; the exact timing rules are tested in `daemon_heart.rs`.

mod support;

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use mimic_ipc::frames::{FrameSubscriber, MAX_SUBSCRIBERS};
use mimic_tools::scene::SceneFile;
use support::{beside_mimic, lines, Kill, Yarp};

const SCENE: &str = include_str!("../examples/board.scene.json");
const STATE: &str = "/icub/cartesianController/left_arm/state:o";

struct Lab {
    y: Yarp,
    dir: tempfile::TempDir,
    pair: (String, String),
    robot: Option<Kill>,
    camera: Option<Kill>,
    /// The fake camera's transport flags.
    camera_args: Vec<String>,
    daemon: Option<Kill>,
    trace: PathBuf,
    /// What the daemon says on events:o, a line each, read by `mimic yarp read`.
    events: Option<(Kill, std::sync::mpsc::Receiver<String>)>,
}

impl Lab {
    fn start(tag: &str) -> Lab {
        Lab::start_with(tag, &[])
    }

    fn start_with(tag: &str, camera_args: &[&str]) -> Lab {
        let y = Yarp::start_mimic();
        let dir = calibrated();
        let id = std::process::id();
        let pair = (format!("{tag}-l-{id}"), format!("{tag}-r-{id}"));
        let trace = dir.path().join("trace.csv");
        let camera_args = camera_args.iter().map(|s| s.to_string()).collect();
        let mut lab = Lab { y, dir, pair, robot: None, camera: None, camera_args, daemon: None, trace, events: None };
        lab.start_robot();
        lab.start_camera();
        lab
    }

    fn ns(&self) -> String {
        self.y.ns.addr.to_string()
    }

    fn start_robot(&mut self) {
        let robot = beside_mimic("mimic-fake-robot").args(["--name-server", &self.ns()]).arg("--trace").arg(&self.trace).spawn().expect("fake robot");
        self.robot = Some(Kill(robot));
        self.y.wait_for(STATE);
    }

    fn start_camera(&mut self) {
        let camera = beside_mimic("mimic-fake-camera")
            .arg("--scene")
            .arg(self.dir.path().join("scene.json"))
            .args(["--pair", &format!("{},{}", self.pair.0, self.pair.1), "--follow", STATE, "--demo-at", "100000", "--name-server", &self.ns()])
            .args(&self.camera_args)
            .spawn()
            .expect("fake camera");
        self.camera = Some(Kill(camera));
        self.y.wait_for("/mimic-fake-camera/rpc");
    }

    fn start_daemon(&mut self, extra: &[&str]) {
        self.start_daemon_seeing(extra, true);
    }

    /// The daemon, waited on until it sees the arm and, when `cameras`, until its cameras pair.
    fn start_daemon_seeing(&mut self, extra: &[&str], cameras: bool) {
        let d = self.dir.path();
        let log = std::fs::File::options().create(true).append(true).open(d.join("daemon.log")).expect("log");
        let daemon =
            daemon_command(&self.ns(), d, &self.pair).args(extra).env("MIMIC_LOG", "info").stdout(Stdio::null()).stderr(log).spawn().expect("mimic daemon");
        self.daemon = Some(Kill(daemon));
        self.y.wait_for("/mimic/rpc:i");
        self.y.wait_for("/mimic/events:o");
        let mut reader = std::process::Command::new(env!("CARGO_BIN_EXE_mimic"))
            .args(["yarp", "--name-server", &self.ns(), "read", "/test/events", "/mimic/events:o"])
            .env("MIMIC_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("mimic yarp read");
        let rx = lines(reader.stdout.take().expect("stdout"));
        self.events = Some((Kill(reader), rx));
        // the arm connects, and the cameras pair
        self.until("the daemon sees the arm and the cameras", Duration::from_secs(30), |lab| {
            let s = lab.rpc("status");
            s.contains("(arm \"/icub/cartesianController/left_arm\")") && (!cameras || !s.contains("(pair_age_ms never)"))
        });
    }

    fn log(&self) -> String {
        std::fs::read_to_string(self.dir.path().join("daemon.log")).unwrap_or_default()
    }

    fn rpc(&self, line: &str) -> String {
        rpc(&self.y, line)
    }

    fn camera_rpc(&self, line: &str) -> String {
        self.y.run("yarp", &["rpc", "/mimic-fake-camera/rpc"], &format!("{line}\n"))
    }

    fn until(&self, what: &str, limit: Duration, mut ok: impl FnMut(&Lab) -> bool) {
        let deadline = Instant::now() + limit;
        while !ok(self) {
            assert!(Instant::now() < deadline, "{what}: not within {limit:?}\n{}", self.log());
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// The next event that starts with `word`, and when it came.
    fn event(&self, word: &str, limit: Duration) -> (String, Instant) {
        let rx = &self.events.as_ref().expect("events").1;
        let deadline = Instant::now() + limit;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(l) if l.trim_start_matches('"').starts_with(word) => return (l, Instant::now()),
                Ok(_) => {}
                Err(_) => panic!("no {word} event within {limit:?}\n{}", self.log()),
            }
        }
    }

    /// `do circle cell K`, planned, then `run` of the move streamed.
    fn moving(&self, cell: usize, run: Duration) {
        let planned = self.rpc(&format!("do circle cell {cell}"));
        assert!(planned.starts_with("[ok] planned"), "{planned}");
        self.event("moving", Duration::from_secs(5));
        std::thread::sleep(run);
    }

    /// `learn NAME cell K` while the scripted person draws in cell `demo_cell`.
    fn learn(&self, name: &str, cell: usize) -> String {
        std::thread::scope(|s| {
            let y = &self.y;
            let learning = s.spawn(move || rpc(y, &format!("learn {name} cell {cell}")));
            self.until("the daemon is learning", Duration::from_secs(10), |lab| lab.rpc("status").contains("(state learning)"));
            assert!(self.camera_rpc(&format!("demo {cell} A")).contains("[ok]"));
            learning.join().expect("learn")
        })
    }
}

/// A folder with the board scene and the fake camera's calibration of it.
fn calibrated() -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("temp dir");
    let d = dir.path();
    std::fs::write(d.join("scene.json"), SCENE).expect("scene");
    let status = beside_mimic("mimic-fake-camera").arg("--scene").arg(d.join("scene.json")).arg("--write-calibration").arg(d).status();
    assert!(status.expect("run the fake camera").success(), "the calibration is written");
    dir
}

/// `mimic daemon` on name server `ns`, its calibration and templates in `d`, reading
/// the iceoryx2 cameras `pair`.
fn daemon_command(ns: &str, d: &Path, pair: &(String, String)) -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_mimic"));
    c.args(["daemon", "--name_server", ns, "--cameras.left", &pair.0, "--cameras.right", &pair.1])
        .arg("--eyes")
        .arg(d.join("icubEyes.ini"))
        .arg("--camera_to_root")
        .arg(d.join("cameraToRoot.ini"))
        .arg("--templates")
        .arg(d.join("templates"));
    c
}

/// One request through real `yarp rpc`; the reply line.
fn rpc(y: &Yarp, line: &str) -> String {
    let out = y.run("yarp", &["rpc", "/mimic/rpc:i"], &format!("{line}\n"));
    out.lines().find(|l| l.starts_with("Response:")).map(|l| l.trim_start_matches("Response: ").to_string()).unwrap_or(out)
}

/// `(key N)` of a reply, 0 when it has none.
fn support_figure(reply: &str, key: &str) -> u64 {
    support::figure(reply, key).unwrap_or(0)
}

/// Trace rows: t, x, y, z.
fn trace(path: &Path) -> Vec<[f64; 4]> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines().skip(1).filter_map(|l| l.split(',').take(4).map(|v| v.parse().ok()).collect::<Option<Vec<f64>>>()).map(|v| [v[0], v[1], v[2], v[3]]).collect()
}

/// The pen-down part of a trace (within 3 mm of the board's plane) against the
/// scripted circle in `cell`: the largest radial error, and the share inside the cell.
fn mark(rows: &[[f64; 4]], since: f64, cell: usize) -> (f64, f64, usize) {
    let scene = SceneFile::parse(SCENE).expect("scene");
    let board = scene.board_named(Some("A")).expect("board");
    let centre = board.cell(cell);
    let n = board.normal();
    let radius = board.size / 3.0 * 0.3;
    let down: Vec<nalgebra::Vector3<f64>> =
        rows.iter().filter(|r| r[0] >= since).map(|r| nalgebra::Point3::new(r[1], r[2], r[3]) - centre).filter(|d| n.dot(d).abs() < 0.003).collect();
    let worst = down.iter().map(|d| ((d - n * n.dot(d)).norm() - radius).abs()).fold(0.0, f64::max);
    // inside the cell: within half a cell side of its centre, along both of its axes
    let half = board.size / 6.0;
    let rot = board.rotation();
    let inside = down.iter().filter(|d| (rot.transpose() * **d).x.abs() < half && (rot.transpose() * **d).y.abs() < half).count();
    (worst, inside as f64 / down.len().max(1) as f64, down.len())
}

#[test]
fn learn_and_do_through_real_yarp_rpc_draw_the_mark_in_the_asked_cell() {
    let mut lab = Lab::start("learn");
    lab.start_daemon(&[]);
    assert!(lab.rpc("help").contains("learn NAME [cell K]"));
    let learnt = lab.learn("circle", 4);
    assert!(learnt.starts_with("[ok]") && learnt.contains("learnt circle"), "{learnt}");
    lab.event("learnt", Duration::from_secs(5));
    assert_eq!(lab.rpc("templates"), "[ok] circle");
    assert!(lab.rpc("show circle").contains("(cell 4)"));
    let files: Vec<String> = std::fs::read_dir(lab.dir.path().join("templates/circle"))
        .expect("template folder")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(files.len(), 4, "{files:?}");

    // the mark in another cell
    let since = trace(&lab.trace).last().map_or(0.0, |r| r[0]);
    let planned = lab.rpc("do circle cell 2");
    assert!(planned.starts_with("[ok] planned"), "{planned}");
    // a limit set while the arm moves says it holds from the next do (the move keeps its pace)
    let set = lab.rpc("set safety.max_speed 0.2");
    assert!(set.contains("from the next do: the move now moving keeps the settings it began with"), "{set}");
    let done = lab.rpc("wait");
    assert!(done.starts_with("[ok] done"), "{done}\n{}", lab.log());
    let (worst, inside, points) = mark(&trace(&lab.trace), since, 2);
    eprintln!("cell 2: {points} pen-down samples, {:.0}% inside the cell, largest radial error {:.2} mm", inside * 100.0, worst * 1000.0);
    assert!(points > 50, "{points} pen-down samples");
    assert!(inside >= 0.95, "{:.0}% of the mark inside its cell", inside * 100.0);
    assert!(worst < 0.006, "the mark is {:.2} mm off the ideal circle", worst * 1000.0);

    // errors, each with its reason
    for (line, says) in [
        ("do square", "no template \\\"square\\\""),
        ("do circle via (1 2)", "three finite numbers"),
        ("do circle cell 12", "0 to 8"),
        ("learn ../x", "not a template name"),
        ("forget square", "no template"),
        ("set name /x", "cannot be changed"),
        ("jump", "unknown command"),
    ] {
        let r = lab.rpc(line);
        assert!(r.starts_with("[fail]") && r.contains(says), "{line}: {r}");
    }
    // do while learning
    std::thread::scope(|s| {
        let y = &lab.y;
        let learning = s.spawn(move || rpc(y, "learn wave cell 1"));
        lab.until("learning", Duration::from_secs(10), |lab| lab.rpc("status").contains("(state learning)"));
        assert!(lab.rpc("do circle cell 4").contains("busy learning"));
        assert!(lab.rpc("stop").starts_with("[ok]"));
        let r = learning.join().expect("learn");
        assert!(r.starts_with("[fail]") && r.contains("no demonstration"), "{r}");
    });
    // no board in view
    assert!(lab.camera_rpc("board A 0.5 0.5 0.5 0 0 0 0.15").contains("[ok]"));
    // (a learn that started would wait for its demonstration: give the cameras a moment)
    std::thread::sleep(Duration::from_secs(1));
    let r = lab.rpc("learn gone cell 4");
    assert!(r.starts_with("[fail]") && r.contains("not in view"), "{r}");
}

#[test]
fn refusals_restarts_and_broken_templates() {
    let mut lab = Lab::start("refuse");
    // a broken template folder and a stray file beside the good ones
    let templates = lab.dir.path().join("templates");
    std::fs::create_dir_all(templates.join("broken")).expect("folder");
    std::fs::write(templates.join("broken/meta.json"), "{\"version\": 1, \"kind\": ").expect("write");
    lab.start_daemon(&[]);
    assert!(lab.log().contains("skipped") && lab.log().contains("broken"), "{}", lab.log());
    assert!(lab.learn("circle", 4).starts_with("[ok]"));
    // a second daemon of the same name is refused while the first runs (it would take the arm's commands)
    let mut second = daemon_command(&lab.ns(), lab.dir.path(), &lab.pair)
        .env("MIMIC_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("second daemon");
    let t = Instant::now();
    while second.try_wait().expect("wait").is_none() && t.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = second.kill();
    let out = second.wait_with_output().expect("output");
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && said.contains("/mimic/rpc:i is open already"), "{:?}: {said}", out.status);
    assert_eq!(lab.rpc("templates"), "[ok] circle", "the first daemon goes on");
    // the daemon killed and started again (its name left behind): the template is there
    lab.daemon = None;
    lab.events = None;
    lab.start_daemon(&["--safety.box", "-0.45 -0.35 -0.15 -0.10 0.10 0.05"]);
    assert_eq!(lab.rpc("templates"), "[ok] circle");
    let before = trace(&lab.trace).last().copied().expect("trace");
    let r = lab.rpc("do circle cell 4");
    assert!(r.starts_with("[fail]") && r.contains("workspace box"), "{r}");
    lab.event("refused", Duration::from_secs(5));
    std::thread::sleep(Duration::from_millis(500));
    let after: Vec<[f64; 4]> = trace(&lab.trace).into_iter().filter(|r| r[0] > before[0]).collect();
    assert!(!after.is_empty());
    assert!(after.iter().all(|r| r[1..] == before[1..]), "the arm never moved");
}

#[test]
fn a_learn_the_daemon_is_stopped_in_is_saved_and_its_asker_answered() {
    let mut lab = Lab::start("closing");
    lab.start_daemon(&[]);
    let pid = lab.daemon.as_ref().expect("daemon").0.id().to_string();
    let reply = std::thread::scope(|s| {
        let y = &lab.y;
        let learning = s.spawn(move || rpc(y, "learn circle cell 4"));
        lab.until("the daemon is learning", Duration::from_secs(10), |lab| lab.rpc("status").contains("(state learning)"));
        assert!(lab.camera_rpc("demo 4 A").contains("[ok]"));
        // the circle drawn (4.7 s of the demonstration's 6.2), the pen lifting: the daemon is told to stop
        std::thread::sleep(Duration::from_millis(5500));
        assert!(std::process::Command::new("kill").args(["-TERM", &pid]).status().expect("kill").success());
        learning.join().expect("learn")
    });
    let ended = lab.daemon.take().expect("daemon").0.wait().expect("the daemon ends");
    assert!(ended.success(), "{ended:?}\n{}", lab.log());
    assert!(reply.starts_with("[ok]") && reply.contains("learnt circle") && reply.contains("saved in"), "{reply}\n{}", lab.log());
    assert!(lab.dir.path().join("templates/circle/meta.json").exists(), "the template is on disk");
}

#[test]
fn the_robot_or_the_cameras_going_silent_mid_move_stop_the_stream() {
    let mut lab = Lab::start("silent");
    lab.start_daemon(&[]);
    assert!(lab.learn("circle", 4).starts_with("[ok]"));
    // the robot killed mid-move
    lab.moving(4, Duration::from_millis(800));
    let killed = Instant::now();
    lab.robot = None;
    let (stopped, at) = lab.event("stopped", Duration::from_secs(5));
    eprintln!("robot killed: {stopped} after {} ms", (at - killed).as_millis());
    assert!(stopped.contains("state:o") || stopped.contains("arm"), "{stopped}");
    // a new robot: the daemon connects again and the next move works
    lab.start_robot();
    lab.until("the arm is back", Duration::from_secs(30), |lab| {
        !lab.rpc("status").contains("not connected") && lab.rpc("do circle cell 4").starts_with("[ok] planned")
    });
    assert!(lab.rpc("wait").starts_with("[ok] done"));
    // the camera killed mid-move
    lab.moving(5, Duration::from_millis(500));
    let killed = Instant::now();
    lab.camera = None;
    let (stopped, at) = lab.event("stopped", Duration::from_secs(5));
    eprintln!("camera killed: {stopped} after {} ms", (at - killed).as_millis());
    assert!(stopped.contains("cameras"), "{stopped}");
}

#[test]
fn a_camera_whose_frames_cannot_be_subscribed_to_yet_is_tried_again_until_they_can() {
    let mut lab = Lab::start("retry");
    // every subscriber slot of the left camera's frames taken
    let taken: Vec<_> = (0..MAX_SUBSCRIBERS).map(|_| FrameSubscriber::open(&lab.pair.0).expect("a subscriber")).collect();
    lab.start_daemon_seeing(&[], false);
    let refused = format!("camera left: {}: cannot create a subscriber", lab.pair.0);
    lab.until("the daemon says it tries again", Duration::from_secs(20), |lab| lab.log().contains(&refused));
    assert!(lab.log().contains("trying again every 1 s"), "{}", lab.log());
    assert!(lab.rpc("status").contains("(pair_age_ms never)"), "no pair while the left camera is refused");
    drop(taken);
    lab.until("the cameras pair", Duration::from_secs(30), |lab| !lab.rpc("status").contains("(pair_age_ms never)"));
    assert_eq!(lab.log().matches(&refused).count(), 1, "the same refusal logged once:\n{}", lab.log());
}

#[test]
fn hostile_peers_on_every_daemon_port_are_dropped_and_counted() {
    use std::io::{Read, Write};
    let mut lab = Lab::start("hostile");
    lab.start_daemon(&[]);
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
    let ports = ["/mimic/rpc:i", "/mimic/events:o", "/mimic/tracks:o", "/mimic/arm/command:o", "/mimic/arm/state:i", "/mimic/arm/events:i"];
    for port in ports {
        let contact = rt.block_on(lab.y.ns.query(port)).unwrap_or_else(|e| panic!("{port}: {e}"));
        let addr = contact.socket_addr().expect("address");
        let attacks: [&[u8]; 4] = [
            b"\x00\x01\x02\x03garbage that is no protocol",
            // a binary hello, then a message that claims 2 GiB
            b"YA\x00\x00\x00\x00RP\x07\x00\x00\x00/hostileYA\xff\xff\xff\x7f\x00\x00\x00\x00RP",
            b"CONNECT /hostile\r\nd\r\n(((((((((\xff\xfe not text\r\n",
            b"CONNECT /h\xc3\xa9\r\n\xc3\xa9\xc3\xa9\r\n",
        ];
        for attack in attacks {
            let mut s = std::net::TcpStream::connect(addr).expect("connect");
            let _ = s.write_all(attack);
            s.set_read_timeout(Some(Duration::from_secs(2))).expect("timeout");
            let mut sink = [0u8; 4096];
            let _ = s.read(&mut sink);
        }
        // the port still serves, and counted who it dropped
        let mut s = std::net::TcpStream::connect(addr).expect("connect");
        s.write_all(b"CONNECT /test/look\r\n*\r\n").expect("write");
        s.set_read_timeout(Some(Duration::from_secs(5))).expect("timeout");
        let mut said = String::new();
        let mut buf = [0u8; 4096];
        while !said.contains("Counters:") {
            match s.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => said.push_str(&String::from_utf8_lossy(&buf[..n])),
            }
        }
        let bad: u64 = said.split("Counters: ").nth(1).and_then(|c| c.split(" dropped in, ").next()).map_or(0, |_| {
            said.split(", ").find(|p| p.ends_with("bad peers")).and_then(|p| p.split_whitespace().next()).and_then(|n| n.parse().ok()).unwrap_or(0)
        });
        assert!(bad >= 2, "{port}: {said}");
    }
    let status = lab.rpc("status");
    assert!(status.starts_with("[ok] (state idle)"), "{status}");
    // (the figures are a second old at most)
    lab.until("status counts the dropped peers", Duration::from_secs(5), |lab| support_figure(&lab.rpc("status"), "port_faults") >= 2 * ports.len() as u64);
    assert!(lab.daemon.as_mut().expect("daemon").0.try_wait().expect("wait").is_none(), "the daemon is alive");
}

#[test]
fn frames_the_daemon_cannot_track_are_counted_apart_and_said_once() {
    // in place of the scene's cameras (calibrated at 640x480): the left in rgba8, the
    // right at 320x240 with every fifth frame's header lying
    let mut lab = Lab::start("rgba");
    lab.camera = None;
    let pattern = |name: &str, extra: &[&str]| Kill(beside_mimic("mimic-fake-camera").args(["--camera", name]).args(extra).spawn().expect("fake camera"));
    let _cameras = [pattern(&lab.pair.0, &["--format", "rgba8"]), pattern(&lab.pair.1, &["--corrupt-every", "5", "--width", "320", "--height", "240"])];
    lab.start_daemon_seeing(&[], false);
    let says = [
        "camera left: rgba8 frames are not tracked: send rgb8, bgr8 or mono8",
        "camera right: frames whose header disagrees with their pixels",
        "camera right: frames of 320x240, but icubEyes.ini calibrates this camera at 640x480: not tracked",
    ];
    // each camera is read once its service opens (a second later when it opened while
    // the camera was still making it), so both are waited for, not the first
    lab.until("every reason logged", Duration::from_secs(20), |lab| {
        let log = lab.log();
        says.iter().all(|s| log.contains(s))
    });
    lab.until("malformed frames counted", Duration::from_secs(10), |lab| support_figure(&lab.rpc("status"), "malformed") > 20);
    let status = lab.rpc("status");
    assert!(status.contains("(camera_left (fps 0)") && status.contains("(camera_right (fps 0)"), "{status}");
    let learn = lab.rpc("learn circle cell 4");
    assert!(learn.contains("no stereo pair") && learn.contains("camera left refused") && learn.contains("camera right refused"), "{learn}");
    let log = lab.log();
    for said in says {
        assert_eq!(log.matches(said).count(), 1, "{said:?} once:\n{log}");
    }
}

#[test]
fn frames_over_yarp_image_ports_give_tracks_that_real_yarp_reads_and_a_move() {
    let mut lab = Lab::start_with("yarpcam", &["--transport", "yarp"]);
    lab.y.wait_for("/icub/cam/left");
    lab.start_daemon(&["--cameras.transport", "yarp"]);
    let status = lab.rpc("status");
    assert!(status.contains("(camera_left (fps"), "{status}");
    let out = lab.y.run_for("yarp", &["read", "/test/tracks", "/mimic/tracks:o"], Duration::from_secs(4));
    assert!(out.lines().any(|l| l.starts_with("left ") && l.contains("(hand ")), "{}", &out[..out.len().min(600)]);
    assert!(out.lines().any(|l| l.starts_with("right ")));
    let hand = out.lines().find(|l| l.starts_with("hand ")).unwrap_or_else(|| panic!("no triangulated hand: {}", &out[..out.len().min(600)]));
    // the robot's hand, where the fake robot starts it: -0.3 -0.1 0.1
    let xyz: Vec<f64> = hand.split(['(', ')']).nth(1).expect("a list").split_whitespace().map(|v| v.parse().expect("number")).collect();
    let off = ((xyz[0] + 0.3).powi(2) + (xyz[1] + 0.1).powi(2) + (xyz[2] - 0.1).powi(2)).sqrt();
    assert!(off < 0.003, "the triangulated hand is {:.1} mm from the robot's: {hand}", off * 1000.0);
    assert!(lab.learn("circle", 4).starts_with("[ok]"));
    assert!(lab.rpc("do circle cell 0").starts_with("[ok] planned"));
    assert!(lab.rpc("wait").starts_with("[ok] done"));
    // the camera restarted: the daemon asks it again to send, and pairs come again
    lab.camera = None;
    lab.until("the pairs stop", Duration::from_secs(10), |lab| support_figure(&lab.rpc("status"), "pair_age_ms") > 1000);
    lab.start_camera();
    lab.until("the restarted camera's pairs", Duration::from_secs(20), |lab| support_figure(&lab.rpc("status"), "pair_age_ms") < 500);
    assert!(lab.log().contains("no longer sends to /mimic/cam/left:i"), "{}", lab.log());
}

#[test]
fn the_daemon_killed_mid_move_comes_back_with_its_templates_and_moves_again() {
    let mut lab = Lab::start("killed");
    lab.start_daemon(&[]);
    assert!(lab.learn("circle", 4).starts_with("[ok]"));
    lab.moving(4, Duration::from_millis(700));
    lab.daemon = None; // SIGKILL
    lab.events = None;
    let arm = |y: &Yarp, line: &str| y.run("yarp", &["rpc", "/icub/cartesianController/left_arm/rpc:i"], &format!("{line}\n"));
    // the kill left the controller at mimic's tolerance, and the lease that says so
    assert!(arm(&lab.y, "get tol").contains("[ack] 0.001"), "{}", arm(&lab.y, "get tol"));
    let lease = mimic::daemon::lease::Lease::at(&lab.dir.path().join("templates"), "/icub/cartesianController/left_arm");
    assert!(lease.read().is_ok_and(|l| l.is_some()), "the killed daemon's lease");
    lab.start_daemon(&[]);
    assert_eq!(lab.rpc("templates"), "[ok] circle");
    assert!(lab.log().contains("left the controller at its tolerance: context"), "{}", lab.log());
    // the hand stopped where the kill left it, low over the board, where it can hide a corner
    // from the camera (the daemon then refuses, rightly): it is moved back first, by hand
    assert!(arm(&lab.y, "go xyz 0.5 (-0.3 -0.1 0.1)").contains("[ack]"));
    lab.until("the hand is back", Duration::from_secs(10), |lab| arm(&lab.y, "get done").contains("[true]"));
    let planned = lab.rpc("do circle cell 2");
    assert!(planned.starts_with("[ok] planned"), "{planned}");
    let done = lab.rpc("wait");
    assert!(done.starts_with("[ok] done"), "{done}");
    // a clean stop gives the controller its own 1 cm back, though the first daemon was killed
    assert!(lab.rpc("quit").starts_with("[ok]"));
    let exited = lab.daemon.as_mut().map(|k| k.0.wait());
    assert!(exited.as_ref().is_some_and(|e| e.as_ref().is_ok_and(|s| s.success())), "{exited:?}");
    assert!(arm(&lab.y, "get tol").contains("[ack] 0.01"), "{}\n{}", arm(&lab.y, "get tol"), lab.log());
    assert_eq!(lease.read(), Ok(None), "a clean stop leaves no context in the lease");
}

#[test]
fn a_restarted_name_server_gets_every_port_back_and_the_work_goes_on() {
    let mut lab = Lab::start("nsrestart");
    lab.start_daemon(&[]);
    assert!(lab.learn("circle", 4).starts_with("[ok]"));
    lab.y.restart_mimic_server();
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
    let names = [
        "/mimic/rpc:i",
        "/mimic/events:o",
        "/mimic/tracks:o",
        "/mimic/arm/state:i",
        STATE,
        "/icub/cartesianController/left_arm/rpc:i",
        "/mimic-fake-camera/rpc",
    ];
    let back = Instant::now();
    lab.until("every port registered again", Duration::from_secs(20), |lab| names.iter().all(|n| rt.block_on(lab.y.ns.query(n)).is_ok()));
    eprintln!("every port registered again {} ms after the name server came back", back.elapsed().as_millis());
    assert!(lab.rpc("do circle cell 8").starts_with("[ok] planned"));
    let done = lab.rpc("wait");
    assert!(done.starts_with("[ok] done"), "{done}");
}

#[test]
fn the_latency_chain_times_frames_to_tracks_and_writes_its_samples_and_picture() {
    let y = Yarp::start_mimic();
    let dir = calibrated();
    let d = dir.path();
    let id = std::process::id();
    let (l, r) = (format!("chain-l-{id}"), format!("chain-r-{id}"));
    let daemon = daemon_command(&y.ns.addr.to_string(), d, &(l.clone(), r.clone()))
        .env("MIMIC_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("mimic daemon");
    let pid = daemon.id().to_string();
    let _daemon = Kill(daemon);
    y.wait_for("/mimic/tracks:o");
    let (csv, svg) = (d.join("chain.csv"), d.join("chain.svg"));
    let out = beside_mimic("mimic-latency")
        .args(["chain", "--rate", "40", "--duration", "3", "--pair", &format!("{l},{r}"), "--name-server", &y.ns.addr.to_string(), "--pid", &pid, "--json"])
        .arg("--yarp-floor")
        .arg(&y.prefix)
        .arg("--csv")
        .arg(&csv)
        .arg("--svg")
        .arg(&svg)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .expect("mimic-latency chain");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).expect("a JSON line")).collect();
    let (floor, lines): (Vec<_>, Vec<_>) = lines.into_iter().partition(|r| r.get("floor").is_some());
    // real YARP's round trip for the same frames, halved, beside the chain
    assert!(
        floor.len() == 1 && floor[0]["bytes"] == 921_600 && floor[0]["p50_us"].as_f64().is_some_and(|p| p > 0.0),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (reports, stages): (Vec<_>, Vec<_>) = lines.into_iter().partition(|r| r.get("camera").is_some());
    assert_eq!(reports.iter().map(|r| r["camera"].as_str().unwrap_or("")).collect::<Vec<_>>(), ["left", "right"], "{text}");
    // the way in stages, as the daemon timed it: together no longer than the whole
    assert_eq!(stages.iter().map(|r| r["stage"].as_str().unwrap_or("")).collect::<Vec<_>>(), ["delivery", "tracking", "out"], "{text}");
    let p50 = |r: &serde_json::Value| r["p50_us"].as_f64().unwrap_or(f64::NAN);
    assert!(stages.iter().all(|s| p50(s) > 0.0 && p50(s) <= p50(&reports[0]).max(p50(&reports[1]))), "{text}");
    let mut tracks = 0;
    for r in &reports {
        // 120 pairs sent; a slow machine may skip a few for newer ones, never most
        assert!(r["tracks"].as_u64().is_some_and(|t| t >= 60), "{r}");
        assert!(r["p50_us"].as_f64().is_some_and(|p| p > 0.0), "{r}");
        assert!(r["daemon_rss_first_max_last_mb"].as_str().is_some_and(|s| s.split(" / ").count() == 3), "RSS over the run: {r}");
        for key in ["daemon_rss_quarters_mb", "daemon_own_quarters_mb"] {
            let five = r[key].as_str().is_some_and(|s| s.split(" / ").filter(|v| v.parse::<f64>().is_ok_and(|mb| mb > 0.1)).count() == 5);
            assert!(five, "{key}: {r}");
        }
        tracks += r["tracks"].as_u64().unwrap_or(0);
    }
    // a row a track, under a header of names
    let rows: Vec<String> = std::fs::read_to_string(&csv).expect("csv").lines().map(str::to_string).collect();
    assert_eq!(rows[0], "t_s,camera,latency_us,delivery_us,tracking_us,out_us");
    assert_eq!(rows.len() as u64 - 1, tracks);
    for r in &rows[1..] {
        let v: Vec<&str> = r.split(',').collect();
        assert!(v.len() == 6 && (v[1] == "left" || v[1] == "right"), "{r}");
        // the stages add up to the whole, to the rounding of a printed tenth
        let n: Vec<f64> = [2, 3, 4, 5].iter().map(|&i| v[i].parse().expect("a number")).collect();
        assert!((n[1] + n[2] + n[3] - n[0]).abs() <= 0.3, "{r}");
    }
    let check = std::process::Command::new("python3")
        .args(["-c", "import sys, xml.dom.minidom as m; print(len(m.parse(sys.argv[1]).getElementsByTagName('circle')))"])
        .arg(&svg)
        .output()
        .expect("python3");
    assert!(check.status.success(), "not XML: {}", String::from_utf8_lossy(&check.stderr));
    assert!(String::from_utf8_lossy(&check.stdout).trim().parse::<u64>().is_ok_and(|n| n == tracks), "a dot a track");
    // every marker stood in view and still: each camera searched its first frame whole, then windows
    let status = rpc(&y, "status");
    for cam in ["left", "right"] {
        let figures = status.split(&format!("(camera_{cam} ")).nth(1).unwrap_or_default();
        assert_eq!(support_figure(figures, "whole_frame"), 1, "{cam}: {status}");
    }
}

#[test]
fn the_latency_chain_teaches_a_template_and_times_each_do_to_its_first_waypoint_at_the_robot() {
    let mut lab = Lab::start("chaindo");
    // the chain's camera in place of the fake camera, on cameras of its own
    lab.camera = None;
    lab.pair = (format!("chaindo-cl-{}", std::process::id()), format!("chaindo-cr-{}", std::process::id()));
    lab.start_daemon_seeing(&[], false);
    let chain = |task: &str, learn: bool| {
        let pair = format!("{},{}", lab.pair.0, lab.pair.1);
        let mut c = beside_mimic("mimic-latency");
        c.args(["chain", "--rate", "20", "--duration", "4", "--pair", &pair, "--name-server", &lab.ns(), "--json", "--do", task]);
        c.arg("--scene").arg(lab.dir.path().join("scene.json"));
        if learn {
            c.arg("--learn");
        }
        let out = c.stdout(Stdio::piped()).stderr(Stdio::piped()).output().expect("mimic-latency chain");
        assert!(out.status.success(), "{}\n{}", String::from_utf8_lossy(&out.stderr), lab.log());
        let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).expect("a JSON line")).collect();
        let summary = lines.iter().find(|l| l.get("asked").is_some()).cloned().expect("the do's summary");
        let ways: Vec<serde_json::Value> = lines.into_iter().filter(|l| l.get("way").is_some()).collect();
        (summary, ways)
    };
    let (summary, ways) = chain("circle cell 2", true);
    assert_eq!(lab.rpc("templates"), "[ok] circle", "taught from the scene's demonstration");
    // a do a second over 4 s, each planned and its first waypoint seen at the robot
    let asked = summary["asked"].as_u64().unwrap_or(0);
    assert!(asked >= 3 && summary["refused"] == 0 && summary["without_arrival"] == 0, "{summary}");
    let names: Vec<&str> = ways.iter().map(|w| w["way"].as_str().unwrap_or("")).collect();
    assert_eq!(names, ["do_to_robot", "in_daemon", "plan", "pair_to_robot"]);
    assert!(ways.iter().all(|w| w["dos"].as_u64() == Some(asked)), "{ways:?}");
    // each part lies inside the whole: the plan inside the daemon's time, that inside the way to the robot
    for q in ["p50_us", "max_us"] {
        let v: Vec<f64> = ways.iter().map(|w| w[q].as_f64().unwrap_or(f64::NAN)).collect();
        assert!(0.0 < v[2] && v[2] <= v[1] && v[1] <= v[0] && v[0] < 2e6, "{q}: {v:?}");
    }
    // and what is left, the request's way in and the waypoint's way out, is loopback's
    let p50: Vec<f64> = ways.iter().map(|w| w["p50_us"].as_f64().unwrap_or(f64::NAN)).collect();
    assert!(p50[0] - p50[1] < 100_000.0, "the way in and out takes {} us", p50[0] - p50[1]);
    // from the camera's stamp (monotonic, over iceoryx2) to the robot's (the wall clock): one clock
    assert!(p50[3] > 0.0 && p50[3] < 2e6, "pair to robot {} us", p50[3]);
    // the arm moved and was left stopped
    let rows = trace(&lab.trace);
    let moved = rows.windows(2).filter(|w| (0..3).any(|k| (w[1][k + 1] - w[0][k + 1]).abs() > 1e-6)).count();
    assert!(moved > 20, "the hand moved in {moved} periods");
    assert!(lab.rpc("status").contains("(state idle)"), "{}", lab.rpc("status"));

    // a template that is not there: every do refused, with the reason
    let (summary, ways) = chain("nosuch", false);
    assert!(summary["asked"].as_u64().is_some_and(|a| a >= 3) && summary["refused"] == summary["asked"], "{summary}");
    assert!(summary["first_refusal"].as_str().is_some_and(|r| r.contains("no template")), "{summary}");
    assert!(ways.is_empty(), "{ways:?}");
}

#[test]
fn a_session_recorded_from_the_tracks_replays_into_the_same_template_and_plan_byte_for_byte() {
    let mut lab = Lab::start("replay");
    let d = lab.dir.path().to_path_buf();
    let live = d.join("live");
    lab.start_daemon(&["--templates", &live.join("templates").to_string_lossy(), "--plans", &live.join("plans").to_string_lossy()]);
    let recording = d.join("recording");
    let recorder = mimic(&["record", &recording.to_string_lossy(), "--name-server", &lab.ns()]).stderr(Stdio::piped()).spawn().expect("mimic record");
    let recorder = Kill(recorder);
    lab.y.wait_for("/mimic/record");
    lab.until("the recording begins", Duration::from_secs(10), |_| std::fs::metadata(recording.join("data.log")).is_ok_and(|m| m.len() > 0));
    // room, in the replay, to learn before the hand moves
    std::thread::sleep(Duration::from_secs(2));
    assert!(lab.learn("circle", 4).starts_with("[ok]"));
    // the scene still for a while before the arm moves: the replay's do comes as its
    // learn ends, a little later in the recording than this one when the machine is
    // busy, and must not read frames where the arm passes in front of a board corner
    std::thread::sleep(Duration::from_millis(1500));
    let live_do = lab.rpc("do circle cell 2");
    assert!(live_do.starts_with("[ok] planned"));
    assert!(lab.rpc("wait").starts_with("[ok] done"));
    assert!(lab.rpc("status").contains("(dropped_tracks 0)"), "the recorder missed tracks: {}", lab.rpc("status"));
    let live_log = lab.log();
    let said = stop(recorder);
    assert!(said.contains("messages kept, 0 not Bottles, from /mimic/tracks:o"), "{said}");
    let info = std::fs::read_to_string(recording.join("info.log")).expect("info.log");
    assert!(info.starts_with("Type: Bottle;\nStamp: rx;\n[") && info.contains("] /mimic/tracks:o [connected]"), "{info}");

    // the same session again, from the recording alone: no cameras, a fresh robot
    lab.daemon = None;
    lab.events = None;
    lab.camera = None;
    lab.robot = None;
    lab.start_robot();
    let again = d.join("replayed");
    let tracks = ["--cameras.transport", "tracks"];
    lab.start_daemon_seeing(
        &[&tracks[..], &["--templates", &again.join("templates").to_string_lossy(), "--plans", &again.join("plans").to_string_lossy()]].concat(),
        false,
    );
    // learn as the replayed scene comes into view, in the seconds before the hand moves
    let replay = mimic(&["replay", &recording.to_string_lossy(), "--name-server", &lab.ns()]).stderr(Stdio::piped()).spawn().expect("mimic replay");
    lab.until("the replayed cameras pair", Duration::from_secs(10), |lab| !lab.rpc("status").contains("(pair_age_ms never)"));
    let learnt = lab.rpc("learn circle cell 4");
    assert!(learnt.starts_with("[ok]"), "{learnt}\n{}", lab.log());
    let planned = lab.rpc("do circle cell 2");
    assert!(planned.starts_with("[ok] planned"), "{planned}\n{}", lab.log());
    let out = replay.wait_with_output().expect("replay");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for file in ["templates/circle", "plans"] {
        let (a, b) = (files(&live.join(file)), files(&again.join(file)));
        assert!(!a.is_empty());
        assert_eq!(a.iter().map(|f| &f.0).collect::<Vec<_>>(), b.iter().map(|f| &f.0).collect::<Vec<_>>(), "{file}");
        for ((name, x), (_, y)) in a.iter().zip(&b) {
            assert!(
                x == y,
                "{file}/{name} differs (live {live_do}, replayed {planned}):\n{}\n---\n{}\n{live_log}\n---\n{}",
                String::from_utf8_lossy(x),
                String::from_utf8_lossy(y),
                lab.log()
            );
        }
    }
    // the daemon that read the tracks closes every port it opened, tracks:o among them
    assert!(lab.rpc("quit").starts_with("[ok]"));
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
    // its ports close one after another: each name is waited for
    for name in ["/mimic/rpc:i", "/mimic/tracks:o", "/mimic/tracks:i", "/mimic/events:o"] {
        lab.until(&format!("{name} unregistered"), Duration::from_secs(20), |lab| rt.block_on(lab.y.ns.query(name)).is_err());
    }
}

/// A `mimic` command.
fn mimic(args: &[&str]) -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_mimic"));
    c.args(args).env("MIMIC_LOG", "warn").stdout(Stdio::null());
    c
}

/// SIGTERM, and what it said on stderr.
fn stop(mut k: Kill) -> String {
    let _ = std::process::Command::new("kill").args(["-TERM", &k.0.id().to_string()]).status();
    let mut err = String::new();
    let _ = std::io::Read::read_to_string(&mut k.0.stderr.take().expect("stderr"), &mut err);
    err
}

/// Every file in `dir`, by name, with its bytes.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .map(|d| d.filter_map(|e| e.ok()).map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap_or_default())).collect())
        .unwrap_or_default();
    out.sort();
    out
}

#[test]
fn the_camera_threads_run_at_the_nice_and_realtime_priority_asked_and_say_so() {
    let y = Yarp::start_mimic();
    let dir = calibrated();
    let d = dir.path();
    let id = std::process::id();
    let pair = (format!("nice-l-{id}"), format!("nice-r-{id}"));
    // each thread's name, nice, realtime priority and policy from /proc (fields 19, 40
    // and 41 of stat: after the name, the 17th, 38th and 39th)
    let threads = |pid: u32| -> Vec<(String, [i64; 3])> {
        let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).map(|d| d.filter_map(|e| e.ok()).collect::<Vec<_>>()).unwrap_or_default();
        tasks
            .iter()
            .filter_map(|t| {
                let stat = std::fs::read_to_string(t.path().join("stat")).ok()?;
                let (name, rest) = stat.split_once(" (")?.1.rsplit_once(") ")?;
                let f: Vec<&str> = rest.split_whitespace().collect();
                let field = |i: usize| f.get(i)?.parse().ok();
                Some((name.to_string(), [field(16)?, field(37)?, field(38)?]))
            })
            .collect()
    };
    // Runs a daemon with `args`, through `wrap` (a command and its arguments before the
    // daemon's), until both camera threads are at `want` and its log holds each of
    // `says`: every thread's scheduling, the log, and whether the daemon still ran then.
    let run = |wrap: &[&str], args: &[&str], want: [i64; 3], says: &[String]| -> (Vec<(String, [i64; 3])>, String, bool) {
        let daemon = daemon_command(&y.ns.addr.to_string(), d, &pair);
        let mut c = match wrap.split_first() {
            Some((first, rest)) => {
                let mut c = std::process::Command::new(first);
                c.args(rest).arg(daemon.get_program()).args(daemon.get_args());
                c
            }
            None => daemon,
        };
        let log_file = d.join("daemon.log");
        let err = std::fs::File::create(&log_file).expect("log file");
        let mut daemon = Kill(c.args(args).env("MIMIC_LOG", "info").stdout(Stdio::null()).stderr(err).spawn().expect("mimic daemon"));
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let (t, log) = (threads(daemon.0.id()), std::fs::read_to_string(&log_file).unwrap_or_default());
            let cameras: Vec<[i64; 3]> = t.iter().filter(|(n, _)| n.starts_with("camera-")).map(|(_, s)| *s).collect();
            if (cameras == [want, want] && says.iter().all(|l| log.contains(l.as_str()))) || Instant::now() > deadline {
                return (t, log, matches!(daemon.0.try_wait(), Ok(None)));
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    };
    let each_side = |f: &dyn Fn(&str) -> String| -> Vec<String> { ["left", "right"].iter().map(|side| f(side)).collect() };
    // SCHED_FIFO (policy 1; 0 is SCHED_OTHER) needs CAP_SYS_NICE: root has it (as CI
    // runs), a user namespace's root does not
    const FIFO: i64 = 1;
    let may = std::process::Command::new("chrt").args(["-f", "5", "true"]).stderr(Stdio::null()).status().is_ok_and(|s| s.success());
    let (want, fifo) = if may { ([7, 5, FIFO], "thread at SCHED_FIFO priority 5") } else { ([7, 0, 0], "cameras.realtime 5 refused") };
    eprintln!("SCHED_FIFO allowed here: {may}");
    let said = [each_side(&|side| format!("camera {side}: thread at nice 7")), each_side(&|side| format!("camera {side}: {fifo}"))].concat();
    let (seen, log, _) = run(&[], &["--cameras.nice", "7", "--cameras.realtime", "5"], want, &said);
    assert_eq!(seen.iter().filter(|(n, s)| n.starts_with("camera-") && *s == want).count(), 2, "{seen:?}");
    // the rest of the daemon as it was started
    assert!(seen.iter().filter(|(n, _)| !n.starts_with("camera-")).all(|(_, s)| *s == [0, 0, 0]), "{seen:?}");
    assert!(said.iter().all(|l| log.contains(l.as_str())), "{log}");
    // without the right to them (CAP_SYS_NICE taken away), both are refused, said, and the
    // daemon runs on with its threads as they were
    let refused =
        [each_side(&|side| format!("camera {side}: cameras.nice -5 refused")), each_side(&|side| format!("camera {side}: cameras.realtime 5 refused"))]
            .concat();
    let (seen, log, running) = run(&["setpriv", "--bounding-set", "-sys_nice"], &["--cameras.nice", "-5", "--cameras.realtime", "5"], [0, 0, 0], &refused);
    assert!(seen.iter().all(|(_, s)| *s == [0, 0, 0]) && seen.iter().filter(|(n, _)| n.starts_with("camera-")).count() == 2, "{seen:?}");
    assert!(refused.iter().all(|l| log.contains(l.as_str())) && running, "running: {running}\n{log}");
    // and values out of range are refused before anything starts
    for (key, value, says) in [
        ("--cameras.nice", "-25", "cameras.nice \"-25\": a whole number from -20 to 19"),
        ("--cameras.realtime", "100", "cameras.realtime \"100\": a whole number from 0 to 99"),
    ] {
        let out = daemon_command(&y.ns.addr.to_string(), d, &pair).args([key, value]).output().expect("mimic daemon");
        assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains(says), "{out:?}");
    }
}
