//! What processes killed at the wrong moment leave behind that iceoryx2 0.9.3's
//! own cleanup cannot deal with, found by killing subscribers at each step of
//! their start. Both are removed by [`crate::inspect::remove_dead_nodes`], which
//! runs before mimic makes any node.

use std::path::Path;
use std::time::{Duration, SystemTime};

use crate::IpcError;

/// Where POSIX shared memory objects live on Linux.
pub const SHARED_MEMORY: &str = "/dev/shm";

/// How old an empty shared memory object must be to count as abandoned: iceoryx2
/// sizes each one right after creating it, within microseconds.
pub const ABANDONED_AFTER: Duration = Duration::from_secs(1);

/// Removes the iceoryx2 shared memory objects in `dir` (names starting with
/// `prefix`) that are empty and at least `age` old; returns how many, or an
/// error naming those it could not remove.
///
/// iceoryx2 creates an object, then sizes it. A process killed in between leaves
/// it empty, and iceoryx2 retries opening an empty object with no time limit:
/// every later node on the host, in any program, would hang at its creation
/// while cleaning up after the dead one.
pub fn remove_unsized_shared_memory(dir: &Path, prefix: &str, age: Duration) -> Result<usize, IpcError> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(0) };
    let now = SystemTime::now();
    let (mut removed, mut stuck) = (0, Vec::new());
    for entry in entries.flatten() {
        if !entry.file_name().to_string_lossy().starts_with(prefix) {
            continue;
        }
        let Ok(meta) = entry.metadata() else { continue };
        // an object being made right now is younger than `age`, and left alone
        let old = meta.modified().ok().and_then(|m| now.duration_since(m).ok()).is_some_and(|a| a >= age);
        if !meta.is_file() || meta.len() != 0 || !old {
            continue;
        }
        let path = entry.path();
        match std::fs::remove_file(&path) {
            Ok(()) => {
                removed += 1;
                tracing::warn!("removed {}: an empty iceoryx2 shared memory object, left by a process killed while it made it", path.display());
            }
            Err(e) => stuck.push(format!("{} ({e})", path.display())),
        }
    }
    if stuck.is_empty() {
        Ok(removed)
    } else {
        Err(IpcError::new(format!(
            "iceoryx2 would hang on these empty shared memory objects, left by processes killed while they made them, and they cannot be removed: {}; remove them as their owner",
            stuck.join(", ")
        )))
    }
}

/// The names of the tags in a node's directory: `<prefix><port id><port>` and
/// `<prefix><service hash><service>`.
pub struct TagNames<'a> {
    pub prefix: &'a str,
    pub port: &'a str,
    pub service: &'a str,
}

/// Removes the tags in a dead node's directory `dir` when tags are all it holds
/// and nothing in `places` is named for any of their ports; returns whether it
/// did. The caller makes sure that no service lists the node any more.
///
/// iceoryx2 0.9.3 removes a dead port's memory and sockets but may leave its tag,
/// and skips a service tag its process was killed before finishing; a node
/// directory that is not empty is never removed, so the node would count as
/// dead, and fail its cleanup, at every start after. A port that still has
/// something in `places` keeps every tag, since its tag is how that gets found.
pub fn remove_spent_tags(dir: &Path, places: &[&Path], names: &TagNames) -> bool {
    let Ok(entries) = std::fs::read_dir(dir) else { return false };
    let (mut tags, mut ports) = (Vec::new(), Vec::new());
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let id = |suffix: &str| name.strip_prefix(names.prefix).and_then(|n| n.strip_suffix(suffix)).filter(|id| !id.is_empty()).map(str::to_string);
        match (id(names.port), id(names.service)) {
            (Some(port), _) if port.bytes().all(|b| b.is_ascii_digit()) => ports.push(port),
            (_, Some(hash)) if hash.bytes().all(|b| b.is_ascii_hexdigit()) => {}
            _ => return false,
        }
        tags.push(entry.path());
    }
    let named =
        |port: &str| places.iter().flat_map(|p| std::fs::read_dir(p).into_iter().flatten().flatten()).any(|e| e.file_name().to_string_lossy().contains(port));
    if tags.is_empty() || ports.iter().any(|port| named(port)) {
        return false;
    }
    tags.iter().all(|path| std::fs::remove_file(path).is_ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A file in `dir` holding `bytes`, last changed `age` seconds ago.
    fn make(dir: &Path, name: &str, bytes: &[u8], age: u64) -> std::path::PathBuf {
        let path = dir.join(name);
        std::fs::write(&path, bytes).expect("write");
        let file = std::fs::File::options().write(true).open(&path).expect("open");
        file.set_modified(SystemTime::now() - Duration::from_secs(age)).expect("set the time");
        path
    }

    #[test]
    fn only_empty_iceoryx2_objects_older_than_the_bound_are_removed() {
        let dir = tempfile::tempdir().expect("a directory");
        let d = dir.path();
        let abandoned = [make(d, "iox2_a_b.connection", b"", 5), make(d, "iox2_c.dynamic", b"", 3600)];
        let kept = [make(d, "iox2_d.connection", b"", 0), make(d, "iox2_e.connection", b"x", 5), make(d, "other.connection", b"", 5)];
        std::fs::create_dir(d.join("iox2_f")).expect("a directory");
        assert_eq!(remove_unsized_shared_memory(d, "iox2_", Duration::from_secs(1)), Ok(2));
        assert!(abandoned.iter().all(|p| !p.exists()), "the abandoned objects are gone");
        assert!(kept.iter().all(|p| p.exists()) && d.join("iox2_f").exists(), "the young, the sized and the foreign are kept");
        assert_eq!(remove_unsized_shared_memory(&d.join("missing"), "iox2_", Duration::from_secs(1)), Ok(0));
    }

    #[test]
    fn tags_are_removed_only_when_they_are_all_that_is_left_and_their_ports_are_gone() {
        let (node, shm) = (tempfile::tempdir().expect("a directory"), tempfile::tempdir().expect("a directory"));
        let (n, places) = (node.path(), [shm.path()]);
        let names = TagNames { prefix: "iox2_", port: ".port_tag", service: ".service_tag" };
        let tag = |name: &str| make(n, name, b"", 0);
        let tags = [tag("iox2_123456789.port_tag"), tag("iox2_987654321.port_tag"), tag("iox2_965fe3f395e2ae.service_tag")];
        let kept = || tags.iter().all(|p| p.exists());
        // a port whose memory is still there: every tag stays
        let data = make(shm.path(), "iox2_0354a2_987654321__0.data", b"x", 0);
        assert!(!remove_spent_tags(n, &places, &names) && kept());
        // the node's details are still there: nothing is taken
        std::fs::remove_file(&data).expect("remove");
        let details = make(n, "iox2_node.details", b"x", 0);
        assert!(!remove_spent_tags(n, &places, &names) && kept());
        // only spent tags: all go
        std::fs::remove_file(&details).expect("remove");
        assert!(remove_spent_tags(n, &places, &names));
        assert!(tags.iter().all(|p| !p.exists()));
        // an empty directory, a missing one, tags with no id or a malformed one
        assert!(!remove_spent_tags(n, &places, &names));
        assert!(!remove_spent_tags(&n.join("missing"), &places, &names));
        for odd in ["iox2_.port_tag", "iox2_12ab.port_tag", "iox2_xyz.service_tag"] {
            let odd = tag(odd);
            assert!(!remove_spent_tags(n, &places, &names) && odd.exists(), "{}", odd.display());
            std::fs::remove_file(&odd).expect("remove");
        }
    }
}
