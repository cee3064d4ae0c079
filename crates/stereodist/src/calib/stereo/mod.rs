//! Full stereo calibrations: two cameras with lens distortion and the pose between
//! them, read from the files that calibration tools write.
//!
//! [`StereoCalibration`] holds what OpenCV's `stereoCalibrate` / `stereoRectify`
//! produce: `K1 D1 K2 D2 R T`, optionally `R1 R2 P1 P2 Q`. `R`, `T` map the left
//! camera's frame to the right one's (`x_right = R·x_left + T`, OpenCV's convention), so
//! a right camera to the right of the left one has `T ≈ (−B, 0, 0)`.
//!
//! Formats ([`StereoFormat`]):
//!
//! - OpenCV FileStorage YAML (`%YAML:1.0` or `%YAML 1.2`, `!!opencv-matrix` with
//!   `rows`, `cols`, `dt`, `data`) and XML (`<opencv_storage>`, `type_id="opencv-matrix"`):
//!   keys `K1 D1 K2 D2 R T` (`M1`/`M2` also accepted), optional `R1 R2 P1 P2 Q`, the size
//!   from `image_width`/`image_height` or `imageSize`. `T` is in the unit of the
//!   calibration target's object points, which the file does not state
//!   ([`TranslationUnit::Unknown`]; see [`StereoCalibration::scale_translation`]),
//!   unless a `translation_unit: "m"` key says metres (`stereodist calibrate` writes it).
//! - A pair of ROS `camera_info` YAML files ([`parse_ros_pair`]): `camera_matrix`,
//!   `distortion_coefficients`, `rectification_matrix`, `projection_matrix`; metres.
//!   `R`, `T` are recovered from the rectification: `R = R2ᵀ·R1`,
//!   `T = R2ᵀ·(P2[0][3]/fx, P2[1][3]/fy, P2[2][3])` (so `P_right[0][3] = −fx·B`).
//! - KITTI raw `calib_cam_to_cam.txt`, cameras `02` (left) and `03` (right): `S_xx`,
//!   `K_xx`, `D_xx`, `R_xx`, `T_xx` (pose from camera 00), `S_rect_xx`, `R_rect_xx`,
//!   `P_rect_xx`; metres.
//! - stereodist's own rig file, TOML, written by [`StereoCalibration::to_toml`]:
//!
//! ```toml
//! # stereodist rig file
//! format = "stereodist-rig"
//! version = 1
//! source = "OpenCV YAML calib.yml"     # where the values came from
//! width_px = 640                       # picture size the calibration is for (0: unknown)
//! height_px = 480
//! translation_unit = "m"               # "m", or "unknown" (OpenCV target units)
//! distortion_model = "brown-conrady"   # or "equidistant" (fisheye k1..k4)
//!
//! [left]                               # [right] has the same keys
//! focal_x_px = 536.07
//! focal_y_px = 536.01
//! skew_px = 0.0
//! cx_px = 342.37                       # principal point, pixel centres at integers
//! cy_px = 235.53
//! distortion = [-0.265, -0.0466, 0.0018, -0.0003, 0.252]  # OpenCV order k1 k2 p1 p2 k3 …
//!
//! [pose]                               # x_right = R·x_left + T
//! rotation_deg = [0.0163, 0.2020, -0.2365]  # rotation vector (axis × angle), degrees
//! translation_m = [-0.0836, 0.00104, 0.00132]  # `translation_target_units` when unknown
//!
//! [rectified]                          # optional: stereoRectify's output
//! width_px = 640
//! height_px = 480
//! left_rotation_deg = [0.0, 0.7, 0.48]      # R1 as a rotation vector, degrees
//! right_rotation_deg = [0.0, 0.9, 0.71]     # R2
//! left_projection_px = [[538.8, 0.0, 350.6, 0.0], [0.0, 538.8, 243.1, 0.0], [0.0, 0.0, 1.0, 0.0]]
//! right_projection_px = [[538.8, 0.0, 350.6, -45.06], [0.0, 538.8, 243.1, 0.0], [0.0, 0.0, 1.0, 0.0]]
//! disparity_to_depth = [[1, 0, 0, -350.6], [0, 1, 0, -243.1], [0, 0, 0, 538.8], [0, 0, 11.96, 0]]  # Q, optional
//! ```
//!
//! The projections' fourth column is in px × the translation unit. The TOML is read by
//! the `toml` crate and the XML by `quick-xml`; unknown keys are refused. OpenCV's YAML
//! dialect (`%YAML:1.0` with `!!opencv-matrix` tags, which YAML 1.2 readers reject) and
//! the ROS files that share its shape keep a small reader of their own: no well-kept
//! crate reads that dialect.
//! Rotations are stored as rotation vectors, so a round trip re-orthonormalises them
//! (they are checked orthonormal to 1e-6 on reading anyway).

