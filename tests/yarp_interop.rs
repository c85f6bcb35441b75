//! mimic's YARP side against real YARP programs: Bottles both ways, RPC both
//! ways, connections made and broken by YARP's tools, images from a real
//! yarpdev, on the tcp and fast_tcp carriers.

mod support;

use std::io::Write;
use std::time::Duration;

use mimic_protocol::bottle::{vocab, Bottle, Limits, Value};
use mimic_protocol::image::{ImageHeader, PixelCode, HEADER_LEN};
use mimic_protocol::port::{Port, PortOptions, RpcClient};
use support::{lines, take_lines, wait_output, Yarp};

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime")
}

/// The next message on a port, within ten seconds.
fn next(rt: &tokio::runtime::Runtime, inbox: &mut tokio::sync::mpsc::Receiver<mimic_protocol::port::Incoming>) -> mimic_protocol::port::Incoming {
    // The timer must be made inside the runtime, hence the async block.
    rt.block_on(async { tokio::time::timeout(Duration::from_secs(10), inbox.recv()).await }).expect("a message in time").expect("the port is open")
}

fn opts() -> PortOptions {
    PortOptions { ip: Some([127, 0, 0, 1].into()), ..PortOptions::default() }
}

/// What `yarp write` sends for each line, and what mimic must make of it.
fn every_type() -> Vec<(&'static str, Vec<Value>)> {
    vec![
        ("1 -2 3000000000", vec![Value::Int32(1), Value::Int32(-2), Value::Int64(3_000_000_000)]),
        ("2.5 -1e-3 [ok] [add]", vec![Value::Float64(2.5), Value::Float64(-1e-3), Value::Vocab(vocab("ok")), Value::Vocab(vocab("add"))]),
        (
            "\"with spaces\" \"say \\\"hi\\\"\" ünïcödé",
            vec![Value::String("with spaces".into()), Value::String("say \"hi\"".into()), Value::String("ünïcödé".into())],
        ),
        (
            "(1 (2.5 x) ()) {1 2 255}",
            vec![
                Value::List(vec![Value::Int32(1), Value::List(vec![Value::Float64(2.5), Value::String("x".into())]), Value::List(vec![])]),
                Value::Blob(vec![1, 2, 255]),
            ],
        ),
        ("(1.0 2.0 3.0)", vec![Value::List(vec![Value::Float64(1.0), Value::Float64(2.0), Value::Float64(3.0)])]),
    ]
}

#[test]
fn yarp_write_reaches_a_mimic_input_port_with_every_type() {
    let y = Yarp::start();
    let rt = runtime();
    let (port, mut inbox) = rt.block_on(Port::open("/mimic/in", y.ns.clone(), opts())).expect("open");
    let input: String = every_type().iter().map(|(l, _)| format!("{l}\n")).collect();
    y.run("yarp", &["write", "/yw", "/mimic/in"], &input);
    for (line, want) in every_type() {
        let m = next(&rt, &mut inbox);
        assert_eq!(m.from, "/yw");
        assert_eq!(m.bottle(&Limits::default()).expect("a bottle").0, want, "line {line:?}");
    }
    rt.block_on(port.close()).expect("close");
}

#[test]
fn a_mimic_output_port_reaches_yarp_read_on_tcp_and_fast_tcp() {
    let mut y = Yarp::start();
    let rt = runtime();
    let (port, _inbox) = rt.block_on(Port::open("/mimic/out", y.ns.clone(), opts())).expect("open");
    let reader = y.spawn("yarp", &["read", "/yr"]);
    let out = lines(reader.stdout.take().expect("stdout"));
    y.wait_for("/yr");
    for carrier in ["tcp", "fast_tcp"] {
        // YARP's own tool makes the connection, so mimic's admin side is exercised too.
        y.run("yarp", &["connect", "/mimic/out", "/yr", carrier], "");
        assert_eq!(port.outputs(), vec!["/yr".to_string()], "after yarp connect ... {carrier}");
        let printed = [
            "1 -2 3000000000",
            "2.5 -0.00100000000000000002082 [ok] [add]",
            "\"with spaces\" \"say \\\"hi\\\"\" \"ünïcödé\"",
            "(1 (2.5 x) ()) {1 2 255}",
            "(1.0 2.0 3.0)",
        ];
        for ((_, values), want) in every_type().into_iter().zip(printed) {
            // one at a time: a stream port drops what a reader cannot keep up with
            port.write(&Bottle(values), None);
            assert_eq!(take_lines(&out, 1), vec![want.to_string()], "{carrier}");
        }
        y.run("yarp", &["disconnect", "/mimic/out", "/yr"], "");
        assert!(port.outputs().is_empty(), "after yarp disconnect");
    }
    let names = y.run("yarp", &["name", "list"], "");
    assert!(names.contains("registration name /mimic/out ip 127.0.0.1"), "{names}");
    rt.block_on(port.close()).expect("close");
    let names = y.run("yarp", &["name", "list"], "");
    assert!(!names.contains("/mimic/out"), "closing unregisters: {names}");
}

