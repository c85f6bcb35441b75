//! Hostile peers against a real port on loopback: every malformed, truncated,
//! oversized, non-ASCII or deeply nested input drops its peer (counted), panics
//! nothing, and leaves the port serving everyone else.

mod support;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use bytes::{BufMut, Bytes, BytesMut};
use mimic_protocol::bottle::{tag, Bottle, Limits, Value};
use mimic_protocol::codec::{Command, Hello, Message, MessageCodec};
use mimic_protocol::name_server::WRITE_LIMIT;
use mimic_protocol::port::{Answer, Incoming, Port, PortOptions, RpcClient, STALL};
use mimic_protocol::wire::{yarp_number, Carrier, INDEX_MARK};
use mimic_protocol::WireError;
use tokio::sync::mpsc::Receiver;
use tokio_util::codec::Encoder;

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime")
}

fn opts() -> PortOptions {
    PortOptions { ip: Some([127, 0, 0, 1].into()), ..PortOptions::default() }
}

fn hello(carrier: Carrier, sender: &str) -> Vec<u8> {
    let mut b = BytesMut::new();
    Hello { carrier, sender: sender.into() }.encode(&mut b);
    b.to_vec()
}

fn message(command: Command, payload: &[u8]) -> Vec<u8> {
    let mut b = BytesMut::new();
    MessageCodec::default().encode(Message { command, payload: Bytes::copy_from_slice(payload) }, &mut b).expect("encode");
    b.to_vec()
}

fn data(payload: &[u8]) -> Vec<u8> {
    message(Command::Data { reply: false, envelope: None }, payload)
}

/// An index claiming one block of `len` bytes, and nothing after it.
fn claim(len: i32) -> Vec<u8> {
    let mut b = INDEX_MARK.to_vec();
    b.extend_from_slice(&[1, 1, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff]);
    b.extend_from_slice(&len.to_le_bytes());
    b.extend_from_slice(&0i32.to_le_bytes());
    b
}

/// Sends `bytes`, then reads until the port closes the connection; false when it
/// keeps the connection open for `wait`.
fn dropped_after(addr: SocketAddr, bytes: &[u8], wait: Duration) -> bool {
    let mut s = TcpStream::connect(addr).expect("connect");
    let _ = s.write_all(bytes);
    closed_within(&mut s, wait)
}

