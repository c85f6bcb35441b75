//! The daemon's configuration, the iCub way: a ResourceFinder-style file of
//! `key value` lines in `[GROUP]`s (`//` and `#` comments), every key also a
//! command-line override (`--key value` at the top, `--group.key value` in a
//! group), and the defaults in one table that `--print-config` and the shipped
//! `conf/mimic.ini` both come from. Keys are checked: a typo is an error that
//! names the key, never a silent default.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One known key: its group ("" for the top), name, default and what it means.
pub struct Key {
    pub group: &'static str,
    pub name: &'static str,
    pub default: &'static str,
    pub help: &'static str,
}

const fn key(group: &'static str, name: &'static str, default: &'static str, help: &'static str) -> Key {
    Key { group, name, default, help }
}

/// Every key the daemon reads. `[MARKERS]` also takes keys of any name: each is a colour class.
pub const KEYS: &[Key] = &[
    key("", "name", "/mimic", "the prefix of every port the daemon opens"),
    key("", "robot", "icub", "the robot's name, as its ports begin"),
    key("", "part", "left_arm", "the arm to drive: left_arm or right_arm"),
    key("", "name_server", "", "the name server as HOST:PORT; empty: the one YARP's configuration names"),
    key("", "ip", "127.0.0.1", "the address the daemon's ports listen on; loopback unless a lab interface is named"),
    key("", "allow", "", "hosts (IP addresses, space-separated) whose RPC may move the arm or change what the daemon keeps (do, set, learn, forget, quit); stop and reading are for any host; empty: any host that reaches the port"),
    key("", "templates", "templates", "the folder of learnt templates, relative to the configuration file"),
    key("", "plans", "", "a folder where every planned move is written (a template file: root frame, m, each waypoint's time); empty: none"),
    key("", "eyes", "icubEyes.ini", "the stereo calibration (icubEyes.ini format), relative to the configuration file"),
    key("", "camera_to_root", "cameraToRoot.ini", "the left camera's pose in the root frame ([CAMERA_TO_ROOT] HN)"),
    key("CAMERAS", "transport", "iceoryx2", "where frames come from: iceoryx2 (shared memory), yarp (image ports), or tracks: no cameras, <name>/tracks:i takes the tracks a tracks:o carried (mimic replay)"),
    key("CAMERAS", "left", "left", "iceoryx2: the left camera's service mimic/frames/<left>"),
    key("CAMERAS", "right", "right", "iceoryx2: the right camera's service mimic/frames/<right>"),
    key("CAMERAS", "yarp_left", "/icub/cam/left", "yarp: the port connected to <name>/cam/left:i; empty: connect it yourself"),
    key("CAMERAS", "yarp_right", "/icub/cam/right", "yarp: the port connected to <name>/cam/right:i"),
    key("CAMERAS", "pair_tolerance_ms", "5", "largest difference of capture times in one stereo pair; a frame pairs with the other camera's nearest in time; a camera's frames wait for their partners for cameras.max_lag_ms plus this plus 100 ms (256 at most)"),
    key("CAMERAS", "max_lag_ms", "20", "iceoryx2: frames queued while a camera thread was held up (16 at most) are tracked in turn while at most this old (ms); older ones are passed over for the newest; 0: always the newest"),
    key("CAMERAS", "nice", "0", "the camera threads' nice value, -20 to 19: below 0 (root or CAP_SYS_NICE) other programs on the machine hold a frame's tracking up less often; refused by the system, the daemon says so and the threads go on as they were"),
    key("CAMERAS", "realtime", "0", "1 to 99: the camera threads run first-in-first-out (SCHED_FIFO) at that priority, ahead of every ordinary thread on the machine, so that none holds a frame's tracking up (root, CAP_SYS_NICE or a realtime limit, ulimit -r); 0: off. Refused by the system, the daemon says so and the threads go on as they were"),
    key("CAMERAS", "busy_wait", "no", "iceoryx2: yes spins on each camera's queue instead of sleeping: a whole core each, worth it only with cores to spare"),
    key("MARKERS", "hand", "220 40 220", "the hand marker's colour (R G B); any other key here is a scene marker of that name"),
    key("MARKERS", "red", "220 40 40", "a board corner"),
    key("MARKERS", "green", "40 200 60", "a board corner"),
    key("MARKERS", "blue", "40 70 220", "a board corner"),
    key("MARKERS", "yellow", "230 210 40", "a board corner"),
    key("TRACKING", "hand", "hand", "which marker is the hand"),
    key("TRACKING", "tolerance", "35", "how far (per channel, 0-255) a pixel may be from a marker's colour"),
    key("TRACKING", "min_area", "4", "the smallest region (pixels) that counts as a marker"),
    key("BOARD", "corners", "red green blue yellow", "the board's corner markers, from its first corner round; empty: no board"),
    key("LEARN", "start_speed", "40", "hand speed (px/s) above which a demonstration begins"),
    key("LEARN", "stop_speed", "15", "hand speed (px/s) below which it ends"),
    key("LEARN", "start_frames", "3", "frames above start_speed for an onset"),
    key("LEARN", "stop_frames", "5", "frames below stop_speed for an offset"),
    key("LEARN", "jump_speed", "2000", "a hand speed (px/s) no hand reaches: the marker jumped, which ends a demonstration"),
    key("LEARN", "max_gap", "5", "longest run of frames without the hand that is filled in"),
    key("LEARN", "smoothing", "0.5", "the RBF smoothing of the demonstrated path; 0 keeps it as tracked"),
    key("LEARN", "max_seconds", "60", "a recording longer than this (s, at most 600) ends without a template"),
    key("PLAN", "space", "image", "image: plan each camera's path and triangulate (the paper); 3d: warp the triangulated template"),
    key(
        "PLAN",
        "relax_radius_px",
        "0.5",
        "image space: the candidate cloud radius (px); the paper's 2 px over a 1 px lattice rounds each camera to whole pixels, up to 6 mm of depth at 0.4 m",
    ),
    key("PLAN", "lattice_px", "0.25", "image space: the candidate lattice spacing (px)"),
    key("PLAN", "relax_radius_m", "0.002", "3d: the candidate cloud radius (m)"),
    key("PLAN", "lattice_m", "0.001", "3d: the candidate lattice spacing (m)"),
    key("PLAN", "lambda", "0", "thin-plate-spline regularisation"),
    key("PLAN", "obstacle_margin", "0.01", "how far (m) a path keeps clear of the spheres `do ... avoid (x y z r)` names (0 to 0.2)"),
    key("PLAN", "stereo_limit_px", "10", "largest reprojection error (px, at most 100) of a triangulated plan point: two image plans that disagree more are refused (they disagree most far from the features, on the approach)"),
    key("SAFETY", "box", "-0.45 -0.35 -0.15 -0.10 0.10 0.35", "the workspace box in the root frame: x y z low, then x y z high (m, within 2 of the origin); the default is in front of the left arm, and with part right_arm its mirror, y from -0.10 to 0.35"),
    key("SAFETY", "max_step", "0.05", "longest step between waypoints (m, at most 0.2)"),
    key("SAFETY", "max_speed", "0.2", "top Cartesian speed (m/s, 0.001 to 1)"),
    key("SAFETY", "max_tracking_error", "0.05", "while moving, the hand this far (m) from the waypoint due: stop (at most 0.2)"),
    key("SAFETY", "watchdog_ms", "200", "frames or the arm's state silent this long while moving: stop (20 to 1000)"),
    key("ARM", "controller", "", "the Cartesian controller's prefix; empty: /<robot>/cartesianController/<part>"),
    key("ARM", "time", "0.1", "the trajectory time sent with each streamed target (s, 0.1 to 1): the controller trails the plan by 0.56 of it"),
    key("ARM", "orientation", "", "a hand orientation (ax ay az theta) to stream [go] [full]; empty: position only"),
    key("ARM", "done_tolerance", "0.01", "how close (m) the hand must come to the last waypoint for done (0.001 to 0.05)"),
    key("ARM", "done_timeout", "5", "seconds after the last waypoint to reach it, else the move fails (at most 60)"),
];

