//! `mimic eval` on a generated set shaped like the paper's Experiment A: reaches to a
//! cup by different people (speed and tremor), in scenes moved, turned, and with a
//! forced waypoint; run as a user runs it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A seeded generator (xorshift), so that every run makes the same set.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
}

/// The canonical scene: features by name, and where the reach starts.
const FEATURES: [(&str, [f64; 2]); 4] = [("cup", [250.0, 90.0]), ("box", [80.0, 40.0]), ("plate", [150.0, 150.0]), ("bottle", [245.0, 210.0])];
const START: [f64; 2] = [30.0, 160.0];

/// One person's reach in the canonical scene: a minimum-jerk sweep along an arc to
/// the cup, at their own pace, with their own tremor; bent through `via` if given.
fn reach(rng: &mut Rng, via: Option<[f64; 2]>) -> Vec<[f64; 2]> {
    let n = rng.range(150.0, 230.0) as usize;
    let lift = rng.range(35.0, 50.0);
    let (tremor, phase) = (rng.range(0.2, 0.6), rng.range(0.0, 6.0));
    let cup = FEATURES[0].1;
    (0..n)
        .map(|k| {
            let t = k as f64 / (n - 1) as f64;
            let s = 10.0 * t.powi(3) - 15.0 * t.powi(4) + 6.0 * t.powi(5);
            let mut p = [START[0] + (cup[0] - START[0]) * s, START[1] + (cup[1] - START[1]) * s - lift * (std::f64::consts::PI * s).sin()];
            if let Some(v) = via {
                // a bump that carries the hand through the waypoint halfway
                let bump = (-((s - 0.5) / 0.18).powi(2)).exp();
                let mid = [START[0] + (cup[0] - START[0]) * 0.5, START[1] + (cup[1] - START[1]) * 0.5 - lift];
                p = [p[0] + (v[0] - mid[0]) * bump, p[1] + (v[1] - mid[1]) * bump];
            }
            [p[0] + tremor * (31.0 * t + phase).sin(), p[1] + tremor * (23.0 * t + 2.0 * phase).cos()]
        })
        .collect()
}

/// The scene moved: turned by `angle` about the canonical start, then shifted.
fn moved(p: [f64; 2], angle: f64, shift: [f64; 2]) -> [f64; 2] {
    let (c, s) = (angle.cos(), angle.sin());
    let d = [p[0] - START[0], p[1] - START[1]];
    [START[0] + c * d[0] - s * d[1] + shift[0], START[1] + s * d[0] + c * d[1] + shift[1]]
}

fn template(name: &str, experiment: &str, path: &[[f64; 2]], features: &[(&str, [f64; 2])], waypoints: &[[f64; 2]]) -> String {
    let pts = |ps: &[[f64; 2]]| ps.iter().map(|p| format!("[{:.3},{:.3}]", p[0], p[1])).collect::<Vec<_>>().join(",");
    let feats = features.iter().map(|(n, p)| format!("{{\"name\":\"{n}\",\"pos\":[{:.3},{:.3}]}}", p[0], p[1])).collect::<Vec<_>>().join(",");
    let via = if waypoints.is_empty() { String::new() } else { format!(",\"waypoints\":[{}]", pts(waypoints)) };
    format!(
        "{{\"version\":1,\"name\":\"{name}\",\"dim\":2,\"units\":\"px\",\"experiment\":\"{experiment}\",\"path\":[{}],\"features\":[{feats}]{via}}}",
        pts(path)
    )
}

/// Writes the set: `per` demonstrations of each of three experiments. With `via`
/// false the waypoint experiment's files keep their bent paths but lose the waypoints.
fn write_set(dir: &Path, per: usize, via: bool) {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    for k in 0..3 * per {
        let experiment = ["moved", "turned", "waypoint"][k / per];
        let (angle, shift) = match experiment {
            "moved" => (rng.range(-0.05, 0.05), [rng.range(-30.0, 30.0), rng.range(-20.0, 20.0)]),
            "turned" => (rng.range(0.3, 0.6), [rng.range(-10.0, 10.0), rng.range(-10.0, 10.0)]),
            _ => (rng.range(-0.05, 0.05), [rng.range(-10.0, 10.0), rng.range(-10.0, 10.0)]),
        };
        let waypoint = (experiment == "waypoint").then(|| [140.0 + rng.range(-5.0, 5.0), 60.0 + rng.range(-5.0, 5.0)]);
        let path: Vec<[f64; 2]> = reach(&mut rng, waypoint).into_iter().map(|p| moved(p, angle, shift)).collect();
        let features: Vec<(&str, [f64; 2])> = FEATURES.iter().map(|(n, p)| (*n, moved(*p, angle, shift))).collect();
        let waypoints: Vec<[f64; 2]> = waypoint.filter(|_| via).map(|w| moved(w, angle, shift)).into_iter().collect();
        let name = format!("{experiment}-{:02}", k % per);
        let mut text = template(&name, experiment, &path, &features, &waypoints);
        if k == 1 {
            // pixels all the same, said or not
            text = text.replace("\"units\":\"px\",", "");
        }
        std::fs::write(dir.join(format!("{name}.json")), text).expect("write");
    }
}

