//! A camera that is not there: publishes frames of a checkable test pattern on
//! `mimic/frames/<camera>` at a fixed rate, for trying out and testing subscribers.

use std::time::{Duration, Instant};

use clap::Parser;
use mimic_ipc::frames::FramePublisher;
use mimic_ipc::header::{FrameHeader, PixelFormat};

#[derive(Parser, Debug)]
#[command(name = "mimic-fake-camera", version, about = "Publishes test-pattern frames over iceoryx2 as a camera would (mimic/frames/<camera>).")]
struct Args {
    /// Camera name: the service is mimic/frames/<camera>.
    #[arg(long, default_value = "left")]
    camera: String,
    /// Camera id written in every header.
    #[arg(long, default_value_t = 0)]
    id: u32,
    /// Pixels across, 1 to 16384.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Pixels down, 1 to 16384.
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Row stride in bytes (default: rows tightly packed).
    #[arg(long)]
    stride: Option<u32>,
    /// rgb8, bgr8, rgba8 or mono8.
    #[arg(long, default_value = "rgb8")]
    format: String,
    /// Frames a second.
    #[arg(long, default_value_t = 30.0)]
    rate: f64,
    /// Frames to send, then exit (default: until killed).
    #[arg(long)]
    count: Option<u64>,
    /// For testing subscribers: make every Nth frame's header lie (wrong length,
    /// unknown format, wrong version, in turn).
    #[arg(long)]
    corrupt_every: Option<u64>,
}

fn main() {
    let args = Args::parse();
    if let Err(e) = run(&args) {
        eprintln!("mimic-fake-camera: {e}");
        std::process::exit(1);
    }
}

fn run(args: &Args) -> Result<(), String> {
    let format = PixelFormat::parse(&args.format).ok_or_else(|| format!("--format {}: use rgb8, bgr8, rgba8 or mono8", args.format))?;
    if !(args.rate > 0.0 && args.rate.is_finite()) {
        return Err(format!("--rate {}: must be a positive number of frames a second", args.rate));
    }
    let header = FrameHeader::new(args.width, args.height, args.stride, format, args.id);
    header.check(header.payload_len() as usize).map_err(|e| format!("bad geometry: {e}"))?;
    let len = header.payload_len() as usize;
    let mut camera = FramePublisher::open(&args.camera, len).map_err(|e| e.to_string())?;
    eprintln!(
        "mimic-fake-camera: {} {}x{} {} at {} Hz on {}{}",
        args.camera,
        args.width,
        args.height,
        format.name(),
        args.rate,
        mimic_ipc::PREFIX,
        args.camera
    );
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let start = Instant::now();
    let mut sequence = 0;
    for n in 0.. {
        if args.count.is_some_and(|c| n >= c) {
            break;
        }
        let mut h = header;
        h.capture_ns = 0;
        let sent = match args.corrupt_every.filter(|&k| k > 0 && n % k == k - 1).map(|k| (n / k) % 3) {
            None => camera.publish(h, |px| mimic_tools::pattern::paint(sequence, px)).map(|_| sequence += 1),
            Some(0) => camera.publish_raw(h, len / 2, |_| {}),
            Some(1) => camera.publish_raw(FrameHeader { format: 99, ..h }, len, |_| {}),
            Some(_) => camera.publish_raw(FrameHeader { version: 7, ..h }, len, |_| {}),
        };
        sent.map_err(|e| e.to_string())?;
        let next = start + period.mul_f64((n + 1) as f64);
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    Ok(())
}
