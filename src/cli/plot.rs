//! `mimic plot`: a template and a task drawn as the paper's Fig. 4, as SVG: the
//! demonstration with its features; the new scene with its features, forced
//! waypoints and obstacles, the warped path, candidate clouds along it and the plan.

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::Args;

use super::xml_escape as escape;
use crate::files::RawParams;
use crate::plan::{correspond, Obstacle, Planner, Point, Problem, Shape, Units, Warp};

/// Draws a template and a task as SVG: the demonstrated path and its features on the
/// left; on the right the task's features, forced waypoints and obstacles, the path
/// warped through the final control points, the candidate clouds of some of its points
/// and the plan. 3-D files are drawn from above (x to the right, y up); images with y
/// down, as cameras see them.
///
/// Without --plan the task is planned here, as `mimic plan` would with this one
/// template; with --plan that file's path is drawn as the plan instead.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// Template file (JSON).
    #[arg(long, value_name = "T.json")]
    pub template: PathBuf,
    /// Task file (JSON).
    #[arg(long, value_name = "K.json")]
    pub task: PathBuf,
    /// A plan file (from `mimic plan`) to draw in place of planning here.
    #[arg(long, value_name = "P.json")]
    pub plan: Option<PathBuf>,
    /// Where to write the SVG.
    #[arg(short, long, value_name = "FIG.svg")]
    pub output: PathBuf,
    /// Candidate clouds drawn, spread evenly along the path.
    #[arg(long, default_value_t = 40, value_name = "N")]
    pub clouds: usize,
    /// As `mimic plan` takes them: the plot plans (and draws the clouds) with these.
    #[command(flatten)]
    pub params: super::plan::ParamFlags,
}

pub fn run(args: PlotArgs) -> Result<(), String> {
    let (task_name, task, templates, units) = super::plan::load(std::slice::from_ref(&args.template), &args.task)?;
    let given = match &args.plan {
        Some(path) => Some(read_plan(path, task.dim)?),
        None => None,
    };
    let svg = match task.dim {
        2 => figure::<2>(&templates[0], &task, &task_name, units, given.as_deref(), args.clouds, args.params.raw()),
        _ => figure::<3>(&templates[0], &task, &task_name, units, given.as_deref(), args.clouds, args.params.raw()),
    }?;
    super::write_atomic(&args.output, &svg)?;
    eprintln!("mimic plot: wrote {}", args.output.display());
    Ok(())
}

/// The path of a plan file (or any path `mimic score` reads), each point as its coordinates.
fn read_plan(path: &std::path::Path, dim: usize) -> Result<Vec<Vec<f64>>, String> {
    let name = path.display().to_string();
    let points = crate::files::read_points(&name, &super::read_text(path)?).map_err(|e| e.to_string())?;
    if points.dim != dim {
        return Err(format!("{name}: {}-D points, but the task is {dim}-D", points.dim));
    }
    Ok(points.coords)
}

/// What the figure draws, in the files' coordinates, projected to the drawing plane.
struct Scene {
    path: Vec<[f64; 2]>,
    features: Vec<(String, [f64; 2])>,
}

