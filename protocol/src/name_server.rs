//! A name server on a socket, in place of `yarpserver`: YARP's text protocol, one
//! `NAME_SERVER <command>` line after another (what YARP 3 programs and mimic's
//! own ports send), each answered by [`Registry::handle`]; and the same commands
//! as data on a text port connection to `/root` (what `yarp clean` sends). A
//! name a `query` is about to hand out is tried first: one whose address
//! refuses connections (its program killed), or that shares its address with
//! another name and is not the port answering there, is forgotten, not handed out.
//!
//! A peer that sends something else, a line over 64 KiB or text that is not
//! UTF-8 is dropped and counted; a peer silent for a minute is closed; a panic
//! in a connection's task is caught. Port numbers it hands out on this host are
//! ones nothing listens on.

use std::net::{IpAddr, SocketAddr};
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use futures_util::{FutureExt, StreamExt};
use tokio::io::AsyncWriteExt;
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};
use tokio::net::{TcpListener, TcpStream};
use tokio_util::codec::{FramedRead, LinesCodec, LinesCodecError};

use crate::admin::{self, AdminRequest};
use crate::bottle::Bottle;
use crate::crowd::{Crowd, Seat};
use crate::port::{NOT_UNDERSTOOD, TEXT_HELP};
use crate::registry::{Probe, Registry};
use crate::wire::Carrier;

/// Longest command line.
pub const MAX_LINE: usize = 64 << 10;
/// Connections served at once; a newcomer past them takes the place of the one
/// silent longest (see [`crate::crowd`]).
pub const MAX_CONNECTIONS: usize = 256;
/// How long a connection may stay silent.
pub const IDLE: Duration = Duration::from_secs(60);
/// A name is tried before a `query` hands it out once it is this old: YARP
/// registers a name a moment before it listens on it.
pub const PROBE_AFTER: Duration = Duration::from_secs(3);
/// How long that try may take; a host that does not answer keeps its names.
pub const PROBE_TIMEOUT: Duration = Duration::from_millis(500);
/// How long a reply may take to be written: a peer that asks and never reads
/// would hold the reply's memory and a connection for good.
pub const WRITE_LIMIT: Duration = Duration::from_secs(10);

#[derive(Debug, Default)]
pub struct ServerStats {
    pub commands: AtomicU64,
    pub bad_peers: AtomicU64,
    /// Connections closed to make room for a newcomer, [`MAX_CONNECTIONS`] being served.
    pub crowded_out: AtomicU64,
    pub panics: AtomicU64,
}

/// A running name server.
pub struct NameServerTask {
    pub addr: SocketAddr,
    pub registry: Arc<Mutex<Registry>>,
    pub stats: Arc<ServerStats>,
    task: tokio::task::JoinHandle<()>,
}

impl NameServerTask {
    /// Listens on `addr` (port 0: any) and registers `/root` there.
    pub async fn start(addr: SocketAddr) -> std::io::Result<Self> {
        let listener = TcpListener::bind(addr).await?;
        let addr = listener.local_addr()?;
        let registry = Arc::new(Mutex::new(Registry::new(&addr.ip().to_string(), addr.port())));
        let stats = Arc::new(ServerStats::default());
        let task = tokio::spawn(accept_loop(listener, registry.clone(), stats.clone()));
        tracing::info!("name server listening on {addr}");
        Ok(NameServerTask { addr, registry, stats, task })
    }

    pub fn stop(self) {
        self.task.abort();
    }
}

impl Drop for NameServerTask {
    fn drop(&mut self) {
        self.task.abort();
    }
}