/// Waits up to 10 s for `cond`.
fn wait_until(cond: impl Fn() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while !cond() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn recv(rt: &tokio::runtime::Runtime, inbox: &mut Receiver<Incoming>) -> Incoming {
    rt.block_on(async { tokio::time::timeout(Duration::from_secs(10), inbox.recv()).await }).expect("a message within 10 s").expect("inbox open")
}

#[test]
fn hostile_inputs_drop_their_peer_and_the_port_serves_on() {
    let rt = runtime();
    let ns = support::name_server();
    let (port, mut inbox) = rt.block_on(Port::open("/victim", ns.clone(), opts())).expect("open");
    let addr = port.addr();
    let tcp = |rest: &[u8]| [hello(Carrier::Tcp, "/evil"), rest.to_vec()].concat();
    let deep = {
        let mut v = Value::List(vec![]);
        for _ in 0..100 {
            v = Value::List(vec![v]);
        }
        Bottle(vec![v]).to_bytes()
    };
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("an HTTP request", b"GET / HTTP/1.1\r\nHost: x\r\n\r\n".to_vec()),
        ("a carrier number at i32::MIN", yarp_number(i32::MIN).to_vec()),
        ("a carrier number at i32::MAX", yarp_number(i32::MAX).to_vec()),
        ("a negative sender name length", [&Carrier::Tcp.header()[..], &(-5i32).to_le_bytes()].concat()),
        ("a sender name of 2^30 bytes", [&Carrier::Tcp.header()[..], &(1i32 << 30).to_le_bytes()].concat()),
        ("a non-UTF-8 sender name", [&Carrier::Tcp.header()[..], &4i32.to_le_bytes(), b"/\xff\xfe\0"].concat()),
        ("a text sender name of 2,000 bytes", [b"CONNECT ".to_vec(), vec![b'x'; 2000]].concat()),
        ("a wrong index mark", tcp(&yarp_number(11))),
        ("a negative block length", tcp(&claim(-1))),
        ("a message over the 64 MiB cap", tcp(&claim(i32::MAX))),
        ("a port command that is not one", tcp(&[&claim(8)[..], b"\0\0\0\0XXXX"].concat())),
        ("a port command string longer than its block", tcp(&[&claim(8)[..], &[100, 0, 0, 0, b'~', 0, 0, 1]].concat())),
        ("a non-UTF-8 port command string", tcp(&[&claim(11)[..], &[3, 0, 0, 0, b'~', 0, 0, 1, b'd', 0xff, 0]].concat())),
        ("an admin message with an unknown tag", tcp(&message(Command::Admin, &[0, 1, 0, 0, 1, 0, 0, 0, 99, 0, 0, 0]))),
        ("an admin message nested 100 deep", tcp(&message(Command::Admin, &deep))),
        ("an admin message with a negative string length", tcp(&message(Command::Admin, &[0, 1, 0, 0, 1, 0, 0, 0, 4, 0, 0, 0, 0xff, 0xff, 0xff, 0xff]))),
        ("an admin list claiming 2^31-1 items", tcp(&message(Command::Admin, &[0, 1, 0, 0, 0xff, 0xff, 0xff, 0x7f]))),
        ("a text line that is not UTF-8", [hello(Carrier::Text, "/evil"), b"d\r\n\xff\xfe\r\n".to_vec()].concat()),
        (
            "text data that nests 100 deep",
            [hello(Carrier::Text, "/evil"), b"d\r\n".to_vec(), "(".repeat(100).into_bytes(), ")".repeat(100).into_bytes(), b"\r\n".to_vec()].concat(),
        ),
    ];
    for (what, bytes) in &cases {
        assert!(dropped_after(addr, bytes, Duration::from_secs(10)), "the port kept a peer that sent {what}");
    }
    let bad = || port.stats().bad_peers.load(Ordering::Relaxed);
    wait_until(|| bad() == cases.len() as u64);
    assert_eq!(bad(), cases.len() as u64, "every one is counted: {}", port.stats().summary());
    // A message cut off mid-block by a peer that then hangs up.
    let mut cut = TcpStream::connect(addr).expect("connect");
    cut.write_all(&tcp(&data(&Bottle(vec![Value::Int32(1)]).to_bytes())[..30])).expect("write");
    cut.shutdown(std::net::Shutdown::Write).expect("shutdown");
    wait_until(|| bad() > cases.len() as u64);
    assert_eq!(bad(), cases.len() as u64 + 1, "a truncated message is a bad peer");
    // Non-ASCII where a command letter is expected: harmless data, never a panic.
    let mut text = TcpStream::connect(addr).expect("connect");
    text.write_all(&[hello(Carrier::Text, "/tourist"), "dé\r\n1 \"ü\"\r\n".as_bytes().to_vec()].concat()).expect("write");
    let m = recv(&rt, &mut inbox);
    assert_eq!(m.bottle(&Limits::default()).expect("decode").0, vec![Value::Int32(1), Value::String("ü".into())]);
    // The same through a binary port command string "dé".
    let mut bin = TcpStream::connect(addr).expect("connect");
    let cmd = "dé".as_bytes();
    let payload = Bottle(vec![Value::Int32(2)]).to_bytes();
    let mut msg = INDEX_MARK.to_vec();
    msg.extend_from_slice(&[2, 1, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff]);
    msg.extend_from_slice(&(8 + cmd.len() as i32 + 1).to_le_bytes());
    msg.extend_from_slice(&(payload.len() as i32).to_le_bytes());
    msg.extend_from_slice(&0i32.to_le_bytes());
    msg.extend_from_slice(&(cmd.len() as i32 + 1).to_le_bytes());
    msg.extend_from_slice(&[b'~', 0, 0, 1]);
    msg.extend_from_slice(cmd);
    msg.push(0);
    msg.extend_from_slice(&payload);
    bin.write_all(&[hello(Carrier::FastTcp, "/tourist2"), msg].concat()).expect("write");
    // "dé" asks for a reply: answer it, and the writer reads the answer.
    let m = recv(&rt, &mut inbox);
    assert_eq!(m.bottle(&Limits::default()).expect("decode").0, vec![Value::Int32(2)]);
    drop(m);
    // A specialised list of 16 million int8 reaches the owner as bytes and is
    // refused when decoded, before the 512 MB of values it would take.
    let mut bomb = BytesMut::new();
    bomb.put_i32_le(tag::LIST | tag::INT8);
    bomb.put_i32_le(16_000_000);
    bomb.put_slice(&vec![7u8; 16_000_000]);
    let mut w = TcpStream::connect(addr).expect("connect");
    w.write_all(&[hello(Carrier::FastTcp, "/bomber"), data(&bomb)].concat()).expect("write");
    let m = recv(&rt, &mut inbox);
    assert!(matches!(m.bottle(&Limits::default()), Err(WireError::TooLong { what: "decoded bottle", .. })));
    // After all that, a well-behaved writer gets through, and nothing panicked.
    let mut good = rt.block_on(RpcClient::connect(&ns, "/good", "/victim")).expect("connect");
    rt.block_on(good.send_only(&Bottle(vec![Value::String("still here".into())]))).expect("send");
    let m = recv(&rt, &mut inbox);
    assert_eq!(m.bottle(&Limits::default()).expect("decode").0, vec![Value::String("still here".into())]);
    let stats = port.stats();
    assert_eq!(stats.panics.load(Ordering::Relaxed), 0);
    assert_eq!(bad(), cases.len() as u64 + 1, "{}", stats.summary());
    drop((text, bin, w));
}

