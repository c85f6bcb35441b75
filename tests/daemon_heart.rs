//! The daemon's heart with a manual clock and no ports: observations made by
//! projecting a scripted scene through the fake camera's calibration, events
//! in, effects out. Exact timing is tested here, where it cannot flake.

mod support;

use std::sync::Arc;

use mimic::daemon::config::Config;
use mimic::daemon::event::{CameraFigures, Effect, Event};
use mimic::daemon::planning::plan_move;
use mimic::daemon::rpc::Request;
use mimic::daemon::scene::SceneReader;
use mimic::daemon::settings::Settings;
use mimic::daemon::state::{Calibration, Daemon};
use mimic::daemon::store::Learnt;
use mimic::daemon::tracking::{Observation, MAX_MARKERS};
use mimic::daemon::worker::{self, FileJob};
use mimic::vision::calib::{RootFromCamera, Stereo};
use mimic_protocol::text::to_text;
use mimic_tools::scene::{circle_demo, Board, SceneFile};
use nalgebra::Point3;

const SCENE: &str = include_str!("../examples/board.scene.json");
const HOME: [f64; 3] = [-0.3, -0.1, 0.1];

struct Rig {
    calib: Arc<Calibration>,
    board: Board,
}

fn rig() -> Rig {
    let scene = SceneFile::parse(SCENE).expect("scene");
    let r = scene.rig();
    let stereo = Stereo::from_ini(&r.icub_eyes_ini()).expect("calibration");
    let root = RootFromCamera::from_ini(&r.camera_to_root_ini()).expect("transform");
    Rig { calib: Arc::new(Calibration { stereo, root }), board: scene.board_named(None).expect("board") }
}

fn settings(args: &[&str]) -> Settings {
    let mut c = Config::defaults();
    c.apply_args(&args.iter().map(|s| s.to_string()).collect::<Vec<_>>()).expect("overrides");
    Settings::from_config(&c).expect("settings")
}

/// Both cameras' observations of the board's corners and, if given, the hand.
fn pair(rig: &Rig, hand: Option<Point3<f64>>, board: bool, stamp_ns: u64) -> (Observation, Observation) {
    let mut obs = [0, 1].map(|camera| Observation { camera, stamp_ns, sequence: stamp_ns, tracked_ns: stamp_ns, points: [None; MAX_MARKERS], classes: 5 });
    let mut put = |k: usize, p: &Point3<f64>| {
        let (l, r) = rig.calib.stereo.project_root(&rig.calib.root, p).expect("in view");
        obs[0].points[k] = Some([l.x, l.y]);
        obs[1].points[k] = Some([r.x, r.y]);
    };
    if let Some(h) = hand {
        put(0, &h);
    }
    if board {
        // classes in the default configuration: hand, then blue, green, red, yellow (by name)
        let [c0, c1, c2, c3] = rig.board.corners();
        for (k, c) in [(3, c0), (2, c1), (1, c2), (4, c3)] {
            put(k, &c);
        }
    }
    (obs[0], obs[1])
}

fn replies(fx: &[Effect]) -> Vec<String> {
    fx.iter()
        .filter_map(|e| match e {
            Effect::Reply(_, b) => Some(to_text(b)),
            _ => None,
        })
        .collect()
}

fn rpc(d: &mut Daemon, request: Request, now: f64) -> Vec<Effect> {
    let mut fx = Vec::new();
    d.step(Event::Rpc { id: 7, request, peer: Some([127, 0, 0, 1].into()) }, now, &mut fx);
    fx
}

/// Learns the scripted circle in cell 4 at 20 Hz; returns the time after it.
fn learn(d: &mut Daemon, rig: &Rig, now: f64) -> f64 {
    learn_saving(d, rig, now).0
}

/// As [`learn`], with the template the daemon asks to be saved.
fn learn_saving(d: &mut Daemon, rig: &Rig, mut now: f64) -> (f64, Box<Learnt>) {
    let mut fx = Vec::new();
    d.step(Event::Pair(pair(rig, Some(Point3::from(HOME)), true, 1).0, pair(rig, Some(Point3::from(HOME)), true, 1).1), now, &mut fx);
    let fx = rpc(d, Request::Learn { name: "circle".into(), cell: Some(4) }, now);
    assert!(replies(&fx).is_empty(), "learn answers when it has learnt: {:?}", replies(&fx));
    let demo = circle_demo(&rig.board, 4, 20.0, 0.001);
    let mut saved = None;
    for (i, (p, _)) in demo.iter().chain(std::iter::repeat_n(&demo[demo.len() - 1], 20)).enumerate() {
        now += 0.05;
        let (l, r) = pair(rig, Some(*p), true, 1_000_000_000 + i as u64 * 50_000_000);
        let mut fx = Vec::new();
        d.step(Event::Pair(l, r), now, &mut fx);
        saved = saved.or(fx.into_iter().find_map(|e| match e {
            Effect::Save(7, t) if t.name == "circle" => Some(t),
            _ => None,
        }));
    }
    let saved = saved.expect("the demonstration ended by itself and the template is to be saved");
    assert_eq!(d.mode(), "idle");
    (now, saved)
}

/// The arm is there and where it is.
fn arm_at(d: &mut Daemon, xyz: [f64; 3], now: f64) {
    let mut fx = Vec::new();
    d.step(Event::ArmUp, now, &mut fx);
    d.step(Event::ArmState(xyz), now, &mut fx);
}

