//! `mimic plan`: a template's movement planned for a new scene.

use std::path::PathBuf;

use clap::Args;

use crate::files::{plan_csv, plan_json, TaskFile, TemplateFile};
use crate::plan::{correspond, Plan, Planner, Problem};

/// Plans a demonstrated movement for a new scene.
///
/// Control points are the task's features matched by name to the template's, plus the pair
/// (template start -> task start). Writes the plan as JSON (to stdout unless -o) and prints a
/// one-line summary on stderr. Exits 1 with one line on stderr naming the file, field and
/// index when an input is wrong or a forced waypoint cannot be met.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// Template file (JSON). Repeat it to choose among several demonstrations of one action:
    /// the one with most matched features wins, then least bending energy, then least affine
    /// distortion (|log scale| + |rotation|).
    #[arg(long, required = true, value_name = "T.json")]
    pub template: Vec<PathBuf>,
    /// Task file (JSON): start, features, forced waypoints, planner parameters.
    #[arg(long, value_name = "K.json")]
    pub task: PathBuf,
    /// Write the plan JSON here instead of stdout (atomically: temp file, fsync, rename).
    #[arg(short, long, value_name = "PLAN.json")]
    pub output: Option<PathBuf>,
    /// Also write the planned path as CSV (header x,y or x,y,z).
    #[arg(long, value_name = "PLAN.csv")]
    pub csv: Option<PathBuf>,
}

struct Loaded {
    path: String,
    file: TemplateFile,
}

pub fn run(args: PlanArgs) -> Result<(), String> {
    let task_name = args.task.display().to_string();
    let task = TaskFile::parse(&task_name, &super::read_text(&args.task)?).map_err(|e| e.to_string())?;
    let mut templates = Vec::with_capacity(args.template.len());
    for path in &args.template {
        let name = path.display().to_string();
        let file = TemplateFile::parse(&name, &super::read_text(path)?).map_err(|e| e.to_string())?;
        if file.dim != task.dim {
            return Err(format!("{name}: dim: {} but task {task_name} has dim {}", file.dim, task.dim));
        }
        templates.push(Loaded { path: name, file });
    }
    let (json, csv) = match task.dim {
        2 => plan_dim::<2>(&templates, &task, &task_name),
        _ => plan_dim::<3>(&templates, &task, &task_name),
    }?;
    match &args.output {
        Some(path) => super::write_atomic(path, &json)?,
        None => print!("{json}"),
    }
    if let Some(path) = &args.csv {
        super::write_atomic(path, &csv)?;
    }
    Ok(())
}

/// Plans every template, picks the best, and returns its plan as JSON and CSV.
fn plan_dim<const D: usize>(templates: &[Loaded], task: &TaskFile, task_name: &str) -> Result<(String, String), String> {
    let task = task.typed::<D>(task_name).map_err(|e| e.to_string())?;
    let mut candidates = Vec::with_capacity(templates.len());
    let mut matched = vec![false; task.features.len()];
    for loaded in templates {
        let template = loaded.file.typed::<D>(&loaded.path).map_err(|e| e.to_string())?;
        let (controls, unmatched) = correspond(&template.features, &task.features);
        for (i, m) in matched.iter_mut().enumerate() {
            *m |= !unmatched.contains(&i);
        }
        candidates.push((loaded, template, controls));
    }
    if let Some(i) = matched.iter().position(|m| !m) {
        let whose = if templates.len() == 1 { "the template's" } else { "any template's" };
        return Err(format!("{task_name}: features[{i}].name: {:?} matches none of {whose} features", task.features[i].name));
    }

    let mut planner = Planner::<D>::default();
    let mut best: Option<(usize, &Loaded, &str, Plan<D>)> = None;
    let mut failures = Vec::new();
    for (loaded, template, controls) in &candidates {
        let problem = Problem { template: &template.path, start: task.start, features: controls, waypoints: &task.waypoints, params: task.params };
        match planner.plan(&problem) {
            Ok(plan) => {
                let pairs = controls.len();
                if best.as_ref().is_none_or(|b| better(pairs, &plan, b.0, &b.3)) {
                    best = Some((pairs, loaded, &template.name, plan));
                }
            }
            Err(e) => failures.push(format!("{task_name}: cannot plan template {}: {e}", loaded.path)),
        }
    }
    let Some((pairs, loaded, name, plan)) = best else {
        return Err(failures.join("; "));
    };
    for f in &failures {
        eprintln!("mimic plan: skipped: {f}");
    }
    eprintln!(
        "mimic plan: {} ({name:?}): {} points, {} warp through {} control points ({pairs} matched features), bending energy {:.4}, {} adjustment(s), cost {:.3}",
        loaded.path,
        plan.path.len(),
        plan.warp.kind.as_str(),
        plan.warp.control_points,
        plan.warp.bending_energy,
        plan.adjustments,
        plan.cost,
    );
    Ok((plan_json(name, &plan), plan_csv(&plan.path)))
}

/// The selection rule between templates: most matched features, then least bending
/// energy, then least affine distortion.
fn better<const D: usize>(pairs: usize, plan: &Plan<D>, best_pairs: usize, best: &Plan<D>) -> bool {
    let key = |p: usize, plan: &Plan<D>| (std::cmp::Reverse(p), plan.warp.bending_energy, plan.warp.affine_distortion);
    let (a, b) = (key(pairs, plan), key(best_pairs, best));
    a.partial_cmp(&b) == Some(std::cmp::Ordering::Less)
}
