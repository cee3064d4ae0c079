//! Making a pair's rows line up: Bouguet's rectification of a calibrated pair
//! ([`stereo_rectify`]), lens distortion ([`Distortion`]), resampling ([`remap`],
//! [`warp_homography`]), the removal of a known toe-in ([`rectify_convergence`]), the
//! auto-alignment of hand-held pairs ([`estimate_alignment`]), and carrying results
//! from the rectified pictures back to the original ones ([`unrectify_disparity`],
//! [`original_left_point`]).

mod align;
mod bouguet;
mod distortion;
mod unrectify;

pub use align::{
    correct_rows, estimate_alignment, AlignOptions, Alignment, INLIER_PX, MIN_INLIERS,
    ROW_OFFSET_MIN_PX, WARN_DY_FRACTION, WARN_RESIDUAL_PX, WARN_ROLL_DEG, WARN_SCALE,
};
pub(crate) use align::{sparse_matches, CornerMatch};
pub use bouguet::{
    convergence_rotation, rectify_convergence, remap, stereo_rectify, warp_homography,
    Rectification, RectifiedCamera, RectifyMap, RectifyMaps,
};
pub use distortion::{
    normalise, to_pixel, Distortion, UNDISTORT_MAX_ITERATIONS, UNDISTORT_TOLERANCE,
};
pub use unrectify::{original_left_point, unrectify_disparity};
