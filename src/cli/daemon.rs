//! `mimic daemon`: the module a lab runs beside its YARP modules.

use std::path::PathBuf;

use clap::Args;

use crate::daemon::config::{documented_file, Config};
use crate::daemon::settings::Settings;

/// Watch a demonstration once, keep it as a template, perform it in a new scene on the arm.
#[derive(Debug, Args)]
#[command(long_about = "Watch a demonstration once, keep it as a template, and perform it in the scene in front \
    of the robot through the iCub Cartesian controller.\n\n\
    Reads stereo frames (cameras.transport: iceoryx2 mimic/frames/left,right; yarp, ports <name>/cam/left:i,right:i; \
    or tracks, a recording's tracks on <name>/tracks:i in place of cameras), tracks \
    coloured markers on a thread per camera, and answers on <name>/rpc:i (try `yarp rpc /mimic/rpc:i` and \
    say help): learn NAME [cell K] (K 0 to 8, row by row from the board's red corner), do NAME [cell K] [via (x y z) ...] \
    [avoid (x y z r) ...], stop, status, templates, show, forget, set, wait, help, quit. Streams [go] [xyz] ([go] [full] \
    with arm.orientation) to /<robot>/cartesianController/<part>/command:i (arm.controller names another prefix) at the \
    demonstrated pace, slowed to safety.max_speed where it is faster; a plan that leaves the workspace box or steps \
    further than safety.max_step is refused (their defaults and units: --print-config), and a watchdog \
    sends [stop] when the cameras or the arm go silent or the hand strays from the plan. Events on <name>/events:o, tracks on <name>/tracks:o.\n\n\
    Configuration: ResourceFinder-style `key value` lines and [GROUP]s (--from FILE); every key is also an \
    override after the flags, --key value at the top, --group.key value in a group: \
    mimic daemon --from conf/mimic.ini --name /mimic2 --safety.max_speed 0.1. \
    Needs the stereo calibration: `eyes` (icubEyes.ini) and `camera_to_root` (cameraToRoot.ini); \
    `mimic-fake-camera --write-calibration DIR` writes the simulated rig's; they are read once, so the head and \
    eyes must stay at the pose they were calibrated at. \
    Ports listen on 127.0.0.1 unless `ip` gives this host's address, which a controller or camera on another \
    machine needs; `allow` names the hosts that may move the arm \
    or change what the daemon keeps. Logs: MIMIC_LOG=debug.")]
pub struct DaemonArgs {
    /// The configuration file (conf/mimic.ini documents every key); relative paths in it
    /// are relative to its folder, those given as overrides to the working folder.
    #[arg(long, value_name = "FILE")]
    from: Option<PathBuf>,
    /// Print the effective configuration, each value with where it came from, and exit.
    #[arg(long)]
    print_config: bool,
    /// Write a configuration file with every key, its default and its meaning, and exit.
    #[arg(long, value_name = "FILE")]
    write_conf: Option<PathBuf>,
    /// Overrides: --key value (e.g. --name /mimic --robot icub --part left_arm --cameras.transport yarp).
    #[arg(value_name = "--KEY VALUE", trailing_var_arg = true, allow_hyphen_values = true)]
    overrides: Vec<String>,
}

pub fn run(args: DaemonArgs) -> Result<(), String> {
    if let Some(path) = &args.write_conf {
        return super::write_atomic(path, &documented_file());
    }
    // --print-config after the overrides is the flag still, not a key without its value
    let print = args.print_config || args.overrides.iter().any(|a| a == "--print-config");
    let overrides: Vec<String> = args.overrides.into_iter().filter(|a| a != "--print-config").collect();
    let config = Config::load(args.from.as_deref(), &overrides)?;
    if print {
        print!("{}", config.print());
        // what a start would refuse (a value, a calibration file), said now, not when the robot waits for it
        let refused = |e: String| format!("this configuration would not start: {e}");
        let settings = Settings::from_config(&config).map_err(refused)?;
        return crate::daemon::run::load_calibration(&settings).map(|_| ()).map_err(refused);
    }
    let settings = Settings::from_config(&config)?;
    crate::daemon::run::run(settings)
}