use crate::calib::{entries, read_calib_text};
use crate::camera::{CameraSource, Intrinsics, Rig};
use crate::error::{Error, Input, Message, Result};
use crate::geometry::{mat3_mul, mat3_transpose, mat3_vec, rodrigues, rotation_vector, Mat3};
use crate::units::Length;
use std::fmt::Write as _;
use std::path::Path;

mod kitti_raw;
mod native;
mod opencv;
mod opencv_xml;
mod opencv_yaml;
mod parse;
mod ros;

use kitti_raw::*;
use native::*;
use opencv::*;
use opencv_xml::*;
use opencv_yaml::*;
use parse::*;
pub use ros::parse_ros_pair;

/// 3×4 projection matrix, row-major.
pub type Mat34 = [[f64; 4]; 3];
/// 4×4 matrix (OpenCV's disparity-to-depth `Q`).
pub type Mat4 = [[f64; 4]; 4];

/// The stereo calibration file formats [`parse_stereo_calib`] recognises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum StereoFormat {
    /// OpenCV FileStorage YAML (`%YAML:1.0`).
    OpenCvYaml,
    /// OpenCV FileStorage XML (`<opencv_storage>`).
    OpenCvXml,
    /// Two ROS `camera_info` YAML files (read with [`parse_ros_pair`]).
    RosPair,
    /// KITTI raw `calib_cam_to_cam.txt`.
    KittiRaw,
    /// stereodist's own TOML rig file.
    Native,
}

impl StereoFormat {
    /// The format's name in messages and `camera_source` (`OpenCV YAML`, …).
    pub fn name(self) -> &'static str {
        match self {
            StereoFormat::OpenCvYaml => "OpenCV YAML",
            StereoFormat::OpenCvXml => "OpenCV XML",
            StereoFormat::RosPair => "ROS camera_info pair",
            StereoFormat::KittiRaw => "KITTI raw calib_cam_to_cam",
            StereoFormat::Native => "stereodist rig",
        }
    }

    /// Recognises a single-file format from its text. A ROS `camera_info` file alone is
    /// [`StereoFormat::RosPair`]: it needs its partner.
    pub fn detect(text: &str) -> Option<StereoFormat> {
        let lines = || {
            text.lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with('#'))
        };
        let first = lines().next()?;
        let key = |k: &str| {
            lines().any(|l| {
                l.strip_prefix(k)
                    .is_some_and(|r| r.trim_start().starts_with(':'))
            })
        };
        if first.starts_with("%YAML") {
            Some(StereoFormat::OpenCvYaml)
        } else if first.starts_with("<?xml") || first.starts_with("<opencv_storage") {
            Some(StereoFormat::OpenCvXml)
        } else if lines().any(|l| {
            l.strip_prefix("format")
                .is_some_and(|r| r.trim_start().starts_with('=') && r.contains("stereodist-rig"))
        }) {
            Some(StereoFormat::Native)
        } else if key("K_02") && key("K_03") && key("P_rect_02") {
            Some(StereoFormat::KittiRaw)
        } else if key("camera_matrix") && key("projection_matrix") {
            Some(StereoFormat::RosPair)
        } else {
            None
        }
    }
}

/// The unit of `T` (and of the projections' fourth column).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TranslationUnit {
    /// Metres: distances can be computed.
    Metres,
    /// The calibration target's unit, which the file does not state (OpenCV's output is
    /// in whatever unit the object points were given, often chessboard squares).
    Unknown,
}

/// How `d1`/`d2` are to be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DistortionModel {
    /// OpenCV's model: `k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [τx τy]]]]`
    /// (ROS `plumb_bob` and `rational_polynomial`).
    BrownConrady,
    /// The equidistant fisheye model, `k1 k2 k3 k4` (ROS `equidistant`, `cv::fisheye`).
    Equidistant,
}

/// What each value was called, with its file (`"dir/calib.yml: K1"`), for errors.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Keys {
    /// Left camera matrix.
    pub k1: String,
    /// Left distortion.
    pub d1: String,
    /// Right camera matrix.
    pub k2: String,
    /// Right distortion.
    pub d2: String,
    /// Rotation between the cameras.
    pub r: String,
    /// Translation between the cameras.
    pub t: String,
    /// Left rectifying rotation.
    pub r1: String,
    /// Right rectifying rotation.
    pub r2: String,
    /// Left rectified projection.
    pub p1: String,
    /// Right rectified projection.
    pub p2: String,
    /// Picture size.
    pub size: String,
}

/// `stereoRectify`'s output: rotations to the rectified frames and the new projections.
#[derive(Debug, Clone, PartialEq)]
pub struct Rectified {
    /// Size of the rectified pictures (KITTI's `S_rect_xx`; the original size for OpenCV).
    pub width: usize,
    /// Height of the rectified pictures, px.
    pub height: usize,
    /// Rotation of the left camera's frame to the rectified one.
    pub r1: Mat3,
    /// Rotation of the right camera's frame to the rectified one.
    pub r2: Mat3,
    /// The rectified left camera's projection (`P1`).
    pub p1: Mat34,
    /// The rectified right camera's projection (`P2`; `P2[0][3] = −f·B`).
    pub p2: Mat34,
    /// The disparity-to-depth matrix `Q`, when the file gives it.
    pub q: Option<Mat4>,
}

