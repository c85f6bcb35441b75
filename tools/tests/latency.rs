//! The latency tool runs both halves as processes and reports what it saw.

#[test]
fn mimic_latency_measures_iceoryx2_between_two_processes() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mimic-latency"))
        .args(["transport", "--transport", "iceoryx2", "--size", "4096", "--rate", "200", "--count", "100", "--json"])
        .output()
        .expect("run mimic-latency");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let line = String::from_utf8_lossy(&out.stdout);
    assert!(line.starts_with("{\"transport\":\"iceoryx2\",\"size\":4096"), "{line}");
    let received: u64 = line.split("\"received\":").nth(1).and_then(|r| r.split(',').next()).and_then(|v| v.parse().ok()).expect("received");
    assert!(received >= 90, "{line}");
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
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("{\"transport\":\"iceoryx2\""));
    let _ = std::fs::remove_dir_all(conf);
}

fn tempfile_dir() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("mimic-latency-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}
