//! The paper's Experiment A recorded through the real daemon (`mimic-experiment-a`:
//! the fake camera's scripted people, `learn` over RPC, every part its own
//! process), then cross-validated by `mimic eval` as a user runs it. Two people an
//! experiment here; docs/EVALUATION.md has the 20 of the paper.

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;

use support::beside_mimic;

fn csv(path: PathBuf) -> Vec<Vec<String>> {
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).lines().map(|l| l.split(',').map(str::to_string).collect()).collect()
}

fn cell(table: &[Vec<String>], row: &str, col: &str) -> f64 {
    let c = table[0].iter().position(|h| h == col).expect("column");
    table.iter().find(|r| r[0] == row).expect("row")[c].parse().expect("a number")
}

fn eval(set: &Path, out: &Path) {
    let run = Command::new(env!("CARGO_BIN_EXE_mimic")).arg("eval").arg(set).arg("--out").arg(out).output().expect("mimic eval");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
}

#[test]
fn experiment_a_recorded_through_the_daemon_cross_validates_as_in_the_paper() {
    let work = tempfile::tempdir().expect("temp dir");
    let out = work.path().join("expa");
    let run = beside_mimic("mimic-experiment-a").arg(&out).args(["--people", "2"]).stderr(std::process::Stdio::piped()).output().expect("mimic-experiment-a");
    let said = String::from_utf8_lossy(&run.stderr);
    let daemon = std::fs::read_to_string(out.join("daemon.log")).unwrap_or_default();
    assert!(run.status.success(), "{said}\n{daemon}");
    assert!(said.contains("10 demonstrations in"), "{said}");

    // the set: each left-camera template labelled; experiment 5's patch is its waypoint
    let set = out.join("set");
    for k in 1..=5 {
        for p in 0..2 {
            let path = set.join(format!("e{k}-p{p:02}.json"));
            let t: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).expect("a template")).expect("json");
            assert_eq!(t["experiment"], k.to_string());
            let mut names: Vec<&str> = t["features"].as_array().expect("features").iter().filter_map(|f| f["name"].as_str()).collect();
            names.sort();
            assert_eq!(names, ["blue", "cup", "green", "red"], "{}", path.display());
            assert_eq!(t["waypoints"].as_array().map(Vec::len), (k == 5).then_some(1), "{}", path.display());
            // a reach, not a stub: even a loaded machine that skips frames keeps a dozen
            let points = t["path"].as_array().map_or(0, Vec::len);
            assert!(points >= 12, "{}: {points} points\n{said}", path.display());
        }
    }

    let ev = out.join("eval");
    eval(&set, &ev);
    // Table I: every demonstration planned for its own scene is itself (the paper: R >= 0.992).
    // In experiment 5 the plan must pass the patch as the scene shows it; where the
    // recorded path passed it more than the tolerance away (a loaded machine skips
    // frames, 2 px is little) the adjustment bends it there, and R dips a little.
    let t1 = csv(ev.join("table1.csv"));
    assert_eq!(t1.len(), 6);
    for k in 1..=5 {
        let least = if k == 5 { 0.99 } else { 0.999 };
        assert!(cell(&t1, &k.to_string(), "mean_r") >= least, "{t1:?}");
    }
    // Tables II and III: five experiments each way
    let r_by = csv(ev.join("r_by_experiment.csv"));
    assert_eq!(r_by[0], ["input\\output", "1", "2", "3", "4", "5"]);
    assert_eq!(r_by.len(), 6);
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(ev.join("summary.json")).expect("summary")).expect("json");
    assert_eq!((summary["cases"].as_u64(), summary["failed"].as_u64()), (Some(100), Some(0)), "{summary}");

    // the plan adjustment's effect: without the patch as a waypoint, plans for
    // experiment 5's scenes miss the detour the people made through it
    let bare = work.path().join("bare");
    std::fs::create_dir_all(&bare).expect("dir");
    for e in std::fs::read_dir(&set).expect("set") {
        let path = e.expect("entry").path();
        let mut t: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).expect("read")).expect("json");
        if let Some(m) = t.as_object_mut() {
            m.remove("waypoints");
        }
        std::fs::write(bare.join(path.file_name().expect("name")), t.to_string()).expect("write");
    }
    let bare_ev = work.path().join("bare-eval");
    eval(&bare, &bare_ev);
    let (with, without) = (csv(ev.join("msd_by_experiment.csv")), csv(bare_ev.join("msd_by_experiment.csv")));
    let onto_5 = |t: &[Vec<String>]| ["1", "2", "3", "4"].map(|i| cell(t, i, "5"));
    // eval plans experiment 5's scenes through their waypoint (the column changes) ...
    for input in ["1", "2", "3", "4"] {
        assert_ne!(cell(&with, input, "5"), cell(&without, input, "5"), "{input} onto 5: the waypoint made no difference");
    }
    // ... and only experiment 5's scenes have one: nothing else moves
    for input in ["1", "2", "3", "4", "5"] {
        for output in ["1", "2", "3", "4"] {
            assert_eq!(cell(&with, input, output), cell(&without, input, output), "{input} onto {output}");
        }
    }
    // and at the patch itself: every reach of experiments 1 to 4 planned for a scene of
    // experiment 5 passes it (within the relaxation radius, 2 px) with the waypoint, and
    // misses it without. (MSD over the whole path shows the effect too, but with two
    // people an experiment it is too small against the run-to-run spread to test.)
    let e5: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(set.join("e5-p00.json")).expect("read")).expect("json");
    let patch = e5["waypoints"][0].clone();
    let gap = |template: &str, waypoints: serde_json::Value| {
        let task = serde_json::json!({"version": 1, "dim": 2, "start": e5["path"][0], "features": e5["features"], "waypoints": waypoints});
        let (task_path, plan_path) = (work.path().join("task.json"), work.path().join("plan.json"));
        std::fs::write(&task_path, task.to_string()).expect("task");
        let run = Command::new(env!("CARGO_BIN_EXE_mimic"))
            .arg("plan")
            .arg("--template")
            .arg(set.join(template))
            .arg("--task")
            .arg(&task_path)
            .arg("-o")
            .arg(&plan_path)
            .output()
            .expect("mimic plan");
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        let plan: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&plan_path).expect("plan")).expect("json");
        let (bx, by) = (patch[0].as_f64().expect("x"), patch[1].as_f64().expect("y"));
        plan["path"]
            .as_array()
            .expect("path")
            .iter()
            .map(|p| (p[0].as_f64().unwrap_or(f64::NAN) - bx).hypot(p[1].as_f64().unwrap_or(f64::NAN) - by))
            .fold(f64::INFINITY, f64::min)
    };
    for k in 1..=4 {
        for p in 0..2 {
            let template = format!("e{k}-p{p:02}.json");
            let (pinned, free) = (gap(&template, serde_json::json!([patch])), gap(&template, serde_json::json!([])));
            eprintln!("{template} onto e5-p00: {pinned:.2} px from the patch with it as a waypoint, {free:.1} px without");
            assert!(pinned <= 2.0 && free > 8.0, "{template}: the plan passes the patch {pinned:.1} px away with it as a waypoint, {free:.1} px without");
        }
    }
    eprintln!("MSD onto 5 from 1-4: {:?} px^2 with the waypoint, {:?} without", onto_5(&with), onto_5(&without));
}
