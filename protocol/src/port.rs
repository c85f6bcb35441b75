//! YARP ports over TCP: a port listens, registers its name, takes input from any
//! number of writers, streams output to any number of readers, answers the admin
//! protocol (so `yarp connect`, `yarp disconnect` and `yarp ping` work on it) and
//! RPC (`d` messages wait for the owner's reply).
//!
//! Each output connection has its own task and a short queue: a slow or stuck
//! reader loses messages (counted), it never stalls the writer or the other
//! readers. A peer that sends something malformed is dropped and counted.

use std::net::{IpAddr, SocketAddr};
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use bytes::{Bytes, BytesMut};
use futures_util::{FutureExt, SinkExt, StreamExt};
use tokio::io::AsyncWriteExt;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{mpsc, oneshot};
use tokio_util::codec::{Decoder, FramedRead, FramedWrite, LinesCodec, LinesCodecError};

use crate::admin::{self, AdminRequest};
use crate::bottle::{Bottle, Limits};
use crate::codec::{encode_head, hello_reply, Back, BackCodec, Command, Hello, HelloCodec, Message, MessageCodec};
use crate::crowd::{Crowd, Seat};
use crate::error::WireError;
use crate::name::{Contact, NameError, NameServer};
use crate::text::{from_text, to_text};
use crate::wire::{Carrier, ACK};

/// How long a peer may take to say who it is, and a reader to acknowledge.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

#[derive(Clone, Debug)]
pub struct PortOptions {
    /// The address to listen on and register; by default the one that reaches the name server.
    pub ip: Option<IpAddr>,
    /// Longest message accepted (64 MiB by default).
    pub max_message: usize,
    /// Messages queued per output connection before new ones are dropped.
    pub queue: usize,
    /// Messages queued for the port's owner before new ones are dropped.
    pub inbox: usize,
    /// Incoming connections served at once; a newcomer past them takes the place
    /// of the one silent longest (see [`crate::crowd`]).
    pub max_connections: usize,
    /// Bytes the port holds for all its incoming connections together: what they
    /// have sent that is not yet a whole message, and messages waiting for the
    /// owner. A connection that would pass it is dropped; a message, refused.
    pub max_buffered: usize,
}

