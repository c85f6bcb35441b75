//! The daemon's heart: one struct fed events, giving effects, with no I/O and
//! no threads, so that every rule (what `do` needs, when the watchdog stops
//! the arm, how a move is paced) is tested with a manual clock. Time is the
//! event's `now`, seconds on a monotonic clock.

use std::collections::{BTreeMap, VecDeque};
use std::net::IpAddr;
use std::sync::Arc;

use mimic_protocol::bottle::{Bottle, Value};

mod replies;

use super::event::{Effect, Event, IoStats, PlanJob, ReplyId};
use super::planning::{Move, PlanSettings, TaskScene};
use super::recorder::Recorder;
use super::rpc::{fail, ok, pair, text, Request, HELP};
use super::safety::{distance, Source, Watchdog};
use super::scene::SceneReader;
use super::settings::Settings;
use super::store::Learnt;
use super::tracking::Observation;
use crate::plan::Units;
use crate::vision::calib::{RootFromCamera, Stereo};

/// Frames older than this are not "the scene in view".
const FRESH_S: f64 = 0.5;
/// Most `wait` requests held at once: each is answered when the run ends, and a
/// flood of them (writes that want no answer) must not grow without bound.
const MAX_WAITING: usize = 64;
/// A plan that takes longer is given up (the planner is silent).
const PLAN_TIMEOUT_S: f64 = 5.0;
/// Where a path with a time for each point is at `t`: on the line between the
/// points either side, the first before its time, the last after it.
fn along(path: &[[f64; 3]], times: &[f64], t: f64) -> [f64; 3] {
    let j = times.partition_point(|x| *x <= t);
    match (j.checked_sub(1).and_then(|i| path.get(i).zip(times.get(i))), path.get(j).zip(times.get(j))) {
        (Some((a, ta)), Some((b, tb))) if tb > ta => std::array::from_fn(|k| a[k] + (b[k] - a[k]) * (t - ta) / (tb - ta)),
        (_, Some((b, _))) => *b,
        (Some((a, _)), None) => *a,
        (None, None) => [0.0; 3],
    }
}

/// The move from where the hand is as it begins: the hand may have moved while
/// the plan was made (by less than a step, or the plan is refused), and the way
/// from it to the first waypoint is streamed at the speed limit like every
/// other step, not sent at once for the arm to close in one trajectory time.
fn lead_in(mut mv: Move, hand: [f64; 3], max_speed: f64) -> Move {
    let (Some(first), Some(&due)) = (mv.path.first(), mv.times.first()) else { return mv };
    let shift = (distance(&hand, first) / max_speed - due).max(0.0);
    mv.times.iter_mut().for_each(|t| *t += shift);
    mv.path.insert(0, hand);
    mv.times.insert(0, 0.0);
    mv
}

/// How far the iCub's minimum-jerk filter a / (s^3 + c s^2 + b s + a) trails a
/// target moving at a steady speed, in trajectory times: b / a of iKin's gains.
const RAMP_LAG: f64 = 84.9812819469538 / 150.765868956161;

/// The plan's time when the clock read `t`, from the targets `sent` (when, plan
/// time): between two, on the line joining them; before the first, its time.
fn plan_time_at(sent: &VecDeque<(f64, f64)>, t: f64) -> f64 {
    let i = sent.partition_point(|s| s.0 <= t);
    match (i.checked_sub(1).and_then(|i| sent.get(i)), sent.get(i)) {
        (Some(a), Some(b)) if b.0 > a.0 => a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0),
        (Some(a), _) => a.1 + (t - a.0).clamp(0.0, MAX_ADVANCE_S),
        (None, Some(b)) => b.1,
        (None, None) => 0.0,
    }
}

/// How often the loop wakes to send the next target (s).
pub const TICK_S: f64 = 0.01;

/// The most of the plan's time one target moves on from the one before (s): a
/// loop woken late holds the plan back by the rest, not letting the target jump
/// over it, whose jump the filter would add to the plan's speed.
const MAX_ADVANCE_S: f64 = 1.2 * TICK_S;