/// Whether the other end has closed `s`, waiting up to `wait` for it.
fn closed_within(s: &mut TcpStream, wait: Duration) -> bool {
    s.set_read_timeout(Some(Duration::from_millis(50))).expect("timeout");
    let end = Instant::now() + wait;
    let mut sink = [0u8; 4096];
    while Instant::now() < end {
        match s.read(&mut sink) {
            Ok(0) => return true,
            Ok(_) => {}
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(_) => return true,
        }
    }
    false
}

#[test]
fn a_newcomer_past_the_limit_takes_the_place_of_the_peer_silent_longest() {
    let rt = runtime();
    let ns = support::name_server();
    let (port, mut inbox) = rt.block_on(Port::open("/crowded", ns, PortOptions { max_connections: 3, ..opts() })).expect("open");
    let mut peers: Vec<TcpStream> = (0..3)
        .map(|i| {
            let mut s = TcpStream::connect(port.addr()).expect("connect");
            s.write_all(&hello(Carrier::Tcp, &format!("/idle{i}"))).expect("hello");
            let mut reply = [0u8; 8];
            s.read_exact(&mut reply).expect("hello reply");
            std::thread::sleep(Duration::from_millis(20));
            s
        })
        .collect();
    // the first speaks: the second is now the one silent longest
    peers[0].write_all(&data(&Bottle(vec![Value::Int32(1)]).to_bytes())).expect("send");
    recv(&rt, &mut inbox);
    let mut late = TcpStream::connect(port.addr()).expect("connect");
    late.set_read_timeout(Some(Duration::from_secs(5))).expect("timeout");
    late.write_all(&hello(Carrier::Tcp, "/late")).expect("hello");
    let mut reply = [0u8; 8];
    late.read_exact(&mut reply).expect("the newcomer is answered");
    assert!(closed_within(&mut peers[1], Duration::from_secs(5)), "the peer silent longest made room");
    assert!(!closed_within(&mut peers[0], Duration::from_millis(300)), "the one that spoke stays");
    assert!(!closed_within(&mut peers[2], Duration::from_millis(300)));
    assert_eq!(port.stats().crowded_out.load(Ordering::Relaxed), 1, "{}", port.stats().summary());
    late.write_all(&data(&Bottle(vec![Value::Int32(2)]).to_bytes())).expect("send");
    assert_eq!(recv(&rt, &mut inbox).bottle(&Limits::default()).expect("decode").0, vec![Value::Int32(2)]);
}