impl Rectified {
    /// The rectified baseline, `(P1[0][3] − P2[0][3]) / fx`, in the translation unit.
    pub fn baseline(&self) -> f64 {
        (self.p1[0][3] - self.p2[0][3]) / self.p2[0][0]
    }
}

/// Two cameras with distortion and the pose between them; see the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoCalibration {
    /// Picture size the calibration is for; 0×0 when the file does not say.
    pub width: usize,
    /// Picture height the calibration is for, px; 0 when unknown.
    pub height: usize,
    /// The left camera matrix `K1` (`M1`).
    pub k1: Mat3,
    /// The left distortion coefficients `D1`, in OpenCV's order.
    pub d1: Vec<f64>,
    /// The right camera matrix `K2` (`M2`).
    pub k2: Mat3,
    /// The right distortion coefficients `D2`.
    pub d2: Vec<f64>,
    /// How `d1` and `d2` are to be read.
    pub model: DistortionModel,
    /// `x_right = R·x_left + T`.
    pub r: Mat3,
    /// In [`StereoCalibration::unit`].
    pub t: [f64; 3],
    /// The unit of `t` and of the projections' fourth column.
    pub unit: TranslationUnit,
    /// `stereoRectify`'s output, when the file has it.
    pub rectified: Option<Rectified>,
    /// The format and file, e.g. `OpenCV YAML dir/calib.yml`.
    pub source: String,
    /// What each value was called in the file, for messages.
    pub keys: Keys,
}

/// Calibration files are small; anything over this is not one (same limit as
/// [`crate::calib::load_calib`]).
pub fn load_stereo_calib(path: &Path) -> Result<StereoCalibration> {
    parse_stereo_calib(&read_calib_text(path)?, path)
}

/// Parses a single-file stereo calibration (OpenCV YAML/XML, KITTI raw, native TOML).
pub fn parse_stereo_calib(text: &str, path: &Path) -> Result<StereoCalibration> {
    match StereoFormat::detect(text) {
        Some(StereoFormat::OpenCvYaml) => {
            opencv(&parse_yaml(text, path)?, path, StereoFormat::OpenCvYaml)
        }
        Some(StereoFormat::OpenCvXml) => {
            opencv(&parse_xml(text, path)?, path, StereoFormat::OpenCvXml)
        }
        Some(StereoFormat::KittiRaw) => kitti_raw(text, path),
        Some(StereoFormat::Native) => native(text, path),
        Some(StereoFormat::RosPair) => Err(Error::invalid(
            path.display().to_string(),
            "a ROS camera_info file describes one camera; give the left and the right file",
        )),
        None if crate::calib::CalibFormat::detect(text).is_some() => Err(Error::input_err(
            Input::Calib,
            Message::new()
                .text(format!(
                    "{}: a rectified dataset calibration (Middlebury calib.txt or KITTI P2/P3), \
                     not a full stereo calibration: ",
                    path.display()
                ))
                .name(Input::Calib)
                .text(" reads it as it is"),
        )),
        None => Err(Error::invalid(
            path.display().to_string(),
            "unknown stereo calibration format: expected OpenCV YAML (%YAML) or XML \
             (<opencv_storage>), KITTI calib_cam_to_cam.txt (K_02, K_03, P_rect_02) or a \
             stereodist rig file (format = \"stereodist-rig\")",
        )),
    }
}

/// Reads a pair of ROS `camera_info` YAML files.
pub fn load_ros_pair(left: &Path, right: &Path) -> Result<StereoCalibration> {
    parse_ros_pair(
        &read_calib_text(left)?,
        left,
        &read_calib_text(right)?,
        right,
    )
}

pub(super) fn fmt_num(v: f64) -> String {
    // Shortest text that reads back to the same f64.
    let s = format!("{v:?}");
    s
}

impl StereoCalibration {
    /// Where the values first came from: the source, or for a rig file written from
    /// another file, that file's source (so rig files do not nest sources).
    fn origin(&self) -> &str {
        let native = format!("{} ", StereoFormat::Native.name());
        match self.source.strip_prefix(&native) {
            Some(rest) => rest
                .split_once(" (from ")
                .and_then(|(_, o)| o.strip_suffix(')'))
                .unwrap_or(&self.source),
            None => &self.source,
        }
    }