async fn accept_loop(listener: TcpListener, registry: Arc<Mutex<Registry>>, stats: Arc<ServerStats>) {
    let crowd = Crowd::new(MAX_CONNECTIONS);
    loop {
        let (stream, peer) = match listener.accept().await {
            Ok(c) => c,
            Err(e) => {
                tracing::warn!("name server: accept failed: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let Some((seated, made)) = crowd.seat(peer) else { continue };
        if let Some(m) = made {
            stats.crowded_out.fetch_add(1, Ordering::Relaxed);
            tracing::warn!(
                "name server: {MAX_CONNECTIONS} connections are open: closed the one from {}, silent for {:.1} s, to make room for {peer}",
                m.peer,
                m.silent.as_secs_f64()
            );
        }
        let (registry, stats) = (registry.clone(), stats.clone());
        tokio::spawn(async move {
            let seat = &seated.seat;
            let served = tokio::select! {
                served = AssertUnwindSafe(serve(stream, peer, seat, &registry, &stats)).catch_unwind() => served,
                _ = seat.asked_to_leave() => Ok(Ok(())),
            };
            match served {
                Ok(Ok(())) => {}
                Ok(Err(why)) => {
                    stats.bad_peers.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!("name server: dropped {peer}: {why}");
                }
                Err(_) => {
                    stats.panics.fetch_add(1, Ordering::Relaxed);
                    stats.bad_peers.fetch_add(1, Ordering::Relaxed);
                    tracing::error!("name server: the task serving {peer} panicked; the connection is closed");
                }
            }
        });
    }
}

async fn serve(stream: TcpStream, peer: SocketAddr, seat: &Seat, registry: &Mutex<Registry>, stats: &ServerStats) -> Result<(), String> {
    let (mut read, mut write) = stream.into_split();
    // The first 8 bytes are the carrier header, as on any YARP connection: the
    // name server's own is "NAME_SER", the start of "NAME_SERVER <command>"; a
    // text carrier is a port connection to /root, as `yarp clean` makes one.
    let mut head = [0u8; 8];
    match tokio::time::timeout(IDLE, tokio::io::AsyncReadExt::read_exact(&mut read, &mut head)).await {
        Ok(Ok(_)) => {}
        Ok(Err(_)) => return Ok(()),
        Err(_) => return silent(peer),
    }
    let port = match Carrier::from_header(&head) {
        Some(Carrier::NameSer) => None,
        Some(c @ (Carrier::Text | Carrier::TextAck)) => Some(c),
        _ => return Err(format!("connection header {head:02x?} is neither NAME_SER nor a text carrier's: only YARP's name server protocol is served here")),
    };
    let mut lines = Lines { lines: FramedRead::new(read, LinesCodec::new_with_max_length(MAX_LINE)), peer, seat };
    let remote = peer.ip().to_string();
    let ask = |line: String| answer(line, registry, stats, &remote);
    let Some(carrier) = port else {
        let mut first = true;
        while let Some(line) = lines.next().await? {
            let line = if std::mem::take(&mut first) { format!("NAME_SER{line}") } else { line };
            if line.trim().is_empty() {
                continue;
            }
            if !line.starts_with("NAME_SERVER") {
                let shown: String = line.chars().take(40).collect();
                return Err(format!("{shown:?} is not a name server command (NAME_SERVER ...)"));
            }
            reply(&mut write, &ask(line).await?).await?;
        }
        return Ok(());
    };
    // a port's text commands: `d` and a line of data for the name server, `D` the
    // same without a reply, `a` and an admin line
    let Some(sender) = lines.next().await? else { return Ok(()) };
    reply(&mut write, &format!("Welcome {sender}\r\n")).await?;
    while let Some(command) = lines.next().await? {
        let mut out = match command.chars().next() {
            Some(c @ ('d' | 'D' | 'a')) => {
                let Some(data) = lines.next().await? else { break };
                match c {
                    'd' => ask(data).await?,
                    'D' => ask(data).await.map(|_| String::new())?,
                    _ => answer_admin(&data),
                }
            }
            Some('q') => String::new(),
            Some('?') => TEXT_HELP.to_string(),
            _ => NOT_UNDERSTOOD.to_string(),
        };
        if carrier.acknowledges() {
            out.push_str("<ACK>\r\n");
        }
        reply(&mut write, &out).await?;
        if command.starts_with('q') {
            break;
        }
    }
    Ok(())
}

/// Answers one command; a name it is about to hand out is tried first, and one
/// whose address refuses connections, or is another port's now, is forgotten
/// rather than handed out.
async fn answer(line: String, registry: &Mutex<Registry>, stats: &ServerStats, remote: &str) -> Result<String, String> {
    stats.commands.fetch_add(1, Ordering::Relaxed);
    let poisoned = |_| "the registry is poisoned".to_string();
    let probe = registry.lock().map_err(poisoned)?.to_probe(&line, PROBE_AFTER);
    if let Some(p) = probe {
        let why = match try_address(&p).await {
            Found::Nothing => Some("nothing listens there (its program is gone)".to_string()),
            Found::Other(other) => Some(format!("{other} answers there (the port number has changed hands)")),
            Found::Unsure => None,
        };
        if let Some(why) = why {
            registry.lock().map_err(poisoned)?.forget_stale(&p, &why);
        }
    }
    Ok(registry.lock().map_err(poisoned)?.handle(&line, remote, port_free))
}

/// What trying a name's address found.
enum Found {
    /// Nothing listens there.
    Nothing,
    /// A port of another name answers there.
    Other(String),
    /// The port itself, or no clear answer: a host that does not answer within
    /// [`PROBE_TIMEOUT`], a host that is no address, a server that is no YARP port.
    Unsure,
}

/// Connects to a name's address, and when another name has the same address,
/// asks the port there for its name, as `yarp ping` does: a text connection and
/// `*`, which a YARP port answers `This is NAME at ADDRESS` first. (Asking every
/// time would tell every number that changed hands, but YARP programs log each
/// such connection, and a bare one they do not.)
async fn try_address(p: &Probe) -> Found {
    let Some(ip) = address(&p.host) else { return Found::Unsure };
    let ask = async {
        let mut stream = match TcpStream::connect((ip, p.port)).await {
            Ok(s) => s,
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => return Found::Nothing,
            Err(_) => return Found::Unsure,
        };
        if !p.shared || stream.write_all(b"CONNACK /root\r\n*\r\n").await.is_err() {
            return Found::Unsure;
        }
        let mut found = Found::Unsure;
        let mut lines = FramedRead::new(stream, LinesCodec::new_with_max_length(4096));
        // to the acknowledgement, so that the port does not see its reply cut off
        while let Some(Ok(line)) = lines.next().await {
            let line = line.trim_end_matches('\r');
            if let Some((name, _)) = line.strip_prefix("This is ").and_then(|l| l.rsplit_once(" at ")) {
                if name != p.name {
                    found = Found::Other(name.to_string());
                }
            }
            if line == "<ACK>" {
                break;
            }
        }
        found
    };
    tokio::time::timeout(PROBE_TIMEOUT, ask).await.unwrap_or(Found::Unsure)
}

/// An address written as YARP writes one, `localhost` included.
fn address(host: &str) -> Option<IpAddr> {
    match host {
        "localhost" => Some(IpAddr::from([127, 0, 0, 1])),
        h => h.parse().ok(),
    }
}

/// An admin message to `/root`, as a port answers it: its version (which `yarp
/// check` and `yarp exists` ask for) and help; it has no connections to list,
/// and makes none.
fn answer_admin(data: &str) -> String {
    let cmd = crate::text::from_text(data).unwrap_or_default();
    let reply = match AdminRequest::parse(&cmd) {
        AdminRequest::Help => admin::help_reply(),
        AdminRequest::Version => admin::version_reply(),
        AdminRequest::ListIn(_) | AdminRequest::ListOut(_) => Bottle::default(),
        AdminRequest::Add { .. } | AdminRequest::Del { .. } => admin::status_reply(false, "/root, the name server, makes no connections"),
        AdminRequest::Unknown => admin::unknown_reply(),
    };
    format!("{}\r\n", crate::text::to_text(&reply))
}

/// A connection's lines, within [`IDLE`] each, each one marking the connection busy.
struct Lines<'a> {
    lines: FramedRead<OwnedReadHalf, LinesCodec>,
    peer: SocketAddr,
    seat: &'a Seat,
}

impl Lines<'_> {
    /// The next line without its `\r`; None once the peer has closed, reset the
    /// connection (YARP programs close that way after their reply) or gone silent.
    async fn next(&mut self) -> Result<Option<String>, String> {
        let line = match tokio::time::timeout(IDLE, self.lines.next()).await {
            Err(_) => return silent(self.peer).map(|_| None),
            Ok(None) => return Ok(None),
            Ok(Some(Err(LinesCodecError::Io(e)))) if closed(&e) => return Ok(None),
            Ok(Some(Err(e))) => return Err(format!("bad line: {e}")),
            Ok(Some(Ok(line))) => line,
        };
        self.seat.touch();
        Ok(Some(line.trim_end_matches('\r').to_string()))
    }
}

/// Whether a read failed only because the peer closed its end.
fn closed(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::*;
    matches!(e.kind(), ConnectionReset | ConnectionAborted | BrokenPipe | UnexpectedEof)
}

/// Writes a reply within [`WRITE_LIMIT`].
async fn reply(write: &mut OwnedWriteHalf, text: &str) -> Result<(), String> {
    match tokio::time::timeout(WRITE_LIMIT, write.write_all(text.as_bytes())).await {
        Ok(written) => written.map_err(|e| e.to_string()),
        Err(_) => Err(format!("the peer read nothing of a reply for {} s", WRITE_LIMIT.as_secs())),
    }
}

/// A peer silent for [`IDLE`] is closed, not counted: YARP programs open a
/// connection a command, and one left open is more likely forgotten than hostile.
fn silent(peer: SocketAddr) -> Result<(), String> {
    tracing::info!("name server: closed {peer}: silent for {} s", IDLE.as_secs());
    Ok(())
}

/// Whether nothing listens on `port` of `host`, when `host` is this machine's;
/// a host elsewhere is its own business.
fn port_free(host: &str, port: u16) -> bool {
    let Some(ip) = address(host) else { return true };
    match std::net::TcpListener::bind((ip, port)) {
        Ok(_) => true,
        Err(e) => e.kind() != std::io::ErrorKind::AddrInUse,
    }
}
