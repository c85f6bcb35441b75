//! The RPC port's language: Bottles in, [`Request`]s out, and the replies, each
//! `[ok] ...` or `[fail] "reason"`. Words may come as strings or vocabs
//! (`yarp rpc` sends `learn` as a string, `[learn]` as a vocab).

use mimic_protocol::bottle::{vocab, vocab_str, Bottle, Value};

use super::store::check_name;

pub const HELP: &[&str] = &[
    "help: this list",
    "status: state, cameras, arm, templates",
    "learn NAME [cell K]: record a demonstration (it ends by itself, or with stop); with a cell (0 to 8, row by row from the board's red corner), the board cell's frame is its features",
    "templates: the learnt templates",
    "show NAME: a template's length, features and extent",
    "forget NAME: remove a template and its file",
    "do NAME [cell K] [via (x y z) ...] [avoid (x y z r) ...]: perform a template in the scene in view, through forced waypoints, clear of spheres (root frame, m)",
    "wait: answer when the running learn or do ends",
    "stop: halt the arm at once (and end a recording)",
    "set KEY VALUE: change plan.space, plan.relax_radius_px, plan.lattice_px, plan.relax_radius_m, plan.lattice_m, plan.lambda, plan.stereo_limit_px, safety.max_speed, arm.time",
    "quit: close the daemon",
];

/// The keys `set` may change while running; the rest need a restart.
pub const SETTABLE: &[&str] = &[
    "plan.space",
    "plan.relax_radius_px",
    "plan.lattice_px",
    "plan.relax_radius_m",
    "plan.lattice_m",
    "plan.lambda",
    "plan.stereo_limit_px",
    "safety.max_speed",
    "arm.time",
];

#[derive(Clone, Debug, PartialEq)]
pub enum Request {
    Help,
    Status,
    Learn {
        name: String,
        cell: Option<usize>,
    },
    Templates,
    Show {
        name: String,
    },
    Forget {
        name: String,
    },
    /// `avoid` spheres: centre and radius (root frame, m).
    Do {
        name: String,
        cell: Option<usize>,
        via: Vec<[f64; 3]>,
        avoid: Vec<[f64; 4]>,
    },
    Wait,
    Stop,
    Set {
        key: String,
        value: String,
    },
    Quit,
}

impl Request {
    /// Whether the request moves the arm or changes what the daemon keeps (its
    /// templates, its settings, whether it runs), and so is subject to the
    /// allow-list. `stop` is not: anyone who can reach the port may stop the arm.
    pub fn changes(&self) -> bool {
        matches!(self, Request::Do { .. } | Request::Set { .. } | Request::Learn { .. } | Request::Forget { .. } | Request::Quit)
    }
}

fn word(v: Option<&Value>) -> Option<String> {
    match v? {
        Value::String(s) => Some(s.clone()),
        Value::Vocab(v) => Some(vocab_str(*v)),
        _ => None,
    }
}