/// The default `safety.box` with `part right_arm`: the left arm's, y mirrored.
const RIGHT_ARM_BOX: &str = "-0.45 -0.10 -0.15 -0.10 0.35 0.35";

/// Where a value set by a `--key value` pair comes from.
const COMMAND_LINE: &str = "the command line";

/// The configuration as read: every value by `group.key` (top-level keys bare).
#[derive(Clone, Debug, Default)]
pub struct Config {
    values: BTreeMap<String, String>,
    /// Which values were set, and where (the file, or the command line).
    set_by: BTreeMap<String, String>,
    /// The folder relative paths are resolved against.
    pub base: PathBuf,
}

fn full_name(group: &str, name: &str) -> String {
    if group.is_empty() {
        name.to_string()
    } else {
        format!("{}.{name}", group.to_ascii_lowercase())
    }
}

fn known(full: &str) -> bool {
    full.starts_with("markers.") || KEYS.iter().any(|k| full_name(k.group, k.name) == full)
}

impl Config {
    /// The defaults alone.
    pub fn defaults() -> Config {
        let values = KEYS.iter().map(|k| (full_name(k.group, k.name), k.default.to_string())).collect();
        Config { values, set_by: BTreeMap::new(), base: PathBuf::from(".") }
    }

    /// The defaults, under the file `from` (if any), under the command line's `--key value` pairs.
    pub fn load(from: Option<&Path>, overrides: &[String]) -> Result<Config, String> {
        let mut c = Config::defaults();
        if let Some(path) = from {
            let text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
            c.read(&text, &path.display().to_string())?;
            c.base = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf();
        }
        c.apply_args(overrides)?;
        // the default box is in front of the left arm: the right arm's is its mirror
        if c.get("part") == "right_arm" && !c.set_by.contains_key("safety.box") {
            c.values.insert("safety.box".into(), RIGHT_ARM_BOX.into());
            c.set_by.insert("safety.box".into(), "default for part right_arm".into());
        }
        Ok(c)
    }

