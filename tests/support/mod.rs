//! A private YARP network for one test: a real `yarpserver` on its own port and
//! configuration folder, real YARP programs beside it, all killed at the end.
//!
//! The tests need YARP 3.5 (`.ci/yarp.sh` builds it; `.ci/test` sets
//! `MIMIC_YARP_PREFIX`) and a network namespace with only a loopback interface
//! (`.ci/test` makes one), so that YARP, which avoids loopback addresses when it
//! can, has nothing but 127.0.0.1 to use. Without either they fail, loudly.

#![allow(dead_code)]

pub mod alloc;
pub mod plan_scene;

use std::io::{BufRead, BufReader, Write};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::atomic::{AtomicU16, Ordering};
use std::time::{Duration, Instant};

use mimic_protocol::name::NameServer;

static NEXT: AtomicU16 = AtomicU16::new(0);

pub struct Yarp {
    pub prefix: PathBuf,
    pub config: tempfile::TempDir,
    pub ns: NameServer,
    children: Vec<Child>,
}

fn prefix() -> PathBuf {
    let p = std::env::var_os("MIMIC_YARP_PREFIX")
        .map(PathBuf::from)
        .unwrap_or_else(|| panic!("these tests talk to real YARP programs: run them with .ci/test, which builds YARP 3.5 and sets MIMIC_YARP_PREFIX"));
    assert!(p.join("bin/yarpserver").exists(), "no yarpserver under MIMIC_YARP_PREFIX={}", p.display());
    // /proc/self/net belongs to this process's network namespace (/sys/class/net may not).
    let dev = std::fs::read_to_string("/proc/self/net/dev").unwrap_or_default();
    let others: Vec<&str> = dev.lines().skip(2).filter_map(|l| l.split(':').next()).map(str::trim).filter(|n| *n != "lo").collect();
    assert!(others.is_empty(), "YARP tests must run in a loopback-only network namespace (.ci/test makes one); found {others:?}");
    p
}

impl Yarp {
    /// Starts a name server on a port of its own.
    ///
    /// Name servers start one at a time: each binds the shared multicast fallback
    /// socket as it starts, and one that loses that race exits ("could not create
    /// udp server"). One that exits anyway is started again, twice at most.
    pub fn start() -> Yarp {
        static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
        let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
        let prefix = prefix();
        let config = tempfile::tempdir().expect("temp dir");
        let port = 20000 + 500 * NEXT.fetch_add(1, Ordering::SeqCst);
        let mut y = Yarp { prefix, config, ns: NameServer::at(SocketAddr::from(([127, 0, 0, 1], port))), children: Vec::new() };
        let log_path = y.config.path().join("yarpserver.log");
        for attempt in 1..=3 {
            let log = std::fs::File::create(&log_path).expect("log file");
            let server = y
                .command("yarpserver")
                .args(["--write", "--socket", &port.to_string()])
                .stdout(log.try_clone().expect("log file"))
                .stderr(log)
                .spawn()
                .expect("start yarpserver");
            y.children.push(server);
            if y.wait(&["/root"]) {
                return y;
            }
            let log = std::fs::read_to_string(&log_path).unwrap_or_default();
            eprintln!("yarpserver on port {port} exited on start (attempt {attempt}):\n{log}");
            if let Some(mut c) = y.children.pop() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
        panic!("yarpserver on port {port} would not start; see its log above");
    }

    /// Starts `mimic yarp server --write` on a port of its own, in place of yarpserver.
    pub fn start_mimic() -> Yarp {
        let prefix = prefix();
        let config = tempfile::tempdir().expect("temp dir");
        // beside the yarpservers' ports, clear of them
        let port = 20250 + 500 * NEXT.fetch_add(1, Ordering::SeqCst);
        let mut y = Yarp { prefix, config, ns: NameServer::at(SocketAddr::from(([127, 0, 0, 1], port))), children: Vec::new() };
        let server = y.mimic_server();
        y.children.push(server);
        assert!(y.wait(&["/root"]), "mimic yarp server on port {port} did not come up");
        y
    }

    /// Kills the name server `start_mimic` started and starts a new one on its port:
    /// everything registered is forgotten.
    pub fn restart_mimic_server(&mut self) {
        let mut old = self.children.remove(0);
        let _ = old.kill();
        let _ = old.wait();
        let server = self.mimic_server();
        self.children.insert(0, server);
        assert!(self.wait(&["/root"]), "mimic yarp server did not come back");
    }

    fn mimic_server(&self) -> Child {
        let port = self.ns.addr.port();
        let log = std::fs::File::options().create(true).append(true).open(self.config.path().join("yarpserver.log")).expect("log file");
        Command::new(env!("CARGO_BIN_EXE_mimic"))
            .args(["yarp", "server", "--write", "--socket", &port.to_string()])
            .env("YARP_CONFIG_HOME", self.config.path())
            .env_remove("YARP_NAMESPACE")
            .stdout(log.try_clone().expect("log file"))
            .stderr(log)
            .spawn()
            .expect("start mimic yarp server")
    }

    /// A YARP program with this network's environment.
    pub fn command(&self, program: &str) -> Command {
        let mut c = Command::new(self.prefix.join("bin").join(program));
        c.env("LD_LIBRARY_PATH", self.prefix.join("lib"))
            .env("YARP_DATA_DIRS", self.prefix.join("share/yarp"))
            .env("YARP_CONFIG_HOME", self.config.path())
            .env_remove("YARP_NAMESPACE");
        c
    }

    /// Starts a YARP program that is killed with the network.
    pub fn spawn(&mut self, program: &str, args: &[&str]) -> &mut Child {
        let child = self.command(program).args(args).stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::null()).spawn();
        self.children.push(child.unwrap_or_else(|e| panic!("start {program}: {e}")));
        self.children.last_mut().expect("just pushed")
    }