pub fn parse(b: &Bottle) -> Result<Request, String> {
    let items = &b.0;
    let command = word(items.first()).ok_or("an empty or non-word command; say help")?;
    let name = |i: usize| -> Result<String, String> {
        let n = word(items.get(i)).ok_or_else(|| format!("{command}: a template name must follow"))?;
        check_name(&n)?;
        Ok(n)
    };
    let done = |used: usize| -> Result<(), String> {
        match items.len() > used {
            true => Err(format!("{command}: unexpected {}", mimic_protocol::text::to_text(&Bottle(items[used..].to_vec())))),
            false => Ok(()),
        }
    };
    let r = match command.as_str() {
        "help" => (Request::Help, 1),
        "status" => (Request::Status, 1),
        "templates" => (Request::Templates, 1),
        "wait" => (Request::Wait, 1),
        "stop" => (Request::Stop, 1),
        "quit" => (Request::Quit, 1),
        "show" => (Request::Show { name: name(1)? }, 2),
        "forget" => (Request::Forget { name: name(1)? }, 2),
        "learn" => {
            let (cell, used) = cell(items, 2, &command)?;
            (Request::Learn { name: name(1)?, cell }, used)
        }
        "do" => {
            let n = name(1)?;
            let (cell, used) = cell(items, 2, &command)?;
            let (via, used) = lists::<3>(items, used, "via", "(x y z), three finite numbers in metres")?;
            let (avoid, used) = lists::<4>(items, used, "avoid", "(x y z r), a sphere's centre and radius in metres")?;
            if avoid.iter().any(|a| a[3] <= 0.0) {
                return Err("do: avoid: a sphere's radius must be positive".into());
            }
            (Request::Do { name: n, cell, via, avoid }, used)
        }
        "set" => {
            let key = word(items.get(1)).ok_or("set: a key must follow")?;
            if !SETTABLE.contains(&key.as_str()) {
                return Err(format!("set: {key:?} cannot be changed while running; these can: {}", SETTABLE.join(", ")));
            }
            let value = match items.get(2) {
                Some(Value::String(s)) => s.clone(),
                Some(Value::Vocab(v)) => vocab_str(*v),
                Some(v) if v.as_i64().is_some() => v.as_i64().unwrap_or_default().to_string(),
                Some(v) if v.as_f64().is_some() => v.as_f64().unwrap_or_default().to_string(),
                _ => return Err(format!("set {key}: a value must follow")),
            };
            if value.len() > MAX_VALUE {
                return Err(format!("set {key}: a value of {} bytes; at most {MAX_VALUE}", value.len()));
            }
            (Request::Set { key, value }, 3)
        }
        other => return Err(format!("unknown command {other:?}; say help")),
    };
    done(r.1)?;
    Ok(r.0)
}

/// Most forced waypoints, and most spheres, one `do` may name: past what a
/// movement needs, and the planner's work grows with their square.
pub const MAX_LISTS: usize = 64;

/// Longest value `set` takes (a number or a word): a longer one is a mistake,
/// and logging and echoing it would hold up the loop that serves `stop`.
pub const MAX_VALUE: usize = 64;

/// An optional `WORD (n numbers) ...` at `at`: the lists and the next index.
fn lists<const N: usize>(items: &[Value], at: usize, word_: &str, what: &str) -> Result<(Vec<[f64; N]>, usize), String> {
    let mut out = Vec::new();
    if word(items.get(at)).as_deref() != Some(word_) {
        return Ok((out, at));
    }
    let mut used = at + 1;
    while let Some(Value::List(p)) = items.get(used) {
        let v: Vec<f64> = p.iter().filter_map(Value::as_f64).filter(|v| v.is_finite()).collect();
        if v.len() != N || p.len() != N {
            return Err(format!("do: {word_} {} {}: expected {what}", if N == 3 { "point" } else { "sphere" }, out.len()));
        }
        if out.len() == MAX_LISTS {
            return Err(format!("do: {word_}: at most {MAX_LISTS}"));
        }
        out.push(std::array::from_fn(|k| v[k]));
        used += 1;
    }
    if out.is_empty() {
        return Err(format!("do: {word_} must be followed by {what}"));
    }
    Ok((out, used))
}

/// An optional `cell K` at `at`: the cell and the next index.
fn cell(items: &[Value], at: usize, command: &str) -> Result<(Option<usize>, usize), String> {
    if word(items.get(at)).as_deref() != Some("cell") {
        return Ok((None, at));
    }
    match items.get(at + 1).and_then(Value::as_i64) {
        Some(k) if (0..9).contains(&k) => Ok((Some(k as usize), at + 2)),
        _ => Err(format!("{command}: cell must be followed by a cell number, 0 to 8")),
    }
}

pub fn ok(rest: Vec<Value>) -> Bottle {
    let mut v = vec![Value::Vocab(vocab("ok"))];
    v.extend(rest);
    Bottle(v)
}

/// The longest reason a `[fail]` carries whole: it may quote the request, and a
/// request of megabytes must not come back as a reply of megabytes.
pub const MAX_REASON: usize = 2000;

pub fn fail(reason: impl Into<String>) -> Bottle {
    Bottle(vec![Value::Vocab(vocab("fail")), Value::String(crate::files::cut_to(reason.into(), MAX_REASON))])
}

pub fn text(s: impl Into<String>) -> Value {
    Value::String(s.into())
}

/// `(key value)`, the shape of every figure in a reply or an event.
pub fn pair(key: &str, v: Value) -> Value {
    Value::List(vec![text(key), v])
}