fn figure<const D: usize>(
    loaded: &super::plan::Loaded,
    task: &crate::files::TaskFile,
    task_name: &str,
    units: Units,
    given: Option<&[Vec<f64>]>,
    clouds: usize,
    overrides: RawParams,
) -> Result<String, String> {
    let template = loaded.file.typed::<D>(&loaded.path).map_err(|e| e.to_string())?;
    let task = task.typed::<D>(task_name, units, overrides).map_err(|e| e.to_string())?;
    let (features, _) = correspond(&template.features, &task.features);
    let problem = Problem { template: &template.path, start: task.start, features: &features, waypoints: &task.waypoints, params: task.params };
    let plan = Planner::<D>::default().plan_avoiding(&problem, &[], &task.obstacles).map_err(|e| format!("{task_name}: cannot plan: {e}"))?;
    let warp = Warp::fit(&plan.controls, task.params.lambda).map_err(|e| e.to_string())?;
    let warped: Vec<Point<D>> = template.path.iter().map(|m| warp.apply(m)).collect();
    let flat = |p: &Point<D>| [p[0], p[1]];
    let planned: Vec<[f64; 2]> = match given {
        Some(path) => path.iter().map(|p| [p[0], p[1]]).collect(),
        None => plan.path.iter().map(flat).collect(),
    };
    let demo = Scene { path: template.path.iter().map(flat).collect(), features: template.features.iter().map(|f| (f.name.clone(), flat(&f.pos))).collect() };
    let scene = Scene { path: planned, features: task.features.iter().map(|f| (f.name.clone(), flat(&f.pos))).collect() };
    let (r, h) = (task.params.relax_radius, task.params.lattice);
    let every = (warped.len() / clouds.max(1)).max(1);
    let candidates: Vec<[f64; 2]> = warped.iter().skip(every / 2).step_by(every).take(clouds).flat_map(|w| lattice_ball(w, r, h)).collect();
    let mut right = Drawing::default();
    right.paths.push((warped.iter().map(flat).collect(), "#888", true));
    right.dots = candidates;
    right.paths.push((scene.path.clone(), "#c0392b", false));
    right.waypoints = task.waypoints.iter().map(flat).collect();
    right.obstacles = task.obstacles.iter().map(outline).collect();
    // a close view where the plan is adjusted (the first waypoint) or halfway,
    // with every cloud in it: at the scene's scale a cloud is a speck
    let mid = plan.path.len() / 2;
    let centre = task.waypoints.first().map_or(flat(&plan.path[mid]), flat);
    let reach = 8.0 * r.max(h);
    let near = |p: &[f64; 2]| (p[0] - centre[0]).abs() <= reach && (p[1] - centre[1]).abs() <= reach;
    let mut zoom = Drawing { view: Some(([centre[0] - reach, centre[1] - reach], [centre[0] + reach, centre[1] + reach])), ..Drawing::default() };
    // each lattice point once, and the clouds thinned until they fit MAX_DOTS (a cloud at
    // r/h = 31 is 3,000 points, and a close up holds hundreds of clouds)
    let in_view: Vec<&Point<D>> = warped.iter().filter(|w| near(&flat(w))).collect();
    for stride in (0..).map(|k| 1usize << k) {
        let mut seen = std::collections::HashSet::new();
        zoom.dots = in_view.iter().step_by(stride).flat_map(|w| lattice_ball(w, r, h)).filter(|p| seen.insert((p[0].to_bits(), p[1].to_bits()))).collect();
        if zoom.dots.len() <= MAX_DOTS || stride >= in_view.len() {
            break;
        }
    }
    zoom.paths = right.paths.clone();
    zoom.waypoints = right.waypoints.clone();
    zoom.obstacles = right.obstacles.clone();
    let mut left = Drawing::default();
    left.paths.push((demo.path.clone(), "#2563eb", false));
    let y_down = units == Units::Px;
    let title = |what: &str| format!("{what} ({}{})", units.as_str(), if D == 3 { ", from above" } else { "" });
    let summary = format!(
        "{} warp through {} control points, {} adjustment(s), r = {r}, h = {h}{}",
        plan.warp.kind.as_str(),
        plan.warp.control_points,
        plan.adjustments,
        if given.is_some() { "; the plan drawn is the file's" } else { "" }
    );
    let close = format!("close up, {} x {}", 2.0 * reach, 2.0 * reach);
    Ok(svg(
        &[(title(&format!("demonstration: {}", template.name)), &demo, &left), (title("new scene"), &scene, &right), (title(&close), &scene, &zoom)],
        &summary,
        y_down,
    ))
}

/// The most candidate points a close up draws.
const MAX_DOTS: usize = 20_000;