#[test]
fn a_crowd_of_silent_peers_does_not_lock_an_rpc_client_out() {
    let rt = runtime();
    let ns = support::name_server();
    let (port, mut inbox) = rt.block_on(Port::open("/rpc", ns.clone(), opts())).expect("open");
    rt.spawn(async move {
        while let Some(m) = inbox.recv().await {
            if let Some(reply) = m.reply {
                let _ = reply.send(Answer::from(&Bottle(vec![Value::String("stopped".into())])));
            }
        }
    });
    // three times the default limit, each connected and silent, holding its place for the 10 s a header may take
    let silent: Vec<TcpStream> = (0..3 * PortOptions::default().max_connections).map(|_| TcpStream::connect(port.addr()).expect("connect")).collect();
    let stop = rt.block_on(async {
        let mut c = RpcClient::connect(&ns, "/stopper", "/rpc").await?;
        tokio::time::timeout(Duration::from_secs(5), c.call(&Bottle(vec![Value::String("stop".into())])))
            .await
            .map_err(|_| mimic_protocol::port::PortError::Refused("no answer in 5 s".into()))?
    });
    assert_eq!(stop.expect("stop is answered").0, vec![Value::String("stopped".into())]);
    assert!(port.stats().crowded_out.load(Ordering::Relaxed) >= (silent.len() - PortOptions::default().max_connections) as u64, "{}", port.stats().summary());
}

#[test]
fn a_peer_that_would_pass_the_buffer_budget_is_dropped_and_counted() {
    let rt = runtime();
    let ns = support::name_server();
    let (port, mut inbox) = rt.block_on(Port::open("/budget", ns.clone(), PortOptions { max_buffered: 1 << 20, ..opts() })).expect("open");
    // claims 8 MiB (under the message cap) and sends 2 MiB of it
    let mut s = TcpStream::connect(port.addr()).expect("connect");
    let _ = s.write_all(&[hello(Carrier::FastTcp, "/hog"), claim(8 << 20), vec![0u8; 2 << 20]].concat());
    wait_until(|| port.stats().over_budget.load(Ordering::Relaxed) > 0);
    assert_eq!(port.stats().over_budget.load(Ordering::Relaxed), 1, "{}", port.stats().summary());
    // what it held is given back: a small message still gets through
    let mut good = rt.block_on(RpcClient::connect(&ns, "/good", "/budget")).expect("connect");
    rt.block_on(good.send_only(&Bottle(vec![Value::Int32(5)]))).expect("send");
    assert_eq!(recv(&rt, &mut inbox).bottle(&Limits::default()).expect("decode").0, vec![Value::Int32(5)]);
}

#[test]
fn peers_that_stall_mid_message_are_closed_and_give_their_budget_back() {
    let rt = runtime();
    let ns = support::name_server();
    let (port, mut inbox) = rt.block_on(Port::open("/stalled", ns.clone(), PortOptions { max_buffered: 6 << 20, ..opts() })).expect("open");
    // two peers each begin a 2 MiB message, send 1.5 MiB of it and go quiet, under the budget
    let t = Instant::now();
    let mut quiet: Vec<TcpStream> = (0..2)
        .map(|i| {
            let mut s = TcpStream::connect(port.addr()).expect("connect");
            s.write_all(&[hello(Carrier::FastTcp, &format!("/quiet{i}")), claim(2 << 20), vec![0u8; 3 << 19]].concat()).expect("write");
            s
        })
        .collect();
    wait_until(|| port.inputs().len() == 2);
    assert_eq!(port.inputs().len(), 2, "{}", port.stats().summary());
    // meanwhile a writer's 3 MiB does not fit beside them
    let big = Bottle(vec![Value::String("x".repeat(3 << 20))]);
    let mut good = rt.block_on(RpcClient::connect(&ns, "/good", "/stalled")).expect("connect");
    let _ = rt.block_on(good.send_only(&big));
    wait_until(|| port.stats().over_budget.load(Ordering::Relaxed) == 1);
    assert_eq!(port.stats().over_budget.load(Ordering::Relaxed), 1, "{}", port.stats().summary());
    // once they have been quiet for STALL, the port closes them
    for s in &mut quiet {
        s.set_read_timeout(Some(STALL + Duration::from_secs(10))).expect("timeout");
        let mut b = [0u8; 64];
        let closed = loop {
            match s.read(&mut b) {
                Ok(0) | Err(_) => break t.elapsed(),
                Ok(_) => {}
            }
        };
        assert!(closed >= STALL && closed < STALL + Duration::from_secs(10), "closed after {closed:?}");
    }
    // and the writer's message fits again
    let mut good = rt.block_on(RpcClient::connect(&ns, "/good", "/stalled")).expect("connect");
    rt.block_on(good.send_only(&big)).expect("send");
    assert_eq!(recv(&rt, &mut inbox).bottle(&Limits::default()).expect("decode"), big);
}