#[cfg(test)]
mod tests {
    use super::*;
    use mimic_protocol::text::from_text;

    #[test]
    fn a_failure_quoting_a_huge_request_is_cut() {
        let name = "x".repeat(20_000_000);
        let reply = fail(format!("no template {name:?}"));
        let reason = reply.0[1].as_str().expect("a reason");
        assert!(reason.len() < MAX_REASON + 40 && reason.ends_with("(20000014 bytes in all)"), "{} bytes: {}", reason.len(), &reason[reason.len() - 40..]);
        assert_eq!(fail("short").0[1].as_str(), Some("short"));
    }

    fn p(s: &str) -> Result<Request, String> {
        parse(&from_text(s).unwrap())
    }

    #[test]
    fn commands_parse_as_yarp_rpc_sends_them() {
        assert_eq!(p("learn circle cell 4"), Ok(Request::Learn { name: "circle".into(), cell: Some(4) }));
        assert_eq!(p("[do] circle"), Ok(Request::Do { name: "circle".into(), cell: None, via: vec![], avoid: vec![] }));
        assert_eq!(
            p("do circle cell 2 via (-0.3 -0.1 0.1) (-0.3 0 0.1)"),
            Ok(Request::Do { name: "circle".into(), cell: Some(2), via: vec![[-0.3, -0.1, 0.1], [-0.3, 0.0, 0.1]], avoid: vec![] })
        );
        assert_eq!(p("do circle via (-0.3 -0.1 1)"), Ok(Request::Do { name: "circle".into(), cell: None, via: vec![[-0.3, -0.1, 1.0]], avoid: vec![] }));
        assert_eq!(
            p("do circle cell 1 via (-0.3 -0.1 1) avoid (-0.3 0 0.1 0.02)"),
            Ok(Request::Do { name: "circle".into(), cell: Some(1), via: vec![[-0.3, -0.1, 1.0]], avoid: vec![[-0.3, 0.0, 0.1, 0.02]] })
        );
        assert_eq!(p("set safety.max_speed 0.1"), Ok(Request::Set { key: "safety.max_speed".into(), value: "0.1".into() }));
        assert_eq!(p("set plan.space 3d"), Ok(Request::Set { key: "plan.space".into(), value: "3d".into() }));
        assert_eq!(p("stop"), Ok(Request::Stop));
    }

    #[test]
    fn bad_commands_say_what_is_wanted() {
        for (s, says) in [
            ("", "empty"),
            ("42", "non-word"),
            ("fly", "unknown command"),
            ("learn", "name must follow"),
            ("learn ../etc", "not a template name"),
            ("learn cïrcle", "not a template name"),
            ("learn circle cell 9", "0 to 8"),
            ("learn circle cell", "0 to 8"),
            ("do circle via", "must be followed by"),
            ("do circle via (1 2)", "three finite numbers"),
            ("do circle via (1 2 x)", "three finite numbers"),
            ("do circle via (1 2 3 4)", "three finite numbers"),
            ("do circle avoid (1 2 3)", "a sphere's centre and radius"),
            ("do circle avoid (1 2 3 -1)", "radius must be positive"),
            ("do circle avoid", "must be followed by"),
            ("do circle now", "unexpected"),
            ("set name /x", "cannot be changed"),
            ("set arm.time", "a value must follow"),
            ("stop now", "unexpected"),
        ] {
            let e = p(s).unwrap_err();
            assert!(e.contains(says), "{s:?}: {e}");
        }
        // no more lists than a movement needs, and no value longer than a setting's
        let many = |n: usize, word: &str, list: &str| format!("do circle {word} {}", vec![list; n].join(" "));
        assert!(p(&many(MAX_LISTS, "via", "(0 0 0)")).is_ok());
        assert!(p(&many(MAX_LISTS + 1, "via", "(0 0 0)")).unwrap_err().contains("at most 64"));
        assert!(p(&many(MAX_LISTS + 1, "avoid", "(0 0 0 1)")).unwrap_err().contains("at most 64"));
        let long = format!("set safety.max_speed \"0.1{}\"", "0".repeat(100_000));
        let e = p(&long).unwrap_err();
        assert!(e.contains("100003 bytes; at most 64") && e.len() < 200, "{}", &e[..e.len().min(200)]);
    }
}
