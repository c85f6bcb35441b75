//! `mimic demo` as a newcomer runs it: every part its own process, the game
//! played to its end, and the report's figures held to the thresholds.

use std::path::Path;
use std::process::Command;

/// One demo at a time: each is four processes rendering, tracking and planning at
/// camera rate, and two at once on a 2-core machine would starve their own cameras.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn run_demo(out: &Path, args: &[&str]) -> serde_json::Value {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let status = Command::new(env!("CARGO_BIN_EXE_mimic")).arg("demo").arg("--out").arg(out).args(args).env("MIMIC_LOG", "warn").status().expect("mimic demo");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report.json")).expect("the report is JSON");
    assert!(status.success(), "mimic demo {args:?} failed: {report:#}");
    report
}

fn check(out: &Path, report: &serde_json::Value, via: bool) {
    assert_eq!(report["passed"], true);
    let moves = report["moves"].as_array().expect("moves");
    assert!(moves.len() >= 3, "a game has at least three robot moves: {report:#}");
    for m in moves {
        assert!(m["inside"].as_f64().expect("inside") >= 0.95, "{m:#}");
        assert!(m["r"].as_f64().expect("r") >= 0.95, "{m:#}");
        assert!(m["max_deviation_mm"].as_f64().expect("deviation") <= 8.0, "{m:#}");
        assert_eq!(m["plan_safe"], true);
        // the arm itself, not only its plan, kept to safety.max_speed (0.2 m/s)
        assert!(m["hand_top_speed"].as_f64().expect("speed") <= 0.2 * 1.02, "{m:#}");
        let passes = m["via_mm"].as_array().expect("via");
        assert_eq!(passes.is_empty(), !via);
        assert!(passes.iter().all(|d| d.as_f64().expect("mm") <= 5.0), "{m:#}");
    }
    eprintln!("{}: {}", out.display(), report["totals"]);
    // readers leave at the end of every game: no part warns of it
    for log in ["robot.log", "camera.log", "daemon.log", "name-server.log"] {
        let text = std::fs::read_to_string(out.join(log)).unwrap_or_default();
        let warned = text.lines().find(|l| l.contains("WARN") && l.contains("the reader closed the connection"));
        assert!(warned.is_none(), "{log}: {warned:?}");
    }
    // the picture is an SVG document with the boards and every path
    let svg = std::fs::read_to_string(out.join("picture.svg")).expect("picture.svg");
    assert!(svg.starts_with("<svg ") && svg.trim_end().ends_with("</svg>"));
    let parsed = Command::new("python3")
        .args(["-c", "import sys, xml.dom.minidom as m; d = m.parse(sys.argv[1]); print(len(d.getElementsByTagName('path')))"])
        .arg(out.join("picture.svg"))
        .output()
        .expect("python3");
    assert!(parsed.status.success(), "the SVG does not parse: {}", String::from_utf8_lossy(&parsed.stderr));
    let paths: usize = String::from_utf8_lossy(&parsed.stdout).trim().parse().expect("a count");
    assert!(paths >= 3 * moves.len(), "{paths} paths for {} moves", moves.len());
    for f in ["scene.json", "trace.csv", "templates/circle/meta.json", "plans/001-circle.json"] {
        assert!(out.join(f).exists(), "{f} is written");
    }
    // the robot's trace: a row a control period (10 ms) for the whole game, not an empty file
    let trace = std::fs::read_to_string(out.join("trace.csv")).expect("trace.csv");
    let rows = trace.lines().skip(1).filter(|l| l.split(',').count() == 8).count();
    assert!(rows > 1000, "trace.csv has {rows} rows");
}

#[test]
fn the_default_game_meets_every_threshold() {
    let dir = tempfile::tempdir().expect("temp dir");
    let report = run_demo(dir.path(), &[]);
    check(dir.path(), &report, false);
}

#[test]
fn the_tilted_board_with_a_forced_waypoint_in_3d_over_yarp_meets_every_threshold() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/tictactoe-tilted.scene.json");
    let report = run_demo(dir.path(), &["--scene", scene, "--space", "3d", "--transport", "yarp", "--seed", "3"]);
    check(dir.path(), &report, true);
}

/// The processes whose command line names `dir` (the demo passes it to each part).
fn parts_running(dir: &Path) -> Vec<String> {
    let needle = dir.to_string_lossy().into_owned();
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else { continue };
        // the name server names the folder in its environment (its YARP_CONFIG_HOME)
        let environ = std::fs::read(entry.path().join("environ")).unwrap_or_default();
        let line = String::from_utf8_lossy(&cmdline).replace('\0', " ") + &String::from_utf8_lossy(&environ).replace('\0', " ");
        let zombie =
            std::fs::read_to_string(entry.path().join("stat")).is_ok_and(|s| s.rsplit_once(')').is_some_and(|(_, rest)| rest.trim_start().starts_with('Z')));
        if line.contains(&needle) && !zombie {
            found.push(line);
        }
    }
    found
}

#[test]
fn sigterm_stops_the_demo_and_every_part_it_started() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().expect("temp dir");
    let mut demo = Command::new(env!("CARGO_BIN_EXE_mimic"))
        .arg("demo")
        .arg("--out")
        .arg(dir.path())
        .env("MIMIC_LOG", "warn")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("mimic demo");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    // wait until the daemon is recording the demonstration: every part is up
    while !std::fs::read_to_string(dir.path().join("daemon.log")).unwrap_or_default().contains("learning") {
        assert!(std::time::Instant::now() < deadline, "the demo did not start");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    assert!(parts_running(dir.path()).len() >= 4, "{:?}", parts_running(dir.path()));
    let _ = Command::new("kill").args(["-TERM", &demo.id().to_string()]).status();
    // the demo is waiting on the daemon's learn request, which the demonstration ends
    // 6 s later at the earliest: the signal ends the demo now (its parts get 2 s to stop)
    let signalled = std::time::Instant::now();
    let status = loop {
        if let Some(status) = demo.try_wait().expect("wait") {
            break status;
        }
        if signalled.elapsed() > std::time::Duration::from_secs(5) {
            let _ = demo.kill();
            panic!("the demo was still running 5 s after SIGTERM");
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    assert!(!status.success(), "an interrupted demo does not pass");
    let mut said = String::new();
    std::io::Read::read_to_string(&mut demo.stderr.take().expect("stderr"), &mut said).expect("stderr");
    assert!(said.contains("interrupted (Ctrl-C or SIGTERM)"), "{said}");
    let left = parts_running(dir.path());
    assert!(left.is_empty(), "still running: {left:?}");
}

#[test]
fn a_demo_of_no_moves_is_refused_before_anything_starts() {
    let dir = tempfile::tempdir().expect("temp dir");
    for moves in ["0", "6", "-1"] {
        let moves = format!("--moves={moves}");
        let out = Command::new(env!("CARGO_BIN_EXE_mimic")).args(["demo", &moves]).arg("--out").arg(dir.path()).output().expect("mimic demo");
        assert_eq!(out.status.code(), Some(2), "--moves {moves}");
        let said = String::from_utf8_lossy(&out.stderr);
        assert!(said.contains("--moves"), "{said}");
    }
    assert!(std::fs::read_dir(dir.path()).expect("dir").next().is_none(), "nothing is written");
}
