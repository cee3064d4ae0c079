//! From what the user has to a pair ready to measure: the views (two files, one stereo
//! photograph, or the same in memory), the camera constants ([`RigSpec`]: flags over a
//! calibration file over EXIF), and the rectified pictures where the cameras are not
//! parallel ([`PreparedPair`]).

mod depth;
pub mod disparity_range;
pub mod known;
mod prepared;
mod rig_spec;

pub use depth::DepthResult;
pub use disparity_range::{
    estimate_disparity_range, given_range, DisparityRange, RangeError, RangeOptions, RangeSource,
};
pub use known::{probe_rig, solve_known, Known, KnownError, KnownKind, Solved};
pub use prepared::{prepare, prepare_loaded, PreparedPair, StereoInput};
pub use rig_spec::RigSpec;
