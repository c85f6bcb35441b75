//! An arm that is not there: poses as the iCub Cartesian controller of one part
//! (`/<robot>/cartesianController/<part>/{command:i,rpc:i,state:o,events:o}`),
//! with a hand that follows targets through the controller's minimum-jerk filter
//! (`mimic_tools::hand`), so that mimic's daemon, or any Cartesian client, can
//! drive it as it would drive the robot.

use std::io::Write;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use clap::Parser;
use mimic_protocol::bottle::{vocab, Bottle, Limits, Value};
use mimic_protocol::cartesian::{self, Query, Request, Stream};
use mimic_protocol::name::NameServer;
use mimic_protocol::port::{Answer, Incoming, Port, PortOptions};
use mimic_tools::hand::{self, Hand, HandEvent};

#[derive(Parser, Debug)]
#[command(
    name = "mimic-fake-robot",
    version,
    about = "Poses as the iCub Cartesian controller of one part: command:i, rpc:i, state:o (100 Hz), events:o.",
    long_about = "Poses as the iCub Cartesian controller of one part, on the ports a real \
    ServerCartesianController opens: /<robot>/cartesianController/<part>/command:i (streaming \
    [go] [xyz] t (x y z), [go] [full] t (x y z ax ay az theta), [tvel] (...)), rpc:i (go, stop, \
    get/set time and tol, get pose/done/info/ison/dof/mode, set mode cont|shot; stor stores the \
    trajectory time, tolerance, mode and dof as a new context and answers its id (0 is the one \
    at start), rest <id> restores one; del, event registrations and set refe|prio are \
    acknowledged without effect; [nack] for the rest), state:o (the \
    hand's pose as a Vector of 7 doubles with a stamp, every period) and events:o \
    (motion-onset, motion-done, closing). The hand follows its target as the iCub's controller \
    does, through the minimum-jerk filter of iKin's MultiRefMinJerkCtrl: 90% of the way at the \
    trajectory time (2 s until set), so that a stream of targets is followed smoothly and never \
    faster than it goes; within the tolerance of the target (0.01 m until set) it stops and says \
    motion-done, as the real server does. It moves within a sphere around the shoulder: a \
    target outside is moved onto the sphere and logged, as an IK solver would. Malformed \
    commands are dropped, counted and logged; they never move the hand. Runs until Ctrl-C or \
    SIGTERM, then sends closing and unregisters."
)]
struct Args {
    /// The robot's name, the first part of the port prefix.
    #[arg(long, default_value = "icub")]
    robot: String,
    /// The part: left_arm or right_arm (the iCub's Cartesian controllers).
    #[arg(long, default_value = "left_arm", value_parser = ["left_arm", "right_arm"])]
    part: String,
    /// The hand's pose at start: x y z ax ay az theta (m, unit axis, rad), in the root frame
    /// (x backwards, y right, z up). Default: -0.3 -0.1 0.1 0 0 1 0 for the left arm, and
    /// y mirrored (0.1) for the right.
    #[arg(long, value_name = "POSE", allow_hyphen_values = true)]
    start: Option<String>,
    /// The shoulder, the centre of the reachable sphere: x y z (m). Default: -0.02 -0.11
    /// 0.15 for the left arm, and y mirrored (0.11) for the right.
    #[arg(long, value_name = "XYZ", allow_hyphen_values = true)]
    shoulder: Option<String>,
    /// The reachable sphere's radius (m); --start must lie within it.
    #[arg(long, default_value_t = 0.45)]
    reach: f64,
    /// The control period, seconds: state:o is written once a period; the shortest
    /// trajectory time the controller takes is 10 periods.
    #[arg(long, default_value_t = 0.01)]
    period: f64,
    /// Write the hand's pose every period as CSV (t,x,y,z,ax,ay,az,theta; t in seconds from
    /// start), flushed each line so that a killed robot leaves a readable trace.
    #[arg(long, value_name = "FILE")]
    trace: Option<std::path::PathBuf>,
    /// The name server (HOST:PORT); default: the one YARP's configuration names.
    #[arg(long, value_name = "HOST:PORT")]
    name_server: Option<String>,
    /// The address the ports listen on; default: the one that reaches the name server.
    #[arg(long)]
    ip: Option<std::net::IpAddr>,
}

