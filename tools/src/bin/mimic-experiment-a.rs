//! The paper's Experiment A, recorded through a real daemon: five scenes of a
//! reach for a cup, each demonstrated by many scripted people (their own speed,
//! curve and tremor), every demonstration learnt by `mimic daemon` from the
//! fake stereo camera's frames; then the left camera's templates gathered,
//! labelled by experiment, as the set `mimic eval` cross-validates.

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use clap::Parser;
use mimic_protocol::name::NameServer;
use mimic_protocol::port::RpcClient;
use mimic_protocol::text::{from_text, to_text};
use mimic_tools::experiment_a::{scene, CUP, PATCH};

#[derive(Parser, Debug)]
#[command(
    name = "mimic-experiment-a",
    version,
    about = "Records the paper's Experiment A through a real daemon: 5 experiments x --people demonstrations.",
    long_about = "Records the paper's Experiment A through a real daemon: five scenes of a reach for a cup\n\
        (the general case; the scene turned 20 degrees; the cup raised 8 cm; a general change; a\n\
        waypoint patch to pass), each demonstrated by --people scripted people, every one learnt by\n\
        `mimic daemon` from mimic-fake-camera's frames over iceoryx2, with its own name server.\n\n\
        Writes OUT/scenes (the scene files), OUT/templates (the daemon's), OUT/set (each left\n\
        camera template with its experiment, and in experiment 5 the patch as its waypoint), ready\n\
        for `mimic eval OUT/set`. A demonstration takes 2 to 3 s: 100 take about 4 minutes."
)]
struct Args {
    /// The folder to write.
    out: PathBuf,
    /// Demonstrations an experiment (people 0 to N-1).
    #[arg(long, default_value_t = 20)]
    people: u32,
    /// Camera pairs a second.
    #[arg(long, default_value_t = 30.0)]
    rate: f64,
}

fn main() {
    if let Err(e) = run(&Args::parse()) {
        eprintln!("mimic-experiment-a: {e}");
        std::process::exit(1);
    }
}

/// A child process killed with the run.
struct Kid(Child);

