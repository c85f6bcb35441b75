//! Companions of the mimic daemon: the fake robot, the fake camera and the
//! latency tool, each a binary of this package; their logic, pure, here.

pub mod camera_link;
pub mod chain;
pub mod chain_camera;
pub mod chain_do;
pub mod chain_plot;
pub mod experiment_a;
pub mod hand;
pub mod pattern;
pub mod round_trip;
pub mod scene;

/// Log lines on stderr, `info` and up unless `MIMIC_LOG` says otherwise (as `mimic`'s own).
pub fn log_to_stderr() {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_env("MIMIC_LOG").unwrap_or_else(|_| "info".into()))
        .init();
}

/// A flag raised at Ctrl-C or SIGTERM, for a program whose loop is not async: it
/// looks at the flag each turn and leaves the loop to close its ports (unregistering
/// them) and its shared memory, instead of being killed with them held. The reason
/// is logged when the flag goes up.
pub fn stop_flag(program: &'static str) -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let raised = flag.clone();
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build();
    std::thread::spawn(move || {
        if let Ok(rt) = runtime {
            let why = rt.block_on(mimic_protocol::signal::ctrl_c_or_term());
            eprintln!("{program}: stopping ({why})");
            raised.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    });
    flag
}
