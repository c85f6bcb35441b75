//! `mimic eval DIR`: the paper's cross-validation (Tables I-III) on a folder of
//! demonstrations: every demonstration planned for every demonstration's scene,
//! itself included, and scored against the real demonstration of that scene.

use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use clap::Args;
use rayon::prelude::*;

use super::xml_escape;
use crate::files::{RawParams, TemplateFile};
use crate::metrics::score;
use crate::plan::{correspond, Feature, Params, Planner, Point, Problem, Units};

/// Cross-validates a set of demonstrations, as the paper's Tables I-III.
///
/// DIR holds template files (*.json), each with an "experiment" label and, where its
/// scene had forced waypoints, their "waypoints". Every demonstration is planned for
/// every demonstration's scene (that demonstration's start, features and waypoints),
/// itself included, and scored against the real demonstration of that scene by MSD and R
/// (the paper's eq. 12-13). Writes to OUTDIR: msd.csv and r.csv (the full matrices, a row
/// an input demonstration, a column a scene; empty where no plan could be made),
/// table1.csv (each experiment's demonstrations mapped onto their own scenes),
/// msd_by_experiment.csv and r_by_experiment.csv (Tables II and III: means by input and
/// output experiment), summary.json (with the share of cases with R >= 0.7) and heat maps
/// msd.svg and r.svg. The tables also go to stdout. A file that cannot be read, has no
/// experiment, or differs from the first in dimension or units is reported and skipped.
/// The results do not depend on --jobs.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The folder of demonstrations.
    pub dir: PathBuf,
    /// Where to write the tables and pictures (created if missing).
    #[arg(long, default_value = "mimic-eval", value_name = "OUTDIR")]
    pub out: PathBuf,
    /// Plans made at once (default: one a core).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// r, in the files' units (default: the units' own, 2 px or 5 mm).
    #[arg(long, value_name = "R")]
    pub relax_radius: Option<f64>,
    /// h, in the files' units (default: 1 px or 2.5 mm).
    #[arg(long, value_name = "H")]
    pub lattice: Option<f64>,
}

/// One demonstration of the set.
struct Demo<const D: usize> {
    name: String,
    experiment: String,
    path: Vec<Point<D>>,
    features: Vec<Feature<D>>,
    waypoints: Vec<Point<D>>,
}

/// One case, demonstration `i` planned for scene `j`: its MSD and R, `None` without a plan.
type Cell = Option<(f64, Option<f64>)>;
/// Which figure of a case a table or picture shows.
type Pick = dyn Fn(&(f64, Option<f64>)) -> Option<f64>;

