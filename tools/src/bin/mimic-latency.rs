//! Frame latency from one process to another, over iceoryx2 shared memory and
//! over mimic's own YARP tcp port on loopback, in one run, beside the floor: a
//! bare wake-up of the kind iceoryx2's events use (a unix datagram carrying
//! only the stamp), which no transport between two processes can beat.
//!
//! The tool subscribes, then starts a copy of itself as the publisher. Each frame
//! is written in full, stamped with CLOCK_MONOTONIC (the same clock in every
//! process) just before it is sent, and timed on arrival.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use bytes::{BufMut, BytesMut};
use clap::{Parser, Subcommand, ValueEnum};
use hdrhistogram::Histogram;
use mimic_ipc::frames::{FramePublisher, FrameSubscriber};
use mimic_ipc::header::{monotonic_ns, FrameHeader, PixelFormat, MAX_SIDE};
use mimic_protocol::bottle::{encode_item, encode_mixed_head, skim, tag, Limits, Value};
use mimic_protocol::name::NameServer;
use mimic_protocol::port::{Port, PortOptions};
use mimic_tools::chain::histogram;
use mimic_tools::round_trip;

#[derive(Parser, Debug)]
#[command(name = "mimic-latency", version, about = "Measures frame latency between two processes on this host.")]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Publisher and subscriber in two processes; prints p50/p90/p99/p99.9/max in
    /// microseconds and the frames lost, per transport, and each p50 and p99 as a
    /// multiple of the wake-up floor measured in the same run. The YARP transport
    /// needs a yarpserver (found through yarp.conf, or --name-server).
    #[command(allow_negative_numbers = true)]
    Transport(TransportArgs),
    /// Stereo frames into a running `mimic daemon`, timed to the tracks it writes on
    /// <daemon>/tracks:o: p50/p90/p99/p99.9/max per camera, frames lost, the daemon's CPU and RSS;
    /// with --do, each do to its first waypoint at the robot.
    #[command(allow_negative_numbers = true)]
    Chain(Box<mimic_tools::chain::ChainArgs>),
    /// The floor under a YARP tcp round trip: 16 bytes asked and SIZE bytes answered over a
    /// bare loopback TCP connection between this process and a copy of it; prints
    /// p50/p90/p99/max in microseconds per size (`tools/yarp-latency-pairs.sh` puts it
    /// beside real YARP and mimic).
    RoundTrip {
        /// blocking: both processes block on the socket (the bare floor); tokio: both
        /// await it on a one-thread tokio runtime, the runtime mimic's ports run on.
        #[arg(long, value_enum, default_value = "blocking")]
        wait: round_trip::Wait,
        /// Answer sizes in bytes.
        #[arg(long, value_delimiter = ',', default_value = "1000,230400,921600")]
        size: Vec<usize>,
        /// Round trips a size.
        #[arg(long, default_value_t = 1000)]
        frames: usize,
        /// One JSON object per size instead of a table.
        #[arg(long)]
        json: bool,
        /// Hold the asking process to CPU C and the answering one to S (0,0: one
        /// core; 0,1: two). Unset, the scheduler places them; on a VM a wake-up
        /// from another vCPU can cost tens of microseconds, so the placement can
        /// decide the figure.
        #[arg(long, value_name = "C,S", value_parser = cpu_pair)]
        cpus: Option<(usize, usize)>,
    },
    /// The answering half of `round-trip`.
    #[command(hide = true)]
    Echo {
        #[arg(long, value_enum, default_value = "blocking")]
        wait: round_trip::Wait,
        #[arg(long)]
        cpu: Option<usize>,
    },
    /// The publishing half (started by `transport`).
    #[command(hide = true)]
    Publish {
        #[arg(long)]
        transport: Transport,
        #[arg(long)]
        target: String,
        #[command(flatten)]
        load: Load,
        #[arg(long)]
        name_server: Option<String>,
    },
}

#[derive(clap::Args, Debug, Clone)]
struct Load {
    /// Bytes a frame (921600 is a 640x480 rgb8 image).
    #[arg(long, default_value_t = 921_600)]
    size: usize,
    /// Frames a second.
    #[arg(long, default_value_t = 30.0)]
    rate: f64,
    /// Frames to send.
    #[arg(long, default_value_t = 1000)]
    count: u64,
}

