//! The daemon's arm client against `mimic-fake-robot`, both as processes of their
//! own kind (the robot a process, the client in this one), with `mimic yarp
//! server` between them: it opens as the real client does, streams targets the
//! hand follows, hears the events, stops the arm, and refuses a controller that
//! is not there.

mod support;

use std::time::{Duration, Instant};

use mimic::daemon::arm::{Arm, ArmError, IN_TARGET_TOL};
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
    let arm = rt.block_on(Arm::open(&y.ns, "/mimic/arm", REMOTE, opts())).expect("open the arm");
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
    match rt.block_on(Arm::open(&y.ns, "/mimic/arm", REMOTE, opts())) {
        Err(ArmError::Port { port, source }) => {
            assert_eq!(port, format!("{REMOTE}/rpc:i"));
            assert!(source.to_string().contains("not registered"), "{source}");
        }
        Err(e) => panic!("unexpected error: {e}"),
        Ok(_) => panic!("opened an arm that is not there"),
    }
}