pub fn run(args: EvalArgs) -> Result<(), String> {
    if args.jobs == Some(0) {
        return Err("--jobs must be at least 1".into());
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(&args.dir)
        .map_err(|e| format!("{}: cannot read the folder: {e}", args.dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    let mut loaded: Vec<(String, TemplateFile)> = Vec::new();
    let mut skipped = Vec::new();
    for path in &files {
        let name = path.display().to_string();
        let file = match super::read_text(path).and_then(|text| TemplateFile::parse(&name, &text).map_err(|e| e.to_string())) {
            Ok(f) => f,
            Err(e) => {
                skipped.push(e);
                continue;
            }
        };
        // what a file is in, said or not: "px" and no units are the same in 2-D
        let units_of = |f: &TemplateFile| f.declared_units().and_then(Units::parse).unwrap_or(Units::default_for(f.dim));
        let first = loaded.first().map(|(_, f)| (f.dim, units_of(f)));
        // what planning would refuse later, found now: a bad file is skipped, not the end of the run
        let usable = match file.dim {
            2 => file.typed::<2>(&name).and(file.waypoints::<2>(&name)).map(|_| ()),
            _ => file.typed::<3>(&name).and(file.waypoints::<3>(&name)).map(|_| ()),
        };
        if file.experiment().is_none() {
            skipped.push(format!("{name}: experiment: missing; every demonstration of a set needs its label"));
        } else if let Err(e) = usable {
            skipped.push(e.to_string());
        } else if let Some((dim, units)) = first.filter(|(dim, units)| *dim != file.dim || *units != units_of(&file)) {
            skipped.push(format!("{name}: {}-D in {}, but the set is {dim}-D in {}", file.dim, units_of(&file).as_str(), units.as_str()));
        } else {
            loaded.push((name, file));
        }
    }
    for s in &skipped {
        eprintln!("mimic eval: skipped {s}");
    }
    let Some((_, first)) = loaded.first() else {
        return Err(format!("{}: no demonstrations to evaluate ({} file(s) skipped)", args.dir.display(), skipped.len()));
    };
    let units = first.declared_units().and_then(Units::parse).unwrap_or(Units::default_for(first.dim));
    let params = RawParams { relax_radius: args.relax_radius, lattice: args.lattice, ..RawParams::default() }.over(Params::defaults(units));
    params.validate().map_err(|e| e.to_string())?;
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: cannot create: {e}", args.out.display()))?;
    // no more threads than plans to make: --jobs 20000 would start 20,000 for nothing
    let plans = loaded.len().saturating_mul(loaded.len()).max(1);
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).min(plans);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build().map_err(|e| e.to_string())?;
    let report = match first.dim {
        2 => pool.install(|| evaluate::<2>(&loaded, params, units, &args.out)),
        _ => pool.install(|| evaluate::<3>(&loaded, params, units, &args.out)),
    }?;
    print!("{report}");
    Ok(())
}

fn evaluate<const D: usize>(loaded: &[(String, TemplateFile)], params: Params, units: Units, out: &Path) -> Result<String, String> {
    let mut demos = loaded
        .iter()
        .map(|(name, f)| {
            let t = f.typed::<D>(name).map_err(|e| e.to_string())?;
            let stem = Path::new(name).file_stem().map_or(name.clone(), |s| s.to_string_lossy().into_owned());
            Ok(Demo {
                name: stem,
                experiment: f.experiment().unwrap_or_default().to_string(),
                path: t.path,
                features: t.features,
                waypoints: f.waypoints::<D>(name).map_err(|e| e.to_string())?,
            })
        })
        .collect::<Result<Vec<Demo<D>>, String>>()?;
    // an experiment's demonstrations side by side, in the tables and the heat maps
    demos.sort_by(|a, b| (&a.experiment, &a.name).cmp(&(&b.experiment, &b.name)));
    let n = demos.len();
    let done = AtomicUsize::new(0);
    // why the plans that failed did: reasons alike but for their figures counted as one,
    // with the first of them as its example
    let reasons = std::sync::Mutex::new(std::collections::BTreeMap::<String, (usize, String)>::new());
    let cells: Vec<Cell> = std::thread::scope(|s| {
        let progress = std::io::stderr().is_terminal().then(|| s.spawn(|| show_progress(&done, n * n)));
        let cells = (0..n * n)
            .into_par_iter()
            .map_init(Planner::<D>::default, |planner, k| {
                let cell = case(planner, &demos[k / n], &demos[k % n], params);
                done.fetch_add(1, Ordering::Relaxed);
                cell.map_err(|why| {
                    let kind: String = why.chars().filter(|c| !c.is_ascii_digit() && *c != '.').collect();
                    reasons.lock().unwrap_or_else(|p| p.into_inner()).entry(kind).or_insert((0, why)).0 += 1;
                })
                .ok()
            })
            .collect();
        if let Some(p) = progress {
            let _ = p.join();
        }
        cells
    });
    let mut reasons: Vec<(usize, String)> = reasons.into_inner().unwrap_or_else(|p| p.into_inner()).into_values().collect();
    reasons.sort_by(|a, b| b.0.cmp(&a.0).then_with(|| a.1.cmp(&b.1)));
    for (count, why) in reasons.iter().take(5) {
        eprintln!("mimic eval: {count} plan(s) failed: {why}");
    }
    if reasons.len() > 5 {
        eprintln!("mimic eval: and {} other reason(s)", reasons.len() - 5);
    }
    write_outputs(&demos, &cells, units, out)
}

/// Demonstration `input` planned for the scene of `scene`, scored against `scene`'s
/// path; or why it could not be (the plan's or the score's error).
fn case<const D: usize>(planner: &mut Planner<D>, input: &Demo<D>, scene: &Demo<D>, params: Params) -> Result<(f64, Option<f64>), String> {
    let (features, _) = correspond(&input.features, &scene.features);
    let problem = Problem { template: &input.path, start: scene.path[0], features: &features, waypoints: &scene.waypoints, params };
    let plan = planner.plan(&problem).map_err(|e| e.to_string())?;
    let s = score(&scene.path, &plan.path).map_err(|e| e.to_string())?;
    Ok((s.msd, s.r))
}

fn show_progress(done: &AtomicUsize, total: usize) {
    loop {
        let k = done.load(Ordering::Relaxed);
        eprint!("\rmimic eval: {k} / {total} plans");
        if k >= total {
            eprintln!();
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
}

/// Means of MSD and R over the cases whose input is in one experiment and whose
/// scene is in another, and how many cases that is (failures are not in the means).
struct Block {
    msd: f64,
    r: f64,
    cases: usize,
    failed: usize,
}

fn block<const D: usize>(demos: &[Demo<D>], cells: &[Cell], keep: impl Fn(usize, usize) -> bool) -> Block {
    let n = demos.len();
    let (mut msd, mut r, mut cases, mut rs, mut failed) = (0.0, 0.0, 0, 0, 0);
    for i in 0..n {
        for j in (0..n).filter(|&j| keep(i, j)) {
            match cells[i * n + j] {
                Some((m, rr)) => {
                    msd += m;
                    cases += 1;
                    if let Some(rr) = rr {
                        r += rr;
                        rs += 1;
                    }
                }
                None => failed += 1,
            }
        }
    }
    Block { msd: msd / cases as f64, r: r / rs as f64, cases, failed }
}

fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6}")
    } else {
        String::new()
    }
}

fn write_outputs<const D: usize>(demos: &[Demo<D>], cells: &[Cell], units: Units, out: &Path) -> Result<String, String> {
    let n = demos.len();
    let mut experiments: Vec<&str> = demos.iter().map(|d| d.experiment.as_str()).collect();
    experiments.dedup();
    let names: Vec<String> = demos.iter().map(|d| csv_field(&d.name)).collect();
    let matrix = |f: &Pick| {
        let mut s = format!("template,{}\n", names.join(","));
        for i in 0..n {
            let row: Vec<String> = (0..n).map(|j| cells[i * n + j].as_ref().and_then(f).map_or(String::new(), num)).collect();
            let _ = writeln!(s, "{},{}", names[i], row.join(","));
        }
        s
    };
    super::write_atomic(&out.join("msd.csv"), &matrix(&|c| Some(c.0)))?;
    super::write_atomic(&out.join("r.csv"), &matrix(&|c| c.1))?;

    let of = |e: &str, i: usize| demos[i].experiment == e;
    let mut table1 = String::from("experiment,demonstrations,mean_msd,mean_r,failed\n");
    let mut text = format!("Table I: each demonstration mapped onto its own scene (MSD in {}^2)\n", units.as_str());
    let _ = writeln!(text, "{:<24} {:>6} {:>12} {:>9}", "experiment", "n", "mean MSD", "mean R");
    for e in &experiments {
        let b = block(demos, cells, |i, j| i == j && of(e, i));
        let _ = writeln!(table1, "{},{},{},{},{}", csv_field(e), b.cases + b.failed, num(b.msd), num(b.r), b.failed);
        let _ = writeln!(text, "{:<24} {:>6} {:>12.4} {:>9.4}", e, b.cases + b.failed, b.msd, b.r);
    }
    super::write_atomic(&out.join("table1.csv"), &table1)?;
    let header = format!("input\\output,{}\n", experiments.iter().map(|e| csv_field(e)).collect::<Vec<_>>().join(","));
    let (mut msd_by, mut r_by) = (header.clone(), header);
    let mut t2 = format!("\nTable II: mean MSD ({}^2), a row an input experiment, a column the scenes' experiment\n", units.as_str());
    let mut t3 = String::from("\nTable III: mean R, likewise\n");
    let _ = writeln!(t2, "{:<24} {}", "", experiments.iter().map(|e| format!("{e:>12}")).collect::<String>());
    let _ = writeln!(t3, "{:<24} {}", "", experiments.iter().map(|e| format!("{e:>9}")).collect::<String>());
    for e in &experiments {
        let row: Vec<Block> = experiments.iter().map(|f| block(demos, cells, |i, j| of(e, i) && of(f, j))).collect();
        let _ = writeln!(msd_by, "{},{}", csv_field(e), row.iter().map(|b| num(b.msd)).collect::<Vec<_>>().join(","));
        let _ = writeln!(r_by, "{},{}", csv_field(e), row.iter().map(|b| num(b.r)).collect::<Vec<_>>().join(","));
        let _ = writeln!(t2, "{e:<24} {}", row.iter().map(|b| format!("{:>12.4}", b.msd)).collect::<String>());
        let _ = writeln!(t3, "{e:<24} {}", row.iter().map(|b| format!("{:>9.4}", b.r)).collect::<String>());
    }
    super::write_atomic(&out.join("msd_by_experiment.csv"), &msd_by)?;
    super::write_atomic(&out.join("r_by_experiment.csv"), &r_by)?;
    let all = block(demos, cells, |_, _| true);
    let good = cells.iter().filter(|c| c.is_some_and(|c| c.1.is_some_and(|r| r >= 0.7))).count();
    let share = good as f64 / (n * n) as f64;
    let summary = serde_json::json!({
        "demonstrations": n,
        "experiments": experiments,
        "cases": n * n,
        "failed": all.failed,
        "units": units.as_str(),
        "share_r_at_least_0_7": share,
        "mean_msd": all.msd,
        "mean_r": all.r,
    });
    super::write_atomic(&out.join("summary.json"), &format!("{summary:#}\n"))?;
    super::write_atomic(&out.join("msd.svg"), &heat_map(demos, cells, "MSD", &|c| Some(c.0), true))?;
    super::write_atomic(&out.join("r.svg"), &heat_map(demos, cells, "R", &|c| c.1, false))?;
    let _ = writeln!(t3, "\n{} cases, {} without a plan; R >= 0.7 in {:.1}%. Written to {}", n * n, all.failed, 100.0 * share, out.display());
    Ok(text + &t2 + &t3)
}

/// A CSV field, quoted when it holds a comma, a quote or a line break.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The matrix as coloured cells, a row an input demonstration, a column a scene,
/// experiments marked off by lines; `log` colours by the logarithm (MSD spans decades).
fn heat_map<const D: usize>(demos: &[Demo<D>], cells: &[Cell], what: &str, value: &Pick, log: bool) -> String {
    let n = demos.len();
    let cell = (560.0 / n as f64).clamp(2.0, 40.0);
    let (left, top) = (150.0, 60.0);
    let side = cell * n as f64;
    let values: Vec<Option<f64>> = cells.iter().map(|c| c.as_ref().and_then(value).map(|v| if log { v.max(1e-12).log10() } else { v })).collect();
    let (lo, hi) = values.iter().flatten().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    let span = if hi > lo { hi - lo } else { 1.0 };
    // low values dark blue, high values yellow (R: yellow is good; MSD: dark is good)
    let colour = |v: f64| {
        let t = ((v - lo) / span).clamp(0.0, 1.0);
        let (r, g, b) = (40.0 + 215.0 * t, 40.0 + 180.0 * t, 140.0 - 100.0 * t);
        format!("rgb({r:.0},{g:.0},{b:.0})")
    };
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{:.0}\" height=\"{:.0}\" font-family=\"sans-serif\" font-size=\"11\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
        left + side + 40.0,
        top + side + 60.0
    );
    let scale = if log { format!("log10 {lo:.2} to {hi:.2}") } else { format!("{lo:.3} to {hi:.3}") };
    let _ = writeln!(s, "<text x=\"10\" y=\"20\" font-weight=\"bold\">{what}: a row a demonstration, a column the scene it was planned for</text>");
    let _ = writeln!(s, "<text x=\"10\" y=\"38\">dark to yellow: {scale}; grey: no plan</text>");
    for (k, v) in values.iter().enumerate() {
        let (i, j) = (k / n, k % n);
        let fill = v.map_or("#ccc".to_string(), colour);
        let _ = writeln!(
            s,
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{cell:.1}\" height=\"{cell:.1}\" fill=\"{fill}\"/>",
            left + j as f64 * cell,
            top + i as f64 * cell
        );
    }
    let mut k = 0;
    while k < n {
        let e = &demos[k].experiment;
        let end = (k..n).find(|&m| &demos[m].experiment != e).unwrap_or(n);
        let (a, b) = (k as f64 * cell, end as f64 * cell);
        let _ = writeln!(s, "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>", left - 6.0, top + (a + b) / 2.0 + 4.0, xml_escape(e));
        if k > 0 {
            let _ = writeln!(s, "<path d=\"M{left:.1} {:.1}h{side:.1}M{:.1} {top:.1}v{side:.1}\" stroke=\"white\" stroke-width=\"1.5\"/>", top + a, left + a);
        }
        k = end;
    }
    s.push_str("</svg>\n");
    s
}