#[derive(clap::Args, Debug)]
struct TransportArgs {
    /// Transports to measure, one after the other; `wakeup` is the floor, a bare
    /// unix datagram of 8 bytes (the stamp) from one process to the other.
    #[arg(long, value_delimiter = ',', default_value = "wakeup,iceoryx2,yarp")]
    transport: Vec<Transport>,
    #[command(flatten)]
    load: Load,
    /// One JSON object per transport instead of a table.
    #[arg(long)]
    json: bool,
    /// The name server for the YARP transport (HOST:PORT; default: the one YARP's
    /// configuration names, as `mimic yarp` finds it).
    #[arg(long, value_name = "HOST:PORT")]
    name_server: Option<String>,
    /// Also measure iceoryx2 with the subscriber spinning on its queue instead of
    /// sleeping on the event (`iceoryx2-spin`): a core traded for the wake-up.
    #[arg(long)]
    busy_wait: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Transport {
    Wakeup,
    Iceoryx2,
    #[value(name = "iceoryx2-spin")]
    Iceoryx2Spin,
    Yarp,
}

impl Transport {
    fn name(self) -> &'static str {
        match self {
            Transport::Wakeup => "wakeup",
            Transport::Iceoryx2 => "iceoryx2",
            Transport::Iceoryx2Spin => "iceoryx2-spin",
            Transport::Yarp => "yarp",
        }
    }
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Cmd::Transport(args) => transport(&args),
        Cmd::Chain(args) => mimic_tools::chain::run(&args),
        Cmd::RoundTrip { wait, size, frames, json, cpus } => round_trip(wait, &size, frames, json, cpus),
        Cmd::Echo { wait, cpu } => cpu.map_or(Ok(()), round_trip::pin_to).and_then(|()| round_trip::serve(wait)),
        Cmd::Publish { transport, target, load, name_server } => match transport {
            Transport::Wakeup => publish_wakeup(&target, &load),
            Transport::Iceoryx2 | Transport::Iceoryx2Spin => publish_iceoryx2(&target, &load),
            Transport::Yarp => runtime().and_then(|rt| rt.block_on(publish_yarp(&target, &load, name_server.as_deref()))),
        },
    };
    if let Err(e) = result {
        eprintln!("mimic-latency: {e}");
        std::process::exit(1);
    }
}

fn runtime() -> Result<tokio::runtime::Runtime, String> {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().map_err(|e| e.to_string())
}

/// What one transport measured.
struct Report {
    transport: Transport,
    hist: Histogram<u64>,
    received: u64,
    lost: u64,
}

