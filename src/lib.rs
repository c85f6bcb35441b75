//! mimic: one-shot imitation of arm movements (Wu & Demiris, ICRA 2010).
//!
//! `plan` and `metrics` are pure: they take points and give points. `files`
//! reads and writes the versioned JSON and CSV formats. `daemon` stands
//! between plans and the arm. `cli` is what the `mimic` binary runs.

pub mod cli;
pub mod daemon;
pub mod files;
pub mod metrics;
pub mod plan;
pub mod vision;
