//! The `mimic` command line: argument parsing and the glue between files and
//! the pure planner. `main` only calls [`run`].

mod daemon;
mod demo;
mod eval;
mod frames;
mod plan;
mod plot;
mod record;
mod replay;
mod score;
mod yarp;

use std::path::{Path, PathBuf};

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "mimic",
    version,
    about = "One-shot imitation of arm movements for YARP robots",
    long_about = "One-shot imitation of arm movements (Wu & Demiris, ICRA 2010).\n\n\
        A template is one demonstrated path with the scene's features; a task is a new scene.\n\
        `mimic plan` warps the template into the task through the features that match by name,\n\
        relaxes every warped point to nearby lattice points, takes the minimum-energy route and\n\
        adjusts it until it passes every forced waypoint. `mimic formats` prints the file formats."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    Plan(plan::PlanArgs),
    Plot(plot::PlotArgs),
    Score(score::ScoreArgs),
    Yarp(yarp::YarpArgs),
    Frames(frames::FramesArgs),
    Daemon(daemon::DaemonArgs),
    Demo(demo::DemoArgs),
    Eval(eval::EvalArgs),
    Record(record::RecordArgs),
    Replay(replay::ReplayArgs),
    /// Print the file formats (templates, tasks, plans, CSV paths) and exit.
    Formats,
}

/// Runs one command; the error is a single line for stderr.
pub fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        Command::Plan(args) => plan::run(args),
        Command::Plot(args) => plot::run(args),
        Command::Score(args) => score::run(args),
        Command::Yarp(args) => yarp::run(args),
        Command::Frames(args) => frames::run(args),
        Command::Daemon(args) => daemon::run(args),
        Command::Demo(args) => demo::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Record(args) => record::run(args),
        Command::Replay(args) => replay::run(args),
        Command::Formats => {
            print!("{}", include_str!("../../docs/files.md"));
            Ok(())
        }
    }
}

/// Text made safe inside SVG or XML.
fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn read_text(path: &Path) -> Result<String, String> {
    std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))
}

/// Writes through a temporary file in the same folder, so a reader never sees half a file.
fn write_atomic(path: &Path, contents: &str) -> Result<(), String> {
    use std::io::Write;
    let fail = |e: std::io::Error| format!("{}: cannot write: {e}", path.display());
    let name = path.file_name().ok_or_else(|| format!("{}: not a file name", path.display()))?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".{}.tmp", std::process::id()));
    let tmp: PathBuf = path.with_file_name(tmp_name);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(contents.as_bytes())?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(fail)
}
