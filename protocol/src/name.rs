//! A client of YARP's name server (`yarpserver`): finds it through `yarp.conf`,
//! and registers, queries, lists and unregisters port names with the text
//! commands YARP's own tools send (`NAME_SERVER query /port`).

use std::net::{IpAddr, SocketAddr, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::time::Duration;

use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::TcpStream;

/// How long one name-server command may take.
pub const TIMEOUT: Duration = Duration::from_secs(5);
/// Longest reply line and most lines a reply may have.
const MAX_LINE: usize = 64 * 1024;
const MAX_LINES: usize = 100_000;

/// What to do when no name server can be found or reached.
pub const START_ONE: &str = "start one with `yarpserver --write` (`mimic yarp server --write` where YARP is \
not installed), point to a running one with `yarp conf HOST PORT`, or pass --name-server HOST:PORT";

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    #[error("no name server configured: {0} ({START_ONE})")]
    NoConfig(String),
    #[error("name server at {addr}: {detail} (is it running? {START_ONE})")]
    Unreachable { addr: SocketAddr, detail: String },
    #[error("name server at {addr} sent a reply mimic cannot read: {detail}")]
    BadReply { addr: SocketAddr, detail: String },
    #[error("{0} is not registered with the name server")]
    Unknown(String),
}

/// Where a port is, as the name server knows it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Contact {
    pub name: String,
    pub host: String,
    pub port: u16,
    pub carrier: String,
}

impl Contact {
    /// Parses `registration name /p ip H port N type C`.
    pub fn parse(line: &str) -> Option<Contact> {
        let t: Vec<&str> = line.split_whitespace().collect();
        if t.len() < 9 || t[0] != "registration" || t[1] != "name" || t[3] != "ip" || t[5] != "port" || t[7] != "type" {
            return None;
        }
        Some(Contact { name: t[2].into(), host: t[4].into(), port: t[6].parse().ok()?, carrier: t[8].into() })
    }

    pub fn socket_addr(&self) -> Option<SocketAddr> {
        Some(SocketAddr::new(self.host.parse().ok()?, self.port))
    }
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NameServer {
    pub addr: SocketAddr,
}

/// The folder YARP keeps its configuration in: `$YARP_CONFIG_HOME`, else
/// `$XDG_CONFIG_HOME/yarp`, else `~/.config/yarp`.
pub fn config_home() -> Option<PathBuf> {
    let var = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    var("YARP_CONFIG_HOME").or_else(|| var("XDG_CONFIG_HOME").map(|p| p.join("yarp"))).or_else(|| var("HOME").map(|p| p.join(".config").join("yarp")))
}

/// The YARP namespace in use: `namespace` when given, else `$YARP_NAMESPACE`, else
/// the first word of `yarp_namespace.conf` (what `yarp namespace /x` writes), else `/root`.
pub fn namespace(namespace: Option<&str>) -> String {
    let first = |s: &str| s.split_whitespace().next().map(str::to_string);
    namespace
        .and_then(first)
        .or_else(|| std::env::var("YARP_NAMESPACE").ok().as_deref().and_then(first))
        .or_else(|| config_home().and_then(|d| std::fs::read_to_string(d.join("yarp_namespace.conf")).ok()).as_deref().and_then(first))
        .unwrap_or_else(|| "/root".to_string())
}

/// The file that holds the name server of `namespace`, as YARP names it:
/// `yarp.conf` for `/root`, else the namespace with `/` made `_` (`/icub` is `_icub.conf`).
pub fn config_file_name(namespace: &str) -> String {
    if namespace == "/root" {
        "yarp.conf".to_string()
    } else {
        format!("{}.conf", namespace.replace('/', "_"))
    }
}

/// `host` and `port` as an address, resolving a host name as YARP does (an IPv4
/// address first, since that is what a YARP name server registers).
pub fn resolve(host: &str, port: u16) -> Result<SocketAddr, String> {
    if let Ok(ip) = host.parse::<IpAddr>() {
        return Ok(SocketAddr::new(ip, port));
    }
    let addrs: Vec<SocketAddr> = (host, port).to_socket_addrs().map_err(|e| format!("cannot resolve host {host:?}: {e}"))?.collect();
    addrs.iter().find(|a| a.is_ipv4()).or(addrs.first()).copied().ok_or_else(|| format!("host {host:?} has no address"))
}

impl NameServer {
    pub fn at(addr: SocketAddr) -> Self {
        NameServer { addr }
    }

