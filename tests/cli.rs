//! `mimic plan` and `mimic score` as a user runs them: files in, JSON out, and
//! one line on stderr that names the file, field and index when an input is wrong.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const TEMPLATE: &str = r#"{"version":1,"name":"reach","dim":2,
  "path":[[0,0],[1,0.5],[2,1],[3,1.5],[4,2],[5,2.5],[6,3],[7,3.5],[8,4],[9,4.5],[10,5]],
  "features":[{"name":"cup","pos":[10,5]},{"name":"box","pos":[0,8]},{"name":"pen","pos":[6,-2]}]}"#;
const TASK: &str = r#"{"version":1,"dim":2,"start":[1,1],
  "features":[{"name":"cup","pos":[12,9]},{"name":"box","pos":[1,10]},{"name":"pen","pos":[8,0]}],
  "waypoints":[[6,7]],"params":{"relax_radius":1.0,"lattice":0.5}}"#;

struct Dir(tempfile::TempDir);

impl Dir {
    fn new() -> Self {
        Dir(tempfile::tempdir().expect("temp dir"))
    }
    fn file(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.path().join(name);
        std::fs::write(&p, text).expect("write");
        p
    }
    fn path(&self, name: &str) -> PathBuf {
        self.0.path().join(name)
    }
}

fn mimic(args: &[&Path]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mimic")).args(args).output().expect("run mimic")
}

fn arg(s: &str) -> PathBuf {
    PathBuf::from(s)
}

fn plan(dir: &Dir, template: &str, task: &str) -> Output {
    let t = dir.file("t.json", template);
    let k = dir.file("k.json", task);
    mimic(&[&arg("plan"), &arg("--template"), &t, &arg("--task"), &k])
}

/// Fails unless the command failed with exactly one stderr line containing every `needle`.
fn assert_one_line_error(out: &Output, needles: &[&str]) {
    assert!(!out.status.success(), "expected failure, got {out:?}");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "stderr: {err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err:?}");
    }
    assert!(out.stdout.is_empty());
}

#[test]
fn plan_writes_json_and_csv_and_score_reads_them_back() {
    let dir = Dir::new();
    let t = dir.file("t.json", TEMPLATE);
    let k = dir.file("k.json", TASK);
    let (o, c) = (dir.path("plan.json"), dir.path("plan.csv"));
    let out = mimic(&[&arg("plan"), &arg("--template"), &t, &arg("--task"), &k, &arg("-o"), &o, &arg("--csv"), &c]);
    assert!(out.status.success(), "{out:?}");
    assert!(out.stdout.is_empty());
    let summary = String::from_utf8_lossy(&out.stderr);
    assert!(summary.contains("11 points") && summary.contains("tps"), "{summary}");

    let plan: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&o).unwrap()).unwrap();
    assert_eq!(plan["version"], 1);
    assert_eq!(plan["warp"]["kind"], "tps");
    assert_eq!(plan["warp"]["control_points"].as_u64().unwrap(), 4 + plan["adjustments"].as_u64().unwrap());
    let path = plan["path"].as_array().unwrap();
    assert_eq!(path.len(), 11);
    assert_eq!(path[0], serde_json::json!([1.0, 1.0]));
    let csv = std::fs::read_to_string(&c).unwrap();
    assert!(csv.starts_with("x,y\n1.0,1.0\n"), "{csv}");
    assert_eq!(csv.lines().count(), 12);

    let score = mimic(&[&arg("score"), &o, &c]);
    assert!(score.status.success(), "{score:?}");
    let s: serde_json::Value = serde_json::from_slice(&score.stdout).unwrap();
    assert_eq!(s["msd"], 0.0);
    assert_eq!(s["r"], 1.0);
    assert_eq!(s["n"], 11);
}

#[test]
fn plan_is_deterministic_byte_for_byte() {
    let dir = Dir::new();
    let a = plan(&dir, TEMPLATE, TASK);
    let b = plan(&dir, TEMPLATE, TASK);
    assert!(a.status.success());
    assert_eq!(a.stdout, b.stdout);
}

#[test]
fn score_compares_paths_of_different_lengths() {
    let dir = Dir::new();
    let a = dir.file("a.csv", "x,y\n0,0\n1,1\n2,2\n3,3\n");
    let b = dir.file("b.csv", "0,1\n3,4\n");
    let out = mimic(&[&arg("score"), &a, &b]);
    assert!(out.status.success(), "{out:?}");
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((s["msd"].as_f64().unwrap() - 1.0).abs() < 1e-12);
    assert!((s["r"].as_f64().unwrap() - 1.0).abs() < 1e-12);
    assert_eq!(s["n"], 4);
}