fn transport(args: &TransportArgs) -> Result<(), String> {
    if !(args.load.rate > 0.0 && args.load.rate.is_finite()) || args.load.size == 0 || args.load.count == 0 {
        return Err("--size, --rate and --count must be positive".into());
    }
    // refused here, not by the child that would publish it after the run has begun
    let side = MAX_SIDE as usize;
    if mono_width(args.load.size).is_none() {
        return Err(format!("--size {} is no image of at most {side} x {side} pixels (one byte a pixel)", args.load.size));
    }
    let cap = PortOptions::default().max_message - 1024;
    if args.transport.contains(&Transport::Yarp) && args.load.size > cap {
        return Err(format!("--size {} is over what a YARP message carries here ({cap} bytes)", args.load.size));
    }
    let ns = args.name_server.as_deref();
    // Checked before anything is measured, so that a missing name server skips YARP
    // with a note instead of throwing away what the other transports measured.
    let mut transports = args.transport.clone();
    if args.busy_wait && !transports.contains(&Transport::Iceoryx2Spin) {
        let at = transports.iter().position(|t| *t == Transport::Iceoryx2).map_or(transports.len(), |i| i + 1);
        transports.insert(at, Transport::Iceoryx2Spin);
    }
    if transports.contains(&Transport::Yarp) {
        if let Err(e) = runtime()?.block_on(yarp_ready(ns)) {
            eprintln!("mimic-latency: yarp skipped: {e}");
            transports.retain(|t| *t != Transport::Yarp);
        }
    }
    let mut reports = Vec::new();
    for t in transports {
        reports.push(match t {
            Transport::Wakeup => measure_wakeup(&args.load)?,
            Transport::Iceoryx2 => measure_iceoryx2(&args.load, false)?,
            Transport::Iceoryx2Spin => measure_iceoryx2(&args.load, true)?,
            Transport::Yarp => runtime()?.block_on(measure_yarp(&args.load, ns))?,
        });
    }
    if !args.json {
        println!("{} frames of {} B at {} Hz, microseconds from send to receipt", args.load.count, args.load.size, args.load.rate);
        println!(
            "{:<14} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>6} {:>14}",
            "transport", "p50", "p90", "p99", "p99.9", "max", "received", "lost", "x floor p50/99"
        );
    }
    let quantile = |r: &Report, p: f64| r.hist.value_at_quantile(p) as f64 / 1000.0;
    let floor = reports.iter().find(|r| r.transport == Transport::Wakeup && r.received > 0).map(|r| (quantile(r, 0.5), quantile(r, 0.99)));
    for r in &reports {
        let q = |p: f64| quantile(r, p);
        let max = r.hist.max() as f64 / 1000.0;
        let ratio = floor.filter(|_| r.transport != Transport::Wakeup && r.received > 0).map(|(f50, f99)| (q(0.5) / f50, q(0.99) / f99));
        if args.json {
            let ratio = ratio.map_or(String::new(), |(a, b)| format!(",\"p50_over_floor\":{a:.2},\"p99_over_floor\":{b:.2}"));
            println!(
                "{{\"transport\":\"{}\",\"size\":{},\"rate\":{},\"count\":{},\"p50_us\":{:.1},\"p90_us\":{:.1},\"p99_us\":{:.1},\"p999_us\":{:.1},\"max_us\":{:.1},\"received\":{},\"lost\":{}{ratio}}}",
                r.transport.name(), args.load.size, args.load.rate, args.load.count, q(0.5), q(0.9), q(0.99), q(0.999), max, r.received, r.lost
            );
        } else {
            let ratio = ratio.map_or(String::new(), |(a, b)| format!("{a:.2} / {b:.2}"));
            println!(
                "{:<14} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>9} {:>6} {:>14}",
                r.transport.name(),
                q(0.5),
                q(0.9),
                q(0.99),
                q(0.999),
                max,
                r.received,
                r.lost,
                ratio
            );
        }
    }
    Ok(())
}

/// `C,S`: two CPU numbers.
fn cpu_pair(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("{s:?}: want two CPU numbers, C,S (e.g. 0,1)");
    let (c, rest) = s.split_once(',').ok_or_else(bad)?;
    Ok((c.trim().parse().map_err(|_| bad())?, rest.trim().parse().map_err(|_| bad())?))
}

fn round_trip(wait: round_trip::Wait, sizes: &[usize], frames: usize, json: bool, cpus: Option<(usize, usize)>) -> Result<(), String> {
    if frames == 0 {
        return Err("--frames must be positive".into());
    }
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut server = Command::new(exe);
    server.args(["echo", "--wait", wait.name()]);
    if let Some((c, s)) = cpus {
        round_trip::pin_to(c)?;
        server.args(["--cpu", &s.to_string()]);
    }
    let all = round_trip::measure(&mut server, sizes, frames, wait)?;
    if !json {
        println!("{frames} round trips a size over bare loopback tcp ({}), microseconds", wait.name());
        println!("{:>10} {:>8} {:>8} {:>8} {:>8}", "size B", "p50", "p90", "p99", "max");
    }
    for (size, times) in sizes.iter().zip(all) {
        let mut hist = histogram()?;
        for &t in &times {
            let _ = hist.record(t.max(1));
        }
        let q = |p: f64| hist.value_at_quantile(p) as f64 / 1000.0;
        let max = hist.max() as f64 / 1000.0;
        if json {
            println!(
                "{{\"wait\":\"{}\",\"size\":{size},\"frames\":{frames},\"p50_us\":{:.1},\"p90_us\":{:.1},\"p99_us\":{:.1},\"max_us\":{max:.1}}}",
                wait.name(),
                q(0.5),
                q(0.9),
                q(0.99)
            );
        } else {
            println!("{size:>10} {:>8.1} {:>8.1} {:>8.1} {max:>8.1}", q(0.5), q(0.9), q(0.99));
        }
    }
    Ok(())
}

