//! `mimic replay DIR`: a recording in yarpdatadumper's layout written to a port
//! at the pace it was recorded, by default into a daemon that stands its
//! `tracks:i` in for its cameras.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use clap::Args;
use mimic_protocol::name::NameServer;
use mimic_protocol::port::{Port, PortOptions};

use crate::files::dump;

/// Play a recording (DIR/info.log and DIR/data.log, as mimic record or yarpdatadumper wrote it) into a port.
#[derive(Debug, Args)]
#[command(long_about = "Play a recording (DIR/info.log and DIR/data.log, as mimic record or yarpdatadumper\n\
    wrote it) into a port, at the pace of its stamps.\n\n\
    A daemon started with --cameras.transport tracks takes the tracks on <name>/tracks:i in\n\
    place of its cameras, so that a session recorded from its tracks:o runs again as it ran:\n\
    start the daemon, send it `learn` or `do`, then replay. DIR may also be a dataset folder\n\
    with one recording in it, as yarpdataplayer opens them.")]
pub struct ReplayArgs {
    /// The recording's folder (info.log and data.log), or a dataset folder holding one.
    pub dir: PathBuf,
    /// The port to write to.
    #[arg(long, default_value = "/mimic/tracks:i")]
    pub to: String,
    /// The name of the port to open.
    #[arg(long, default_value = "/mimic/replay")]
    pub name: String,
    /// How many times as fast as recorded; 0: as fast as the reader takes them.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// How long to wait for the port to write to, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub wait: f64,
    /// The name server as HOST:PORT; default: the one YARP's configuration names.
    #[arg(long, value_name = "HOST:PORT")]
    pub name_server: Option<String>,
}

/// The longest gap between two messages that is kept: a stamp that jumps further
/// (a clock set mid-recording, a hand-edited line) is played this long after the one before.
const MAX_GAP: f64 = 10.0;
/// The longest replay and wait accepted, seconds (a day).
const LONGEST: f64 = 86_400.0;

pub fn run(a: ReplayArgs) -> Result<(), String> {
    if !(a.speed >= 0.0 && a.speed.is_finite()) {
        return Err(format!("--speed {}: 0 or more", a.speed));
    }
    if !(a.wait >= 0.0 && a.wait <= LONGEST) {
        return Err(format!("--wait {:?}: 0 to {LONGEST} seconds", a.wait));
    }
    let dir = recording_in(&a.dir)?;
    let (data, stamps) = read(&dir)?;
    let lines = index(&dir, &data, stamps)?;
    let (at, long_gap) = schedule(&lines);
    let total = at.iter().copied().fold(0.0f64, f64::max) / a.speed;
    if a.speed > 0.0 && total > LONGEST {
        return Err(format!("--speed {:?}: the replay would take {total:.1e} s, over a day", a.speed));
    }
    if let Some((i, gap)) = long_gap {
        let gap = if gap < 1e6 { format!("{gap:.1}") } else { format!("{gap:.1e}") };
        eprintln!("mimic replay: a gap of {gap} s before message {}: played {MAX_GAP} s after the one before, as every gap over {MAX_GAP} s", i + 1);
    }
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().map_err(|e| format!("cannot start the network runtime: {e}"))?;
    rt.block_on(async {
        let ns = NameServer::locate(a.name_server.as_deref(), None).map_err(|e| e.to_string())?;
        let (port, _inbox) = Port::open(&a.name, ns.clone(), PortOptions::default()).await.map_err(|e| e.to_string())?;
        let connected = connect(&port, &ns, &a.to, Duration::from_secs_f64(a.wait)).await;
        if let Err(e) = connected {
            let _ = port.close().await;
            return Err(e);
        }
        eprintln!("mimic replay: {} messages from {} into {}", lines.len(), dir.display(), a.to);
        let started = Instant::now();
        let mut sent = 0;
        let play = async {
            for (&(_, line), t) in lines.iter().zip(&at) {
                if a.speed > 0.0 {
                    // stamps that go back in time are sent at once
                    tokio::time::sleep_until((started + Duration::from_secs_f64((t / a.speed).max(0.0))).into()).await;
                }
                // parsed again as it goes: the whole recording as values would take tens of times its text
                let Ok(e) = dump::parse_data_line(line, stamps) else { continue };
                port.write_waiting(&e.bottle).await;
                sent += 1;
                if port.output_count() == 0 {
                    return Err(format!("{} closed the connection after {sent} of {} messages", a.to, lines.len()));
                }
            }
            Ok(())
        };
        let end = tokio::select! {
            r = play => r.map(|_| "the recording ended"),
            w = mimic_protocol::signal::ctrl_c_or_term() => Ok(w),
        };
        let closed = port.close().await.map_err(|e| e.to_string());
        let why = end?;
        eprintln!("mimic replay: done in {:.1} s ({why})", started.elapsed().as_secs_f64());
        closed
    })
}

