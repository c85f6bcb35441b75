//! The name server's memory, as yarpserver 3.5 keeps it: port names with their
//! contact (host, port number, carrier) and properties (`offers`, `ips`,
//! `process`, ...), and the text replies of its commands (`register`, `query`,
//! `list`, `set`, ...). Pure: the caller says who asked and which port numbers
//! are free; [`crate::name_server`] puts it on a socket.
//!
//! A name registered again replaces the old entry, as yarpserver does: that is
//! how a program restarted after a crash gets its name back.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use crate::bottle::{Bottle, Value};

/// The words of a command line as yarpserver reads them, a Bottle from text: a
/// quoted word (`"/sp ace"`) is one word, without its quotes; a number is its
/// text (`0x2800` is 10240, `1e3` is 1000.0), a vocab its letters, a list its
/// items' text. None for a line that is no Bottle.
fn words(line: &str) -> Option<Vec<String>> {
    let bottle = crate::text::from_text(line).ok()?;
    let word = |v: Value| match v {
        Value::String(s) => s,
        Value::List(items) => crate::text::to_text(&Bottle(items)),
        Value::Vocab(_) => crate::text::to_text(&Bottle(vec![v])).trim_start_matches('[').trim_end_matches(']').to_string(),
        other => crate::text::to_text(&Bottle(vec![other])),
    };
    Some(bottle.0.into_iter().map(word).collect())
}

/// What one reply ends with.
pub const END: &str = "*** end of message\r\n";

/// Most names held at once; a `register` past it is refused (and logged).
pub const MAX_NAMES: usize = 10_000;
/// Most values one property may hold, and most properties one name may have.
pub const MAX_VALUES: usize = 64;
pub const MAX_PROPERTIES: usize = 64;
/// Longest name, host, carrier, property or value (bytes): a port's name is far
/// shorter, and `list` answers with every one of them.
pub const MAX_FIELD: usize = 1000;

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Entry {
    pub host: String,
    pub port: u16,
    pub carrier: String,
    pub properties: BTreeMap<String, Vec<String>>,
    /// When it was registered.
    pub since: Instant,
    /// When a query last had its address tried.
    tried: Option<Instant>,
}

/// An entry a `query` is about to hand out, to be tried first (see [`Registry::to_probe`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Probe {
    pub name: String,
    pub host: String,
    pub port: u16,
    /// Another entry names the same address: which of them listens there is asked.
    pub shared: bool,
    since: Instant,
}

#[derive(Clone, Debug)]
pub struct Registry {
    entries: BTreeMap<String, Entry>,
    /// Port numbers handed out start here (yarpserver: its own socket + 2).
    first_free: u16,
    /// Names made up for `register ...`.
    made_up: u64,
}

impl Registry {
    /// A registry whose own port `/root` is at `host:port`, with YARP's multicast
    /// fallback entry beside it.
    pub fn new(host: &str, port: u16) -> Self {
        let mut entries = BTreeMap::new();
        let entry = |host: &str, port: u16, carrier: &str| Entry {
            host: host.into(),
            port,
            carrier: carrier.into(),
            properties: BTreeMap::new(),
            since: Instant::now(),
            tried: None,
        };
        entries.insert("/root".to_string(), entry(host, port, "tcp"));
        entries.insert("fallback".to_string(), entry("224.2.1.1", 10000, "mcast"));
        Registry { entries, first_free: port.saturating_add(2), made_up: 0 }
    }

