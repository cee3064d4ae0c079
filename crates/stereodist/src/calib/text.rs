//! Calibration files of public stereo datasets, read into a [`Rig`].
//!
//! Each dataset has its own text format; the format is detected from the text so that
//! users pass one `--calib FILE` whatever its origin. A new format is a variant of
//! [`CalibFormat`], a line in [`CalibFormat::detect`] and a parser returning a [`Rig`].

use crate::camera::{CameraSource, Intrinsics, Rig};
use crate::error::{Error, Input, InputNames, Message, Result};
use crate::units::Length;
use std::path::Path;

/// The calibration formats we can read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum CalibFormat {
    /// Middlebury 2014 `calib.txt`: `cam0=[f 0 cx; 0 f cy; 0 0 1]`, `cam1=[...]`,
    /// `doffs=` px, `baseline=` mm, `width=`, `height=`, `ndisp=`, ...
    Middlebury,
    /// KITTI object-benchmark calib: rows `P0:` … `P3:` of 12 numbers (rectified 3×4
    /// projection matrices; P2 = left colour camera, P3 = right).
    KittiObject,
}

impl CalibFormat {
    /// The name printed in the camera source, so users see which reading was applied.
    pub fn name(self) -> &'static str {
        match self {
            CalibFormat::Middlebury => "Middlebury calib.txt",
            CalibFormat::KittiObject => "KITTI calib (P2/P3)",
        }
    }

    /// Recognises a format from its keys, ignoring blank and `#` lines, so that a file
    /// is never read under the wrong format's rules.
    pub fn detect(text: &str) -> Option<CalibFormat> {
        let starts = |prefix: &str| {
            text.lines().map(str::trim_start).any(|l| {
                l.strip_prefix(prefix)
                    .is_some_and(|r| r.trim_start().starts_with(['=', ':']))
            })
        };
        if starts("cam0") && starts("cam1") {
            Some(CalibFormat::Middlebury)
        } else if starts("P2") && starts("P3") {
            Some(CalibFormat::KittiObject)
        } else {
            None
        }
    }
}

/// Calibration files are a few hundred bytes; anything near this is not one.
const MAX_CALIB_BYTES: u64 = 1 << 20;

/// Reads a calibration file of any known format for pictures `width`×`height`.
pub fn load_calib(path: &Path, width: usize, height: usize) -> Result<Rig> {
    parse_calib(&read_calib_text(path)?, path, width, height)
}

/// A calibration file's text, size-limited and checked to be UTF-8.
pub(crate) fn read_calib_text(path: &Path) -> Result<String> {
    let bytes = crate::io::read_limited(path, MAX_CALIB_BYTES, "calibration file")?;
    String::from_utf8(bytes).map_err(|e| Error::Parse {
        path: path.to_path_buf(),
        line: line_of_byte(e.as_bytes(), e.utf8_error().valid_up_to()),
        message: "not UTF-8 text; expected a calibration text file".into(),
    })
}

/// Parses calibration text already in memory; `path` names it in errors and in the
/// rig's camera source.
pub fn parse_calib(text: &str, path: &Path, width: usize, height: usize) -> Result<Rig> {
    let Some(format) = CalibFormat::detect(text) else {
        // The stereo calibration formats (OpenCV, KITTI raw, our own rig file) give a rig
        // directly when they describe a rectified or parallel pair.
        if crate::calib::StereoFormat::detect(text).is_some() {
            let calib = crate::calib::parse_stereo_calib(text, path)?;
            return super::load::stereo_rig(&calib, path, width, height);
        }
        return Err(Error::invalid(
            path.display().to_string(),
            "unknown calibration format: expected Middlebury calib.txt (cam0=, cam1=, baseline=), \
             KITTI calib (P2:, P3:), OpenCV YAML/XML, KITTI calib_cam_to_cam.txt or a stereodist rig file",
        ));
    };
    crate::image::check_size(&path.display().to_string(), width as u64, height as u64)?;
    let cams = match format {
        CalibFormat::Middlebury => parse_middlebury(text, path, width, height)?,
        CalibFormat::KittiObject => parse_kitti(text, path)?,
    };
    cams.into_rig(format, path, width, height)
}

