//! Companions of the mimic daemon: the fake robot, the fake stereo camera and
//! the latency tool, each a binary of this package.