    pub fn get(&self, name: &str) -> Option<&Entry> {
        self.entries.get(name)
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The entry `line` queries (`query /x`, `bot query /x`), when it is worth
    /// trying before it is handed out: a tcp one (not `/root`) registered at least
    /// `older_than` ago, so that a program between registering its name and
    /// listening on it is not taken for gone, and not tried in the last `older_than`
    /// either, so that queries cannot make the server knock on an address at will.
    pub fn to_probe(&mut self, line: &str, older_than: Duration) -> Option<Probe> {
        let words = words(line)?;
        let mut words = words.iter().map(String::as_str).skip_while(|w| *w == "NAME_SERVER" || *w == "bot");
        let (Some("query"), Some(name)) = (words.next(), words.next()) else { return None };
        let e = self.entries.get_mut(name)?;
        let tcp = matches!(e.carrier.as_str(), "tcp" | "fast_tcp" | "text" | "text_ack");
        let old = |t: Instant| t.elapsed() >= older_than;
        if !tcp || name == "/root" || !old(e.since) || !e.tried.is_none_or(old) {
            return None;
        }
        e.tried = Some(Instant::now());
        let probe = Probe { name: name.to_string(), host: e.host.clone(), port: e.port, shared: false, since: e.since };
        let shared = self.entries.iter().any(|(n, o)| *n != probe.name && o.port == probe.port && o.host == probe.host);
        Some(Probe { shared, ..probe })
    }

    /// Forgets the entry `probe` tried and found gone (`why`), unless it has been
    /// registered again since. True when it was forgotten.
    pub fn forget_stale(&mut self, probe: &Probe, why: &str) -> bool {
        let same = self.entries.get(&probe.name).is_some_and(|e| e.since == probe.since && e.host == probe.host && e.port == probe.port);
        if same {
            self.entries.remove(&probe.name);
            tracing::info!("name server: forgot {} at tcp://{}:{}: {why}", probe.name, probe.host, probe.port);
        }
        same
    }

    /// Answers one command line (`NAME_SERVER query /x`, or without the prefix)
    /// from `remote` (the asker's address as the server sees it). `free(host,
    /// port)` says whether a port number may be handed out on a host.
    pub fn handle(&mut self, line: &str, remote: &str, free: impl Fn(&str, u16) -> bool) -> String {
        let Some(words) = words(line) else { return END.to_string() };
        let mut words: Vec<&str> = words.iter().map(String::as_str).collect();
        if words.first() == Some(&"NAME_SERVER") {
            words.remove(0);
        }
        // `bot` asks for a reply as a Bottle (what `yarp clean` reads); yarpserver
        // has that form for these three, and answers the rest as ever
        if words.first() == Some(&"bot") {
            words.remove(0);
            match (words.first().copied(), words.get(1).copied()) {
                (Some("list"), prefix) => return self.list_bottle(prefix),
                (Some("query"), Some(name)) => return as_line(&Bottle(vec![s("port")].into_iter().chain(self.query_bottle(name)).collect())),
                (Some("help"), _) => return as_line(&Bottle(HELP.lines().skip(1).map(s).collect())),
                _ => {}
            }
        }
        let arg = |i: usize| words.get(i).copied();
        match (arg(0), arg(1)) {
            (Some("register"), Some(name)) => self.register(name, &words[2..], remote, free),
            (Some("unregister"), Some(name)) => {
                if self.entries.remove(name).is_some() {
                    tracing::info!("name server: unregistered {name}");
                }
                END.to_string()
            }
            (Some("query"), Some(name)) => self.query(name),
            (Some("list"), prefix) => self.list(prefix),
            (Some("set"), Some(name)) => self.set(name, arg(2), &words[3.min(words.len())..]),
            (Some("get"), Some(name)) => self.get_property(name, arg(2)),
            (Some("check"), Some(name)) => {
                let (key, value) = (arg(2).unwrap_or(""), arg(3).unwrap_or(""));
                match self.entries.get(name) {
                    Some(e) => {
                        let present = e.properties.get(key).is_some_and(|v| v.iter().any(|x| x == value));
                        format!("port {name} property {key} value {value} present {present}\r\n{END}")
                    }
                    None => END.to_string(),
                }
            }
            (Some("route"), Some(from)) => {
                let to = arg(2).unwrap_or("");
                format!("port {from} route {to} = tcp:/{to}\r\n{END}")
            }
            (Some("announce"), _) => "[ok]\r\n".to_string(),
            (Some("gc"), _) => format!("garbage collection done.\r\n{END}"),
            (Some("help"), _) => format!("{HELP}{END}"),
            _ => END.to_string(),
        }
    }

    /// `register NAME [CARRIER [HOST [PORT [TYPE]]]]`; `...` (or a port below 1)
    /// leaves a field for the server to choose: tcp, the asker's host, a free port.
    fn register(&mut self, name: &str, rest: &[&str], remote: &str, free: impl Fn(&str, u16) -> bool) -> String {
        if let Some(long) = [name].iter().chain(rest.iter().take(4)).find(|w| w.len() > MAX_FIELD) {
            tracing::warn!("name server: refused to register a name with a field of {} bytes (at most {MAX_FIELD})", long.len());
            return END.to_string();
        }
        let given = |i: usize| rest.get(i).copied().filter(|w| *w != "...");
        let carrier = given(0).unwrap_or("tcp").to_string();
        let host = given(1).map_or_else(|| if remote.is_empty() { "localhost".to_string() } else { remote.to_string() }, str::to_string);
        let name = if name == "..." {
            self.made_up += 1;
            format!("/tmp/port/{}", self.made_up)
        } else {
            name.to_string()
        };
        if !self.entries.contains_key(&name) && self.entries.len() >= MAX_NAMES {
            tracing::warn!("name server: refused to register {name}: {MAX_NAMES} names are registered already");
            return END.to_string();
        }
        // A name registered again replaces its entry (a restarted program).
        if self.entries.remove(&name).is_some() {
            tracing::info!("name server: {name} registered again, the old entry is replaced");
        }
        let port = match given(2).and_then(|p| p.parse::<i64>().ok()) {
            Some(p) if (1..=65535).contains(&p) => p as u16,
            _ if carrier == "mcast" => 10000,
            _ => match self.allocate(&host, &free) {
                Some(p) => p,
                None => {
                    tracing::warn!("name server: no free port number for {name} on {host}");
                    return END.to_string();
                }
            },
        };
        tracing::info!("name server: registered {name} at {carrier}://{host}:{port}");
        self.entries.insert(name.clone(), Entry { host, port, carrier, properties: BTreeMap::new(), since: Instant::now(), tried: None });
        self.query(&name)
    }

    /// The lowest port number from the first free one up that no entry holds (on
    /// any host, so that a number names one port) and `free` allows on `host`.
    fn allocate(&self, host: &str, free: &impl Fn(&str, u16) -> bool) -> Option<u16> {
        let taken: std::collections::BTreeSet<u16> = self.entries.values().map(|e| e.port).collect();
        (self.first_free..=u16::MAX).find(|p| !taken.contains(p) && free(host, *p))
    }

    fn registration(name: &str, e: &Entry) -> String {
        format!("registration name {name} ip {} port {} type {}\r\n", e.host, e.port, e.carrier)
    }

    fn query(&self, name: &str) -> String {
        match self.entries.get(name) {
            Some(e) => format!("{}{END}", Self::registration(name, e)),
            None => END.to_string(),
        }
    }

    /// Every entry, or those under `prefix` (the name itself or below its `/`).
    fn list(&self, prefix: Option<&str>) -> String {
        let mut out: String = self.entries.iter().filter(|(n, _)| under(n, prefix)).map(|(n, e)| Self::registration(n, e)).collect();
        out.push_str(END);
        out
    }

    /// `bot list`: `ports (port (name /x) (ip h) (port_number n) (carrier c)) ...`.
    fn list_bottle(&self, prefix: Option<&str>) -> String {
        let entries = self.entries.keys().filter(|n| under(n, prefix));
        let ports = entries.map(|n| Value::List([s("port")].into_iter().chain(self.query_bottle(n)).collect()));
        as_line(&Bottle([s("ports")].into_iter().chain(ports).collect()))
    }

    /// What follows `port` in a `bot query` reply: the contact as four pairs, or an error.
    fn query_bottle(&self, name: &str) -> Vec<Value> {
        let pair = |k: &str, v: Value| Value::List(vec![s(k), v]);
        match self.entries.get(name) {
            Some(e) => vec![pair("name", s(name)), pair("ip", s(&e.host)), pair("port_number", Value::Int32(e.port.into())), pair("carrier", s(&e.carrier))],
            None => vec![Value::List(vec![s("error"), Value::Int32(-2), s("port not known")])],
        }
    }

    fn set(&mut self, name: &str, key: Option<&str>, values: &[&str]) -> String {
        let (Some(e), Some(key)) = (self.entries.get_mut(name), key) else { return END.to_string() };
        let new_key = !e.properties.contains_key(key);
        if key.len() > MAX_FIELD || values.iter().any(|v| v.len() > MAX_FIELD) || (new_key && e.properties.len() >= MAX_PROPERTIES) {
            tracing::warn!("name server: refused a property of {name}: at most {MAX_PROPERTIES} a name, each word {MAX_FIELD} bytes at most");
            return END.to_string();
        }
        let mut v: Vec<String> = values.iter().take(MAX_VALUES).map(|s| s.to_string()).collect();
        // yarpserver keeps a property's values as a set, and gives them back sorted
        v.sort();
        v.dedup();
        e.properties.insert(key.to_string(), v);
        self.get_property(name, Some(key))
    }

    fn get_property(&self, name: &str, key: Option<&str>) -> String {
        let (Some(e), Some(key)) = (self.entries.get(name), key) else { return END.to_string() };
        let values = e.properties.get(key).map(|v| v.join(" ")).unwrap_or_default();
        let sep = if values.is_empty() { "" } else { " " };
        format!("port {name} property {key} ={sep}{values}\r\n{END}")
    }
}

/// Whether `name` is `prefix` or below its `/` (every name without a prefix).
fn under(name: &str, prefix: Option<&str>) -> bool {
    match prefix {
        None => true,
        Some(p) => name.starts_with(p) && (name.len() == p.len() || name[p.len()..].starts_with('/') || p.ends_with('/')),
    }
}

fn s(text: &str) -> Value {
    Value::String(text.to_string())
}

/// A Bottle as one line of text, as yarpserver writes a reply in bottle mode.
fn as_line(b: &Bottle) -> String {
    format!("{}\r\n", crate::text::to_text(b))
}

const HELP: &str = "Here are some ways to use the name server:\r\n\
+ help\r\n\
+ list [$prefix]\r\n\
+ register $portname\r\n\
+ register $portname $carrier $ipAddress $portNumber\r\n\
\x20 (if you want a field set automatically, write '...')\r\n\
+ unregister $portname\r\n\
+ query $portname\r\n\
+ set $portname $property $value\r\n\
+ get $portname $property\r\n\
+ check $portname $property\r\n\
+ route $port1 $port2\r\n";

#[cfg(test)]
mod tests {
    use super::*;