/// The pictures' size a Middlebury file states (`width=` and `height=`, both whole
/// numbers ≥ 1); KITTI files state none.
fn stated_size(format: CalibFormat, text: &str, path: &Path) -> Option<(usize, usize)> {
    match format {
        CalibFormat::Middlebury => {
            let v = |key| middlebury_value(text, path, key).ok();
            match (v("width"), v("height")) {
                (Some(w), Some(h))
                    if w >= 1.0 && h >= 1.0 && w.fract() == 0.0 && h.fract() == 0.0 =>
                {
                    Some((w as usize, h as usize))
                }
                _ => None,
            }
        }
        CalibFormat::KittiObject => None,
    }
}

/// A rectified dataset's calibration (Middlebury `calib.txt`, KITTI `P2`/`P3`) in
/// words, as `rig show` prints it. The rig of such a file depends on the pictures'
/// size (the principal points must lie inside them, the fields of view span them):
/// `size` when given, else the size a Middlebury file states (`width=`, `height=`),
/// else one assumed to have the principal point at its centre; the summary says which,
/// and how to give the size in `names`' words.
pub fn dataset_summary(
    text: &str,
    path: &Path,
    size: Option<(usize, usize)>,
    names: &dyn InputNames,
) -> Result<String> {
    use std::fmt::Write;
    let format = CalibFormat::detect(text).ok_or_else(|| {
        Error::invalid(
            path.display().to_string(),
            "not a dataset calibration: expected Middlebury calib.txt (cam0=, cam1=, baseline=) or KITTI calib (P2:, P3:)",
        )
    })?;
    let stated = stated_size(format, text, path);
    let (w, h, how) = match (size, stated) {
        (Some((w, h)), _) => (w, h, "as given".to_string()),
        (None, Some((w, h))) => (w, h, "from the file's width and height".to_string()),
        (None, None) => {
            // One of width= / height= alone is still used as stated.
            let stated = |key| match format {
                CalibFormat::Middlebury => middlebury_value(text, path, key)
                    .ok()
                    .filter(|v| (1.0..1e9).contains(v) && v.fract() == 0.0)
                    .map(|v| v as usize),
                CalibFormat::KittiObject => None,
            };
            let (sw, sh) = (stated("width"), stated("height"));
            let cams = match format {
                CalibFormat::Middlebury => {
                    parse_middlebury(text, path, sw.unwrap_or(0), sh.unwrap_or(0))?
                }
                CalibFormat::KittiObject => parse_kitti(text, path)?,
            };
            let cx = cams.left.cx.max(cams.right.cx);
            let cy = cams.left.cy.max(cams.right.cy);
            if !(cx.is_finite() && cy.is_finite() && cx >= 0.0 && cy >= 0.0 && cx < 1e6 && cy < 1e6)
            {
                return Err(Error::invalid(
                    format!("{}: {}", path.display(), cams.left_key),
                    format!(
                        "principal point ({cx}, {cy}) px: expected a point inside the pictures"
                    ),
                ));
            }
            let w = sw.unwrap_or(((2.0 * cx + 1.0).round() as usize).max(1));
            let h = sh.unwrap_or(((2.0 * cy + 1.0).round() as usize).max(1));
            (
                w,
                h,
                Message::new()
                    .text(format!(
                        "not stated in the file: assumed {w}x{h} px (principal point at the centre); give "
                    ))
                    .how(Input::PictureSize)
                    .text(" for your pictures")
                    .render(names),
            )
        }
    };
    let rig = parse_calib(text, path, w, h)?;
    let mut s = String::new();
    let _ = writeln!(s, "source: {} {}", format.name(), path.display());
    let _ = writeln!(s, "picture size: {w}x{h} px ({how})");
    for (name, k) in [("left", &rig.left), ("right", &rig.right)] {
        let _ = writeln!(
            s,
            "{name} camera: focal {:.3} x {:.3} px, principal point ({:.3}, {:.3}) px",
            k.fx, k.fy, k.cx, k.cy
        );
        let vfov = (2.0 * (h as f64 / (2.0 * k.fy)).atan()).to_degrees();
        let _ = writeln!(
            s,
            "  field of view: {:.2}° horizontal, {vfov:.2}° vertical",
            k.hfov(w).deg()
        );
    }
    let b = rig.baseline_m;
    let _ = writeln!(s, "baseline: {b:.6} m ({:.2} mm)", b * 1000.0);
    let _ = writeln!(
        s,
        "principal-point offset (cx_right − cx_left, Middlebury's doffs): {:.3} px",
        rig.doffs()
    );
    let _ = writeln!(
        s,
        "depth: Z = f·B / (d + offset) = {:.4} m·px / (d + {:.3} px)",
        rig.focal_px() * b,
        rig.doffs()
    );
    let _ = writeln!(
        s,
        "rectified: yes (a dataset's rectified pair: no distortion, no rotation between the cameras)"
    );
    Ok(s)
}

