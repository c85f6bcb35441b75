//! Frames over iceoryx2 between processes: the fake camera publishes in a
//! process of its own; this test process (and a copy of it) subscribe.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use mimic_ipc::frames::FrameSubscriber;
use mimic_tools::pattern::first_wrong;

const WAIT: Duration = Duration::from_secs(10);

/// A camera name no other test (or test run) uses.
fn camera(test: &str) -> String {
    format!("test-{}-{test}", std::process::id())
}

/// The fake camera, killed when the test ends, also by a panic (a child left
/// running would hold the test's output open and hang `cargo test`).
struct Camera(Child);

impl std::ops::Deref for Camera {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.0
    }
}

impl std::ops::DerefMut for Camera {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.0
    }
}

impl Drop for Camera {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn fake_camera(camera: &str, args: &[&str]) -> Camera {
    Camera(
        Command::new(env!("CARGO_BIN_EXE_mimic-fake-camera"))
            .args(["--camera", camera, "--width", "320", "--height", "240", "--id", "3"])
            .args(args)
            .stderr(Stdio::null())
            .spawn()
            .expect("start mimic-fake-camera"),
    )
}

/// Takes `n` frames and checks each: header, geometry, pattern, increasing sequence.
fn take_checked(sub: &mut FrameSubscriber, n: usize) -> Vec<u64> {
    let mut seqs = Vec::new();
    while seqs.len() < n {
        let f = sub.latest(WAIT).expect("latest").expect("a frame within the wait");
        let h = *f.header();
        assert_eq!((h.width, h.height, h.stride, h.camera), (320, 240, 960, 3));
        assert_eq!(f.pixels().len(), 320 * 240 * 3);
        assert_eq!(first_wrong(h.sequence, f.pixels()), None, "frame {} arrived damaged", h.sequence);
        assert!(seqs.last().is_none_or(|&l| h.sequence > l), "sequence went back: {seqs:?} then {}", h.sequence);
        seqs.push(h.sequence);
    }
    seqs
}

/// Run as a second subscriber process by `two_subscribers_in_two_processes_see_every_frame_intact`.
#[test]
#[ignore = "the second subscriber of two_subscribers_in_two_processes_see_every_frame_intact, run by it"]
fn child_subscriber() {
    let camera = std::env::var("MIMIC_TEST_SUBSCRIBE").expect("MIMIC_TEST_SUBSCRIBE names the camera (this runs as a child of another test)");
    let mut sub = FrameSubscriber::open(&camera).expect("subscribe");
    let seqs = take_checked(&mut sub, 20);
    println!("CHILD-OK {}", seqs.len());
}

#[test]
fn two_subscribers_in_two_processes_see_every_frame_intact() {
    let cam = camera("two");
    let mut sub = FrameSubscriber::open(&cam).expect("subscribe");
    let child = Command::new(std::env::current_exe().expect("test binary"))
        .args(["--exact", "child_subscriber", "--ignored", "--nocapture", "--test-threads", "1"])
        .env("MIMIC_TEST_SUBSCRIBE", &cam)
        .stdout(Stdio::piped())
        .spawn()
        .expect("second subscriber");
    let mut publisher = fake_camera(&cam, &["--rate", "50"]);
    let seqs = take_checked(&mut sub, 20);
    let out = child.wait_with_output().expect("second subscriber output");
    let _ = publisher.kill();
    let _ = publisher.wait();
    assert!(String::from_utf8_lossy(&out.stdout).contains("CHILD-OK 20"), "{}", String::from_utf8_lossy(&out.stdout));
    // at 50 Hz a waiting subscriber misses nothing
    assert_eq!(sub.stats().malformed, 0);
    assert!(sub.stats().dropped <= 1, "{:?} for {seqs:?}", sub.stats());
}

#[test]
fn a_publisher_killed_mid_stream_leaves_its_subscriber_working_and_a_new_one_is_picked_up() {
    let cam = camera("kill");
    let mut sub = FrameSubscriber::open(&cam).expect("subscribe");
    let mut first = fake_camera(&cam, &["--rate", "100"]);
    take_checked(&mut sub, 10);
    first.kill().expect("SIGKILL");
    let _ = first.wait();
    // nothing more arrives, and waiting for it neither hangs nor fails
    let _ = sub.latest(Duration::from_millis(200)).expect("latest after the kill");
    assert!(sub.latest(Duration::from_millis(300)).expect("latest").is_none());
    // a restarted camera starts its sequence afresh and is seen
    let mut second = fake_camera(&cam, &["--rate", "100"]);
    let f = sub.latest(WAIT).expect("latest").expect("frames from the restarted camera");
    assert!(f.header().sequence < 50, "sequence {} is from a new publisher", f.header().sequence);
    assert_eq!(first_wrong(f.header().sequence, f.pixels()), None);
    drop(f);
    take_checked(&mut sub, 5);
    let _ = second.kill();
    let _ = second.wait();
}

#[test]
fn a_slow_subscriber_loses_frames_but_never_slows_the_camera() {
    let cam = camera("slow");
    let mut sub = FrameSubscriber::open(&cam).expect("subscribe");
    let started = Instant::now();
    let mut publisher = fake_camera(&cam, &["--rate", "200", "--count", "200"]);
    let mut seen = 0;
    while publisher.try_wait().expect("camera").is_none() {
        if let Some(f) = sub.latest(Duration::from_millis(50)).expect("latest") {
            assert_eq!(first_wrong(f.header().sequence, f.pixels()), None);
            seen += 1;
            std::thread::sleep(Duration::from_millis(100)); // holding the frame, busy elsewhere
        }
        assert!(started.elapsed() < Duration::from_secs(60), "the camera stalled");
    }
    // 200 frames at 200 Hz take one second; a camera that waited for this reader
    // (100 ms a frame) would need 20.
    assert!(started.elapsed() < Duration::from_secs(15), "the camera took {:?}", started.elapsed());
    while sub.latest(Duration::from_millis(100)).expect("latest").is_some() {
        seen += 1;
    }
    let stats = sub.stats();
    assert!(stats.dropped > 100, "{stats:?}");
    assert_eq!(stats.delivered, seen);
}

#[test]
fn frames_whose_header_lies_are_counted_not_trusted() {
    let cam = camera("bad");
    let mut sub = FrameSubscriber::open(&cam).expect("subscribe");
    let mut publisher = fake_camera(&cam, &["--rate", "100", "--corrupt-every", "3"]);
    let seqs = take_checked(&mut sub, 15);
    let _ = publisher.kill();
    let _ = publisher.wait();
    assert!(sub.stats().malformed >= 6, "{:?} after {seqs:?}", sub.stats());
}

#[test]
fn the_fake_camera_refuses_sizes_no_camera_has() {
    for (w, h) in [("0", "480"), ("640", "0"), ("100000", "100000"), ("16385", "8")] {
        let cam = camera(&format!("size-{w}x{h}"));
        let started = Instant::now();
        let out = Command::new(env!("CARGO_BIN_EXE_mimic-fake-camera"))
            .args(["--camera", &cam, "--width", w, "--height", h, "--count", "1"])
            .output()
            .expect("run mimic-fake-camera");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{w}x{h}: {err}");
        assert!(err.contains("width and height must be 1 to 16384"), "{w}x{h}: {err}");
        assert!(started.elapsed() < WAIT, "{w}x{h} took {:?}", started.elapsed());
    }
}