fn main() {
    mimic_tools::log_to_stderr();
    let args = Args::parse();
    let result =
        tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().map_err(|e| e.to_string()).and_then(|rt| rt.block_on(run(&args)));
    if let Err(e) = result {
        eprintln!("mimic-fake-robot: {e}");
        std::process::exit(1);
    }
}

fn numbers<const N: usize>(flag: &str, text: &str) -> Result<[f64; N], String> {
    let v: Vec<f64> =
        text.split([' ', ',']).filter(|s| !s.is_empty()).map(str::parse).collect::<Result<_, _>>().map_err(|e| format!("{flag} {text:?}: {e}"))?;
    let a: [f64; N] = v.try_into().map_err(|v: Vec<f64>| format!("{flag} {text:?}: {} numbers, {N} needed", v.len()))?;
    if a.iter().any(|x| !x.is_finite()) {
        return Err(format!("{flag} {text:?}: numbers must be finite"));
    }
    Ok(a)
}

/// The settings a context holds, as the real server's `storeContext` keeps them.
#[derive(Clone)]
struct Context {
    time: f64,
    tolerance: f64,
    tracking: bool,
    dof: Vec<i32>,
}

/// What the robot counts and the ports it serves.
struct Robot {
    hand: Hand,
    started: Instant,
    state: Port,
    events: Port,
    dof: Vec<i32>,
    tracking: bool,
    malformed: u64,
    /// Contexts stored (`stor`) by their id; 0 is the one at start, as the real server numbers them.
    contexts: Vec<Context>,
    sequence: i32,
    trace: Option<std::io::BufWriter<std::fs::File>>,
    /// The limb type get info reports: left_v2.5 or right_v2.5.
    kind: String,
}

/// Seconds since the epoch, YARP's clock.
fn wall() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

/// A Stamp's text form: `%d %.15g`.
fn stamp(seq: i32, time: f64) -> String {
    let digits = if time.abs() >= 1.0 { time.abs().log10().floor() as i32 + 1 } else { 1 };
    format!("{seq} {time:.*}", (15 - digits).max(0) as usize)
}

