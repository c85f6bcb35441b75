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
}

#[test]
fn bad_score_inputs_are_one_line_errors() {
    let dir = Dir::new();
    let good = dir.file("good.csv", "0,0\n1,1\n");
    let cases: &[(&str, &str, &[&str])] = &[
        ("nan.csv", "0,0\n1,nan\n", &["nan.csv", "path[1]", "finite"]),
        ("ragged.csv", "0,0\n1,1,1\n", &["ragged.csv", "path[1]"]),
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
}
