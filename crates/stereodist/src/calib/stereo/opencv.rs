//! An OpenCV FileStorage file (YAML or XML, read into the same items) as a stereo
//! calibration: `K1 D1 K2 D2 R T`, optional `R1 R2 P1 P2 Q`.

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
    let (width, height) = match (items.get("image_width"), items.get("image_height")) {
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
    };
    let t = items.vector(ti, &[3])?;
    let rect_keys = ["R1", "R2", "P1", "P2"];
    let present: Vec<&str> = rect_keys
        .iter()
        .copied()
        .filter(|k| items.get(k).is_some())
        .collect();
    let rectified = if present.is_empty() {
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
    };
    // `stereodist calibrate` writes `translation_unit: "m"`; OpenCV's files say nothing.
    let unit = match items.get("translation_unit") {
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
    };
    let cal = StereoCalibration {
        width,
        height,
        k1: items.mat(k1i)?,
        d1: items.vector(d1i, DIST_LENGTHS)?,
        k2: items.mat(k2i)?,
        d2: items.vector(d2i, DIST_LENGTHS)?,
        model: DistortionModel::BrownConrady,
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