    /// Runs a YARP program to its end and returns its standard output.
    pub fn run(&self, program: &str, args: &[&str], input: &str) -> String {
        let mut child = self.command(program).args(args).stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("start");
        child.stdin.take().expect("stdin").write_all(input.as_bytes()).expect("write stdin");
        let out = wait_output(child, Duration::from_secs(20));
        String::from_utf8_lossy(&out).into_owned()
    }

    /// Runs a YARP program with no input for at most `limit` and returns its standard output.
    pub fn run_for(&self, program: &str, args: &[&str], limit: Duration) -> String {
        let child = self.command(program).args(args).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::null()).spawn().expect("start");
        String::from_utf8_lossy(&wait_output(child, limit)).into_owned()
    }

    /// What the name server has written to its log so far.
    pub fn server_log(&self) -> String {
        std::fs::read_to_string(self.config.path().join("yarpserver.log")).unwrap_or_default()
    }

    /// Kills the program started last by [`Yarp::spawn`].
    pub fn stop_last(&mut self) {
        if self.children.len() > 1 {
            if let Some(mut c) = self.children.pop() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }

    /// Blocks until `name` is registered and its socket takes connections (YARP
    /// registers a name a moment before it listens).
    pub fn wait_for(&self, name: &str) {
        if !self.wait(&[name]) {
            let log = self.server_log();
            panic!("{name} never came up (yarpserver gone?); yarpserver said:\n{log}");
        }
    }

    /// True once every name in `names` is up; false if the name server exits or a
    /// minute passes first.
    fn wait(&self, names: &[&str]) -> bool {
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
        // Generous: on a loaded 2-core machine a dozen YARP programs start at once.
        let deadline = Instant::now() + Duration::from_secs(60);
        let up = |name: &str| {
            rt.block_on(self.ns.query(name))
                .ok()
                .and_then(|c| c.socket_addr())
                .is_some_and(|a| std::net::TcpStream::connect_timeout(&a, Duration::from_secs(1)).is_ok())
        };
        while Instant::now() < deadline && self.children.first().is_some_and(running) {
            if names.iter().all(|n| up(n)) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        false
    }
}

/// Whether a child is still running: a zombie (exited, not yet waited for) is not.
fn running(c: &Child) -> bool {
    let stat = std::fs::read_to_string(format!("/proc/{}/stat", c.id())).unwrap_or_default();
    // The state follows the parenthesised command name.
    stat.rsplit_once(')').is_some_and(|(_, rest)| !rest.trim_start().starts_with(['Z', 'X']))
}

impl Drop for Yarp {
    fn drop(&mut self) {
        for c in self.children.iter_mut().rev() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Waits for `child` to end (killing it after `limit`) and returns its standard output.
pub fn wait_output(mut child: Child, limit: Duration) -> Vec<u8> {
    let deadline = Instant::now() + limit;
    loop {
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut out = Vec::new();
    if let Some(mut s) = child.stdout.take() {
        let _ = std::io::Read::read_to_end(&mut s, &mut out);
    }
    out
}

/// Reads a child's output lines on a thread, so that a test can wait for them with a
/// deadline; YARP's own log lines (`[INFO] |component| ...`) are left out.
pub fn lines(stdout: ChildStdout) -> std::sync::mpsc::Receiver<String> {
    let (tx, rx) = std::sync::mpsc::channel();
    let log = |l: &str| ["[INFO] |", "[WARNING] |", "[ERROR] |", "[DEBUG] |"].iter().any(|p| l.starts_with(p));
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok).filter(|l| !log(l)) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// The next `n` lines, or a panic naming what did arrive.
pub fn take_lines(rx: &std::sync::mpsc::Receiver<String>, n: usize) -> Vec<String> {
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    while got.len() < n {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(l) => got.push(l),
            Err(_) => panic!("expected {n} lines, got {got:?}"),
        }
    }
    got
}

/// Answers every RPC message on `inbox` with `[ok]` and the message itself.
pub async fn answer_ok(mut inbox: tokio::sync::mpsc::Receiver<mimic_protocol::port::Incoming>) {
    use mimic_protocol::bottle::{vocab, Limits, Value};
    while let Some(m) = inbox.recv().await {
        let mut reply = m.bottle(&Limits::default()).unwrap_or_default();
        reply.0.insert(0, Value::Vocab(vocab("ok")));
        if let Some(r) = m.reply {
            let _ = r.send(mimic_protocol::port::Answer::from(&reply));
        }
    }
}

/// A child process killed when the test ends, also by a panic (a child left
/// running would hold the test's output open and hang `cargo test`).
pub struct Kill(pub Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A binary of the workspace's tools, built beside the mimic binary by
/// `cargo test --workspace`, quiet unless it fails.
pub fn beside_mimic(name: &str) -> Command {
    let exe = std::path::Path::new(env!("CARGO_BIN_EXE_mimic")).with_file_name(name);
    assert!(exe.exists(), "{} is missing: build the workspace (cargo test --workspace)", exe.display());
    let mut c = Command::new(exe);
    c.env("MIMIC_LOG", "warn").stdout(Stdio::null()).stderr(Stdio::null());
    c
}

/// `(key N)` of a reply, read as a `T`.
pub fn figure<T: std::str::FromStr>(reply: &str, key: &str) -> Option<T> {
    reply.split(&format!("({key} ")).nth(1).and_then(|r| r.split(')').next()).and_then(|v| v.trim().parse().ok())
}
