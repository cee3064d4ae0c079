//! stereodist's own rig file (TOML), as [`StereoCalibration::to_toml`] writes it; the
//! format is in the [parent module's docs](super).

use super::*;

/// The keys of the native file, by section; anything else is refused.
pub(super) const NATIVE_KEYS: &[&str] = &[
    "format",
    "version",
    "source",
    "width_px",
    "height_px",
    "translation_unit",
    "distortion_model",
    "left.focal_x_px",
    "left.focal_y_px",
    "left.skew_px",
    "left.cx_px",
    "left.cy_px",
    "left.distortion",
    "right.focal_x_px",
    "right.focal_y_px",
    "right.skew_px",
    "right.cx_px",
    "right.cy_px",
    "right.distortion",
    "pose.rotation_deg",
    "pose.translation_m",
    "pose.translation_target_units",
    "rectified.width_px",
    "rectified.height_px",
    "rectified.left_rotation_deg",
    "rectified.right_rotation_deg",
    "rectified.left_projection_px",
    "rectified.right_projection_px",
    "rectified.disparity_to_depth",
];

/// Reads the file with the `toml` crate, keeping each value's line for messages, and
/// flattens it to dotted keys (`left.cx_px`) so every format shares one set of checks.
pub(super) fn parse_toml<'a>(text: &str, path: &'a Path) -> Result<Items<'a>> {
    use toml::de::{DeTable, DeValue};
    let line_at = |offset: usize| 1 + text[..offset.min(text.len())].matches('\n').count();
    let doc = DeTable::parse(text).map_err(|e| {
        let line = e.span().map_or(1, |s| line_at(s.start));
        let shown = text.lines().nth(line - 1).unwrap_or("").trim();
        parse_err(
            path,
            line,
            format!(
                "not valid TOML: {} in '{}'",
                one_line(e.message()),
                short(shown)
            ),
        )
    })?;
    let mut items: Vec<Item> = Vec::new();
    let mut add = |key: String, value: &toml::Spanned<DeValue>| -> Result<()> {
        let line = line_at(value.span().start);
        if !NATIVE_KEYS.contains(&key.as_str()) {
            return Err(parse_err(path, line, format!("unknown key '{key}'")));
        }
        let value = toml_value(value.get_ref())
            .map_err(|found| parse_err(path, line, format!("{key}: expected {found}")))?;
        items.push(Item { key, line, value });
        Ok(())
    };
    for (name, value) in doc.get_ref() {
        match value.get_ref() {
            DeValue::Table(section) => {
                for (k, v) in section {
                    add(format!("{}.{}", name.get_ref(), k.get_ref()), v)?;
                }
            }
            _ => add(name.get_ref().to_string(), value)?,
        }
    }
    Ok(Items { path, items })
}

