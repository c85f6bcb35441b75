//! A camera that is not there: publishes frames of a checkable test pattern on
//! `mimic/frames/<camera>` at a fixed rate, for trying out and testing subscribers;
//! or, with `--scene`, a stereo pair of a rendered scene (`mimic_tools::scene`)
//! on `mimic/frames/left` and `mimic/frames/right`, one capture stamp a pair.

use std::time::{Duration, Instant};

use clap::Parser;
use mimic_ipc::frames::FramePublisher;
use mimic_ipc::header::{FrameHeader, PixelFormat};

#[derive(Parser, Debug)]
#[command(
    name = "mimic-fake-camera",
    version,
    allow_negative_numbers = true,
    about = "Publishes test-pattern frames over iceoryx2 as a camera would (mimic/frames/<camera>), or a rendered stereo scene with --scene."
)]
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
    /// rgb8, bgr8, rgba8 or mono8 (the daemon tracks all but rgba8, which it counts as malformed).
    #[arg(long, default_value = "rgb8")]
    format: String,
    /// Frames (or stereo pairs) a second: 30 for the test pattern, 20 for a scene; with a
    /// scene, 0 renders and publishes as fast as it can (the demonstration is then timed
    /// as at 20 Hz).
    #[arg(long)]
    rate: Option<f64>,
    /// Frames (with a scene, stereo pairs) to send, then exit (default: until killed). A
    /// scene camera held up skips the slots it missed, so that this can take longer
    /// than count / rate.
    #[arg(long)]
    count: Option<u64>,
    /// For testing subscribers: make every Nth frame's header lie (wrong length,
    /// unknown format, wrong version, in turn).
    #[arg(long)]
    corrupt_every: Option<u64>,
    /// Render this scene (JSON, version 1, docs/files.md) through a stereo rig with the
    /// iCub's lenses and publish both cameras, left and right, with one capture stamp a
    /// pair (at 20 Hz unless --rate says otherwise). Its demonstration, if it has one,
    /// starts --demo-at seconds after start.
    #[arg(long, value_name = "FILE")]
    scene: Option<std::path::PathBuf>,
    /// The two cameras' names in scene mode (services mimic/frames/<name>).
    #[arg(long, value_name = "LEFT,RIGHT", default_value = "left,right")]
    pair: String,
    /// Seconds from start to the scene's scripted demonstration.
    #[arg(long, default_value_t = 1.0)]
    demo_at: f64,
    /// Play the demonstration again and again, a second apart.
    #[arg(long = "loop")]
    repeat: bool,
    /// Render the hand of a robot: the position its Cartesian controller's state:o gives
    /// (e.g. /icub/cartesianController/left_arm/state:o); what it draws on a board (within
    /// 3 mm of its plane) stays drawn.
    #[arg(long, value_name = "PORT")]
    follow: Option<String>,
    /// Where the scene's pairs go: iceoryx2 (mimic/frames/...), yarp (the image ports of
    /// --yarp-pair) or both.
    #[arg(long, default_value = "iceoryx2", value_parser = ["iceoryx2", "yarp", "both"])]
    transport: String,
    /// The YARP image ports of the pair, as the iCub names its cameras.
    #[arg(long, value_name = "LEFT,RIGHT", default_value = "/icub/cam/left,/icub/cam/right")]
    yarp_pair: String,
    /// Open the RPC port <NAME>/rpc (also opened with --follow or a YARP transport), which
    /// takes: board NAME x y z roll pitch yaw size | demo CELL [BOARD] | reach PERSON |
    /// show BOARD | mark CELL [BOARD] (an opponent's cross) | clear | help. Each is answered
    /// once the next frame has carried it out: [ok], or [fail] and why (no such board).
    #[arg(long)]
    rpc: bool,
    /// Show only this board at start (`show BOARD` on the RPC port changes it).
    #[arg(long, value_name = "BOARD")]
    show: Option<String>,
    /// The prefix of the camera's own ports.
    #[arg(long, default_value = "/mimic-fake-camera")]
    name: String,
    /// The name server (HOST:PORT) for the YARP ports; default: YARP's configuration.
    #[arg(long, value_name = "HOST:PORT")]
    name_server: Option<String>,
    /// Write the calibration the scene renders with into DIR (icubEyes.ini, and
    /// cameraToRoot.ini with the left camera's pose in the root frame) and exit.
    #[arg(long, value_name = "DIR")]
    write_calibration: Option<std::path::PathBuf>,
}