/// When each line is played, seconds from the first, by its stamp: a stamp that
/// goes back is played at once, and a gap over [`MAX_GAP`] is shortened to it. The
/// first such gap comes back too (the line it comes before, and how long it was).
fn schedule(lines: &[(f64, &str)]) -> (Vec<f64>, Option<(usize, f64)>) {
    let mut at = Vec::with_capacity(lines.len());
    let (mut t, mut first_long) = (0.0f64, None);
    for (i, (stamp, _)) in lines.iter().enumerate() {
        if i > 0 {
            let gap = stamp - lines[i - 1].0;
            if gap > MAX_GAP && first_long.is_none() {
                first_long = Some((i, gap));
            }
            t += gap.min(MAX_GAP);
        }
        at.push(t);
    }
    (at, first_long)
}

/// `dir` itself when it holds a recording, else its one sub-folder that does.
fn recording_in(dir: &Path) -> Result<PathBuf, String> {
    if dir.join("data.log").is_file() {
        return Ok(dir.to_path_buf());
    }
    let subs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("data.log").is_file())
        .collect();
    match subs.as_slice() {
        [one] => Ok(one.clone()),
        [] => Err(format!("{}: no data.log in it or in a folder in it", dir.display())),
        many => Err(format!("{}: {} recordings in it; name one", dir.display(), many.len())),
    }
}

/// The recording's data (its bytes: a line that is not UTF-8 is one bad line, not
/// a bad file) and the stamps each line carries.
fn read(dir: &Path) -> Result<(Vec<u8>, usize), String> {
    let info = dump::parse_info(&super::read_text(&dir.join("info.log"))?).map_err(|e| format!("{}: {e}", dir.join("info.log").display()))?;
    if info.kind != "Bottle" {
        return Err(format!("{}: a recording of {}, and only Bottles are replayed", dir.join("info.log").display(), info.kind));
    }
    let path = dir.join("data.log");
    let mut data = std::fs::read(&path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    if data.starts_with("\u{feff}".as_bytes()) {
        data.drain(..3);
    }
    Ok((data, info.stamps))
}

/// Of each good line of `data`, its stamp and the line; broken lines are reported
/// and skipped. A last line with no newline was cut short (a recorder killed while
/// writing it): its Bottle may lack what followed, so it is not sent.
fn index<'a>(dir: &Path, data: &'a [u8], stamps: usize) -> Result<Vec<(f64, &'a str)>, String> {
    let mut entries = Vec::new();
    let mut broken = 0;
    let count = data.split(|&b| b == b'\n').count();
    for (i, bytes) in data.split(|&b| b == b'\n').enumerate() {
        let line = std::str::from_utf8(bytes).map(|l| l.strip_suffix('\r').unwrap_or(l));
        if line.is_ok_and(|l| l.trim().is_empty()) {
            continue;
        }
        let parsed = match line {
            Err(e) => Err(format!("not UTF-8 text (byte {} of the line)", e.valid_up_to() + 1)),
            Ok(_) if i + 1 == count => Err("no newline at its end: the recording was cut short in it".to_string()),
            Ok(l) => dump::parse_data_line(l, stamps).map(|e| (e.stamp, l)),
        };
        match parsed {
            Ok(entry) => entries.push(entry),
            Err(e) => {
                broken += 1;
                if broken <= 5 {
                    eprintln!("mimic replay: {}:{}: {e}; skipped", dir.join("data.log").display(), i + 1);
                }
            }
        }
    }
    if broken > 5 {
        eprintln!("mimic replay: {broken} broken lines skipped in all");
    }
    if entries.is_empty() {
        return Err(format!("{}: no message to replay", dir.join("data.log").display()));
    }
    Ok(entries)
}

/// Connects `port` to `to`, waiting up to `wait` for `to` to appear.
async fn connect(port: &Port, ns: &NameServer, to: &str, wait: Duration) -> Result<(), String> {
    let deadline = Instant::now() + wait;
    loop {
        match ns.query(to).await {
            Ok(_) => return port.connect(to).await.map(|_| ()).map_err(|e| format!("cannot connect to {to}: {e}")),
            Err(_) if Instant::now() < deadline => tokio::time::sleep(Duration::from_millis(100)).await,
            Err(e) => return Err(format!("{to}: {e} (is a daemon running with --cameras.transport tracks?)")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_that_are_not_text_or_were_cut_short_are_skipped_alone() {
        let data = b"0 1.0 (hand 1 2)\r\n\n1 2.0 (hand \xff 2)\n2 3.0 (hand 5 6)\n3 4.0 (hand 7 8) 12";
        let entries = index(Path::new("rec"), data, 1).expect("good lines");
        assert_eq!(entries, [(1.0, "0 1.0 (hand 1 2)"), (3.0, "2 3.0 (hand 5 6)")]);
        // a file that ends in its newline loses no line
        assert_eq!(index(Path::new("rec"), b"0 1.0 a\n1 2.0 b\n", 1).expect("lines").len(), 2);
        assert!(index(Path::new("rec"), b"\xfe\xff", 1).is_err_and(|e| e.contains("no message to replay")));
    }

    #[test]
    fn gaps_past_the_cap_are_shortened_and_stamps_that_go_back_sent_at_once() {
        let lines: Vec<(f64, &str)> = [5.0, 6.0, 5.5, 7.0, 1e10, 1e10 + 1.0, -5.0].iter().map(|&t| (t, "")).collect();
        assert_eq!(schedule(&lines), (vec![0.0, 1.0, 0.5, 2.0, 12.0, 13.0, 13.0 - (1e10 + 6.0)], Some((4, 1e10 - 7.0))));
    }
}
