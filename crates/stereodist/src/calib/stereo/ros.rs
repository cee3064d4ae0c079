//! A pair of ROS `camera_info` YAML files as one stereo calibration.

use super::*;

/// Reads a pair of ROS `camera_info` YAML files already in memory.
pub fn parse_ros_pair(
    left_text: &str,
    left_path: &Path,
    right_text: &str,
    right_path: &Path,
) -> Result<StereoCalibration> {
    let l = read_camera_info(left_text, left_path)?;
    let r = read_camera_info(right_text, right_path)?;
    if (l.w, l.h) != (r.w, r.h) {
        return Err(Error::invalid(
            what(right_path, "image_width/image_height"),
            format!(
                "{}x{} differs from the left camera's {}x{} ({})",
                r.w,
                r.h,
                l.w,
                l.h,
                left_path.display()
            ),
        ));
    }
    if l.model != r.model {
        return Err(Error::invalid(
            what(right_path, "distortion_model"),
            "differs from the left camera's",
        ));
    }
    for (key, m) in [(&l.keys[2], &l.r), (&r.keys[2], &r.r)] {
        check_calib_rotation(m, key)?;
    }
    let fx = r.p[0][0];
    let fy = r.p[1][1];
    if !(fx > 0.0 && fy > 0.0) {
        return Err(Error::invalid(
            r.keys[3].clone(),
            format!("focal lengths must be > 0 px, found fx = {fx}, fy = {fy}"),
        ));
    }
    let t_rect = [r.p[0][3] / fx, r.p[1][3] / fy, r.p[2][3]];
    let r2t = mat3_transpose(&r.r);
    let cal = StereoCalibration {
        width: l.w,
        height: l.h,
        k1: l.k,
        d1: l.d,
        k2: r.k,
        d2: r.d,
        model: l.model,
        r: mat3_mul(&r2t, &l.r),
        t: mat3_vec(&r2t, t_rect),
        unit: TranslationUnit::Metres,
        rectified: Some(Rectified {
            width: l.w,
            height: l.h,
            r1: l.r,
            r2: r.r,
            p1: l.p,
            p2: r.p,
            q: None,
        }),
        source: format!(
            "{} {} + {}",
            StereoFormat::RosPair.name(),
            left_path.display(),
            right_path.display()
        ),
        keys: Keys {
            k1: l.keys[0].clone(),
            d1: l.keys[1].clone(),
            k2: r.keys[0].clone(),
            d2: r.keys[1].clone(),
            r: format!("{} / {}", l.keys[2], r.keys[2]),
            t: r.keys[3].clone(),
            r1: l.keys[2].clone(),
            r2: r.keys[2].clone(),
            p1: l.keys[3].clone(),
            p2: r.keys[3].clone(),
            size: l.keys[4].clone(),
        },
    };
    cal.validate()?;
    Ok(cal)
}

/// One `camera_info` file: its picture size, camera matrix, distortion, rectifying
/// rotation and projection, and the names of those fields for messages.
struct Cam {
    w: usize,
    h: usize,
    k: Mat3,
    d: Vec<f64>,
    model: DistortionModel,
    r: Mat3,
    p: Mat34,
    keys: [String; 5],
}

/// Reads one `camera_info` file.
fn read_camera_info(text: &str, path: &Path) -> Result<Cam> {
    let items = parse_yaml(text, path)?;
    let g = |k: &str| items.any(&[k]);
    let model = match items.get("distortion_model") {
        None => DistortionModel::BrownConrady,
        Some(m) => match items.text(m)?.as_str() {
            "plumb_bob" | "rational_polynomial" => DistortionModel::BrownConrady,
            "equidistant" | "fisheye" => DistortionModel::Equidistant,
            other => {
                return Err(Error::invalid(
                    items.what(m),
                    format!(
                    "unknown model '{}'; expected plumb_bob, rational_polynomial or equidistant",
                    short(other)
                ),
                ))
            }
        },
    };
    let di = g("distortion_coefficients")?;
    let d = match model {
        DistortionModel::Equidistant => items.vector(di, &[4])?,
        DistortionModel::BrownConrady => items.vector(di, DIST_LENGTHS)?,
    };
    Ok(Cam {
        w: items.size_value(g("image_width")?)?,
        h: items.size_value(g("image_height")?)?,
        k: items.mat(g("camera_matrix")?)?,
        d,
        model,
        r: items.mat(g("rectification_matrix")?)?,
        p: items.mat(g("projection_matrix")?)?,
        keys: [
            "camera_matrix",
            "distortion_coefficients",
            "rectification_matrix",
            "projection_matrix",
            "image_width/image_height",
        ]
        .map(|k| what(path, k)),
    })
}