#[test]
fn yarp_ping_describes_a_mimic_port() {
    let mut y = Yarp::start();
    let rt = runtime();
    let (port, _inbox) = rt.block_on(Port::open("/mimic/pinged", y.ns.clone(), opts())).expect("open");
    let reader = y.spawn("yarp", &["read", "/yr2"]);
    drop(reader.stdout.take());
    y.wait_for("/yr2");
    rt.block_on(port.connect("/yr2")).expect("connect");
    let ping = y.run("yarp", &["ping", "/mimic/pinged"], "");
    assert!(ping.contains("This is \"/mimic/pinged\" at \"tcp://127.0.0.1:"), "{ping}");
    assert!(ping.contains("There is an output connection from \"/mimic/pinged\" to \"/yr2\" using tcp"), "{ping}");
}

#[test]
fn yarp_rpc_talks_to_a_mimic_rpc_server() {
    let y = Yarp::start();
    let rt = runtime();
    let (port, inbox) = rt.block_on(Port::open("/mimic/rpc", y.ns.clone(), opts())).expect("open");
    rt.spawn(support::answer_ok(inbox));
    let out = y.run("yarp", &["rpc", "/mimic/rpc"], "status\n1 \"two words\" (3 4)\n");
    assert!(out.contains("Response: [ok] status"), "{out}");
    assert!(out.contains("Response: [ok] 1 \"two words\" (3 4)"), "{out}");
    rt.block_on(port.close()).expect("close");
}

#[test]
fn a_mimic_rpc_client_talks_to_yarp_rpcserver() {
    let mut y = Yarp::start();
    let rt = runtime();
    y.spawn("yarp", &["rpcserver", "--echo", "/yarp/echo"]);
    y.wait_for("/yarp/echo");
    let mut client = rt.block_on(RpcClient::connect(&y.ns, "/mimic/client", "/yarp/echo")).expect("connect");
    for values in every_type().into_iter().map(|(_, v)| v) {
        let reply = rt.block_on(client.call(&Bottle(values.clone()))).expect("reply");
        assert_eq!(reply.0, values);
    }
}

#[test]
fn mimic_reads_images_from_a_real_yarpdev_with_their_envelopes() {
    let mut y = Yarp::start();
    let rt = runtime();
    y.spawn("yarpdev", &["--device", "grabberDual", "--subdevice", "fakeFrameGrabber", "--width", "640", "--height", "480", "--name", "/grabber"]);
    y.wait_for("/grabber");
    let (port, mut inbox) = rt.block_on(Port::open("/mimic/cam", y.ns.clone(), opts())).expect("open");
    let mut admin = rt.block_on(RpcClient::connect(&y.ns, "admin", "/grabber")).expect("admin");
    let said = rt.block_on(admin.admin(&Bottle(vec![Value::Vocab(vocab("add")), Value::String("/mimic/cam".into())]))).expect("add");
    assert_eq!(said.0.first(), Some(&Value::Int32(0)), "{said:?}");
    let mut last_seq = None;
    for _ in 0..3 {
        let m = next(&rt, &mut inbox);
        let h = ImageHeader::decode(&m.payload, 64 << 20).expect("image header");
        assert_eq!((h.code, h.width, h.height), (PixelCode::Rgb, 640, 480));
        assert_eq!(m.payload.len(), HEADER_LEN + h.image_bytes());
        let env = m.envelope.expect("grabberDual stamps every frame");
        let seq: i64 = env.split_whitespace().next().and_then(|s| s.parse().ok()).expect("sequence number");
        assert!(last_seq.is_none_or(|l| seq > l), "sequence {seq} after {last_seq:?}");
        last_seq = Some(seq);
    }
    rt.block_on(port.close()).expect("close");
}

