//! Measuring on a calibrated pair that is not rectified: the pictures are rectified
//! (lens distortion removed, rows aligned), matched there, and every answer is reported
//! in the original pictures' pixels and the original left camera's frame.

use crate::camera::{CameraSource, Intrinsics, Rig};
use crate::distortion::Distortion;
use crate::error::{Error, Result};
use crate::image::GrayImage;
use crate::measure::{measure_points, MeasureOptions, Measurement};
use crate::pixel::LeftPx;
use crate::rectify::{mat3_transpose, mat3_vec, stereo_rectify, Mat3, Rectification};
use crate::stereo_calib::{DistortionModel, StereoCalibration, TranslationUnit};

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
        return Err(Error::invalid(
            calib.source.clone(),
            "the translation T is not in metres (OpenCV's is in the calibration target's units): convert the file with `stereodist rig convert FILE --unit 25mm -o rig.toml`, giving the square size",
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

/// Measures `points` (original left pixels) of a calibrated pair: rectifies both
/// pictures, measures in rectified space, and reports `x_right`/`y_right` in the original
/// right picture and `point_m` in the original left camera's frame, with `distance_m`
/// its depth along that camera's optical axis. Also returns the rectified rig the
/// measurements were made with (for [`crate::between`]).
pub fn measure_points_calibrated(
    left: &GrayImage,
    right: &GrayImage,
    calib: &StereoCalibration,
    points: &[LeftPx],
    opts: &MeasureOptions,
) -> Result<(Rig, Vec<Measurement>)> {
    let rect = rectification_of(calib, left.width(), left.height())?;
    let (l, r) = rect.rectify_pair(left, right);
    let mut rig = rect.rig()?;
    rig.source = CameraSource(format!("{}, rectified (Bouguet)", calib.source));
    let inside: Vec<LeftPx> = points
        .iter()
        .map(|p| {
            let q = rect
                .left
                .to_rectified([p.x, p.y])
                .ok_or_else(|| Error::Point {
                    x: p.x,
                    y: p.y,
                    message: "cannot be mapped through the lens model into the rectified picture"
                        .into(),
                })?;
            Ok(LeftPx::new(q[0], q[1]))
        })
        .collect::<Result<_>>()?;
    let back: Mat3 = mat3_transpose(&rect.left.rotation);
    let mut out = measure_points(&l, &r, &rig, &inside, opts)?;
    for (m, p) in out.iter_mut().zip(points) {
        m.x = p.x;
        m.y = p.y;
        if let (Some(xr), Some(yr)) = (m.x_right, m.y_right) {
            let o = rect.right.to_original([xr, yr]);
            m.x_right = o.map(|o| o[0]);
            m.y_right = o.map(|o| o[1]);
        }
        if let Some(pt) = m.point_m {
            let orig = mat3_vec(&back, pt);
            if let (Some(u), Some(z)) = (m.uncertainty_m, m.distance_m) {
                m.uncertainty_m = Some(u * orig[2].abs() / z.abs().max(1e-12));
            }
            m.distance_m = Some(orig[2]);
            m.point_m = Some(orig);
        }
        let note =
            "measured in the rectified pictures; positions and the 3-D point in the original ones";
        m.note = if m.note.is_empty() {
            note.to_string()
        } else {
            format!("{}; {note}", m.note)
        };
    }
    Ok((rig, out))
}
