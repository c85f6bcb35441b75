//! Companions of the mimic daemon: the fake camera and the latency tool, each a
//! binary of this package.

pub mod pattern;
