//! The Bottles of the iCub Cartesian controller (icub-main's
//! ServerCartesianController and its client), both sides: the streaming
//! commands on `command:i`, the RPC requests on `rpc:i` and their replies, the
//! pose Vector on `state:o` and the events on `events:o`. Parsing checks every
//! shape the real server leaves unchecked (a short list, a word for a number,
//! NaN), so that nothing malformed moves an arm.

use crate::bottle::{vocab, Bottle, Value};

/// A pose: position (m) and axis-angle orientation (unit axis, angle in rad).
pub type Pose = [f64; 7];

/// What `command:i` carries.
#[derive(Clone, Debug, PartialEq)]
pub enum Stream {
    /// `[go] [xyz] t (x y z)`: a new position target; `t` > 0 sets the trajectory time.
    Position { time: f64, xyz: [f64; 3] },
    /// `[go] [full] t (x y z ax ay az theta)`.
    Full { time: f64, pose: Pose },
    /// `[tvel] (xdot ydot zdot ax ay az thetadot)`; all zeros stops.
    Velocity { twist: Pose },
}

/// Why a Bottle is no command: it is dropped and counted, never acted on.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Malformed {
    #[error("empty command")]
    Empty,
    #[error("unknown command {0:?}")]
    Unknown(String),
    #[error("{0}")]
    Shape(String),
}

/// A command word: a vocab, or a string's first four characters (how YARP reads
/// `get info` typed into `yarp rpc`).
pub fn word(v: Option<&Value>) -> Option<u32> {
    match v? {
        Value::Vocab(x) => Some(*x),
        Value::String(s) => Some(vocab(s)),
        _ => None,
    }
}

fn is(v: Option<&Value>, name: &str) -> bool {
    word(v) == Some(vocab(name))
}

/// `n` finite numbers from a list, or why not.
fn numbers<const N: usize>(v: Option<&Value>, what: &str) -> Result<[f64; N], Malformed> {
    let items = v.and_then(Value::as_list).ok_or_else(|| Malformed::Shape(format!("{what}: expected a list of {N} numbers")))?;
    if items.len() < N {
        return Err(Malformed::Shape(format!("{what}: {} numbers, {N} needed", items.len())));
    }
    let mut out = [0.0; N];
    for (i, (slot, item)) in out.iter_mut().zip(items).enumerate() {
        *slot = item.as_f64().filter(|x| x.is_finite()).ok_or_else(|| Malformed::Shape(format!("{what}[{i}]: {item:?} is not a finite number")))?;
    }
    Ok(out)
}

fn time(v: Option<&Value>) -> Result<f64, Malformed> {
    v.and_then(Value::as_f64).filter(|t| t.is_finite()).ok_or_else(|| Malformed::Shape(format!("trajectory time {v:?} is not a number")))
}

/// Reads the target of a `go` (`[go] [xyz|full] t (..)`), from element `at` on.
fn go(items: &[Value]) -> Result<Stream, Malformed> {
    if items.len() < 4 {
        return Err(Malformed::Shape(format!("go needs 4 elements, got {}", items.len())));
    }
    let t = time(items.get(2))?;
    if is(items.get(1), "xyz") {
        Ok(Stream::Position { time: t, xyz: numbers::<3>(items.get(3), "xyz target")? })
    } else if is(items.get(1), "full") {
        let pose = numbers::<7>(items.get(3), "full target")?;
        check_axis(&pose)?;
        Ok(Stream::Full { time: t, pose })
    } else {
        Err(Malformed::Shape(format!("go {:?}: expected [xyz] or [full]", items.get(1))))
    }
}

/// An axis-angle orientation needs an axis: a zero axis is no rotation one can name.
fn check_axis(pose: &Pose) -> Result<(), Malformed> {
    let n = (pose[3] * pose[3] + pose[4] * pose[4] + pose[5] * pose[5]).sqrt();
    if n < 1e-9 {
        return Err(Malformed::Shape("orientation axis is zero".into()));
    }
    Ok(())
}

