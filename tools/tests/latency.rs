//! The latency tool runs both halves as processes and reports what it saw.

/// The number after `"key":` in a JSON line.
fn field(line: &str, key: &str) -> Option<f64> {
    line.split(&format!("\"{key}\":")).nth(1)?.split([',', '}']).next()?.parse().ok()
}

#[test]
fn mimic_latency_measures_iceoryx2_asleep_and_spinning_beside_the_wakeup_floor() {
    // the default size, a 640x480 rgb8 image's bytes, which no single row may hold
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mimic-latency"))
        .args(["transport", "--transport", "wakeup,iceoryx2", "--busy-wait", "--rate", "200", "--count", "100", "--json"])
        .output()
        .expect("run mimic-latency");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3, "{text}");
    assert!(lines[0].starts_with("{\"transport\":\"wakeup\""), "{text}");
    assert!(lines[1].starts_with("{\"transport\":\"iceoryx2\",\"size\":921600"), "{text}");
    // the subscriber spinning instead of sleeping
    assert!(lines[2].starts_with("{\"transport\":\"iceoryx2-spin\",\"size\":921600"), "{text}");
    for line in &lines {
        assert!(field(line, "received").is_some_and(|r| r >= 90.0), "{line}");
    }
    // the floor is named beside the frames' figures, not beside its own
    assert!(field(lines[1], "p50_over_floor").is_some_and(|r| r > 0.0), "{text}");
    assert!(field(lines[0], "p50_over_floor").is_none(), "{text}");
}

#[test]
fn mimic_latency_refuses_a_load_that_makes_no_sense() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mimic-latency"))
        .args(["transport", "--transport", "iceoryx2", "--rate", "0"])
        .output()
        .expect("run mimic-latency");
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("must be positive"));
    // sizes no frame or message can have: refused before anything runs, never a table of losses
    for (transport, size, says) in
        [("iceoryx2", "1000000000000", "is no image"), ("iceoryx2", "16411", "is no image"), ("yarp", "100000000", "over what a YARP message carries")]
    {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_mimic-latency"))
            .args(["transport", "--transport", transport, "--size", size, "--count", "2"])
            .output()
            .expect("run mimic-latency");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.code() == Some(1) && err.contains(says) && out.stdout.is_empty(), "{size}: {err}");
    }
}

#[test]
fn the_tools_name_themselves() {
    for (bin, name) in [(env!("CARGO_BIN_EXE_mimic-latency"), "mimic-latency"), (env!("CARGO_BIN_EXE_mimic-fake-camera"), "mimic-fake-camera")] {
        let out = std::process::Command::new(bin).arg("-V").output().expect("run");
        assert!(String::from_utf8_lossy(&out.stdout).starts_with(&format!("{name} ")), "{}", String::from_utf8_lossy(&out.stdout));
    }
}

#[test]
fn without_a_name_server_yarp_is_skipped_and_iceoryx2_still_reported() {
    let conf = tempfile_dir();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mimic-latency"))
        .args(["transport", "--size", "4096", "--rate", "200", "--count", "50", "--json"])
        .env("YARP_CONFIG_HOME", &conf)
        .env_remove("YARP_NAMESPACE")
        .output()
        .expect("run mimic-latency");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("yarp skipped") && err.contains("yarpserver --write"), "{err}");
    let text = String::from_utf8_lossy(&out.stdout);
    let transports: Vec<&str> = text.lines().filter_map(|l| l.split('"').nth(3)).collect();
    assert_eq!(transports, ["wakeup", "iceoryx2"], "{text}");
    let _ = std::fs::remove_dir_all(conf);
}

fn tempfile_dir() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("mimic-latency-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

#[test]
fn the_round_trip_floor_answers_each_size_in_full_and_refuses_what_makes_no_sense() {
    let run = |args: &[&str]| std::process::Command::new(env!("CARGO_BIN_EXE_mimic-latency")).arg("round-trip").args(args).output().expect("run mimic-latency");
    // the bare floor, and the same on tokio runtimes
    for wait in ["blocking", "tokio"] {
        let out = run(&["--wait", wait, "--frames", "50", "--size", "1000,300000", "--json"]);
        assert!(out.status.success(), "{wait}: {}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8_lossy(&out.stdout);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 2, "{text}");
        for (line, size) in lines.iter().zip([1000.0, 300000.0]) {
            assert!(line.contains(&format!("\"wait\":\"{wait}\"")), "{line}");
            assert_eq!(field(line, "size"), Some(size), "{line}");
            let q: Vec<f64> = ["p50_us", "p99_us", "max_us"].iter().map(|k| field(line, k).unwrap_or(f64::NAN)).collect();
            assert!(0.0 < q[0] && q[0] <= q[1] && q[1] <= q[2], "{line}");
        }
    }
    for (args, says) in [(&["--size", "0"][..], "size 0"), (&["--size", "99999999"], "size 99999999"), (&["--frames", "0"], "must be positive")] {
        let out = run(args);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(says), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    }
}

#[test]
fn the_round_trip_floor_is_held_to_the_cpus_it_is_given() {
    let run = |cpus: &str| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_mimic-latency"))
            .args(["round-trip", "--frames", "20", "--size", "1000", "--json", "--cpus", cpus])
            .output()
            .expect("run mimic-latency");
        (out.status.code(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let (code, out, err) = run("0,0");
    assert_eq!(code, Some(0), "{err}");
    assert!(field(&out, "p50_us").is_some_and(|v| v > 0.0), "{out}");
    // CPU 1023 is on no machine this runs on: each side's refusal shows it really asked for its CPU
    let (code, _, err) = run("0,1023");
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("cannot hold this process to CPU 1023") && err.contains("the echo server ended before it listened"), "{err}");
    let (code, _, err) = run("1023,0");
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("cannot hold this process to CPU 1023"), "{err}");
    for bad in ["0", "0,x", "0,1,2", "1,-1", "\u{663},0", "0,5000"] {
        let (code, _, err) = run(bad);
        assert_ne!(code, Some(0), "{bad}: {err}");
        assert!(err.contains("want two CPU numbers") || err.contains("past the 1024 CPUs"), "{bad}: {err}");
    }
}

#[test]
fn the_echo_server_closes_on_a_size_past_its_bound_without_answering() {
    use std::io::{BufRead, Read, Write};
    for wait in ["blocking", "tokio"] {
        let mut echo = std::process::Command::new(env!("CARGO_BIN_EXE_mimic-latency"))
            .args(["echo", "--wait", wait])
            .stdout(std::process::Stdio::piped())
            .spawn()
            .expect("run mimic-latency echo");
        let mut addr = String::new();
        std::io::BufReader::new(echo.stdout.take().expect("stdout")).read_line(&mut addr).expect("address");
        let mut s = std::net::TcpStream::connect(addr.trim()).expect("connect");
        let mut ask = [0u8; 16];
        ask[..8].copy_from_slice(&8u64.to_le_bytes());
        s.write_all(&ask).expect("ask");
        let mut answer = [0u8; 8];
        s.read_exact(&mut answer).expect("8 bytes back");
        // a terabyte asked: the connection ends, nothing comes back
        ask[..8].copy_from_slice(&(1u64 << 40).to_le_bytes());
        s.write_all(&ask).expect("ask");
        let mut rest = Vec::new();
        assert_eq!(s.read_to_end(&mut rest).expect("closed"), 0, "{wait}");
        assert!(echo.wait().expect("echo").success(), "{wait}");
    }
}