/// `do`, planned as the worker would plan it; the effects of the plan's arrival.
fn start_do(d: &mut Daemon, rig: &Rig, request: Request, now: f64) -> Vec<Effect> {
    let mut fx = Vec::new();
    let (l, r) = pair(rig, Some(Point3::from(HOME)), true, 99);
    d.step(Event::Pair(l, r), now, &mut fx);
    let fx = rpc(d, request, now);
    let Some(Effect::Plan(job)) = fx.into_iter().find(|e| matches!(e, Effect::Plan(_))) else { panic!("no plan job") };
    let reader = SceneReader { classes: &[], board: None, stereo: &job.calib.stereo, root: &job.calib.root };
    let result = plan_move(&mut Default::default(), &job.template, &job.task, &reader, &job.settings);
    let mut fx = Vec::new();
    d.step(Event::Planned { job: job.job, result }, now, &mut fx);
    fx
}

#[test]
fn learn_then_do_streams_the_plan_at_its_pace_and_ends_done() {
    // both ways keep the mark within 3 mm when the start moves 23 cm
    for (space, limit) in [("image", 0.0025), ("3d", 0.003)] {
        let worst = learn_and_do(space);
        eprintln!("plan.space {space}: the mark moved {:.2} mm when the start moved 23 cm", worst * 1000.0);
        assert!(worst < limit, "plan.space {space}: the mark moved {:.2} mm", worst * 1000.0);
    }
}

/// The largest distance of a pen-down waypoint from the demonstration's, in the same scene.
fn learn_and_do(space: &str) -> f64 {
    let rig = rig();
    let mut d = Daemon::new(settings(&["--plan.space", space]), rig.calib.clone(), vec![]);
    let mut now = learn(&mut d, &rig, 10.0);
    assert_eq!(d.templates["circle"].root.features.len(), 16, "the cell's own 4 x 4 frame");
    arm_at(&mut d, HOME, now);
    let fx = start_do(&mut d, &rig, Request::Do { name: "circle".into(), cell: Some(4), via: vec![], avoid: vec![] }, now);
    assert!(replies(&fx)[0].starts_with("[ok] planned"), "{:?}", replies(&fx));
    assert_eq!(d.mode(), "moving");
    // the first waypoints go out with the plan's arrival
    let mut sent: Vec<(f64, [f64; 3])> = fx
        .iter()
        .filter_map(|e| match e {
            Effect::Go { xyz, .. } => Some((now, *xyz)),
            _ => None,
        })
        .collect();
    let mut done = None;
    for _ in 0..2000 {
        now += 0.01;
        let mut fx = Vec::new();
        d.step(Event::Pair(pair(&rig, None, true, 5).0, pair(&rig, None, true, 5).1), now, &mut fx);
        // the arm is where it was last sent
        d.step(Event::ArmState(sent.last().map_or(HOME, |s| s.1)), now, &mut fx);
        d.step(Event::Tick, now, &mut fx);
        for e in &fx {
            match e {
                Effect::Go { xyz, .. } => sent.push((now, *xyz)),
                Effect::Emit(b) if to_text(b).starts_with("done") => done = Some(to_text(b)),
                Effect::Stop(why) => panic!("stopped: {why}"),
                _ => {}
            }
        }
        if done.is_some() {
            break;
        }
    }
    let done = done.expect("the move ends");
    assert!(done.contains("circle in"), "{done}");
    let t = &d.templates["circle"];
    // a target a tick, along the plan's line
    let ticks = ((sent.last().expect("sent").0 - sent[0].0) / 0.01).round() as usize + 1;
    assert_eq!(sent.len(), ticks, "one target a tick");
    // never faster than the speed limit (0.2 m/s), measured between sends
    for w in sent.windows(2) {
        assert!(dist(&w[1].1, &w[0].1) <= 0.2 * (w[1].0 - w[0].0) * (1.0 + 1e-9), "{} m in {} s", dist(&w[1].1, &w[0].1), w[1].0 - w[0].0);
    }
    // the same scene: where the pen was down, the line streamed is the demonstration
    let line: Vec<[f64; 3]> = sent.iter().map(|s| s.1).collect();
    t.root.path.iter().filter(|p| p[2].abs() < 0.003).map(|p| off_line(&[p[0], p[1], p[2]], &line)).fold(0.0, f64::max)
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// How far `p` is from the nearest segment of `line`.
fn off_line(p: &[f64; 3], line: &[[f64; 3]]) -> f64 {
    line.windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let ab: [f64; 3] = std::array::from_fn(|k| b[k] - a[k]);
            let len2: f64 = ab.iter().map(|x| x * x).sum();
            let u = if len2 > 0.0 { ((0..3).map(|k| (p[k] - a[k]) * ab[k]).sum::<f64>() / len2).clamp(0.0, 1.0) } else { 0.0 };
            dist(p, &std::array::from_fn(|k| a[k] + u * ab[k]))
        })
        .fold(f64::INFINITY, f64::min)
}

/// What [`stream`] saw.
struct Streamed {
    /// How the move ended (its `events:o` line).
    ended: String,
    /// The hand's top speed over 100 ms.
    top: f64,
    /// Each target, and when it was sent.
    sent: Vec<(f64, [f64; 3])>,
    /// The plan's duration (s), as the `do` reply said.
    planned_s: f64,
    d: Daemon,
    now: f64,
}