    /// Baseline `|T|` in [`StereoCalibration::unit`].
    pub fn baseline(&self) -> f64 {
        self.t.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    /// Rotation between the cameras as a rotation vector, degrees per axis.
    pub fn rotation_deg(&self) -> [f64; 3] {
        rotation_vector(&self.r).map(f64::to_degrees)
    }

    /// Magnitude of the rotation between the cameras, degrees.
    pub fn rotation_angle_deg(&self) -> f64 {
        let v = self.rotation_deg();
        (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
    }

    /// Gives the length of the file's translation unit (`--unit`): refused for a file
    /// whose unit is already metres (native rig files, ROS, KITTI), where it would
    /// scale a correct baseline wrong, and for a length that makes the baseline
    /// implausible; otherwise [`StereoCalibration::scale_translation`].
    pub fn set_unit(&mut self, unit: Length) -> Result<()> {
        let unit_err = |message: Message| Error::input_err(Input::Unit, message);
        if self.unit == TranslationUnit::Metres {
            return Err(unit_err(
                Message::new()
                    .name(Input::Unit)
                    .text(format!(
                        ": {}: the translation is already in metres; ",
                        self.source
                    ))
                    .name(Input::Unit)
                    .text(" is only for files in the calibration target's unit (OpenCV)"),
            ));
        }
        let m = unit.m();
        if !(m.is_finite() && m > 0.0) {
            return Err(unit_err(
                Message::new()
                    .name(Input::Unit)
                    .text(format!(": expected a length > 0, found {m} m")),
            ));
        }
        self.scale_translation(unit);
        self.check_plausible().map_err(|e| {
            unit_err(
                Message::new()
                    .name(Input::Unit)
                    .text(format!(": {} with {m} m per unit: {e}", self.source)),
            )
        })
    }

    /// Converts `T` (and the projections' fourth column, and `Q`) to metres, given the
    /// length of one file unit (e.g. the chessboard's square size).
    pub fn scale_translation(&mut self, unit: Length) {
        let s = unit.m();
        self.t = self.t.map(|v| v * s);
        if let Some(rect) = &mut self.rectified {
            for p in [&mut rect.p1, &mut rect.p2] {
                for row in p.iter_mut() {
                    row[3] *= s;
                }
            }
            if let Some(q) = &mut rect.q {
                for v in q[3].iter_mut() {
                    *v /= s;
                }
            }
        }
        self.unit = TranslationUnit::Metres;
    }

    /// The checks every reader applies: camera matrices, rotations, baseline and, when
    /// the size is known, principal points inside the picture.
    pub fn validate(&self) -> Result<()> {
        for (key, k) in [(&self.keys.k1, &self.k1), (&self.keys.k2, &self.k2)] {
            check_camera_matrix(k, key)?;
        }
        for (key, d) in [(&self.keys.d1, &self.d1), (&self.keys.d2, &self.d2)] {
            if let Some(v) = d.iter().find(|v| !v.is_finite()) {
                return Err(Error::invalid(
                    key.clone(),
                    format!("expected a finite number, found {v}"),
                ));
            }
        }
        check_calib_rotation(&self.r, &self.keys.r)?;
        if self.t.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid(
                self.keys.t.clone(),
                format!("expected finite numbers, found {:?}", self.t),
            ));
        }
        let b = self.baseline();
        if b.is_nan() || b <= 0.0 {
            return Err(Error::invalid(
                self.keys.t.clone(),
                format!("zero baseline: T = {:?}", self.t),
            ));
        }
        if let Some(rect) = &self.rectified {
            check_calib_rotation(&rect.r1, &self.keys.r1)?;
            check_calib_rotation(&rect.r2, &self.keys.r2)?;
            for (key, p) in [(&self.keys.p1, &rect.p1), (&self.keys.p2, &rect.p2)] {
                let zero = |v: f64| v.abs() <= 1e-9;
                if !(p[0][0] > 0.0
                    && p[1][1] > 0.0
                    && zero(p[1][0])
                    && zero(p[2][0])
                    && zero(p[2][1])
                    && (p[2][2] - 1.0).abs() <= 1e-9)
                {
                    return Err(Error::invalid(
                        key.clone(),
                        format!("expected a rectified projection [f 0 cx tx; 0 f cy ty; 0 0 1 tz] with f > 0, found {p:?}"),
                    ));
                }
            }
            let rb = rect.baseline();
            if !(rb.is_finite() && rb.abs() > 0.0) {
                return Err(Error::invalid(
                    self.keys.p2.clone(),
                    format!("zero baseline: (P1[0][3] − P2[0][3]) / fx = {rb}"),
                ));
            }
        }
        if self.width > 0 && self.height > 0 {
            self.check_principal_points(self.width, self.height)?;
        }
        self.check_plausible()
    }