#[test]
fn bad_templates_name_the_file_field_and_index() {
    let dir = Dir::new();
    let cases: &[(&str, &[&str])] = &[
        (r#"{"version":1,"name":"x","dim":2,"path":[]}"#, &["t.json", "path", "empty"]),
        (r#"{"version":1,"name":"x","dim":4,"path":[[0,0]]}"#, &["t.json", "dim", "4"]),
        (r#"{"version":1,"name":"x","dim":2,"path":[[0,0],[1,2,3]]}"#, &["t.json", "path[1]", "expected 2 coordinates"]),
        (r#"{"version":2,"name":"x","dim":2,"path":[[0,0]]}"#, &["t.json", "version", "unknown version 2"]),
        (r#"{"name":"x","dim":2,"path":[[0,0]]}"#, &["t.json", "version", "missing"]),
        (r#"{"version":1,"dim":2,"path":[[0,0]]}"#, &["t.json", "name"]),
        (r#"{"version":1,"name":"x","dim":2,"path":[[0,"a"]]}"#, &["t.json", "path[0][1]"]),
        (r#"{"version":1,"name":"x","dim":2,"path":[[0,0]],"features":[{"name":"a","pos":[1]}]}"#, &["t.json", "features[0].pos"]),
        (
            r#"{"version":1,"name":"x","dim":2,"path":[[0,0]],"features":[{"name":"a","pos":[1,1]},{"name":"a","pos":[2,2]}]}"#,
            &["t.json", "features[1].name", "duplicate"],
        ),
        (r#"{"version":1,"name":"x","dim":2,"path":[[0,NaN]]}"#, &["t.json", "not valid JSON"]),
        (r#"{"version":1,"name":"x","dim":2,"path":[[0,1e999]]}"#, &["t.json", "not valid JSON"]),
        (r#"{"version":1,"name":"x","dim":2,"path":[[0,0]],"extra":1}"#, &["t.json", "extra"]),
        (r#"{"version":1,"name":"x","dim":2,"path":[[0,0],[1,1]],"dt":1e308}"#, &["t.json", "dt", "within 86400 s, got 1e308"]),
        (r#"{"version":1,"name":"x","dim":2,"path":[[0,0],[1,1]],"t":[5,6]}"#, &["t.json", "t[0]", "which is at 0"]),
        (r#"{"version":1,"name":"x","dim":2,"path":[[0,0],[1,1]],"t":[0,1e300]}"#, &["t.json", "t[1]", "past a day"]),
        ("", &["t.json", "not valid JSON"]),
        ("[1,2]", &["t.json", "object"]),
    ];
    for (template, needles) in cases {
        let out = plan(&dir, template, TASK);
        assert_one_line_error(&out, needles);
    }
}

#[test]
fn bad_tasks_name_the_file_field_and_index() {
    let dir = Dir::new();
    let cases: &[(&str, &[&str])] = &[
        (r#"{"version":1,"dim":2,"start":[0,0],"params":{"lattice":0}}"#, &["k.json", "params.lattice", "positive"]),
        (r#"{"version":1,"dim":2,"start":[0,0],"params":{"relax_radius":-2}}"#, &["k.json", "params.relax_radius", "positive"]),
        (r#"{"version":1,"dim":2,"start":[0,0],"params":{"waypoint_tolerance":-1}}"#, &["k.json", "params.waypoint_tolerance"]),
        (r#"{"version":1,"dim":2,"start":[0,0],"params":{"radius":2}}"#, &["k.json", "params", "radius"]),
        (r#"{"version":1,"dim":2}"#, &["k.json", "start", "missing"]),
        (r#"{"version":1,"dim":3,"start":[0,0,0]}"#, &["t.json", "dim", "k.json"]),
        (r#"{"version":1,"dim":2,"start":[0,0],"waypoints":[[1,1],[2]]}"#, &["k.json", "waypoints[1]"]),
        (
            r#"{"version":1,"dim":2,"start":[0,0],"features":[{"name":"cup","pos":[1,1]},{"name":"mug","pos":[1,1]}]}"#,
            &["k.json", "features[1].name", "\"mug\"", "matches none"],
        ),
        (
            r#"{"version":1,"dim":2,"start":[0,0],"waypoints":[[100,100],[-100,50],[70,-90],[0,300],[9,9],[200,0],[1,-300],[50,50],[60,60],[70,70],[80,80],[90,90]]}"#,
            &["k.json", "waypoint"],
        ),
    ];
    for (task, needles) in cases {
        let out = plan(&dir, TEMPLATE, task);
        assert_one_line_error(&out, needles);
    }
    // lists past their limits, and a name past its length, refused before planning
    let many = |n: usize, item: &str| vec![item; n].join(",");
    let features = (0..501).map(|i| format!(r#"{{"name":"f{i}","pos":[{i},1]}}"#)).collect::<Vec<_>>().join(",");
    let long_name = "n".repeat(300);
    let limits: Vec<(String, Vec<&str>)> = vec![
        (format!(r#"{{"version":1,"dim":2,"start":[0,0],"waypoints":[{}]}}"#, many(501, "[1,1]")), vec!["k.json", "waypoints", "501 given; at most 500"]),
        (
            format!(r#"{{"version":1,"dim":2,"start":[0,0],"obstacles":[{}]}}"#, many(257, r#"{"center":[50,50],"radius":1}"#)),
            vec!["k.json", "obstacles", "257 given; at most 256"],
        ),
        (format!(r#"{{"version":1,"dim":2,"start":[0,0],"features":[{features}]}}"#), vec!["k.json", "features", "501 given; at most 500"]),
        (
            format!(r#"{{"version":1,"dim":2,"start":[0,0],"features":[{{"name":"{long_name}","pos":[1,1]}}]}}"#),
            vec!["k.json", "features[0].name", "300 bytes; at most 256"],
        ),
    ];
    for (task, needles) in &limits {
        assert_one_line_error(&plan(&dir, TEMPLATE, task), needles);
    }
    // a field of 100 kB quoted in an error is cut, not echoed whole
    let wide = dir.file("wide.csv", &format!("{},y\n0,0\n", "w".repeat(100_000)));
    let out = mimic(&[&arg("score"), &wide, &wide]);
    assert_one_line_error(&out, &["wide.csv", "bytes in all"]);
    assert!(out.stderr.len() < 1000, "{} bytes of error", out.stderr.len());
}

#[test]
fn bad_score_inputs_are_one_line_errors() {
    let dir = Dir::new();
    let good = dir.file("good.csv", "0,0\n1,1\n");
    let cases: &[(&str, &str, &[&str])] = &[
        ("nan.csv", "0,0\n1,nan\n", &["nan.csv", "row 2", "finite"]),
        ("ragged.csv", "0,0\n1,1,1\n", &["ragged.csv", "row 2: 3 coordinates where row 1 has 2"]),
        ("twice.json", "{\"version\": 1, \"path\": [[0, 0]], \"path\": [[1, 1]]}", &["twice.json", "the key \"path\" is given twice"]),
        ("furlongs.json", "{\"version\": 1, \"units\": \"furlongs\", \"path\": [[0, 0]]}", &["furlongs.json", "units", "not px, m or mm"]),
        ("word.csv", "x,y\n0,0\n1,oops\n", &["word.csv", "row 3"]),
        ("empty.csv", "", &["empty.csv", "empty"]),
        ("three.csv", "0,0,0\n1,1,1\n", &["three.csv", "has 3-D points"]),
        ("bad.json", "{\"version\":1}", &["bad.json", "path"]),
    ];
    for (name, text, needles) in cases {
        let f = dir.file(name, text);
        let out = mimic(&[&arg("score"), &good, &f]);
        assert_one_line_error(&out, needles);
    }
    let out = mimic(&[&arg("score"), &good, &dir.path("missing.csv")]);
    assert_one_line_error(&out, &["missing.csv", "cannot read"]);
    // a byte-order mark before the JSON, as some editors write it, is no error
    let bom = dir.file("bom.json", "\u{feff}{\"version\":1,\"path\":[[0,0],[1,1]]}");
    let out = mimic(&[&arg("score"), &good, &bom]);
    assert!(out.status.success(), "{out:?}");
}

#[test]
fn several_templates_choose_the_one_with_most_matched_features() {
    let dir = Dir::new();
    let t1 = dir.file("t1.json", TEMPLATE);
    let fewer = TEMPLATE.replace(r#",{"name":"pen","pos":[6,-2]}"#, "").replace("\"reach\"", "\"reach-2\"");
    let t2 = dir.file("t2.json", &fewer);
    let k = dir.file("k.json", TASK);
    for order in [[&t2, &t1], [&t1, &t2]] {
        let out = mimic(&[&arg("plan"), &arg("--template"), order[0], &arg("--template"), order[1], &arg("--task"), &k]);
        assert!(out.status.success(), "{out:?}");
        let plan: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(plan["template"], "reach");
    }
}

#[test]
fn help_explains_the_commands() {
    let out = Command::new(env!("CARGO_BIN_EXE_mimic")).args(["plan", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(help.contains("--template") && help.contains("--task") && help.contains("matched"), "{help}");
    let out = Command::new(env!("CARGO_BIN_EXE_mimic")).args(["score", "--help"]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("msd"));
    // the planner's settings, with units and defaults, and no path into a source tree
    let out = Command::new(env!("CARGO_BIN_EXE_mimic")).args(["help", "plan"]).output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    for needle in ["--relax-radius", "--lattice", "--lambda", "--waypoint-tolerance", "--strict", "Default 2 px, 0.005 m, 5 mm", "0.0025 m"] {
        assert!(help.contains(needle), "{needle} missing from mimic help plan");
    }
    let top = Command::new(env!("CARGO_BIN_EXE_mimic")).args(["--help"]).output().unwrap();
    assert!(!String::from_utf8_lossy(&top.stdout).contains("docs/"), "help names a path of the source tree");
    let formats = Command::new(env!("CARGO_BIN_EXE_mimic")).args(["formats"]).output().unwrap();
    assert!(String::from_utf8_lossy(&formats.stdout).starts_with("# mimic file formats, version 1"));
    // every argument of every yarp command says what it is
    for cmd in ["read", "write", "rpc", "connect", "disconnect", "latency-test"] {
        let out = Command::new(env!("CARGO_BIN_EXE_mimic")).args(["yarp", cmd, "--help"]).output().unwrap();
        let help = String::from_utf8_lossy(&out.stdout).to_string();
        let args = help.split("Arguments:").nth(1).map(|a| a.split("Options:").next().unwrap_or_default()).unwrap_or_default();
        for line in args.lines().filter(|l| !l.trim().is_empty()) {
            assert!(line.trim().split_once("  ").is_some_and(|(_, d)| !d.trim().is_empty()), "mimic yarp {cmd}: {line:?} has no description");
        }
    }
    let bogus = Command::new(env!("CARGO_BIN_EXE_mimic")).args(["yarp", "connect", "/a", "/b", "bogus"]).output().unwrap();
    let err = String::from_utf8_lossy(&bogus.stderr);
    assert!(!bogus.status.success() && err.contains("possible values: tcp, fast_tcp"), "{err}");
}

/// A reach of 30 cm in metres, in the iCub's root frame, 50 points at 30 Hz.
fn reach_3d() -> String {
    let path: Vec<String> = (0..50)
        .map(|i| {
            let s = i as f64 / 49.0;
            format!("[{:.5},{:.5},{:.5}]", -0.30 + 0.05 * s, -0.15 + 0.30 * s, 0.05 + 0.08 * (std::f64::consts::PI * s).sin())
        })
        .collect();
    format!(
        r#"{{"version":1,"name":"reach3","dim":3,"frame":"root","dt":0.0333,"path":[{}],
        "features":[{{"name":"cup","pos":[-0.25,0.15,0.0]}},{{"name":"box","pos":[-0.35,-0.1,0.0]}},{{"name":"pen","pos":[-0.2,0.0,0.1]}}]}}"#,
        path.join(",")
    )
}

const TASK_3D: &str = r#"{"version":1,"dim":3,"start":[-0.31,-0.14,0.06],
  "features":[{"name":"cup","pos":[-0.24,0.17,0.02]},{"name":"box","pos":[-0.36,-0.08,0.01]},{"name":"pen","pos":[-0.19,0.02,0.12]}]}"#;

#[test]
fn plans_in_metres_get_metre_defaults_and_pixel_settings_are_refused() {
    let dir = Dir::new();
    let out = plan(&dir, &reach_3d(), TASK_3D);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let plan: serde_json::Value = serde_json::from_slice(&out.stdout).expect("plan json");
    assert_eq!((plan["units"].as_str(), plan["frame"].as_str(), plan["dt"].as_f64()), (Some("m"), Some("root"), Some(0.0333)));
    let path = plan["path"].as_array().expect("path");
    let at_origin = path.iter().filter(|p| p.as_array().is_some_and(|c| c.iter().all(|v| v.as_f64() == Some(0.0)))).count();
    assert_eq!(at_origin, 0, "no point collapses to the origin");
    let spread = |k: usize| {
        let v: Vec<f64> = path.iter().filter_map(|p| p[k].as_f64()).collect();
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!(spread(1) > 0.25, "the reach keeps its 30 cm: {}", spread(1));
    // the settings of a path in pixels are refused with the reason, in the file or on the command line
    let pixel = TASK_3D.replace("\"start\"", r#""params":{"relax_radius":2,"lattice":1},"start""#);
    assert_one_line_error(&plan_in(&dir, &reach_3d(), &pixel, &[]), &["coarse", "lattice 1", "relax_radius 2", "0.0025"]);
    assert_one_line_error(&plan_in(&dir, &reach_3d(), TASK_3D, &["--lattice", "1", "--relax-radius", "2"]), &["coarse"]);
}

fn plan_in(dir: &Dir, template: &str, task: &str, extra: &[&str]) -> Output {
    let t = dir.file("t.json", template);
    let k = dir.file("k.json", task);
    let mut args: Vec<PathBuf> = ["plan", "--template"].iter().map(PathBuf::from).collect();
    args.extend([t, arg("--task"), k]);
    args.extend(extra.iter().map(PathBuf::from));
    let refs: Vec<&Path> = args.iter().map(PathBuf::as_path).collect();
    mimic(&refs)
}

#[test]
fn absurd_plans_warn_and_strict_refuses_them() {
    let dir = Dir::new();
    // a task without the template's "pen", and a waypoint 150 away from a scene 12 across
    let task = r#"{"version":1,"dim":2,"start":[1,1],"features":[{"name":"cup","pos":[12,9]},{"name":"box","pos":[1,10]}],
      "waypoints":[[150,150]],"params":{"relax_radius":1.0,"lattice":0.5}}"#;
    let out = plan_in(&dir, TEMPLATE, task, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("warning: template feature \"pen\" is not in the task"), "{err}");
    assert!(err.contains("warning: waypoint 0 at [150.0, 150.0] lies"), "{err}");
    assert!(err.contains("warning: planned point"), "{err}");
    let plan: serde_json::Value = serde_json::from_slice(&out.stdout).expect("plan json");
    assert_eq!(plan["warnings"].as_array().map(Vec::len), Some(3), "{plan}");
    let strict = plan_in(&dir, TEMPLATE, task, &["--strict"]);
    assert_eq!(strict.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&strict.stderr).contains("--strict: 3 warning(s)"));
    assert!(strict.stdout.is_empty());
    // the plain task warns of nothing
    let plain = plan_in(&dir, TEMPLATE, TASK, &["--strict"]);
    assert!(plain.status.success(), "{}", String::from_utf8_lossy(&plain.stderr));
    // nor does a diagonal demonstration replayed from its own start, with no features:
    // its far end is the box's diagonal away, not its side
    let diagonal = format!(r#"{{"version":1,"name":"d","dim":2,"path":[{}]}}"#, (0..=10).map(|i| format!("[{0},{0}]", 10 * i)).collect::<Vec<_>>().join(","));
    let from_start = r#"{"version":1,"dim":2,"start":[0,0]}"#;
    let replay = plan_in(&dir, &diagonal, from_start, &["--strict"]);
    assert!(replay.status.success(), "{}", String::from_utf8_lossy(&replay.stderr));
}

#[test]
fn errors_say_what_to_do() {
    let dir = Dir::new();
    // a misspelt feature: the template's names and the nearest
    let task = TASK.replace(r#""name":"cup""#, r#""name":"cupp""#);
    assert_one_line_error(&plan_in(&dir, TEMPLATE, &task, &[]), &["\"cupp\" matches none", "(\"cup\", \"box\", \"pen\")", "nearest is \"cup\""]);
    // a template name holding an escape sequence is quoted, never sent to the terminal raw
    let odd = TEMPLATE.replace(r#""name":"pen""#, r#""name":"p\u001b[2Jen""#);
    let out = plan_in(&dir, &odd, &task, &[]);
    assert_one_line_error(&out, &["\"p\\u{1b}[2Jen\""]);
    assert!(!out.stderr.contains(&0x1b), "a raw escape reached stderr");
    // a negative number after a flag is a value to refuse, not another flag
    let t = dir.file("t.json", TEMPLATE);
    let k = dir.file("k.json", TASK);
    assert_one_line_error(
        &mimic(&[&arg("plan"), &arg("--template"), &t, &arg("--task"), &k, &arg("--relax-radius"), &arg("-1")]),
        &["relax_radius", "positive", "-1"],
    );
    // a template given as the task, and the reverse
    assert_one_line_error(&plan_in(&dir, TEMPLATE, TEMPLATE, &[]), &["k.json", "this is a template", "--template"]);
    assert_one_line_error(&plan_in(&dir, TASK, TASK, &[]), &["t.json", "this is a task", "--task"]);
    // no Rust type names
    let out = plan_in(&dir, &TEMPLATE.replace("\"dim\":2", "\"dim\":2.5"), TASK, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("usize") && !err.contains("f64") && err.contains("whole number"), "{err}");
    // units that do not fit the dimension, and files that disagree
    assert_one_line_error(&plan_in(&dir, &TEMPLATE.replace("\"dim\":2", "\"dim\":2,\"units\":\"m\""), TASK, &[]), &["units", "pixels are 2-D"]);
    let mm = TASK_3D.replace("\"dim\":3", "\"dim\":3,\"units\":\"mm\"");
    assert_one_line_error(&plan_in(&dir, &reach_3d().replace("\"dim\":3", "\"dim\":3,\"units\":\"m\""), &mm, &[]), &["units: m", "mm"]);
    // an output folder that is not there fails before anything is planned or printed
    let out = plan_in(&dir, TEMPLATE, TASK, &["-o", "/nonexistent-folder/plan.json"]);
    assert_one_line_error(&out, &["/nonexistent-folder", "does not exist"]);
}

#[test]
fn timing_and_csv_headers_travel_with_the_path() {
    let dir = Dir::new();
    let timed = TEMPLATE.replace("\"dim\":2,", "\"dim\":2,\"t\":[0,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9,1.0],");
    let c = dir.path("plan.csv");
    let out = plan_in(&dir, &timed, TASK, &["--csv", c.to_str().expect("utf-8 path")]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let plan: serde_json::Value = serde_json::from_slice(&out.stdout).expect("plan json");
    assert_eq!(plan["t"].as_array().map(Vec::len), Some(11));
    let csv = std::fs::read_to_string(&c).expect("csv");
    assert!(csv.starts_with("t,x,y\n0.0,1.0,1.0\n"), "{csv}");
    // t,x,y reads back as 2-D, and scores against the plan itself
    let o = dir.file("plan.json", &String::from_utf8_lossy(&out.stdout));
    let score = mimic(&[&arg("score"), &o, &c]);
    assert!(score.status.success(), "{score:?}");
    let s: serde_json::Value = serde_json::from_slice(&score.stdout).expect("score json");
    assert_eq!((s["msd"].as_f64(), s["msd_unit"].as_str()), (Some(0.0), Some("px^2")));
    // times that go back are refused
    let back = TEMPLATE.replace("\"dim\":2,", "\"dim\":2,\"t\":[0,0.1,0.2,0.3,0.2,0.5,0.6,0.7,0.8,0.9,1.0],");
    assert_one_line_error(&plan_in(&dir, &back, TASK, &[]), &["t[4]", "must increase"]);
}

#[test]
fn name_servers_are_found_by_host_name_and_namespace() {
    let dir = Dir::new();
    let conf = dir.0.path();
    let yarp = |args: &[&str], envs: &[(&str, &str)]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_mimic"));
        c.arg("yarp").args(args).env("YARP_CONFIG_HOME", conf).env_remove("YARP_NAMESPACE");
        for (k, v) in envs {
            c.env(k, v);
        }
        c.output().expect("run mimic yarp")
    };
    // nothing configured: say how to start one
    let out = yarp(&["name", "list"], &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("yarp.conf") && err.contains("yarpserver --write") && err.contains("--name-server"), "{err}");
    // what `yarp conf localhost 1` writes: a host name, resolved (port 1 has no server)
    std::fs::write(conf.join("yarp.conf"), "localhost 1 yarp\n").expect("write");
    let err = String::from_utf8_lossy(&yarp(&["name", "list"], &[]).stderr).to_string();
    assert!(err.contains("name server at 127.0.0.1:1") && err.contains("is it running?"), "{err}");
    let err = String::from_utf8_lossy(&yarp(&["--name-server", "localhost:2", "name", "list"], &[]).stderr).to_string();
    assert!(err.contains("name server at 127.0.0.1:2"), "{err}");
    // `yarp namespace /icub` writes yarp_namespace.conf; the server is then in _icub.conf
    std::fs::write(conf.join("_icub.conf"), "127.0.0.1 3 yarp\n").expect("write");
    std::fs::write(conf.join("yarp_namespace.conf"), "/icub\n").expect("write");
    let err = String::from_utf8_lossy(&yarp(&["name", "list"], &[]).stderr).to_string();
    assert!(err.contains("127.0.0.1:3"), "yarp_namespace.conf is followed: {err}");
    std::fs::write(conf.join("_lab.conf"), "127.0.0.1 4 yarp\n").expect("write");
    let err = String::from_utf8_lossy(&yarp(&["name", "list"], &[("YARP_NAMESPACE", "/lab")]).stderr).to_string();
    assert!(err.contains("127.0.0.1:4"), "YARP_NAMESPACE wins over the file: {err}");
    let err = String::from_utf8_lossy(&yarp(&["--namespace", "/root", "name", "list"], &[("YARP_NAMESPACE", "/lab")]).stderr).to_string();
    assert!(err.contains("127.0.0.1:1"), "--namespace wins over both: {err}");
    let err = String::from_utf8_lossy(&yarp(&["--namespace", "/nowhere", "name", "list"], &[]).stderr).to_string();
    assert!(err.contains("_nowhere.conf") && err.contains("namespace /nowhere"), "{err}");
}

#[test]
fn daemon_and_demo_refuse_bad_setups_with_one_line_that_says_why() {
    let dir = Dir::new();
    let calib = dir.path("missing");
    // the daemon: no calibration where it is looked for, a bad key, a bad value
    let out = mimic(&[&arg("daemon"), &arg("--eyes"), &calib.join("icubEyes.ini")]);
    assert_one_line_error(&out, &["icubEyes.ini", "cannot read the calibration", "--write-calibration"]);
    let out = mimic(&[&arg("daemon"), &arg("--safety.max_sped"), &arg("0.1")]);
    assert_one_line_error(&out, &["unknown key", "safety.max_speed"]);
    let out = mimic(&[&arg("daemon"), &arg("--safety.box"), &arg("0 0 0 1 1")]);
    assert_one_line_error(&out, &["safety.box", "expected 6"]);
    let out = mimic(&[&arg("daemon"), &arg("--cameras.busy_wait"), &arg("true")]);
    assert_one_line_error(&out, &["cameras.busy_wait", "yes or no"]);
    let out = mimic(&[&arg("daemon"), &arg("--from"), &dir.path("none.ini")]);
    assert_one_line_error(&out, &["none.ini", "cannot read"]);
    let out = mimic(&[&arg("daemon"), &arg("--arm.orientation"), &arg("0"), &arg("0"), &arg("1"), &arg("0")]);
    assert_one_line_error(&out, &["expected --key value", "in quotes"]);
    // --print-config after the overrides prints what is in effect, and reads the calibration a start would
    let lens = "projection pinhole\nw 640\nh 480\nfx 400\nfy 400\ncx 320\ncy 240\nk1 0\nk2 0\np1 0\np2 0\n";
    let eyes = dir.file(
        "icubEyes.ini",
        &format!("[CAMERA_CALIBRATION_LEFT]\n{lens}[CAMERA_CALIBRATION_RIGHT]\n{lens}[STEREO_DISPARITY]\nHN (1 0 0 -0.068 0 1 0 0 0 0 1 0 0 0 0 1)\n"),
    );
    let to_root = dir.file("cameraToRoot.ini", "[CAMERA_TO_ROOT]\nHN (1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1)\n");
    let calibrated = [arg("daemon"), arg("--eyes"), eyes, arg("--camera_to_root"), to_root];
    let with = |more: &[PathBuf]| mimic(&calibrated.iter().chain(more).map(PathBuf::as_path).collect::<Vec<_>>());
    let out = with(&[arg("--arm.time"), arg("0.5"), arg("--print-config")]);
    let printed = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && printed.lines().any(|l| l.starts_with("time") && l.contains("0.5")), "{printed}{}", String::from_utf8_lossy(&out.stderr));
    let out = mimic(&[&arg("daemon"), &arg("--eyes"), &calib.join("icubEyes.ini"), &arg("--print-config")]);
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && said.contains("would not start") && said.contains("cannot read the calibration"), "{said}");
    // and says what a start would refuse, after printing it
    let out = mimic(&[&arg("daemon"), &arg("--safety.watchdog_ms"), &arg("1e8"), &arg("--print-config")]);
    assert!(String::from_utf8_lossy(&out.stdout).lines().any(|l| l.starts_with("watchdog_ms")), "{}", String::from_utf8_lossy(&out.stdout));
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && said.contains("would not start") && said.contains("safety.watchdog_ms") && said.contains("at most 1000"), "{said}");
    // a name server on an address no interface has, or on a port already taken: each its own hint
    let out = mimic(&[&arg("yarp"), &arg("--name-server"), &arg("127.0.0.1:10000"), &arg("server")]);
    assert_one_line_error(&out, &["--name-server 127.0.0.1:10000 is for the other commands", "--socket"]);
    let out = mimic(&[&arg("yarp"), &arg("server"), &arg("--ip"), &arg("10.1.1.1")]);
    assert_one_line_error(&out, &["cannot listen on 10.1.1.1:10000", "no interface", "--ip"]);
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = taken.local_addr().expect("addr").port().to_string();
    let out = mimic(&[&arg("yarp"), &arg("server"), &arg("--socket"), &arg(&port)]);
    assert_one_line_error(&out, &["cannot listen on", "another name server", "--socket"]);
    // the demo: scenes it cannot play
    let no_play = dir.file(
        "no-play.json",
        r#"{"version": 1, "boards": [{"name": "A", "center": [-0.32, -0.08, 0.0], "size": 0.15}], "demo": {"mark": "circle", "cell": 4}}"#,
    );
    let out = mimic(&[&arg("demo"), &arg("--scene"), &no_play, &arg("--out"), &dir.path("out")]);
    assert_one_line_error(&out, &["play"]);
    let broken = dir.file("broken.json", r#"{"version": 1, "boards": [{"name": "A", "center": [0, 0, "x"], "size": 0.15}]}"#);
    let out = mimic(&[&arg("demo"), &arg("--scene"), &broken, &arg("--out"), &dir.path("out")]);
    assert_one_line_error(&out, &["scene"]);
    let bad_cell = dir.file("bad-cell.json", r#"{"version": 1, "boards": [{"name": "A", "center": [-0.32, -0.08, 0.0], "size": 0.15}], "demo": {"mark": "circle", "cell": 4}, "play": "A", "marks": [9]}"#);
    let out = mimic(&[&arg("demo"), &arg("--scene"), &bad_cell, &arg("--out"), &dir.path("out")]);
    assert_one_line_error(&out, &["marks", "0 to 8"]);
}

#[test]
fn a_task_s_obstacles_are_kept_clear_and_bad_ones_are_named() {
    let dir = Dir::new();
    let t = dir.file("t.json", TEMPLATE);
    let plain = plan(&dir, TEMPLATE, TASK);
    assert!(plain.status.success(), "{plain:?}");
    let path: Vec<Vec<f64>> = serde_json::from_slice::<serde_json::Value>(&plain.stdout).unwrap()["path"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| serde_json::from_value(p.clone()).unwrap())
        .collect();
    // a disc on a plan point well clear of the forced waypoint (6, 7)
    let mid = path[2..9].iter().max_by(|a, b| ((a[0] - 6.0).hypot(a[1] - 7.0)).total_cmp(&(b[0] - 6.0).hypot(b[1] - 7.0))).unwrap();
    let task = TASK.replace(
        "\"waypoints\":[[6,7]],",
        &format!("\"waypoints\":[[6,7]],\"obstacles\":[{{\"center\":[{},{}],\"radius\":1.0,\"margin\":0.5}}],", mid[0], mid[1]),
    );
    let k = dir.file("obstacle.json", &task);
    let out = mimic(&[&arg("plan"), &arg("--template"), &t, &arg("--task"), &k]);
    assert!(out.status.success(), "{out:?}");
    let around: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for p in around["path"].as_array().unwrap() {
        let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        assert!(((x - mid[0]).powi(2) + (y - mid[1]).powi(2)).sqrt() >= 1.5 - 1e-9, "{p} inside the obstacle and its margin");
    }
    for (bad, field) in [("\"radius\":-1", "obstacles[0].radius"), ("\"radius\":1,\"margin\":-0.5", "obstacles[0].margin")] {
        let task = TASK.replace("\"waypoints\":[[6,7]],", &format!("\"waypoints\":[[6,7]],\"obstacles\":[{{\"center\":[3,3],{bad}}}],"));
        let out = plan(&dir, TEMPLATE, &task);
        assert_one_line_error(&out, &[field]);
    }
    // a box, and a box given both ways
    let task = TASK.replace(
        "\"waypoints\":[[6,7]],",
        &format!("\"waypoints\":[[6,7]],\"obstacles\":[{{\"center\":[{},{}],\"half\":[0.8,0.6],\"rotation_deg\":[30],\"margin\":0.3}}],", mid[0], mid[1]),
    );
    let out = plan(&dir, TEMPLATE, &task);
    assert!(out.status.success(), "{out:?}");
    for (bad, says) in [
        ("\"half\":[1,1],\"radius\":1", "not both"),
        ("\"margin\":1", "give a radius (a disc or sphere) or half (a box)"),
        ("\"half\":[1,0]", "positive"),
        ("\"half\":[1,1],\"rotation_deg\":[1,2,3]", "one angle"),
    ] {
        let task = TASK.replace("\"waypoints\":[[6,7]],", &format!("\"waypoints\":[[6,7]],\"obstacles\":[{{\"center\":[3,3],{bad}}}],"));
        assert_one_line_error(&plan(&dir, TEMPLATE, &task), &["obstacles[0]", says]);
    }
    // the forced waypoint inside an obstacle
    let task = TASK.replace("\"waypoints\":[[6,7]],", "\"waypoints\":[[6,7]],\"obstacles\":[{\"center\":[6,7],\"radius\":1}],");
    assert_one_line_error(&plan(&dir, TEMPLATE, &task), &["waypoint 0 lies inside obstacle 0"]);
}

/// Element names and how often each occurs, from python's own XML parser: the file
/// must be well-formed XML for it to answer at all.
fn svg_elements(path: &Path) -> std::collections::BTreeMap<String, usize> {
    let out = Command::new("python3")
        .args(["-c", "import sys, collections, xml.dom.minidom as m; d = m.parse(sys.argv[1]); c = collections.Counter(e.tagName for e in d.getElementsByTagName('*')); print(' '.join(f'{k}={v}' for k, v in c.items()))"])
        .arg(path)
        .output()
        .expect("python3");
    assert!(out.status.success(), "not XML: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).split_whitespace().filter_map(|kv| kv.split_once('=')).map(|(k, v)| (k.to_string(), v.parse().unwrap_or(0))).collect()
}

#[test]
fn plot_draws_the_template_the_task_its_clouds_and_the_plan() {
    let dir = Dir::new();
    // 2-D with a disc and a turned box, planned here
    let t = dir.file("t.json", TEMPLATE);
    let task = TASK.replace(
        "\"waypoints\":[[6,7]],",
        "\"waypoints\":[[6,7]],\"obstacles\":[{\"center\":[3,6],\"radius\":0.6,\"margin\":0.2},{\"center\":[10,4],\"half\":[0.5,0.3],\"rotation_deg\":[20]}],",
    );
    let k = dir.file("k.json", &task);
    let fig = dir.path("fig.svg");
    let out = mimic(&[&arg("plot"), &arg("--template"), &t, &arg("--task"), &k, &arg("-o"), &fig]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let svg = std::fs::read_to_string(&fig).expect("svg");
    let elements = svg_elements(&fig);
    for title in ["demonstration: reach", "new scene", "close up"] {
        assert!(svg.contains(title), "{title} missing");
    }
    // features: 3 in the demonstration, 3 in the scene and again in the close up (clipped or not)
    assert!(elements["rect"] >= 9 + 8, "{elements:?}");
    assert!(elements["circle"] > 50, "candidate clouds: {elements:?}");
    assert!(svg.contains("w0"), "the forced waypoint is labelled");
    // the disc and its margin, and the box's 4 edges and its margin's, in two panels
    assert!(svg.matches("stroke=\"#7c3aed\"").count() >= 2 * (2 + 8), "obstacles drawn");
    // a plan file drawn in place of planning here; a broken one is named
    let p = dir.path("p.json");
    assert!(mimic(&[&arg("plan"), &arg("--template"), &t, &arg("--task"), &k, &arg("-o"), &p]).status.success());
    let out = mimic(&[&arg("plot"), &arg("--template"), &t, &arg("--task"), &k, &arg("--plan"), &p, &arg("-o"), &fig]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(std::fs::read_to_string(&fig).expect("svg").contains("the plan drawn is the file's"));
    let broken = dir.file("broken.json", r#"{"version": 1, "path": [[1, 2], [3, "x"]]}"#);
    assert_one_line_error(
        &mimic(&[&arg("plot"), &arg("--template"), &t, &arg("--task"), &k, &arg("--plan"), &broken, &arg("-o"), &fig]),
        &["broken.json", "path[1]"],
    );
    // a fine lattice (r/h = 31, 3,000 points a cloud): the close up draws each
    // lattice point once and thins its clouds to fit; --clouds 0 draws none in the scene
    let fine = dir.file("fine.json", &TASK.replace(r#""params":{"relax_radius":1.0,"lattice":0.5}"#, r#""params":{"relax_radius":2.5,"lattice":0.08}"#));
    let out = mimic(&[&arg("plot"), &arg("--template"), &t, &arg("--task"), &fine, &arg("--clouds"), &arg("0"), &arg("-o"), &fig]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let dots = std::fs::read_to_string(&fig).expect("svg").matches("fill=\"#9ca3af\"/>").count();
    assert!(dots > 1000 && dots <= 20_000, "{dots} candidate dots");
    // the same clouds from the planner's flags over the task's own parameters, as `mimic plan` takes them
    let flags = [arg("--relax-radius"), arg("2.5"), arg("--lattice"), arg("0.08")];
    let out = mimic(&[
        &arg("plot"),
        &arg("--template"),
        &t,
        &arg("--task"),
        &k,
        &arg("--clouds"),
        &arg("0"),
        &flags[0],
        &flags[1],
        &flags[2],
        &flags[3],
        &arg("-o"),
        &fig,
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(std::fs::read_to_string(&fig).expect("svg").matches("fill=\"#9ca3af\"/>").count(), dots, "the flags' clouds are the fine task's");
    // a plan file that is not one: a word among the numbers, or no points
    for bad in [r#"{"version": 1, "path": [[1, "x", 2], [3, 4]]}"#, r#"{"version": 1, "path": []}"#] {
        let p = dir.file("bad-plan.json", bad);
        let out = mimic(&[&arg("plot"), &arg("--template"), &t, &arg("--task"), &k, &arg("--plan"), &p, &arg("-o"), &fig]);
        assert_eq!(out.status.code(), Some(1), "{bad}: {out:?}");
    }
    // a name with a control character and XML's own characters: still well-formed XML
    let odd = dir.file("odd.json", &TEMPLATE.replace(r#"{"name":"pen","pos":[6,-2]}"#, r#"{"name":"pen","pos":[6,-2]},{"name":"o\u0002d<&>","pos":[3,-4]}"#));
    assert!(std::fs::read_to_string(&odd).expect("odd").contains("\\u0002"));
    let out = mimic(&[&arg("plot"), &arg("--template"), &odd, &arg("--task"), &k, &arg("-o"), &fig]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(std::fs::read_to_string(&fig).expect("svg").contains("o\u{fffd}d&lt;&amp;&gt;"), "the odd name drawn, made safe");
    svg_elements(&fig);
    // 3-D, from above
    let t3 = dir.file("t3.json", &reach_3d());
    let k3 = dir.file("k3.json", TASK_3D);
    let out = mimic(&[&arg("plot"), &arg("--template"), &t3, &arg("--task"), &k3, &arg("-o"), &fig]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(std::fs::read_to_string(&fig).expect("svg").contains("(m, from above)"));
    svg_elements(&fig);
}

#[test]
fn waypoints_met_by_chance_out_of_order_are_pinned_in_their_order() {
    // the reach-cup scene with two waypoints the demonstration passes in the other
    // order: the path comes near the first late and near the second early
    let dir = Dir::new();
    let template = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/reach-cup.template.json")).expect("template");
    let mut task: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/reach-cup.task.json")).expect("task")).expect("json");
    let waypoints = [[237.0, 105.0], [150.0, 80.0]];
    task["waypoints"] = serde_json::json!(waypoints);
    let (t, k, o) = (dir.file("t.json", &template), dir.file("k.json", &task.to_string()), dir.path("plan.json"));
    let out = mimic(&[&arg("plan"), &arg("--template"), &t, &arg("--task"), &k, &arg("-o"), &o]);
    assert!(out.status.success(), "{out:?}");
    let plan: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&o).expect("plan")).expect("json");
    let path: Vec<[f64; 2]> = serde_json::from_value(plan["path"].clone()).expect("points");
    let tol = task["params"]["waypoint_tolerance"].as_f64().expect("tolerance");
    let mut from = 0;
    for (j, w) in waypoints.iter().enumerate() {
        let near = |p: &[f64; 2]| ((p[0] - w[0]).powi(2) + (p[1] - w[1]).powi(2)).sqrt() <= tol + 1e-9;
        let at = (from..path.len()).find(|&i| near(&path[i]));
        from = at.unwrap_or_else(|| panic!("waypoint {j} is not passed after point {from}")) + 1;
    }
}

#[test]
fn output_through_a_link_or_into_a_pipe_writes_there_and_replaces_neither() {
    use std::os::unix::fs::FileTypeExt;
    let dir = Dir::new();
    let (t, k) = (dir.file("t.json", TEMPLATE), dir.file("k.json", TASK));
    // a link to a file: the file gets the plan, the link stays a link
    let real = dir.file("real.json", "old");
    let link = dir.path("link.json");
    std::os::unix::fs::symlink(&real, &link).expect("link");
    let out = mimic(&[&arg("plan"), &arg("--template"), &t, &arg("--task"), &k, &arg("-o"), &link]);
    assert!(out.status.success(), "{out:?}");
    assert!(std::fs::symlink_metadata(&link).expect("link").file_type().is_symlink(), "the link was replaced by a file");
    assert!(std::fs::read_to_string(&real).expect("real").contains("\"path\""), "the file the link names did not get the plan");
    // a named pipe (as /dev/stdout may be): written to, never replaced by a file
    let fifo = dir.path("pipe");
    assert!(Command::new("mkfifo").arg(&fifo).status().expect("mkfifo").success());
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read_to_string(fifo))
    };
    let out = mimic(&[&arg("plan"), &arg("--template"), &t, &arg("--task"), &k, &arg("-o"), &fifo]);
    assert!(out.status.success(), "{out:?}");
    assert!(std::fs::symlink_metadata(&fifo).expect("pipe").file_type().is_fifo(), "the pipe was replaced by a file");
    assert!(reader.join().expect("reader").expect("read").contains("\"path\""));
}

#[test]
fn replay_refuses_waits_and_speeds_that_would_run_for_ever() {
    let dir = Dir::new();
    let rec = dir.path("rec");
    std::fs::create_dir_all(&rec).expect("dir");
    std::fs::write(rec.join("info.log"), "Type: Bottle;\nStamp: rx;\n").expect("info");
    std::fs::write(rec.join("data.log"), "0 1.0 (hand 1 2)\n1 1e300 (hand 1 2)\n").expect("data");
    for (flag, value, says) in [("--wait", "1e300", "--wait 1e300"), ("--speed", "1e-300", "the replay would take")] {
        let out = mimic(&[&arg("replay"), &arg(flag), &arg(value), &rec]);
        assert_one_line_error(&out, &[says]);
    }
}
