//! The controller's context, kept outside the process while mimic holds it
//! changed. A daemon that is killed (SIGKILL, a crash, its host's power) cannot
//! give the controller back its own in-target tolerance, and the next daemon
//! would store mimic's tolerance as the controller's own. So, while the arm is
//! open, a file names the context mimic stored and the process that holds it;
//! the next daemon restores that context first, and a clean close removes it.

use std::path::{Path, PathBuf};

/// A context held: who holds it, and the id the controller gave it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Held {
    pub pid: u32,
    pub context: i32,
}

#[derive(Clone, Debug)]
pub struct Lease {
    path: PathBuf,
}

impl Lease {
    /// The lease of `controller` (a port name) in folder `dir`, a dot file that
    /// the template store passes over.
    pub fn at(dir: &Path, controller: &str) -> Lease {
        let name: String = controller.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect();
        Lease { path: dir.join(format!(".arm-context{name}")) }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The context held, if a lease is there.
    pub fn read(&self) -> Result<Option<Held>, String> {
        let text = match std::fs::read_to_string(&self.path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(format!("{}: {e}", self.path.display())),
        };
        let value = |key: &str| text.lines().find_map(|l| l.strip_prefix(key)?.strip_prefix(' ')?.trim().parse::<i64>().ok());
        match (value("pid").and_then(|p| u32::try_from(p).ok()), value("context").and_then(|c| i32::try_from(c).ok())) {
            (Some(pid), Some(context)) => Ok(Some(Held { pid, context })),
            _ => Err(format!("{}: not a context lease (pid N, context N): {text:?}", self.path.display())),
        }
    }

    /// Records `context` as held by this process (written whole, then renamed over).
    pub fn write(&self, context: i32) -> Result<(), String> {
        let fail = |e: std::io::Error| format!("{}: {e}", self.path.display());
        let part = self.path.with_extension("part");
        std::fs::write(&part, format!("pid {}\ncontext {context}\n", std::process::id())).map_err(fail)?;
        std::fs::rename(&part, &self.path).map_err(fail)
    }

    pub fn remove(&self) {
        if let Err(e) = std::fs::remove_file(&self.path) {
            if e.kind() != std::io::ErrorKind::NotFound {
                tracing::warn!("arm: {}: {e}", self.path.display());
            }
        }
    }
}

/// Whether `pid` is a live mimic other than this process (a pid reused by
/// another program does not count).
pub fn other_live_mimic(pid: u32) -> bool {
    pid != std::process::id()
        && std::fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| c.split(|&b| b == 0).next().is_some_and(|exe| exe.ends_with(b"mimic")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lease_reads_back_what_was_written_and_a_garbled_one_is_an_error() {
        let dir = tempfile::tempdir().expect("dir");
        let lease = Lease::at(dir.path(), "/icub/cartesianController/left_arm");
        assert_eq!(lease.path().file_name().and_then(|n| n.to_str()), Some(".arm-context_icub_cartesianController_left_arm"));
        assert_eq!(lease.read(), Ok(None));
        lease.write(7).expect("write");
        assert_eq!(lease.read(), Ok(Some(Held { pid: std::process::id(), context: 7 })));
        std::fs::write(lease.path(), "pid x\ncontext 7\n").expect("garble");
        assert!(lease.read().is_err_and(|e| e.contains("not a context lease")));
        lease.remove();
        assert_eq!(lease.read(), Ok(None));
    }

    #[test]
    fn this_process_and_a_dead_one_are_not_another_live_mimic() {
        assert!(!other_live_mimic(std::process::id()));
        let mut child = std::process::Command::new("true").spawn().expect("true");
        let pid = child.id();
        child.wait().expect("wait");
        assert!(!other_live_mimic(pid));
    }
}
