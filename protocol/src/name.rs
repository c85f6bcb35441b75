//! A client of YARP's name server (`yarpserver`): finds it through `yarp.conf`,
//! and registers, queries, lists and unregisters port names with the text
//! commands YARP's own tools send (`NAME_SERVER query /port`).

use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};
use std::time::Duration;

use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::TcpStream;

/// How long one name-server command may take.
pub const TIMEOUT: Duration = Duration::from_secs(5);
/// Longest reply line and most lines a reply may have.
const MAX_LINE: usize = 64 * 1024;
const MAX_LINES: usize = 100_000;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    #[error("no name server configured: {0}")]
    NoConfig(String),
    #[error("name server at {addr}: {detail}")]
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

impl NameServer {
    pub fn at(addr: SocketAddr) -> Self {
        NameServer { addr }
    }

    /// The name server that `yarp.conf` names.
    pub fn from_config() -> Result<Self, NameError> {
        let dir = config_home().ok_or_else(|| NameError::NoConfig("neither YARP_CONFIG_HOME nor HOME is set".into()))?;
        Self::from_file(&dir.join("yarp.conf"))
    }

    /// Reads `host port [mode]`, the form `yarp conf` and `yarpserver --write` store.
    pub fn from_file(path: &Path) -> Result<Self, NameError> {
        let text = std::fs::read_to_string(path).map_err(|e| NameError::NoConfig(format!("{}: {e}", path.display())))?;
        let mut t = text.split_whitespace();
        let (Some(host), Some(port)) = (t.next(), t.next()) else {
            return Err(NameError::NoConfig(format!("{}: expected \"host port\"", path.display())));
        };
        let ip: IpAddr = host.parse().map_err(|_| NameError::NoConfig(format!("{}: {host:?} is not an IP address", path.display())))?;
        let port: u16 = port.parse().map_err(|_| NameError::NoConfig(format!("{}: {port:?} is not a port number", path.display())))?;
        Ok(NameServer { addr: SocketAddr::new(ip, port) })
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
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