/// The lattice points within `r` of `w`, projected.
fn lattice_ball<const D: usize>(w: &Point<D>, r: f64, h: f64) -> Vec<[f64; 2]> {
    let n = (r / h).ceil() as i64;
    let centre: [i64; D] = std::array::from_fn(|d| (w[d] / h).round() as i64);
    let mut out = Vec::new();
    let mut k = [-n; D];
    loop {
        let p = Point::<D>::from_fn(|d, _| (centre[d] + k[d]) as f64 * h);
        if (p - w).norm() <= r {
            out.push([p[0], p[1]]);
        }
        // the next offset, odometer style
        let mut d = 0;
        while d < D && k[d] == n {
            k[d] = -n;
            d += 1;
        }
        if d == D {
            return out;
        }
        k[d] += 1;
    }
}

/// An obstacle as outlines: its shape and, dashed, its shape grown by the margin.
fn outline<const D: usize>(o: &Obstacle<D>) -> Vec<(Vec<[f64; 2]>, bool)> {
    let c = [o.centre[0], o.centre[1]];
    let ring = |r: f64| (0..=48).map(|i| std::f64::consts::TAU * i as f64 / 48.0).map(|a| [c[0] + r * a.cos(), c[1] + r * a.sin()]).collect();
    match o.shape {
        Shape::Ball { radius } => vec![(ring(radius), false), (ring(radius + o.margin), true)],
        Shape::Box { half, rotation } => {
            // every edge of the box (corners differing in one axis), projected
            let edges = |grow: f64, dashed: bool| {
                let corner = |bits: usize| o.centre + rotation * Point::<D>::from_fn(|d, _| if bits >> d & 1 == 1 { half[d] + grow } else { -half[d] - grow });
                let mut out = Vec::new();
                for a in 0..1usize << D {
                    for d in 0..D {
                        let b = a | 1 << d;
                        if b != a {
                            let (p, q) = (corner(a), corner(b));
                            out.push((vec![[p[0], p[1]], [q[0], q[1]]], dashed));
                        }
                    }
                }
                out
            };
            let mut all = edges(0.0, false);
            all.extend(edges(o.margin, true));
            all
        }
    }
}