/// A `do circle` at `arm.time` `time` (given by `set`), the hand moved as
/// mimic-fake-robot moves it (the controller's minimum-jerk filter, stopped within
/// the 1 mm the daemon sets) and fed every target the daemon streams, the daemon's
/// loop woken `gap(k)` seconds after its wake `k - 1`.
fn stream(time: &str, gap: impl Fn(usize) -> f64) -> Streamed {
    let rig = rig();
    let mut d = Daemon::new(settings(&[]), rig.calib.clone(), vec![]);
    let mut now = learn(&mut d, &rig, 10.0);
    // set while the daemon runs: the controller is sent the time the move begins with
    let set = replies(&rpc(&mut d, Request::Set { key: "arm.time".into(), value: time.into() }, now));
    assert!(set[0].starts_with("[ok]"), "{set:?}");
    let pose = [HOME[0], HOME[1], HOME[2], 0.0, 0.0, 1.0, 0.0];
    let mut hand = mimic_tools::hand::Hand::new(&pose, mimic_tools::hand::Limits::default());
    hand.tolerance = mimic::daemon::arm::IN_TARGET_TOL;
    arm_at(&mut d, HOME, now);
    let (t_start, mut trace, mut sent, mut ended) = (now, Vec::new(), Vec::new(), None);
    let mut fx = start_do(&mut d, &rig, Request::Do { name: "circle".into(), cell: Some(4), via: vec![], avoid: vec![] }, now);
    let planned = replies(&fx)[0].clone();
    assert!(planned.starts_with("[ok] planned"), "arm.time {time}: {planned}");
    let planned_s = support::figure::<f64>(&planned, "duration_ms").unwrap_or(f64::NAN) / 1000.0;
    for k in 1..3000 {
        for e in &fx {
            match e {
                Effect::Go { xyz, time: sent_time } => {
                    assert_eq!(*sent_time, time.parse::<f64>().expect("a number"), "the trajectory time sent");
                    hand.go(now - t_start, *xyz, None, *sent_time);
                    sent.push((now, *xyz));
                }
                Effect::Emit(b) if to_text(b).starts_with("done") || to_text(b).starts_with("stopped") => ended = Some(to_text(b)),
                _ => {}
            }
        }
        if ended.is_some() {
            break;
        }
        // the hand moves on in 10 ms steps, whenever the daemon wakes
        let woken = now + gap(k);
        while now + 1e-9 < woken {
            now = (now + 0.01).min(woken);
            hand.step(now - t_start);
            let p = hand.pose();
            trace.push((now, [p[0], p[1], p[2]]));
        }
        let p = hand.pose();
        fx = Vec::new();
        d.step(Event::Pair(pair(&rig, None, true, 5).0, pair(&rig, None, true, 5).1), now, &mut fx);
        d.step(Event::ArmState([p[0], p[1], p[2]]), now, &mut fx);
        d.step(Event::Tick, now, &mut fx);
    }
    // over every 100 ms of the hand's motion
    let top = trace
        .iter()
        .enumerate()
        .filter_map(|(i, (t, p))| trace[i..].iter().find(|(u, _)| *u >= t + 0.1 - 1e-9).map(|(u, q)| dist(q, p) / (u - t)))
        .fold(0.0, f64::max);
    Streamed { ended: ended.expect("the move ends"), top, sent, planned_s, d, now }
}

#[test]
fn an_arm_that_filters_as_the_icub_does_keeps_to_the_speed_limit_at_every_trajectory_time() {
    for time in ["0.1", "0.4", "1"] {
        let s = stream(time, |_| 0.01);
        assert!(s.ended.starts_with("done") && !s.ended.contains("held back"), "arm.time {time}: {}", s.ended);
        assert!(s.top <= 0.2 * 1.005, "arm.time {time}: the hand at {:.4} m/s over 100 ms", s.top);
    }
}

#[test]
fn a_daemon_woken_late_does_not_send_the_arm_faster_than_the_speed_limit() {
    // a busy host: every seventh wake 40 to 90 ms late, the ticks missed meanwhile lost
    // (0.251 m/s when each target was the plan's point at the wake's own time)
    let late = |k: usize| if k.is_multiple_of(7) { 0.04 + 0.01 * (k % 6) as f64 } else { 0.01 };
    // at the longest trajectory time too, where the hand trails the plan by 0.56 s:
    // the tracking check must compare it with where the plan was held back to
    for time in ["0.1", "1"] {
        let s = stream(time, late);
        assert!(s.ended.starts_with("done") && s.ended.contains("held back"), "arm.time {time}: {}", s.ended);
        // what is left over is the controller's: it stops the hand within 1 mm of a
        // target held through a late wake, and starts it from rest at the next
        assert!(s.top <= 0.2 * 1.02, "arm.time {time}: the hand at {:.4} m/s over 100 ms", s.top);
        // no target jumps over a late wake: each step is at most 12 ms of the plan
        // at its top speed (0.2 m/s)
        let step = s.sent.windows(2).map(|w| dist(&w[1].1, &w[0].1)).fold(0.0, f64::max);
        assert!(step <= 0.2 * 0.012 * (1.0 + 1e-9), "arm.time {time}: a step of {:.2} mm", step * 1000.0);
        // and the plan is held back only by what the wakes lost, not more
        let streamed = s.sent.last().expect("sent").0 - s.sent[0].0;
        let lost: f64 = s.sent.windows(2).map(|w| (w[1].0 - w[0].0 - 0.012).max(0.0)).sum();
        assert!(
            streamed <= s.planned_s + lost + 0.05,
            "arm.time {time}: streamed over {streamed:.2} s, planned {:.2} s, {lost:.2} s lost to late wakes",
            s.planned_s
        );
    }
}