    fn any(_: &str, _: u16) -> bool {
        true
    }

    #[test]
    fn a_line_is_read_as_yarpserver_reads_it_a_bottle() {
        // as yarpserver 3.5 answered the same lines
        let mut r = Registry::new("127.0.0.1", 10100);
        let spaced = "registration name /sp ace ip 127.0.0.1 port 10102 type tcp\r\n*** end of message\r\n";
        assert_eq!(r.handle("NAME_SERVER register \"/sp ace\"", "127.0.0.1", any), spaced);
        assert_eq!(r.handle("NAME_SERVER query \"/sp ace\"", "127.0.0.1", any), spaced);
        assert_eq!(
            r.handle("NAME_SERVER register /n tcp 127.0.0.1 0x2800", "127.0.0.1", any),
            "registration name /n ip 127.0.0.1 port 10240 type tcp\r\n*** end of message\r\n"
        );
        let property = "port /n property k = 1 2 1000.0 a b ok\r\n*** end of message\r\n";
        assert_eq!(r.handle("NAME_SERVER set /n k 1e3 \"a b\" [ok] (1 2)", "127.0.0.1", any), property);
        assert_eq!(r.handle("NAME_SERVER get /n k", "127.0.0.1", any), property);
        assert!(r.handle("NAME_SERVER list", "127.0.0.1", any).contains("registration name /sp ace ip"));
        // a line that is no Bottle (lists nested past the limit) registers nothing
        let held = r.len();
        let deep = format!("NAME_SERVER register {}/x{}", "(".repeat(1000), ")".repeat(1000));
        assert_eq!(r.handle(&deep, "127.0.0.1", any), END);
        assert_eq!(r.len(), held);
    }

