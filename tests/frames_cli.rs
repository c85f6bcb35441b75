//! `mimic frames` as a process, looking at frames this test publishes.

use std::time::{Duration, Instant};

use mimic_ipc::frames::FramePublisher;
use mimic_ipc::header::{FrameHeader, PixelFormat};

#[test]
fn frames_list_and_stat_see_a_camera_publishing_in_another_process() {
    let camera = format!("cli-{}", std::process::id());
    let mut publisher = FramePublisher::open(&camera, 64 * 48).expect("publisher");
    let list = std::process::Command::new(env!("CARGO_BIN_EXE_mimic")).args(["frames", "list"]).output().expect("frames list");
    let text = String::from_utf8_lossy(&list.stdout);
    let row = text.lines().find(|l| l.starts_with(&format!("mimic/frames/{camera} ")) && l.contains("publish_subscribe")).unwrap_or_else(|| panic!("{text}"));
    assert_eq!(row.split_whitespace().collect::<Vec<_>>()[4..], ["1", "0"], "one publisher, no subscriber: {row}");

    let mut stat = std::process::Command::new(env!("CARGO_BIN_EXE_mimic"))
        .args(["frames", "stat", &camera, "--count", "20", "--seconds", "30"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("frames stat");
    let header = FrameHeader::new(64, 48, None, PixelFormat::Mono8, 1);
    let start = Instant::now();
    while stat.try_wait().expect("stat").is_none() && start.elapsed() < Duration::from_secs(30) {
        publisher.publish(header, |px| px.fill(9)).expect("publish");
        std::thread::sleep(Duration::from_millis(10));
    }
    let out = stat.wait_with_output().expect("stat output");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    let last = text.lines().last().unwrap_or_default();
    assert!(last.contains("64x48 mono8 (3072 B)"), "{text}");
    assert!(last.split_whitespace().nth(1).and_then(|n| n.parse::<u64>().ok()).is_some_and(|n| n >= 20), "{text}");
}

#[test]
fn frames_stat_ended_by_sigterm_closes_its_node() {
    let camera = format!("term-{}", std::process::id());
    let mut publisher = FramePublisher::open(&camera, 64 * 48).expect("publisher");
    let mut stat = std::process::Command::new(env!("CARGO_BIN_EXE_mimic"))
        .args(["frames", "stat", &camera])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("frames stat");
    let header = FrameHeader::new(64, 48, None, PixelFormat::Mono8, 1);
    let row = |text: &str| text.lines().find(|l| l.starts_with(&format!("mimic/frames/{camera} ")) && l.contains("publish_subscribe")).map(str::to_string);
    let list = || {
        String::from_utf8_lossy(&std::process::Command::new(env!("CARGO_BIN_EXE_mimic")).args(["frames", "list"]).output().expect("frames list").stdout)
            .to_string()
    };
    // published to until the subscriber is there
    let start = Instant::now();
    while row(&list()).is_none_or(|r| r.split_whitespace().nth(5) != Some("1")) {
        assert!(start.elapsed() < Duration::from_secs(20), "no subscriber: {}", list());
        publisher.publish(header, |px| px.fill(9)).expect("publish");
        std::thread::sleep(Duration::from_millis(10));
    }
    for _ in 0..20 {
        publisher.publish(header, |px| px.fill(9)).expect("publish");
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(std::process::Command::new("kill").args(["-TERM", &stat.id().to_string()]).status().expect("kill").success());
    let start = Instant::now();
    while stat.try_wait().expect("stat").is_none() {
        assert!(start.elapsed() < Duration::from_secs(10), "frames stat did not end on SIGTERM");
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = stat.wait_with_output().expect("stat output");
    assert!(out.status.success(), "ended by its way out, not by the signal: {:?} {}", out.status, String::from_utf8_lossy(&out.stderr));
    // its node went with it: one node left (the publisher's), none dead. The listing may
    // still count it just after the exit on a busy machine, so it is read again for a
    // while; a node left behind, alive or dead, stays in it and fails this
    let start = Instant::now();
    loop {
        let after = row(&list()).expect("the service, the publisher still there");
        let counts = after.split_whitespace().skip(2).map(str::to_string).collect::<Vec<_>>();
        if counts == ["1", "0", "1", "0"] {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(5), "{after}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn frames_stat_with_no_camera_says_so_and_fails() {
    let camera = format!("nobody-{}", std::process::id());
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mimic")).args(["frames", "stat", &camera, "--seconds", "1"]).output().expect("frames stat");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains(&format!("no publisher on mimic/frames/{camera}")), "{err}");
    assert!(err.contains(&format!("no frame arrived on mimic/frames/{camera} in 1 s")), "{err}");
    assert!(String::from_utf8_lossy(&out.stdout).trim().lines().count() <= 1, "no rows of zeros: {}", String::from_utf8_lossy(&out.stdout));
}
