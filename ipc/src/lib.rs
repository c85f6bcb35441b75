//! Zero-copy camera frames between processes on one host, over iceoryx2.
//! Knows nothing of planning.
//!
//! Each camera is a publish-subscribe service `mimic/frames/<camera>` of `[u8]`
//! pixels with a [`header::FrameHeader`], and an event service of the same name
//! that wakes subscribers when a frame is sent.

pub mod frames;
pub mod header;
pub mod inspect;
pub mod leftovers;
pub mod stereo;

/// Where frame services live in iceoryx2's name space.
pub const PREFIX: &str = "mimic/frames/";

#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct IpcError(pub String);

impl IpcError {
    pub fn new(message: impl Into<String>) -> Self {
        IpcError(message.into())
    }
}
