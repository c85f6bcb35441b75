//! YARP-compatible wire protocol: carriers (`tcp`, `fast_tcp`, `text`), Bottles,
//! images, the name server client and ports. Knows nothing of planning.
