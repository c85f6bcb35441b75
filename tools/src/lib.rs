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
