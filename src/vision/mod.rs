//! Vision: everything between pixels and the planner's paths. Pure code: no I/O,
//! no threads.
//!
//! `markers` finds coloured markers in the spirit of CMVision: threshold boxes
//! compiled to per-channel lookup tables, run-length encoding, union-find.

pub mod board;
pub mod boxes;
pub mod calib;
pub mod classes;
pub mod demo;
pub mod image;
pub mod markers;
pub mod segment;
#[cfg(feature = "opencv")]
pub mod sift;
pub mod track;

pub use classes::{ClassError, ColorClass, Lut, MAX_CLASSES};
pub use image::{ImageError, ImageView, Layout};
pub use markers::{Marker, Region, TrackError, Tracker, MIN_MARGIN};