    /// Reads `key value` lines in `[GROUP]`s.
    pub fn read(&mut self, text: &str, file: &str) -> Result<(), String> {
        let mut group = String::new();
        for (n, line) in text.lines().enumerate() {
            let line = line.split("//").next().unwrap_or("").split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            if let Some(g) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                group = g.trim().to_string();
                continue;
            }
            let (k, v) = line.split_once(char::is_whitespace).unwrap_or((line, ""));
            self.set(&full_name(&group, k), v.trim(), &format!("{file}:{}", n + 1))?;
        }
        Ok(())
    }

    /// `--key value` pairs, as the command line gives them after the daemon's own flags.
    pub fn apply_args(&mut self, args: &[String]) -> Result<(), String> {
        let mut it = args.iter();
        while let Some(flag) = it.next() {
            let k = flag
                .strip_prefix("--")
                .ok_or_else(|| format!("{flag:?}: expected --key value (a value of several words goes in quotes: --arm.orientation \"0 0 1 0\")"))?;
            let v = it.next().ok_or_else(|| format!("--{k}: a value must follow"))?;
            let full = match k.replace("::", ".").split_once('.') {
                Some((g, name)) => full_name(g, name),
                None => k.to_string(),
            };
            self.set(&full, v, COMMAND_LINE)?;
        }
        Ok(())
    }

    fn set(&mut self, full: &str, value: &str, by: &str) -> Result<(), String> {
        if !known(full) {
            let near = KEYS.iter().map(|k| full_name(k.group, k.name)).min_by_key(|k| crate::files::edit_distance(k, full)).unwrap_or_default();
            return Err(format!("{by}: unknown key {full:?} (did you mean {near:?}? `mimic daemon --print-config` lists them all)"));
        }
        if !value.is_ascii() {
            return Err(format!("{by}: {full} {value:?}: values are ASCII"));
        }
        // `""` writes an empty value in a file
        let value = if value == "\"\"" { "" } else { value };
        self.values.insert(full.to_string(), value.to_string());
        self.set_by.insert(full.to_string(), by.to_string());
        Ok(())
    }

    /// The value of `group.key` (top-level keys bare).
    pub fn get(&self, full: &str) -> &str {
        self.values.get(full).map(String::as_str).unwrap_or("")
    }

    pub fn number(&self, full: &str) -> Result<f64, String> {
        let v = self.get(full);
        v.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| format!("{full} {v:?}: not a finite number"))
    }

    pub fn optional_number(&self, full: &str) -> Result<Option<f64>, String> {
        if self.get(full).is_empty() {
            Ok(None)
        } else {
            self.number(full).map(Some)
        }
    }

    pub fn numbers(&self, full: &str) -> Result<Vec<f64>, String> {
        let v = self.get(full);
        v.trim_matches(|c| c == '(' || c == ')')
            .split_whitespace()
            .map(|x| x.parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect::<Option<Vec<f64>>>()
            .ok_or_else(|| format!("{full} {v:?}: expected numbers separated by spaces"))
    }

    pub fn count(&self, full: &str) -> Result<usize, String> {
        let v = self.get(full);
        v.parse::<usize>().map_err(|_| format!("{full} {v:?}: not a whole number"))
    }

    /// A path: one the command line gives as typed (relative to the working
    /// folder, as a shell user means it), one from the file or a default relative
    /// to the configuration file's folder, unless absolute.
    pub fn path(&self, full: &str) -> PathBuf {
        match self.set_by.get(full).map(String::as_str) {
            Some(COMMAND_LINE) => PathBuf::from(self.get(full)),
            _ => self.base.join(self.get(full)),
        }
    }

    /// The `[MARKERS]` entries, in the order of their names.
    pub fn markers(&self) -> Vec<(String, String)> {
        self.values.iter().filter_map(|(k, v)| k.strip_prefix("markers.").map(|n| (n.to_string(), v.clone()))).collect()
    }

    /// The effective configuration as a file that reads back, each value with
    /// where it came from.
    pub fn print(&self) -> String {
        let mut out = String::from("// mimic daemon: the effective configuration\n");
        let mut last = None;
        // the top-level keys first, then each group's
        let (top, grouped): (Vec<_>, Vec<_>) = self.values.iter().partition(|(k, _)| !k.contains('.'));
        for (full, value) in top.into_iter().chain(grouped) {
            let group = full.split_once('.').map(|(g, _)| g.to_ascii_uppercase()).unwrap_or_default();
            if last.as_ref() != Some(&group) {
                if !group.is_empty() {
                    let _ = write!(out, "\n[{group}]\n");
                }
                last = Some(group);
            }
            let name = full.split_once('.').map(|(_, n)| n).unwrap_or(full);
            let from = match self.set_by.get(full) {
                Some(b) if b.starts_with("default") => b.clone(),
                Some(b) => format!("set by {b}"),
                None => "default".into(),
            };
            let value = if value.is_empty() { "\"\"" } else { value };
            let _ = writeln!(out, "{name:<18} {value:<36} // {from}");
        }
        out
    }
}

