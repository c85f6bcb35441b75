//! Companions of the mimic daemon: the fake robot, the fake camera and the
//! latency tool, each a binary of this package; their logic, pure, here.

pub mod camera_link;
pub mod chain;
pub mod hand;
pub mod pattern;
pub mod scene;