/// What every format boils down to before the shared checks.
struct Cameras {
    left: Intrinsics,
    right: Intrinsics,
    baseline_m: f64,
    /// How each value was named in the file, for error messages.
    left_key: &'static str,
    right_key: &'static str,
    baseline_key: &'static str,
    /// A principal-point offset the file states besides the matrices (`doffs`), to be
    /// checked against them.
    stated_doffs: Option<f64>,
}

impl Cameras {
    fn into_rig(
        self,
        format: CalibFormat,
        path: &Path,
        width: usize,
        height: usize,
    ) -> Result<Rig> {
        let what = |key: &str| format!("{}: {key}", path.display());
        let b = self.baseline_m;
        if !(b.is_finite() && b > 0.0) {
            return Err(Error::invalid(
                what(self.baseline_key),
                format!("the baseline must be > 0, found {b} m"),
            ));
        }
        for (key, k) in [(self.left_key, &self.left), (self.right_key, &self.right)] {
            if !(k.fx > 0.0 && k.fy > 0.0) {
                return Err(Error::invalid(
                    what(key),
                    format!(
                        "focal lengths must be > 0 px, found fx = {}, fy = {}",
                        k.fx, k.fy
                    ),
                ));
            }
            let (xmax, ymax) = (width as f64 - 0.5, height as f64 - 0.5);
            if !(k.cx >= -0.5 && k.cx <= xmax && k.cy >= -0.5 && k.cy <= ymax) {
                return Err(Error::invalid(
                    what(key),
                    format!(
                        "principal point ({}, {}) lies outside the {width}x{height} picture \
                         (expected x in [-0.5, {xmax}], y in [-0.5, {ymax}])",
                        k.cx, k.cy
                    ),
                ));
            }
        }
        // The rig model (and rectification itself) has both cameras share f and cy.
        let (l, r) = (self.left, self.right);
        let tol = 1e-6 * l.fx.max(1.0);
        for (name, a, c) in [("fx", l.fx, r.fx), ("fy", l.fy, r.fy), ("cy", l.cy, r.cy)] {
            if (a - c).abs() > tol {
                return Err(Error::invalid(
                    what(self.right_key),
                    format!(
                        "{name} = {c} differs from {}'s {name} = {a}; expected a rectified pair with equal values",
                        self.left_key
                    ),
                ));
            }
        }
        if let Some(doffs) = self.stated_doffs {
            let implied = r.cx - l.cx;
            if (doffs - implied).abs() > 1e-3 {
                return Err(Error::invalid(
                    what("doffs"),
                    format!(
                        "{doffs} px differs from {} cx − {} cx = {implied} px",
                        self.right_key, self.left_key
                    ),
                ));
            }
        }
        let source = CameraSource(format!(
            "{} {} (f = {} px, baseline = {} m)",
            format.name(),
            path.display(),
            crate::calib::plausible::num(l.fx),
            crate::calib::plausible::num(b)
        ));
        Rig::new(width, height, l, r, Length::from_m(b), source)
    }
}