#[test]
fn a_wait_after_a_refused_do_hears_the_refusal_not_the_move_before() {
    let Streamed { ended, mut d, now, .. } = stream("0.1", |_| 0.01);
    assert!(ended.starts_with("done"), "{ended}");
    assert!(replies(&rpc(&mut d, Request::Wait, now))[0].starts_with("[ok] done"));
    let refused = replies(&rpc(&mut d, Request::Do { name: "nosuch".into(), cell: Some(4), via: vec![], avoid: vec![] }, now));
    assert!(refused[0].starts_with("[fail]") && refused[0].contains("no template"), "{refused:?}");
    let waited = replies(&rpc(&mut d, Request::Wait, now));
    assert!(waited[0].starts_with("[fail]") && waited[0].contains("refused: no template"), "{waited:?}");
}

#[test]
fn do_and_learn_say_why_they_cannot_start() {
    let rig = rig();
    let mut d = Daemon::new(settings(&[]), rig.calib.clone(), vec![]);
    let do_circle = || Request::Do { name: "circle".into(), cell: Some(4), via: vec![], avoid: vec![] };
    assert!(replies(&rpc(&mut d, Request::Learn { name: "circle".into(), cell: None }, 0.0))[0].contains("no stereo pair"));
    // a camera whose frames are all refused is named, with its count
    d.io.cameras = vec![
        CameraFigures { name: "left".into(), fps: 30.0, ..Default::default() },
        CameraFigures { name: "right".into(), malformed: 812, ..Default::default() },
    ];
    let e = replies(&rpc(&mut d, Request::Learn { name: "circle".into(), cell: None }, 0.0));
    assert!(e[0].contains("no stereo pair from the cameras yet; camera right refused 812 frames (the log says why)") && !e[0].contains("left"), "{e:?}");
    d.io.cameras.clear();
    let mut fx = Vec::new();
    d.step(Event::Pair(pair(&rig, None, false, 1).0, pair(&rig, None, false, 1).1), 0.0, &mut fx);
    let e = replies(&rpc(&mut d, Request::Learn { name: "circle".into(), cell: Some(4) }, 0.0));
    assert!(e[0].contains("corner") && e[0].contains("not in view"), "{e:?}");
    assert!(replies(&rpc(&mut d, Request::Learn { name: "circle".into(), cell: None }, 0.0))[0].contains("no scene markers"));
    assert!(replies(&rpc(&mut d, do_circle(), 0.0))[0].contains("no template"));
    let now = learn(&mut d, &rig, 1.0);
    let no_cell = Request::Do { name: "circle".into(), cell: None, via: vec![], avoid: vec![] };
    assert!(replies(&rpc(&mut d, no_cell, now))[0].contains("circle was learnt in board cell 4: say do circle cell K"));
    assert!(replies(&rpc(&mut d, do_circle(), now))[0].contains("not connected"));
    let mut fx = Vec::new();
    d.step(Event::ArmUp, now, &mut fx);
    assert!(replies(&rpc(&mut d, do_circle(), now))[0].contains("state:o has been silent"));
    // while a recording runs, do is refused
    d.step(Event::Pair(pair(&rig, None, true, 9).0, pair(&rig, None, true, 9).1), now, &mut fx);
    assert!(replies(&rpc(&mut d, Request::Learn { name: "wave".into(), cell: Some(2) }, now)).is_empty());
    arm_at(&mut d, HOME, now);
    assert!(replies(&rpc(&mut d, do_circle(), now))[0].contains("busy learning"));
    // stop ends the recording: nothing was demonstrated
    let fx = rpc(&mut d, Request::Stop, now);
    assert!(replies(&fx).iter().any(|r| r.contains("no demonstration")), "{:?}", replies(&fx));
    assert_eq!(d.mode(), "idle");
    // the allow-list
    let mut d = Daemon::new(settings(&["--allow", "10.0.0.2"]), rig.calib.clone(), vec![]);
    for request in [do_circle(), Request::Learn { name: "x".into(), cell: None }, Request::Forget { name: "circle".into() }, Request::Quit] {
        assert!(replies(&rpc(&mut d, request.clone(), 0.0))[0].contains("127.0.0.1 is not in the allow-list"), "{request:?}");
    }
    assert!(replies(&rpc(&mut d, Request::Templates, 0.0))[0].starts_with("[ok]"), "reading is for everyone");
    assert!(replies(&rpc(&mut d, Request::Stop, 0.0))[0].starts_with("[ok]"), "and stopping");
}

#[test]
fn the_watchdog_stops_the_arm_once_when_its_state_goes_silent_for_200_ms() {
    let rig = rig();
    let mut d = Daemon::new(settings(&[]), rig.calib.clone(), vec![]);
    let now = learn(&mut d, &rig, 1.0);
    arm_at(&mut d, HOME, now);
    start_do(&mut d, &rig, Request::Do { name: "circle".into(), cell: Some(4), via: vec![], avoid: vec![] }, now);
    assert_eq!(d.mode(), "moving");
    let mut stops = Vec::new();
    let mut gos_after_stop = 0;
    for k in 1..=100 {
        let t = now + k as f64 * 0.01;
        let mut fx = Vec::new();
        // frames go on; the arm's state was last heard at `now`
        d.step(Event::Pair(pair(&rig, None, true, 5).0, pair(&rig, None, true, 5).1), t, &mut fx);
        d.step(Event::Tick, t, &mut fx);
        for e in &fx {
            match e {
                Effect::Stop(why) => stops.push((t - now, why.clone())),
                Effect::Go { .. } if !stops.is_empty() => gos_after_stop += 1,
                _ => {}
            }
        }
    }
    assert_eq!(stops.len(), 1, "{stops:?}");
    assert!(stops[0].0 > 0.2 && stops[0].0 <= 0.21 + 1e-9, "stopped {:.3} s after the last state", stops[0].0);
    assert!(stops[0].1.contains("state:o went silent"), "{}", stops[0].1);
    assert_eq!(gos_after_stop, 0, "streaming resumes only on a new do");
    assert_eq!(d.mode(), "idle");

    // the cameras go silent the same way
    arm_at(&mut d, HOME, now + 2.0);
    start_do(&mut d, &rig, Request::Do { name: "circle".into(), cell: Some(4), via: vec![], avoid: vec![] }, now + 2.0);
    let mut stop = None;
    for k in 1..=50 {
        let t = now + 2.0 + k as f64 * 0.01;
        let mut fx = Vec::new();
        d.step(Event::ArmState(HOME), t, &mut fx);
        d.step(Event::Tick, t, &mut fx);
        if let Some(Effect::Stop(why)) = fx.iter().find(|e| matches!(e, Effect::Stop(_))) {
            stop.get_or_insert((t - now - 2.0, why.clone()));
        }
    }
    let (after, why) = stop.expect("a stop");
    assert!(after <= 0.21 + 1e-9 && why.contains("cameras"), "{after} {why}");
}

