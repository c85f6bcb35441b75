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
