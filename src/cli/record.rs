//! `mimic record DIR`: what a port writes (by default the daemon's tracks),
//! kept in yarpdatadumper's layout so that yarpdataplayer plays it back, and
//! `mimic replay` feeds it to a daemon in place of its cameras.

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use clap::Args;
use mimic_protocol::admin;
use mimic_protocol::bottle::Limits;
use mimic_protocol::latency::now;
use mimic_protocol::name::NameServer;
use mimic_protocol::port::{Port, PortOptions};

use crate::files::dump;

/// Record what a port writes into DIR/info.log and DIR/data.log, as yarpdatadumper does.
#[derive(Debug, Args)]
#[command(long_about = "Record what a port writes into DIR/info.log and DIR/data.log, as yarpdatadumper does.\n\n\
    Each message is a line: its envelope's count and time (or -1 and the time it arrived, s),\n\
    then the Bottle in YARP's text form. yarpdataplayer plays DIR back (open the folder\n\
    above it); `mimic replay DIR` feeds it to a daemon started with --cameras.transport tracks.\n\
    The source connects over fast_tcp, so that it never waits for the recorder's\n\
    acknowledgement of one message before sending the next. A source that goes away is said in\n\
    info.log (`[disconnected]`, as yarpdatadumper says it) and connected again once a program\n\
    holds its name again (a daemon restarted). Refused when a live program holds --name already.\n\
    Ends on Ctrl-C, SIGTERM or --duration; a recording that got no message is an error (exit 1).")]
pub struct RecordArgs {
    /// The folder to write; refused if it holds a recording already, unless --overwrite.
    pub dir: PathBuf,
    /// The port whose output to record.
    #[arg(long, default_value = "/mimic/tracks:o")]
    pub from: String,
    /// The name of the port to open.
    #[arg(long, default_value = "/mimic/record")]
    pub name: String,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Write over the recording in DIR.
    #[arg(long)]
    pub overwrite: bool,
    /// The name server as HOST:PORT; default: the one YARP's configuration names.
    #[arg(long, value_name = "HOST:PORT")]
    pub name_server: Option<String>,
}

pub fn run(a: RecordArgs) -> Result<(), String> {
    if a.duration.is_some_and(|d| !(d > 0.0 && d.is_finite())) {
        return Err("--duration: a positive number of seconds".into());
    }
    let data_path = a.dir.join("data.log");
    if data_path.exists() && !a.overwrite {
        return Err(format!("{}: a recording is there already (--overwrite replaces it)", data_path.display()));
    }
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().map_err(|e| format!("cannot start the network runtime: {e}"))?;
    rt.block_on(async {
        let ns = NameServer::locate(a.name_server.as_deref(), None).map_err(|e| e.to_string())?;
        // a second recorder of the same name would take the first one's source
        if let Some(at) = ns.held(&a.name).await {
            return Err(format!("{} is open already, at {at} (another mimic record?): stop that one, or give another --name", a.name));
        }
        let (port, mut inbox) = Port::open(&a.name, ns.clone(), PortOptions::default()).await.map_err(|e| e.to_string())?;
        // the files only once there is something to record
        let files = async {
            super::yarp::admin(&ns, &a.from, admin::add_request(&format!("fast_tcp:/{}", port.name())))
                .await
                .map_err(|e| format!("cannot connect {} to {}: {e}", a.from, a.name))?;
            std::fs::create_dir_all(&a.dir).map_err(|e| format!("{}: {e}", a.dir.display()))?;
            let open = |name: &str| std::fs::File::create(a.dir.join(name)).map_err(|e| format!("{}: {e}", a.dir.join(name).display()));
            let mut info = open("info.log")?;
            info.write_all(dump::info_header().as_bytes()).map_err(|e| format!("{}: {e}", a.dir.display()))?;
            Ok::<_, String>((info, std::io::BufWriter::new(open("data.log")?)))
        };
        let (mut info, mut data) = match files.await {
            Ok(f) => f,
            Err(e) => {
                let _ = port.close().await;
                return Err(e);
            }
        };
        let fail = |e: std::io::Error| format!("{}: {e}", a.dir.display());
        eprintln!("mimic record: {} -> {} into {}", a.from, a.name, a.dir.display());
        let limits = Limits::default();
        let (mut kept, mut refused) = (0u64, 0u64);
        // the senders connected now, each said in info.log when it comes and goes
        let mut sources: Vec<String> = Vec::new();
        let mut seen: Vec<String> = Vec::new();
        let mut was_connected = false;
        let deadline = tokio::time::sleep(a.duration.map_or(Duration::MAX, Duration::from_secs_f64));
        tokio::pin!(deadline);
        let mut flush = tokio::time::interval(Duration::from_secs(1));
        let signal = mimic_protocol::signal::ctrl_c_or_term();
        tokio::pin!(signal);
        let why = loop {
            tokio::select! {
                m = inbox.recv() => {
                    let Some(m) = m else { break "the port closed" };
                    let at = now();
                    if !sources.contains(&m.from) {
                        info.write_all(dump::info_source(at, &m.from, true).as_bytes()).map_err(fail)?;
                        sources.push(m.from.clone());
                        if !seen.contains(&m.from) {
                            seen.push(m.from.clone());
                        }
                    }
                    let Ok(b) = m.bottle(&limits) else {
                        refused += 1;
                        continue;
                    };
                    // the sender's envelope (count, time) when it sent one, as yarpdatadumper takes it
                    let (seq, t) = m.stamp().unwrap_or((-1, at));
                    data.write_all(dump::data_line(seq, t, &b).as_bytes()).map_err(fail)?;
                    kept += 1;
                }
                _ = flush.tick() => {
                    data.flush().map_err(fail)?;
                    let inputs = port.inputs();
                    for gone in sources.iter().filter(|s| !inputs.contains(s)) {
                        info.write_all(dump::info_source(now(), gone, false).as_bytes()).map_err(fail)?;
                        info.flush().map_err(fail)?;
                        eprintln!("mimic record: {gone} disconnected");
                    }
                    sources.retain(|s| inputs.contains(s));
                    // a source that restarts (a daemon started again) is connected again
                    was_connected |= inputs.contains(&a.from);
                    if was_connected && !inputs.contains(&a.from) && ns.held(&a.from).await.is_some() {
                        let request = admin::add_request(&format!("fast_tcp:/{}", port.name()));
                        match super::yarp::admin(&ns, &a.from, request).await {
                            Ok(_) => eprintln!("mimic record: {} is back: connected again", a.from),
                            Err(e) => tracing::debug!("cannot connect {} to {} again yet: {e}", a.from, a.name),
                        }
                    }
                }
                _ = &mut deadline => break "its duration ran out",
                why = &mut signal => break why,
            }
        };
        data.flush().map_err(fail)?;
        eprintln!(
            "mimic record: {kept} messages kept, {refused} not Bottles, from {} ({why})",
            if seen.is_empty() { "no one".into() } else { seen.join(", ") }
        );
        port.close().await.map_err(|e| e.to_string())?;
        // an empty recording is a failed one: a script that records and then replays must know
        if kept == 0 {
            return Err(format!("nothing was recorded: {} sent {} no Bottle ({why}); {} holds no message", a.from, a.name, data_path.display()));
        }
        Ok(())
    })
}
