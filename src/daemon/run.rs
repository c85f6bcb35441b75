//! The running daemon: the ports, the threads and the control loop around
//! [`Daemon`]. One thread a camera; one control thread that owns the heart and
//! waits on RPC and the arm first (so that `stop` always wins), then the
//! cameras' observations, then a 10 ms tick that paces the arm and feeds the
//! watchdog; two worker threads (`worker`), one that plans and one that writes
//! templates, so that neither disk nor planning ever holds the loop, nor the
//! disk a plan. A small tokio runtime serves the ports; its bridges into the
//! loop never wait.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crossbeam_channel::{bounded, select_biased, unbounded, Sender};
use mimic_ipc::stereo::{Side, StereoPairer};
use mimic_protocol::bottle::{Bottle, Value};
use mimic_protocol::name::NameServer;
use mimic_protocol::port::{Answer, Port, PortOptions};
use tokio::sync::oneshot;

use super::arm::Arm;
use super::camera::{self, Camera, CameraStats, FrameSource};
use super::event::{CameraFigures, Effect, Event, PlanJob, ReplyId};
use super::net;
use super::replayed;
use super::scene::SceneReader;
use super::settings::{Settings, Transport};
use super::state::{Calibration, Daemon};
use super::store::Store;
use super::tracking::{Observation, TrackStage};
use super::worker::{self, FileJob, Worker};
use crate::vision::calib::{RootFromCamera, Stereo};