    /// The physical ranges of [`crate::calib::plausible`], each refusal naming the
    /// file's key.
    fn check_plausible(&self) -> Result<()> {
        use crate::calib::plausible::{
            check_aspect, check_baseline_m, check_baseline_units, check_distortion, check_focal_px,
            check_rotation_deg, Origin,
        };
        let at = |key: &str| Origin::Field(format!("{}: {key}", self.source));
        for (key, k) in [(&self.keys.k1, &self.k1), (&self.keys.k2, &self.k2)] {
            check_aspect(k[0][0], k[1][1], &at(key))?;
            check_focal_px(k[0][0], self.width, &at(key))?;
            check_focal_px(k[1][1], 0, &at(key))?;
            for c in [k[0][2], k[1][2]] {
                if !(c.is_finite() && c.abs() <= 1e7) {
                    return Err(Error::invalid(
                        format!("{}: {key}", self.source),
                        format!(
                            "principal point: expected a finite number of pixels, found {}",
                            crate::calib::plausible::num(c)
                        ),
                    ));
                }
            }
        }
        for (key, d) in [(&self.keys.d1, &self.d1), (&self.keys.d2, &self.d2)] {
            check_distortion(d, &at(key))?;
        }
        check_rotation_deg(self.rotation_angle_deg(), &at(&self.keys.r))?;
        let mut baselines = vec![(&self.keys.t, self.baseline())];
        if let Some(rect) = &self.rectified {
            baselines.push((&self.keys.p2, rect.baseline().abs()));
        }
        for (key, b) in baselines {
            match self.unit {
                TranslationUnit::Metres => {
                    check_baseline_m(b, &at(key))?;
                }
                TranslationUnit::Unknown => check_baseline_units(b, &at(key))?,
            }
        }
        Ok(())
    }

