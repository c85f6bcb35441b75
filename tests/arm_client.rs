//! The daemon's arm client against `mimic-fake-robot`, both as processes of their
//! own kind (the robot a process, the client in this one), with `mimic yarp
//! server` between them: it opens as the real client does, streams targets the
//! hand follows, hears the events, stops the arm, and refuses a controller that
//! is not there.

mod support;

use std::time::{Duration, Instant};

use mimic::daemon::arm::{Arm, ArmError, IN_TARGET_TOL};
use mimic::daemon::lease::Lease;
use mimic_protocol::bottle::{vocab, Value};
use mimic_protocol::port::{PortOptions, RpcClient};
use mimic_protocol::text::from_text;
use support::{beside_mimic, Kill, Yarp};

const REMOTE: &str = "/icub/cartesianController/left_arm";

fn robot(y: &Yarp) -> Kill {
    let k = Kill(beside_mimic("mimic-fake-robot").args(["--name-server", &y.ns.addr.to_string()]).spawn().expect("robot"));
    y.wait_for(&format!("{REMOTE}/rpc:i"));
    y.wait_for(&format!("{REMOTE}/events:o"));
    k
}

fn opts() -> PortOptions {
    PortOptions { ip: Some([127, 0, 0, 1].into()), ..PortOptions::default() }
}

#[test]
fn the_arm_client_drives_the_fake_robot_as_the_real_client_would() {
    let y = Yarp::start_mimic();
    let _robot = robot(&y);
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime");
    let arm = rt.block_on(Arm::open(&y.ns, "/mimic/arm", REMOTE, opts(), None)).expect("open the arm");
    // the client tightened the in-target tolerance, having stored the controller's context
    let tol = |arm: &Arm| rt.block_on(arm.call(&from_text("get tol").expect("text"))).expect("get tol");
    assert_eq!(tol(&arm).0, vec![Value::Vocab(vocab("ack")), Value::Float64(IN_TARGET_TOL)]);
    // the first state message is not trusted; the ones after it are
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut state = None;
    while state.is_none() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
        state = arm.state();
    }
    let start = state.expect("state:i").pose;
    assert_eq!(&start[..3], &[-0.3, -0.1, 0.1]);
    // stream a short line of targets at 100 Hz, as the daemon will
    for i in 1..=50 {
        assert!(arm.go([-0.3 + 0.001 * i as f64, -0.1, 0.1], 0.2));
        std::thread::sleep(Duration::from_millis(10));
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut now = start;
    while (now[0] + 0.25).abs() > IN_TARGET_TOL && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
        now = arm.state().expect("state").pose;
    }
    assert!((now[0] + 0.25).abs() < IN_TARGET_TOL, "the hand reached the last target: {now:?}");
    assert!(arm.state().expect("state").at.elapsed() < Duration::from_millis(200), "state:i is fresh");
    // events:o and state:o are two connections: the done may land after the pose
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut kinds: Vec<String> = Vec::new();
    while kinds.last().map(String::as_str) != Some("motion-done") && Instant::now() < deadline {
        kinds.extend(arm.events().into_iter().map(|e| e.0));
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(kinds.contains(&"motion-onset".to_string()) && kinds.last().map(String::as_str) == Some("motion-done"), "{kinds:?}");
    // a non-finite target is never sent
    assert!(!arm.go([f64::NAN, 0.0, 0.0], 0.2));
    // stop: acknowledged, the hand holds
    arm.go([-0.3, -0.1, 0.1], 2.0);
    // 0.8 s into a 2 s move: about 16 mm along, and far from its end
    std::thread::sleep(Duration::from_millis(800));
    rt.block_on(arm.stop()).expect("stop");
    std::thread::sleep(Duration::from_millis(100));
    let held = arm.state().expect("state").pose;
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(arm.state().expect("state").pose, held, "the hand holds after stop");
    assert!(held[0] > -0.3 + 1e-3 && held[0] < -0.25 - 1e-3, "stopped on the way: {held:?}");
    rt.block_on(arm.close());
    // closing restored the controller's own context: its 1 cm
    let mut rpc = rt.block_on(RpcClient::connect(&y.ns, "/test/rpc", &format!("{REMOTE}/rpc:i"))).expect("connect");
    let after = rt.block_on(rpc.call(&from_text("get tol").expect("text"))).expect("get tol");
    assert_eq!(after.0, vec![Value::Vocab(vocab("ack")), Value::Float64(0.01)]);
}