fn eval(dir: &Path, out: &Path, jobs: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mimic"))
        .args(["eval".as_ref(), dir.as_os_str(), "--out".as_ref(), out.as_os_str(), "--jobs".as_ref(), jobs.as_ref()])
        .output()
        .expect("run mimic eval")
}

fn csv(path: PathBuf) -> Vec<Vec<String>> {
    std::fs::read_to_string(&path).expect("csv").lines().map(|l| l.split(',').map(str::to_string).collect()).collect()
}

/// The number in row `row`, column `col` of a table whose first row names its columns.
fn cell(table: &[Vec<String>], row: &str, col: &str) -> f64 {
    let c = table[0].iter().position(|h| h == col).expect("column");
    let r = table.iter().find(|r| r[0] == row).expect("row");
    r[c].parse().expect("a number")
}

#[test]
fn eval_cross_validates_a_set_like_the_paper_s_experiment_a() {
    let work = tempfile::tempdir().expect("temp dir");
    let (set, out) = (work.path().join("set"), work.path().join("out"));
    std::fs::create_dir_all(&set).expect("dir");
    write_set(&set, 5, true);
    // a broken file and one of another dimension are reported and skipped
    std::fs::write(set.join("broken.json"), "{\"version\": 1, \"name\": ").expect("write");
    std::fs::write(set.join("zz-3d.json"), "{\"version\":1,\"name\":\"z\",\"dim\":3,\"experiment\":\"moved\",\"path\":[[0,0,0]]}").expect("write");
    std::fs::write(set.join("unlabelled.json"), "{\"version\":1,\"name\":\"u\",\"dim\":2,\"units\":\"px\",\"path\":[[0,0],[1,1]]}").expect("write");
    // files that would be refused only when planned: a bad waypoint, a duplicate feature
    std::fs::write(
        set.join("bad-waypoint.json"),
        "{\"version\":1,\"name\":\"w\",\"dim\":2,\"experiment\":\"moved\",\"path\":[[0,0],[1,1]],\"waypoints\":[[1]]}",
    )
    .expect("write");
    std::fs::write(
        set.join("twice.json"),
        "{\"version\":1,\"name\":\"d\",\"dim\":2,\"experiment\":\"moved\",\"path\":[[0,0],[1,1]],\"features\":[{\"name\":\"a\",\"pos\":[0,0]},{\"name\":\"a\",\"pos\":[1,0]}]}",
    )
    .expect("write");
    let run = eval(&set, &out, "2");
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    for name in [
        "broken.json",
        "zz-3d.json: 3-D in m, but the set is 2-D in px",
        "unlabelled.json: experiment",
        "bad-waypoint.json: waypoints[0]",
        "twice.json: features[1].name",
    ] {
        assert!(err.lines().any(|l| l.starts_with("mimic eval: skipped") && l.contains(name)), "{name} not reported: {err}");
    }

    // the full matrices: a header of the 15 demonstrations, a row each
    let r = csv(out.join("r.csv"));
    assert_eq!(r.len(), 16);
    assert!(r.iter().all(|row| row.len() == 16));
    assert_eq!(r[0][0], "template");
    assert_eq!(&r[0][1..6], ["moved-00", "moved-01", "moved-02", "moved-03", "moved-04"]);
    // Table I: a demonstration planned for its own scene is itself
    let t1 = csv(out.join("table1.csv"));
    assert_eq!(t1[0], ["experiment", "demonstrations", "mean_msd", "mean_r", "failed"]);
    for e in ["moved", "turned", "waypoint"] {
        assert!(cell(&t1, e, "mean_r") >= 0.999, "{e}: {t1:?}");
        // each planned point within the relaxation radius (2 px) of the warped, here the demonstrated, point
        assert!(cell(&t1, e, "mean_msd") < 4.0, "{e}: {t1:?}");
    }
    // Tables II and III: three experiments each way; turned and moved scenes are
    // a similarity apart, so reaches carry over between them
    let r_by = csv(out.join("r_by_experiment.csv"));
    assert_eq!(r_by[0], ["input\\output", "moved", "turned", "waypoint"]);
    assert_eq!(r_by.len(), 4);
    assert!(cell(&r_by, "moved", "turned") > 0.95 && cell(&r_by, "turned", "moved") > 0.95, "{r_by:?}");
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary")).expect("json");
    assert_eq!((summary["demonstrations"].as_u64(), summary["cases"].as_u64()), (Some(15), Some(225)));
    assert!(summary["share_r_at_least_0_7"].as_f64().is_some_and(|s| s > 0.5 && s <= 1.0), "{summary}");
    // the heat maps are XML with a cell a case
    for svg in ["r.svg", "msd.svg"] {
        let check = Command::new("python3")
            .args(["-c", "import sys, xml.dom.minidom as m; print(len(m.parse(sys.argv[1]).getElementsByTagName('rect')))"])
            .arg(out.join(svg))
            .output()
            .expect("python3");
        assert!(check.status.success(), "{svg}: {}", String::from_utf8_lossy(&check.stderr));
        assert!(String::from_utf8_lossy(&check.stdout).trim().parse::<usize>().is_ok_and(|n| n > 225), "{svg}");
    }
    assert!(String::from_utf8_lossy(&run.stdout).contains("Table III"));

    // the same with one job, byte for byte
    let one = work.path().join("one");
    assert!(eval(&set, &one, "1").status.success());
    for f in ["r.csv", "msd.csv", "table1.csv", "r_by_experiment.csv", "msd_by_experiment.csv", "summary.json", "r.svg"] {
        assert_eq!(std::fs::read(out.join(f)).expect("file"), std::fs::read(one.join(f)).expect("file"), "{f} differs with --jobs 1");
    }

    // the plan adjustment's effect: without the waypoints, plans for the waypoint scenes
    // miss the bend the people made there, and MSD in that column grows
    let bare_set = work.path().join("bare");
    std::fs::create_dir_all(&bare_set).expect("dir");
    write_set(&bare_set, 5, false);
    let bare = work.path().join("bare-out");
    assert!(eval(&bare_set, &bare, "2").status.success());
    let (msd_by, bare_msd) = (csv(out.join("msd_by_experiment.csv")), csv(bare.join("msd_by_experiment.csv")));
    for input in ["moved", "turned"] {
        let (with, without) = (cell(&msd_by, input, "waypoint"), cell(&bare_msd, input, "waypoint"));
        assert!(with < 0.5 * without, "{input} onto waypoint scenes: MSD {with} with the waypoints, {without} without");
        // the other scenes had no waypoints, and nothing changes there
        assert_eq!(cell(&msd_by, input, "moved"), cell(&bare_msd, input, "moved"));
    }
}

#[test]
fn eval_refuses_what_it_cannot_evaluate() {
    let work = tempfile::tempdir().expect("temp dir");
    let out = eval(&work.path().join("missing"), &work.path().join("o"), "1");
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read the folder"));
    let out = eval(work.path(), &work.path().join("o"), "1");
    assert!(String::from_utf8_lossy(&out.stderr).contains("no demonstrations"), "{out:?}");
    let out = eval(work.path(), &work.path().join("o"), "0");
    assert!(String::from_utf8_lossy(&out.stderr).contains("--jobs"), "{out:?}");
    // settings no plan can meet: every case fails, and the run says why
    let set = work.path().join("set");
    std::fs::create_dir_all(&set).expect("dir");
    write_set(&set, 1, false);
    let out = Command::new(env!("CARGO_BIN_EXE_mimic"))
        .args(["eval", "--lattice", "100", "--relax-radius", "100", "--jobs", "1", "--out"])
        .arg(work.path().join("coarse"))
        .arg(&set)
        .output()
        .expect("mimic eval");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("mimic eval: 9 plan(s) failed: lattice 100 and relax_radius 100 are coarse"), "{err}");
}