    #[test]
    fn replies_are_yarpservers_word_for_word() {
        // as captured between yarp 3.5's companion and yarpserver --socket 10100
        let mut r = Registry::new("127.0.0.1", 10100);
        assert_eq!(r.handle("NAME_SERVER register /r", "127.0.0.1", any), "registration name /r ip 127.0.0.1 port 10102 type tcp\r\n*** end of message\r\n");
        assert_eq!(
            r.handle("NAME_SERVER set /r offers http name_ser local tcp fast_tcp mcast udp text text_ack", "127.0.0.1", any),
            "port /r property offers = fast_tcp http local mcast name_ser tcp text text_ack udp\r\n*** end of message\r\n"
        );
        assert_eq!(r.handle("NAME_SERVER set /r ips 127.0.0.1 ::1", "127.0.0.1", any), "port /r property ips = 127.0.0.1 ::1\r\n*** end of message\r\n");
        assert_eq!(r.handle("NAME_SERVER announce /r", "127.0.0.1", any), "[ok]\r\n");
        assert_eq!(r.handle("NAME_SERVER register /w", "127.0.0.1", any), "registration name /w ip 127.0.0.1 port 10103 type tcp\r\n*** end of message\r\n");
        assert_eq!(
            r.handle("NAME_SERVER register /grabber ... ... -1 yarp/image", "127.0.0.1", any),
            "registration name /grabber ip 127.0.0.1 port 10104 type tcp\r\n*** end of message\r\n"
        );
        assert_eq!(r.handle("NAME_SERVER query /r", "127.0.0.1", any), "registration name /r ip 127.0.0.1 port 10102 type tcp\r\n*** end of message\r\n");
        assert_eq!(r.handle("NAME_SERVER unregister /r", "127.0.0.1", any), END);
        assert_eq!(r.handle("NAME_SERVER query /r", "127.0.0.1", any), END);
        assert_eq!(
            r.handle("NAME_SERVER list", "127.0.0.1", any),
            "registration name /grabber ip 127.0.0.1 port 10104 type tcp\r\n\
             registration name /root ip 127.0.0.1 port 10100 type tcp\r\n\
             registration name /w ip 127.0.0.1 port 10103 type tcp\r\n\
             registration name fallback ip 224.2.1.1 port 10000 type mcast\r\n*** end of message\r\n"
        );
        // a freed number is handed out again
        assert!(r.handle("register /again", "127.0.0.1", any).contains("port 10102"));
        // mimic's own ports register an address of their own
        assert_eq!(
            r.handle("register /m tcp 10.0.0.2 40000", "10.0.0.9", any),
            "registration name /m ip 10.0.0.2 port 40000 type tcp\r\n*** end of message\r\n"
        );
    }