#[test]
fn a_controller_that_is_not_there_is_a_clear_error() {
    let y = Yarp::start_mimic();
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime");
    match rt.block_on(Arm::open(&y.ns, "/mimic/arm", REMOTE, opts(), None)) {
        Err(ArmError::Port { port, source }) => {
            assert_eq!(port, format!("{REMOTE}/rpc:i"));
            assert!(source.to_string().contains("not registered"), "{source}");
        }
        Err(e) => panic!("unexpected error: {e}"),
        Ok(_) => panic!("opened an arm that is not there"),
    }
}

/// The controller's reply to one request, from a client of the test's own.
fn ask(y: &Yarp, rt: &tokio::runtime::Runtime, line: &str) -> Vec<Value> {
    let mut rpc = rt.block_on(RpcClient::connect(&y.ns, "/test/rpc", &format!("{REMOTE}/rpc:i"))).expect("connect");
    let reply = rt.block_on(rpc.call(&from_text(line).expect("text"))).expect(line);
    let _ = rt.block_on(rpc.close());
    reply.0
}

fn ack(v: Value) -> Vec<Value> {
    vec![Value::Vocab(vocab("ack")), v]
}

#[test]
fn a_context_left_by_a_killed_mimic_is_given_back_before_the_next_one_stores_its_own() {
    let y = Yarp::start_mimic();
    let _robot = robot(&y);
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime");
    // what a mimic killed while it drove the arm leaves: its context stored, the
    // controller at mimic's tolerance, and a lease naming both, from a process gone
    let stored = ask(&y, &rt, "stor");
    let Some(old) = stored.get(1).and_then(Value::as_i64) else { panic!("stor answered {stored:?}") };
    assert_eq!(ask(&y, &rt, &format!("set tol {IN_TARGET_TOL}")), vec![Value::Vocab(vocab("ack"))]);
    let mut gone = std::process::Command::new("true").spawn().expect("true");
    gone.wait().expect("wait");
    let dir = tempfile::tempdir().expect("dir");
    let lease = Lease::at(dir.path(), REMOTE);
    std::fs::write(lease.path(), format!("pid {}\ncontext {old}\n", gone.id())).expect("lease");

    let arm = rt.block_on(Arm::open(&y.ns, "/mimic/arm", REMOTE, opts(), Some(lease.clone()))).expect("open the arm");
    // this mimic's own context is leased now, and the tolerance is mimic's again
    let held = lease.read().expect("lease").expect("a lease while the arm is open");
    assert!(lease.take().is_err(), "locked while the arm is open");
    assert_eq!(held.pid, std::process::id());
    assert_ne!(i64::from(held.context), old);
    assert_eq!(ask(&y, &rt, "get tol"), ack(Value::Float64(IN_TARGET_TOL)));
    rt.block_on(arm.close());
    // the controller's own 1 cm, not the tolerance the killed mimic left
    assert_eq!(ask(&y, &rt, "get tol"), ack(Value::Float64(0.01)));
    assert_eq!(lease.read(), Ok(None), "a clean close leaves no lease");
}

#[test]
fn an_arm_whose_lease_another_mimic_holds_is_refused_and_left_as_it_is() {
    let y = Yarp::start_mimic();
    let _robot = robot(&y);
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime");
    // another mimic's hold on the lease (another open of the file, locked, as another process's)
    let dir = tempfile::tempdir().expect("dir");
    let lease = Lease::at(dir.path(), REMOTE);
    let (mut other, _) = lease.take().expect("take");
    other.record(3).expect("record");
    match rt.block_on(Arm::open(&y.ns, "/mimic/arm", REMOTE, opts(), Some(lease.clone()))) {
        Err(ArmError::Refused { detail, .. }) => {
            assert!(detail.contains(&format!("is held by another process (mimic, pid {})", std::process::id())), "{detail}")
        }
        Err(e) => panic!("unexpected error: {e}"),
        Ok(_) => panic!("opened an arm another mimic drives"),
    }
    assert_eq!(ask(&y, &rt, "get tol"), ack(Value::Float64(0.01)), "the controller untouched");
    assert_eq!(lease.read().ok().flatten().map(|h| h.context), Some(3), "the other's lease kept");
}
