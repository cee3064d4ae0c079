//! What a calibration means for matching: whether its pictures must be rectified, and
//! Bouguet's rectification of it.

use crate::calib::{DistortionModel, StereoCalibration, TranslationUnit};
use crate::camera::Intrinsics;
use crate::error::{Error, Input, Message, Result};
use crate::geometry::Mat3;
use crate::rectify::{stereo_rectify, Distortion, Rectification};

fn intrinsics(k: &Mat3) -> Intrinsics {
    Intrinsics {
        fx: k[0][0],
        fy: k[1][1],
        cx: k[0][2],
        cy: k[1][2],
    }
}

fn distortion(d: &[f64], model: DistortionModel) -> Result<Distortion> {
    match (model, d) {
        (DistortionModel::Equidistant, &[k1, k2, k3, k4, ..]) => {
            Ok(Distortion::Fisheye { k1, k2, k3, k4 })
        }
        (DistortionModel::Equidistant, _) => Err(Error::invalid(
            "fisheye distortion",
            format!("expected 4 coefficients, found {}", d.len()),
        )),
        _ => Distortion::from_opencv(d),
    }
}

/// Whether pictures `width`×`height` taken with `calib` must be rectified before
/// matching. Not when the cameras are parallel and distortion-free, nor when the file
/// describes rectified pictures of another size than the raw ones and the pictures have
/// that size (KITTI's rectified frames). A file from OpenCV's `stereoRectify` gives the
/// rectified cameras at the raw size, so pictures of that size are taken to be raw.
pub fn needs_rectification(calib: &StereoCalibration, width: usize, height: usize) -> bool {
    let parallel =
        calib.rotation_angle_deg() < 1e-3 && calib.d1.iter().chain(&calib.d2).all(|&k| k == 0.0);
    let already = calib.rectified.as_ref().is_some_and(|r| {
        (r.width, r.height) == (width, height) && (r.width, r.height) != (calib.width, calib.height)
    });
    !parallel && !already
}

/// Bouguet's rectification of a calibration, for pictures `width`×`height`. The
/// translation must be in metres: distances come from it.
pub fn rectification_of(
    calib: &StereoCalibration,
    width: usize,
    height: usize,
) -> Result<Rectification> {
    calib.check_size(width, height)?;
    if calib.unit != TranslationUnit::Metres {
        return Err(Error::input_err(
            Input::Unit,
            Message::new()
                .text(format!(
                    "{}: the translation T is not in metres (OpenCV's is in the calibration target's units): convert the file with ",
                    calib.source
                ))
                .how(Input::Unit)
                .text(", giving the square size"),
        ));
    }
    stereo_rectify(
        &intrinsics(&calib.k1),
        &distortion(&calib.d1, calib.model)?,
        &intrinsics(&calib.k2),
        &distortion(&calib.d2, calib.model)?,
        &calib.r,
        &calib.t,
        (width, height),
    )
}