/// What reaches the control loop from the ports and the worker.
#[allow(clippy::large_enum_variant)] // as `Event`
pub(super) enum Input {
    Event(Event),
    Arm(Arc<Arm>),
    Quit(&'static str),
}

pub(super) type Replies = Arc<Mutex<HashMap<ReplyId, oneshot::Sender<Answer>>>>;

/// Lines queued for each reader of tracks:o before new ones are dropped (counted):
/// four a stereo pair (two tracks, the pair, the hand), so 12 s at 20 Hz.
const TRACKS_QUEUE: usize = 1024;

/// How long without a state message before the arm counts as gone: longer than
/// the longest watchdog, so that a move's watchdog always sends `[stop]` first
/// (an arm given up here has no port left to be sent it on).
const ARM_SILENT_S: f64 = 1.5;
const _: () = assert!(ARM_SILENT_S * 1000.0 > super::settings::MAX_WATCHDOG_MS);

pub fn run(settings: Settings) -> Result<(), String> {
    let calib = Arc::new(load_calibration(&settings)?);
    for w in settings.overlapping_markers() {
        tracing::warn!("{w}");
    }
    let store = Store::open(&settings.templates)?;
    let (templates, broken) = store.load();
    for b in &broken {
        tracing::warn!("templates: skipped {b}");
    }
    tracing::info!("templates: {} loaded from {}", templates.len(), settings.templates.display());
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().map_err(|e| format!("cannot start the runtime: {e}"))?;
    let ns = NameServer::locate(settings.name_server.as_deref(), None).map_err(|e| e.to_string())?;
    let opts = PortOptions { ip: Some(settings.ip), ..PortOptions::default() };
    let name = settings.name.clone();
    let open_with = |port: String, opts: PortOptions| rt.block_on(Port::open(&port, ns.clone(), opts)).map_err(|e| format!("{port}: {e}"));
    let open = |port: String| open_with(port, opts.clone());
    // a second daemon of the same name would take the arm's commands from the first
    if let Some(at) = rt.block_on(ns.held(&format!("{name}/rpc:i"))) {
        return Err(format!("{name}/rpc:i is open already, at {at} (another mimic daemon?): stop that one, or start this one with another --name"));
    }
    let (rpc_port, rpc_inbox) = open(format!("{name}/rpc:i"))?;
    let (events, _) = open(format!("{name}/events:o"))?;
    // tracks are small and a recorder must miss none: a reader may fall seconds behind
    let (tracks, _) = open_with(format!("{name}/tracks:o"), PortOptions { queue: TRACKS_QUEUE, ..opts.clone() })?;
    let tracks = Arc::new(tracks);

    let (ctl_tx, ctl_rx) = unbounded::<Input>();
    let replies: Replies = Arc::default();
    rt.spawn(net::serve_rpc(rpc_inbox, ctl_tx.clone(), replies.clone()));
    rt.spawn(net::signals(ctl_tx.clone()));

    // the cameras
    let quit = Arc::new(AtomicBool::new(false));
    let (obs_tx, obs_rx) = bounded::<Observation>(64);
    let mut camera_ports = Vec::new();
    let mut threads = Vec::new();
    // tasks that hold a port the close below must have back
    let mut port_tasks = Vec::new();
    let stats: Vec<Arc<CameraStats>> = (0..2).map(|_| Arc::default()).collect();
    let names: Vec<String> = settings.classes.iter().map(|c| c.name.clone()).collect();
    if settings.transport == Transport::Tracks {
        let (port, inbox) = open(format!("{name}/tracks:i"))?;
        port_tasks.push(rt.spawn(replayed::tracks_in(inbox, obs_tx.clone(), tracks.clone(), stats.clone(), names.clone())));
        camera_ports.push(Arc::new(port));
        tracing::info!("cameras: none; the tracks {name}/tracks:i takes stand in for them");
    }
    for (index, side) in ["left", "right"].into_iter().enumerate() {
        let source = match &settings.transport {
            Transport::Tracks => break,
            Transport::Iceoryx2 { left, right, spin, lag } => {
                FrameSource::Iceoryx2 { service: if index == 0 { left.clone() } else { right.clone() }, spin: *spin, lag: *lag }
            }
            Transport::Yarp { left, right } => {
                let port_name = format!("{name}/cam/{side}:i");
                let (port, inbox) = open(port_name.clone())?;
                let port = Arc::new(port);
                let (tx, rx) = bounded(2);
                rt.spawn(camera::bridge(inbox, tx, rx.clone(), stats[index].clone()));
                if let Some(from) = if index == 0 { left.clone() } else { right.clone() } {
                    rt.spawn(net::connect_source(ns.clone(), from, Arc::downgrade(&port), quit.clone()));
                }
                camera_ports.push(port);
                FrameSource::Yarp(rx)
            }
        };
        let stage = TrackStage::new(index, &settings.classes)?;
        let lens = if index == 0 { &calib.stereo.left } else { &calib.stereo.right };
        if lens.size.is_none() {
            tracing::warn!("camera {side}: {} gives no w h for it: frame sizes are not checked against the calibration", settings.eyes.display());
        }
        let cam = Camera {
            name: side.to_string(),
            stage,
            names: names.clone(),
            nice: settings.camera_nice,
            realtime: settings.camera_realtime,
            calibrated: lens.size,
        };
        let (out, tracks, st, quit) = (obs_tx.clone(), tracks.clone(), stats[index].clone(), quit.clone());
        threads.push(
            std::thread::Builder::new()
                .name(format!("camera-{side}"))
                .spawn(move || camera::run(cam, source, out, tracks, st, quit))
                .map_err(|e| e.to_string())?,
        );
    }
    drop(obs_tx);

    // the workers: one plans, one writes template files
    let (plan_tx, plan_rx) = bounded::<Box<PlanJob>>(worker::PLAN_QUEUE);
    let (file_tx, file_rx) = bounded::<FileJob>(worker::FILE_QUEUE);
    let deliver = |ctl: Sender<Input>| move |e| ctl.send(Input::Event(e)).is_ok();
    let planner = {
        let (deliver, plans) = (deliver(ctl_tx.clone()), settings.plans.clone());
        Worker::spawn("planner", move || worker::plan_all(plan_rx, deliver, plans))?
    };
    let filer = {
        let (deliver, store) = (deliver(ctl_tx.clone()), Store { dir: store.dir.clone() });
        Worker::spawn("files", move || worker::file_all(file_rx, deliver, store))?
    };
    let jobs = Jobs { plans: plan_tx, files: file_tx, ctl: ctl_tx.clone() };

    let local = format!("{name}/arm");
    let lease = super::lease::Lease::at(&settings.templates, &settings.controller);
    // an arm given up is closed (its context given back, its lease let go) before the next opens
    let connect_arm = |rt: &tokio::runtime::Runtime, closing: Option<tokio::task::JoinHandle<()>>| {
        let open = net::open_arm(ns.clone(), local.clone(), settings.controller.clone(), opts.clone(), lease.clone(), ctl_tx.clone(), quit.clone());
        rt.spawn(async move {
            if let Some(c) = closing {
                let _ = c.await;
            }
            open.await
        })
    };
    let mut connecting = Some(connect_arm(&rt, None));
    let mut closing = None;
    tracing::info!("{name}: ready (rpc {name}/rpc:i, events {name}/events:o, tracks {name}/tracks:o; arm {})", settings.controller);

    let mut daemon = Daemon::new(settings.clone(), calib.clone(), templates);
    daemon.io.cameras = ["left", "right"].iter().map(|n| CameraFigures { name: n.to_string(), ..Default::default() }).collect();
    let reader = SceneReader { classes: &settings.classes, board: settings.board, stereo: &calib.stereo, root: &calib.root };
    let mut pairer = StereoPairer::<Observation>::new(settings.pair_tolerance_ns, settings.pair_hold_ns());
    let started = Instant::now();
    let now = || started.elapsed().as_secs_f64();
    let ticker = crossbeam_channel::tick(Duration::from_secs_f64(super::state::TICK_S));
    let mut arm: Option<Arc<Arm>> = None;
    let mut arm_since = 0.0;
    let mut last_state: Option<Instant> = None;
    let mut fx = Vec::new();
    let mut counted = (Instant::now(), [0u64; 2]);
    let mut why_quit = "quit";
    'run: loop {
        select_biased! {
            recv(ctl_rx) -> input => match input {
                Ok(Input::Event(e)) => daemon.step(e, now(), &mut fx),
                Ok(Input::Arm(a)) => {
                    tracing::info!("arm: {} connected", a.remote);
                    arm = Some(a);
                    arm_since = now();
                    last_state = None;
                    connecting = None;
                    daemon.step(Event::ArmUp, now(), &mut fx);
                }
                Ok(Input::Quit(why)) => {
                    why_quit = why;
                    daemon.stop(why, &mut fx);
                    apply(&mut fx, &arm, &settings, &events, &replies, &jobs, &rt);
                    break 'run;
                }
                Err(_) => break 'run,
            },
            recv(obs_rx) -> o => {
                let Ok(o) = o else { break 'run };
                let side = if o.camera == 0 { Side::Left } else { Side::Right };
                if let Some((l, r)) = pairer.push(side, o) {
                    daemon.io.pairs += 1;
                    if tracks.output_count() > 0 {
                        // which frames made the pair: a recording played back pairs the same
                        tracks.write(&replayed::pair_bottle(&l, &r), None);
                        if let Some(h) = reader.hand(&(l, r), settings.stereo_limit_px) {
                            let xyz = Value::List(h.iter().map(|v| Value::Float64(*v)).collect());
                            tracks.write(&Bottle(vec![Value::String("hand".into()), Value::Float64(l.stamp_ns as f64 * 1e-9), xyz]), None);
                        }
                    }
                    daemon.step(Event::Pair(l, r), now(), &mut fx);
                }
            },
            recv(ticker) -> _ => {
                if let Some(a) = &arm {
                    if let Some(s) = a.state() {
                        if last_state != Some(s.at) {
                            last_state = Some(s.at);
                            daemon.step(Event::ArmState([s.pose[0], s.pose[1], s.pose[2]]), now(), &mut fx);
                        }
                    }
                    let silent = match last_state {
                        Some(at) => at.elapsed().as_secs_f64() > ARM_SILENT_S,
                        None => now() - arm_since > 3.0 * ARM_SILENT_S,
                    };
                    if silent {
                        tracing::warn!("arm: {} silent for over {ARM_SILENT_S} s: connecting again", a.remote);
                        if let Some(a) = arm.take() {
                            closing = Some(rt.spawn(super::arm::close_shared(a)));
                        }
                        daemon.step(Event::ArmDown("its state:o went silent".into()), now(), &mut fx);
                    }
                }
                if arm.is_none() && connecting.as_ref().is_none_or(|c| c.is_finished()) {
                    connecting = Some(connect_arm(&rt, closing.take()));
                }
                if counted.0.elapsed() >= Duration::from_secs(1) {
                    let dt = counted.0.elapsed().as_secs_f64();
                    daemon.io.cameras = ["left", "right"].iter().zip(&stats).enumerate().map(|(i, (n, s))| {
                        let frames = s.frames.load(Ordering::Relaxed);
                        let fps = (frames - counted.1[i]) as f64 / dt;
                        counted.1[i] = frames;
                        CameraFigures {
                            name: n.to_string(),
                            fps,
                            dropped: s.dropped.load(Ordering::Relaxed),
                            malformed: s.malformed.load(Ordering::Relaxed),
                            track_p50_us: s.track_p50_ns.load(Ordering::Relaxed) as f64 / 1000.0,
                            whole_frame: s.whole_frame.load(Ordering::Relaxed),
                        }
                    }).collect();
                    counted.0 = Instant::now();
                    daemon.io.unpaired = pairer.unmatched;
                    daemon.io.dropped_events = events.stats().dropped_out.load(Ordering::Relaxed);
                    daemon.io.dropped_tracks = tracks.stats().dropped_out.load(Ordering::Relaxed);
                    let own: u64 = [&rpc_port, &events, &*tracks].into_iter().chain(camera_ports.iter().map(|p| &**p)).map(|p| super::arm::faults(p.stats())).sum();
                    daemon.io.port_faults = own + arm.as_ref().map_or(0, |a| a.port_faults());
                }
                daemon.step(Event::Tick, now(), &mut fx);
            },
        }
        if apply(&mut fx, &arm, &settings, &events, &replies, &jobs, &rt) {
            break;
        }
    }
    tracing::info!("{name}: closing ({why_quit})");
    quit.store(true, Ordering::Relaxed);
    drop(jobs);
    planner.finish(worker::CLOSE_WAIT);
    filer.finish(worker::CLOSE_WAIT);
    let left = ctl_rx.try_iter().filter_map(|i| match i {
        Input::Event(e) => Some(e),
        _ => None,
    });
    daemon.closing(left, why_quit, &mut fx);
    for e in fx.drain(..) {
        if let Effect::Reply(id, b) = e {
            answer(&replies, id, &b);
        }
    }
    for t in threads {
        let _ = t.join();
    }
    rt.block_on(async {
        for task in port_tasks {
            task.abort();
            let _ = task.await;
        }
        if let Some(a) = arm {
            super::arm::close_shared(a).await;
        }
        let tracks = Arc::try_unwrap(tracks).ok();
        let cameras = camera_ports.into_iter().filter_map(|p| Arc::try_unwrap(p).ok());
        for p in [Some(rpc_port), Some(events)].into_iter().chain([tracks]).flatten().chain(cameras) {
            let _ = tokio::time::timeout(Duration::from_secs(2), p.close()).await;
        }
    });
    tracing::info!("{name}: closed");
    Ok(())
}

/// Where the loop hands work to the workers, and where what they cannot take comes back.
struct Jobs {
    plans: Sender<Box<PlanJob>>,
    files: Sender<FileJob>,
    ctl: Sender<Input>,
}

impl Jobs {
    /// A job refused for want of room comes back to the loop as the worker's own answer would.
    fn answer(&self, refused: Option<Event>) {
        if let Some(e) = refused {
            let _ = self.ctl.send(Input::Event(e));
        }
    }
}

/// Answers RPC request `id`, if its asker still waits.
fn answer(replies: &Replies, id: ReplyId, b: &Bottle) {
    if let Some(tx) = replies.lock().ok().and_then(|mut r| r.remove(&id)) {
        let _ = tx.send(Answer::from(b));
    }
}

/// Carries out the heart's effects; true when it asked to quit.
fn apply(fx: &mut Vec<Effect>, arm: &Option<Arc<Arm>>, s: &Settings, events: &Port, replies: &Replies, jobs: &Jobs, rt: &tokio::runtime::Runtime) -> bool {
    let mut quit = false;
    for e in fx.drain(..) {
        match e {
            Effect::Reply(id, b) => answer(replies, id, &b),
            Effect::Go { xyz, time } => {
                if let Some(a) = arm {
                    match s.orientation {
                        Some(o) => a.go_full(xyz, o, time),
                        None => a.go(xyz, time),
                    };
                }
            }
            Effect::Stop(why) => {
                tracing::warn!("stopping the arm: {why}");
                if let Some(a) = arm.clone() {
                    rt.spawn(async move {
                        if let Err(e) = a.stop().await {
                            tracing::error!("arm: stop failed: {e}");
                        }
                    });
                }
            }
            Effect::Emit(b) => events.write(&b, None),
            // never waited on here: a worker held up (a slow disk) must not hold up stop and the watchdog
            Effect::Plan(job) => jobs.answer(worker::submit_plan(&jobs.plans, job)),
            Effect::Save(id, t) => jobs.answer(worker::submit_file(&jobs.files, FileJob::Save(id, t))),
            Effect::Forget(id, name) => jobs.answer(worker::submit_file(&jobs.files, FileJob::Forget(id, name))),
            Effect::Quit => quit = true,
        }
    }
    quit
}

/// The stereo calibration and the left camera's place in the root frame, from the files the settings name.
pub fn load_calibration(s: &Settings) -> Result<Calibration, String> {
    let read = |p: &std::path::Path| {
        std::fs::read_to_string(p)
            .map_err(|e| format!("{}: cannot read the calibration: {e} (mimic-fake-camera --write-calibration DIR writes one)", p.display()))
    };
    let stereo = Stereo::from_ini(&read(&s.eyes)?).map_err(|e| format!("{}: {e}", s.eyes.display()))?;
    let root = RootFromCamera::from_ini(&read(&s.camera_to_root)?).map_err(|e| format!("{}: {e}", s.camera_to_root.display()))?;
    Ok(Calibration { stereo, root })
}