/// The shipped `conf/mimic.ini`: every key with its default and its meaning.
pub fn documented_file() -> String {
    let mut out = String::from(
        "// mimic daemon configuration: `mimic daemon --from conf/mimic.ini`.\n\
         // Every key is also an override on the command line: --name /mimic, --safety.max_speed 0.1.\n\
         // These are the defaults; `mimic daemon --print-config` prints what is in effect.\n",
    );
    let mut last = None;
    for k in KEYS {
        if last != Some(k.group) {
            if !k.group.is_empty() {
                let _ = write!(out, "\n[{}]\n", k.group);
            }
            last = Some(k.group);
        }
        let value = if k.default.is_empty() { "\"\"" } else { k.default };
        let _ = writeln!(out, "// {}\n{:<18} {value}", k.help, k.name);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_then_the_command_line_override_the_defaults() {
        let mut c = Config::defaults();
        c.read("name /lab // the prefix\n# a comment\n[SAFETY]\nmax_speed 0.1\n[MARKERS]\ncup 40 200 200\n", "test.ini").unwrap();
        c.apply_args(&["--safety.max_speed".into(), "0.05".into(), "--robot".into(), "icubSim".into()]).unwrap();
        assert_eq!(c.get("name"), "/lab");
        assert_eq!(c.number("safety.max_speed").unwrap(), 0.05);
        assert_eq!(c.get("robot"), "icubSim");
        assert!(c.markers().iter().any(|(n, v)| n == "cup" && v == "40 200 200"));
        assert!(c.print().contains("set by the command line"));
        assert!(c.print().contains("// default"));
    }

    #[test]
    fn paths_from_the_file_are_its_folders_and_from_the_command_line_the_working_folders() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("mimic.ini");
        std::fs::write(&file, "eyes calib/icubEyes.ini\n").unwrap();
        let c = Config::load(Some(&file), &["--camera_to_root".into(), "here/cameraToRoot.ini".into()]).unwrap();
        assert_eq!(c.path("eyes"), dir.path().join("calib/icubEyes.ini"));
        assert_eq!(c.path("camera_to_root"), PathBuf::from("here/cameraToRoot.ini"));
        assert_eq!(c.path("templates"), dir.path().join("templates"), "a default is the file's folder's");
    }

    #[test]
    fn unknown_keys_and_bad_values_are_errors_that_name_them() {
        let mut c = Config::defaults();
        let e = c.read("[SAFETY]\nmax_sped 0.1\n", "x.ini").unwrap_err();
        assert!(e.contains("x.ini:2") && e.contains("safety.max_sped") && e.contains("safety.max_speed"), "{e}");
        assert!(c.apply_args(&["--name".into()]).unwrap_err().contains("a value must follow"));
        assert!(c.apply_args(&["name".into(), "x".into()]).is_err());
        assert!(c.apply_args(&["--name".into(), "/mïmic".into()]).unwrap_err().contains("ASCII"));
        c.apply_args(&["--safety.max_speed".into(), "fast".into()]).unwrap();
        assert!(c.number("safety.max_speed").unwrap_err().contains("not a finite number"));
    }

    #[test]
    fn the_shipped_file_is_every_key_with_its_default() {
        let shipped = include_str!("../../conf/mimic.ini");
        assert_eq!(shipped, documented_file(), "conf/mimic.ini is out of date: write it again with `mimic daemon --write-conf conf/mimic.ini`");
        let mut c = Config::defaults();
        c.read(shipped, "conf/mimic.ini").unwrap();
        for k in KEYS {
            assert_eq!(c.get(&full_name(k.group, k.name)), k.default.trim_matches('"'), "{}", k.name);
        }
    }
}