#[test]
fn inputs_are_listed_only_while_served_and_say_what_they_delivered() {
    let rt = runtime();
    let ns = support::name_server();
    let (port, mut inbox) = rt.block_on(Port::open("/listed", ns.clone(), opts())).expect("open");
    // peers that vanish (a reset) right after their hello leave no input behind
    for _ in 0..20 {
        let s = TcpStream::connect(port.addr()).expect("connect");
        (&s).write_all(&hello(Carrier::Tcp, "/ghost")).expect("hello");
        let s = socket2::Socket::from(s);
        s.set_linger(Some(Duration::ZERO)).expect("linger");
        drop(s);
    }
    let mut w = rt.block_on(RpcClient::connect(&ns, "/writer", "/listed")).expect("connect");
    for i in 0..3 {
        rt.block_on(w.send_only(&Bottle(vec![Value::Int32(i)]))).expect("send");
        recv(&rt, &mut inbox);
    }
    wait_until(|| port.inputs() == ["/writer"]);
    assert_eq!(port.inputs(), ["/writer"]);
    let mut admin = rt.block_on(RpcClient::connect(&ns, "/admin", "/listed")).expect("connect");
    let detail = rt.block_on(admin.admin(&mimic_protocol::text::from_text("[list] [in] /writer").expect("parse"))).expect("list in");
    let text = mimic_protocol::text::to_text(&detail);
    assert!(text.starts_with("(from \"/writer\") (to \"/listed\") (carrier tcp)"), "{text}");
    assert!(text.contains("(messages 3)") && text.contains("(dropped 0)"), "{text}");
}

/// A server on loopback that answers every connection with `reply` (after
/// reading what the client sends first), then closes.
fn liar(reply: Vec<u8>, hello_reply: bool) -> SocketAddr {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("addr");
    std::thread::spawn(move || {
        for mut s in listener.incoming().flatten() {
            let mut first = [0u8; 512];
            let _ = s.set_read_timeout(Some(Duration::from_millis(200)));
            let _ = s.read(&mut first);
            if hello_reply {
                let _ = s.write_all(&yarp_number(1));
                let _ = s.read(&mut first);
            }
            let _ = s.write_all(&reply);
        }
    });
    addr
}

#[test]
fn a_lying_name_server_is_an_error_never_a_panic() {
    let rt = runtime();
    // (what the server says, whether registering must fail: a host the client
    // cannot parse is the server's to record, and a query hands out no address for it)
    let replies: Vec<(&str, Vec<u8>, bool)> = vec![
        ("nothing", vec![], true),
        ("a line that is not UTF-8", b"registration name /x ip \xff\xfe port 1 type tcp\n*** end of message\n".to_vec(), true),
        ("a reply without its end", b"registration name /x ip 127.0.0.1 port 1 type tcp\n".to_vec(), true),
        ("a port number that is not one", b"registration name /x ip 127.0.0.1 port 99999999 type tcp\n*** end of message\n".to_vec(), true),
        ("an address that is not one", b"registration name /x ip n\xc3\xb6where port 5 type tcp\n*** end of message\n".to_vec(), false),
        ("a 4 MiB line", [vec![b'a'; 4 << 20], b"\n".to_vec()].concat(), true),
    ];
    for (what, reply, register_fails) in replies {
        let ns = mimic_protocol::name::NameServer::at(liar(reply, false));
        let got = rt.block_on(async { (ns.query("/x").await, ns.register("/x", "tcp", "127.0.0.1", 1).await.map(|_| ())) });
        assert!(got.0.is_err() || got.0.as_ref().is_ok_and(|c| c.socket_addr().is_none()), "{what}: query gave {:?}", got.0);
        assert_eq!(got.1.is_err(), register_fails, "{what}: register gave {:?}", got.1);
    }
}

