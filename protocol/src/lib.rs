//! YARP-compatible wire protocol: carriers (`tcp`, `fast_tcp`, `text`), Bottles,
//! images, the name server client and ports. Knows nothing of planning.

pub mod bottle;
pub mod error;
pub mod image;
pub mod text;

pub use bottle::{Bottle, Limits, Value};
pub use error::WireError;
