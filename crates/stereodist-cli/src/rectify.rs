//! `stereodist rectify`: the row-aligned, undistorted pictures of a calibrated pair, for
//! other stereo tools, for looking at (do the rows line up?), and as a check of the
//! calibration itself.

use crate::depth::{check_file_target, prepare_folder};
use anyhow::{bail, Context, Result};
use clap::Args;
use std::fmt::Write as _;
use std::path::PathBuf;
use stereodist::calib::load_calibration;
use stereodist::calib::{
    needs_rectification, rectification_of, DistortionModel, Keys, TranslationUnit,
};
use stereodist::geometry::IDENTITY;
use stereodist::io::LoadedPair;
use stereodist::io::{check_target, write_all_atomic};
use stereodist::output::decode_rgb;
use stereodist::rectify::{remap, RectifyMap, RectifyMaps};
use stereodist::{load_pair, GrayImage, Length, Rectification, StereoCalibration};

#[derive(Args, Debug)]
pub struct RectifyArgs {
    /// Left picture (PNG or JPEG), as the calibrated left camera took it.
    pub left: PathBuf,
    /// Right picture (PNG or JPEG), same size as the left.
    pub right: PathBuf,
    /// Stereo calibration: OpenCV YAML/XML (stereoCalibrate), KITTI calib_cam_to_cam.txt,
    /// a stereodist rig file, or a ROS camera_info pair as LEFT.yaml,RIGHT.yaml.
    #[arg(long, value_name = "FILE")]
    pub calib: Option<PathBuf>,
    /// Length of the calibration's translation unit when it is not metres, e.g. the
    /// chessboard square of an OpenCV calibration: 25mm. Only the baseline printed and
    /// the --rig-out file depend on it; the pictures do not.
    #[arg(long, value_name = "LENGTH")]
    pub unit: Option<Length>,
    /// Folder for left.png and right.png (created if missing); colour when both
    /// pictures are colour, else 8-bit grey.
    #[arg(short = 'o', long = "out", value_name = "DIR")]
    pub out: PathBuf,
    /// Also write the rectified pair's rig (stereodist TOML: the pinhole cameras of the
    /// written pictures, no rotation, no distortion), for measuring on them.
    #[arg(long, value_name = "FILE")]
    pub rig_out: Option<PathBuf>,
}

pub fn run(a: RectifyArgs) -> Result<()> {
    let Some(calib_path) = &a.calib else {
        bail!("--calib: rectifying needs the pair's stereo calibration (e.g. OpenCV's stereoCalibrate YAML)");
    };
    let mut calib = load_calibration(calib_path)?;
    let in_metres = translation_in_metres(&a, &mut calib, calib_path)?;
    let pair = load_pair(&a.left, &a.right)?;
    let (w, h) = (pair.left.width(), pair.left.height());
    let rect = rectification_of(&calib, w, h)
        .with_context(|| format!("rectifying {}", a.left.display()))?;

    prepare_folder(&a.out).with_context(|| format!("--out {}", a.out.display()))?;
    for name in ["left.png", "right.png"] {
        check_target(&a.out.join(name)).with_context(|| format!("--out {}", a.out.display()))?;
    }
    if let Some(rig) = &a.rig_out {
        check_file_target(rig).with_context(|| format!("--rig-out {}", rig.display()))?;
    }

    let maps = rect.maps();
    let left = remap(&pair.left, &maps.left);
    let right = remap(&pair.right, &maps.right);
    let (left_path, right_path) = (a.out.join("left.png"), a.out.join("right.png"));
    let rig_toml = rectified_calibration(&rect, &calib).to_toml();
    let rectified = [(&left, &left_path), (&right, &right_path)];
    write_outputs(&a, &pair, &maps, rectified, &rig_toml)?;

    let mut s = String::new();
    let _ = writeln!(
        s,
        "pictures: {w}x{h} px, rectified to {}x{} px",
        left.width(),
        left.height()
    );
    let _ = writeln!(s, "calibration: {}", calib.source);
    if !needs_rectification(&calib, w, h) {
        let _ = writeln!(
            s,
            "note: the calibration's cameras are parallel and distortion-free; the pictures change little"
        );
    }
    let f = rect.left.rectified;
    let _ = writeln!(s, "rectified focal length: {:.2} px", f.fx);
    let baseline = if in_metres {
        format!("{:.4} m", rect.baseline_m)
    } else {
        format!(
            "{:.4} calibration units (the file does not say which; give --unit for metres)",
            rect.baseline_m
        )
    };
    let _ = writeln!(s, "baseline: {baseline}");
    let r = rect.right.rectified;
    let _ = writeln!(
        s,
        "principal point: left ({:.2}, {:.2}) px, right ({:.2}, {:.2}) px",
        f.cx, f.cy, r.cx, r.cy
    );
    let _ = writeln!(
        s,
        "rotation to the rectified frame: left {:.3}°, right {:.3}°",
        rotation_deg(&rect.r1),
        rotation_deg(&rect.r2)
    );
    for (name, map, source) in [
        ("left", &maps.left, &pair.left),
        ("right", &maps.right, &pair.right),
    ] {
        let n = outside(map, source);
        let _ = writeln!(
            s,
            "outside the {name} picture (black): {n} px ({:.1} %)",
            100.0 * n as f64 / (w * h) as f64
        );
    }
    let _ = writeln!(s, "files:");
    let _ = writeln!(s, "  {}", left_path.display());
    let _ = writeln!(s, "  {}", right_path.display());
    if let Some(p) = &a.rig_out {
        let _ = writeln!(s, "  {}", p.display());
    }
    print!("{s}");
    Ok(())
}