impl Drop for Kid {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn run(a: &Args) -> Result<(), String> {
    if a.people == 0 || !(a.rate > 0.0 && a.rate <= 200.0) {
        return Err("--people must be 1 or more, --rate between 0 and 200".into());
    }
    let out = &a.out;
    let dir = |p: &Path| std::fs::create_dir_all(p).map_err(|e| format!("{}: {e}", p.display()));
    dir(&out.join("scenes"))?;
    for k in 1..=5 {
        let path = out.join(format!("scenes/e{k}.scene.json"));
        std::fs::write(&path, scene(k).0).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    let status = beside("mimic-fake-camera")?.arg("--scene").arg(out.join("scenes/e1.scene.json")).arg("--write-calibration").arg(out).status();
    if !status.is_ok_and(|s| s.success()) {
        return Err("mimic-fake-camera could not write the calibration".into());
    }
    let log = std::fs::File::create(out.join("daemon.log")).map_err(|e| format!("daemon.log: {e}"))?;

    // a name server of its own, so that nothing else on the network is touched
    let mut server =
        Kid(beside("mimic")?.args(["yarp", "server", "--socket", "0"]).stderr(Stdio::piped()).spawn().map_err(|e| format!("mimic yarp server: {e}"))?);
    let mut said = std::io::BufReader::new(server.0.stderr.take().ok_or("no stderr")?).lines();
    let ns_addr = said
        .by_ref()
        .map_while(Result::ok)
        .find_map(|l| l.split("name server at ").nth(1).map(str::to_string))
        .ok_or("mimic yarp server did not say where it listens")?;
    // the rest of what it says is read and dropped, so that its writes never fail
    std::thread::spawn(move || said.for_each(drop));
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().map_err(|e| e.to_string())?;
    let ns = NameServer::locate(Some(&ns_addr), None).map_err(|e| e.to_string())?;
    let id = std::process::id();
    let (left, right) = (format!("expa-l-{id}"), format!("expa-r-{id}"));
    let daemon = beside("mimic")?
        .args(["daemon", "--name_server", &ns_addr, "--cameras.left", &left, "--cameras.right", &right])
        .arg("--eyes")
        .arg(out.join("icubEyes.ini"))
        .arg("--camera_to_root")
        .arg(out.join("cameraToRoot.ini"))
        .arg("--templates")
        .arg(out.join("templates"))
        .args(["--markers.".to_string() + CUP.0, colour(CUP.1), "--markers.".to_string() + PATCH.0, colour(PATCH.1)])
        .args(["--board.corners", ""])
        .env("MIMIC_LOG", "info")
        .stderr(log)
        .spawn()
        .map_err(|e| format!("mimic daemon: {e}"))?;
    let _daemon = Kid(daemon);
    rt.block_on(wait_for(&ns, "/mimic/rpc:i"))?;

    let started = Instant::now();
    for k in 1..=5 {
        let camera = beside("mimic-fake-camera")?
            .arg("--scene")
            .arg(out.join(format!("scenes/e{k}.scene.json")))
            .args(["--pair", &format!("{left},{right}"), "--rpc", "--name-server", &ns_addr, "--rate", &a.rate.to_string()])
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| format!("mimic-fake-camera: {e}"))?;
        let _camera = Kid(camera);
        rt.block_on(async {
            let mut daemon = RpcClient::connect(&ns, "/expa/rpc", "/mimic/rpc:i").await.map_err(|e| e.to_string())?;
            // (the last camera's name may still be registered, so the new one is tried until it answers)
            let mut camera = connect(&ns, "/mimic-fake-camera/rpc").await?;
            // the daemon sees this scene (a pair newer than the last experiment's)
            let deadline = Instant::now() + Duration::from_secs(20);
            while !fresh(&ask(&mut daemon, "status").await?) {
                if Instant::now() > deadline {
                    return Err("the daemon never paired this scene's frames".into());
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            for p in 0..a.people {
                let name = format!("e{k}-p{p:02}");
                let mut learner = RpcClient::connect(&ns, "/expa/learn", "/mimic/rpc:i").await.map_err(|e| e.to_string())?;
                let learning = tokio::spawn(async move { ask(&mut learner, &format!("learn {name}")).await });
                while !ask(&mut daemon, "status").await?.contains("(state learning)") {
                    tokio::time::sleep(Duration::from_millis(20)).await;
                }
                ask(&mut camera, &format!("reach {p}")).await?;
                let said = learning.await.map_err(|e| e.to_string())??;
                if !said.starts_with("[ok]") {
                    return Err(format!("e{k}-p{p:02}: {said}"));
                }
                eprintln!("mimic-experiment-a: {:>4.0} s  e{k}-p{p:02}: {said}", started.elapsed().as_secs_f64());
            }
            Ok::<(), String>(())
        })?;
    }
    let _ = rt.block_on(async { ask(&mut RpcClient::connect(&ns, "/expa/rpc", "/mimic/rpc:i").await.map_err(|e| e.to_string())?, "quit").await });
    let n = gather(&out.join("templates"), &out.join("set"))?;
    eprintln!(
        "mimic-experiment-a: {n} demonstrations in {} after {:.0} s; next: mimic eval {} --out {}",
        out.join("set").display(),
        started.elapsed().as_secs_f64(),
        out.join("set").display(),
        out.join("eval").display()
    );
    Ok(())
}

/// The daemon's left-camera templates, each labelled with its experiment (from
/// its name, eK-pNN); in experiment 5 the patch is the scene's waypoint, not a feature.
fn gather(templates: &Path, set: &Path) -> Result<usize, String> {
    std::fs::create_dir_all(set).map_err(|e| format!("{}: {e}", set.display()))?;
    let mut names: Vec<String> = std::fs::read_dir(templates)
        .map_err(|e| format!("{}: {e}", templates.display()))?
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .filter(|n| n.starts_with('e') && !n.starts_with('.'))
        .collect();
    names.sort();
    for name in &names {
        let path = templates.join(name).join("left.json");
        let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut t: serde_json::Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        let experiment = name.get(1..2).unwrap_or("?").to_string();
        let features = t["features"].as_array().cloned().unwrap_or_default();
        let (patch, kept): (Vec<_>, Vec<_>) = features.into_iter().partition(|f| f["name"] == PATCH.0);
        t["features"] = kept.into();
        if experiment == "5" {
            let Some(p) = patch.first() else {
                return Err(format!("{}: experiment 5 without the patch in view", path.display()));
            };
            t["waypoints"] = vec![p["pos"].clone()].into();
        }
        t["experiment"] = experiment.into();
        let to = set.join(format!("{name}.json"));
        std::fs::write(&to, serde_json::to_string_pretty(&t).map_err(|e| e.to_string())?).map_err(|e| format!("{}: {e}", to.display()))?;
    }
    Ok(names.len())
}

/// A program built beside this one.
fn beside(name: &str) -> Result<Command, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?.with_file_name(name);
    if !exe.exists() {
        return Err(format!("{} is missing: build the workspace (cargo build --release --workspace)", exe.display()));
    }
    let mut c = Command::new(exe);
    c.stdout(Stdio::null());
    Ok(c)
}

fn colour(c: [u8; 3]) -> String {
    format!("{} {} {}", c[0], c[1], c[2])
}

async fn wait_for(ns: &NameServer, port: &str) -> Result<(), String> {
    let deadline = Instant::now() + Duration::from_secs(20);
    while ns.query(port).await.is_err() {
        if Instant::now() > deadline {
            return Err(format!("{port} never came up"));
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    Ok(())
}

/// An RPC client of `port`, tried until it answers.
async fn connect(ns: &NameServer, port: &str) -> Result<RpcClient, String> {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        match RpcClient::connect(ns, "/expa/camera", port).await {
            Ok(c) => return Ok(c),
            Err(e) if Instant::now() > deadline => return Err(format!("{port}: {e}")),
            Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    }
}

/// One request; the reply as text.
async fn ask(client: &mut RpcClient, line: &str) -> Result<String, String> {
    let cmd = from_text(line).map_err(|e| e.to_string())?;
    client.call(&cmd).await.map(|r| to_text(&r)).map_err(|e| format!("{line}: {e}"))
}

/// Whether a `status` reply shows a stereo pair from the last half second.
fn fresh(status: &str) -> bool {
    status.split("(pair_age_ms ").nth(1).and_then(|r| r.split(')').next()).and_then(|v| v.trim().parse::<f64>().ok()).is_some_and(|ms| ms < 500.0)
}
