//! Camera calibrations: the files calibration tools and datasets write, read into a
//! [`Rig`](crate::Rig) (parallel cameras: Middlebury `calib.txt`, KITTI `P2`/`P3`) or a
//! full [`StereoCalibration`] (two cameras with distortion and the pose between them:
//! OpenCV FileStorage YAML/XML, ROS `camera_info` pairs, KITTI raw, stereodist's own
//! rig file); what such a calibration means for matching ([`needs_rectification`],
//! [`rectification_of`]); the chessboard detector that checks one on its pictures,
//! and the ChArUco board detector ([`charuco`]).

pub mod charuco;
mod chessboard;
mod load;
pub mod plausible;
mod rectification;
mod stereo;
mod text;

pub use chessboard::{find_chessboard, refine_corner, CHESS_RING_PX};
pub(crate) use load::ros_pair_paths;
pub use load::{load_any, load_calibration, Calibration};
pub use rectification::{needs_rectification, rectification_of};
pub use stereo::{
    load_ros_pair, load_stereo_calib, parse_ros_pair, parse_stereo_calib, DistortionModel, Keys,
    Mat34, Mat4, Rectified, StereoCalibration, StereoFormat, TranslationUnit,
};
pub use text::{dataset_summary, load_calib, parse_calib, CalibFormat};
pub(crate) use text::{entries, middlebury_value, read_calib_text};