    fn check_principal_points(&self, width: usize, height: usize) -> Result<()> {
        let (xmax, ymax) = (width as f64 - 0.5, height as f64 - 0.5);
        for (key, cx, cy) in [
            (&self.keys.k1, self.k1[0][2], self.k1[1][2]),
            (&self.keys.k2, self.k2[0][2], self.k2[1][2]),
        ] {
            if !(cx >= -0.5 && cx <= xmax && cy >= -0.5 && cy <= ymax) {
                return Err(Error::invalid(
                    key.clone(),
                    format!(
                        "principal point ({cx}, {cy}) lies outside the {width}x{height} picture \
                         (expected x in [-0.5, {xmax}], y in [-0.5, {ymax}])"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Checks that the calibration belongs to pictures `width`×`height`: the stated size
    /// when the file has one, and the principal points inside the picture.
    pub fn check_size(&self, width: usize, height: usize) -> Result<()> {
        if self.width > 0 && (self.width, self.height) != (width, height) {
            return Err(Error::invalid(
                self.keys.size.clone(),
                format!(
                    "the calibration is for {}x{} pictures, but the pictures are {width}x{height}",
                    self.width, self.height
                ),
            ));
        }
        self.check_principal_points(width, height)
    }

    /// Horizontal and vertical fields of view of each camera, degrees, from the focal
    /// lengths and principal points (`None` when the size is unknown). A fisheye lens's
    /// angles are its own (`θ` from `θ_d = r/f`, at most 90° a side): a pinhole's
    /// `atan(r/f)` would understate a 120° lens as 94°.
    pub fn fields_of_view_deg(&self) -> Option<[(f64, f64); 2]> {
        if self.width == 0 {
            return None;
        }
        let (w, h) = (self.width as f64, self.height as f64);
        let fov = |k: &Mat3, d: &[f64]| {
            let lens = match (self.model, d) {
                (DistortionModel::Equidistant, &[k1, k2, k3, k4]) => {
                    Some(crate::rectify::Distortion::Fisheye { k1, k2, k3, k4 })
                }
                _ => None,
            };
            let angle = |r: f64| match lens {
                Some(l) => l
                    .undistort([r, 0.0])
                    .map_or(std::f64::consts::FRAC_PI_2, |u| u[0].atan()),
                None => r.atan(),
            };
            let half = |c: f64, n: f64, f: f64| angle((c + 0.5) / f) + angle((n - 0.5 - c) / f);
            (
                half(k[0][2], w, k[0][0]).to_degrees(),
                half(k[1][2], h, k[1][1]).to_degrees(),
            )
        };
        Some([fov(&self.k1, &self.d1), fov(&self.k2, &self.d2)])
    }

    /// Implausible values, one line each.
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        for (name, k) in [("left", &self.k1), ("right", &self.k2)] {
            if self.width > 0 {
                let (dx, dy) = (
                    k[0][2] - (self.width as f64 - 1.0) / 2.0,
                    k[1][2] - (self.height as f64 - 1.0) / 2.0,
                );
                if dx.abs() > 0.1 * self.width as f64 || dy.abs() > 0.1 * self.height as f64 {
                    out.push(format!(
                        "{name} principal point ({:.1}, {:.1}) is far from the picture centre ({dx:+.1}, {dy:+.1} px; more than 10% of the size)",
                        k[0][2], k[1][2]
                    ));
                }
            }
        }
        if self.unit == TranslationUnit::Metres {
            let b = self.baseline();
            if b > 5.0 {
                out.push(format!("baseline {b:.4} m is over 5 m"));
            } else if b < 0.001 {
                out.push(format!("baseline {:.4} mm is under 1 mm", b * 1000.0));
            }
        }
        let a = self.rotation_angle_deg();
        if a > 10.0 {
            out.push(format!(
                "the cameras are rotated by {a:.2}° (more than 10°)"
            ));
        }
        for (name, d) in [("left", &self.d1), ("right", &self.d2)] {
            if d.first().is_some_and(|k1| k1.abs() > 1.0) {
                out.push(format!(
                    "{name} distortion |k1| = {:.3} is over 1",
                    d[0].abs()
                ));
            }
        }
        if self.t[0] > 0.0 && self.t[0].abs() > 0.5 * self.baseline() {
            out.push("T[0] > 0: the right camera is on the left; are the cameras swapped?".into());
        }
        out
    }

    /// The summary's lines about one camera: its focal length and principal point, its
    /// field of view (`fov`, horizontal and vertical degrees) and its distortion.
    fn write_camera(
        &self,
        s: &mut String,
        name: &str,
        k: &Mat3,
        d: &[f64],
        fov: Option<(f64, f64)>,
    ) {
        let _ = writeln!(
            s,
            "{name} camera: focal {:.3} x {:.3} px, principal point ({:.3}, {:.3}) px",
            k[0][0], k[1][1], k[0][2], k[1][2]
        );
        if let Some(f) = fov {
            let _ = writeln!(
                s,
                "  field of view: {:.2}° horizontal, {:.2}° vertical",
                f.0, f.1
            );
        }
        let names: &[&str] = match self.model {
            DistortionModel::BrownConrady => &[
                "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tx", "ty",
            ],
            DistortionModel::Equidistant => &["k1", "k2", "k3", "k4"],
        };
        let parts: Vec<String> = d
            .iter()
            .zip(names)
            .map(|(v, n)| format!("{n} = {v:.5}"))
            .collect();
        let model = match self.model {
            DistortionModel::BrownConrady => "Brown-Conrady",
            DistortionModel::Equidistant => "equidistant fisheye",
        };
        let _ = writeln!(s, "  distortion ({model}): {}", parts.join(", "));
    }

    /// What `stereodist rig show` prints.
    pub fn summary(&self) -> String {
        let mut s = String::new();
        let unit = match self.unit {
            TranslationUnit::Metres => "m",
            TranslationUnit::Unknown => "file units (the calibration target's; not stated)",
        };
        let _ = writeln!(s, "source: {}", self.source);
        if self.width > 0 {
            let _ = writeln!(s, "picture size: {}x{} px", self.width, self.height);
        } else {
            let _ = writeln!(s, "picture size: not stated");
        }
        let fov = self.fields_of_view_deg();
        for (i, (name, k, d)) in [("left", &self.k1, &self.d1), ("right", &self.k2, &self.d2)]
            .into_iter()
            .enumerate()
        {
            self.write_camera(&mut s, name, k, d, fov.map(|f| f[i]));
        }
        let b = self.baseline();
        match self.unit {
            TranslationUnit::Metres => {
                let _ = writeln!(s, "baseline: {:.6} m ({:.2} mm)", b, b * 1000.0);
            }
            TranslationUnit::Unknown => {
                let _ = writeln!(s, "baseline: {b:.6} {unit}");
            }
        }
        let _ = writeln!(
            s,
            "translation T: [{:.6}, {:.6}, {:.6}] {}",
            self.t[0],
            self.t[1],
            self.t[2],
            if self.unit == TranslationUnit::Metres {
                "m"
            } else {
                "file units"
            }
        );
        let v = self.rotation_deg();
        let _ = writeln!(
            s,
            "rotation between the cameras: {:.4}° (about x {:.4}°, y {:.4}°, z {:.4}°)",
            self.rotation_angle_deg(),
            v[0],
            v[1],
            v[2]
        );
        match &self.rectified {
            Some(r) => {
                let _ = writeln!(
                    s,
                    "rectified: {}x{} px, focal {:.3} px, principal points ({:.3}, {:.3}) / ({:.3}, {:.3}) px, baseline {:.6} {}",
                    r.width,
                    r.height,
                    r.p1[0][0],
                    r.p1[0][2],
                    r.p1[1][2],
                    r.p2[0][2],
                    r.p2[1][2],
                    r.baseline(),
                    if self.unit == TranslationUnit::Metres { "m" } else { "file units" }
                );
            }
            None => {
                let _ = writeln!(s, "rectified: no (R1 R2 P1 P2 not given)");
            }
        }
        for w in self.warnings() {
            let _ = writeln!(s, "warning: {w}");
        }
        s
    }

    /// The native rig file (see the module docs).
    pub fn to_toml(&self) -> String {
        let mut s = String::new();
        let arr = |v: &[f64]| {
            format!(
                "[{}]",
                v.iter().map(|x| fmt_num(*x)).collect::<Vec<_>>().join(", ")
            )
        };
        let deg = |r: &Mat3| rotation_vector(r).map(f64::to_degrees);
        let _ = writeln!(s, "# stereodist rig file: two cameras and the pose of the right one in the left one's frame");
        let _ = writeln!(s, "format = \"stereodist-rig\"\nversion = 1");
        let _ = writeln!(
            s,
            "source = \"{}\"",
            self.origin().replace('\\', "\\\\").replace('"', "\\\"")
        );
        let _ = writeln!(s, "width_px = {}\nheight_px = {}", self.width, self.height);
        let (unit, t_key) = match self.unit {
            TranslationUnit::Metres => ("m", "translation_m"),
            TranslationUnit::Unknown => ("unknown", "translation_target_units"),
        };
        let _ = writeln!(s, "translation_unit = \"{unit}\"");
        let model = match self.model {
            DistortionModel::BrownConrady => "brown-conrady",
            DistortionModel::Equidistant => "equidistant",
        };
        let _ = writeln!(s, "distortion_model = \"{model}\"");
        for (name, k, d) in [("left", &self.k1, &self.d1), ("right", &self.k2, &self.d2)] {
            let _ = writeln!(s, "\n[{name}]");
            let _ = writeln!(
                s,
                "focal_x_px = {}\nfocal_y_px = {}\nskew_px = {}",
                fmt_num(k[0][0]),
                fmt_num(k[1][1]),
                fmt_num(k[0][1])
            );
            let _ = writeln!(
                s,
                "cx_px = {}\ncy_px = {}",
                fmt_num(k[0][2]),
                fmt_num(k[1][2])
            );
            let _ = writeln!(s, "distortion = {}", arr(d));
        }
        let _ = writeln!(
            s,
            "\n[pose] # x_right = R·x_left + T; baseline {} {unit}",
            fmt_num(self.baseline())
        );
        let _ = writeln!(s, "rotation_deg = {}", arr(&deg(&self.r)));
        let _ = writeln!(s, "{t_key} = {}", arr(&self.t));
        if let Some(r) = &self.rectified {
            let m = |rows: &[[f64; 4]]| {
                format!(
                    "[{}]",
                    rows.iter()
                        .map(|row| arr(row))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            };
            let _ = writeln!(s, "\n[rectified]");
            let _ = writeln!(s, "width_px = {}\nheight_px = {}", r.width, r.height);
            let _ = writeln!(s, "left_rotation_deg = {}", arr(&deg(&r.r1)));
            let _ = writeln!(s, "right_rotation_deg = {}", arr(&deg(&r.r2)));
            let _ = writeln!(s, "left_projection_px = {}", m(&r.p1));
            let _ = writeln!(s, "right_projection_px = {}", m(&r.p2));
            if let Some(q) = &r.q {
                let _ = writeln!(s, "disparity_to_depth = {}", m(q));
            }
        }
        s
    }

    /// The existing [`Rig`] for calibrations that need no rectification: rectified ones
    /// (the rig of the rectified pictures, from `P1`/`P2`), or parallel ones (`R` within
    /// 0.001° of the identity, `T` along x, no distortion, equal `fx`, `fy`, `cy`).
    pub fn to_rig(&self) -> Result<Rig> {
        if self.unit != TranslationUnit::Metres {
            return Err(Error::invalid(
                self.keys.t.clone(),
                "the baseline's unit is not stated in the file (OpenCV's T is in the calibration target's units); scale it to metres first",
            ));
        }
        let source = |f: f64, b: f64| {
            CameraSource(format!(
                "{} (f = {} px, baseline = {} m)",
                self.source,
                crate::calib::plausible::num(f),
                crate::calib::plausible::num(b)
            ))
        };
        if let Some(r) = &self.rectified {
            let k = |p: &Mat34| Intrinsics {
                fx: p[0][0],
                fy: p[1][1],
                cx: p[0][2],
                cy: p[1][2],
            };
            let (l, rt) = (k(&r.p1), k(&r.p2));
            if r.width == 0 || r.height == 0 {
                return Err(Error::invalid(
                    self.keys.size.clone(),
                    "the picture size is not stated; the rectified rig needs it",
                ));
            }
            let b = r.baseline();
            if b <= 0.0 {
                return Err(Error::invalid(
                    self.keys.p2.clone(),
                    format!("the rectified baseline must be > 0, found {b} m (cameras swapped?)"),
                ));
            }
            return Rig::new(r.width, r.height, l, rt, Length::from_m(b), source(l.fx, b));
        }
        let need = |why: String| {
            Error::invalid(
                self.source.clone(),
                format!("rectification is needed: {why}; give R1 R2 P1 P2 or rectify the pictures"),
            )
        };
        let a = self.rotation_angle_deg();
        if a > 1e-3 {
            return Err(need(format!("the cameras are rotated by {a:.4}°")));
        }
        if self.d1.iter().chain(&self.d2).any(|v| *v != 0.0) {
            return Err(need("the lenses have distortion".into()));
        }
        let b = self.baseline();
        if !(self.t[0] < 0.0 && self.t[1].abs() <= 1e-6 * b && self.t[2].abs() <= 1e-6 * b) {
            return Err(need(format!("T = {:?} is not along -x", self.t)));
        }
        let tol = 1e-6 * self.k1[0][0];
        if (self.k1[0][0] - self.k2[0][0]).abs() > tol
            || (self.k1[1][1] - self.k2[1][1]).abs() > tol
            || (self.k1[1][2] - self.k2[1][2]).abs() > tol
            || self.k1[0][1] != 0.0
            || self.k2[0][1] != 0.0
        {
            return Err(need(
                "the cameras differ in fx, fy or cy, or have skew".into(),
            ));
        }
        if self.width == 0 {
            return Err(Error::invalid(
                self.keys.size.clone(),
                "the picture size is not stated",
            ));
        }
        let k = |m: &Mat3| Intrinsics {
            fx: m[0][0],
            fy: m[1][1],
            cx: m[0][2],
            cy: m[1][2],
        };
        Rig::new(
            self.width,
            self.height,
            k(&self.k1),
            k(&self.k2),
            Length::from_m(b),
            source(self.k1[0][0], b),
        )
    }
}

pub(super) fn check_camera_matrix(k: &Mat3, key: &str) -> Result<()> {
    let zero = |v: f64| v.abs() <= 1e-9;
    if !(zero(k[1][0]) && zero(k[2][0]) && zero(k[2][1]) && (k[2][2] - 1.0).abs() <= 1e-9) {
        return Err(Error::invalid(
            key,
            format!("expected a camera matrix [fx s cx; 0 fy cy; 0 0 1], found {k:?}"),
        ));
    }
    if !(k[0][0] > 0.0 && k[1][1] > 0.0) {
        return Err(Error::invalid(
            key,
            format!(
                "focal lengths must be > 0 px, found fx = {}, fy = {}",
                k[0][0], k[1][1]
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rodrigues_round_trip() {
        for v in [
            [0.0, 0.0, 0.0],
            [1e-9, -2e-9, 3e-10],
            [0.01, -0.02, 0.03],
            [0.5, 1.0, -0.3],
            [3.0, 0.1, 0.0],
            [0.0, std::f64::consts::PI, 0.0],
        ] {
            let r = rodrigues(v);
            check_calib_rotation(&r, "r").unwrap();
            let back = rotation_vector(&r);
            let r2 = rodrigues(back);
            for i in 0..3 {
                for j in 0..3 {
                    assert!((r[i][j] - r2[i][j]).abs() < 1e-12, "{v:?} -> {back:?}");
                }
            }
        }
        let v = [0.01, -0.02, 0.03];
        let back = rotation_vector(&rodrigues(v));
        assert!((0..3).all(|i| (v[i] - back[i]).abs() < 1e-15), "{back:?}");
    }

    #[test]
    fn detects_formats() {
        assert_eq!(
            StereoFormat::detect("%YAML:1.0\n---\nK1: 1"),
            Some(StereoFormat::OpenCvYaml)
        );
        assert_eq!(
            StereoFormat::detect("<?xml version=\"1.0\"?>\n<opencv_storage>"),
            Some(StereoFormat::OpenCvXml)
        );
        assert_eq!(
            StereoFormat::detect("# c\nformat = \"stereodist-rig\""),
            Some(StereoFormat::Native)
        );
        assert_eq!(
            StereoFormat::detect("K_02: 1\nK_03: 1\nP_rect_02: 1"),
            Some(StereoFormat::KittiRaw)
        );
        assert_eq!(
            StereoFormat::detect("camera_matrix:\nprojection_matrix:"),
            Some(StereoFormat::RosPair)
        );
        assert_eq!(StereoFormat::detect("cam0=[1 0 0; 0 1 0; 0 0 1]"), None);
    }

    #[test]
    fn yaml_numbers_and_blocks() {
        let text = "%YAML:1.0\n---\na: 3\nb: [ 1., .Nan,\n   -2e-3 ]\nM: !!opencv-matrix\n   rows: 1\n   cols: 2\n   dt: d\n   data: [ 1.,\n       2. ]\nname: hello\n";
        let items = parse_yaml(text, Path::new("x.yml")).unwrap();
        assert!(matches!(&items.get("a").unwrap().value, Value::Numbers(v) if v == &[3.0]));
        assert!(
            matches!(&items.get("b").unwrap().value, Value::Numbers(v) if v.len() == 3 && v[1].is_nan())
        );
        assert!(
            matches!(&items.get("M").unwrap().value, Value::Matrix { rows: 1, cols: 2, data } if data == &[1.0, 2.0])
        );
        assert_eq!(items.get("name").unwrap().line, 12);
        let err = parse_yaml(
            "%YAML:1.0\nM: !!opencv-matrix\n   rows: 2\n   cols: 2\n   data: [1, 2, 3]\n",
            Path::new("x.yml"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("x.yml: M") && err.contains("2x2 but data has 3"),
            "{err}"
        );
    }
}