async fn run(args: &Args) -> Result<(), String> {
    // the left arm's defaults; the right arm is its mirror across the root's x-z plane
    let right = args.part == "right_arm";
    let start = numbers::<7>("--start", args.start.as_deref().unwrap_or(if right { "-0.3 0.1 0.1 0 0 1 0" } else { "-0.3 -0.1 0.1 0 0 1 0" }))?;
    let shoulder = numbers::<3>("--shoulder", args.shoulder.as_deref().unwrap_or(if right { "-0.02 0.11 0.15" } else { "-0.02 -0.11 0.15" }))?;
    if !(args.reach > 0.0 && args.reach.is_finite() && (0.001..=1.0).contains(&args.period)) {
        return Err("--reach must be positive and --period between 0.001 and 1 s".into());
    }
    if args.robot.is_empty() || args.robot.contains(|c: char| c == '/' || c.is_whitespace() || c.is_control()) {
        return Err(format!("--robot {:?}: a name, without slashes or spaces (icub)", args.robot));
    }
    let from_shoulder = (0..3).map(|k| (start[k] - shoulder[k]).powi(2)).sum::<f64>().sqrt();
    if from_shoulder > args.reach {
        return Err(format!("--start: the hand would start {from_shoulder:.3} m from the shoulder, past --reach {} m", args.reach));
    }
    let limits = hand::Limits { shoulder, reach: args.reach, min_time: 10.0 * args.period };
    let ns = NameServer::locate(args.name_server.as_deref(), None).map_err(|e| e.to_string())?;
    let prefix = format!("/{}/cartesianController/{}", args.robot, args.part);
    let opts = PortOptions { ip: args.ip, ..PortOptions::default() };
    let open = |suffix: &'static str| {
        let (ns, opts, name) = (ns.clone(), opts.clone(), format!("{prefix}/{suffix}"));
        async move { Port::open(&name, ns, opts).await.map_err(|e| format!("{name}: {e}")) }
    };
    // what can fail before any name is taken: a bad trace file leaves no port registered
    let trace = match &args.trace {
        Some(path) => {
            let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(|e| format!("--trace {}: {e}", path.display()))?);
            writeln!(f, "t,x,y,z,ax,ay,az,theta").map_err(|e| e.to_string())?;
            Some(f)
        }
        None => None,
    };
    // a second arm of the same name would take the first one's commands
    if let Some(at) = ns.held(&format!("{prefix}/rpc:i")).await {
        return Err(format!(
            "{prefix}/rpc:i is open already, at {at} (another fake robot, or the real arm?): stop that one, or give another --robot or --part"
        ));
    }
    let (command, mut commands) = open("command:i").await?;
    let (rpc, mut requests) = open("rpc:i").await?;
    let (state, _) = open("state:o").await?;
    let (events, _) = open("events:o").await?;
    let mut robot = Robot {
        hand: Hand::new(&start, limits),
        started: Instant::now(),
        state,
        events,
        dof: vec![0, 0, 0, 1, 1, 1, 1, 1, 1, 1],
        tracking: false,
        malformed: 0,
        contexts: Vec::new(),
        sequence: 0,
        trace,
        kind: format!("{}_v2.5", if args.part.starts_with("right") { "right" } else { "left" }),
    };
    let start_up = robot.context();
    robot.contexts.push(start_up);
    eprintln!("mimic-fake-robot: {prefix} ready, hand at {:?}", robot.hand.pose());
    let mut tick = tokio::time::interval(Duration::from_secs_f64(args.period));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut stop = std::pin::pin!(mimic_protocol::signal::ctrl_c_or_term());
    loop {
        tokio::select! {
            biased;
            _ = &mut stop => break,
            m = requests.recv() => match m {
                Some(m) => robot.request(m),
                None => break,
            },
            m = commands.recv() => match m {
                Some(m) => robot.command(&m),
                None => break,
            },
            _ = tick.tick() => robot.cycle()?,
        }
    }
    robot.events.write(&cartesian::event("closing", wall()), Some(stamp(robot.sequence, wall())));
    eprintln!("mimic-fake-robot: stopping; {} malformed command(s) dropped", robot.malformed);
    for port in [command, rpc, robot.state, robot.events] {
        let _ = port.close().await;
    }
    Ok(())
}

