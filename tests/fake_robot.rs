//! `mimic-fake-robot` as a process, driven by real YARP programs as a user would
//! drive the iCub's Cartesian controller, with `mimic yarp server` as the name
//! server: RPC, state:o at 100 Hz, streaming commands that move the hand,
//! malformed ones that do not, and a trace that survives SIGKILL.

mod support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use mimic_protocol::bottle::Limits;
use mimic_protocol::cartesian::parse_state;
use mimic_protocol::port::{Port, PortOptions};
use support::{beside_mimic, lines, Kill, Yarp};

const PREFIX: &str = "/icub/cartesianController/left_arm";

/// The fake robot, killed when the test ends, also by a panic; its stderr is kept.
fn robot(y: &Yarp, trace: &std::path::Path) -> Kill {
    let child = beside_mimic("mimic-fake-robot")
        .args(["--name-server", &y.ns.addr.to_string(), "--trace"])
        .arg(trace)
        .stderr(Stdio::piped())
        .spawn()
        .expect("start mimic-fake-robot");
    let child = Kill(child);
    y.wait_for(&format!("{PREFIX}/rpc:i"));
    y.wait_for(&format!("{PREFIX}/state:o"));
    child
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime")
}

/// The hand's pose as the next state:o message a mimic port reads says.
fn pose(rt: &tokio::runtime::Runtime, inbox: &mut tokio::sync::mpsc::Receiver<mimic_protocol::port::Incoming>) -> [f64; 7] {
    let m = rt.block_on(async { tokio::time::timeout(Duration::from_secs(10), inbox.recv()).await }).expect("state:o in time").expect("open");
    assert!(m.envelope.is_some(), "state:o carries a stamp");
    // drain what queued up, to read the newest
    let mut newest = m;
    while let Ok(m) = inbox.try_recv() {
        newest = m;
    }
    parse_state(&newest.bottle(&Limits::default()).expect("a Bottle")).expect("7 finite doubles")
}