/// One `key=value` / `key: value` line.
pub(crate) struct Entry<'a> {
    pub line: usize,
    pub key: &'a str,
    pub value: &'a str,
}

/// Splits the text into entries at `sep`, refusing lines without it and repeated keys
/// (a second value would otherwise silently win or lose).
pub(crate) fn entries<'a>(text: &'a str, path: &Path, sep: char) -> Result<Vec<Entry<'a>>> {
    let mut out: Vec<Entry<'a>> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let t = raw.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let parse_err = |message: String| Error::Parse {
            path: path.to_path_buf(),
            line,
            message,
        };
        let (key, value) = t
            .split_once(sep)
            .map(|(k, v)| (k.trim(), v.trim()))
            .filter(|(k, _)| !k.is_empty() && !k.contains(char::is_whitespace))
            .ok_or_else(|| {
                let form = if sep == '=' {
                    "key=value"
                } else {
                    "key: value"
                };
                parse_err(format!("expected '{form}', found '{}'", short(t)))
            })?;
        if let Some(first) = out.iter().find(|e| e.key == key) {
            return Err(parse_err(format!(
                "'{key}' is given again (first on line {})",
                first.line
            )));
        }
        out.push(Entry { line, key, value });
    }
    Ok(out)
}

fn find<'e, 'a>(entries: &'e [Entry<'a>], key: &str, path: &Path) -> Result<&'e Entry<'a>> {
    entries
        .iter()
        .find(|e| e.key == key)
        .ok_or_else(|| Error::invalid(format!("{}: {key}", path.display()), "missing key"))
}

fn number(e: &Entry, token: &str, path: &Path) -> Result<f64> {
    let v: f64 = token.parse().map_err(|_| Error::Parse {
        path: path.to_path_buf(),
        line: e.line,
        message: format!("{}: expected a number, found '{}'", e.key, short(token)),
    })?;
    if !v.is_finite() {
        return Err(Error::invalid(
            format!("{}: {}", path.display(), e.key),
            format!("expected a finite number, found {v} (line {})", e.line),
        ));
    }
    Ok(v)
}

/// A Middlebury scalar such as `ndisp`, for the evaluation cases that need more than
/// the rig.
pub(crate) fn middlebury_value(text: &str, path: &Path, key: &str) -> Result<f64> {
    let entries = entries(text, path, '=')?;
    let e = find(&entries, key, path)?;
    number(e, e.value, path)
}