fn publisher(transport: Transport, target: &str, load: &Load, name_server: Option<&str>) -> Result<Child, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut c = Command::new(exe);
    c.args(["publish", "--transport", transport.name(), "--target", target]).args([
        "--size",
        &load.size.to_string(),
        "--rate",
        &load.rate.to_string(),
        "--count",
        &load.count.to_string(),
    ]);
    if let Some(ns) = name_server {
        c.args(["--name-server", ns]);
    }
    c.stdout(Stdio::null()).spawn().map_err(|e| format!("cannot start the publisher: {e}"))
}

/// How long the subscriber waits for a frame before it decides the publisher is done.
fn idle(load: &Load) -> Duration {
    Duration::from_secs_f64((10.0 / load.rate).max(2.0))
}

fn measure_iceoryx2(load: &Load, spin: bool) -> Result<Report, String> {
    let camera = format!("latency-{}", std::process::id());
    let mut sub = FrameSubscriber::open(&camera).map_err(|e| e.to_string())?;
    let transport = if spin { Transport::Iceoryx2Spin } else { Transport::Iceoryx2 };
    let mut child = publisher(transport, &camera, load, None)?;
    let mut hist = histogram()?;
    let mut started = false;
    loop {
        // The first frame may take as long as the publisher takes to start.
        let wait = if started { idle(load) } else { Duration::from_secs(20) };
        let frame = if spin { sub.next_spinning(wait, Duration::ZERO) } else { sub.latest(wait) };
        match frame.map_err(|e| e.to_string())? {
            Some(f) => {
                let now = monotonic_ns();
                let _ = hist.record(now.saturating_sub(f.header().capture_ns).max(1));
                started = true;
                if f.header().sequence + 1 >= load.count {
                    break;
                }
            }
            None => break,
        }
    }
    let _ = child.wait();
    let received = hist.len();
    Ok(Report { transport, hist, received, lost: load.count.saturating_sub(received) })
}

