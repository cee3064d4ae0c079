//! Distances from stereoscopic picture pairs.
//!
//! (crate docs: written at the end)

mod calib;
mod camera;
mod demo;
mod error;
mod exif;
mod fsutil;
mod image;
mod pfm;
mod render;
mod truth;
mod units;

pub use crate::camera::{paper_distance_m, paper_one_pixel_error_m, CameraSource, FocalSpec, Intrinsics, Rig};
pub use crate::error::{Error, Result};
pub use crate::fsutil::write_atomic;
pub use crate::image::{check_size, decode_gray, load_gray, to_gray, GrayImage, MAX_PIXELS};
pub use crate::units::{Angle, Length};
