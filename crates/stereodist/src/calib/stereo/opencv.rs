//! An OpenCV FileStorage file (YAML or XML, read into the same items) as a stereo
//! calibration: `K1 D1 K2 D2 R T`, optional `R1 R2 P1 P2 Q`, and the lens model when
//! it is `cv::fisheye`'s (`fisheye_model: 1` or `distortion_model: equidistant`).

use super::*;

pub(super) fn opencv(
    items: &Items,
    path: &Path,
    format: StereoFormat,
) -> Result<StereoCalibration> {
    let k1i = items.any(&["K1", "M1"])?;
    let k2i = items.any(&["K2", "M2"])?;
    let d1i = items.any(&["D1"])?;
    let d2i = items.any(&["D2"])?;
    let ri = items.any(&["R"])?;
    let ti = items.any(&["T"])?;
    let k = |i: &Item| items.what(i);
    let mut keys = Keys {
        k1: k(k1i),
        d1: k(d1i),
        k2: k(k2i),
        d2: k(d2i),
        r: k(ri),
        t: k(ti),
        r1: what(path, "R1"),
        r2: what(path, "R2"),
        p1: what(path, "P1"),
        p2: what(path, "P2"),
        size: what(path, "image_width/image_height"),
    };
    let (width, height) = picture_size(items, path, &mut keys)?;
    let t = items.vector(ti, &[3])?;
    let rectified = rectified(items, path, width, height)?;
    let unit = translation_unit(items)?;
    let model = lens_model(items, path)?;
    let lengths = match model {
        DistortionModel::BrownConrady => DIST_LENGTHS,
        DistortionModel::Equidistant => &[4],
    };
    let cal = StereoCalibration {
        width,
        height,
        k1: items.mat(k1i)?,
        d1: items.vector(d1i, lengths)?,
        k2: items.mat(k2i)?,
        d2: items.vector(d2i, lengths)?,
        model,
        r: items.mat(ri)?,
        t: [t[0], t[1], t[2]],
        unit,
        rectified,
        source: format!("{} {}", format.name(), path.display()),
        keys,
    };
    cal.validate()?;
    Ok(cal)
}

/// The picture size, from `image_width`/`image_height` (this crate's and ROS's writers)
/// or OpenCV's `imageSize`; a file with neither leaves it to the caller as `(0, 0)`.
/// `keys.size` follows whichever key the size came from, so errors name it.
fn picture_size(items: &Items, path: &Path, keys: &mut Keys) -> Result<(usize, usize)> {
    Ok(
        match (items.get("image_width"), items.get("image_height")) {
            (Some(w), Some(h)) => (items.size_value(w)?, items.size_value(h)?),
            (Some(_), None) => {
                return Err(Error::invalid(
                    what(path, "image_height"),
                    "missing key (image_width is given)",
                ))
            }
            (None, Some(_)) => {
                return Err(Error::invalid(
                    what(path, "image_width"),
                    "missing key (image_height is given)",
                ))
            }
            (None, None) => match items.get("imageSize") {
                Some(s) => {
                    keys.size = items.what(s);
                    let v = items.vector(s, &[2])?;
                    let ok = |x: f64| x >= 1.0 && x.fract() == 0.0 && x <= 1e6;
                    if !(ok(v[0]) && ok(v[1])) {
                        return Err(Error::invalid(
                            items.what(s),
                            format!("expected a picture size in pixels, found {v:?}"),
                        ));
                    }
                    (v[0] as usize, v[1] as usize)
                }
                None => (0, 0),
            },
        },
    )
}

/// The rectification `stereoRectify` saved, if any: the four matrices come as a set,
/// so a partial set is an error that names the missing key.
fn rectified(items: &Items, path: &Path, width: usize, height: usize) -> Result<Option<Rectified>> {
    let rect_keys = ["R1", "R2", "P1", "P2"];
    let present: Vec<&str> = rect_keys
        .iter()
        .copied()
        .filter(|k| items.get(k).is_some())
        .collect();
    Ok(if present.is_empty() {
        None
    } else {
        let get = |key: &str| {
            items.get(key).ok_or_else(|| {
                Error::invalid(
                    what(path, key),
                    format!(
                        "missing key (R1, R2, P1 and P2 come together; found {})",
                        present.join(", ")
                    ),
                )
            })
        };
        Some(Rectified {
            width,
            height,
            r1: items.mat(get("R1")?)?,
            r2: items.mat(get("R2")?)?,
            p1: items.mat(get("P1")?)?,
            p2: items.mat(get("P2")?)?,
            q: items.get("Q").map(|q| items.mat(q)).transpose()?,
        })
    })
}

/// `stereodist calibrate` writes `translation_unit: "m"`; OpenCV's files say nothing,
/// which leaves the unit to the caller.
fn translation_unit(items: &Items) -> Result<TranslationUnit> {
    Ok(match items.get("translation_unit") {
        None => TranslationUnit::Unknown,
        Some(u) => match items.text(u)?.as_str() {
            "m" => TranslationUnit::Metres,
            other => {
                return Err(Error::invalid(
                    items.what(u),
                    format!("expected \"m\", found '{}'", short(other)),
                ))
            }
        },
    })
}

/// The names `distortion_model` takes: ROS's (`plumb_bob`, `rational_polynomial`,
/// `equidistant`), and `pinhole` / `fisheye` as OpenCV's two calibration modules are
/// called.
const MODEL_NAMES: &str = "plumb_bob, rational_polynomial, pinhole, equidistant, fisheye";

/// The lens model a FileStorage file states: OpenCV's calibration tutorial program
/// writes `fisheye_model: 0|1`, ROS-minded writers `distortion_model: NAME`; neither is
/// Brown–Conrady, which is what OpenCV's own stereo sample leaves unsaid. Both keys
/// given must agree.
fn lens_model(items: &Items, path: &Path) -> Result<DistortionModel> {
    let flag = match items.get("fisheye_model") {
        None => None,
        Some(i) => match items.vector(i, &[1])?[0] {
            0.0 => Some(DistortionModel::BrownConrady),
            1.0 => Some(DistortionModel::Equidistant),
            v => {
                return Err(Error::invalid(
                    items.what(i),
                    format!("expected 0 (pinhole) or 1 (fisheye), found {v}"),
                ))
            }
        },
    };
    let named = match items.get("distortion_model") {
        None => None,
        Some(i) => Some(match items.text(i)?.to_ascii_lowercase().as_str() {
            "plumb_bob" | "rational_polynomial" | "pinhole" | "brown-conrady" => {
                DistortionModel::BrownConrady
            }
            "equidistant" | "fisheye" => DistortionModel::Equidistant,
            other => {
                return Err(Error::invalid(
                    items.what(i),
                    format!("expected one of {MODEL_NAMES}, found \"{}\"", short(other)),
                ))
            }
        }),
    };
    match (flag, named) {
        (Some(a), Some(b)) if a != b => Err(Error::invalid(
            what(path, "distortion_model"),
            format!(
                "says {} but fisheye_model says {}",
                model_word(b),
                model_word(a)
            ),
        )),
        (a, b) => Ok(a.or(b).unwrap_or(DistortionModel::BrownConrady)),
    }
}

fn model_word(m: DistortionModel) -> &'static str {
    match m {
        DistortionModel::BrownConrady => "pinhole (Brown-Conrady)",
        DistortionModel::Equidistant => "fisheye (equidistant)",
    }
}
