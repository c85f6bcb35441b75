//! YARP-compatible wire protocol: carriers (`tcp`, `fast_tcp`, `text`), Bottles,
//! images, the name server client and ports. Knows nothing of planning.

pub mod admin;
pub mod bottle;
pub mod cartesian;
pub mod codec;
pub mod crowd;
pub mod error;
pub mod image;
pub mod latency;
pub mod name;
pub mod name_server;
pub mod port;
pub mod registry;
pub mod signal;
pub mod text;
pub mod wire;

pub use bottle::{Bottle, Limits, Value};
pub use error::WireError;
