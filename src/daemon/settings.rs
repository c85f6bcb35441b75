//! The configuration turned into typed settings, checked once at start: a bad
//! value stops the daemon before it opens a port, with the key's name.

use std::net::IpAddr;
use std::path::PathBuf;
use std::time::Duration;

use super::config::Config;
use super::safety::Limits;
use crate::plan::{Num, Params, Units};
use crate::vision::demo::DemoParams;
use crate::vision::segment::SegmentParams;
use crate::vision::ColorClass;

/// See [`Settings::pair_hold_ns`].
pub const PAIR_SLACK: Duration = Duration::from_millis(100);

/// The longest trajectory time a waypoint may be streamed with (s).
pub const MAX_ARM_TIME: f64 = 1.0;
/// The shortest: the iCub's controller clamps shorter ones to 10 of its 10 ms
/// periods, and the waypoints would go out early by a time it does not keep.
pub const MIN_ARM_TIME: f64 = 0.1;
/// The most a watchdog may wait for a silent source (ms), a tracking error may
/// grow (m), and the hand may stop short of the last waypoint for done (m),
/// and the most a move may take to get there (s): past these, none of them guards.
pub const MAX_WATCHDOG_MS: f64 = 1000.0;
/// The shortest watchdog (ms): two of the control loop's 10 ms ticks.
pub const MIN_WATCHDOG_MS: f64 = 20.0;
/// The most two cameras' plans may disagree (px), an obstacle's margin may be (m),
/// and a recording may last (s).
pub const MAX_STEREO_LIMIT_PX: f64 = 100.0;
pub const MAX_OBSTACLE_MARGIN: f64 = 0.2;
pub const MAX_RECORD_S: f64 = 600.0;
pub const MAX_TRACKING_ERROR: f64 = 0.2;
pub const MAX_DONE_TOLERANCE: f64 = 0.05;
pub const MAX_DONE_TIMEOUT: f64 = 60.0;

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Transport {
    /// `spin`: each camera thread spins on its queue instead of sleeping on the event;
    /// `lag`: how old a queued frame may be and still be tracked in turn.
    Iceoryx2 {
        left: String,
        right: String,
        spin: bool,
        lag: Duration,
    },
    Yarp {
        left: Option<String>,
        right: Option<String>,
    },
    /// No cameras: `<name>/tracks:i` takes each camera's track as a `tracks:o` carried it.
    Tracks,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Space {
    /// Two image-space plans, triangulated index by index (the paper).
    Image,
    /// The triangulated template warped in the root frame.
    ThreeD,
}

#[derive(Clone, Debug)]
pub struct Settings {
    pub name: String,
    pub name_server: Option<String>,
    pub ip: IpAddr,
    pub allow: Vec<IpAddr>,
    pub templates: PathBuf,
    pub plans: Option<PathBuf>,
    pub eyes: PathBuf,
    pub camera_to_root: PathBuf,
    pub transport: Transport,
    pub pair_tolerance_ns: u64,
    /// The camera threads' nice value (0: left as it is).
    pub camera_nice: i32,
    /// The camera threads' SCHED_FIFO priority (0: not realtime).
    pub camera_realtime: i32,
    /// The colour classes, the hand's first.
    pub classes: Vec<ColorClass>,
    /// The board's corner classes (indices into `classes`), when there is a board.
    pub board: Option<[usize; 4]>,
    pub demo: DemoParams,
    pub max_record_s: f64,
    pub space: Space,
    /// The candidate clouds in images (px) and in 3-D (m): radius and lattice.
    pub image_cloud: (f64, f64),
    pub metric_cloud: (f64, f64),
    pub lambda: f64,
    pub stereo_limit_px: f64,
    /// How far a path keeps clear of a `do ... avoid` sphere (m).
    pub obstacle_margin: f64,
    pub limits: Limits,
    pub watchdog_s: f64,
    pub controller: String,
    pub arm_time: f64,
    pub orientation: Option<[f64; 4]>,
    pub done_tolerance: f64,
    pub done_timeout_s: f64,
    /// How far the hand may be from the waypoint due while moving (m).
    pub max_tracking_error: f64,
}

impl Settings {
    pub fn from_config(c: &Config) -> Result<Settings, String> {
        let name = c.get("name").to_string();
        if !port_prefix(&name) {
            return Err(format!("name {name:?}: a port prefix starts with /, does not end with one, and has no spaces"));
        }
        let ip: IpAddr = c.get("ip").parse().map_err(|_| format!("ip {:?}: not an IP address", c.get("ip")))?;
        let allow = c.get("allow").split_whitespace().map(|h| h.parse().map_err(|_| format!("allow: {h:?} is not an IP address"))).collect::<Result<_, _>>()?;
        let transport = match c.get("cameras.transport") {
            "iceoryx2" => {
                let spin = match c.get("cameras.busy_wait") {
                    "yes" => true,
                    "no" => false,
                    other => return Err(format!("cameras.busy_wait {other:?}: yes or no")),
                };
                let lag = c.number("cameras.max_lag_ms")?;
                if !(0.0..=1000.0).contains(&lag) {
                    return Err(format!("cameras.max_lag_ms {lag}: 0 (always the newest frame) to 1000"));
                }
                let lag = Duration::from_secs_f64(lag / 1000.0);
                Transport::Iceoryx2 { left: c.get("cameras.left").into(), right: c.get("cameras.right").into(), spin, lag }
            }
            "yarp" => {
                let source = |k: &str| Some(c.get(k).to_string()).filter(|s| !s.is_empty());
                Transport::Yarp { left: source("cameras.yarp_left"), right: source("cameras.yarp_right") }
            }
            "tracks" => Transport::Tracks,
            other => return Err(format!("cameras.transport {other:?}: iceoryx2, yarp or tracks")),
        };
        let (classes, board) = classes(c)?;
        let segment = SegmentParams {
            start_speed: c.number("learn.start_speed")?,
            stop_speed: c.number("learn.stop_speed")?,
            start_frames: c.count("learn.start_frames")?.max(1),
            stop_frames: c.count("learn.stop_frames")?.max(1),
            max_dropout: c.count("learn.max_gap")?,
            jump_speed: c.number("learn.jump_speed")?,
        };
        let demo = DemoParams { segment, max_gap: c.count("learn.max_gap")?, smoothing: c.number("learn.smoothing")?, ..DemoParams::default() };
        let space = match c.get("plan.space") {
            "image" => Space::Image,
            "3d" => Space::ThreeD,
            other => return Err(format!("plan.space {other:?}: image or 3d")),
        };
        let b = c.numbers("safety.box")?;
        if b.len() != 6 {
            return Err(format!("safety.box: {} numbers, expected 6 (x y z low, x y z high)", b.len()));
        }
        let limits =
            Limits { lo: [b[0], b[1], b[2]], hi: [b[3], b[4], b[5]], max_step: c.number("safety.max_step")?, max_speed: c.number("safety.max_speed")? };
        let orientation = match c.numbers("arm.orientation")?.as_slice() {
            [] => None,
            [a, b, c, t] => Some([*a, *b, *c, *t]),
            other => return Err(format!("arm.orientation: {} numbers, expected ax ay az theta", other.len())),
        };
        let part = c.get("part");
        if !["left_arm", "right_arm"].contains(&part) {
            return Err(format!("part {part:?}: left_arm or right_arm, the arms with a Cartesian controller"));
        }
        let robot = c.get("robot");
        if robot.is_empty() || robot.contains(|ch: char| ch == '/' || ch.is_whitespace()) {
            return Err(format!("robot {robot:?}: a plain name (icub, icubSim), without / or spaces"));
        }
        let controller = match c.get("arm.controller") {
            "" => format!("/{}/cartesianController/{}", c.get("robot"), c.get("part")),
            named if port_prefix(named) => named.to_string(),
            named => return Err(format!("arm.controller {named:?}: the controller's port prefix, as /icub/cartesianController/left_arm")),
        };
        let s = Settings {
            name,
            name_server: Some(c.get("name_server").to_string()).filter(|s| !s.is_empty()),
            ip,
            allow,
            templates: c.path("templates"),
            plans: Some(c.get("plans")).filter(|p| !p.is_empty()).map(|_| c.path("plans")),
            eyes: c.path("eyes"),
            camera_to_root: c.path("camera_to_root"),
            transport,
            pair_tolerance_ns: match c.number("cameras.pair_tolerance_ms")? {
                ms if (0.0..=1000.0).contains(&ms) => (ms * 1e6) as u64,
                ms => return Err(format!("cameras.pair_tolerance_ms {ms}: 0 to 1000")),
            },
            camera_nice: whole(c, "cameras.nice", -20..=19)?,
            camera_realtime: whole(c, "cameras.realtime", 0..=99)?,
            classes,
            board,
            demo,
            max_record_s: c.number("learn.max_seconds")?,
            space,
            image_cloud: (c.number("plan.relax_radius_px")?, c.number("plan.lattice_px")?),
            metric_cloud: (c.number("plan.relax_radius_m")?, c.number("plan.lattice_m")?),
            lambda: c.number("plan.lambda")?,
            stereo_limit_px: c.number("plan.stereo_limit_px")?,
            obstacle_margin: c.number("plan.obstacle_margin")?,
            limits,
            watchdog_s: c.number("safety.watchdog_ms")? / 1000.0,
            controller,
            arm_time: c.number("arm.time")?,
            orientation,
            done_tolerance: c.number("arm.done_tolerance")?,
            done_timeout_s: c.number("arm.done_timeout")?,
            max_tracking_error: c.number("safety.max_tracking_error")?,
        };
        s.check()?;
        Ok(s)
    }

    /// What every setting must keep, read from the file or changed by `set`.
    pub fn check(&self) -> Result<(), String> {
        // the watchdog in the unit it is set in, without the division's rounding
        let watchdog_ms = (self.watchdog_s * 1e3 * 1e6).round() / 1e6;
        let positive = [
            ("safety.watchdog_ms", watchdog_ms),
            ("arm.time", self.arm_time),
            ("arm.done_tolerance", self.done_tolerance),
            ("arm.done_timeout", self.done_timeout_s),
            ("learn.max_seconds", self.max_record_s),
            ("plan.stereo_limit_px", self.stereo_limit_px),
            ("safety.max_tracking_error", self.max_tracking_error),
        ];
        if let Some((k, v)) = positive.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
            return Err(format!("{k} {}: must be positive", Num(*v, None)));
        }
        if !(MIN_ARM_TIME..=MAX_ARM_TIME).contains(&self.arm_time) {
            return Err(format!(
                "arm.time {}: {MIN_ARM_TIME} to {MAX_ARM_TIME} s; the controller keeps at least {MIN_ARM_TIME} s, and the arm smooths the path over it",
                self.arm_time
            ));
        }
        let at_most = [
            ("safety.watchdog_ms", watchdog_ms, MAX_WATCHDOG_MS),
            ("plan.stereo_limit_px", self.stereo_limit_px, MAX_STEREO_LIMIT_PX),
            ("plan.obstacle_margin", self.obstacle_margin, MAX_OBSTACLE_MARGIN),
            ("learn.max_seconds", self.max_record_s, MAX_RECORD_S),
            ("safety.max_tracking_error", self.max_tracking_error, MAX_TRACKING_ERROR),
            ("arm.done_tolerance", self.done_tolerance, MAX_DONE_TOLERANCE),
            ("arm.done_timeout", self.done_timeout_s, MAX_DONE_TIMEOUT),
        ];
        if let Some((k, v, max)) = at_most.iter().find(|(_, v, max)| v > max) {
            return Err(format!("{k} {}: at most {max}, or it no longer guards anything", Num(*v, None)));
        }
        if watchdog_ms < MIN_WATCHDOG_MS {
            return Err(format!("safety.watchdog_ms {watchdog_ms}: at least {MIN_WATCHDOG_MS}, two of the control loop's ticks"));
        }
        if self.obstacle_margin < 0.0 {
            return Err(format!("plan.obstacle_margin {}: 0 or more", self.obstacle_margin));
        }
        if self.demo.smoothing < 0.0 {
            return Err(format!("learn.smoothing {}: 0 or more", self.demo.smoothing));
        }
        if self.done_tolerance < super::arm::IN_TARGET_TOL {
            return Err(format!(
                "arm.done_tolerance {}: at least {} m, the in-target tolerance the controller is given: it stops the arm that close",
                self.done_tolerance,
                super::arm::IN_TARGET_TOL
            ));
        }
        if let Some(o) = self.orientation {
            let axis = (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
            if !(o.iter().all(|v| v.is_finite()) && axis > 1e-9) {
                return Err(format!("arm.orientation {o:?}: an axis ax ay az that is not zero, and an angle theta, all finite"));
            }
        }
        self.limits.validate().map_err(|e| format!("[SAFETY]: {e}"))?;
        self.params(Units::Px).validate().map_err(|e| format!("[PLAN] px: {e}"))?;
        self.params(Units::M).validate().map_err(|e| format!("[PLAN] m: {e}"))?;
        // a lattice too fine for its radius would fail every do
        crate::plan::cloud_fits::<2>(self.image_cloud.0, self.image_cloud.1).map_err(|e| format!("[PLAN] px: {e}"))?;
        crate::plan::cloud_fits::<3>(self.metric_cloud.0, self.metric_cloud.1).map_err(|e| format!("[PLAN] m: {e}"))
    }

    /// How long the stereo pairer holds a camera's tracks for their partners
    /// (capture time behind the camera's newest): as long as the lag a queued
    /// frame may have and still be tracked, plus the pair tolerance, plus
    /// [`PAIR_SLACK`] for a camera thread held up between taking a frame and
    /// handing on its track.
    pub fn pair_hold_ns(&self) -> u64 {
        let lag = match &self.transport {
            Transport::Iceoryx2 { lag, .. } => *lag,
            _ => Duration::ZERO,
        };
        (lag + PAIR_SLACK).as_nanos() as u64 + self.pair_tolerance_ns
    }

    /// A warning for each two markers whose colours overlap within
    /// `tracking.tolerance`: a pixel both admit counts as the first (the hand, then the
    /// other `[MARKERS]` by name), and while the second is out of view its search
    /// cannot test its own colour alone, so each frame is searched whole for every marker.
    pub fn overlapping_markers(&self) -> Vec<String> {
        let mut out = Vec::new();
        for (j, b) in self.classes.iter().enumerate() {
            for a in &self.classes[..j] {
                if let Some((lo, hi)) = a.shared(b) {
                    out.push(format!(
                        "markers.{} and markers.{} overlap within tracking.tolerance: a pixel of R {}-{} G {}-{} B {}-{} counts as {}, and while {} is out of view every frame is searched whole for every marker; move the colours apart or lower tracking.tolerance",
                        a.name, b.name, lo[0], hi[0], lo[1], hi[1], lo[2], hi[2], a.name, b.name
                    ));
                }
            }
        }
        out
    }

    /// The planner's settings for paths in `units` (pixels, or metres in 3-D).
    pub fn params(&self, units: Units) -> Params {
        let (relax_radius, lattice) = match units {
            Units::Px => self.image_cloud,
            Units::M => self.metric_cloud,
            Units::Mm => (self.metric_cloud.0 * 1000.0, self.metric_cloud.1 * 1000.0),
        };
        Params { relax_radius, lattice, lambda: self.lambda, waypoint_tolerance: None }
    }
}

/// Key `key` as a whole number within `range`.
fn whole(c: &Config, key: &str, range: std::ops::RangeInclusive<i32>) -> Result<i32, String> {
    match c.get(key).parse::<i32>() {
        Ok(n) if range.contains(&n) => Ok(n),
        _ => Err(format!("{key} {:?}: a whole number from {} to {}", c.get(key), range.start(), range.end())),
    }
}

/// The colour classes, the hand's first, and the board's corners among them.
fn classes(c: &Config) -> Result<(Vec<ColorClass>, Option<[usize; 4]>), String> {
    let tol = match c.number("tracking.tolerance")? {
        t if (0.0..=255.0).contains(&t) => t as u8,
        t => return Err(format!("tracking.tolerance {t}: 0 to 255, per channel")),
    };
    let min_area = match c.count("tracking.min_area")? {
        0 => return Err("tracking.min_area 0: at least 1 pixel".into()),
        n => n as u32,
    };
    let hand = c.get("tracking.hand");
    let mut classes = Vec::new();
    for (name, value) in c.markers() {
        let rgb = c.numbers(&format!("markers.{name}"))?;
        if rgb.len() != 3 || rgb.iter().any(|v| !(0.0..=255.0).contains(v)) {
            return Err(format!("markers.{name} {value:?}: expected R G B, each 0 to 255"));
        }
        let rgb = [rgb[0] as u8, rgb[1] as u8, rgb[2] as u8];
        let class = ColorClass { name: name.clone(), min: rgb.map(|v| v.saturating_sub(tol)), max: rgb.map(|v| v.saturating_add(tol)), min_area };
        if name == hand {
            classes.insert(0, class);
        } else {
            classes.push(class);
        }
    }
    if classes.first().map(|k| k.name.as_str()) != Some(hand) {
        return Err(format!("tracking.hand {hand:?}: no such marker in [MARKERS]"));
    }
    let corners: Vec<&str> = c.get("board.corners").split_whitespace().collect();
    let board = match corners.len() {
        0 => None,
        4 => {
            let mut idx = [0; 4];
            for (i, n) in corners.iter().enumerate() {
                idx[i] = classes.iter().position(|k| k.name == *n).ok_or_else(|| format!("board.corners: {n:?} is not a marker in [MARKERS]"))?;
                if idx[i] == 0 {
                    return Err(format!("board.corners: {n:?} is the hand"));
                }
            }
            Some(idx)
        }
        n => return Err(format!("board.corners: {n} names, a board has 4 corners")),
    };
    Ok((classes, board))
}

/// A port prefix: starts with /, does not end with one, no empty part, no spaces.
fn port_prefix(name: &str) -> bool {
    name.starts_with('/') && !name.ends_with('/') && !name.contains("//") && !name.contains(|c: char| c.is_whitespace() || c.is_control())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_make_settings_and_bad_ones_name_their_key() {
        let s = Settings::from_config(&Config::defaults()).unwrap();
        assert_eq!(s.classes[0].name, "hand");
        assert_eq!(s.classes.len(), 5);
        assert!(s.board.is_some());
        assert_eq!(s.controller, "/icub/cartesianController/left_arm");
        assert_eq!(s.ip, IpAddr::from([127, 0, 0, 1]));
        assert!(matches!(s.transport, Transport::Iceoryx2 { lag, .. } if lag == Duration::from_millis(20)));
        assert_eq!((s.camera_nice, s.camera_realtime), (0, 0), "the camera threads left as they are");
        for (k, v, says) in [
            ("--safety.box", "0 0 0 1 1", "safety.box"),
            ("--safety.box", "0 0 0 -1 1 1", "empty"),
            ("--tracking.hand", "pen", "tracking.hand"),
            ("--board.corners", "red green blue", "4 corners"),
            ("--board.corners", "red green blue cup", "cup"),
            ("--plan.space", "4d", "plan.space"),
            ("--ip", "localhost", "ip"),
            ("--name", "mimic", "port prefix"),
            ("--name", "/mimic/", "port prefix"),
            ("--name", "/", "port prefix"),
            ("--name", "/a//b", "port prefix"),
            ("--markers.red", "300 0 0", "markers.red"),
            ("--arm.time", "0", "arm.time"),
            ("--arm.time", "1.5", "0.1 to 1 s"),
            ("--arm.time", "0.01", "0.1 to 1 s"),
            ("--safety.watchdog_ms", "1e8", "at most 1000"),
            ("--safety.max_tracking_error", "100", "at most 0.2"),
            ("--safety.box", "-100 -100 -100 100 100 100", "past 2 m"),
            ("--part", "torso", "left_arm or right_arm"),
            ("--robot", "ic ub", "a plain name"),
            ("--robot", "/icub", "a plain name"),
            ("--arm.controller", "icub/cartesianController/left_arm", "arm.controller"),
            ("--arm.controller", "/icub/cartesian Controller", "the controller's port prefix"),
            ("--arm.controller", "/icub/cartesianController/", "the controller's port prefix"),
            ("--arm.done_tolerance", "0.0001", "at least 0.001"),
            ("--arm.done_tolerance", "1", "at most 0.05"),
            ("--arm.done_timeout", "1e6", "at most 60"),
            ("--safety.watchdog_ms", "-5", "safety.watchdog_ms -5:"),
            ("--safety.watchdog_ms", "1001", "safety.watchdog_ms 1001:"),
            ("--safety.watchdog_ms", "0.001", "at least 20"),
            ("--safety.max_speed", "0", "max_speed 0: 0.001 to 1"),
            ("--safety.max_speed", "1e-9", "0.001 to 1 m/s"),
            ("--plan.stereo_limit_px", "1e12", "at most 100"),
            ("--plan.obstacle_margin", "-1", "0 or more"),
            ("--plan.obstacle_margin", "100", "at most 0.2"),
            ("--learn.max_seconds", "1e12", "at most 600"),
            ("--learn.smoothing", "-1", "0 or more"),
            ("--tracking.tolerance", "999", "0 to 255"),
            ("--tracking.min_area", "0", "at least 1"),
            ("--safety.max_tracking_error", "0", "safety.max_tracking_error"),
            ("--arm.done_timeout", "-5", "arm.done_timeout"),
            ("--arm.orientation", "0 0 0 1.5", "arm.orientation"),
            ("--arm.orientation", "0 0 1 nan", "arm.orientation"),
            ("--plan.stereo_limit_px", "-1", "plan.stereo_limit_px"),
            ("--safety.max_speed", "1e300", "max_speed"),
            ("--safety.max_step", "1e300", "max_step"),
            ("--cameras.pair_tolerance_ms", "1e300", "cameras.pair_tolerance_ms"),
            ("--cameras.pair_tolerance_ms", "-1", "cameras.pair_tolerance_ms"),
            ("--cameras.max_lag_ms", "-1", "cameras.max_lag_ms"),
            ("--cameras.max_lag_ms", "nan", "cameras.max_lag_ms"),
            ("--cameras.max_lag_ms", "1e9", "cameras.max_lag_ms"),
            ("--cameras.nice", "-21", "-20 to 19"),
            ("--cameras.nice", "20", "-20 to 19"),
            ("--cameras.nice", "1.5", "cameras.nice"),
            ("--cameras.nice", "five", "cameras.nice"),
            ("--cameras.realtime", "-1", "0 to 99"),
            ("--cameras.realtime", "100", "0 to 99"),
            ("--cameras.realtime", "ten", "cameras.realtime"),
        ] {
            let mut c = Config::defaults();
            c.apply_args(&[k.to_string(), v.to_string()]).unwrap();
            let e = Settings::from_config(&c).unwrap_err();
            assert!(e.contains(says), "{k} {v}: {e}");
        }
    }

    #[test]
    fn the_right_arm_gets_the_mirror_of_the_left_arms_box_unless_one_is_set() {
        let with = |args: &[&str]| {
            let c = Config::load(None, &args.iter().map(|a| a.to_string()).collect::<Vec<_>>()).unwrap();
            let said = if args.len() == 2 { "// default for part right_arm" } else { "//" };
            assert!(c.print().lines().any(|l| l.starts_with("box") && l.contains(said)), "{}", c.print());
            Settings::from_config(&c).unwrap().limits
        };
        let left = with(&[]);
        assert_eq!((left.lo, left.hi), ([-0.45, -0.35, -0.15], [-0.10, 0.10, 0.35]));
        let right = with(&["--part", "right_arm"]);
        assert_eq!((right.lo, right.hi), ([-0.45, -0.10, -0.15], [-0.10, 0.35, 0.35]));
        let set = with(&["--part", "right_arm", "--safety.box", "-0.4 -0.3 -0.1 -0.2 0.1 0.3"]);
        assert_eq!((set.lo, set.hi), ([-0.4, -0.3, -0.1], [-0.2, 0.1, 0.3]), "a box set is used as set");
    }

    #[test]
    fn markers_whose_colours_overlap_are_named_with_the_colours_they_share() {
        assert_eq!(Settings::from_config(&Config::defaults()).unwrap().overlapping_markers(), Vec::<String>::new(), "the default colours are apart");
        let mut c = Config::defaults();
        // red is 220 40 40: within 35 of it, orange shares R 185-255, G 45-75, B 5-75
        c.apply_args(&["--markers.orange".into(), "220 80 40".into()]).unwrap();
        let warnings = Settings::from_config(&c).unwrap().overlapping_markers();
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        // markers after the hand go by name: orange before red
        assert!(warnings[0].starts_with("markers.orange and markers.red overlap"), "{}", warnings[0]);
        assert!(warnings[0].contains("R 185-255 G 45-75 B 5-75 counts as orange, and while red is out of view"), "{}", warnings[0]);
        // 71 apart on one channel is more than twice the tolerance
        c.apply_args(&["--markers.orange".into(), "220 111 40".into()]).unwrap();
        assert_eq!(Settings::from_config(&c).unwrap().overlapping_markers(), Vec::<String>::new());
    }

    #[test]
    fn a_track_waits_for_its_partner_as_long_as_the_partner_may_still_come() {
        let ms = 1_000_000;
        let s = Settings::from_config(&Config::defaults()).unwrap();
        assert_eq!(s.pair_hold_ns(), (20 + 100 + 5) * ms, "max_lag_ms + slack + pair_tolerance_ms");
        let mut c = Config::defaults();
        c.apply_args(&["--cameras.max_lag_ms".into(), "0".into(), "--cameras.pair_tolerance_ms".into(), "2".into()]).unwrap();
        assert_eq!(Settings::from_config(&c).unwrap().pair_hold_ns(), 102 * ms);
    }
}