#[test]
fn set_refuses_what_the_daemon_would_refuse_at_start_and_keeps_the_old_value() {
    let rig = rig();
    let mut d = Daemon::new(settings(&[]), rig.calib.clone(), vec![]);
    let mut set = |key: &str, value: &str| replies(&rpc(&mut d, Request::Set { key: key.into(), value: value.into() }, 1.0)).join(" ");
    for (key, value, says) in [
        ("safety.max_speed", "1e300", "max_speed 1e300: 0.001 to 1 m/s"),
        ("safety.max_speed", "1e-9", "0.001 to 1 m/s"),
        ("safety.max_speed", "-1", "not a positive number"),
        ("arm.time", "5", "0.1 to 1 s"),
        ("arm.time", "0.01", "0.1 to 1 s"),
        ("plan.lattice_px", "1e-9", "candidates a point"),
        ("plan.lattice_px", "nan", "not a positive number"),
    ] {
        let r = set(key, value);
        assert!(r.starts_with("[fail]") && r.contains(says), "set {key} {value}: {r}");
    }
    assert!(set("arm.time", "0.5").starts_with("[ok]"));
    assert!(set("safety.max_speed", "0.1").starts_with("[ok]"));
    assert_eq!((d.settings.arm_time, d.settings.limits.max_speed), (0.5, 0.1), "the values set, none of those refused");
}

#[test]
fn a_plan_that_arrives_after_the_arm_went_away_or_moved_sends_nothing() {
    let rig = rig();
    let mut d = Daemon::new(settings(&[]), rig.calib.clone(), vec![]);
    let mut now = learn(&mut d, &rig, 1.0);
    let request = Request::Do { name: "circle".into(), cell: Some(4), via: vec![], avoid: vec![] };
    for (what, between, says) in [
        ("the arm went away", Event::ArmDown("its port closed".into()), "the arm went away: its port closed"),
        ("the hand moved 10 cm", Event::ArmState([HOME[0] + 0.1, HOME[1], HOME[2]]), "the hand moved while planning"),
    ] {
        now += 1.0;
        arm_at(&mut d, HOME, now);
        let mut fx = Vec::new();
        let (l, r) = pair(&rig, Some(Point3::from(HOME)), true, 99);
        d.step(Event::Pair(l, r), now, &mut fx);
        let fx = rpc(&mut d, request.clone(), now);
        let Some(Effect::Plan(job)) = fx.into_iter().find(|e| matches!(e, Effect::Plan(_))) else { panic!("no plan job") };
        let reader = SceneReader { classes: &[], board: None, stereo: &job.calib.stereo, root: &job.calib.root };
        let result = plan_move(&mut Default::default(), &job.template, &job.task, &reader, &job.settings);
        assert!(result.is_ok(), "{what}: {:?}", result.err());
        let mut fx = Vec::new();
        d.step(between, now + 0.01, &mut fx);
        d.step(Event::Planned { job: job.job, result }, now + 0.02, &mut fx);
        let said = replies(&fx).join(" ");
        assert!(said.starts_with("[fail]") && said.contains(says), "{what}: {said}");
        assert!(!fx.iter().any(|e| matches!(e, Effect::Go { .. })), "{what}: a waypoint went out");
        assert_eq!(d.mode(), "idle", "{what}");
    }
}

#[test]
fn an_arm_that_does_not_follow_the_plan_is_stopped() {
    let rig = rig();
    let mut d = Daemon::new(settings(&["--safety.max_tracking_error", "0.02"]), rig.calib.clone(), vec![]);
    let now = learn(&mut d, &rig, 1.0);
    arm_at(&mut d, HOME, now);
    start_do(&mut d, &rig, Request::Do { name: "circle".into(), cell: Some(4), via: vec![], avoid: vec![] }, now);
    let mut stops = Vec::new();
    for k in 1..=600 {
        let t = now + k as f64 * 0.01;
        let mut fx = Vec::new();
        d.step(Event::Pair(pair(&rig, None, true, 5).0, pair(&rig, None, true, 5).1), t, &mut fx);
        // the hand is held where it started while the plan goes on
        d.step(Event::ArmState(HOME), t, &mut fx);
        d.step(Event::Tick, t, &mut fx);
        stops.extend(fx.iter().filter_map(|e| if let Effect::Stop(why) = e { Some((t - now, why.clone())) } else { None }));
    }
    assert_eq!(stops.len(), 1, "{stops:?}");
    // stopped on the way, not at its end (5.5 s)
    assert!(stops[0].0 < 3.0 && stops[0].1.contains("over safety.max_tracking_error (20.0 mm)"), "{stops:?}");
    assert_eq!(d.mode(), "idle");
}