fn parse_middlebury(text: &str, path: &Path, width: usize, height: usize) -> Result<Cameras> {
    let entries = entries(text, path, '=')?;
    let what = |key: &str| format!("{}: {key}", path.display());
    let matrix = |key: &'static str| -> Result<Intrinsics> {
        let e = find(&entries, key, path)?;
        let inner = e
            .value
            .strip_prefix('[')
            .and_then(|v| v.strip_suffix(']'))
            .ok_or_else(|| Error::Parse {
                path: path.to_path_buf(),
                line: e.line,
                message: format!(
                    "{key}: expected a matrix in brackets [a b c; d e f; g h i], found '{}'",
                    short(e.value)
                ),
            })?;
        let rows = inner
            .split(';')
            .map(|row| {
                row.split_whitespace()
                    .map(|t| number(e, t, path))
                    .collect::<Result<Vec<f64>>>()
            })
            .collect::<Result<Vec<_>>>()?;
        let shape: Vec<usize> = rows.iter().map(Vec::len).collect();
        if shape != [3, 3, 3] {
            return Err(Error::invalid(
                what(key),
                format!(
                    "expected a 3x3 matrix, found rows of {shape:?} numbers (line {})",
                    e.line
                ),
            ));
        }
        let zero = |v: f64| v.abs() <= 1e-9;
        if !(zero(rows[0][1])
            && zero(rows[1][0])
            && zero(rows[2][0])
            && zero(rows[2][1])
            && (rows[2][2] - 1.0).abs() <= 1e-9)
        {
            return Err(Error::invalid(
                what(key),
                format!(
                    "expected [f 0 cx; 0 f cy; 0 0 1], found '{}' (line {})",
                    short(e.value),
                    e.line
                ),
            ));
        }
        Ok(Intrinsics {
            fx: rows[0][0],
            fy: rows[1][1],
            cx: rows[0][2],
            cy: rows[1][2],
        })
    };
    let scalar = |key: &str| -> Result<Option<f64>> {
        match entries.iter().find(|e| e.key == key) {
            Some(e) => number(e, e.value, path).map(Some),
            None => Ok(None),
        }
    };
    let left = matrix("cam0")?;
    let right = matrix("cam1")?;
    let baseline_mm = {
        let e = find(&entries, "baseline", path)?;
        number(e, e.value, path)?
    };
    for (key, actual) in [("width", width), ("height", height)] {
        if let Some(v) = scalar(key)? {
            if v != actual as f64 {
                return Err(Error::invalid(
                    what(key),
                    format!("the file is for pictures with {key} {v}, but the pictures' {key} is {actual}"),
                ));
            }
        }
    }
    Ok(Cameras {
        left,
        right,
        baseline_m: Length::from_mm(baseline_mm).m(),
        left_key: "cam0",
        right_key: "cam1",
        baseline_key: "baseline",
        stated_doffs: scalar("doffs")?,
    })
}

fn parse_kitti(text: &str, path: &Path) -> Result<Cameras> {
    let entries = entries(text, path, ':')?;
    // Every row is numeric; parse them all so a damaged file is refused, not half-read.
    let rows = entries
        .iter()
        .map(|e| {
            e.value
                .split_whitespace()
                .map(|t| number(e, t, path))
                .collect::<Result<Vec<f64>>>()
        })
        .collect::<Result<Vec<_>>>()?;
    let projection = |key: &str| -> Result<[f64; 12]> {
        let i = entries
            .iter()
            .position(|e| e.key == key)
            .ok_or_else(|| Error::invalid(format!("{}: {key}", path.display()), "missing key"))?;
        let p: [f64; 12] = rows[i].as_slice().try_into().map_err(|_| {
            Error::invalid(
                format!("{}: {key}", path.display()),
                format!(
                    "expected 12 numbers (a 3x4 matrix), found {} (line {})",
                    rows[i].len(),
                    entries[i].line
                ),
            )
        })?;
        let zero = |v: f64| v.abs() <= 1e-9;
        if !(zero(p[1]) && zero(p[4]) && zero(p[8]) && zero(p[9]) && (p[10] - 1.0).abs() <= 1e-9) {
            return Err(Error::invalid(
                format!("{}: {key}", path.display()),
                format!(
                    "expected a rectified projection [f 0 cx tx; 0 f cy ty; 0 0 1 tz], found {:?} (line {})",
                    p, entries[i].line
                ),
            ));
        }
        Ok(p)
    };
    let p2 = projection("P2")?;
    let p3 = projection("P3")?;
    let k = |p: &[f64; 12]| Intrinsics {
        fx: p[0],
        fy: p[5],
        cx: p[2],
        cy: p[6],
    };
    Ok(Cameras {
        left: k(&p2),
        right: k(&p3),
        baseline_m: (p2[3] - p3[3]) / p2[0],
        left_key: "P2",
        right_key: "P3",
        baseline_key: "P2/P3 baseline (P2[0,3] − P3[0,3]) / f",
        stated_doffs: None,
    })
}

/// A value or line for an error message, cut short so messages stay one line.
fn short(s: &str) -> String {
    let mut out: String = s.chars().take(60).collect();
    if s.chars().nth(60).is_some() {
        out.push('…');
    }
    out
}