/// Whether the calibration's translation is in metres, after `--unit`; one that is not
/// is marked as metres anyway (the rectifying rotations and cameras do not depend on
/// its scale; only the printed baseline does, and it is printed in the file's unit),
/// but then no rectified rig file can be written.
fn translation_in_metres(
    a: &RectifyArgs,
    calib: &mut StereoCalibration,
    calib_path: &std::path::Path,
) -> Result<bool> {
    let in_metres = match a.unit {
        Some(unit) => {
            calib.set_unit(unit)?;
            true
        }
        None => calib.unit == TranslationUnit::Metres,
    };
    if !in_metres {
        if let Some(rig) = &a.rig_out {
            bail!(
                "--rig-out {}: the translation of {} is not in metres; give the length of its unit with --unit (e.g. the chessboard square, 25mm)",
                rig.display(),
                calib_path.display()
            );
        }
        calib.unit = TranslationUnit::Metres;
    }
    Ok(in_metres)
}

/// Writes the rectified pictures (in colour when both originals are; grey ones, or a
/// colour and a grey one, are written grey) and the rectified rig file, all or nothing.
fn write_outputs(
    a: &RectifyArgs,
    pair: &LoadedPair,
    maps: &RectifyMaps,
    [(left, left_path), (right, right_path)]: [(&GrayImage, &PathBuf); 2],
    rig_toml: &str,
) -> Result<()> {
    let colour = match (
        decode_rgb(&pair.left_bytes, &a.left)?,
        decode_rgb(&pair.right_bytes, &a.right)?,
    ) {
        (Some(l), Some(r)) => Some((l, r)),
        _ => None,
    };
    let (left_png, right_png) = match &colour {
        Some((l, r)) => (
            l.remap(&maps.left).to_png(left_path)?,
            r.remap(&maps.right).to_png(right_path)?,
        ),
        None => (left.to_png(left_path)?, right.to_png(right_path)?),
    };
    let mut files: Vec<(&std::path::Path, &[u8])> =
        vec![(left_path, &left_png), (right_path, &right_png)];
    if let Some(path) = &a.rig_out {
        files.push((path, rig_toml.as_bytes()));
    }
    write_all_atomic(&files)?;
    Ok(())
}

/// Rectified pixels that show nothing of the original picture: no ray, or one that
/// lands beyond the picture's span `−0.5..w − 0.5` (what `remap` paints black).
fn outside(map: &RectifyMap, source: &GrayImage) -> usize {
    let (w, h) = (source.width() as f32, source.height() as f32);
    map.x
        .iter()
        .zip(&map.y)
        .filter(|&(&x, &y)| {
            let inside = (-0.5..=w - 0.5).contains(&x) && (-0.5..=h - 0.5).contains(&y);
            !inside
        })
        .count()
}

/// The angle of a rotation matrix, degrees.
fn rotation_deg(r: &stereodist::geometry::Mat3) -> f64 {
    let trace = r[0][0] + r[1][1] + r[2][2];
    ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The pair as the rectified pictures see it: two pinhole cameras, parallel, the right
/// one `B` to the right (`T = (−B, 0, 0)` in OpenCV's convention).
fn rectified_calibration(rect: &Rectification, calib: &StereoCalibration) -> StereoCalibration {
    let k = |i: &stereodist::Intrinsics| [[i.fx, 0.0, i.cx], [0.0, i.fy, i.cy], [0.0, 0.0, 1.0]];
    StereoCalibration {
        width: rect.width,
        height: rect.height,
        k1: k(&rect.left.rectified),
        d1: vec![0.0; 5],
        k2: k(&rect.right.rectified),
        d2: vec![0.0; 5],
        model: DistortionModel::BrownConrady,
        r: IDENTITY,
        t: [-rect.baseline_m, 0.0, 0.0],
        unit: TranslationUnit::Metres,
        rectified: None,
        source: format!("{}, rectified (Bouguet)", calib.source),
        keys: Keys::default(),
    }
}
