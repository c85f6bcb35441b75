//! `mimic frames`: a look at the camera frames on this host's iceoryx2 system.

use std::time::{Duration, Instant};

use clap::{Args, Subcommand};
use mimic_ipc::frames::FrameSubscriber;

/// Camera frames over iceoryx2 shared memory (services mimic/frames/<camera>).
#[derive(Debug, Args)]
pub struct FramesArgs {
    #[command(subcommand)]
    command: FramesCommand,
}

#[derive(Debug, Subcommand)]
enum FramesCommand {
    /// Every iceoryx2 service on this host, with its pattern, nodes and port limits
    /// (dead nodes are cleaned up first).
    List,
    /// Subscribe to one camera and print, each second, the frame rate, drops,
    /// malformed frames, the frame size and how old frames are when they arrive.
    Stat {
        /// A camera name (`left`) or its service (`mimic/frames/left`).
        service: String,
        /// Stop after this many seconds (default: until Ctrl-C or SIGTERM).
        #[arg(long)]
        seconds: Option<f64>,
        /// Stop after this many frames.
        #[arg(long)]
        count: Option<u64>,
    },
}

pub fn run(args: FramesArgs) -> Result<(), String> {
    match args.command {
        FramesCommand::List => list(),
        FramesCommand::Stat { service, seconds, count } => stat(&service, seconds, count),
    }
}

fn list() -> Result<(), String> {
    // cleans up after dead nodes first, and logs what it did
    let services = mimic_ipc::inspect::services().map_err(|e| e.to_string())?;
    if services.is_empty() {
        println!("no services: no camera or other iceoryx2 program is running on this host");
        return Ok(());
    }
    println!("{:<40} {:<18} {:>6} {:>5} {:>11} {:>12}", "service", "pattern", "nodes", "dead", "publishers", "subscribers");
    let count = |n: Option<usize>| n.map_or("-".to_string(), |n| n.to_string());
    for s in services {
        // For an event service the columns hold its notifiers and listeners.
        println!("{:<40} {:<18} {:>6} {:>5} {:>11} {:>12}", s.name, s.pattern, s.nodes, s.dead_nodes, count(s.senders), count(s.receivers));
    }
    Ok(())
}

/// How many publishers the frame service of `camera` has (0 when there is no such service).
fn publishers(camera: &str) -> usize {
    let name = format!("{}{camera}", mimic_ipc::PREFIX);
    mimic_ipc::inspect::services().ok().and_then(|list| list.into_iter().find(|s| s.name == name && s.senders.is_some())).and_then(|s| s.senders).unwrap_or(0)
}

fn stat(service: &str, seconds: Option<f64>, count: Option<u64>) -> Result<(), String> {
    let camera = service.strip_prefix(mimic_ipc::PREFIX).unwrap_or(service);
    let service = format!("{}{camera}", mimic_ipc::PREFIX);
    if publishers(camera) == 0 {
        eprintln!("mimic frames stat: no publisher on {service} yet: waiting for one (is the camera running? `mimic frames list` shows what is)");
    }
    let mut sub = FrameSubscriber::open(camera).map_err(|e| e.to_string())?;
    // Ctrl-C or SIGTERM ends it as the limits do: its iceoryx2 node closed, not left dead
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let raised = stop.clone();
    super::on_signal(move || raised.store(true, std::sync::atomic::Ordering::Relaxed));
    let end = seconds.map(|s| Instant::now() + Duration::from_secs_f64(s.max(0.0)));
    let mut window = (Instant::now(), 0u64, 0u64);
    let mut ages_us: Vec<u64> = Vec::new();
    let mut size = String::from("-");
    println!("{:>8} {:>10} {:>8} {:>10} {:<26} {:>12}", "rate Hz", "frames", "dropped", "malformed", "size", "age p50 us");
    loop {
        let stopped = stop.load(std::sync::atomic::Ordering::Relaxed);
        if stopped || end.is_some_and(|e| Instant::now() >= e) || count.is_some_and(|c| sub.stats().delivered >= c) {
            break;
        }
        let latest = match sub.latest(Duration::from_millis(100)) {
            Ok(f) => f,
            // the signal interrupts iceoryx2's wait, which reports a failure: it is the stop
            Err(_) if raised_within(&stop, Duration::from_millis(200)) => break,
            Err(e) => return Err(e.to_string()),
        };
        if let Some(f) = latest {
            let h = f.header();
            ages_us.push(mimic_ipc::header::monotonic_ns().saturating_sub(h.capture_ns) / 1000);
            size = format!("{}x{} {} ({} B)", h.width, h.height, f.format().name(), f.pixels().len());
        }
        // Rows of zeros say nothing until a first frame has come.
        if window.0.elapsed() >= Duration::from_secs(1) && sub.stats().delivered > 0 {
            print_window(&sub, &mut window, &mut ages_us, &size);
        }
    }
    if sub.stats().delivered == 0 {
        let waited = seconds.map_or(String::new(), |s| format!(" in {s} s"));
        return Err(format!("no frame arrived on {service}{waited} ({} publisher(s))", publishers(camera)));
    }
    print_window(&sub, &mut window, &mut ages_us, &size);
    Ok(())
}

/// Whether `flag` is raised, or is within `wait`.
fn raised_within(flag: &std::sync::atomic::AtomicBool, wait: Duration) -> bool {
    let end = Instant::now() + wait;
    while !flag.load(std::sync::atomic::Ordering::Relaxed) {
        if Instant::now() >= end {
            return false;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    true
}

fn print_window(sub: &FrameSubscriber, window: &mut (Instant, u64, u64), ages_us: &mut Vec<u64>, size: &str) {
    let s = sub.stats();
    let secs = window.0.elapsed().as_secs_f64().max(1e-9);
    let rate = (s.delivered + s.dropped - window.1 - window.2) as f64 / secs;
    ages_us.sort_unstable();
    let age = ages_us.get(ages_us.len() / 2).map_or("-".to_string(), |a| a.to_string());
    println!("{rate:>8.1} {:>10} {:>8} {:>10} {size:<26} {age:>12}", s.delivered, s.dropped, s.malformed);
    *window = (Instant::now(), s.delivered, s.dropped);
    ages_us.clear();
}
