//! Zero-copy camera frames between processes on one host, over iceoryx2.
//! Knows nothing of planning.