impl Robot {
    fn now(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    fn context(&self) -> Context {
        Context { time: self.hand.trajectory_time, tolerance: self.hand.tolerance, tracking: self.tracking, dof: self.dof.clone() }
    }

    fn emit(&self, ev: Option<HandEvent>) {
        let kind = match ev {
            Some(HandEvent::Onset) => "motion-onset",
            Some(HandEvent::Done) => "motion-done",
            None => return,
        };
        let t = wall();
        self.events.write(&cartesian::event(kind, t), Some(stamp(self.sequence, t)));
    }

    /// One control period: move, write state:o and the trace.
    fn cycle(&mut self) -> Result<(), String> {
        let now = self.now();
        let ev = self.hand.step(now);
        let pose = self.hand.pose();
        let t = wall();
        self.state.write(&cartesian::state(&pose), Some(stamp(self.sequence, t)));
        self.sequence = self.sequence.wrapping_add(1);
        self.emit(ev);
        if let Some(f) = &mut self.trace {
            let row: Vec<String> = std::iter::once(now).chain(pose).map(|v| format!("{v}")).collect();
            writeln!(f, "{}", row.join(",")).and_then(|_| f.flush()).map_err(|e| format!("--trace: {e}"))?;
        }
        Ok(())
    }

    fn go(&mut self, s: &Stream) {
        let now = self.now();
        let (target, time, orientation) = match s {
            Stream::Position { time, xyz } => (*xyz, *time, None),
            Stream::Full { time, pose } => ([pose[0], pose[1], pose[2]], *time, Some(*pose)),
            Stream::Velocity { twist } => {
                let ev = self.hand.velocity(now, *twist);
                self.emit(ev);
                return;
            }
        };
        let (taken, ev) = self.hand.go(now, target, orientation.as_ref(), time);
        if taken != target {
            tracing::info!("target {target:?} is out of reach: going to {taken:?} on the reachable sphere");
        }
        self.emit(Some(ev));
    }

    fn command(&mut self, m: &Incoming) {
        match m.bottle(&Limits::default()).map_err(|e| e.to_string()).and_then(|b| Stream::parse(&b).map_err(|e| e.to_string())) {
            Ok(s) => self.go(&s),
            Err(e) => {
                self.malformed += 1;
                tracing::warn!("command:i: dropped a command from {}: {e} ({} so far)", m.from, self.malformed);
            }
        }
    }

    fn request(&mut self, m: Incoming) {
        let request = match m.bottle(&Limits::default()) {
            Ok(b) => Request::parse(&b),
            Err(e) => {
                self.malformed += 1;
                tracing::warn!("rpc:i: {} sent a message that is not a Bottle: {e}", m.from);
                Request::Unknown
            }
        };
        let reply = self.answer(&request);
        if let Some(r) = m.reply {
            let _ = r.send(Answer::from(&reply));
        }
    }

    fn answer(&mut self, request: &Request) -> Bottle {
        let ack = cartesian::ack;
        let now = self.now();
        match request {
            Request::Stop => {
                let ev = self.hand.stop(now);
                self.emit(ev);
                ack(vec![])
            }
            Request::Go(s) => {
                self.go(s);
                ack(vec![])
            }
            Request::Get(Query::Done) => ack(vec![cartesian::truth(self.hand.done())]),
            Request::Get(Query::Pose(axis)) if (0..self.dof.len() as i64).contains(axis) => {
                let pose = self.hand.pose();
                ack(vec![
                    Value::List(pose.iter().map(|v| Value::Float64(*v)).collect()),
                    Value::List(vec![Value::Int32(self.sequence), Value::Float64(wall())]),
                ])
            }
            Request::Get(Query::Pose(_)) => cartesian::nack(),
            Request::Get(Query::Time) => ack(vec![Value::Float64(self.hand.trajectory_time)]),
            Request::Get(Query::Tol) => ack(vec![Value::Float64(self.hand.tolerance)]),
            Request::Get(Query::Info) => cartesian::info("arm", &self.kind),
            Request::Get(Query::IsOn) => ack(vec![cartesian::truth(true)]),
            Request::Get(Query::Dof) => ack(vec![Value::List(self.dof.iter().map(|d| Value::Int32(*d)).collect())]),
            Request::Get(Query::Mode) => ack(vec![Value::Vocab(vocab(if self.tracking { "cont" } else { "shot" }))]),
            Request::SetTime(t) => {
                self.hand.trajectory_time = t.max(self.hand.limits.min_time);
                ack(vec![])
            }
            Request::SetTol(t) => {
                self.hand.tolerance = *t;
                ack(vec![])
            }
            Request::SetDof(d) => {
                for (slot, v) in self.dof.iter_mut().zip(d) {
                    *slot = *v;
                }
                ack(vec![Value::List(self.dof.iter().map(|d| Value::Int32(*d)).collect())])
            }
            Request::SetMode(tracking) => {
                self.tracking = *tracking;
                ack(vec![])
            }
            Request::Store => {
                self.contexts.push(self.context());
                ack(vec![Value::Int32(self.contexts.len() as i32 - 1)])
            }
            Request::Restore(id) => match usize::try_from(*id).ok().and_then(|i| self.contexts.get(i)).cloned() {
                Some(c) => {
                    (self.hand.trajectory_time, self.hand.tolerance, self.tracking, self.dof) = (c.time, c.tolerance, c.tracking, c.dof);
                    ack(vec![])
                }
                None => cartesian::nack(),
            },
            Request::Acknowledged => ack(vec![]),
            Request::Unknown => cartesian::nack(),
        }
    }
}
