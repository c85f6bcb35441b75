//! `mimic demo`: the iCub learns tic-tac-toe from one demonstration, on a fake
//! robot. Every part is its own process (a private name server, the fake
//! stereo camera, the fake robot, the daemon); the demo drives the daemon only
//! through its RPC port, as a user would, and scores each mark from the robot's
//! own trace against the ideal one.

mod game;
mod mark;
mod picture;
mod procs;

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use clap::Args;
use mimic_tools::scene::{circle_demo, SceneFile};
use nalgebra::Point3;

use game::{best_move, free, over, winner, Player};
use mark::MarkScore;
use procs::{Lab, Rpc};

const DEFAULT_SCENE: &str = include_str!("../../../examples/tictactoe.scene.json");

/// The paper's Experiment B: learn a mark from one demonstration, play tic-tac-toe with it on a fake robot.
#[derive(Debug, Args)]
#[command(long_about = "The paper's Experiment B on a fake robot, every part its own process: a private \
    name server, the fake stereo camera rendering the scene, the fake iCub arm and the daemon. A scripted \
    person draws a circle in a cell of board A; the daemon learns it (learn circle cell K); then board B \
    (smaller, rotated, higher, moved) comes into view and the robot plays a scripted opponent, each of its \
    moves `do circle cell J` from a random parked position above and to the left of the board. Each mark \
    is scored from the robot's own trace against the ideal one (the demonstration moved by the true \
    cell-to-cell transform). Writes report.json, picture.svg, the scene, the templates, the plans and the \
    robot's trace into --out; exits 0 only when every mark is in its cell with R >= 0.95 and a largest \
    deviation of at most 8 mm, every waypoint inside the safety box and under the speed limit, the hand \
    itself no faster than that limit over any 100 ms of its trace (2% slack), and every \
    forced waypoint passed within 5 mm. Needs the workspace's tools beside mimic (cargo build --release --workspace).")]
pub struct DemoArgs {
    /// The scene (JSON, docs/files.md); default: the paper's Fig. 3 (examples/tictactoe.scene.json).
    #[arg(long, value_name = "FILE")]
    scene: Option<PathBuf>,
    /// Where the report, the picture and everything else go.
    #[arg(long, value_name = "DIR", default_value = "mimic-demo")]
    out: PathBuf,
    /// The robot's moves at most, 1 to 5 (the game may end sooner; the robot has five moves at most on nine cells).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u8).range(1..=5))]
    moves: u8,
    /// Seeds the parked positions and the opponent's play.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// How frames go from the camera to the daemon.
    #[arg(long, default_value = "iceoryx2", value_parser = ["iceoryx2", "yarp"])]
    transport: String,
    /// The daemon's plan.space: image (the paper) or 3d.
    #[arg(long, default_value = "image", value_parser = ["image", "3d"])]
    space: String,
}

/// The thresholds every move must meet.
const MIN_INSIDE: f64 = 0.95;
const MIN_R: f64 = 0.95;
const MAX_DEVIATION_MM: f64 = 8.0;
const MAX_VIA_MM: f64 = 5.0;
/// The hand's speed is taken over this long (s): longer than the time between
/// two waypoints, over which the controller's filter averages.
const SPEED_WINDOW_S: f64 = 0.1;
/// How far over `safety.max_speed` the hand may go (rounding and the trace's clock).
const SPEED_SLACK: f64 = 1.02;

#[derive(serde::Serialize)]
struct MoveReport {
    #[serde(flatten)]
    mark: MarkScore,
    park: [f64; 3],
    plan_us: Option<f64>,
    do_to_first_waypoint_us: Option<f64>,
    /// From the stereo pair the task scene was read from to the first waypoint sent.
    pair_to_first_waypoint_us: Option<f64>,
    /// The plan's waypoints: all inside the box, none over the speed limit.
    plan_safe: bool,
    /// The hand's top speed over 100 ms of its trace (m/s).
    hand_top_speed: f64,
    via_mm: Vec<f64>,
    refusals: Vec<String>,
    ok: bool,
}