/// toml's messages span lines (a caret under the column); ours are one line.
fn one_line(message: &str) -> String {
    message.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// A number, a text, a list of numbers or a list of equal-length rows; `Err` says what
/// was expected instead of what was found.
fn toml_value(value: &toml::de::DeValue) -> std::result::Result<Value, String> {
    use toml::de::DeValue;
    let scalar = |v: &DeValue| -> Option<f64> {
        match v {
            DeValue::Integer(i) => {
                let digits = i.as_str().replace('_', "");
                i64::from_str_radix(&digits, i.radix())
                    .map(|i| i as f64)
                    .ok()
                    .or_else(|| (i.radix() == 10).then(|| digits.parse().ok()).flatten())
            }
            DeValue::Float(f) => f.as_str().replace('_', "").parse().ok(),
            _ => None,
        }
    };
    let kind = |v: &DeValue| match v {
        DeValue::String(_) => "a string",
        DeValue::Integer(_) | DeValue::Float(_) => "a number",
        DeValue::Boolean(_) => "a boolean",
        DeValue::Datetime(_) => "a date",
        DeValue::Array(_) => "an array",
        DeValue::Table(_) => "a table",
    };
    match value {
        DeValue::String(s) => Ok(Value::Text(s.to_string())),
        DeValue::Array(a)
            if a.iter().all(|r| matches!(r.get_ref(), DeValue::Array(_))) && !a.is_empty() =>
        {
            let mut rows: Vec<Vec<f64>> = Vec::new();
            for row in a.iter() {
                let DeValue::Array(row) = row.get_ref() else {
                    unreachable!("checked above")
                };
                rows.push(
                    row.iter()
                        .map(|v| {
                            scalar(v.get_ref())
                                .ok_or_else(|| format!("a number, found {}", kind(v.get_ref())))
                        })
                        .collect::<std::result::Result<_, _>>()?,
                );
            }
            let cols = rows[0].len();
            if rows.iter().any(|r| r.len() != cols) {
                let shape: Vec<usize> = rows.iter().map(Vec::len).collect();
                return Err(format!("rows of equal length, found {shape:?}"));
            }
            Ok(Value::Matrix {
                rows: rows.len(),
                cols,
                data: rows.concat(),
            })
        }
        DeValue::Array(a) => Ok(Value::Numbers(
            a.iter()
                .map(|v| {
                    scalar(v.get_ref())
                        .ok_or_else(|| format!("a number, found {}", kind(v.get_ref())))
                })
                .collect::<std::result::Result<_, _>>()?,
        )),
        v => scalar(v)
            .map(|x| Value::Numbers(vec![x]))
            .ok_or_else(|| format!("a number, a \"string\" or an array, found {}", kind(v))),
    }
}

pub(super) fn native(text: &str, path: &Path) -> Result<StereoCalibration> {
    let items = parse_toml(text, path)?;
    let g = |k: &str| items.any(&[k]);
    let version = items.vector(g("version")?, &[1])?[0];
    if version != 1.0 {
        return Err(Error::invalid(
            what(path, "version"),
            format!("expected 1, found {version}"),
        ));
    }
    let unit = translation_unit(&items, path)?;
    let model = distortion_model(&items, path)?;
    let (k1, d1) = camera(&items, "left", model)?;
    let (k2, d2) = camera(&items, "right", model)?;
    let t_key = match unit {
        TranslationUnit::Metres => "pose.translation_m",
        TranslationUnit::Unknown => "pose.translation_target_units",
    };
    let t = items.vector(g(t_key)?, &[3])?;
    let rectified = rectified(&items)?;
    let source = match items.get("source") {
        Some(s) => format!(
            "{} {} (from {})",
            StereoFormat::Native.name(),
            path.display(),
            items.text(s)?
        ),
        None => format!("{} {}", StereoFormat::Native.name(), path.display()),
    };
    let k = |key: &str| what(path, key);
    let cal = StereoCalibration {
        width: size(&items, "width_px")?,
        height: size(&items, "height_px")?,
        k1,
        d1,
        k2,
        d2,
        model,
        r: rotation(&items, "pose.rotation_deg")?,
        t: [t[0], t[1], t[2]],
        unit,
        rectified,
        source,
        keys: Keys {
            k1: k("[left]"),
            d1: k("left.distortion"),
            k2: k("[right]"),
            d2: k("right.distortion"),
            r: k("pose.rotation_deg"),
            t: k(t_key),
            r1: k("rectified.left_rotation_deg"),
            r2: k("rectified.right_rotation_deg"),
            p1: k("rectified.left_projection_px"),
            p2: k("rectified.right_projection_px"),
            size: k("width_px/height_px"),
        },
    };
    cal.validate()?;
    Ok(cal)
}

/// The one number at `key`.
fn scalar(items: &Items, key: &str) -> Result<f64> {
    Ok(items.vector(items.any(&[key])?, &[1])?[0])
}

/// The whole number of pixels at `key` (at most a million).
fn size(items: &Items, key: &str) -> Result<usize> {
    let i = items.any(&[key])?;
    let v = items.vector(i, &[1])?[0];
    if !(v >= 0.0 && v.fract() == 0.0 && v <= 1e6) {
        return Err(Error::invalid(
            items.what(i),
            format!("expected a whole number of pixels, found {v}"),
        ));
    }
    Ok(v as usize)
}

/// The rotation whose Rodrigues vector, in degrees, is at `key`.
fn rotation(items: &Items, key: &str) -> Result<Mat3> {
    let v = items.vector(items.any(&[key])?, &[3])?;
    Ok(rodrigues([
        v[0].to_radians(),
        v[1].to_radians(),
        v[2].to_radians(),
    ]))
}

/// `translation_unit`: `"m"` or `"unknown"`.
fn translation_unit(items: &Items, path: &Path) -> Result<TranslationUnit> {
    match items.text(items.any(&["translation_unit"])?)?.as_str() {
        "m" => Ok(TranslationUnit::Metres),
        "unknown" => Ok(TranslationUnit::Unknown),
        other => Err(Error::invalid(
            what(path, "translation_unit"),
            format!("expected \"m\" or \"unknown\", found \"{}\"", short(other)),
        )),
    }
}

/// `distortion_model`: `"brown-conrady"` or `"equidistant"`.
fn distortion_model(items: &Items, path: &Path) -> Result<DistortionModel> {
    match items.text(items.any(&["distortion_model"])?)?.as_str() {
        "brown-conrady" => Ok(DistortionModel::BrownConrady),
        "equidistant" => Ok(DistortionModel::Equidistant),
        other => Err(Error::invalid(
            what(path, "distortion_model"),
            format!(
                "expected \"brown-conrady\" or \"equidistant\", found \"{}\"",
                short(other)
            ),
        )),
    }
}

/// The camera matrix and distortion coefficients of the table `[s]` (`left`, `right`).
fn camera(items: &Items, s: &str, model: DistortionModel) -> Result<(Mat3, Vec<f64>)> {
    let scalar = |k: &str| scalar(items, &format!("{s}.{k}"));
    let k = [
        [scalar("focal_x_px")?, scalar("skew_px")?, scalar("cx_px")?],
        [0.0, scalar("focal_y_px")?, scalar("cy_px")?],
        [0.0, 0.0, 1.0],
    ];
    let lens: &[usize] = match model {
        DistortionModel::BrownConrady => DIST_LENGTHS,
        DistortionModel::Equidistant => &[4],
    };
    Ok((
        k,
        items.vector(items.any(&[&format!("{s}.distortion")])?, lens)?,
    ))
}

/// The `[rectified]` table, when the file has one.
fn rectified(items: &Items) -> Result<Option<Rectified>> {
    if !items.items.iter().any(|i| i.key.starts_with("rectified.")) {
        return Ok(None);
    }
    let g = |k: &str| items.any(&[k]);
    Ok(Some(Rectified {
        width: size(items, "rectified.width_px")?,
        height: size(items, "rectified.height_px")?,
        r1: rotation(items, "rectified.left_rotation_deg")?,
        r2: rotation(items, "rectified.right_rotation_deg")?,
        p1: items.mat(g("rectified.left_projection_px")?)?,
        p2: items.mat(g("rectified.right_projection_px")?)?,
        q: items
            .get("rectified.disparity_to_depth")
            .map(|q| items.mat(q))
            .transpose()?,
    }))
}
