//! A YARP network across two hosts, as in a lab: two network namespaces joined
//! by a veth pair (made by this test, deleted after it), `mimic yarp server` on
//! one, real YARP programs on both. The name server hands out each port at the
//! address its program reached it from, so that the other host can reach it.

mod support;

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use support::{lines, take_lines};

/// Two namespaces `a` and `b`, at 10.77.N.1 and 10.77.N.2.
struct Hosts {
    a: String,
    b: String,
    net: u8,
    children: Vec<Child>,
}

fn ip(args: &[&str]) {
    let out = Command::new("ip").args(args).output().expect("run ip (iproute2)");
    assert!(out.status.success(), "ip {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

impl Hosts {
    fn new() -> Hosts {
        let pid = std::process::id();
        let net = (pid % 200) as u8 + 20;
        let h = Hosts { a: format!("mimic-a-{pid}"), b: format!("mimic-b-{pid}"), net, children: Vec::new() };
        let (va, vb) = (format!("ma{}", pid % 100_000), format!("mb{}", pid % 100_000));
        ip(&["netns", "add", &h.a]);
        ip(&["netns", "add", &h.b]);
        ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb]);
        ip(&["link", "set", &va, "netns", &h.a]);
        ip(&["link", "set", &vb, "netns", &h.b]);
        for (ns, dev, host) in [(&h.a, &va, 1), (&h.b, &vb, 2)] {
            ip(&["-n", ns, "addr", "add", &format!("10.77.{net}.{host}/24"), "dev", dev]);
            ip(&["-n", ns, "link", "set", dev, "up"]);
            ip(&["-n", ns, "link", "set", "lo", "up"]);
        }
        h
    }

    fn addr(&self, host: u8) -> String {
        format!("10.77.{}.{host}", self.net)
    }

    /// `program` on host `ns` with YARP's environment and `conf` as its configuration.
    fn command(&self, ns: &str, conf: &std::path::Path, program: &str, args: &[&str]) -> Command {
        let prefix = std::path::PathBuf::from(std::env::var_os("MIMIC_YARP_PREFIX").expect("run with .ci/test: MIMIC_YARP_PREFIX"));
        let exe = if program == "mimic" { env!("CARGO_BIN_EXE_mimic").into() } else { prefix.join("bin").join(program) };
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns]).arg(exe).args(args);
        c.env("LD_LIBRARY_PATH", prefix.join("lib")).env("YARP_DATA_DIRS", prefix.join("share/yarp")).env("YARP_CONFIG_HOME", conf);
        c.env_remove("YARP_NAMESPACE").env("MIMIC_LOG", "warn");
        c
    }

    fn spawn(&mut self, mut c: Command) -> &mut Child {
        self.children.push(c.stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::null()).spawn().expect("spawn"));
        self.children.last_mut().expect("just pushed")
    }

    fn run(&self, mut c: Command, input: &str) -> String {
        let mut child = c.stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("spawn");
        std::io::Write::write_all(&mut child.stdin.take().expect("stdin"), input.as_bytes()).expect("stdin");
        String::from_utf8_lossy(&support::wait_output(child, Duration::from_secs(20))).into_owned()
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for c in self.children.iter_mut().rev() {
            let _ = c.kill();
            let _ = c.wait();
        }
        let _ = Command::new("ip").args(["netns", "del", &self.a]).status();
        let _ = Command::new("ip").args(["netns", "del", &self.b]).status();
    }
}

#[test]
fn ports_on_two_hosts_find_and_reach_each_other_through_mimics_name_server() {
    let mut h = Hosts::new();
    let conf = tempfile::tempdir().expect("temp dir");
    let server_ip = h.addr(1);
    let a = h.a.clone();
    let b = h.b.clone();
    h.spawn(h.command(&a, conf.path(), "mimic", &["yarp", "server", "--ip", &server_ip, "--socket", "10000", "--write"]));
    // both hosts read the same yarp.conf, which names host a's address
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while !conf.path().join("yarp.conf").exists() && std::time::Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(std::fs::read_to_string(conf.path().join("yarp.conf")).expect("yarp.conf"), format!("{server_ip} 10000 yarp\n"));
    let reader = h.spawn(h.command(&b, conf.path(), "yarp", &["read", "/far"]));
    let got = lines(reader.stdout.take().expect("stdout"));
    let mut query = String::new();
    while !query.contains("registration name /far") && std::time::Instant::now() < deadline {
        query = h.run(h.command(&a, conf.path(), "mimic", &["yarp", "name", "query", "/far"]), "");
        std::thread::sleep(Duration::from_millis(100));
    }
    let far = h.addr(2);
    assert!(query.starts_with(&format!("registration name /far ip {far} port ")), "the port on host b is at b's address: {query}");
    // a writer on host a reaches the reader on host b
    h.run(h.command(&a, conf.path(), "yarp", &["write", "/near", "/far"]), "across 1 2\n");
    assert_eq!(take_lines(&got, 1), ["across 1 2"]);
}
