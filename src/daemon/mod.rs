//! The daemon: from camera frames to Cartesian waypoints on the arm. It wires
//! `ipc/`, `protocol/`, vision and the planner together and adds only wiring,
//! state and safety; each stage is a plain struct fed by data, testable without
//! threads or ports.
//!
//! So far: `arm`, the Cartesian controller's client, and `safety`, what stands
//! between a plan and the arm.

pub mod arm;
pub mod safety;