pub fn run(args: DemoArgs) -> Result<(), String> {
    let text = match &args.scene {
        Some(p) => std::fs::read_to_string(p).map_err(|e| format!("--scene {}: {e}", p.display()))?,
        None => DEFAULT_SCENE.to_string(),
    };
    let scene = SceneFile::parse(&text).map_err(|e| format!("scene: {e}"))?;
    let demo = scene.demo.as_ref().ok_or("the scene has no demo: {\"demo\": {\"mark\": \"circle\", \"cell\": K, \"board\": \"A\"}}")?;
    let taught_name = demo.board.clone().or_else(|| scene.boards.first().map(|b| b.name.clone())).ok_or("the scene has no board")?;
    let played_name = scene.play.clone().ok_or("the scene names no board to play on: \"play\": \"B\"")?;
    let taught = scene.board_named(Some(&taught_name)).ok_or("no taught board")?;
    let played = scene.board_named(Some(&played_name)).ok_or("no play board")?;
    let cell = demo.cell;
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
    std::fs::write(args.out.join("scene.json"), &text).map_err(|e| e.to_string())?;
    let started = Instant::now();

    let lab = Lab::start(&args.out, &args.transport, &args.space, &taught_name)?;
    let rpc = Rpc::new(&lab)?;
    say(&format!("mimic demo: everything up in {:.1} s (name server {}, logs in {})", started.elapsed().as_secs_f64(), lab.ns, args.out.display()));

    // 1. the demonstration on the taught board
    let learnt = std::thread::scope(|s| {
        let learning = s.spawn(|| rpc.daemon(&format!("learn circle cell {cell}"), Duration::from_secs(90)));
        lab.until("the daemon is recording", Duration::from_secs(20), || {
            rpc.daemon("status", Duration::from_secs(5)).is_ok_and(|s| s.contains("(state learning)"))
        })?;
        let r = rpc.camera(&format!("demo {cell} {taught_name}"))?;
        if !r.contains("[ok]") {
            return Err(format!("the camera would not start the demonstration: {r}"));
        }
        learning.join().map_err(|_| "the learning request panicked".to_string())?
    })?;
    if !learnt.starts_with("[ok]") {
        return Err(format!("learn circle cell {cell}: {learnt}"));
    }
    say(&format!("learnt the circle in cell {cell} of board {taught_name}: {learnt}"));

    // 2. the game on the play board
    rpc.camera(&format!("show {played_name}"))?;
    rpc.camera("clear")?;
    let mut board = [None; 9];
    for &k in &scene.marks {
        board[k] = Some(Player::Opponent);
        rpc.camera(&format!("mark {k} {played_name}"))?;
    }
    let mut rng = procs::Rng::new(args.seed);
    let demo_down: Vec<Point3<f64>> = circle_demo(&taught, cell, 20.0, 0.001).into_iter().filter(|d| d.1).map(|d| d.0).collect();
    let via: String = scene.via.iter().map(|v| format!(" ({} {} {})", v[0], v[1], v[2])).collect();
    let via = if via.is_empty() { String::new() } else { format!(" via{via}") };
    let mut moves: Vec<MoveReport> = Vec::new();
    let mut traces = Vec::new();
    let mut plans = Vec::new();
    std::thread::sleep(Duration::from_millis(500));
    while moves.len() < usize::from(args.moves) && !over(&board) {
        let Some(target) = best_move(&board) else { break };
        // park above and to the left of the board, somewhere new each move
        let park = [
            played.center[0] + rng.uniform(-0.03, 0.03),
            played.center[1] - 0.12 + rng.uniform(-0.03, 0.03),
            played.center[2] + 0.10 + rng.uniform(-0.02, 0.02),
        ];
        rpc.park(park)?;
        let before = procs::trace(&lab.trace).len();
        let plans_before = procs::plan_count(&args.out.join("plans"));
        let planned = rpc.daemon(&format!("do circle cell {target}{via}"), Duration::from_secs(30))?;
        let mut refusals = Vec::new();
        if planned.starts_with("[ok] planned") {
            let done = rpc.wait_move(&lab, moves.len() + 1)?;
            if !done.starts_with("[ok] done") {
                refusals.push(done);
            }
        } else {
            refusals.push(planned.clone());
        }
        std::thread::sleep(Duration::from_millis(300));
        let timed: Vec<[f64; 4]> = procs::trace(&lab.trace).into_iter().skip(before).collect();
        let hand_top_speed = procs::fastest(&timed, SPEED_WINDOW_S);
        let rows: Vec<Point3<f64>> = timed.iter().map(|r| Point3::new(r[1], r[2], r[3])).collect();
        let down = mark::pen_down(&rows, &played);
        let ideal = mark::ideal(&demo_down, &taught, cell, &played, target);
        let score = mark::score(&down, &ideal, &played, target);
        // the plan this move wrote, if it wrote one
        let planned_move = (procs::plan_count(&args.out.join("plans")) > plans_before).then(|| procs::last_move(&args.out.join("plans"))).flatten();
        let limits = lab.limits;
        let plan_safe = planned_move.as_ref().is_some_and(|m| procs::safe(&m.path, &limits) && procs::paced(m, &limits));
        let via_mm: Vec<f64> = scene.via.iter().map(|v| procs::nearest(&rows, &Point3::from(*v)) * 1000.0).collect();
        let ok = refusals.is_empty()
            && score.inside >= MIN_INSIDE
            && score.r.is_some_and(|r| r >= MIN_R)
            && score.max_deviation_mm <= MAX_DEVIATION_MM
            && plan_safe
            && hand_top_speed <= limits.max_speed * SPEED_SLACK
            && via_mm.iter().all(|d| *d <= MAX_VIA_MM);
        let figure = |key: &str| procs::figure(&planned, key);
        say(&format!(
            "move {}: cell {target}: {} pen-down points, {:.0}% inside, R {}, largest deviation {:.1} mm, hand at most {:.3} m/s, plan {} us{}{}",
            moves.len() + 1,
            score.pen_down_points,
            score.inside * 100.0,
            score.r.map_or("-".into(), |r| format!("{r:.3}")),
            score.max_deviation_mm,
            hand_top_speed,
            figure("plan_us").map_or("-".into(), |v| format!("{v:.0}")),
            if via_mm.is_empty() { String::new() } else { format!(", via passed within {:.1} mm", via_mm.iter().fold(0.0, |a: f64, b| a.max(*b))) },
            if ok { "" } else { "  FAILED" },
        ));
        moves.push(MoveReport {
            mark: score,
            park,
            plan_us: figure("plan_us"),
            do_to_first_waypoint_us: figure("do_to_first_waypoint_us"),
            pair_to_first_waypoint_us: figure("pair_to_first_waypoint_us"),
            plan_safe,
            hand_top_speed,
            via_mm,
            refusals,
            ok,
        });
        traces.push((down, ideal));
        plans.extend(planned_move.map(|m| m.path));
        board[target] = Some(Player::Robot);
        // the opponent
        if !over(&board) {
            let options = free(&board);
            let k = options[(rng.next() % options.len() as u64) as usize];
            board[k] = Some(Player::Opponent);
            rpc.camera(&format!("mark {k} {played_name}"))?;
            say(&format!("the opponent marks cell {k}"));
        }
    }
    let outcome = match winner(&board) {
        Some(Player::Robot) => "the robot won",
        Some(Player::Opponent) => "the opponent won",
        None if over(&board) => "a draw",
        None => "stopped after --moves",
    };
    let passed = !moves.is_empty() && moves.iter().all(|m| m.ok);
    write_report(&args, &moves, outcome, passed, started, lab.limits.max_speed)?;
    let opponent: Vec<usize> = (0..9).filter(|&k| board[k] == Some(Player::Opponent)).collect();
    write_picture(&args.out, &scene, &taught_name, &played_name, &lab.out.join("templates/circle/root.json"), &traces, &plans, &opponent)?;
    lab.stop();
    say(&format!(
        "{outcome}; {} of {} moves met every threshold; report in {}, picture in {}",
        moves.iter().filter(|m| m.ok).count(),
        moves.len(),
        args.out.join("report.json").display(),
        args.out.join("picture.svg").display()
    ));
    if passed {
        Ok(())
    } else {
        Err("a move missed a threshold (see report.json)".into())
    }
}