#[test]
fn yarp_drives_the_fake_robot_as_it_would_the_icub() {
    let y = Yarp::start_mimic();
    let dir = tempfile::tempdir().expect("temp dir");
    let trace = dir.path().join("trace.csv");
    let mut arm = robot(&y, &trace);
    // a yarp rpc session
    let rpc = y.run("yarp", &["rpc", &format!("{PREFIX}/rpc:i")], "get info\nget ison\nset time 0.3\nget time\nget done\nget pose 9\nget pose 10\nfly away\n");
    let responses: Vec<&str> = rpc.lines().filter(|l| l.starts_with("Response:")).collect();
    assert_eq!(responses.len(), 8, "{rpc}");
    assert!(responses[0].contains("(server_version \"2.0\")") && responses[0].contains("(arm_type left_v2.5)"), "{rpc}");
    // YARP prints doubles with 21 digits
    assert_eq!(&responses[1..5], ["Response: [ack] [true]", "Response: [ack]", "Response: [ack] 0.299999999999999988898", "Response: [ack] [true]"]);
    assert!(responses[5].starts_with("Response: [ack] (-0.299999999999999988898 -0.100000000000000005551 0.100000000000000005551 0.0 0.0 1.0 0.0) ("), "{rpc}");
    assert_eq!(&responses[6..], ["Response: [nack]", "Response: [nack]"]);
    // contexts: stor numbers them from 1 (0 is the one at start); a mode it has not is refused
    let rpc = y.run("yarp", &["rpc", &format!("{PREFIX}/rpc:i")], "stor\nstor\nrest 1\nset mode garbage\nset mode shot\n");
    let responses: Vec<&str> = rpc.lines().filter(|l| l.starts_with("Response:")).collect();
    assert_eq!(responses, ["Response: [ack] 1", "Response: [ack] 2", "Response: [ack]", "Response: [nack]", "Response: [ack]"], "{rpc}");
    // a context keeps the tolerance (and time, mode, dof) it was stored with; one never stored is refused
    let rpc = y.run("yarp", &["rpc", &format!("{PREFIX}/rpc:i")], "set tol 0.5\nstor\nset tol 0.25\nget tol\nrest 3\nget tol\nrest 42\nrest 0\nget tol\n");
    let responses: Vec<&str> = rpc.lines().filter(|l| l.starts_with("Response:")).collect();
    assert_eq!(
        &responses[..8],
        [
            "Response: [ack]",
            "Response: [ack] 3",
            "Response: [ack]",
            "Response: [ack] 0.25",
            "Response: [ack]",
            "Response: [ack] 0.5",
            "Response: [nack]",
            "Response: [ack]"
        ],
        "{rpc}"
    );
    assert!(responses[8].starts_with("Response: [ack] 0.01"), "the start-up context's 1 cm: {rpc}");
    // go and stop over RPC: not done while moving, stopped where it was; then back, with a
    // tolerance of 0, so that the hand goes all the way to each target, not to within 1 cm
    let rpc = y.run(
        "yarp",
        &["rpc", &format!("{PREFIX}/rpc:i")],
        "set time 5\ngo xyz 0 (-0.2 -0.1 0.1)\nget done\nstop\nget done\nset time 0.3\nset tol 0\ngo xyz 0 (-0.3 -0.1 0.1)\n",
    );
    let responses: Vec<&str> = rpc.lines().filter(|l| l.starts_with("Response:")).collect();
    assert_eq!(
        responses,
        [
            "Response: [ack]",
            "Response: [ack]",
            "Response: [ack] [fals]",
            "Response: [ack]",
            "Response: [ack] [true]",
            "Response: [ack]",
            "Response: [ack]",
            "Response: [ack]"
        ],
        "{rpc}"
    );
    std::thread::sleep(Duration::from_millis(5500));

    // state:o read by a mimic port, connected by yarp connect
    let rt = runtime();
    let (port, mut inbox) =
        rt.block_on(Port::open("/test/state:i", y.ns.clone(), PortOptions { ip: Some([127, 0, 0, 1].into()), ..PortOptions::default() })).expect("open");
    let c = y.run("yarp", &["connect", &format!("{PREFIX}/state:o"), "/test/state:i"], "");
    assert!(c.contains("Added connection"), "{c}");
    let before = pose(&rt, &mut inbox);
    assert_eq!(&before[..3], &[-0.3, -0.1, 0.1]);

    // malformed streaming commands: dropped, the hand stays
    let bad = "[go] [xyz] 0.3 (0 0)\n[go] [xyz] fast (-0.2 -0.1 0.1)\n[go] [xyz] 0.3 (-0.2 nan 0.1)\n[go] [full] 0.3 (-0.2 -0.1 0.1)\n[go]\nhello\n";
    y.run("yarp", &["write", "/test/bad", &format!("{PREFIX}/command:i")], bad);
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(pose(&rt, &mut inbox), before, "a malformed command moved the hand");

    // a real streaming command moves it, in the trajectory time set above, and says so on events:o
    let local = PortOptions { ip: Some([127, 0, 0, 1].into()), ..PortOptions::default() };
    let (events, mut said) = rt.block_on(Port::open("/test/events:i", y.ns.clone(), local)).expect("open");
    assert!(y.run("yarp", &["connect", &format!("{PREFIX}/events:o"), "/test/events:i"], "").contains("Added connection"));
    y.run("yarp", &["write", "/test/go", &format!("{PREFIX}/command:i")], "[go] [xyz] 0 (-0.25 -0.05 0.12)\n");
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut now = pose(&rt, &mut inbox);
    while (now[0] + 0.25).abs() > 1e-6 && Instant::now() < deadline {
        now = pose(&rt, &mut inbox);
    }
    assert!((now[0] + 0.25).abs() < 1e-6 && (now[1] + 0.05).abs() < 1e-6 && (now[2] - 0.12).abs() < 1e-6, "{now:?}");
    let kinds: Vec<String> = (0..2)
        .map(|_| {
            let m = rt.block_on(async { tokio::time::timeout(Duration::from_secs(10), said.recv()).await }).expect("an event").expect("open");
            let b = m.bottle(&Limits::default()).expect("a Bottle");
            assert!(b.0.get(1).and_then(|v| v.as_f64()).is_some(), "an event carries its time: {b:?}");
            b.0[0].as_str().unwrap_or_default().to_string()
        })
        .collect();
    assert_eq!(kinds, ["motion-onset", "motion-done"]);
    rt.block_on(events.close()).expect("close");

    // 100 Hz on state:o, seen by a real yarp read (±10%)
    let reader =
        y.command("yarp").args(["read", "/test/yr", &format!("{PREFIX}/state:o")]).stdout(Stdio::piped()).stderr(Stdio::null()).spawn().expect("yarp read");
    let mut reader = Kill(reader);
    let got = lines(reader.0.stdout.take().expect("stdout"));
    let first = got.recv_timeout(Duration::from_secs(20)).expect("state:o reaches yarp read");
    assert_eq!(first.split_whitespace().count(), 7, "{first}");
    let start = Instant::now();
    let mut n = 0;
    while start.elapsed() < Duration::from_secs(2) {
        if got.recv_timeout(Duration::from_millis(100)).is_ok() {
            n += 1;
        }
    }
    let rate = n as f64 / start.elapsed().as_secs_f64();
    assert!((90.0..=110.0).contains(&rate), "state:o at {rate:.1} Hz");

    // SIGKILL: the trace is a valid prefix, a row every period
    rt.block_on(port.close()).expect("close");
    arm.0.kill().expect("kill");
    let _ = arm.0.wait();
    let text = std::fs::read_to_string(&trace).expect("trace");
    let mut rows = text.lines();
    assert_eq!(rows.next(), Some("t,x,y,z,ax,ay,az,theta"));
    let rows: Vec<Vec<f64>> = rows.map(|r| r.split(',').map(|v| v.parse::<f64>().expect("a number")).collect()).collect();
    assert!(rows.len() > 200, "{} rows", rows.len());
    assert!(rows.iter().all(|r| r.len() == 8 && r.iter().all(|v| v.is_finite())), "every row is whole");
    assert!(rows.windows(2).all(|w| w[1][0] > w[0][0]), "time goes forward");
}