#[test]
fn a_plan_that_leaves_the_box_is_refused_and_nothing_moves() {
    let rig = rig();
    // a box that ends 2 cm above the table: the demonstration's approach is higher
    let mut d = Daemon::new(settings(&["--safety.box", "-0.45 -0.35 -0.15 -0.10 0.10 0.02"]), rig.calib.clone(), vec![]);
    let now = learn(&mut d, &rig, 1.0);
    arm_at(&mut d, [-0.3, -0.1, 0.01], now);
    let fx = start_do(&mut d, &rig, Request::Do { name: "circle".into(), cell: Some(4), via: vec![], avoid: vec![] }, now);
    let r = replies(&fx);
    assert!(r[0].starts_with("[fail]") && r[0].contains("workspace box"), "{r:?}");
    assert!(!fx.iter().any(|e| matches!(e, Effect::Go { .. })));
    for k in 0..100 {
        let mut fx = Vec::new();
        d.step(Event::Tick, now + k as f64 * 0.01, &mut fx);
        assert!(!fx.iter().any(|e| matches!(e, Effect::Go { .. })), "nothing is ever sent");
    }
    // a wait that comes after the refusal is told of it, not [ok]
    let waited = replies(&rpc(&mut d, Request::Wait, now + 1.0));
    assert!(waited[0].starts_with("[fail]") && waited[0].contains("workspace box"), "{waited:?}");
}

#[test]
fn do_avoid_keeps_a_3d_plan_clear_of_a_sphere_in_the_way() {
    let rig = rig();
    for space in ["3d"] {
        let mut d = Daemon::new(settings(&["--plan.space", space, "--safety.box", "-1 -1 -1 1 1 1"]), rig.calib.clone(), vec![]);
        let now = learn(&mut d, &rig, 1.0);
        arm_at(&mut d, HOME, now);
        // a sphere on the demonstrated path, a quarter of the way along
        let t = &d.templates["circle"];
        let along = t.root.path[t.root.path.len() / 4];
        let sphere = [along[0], along[1], along[2], 0.02];
        let fx = start_do(&mut d, &rig, Request::Do { name: "circle".into(), cell: Some(4), via: vec![], avoid: vec![sphere] }, now);
        let r = replies(&fx);
        assert!(r[0].starts_with("[ok] planned"), "{space}: {r:?}");
        // the whole plan, streamed out
        let mut sent: Vec<[f64; 3]> = fx.iter().filter_map(|e| if let Effect::Go { xyz, .. } = e { Some(*xyz) } else { None }).collect();
        for k in 1..2000 {
            let mut fx = Vec::new();
            let t = now + k as f64 * 0.01;
            d.step(Event::Pair(pair(&rig, None, true, 5).0, pair(&rig, None, true, 5).1), t, &mut fx);
            d.step(Event::ArmState(sent.last().copied().unwrap_or(HOME)), t, &mut fx);
            d.step(Event::Tick, t, &mut fx);
            sent.extend(fx.iter().filter_map(|e| if let Effect::Go { xyz, .. } = e { Some(*xyz) } else { None }));
            if d.mode() == "idle" {
                break;
            }
        }
        let closest =
            sent.iter().map(|p| ((p[0] - sphere[0]).powi(2) + (p[1] - sphere[1]).powi(2) + (p[2] - sphere[2]).powi(2)).sqrt()).fold(f64::INFINITY, f64::min);
        eprintln!("plan.space {space}: {} waypoints, the closest {:.1} mm from the sphere's centre (radius 20 mm, margin 10 mm)", sent.len(), closest * 1000.0);
        assert!(closest >= 0.02 + 0.005, "{space}: the plan passes {:.1} mm from the centre", closest * 1000.0);
        // a sphere around the arm's hand: refused
        let mut fx = Vec::new();
        d.stop("next", &mut fx);
        arm_at(&mut d, HOME, now + 30.0);
        let fx = start_do(
            &mut d,
            &rig,
            Request::Do { name: "circle".into(), cell: Some(4), via: vec![], avoid: vec![[HOME[0], HOME[1], HOME[2], 0.02]] },
            now + 30.0,
        );
        assert!(replies(&fx)[0].starts_with("[fail]"), "{space}: {:?}", replies(&fx));
    }
    // in image space, the two cameras cannot agree on a way round: refused with the way out
    let mut d = Daemon::new(settings(&[]), rig.calib.clone(), vec![]);
    let now = learn(&mut d, &rig, 1.0);
    arm_at(&mut d, HOME, now);
    let fx = start_do(&mut d, &rig, Request::Do { name: "circle".into(), cell: Some(4), via: vec![], avoid: vec![[-0.3, -0.2, 0.1, 0.02]] }, now);
    assert!(replies(&fx)[0].contains("plan.space 3d"), "{:?}", replies(&fx));
}

/// The replies among `fx`, after `event` is stepped at `now`.
fn replies_to(d: &mut Daemon, event: Event, now: f64) -> Vec<String> {
    let mut fx = Vec::new();
    d.step(event, now, &mut fx);
    replies(&fx)
}