fn main() {
    mimic_tools::log_to_stderr();
    let args = Args::parse();
    if let Err(e) = run(&args) {
        eprintln!("mimic-fake-camera: {e}");
        std::process::exit(1);
    }
}

fn run(args: &Args) -> Result<(), String> {
    if args.scene.is_some() || args.write_calibration.is_some() {
        // what shapes the test pattern's frames: a scene renders rgb8 at its rig's size
        let pattern_only = [(args.format != "rgb8", "--format"), (args.corrupt_every.is_some(), "--corrupt-every"), (args.stride.is_some(), "--stride")];
        if let Some((_, flag)) = pattern_only.iter().find(|f| f.0) {
            return Err(format!("{flag} shapes the test pattern's frames; a scene renders tightly packed rgb8, at 640x480"));
        }
        return scene(args);
    }
    let format = PixelFormat::parse(&args.format).ok_or_else(|| format!("--format {}: use rgb8, bgr8, rgba8 or mono8", args.format))?;
    let rate = args.rate.unwrap_or(30.0);
    if !(rate > 0.0 && rate.is_finite()) {
        return Err(format!("--rate {rate}: must be a positive number of frames a second"));
    }
    let header = FrameHeader::new(args.width, args.height, args.stride, format, args.id);
    header.check(header.payload_len() as usize).map_err(|e| format!("bad geometry: {e}"))?;
    let len = header.payload_len() as usize;
    let mut camera = FramePublisher::open(&args.camera, len).map_err(|e| e.to_string())?;
    eprintln!("mimic-fake-camera: {} {}x{} {} at {} Hz on {}{}", args.camera, args.width, args.height, format.name(), rate, mimic_ipc::PREFIX, args.camera);
    let period = Duration::from_secs_f64(1.0 / rate);
    let start = Instant::now();
    let mut sequence = 0;
    let stop = mimic_tools::stop_flag("mimic-fake-camera");
    for n in 0.. {
        if args.count.is_some_and(|c| n >= c) || stop.load(std::sync::atomic::Ordering::Relaxed) {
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

/// The scene mode: a stereo pair of the scene every period.
/// The board a request names, or the first one, when the scene has it.
fn board_of(scene: &mimic_tools::scene::SceneFile, name: Option<&str>) -> Result<mimic_tools::scene::Board, String> {
    scene.board_named(name).ok_or_else(|| {
        let names: Vec<&str> = scene.boards.iter().map(|b| b.name.as_str()).collect();
        format!("no board {}; the scene has {}", name.unwrap_or("at all"), if names.is_empty() { "none".into() } else { names.join(", ") })
    })
}

fn scene(args: &Args) -> Result<(), String> {
    use mimic_tools::scene::{circle_demo, reach_demo, render, Ball, SceneFile, View, HAND};
    let scene = match &args.scene {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|e| format!("--scene {}: {e}", path.display()))?;
            SceneFile::parse(&text).map_err(|e| format!("--scene {}: {e}", path.display()))?
        }
        None => SceneFile::parse(r#"{"version": 1}"#)?,
    };
    let rig = scene.rig();
    if let Some(dir) = &args.write_calibration {
        std::fs::create_dir_all(dir).map_err(|e| format!("--write-calibration {}: {e}", dir.display()))?;
        for (name, text) in [("icubEyes.ini", rig.icub_eyes_ini()), ("cameraToRoot.ini", rig.camera_to_root_ini())] {
            std::fs::write(dir.join(name), text).map_err(|e| format!("{}: {e}", dir.join(name).display()))?;
        }
        eprintln!("mimic-fake-camera: wrote icubEyes.ini and cameraToRoot.ini in {}", dir.display());
        return Ok(());
    }
    let asked = args.rate.unwrap_or(20.0);
    if !(asked >= 0.0 && asked.is_finite()) {
        return Err(format!("--rate {asked}: must be a number of pairs a second, or 0 for as fast as it can"));
    }
    let unthrottled = asked == 0.0;
    let rate = if unthrottled { 20.0 } else { asked };
    let mut scene = scene;
    // the frames of a scripted person, and whether an arm hides the hand on the way
    let mut demo = scene.demo.as_ref().and_then(|d| scene.board_named(d.board.as_deref()).map(|b| (circle_demo(&b, d.cell, rate, 0.001), true)));
    let yarp = args.transport != "iceoryx2";
    let shm = args.transport != "yarp";
    let mut link = if yarp || args.rpc || args.follow.is_some() {
        let pair = args.yarp_pair.split_once(',').ok_or_else(|| format!("--yarp-pair {:?}: expected LEFT,RIGHT", args.yarp_pair))?;
        Some(mimic_tools::camera_link::Link::start(args.name_server.as_deref(), &args.name, args.follow.as_deref(), yarp.then_some(pair))?)
    } else {
        None
    };
    let header = FrameHeader::new(rig.width, rig.height, None, PixelFormat::Rgb8, args.id);
    header.check(header.payload_len() as usize).map_err(|e| format!("bad geometry: {e}"))?;
    let len = header.payload_len() as usize;
    let (l, r) = args.pair.split_once(',').ok_or_else(|| format!("--pair {:?}: expected LEFT,RIGHT", args.pair))?;
    let mut publishers =
        if shm { Some((FramePublisher::open(l, len).map_err(|e| e.to_string())?, FramePublisher::open(r, len).map_err(|e| e.to_string())?)) } else { None };
    let (mut lpx, mut rpx) = (vec![0u8; len], vec![0u8; len]);
    let pace = if unthrottled { "as fast as it can".to_string() } else { format!("at {rate} Hz") };
    eprintln!("mimic-fake-camera: scene {}x{} {pace} on {p}{l} and {p}{r}", rig.width, rig.height, p = mimic_ipc::PREFIX);
    let period = Duration::from_secs_f64(1.0 / rate);
    let mut first_demo_frame = (args.demo_at.max(0.0) * rate).round() as u64;
    let mut view = View::default();
    let mut shown = args.show.clone();
    let start = Instant::now();
    // `n` is the frame's slot in the scene's clock (start + n periods), `sent` the pairs sent
    let (mut n, mut sent) = (0u64, 0u64);
    let stop = mimic_tools::stop_flag("mimic-fake-camera");
    while args.count.is_none_or(|c| sent < c) && !stop.load(std::sync::atomic::Ordering::Relaxed) {
        let (robot_hand, requests) = link.as_ref().map(|l| l.take()).unwrap_or_default();
        for asked in requests {
            use mimic_tools::camera_link::SceneRequest;
            let outcome = match &asked.request {
                SceneRequest::Board { name, center, rotation_deg, size } => {
                    let b = mimic_tools::scene::NamedBoard { name: name.clone(), center: *center, rotation_deg: *rotation_deg, size: *size };
                    match scene.boards.iter_mut().find(|x| x.name == *name) {
                        Some(x) => *x = b,
                        None => scene.boards.push(b),
                    }
                    Ok(())
                }
                SceneRequest::Demo { cell, board: name } => board_of(&scene, name.as_deref()).map(|b| {
                    demo = Some((circle_demo(&b, *cell, rate, 0.001), true));
                    first_demo_frame = n;
                }),
                SceneRequest::Reach { person } => {
                    let person = *person;
                    if let Some(r) = &scene.reach {
                        let target = scene.markers.iter().find(|m| m.name == r.to).map(|m| nalgebra::Point3::from(m.pos)).unwrap_or_default();
                        let from = nalgebra::Point3::from(r.from);
                        // short of the target, on the side the hand comes from
                        let mut back = from - target;
                        back.z = 0.0;
                        let to = target + back.try_normalize(1e-9).unwrap_or_default() * r.short;
                        let frames = reach_demo(from, to, r.via.map(nalgebra::Point3::from), person, rate);
                        demo = Some((frames.into_iter().map(|p| (p, false)).collect(), false));
                        first_demo_frame = n;
                        Ok(())
                    } else {
                        Err(format!("reach {person}: the scene has no reach to script"))
                    }
                }
                SceneRequest::Clear => {
                    view.ink.clear();
                    Ok(())
                }
                SceneRequest::Show { board: name } => board_of(&scene, Some(name)).map(|_| shown = Some(name.clone())),
                SceneRequest::Mark { cell, board: name } => board_of(&scene, name.as_deref().or(shown.as_deref())).map(|b| view.ink.extend(b.cross(*cell))),
                // the port answers it
                SceneRequest::Help => Ok(()),
            };
            if let Err(e) = &outcome {
                eprintln!("mimic-fake-camera: {e}");
            }
            asked.answer(outcome);
        }
        view.balls = scene.still_of(shown.as_deref());
        let mut scripted = false;
        if let Some((frames, hides)) = &demo {
            // a demonstration, then a second's pause before the next when looping
            let cycle = frames.len() as u64 + rate as u64;
            let k = n.checked_sub(first_demo_frame).map(|k| if args.repeat { k % cycle } else { k });
            if let Some((p, down)) = k.and_then(|k| frames.get(k as usize)) {
                if *down {
                    view.ink.push(*p);
                }
                // the hand is hidden for a few frames of the approach, as by an arm
                let hidden = *hides && k.is_some_and(|k| (12..15).contains(&k));
                if !hidden {
                    view.balls.push(Ball { center: *p, radius: 0.008, color: HAND });
                }
                scripted = true;
            }
            if k.is_some_and(|k| args.repeat && k == 0) {
                view.ink.clear();
            }
        }
        // the robot's hand, when no scripted person is in view; what its pen touches is drawn
        if let (Some(p), false) = (robot_hand, scripted) {
            let p = nalgebra::Point3::from(p);
            let in_view = scene.boards.iter().filter(|b| shown.as_deref().is_none_or(|s| s == b.name));
            if in_view.filter_map(|b| scene.board_named(Some(&b.name))).any(|b| b.touches(&p, 0.003)) {
                view.ink.push(p);
            }
            view.balls.push(Ball { center: p, radius: 0.008, color: HAND });
        }
        let mut h = header;
        h.capture_ns = mimic_ipc::header::monotonic_ns();
        if let Some((left, right)) = &mut publishers {
            // rendered straight into the shared memory each frame is published from
            left.publish(h, |px| render(&rig.left, rig.width, rig.height, &view, scene.background, px)).map_err(|e| e.to_string())?;
            right.publish(h, |px| render(&rig.right, rig.width, rig.height, &view, scene.background, px)).map_err(|e| e.to_string())?;
        }
        if let Some(link) = &mut link {
            if yarp {
                render(&rig.left, rig.width, rig.height, &view, scene.background, &mut lpx);
                render(&rig.right, rig.width, rig.height, &view, scene.background, &mut rpx);
                link.publish(rig.width, rig.height, &lpx, &rpx, mimic_protocol::latency::now());
            }
        }
        sent += 1;
        n += 1;
        if !unthrottled {
            // The scene keeps to the wall clock, as a real camera does: after a pair
            // made late comes the next slot still ahead, never a burst of the ones
            // missed (a scripted hand would seem to jump, and a recording cut there).
            n = n.max((start.elapsed().as_secs_f64() * rate).ceil() as u64);
            std::thread::sleep((start + period.mul_f64(n as f64)).saturating_duration_since(Instant::now()));
        }
    }
    if let Some(link) = link {
        link.close();
    }
    Ok(())
}
