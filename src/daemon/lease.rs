//! The controller's context, kept outside the process while mimic holds it
//! changed. A daemon that is killed (SIGKILL, a crash, its host's power) cannot
//! give the controller back its own in-target tolerance, and the next daemon
//! would store mimic's tolerance as the controller's own. So, while the arm is
//! open, a file names the context mimic stored, and the process holds a lock on
//! it; the next daemon finds the file unlocked and restores that context first,
//! and a clean close empties it. The lock is the kernel's (`flock`), so it goes
//! with the process however it ends; a folder shared between hosts (NFS) may not
//! carry it.

use std::fs::File;
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// A context that a daemon which did not close left held.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Left {
    pub pid: u32,
    pub context: i32,
}

#[derive(Debug, thiserror::Error)]
pub enum LeaseError {
    #[error("{path} is held by another process{}: one mimic an arm", .pid.map(|p| format!(" (mimic, pid {p})")).unwrap_or_default())]
    Held { path: String, pid: Option<u32> },
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
}

#[derive(Clone, Debug)]
pub struct Lease {
    path: PathBuf,
}

/// The lease, locked: what the arm holds while it is open.
#[derive(Debug)]
pub struct Hold {
    file: File,
}

impl Lease {
    /// The lease of `controller` (a port name) in folder `dir`, a dot file that
    /// the template store passes over.
    pub fn at(dir: &Path, controller: &str) -> Lease {
        // every byte but letters, digits and '-' spelt out, so that two names never share a file
        let name: String =
            controller.bytes().map(|b| if b.is_ascii_alphanumeric() || b == b'-' { (b as char).to_string() } else { format!("_{b:02x}") }).collect();
        Lease { path: dir.join(format!(".arm-context{name}")) }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Locks the lease (not waiting: one held by a live process is an error), and
    /// says what context a holder that did not close left in it.
    pub fn take(&self) -> Result<(Hold, Option<Left>), LeaseError> {
        let io = |source| LeaseError::Io { path: self.path.display().to_string(), source };
        let mut file = File::options().read(true).write(true).create(true).truncate(false).open(&self.path).map_err(io)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(LeaseError::Held { path: self.path.display().to_string(), pid: self.read().ok().flatten().map(|l| l.pid) });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
        }
        let mut text = String::new();
        // a lease of more than a few lines is not one of ours: read no more of it
        (&mut file).take(4096).read_to_string(&mut text).map_err(io)?;
        let left = parse(&text);
        if left.is_none() && !text.trim().is_empty() {
            tracing::warn!("arm: {}: not a context lease (pid N, context N): {text:?}; taken as none", self.path.display());
        }
        Ok((Hold { file }, left))
    }

    /// What the lease says, without locking it.
    pub fn read(&self) -> Result<Option<Left>, String> {
        match std::fs::read_to_string(&self.path) {
            Ok(t) => Ok(parse(&t)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(format!("{}: {e}", self.path.display())),
        }
    }
}

impl Hold {
    /// Records `context` as held by this process.
    pub fn record(&mut self, context: i32) -> std::io::Result<()> {
        self.rewrite(&format!("pid {}\ncontext {context}\n", std::process::id()))
    }

    /// Records that no context is held.
    pub fn clear(&mut self) -> std::io::Result<()> {
        self.rewrite("")
    }

    fn rewrite(&mut self, text: &str) -> std::io::Result<()> {
        self.file.set_len(0)?;
        self.file.rewind()?;
        self.file.write_all(text.as_bytes())?;
        self.file.sync_data()
    }
}

fn parse(text: &str) -> Option<Left> {
    let value = |key: &str| text.lines().find_map(|l| l.strip_prefix(key)?.strip_prefix(' ')?.trim().parse::<i64>().ok());
    Some(Left { pid: u32::try_from(value("pid")?).ok()?, context: i32::try_from(value("context")?).ok()? })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lease_is_held_by_one_holder_at_a_time_and_tells_the_next_what_was_left() {
        let dir = tempfile::tempdir().expect("dir");
        let lease = Lease::at(dir.path(), "/icub/cartesianController/left_arm");
        assert_eq!(lease.path().file_name().and_then(|n| n.to_str()), Some(".arm-context_2ficub_2fcartesianController_2fleft_5farm"));
        assert_ne!(Lease::at(dir.path(), "/a_b").path(), Lease::at(dir.path(), "/a/b").path());
        let (mut hold, left) = lease.take().expect("take");
        assert_eq!(left, None);
        hold.record(7).expect("record");
        // a second holder (another open of the file, as another process's) is refused
        assert!(matches!(lease.take(), Err(LeaseError::Held { pid: Some(p), .. }) if p == std::process::id()));
        drop(hold);
        // the holder went without clearing: the next is told what it left
        let (mut hold, left) = lease.take().expect("take");
        assert_eq!(left, Some(Left { pid: std::process::id(), context: 7 }));
        hold.clear().expect("clear");
        drop(hold);
        assert_eq!(lease.read(), Ok(None));
        // a garbled lease is taken as none
        std::fs::write(lease.path(), "pid x\ncontext 7\n").expect("garble");
        assert_eq!(lease.take().expect("take").1, None);
    }
}