fn say(line: &str) {
    if std::io::stderr().is_terminal() {
        eprint!("\r\x1b[K");
    }
    eprintln!("{line}");
}

fn write_report(args: &DemoArgs, moves: &[MoveReport], outcome: &str, passed: bool, started: Instant, max_speed: f64) -> Result<(), String> {
    let worst = |f: &dyn Fn(&MoveReport) -> f64| moves.iter().map(f).fold(f64::NAN, f64::max);
    let least = |f: &dyn Fn(&MoveReport) -> f64| moves.iter().map(f).fold(f64::NAN, f64::min);
    let report = serde_json::json!({
        "version": 1,
        "space": args.space,
        "transport": args.transport,
        "seed": args.seed,
        "outcome": outcome,
        "passed": passed,
        "thresholds": {"inside": MIN_INSIDE, "r": MIN_R, "max_deviation_mm": MAX_DEVIATION_MM, "via_mm": MAX_VIA_MM, "hand_top_speed": max_speed * SPEED_SLACK},
        "moves": moves,
        "totals": {
            "moves": moves.len(),
            "ok": moves.iter().filter(|m| m.ok).count(),
            "least_r": least(&|m| m.mark.r.unwrap_or(f64::NAN)),
            "least_inside": least(&|m| m.mark.inside),
            "largest_deviation_mm": worst(&|m| m.mark.max_deviation_mm),
            "largest_plan_us": worst(&|m| m.plan_us.unwrap_or(f64::NAN)),
            "seconds": started.elapsed().as_secs_f64(),
        },
    });
    let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())? + "\n";
    super::write_atomic(&args.out.join("report.json"), &text)
}