    #[test]
    fn bottle_mode_replies_are_yarpservers_byte_for_byte() {
        // as yarpserver 3.5 on --socket 10100 answered, with `yarp read /alive` registered
        let mut r = Registry::new("127.0.0.1", 10100);
        r.handle("NAME_SERVER register /alive", "127.0.0.1", any);
        assert_eq!(
            r.handle("NAME_SERVER bot list", "127.0.0.1", any),
            "ports (port (name \"/alive\") (ip \"127.0.0.1\") (port_number 10102) (carrier tcp)) \
             (port (name \"/root\") (ip \"127.0.0.1\") (port_number 10100) (carrier tcp)) \
             (port (name fallback) (ip \"224.2.1.1\") (port_number 10000) (carrier mcast))\r\n"
        );
        let alive = "port (name \"/alive\") (ip \"127.0.0.1\") (port_number 10102) (carrier tcp)\r\n";
        assert_eq!(r.handle("bot query /alive", "127.0.0.1", any), alive);
        assert_eq!(r.handle("bot query \"/alive\"", "127.0.0.1", any), alive);
        assert_eq!(r.handle("bot query /nobody", "127.0.0.1", any), "port (error -2 \"port not known\")\r\n");
        // a prefix that is no name's parent lists nothing; the rest keep their old replies
        assert_eq!(r.handle("bot list /al", "127.0.0.1", any), "ports\r\n");
        assert_eq!(r.handle("NAME_SERVER bot gc", "127.0.0.1", any), format!("garbage collection done.\r\n{END}"));
        assert_eq!(r.handle("bot bogus", "127.0.0.1", any), END);
        assert_eq!(r.handle("bot", "127.0.0.1", any), END);
        assert!(r.handle("bot help", "127.0.0.1", any).starts_with("\"+ help\" \"+ list [$prefix]\" "));
    }

    #[test]
    fn only_a_tcp_name_old_enough_is_tried_and_only_that_registration_forgotten() {
        let mut r = Registry::new("127.0.0.1", 10100);
        r.handle("register /x tcp 127.0.0.1 5000", "127.0.0.1", any);
        r.handle("register /m mcast 224.0.0.9 5001", "127.0.0.1", any);
        let now = Duration::ZERO;
        let probe = r.to_probe("NAME_SERVER query /x", now).expect("an old enough tcp name");
        assert_eq!((probe.name.as_str(), probe.host.as_str(), probe.port, probe.shared), ("/x", "127.0.0.1", 5000, false));
        // a second name at the same address makes the try ask the port its name
        r.handle("register /x2 tcp 127.0.0.1 5000", "127.0.0.1", any);
        assert!(r.to_probe("query /x", now).expect("tried").shared);
        r.handle("unregister /x2", "127.0.0.1", any);
        // too young, or tried too lately; not a query, not tcp, the server itself, unknown
        assert_eq!(r.to_probe("query /x", Duration::from_secs(3600)), None);
        r.handle("register /y tcp 127.0.0.1 5002", "127.0.0.1", any);
        std::thread::sleep(Duration::from_millis(250));
        let every = Duration::from_millis(200);
        assert!(r.to_probe("bot query /y", every).is_some());
        assert_eq!(r.to_probe("query /y", every), None);
        std::thread::sleep(Duration::from_millis(250));
        assert!(r.to_probe("query /y", every).is_some());
        for line in ["list", "unregister /x", "query /m", "query /root", "query /nobody", "query"] {
            assert_eq!(r.to_probe(line, now), None, "{line}");
        }
        // registered again between the try and its answer: the new registration stays
        r.handle("register /x tcp 127.0.0.1 5000", "127.0.0.1", any);
        assert!(!r.forget_stale(&probe, "gone"));
        assert!(r.get("/x").is_some());
        let again = r.to_probe("query /x", now).expect("tried again");
        assert!(r.forget_stale(&again, "gone"));
        assert_eq!(r.handle("query /x", "127.0.0.1", any), END);
    }

