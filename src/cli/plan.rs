//! `mimic plan`: a template's movement planned for a new scene.

use std::path::PathBuf;

use clap::Args;

use crate::files::{plan_csv, plan_json, PlanMeta, RawParams, TaskFile, TemplateFile};
use crate::plan::{correspond, review, Plan, Planner, Problem, Units};

/// Plans a demonstrated movement for a new scene.
///
/// Control points are the task's features matched by name to the template's, plus the pair
/// (template start -> task start). Writes the plan as JSON (to stdout unless -o) and prints a
/// one-line summary on stderr. Exits 1 with one line on stderr naming the file, field and
/// index when an input is wrong or a forced waypoint cannot be met.
///
/// Planner settings come from the defaults of the files' units, then the task's "params",
/// then these options. Defaults: in pixels (2-D) relax radius 2 px over a 1 px lattice, the
/// paper's; in metres (3-D) 0.005 m over 0.0025 m; in millimetres 5 over 2.5. A lattice
/// coarser than 1/8 of the warped path, or a radius over 1/4 of it, is refused.
///
/// Warnings (a template feature missing from the task, a waypoint or the plan far outside the
/// scene) go to stderr and into the plan's "warnings"; --strict makes them errors.
/// `mimic formats` prints the file formats.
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
    /// Also write the planned path as CSV (header t,x,y or t,x,y,z; no t when the template
    /// has no timing).
    #[arg(long, value_name = "PLAN.csv")]
    pub csv: Option<PathBuf>,
    #[command(flatten)]
    pub params: ParamFlags,
    /// Make every warning an error (exit 1), as the daemon plans.
    #[arg(long)]
    pub strict: bool,
}

/// The planner's parameters given on the command line, over the task's own.
#[derive(Debug, Args, Clone, Copy, Default)]
pub struct ParamFlags {
    /// r, in the files' units: a point's candidates are the lattice points within r of its
    /// warped position. Default 2 px, 0.005 m, 5 mm.
    #[arg(long, value_name = "R", allow_negative_numbers = true)]
    pub relax_radius: Option<f64>,
    /// h, in the files' units: the candidate lattice's spacing; (2r/h + 1)^dim may not pass
    /// 4096. Default 1 px, 0.0025 m, 2.5 mm.
    #[arg(long, value_name = "H", allow_negative_numbers = true)]
    pub lattice: Option<f64>,
    /// Thin-plate-spline regularisation (>= 0); 0 passes exactly through the control points.
    /// Default 0.
    #[arg(long, value_name = "L", allow_negative_numbers = true)]
    pub lambda: Option<f64>,
    /// How close the path must pass each forced waypoint, in the files' units. Default: r.
    #[arg(long, value_name = "D", allow_negative_numbers = true)]
    pub waypoint_tolerance: Option<f64>,
}

impl ParamFlags {
    pub fn raw(self) -> RawParams {
        RawParams { relax_radius: self.relax_radius, lattice: self.lattice, lambda: self.lambda, waypoint_tolerance: self.waypoint_tolerance }
    }
}

pub(super) struct Loaded {
    pub path: String,
    pub file: TemplateFile,
}

/// Reads a task and its templates, checks that they agree on dimension, units and
/// frame, and works out the units they are in.
pub(super) fn load(template_paths: &[PathBuf], task_path: &std::path::Path) -> Result<(String, TaskFile, Vec<Loaded>, Units), String> {
    let task_name = task_path.display().to_string();
    let task = TaskFile::parse(&task_name, &super::read_text(task_path)?).map_err(|e| e.to_string())?;
    let mut templates = Vec::with_capacity(template_paths.len());
    for path in template_paths {
        let name = path.display().to_string();
        let file = TemplateFile::parse(&name, &super::read_text(path)?).map_err(|e| e.to_string())?;
        if file.dim != task.dim {
            return Err(format!("{name}: dim: {} but task {task_name} has dim {}", file.dim, task.dim));
        }
        if let (Some(a), Some(b)) = (file.declared_units(), task.declared_units()) {
            if a != b {
                return Err(format!("{name}: units: {a} but task {task_name} is in {b}"));
            }
        }
        if let (Some(a), Some(b)) = (file.frame(), task.frame.as_deref()) {
            if a != b {
                return Err(format!("{name}: frame: {a:?} but task {task_name} is in frame {b:?}"));
            }
        }
        templates.push(Loaded { path: name, file });
    }
    let declared = task.declared_units().or_else(|| templates.iter().find_map(|t| t.file.declared_units()));
    let units = declared.and_then(Units::parse).unwrap_or(Units::default_for(task.dim));
    Ok((task_name, task, templates, units))
}