/// A move's pen-down trace and its ideal mark.
type Drawn = (Vec<Point3<f64>>, Vec<Point3<f64>>);

#[allow(clippy::too_many_arguments)]
fn write_picture(
    out: &Path,
    scene: &SceneFile,
    taught: &str,
    played: &str,
    template: &Path,
    traces: &[Drawn],
    plans: &[Vec<Point3<f64>>],
    crosses: &[usize],
) -> Result<(), String> {
    use picture::Panel;
    let demo: Vec<Point3<f64>> = std::fs::read_to_string(template)
        .ok()
        .and_then(|t| crate::files::TemplateFile::parse("root.json", &t).ok())
        .and_then(|t| t.typed::<3>("root.json").ok())
        .map(|t| t.path.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect())
        .unwrap_or_default();
    let teach = Panel {
        title: format!("board {taught}: the demonstration"),
        board: scene.board_named(Some(taught)),
        paths: vec![(demo, "#333", false, 1.5)],
        crosses: vec![],
    };
    let mut play = Panel {
        title: format!("board {played}: plans, pen traces, ideal marks"),
        board: scene.board_named(Some(played)),
        paths: vec![],
        crosses: crosses.to_vec(),
    };
    for p in plans {
        play.paths.push((p.clone(), "#3b6fd6", false, 1.0));
    }
    for (down, ideal) in traces {
        play.paths.push((ideal.clone(), "#2a9d3a", true, 1.5));
        play.paths.push((down.clone(), "#d62d2d", false, 2.0));
    }
    let legend = [("demonstration", "#333", false), ("plan", "#3b6fd6", false), ("pen trace", "#d62d2d", false), ("ideal mark", "#2a9d3a", true)];
    std::fs::write(out.join("picture.svg"), picture::svg(&[teach, play], &legend)).map_err(|e| e.to_string())
}