impl Stream {
    pub fn parse(b: &Bottle) -> Result<Stream, Malformed> {
        let items = &b.0;
        match word(items.first()) {
            None => Err(Malformed::Empty),
            Some(w) if w == vocab("go") => go(items),
            Some(w) if w == vocab("tvel") => Ok(Stream::Velocity { twist: numbers::<7>(items.get(1), "tvel")? }),
            Some(_) => Err(Malformed::Unknown(crate::text::to_text(b))),
        }
    }

    /// The Bottle a client sends, as ClientCartesianController builds it.
    pub fn to_bottle(&self) -> Bottle {
        let list = |v: &[f64]| Value::List(v.iter().map(|x| Value::Float64(*x)).collect());
        match self {
            Stream::Position { time, xyz } => Bottle(vec![Value::Vocab(vocab("go")), Value::Vocab(vocab("xyz")), Value::Float64(*time), list(xyz)]),
            Stream::Full { time, pose } => Bottle(vec![Value::Vocab(vocab("go")), Value::Vocab(vocab("full")), Value::Float64(*time), list(pose)]),
            Stream::Velocity { twist } => Bottle(vec![Value::Vocab(vocab("tvel")), list(twist)]),
        }
    }
}

/// What `rpc:i` is asked.
#[derive(Clone, Debug, PartialEq)]
pub enum Request {
    Stop,
    Go(Stream),
    Get(Query),
    SetTime(f64),
    SetTol(f64),
    SetDof(Vec<i32>),
    SetMode(bool),
    /// `[stor]`: a context stored, answered `[ack] <id>`.
    Store,
    /// `[rest] id`: the context stored as `id` restored.
    Restore(i32),
    /// `[del] (ids)`, `[even] ...`, `[set] [refe]`...: contexts and event
    /// registrations, acknowledged.
    Acknowledged,
    /// Anything else: `[nack]`.
    Unknown,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Query {
    Done,
    Pose(i64),
    Time,
    Tol,
    Info,
    IsOn,
    Dof,
    Mode,
}

impl Request {
    pub fn parse(b: &Bottle) -> Request {
        let items = &b.0;
        let at = |i: usize| items.get(i);
        let number = |i: usize| at(i).and_then(Value::as_f64).filter(|x| x.is_finite());
        match word(at(0)) {
            Some(w) if w == vocab("stop") => Request::Stop,
            Some(w) if w == vocab("go") => go(items).map(Request::Go).unwrap_or(Request::Unknown),
            Some(w) if w == vocab("get") => {
                let q = match word(at(1)) {
                    Some(w) if w == vocab("done") => Query::Done,
                    Some(w) if w == vocab("pose") => match at(2).and_then(Value::as_i64) {
                        Some(axis) => Query::Pose(axis),
                        None => return Request::Unknown,
                    },
                    Some(w) if w == vocab("time") => Query::Time,
                    Some(w) if w == vocab("tol") => Query::Tol,
                    Some(w) if w == vocab("info") => Query::Info,
                    Some(w) if w == vocab("ison") => Query::IsOn,
                    Some(w) if w == vocab("dof") => Query::Dof,
                    Some(w) if w == vocab("mode") => Query::Mode,
                    _ => return Request::Unknown,
                };
                Request::Get(q)
            }
            Some(w) if w == vocab("set") && items.len() >= 3 => match word(at(1)) {
                Some(w) if w == vocab("time") => number(2).map_or(Request::Unknown, Request::SetTime),
                Some(w) if w == vocab("tol") => number(2).filter(|t| *t >= 0.0).map_or(Request::Unknown, Request::SetTol),
                Some(w) if w == vocab("dof") => match at(2).and_then(Value::as_list) {
                    Some(l) => l.iter().map(|v| v.as_i64().map(|x| i32::from(x != 0))).collect::<Option<Vec<i32>>>().map_or(Request::Unknown, Request::SetDof),
                    None => Request::Unknown,
                },
                Some(w) if w == vocab("mode") => match (is(at(2), "cont"), is(at(2), "shot")) {
                    (true, _) => Request::SetMode(true),
                    (_, true) => Request::SetMode(false),
                    _ => Request::Unknown,
                },
                Some(w) if w == vocab("refe") || w == vocab("prio") => Request::Acknowledged,
                _ => Request::Unknown,
            },
            Some(w) if w == vocab("stor") => Request::Store,
            Some(w) if w == vocab("rest") => at(1).and_then(Value::as_i64).and_then(|id| i32::try_from(id).ok()).map_or(Request::Unknown, Request::Restore),
            Some(w) if [vocab("del"), vocab("even")].contains(&w) => Request::Acknowledged,
            _ => Request::Unknown,
        }
    }
}

pub fn ack(rest: Vec<Value>) -> Bottle {
    let mut items = vec![Value::Vocab(vocab("ack"))];
    items.extend(rest);
    Bottle(items)
}

pub fn nack() -> Bottle {
    Bottle(vec![Value::Vocab(vocab("nack"))])
}

pub fn truth(b: bool) -> Value {
    Value::Vocab(vocab(if b { "true" } else { "fals" }))
}

/// `[get] [info]`'s reply: key/value pairs, every value a string (icub-main 2.x).
pub fn info(part: &str, kind: &str) -> Bottle {
    let pair = |k: String, v: Value| Value::List(vec![Value::String(k), v]);
    let version = kind.split_once("_v").map_or("1.0", |(_, v)| v).to_string();
    let events = ["motion-onset", "motion-done", "motion-ongoing", "closing", "*"].iter().map(|e| Value::String(e.to_string())).collect();
    ack(vec![Value::List(vec![
        pair("server_version".into(), Value::String("2.0".into())),
        pair(format!("{part}_version"), Value::String(version)),
        pair(format!("{part}_type"), Value::String(kind.into())),
        pair("events".into(), Value::List(events)),
    ])])
}

/// The `state:o` payload: a `yarp::sig::Vector` of the seven pose values (a
/// specialised list of float64, byte for byte what YARP writes).
pub fn state(pose: &Pose) -> Bottle {
    Bottle(pose.iter().map(|x| Value::Float64(*x)).collect())
}

/// A pose from a `state:o` payload: exactly seven finite numbers.
pub fn parse_state(b: &Bottle) -> Option<Pose> {
    if b.0.len() != 7 {
        return None;
    }
    let mut p = [0.0; 7];
    for (slot, v) in p.iter_mut().zip(&b.0) {
        *slot = v.as_f64().filter(|x| x.is_finite())?;
    }
    Some(p)
}

/// An `events:o` Bottle: `"<type>" <time>`.
pub fn event(kind: &str, time: f64) -> Bottle {
    Bottle(vec![Value::String(kind.into()), Value::Float64(time)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::text::from_text;

    #[test]
    fn commands_parse_as_the_server_reads_them_and_malformed_ones_never_do() {
        let go = Stream::parse(&from_text("[go] [xyz] 1.5 (-0.3 -0.1 0.1)").unwrap()).unwrap();
        assert_eq!(go, Stream::Position { time: 1.5, xyz: [-0.3, -0.1, 0.1] });
        assert_eq!(Stream::parse(&go.to_bottle()).unwrap(), go);
        // ints for numbers are fine, as the server reads asFloat64
        assert!(matches!(Stream::parse(&from_text("[go] [xyz] 2 (0 0 1)").unwrap()), Ok(Stream::Position { .. })));
        let full = Stream::parse(&from_text("[go] [full] 0 (-0.3 -0.1 0.1 0 0 1 3.14)").unwrap()).unwrap();
        assert!(matches!(full, Stream::Full { time, .. } if time == 0.0));
        for bad in [
            "",
            "[go]",
            "[go] [xyz] 1",
            "[go] [xyz] 1 (0 0)",
            "[go] [xyz] 1 0.1",
            "[go] [xyz] one (0 0 0)",
            "[go] [xyz] 1 (0 nan 0)",
            "[go] [xyz] 1 (0 inf 0)",
            "[go] [xyz] 1 (a b c)",
            "[go] [full] 1 (0 0 0)",
            "[go] [full] 1 (0 0 0 0 0 0 1)",
            "[go] [warp] 1 (0 0 0)",
            "[tvel]",
            "[tvel] (1 2)",
            "[jump] 1",
            "42",
        ] {
            assert!(Stream::parse(&from_text(bad).unwrap()).is_err(), "{bad:?} was taken");
        }
    }

    #[test]
    fn requests_parse_from_vocabs_and_from_words_typed_into_yarp_rpc() {
        assert_eq!(Request::parse(&from_text("[get] [info]").unwrap()), Request::Get(Query::Info));
        assert_eq!(Request::parse(&from_text("get info").unwrap()), Request::Get(Query::Info));
        assert_eq!(Request::parse(&from_text("get pose 9").unwrap()), Request::Get(Query::Pose(9)));
        assert_eq!(Request::parse(&from_text("get pose").unwrap()), Request::Unknown);
        assert_eq!(Request::parse(&from_text("set time 0.5").unwrap()), Request::SetTime(0.5));
        assert_eq!(Request::parse(&from_text("set time nan").unwrap()), Request::Unknown);
        assert_eq!(Request::parse(&from_text("set").unwrap()), Request::Unknown);
        assert_eq!(Request::parse(&from_text("stop").unwrap()), Request::Stop);
        assert_eq!(Request::parse(&from_text("del ()").unwrap()), Request::Acknowledged);
        assert_eq!(Request::parse(&from_text("stor").unwrap()), Request::Store);
        assert_eq!(Request::parse(&from_text("rest 3").unwrap()), Request::Restore(3));
        assert_eq!(Request::parse(&from_text("rest").unwrap()), Request::Unknown);
        assert_eq!(Request::parse(&from_text("rest 1e12").unwrap()), Request::Unknown);
        assert_eq!(Request::parse(&from_text("set mode shot").unwrap()), Request::SetMode(false));
        assert_eq!(Request::parse(&from_text("set mode cont").unwrap()), Request::SetMode(true));
        assert_eq!(Request::parse(&from_text("set mode garbage").unwrap()), Request::Unknown);
        assert_eq!(Request::parse(&from_text("").unwrap()), Request::Unknown);
        assert!(matches!(Request::parse(&from_text("go xyz 1 (0 0 0)").unwrap()), Request::Go(_)));
        assert_eq!(Request::parse(&from_text("go xyz 1 (0 0)").unwrap()), Request::Unknown);
    }

    #[test]
    fn replies_have_the_servers_shapes() {
        let i = info("arm", "left_v2.5");
        assert_eq!(
            crate::text::to_text(&i),
            "[ack] ((server_version \"2.0\") (arm_version \"2.5\") (arm_type left_v2.5) (events (motion-onset motion-done motion-ongoing closing \"*\")))"
        );
        // state:o is a yarp::sig::Vector on the wire
        let bytes = state(&[1.0, 2.0, 3.0, 0.0, 0.0, 1.0, 0.5]).to_bytes();
        assert_eq!(&bytes[..8], &[0x0a, 0x01, 0, 0, 7, 0, 0, 0]);
        assert_eq!(parse_state(&state(&[1.0; 7])), Some([1.0; 7]));
        assert_eq!(parse_state(&Bottle(vec![Value::Float64(1.0)])), None);
        // the daemon's safety checks take the hand as finite: nothing else is a pose
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for k in 0..7 {
                let mut pose = [1.0; 7];
                pose[k] = bad;
                assert_eq!(parse_state(&state(&pose)), None, "{bad} at {k}");
            }
        }
        let mut worded = state(&[1.0; 7]);
        worded.0[2] = Value::String("1.0".into());
        assert_eq!(parse_state(&worded), None, "a word where a number is");
    }
}