pub fn run(args: PlanArgs) -> Result<(), String> {
    // Refuse a folder that is not there before planning, not after.
    for out in args.output.iter().chain(&args.csv) {
        let dir = out.parent().filter(|d| !d.as_os_str().is_empty());
        if let Some(dir) = dir.filter(|d| !d.is_dir()) {
            return Err(format!("{}: the folder {} does not exist", out.display(), dir.display()));
        }
    }
    let (task_name, task, templates, units) = load(&args.template, &args.task)?;
    let overrides = args.params.raw();
    let planned = match task.dim {
        2 => plan_dim::<2>(&templates, &task, &task_name, units, overrides),
        _ => plan_dim::<3>(&templates, &task, &task_name, units, overrides),
    }?;
    for w in &planned.warnings {
        eprintln!("mimic plan: warning: {w}");
    }
    if args.strict && !planned.warnings.is_empty() {
        return Err(format!("--strict: {} warning(s), the first: {}", planned.warnings.len(), planned.warnings[0]));
    }
    match &args.output {
        Some(path) => super::write_atomic(path, &planned.json)?,
        None => print!("{}", planned.json),
    }
    if let Some(path) = &args.csv {
        super::write_atomic(path, &planned.csv)?;
    }
    eprintln!("mimic plan: {}", planned.summary);
    Ok(())
}

/// A plan ready to write: its JSON and CSV, the summary line and the warnings.
struct Planned {
    json: String,
    csv: String,
    summary: String,
    warnings: Vec<String>,
}

/// Plans every template, picks the best, and returns its plan as JSON and CSV.
fn plan_dim<const D: usize>(templates: &[Loaded], task: &TaskFile, task_name: &str, units: Units, overrides: RawParams) -> Result<Planned, String> {
    let task_frame = task.frame.as_deref();
    let task = task.typed::<D>(task_name, units, overrides).map_err(|e| e.to_string())?;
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
        let names: Vec<&str> = candidates.iter().flat_map(|c| c.1.features.iter().map(|f| f.name.as_str())).collect();
        return Err(unmatched_feature(task_name, i, &task.features[i].name, &names, templates.len()));
    }

    let mut planner = Planner::<D>::default();
    let mut best: Option<(usize, usize, Plan<D>)> = None;
    let mut failures = Vec::new();
    for (k, (loaded, template, controls)) in candidates.iter().enumerate() {
        let problem = Problem { template: &template.path, start: task.start, features: controls, waypoints: &task.waypoints, params: task.params };
        match planner.plan_avoiding(&problem, &[], &task.obstacles) {
            Ok(plan) => {
                let pairs = controls.len();
                if best.as_ref().is_none_or(|b| better(pairs, &plan, b.0, &b.2)) {
                    best = Some((pairs, k, plan));
                }
            }
            Err(e) => failures.push(format!("{task_name}: cannot plan template {}: {e}", loaded.path)),
        }
    }
    let Some((pairs, k, plan)) = best else {
        return Err(failures.join("; "));
    };
    for f in &failures {
        eprintln!("mimic plan: skipped: {f}");
    }
    let (loaded, template, _) = &candidates[k];
    let warnings: Vec<String> =
        review(&template.path, &template.features, &task.features, &task.start, &task.waypoints, &plan).iter().map(ToString::to_string).collect();
    let summary = format!(
        "{} ({:?}): {} points in {}, {} warp through {} control points ({pairs} matched features), bending energy {:.4}, {} adjustment(s), cost {:.4}",
        loaded.path,
        template.name,
        plan.path.len(),
        units.as_str(),
        plan.warp.kind.as_str(),
        plan.warp.control_points,
        plan.warp.bending_energy,
        plan.adjustments,
        plan.cost,
    );
    let frame = template.frame.as_deref().or(task_frame);
    let meta = PlanMeta { template: &template.name, units, frame, timing: &template.timing, warnings: &warnings };
    Ok(Planned { json: plan_json(&meta, &plan), csv: plan_csv(&plan.path, &template.timing), summary, warnings })
}

/// A task feature no template has: the template's names and the nearest of them.
fn unmatched_feature(task_name: &str, i: usize, name: &str, names: &[&str], templates: usize) -> String {
    let whose = if templates == 1 { "the template's" } else { "any template's" };
    let nearest = names.iter().min_by_key(|n| crate::files::edit_distance(name, n));
    let hint = match nearest {
        // quoted as the task's name is: a name may hold control characters, which reach a terminal raw
        Some(n) => format!(" ({}); the nearest is {n:?}", names.iter().map(|n| format!("{n:?}")).collect::<Vec<_>>().join(", ")),
        None => " (the template has no features)".to_string(),
    };
    format!("{task_name}: features[{i}].name: {name:?} matches none of {whose} features{hint}")
}

/// The selection rule between templates: most matched features, then least bending
/// energy, then least affine distortion.
fn better<const D: usize>(pairs: usize, plan: &Plan<D>, best_pairs: usize, best: &Plan<D>) -> bool {
    let key = |p: usize, plan: &Plan<D>| (std::cmp::Reverse(p), plan.warp.bending_energy, plan.warp.affine_distortion);
    let (a, b) = (key(pairs, plan), key(best_pairs, best));
    a.partial_cmp(&b) == Some(std::cmp::Ordering::Less)
}