#[test]
fn a_lying_rpc_server_is_an_error_never_a_panic() {
    let rt = runtime();
    let ns = support::name_server();
    let mut bomb = BytesMut::new();
    bomb.put_i32_le(tag::LIST | tag::INT8);
    bomb.put_i32_le(4_000_000);
    bomb.put_slice(&vec![1u8; 4_000_000]);
    let replies: Vec<(&str, Vec<u8>)> = vec![
        ("nothing", vec![]),
        ("an unknown tag", vec![0, 1, 0, 0, 1, 0, 0, 0, 99, 0, 0, 0]),
        ("a list of 2^31-1 items", vec![0, 1, 0, 0, 0xff, 0xff, 0xff, 0x7f]),
        ("a string that is not UTF-8", vec![0, 1, 0, 0, 1, 0, 0, 0, 4, 0, 0, 0, 2, 0, 0, 0, 0xc3, 0x28]),
        ("4 million int8", bomb.to_vec()),
        ("half a reply", vec![0, 1, 0, 0, 2, 0, 0, 0, 1, 0]),
    ];
    for (i, (what, reply)) in replies.into_iter().enumerate() {
        let name = format!("/liar{i}");
        let addr = liar(reply, true);
        rt.block_on(ns.register(&name, "tcp", "127.0.0.1", addr.port())).expect("register");
        let got = rt.block_on(async {
            let mut c = RpcClient::connect(&ns, "/asker", &name).await?;
            c.call(&Bottle(vec![Value::String("get".into())])).await
        });
        assert!(got.is_err(), "{what}: {got:?}");
    }
}

/// A server on loopback that answers the connection header (with `header`), then
/// reads what comes and never answers it.
fn silent(header: bool) -> SocketAddr {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("addr");
    std::thread::spawn(move || {
        for mut s in listener.incoming().flatten() {
            std::thread::spawn(move || {
                let mut buf = [0u8; 512];
                let _ = s.read(&mut buf);
                if header {
                    let _ = s.write_all(&yarp_number(1));
                }
                while s.read(&mut buf).is_ok_and(|n| n > 0) {}
            });
        }
    });
    addr
}

#[test]
fn a_silent_rpc_server_is_an_error_within_the_timeout_and_admin_messages_are_bounded_alone() {
    let rt = runtime();
    let ns = support::name_server();
    rt.block_on(ns.register("/silent", "tcp", "127.0.0.1", silent(true).port())).expect("register");
    let get = Bottle(vec![Value::String("get".into())]);
    rt.block_on(async {
        let mut c = RpcClient::connect(&ns, "/asker", "/silent").await.expect("connect");
        c.set_timeout(Some(Duration::from_millis(300)));
        let t = Instant::now();
        let e = c.call(&get).await.expect_err("no reply");
        assert!(e.to_string().contains("no reply within 0.3 s") && t.elapsed() < Duration::from_secs(3), "{e} after {:?}", t.elapsed());
        // a reply that comes late would answer the next call: the client refuses it
        let e = c.call(&get).await.expect_err("refused");
        assert!(e.to_string().contains("connect again"), "{e}");
        // with no bound set, an admin message (which the port answers itself) is bounded anyway
        let mut c = RpcClient::connect(&ns, "/asker", "/silent").await.expect("connect");
        let t = Instant::now();
        let e = c.admin(&get).await.expect_err("no admin reply");
        let took = t.elapsed();
        assert!(e.to_string().contains("no reply within 10.0 s") && took < Duration::from_secs(15), "{e} after {took:?}");
    });
}

#[test]
fn the_name_server_drops_hostile_peers_and_serves_on() {
    let rt = runtime();
    let server = rt.block_on(mimic_protocol::name_server::NameServerTask::start(SocketAddr::from(([127, 0, 0, 1], 0)))).expect("start");
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("a line that is not UTF-8", b"NAME_SERVER query /\xff\xfe\n".to_vec()),
        ("a line over 64 KiB", [b"NAME_SERVER query /".to_vec(), vec![b'x'; 70_000], b"\n".to_vec()].concat()),
        ("a YARP tcp connection header", [&Carrier::Tcp.header()[..], &3i32.to_le_bytes(), b"/x\0"].concat()),
        ("an HTTP request", b"GET / HTTP/1.1\r\n\r\n".to_vec()),
        ("data on a text port connection that is not UTF-8", b"CONNACK /x\r\nd\r\nquery /\xff\r\n".to_vec()),
        ("a line over 64 KiB on a text port connection", [b"CONNECT /x\r\nd\r\n".to_vec(), vec![b'x'; 70_000], b"\r\n".to_vec()].concat()),
    ];
    for (what, bytes) in &cases {
        assert!(dropped_after(server.addr, bytes, Duration::from_secs(10)), "the name server kept a peer that sent {what}");
    }
    wait_until(|| server.stats.bad_peers.load(Ordering::Relaxed) == cases.len() as u64);
    assert_eq!(server.stats.bad_peers.load(Ordering::Relaxed), cases.len() as u64);
    // non-ASCII names are names: registered and found again
    let ns = mimic_protocol::name::NameServer::at(server.addr);
    let c = rt.block_on(ns.register("/ünï", "tcp", "127.0.0.1", 4321)).expect("register");
    assert_eq!((c.name.as_str(), c.port), ("/ünï", 4321));
    assert_eq!(rt.block_on(ns.query("/ünï")).expect("query").port, 4321);
    assert_eq!(server.stats.panics.load(Ordering::Relaxed), 0);
}