#[derive(Default)]
struct Drawing {
    /// The part of the plane shown (lowest and highest corner); all of it when `None`.
    view: Option<([f64; 2], [f64; 2])>,
    /// (points, colour, dashed)
    paths: Vec<(Vec<[f64; 2]>, &'static str, bool)>,
    dots: Vec<[f64; 2]>,
    waypoints: Vec<[f64; 2]>,
    obstacles: Vec<Vec<(Vec<[f64; 2]>, bool)>>,
}

const PANEL: f64 = 460.0;

fn svg(panels: &[(String, &Scene, &Drawing)], summary: &str, y_down: bool) -> String {
    let (width, height) = (PANEL * panels.len() as f64 + 20.0, PANEL + 110.0);
    let mut out = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\" viewBox=\"0 0 {width:.0} {height:.0}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    );
    for (i, (title, scene, drawing)) in panels.iter().enumerate() {
        let all = scene
            .path
            .iter()
            .chain(scene.features.iter().map(|f| &f.1))
            .chain(&drawing.dots)
            .chain(&drawing.waypoints)
            .chain(drawing.paths.iter().flat_map(|p| &p.0))
            .chain(drawing.obstacles.iter().flatten().flat_map(|o| &o.0));
        let fitted =
            all.fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(lo, hi), p| ([lo[0].min(p[0]), lo[1].min(p[1])], [hi[0].max(p[0]), hi[1].max(p[1])]));
        let (lo, hi) = drawing.view.unwrap_or(fitted);
        let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-9);
        // room on the right for the labels
        let (x0, inner) = (10.0 + PANEL * i as f64, PANEL - 90.0);
        let scale = inner / span;
        let at = |p: &[f64; 2]| {
            let x = x0 + 20.0 + (p[0] - lo[0]) * scale;
            let y = if y_down { (p[1] - lo[1]) * scale } else { (hi[1] - p[1]) * scale };
            (x, 50.0 + y)
        };
        let _ = writeln!(out, "<text x=\"{x0:.1}\" y=\"24\" font-weight=\"bold\">{}</text>", escape(title));
        let frame = format!("x=\"{:.1}\" y=\"40\" width=\"{:.1}\" height=\"{:.1}\"", x0 + 10.0, inner + 70.0, inner + 20.0);
        let _ = writeln!(
            out,
            "<clipPath id=\"panel{i}\"><rect {frame}/></clipPath><rect {frame} fill=\"none\" stroke=\"#ddd\"/>\n<g clip-path=\"url(#panel{i})\">"
        );
        for obstacle in &drawing.obstacles {
            for (line, dashed) in obstacle {
                let dash = if *dashed { " stroke-dasharray=\"3 3\"" } else { " fill-opacity=\"0.25\"" };
                let _ = writeln!(out, "<path d=\"{}\" fill=\"{}\" stroke=\"#7c3aed\"{dash}/>", polyline(line, at), if *dashed { "none" } else { "#c4b5fd" });
            }
        }
        for d in &drawing.dots {
            let (x, y) = at(d);
            let _ = writeln!(out, "<circle cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"1.2\" fill=\"#9ca3af\"/>");
        }
        for (line, colour, dashed) in &drawing.paths {
            let dash = if *dashed { " stroke-dasharray=\"5 3\"" } else { "" };
            let _ = writeln!(out, "<path d=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.8\"{dash}/>", polyline(line, at));
        }
        if let Some(start) = scene.path.first() {
            let (x, y) = at(start);
            let _ = writeln!(out, "<circle cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"5\" fill=\"none\" stroke=\"#111\" stroke-width=\"1.5\"/>");
        }
        for (name, p) in &scene.features {
            let (x, y) = at(p);
            let _ = writeln!(
                out,
                "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"8\" height=\"8\" fill=\"#16a34a\"/><text x=\"{:.1}\" y=\"{:.1}\" fill=\"#166534\">{}</text>",
                x - 4.0,
                y - 4.0,
                x + 7.0,
                y - 6.0,
                escape(name)
            );
        }
        for (j, p) in drawing.waypoints.iter().enumerate() {
            let (x, y) = at(p);
            let _ = writeln!(
                out,
                "<path d=\"M{x:.1} {:.1}L{:.1} {y:.1}L{x:.1} {:.1}L{:.1} {y:.1}Z\" fill=\"#f59e0b\" stroke=\"#92400e\"/><text x=\"{:.1}\" y=\"{:.1}\" fill=\"#92400e\">w{j}</text>",
                y - 7.0,
                x + 7.0,
                y + 7.0,
                x - 7.0,
                x + 9.0,
                y + 4.0
            );
        }
        out.push_str("</g>\n");
    }
    let legend: [(&str, &str); 8] = [
        ("demonstration", "#2563eb"),
        ("warped path", "#888"),
        ("candidate clouds", "#9ca3af"),
        ("plan", "#c0392b"),
        ("feature", "#16a34a"),
        ("forced waypoint", "#f59e0b"),
        ("obstacle (dashed: margin)", "#7c3aed"),
        ("start (circle)", "#111"),
    ];
    for (k, (label, colour)) in legend.iter().enumerate() {
        let (x, y) = (20.0 + 260.0 * (k % 4) as f64, PANEL + 40.0 + 20.0 * (k / 4) as f64);
        let _ = writeln!(
            out,
            "<rect x=\"{x:.0}\" y=\"{:.0}\" width=\"24\" height=\"4\" fill=\"{colour}\"/><text x=\"{:.0}\" y=\"{:.0}\">{label}</text>",
            y - 2.0,
            x + 30.0,
            y + 4.0
        );
    }
    let _ = writeln!(out, "<text x=\"20\" y=\"{:.0}\" fill=\"#444\">{}</text>", PANEL + 95.0, escape(summary));
    out.push_str("</svg>\n");
    out
}

fn polyline(points: &[[f64; 2]], at: impl Fn(&[f64; 2]) -> (f64, f64)) -> String {
    let mut d = String::with_capacity(points.len() * 14);
    for (n, p) in points.iter().enumerate() {
        let (x, y) = at(p);
        let _ = write!(d, "{}{x:.1} {y:.1}", if n == 0 { "M" } else { "L" });
    }
    d
}