#[test]
fn real_yarp_reads_images_mimic_writes() {
    let mut y = Yarp::start();
    let rt = runtime();
    let (port, _inbox) = rt.block_on(Port::open("/mimic/img", y.ns.clone(), opts())).expect("open");
    let reader = y.spawn("yarp", &["read", "/yimg", "envelope"]);
    let out = lines(reader.stdout.take().expect("stdout"));
    y.wait_for("/yimg");
    rt.block_on(port.connect("/yimg")).expect("connect");
    let h = ImageHeader { code: PixelCode::Mono, width: 3, height: 2, quantum: 1 };
    let mut buf = bytes::BytesMut::new();
    h.encode(&mut buf);
    buf.extend_from_slice(&[1, 2, 3, 4, 5, 6]);
    port.write_bytes(buf.freeze(), Some("7 1234.5".into()));
    let got = take_lines(&out, 2);
    assert_eq!(got[0].trim_end(), "7 1234.5");
    assert_eq!(got[1], "[mat] [mono] (1 6 1 3 2) {1 2 3 4 5 6}");
}

#[test]
fn a_peer_speaking_nonsense_is_dropped_and_the_port_goes_on() {
    let y = Yarp::start();
    let rt = runtime();
    let (port, mut inbox) = rt.block_on(Port::open("/mimic/sturdy", y.ns.clone(), opts())).expect("open");
    let mut junk = std::net::TcpStream::connect(port.addr()).expect("connect");
    junk.write_all(b"GET / HTTP/1.1\r\n\r\n").expect("write");
    let mut reply = String::new();
    let _ = std::io::Read::read_to_string(&mut junk, &mut reply);
    assert!(reply.contains("Protocol not found"), "{reply}");
    y.run("yarp", &["write", "/yw2", "/mimic/sturdy"], "still here\n");
    let m = next(&rt, &mut inbox);
    assert_eq!(m.bottle(&Limits::default()).expect("bottle").0, vec![Value::String("still".into()), Value::String("here".into())]);
    assert_eq!(port.stats().bad_peers.load(std::sync::atomic::Ordering::Relaxed), 1);
}

