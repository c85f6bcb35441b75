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