#[test]
fn a_plan_or_a_file_the_workers_have_no_room_for_is_refused_at_once_and_a_forget_refused_forgets_nothing() {
    let rig = rig();
    let mut d = Daemon::new(settings(&[]), rig.calib.clone(), Vec::new());
    let (mut now, learnt) = learn_saving(&mut d, &rig, 0.0);
    let do_circle = || Request::Do { name: "circle".into(), cell: Some(4), via: vec![], avoid: vec![] };
    let (plans, queued) = crossbeam_channel::bounded(worker::PLAN_QUEUE);
    let ask = |d: &mut Daemon, now: f64| {
        arm_at(d, HOME, now);
        let (l, r) = pair(&rig, Some(Point3::from(HOME)), true, 99);
        d.step(Event::Pair(l, r), now, &mut Vec::new());
        let Some(Effect::Plan(job)) = rpc(d, do_circle(), now).into_iter().find(|e| matches!(e, Effect::Plan(_))) else { panic!("no plan job") };
        worker::submit_plan(&plans, job)
    };
    // a planner that never answers: the first plan waits in its queue, and the heart gives up on it
    assert!(ask(&mut d, now).is_none(), "the first plan is queued");
    now += 6.0;
    let given_up = replies_to(&mut d, Event::Tick, now);
    assert!(given_up[0].contains("gave no answer"), "{given_up:?}");
    let refused = ask(&mut d, now).expect("no room for the second plan");
    let said = replies_to(&mut d, refused, now);
    assert!(said[0].starts_with("[fail]") && said[0].contains("refused: the planner is busy"), "{said:?}");
    assert_eq!(d.mode(), "idle", "a refused plan moves nothing");
    assert!(replies(&rpc(&mut d, Request::Wait, now))[0].contains("the planner is busy"));
    assert_eq!(queued.len(), 1, "the refused plan was not queued");

    // a file worker held up by a slow disk
    let (files, waiting) = crossbeam_channel::bounded(worker::FILE_QUEUE);
    for k in 0..worker::FILE_QUEUE {
        assert!(worker::submit_file(&files, FileJob::Forget(100 + k as u64, "old".into())).is_none());
    }
    let saved = worker::submit_file(&files, FileJob::Save(7, learnt)).expect("no room for the save");
    let said = replies_to(&mut d, saved, now);
    assert!(said[0].starts_with("[fail]") && said[0].contains("circle is learnt but not saved"), "{said:?}");
    let Some(Effect::Forget(id, name)) = rpc(&mut d, Request::Forget { name: "circle".into() }, now).into_iter().next() else { panic!("no forget job") };
    let said = replies_to(&mut d, worker::submit_file(&files, FileJob::Forget(id, name)).expect("no room for the forget"), now);
    assert!(said[0].starts_with("[fail]") && said[0].contains("circle is not forgotten"), "{said:?}");
    assert_eq!(waiting.len(), worker::FILE_QUEUE, "neither was queued");
    // a template whose file could not be removed is still known, as it will be at the next start
    assert!(d.templates.contains_key("circle"), "a forget refused forgets nothing");
    let Some(Effect::Forget(id, _)) = rpc(&mut d, Request::Forget { name: "circle".into() }, now).into_iter().next() else { panic!("no forget job") };
    let said = replies_to(&mut d, Event::Worked { id, result: Err("templates/circle: permission denied".into()) }, now);
    assert!(said[0].starts_with("[fail]") && d.templates.contains_key("circle"), "{said:?}");
    let Some(Effect::Forget(id, _)) = rpc(&mut d, Request::Forget { name: "circle".into() }, now).into_iter().next() else { panic!("no forget job") };
    assert!(d.templates.contains_key("circle"), "known until its file is gone");
    let said = replies_to(&mut d, Event::Worked { id, result: Ok("forgot circle".into()) }, now);
    assert!(said[0].starts_with("[ok]") && !d.templates.contains_key("circle"), "{said:?}");
}

#[test]
fn a_learn_stopped_by_the_close_is_saved_and_answered_and_a_late_request_is_refused() {
    let rig = rig();
    let mut d = Daemon::new(settings(&[]), rig.calib.clone(), Vec::new());
    let mut now = 0.0;
    d.step(Event::Pair(pair(&rig, Some(Point3::from(HOME)), true, 1).0, pair(&rig, Some(Point3::from(HOME)), true, 1).1), now, &mut Vec::new());
    assert!(replies(&rpc(&mut d, Request::Learn { name: "circle".into(), cell: Some(4) }, now)).is_empty());
    // the whole circle, but not the stillness that would end the demonstration by itself
    for (i, (p, _)) in circle_demo(&rig.board, 4, 20.0, 0.001).iter().enumerate() {
        now += 0.05;
        let (l, r) = pair(&rig, Some(*p), true, 1_000_000_000 + i as u64 * 50_000_000);
        d.step(Event::Pair(l, r), now, &mut Vec::new());
    }
    assert_eq!(d.mode(), "learning");
    let mut fx = Vec::new();
    d.stop("terminated", &mut fx);
    let Some(Effect::Save(id, t)) = fx.into_iter().find(|e| matches!(e, Effect::Save(..))) else { panic!("the learn stopped is not saved") };
    // the file worker's answer and a request that came in as the loop ended, both left after it
    let left = [
        Event::Worked { id, result: Ok(format!("learnt {}, saved in templates/{}", t.name, t.name)) },
        Event::Rpc { id: 8, request: Request::Status, peer: None },
        Event::Tick,
    ];
    let mut fx = Vec::new();
    d.closing(left, "terminated", &mut fx);
    let said: Vec<(u64, String)> = fx
        .iter()
        .map(|e| match e {
            Effect::Reply(id, b) => (*id, to_text(b)),
            _ => panic!("closing did more than answer"),
        })
        .collect();
    assert_eq!(said.len(), 2, "{said:?}");
    assert!(said[0].0 == 7 && said[0].1.starts_with("[ok]") && said[0].1.contains("saved in"), "{said:?}");
    assert!(said[1].0 == 8 && said[1].1.contains("the daemon is closing (terminated)"), "{said:?}");
}