#[test]
fn a_stuck_reader_neither_stalls_the_writer_nor_starves_the_other_readers() {
    let mut y = Yarp::start();
    let rt = runtime();
    // A reader that says hello and then never reads nor acknowledges again.
    let stuck = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let stuck_port = stuck.local_addr().expect("addr").port();
    rt.block_on(y.ns.register("/stuck", "tcp", "127.0.0.1", stuck_port)).expect("register /stuck");
    std::thread::spawn(move || {
        if let Ok((mut s, _)) = stuck.accept() {
            let mut head = [0u8; 12];
            let _ = std::io::Read::read_exact(&mut s, &mut head);
            let mut name = vec![0u8; i32::from_le_bytes([head[8], head[9], head[10], head[11]]).clamp(0, 1000) as usize];
            let _ = std::io::Read::read_exact(&mut s, &mut name);
            let _ = s.write_all(&mimic_protocol::wire::yarp_number(i32::from(stuck_port)));
            std::thread::sleep(Duration::from_secs(60));
        }
    });
    let (port, _inbox) = rt.block_on(Port::open("/mimic/fan", y.ns.clone(), opts())).expect("open");
    let reader = y.spawn("yarp", &["read", "/fine"]);
    let out = lines(reader.stdout.take().expect("stdout"));
    y.wait_for("/fine");
    rt.block_on(port.connect("/stuck")).expect("connect stuck");
    rt.block_on(port.connect("/fine")).expect("connect fine");
    let started = std::time::Instant::now();
    let mut first_drop = None;
    for i in 0..300 {
        port.write(&Bottle(vec![Value::Int32(i), Value::Blob(vec![7; 4096])]), None);
        if first_drop.is_none() && port.stats().dropped_out.load(std::sync::atomic::Ordering::Relaxed) > 0 {
            first_drop = Some(i);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(started.elapsed() < Duration::from_secs(10), "the writer was held up: {:?}", started.elapsed());
    let first_drop = first_drop.expect("the stuck reader's messages are dropped");
    // The other reader keeps getting messages written long after the stuck one
    // stalled: the newest it reads within 20 s is far past the first drop.
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    let mut newest = -1;
    while newest < 299 {
        let Ok(line) = out.recv_timeout(deadline.saturating_duration_since(std::time::Instant::now())) else { break };
        newest = newest.max(line.split_whitespace().next().and_then(|s| s.parse().ok()).unwrap_or(-1));
    }
    assert!(newest >= first_drop + 100, "the fine reader's newest message is {newest}; the stuck one stalled at {first_drop}");
}

/// `mimic yarp ...` as a user runs it, beside real YARP programs.
#[test]
fn the_mimic_yarp_commands_work_with_real_yarp() {
    let mut y = Yarp::start();
    let ns = format!("{}", y.ns.addr);
    let mimic = |args: &[&str]| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_mimic"));
        c.arg("yarp").arg("--name-server").arg(&ns).args(args).env("MIMIC_LOG", "warn");
        c
    };
    // mimic yarp read <- yarp write
    let mut reader = mimic(&["read", "/m/read"]).stdout(std::process::Stdio::piped()).spawn().expect("mimic yarp read");
    let from_mimic = lines(reader.stdout.take().expect("stdout"));
    y.wait_for("/m/read");
    y.run("yarp", &["write", "/yw3", "/m/read"], "1 \"two words\" [ok] (3.5 x)\n");
    assert_eq!(take_lines(&from_mimic, 1), vec!["1 \"two words\" [ok] (3.5 x)".to_string()]);

    // mimic yarp write -> yarp read
    let yr = y.spawn("yarp", &["read", "/yr3"]);
    let from_yarp = lines(yr.stdout.take().expect("stdout"));
    y.wait_for("/yr3");
    let mut w = mimic(&["write", "/m/write", "/yr3"]).stdin(std::process::Stdio::piped()).spawn().expect("mimic yarp write");
    w.stdin.take().expect("stdin").write_all(b"hello 2.5\n(nested (list))\n").expect("stdin");
    assert!(w.wait().expect("exit").success());
    assert_eq!(take_lines(&from_yarp, 2), vec!["hello 2.5".to_string(), "(nested (list))".to_string()]);

    // name list and query
    let list = mimic(&["name", "list"]).output().expect("name list");
    assert!(String::from_utf8_lossy(&list.stdout).contains("registration name /m/read ip 127.0.0.1"));
    let q = mimic(&["name", "query", "/yr3"]).output().expect("name query");
    assert!(String::from_utf8_lossy(&q.stdout).starts_with("registration name /yr3 ip 127.0.0.1"));
    let missing = mimic(&["name", "query", "/nobody"]).output().expect("name query");
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nobody is not registered"));

    // mimic yarp connect / disconnect between two YARP ports
    drop(y.spawn("yarp", &["write", "/yw4"]).stdout.take());
    y.wait_for("/yw4");
    let c = mimic(&["connect", "/yw4", "/m/read"]).output().expect("connect");
    assert!(String::from_utf8_lossy(&c.stdout).contains("Success: Added connection from /yw4 to /m/read"), "{c:?}");
    let d = mimic(&["disconnect", "/yw4", "/m/read"]).output().expect("disconnect");
    assert!(String::from_utf8_lossy(&d.stdout).contains("Success: Removed connection from /yw4 to /m/read"), "{d:?}");

    // mimic yarp rpc -> yarp rpcserver --echo
    y.spawn("yarp", &["rpcserver", "--echo", "/yarp/echo2"]);
    y.wait_for("/yarp/echo2");
    let mut rpc = mimic(&["rpc", "/yarp/echo2"]).stdin(std::process::Stdio::piped()).stdout(std::process::Stdio::piped()).spawn().expect("rpc");
    rpc.stdin.take().expect("stdin").write_all(b"get status 3\n").expect("stdin");
    let out = rpc.wait_with_output().expect("rpc output");
    assert_eq!(String::from_utf8_lossy(&out.stdout), "Response: get status 3\n");

    // Ctrl-C (here SIGTERM) unregisters the reader's port
    let _ = std::process::Command::new("kill").arg(reader.id().to_string()).status();
    let _ = reader.wait();
    let list = mimic(&["name", "list"]).output().expect("name list");
    assert!(!String::from_utf8_lossy(&list.stdout).contains("/m/read"), "a stopped mimic yarp read unregisters");
}

/// Every line of a latency-test log is `latency_ms copy_s`; a round trip on loopback is
/// positive and shorter than the test's own timeout.
fn latency_log(path: &std::path::Path, frames: usize) {
    let log = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let latencies: Vec<f64> = log.lines().map(|l| l.split_whitespace().next().and_then(|v| v.parse().ok()).expect("a number")).collect();
    assert_eq!(latencies.len(), frames, "{}", path.display());
    assert!(latencies.iter().all(|&ms| ms > 0.0 && ms < 20_000.0), "{latencies:?}");
}

#[test]
fn latency_test_runs_between_mimic_and_real_yarp_both_ways() {
    let mut y = Yarp::start();
    let ns = format!("{}", y.ns.addr);
    let logs = tempfile::tempdir().expect("temp dir");
    let prefix = |who: &str| logs.path().join(who).display().to_string();
    let mimic = |args: &[&str]| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_mimic"));
        c.arg("yarp").arg("--name-server").arg(&ns).arg("latency-test").args(args).env("MIMIC_LOG", "warn");
        c.stdout(std::process::Stdio::piped());
        c
    };
    let limit = Duration::from_secs(60);

    // mimic client -> real server, replying and not, over tcp and fast_tcp
    y.spawn("yarp", &["latency-test", "--server"]);
    y.wait_for("/latencyTest/server");
    let client = |extra: &[&str], log: &str| {
        let mut args = vec!["--client", "--nframes", "20", "--logfile", log];
        args.extend_from_slice(extra);
        let out = wait_output(mimic(&args).spawn().expect("mimic client"), limit);
        String::from_utf8_lossy(&out).into_owned()
    };
    let out = client(&["--customtest", "(1000 230400)"], &prefix("mr_"));
    assert!(out.contains("Processed 20 frames of 230400 bytes"), "{out}");
    latency_log(&logs.path().join("mr_1000.txt"), 20);
    latency_log(&logs.path().join("mr_230400.txt"), 20);
    client(&["--payload_size", "1000", "--no-reply"], &prefix("mn_"));
    latency_log(&logs.path().join("mn_1000.txt"), 20);
    client(&["--payload_size", "1000", "--protocol", "fast_tcp"], &prefix("mf_"));
    latency_log(&logs.path().join("mf_1000.txt"), 20);
    y.stop_last();

    // real client -> mimic server, replying and not; SIGTERM then unregisters the server
    let server = mimic(&["--server"]).spawn().expect("mimic server");
    y.wait_for("/latencyTest/server");
    for (extra, log) in [(None, "yr_"), (Some("--no-reply"), "yn_")] {
        let mut args = vec!["latency-test", "--client", "--nframes", "20", "--payload_size", "1000"];
        let log = prefix(log);
        args.extend(["--logfile", &log]);
        args.extend(extra);
        y.run_for("yarp", &args, limit);
        latency_log(std::path::Path::new(&format!("{log}1000.txt")), 20);
    }
    let _ = std::process::Command::new("kill").arg(server.id().to_string()).status();
    let out = wait_output(server, limit);
    assert!(String::from_utf8_lossy(&out).contains("Test 1 complete"), "{}", String::from_utf8_lossy(&out));
    let rt = runtime();
    assert!(rt.block_on(y.ns.query("/latencyTest/server")).is_err(), "a stopped server unregisters");
}

