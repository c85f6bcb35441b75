//! What goes into the daemon's heart and what comes out of it.

use std::net::IpAddr;
use std::sync::Arc;

use mimic_protocol::bottle::{Bottle, Value};

use super::planning::{Move, PlanSettings, TaskScene};
use super::rpc::{pair, Request};
use super::state::Calibration;
use super::store::Learnt;
use super::tracking::Observation;

/// Which RPC message a reply answers.
pub type ReplyId = u64;

// A pair of observations rides inline (two fixed arrays, no heap): the camera
// path allocates nothing per frame; the rarer events are the small ones.
#[allow(clippy::large_enum_variant)]
pub enum Event {
    Rpc {
        id: ReplyId,
        request: Request,
        peer: Option<IpAddr>,
    },
    /// A stereo pair of observations.
    Pair(Observation, Observation),
    /// A fresh hand position from the arm's `state:o`.
    ArmState([f64; 3]),
    ArmUp,
    ArmDown(String),
    Planned {
        job: u64,
        result: Result<Move, String>,
    },
    /// A template written or removed by the worker.
    Worked {
        id: ReplyId,
        result: Result<String, String>,
    },
    Tick,
}

pub enum Effect {
    Reply(ReplyId, Bottle),
    /// Stream a target, with the trajectory time the move began with.
    Go {
        xyz: [f64; 3],
        time: f64,
    },
    /// Halt the arm.
    Stop(String),
    /// Write on `<name>/events:o`.
    Emit(Bottle),
    Plan(Box<PlanJob>),
    /// Write a template, then answer the learn.
    Save(ReplyId, Box<Learnt>),
    Forget(ReplyId, String),
    Quit,
}

/// What the planner thread needs for one `do`.
pub struct PlanJob {
    pub job: u64,
    pub template: Learnt,
    pub task: TaskScene,
    pub settings: PlanSettings,
    pub calib: Arc<Calibration>,
}

/// A camera's figures in `status`.
#[derive(Clone, Debug, Default)]
pub struct CameraFigures {
    pub name: String,
    /// Frames a second over the last second.
    pub fps: f64,
    /// Frames passed over (a camera thread behind, or the queue full).
    pub dropped: u64,
    /// Frames that could not be tracked (a format not read, a header that disagrees).
    pub malformed: u64,
    pub track_p50_us: f64,
    /// Frames searched whole (a marker out of its window or out of view).
    pub whole_frame: u64,
}

/// What the threads around the heart count, for `status`.
#[derive(Clone, Debug, Default)]
pub struct IoStats {
    pub cameras: Vec<CameraFigures>,
    pub pairs: u64,
    pub unpaired: u64,
    pub dropped_events: u64,
    /// Tracks a reader of tracks:o did not take in time.
    pub dropped_tracks: u64,
    /// Peers the daemon's ports dropped for misbehaving (malformed, over budget, too many).
    pub port_faults: u64,
}

impl IoStats {
    pub fn figures(&self) -> Vec<Value> {
        let mut v: Vec<Value> = self
            .cameras
            .iter()
            .map(|c| {
                Value::List(vec![
                    Value::String(format!("camera_{}", c.name)),
                    pair("fps", Value::Int32(c.fps.round() as i32)),
                    pair("dropped", Value::Int64(c.dropped as i64)),
                    pair("malformed", Value::Int64(c.malformed as i64)),
                    pair("track_p50_us", Value::Int32(c.track_p50_us.round() as i32)),
                    pair("whole_frame", Value::Int64(c.whole_frame as i64)),
                ])
            })
            .collect();
        v.push(pair("pairs", Value::Int64(self.pairs as i64)));
        v.push(pair("unpaired", Value::Int64(self.unpaired as i64)));
        v.push(pair("dropped_events", Value::Int64(self.dropped_events as i64)));
        v.push(pair("dropped_tracks", Value::Int64(self.dropped_tracks as i64)));
        v.push(pair("port_faults", Value::Int64(self.port_faults as i64)));
        v
    }
}