pub struct Calibration {
    pub stereo: Stereo,
    pub root: RootFromCamera,
}

enum Mode {
    Idle,
    Learning {
        rec: Box<Recorder>,
        reply: ReplyId,
        /// When the learn was asked for (the daemon's clock).
        since: f64,
    },
    /// `scene_at`: when the stereo pair the task was read from arrived;
    /// `scene_stamp`: its left frame's stamp (s, the camera's clock, as on tracks:o).
    Planning {
        job: u64,
        reply: ReplyId,
        since: f64,
        scene_at: f64,
        scene_stamp: f64,
        /// The trajectory time the move will stream with, as it was at the request.
        time: f64,
    },
    Moving {
        mv: Move,
        next: usize,
        error: f64,
        /// The trajectory time the move streams with, as it was when it began.
        time: f64,
        /// When each target was sent, and the plan's time it was at, as far back
        /// as the controller's lag (and the one before): the plan's clock.
        sent: VecDeque<(f64, f64)>,
        /// When the move began.
        began: f64,
    },
    Settling {
        mv: Move,
        since: f64,
        error: f64,
        /// How long late wakes held the plan back (s).
        held: f64,
    },
}

impl Mode {
    fn name(&self) -> &'static str {
        match self {
            Mode::Idle => "idle",
            Mode::Learning { .. } => "learning",
            Mode::Planning { .. } => "planning",
            Mode::Moving { .. } => "moving",
            Mode::Settling { .. } => "settling",
        }
    }
}

pub struct Daemon {
    pub settings: Settings,
    calib: Arc<Calibration>,
    pub templates: BTreeMap<String, Learnt>,
    mode: Mode,
    watchdog: Watchdog,
    latest: Option<(Observation, Observation, f64)>,
    arm: Option<([f64; 3], f64)>,
    arm_up: bool,
    waiting: Vec<ReplyId>,
    /// Templates whose files are being removed, by the request: known until that is done.
    forgetting: Vec<(ReplyId, String)>,
    next_job: u64,
    /// Why the last learn or move ended, for `status`.
    last: String,
    /// What those waiting for it were answered: a `wait` that comes after gets the same.
    last_reply: Option<Bottle>,
    pub io: IoStats,
}

impl Daemon {
    pub fn new(settings: Settings, calib: Arc<Calibration>, templates: Vec<Learnt>) -> Self {
        let watchdog = Watchdog::new(settings.watchdog_s);
        Daemon {
            settings,
            calib,
            templates: templates.into_iter().map(|t| (t.name.clone(), t)).collect(),
            mode: Mode::Idle,
            watchdog,
            latest: None,
            arm: None,
            arm_up: false,
            waiting: Vec::new(),
            forgetting: Vec::new(),
            next_job: 0,
            last: String::new(),
            last_reply: None,
            io: IoStats::default(),
        }
    }