#[test]
fn the_fake_robot_reports_what_it_dropped_and_closes_politely() {
    let y = Yarp::start_mimic();
    let dir = tempfile::tempdir().expect("temp dir");
    let mut arm = robot(&y, &dir.path().join("trace.csv"));
    y.run("yarp", &["write", "/test/bad", &format!("{PREFIX}/command:i")], "[go] [xyz] 1 (1 2)\n[tvel] (1)\n");
    std::thread::sleep(Duration::from_millis(500));
    // a second arm of the same name is refused, and the first goes on
    let ns = y.ns.addr.to_string();
    let mut second = Kill(beside_mimic("mimic-fake-robot").args(["--name-server", &ns]).stderr(Stdio::piped()).spawn().expect("second robot"));
    let deadline = Instant::now() + Duration::from_secs(15);
    let status = loop {
        match second.0.try_wait().expect("second robot") {
            Some(status) => break status,
            None if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(50)),
            None => panic!("a second fake robot of the same name started"),
        }
    };
    let mut said = String::new();
    std::io::Read::read_to_string(&mut second.0.stderr.take().expect("stderr"), &mut said).expect("second robot's stderr");
    assert!(status.code() == Some(1) && said.contains("rpc:i is open already"), "{status:?}: {said}");
    // a trace it cannot write fails before any name is taken
    let bad = beside_mimic("mimic-fake-robot").args(["--name-server", &ns, "--robot", "other", "--trace", "/nonexistent/dir/t.csv"]).output().expect("robot");
    assert_eq!(bad.status.code(), Some(1), "{}", String::from_utf8_lossy(&bad.stderr));
    let rt = runtime();
    assert!(rt.block_on(y.ns.query("/other/cartesianController/left_arm/rpc:i")).is_err(), "a failed start left its names");
    // SIGTERM: closing is sent, the names are unregistered, the count is reported
    let _ = Command::new("kill").args(["-TERM", &arm.0.id().to_string()]).status();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut arm.0.stderr.take().expect("stderr"), &mut err).expect("robot's stderr");
    let status = arm.0.wait().expect("robot exit");
    assert!(status.success(), "{err}");
    assert!(err.contains("2 malformed command(s) dropped"), "{err}");
    assert!(rt.block_on(y.ns.query(&format!("{PREFIX}/rpc:i"))).is_err(), "rpc:i unregistered");
}

#[test]
fn flags_no_arm_could_have_are_refused_before_any_port_opens() {
    // no name server is named or running: each is refused before one is looked for
    for (args, says) in [
        (&["--robot", ""][..], "--robot \"\": a name"),
        (&["--robot", "ic ub"][..], "--robot \"ic ub\": a name"),
        (&["--part", "head"][..], "[possible values: left_arm, right_arm]"),
        (&["--start", "1 1 1 0 0 1 0"][..], "--start: the hand would start 1.731 m from the shoulder, past --reach 0.45 m"),
        // in the left arm's reach, and across the body from the right shoulder, its mirror
        (&["--part", "right_arm", "--start", "-0.3 -0.4 0.1 0 0 1 0"][..], "--start: the hand would start 0.584 m from the shoulder"),
    ] {
        let out = beside_mimic("mimic-fake-robot").args(args).env("YARP_CONFIG_HOME", "/nonexistent").stderr(Stdio::piped()).output().expect("robot");
        let said = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && said.contains(says), "{args:?}: {said}");
    }
    // a negative rate is a value the tools refuse, not a flag they do not know
    for (tool, args, says) in [
        ("mimic-fake-camera", &["--scene", "examples/board.scene.json", "--rate", "-1"][..], "--rate -1: must be a number of pairs a second"),
        ("mimic-latency", &["transport", "--rate", "-1"][..], "--size, --rate and --count must be positive"),
        ("mimic-latency", &["chain", "--rate", "-1"][..], "--rate must be 0 or more"),
    ] {
        let out = beside_mimic(tool).args(args).current_dir(env!("CARGO_MANIFEST_DIR")).stderr(Stdio::piped()).output().expect("tool");
        let said = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.code() == Some(1) && said.contains(says), "{tool} {args:?}: {said}");
    }
}
