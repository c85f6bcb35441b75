//! A subscriber killed (by strace, at one exact system call) while iceoryx2 made
//! its connection to a camera leaves an empty shared memory object, on which
//! iceoryx2 0.9.3 makes every later node on the host wait for ever, and a dead
//! node whose cleanup fails at every start after. mimic removes both before it
//! makes a node, and says so; an object it cannot remove is an error that names
//! it, not a hang.
//!
//! One test in a binary of its own: another test's node would sweep the objects
//! this one lays out.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant, SystemTime};

use support::{beside_mimic, Kill};

/// Runs `c`, failing the test if it is still running after 30 s.
fn bounded(c: &mut Command) -> Output {
    let mut child = c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("spawn");
    let start = Instant::now();
    while child.try_wait().expect("wait").is_none() {
        if start.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            let out = child.wait_with_output().expect("output");
            panic!("{c:?} hung for 30 s: {}", String::from_utf8_lossy(&out.stderr));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    child.wait_with_output().expect("output")
}

/// Made 5 s ago, as far as its times say.
fn aged(path: &Path) {
    let file = std::fs::File::options().write(true).open(path).expect("open");
    file.set_modified(SystemTime::now() - Duration::from_secs(5)).expect("set the time");
}

fn mimic() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mimic"))
}

/// Waits until the camera's frame service has its publisher.
fn published(camera: &str) {
    let start = Instant::now();
    loop {
        let out = bounded(mimic().args(["frames", "list"]));
        let text = String::from_utf8_lossy(&out.stdout);
        let row = format!("mimic/frames/{camera} ");
        if text.lines().any(|l| l.starts_with(&row) && l.contains("publish_subscribe") && l.split_whitespace().nth(4) == Some("1")) {
            return;
        }
        assert!(start.elapsed() < Duration::from_secs(20), "no publisher on mimic/frames/{camera}: {text}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn empty_objects() -> Vec<PathBuf> {
    let entries = std::fs::read_dir("/dev/shm").expect("/dev/shm");
    let empty = |e: &std::fs::DirEntry| e.file_name().to_string_lossy().starts_with("iox2_") && e.metadata().is_ok_and(|m| m.len() == 0);
    entries.flatten().filter(empty).map(|e| e.path()).collect()
}

#[test]
fn a_subscriber_killed_while_it_made_its_connection_leaves_nothing_that_hangs_or_warns() {
    let camera = format!("crash-{}", std::process::id());
    let _camera = Kill(beside_mimic("mimic-fake-camera").args(["--camera", &camera, "--width", "64", "--height", "48"]).spawn().expect("camera"));
    published(&camera);
    // killed at its first ftruncate: the connection to the camera made, not yet sized
    let trace = tempfile::NamedTempFile::new().expect("a trace file");
    let mut strace = Command::new("strace");
    strace.arg("-f").arg("-o").arg(trace.path()).args(["-e", "trace=ftruncate", "-e", "inject=ftruncate:signal=SIGKILL:when=1"]);
    bounded(strace.args([env!("CARGO_BIN_EXE_mimic"), "frames", "stat", &camera, "--seconds", "10"]));
    let traced = std::fs::read_to_string(trace.path()).expect("the trace");
    let pid = traced.lines().find(|l| l.contains("ftruncate(")).and_then(|l| l.split_whitespace().next()).unwrap_or_else(|| panic!("no ftruncate: {traced}"));
    let empty = empty_objects();
    assert!(!empty.is_empty(), "the kill left no empty object:\n{traced}");
    empty.iter().for_each(|p| aged(p));

    let out = bounded(mimic().args(["frames", "list"]));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    for path in &empty {
        assert!(err.contains(&format!("removed {}: an empty iceoryx2 shared memory object", path.display())), "{err}");
        assert!(!path.exists(), "{} is still there", path.display());
    }
    // its nodes cleaned up, then and at the next start: no node of it left to warn about
    let dead = format!("node of process {pid} (");
    assert!(!err.contains(&dead), "{err}");
    let again = bounded(mimic().args(["frames", "list"]));
    assert!(!String::from_utf8_lossy(&again.stderr).contains(&dead), "{}", String::from_utf8_lossy(&again.stderr));
    // and the camera, which never stopped, serves a new subscriber
    let out = bounded(mimic().args(["frames", "stat", &camera, "--count", "5", "--seconds", "20"]));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    // one this user may not remove: a clear error, before iceoryx2 is asked anything
    let stuck = PathBuf::from(format!("/dev/shm/iox2_mimic-test-{}.connection", std::process::id()));
    std::fs::write(&stuck, b"").expect("an empty object");
    aged(&stuck);
    let out = bounded(Command::new("setpriv").args(["--reuid=65534", "--regid=65534", "--clear-groups", env!("CARGO_BIN_EXE_mimic"), "frames", "list"]));
    let removed = std::fs::remove_file(&stuck);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains(&format!("cannot be removed: {} (", stuck.display())) && err.contains("remove them as their owner"), "{err}");
    removed.expect("the test's own object removed");
}