    #[test]
    fn a_name_registered_again_replaces_the_vanished_one() {
        let mut r = Registry::new("127.0.0.1", 10000);
        r.handle("register /r tcp 127.0.0.1 5000", "127.0.0.1", any);
        r.handle("set /r process 1", "127.0.0.1", any);
        assert!(r.handle("register /r", "127.0.0.1", any).contains("port 10002"));
        assert_eq!(r.handle("get /r process", "127.0.0.1", any), "port /r property process =\r\n*** end of message\r\n");
        assert_eq!(r.len(), 3);
    }

    #[test]
    fn port_numbers_in_use_on_the_host_are_skipped() {
        let mut r = Registry::new("127.0.0.1", 10000);
        let busy = |_: &str, p: u16| p != 10002 && p != 10003;
        assert!(r.handle("register /a", "127.0.0.1", busy).contains("port 10004"));
        // the asker's host is what registers when it leaves the host to the server
        assert!(r.handle("register /b", "192.168.7.2", busy).contains("ip 192.168.7.2 port 10005"));
    }

    #[test]
    fn odd_commands_get_yarpservers_odd_answers() {
        let mut r = Registry::new("127.0.0.1", 10000);
        for line in ["", "NAME_SERVER", "NAME_SERVER bogus /x", "query", "set /nobody offers tcp", "get /nobody x", "register", "NAME_SERVER dé /ü"] {
            assert_eq!(r.handle(line, "127.0.0.1", any), END, "{line:?}");
        }
        assert!(r.handle("list /ro", "127.0.0.1", any) == END, "a prefix matches whole name parts");
        assert!(r.handle("list /root", "127.0.0.1", any).starts_with("registration name /root"));
        assert_eq!(r.handle("route /a /b", "", any), "port /a route /b = tcp://b\r\n*** end of message\r\n");
        assert_eq!(r.handle("check /root x y", "", any), "port /root property x value y present false\r\n*** end of message\r\n");
        assert!(r.handle("help", "", any).contains("+ register $portname"));
        // hostile sizes: values per property and names are bounded
        let many: String = (0..1000).map(|i| format!(" v{i}")).collect();
        assert_eq!(r.handle(&format!("set /root k{many}"), "", any).split_whitespace().count(), 5 + MAX_VALUES + 4);
        let long = "x".repeat(MAX_FIELD + 1);
        for line in [
            format!("register /{long}"),
            format!("register /long tcp {long}"),
            format!("register /long {long}"),
            format!("set /root {long} v"),
            format!("set /root k {long}"),
        ] {
            assert_eq!(r.handle(&line, "", any), END, "{}", &line[..30]);
        }
        assert_eq!(r.handle("query /long", "", any), END, "nothing of it registered");
        for k in 1..MAX_PROPERTIES {
            assert!(r.handle(&format!("set /root p{k} v"), "", any).contains(&format!("property p{k}")), "property {k}");
        }
        assert_eq!(r.handle("set /root one-too-many v", "", any), END);
        assert!(r.handle("set /root p1 w", "", any).contains("= w"), "a property held may be set again");
        assert!(r.handle(&format!("register /{}", "x".repeat(MAX_FIELD - 1)), "", any).contains("registration name"), "a name of the longest length");
        for i in 0..MAX_NAMES {
            r.handle(&format!("register /n{i} tcp 127.0.0.1 {}", 1 + i % 60000), "", any);
        }
        assert_eq!(r.len(), MAX_NAMES);
        assert_eq!(r.handle("register /one-too-many", "", any), END);
        assert!(r.handle("register /n5", "", any).contains("registration name /n5"), "a name held may register again");
    }
}