/// The floor: the subscriber asleep in `recv` on a unix datagram socket, the
/// publisher sending it 8 bytes (sequence and stamp, nothing else).
fn measure_wakeup(load: &Load) -> Result<Report, String> {
    let dir = std::env::temp_dir().join(format!("mimic-latency-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let path = dir.join("wakeup.sock");
    let socket = std::os::unix::net::UnixDatagram::bind(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let target = path.to_string_lossy().into_owned();
    let result = (|| {
        let mut child = publisher(Transport::Wakeup, &target, load, None)?;
        let mut hist = histogram()?;
        let mut started = false;
        let mut buf = [0u8; 16];
        loop {
            let wait = if started { idle(load) } else { Duration::from_secs(20) };
            socket.set_read_timeout(Some(wait)).map_err(|e| e.to_string())?;
            let Ok(16) = socket.recv(&mut buf) else { break };
            let now = monotonic_ns();
            let [seq, stamp] = [0, 8].map(|at| u64::from_le_bytes(buf[at..at + 8].try_into().unwrap_or_default()));
            let _ = hist.record(now.saturating_sub(stamp).max(1));
            started = true;
            if seq + 1 >= load.count {
                break;
            }
        }
        let _ = child.wait();
        let received = hist.len();
        Ok(Report { transport: Transport::Wakeup, hist, received, lost: load.count.saturating_sub(received) })
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result
}

fn publish_wakeup(path: &str, load: &Load) -> Result<(), String> {
    let socket = std::os::unix::net::UnixDatagram::unbound().map_err(|e| e.to_string())?;
    socket.connect(path).map_err(|e| format!("{path}: {e}"))?;
    paced(load, |n| {
        let mut msg = [0u8; 16];
        msg[..8].copy_from_slice(&n.to_le_bytes());
        msg[8..].copy_from_slice(&monotonic_ns().to_le_bytes());
        socket.send(&msg).map(|_| ()).map_err(|e| format!("{path}: {e}"))
    })
}

fn publish_iceoryx2(camera: &str, load: &Load) -> Result<(), String> {
    let side = MAX_SIDE as usize;
    let Some(width) = mono_width(load.size) else { return Err(format!("--size {} is no image of at most {side} x {side} pixels", load.size)) };
    let mut publisher = FramePublisher::open(camera, load.size).map_err(|e| e.to_string())?;
    // Give the subscriber's side a moment to see the new publisher.
    std::thread::sleep(Duration::from_millis(200));
    let header = FrameHeader::new(width as u32, (load.size / width) as u32, None, PixelFormat::Mono8, 0);
    paced(load, |n| publisher.publish(header, |px| px.fill(n as u8)).map(|_| ()).map_err(|e| e.to_string()))
}

/// The width of a mono image of exactly `size` bytes, each side within what a frame may have.
fn mono_width(size: usize) -> Option<usize> {
    let side = MAX_SIDE as usize;
    if size > side * side {
        return None;
    }
    (1..=side.min(size)).rev().find(|w| size.is_multiple_of(*w) && size / w <= side)
}

/// Calls `send` `load.count` times at `load.rate`.
fn paced(load: &Load, mut send: impl FnMut(u64) -> Result<(), String>) -> Result<(), String> {
    let period = Duration::from_secs_f64(1.0 / load.rate);
    let start = Instant::now();
    for n in 0..load.count {
        send(n)?;
        std::thread::sleep((start + period.mul_f64((n + 1) as f64)).saturating_duration_since(Instant::now()));
    }
    Ok(())
}

fn name_server(addr: Option<&str>) -> Result<NameServer, String> {
    NameServer::locate(addr, None).map_err(|e| format!("the YARP transport needs a name server: {e}"))
}

/// Whether the YARP transport can run: a name server found and answering.
async fn yarp_ready(addr: Option<&str>) -> Result<(), String> {
    let ns = name_server(addr)?;
    ns.list().await.map(|_| ()).map_err(|e| format!("the YARP transport needs a name server: {e}"))
}

async fn measure_yarp(load: &Load, ns_addr: Option<&str>) -> Result<Report, String> {
    let ns = name_server(ns_addr)?;
    let name = format!("/mimic-latency/{}/in", std::process::id());
    let opts = PortOptions { inbox: 4, ..PortOptions::default() };
    let (port, mut inbox) = Port::open(&name, ns, opts).await.map_err(|e| e.to_string())?;
    let mut child = publisher(Transport::Yarp, &name, load, ns_addr)?;
    let mut hist = histogram()?;
    let limits = Limits::default();
    let mut started = false;
    loop {
        let wait = if started { idle(load) } else { Duration::from_secs(20) };
        let Ok(Some(m)) = tokio::time::timeout(wait, inbox.recv()).await else { break };
        let now = monotonic_ns();
        let Ok((items, _)) = skim(&m.payload, &limits) else { continue };
        let number = |i: usize| items.get(i).and_then(|it| it.value(&limits).ok()).and_then(|v| v.as_i64());
        let (Some(seq), Some(stamp)) = (number(0), number(1)) else { continue };
        let _ = hist.record(now.saturating_sub(stamp as u64).max(1));
        started = true;
        if seq as u64 + 1 >= load.count {
            break;
        }
    }
    let _ = child.wait();
    port.close().await.map_err(|e| e.to_string())?;
    let received = hist.len();
    Ok(Report { transport: Transport::Yarp, hist, received, lost: load.count.saturating_sub(received) })
}

async fn publish_yarp(target: &str, load: &Load, ns_addr: Option<&str>) -> Result<(), String> {
    let ns = name_server(ns_addr)?;
    let (port, _inbox) = Port::open(&format!("{target}-source"), ns, PortOptions::default()).await.map_err(|e| e.to_string())?;
    port.connect(target).await.map_err(|e| e.to_string())?;
    let period = Duration::from_secs_f64(1.0 / load.rate);
    let start = tokio::time::Instant::now();
    for n in 0..load.count {
        // (sequence, stamp, pixels): pixels written into the message, then the stamp.
        let mut msg = BytesMut::with_capacity(load.size + 64);
        encode_mixed_head(3, &mut msg);
        encode_item(&Value::Int64(n as i64), &mut msg);
        encode_item(&Value::Int64(0), &mut msg);
        let stamp_at = msg.len() - 8;
        msg.put_i32_le(tag::BLOB);
        msg.put_i32_le(load.size as i32);
        msg.put_bytes(n as u8, load.size);
        msg[stamp_at..stamp_at + 8].copy_from_slice(&(monotonic_ns() as i64).to_le_bytes());
        port.write_bytes(msg.freeze(), None);
        tokio::time::sleep_until(start + period.mul_f64((n + 1) as f64)).await;
    }
    port.close().await.map_err(|e| e.to_string())
}
