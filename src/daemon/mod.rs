//! The daemon: from camera frames to Cartesian waypoints on the arm. It wires
//! `ipc/`, `protocol/`, vision and the planner together and adds only wiring,
//! state and safety; each stage is a plain struct fed by data, testable without
//! threads or ports. In the order data flows: `config` and `settings`, `camera`
//! (a thread per camera) and `tracking`, `scene` (features and the hand from a
//! stereo pair), `recorder`, `planning`, `safety`, `arm` (and its `lease`), `store`; `rpc` is the
//! RPC port's language, `state` the heart (events in, effects out, no I/O),
//! `run` the threads and ports around it, `worker` its planner and file
//! threads, `net` its bridges to the network.

pub mod arm;
pub mod camera;
pub mod config;
pub mod event;
pub mod lease;
mod net;
pub mod planning;
pub mod recorder;
mod replayed;
pub mod rpc;
pub mod run;
pub mod safety;
pub mod scene;
pub mod settings;
pub mod state;
pub mod store;
pub mod tracking;
pub mod worker;