/// The cells of the first row named `name` in `table` (`p50 / p99` each, or `missing`).
fn row_cells<'a>(table: &'a str, name: &str) -> Vec<&'a str> {
    let line = table.lines().find(|l| l.starts_with(name)).unwrap_or_else(|| panic!("no row {name:?} in:\n{table}"));
    line[name.len()..].split("  ").map(str::trim).filter(|c| !c.is_empty()).collect()
}

#[test]
fn the_latency_pairs_script_puts_all_four_pairings_beside_the_bare_tcp_floor() {
    let prefix = std::env::var_os("MIMIC_YARP_PREFIX").expect("MIMIC_YARP_PREFIX (.ci/test sets it)");
    let bin = std::path::Path::new(env!("CARGO_BIN_EXE_mimic")).parent().expect("the binaries' folder");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tools/yarp-latency-pairs.sh");
    let child = std::process::Command::new("bash")
        .args([script, "30", "1000 230400"])
        .env("MIMIC_BIN", bin)
        .env("MIMIC_YARP_PREFIX", prefix)
        .env("LIMIT", "30")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("run the script");
    let out = String::from_utf8_lossy(&wait_output(child, Duration::from_secs(300))).into_owned();
    // microseconds first, then multiples of the floor; real YARP's own client may hang
    // (its row is then `missing`), mimic's rows and the floor may not
    let (us, times) = out.split_once("x floor").unwrap_or_else(|| panic!("no table of multiples:\n{out}"));
    for name in ["bare tcp (floor)", "mimic -> mimic", "yarp -> mimic", "mimic -> yarp"] {
        let cells = row_cells(us, name);
        assert_eq!(cells.len(), 2, "{name}: {cells:?}\n{out}");
        for c in &cells {
            let q: Vec<f64> = c.split(" / ").map(|v| v.parse().unwrap_or(f64::NAN)).collect();
            assert!(q.len() == 2 && 0.0 < q[0] && q[0] <= q[1], "{name}: {c:?}\n{out}");
        }
    }
    assert_eq!(row_cells(times, "bare tcp (floor)"), ["1.00 / 1.00", "1.00 / 1.00"], "{out}");
    assert!(row_cells(times, "mimic -> mimic").iter().all(|c| c.split(" / ").all(|v| v.parse::<f64>().is_ok_and(|r| r > 0.0))), "{out}");
    assert!(out.lines().any(|l| l.ends_with("x yarp -> yarp")), "{out}");
}

