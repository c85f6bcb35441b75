//! The administrative commands a port answers (`yarp connect`, `yarp disconnect`,
//! `yarp ping`, `yarp admin rpc`): the command Bottle in, the reply Bottle out.

use crate::bottle::{vocab, Bottle, Value};

/// What an admin command asks the port to do.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum AdminRequest {
    Help,
    Version,
    /// Add an output connection to `port` (`tcp://b` or `/b`), with an optional carrier.
    Add {
        port: String,
        carrier: Option<String>,
    },
    /// Remove any connection to or from `port`.
    Del {
        port: String,
    },
    ListIn(Option<String>),
    ListOut(Option<String>),
    Unknown,
}

const HELP: &[&str] = &[
    "[help]                  # give this help",
    "[ver]                   # report protocol version information",
    "[add] $portname         # add an output connection",
    "[add] $portname $car    # add an output with a given protocol",
    "[del] $portname         # remove an input or output connection",
    "[list] [in]             # list input connections",
    "[list] [out]            # list output connections",
    "[list] [in]  $portname  # give details for input",
    "[list] [out] $portname  # give details for output",
];

/// Names and strings both work as command words, as in YARP (a string's first four characters).
fn word(v: Option<&Value>) -> Option<u32> {
    match v? {
        Value::Vocab(x) => Some(*x),
        Value::String(s) => Some(vocab(s)),
        _ => None,
    }
}

fn text(v: Option<&Value>) -> Option<String> {
    match v? {
        Value::String(s) => Some(s.clone()),
        Value::Vocab(x) => Some(crate::bottle::vocab_str(*x)),
        _ => None,
    }
}

impl AdminRequest {
    pub fn parse(cmd: &Bottle) -> Self {
        let items = &cmd.0;
        let Some(w) = word(items.first()) else { return AdminRequest::Unknown };
        match w {
            w if w == vocab("help") => AdminRequest::Help,
            w if w == vocab("ver") => AdminRequest::Version,
            w if w == vocab("add") => match text(items.get(1)) {
                Some(port) => AdminRequest::Add { port, carrier: text(items.get(2)) },
                None => AdminRequest::Unknown,
            },
            w if w == vocab("del") => match text(items.get(1)) {
                Some(port) => AdminRequest::Del { port },
                None => AdminRequest::Unknown,
            },
            w if w == vocab("list") => {
                let port = text(items.get(2));
                if word(items.get(1)) == Some(vocab("in")) {
                    AdminRequest::ListIn(port)
                } else {
                    AdminRequest::ListOut(port)
                }
            }
            _ => AdminRequest::Unknown,
        }
    }
}

/// `[add] target`: make the receiving port send its output to `target`.
pub fn add_request(target: &str) -> Bottle {
    Bottle(vec![Value::Vocab(vocab("add")), Value::String(target.to_string())])
}

/// `[del] port`: drop the receiving port's connections with `port`.
pub fn del_request(port: &str) -> Bottle {
    Bottle(vec![Value::Vocab(vocab("del")), Value::String(port.to_string())])
}

pub fn help_reply() -> Bottle {
    let mut items = vec![Value::Vocab(vocab("many"))];
    items.extend(HELP.iter().map(|s| Value::String(s.to_string())));
    Bottle(items)
}

pub fn version_reply() -> Bottle {
    Bottle(vec![Value::Vocab(vocab("ver")), Value::Int32(1), Value::Int32(2), Value::Int32(3)])
}

pub fn unknown_reply() -> Bottle {
    Bottle(vec![Value::Vocab(vocab("fail")), Value::String("send [help] for list of valid commands".into())])
}

/// `0 "message\r\n"` on success, `-1 "message\r\n"` on failure, as YARP replies to add and del.
pub fn status_reply(ok: bool, message: &str) -> Bottle {
    Bottle(vec![Value::Int32(if ok { 0 } else { -1 }), Value::String(format!("{message}\r\n"))])
}

/// `(from /a) (to /b) (carrier tcp)`: the details of one connection.
pub fn connection_reply(from: &str, to: &str, carrier: &str) -> Bottle {
    let pair = |k: &str, v: &str| Value::List(vec![Value::String(k.into()), Value::String(v.into())]);
    Bottle(vec![pair("from", from), pair("to", to), pair("carrier", carrier)])
}

/// The port name in `tcp://b`, `/b` or `b` forms, and the carrier when one is given.
pub fn split_target(target: &str) -> (Option<String>, String) {
    match target.split_once(":/") {
        Some((carrier, rest)) => (Some(carrier.to_string()), rest.to_string()),
        None if target.starts_with('/') => (None, target.to_string()),
        None => (None, format!("/{target}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::text::from_text;

    #[test]
    fn yarp_connect_and_friends_parse() {
        assert_eq!(AdminRequest::parse(&from_text("[add] \"tcp://b\"").unwrap()), AdminRequest::Add { port: "tcp://b".into(), carrier: None });
        assert_eq!(AdminRequest::parse(&from_text("[del] \"/b\"").unwrap()), AdminRequest::Del { port: "/b".into() });
        assert_eq!(AdminRequest::parse(&from_text("[list] [out] \"/b\"").unwrap()), AdminRequest::ListOut(Some("/b".into())));
        assert_eq!(AdminRequest::parse(&from_text("list in").unwrap()), AdminRequest::ListIn(None));
        assert_eq!(AdminRequest::parse(&from_text("[ver]").unwrap()), AdminRequest::Version);
        assert_eq!(AdminRequest::parse(&from_text("42").unwrap()), AdminRequest::Unknown);
        assert_eq!(split_target("tcp://b"), (Some("tcp".into()), "/b".into()));
        assert_eq!(split_target("/b/c"), (None, "/b/c".into()));
    }
}
