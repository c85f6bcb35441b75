//! `mimic yarp server` in place of yarpserver, with only real YARP programs and
//! mimic's own ports around it: every name registered, found, listed, connected,
//! unregistered, and reused after a SIGKILL.

mod support;

use std::io::Write;
use std::time::{Duration, Instant};

use mimic_protocol::port::{Port, PortOptions};
use support::{lines, take_lines, Kill, Yarp};

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime")
}

fn opts() -> PortOptions {
    PortOptions { ip: Some([127, 0, 0, 1].into()), ..PortOptions::default() }
}

/// Waits up to 20 s for `name` to leave the registry.
fn wait_gone(y: &Yarp, name: &str) -> bool {
    let rt = runtime();
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline {
        if rt.block_on(y.ns.query(name)).is_err() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    false
}

#[test]
fn real_yarp_programs_work_with_mimics_name_server_alone() {
    let mut y = Yarp::start_mimic();
    // yarp write -> yarp read
    let reader = y.spawn("yarp", &["read", "/yr"]);
    let got = lines(reader.stdout.take().expect("stdout"));
    y.wait_for("/yr");
    let out = y.run("yarp", &["write", "/yw", "/yr"], "hello 1 2.5\n\"two words\" (a b)\n");
    let _ = out;
    assert_eq!(take_lines(&got, 2), ["hello 1 2.5", "\"two words\" (a b)"]);
    // yarp name list / query
    let list = y.run("yarp", &["name", "list"], "");
    assert!(list.contains("registration name /root ip 127.0.0.1") && list.contains("registration name /yr ip 127.0.0.1"), "{list}");
    let query = y.run("yarp", &["name", "query", "/yr"], "");
    assert!(query.contains("registration name /yr ip 127.0.0.1 port "), "{query}");
    let help = y.run("yarp", &["name", "help"], "");
    assert!(help.contains("\n  (if you want a field set automatically, write '...')"), "{help}");
    // yarp check asks /root for its version in a port's admin message first
    let check = y.run("yarp", &["check"], "");
    assert!(check.contains("*** YARP seems okay!") && !check.contains("NO NAME SERVER"), "{check}");
    // yarp connect / disconnect between a writer and the reader
    let writer = y.spawn("yarp", &["write", "/yw2"]);
    let mut stdin = writer.stdin.take().expect("stdin");
    y.wait_for("/yw2");
    let c = y.run("yarp", &["connect", "/yw2", "/yr"], "");
    assert!(c.contains("Added connection from /yw2 to tcp://yr"), "{c}");
    stdin.write_all(b"after connect\n").expect("write");
    stdin.flush().expect("flush");
    assert_eq!(take_lines(&got, 1), ["after connect"]);
    let d = y.run("yarp", &["disconnect", "/yw2", "/yr"], "");
    assert!(d.contains("Removed connection from /yw2 to /yr"), "{d}");
    drop(stdin);
    // yarp rpc to a mimic port registered with the same server
    let rt = runtime();
    let (port, inbox) = rt.block_on(Port::open("/mimic/rpc", y.ns.clone(), opts())).expect("open a mimic port");
    rt.spawn(support::answer_ok(inbox));
    let rpc = y.run("yarp", &["rpc", "/mimic/rpc"], "status 3\n");
    assert!(rpc.contains("Response: [ok] status 3"), "{rpc}");
    rt.block_on(port.close()).expect("close");
    assert!(wait_gone(&y, "/mimic/rpc"), "a closed mimic port unregisters");
    // yarp ping of a real port
    let ping = y.run("yarp", &["ping", "/yr"], "");
    assert!(ping.contains("This is \"/yr\" at \"tcp://127.0.0.1:"), "{ping}");
    // programs that close by resetting the connection after their reply are no bad peers
    let log = y.server_log();
    assert!(!log.contains("dropped"), "{log}");
}

#[test]
fn yarpdev_images_reach_mimic_yarp_read_through_mimics_name_server() {
    let mut y = Yarp::start_mimic();
    y.spawn("yarpdev", &["--device", "grabberDual", "--subdevice", "fakeFrameGrabber", "--width", "64", "--height", "48", "--name", "/grabber"]);
    y.wait_for("/grabber");
    let ns = y.ns.addr.to_string();
    let reader = std::process::Command::new(env!("CARGO_BIN_EXE_mimic"))
        .args(["yarp", "--name-server", &ns, "read", "/m/read", "/grabber"])
        .env("MIMIC_LOG", "warn")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("mimic yarp read");
    let mut reader = Kill(reader);
    let got = lines(reader.0.stdout.take().expect("stdout"));
    let [said, image] = <[String; 2]>::try_from(take_lines(&got, 2)).expect("two lines");
    assert_eq!(said, "Success: Added connection from /grabber to /m/read");
    assert!(image.starts_with("[mat] [rgb] (3 9216 8 64 48) {"), "{}", &image[..image.len().min(80)]);
}

/// mimic's name server with `yarp read` on `living` and on `killed`, the second
/// killed with SIGKILL: its name left behind.
fn one_living_one_killed(living: &str, killed: &str) -> Yarp {
    let mut y = Yarp::start_mimic();
    for name in [living, killed] {
        drop(y.spawn("yarp", &["read", name]).stdout.take());
        y.wait_for(name);
    }
    y.stop_last();
    y
}

#[test]
fn yarp_clean_removes_the_name_a_killed_program_left_and_keeps_the_living() {
    let y = one_living_one_killed("/alive", "/stale");
    let clean = y.run("yarp", &["clean", "--timeout", "2"], "");
    // the list comes as a Bottle over a text port connection to /root
    assert!(clean.contains("got 4 ports"), "{clean}");
    assert!(clean.contains("* No response, removing port /stale"), "{clean}");
    assert!(!clean.contains("removing port /alive"), "{clean}");
    assert!(clean.contains("Name server says: garbage collection done."), "{clean}");
    let list = y.run("yarp", &["name", "list"], "");
    assert!(list.contains("registration name /alive ") && !list.contains("/stale"), "{list}");
}

#[test]
fn a_name_whose_program_was_killed_is_forgotten_when_asked_for_not_handed_out() {
    let y = one_living_one_killed("/alive", "/gone");
    let rt = runtime();
    let (port, _inbox) = rt.block_on(Port::open("/m/closing", y.ns.clone(), opts())).expect("open a mimic port");
    // names younger than this are handed out untried (a program registers, then listens)
    std::thread::sleep(mimic_protocol::name_server::PROBE_AFTER + Duration::from_millis(200));
    // a port that closes is still there when it asks whether the name is still its own
    rt.block_on(port.close()).expect("close");
    let gone = y.run("yarp", &["name", "query", "/gone"], "");
    assert!(!gone.contains("registration name /gone"), "{gone}");
    let alive = y.run("yarp", &["name", "query", "/alive"], "");
    assert!(alive.contains("registration name /alive ip 127.0.0.1 port "), "{alive}");
    let list = y.run("yarp", &["name", "list"], "");
    assert!(list.contains("/alive") && !list.contains("/gone"), "{list}");
    let log = y.server_log();
    assert!(log.contains("forgot /gone at tcp://127.0.0.1:") && !log.contains("forgot /alive"), "{log}");
    assert!(log.contains("unregistered /m/closing") && !log.contains("forgot /m/closing"), "{log}");
}

#[test]
fn a_name_whose_port_number_another_program_holds_now_is_forgotten_when_asked_for() {
    let mut y = Yarp::start_mimic();
    drop(y.spawn("yarp", &["read", "/new"]).stdout.take());
    y.wait_for("/new");
    let rt = runtime();
    let new = rt.block_on(y.ns.query("/new")).expect("query");
    // what a killed program leaves once its port number has gone to another program
    let old = y.run("yarp", &["name", "register", "/old", "tcp", "127.0.0.1", &new.port.to_string()], "");
    assert!(old.contains(&format!("registration name /old ip 127.0.0.1 port {} type tcp", new.port)), "{old}");
    std::thread::sleep(mimic_protocol::name_server::PROBE_AFTER + Duration::from_millis(200));
    let old = y.run("yarp", &["name", "query", "/old"], "");
    assert!(!old.contains("registration name /old"), "{old}");
    let list = y.run("yarp", &["name", "list"], "");
    assert!(list.contains("registration name /new ") && !list.contains("/old"), "{list}");
    let log = y.server_log();
    assert!(log.contains(&format!("forgot /old at tcp://127.0.0.1:{}: /new answers there", new.port)), "{log}");
}

#[test]
fn a_name_left_by_a_killed_program_is_reused() {
    let mut y = Yarp::start_mimic();
    let reader = y.spawn("yarp", &["read", "/phoenix"]);
    drop(reader.stdout.take());
    y.wait_for("/phoenix");
    // SIGKILL: no unregister, the entry stays behind (a list hands out no name, so tries none)
    y.stop_last();
    let rt = runtime();
    assert!(rt.block_on(y.ns.list()).expect("list").iter().any(|c| c.name == "/phoenix"), "the dead program's entry is still there");
    let again = y.spawn("yarp", &["read", "/phoenix"]);
    let got = lines(again.stdout.take().expect("stdout"));
    y.wait_for("/phoenix");
    y.run("yarp", &["write", "/w", "/phoenix"], "risen\n");
    assert_eq!(take_lines(&got, 1), ["risen"]);
}