/// `mimic record` beside real yarpdatadumper on one real `yarp write`: the same
/// files; real yarpdataplayer plays mimic's recording, and `mimic replay` the
/// dumper's, to a real `yarp read`.
#[test]
fn mimic_record_writes_what_yarpdatadumper_writes_and_replays_what_it_wrote() {
    let mut y = Yarp::start();
    let ns = y.ns.addr.to_string();
    let dir = tempfile::tempdir().expect("temp dir");
    let mimic = |args: &[&str]| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_mimic"));
        c.args(args).arg("--name-server").arg(&ns).env("MIMIC_LOG", "warn").stderr(std::process::Stdio::piped());
        c
    };
    // a port that is not there: refused, and nothing written
    let out = mimic(&["record", &dir.path().join("none").to_string_lossy(), "--from", "/nobody"]).output().expect("mimic record");
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("/nobody is not registered"), "{out:?}");
    assert!(!dir.path().join("none").exists(), "a recording that never began leaves no folder");
    let writer = y.spawn("yarp", &["write", "/src"]);
    let mut input = writer.stdin.take().expect("stdin");
    y.wait_for("/src");
    // a source that sends nothing for the whole recording: a failure that says so
    let out = mimic(&["record", &dir.path().join("empty").to_string_lossy(), "--from", "/src", "--name", "/silent-rec", "--duration", "1"])
        .output()
        .expect("mimic record");
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.code() == Some(1) && said.contains("nothing was recorded: /src sent /silent-rec no Bottle"), "{out:?}");
    // yarpdatadumper writes under the folder it runs in, whatever --dir says
    let dumper = y
        .command("yarpdatadumper")
        .args(["--name", "/dump", "--dir", "dumper"])
        .current_dir(dir.path())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("yarpdatadumper");
    let mut dumper = support::Kill(dumper);
    y.wait_for("/dump");
    y.run("yarp", &["connect", "/src", "/dump"], "");
    // a dataset folder with mimic's recording in it, as yarpdataplayer opens them
    let ours = dir.path().join("dataset/mimic");
    let mut recorder = support::Kill(mimic(&["record", &ours.to_string_lossy(), "--from", "/src", "--name", "/rec"]).spawn().expect("mimic record"));
    y.wait_for("/rec");
    let sent: Vec<&str> =
        every_type().iter().map(|(l, _)| *l).chain(["left 7 81234.000000123 ((hand 320.25 240.5) (red 1 2)) 81234000000123", "\"\""]).collect();
    // both connected before the first line (mimic record connects itself)
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while !connected(&y, "/src", "/rec") || !connected(&y, "/src", "/dump") {
        assert!(std::time::Instant::now() < deadline, "mimic record never connected");
        std::thread::sleep(Duration::from_millis(100));
    }
    // 30 ms apart: yarpdataplayer below keeps these times, and `yarp read` (a port
    // that is not strict) drops a message that comes before it took the one before
    for l in &sent {
        writeln!(input, "{l}").expect("yarp write");
        std::thread::sleep(Duration::from_millis(30));
    }
    let lines_in = |p: &std::path::Path| std::fs::read_to_string(p.join("data.log")).map(|t| t.lines().count()).unwrap_or(0);
    let theirs = dir.path().join("dumper");
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    while lines_in(&theirs) < sent.len() || lines_in(&ours) < sent.len() {
        assert!(std::time::Instant::now() < deadline, "dumped {} and recorded {} of {} lines", lines_in(&theirs), lines_in(&ours), sent.len());
        std::thread::sleep(Duration::from_millis(200));
        // mimic record writes its file out once a second
    }
    for child in [&mut dumper.0, &mut recorder.0] {
        let _ = std::process::Command::new("kill").args(["-TERM", &child.id().to_string()]).status();
        let _ = child.wait();
    }
    let read = |p: &std::path::Path, f: &str| std::fs::read_to_string(p.join(f)).expect("a recording file");
    // info.log: the same lines, the time of the connection aside
    let info = |p: &std::path::Path| {
        read(p, "info.log").lines().map(|l| l.split_once("] ").map_or(l.to_string(), |(_, rest)| format!("[t] {rest}"))).collect::<Vec<_>>()
    };
    assert_eq!(info(&ours), info(&theirs), "info.log");
    assert_eq!(info(&theirs), ["Type: Bottle;", "Stamp: rx;", "[t] /src [connected]"]);
    // data.log: the same count and content; the time each was received aside
    let data = |p: &std::path::Path| {
        read(p, "data.log")
            .lines()
            .map(|l| {
                l.split_once(' ')
                    .and_then(|(seq, rest)| rest.split_once(' ').map(|(t, c)| (seq.to_string(), t.len() - t.find('.').unwrap_or(0), c.to_string())))
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(data(&ours), data(&theirs), "data.log");
    assert_eq!(data(&theirs).len(), sent.len());

    // the dumper's recording, played by mimic to real yarp read
    let reader = y.spawn("yarp", &["read", "/yr"]);
    let printed = lines(reader.stdout.take().expect("stdout"));
    y.wait_for("/yr");
    // a folder of two recordings: it asks which
    std::fs::create_dir_all(dir.path().join("dataset/again")).expect("dir");
    for f in ["info.log", "data.log"] {
        std::fs::copy(ours.join(f), dir.path().join("dataset/again").join(f)).expect("copy");
    }
    let out = mimic(&["replay", &dir.path().join("dataset").to_string_lossy(), "--to", "/yr", "--speed", "0"]).output().expect("mimic replay");
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && said.contains("2 recordings in it; name one"), "{said}");
    std::fs::remove_dir_all(dir.path().join("dataset/again")).expect("remove");
    let out = mimic(&["replay", &theirs.to_string_lossy(), "--to", "/yr", "--speed", "0"]).output().expect("mimic replay");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let want: Vec<String> = data(&theirs).into_iter().flatten().map(|(_, _, c)| c).collect();
    assert_eq!(take_lines(&printed, want.len()), want);

    // real yarpdataplayer plays mimic's recording on the port it came from, once that is gone
    drop(input);
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while runtime().block_on(y.ns.query("/src")).is_ok() {
        assert!(std::time::Instant::now() < deadline, "yarp write /src never closed");
        std::thread::sleep(Duration::from_millis(100));
    }
    let player = y
        .command("yarpdataplayer-console")
        .arg("--dataset")
        .arg(dir.path().join("dataset"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("yarpdataplayer-console");
    let _player = support::Kill(player);
    y.wait_for("/yarpdataplayer/rpc:i");
    y.wait_for("/src");
    y.run("yarp", &["connect", "/src", "/yr"], "");
    let said = y.run("yarp", &["rpc", "/yarpdataplayer/rpc:i"], "play\n");
    assert!(said.contains("[ok]"), "play: {said}");
    assert_eq!(take_lines(&printed, want.len()), want, "what yarpdataplayer played of mimic's recording");
}

#[test]
fn mimic_record_connects_a_restarted_source_again_and_keeps_its_name() {
    let mut y = Yarp::start();
    let ns = y.ns.addr.to_string();
    let dir = tempfile::tempdir().expect("temp dir");
    let ours = dir.path().join("rec");
    let mimic = |args: &[&str]| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_mimic"));
        c.args(args).arg("--name-server").arg(&ns).env("MIMIC_LOG", "warn").stderr(std::process::Stdio::piped());
        c
    };
    let writer = y.spawn("yarp", &["write", "/src"]);
    let mut first = writer.stdin.take().expect("stdin");
    y.wait_for("/src");
    let mut recorder = support::Kill(mimic(&["record", &ours.to_string_lossy(), "--from", "/src", "--name", "/rec"]).spawn().expect("mimic record"));
    y.wait_for("/rec");
    // a second recorder of the same name is refused, and the first keeps its source
    let out =
        mimic(&["record", &dir.path().join("second").to_string_lossy(), "--from", "/src", "--name", "/rec", "--duration", "2"]).output().expect("mimic record");
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.code() == Some(1) && said.contains("/rec is open already"), "{out:?}");
    assert!(!dir.path().join("second").exists(), "the refused recorder wrote nothing");
    let wait_connected = |y: &Yarp| {
        let deadline = std::time::Instant::now() + Duration::from_secs(15);
        while !connected(y, "/src", "/rec") {
            assert!(std::time::Instant::now() < deadline, "/src is not connected to /rec");
            std::thread::sleep(Duration::from_millis(100));
        }
    };
    wait_connected(&y);
    let recorded = || std::fs::read_to_string(ours.join("data.log")).map(|t| t.lines().count()).unwrap_or(0);
    let wait_recorded = |n: usize| {
        let deadline = std::time::Instant::now() + Duration::from_secs(15);
        while recorded() < n {
            assert!(std::time::Instant::now() < deadline, "{} of {n} lines recorded", recorded());
            std::thread::sleep(Duration::from_millis(100));
        }
    };
    writeln!(first, "before 1").expect("yarp write");
    wait_recorded(1);
    // the source goes away and starts again under its name
    y.stop_last();
    drop(first);
    let writer = y.spawn("yarp", &["write", "/src"]);
    let mut second = writer.stdin.take().expect("stdin");
    y.wait_for("/src");
    wait_connected(&y);
    writeln!(second, "after 2").expect("yarp write");
    wait_recorded(2);
    let _ = std::process::Command::new("kill").args(["-TERM", &recorder.0.id().to_string()]).status();
    let _ = recorder.0.wait();
    let data = std::fs::read_to_string(ours.join("data.log")).expect("data.log");
    let kept: Vec<&str> = data.lines().filter_map(|l| l.splitn(3, ' ').nth(2)).collect();
    assert_eq!(kept, ["before 1", "after 2"]);
    let info = std::fs::read_to_string(ours.join("info.log")).expect("info.log");
    let events: Vec<&str> = info.lines().filter_map(|l| l.split_once("] ").map(|(_, rest)| rest)).collect();
    assert_eq!(events, ["/src [connected]", "/src [disconnected]", "/src [connected]"], "{info}");
}

/// Whether `src` sends to `dest`, as `yarp ping` says.
fn connected(y: &Yarp, src: &str, dest: &str) -> bool {
    y.run("yarp", &["ping", src], "").contains(&format!("output connection from \"{src}\" to \"{dest}\""))
}

#[test]
fn mimic_yarp_read_and_write_that_cannot_connect_leave_no_name_behind() {
    let y = Yarp::start_mimic();
    let ns = y.ns.addr.to_string();
    for args in [&["write", "/w6", "/nonexist"][..], &["read", "/r6", "/nonexist"][..]] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_mimic"))
            .args(["yarp", "--name-server", &ns])
            .args(args)
            .env("MIMIC_LOG", "warn")
            .stdin(std::process::Stdio::null())
            .output()
            .expect("mimic yarp");
        assert_eq!(out.status.code(), Some(1), "{args:?}: {out:?}");
        assert!(runtime().block_on(y.ns.query(args[1])).is_err(), "{} is still registered", args[1]);
    }
}