fn line_of_byte(bytes: &[u8], offset: usize) -> usize {
    1 + bytes[..offset.min(bytes.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    const MOTORCYCLE: &str = "cam0=[999.421 0 294.182; 0 999.421 252.932; 0 0 1]
cam1=[999.421 0 326.96; 0 999.421 252.932; 0 0 1]
doffs=32.778
baseline=193.001
width=741
height=497
ndisp=70
isint=0
vmin=7
vmax=65
dyavg=0.23
dymax=0.379
";

    const KITTI: &str = "P0: 7.215377e+02 0 6.095593e+02 0 0 7.215377e+02 1.72854e+02 0 0 0 1 0
P1: 7.215377e+02 0 6.095593e+02 -3.875744e+02 0 7.215377e+02 1.72854e+02 0 0 0 1 0
P2: 7.215377e+02 0 6.095593e+02 4.485728e+01 0 7.215377e+02 1.72854e+02 2.163791e-01 0 0 1 2.745884e-03
P3: 7.215377e+02 0 6.095593e+02 -3.395242e+02 0 7.215377e+02 1.72854e+02 2.199936e+00 0 0 1 2.729905e-03
R0_rect: 1 0 0 0 1 0 0 0 1
";

    fn p() -> &'static Path {
        Path::new("dir/calib.txt")
    }

    #[test]
    fn detects_formats() {
        assert_eq!(
            CalibFormat::detect(MOTORCYCLE),
            Some(CalibFormat::Middlebury)
        );
        assert_eq!(CalibFormat::detect(KITTI), Some(CalibFormat::KittiObject));
        assert_eq!(CalibFormat::detect("fx=1\nfy=2\n"), None);
        assert_eq!(CalibFormat::detect("P22: 1\nP33: 2"), None);
        let err = parse_calib("hello\n", p(), 10, 10).unwrap_err().to_string();
        assert!(
            err.contains("unknown calibration format") && err.contains("calib.txt"),
            "{err}"
        );
    }

    #[test]
    fn middlebury_motorcycle() {
        let rig = parse_calib(MOTORCYCLE, p(), 741, 497).unwrap();
        assert!((rig.focal_px() - 999.421).abs() < 1e-9);
        assert!((rig.doffs() - 32.778).abs() < 1e-9, "{}", rig.doffs());
        assert!((rig.baseline_m - 0.193001).abs() < 1e-12);
        assert!((rig.left.cy - 252.932).abs() < 1e-9);
        assert!(
            rig.source.0.contains("Middlebury") && rig.source.0.contains("dir/calib.txt"),
            "{}",
            rig.source
        );
        // Z = baseline · f / (d + doffs), in mm in Middlebury's documentation.
        let z = rig.depth_m(40.0).unwrap();
        assert!((z - 0.193001 * 999.421 / (40.0 + 32.778)).abs() < 1e-12);
    }

    #[test]
    fn kitti_p2_p3() {
        let rig = parse_calib(KITTI, Path::new("k.txt"), 1242, 375).unwrap();
        assert!((rig.focal_px() - 721.5377).abs() < 1e-9);
        assert!(
            (rig.baseline_m - 0.532725).abs() < 1e-5,
            "{}",
            rig.baseline_m
        );
        assert!((rig.left.cx - 609.5593).abs() < 1e-9 && rig.doffs().abs() < 1e-12);
        assert!((rig.left.cy - 172.854).abs() < 1e-9);
        assert!(
            rig.source.0.contains("KITTI") && rig.source.0.contains("k.txt"),
            "{}",
            rig.source
        );
    }

    /// `text` with the line starting `key` replaced by `line` (or removed when empty).
    fn edit(text: &str, key: &str, line: &str) -> String {
        text.lines()
            .filter_map(|l| {
                if l.starts_with(key) {
                    (!line.is_empty()).then_some(line)
                } else {
                    Some(l)
                }
            })
            .map(|l| format!("{l}\n"))
            .collect()
    }

    #[test]
    fn bad_middlebury_files() {
        // (edited key, replacement line, expected kind: parse line or invalid key, fragment)
        let cases: &[(&str, &str, Option<usize>, &str)] = &[
            (
                "baseline",
                "baseline 193",
                Some(4),
                "expected 'key=value', found 'baseline 193'",
            ),
            (
                "baseline",
                "baseline=abc",
                Some(4),
                "baseline: expected a number, found 'abc'",
            ),
            ("baseline", "baseline=nan", None, "baseline"),
            ("baseline", "baseline=0", None, "must be > 0"),
            ("baseline", "baseline=-193", None, "must be > 0"),
            ("baseline", "", None, "baseline: missing key"),
            ("cam1", "", None, "detect"),
            (
                "cam0",
                "cam0=[999.421 0 294.182; 0 999.421 252.932]",
                None,
                "cam0: expected a 3x3 matrix, found rows of [3, 3]",
            ),
            (
                "cam0",
                "cam0=[999.421 0 294.182 1; 0 999.421 252.932; 0 0 1]",
                None,
                "[4, 3, 3]",
            ),
            (
                "cam0",
                "cam0=999.421 0 294.182; 0 999.421 252.932; 0 0 1",
                Some(1),
                "in brackets",
            ),
            (
                "cam0",
                "cam0=[999.421 0 2x4.182; 0 999.421 252.932; 0 0 1]",
                Some(1),
                "found '2x4.182'",
            ),
            (
                "cam0",
                "cam0=[NaN 0 294.182; 0 999.421 252.932; 0 0 1]",
                None,
                "cam0: expected a finite number, found NaN",
            ),
            (
                "cam0",
                "cam0=[999.421 0 -294.182; 0 999.421 252.932; 0 0 1]",
                None,
                "cam0: principal point (-294.182",
            ),
            (
                "cam1",
                "cam1=[999.421 0 326.96; 0 999.421 800; 0 0 1]",
                None,
                "cam1: principal point",
            ),
            (
                "cam1",
                "cam1=[1000 0 326.96; 0 1000 252.932; 0 0 1]",
                None,
                "cam1: fx = 1000 differs",
            ),
            (
                "cam0",
                "cam0=[999.421 5 294.182; 0 999.421 252.932; 0 0 1]",
                None,
                "expected [f 0 cx; 0 f cy; 0 0 1]",
            ),
            ("doffs", "doffs=30", None, "doffs: 30 px differs"),
            (
                "width",
                "width=740",
                None,
                "width: the file is for pictures with width 740, but the pictures' width is 741",
            ),
            ("height", "height=248.5", None, "height"),
            (
                "ndisp",
                "ndisp=70\nbaseline=1",
                Some(8),
                "'baseline' is given again (first on line 4)",
            ),
        ];
        for &(key, line, parse_line, want) in cases {
            let text = edit(MOTORCYCLE, key, line);
            let err = parse_calib(&text, p(), 741, 497).unwrap_err();
            let msg = err.to_string();
            if want == "detect" {
                assert!(msg.contains("unknown calibration format"), "{msg}");
                continue;
            }
            assert!(
                msg.contains(want),
                "{key} -> {line:?}: {msg:?} should contain {want:?}"
            );
            assert!(msg.contains("dir/calib.txt"), "{msg}");
            match (parse_line, &err) {
                (Some(n), Error::Parse { line, .. }) => assert_eq!(*line, n, "{msg}"),
                (None, Error::InvalidValue { .. }) => {}
                _ => panic!("wrong kind of error for {key} -> {line:?}: {err:?}"),
            }
        }
        // The pictures' own size must match too.
        let msg = parse_calib(MOTORCYCLE, p(), 741, 500)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("height 497") && msg.contains("is 500"),
            "{msg}"
        );
    }

    #[test]
    fn bad_kitti_files() {
        let cases: &[(&str, &str, Option<usize>, &str)] = &[
            ("P3", "P3: 7.215377e+02 0 6.095593e+02 0 7.215377e+02 1.72854e+02 0 0 0 1 0", None, "P3: expected 12 numbers (a 3x4 matrix), found 11"),
            ("P2", "P2: 7.215377e+02 0 6.095593e+02 4.485728e+01 0 7.215377e+02 1.72854e+02 0 0 0 1 0 5", None, "found 13"),
            ("P2", "P2: 7.215377e+02 0 6.095593e+02 -5e+02 0 7.215377e+02 1.72854e+02 0 0 0 1 0", None, "must be > 0"),
            ("P2", "P2: 7.215377e+02 0 6.095593e+02 -3.395242e+02 0 7.215377e+02 1.72854e+02 0 0 0 1 0", None, "must be > 0"),
            ("P2", "P2: 7.215377e+02 0 6.095593e+02 4.4e+01 0 7.215377e+02 1.72854e+02 0 0 0 1 zero", Some(3), "P2: expected a number, found 'zero'"),
            ("P2", "P2: 7.215377e+02 0 1609.5593 4.4e+01 0 7.215377e+02 1.72854e+02 0 0 0 1 0", None, "P2: principal point (1609.5593"),
            ("P2", "P2: inf 0 6.095593e+02 4.4e+01 0 7.215377e+02 1.72854e+02 0 0 0 1 0", None, "P2: expected a finite number"),
            ("P2", "P2: 7.215377e+02 0 6.095593e+02 4.4e+01 0 7.215377e+02 1.72854e+02 0 0 0 2 0", None, "rectified projection"),
            ("R0_rect", "R0_rect 1 0 0", Some(5), "expected 'key: value'"),
            ("R0_rect", "R0_rect: 1 0 x", Some(5), "R0_rect: expected a number, found 'x'"),
        ];
        for &(key, line, parse_line, want) in cases {
            let text = edit(KITTI, key, line);
            let err = parse_calib(&text, Path::new("k.txt"), 1242, 375).unwrap_err();
            let msg = err.to_string();
            assert!(
                msg.contains(want),
                "{key} -> {line:?}: {msg:?} should contain {want:?}"
            );
            assert!(msg.contains("k.txt"), "{msg}");
            match (parse_line, &err) {
                (Some(n), Error::Parse { line, .. }) => assert_eq!(*line, n, "{msg}"),
                (None, Error::InvalidValue { .. }) => {}
                _ => panic!("wrong kind of error for {key} -> {line:?}: {err:?}"),
            }
        }
        // Principal point inside a 1242-wide picture but not a 600-wide one.
        let msg = parse_calib(KITTI, Path::new("k.txt"), 600, 375)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("P2: principal point") && msg.contains("600x375"),
            "{msg}"
        );
    }

    #[test]
    fn files_that_are_not_calibration_text() {
        let dir = std::env::temp_dir().join(format!("stereodist-calib-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let binary = dir.join("binary.txt");
        std::fs::write(&binary, b"cam0=[1 0 0; 0 1 0; 0 0 1]\n\xff\xfe\n").unwrap();
        match load_calib(&binary, 10, 10).unwrap_err() {
            Error::Parse { line, message, .. } => {
                assert!(line == 2 && message.contains("UTF-8"), "{line}: {message}")
            }
            other => panic!("{other}"),
        }
        let huge = dir.join("huge.txt");
        std::fs::write(&huge, vec![b'#'; MAX_CALIB_BYTES as usize + 1]).unwrap();
        let msg = load_calib(&huge, 10, 10).unwrap_err().to_string();
        assert!(
            msg.contains("huge.txt") && msg.contains("larger than any calibration file"),
            "{msg}"
        );
        let ok = dir.join("calib.txt");
        std::fs::write(&ok, MOTORCYCLE).unwrap();
        assert!(load_calib(&ok, 741, 497).is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn middlebury_ndisp_value() {
        assert_eq!(middlebury_value(MOTORCYCLE, p(), "ndisp").unwrap(), 70.0);
        assert!(middlebury_value(MOTORCYCLE, p(), "nope").is_err());
    }
}