#[test]
fn a_name_server_with_every_connection_open_makes_room_for_the_next() {
    let rt = runtime();
    let server = rt.block_on(mimic_protocol::name_server::NameServerTask::start(SocketAddr::from(([127, 0, 0, 1], 0)))).expect("start");
    let mut open: Vec<TcpStream> = (0..mimic_protocol::name_server::MAX_CONNECTIONS)
        .map(|_| {
            let mut s = TcpStream::connect(server.addr).expect("connect");
            s.write_all(b"NAME_SERVER query /x\n").expect("ask");
            let mut reply = [0u8; 64];
            let _ = s.read(&mut reply).expect("the answer");
            s
        })
        .collect();
    let ns = mimic_protocol::name::NameServer::at(server.addr);
    let room = rt.block_on(ns.list());
    assert!(room.is_ok(), "{room:?}");
    assert!(closed_within(&mut open[0], Duration::from_secs(5)), "the first, silent longest, made room");
    assert!(!closed_within(&mut open[1], Duration::from_millis(200)));
    assert_eq!(server.stats.crowded_out.load(Ordering::Relaxed), 1);
}

#[test]
fn a_name_server_peer_that_asks_and_never_reads_is_closed() {
    let rt = runtime();
    let server = rt.block_on(mimic_protocol::name_server::NameServerTask::start(SocketAddr::from(([127, 0, 0, 1], 0)))).expect("start");
    // 2,000 names of 900 bytes: a list is 1.9 MB
    let mut s = TcpStream::connect(server.addr).expect("connect");
    s.set_nodelay(true).expect("nodelay");
    let mut read = std::io::BufReader::new(s.try_clone().expect("clone"));
    for i in 0..2000 {
        writeln!(s, "NAME_SERVER register /{i:04}{} tcp 127.0.0.1 {}", "x".repeat(895), 10_000 + i).expect("register");
        let mut line = String::new();
        while !line.starts_with("*** end") {
            line.clear();
            std::io::BufRead::read_line(&mut read, &mut line).expect("reply");
        }
    }
    // twenty lists asked for, none read
    let mut hog = TcpStream::connect(server.addr).expect("connect");
    hog.write_all(&b"NAME_SERVER list\n".repeat(20)).expect("ask");
    let before = server.stats.bad_peers.load(Ordering::Relaxed);
    let t = Instant::now();
    while server.stats.bad_peers.load(Ordering::Relaxed) == before && t.elapsed() < WRITE_LIMIT + Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(server.stats.bad_peers.load(Ordering::Relaxed), before + 1, "the peer that reads nothing is dropped within {:?}", t.elapsed());
    assert!(t.elapsed() >= WRITE_LIMIT - Duration::from_secs(1), "dropped after {:?}", t.elapsed());
    drop(hog);
}

