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

/// Text made safe inside SVG or XML. Control characters, which XML 1.0 does not
/// allow even escaped, become U+FFFD.
/// Runs `raise` at Ctrl-C or SIGTERM, watched by a thread of its own: for the
/// loops that must end by their own way out (leaving no iceoryx2 node, name or
/// child process behind), not be killed mid-way.
fn on_signal(raise: impl FnOnce() + Send + 'static) {
    std::thread::spawn(move || {
        let Ok(rt) = tokio::runtime::Builder::new_current_thread().enable_all().build() else { return };
        rt.block_on(mimic_protocol::signal::ctrl_c_or_term());
        raise();
    });
}

fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\t' | '\n' | '\r' => out.push(c),
            c if c.is_control() || c == '\u{fffe}' || c == '\u{ffff}' => out.push('\u{fffd}'),
            c => out.push(c),
        }
    }
    out
}

/// A file's text, without the byte-order mark some editors put first.
fn read_text(path: &Path) -> Result<String, String> {
    let mut text = std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    if text.starts_with('\u{feff}') {
        text.drain(..'\u{feff}'.len_utf8());
    }
    Ok(text)
}

/// Writes through a temporary file in the same folder, so a reader never sees half a file.
/// A link is written through to the file it names, and what is not a plain file (a
/// terminal, `/dev/stdout`, a pipe) is written to as it is: neither is ever replaced.
fn write_atomic(path: &Path, contents: &str) -> Result<(), String> {
    use std::io::Write;
    let fail = |e: std::io::Error| format!("{}: cannot write: {e}", path.display());
    let target = match std::fs::metadata(path) {
        Ok(m) if !m.is_file() => return std::fs::write(path, contents).map_err(fail),
        Ok(_) => std::fs::canonicalize(path).map_err(fail)?,
        // a link to nothing yet: the file it names is made
        Err(_) if path.is_symlink() => return std::fs::write(path, contents).map_err(fail),
        Err(_) => path.to_path_buf(),
    };
    let path = target.as_path();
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