#[test]
fn a_hand_that_moved_while_planning_is_led_to_the_first_waypoint_at_the_speed_limit() {
    let rig = rig();
    let mut d = Daemon::new(settings(&[]), rig.calib.clone(), vec![]);
    let mut now = learn(&mut d, &rig, 1.0) + 1.0;
    arm_at(&mut d, HOME, now);
    let (l, r) = pair(&rig, Some(Point3::from(HOME)), true, 99);
    d.step(Event::Pair(l, r), now, &mut Vec::new());
    let fx = rpc(&mut d, Request::Do { name: "circle".into(), cell: Some(4), via: vec![], avoid: vec![] }, now);
    let Some(Effect::Plan(job)) = fx.into_iter().find(|e| matches!(e, Effect::Plan(_))) else { panic!("no plan job") };
    let reader = SceneReader { classes: &[], board: None, stereo: &job.calib.stereo, root: &job.calib.root };
    let result = plan_move(&mut Default::default(), &job.template, &job.task, &reader, &job.settings);
    // the hand moves 3 cm while the plan is made: under a step, so the plan stands
    let moved = [HOME[0] + 0.03, HOME[1], HOME[2]];
    d.step(Event::ArmState(moved), now + 0.01, &mut Vec::new());
    // and a trajectory time set meanwhile holds from the next do, as the reply says
    let set = replies(&rpc(&mut d, Request::Set { key: "arm.time".into(), value: "0.5".into() }, now + 0.01));
    assert!(set[0].contains("the move now planning keeps the settings it began with"), "{set:?}");
    now += 0.02;
    let mut fx = Vec::new();
    d.step(Event::Planned { job: job.job, result }, now, &mut fx);
    assert!(fx.iter().all(|e| !matches!(e, Effect::Go { time, .. } if *time != 0.1)), "the move streams with the arm.time it began with");
    let mut targets: Vec<[f64; 3]> = fx.iter().filter_map(|e| if let Effect::Go { xyz, .. } = e { Some(*xyz) } else { None }).collect();
    assert_eq!(targets.len(), 1, "{:?}", replies(&fx));
    assert!(distance(&targets[0], &moved) < 1e-9, "the first target is where the hand is, not {:?}", targets[0]);
    // an arm that is where it is sent, and the targets after: none further apart than the limit allows a tick
    for _ in 0..15 {
        d.step(Event::ArmState(*targets.last().unwrap()), now, &mut Vec::new());
        now += 0.01;
        let mut fx = Vec::new();
        d.step(Event::Tick, now, &mut fx);
        targets.extend(fx.iter().filter_map(|e| if let Effect::Go { xyz, .. } = e { Some(*xyz) } else { None }));
    }
    assert_eq!(d.mode(), "moving");
    let fastest = targets.windows(2).map(|w| distance(&w[0], &w[1]) / 0.01).fold(0.0, f64::max);
    assert!(fastest <= 0.2 * 1.001, "{fastest} m/s between targets");
    assert!(distance(targets.last().unwrap(), &moved) > 0.02, "the arm is led on towards the plan");
}

fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

#[test]
fn waits_are_held_up_to_a_bound_and_the_rest_refused() {
    let rig = rig();
    let mut d = Daemon::new(settings(&[]), rig.calib.clone(), Vec::new());
    d.step(Event::Pair(pair(&rig, Some(Point3::from(HOME)), true, 1).0, pair(&rig, Some(Point3::from(HOME)), true, 1).1), 0.0, &mut Vec::new());
    assert!(replies(&rpc(&mut d, Request::Learn { name: "circle".into(), cell: Some(4) }, 0.0)).is_empty());
    for _ in 0..64 {
        assert!(replies(&rpc(&mut d, Request::Wait, 0.0)).is_empty(), "a wait is held until the learn ends");
    }
    let refused = replies(&rpc(&mut d, Request::Wait, 0.0));
    assert!(refused[0].starts_with("[fail]") && refused[0].contains("64 requests already wait for this learning"), "{refused:?}");
}

#[test]
fn a_learn_ends_at_its_limit_by_the_daemons_clock_when_the_frames_stamps_stand_still() {
    let rig = rig();
    let mut d = Daemon::new(settings(&[]), rig.calib.clone(), Vec::new());
    let (l, r) = pair(&rig, Some(Point3::from(HOME)), true, 1);
    d.step(Event::Pair(l, r), 0.0, &mut Vec::new());
    assert!(replies(&rpc(&mut d, Request::Learn { name: "circle".into(), cell: Some(4) }, 0.0)).is_empty());
    // the same stamp again and again: by the frames, no time passes
    for k in 1..=61 {
        let (l, r) = pair(&rig, Some(Point3::from(HOME)), true, 1);
        d.step(Event::Pair(l, r), k as f64, &mut Vec::new());
        let said = replies_to(&mut d, Event::Tick, k as f64);
        if k <= 60 {
            assert!(said.is_empty() && d.mode() == "learning", "at {k} s: {said:?}");
        } else {
            assert!(said[0].starts_with("[fail]") && said[0].contains("no demonstration ended within 60 s"), "{said:?}");
        }
    }
    assert_eq!(d.mode(), "idle");
}