#[test]
fn mimic_yarp_rpc_asks_again_when_the_server_closes_the_connection() {
    let y = Yarp::start_mimic();
    let rt = runtime();
    // a port that serves one connection at a time: a second comes, the first makes room
    let (port, mut inbox) = rt.block_on(Port::open("/flaky", y.ns.clone(), PortOptions { max_connections: 1, ..opts() })).expect("open");
    let addr = port.addr();
    rt.spawn(async move {
        let mut first = true;
        while let Some(m) = inbox.recv().await {
            if std::mem::take(&mut first) {
                // the asker is let go for a newcomer, its question unanswered
                let newcomer = tokio::net::TcpStream::connect(addr).await;
                tokio::time::sleep(Duration::from_millis(500)).await;
                drop((m, newcomer));
                continue;
            }
            if let Some(r) = m.reply {
                let _ = r.send(mimic_protocol::port::Answer::from(&Bottle(vec![Value::String("pong".into())])));
            }
        }
    });
    let mut rpc = std::process::Command::new(env!("CARGO_BIN_EXE_mimic"))
        .args(["yarp", "--name-server", &y.ns.addr.to_string(), "rpc", "/flaky"])
        .env("MIMIC_LOG", "warn")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("mimic yarp rpc");
    rpc.stdin.take().expect("stdin").write_all(b"ping\n").expect("ask");
    let start = std::time::Instant::now();
    while rpc.try_wait().expect("wait").is_none() {
        assert!(start.elapsed() < Duration::from_secs(20), "mimic yarp rpc still runs after 20 s");
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = rpc.wait_with_output().expect("output");
    let (said, err) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success() && said.contains("Response: pong"), "{said}{err}");
    assert!(err.contains("Target disappeared, reconnecting..."), "{err}");
    drop(port);
}