    /// `HOST:PORT` as given on a command line; the host may be a name (`icubsrv:10000`).
    pub fn parse(text: &str) -> Result<Self, NameError> {
        let bad = |detail: String| NameError::NoConfig(format!("--name-server {text:?}: {detail}"));
        let (host, port) = text.rsplit_once(':').ok_or_else(|| bad("expected HOST:PORT, e.g. 127.0.0.1:10000".into()))?;
        let host = host.trim_start_matches('[').trim_end_matches(']');
        let port: u16 = port.parse().map_err(|_| bad(format!("{port:?} is not a port number")))?;
        Ok(NameServer { addr: resolve(host, port).map_err(bad)? })
    }

    /// The name server to use: `address` (`HOST:PORT`) when given, else the one the
    /// configuration file of the namespace names (see [`namespace`]).
    pub fn locate(address: Option<&str>, ns: Option<&str>) -> Result<Self, NameError> {
        if let Some(a) = address {
            return Self::parse(a);
        }
        let dir = config_home().ok_or_else(|| NameError::NoConfig("neither YARP_CONFIG_HOME nor HOME is set".into()))?;
        let space = namespace(ns);
        Self::from_file(&dir.join(config_file_name(&space))).map_err(|e| match e {
            NameError::NoConfig(d) if space != "/root" => NameError::NoConfig(format!("{d}, the file of namespace {space}")),
            other => other,
        })
    }

    /// The name server of the namespace in use, as YARP finds it.
    pub fn from_config() -> Result<Self, NameError> {
        Self::locate(None, None)
    }

    /// Reads `host port [mode]`, the form `yarp conf` and `yarpserver --write` store.
    pub fn from_file(path: &Path) -> Result<Self, NameError> {
        let text = std::fs::read_to_string(path).map_err(|e| NameError::NoConfig(format!("{}: {e}", path.display())))?;
        let mut t = text.split_whitespace();
        let (Some(host), Some(port)) = (t.next(), t.next()) else {
            return Err(NameError::NoConfig(format!("{}: expected \"host port\"", path.display())));
        };
        let port: u16 = port.parse().map_err(|_| NameError::NoConfig(format!("{}: {port:?} is not a port number", path.display())))?;
        let addr = resolve(host, port).map_err(|e| NameError::NoConfig(format!("{}: {e}", path.display())))?;
        Ok(NameServer { addr })
    }

    fn unreachable(&self, detail: impl ToString) -> NameError {
        NameError::Unreachable { addr: self.addr, detail: detail.to_string() }
    }

    /// Sends `NAME_SERVER <cmd>` and returns the reply's lines, without the
    /// closing `*** end of message`.
    pub async fn command(&self, cmd: &str) -> Result<Vec<String>, NameError> {
        tokio::time::timeout(TIMEOUT, self.command_inner(cmd)).await.map_err(|_| self.unreachable(format!("no answer to {cmd:?} within {TIMEOUT:?}")))?
    }

    async fn command_inner(&self, cmd: &str) -> Result<Vec<String>, NameError> {
        let stream = TcpStream::connect(self.addr).await.map_err(|e| self.unreachable(e))?;
        let (read, mut write) = stream.into_split();
        write.write_all(format!("NAME_SERVER {cmd}\n").as_bytes()).await.map_err(|e| self.unreachable(e))?;
        let mut reader = BufReader::new(read.take((MAX_LINE * 16) as u64));
        let mut lines = Vec::new();
        loop {
            let mut line = String::new();
            let n = reader.read_line(&mut line).await.map_err(|e| self.unreachable(e))?;
            if n == 0 {
                return Err(NameError::BadReply { addr: self.addr, detail: format!("connection closed before the end of the reply to {cmd:?}") });
            }
            if line.len() > MAX_LINE || lines.len() > MAX_LINES {
                return Err(NameError::BadReply { addr: self.addr, detail: "reply too long".into() });
            }
            let line = line.trim_end_matches(['\r', '\n']).to_string();
            let last = line.len() > 1 && (line.starts_with('*') || line.starts_with('['));
            if !line.starts_with("*** end of message") {
                lines.push(line);
            }
            if last {
                return Ok(lines);
            }
        }
    }

    /// Where a live program holds the name `port`, if one does: this server has
    /// it and something accepts connections there (a name left by a program that
    /// died answers nothing, and may be taken over). A connection closed before its
    /// header is no message to the port it reaches.
    pub async fn held(&self, port: &str) -> Option<std::net::SocketAddr> {
        let at = self.query(port).await.ok()?.socket_addr()?;
        let live = tokio::time::timeout(Duration::from_secs(1), TcpStream::connect(at)).await;
        matches!(live, Ok(Ok(_))).then_some(at)
    }