#[test]
fn a_name_server_peer_silent_for_a_minute_is_closed_and_one_that_speaks_is_not() {
    use mimic_protocol::name_server::IDLE;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    // tokio's clock paused: it jumps to the next timer whenever nothing is ready
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().start_paused(true).build().expect("runtime");
    rt.block_on(async {
        let server = mimic_protocol::name_server::NameServerTask::start(SocketAddr::from(([127, 0, 0, 1], 0))).await.expect("start");
        let mut silent = tokio::net::TcpStream::connect(server.addr).await.expect("connect");
        let mut talker = tokio::net::TcpStream::connect(server.addr).await.expect("connect");
        let start = tokio::time::Instant::now();
        let mut buf = vec![0u8; 4096];
        // a command every 59 s keeps a connection, three minutes long
        for _ in 0..3 {
            talker.write_all(b"NAME_SERVER query /x\n").await.expect("ask");
            let mut reply = Vec::new();
            while !String::from_utf8_lossy(&reply).contains("*** end of message") {
                let n = tokio::time::timeout(Duration::from_secs(5), talker.read(&mut buf)).await.expect("an answer").expect("read");
                assert!(n > 0, "the talker was closed after {:?}", start.elapsed());
                reply.extend_from_slice(&buf[..n]);
            }
            tokio::time::sleep(IDLE - Duration::from_secs(1)).await;
        }
        // the silent one was closed once its minute was up (its read returns at once now)
        let n = tokio::time::timeout(Duration::from_secs(1), silent.read(&mut buf)).await.expect("closed long ago").expect("read");
        assert_eq!(n, 0);
        // and not before: a new silent peer is open a second short of the minute
        let mut late = tokio::net::TcpStream::connect(server.addr).await.expect("connect");
        let t = tokio::time::Instant::now();
        assert!(tokio::time::timeout(IDLE - Duration::from_secs(1), late.read(&mut buf)).await.is_err(), "closed before the minute");
        let n = tokio::time::timeout(Duration::from_secs(5), late.read(&mut buf)).await.expect("closed at the minute").expect("read");
        assert!(n == 0 && t.elapsed() >= IDLE, "{n} bytes after {:?}", t.elapsed());
        // the talker, silent since its last command two minutes ago, is closed too
        let n = tokio::time::timeout(Duration::from_secs(1), talker.read(&mut buf)).await.expect("closed").expect("read");
        assert_eq!(n, 0);
        assert_eq!(server.stats.bad_peers.load(Ordering::Relaxed), 0, "silence is not counted as hostile");
    });
}

#[test]
fn a_name_server_that_never_answers_is_an_error_naming_it_within_the_timeout() {
    let rt = runtime();
    let addr = silent(false);
    let ns = mimic_protocol::name::NameServer::at(addr);
    let t = Instant::now();
    let e = rt.block_on(ns.query("/x")).expect_err("no answer");
    let took = t.elapsed();
    let limit = mimic_protocol::name::TIMEOUT;
    assert!(took >= limit - Duration::from_millis(100) && took < limit + Duration::from_secs(5), "{e} after {took:?}");
    assert!(e.to_string().contains(&addr.to_string()) && e.to_string().contains("no answer"), "{e}");
    // registering, which every port does as it opens, fails the same way
    let e = rt.block_on(ns.register("/x", "tcp", "127.0.0.1", 1)).expect_err("no answer");
    assert!(e.to_string().contains(&addr.to_string()), "{e}");
}

#[test]
fn a_latency_test_client_asking_past_the_message_cap_is_refused_and_the_next_test_runs() {
    use mimic_protocol::latency;
    let rt = runtime();
    let ns = support::name_server();
    let opts = PortOptions { max_message: 64 << 10, ..opts() };
    let most = latency::max_payload(&opts);
    rt.block_on(async {
        let mut stop = std::pin::pin!(std::future::pending::<()>());
        // the client keeps asking, as YARP's does; the test ends with the server's refusal
        let end = tokio::select! {
            end = serve(&ns, &opts, &mut stop) => end,
            got = latency::client(&ns, "tcp", 2, most + 1, Duration::ZERO, true) => panic!("a client asking for {} bytes got {got:?}", most + 1),
            _ = tokio::time::sleep(Duration::from_secs(30)) => panic!("no refusal within 30 s"),
        };
        let why = match end {
            latency::ServerEnd::Refused(why) => why,
            other => panic!("{other:?}"),
        };
        assert!(why.contains(&format!("payload of {} bytes", most + 1)) && why.contains(&most.to_string()), "{why}");
        // the next test, at the cap, runs on a fresh server port
        let (end, samples) = tokio::join!(serve(&ns, &opts, &mut stop), latency::client(&ns, "tcp", 3, most, Duration::ZERO, true));
        assert_eq!(end, latency::ServerEnd::Stopped);
        assert_eq!(samples.expect("samples").len(), 3);
    });
}

async fn serve<S: std::future::Future<Output = ()> + Unpin>(
    ns: &mimic_protocol::name::NameServer,
    opts: &PortOptions,
    stop: &mut S,
) -> mimic_protocol::latency::ServerEnd {
    mimic_protocol::latency::serve_one(ns, opts.clone(), Duration::ZERO, stop).await.expect("the server's port")
}