    pub fn mode(&self) -> &'static str {
        self.mode.name()
    }

    fn reader(&self) -> SceneReader<'_> {
        SceneReader { classes: &self.settings.classes, board: self.settings.board, stereo: &self.calib.stereo, root: &self.calib.root }
    }

    /// Every change of mode goes through here, and is logged once.
    fn enter(&mut self, mode: Mode, why: &str) {
        tracing::info!("{} -> {}: {why}", self.mode.name(), mode.name());
        self.mode = mode;
    }

    /// Back to idle with `outcome`: the `wait`ers hear it, and `events:o` too.
    fn end(&mut self, outcome: Result<String, String>, kind: &str, fx: &mut Vec<Effect>) {
        let (line, reply) = match &outcome {
            Ok(s) => (s.clone(), ok(vec![text(kind), text(s.clone())])),
            Err(e) => (e.clone(), fail(format!("{kind}: {e}"))),
        };
        for id in self.waiting.drain(..) {
            fx.push(Effect::Reply(id, reply.clone()));
        }
        self.last_reply = Some(reply);
        fx.push(Effect::Emit(Bottle(vec![text(kind), text(line.clone())])));
        self.last = format!("{kind}: {line}");
        self.enter(Mode::Idle, &self.last.clone());
    }

    pub fn step(&mut self, event: Event, now: f64, fx: &mut Vec<Effect>) {
        match event {
            Event::Rpc { id, request, peer } => self.rpc(id, request, peer, now, fx),
            Event::Pair(l, r) => self.pair(l, r, now, fx),
            Event::ArmState(xyz) => {
                self.arm = Some((xyz, now));
                self.watchdog.fed(Source::ArmState, now);
                // how far the hand is from where the plan has it now: where the
                // targets were the controller's lag ago
                let mut off = 0.0;
                if let Mode::Moving { mv, error, time, sent, .. } = &mut self.mode {
                    off = distance(&xyz, &along(&mv.path, &mv.times, plan_time_at(sent, now - RAMP_LAG * *time)));
                    *error = error.max(off);
                }
                // an arm that does not follow (held, hitting something, cutting corners
                // at a long arm.time) is not where the limits were checked
                let limit = self.settings.max_tracking_error;
                if off > limit {
                    self.stop(
                        &format!("the hand is {:.1} mm from where the plan has it, over safety.max_tracking_error ({:.1} mm)", off * 1000.0, limit * 1000.0),
                        fx,
                    );
                }
            }
            Event::ArmUp => {
                self.arm_up = true;
                fx.push(Effect::Emit(Bottle(vec![text("arm"), text("connected")])));
            }
            Event::ArmDown(why) => {
                self.arm_up = false;
                self.arm = None;
                self.watchdog.disarm(Source::ArmState);
                if matches!(self.mode, Mode::Moving { .. } | Mode::Settling { .. }) {
                    self.end(Err(format!("the arm went away: {why}")), "stopped", fx);
                } else if matches!(self.mode, Mode::Planning { .. }) {
                    // the plan would start from where the arm was, with nothing to send it to
                    self.stop(&format!("the arm went away: {why}"), fx);
                }
            }
            Event::Planned { job, result } => self.planned(job, result, now, fx),
            Event::Worked { id, result } => self.worked(id, result, fx),
            Event::Tick => self.tick(now, fx),
        }
    }

    fn rpc(&mut self, id: ReplyId, request: Request, peer: Option<IpAddr>, now: f64, fx: &mut Vec<Effect>) {
        let allowed = self.settings.allow.is_empty() || peer.is_some_and(|p| self.settings.allow.contains(&p));
        if request.changes() && !allowed {
            let who = peer.map_or("an unknown host".to_string(), |p| p.to_string());
            fx.push(Effect::Reply(id, fail(format!("{who} is not in the allow-list for commands that move the arm or change what the daemon keeps"))));
            return;
        }
        let reply = match request {
            Request::Help => ok(HELP.iter().map(|h| text(*h)).collect()),
            Request::Status => self.status(now),
            Request::Templates => ok(self.templates.keys().map(|k| text(k.clone())).collect()),
            Request::Show { name } => match self.templates.get(&name) {
                Some(t) => ok(replies::show(t)),
                None => fail(format!("no template {name:?}; say templates")),
            },
            // forgotten once its file is gone: one that stays (a disk error) would come back at the next start
            Request::Forget { name } if self.templates.contains_key(&name) => {
                self.forgetting.push((id, name.clone()));
                return fx.push(Effect::Forget(id, name));
            }
            Request::Forget { name } => fail(format!("no template {name:?}; say templates")),
            Request::Learn { name, cell } => match self.learn(&name, cell, now) {
                Ok(rec) => {
                    self.enter(Mode::Learning { rec: Box::new(rec), reply: id, since: now }, &format!("learn {name}"));
                    return;
                }
                Err(e) => fail(e),
            },
            Request::Do { name, cell, via, avoid } => match self.start_do(&name, cell, via, avoid, now) {
                Ok(job) => {
                    self.next_job += 1;
                    let token = self.next_job;
                    self.watchdog.fed(Source::Planner, now);
                    let (scene_at, scene_stamp) = self.latest.map_or((now, 0.0), |l| (l.2, l.0.stamp_ns as f64 * 1e-9));
                    // what the plan is made of, for a log that explains a move
                    let frames = self.latest.map_or(String::new(), |(l, r, _)| format!("the scene of frames {}/{}, ", l.sequence, r.sequence));
                    let [x, y, z] = job.task.start;
                    let why = format!("do {name} ({frames}the arm at {x:.4} {y:.4} {z:.4} m)");
                    fx.push(Effect::Plan(Box::new(PlanJob { job: token, ..job })));
                    self.enter(Mode::Planning { job: token, reply: id, since: now, scene_at, scene_stamp, time: self.settings.arm_time }, &why);
                    return;
                }
                Err(e) => {
                    // a script's `do X` then `wait` hears that X was refused, not how the
                    // move before it ended (one refused while a move runs changes nothing)
                    if matches!(self.mode, Mode::Idle) {
                        self.last_reply = Some(fail(format!("refused: {e}")));
                    }
                    fail(e)
                }
            },
            Request::Wait => {
                if matches!(self.mode, Mode::Idle) {
                    // what ended last, answered as it was to those who waited: a move that
                    // failed before the wait came is a failure still
                    self.last_reply.clone().unwrap_or_else(|| ok(vec![text("idle"), text("nothing has run yet")]))
                } else if self.waiting.len() >= MAX_WAITING {
                    fail(format!("{MAX_WAITING} requests already wait for this {}: ask again when it ends", self.mode.name()))
                } else {
                    return self.waiting.push(id);
                }
            }
            Request::Stop => {
                let was = self.mode.name();
                self.stop("stop asked", fx);
                ok(vec![text(format!("stopped ({was})"))])
            }
            Request::Set { key, value } => match self.set(&key, &value) {
                // a move under way keeps the pace and limits it was planned with
                Ok(()) if matches!(self.mode, Mode::Moving { .. } | Mode::Planning { .. }) => {
                    ok(vec![text(key), text(value), text(format!("from the next do: the move now {} keeps the settings it began with", self.mode.name()))])
                }
                Ok(()) => ok(vec![text(key), text(value)]),
                Err(e) => fail(e),
            },
            Request::Quit => {
                self.stop("quitting", fx);
                fx.push(Effect::Reply(id, ok(vec![text("bye")])));
                return fx.push(Effect::Quit);
            }
        };
        fx.push(Effect::Reply(id, reply));
    }

    fn fresh_pair(&self, now: f64) -> Result<(Observation, Observation), String> {
        // a camera whose frames are all refused (a format, a size) is the likely reason
        let refused: String =
            self.io.cameras.iter().filter(|c| c.malformed > 0).map(|c| format!("; camera {} refused {} frames", c.name, c.malformed)).collect();
        let why = if refused.is_empty() { String::new() } else { format!("{refused} (the log says why)") };
        match self.latest {
            Some((l, r, at)) if now - at <= FRESH_S => Ok((l, r)),
            Some((_, _, at)) => Err(format!("no stereo pair from the cameras for {:.1} s{why}", now - at)),
            None => Err(format!("no stereo pair from the cameras yet{why}")),
        }
    }

    fn learn(&self, name: &str, cell: Option<usize>, now: f64) -> Result<Recorder, String> {
        if !matches!(self.mode, Mode::Idle) {
            return Err(format!("busy {}: stop first", self.mode.name()));
        }
        let pair = self.fresh_pair(now)?;
        let (left, _) = self.reader().features(&pair, cell)?;
        if left.is_empty() {
            return Err("no scene markers in view of both cameras: a template needs features".into());
        }
        Ok(Recorder::new(name, cell, self.settings.demo))
    }

    fn start_do(&self, name: &str, cell: Option<usize>, via: Vec<[f64; 3]>, avoid: Vec<[f64; 4]>, now: f64) -> Result<PlanJob, String> {
        if !matches!(self.mode, Mode::Idle) {
            return Err(format!("busy {}: stop first", self.mode.name()));
        }
        let template = self.templates.get(name).ok_or_else(|| format!("no template {name:?}; say templates"))?;
        // a template learnt in a board cell is matched by that cell's corners, which only a cell names
        if let (Some(learnt), None) = (template.cell, cell) {
            return Err(format!("{name} was learnt in board cell {learnt}: say do {name} cell K (0 to 8)"));
        }
        if !self.arm_up {
            return Err(format!("the arm {} is not connected", self.settings.controller));
        }
        let start = match self.arm {
            Some((xyz, at)) if now - at <= self.settings.watchdog_s => xyz,
            _ => return Err(format!("the arm's state:o has been silent for over {} ms", self.settings.watchdog_s * 1000.0)),
        };
        let pair = self.fresh_pair(now)?;
        let (left, right) = self.reader().features(&pair, cell)?;
        let s = &self.settings;
        let settings = PlanSettings {
            space: s.space,
            image: s.params(Units::Px),
            metric: s.params(Units::M),
            limit_px: s.stereo_limit_px,
            limits: s.limits,
            obstacle_margin: s.obstacle_margin,
        };
        Ok(PlanJob { job: 0, template: template.clone(), task: TaskScene { left, right, start, via, avoid }, settings, calib: self.calib.clone() })
    }

    fn planned(&mut self, job: u64, result: Result<Move, String>, now: f64, fx: &mut Vec<Effect>) {
        let Mode::Planning { job: want, reply, since, scene_at, scene_stamp, time } = self.mode else { return };
        if job != want {
            return;
        }
        self.watchdog.disarm(Source::Planner);
        // planned from where the hand was at the request: its first step is checked again from where it is now
        let result = result.and_then(|mv| match self.arm.map(|a| a.0) {
            Some(hand) => self.settings.limits.check(&hand, &mv.path).map(|_| mv).map_err(|e| format!("unsafe: the hand moved while planning: {e}")),
            None => Err("the arm's position is not known".to_string()),
        });
        match result {
            Ok(mv) => {
                let figures = vec![
                    pair("waypoints", Value::Int32(mv.path.len() as i32)),
                    pair("duration_ms", Value::Int32((mv.times.last().copied().unwrap_or(0.0) * 1000.0).round() as i32)),
                    pair("plan_us", Value::Int32(mv.plan_us.min(i32::MAX as u64) as i32)),
                    // from the request to the first waypoint sent, which goes out in this step
                    pair("do_to_first_waypoint_us", Value::Int32(((now - since) * 1e6).round() as i32)),
                    // from the stereo pair the scene was read from (as it reached the loop)
                    pair("pair_to_first_waypoint_us", Value::Int32(((now - scene_at) * 1e6).round() as i32)),
                    // that pair's stamp, for a timer of the whole way from the camera
                    pair("pair_stamp", Value::Float64(scene_stamp)),
                    pair("adjustments", Value::Int32(mv.adjustments as i32)),
                ];
                fx.push(Effect::Reply(reply, ok([vec![text("planned")], figures.clone()].concat())));
                fx.push(Effect::Emit(Bottle([vec![text("planned"), text(mv.template.clone())], figures].concat())));
                fx.push(Effect::Emit(Bottle(vec![text("moving"), text(mv.template.clone())])));
                let hand = self.arm.map_or(mv.path[0], |a| a.0);
                let mv = lead_in(mv, hand, self.settings.limits.max_speed);
                let why = format!("{} waypoints over {:.2} s", mv.path.len(), mv.times.last().copied().unwrap_or(0.0));
                let sent = VecDeque::from([(now, 0.0)]);
                self.enter(Mode::Moving { mv, next: 0, error: 0.0, time, sent, began: now }, &why);
                self.tick(now, fx);
            }
            Err(e) => {
                fx.push(Effect::Reply(reply, fail(format!("refused: {e}"))));
                self.end(Err(e), "refused", fx);
            }
        }
    }

    fn pair(&mut self, l: Observation, r: Observation, now: f64, fx: &mut Vec<Effect>) {
        self.latest = Some((l, r, now));
        self.watchdog.fed(Source::Frames, now);
        if let Mode::Learning { rec, reply, .. } = &mut self.mode {
            let reader = SceneReader { classes: &self.settings.classes, board: self.settings.board, stereo: &self.calib.stereo, root: &self.calib.root };
            let too_long = rec.started_ns.is_some_and(|s| l.stamp_ns.saturating_sub(s) as f64 * 1e-9 > self.settings.max_record_s);
            let outcome = match rec.push(&(l, r), &reader, self.settings.stereo_limit_px) {
                Some(o) => o,
                None if too_long => Err(format!("no demonstration ended within {} s", self.settings.max_record_s)),
                None => return,
            };
            let reply = *reply;
            self.learnt(outcome, reply, fx);
        }
    }

    fn learnt(&mut self, outcome: Result<Learnt, String>, reply: ReplyId, fx: &mut Vec<Effect>) {
        match outcome {
            Ok(t) => {
                let line = format!("{} ({} points, {} features)", t.name, t.root.path.len(), t.root.features.len());
                self.templates.insert(t.name.clone(), t.clone());
                fx.push(Effect::Save(reply, Box::new(t)));
                self.end(Ok(line), "learnt", fx);
            }
            Err(e) => {
                fx.push(Effect::Reply(reply, fail(format!("learn: {e}"))));
                self.end(Err(e), "learn failed", fx);
            }
        }
    }

    fn tick(&mut self, now: f64, fx: &mut Vec<Effect>) {
        if matches!(self.mode, Mode::Moving { .. } | Mode::Settling { .. }) {
            if let Some(source) = self.watchdog.silent(now) {
                let what = match source {
                    Source::Frames => "the cameras",
                    Source::ArmState => "the arm's state:o",
                    Source::Planner => "the planner",
                };
                return self.stop(&format!("{what} went silent for over {} ms", self.settings.watchdog_s * 1000.0), fx);
            }
        }
        // by the daemon's own clock too: frames whose stamps stand still, or no frames at all
        if let Mode::Learning { since, reply, .. } = self.mode {
            if now - since > self.settings.max_record_s {
                return self.learnt(Err(format!("no demonstration ended within {} s", self.settings.max_record_s)), reply, fx);
            }
        }
        if let Mode::Planning { since, .. } = self.mode {
            if now - since > PLAN_TIMEOUT_S {
                self.watchdog.disarm(Source::Planner);
                if let Mode::Planning { reply, .. } = self.mode {
                    fx.push(Effect::Reply(reply, fail(format!("the planner gave no answer within {PLAN_TIMEOUT_S} s"))));
                }
                return self.end(Err("the planner went silent".into()), "refused", fx);
            }
        }
        let hand = self.arm.map(|a| a.0);
        match &mut self.mode {
            Mode::Moving { mv, next, error, time, sent, began } => {
                // the plan where it is due now, on the line between its waypoints: each
                // tick a target, so that the arm follows the line, not a staircase of
                // waypoints, which its filter would take faster than planned; and none
                // ahead of time, nor a jump over a late wake (MAX_ADVANCE_S)
                let (sent_at, clock) = sent.back().copied().unwrap_or((now, 0.0));
                let at = clock + (now - sent_at).clamp(0.0, MAX_ADVANCE_S);
                sent.push_back((now, at));
                while sent.get(1).is_some_and(|s| s.0 <= now - RAMP_LAG * *time) {
                    sent.pop_front();
                }
                *next = mv.times.partition_point(|t| *t <= at);
                fx.push(Effect::Go { xyz: along(&mv.path, &mv.times, at), time: *time });
                if *next == mv.path.len() {
                    let (mv, error, held) = (std::mem::replace(mv, empty_move()), *error, (now - *began - at).max(0.0));
                    self.enter(Mode::Settling { mv, since: now, error, held }, "every waypoint sent");
                }
            }
            Mode::Settling { mv, since, error, held } => {
                let last = mv.path[mv.path.len() - 1];
                let off = hand.map_or(f64::INFINITY, |h| distance(&h, &last));
                if off <= self.settings.done_tolerance {
                    let planned = mv.times.last().copied().unwrap_or(0.0);
                    // a plan held back by late wakes took longer than planned: said so
                    let late = if *held >= 0.05 { format!(" (held back {held:.2} s by a late loop)") } else { String::new() };
                    let line = format!("{} in {:.2} s{late}, largest tracking error {:.1} mm", mv.template, planned + *held, *error * 1000.0);
                    return self.end(Ok(line), "done", fx);
                }
                if now - *since > self.settings.done_timeout_s {
                    let line = format!("the hand is {:.1} mm from the last waypoint {:.1} s after it was sent", off * 1000.0, self.settings.done_timeout_s);
                    fx.push(Effect::Stop(line.clone()));
                    self.end(Err(line), "stopped", fx);
                }
            }
            _ => {}
        }
    }

    /// A template file written or removed: the request is answered, and a forget
    /// forgets once the file is gone.
    fn worked(&mut self, id: ReplyId, result: Result<String, String>, fx: &mut Vec<Effect>) {
        if let Some(at) = self.forgetting.iter().position(|f| f.0 == id) {
            let (_, name) = self.forgetting.swap_remove(at);
            if result.is_ok() {
                self.templates.remove(&name);
            }
        }
        fx.push(Effect::Reply(id, result.map_or_else(fail, |s| ok(vec![text(s)]))))
    }

    /// The events left as the daemon closes, after [`Daemon::stop`] and the
    /// workers' end: a file the worker finished is answered as ever (a learn
    /// stopped by the close is saved, and its asker told), a request that came
    /// in meanwhile is refused, and nothing else is done.
    pub fn closing(&mut self, events: impl IntoIterator<Item = Event>, why: &str, fx: &mut Vec<Effect>) {
        for e in events {
            match e {
                Event::Worked { id, result } => self.worked(id, result, fx),
                Event::Rpc { id, .. } => fx.push(Effect::Reply(id, fail(format!("the daemon is closing ({why})")))),
                _ => {}
            }
        }
    }

    /// Stops whatever runs: a recording ends (with the demonstration so far), a
    /// plan is dropped, a move halts the arm.
    pub fn stop(&mut self, why: &str, fx: &mut Vec<Effect>) {
        match &mut self.mode {
            Mode::Idle => {}
            Mode::Learning { rec, reply, .. } => {
                let reader = SceneReader { classes: &self.settings.classes, board: self.settings.board, stereo: &self.calib.stereo, root: &self.calib.root };
                let outcome = rec.finish(&reader, self.settings.stereo_limit_px);
                let reply = *reply;
                self.learnt(outcome, reply, fx);
            }
            Mode::Planning { reply, .. } => {
                // a plan that arrives later finds no planning mode and is dropped
                fx.push(Effect::Reply(*reply, fail(format!("stopped: {why}"))));
                self.end(Err(why.to_string()), "stopped", fx);
            }
            Mode::Moving { .. } | Mode::Settling { .. } => {
                fx.push(Effect::Stop(why.to_string()));
                self.end(Err(why.to_string()), "stopped", fx);
            }
        }
    }
}

fn empty_move() -> Move {
    Move { template: String::new(), path: vec![[0.0; 3]], times: vec![0.0], adjustments: 0, plan_us: 0 }
}