    pub async fn query(&self, name: &str) -> Result<Contact, NameError> {
        let lines = self.command(&format!("query {name}")).await?;
        lines.iter().find_map(|l| Contact::parse(l)).ok_or_else(|| NameError::Unknown(name.to_string()))
    }

    /// Registers `name` at a port already listening, and returns what the server recorded.
    pub async fn register(&self, name: &str, carrier: &str, host: &str, port: u16) -> Result<Contact, NameError> {
        let lines = self.command(&format!("register {name} {carrier} {host} {port}")).await?;
        let contact = lines
            .iter()
            .find_map(|l| Contact::parse(l))
            .ok_or_else(|| NameError::BadReply { addr: self.addr, detail: format!("no registration in the reply to register {name}: {lines:?}") })?;
        // What YARP's own ports announce, so that its tools treat this one alike.
        self.command(&format!("set {name} offers tcp fast_tcp text text_ack")).await?;
        self.command(&format!("set {name} accepts tcp fast_tcp text text_ack")).await?;
        self.command(&format!("set {name} process {}", std::process::id())).await?;
        Ok(contact)
    }

    pub async fn unregister(&self, name: &str) -> Result<(), NameError> {
        self.command(&format!("unregister {name}")).await.map(|_| ())
    }

    pub async fn list(&self) -> Result<Vec<Contact>, NameError> {
        Ok(self.command("list").await?.iter().filter_map(|l| Contact::parse(l)).collect())
    }

    /// This host's address as seen on the way to the name server: what to register.
    pub async fn local_ip(&self) -> Result<IpAddr, NameError> {
        let s = TcpStream::connect(self.addr).await.map_err(|e| self.unreachable(e))?;
        let ip = s.local_addr().map_err(|e| self.unreachable(e))?.ip();
        drop(s);
        Ok(ip)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registration_lines_parse() {
        let c = Contact::parse("registration name /foo ip 127.0.0.1 port 10002 type tcp").unwrap();
        assert_eq!(c, Contact { name: "/foo".into(), host: "127.0.0.1".into(), port: 10002, carrier: "tcp".into() });
        assert_eq!(c.socket_addr(), Some("127.0.0.1:10002".parse().unwrap()));
        assert_eq!(Contact::parse("registration name fallback ip 224.2.1.1 port 10000 type mcast").unwrap().carrier, "mcast");
        assert_eq!(Contact::parse("*** end of message"), None);
        assert_eq!(Contact::parse("registration name /x ip none port none type tcp"), None);
    }

    #[test]
    fn yarp_conf_is_read_and_bad_ones_are_named() {
        let dir = std::env::temp_dir().join(format!("mimic-name-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("yarp.conf");
        std::fs::write(&f, "127.0.0.1 10000 yarp\n").unwrap();
        assert_eq!(NameServer::from_file(&f).unwrap().addr, "127.0.0.1:10000".parse().unwrap());
        std::fs::write(&f, "localhost-ish\n").unwrap();
        assert!(NameServer::from_file(&f).unwrap_err().to_string().contains("yarp.conf"));
        // what `yarp conf localhost 10000` writes: a host name
        std::fs::write(&f, "localhost 10000 yarp\n").unwrap();
        assert_eq!(NameServer::from_file(&f).unwrap().addr, "127.0.0.1:10000".parse().unwrap());
        std::fs::write(&f, "no-such-host.invalid 10000\n").unwrap();
        assert!(NameServer::from_file(&f).unwrap_err().to_string().contains("cannot resolve"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn name_server_addresses_take_host_names() {
        assert_eq!(NameServer::parse("localhost:10000").unwrap().addr, "127.0.0.1:10000".parse().unwrap());
        assert_eq!(NameServer::parse("127.0.0.1:10001").unwrap().addr, "127.0.0.1:10001".parse().unwrap());
        assert_eq!(NameServer::parse("[::1]:10002").unwrap().addr, "[::1]:10002".parse().unwrap());
        for bad in ["localhost", "localhost:port", "localhost:99999", "no-such-host.invalid:10000"] {
            let e = NameServer::parse(bad).unwrap_err().to_string();
            assert!(e.contains(bad) && e.contains("--name-server"), "{e}");
        }
    }

    #[test]
    fn namespaces_name_their_files_as_yarp_does() {
        assert_eq!(config_file_name("/root"), "yarp.conf");
        assert_eq!(config_file_name("/icub"), "_icub.conf");
        assert_eq!(config_file_name("/lab/icub"), "_lab_icub.conf");
        assert_eq!(namespace(Some("/icub /other")), "/icub");
    }
}