impl Default for PortOptions {
    fn default() -> Self {
        PortOptions { ip: None, max_message: Limits::default().max_len, queue: 4, inbox: 64, max_connections: 64, max_buffered: 256 << 20 }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PortError {
    #[error(transparent)]
    Name(#[from] NameError),
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("{0}")]
    Wire(#[from] WireError),
    #[error("{0}")]
    Refused(String),
    #[error("over the port's buffer budget: {held} bytes held, the limit is {limit}")]
    OverBudget { held: usize, limit: usize },
    /// The server closed the connection before its reply came.
    #[error("the server closed the connection")]
    Closed,
    /// The reader of an output closed the connection: it went away, as readers do.
    #[error("the reader closed the connection")]
    ReaderGone,
}

impl From<LinesCodecError> for PortError {
    fn from(e: LinesCodecError) -> Self {
        PortError::Refused(format!("bad text line: {e}"))
    }
}

/// One message for the port's owner.
#[derive(Debug)]
pub struct Incoming {
    pub from: String,
    pub envelope: Option<String>,
    /// The payload in binary form, whatever carrier it came by.
    pub payload: Bytes,
    /// Present when the writer waits for an answer; dropping it answers an empty Bottle.
    pub reply: Option<oneshot::Sender<Answer>>,
    /// The host that sent it, as the connection's socket says.
    pub peer: Option<IpAddr>,
    /// The payload's share of the port's buffer budget, given back when this is dropped.
    _held: Held,
}

/// An answer to an RPC message in binary form. Its pieces go out back to back,
/// so that a large blob is sent without first being copied into one buffer.
#[derive(Debug, Default)]
pub struct Answer(pub Vec<Bytes>);

impl From<&Bottle> for Answer {
    fn from(b: &Bottle) -> Self {
        Answer(vec![b.payload()])
    }
}

impl Incoming {
    pub fn bottle(&self, limits: &Limits) -> Result<Bottle, WireError> {
        Bottle::decode(&self.payload, limits)
    }

    /// The envelope as YARP's `Stamp`: its count and time (s), when it is one.
    pub fn stamp(&self) -> Option<(i64, f64)> {
        stamp(self.envelope.as_deref()?)
    }
}

/// A `Stamp` envelope's text, `count time`.
fn stamp(e: &str) -> Option<(i64, f64)> {
    let mut w = e.split_whitespace();
    let count = w.next()?.parse().ok()?;
    let time = w.next()?.parse::<f64>().ok().filter(|t| t.is_finite())?;
    Some((count, time))
}

/// Counters a port keeps of what went wrong.
#[derive(Debug, Default)]
pub struct Stats {
    /// Messages not delivered to a slow reader.
    pub dropped_out: AtomicU64,
    /// Messages the owner did not take in time, or that did not fit the buffer budget.
    pub dropped_in: AtomicU64,
    /// Connections closed for sending something malformed (panics included).
    pub bad_peers: AtomicU64,
    /// Connections closed to make room for a newcomer, `max_connections` being served.
    pub crowded_out: AtomicU64,
    /// Connections closed because they would have passed `max_buffered`.
    pub over_budget: AtomicU64,
    /// Panics caught in the port's tasks.
    pub panics: AtomicU64,
}

impl Stats {
    /// One line for people: every counter by name.
    pub fn summary(&self) -> String {
        let n = |c: &AtomicU64| c.load(Ordering::Relaxed);
        format!(
            "{} dropped in, {} dropped out, {} bad peers, {} crowded out, {} over the buffer budget, {} panics",
            n(&self.dropped_in),
            n(&self.dropped_out),
            n(&self.bad_peers),
            n(&self.crowded_out),
            n(&self.over_budget),
            n(&self.panics)
        )
    }
}

/// What one incoming connection has delivered.
#[derive(Debug, Default)]
struct InputStats {
    /// The host the connection comes from.
    peer: Option<IpAddr>,
    messages: AtomicU64,
    bytes: AtomicU64,
    dropped: AtomicU64,
}

struct Output {
    /// Told apart from a later connection to the same name, which its task must not remove.
    id: u64,
    to: String,
    /// Where the name led when this connection was made.
    addr: Option<std::net::SocketAddr>,
    carrier: Carrier,
    queue: mpsc::Sender<Message>,
    task: Option<tokio::task::JoinHandle<()>>,
}

struct Input {
    id: u64,
    from: String,
    carrier: Carrier,
    stats: Arc<InputStats>,
}

struct Shared {
    name: String,
    addr: SocketAddr,
    ns: NameServer,
    opts: PortOptions,
    outputs: Mutex<Vec<Output>>,
    inputs: Mutex<Vec<Input>>,
    inbox: mpsc::Sender<Incoming>,
    stats: Stats,
    next_id: AtomicU64,
    /// Incoming connections being served.
    crowd: Arc<Crowd>,
    /// Bytes held for incoming connections (see [`PortOptions::max_buffered`]).
    buffered: Arc<AtomicUsize>,
}

/// An open, registered port. Dropping it stops listening but leaves the name
/// registered; call [`Port::close`] to unregister.
pub struct Port {
    shared: Arc<Shared>,
    accept: tokio::task::JoinHandle<()>,
    keep: tokio::task::JoinHandle<()>,
}

impl Port {
    /// Listens, registers `name` with the name server, and returns the port and the
    /// stream of what arrives on it.
    pub async fn open(name: &str, ns: NameServer, opts: PortOptions) -> Result<(Port, mpsc::Receiver<Incoming>), PortError> {
        if !name.starts_with('/') || name.contains(char::is_whitespace) {
            return Err(PortError::Refused(format!("{name:?} is not a port name (it must start with / and have no spaces)")));
        }
        // a name a live program holds is its own: taking it would take its messages
        if let Some(at) = ns.held(name).await {
            return Err(PortError::Refused(format!("{name} is open already, at {at}: another program holds it (stop that one, or choose another name)")));
        }
        let ip = match opts.ip {
            Some(ip) => ip,
            None => ns.local_ip().await?,
        };
        let listener = TcpListener::bind(SocketAddr::new(ip, 0)).await?;
        let addr = listener.local_addr()?;
        ns.register(name, "tcp", &addr.ip().to_string(), addr.port()).await?;
        let (tx, rx) = mpsc::channel(opts.inbox.max(1));
        let shared = Arc::new(Shared {
            name: name.to_string(),
            addr,
            ns,
            crowd: Crowd::new(opts.max_connections),
            opts,
            outputs: Mutex::new(Vec::new()),
            inputs: Mutex::new(Vec::new()),
            inbox: tx,
            stats: Stats::default(),
            next_id: AtomicU64::new(1),
            buffered: Arc::new(AtomicUsize::new(0)),
        });
        let accept = tokio::spawn(accept_loop(listener, shared.clone()));
        let keep = tokio::spawn(keep_registered(Arc::downgrade(&shared)));
        tracing::info!("port {name} active at tcp://{addr}/");
        Ok((Port { shared, accept, keep }, rx))
    }

    pub fn name(&self) -> &str {
        &self.shared.name
    }

    pub fn addr(&self) -> SocketAddr {
        self.shared.addr
    }

    pub fn stats(&self) -> &Stats {
        &self.shared.stats
    }

    /// How many readers this port sends to (without allocating, for a writer that
    /// builds its message only when someone will read it).
    pub fn output_count(&self) -> usize {
        self.shared.outputs.lock().map(|o| o.len()).unwrap_or(0)
    }

    /// Names of the ports this one sends to.
    pub fn outputs(&self) -> Vec<String> {
        self.shared.outputs.lock().map(|o| o.iter().map(|o| o.to.clone()).collect()).unwrap_or_default()
    }

    /// Names of the ports (or tools) that send to this one.
    pub fn inputs(&self) -> Vec<String> {
        self.shared.inputs.lock().map(|i| i.iter().map(|i| i.from.clone()).collect()).unwrap_or_default()
    }

    /// Connects this port's output to `target` (`/b` or `carrier://b`).
    pub async fn connect(&self, target: &str) -> Result<String, PortError> {
        add_output(&self.shared, target).await
    }

    pub fn disconnect(&self, target: &str) -> bool {
        remove_output(&self.shared, &admin::split_target(target).1)
    }

    /// Sends a Bottle to every reader.
    pub fn write(&self, b: &Bottle, envelope: Option<String>) {
        self.write_bytes(b.payload(), envelope);
    }

    /// Sends an already encoded payload to every reader; a reader whose queue is
    /// full misses it (and it is counted).
    pub fn write_bytes(&self, payload: Bytes, envelope: Option<String>) {
        let Ok(outputs) = self.shared.outputs.lock() else { return };
        for o in outputs.iter() {
            let m = Message { command: Command::Data { reply: false, envelope: envelope.clone() }, payload: payload.clone() };
            if o.queue.try_send(m).is_err() {
                self.shared.stats.dropped_out.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Sends a Bottle to every reader, waiting for room in each queue: nothing is
    /// dropped, and a slow reader slows the writer. For tools, not for streams.
    pub async fn write_waiting(&self, b: &Bottle) {
        self.write_bytes_waiting(b.payload(), None).await
    }

    /// As [`Port::write_waiting`], for an already encoded payload with an envelope.
    pub async fn write_bytes_waiting(&self, payload: Bytes, envelope: Option<String>) {
        let queues: Vec<mpsc::Sender<Message>> = self.shared.outputs.lock().map(|o| o.iter().map(|o| o.queue.clone()).collect()).unwrap_or_default();
        for q in queues {
            let m = Message { command: Command::Data { reply: false, envelope: envelope.clone() }, payload: payload.clone() };
            let _ = q.send(m).await;
        }
    }

    /// Unregisters the name and stops listening; output connections send what they
    /// have queued, are told to quit, and are waited for (a second at most each).
    pub async fn close(self) -> Result<(), PortError> {
        self.keep.abort();
        // the name only while it is still this port's: a program that took it over
        // keeps it; asked while the port still listens, as a name server may try the
        // address before it answers
        let ours = self.shared.ns.query(&self.shared.name).await.ok().and_then(|c| c.socket_addr()) == Some(self.shared.addr);
        let unregistered = if ours { self.shared.ns.unregister(&self.shared.name).await } else { Ok(()) };
        self.accept.abort();
        let outputs: Vec<Output> = self.shared.outputs.lock().map(|mut o| o.drain(..).collect()).unwrap_or_default();
        for o in outputs {
            drop(o.queue);
            if let Some(task) = o.task {
                let _ = tokio::time::timeout(Duration::from_secs(1), task).await;
            }
        }
        tracing::info!("port {} closed", self.shared.name);
        Ok(unregistered?)
    }
}

impl Drop for Port {
    fn drop(&mut self) {
        self.accept.abort();
        self.keep.abort();
    }
}

/// How often a port checks that the name server still knows it.
const REGISTRATION_CHECK: Duration = Duration::from_secs(2);

/// Registers the port again when the name server has forgotten it (a name
/// server restarted, or its entry removed), so that a lab's network heals
/// without restarting every program. An entry that now names another address
/// is left alone: another program owns the name.
async fn keep_registered(shared: std::sync::Weak<Shared>) {
    let mut lost = false;
    loop {
        tokio::time::sleep(REGISTRATION_CHECK).await;
        let Some(s) = shared.upgrade() else { return };
        match s.ns.query(&s.name).await {
            Ok(_) => lost = false,
            Err(NameError::Unknown(_)) => match s.ns.register(&s.name, "tcp", &s.addr.ip().to_string(), s.addr.port()).await {
                Ok(_) => {
                    tracing::info!("port {}: registered again with the name server at {}", s.name, s.ns.addr);
                    lost = false;
                }
                Err(e) if !lost => {
                    tracing::warn!("port {}: cannot register again: {e}", s.name);
                    lost = true;
                }
                Err(_) => {}
            },
            Err(e) if !lost => {
                tracing::warn!("port {}: the name server does not answer ({e}); its entry is checked every {REGISTRATION_CHECK:?}", s.name);
                lost = true;
            }
            Err(_) => {}
        }
    }
}

async fn accept_loop(listener: TcpListener, shared: Arc<Shared>) {
    loop {
        match listener.accept().await {
            Ok((stream, peer)) => {
                let Some((seated, made)) = shared.crowd.seat(peer) else {
                    tracing::warn!("{}: refused a connection from {peer}: it serves no connections", shared.name);
                    continue;
                };
                if let Some(m) = made {
                    shared.stats.crowded_out.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(
                        "{}: {} connections are open: closed the one from {}, silent for {:.1} s, to make room for {peer}",
                        shared.name,
                        shared.opts.max_connections,
                        m.peer,
                        m.silent.as_secs_f64()
                    );
                }
                let shared = shared.clone();
                tokio::spawn(async move {
                    let (seat, peer) = (seated.seat.clone(), peer.to_string());
                    tokio::select! {
                        _ = supervise(&shared, &peer, serve(stream, &shared, &seat)) => {}
                        _ = seat.asked_to_leave() => {}
                    }
                    drop(seated);
                });
            }
            Err(e) => {
                tracing::warn!("{}: accept failed: {e}", shared.name);
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        }
    }
}

/// Runs one connection's task to its end: an error drops the peer, a panic is
/// caught; both are logged with the peer and counted, and the port serves on.
async fn supervise(shared: &Shared, peer: &str, task: impl std::future::Future<Output = Result<(), PortError>>) {
    match AssertUnwindSafe(task).catch_unwind().await {
        Ok(Ok(())) => {}
        Ok(Err(e)) => {
            shared.stats.bad_peers.fetch_add(1, Ordering::Relaxed);
            if matches!(e, PortError::OverBudget { .. }) {
                shared.stats.over_budget.fetch_add(1, Ordering::Relaxed);
            }
            tracing::warn!("{}: dropped connection from {peer}: {e}", shared.name);
        }
        Err(panic) => {
            shared.stats.panics.fetch_add(1, Ordering::Relaxed);
            shared.stats.bad_peers.fetch_add(1, Ordering::Relaxed);
            let what = panic.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| panic.downcast_ref::<String>().cloned()).unwrap_or_default();
            tracing::error!("{}: the task serving {peer} panicked ({what}); the connection is closed, the port serves on", shared.name);
        }
    }
}

/// A decoder that charges the bytes its connection holds (read, not yet handed
/// on) to the port's budget, and refuses the connection that would pass it.
struct Metered<D> {
    inner: D,
    seat: Arc<Seat>,
    buffered: Arc<AtomicUsize>,
    limit: usize,
    held: usize,
    /// When the bytes buffered last changed: how long a message begun has stalled.
    moved: std::time::Instant,
    seen: usize,
}

impl<D> Metered<D> {
    fn new(inner: D, shared: &Shared, seat: &Arc<Seat>) -> Self {
        Metered {
            inner,
            seat: seat.clone(),
            buffered: shared.buffered.clone(),
            limit: shared.opts.max_buffered,
            held: 0,
            moved: std::time::Instant::now(),
            seen: 0,
        }
    }
}

/// How long a message begun may go without a byte more, and a reply or an
/// acknowledgement take to be written, before the connection is closed: a peer
/// that stalls holds the port's buffer budget, which honest writers need.
pub const STALL: Duration = HANDSHAKE_TIMEOUT;
/// As [`STALL`] for a line begun on a text connection, which a person may be typing.
pub const TEXT_STALL: Duration = Duration::from_secs(60);

/// The next item from `reader`; an error once a message has begun and no byte
/// of it has come for `stall`. An idle connection (nothing begun) waits on.
async fn next_moving<D: Decoder>(reader: &mut FramedRead<tokio::net::tcp::OwnedReadHalf, Metered<D>>, stall: Duration) -> Option<Result<D::Item, PortError>>
where
    PortError: From<D::Error>,
{
    loop {
        // a message begun waits what is left of its stall, an idle connection a whole one
        let begun = !reader.read_buffer().is_empty();
        let wait = if begun { stall.saturating_sub(reader.decoder().moved.elapsed()) } else { stall };
        match tokio::time::timeout(wait, reader.next()).await {
            Ok(item) => return item,
            Err(_) if !reader.read_buffer().is_empty() && reader.decoder().moved.elapsed() >= stall => {
                return Some(Err(PortError::Refused(format!("a message begun, then nothing more of it for {} s", stall.as_secs()))));
            }
            Err(_) => {}
        }
    }
}

/// [`write_pieces`], given [`STALL`] to finish.
async fn write_all_within(write: &mut tokio::net::tcp::OwnedWriteHalf, pieces: &[&[u8]]) -> Result<(), PortError> {
    match tokio::time::timeout(STALL, write_pieces(write, pieces)).await {
        Ok(done) => Ok(done?),
        Err(_) => Err(PortError::Refused(format!("the peer read nothing of a reply for {} s", STALL.as_secs()))),
    }
}

impl<D: Decoder> Decoder for Metered<D>
where
    PortError: From<D::Error>,
{
    type Item = D::Item;
    type Error = PortError;

    fn decode(&mut self, src: &mut BytesMut) -> Result<Option<D::Item>, PortError> {
        if src.len() != self.seen {
            self.moved = std::time::Instant::now();
            self.seat.touch();
        }
        let item = self.inner.decode(src)?;
        self.seen = src.len();
        let now = src.capacity();
        if now > self.held {
            let total = self.buffered.fetch_add(now - self.held, Ordering::Relaxed) + (now - self.held);
            self.held = now;
            if total > self.limit {
                return Err(PortError::OverBudget { held: total, limit: self.limit });
            }
        } else {
            self.buffered.fetch_sub(self.held - now, Ordering::Relaxed);
            self.held = now;
        }
        Ok(item)
    }
}

impl<D> Drop for Metered<D> {
    fn drop(&mut self) {
        self.buffered.fetch_sub(self.held, Ordering::Relaxed);
    }
}

/// A share of the port's buffer budget, given back on drop.
#[derive(Debug)]
struct Held {
    buffered: Arc<AtomicUsize>,
    bytes: usize,
}

impl Drop for Held {
    fn drop(&mut self) {
        self.buffered.fetch_sub(self.bytes, Ordering::Relaxed);
    }
}

/// Keeps an incoming connection in the port's list for exactly as long as it is served.
struct Listed<'a> {
    shared: &'a Shared,
    id: u64,
}

impl Drop for Listed<'_> {
    fn drop(&mut self) {
        if let Ok(mut inputs) = self.shared.inputs.lock() {
            inputs.retain(|i| i.id != self.id);
        }
    }
}

/// Lists the connection once its handshake is answered; it leaves the list when dropped.
fn list_input<'a>(shared: &'a Shared, hello: &Hello, peer: Option<IpAddr>) -> (Listed<'a>, Arc<InputStats>) {
    let id = shared.next_id.fetch_add(1, Ordering::Relaxed);
    let stats = Arc::new(InputStats { peer, ..InputStats::default() });
    if let Ok(mut inputs) = shared.inputs.lock() {
        inputs.push(Input { id, from: hello.sender.clone(), carrier: hello.carrier, stats: stats.clone() });
    }
    (Listed { shared, id }, stats)
}

/// One incoming connection, from its first byte to its end.
async fn serve(stream: TcpStream, shared: &Arc<Shared>, seat: &Arc<Seat>) -> Result<(), PortError> {
    let _ = stream.set_nodelay(true);
    let peer = stream.peer_addr().ok().map(|a| a.ip());
    let (read, mut write) = stream.into_split();
    let mut hello_reader = FramedRead::new(read, HelloCodec);
    let hello = match tokio::time::timeout(HANDSHAKE_TIMEOUT, hello_reader.next()).await {
        Ok(Some(Ok(h))) => h,
        Ok(Some(Err(e))) => {
            let _ = write.write_all(NOT_A_PROTOCOL.as_bytes()).await;
            return Err(e.into());
        }
        Ok(None) => return Ok(()),
        Err(_) => return Err(PortError::Refused("no connection header within the timeout".into())),
    };
    if hello.carrier.is_text() {
        write.write_all(format!("Welcome {}\r\n", hello.sender).as_bytes()).await?;
        let (_listed, stats) = list_input(shared, &hello, peer);
        let reader = hello_reader.map_decoder(|_| Metered::new(LinesCodec::new_with_max_length(shared.opts.max_message.min(1 << 20)), shared, seat));
        serve_text(reader, write, &hello, shared, &stats).await
    } else {
        write.write_all(&hello_reply(shared.addr.port())).await?;
        let (_listed, stats) = list_input(shared, &hello, peer);
        let reader = hello_reader.map_decoder(|_| Metered::new(MessageCodec { max_len: shared.opts.max_message }, shared, seat));
        serve_binary(reader, write, &hello, shared, &stats).await
    }
}

async fn serve_binary(
    mut reader: FramedRead<tokio::net::tcp::OwnedReadHalf, Metered<MessageCodec>>,
    mut write: tokio::net::tcp::OwnedWriteHalf,
    hello: &Hello,
    shared: &Arc<Shared>,
    stats: &InputStats,
) -> Result<(), PortError> {
    let limits = Limits { max_len: shared.opts.max_message, ..Limits::default() };
    while let Some(m) = next_moving(&mut reader, STALL).await {
        let m = m?;
        let quit = m.command == Command::Quit;
        let mut answer = match m.command {
            Command::Data { reply, envelope } => {
                deliver(shared, &reader.decoder().seat, stats, &hello.sender, envelope, m.payload, reply).await.unwrap_or_default()
            }
            Command::Admin => {
                let cmd = Bottle::decode(&m.payload, &limits)?;
                Answer::from(&answer_admin(shared, &cmd, hello).await)
            }
            Command::Quit | Command::Other(_) => Answer::default(),
        };
        if hello.carrier.acknowledges() {
            answer.0.push(Bytes::from_static(&ACK));
        }
        let pieces: Vec<&[u8]> = answer.0.iter().map(|p| &p[..]).collect();
        write_all_within(&mut write, &pieces).await?;
        if quit {
            break;
        }
    }
    Ok(())
}

/// Writes `pieces` back to back, in as few system calls as the socket allows.
async fn write_pieces(write: &mut tokio::net::tcp::OwnedWriteHalf, pieces: &[&[u8]]) -> std::io::Result<()> {
    let mut slices: Vec<std::io::IoSlice> = pieces.iter().filter(|p| !p.is_empty()).map(|p| std::io::IoSlice::new(p)).collect();
    let mut slices = &mut slices[..];
    while !slices.is_empty() {
        let n = write.write_vectored(slices).await?;
        if n == 0 {
            return Err(std::io::ErrorKind::WriteZero.into());
        }
        std::io::IoSlice::advance_slices(&mut slices, n);
    }
    Ok(())
}

async fn serve_text(
    mut reader: FramedRead<tokio::net::tcp::OwnedReadHalf, Metered<LinesCodec>>,
    mut write: tokio::net::tcp::OwnedWriteHalf,
    hello: &Hello,
    shared: &Arc<Shared>,
    stats: &InputStats,
) -> Result<(), PortError> {
    while let Some(line) = next_line(&mut reader).await? {
        let mut out = String::new();
        let mut quit = false;
        match line.chars().next() {
            Some('d' | 'D') => {
                let (reply, envelope) = match Command::parse(&line) {
                    Command::Data { reply, envelope } => (reply, envelope),
                    _ => (false, None),
                };
                let Some(data) = next_line(&mut reader).await? else { break };
                // the parsed values go before the owner is waited on: only the payload is held
                let payload = from_text(&data)?.payload();
                drop(data);
                if let Some(answer) = deliver(shared, &reader.decoder().seat, stats, &hello.sender, envelope, payload, reply).await {
                    let bytes: Vec<u8> = answer.0.concat();
                    let answer = Bottle::decode(&bytes, &Limits { max_len: shared.opts.max_message, ..Limits::default() })?;
                    out.push_str(&to_text(&answer));
                    out.push_str("\r\n");
                }
            }
            Some('a') => {
                let Some(data) = next_line(&mut reader).await? else { break };
                let answer = answer_admin(shared, &from_text(&data)?, hello).await;
                out.push_str(&to_text(&answer));
                out.push_str("\r\n");
            }
            Some('*') => out.push_str(&describe(shared)),
            Some('q') => quit = true,
            Some('?' | 'h') => out.push_str(TEXT_HELP),
            _ => out.push_str(NOT_UNDERSTOOD),
        }
        if hello.carrier.acknowledges() {
            out.push_str("<ACK>\r\n");
        }
        write_all_within(&mut write, &[out.as_bytes()]).await?;
        if quit {
            break;
        }
    }
    Ok(())
}

async fn next_line(r: &mut FramedRead<tokio::net::tcp::OwnedReadHalf, Metered<LinesCodec>>) -> Result<Option<String>, PortError> {
    match next_moving(r, TEXT_STALL).await {
        Some(Ok(line)) => Ok(Some(line.trim_end_matches('\r').to_string())),
        Some(Err(e)) => Err(e),
        None => Ok(None),
    }
}

/// Hands a payload to the owner; with `reply`, waits for the owner's answer. Data
/// that does not fit the buffer budget, or finds the owner's queue full, is dropped
/// and counted.
async fn deliver(shared: &Arc<Shared>, seat: &Seat, stats: &InputStats, from: &str, envelope: Option<String>, payload: Bytes, reply: bool) -> Option<Answer> {
    stats.messages.fetch_add(1, Ordering::Relaxed);
    stats.bytes.fetch_add(payload.len() as u64, Ordering::Relaxed);
    let held = Held { buffered: shared.buffered.clone(), bytes: payload.len() };
    let total = shared.buffered.fetch_add(held.bytes, Ordering::Relaxed) + held.bytes;
    if !reply {
        let m = Incoming { from: from.to_string(), envelope, payload, reply: None, peer: stats.peer, _held: held };
        if total > shared.opts.max_buffered || shared.inbox.try_send(m).is_err() {
            shared.stats.dropped_in.fetch_add(1, Ordering::Relaxed);
            stats.dropped.fetch_add(1, Ordering::Relaxed);
        }
        return None;
    }
    let (tx, rx) = oneshot::channel();
    let _waiting = seat.waiting();
    let m = Incoming { from: from.to_string(), envelope, payload, reply: Some(tx), peer: stats.peer, _held: held };
    let empty = || Answer::from(&Bottle::default());
    if shared.inbox.send(m).await.is_err() {
        return Some(empty());
    }
    Some(rx.await.unwrap_or_else(|_| empty()))
}

async fn answer_admin(shared: &Arc<Shared>, cmd: &Bottle, hello: &Hello) -> Bottle {
    match AdminRequest::parse(cmd) {
        AdminRequest::Help => admin::help_reply(),
        AdminRequest::Version => admin::version_reply(),
        AdminRequest::Add { port, carrier } => {
            let target = match carrier {
                Some(c) => format!("{c}:/{}", admin::split_target(&port).1),
                None => port,
            };
            match add_output(shared, &target).await {
                Ok(msg) => admin::status_reply(true, &msg),
                Err(e) => admin::status_reply(false, &e.to_string()),
            }
        }
        AdminRequest::Del { port } => {
            let (_, name) = admin::split_target(&port);
            let out = remove_output(shared, &name);
            let msg =
                if out { format!("Removed connection from {} to {name}", shared.name) } else { format!("Could not find an outgoing connection to {name}") };
            admin::status_reply(out, &msg)
        }
        AdminRequest::ListOut(None) => {
            Bottle(shared.outputs.lock().map(|o| o.iter().map(|o| crate::bottle::Value::String(o.to.clone())).collect()).unwrap_or_default())
        }
        AdminRequest::ListIn(None) => Bottle(
            shared
                .inputs
                .lock()
                .map(|i| i.iter().filter(|i| i.from != hello.sender).map(|i| crate::bottle::Value::String(i.from.clone())).collect())
                .unwrap_or_default(),
        ),
        AdminRequest::ListOut(Some(p)) => {
            let (_, name) = admin::split_target(&p);
            let found = shared.outputs.lock().ok().and_then(|o| o.iter().find(|o| o.to == name).map(|o| o.carrier));
            found.map(|c| admin::connection_reply(&shared.name, &name, c.name())).unwrap_or_default()
        }
        AdminRequest::ListIn(Some(p)) => {
            let (_, name) = admin::split_target(&p);
            let found = shared.inputs.lock().ok().and_then(|i| i.iter().find(|i| i.from == name).map(|i| (i.carrier, i.stats.clone())));
            let Some((carrier, stats)) = found else { return Bottle::default() };
            // YARP's three pairs, then what this connection delivered and lost
            let mut reply = admin::connection_reply(&name, &shared.name, carrier.name());
            let n = |c: &AtomicU64| c.load(Ordering::Relaxed) as i64;
            for (key, value) in [("messages", n(&stats.messages)), ("bytes", n(&stats.bytes)), ("dropped", n(&stats.dropped))] {
                reply.0.push(crate::bottle::Value::List(vec![crate::bottle::Value::String(key.into()), crate::bottle::Value::Int64(value)]));
            }
            reply
        }
        AdminRequest::Unknown => admin::unknown_reply(),
    }
}

/// `This is /p at tcp://h:n/` and a line a connection, as YARP's `*` command answers.
fn describe(shared: &Shared) -> String {
    let mut s = format!("This is {} at tcp://{}/\r\n", shared.name, shared.addr);
    let outputs = shared.outputs.lock().map(|o| o.iter().map(|o| (o.to.clone(), o.carrier)).collect::<Vec<_>>()).unwrap_or_default();
    if outputs.is_empty() {
        s.push_str("There are no outgoing connections\r\n");
    }
    for (to, c) in outputs {
        s.push_str(&format!("There is an output connection from {} to {to} using {}\r\n", shared.name, c.name()));
    }
    let inputs = shared.inputs.lock().map(|i| i.iter().map(|i| (i.from.clone(), i.carrier)).collect::<Vec<_>>()).unwrap_or_default();
    if inputs.is_empty() {
        s.push_str("There are no incoming connections\r\n");
    }
    for (from, c) in inputs {
        s.push_str(&format!("There is an input connection from {from} to {} using {}\r\n", shared.name, c.name()));
    }
    s.push_str(&format!("Counters: {}\r\n", shared.stats.summary()));
    s
}

/// Opens a connection from this port to `target` and starts its writer task.
async fn add_output(shared: &Arc<Shared>, target: &str) -> Result<String, PortError> {
    let (carrier, name) = admin::split_target(target);
    let contact = shared.ns.query(&name).await?;
    let addr = contact.socket_addr();
    // A connection to the name, still open, to where the name leads now: nothing to do.
    // One to where it led before (its reader restarted, and another took the name) is
    // stale, even though its writer has not seen the reader go yet: it makes way.
    let old = shared
        .outputs
        .lock()
        .ok()
        .and_then(|o| o.iter().find(|o| o.to == name).map(|o| (o.id, o.addr == addr && o.task.as_ref().is_some_and(|t| !t.is_finished()))));
    match old {
        Some((_, true)) => return Ok(format!("Desired connection already present from {} to {name}", shared.name)),
        Some((id, false)) => {
            tracing::info!("{}: the output to {name} led to a reader that is gone; connecting again", shared.name);
            remove_output_id(shared, id);
        }
        None => {}
    }
    let carrier = sending_carrier(carrier.as_deref().unwrap_or(&contact.carrier))?;
    let stream = connect_as(&contact, &shared.name, carrier).await?;
    let (tx, rx) = mpsc::channel(shared.opts.queue.max(1));
    let shared2 = shared.clone();
    let to = name.clone();
    let id = shared.next_id.fetch_add(1, Ordering::Relaxed);
    let task = tokio::spawn(async move {
        match AssertUnwindSafe(output_task(stream, carrier, rx)).catch_unwind().await {
            Ok(Ok(())) => {}
            // a reader that leaves is no fault of this port's
            Ok(Err(e @ PortError::ReaderGone)) => tracing::info!("{}: output to {to} ended: {e}", shared2.name),
            Ok(Err(e)) => tracing::warn!("{}: output to {to} ended: {e}", shared2.name),
            Err(_) => {
                shared2.stats.panics.fetch_add(1, Ordering::Relaxed);
                tracing::error!("{}: the task sending to {to} panicked; the connection is closed", shared2.name);
            }
        }
        remove_output_id(&shared2, id);
    });
    if let Ok(mut o) = shared.outputs.lock() {
        o.push(Output { id, to: name.clone(), addr, carrier, queue: tx, task: Some(task) });
    }
    tracing::info!("{}: sending output to {name} using {}", shared.name, carrier.name());
    Ok(format!("Added connection from {} to {name}", shared.name))
}

/// Removes the output `id`, if it is still there.
fn remove_output_id(shared: &Shared, id: u64) {
    if let Ok(mut o) = shared.outputs.lock() {
        o.retain(|o| o.id != id);
    }
}

fn remove_output(shared: &Shared, name: &str) -> bool {
    let Ok(mut o) = shared.outputs.lock() else { return false };
    let before = o.len();
    o.retain(|o| o.to != name);
    o.len() != before
}

/// The carrier named `name`, if it is one mimic sends on.
fn sending_carrier(name: &str) -> Result<Carrier, PortError> {
    Carrier::from_name(name).filter(|c| !c.is_text()).ok_or_else(|| PortError::Refused(format!("carrier {name:?} is not one mimic sends on (tcp, fast_tcp)")))
}

/// A TCP connection to `contact` on which the hello (as `sender`) has been exchanged.
pub async fn connect_as(contact: &Contact, sender: &str, carrier: Carrier) -> Result<TcpStream, PortError> {
    let addr = contact.socket_addr().ok_or_else(|| PortError::Refused(format!("{} is registered at {}, not an address", contact.name, contact.host)))?;
    let mut stream = tokio::time::timeout(HANDSHAKE_TIMEOUT, TcpStream::connect(addr))
        .await
        .map_err(|_| PortError::Refused(format!("Cannot connect to {}: no answer from {addr}", contact.name)))?
        .map_err(|e| PortError::Refused(format!("Cannot connect to {} at {addr}: {e}", contact.name)))?;
    let _ = stream.set_nodelay(true);
    let mut hello = BytesMut::new();
    Hello { carrier, sender: sender.to_string() }.encode(&mut hello);
    stream.write_all(&hello).await?;
    let mut reply = [0u8; 8];
    tokio::time::timeout(HANDSHAKE_TIMEOUT, tokio::io::AsyncReadExt::read_exact(&mut stream, &mut reply))
        .await
        .map_err(|_| PortError::Refused(format!("{} did not answer the connection header", contact.name)))??;
    if crate::wire::parse_yarp_number(&reply).is_none() {
        return Err(PortError::Refused(format!("{} answered the connection header with {reply:02x?}", contact.name)));
    }
    Ok(stream)
}

/// Writes each queued message as its head and its payload, the payload from where
/// the writer left it (a frame is not copied on its way to the socket).
async fn output_task(stream: TcpStream, carrier: Carrier, mut rx: mpsc::Receiver<Message>) -> Result<(), PortError> {
    let (read, mut write) = stream.into_split();
    let mut back = FramedRead::new(read, BackCodec::default());
    let mut head = BytesMut::new();
    while let Some(m) = rx.recv().await {
        head.clear();
        encode_head(&m, &mut head);
        write_pieces(&mut write, &[&head, &m.payload]).await?;
        if carrier.acknowledges() {
            expect_ack(&mut back).await?;
        }
    }
    head.clear();
    encode_head(&Message { command: Command::Quit, payload: Bytes::new() }, &mut head);
    write_pieces(&mut write, &[&head]).await?;
    if carrier.acknowledges() {
        let _ = tokio::time::timeout(Duration::from_secs(1), back.next()).await;
    }
    Ok(())
}

async fn expect_ack(back: &mut FramedRead<tokio::net::tcp::OwnedReadHalf, BackCodec>) -> Result<(), PortError> {
    match tokio::time::timeout(HANDSHAKE_TIMEOUT, back.next()).await {
        Ok(Some(Ok(Back::Ack))) => Ok(()),
        Ok(Some(Ok(other))) => Err(PortError::Refused(format!("expected an ack, got {other:?}"))),
        Ok(Some(Err(e))) => Err(e.into()),
        Ok(None) => Err(PortError::ReaderGone),
        Err(_) => Err(PortError::Refused("the reader did not acknowledge in time".into())),
    }
}

/// A client of a YARP RPC port (`yarp rpc` in library form).
pub struct RpcClient {
    sink: FramedWrite<tokio::net::tcp::OwnedWriteHalf, MessageCodec>,
    back: FramedRead<tokio::net::tcp::OwnedReadHalf, BackCodec>,
    carrier: Carrier,
    timeout: Option<Duration>,
    /// A wait that timed out: its reply may still come, and would answer the next call.
    lost: bool,
}

impl RpcClient {
    /// Connects to the port `target` under the name `from` (which need not be registered).
    pub async fn connect(ns: &NameServer, from: &str, target: &str) -> Result<Self, PortError> {
        let (carrier, name) = admin::split_target(target);
        let contact = ns.query(&name).await?;
        let carrier = sending_carrier(carrier.as_deref().unwrap_or("tcp"))?;
        let (read, write) = connect_as(&contact, from, carrier).await?.into_split();
        Ok(RpcClient {
            sink: FramedWrite::new(write, MessageCodec::default()),
            back: FramedRead::new(read, BackCodec::default()),
            carrier,
            timeout: None,
            lost: false,
        })
    }

    /// Bounds each later exchange (the message written, its reply read) to `t`.
    /// Without a bound, a data reply is waited for as long as it takes (an owner
    /// may answer once its work is done, as the daemon's `learn` does) and an admin
    /// reply, which the port itself gives at once, [`HANDSHAKE_TIMEOUT`]. After a
    /// wait that timed out, the client refuses every call: connect again.
    pub fn set_timeout(&mut self, t: Option<Duration>) {
        self.timeout = t;
    }

    /// Sends `cmd` and waits for the reply.
    pub async fn call(&mut self, cmd: &Bottle) -> Result<Bottle, PortError> {
        let reply = self.call_raw(cmd).await?;
        Ok(Bottle::decode(&reply, &self.back.decoder().limits)?)
    }

    /// Sends `cmd` and returns the reply undecoded, checked to be one whole Bottle
    /// (read it with [`crate::bottle::skim`] or [`Bottle::decode`]).
    pub async fn call_raw(&mut self, cmd: &Bottle) -> Result<Bytes, PortError> {
        self.send(cmd, Command::Data { reply: true, envelope: None }).await
    }

    /// Sends `cmd` as data that wants no reply, and waits for the acknowledgement.
    pub async fn send_only(&mut self, cmd: &Bottle) -> Result<(), PortError> {
        self.sink.send(Message { command: Command::Data { reply: false, envelope: None }, payload: cmd.payload() }).await?;
        if self.carrier.acknowledges() {
            expect_ack(&mut self.back).await?;
        }
        Ok(())
    }

    /// Tells the server this connection is ending (YARP's `q`), as YARP's own ports do.
    pub async fn close(mut self) -> Result<(), PortError> {
        self.sink.send(Message { command: Command::Quit, payload: Bytes::new() }).await?;
        if self.carrier.acknowledges() {
            let _ = tokio::time::timeout(Duration::from_secs(1), self.back.next()).await;
        }
        Ok(())
    }

    /// Sends `cmd` as an admin message (`yarp admin rpc`).
    pub async fn admin(&mut self, cmd: &Bottle) -> Result<Bottle, PortError> {
        let reply = self.send(cmd, Command::Admin).await?;
        Ok(Bottle::decode(&reply, &self.back.decoder().limits)?)
    }

    async fn send(&mut self, cmd: &Bottle, command: Command) -> Result<Bytes, PortError> {
        if self.lost {
            return Err(PortError::Refused("an earlier reply never came on this connection: connect again".into()));
        }
        let Some(limit) = self.timeout.or((command == Command::Admin).then_some(HANDSHAKE_TIMEOUT)) else {
            return self.exchange(cmd, command).await;
        };
        match tokio::time::timeout(limit, self.exchange(cmd, command)).await {
            Ok(reply) => reply,
            Err(_) => {
                self.lost = true;
                Err(PortError::Refused(format!("no reply within {:.1} s", limit.as_secs_f64())))
            }
        }
    }

    async fn exchange(&mut self, cmd: &Bottle, command: Command) -> Result<Bytes, PortError> {
        self.sink.send(Message { command, payload: cmd.payload() }).await?;
        self.back.decoder_mut().expect_reply = true;
        let reply = match self.back.next().await {
            Some(Ok(Back::Reply(b))) => b,
            Some(Ok(Back::Ack)) => return Err(PortError::Refused("acknowledged without a reply".into())),
            Some(Err(e)) => return Err(e.into()),
            None => return Err(PortError::Closed),
        };
        if self.carrier.acknowledges() {
            expect_ack(&mut self.back).await?;
        }
        Ok(reply)
    }
}

const NOT_A_PROTOCOL: &str = "* Error. Protocol not found.\r\n\
* Hello. You appear to be trying to communicate with a YARP Port.\r\n\
* The first 8 bytes sent to a YARP Port are critical for identifying the\r\n\
* protocol you wish to speak.\r\n\
* The first 8 bytes you sent were not associated with any particular protocol.\r\n\
* If you are a human, try typing \"CONNECT foo\" followed by a <RETURN>.\r\n\
* The 8 bytes \"CONNECT \" correspond to a simple text-mode protocol.\r\n\
* Goodbye.\r\n";

pub(crate) const NOT_UNDERSTOOD: &str = "Port command not understood.\r\nType d to send data to the port's owner.\r\nType ? for help.\r\n";

pub(crate) const TEXT_HELP: &str = "This is a YARP port.  Here are the commands it responds to:\r\n\
*       Gives a description of this port\r\n\
d       Signals the beginning of input for the port's owner\r\n\
D       The same as \"d\" except replies should be suppressed (\"data-only\")\r\n\
q       Disconnects\r\n\
a       Signals the beginning of an administrative message\r\n\
?       Gives this help\r\n";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stamp_envelope_reads_as_its_count_and_time() {
        assert_eq!(stamp("12 1700000000.25"), Some((12, 1_700_000_000.25)));
        assert_eq!(stamp("12 nan"), None);
        assert_eq!(stamp("12"), None);
        assert_eq!(stamp("x 1.5"), None);
    }

    #[tokio::test]
    async fn a_panic_in_a_connection_task_is_caught_logged_and_counted() {
        let (inbox, _rx) = mpsc::channel(1);
        let shared = Shared {
            name: "/t".into(),
            addr: SocketAddr::from(([127, 0, 0, 1], 1)),
            ns: NameServer::at(SocketAddr::from(([127, 0, 0, 1], 1))),
            opts: PortOptions::default(),
            outputs: Mutex::default(),
            inputs: Mutex::default(),
            inbox,
            stats: Stats::default(),
            next_id: AtomicU64::new(1),
            crowd: Crowd::new(64),
            buffered: Arc::default(),
        };
        let listed = async {
            let (_listed, _) = list_input(&shared, &Hello { carrier: Carrier::Tcp, sender: "/doomed".into() }, None);
            assert_eq!(shared.inputs.lock().map(|i| i.len()).unwrap_or(0), 1);
            if shared.opts.queue > 0 {
                panic!("a bug reached by a peer");
            }
            Ok(())
        };
        supervise(&shared, "127.0.0.1:5", listed).await;
        assert_eq!(shared.stats.panics.load(Ordering::Relaxed), 1);
        assert_eq!(shared.stats.bad_peers.load(Ordering::Relaxed), 1);
        assert!(shared.inputs.lock().map(|i| i.is_empty()).unwrap_or(false), "the input left the list as the task unwound");
        supervise(&shared, "127.0.0.1:6", async { Err(PortError::Refused("malformed".into())) }).await;
        assert_eq!(shared.stats.panics.load(Ordering::Relaxed), 1);
        assert_eq!(shared.stats.bad_peers.load(Ordering::Relaxed), 2);
    }
}
