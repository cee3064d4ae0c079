//! A stereo pair made ready to measure, whatever the user had: two files, one stereo
//! photograph, or the same uploaded; camera constants from flags, a calibration file or
//! EXIF; and, where the cameras are not parallel (a calibration with rotation or lens
//! distortion, a toed-in pair), the rectified pictures matching happens in.
//!
//! Every command and the web server go through [`prepare`], so a pair is read, and
//! rectified, the same way everywhere, and once per pair however many points follow.

use crate::calib::{load_any, ros_pair_paths, Calibration};
use crate::calib::{needs_rectification, rectification_of};
use crate::camera::FocalSpec;
use crate::camera::{CameraSource, Rig};
use crate::error::{Error, Input, Message, Result};
use crate::geometry::{mat3_transpose, mat3_vec};
use crate::image::GrayImage;
use crate::io::{decode_pair, load_pair, LoadedPair};
use crate::io::{decode_stereo_photo, load_stereo_photo, SbsLayout, StereoKind};
use crate::measure::{measure_boxes, measure_points_with_progress, MeasureOptions, Measurement};
use crate::pixel::LeftPx;
use crate::prepare::RigSpec;
use crate::rectify::{correct_rows, estimate_alignment, AlignOptions, Alignment};
use crate::rectify::{rectify_convergence, Rectification};
use crate::units::Length;
use std::path::{Path, PathBuf};

/// Where the two views come from.
#[derive(Debug, Clone)]
pub enum StereoInput {
    /// Two picture files, left and right.
    Files {
        /// The left picture.
        left: PathBuf,
        /// The right picture.
        right: PathBuf,
    },
    /// One stereo photograph: an MPO file, a `.jps`, or a side-by-side / over-under
    /// picture with its `layout`.
    Photo {
        /// The file.
        path: PathBuf,
        /// How to cut one picture into two views; `None` reads an MPO (or a `.jps`, cross-eyed).
        layout: Option<SbsLayout>,
    },
    /// Two encoded pictures in memory; the names are for messages.
    Bytes {
        /// The left picture's encoded bytes.
        left: Vec<u8>,
        /// The right picture's encoded bytes.
        right: Vec<u8>,
        /// The left picture's name, for messages.
        left_name: String,
        /// The right picture's name, for messages.
        right_name: String,
    },
    /// One encoded stereo photograph in memory; the name's extension tells a `.jps`.
    PhotoBytes {
        /// The encoded file.
        bytes: Vec<u8>,
        /// Its name, for messages and to recognise `.jps`.
        name: String,
        /// How to cut it; `None` as for [`StereoInput::Photo`].
        layout: Option<SbsLayout>,
    },
}

impl StereoInput {
    /// Names the input in messages and titles.
    pub fn name(&self) -> String {
        match self {
            StereoInput::Files { left, right } => {
                format!("{} + {}", left.display(), right.display())
            }
            StereoInput::Photo { path, .. } => path.display().to_string(),
            StereoInput::Bytes {
                left_name,
                right_name,
                ..
            } => format!("{left_name} + {right_name}"),
            StereoInput::PhotoBytes { name, .. } => name.clone(),
        }
    }
}

/// The rectified pictures and the mapping between them and the original ones.
struct Rectified {
    rect: Rectification,
    left: GrayImage,
    right: GrayImage,
}

/// A pair ready to measure, made by [`prepare`]: the pictures as given, the pictures
/// matching happens in (rectified and aligned where needed) and the rig of those, so
/// that every point is measured in the corrected pair and reported in the original.
pub struct PreparedPair {
    name: String,
    left: GrayImage,
    right: GrayImage,
    left_bytes: Vec<u8>,
    right_bytes: Vec<u8>,
    rig: Rig,
    rectified: Option<Rectified>,
    /// The right matching picture resampled into alignment with the left one.
    aligned: Option<(Alignment, GrayImage)>,
    notes: Vec<String>,
}

impl std::fmt::Debug for PreparedPair {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PreparedPair")
            .field("name", &self.name)
            .field("size", &(self.left.width(), self.left.height()))
            .field("rig", &self.rig)
            .field("rectified", &self.rectified.is_some())
            .field("aligned", &self.aligned.as_ref().map(|a| &a.0))
            .field("notes", &self.notes)
            .finish()
    }
}

/// Reads the views of `input`, builds the rig from `spec` (flags over a calibration
/// file over EXIF; an MPO's BaselineLength and ConvergenceAngle where `spec` has
/// none), and rectifies when the calibration or a convergence angle says the cameras
/// are not parallel.
pub fn prepare(input: StereoInput, spec: &RigSpec) -> Result<PreparedPair> {
    let name = input.name();
    let mut spec = spec.clone();
    let mut notes = Vec::new();
    let pair = match input {
        StereoInput::Files { left, right } => load_pair(&left, &right)?,
        StereoInput::Bytes {
            left,
            right,
            left_name,
            right_name,
        } => decode_pair(left, right, Path::new(&left_name), Path::new(&right_name))?,
        StereoInput::Photo { path, layout } => {
            let photo = load_stereo_photo(&path, layout)?;
            adopt_photo_constants(&photo, &path, &mut spec, &mut notes)?;
            photo.pair
        }
        StereoInput::PhotoBytes {
            bytes,
            name,
            layout,
        } => {
            let path = PathBuf::from(name);
            let photo = decode_stereo_photo(&bytes, &path, layout)?;
            adopt_photo_constants(&photo, &path, &mut spec, &mut notes)?;
            photo.pair
        }
    };
    prepare_loaded(name, pair, &spec, notes)
}

/// Takes the baseline and convergence an MPO file records, where the user gave none.
fn adopt_photo_constants(
    photo: &crate::io::StereoPicture,
    path: &Path,
    spec: &mut RigSpec,
    notes: &mut Vec<String>,
) -> Result<()> {
    if spec.baseline.is_none() && spec.calib.is_none() {
        match (photo.baseline, photo.kind) {
            (Some(b), _) => {
                spec.baseline = Some(b);
                notes.push(format!(
                    "baseline {} mm from the MPO's BaselineLength",
                    b.mm()
                ));
            }
            (None, StereoKind::Mpo) if !table_knows_baseline(&photo.pair.left_bytes) => {
                return Err(Error::input_err(
                    Input::Baseline,
                    Message::new()
                        .text(format!(
                            "{}: the MPO file records no baseline ({}); give ",
                            path.display(),
                            photo.description
                        ))
                        .how(Input::Baseline),
                ))
            }
            (None, _) => {}
        }
    }
    if spec.convergence.is_none() && spec.calib.is_none() {
        if let Some(c) = photo.convergence.filter(|c| c.deg() != 0.0) {
            spec.convergence = Some(c);
            notes.push(format!(
                "convergence {}° from the MPO's ConvergenceAngle, removed by rectification",
                c.deg()
            ));
        }
    }
    Ok(())
}

/// Whether the camera table gives the baseline of the camera that took `left_bytes`
/// (its EXIF Make/Model); the rig assembly then takes it from there.
fn table_knows_baseline(left_bytes: &[u8]) -> bool {
    crate::io::camera_from_exif(left_bytes)
        .as_ref()
        .and_then(crate::io::known_camera)
        .is_some_and(|k| k.baseline_mm.is_some())
}

/// [`prepare`] of views already decoded; `notes` start the pair's list of remarks.
pub fn prepare_loaded(
    name: String,
    pair: LoadedPair,
    spec: &RigSpec,
    mut notes: Vec<String>,
) -> Result<PreparedPair> {
    let (w, h) = (pair.left.width(), pair.left.height());
    // The calibration is read once, here; its errors are the user's to see.
    let loaded = spec.calib.as_deref().map(load_any).transpose()?;
    let from_ros = spec.calib.as_deref().and_then(ros_pair_paths).is_some();
    let calib = match &loaded {
        Some(Calibration::Stereo { calib, .. }) => Some(calib.as_ref().clone()),
        _ => None,
    };
    let (calib, unrectified) = match calib {
        Some(c) if needs_rectification(&c, w, h) => (None, Some(c)),
        c => (c, None),
    };
    let (rig, rectified) = if let Some(calib) = unrectified {
        if spec.convergence.is_some() {
            return Err(Error::input_err(
                Input::Convergence,
                Message::new().name(Input::Convergence).text(format!(
                    ": {} already gives the rotation between the cameras; a convergence angle would be applied twice",
                    calib.source
                )),
            ));
        }
        let rect = rectification_of(&calib, w, h)?;
        let mut rig = rect.rig()?;
        rig.source = CameraSource(format!("{}, rectified (Bouguet)", calib.source));
        notes.push(format!(
            "rectified with {}: matched in rectified pictures, reported in the original ones",
            calib.source
        ));
        (rig, Some(rect))
    } else {
        let mut rig = match calib.filter(|_| from_ros) {
            // Parallel, distortion-free ROS cameras: no calib.txt-style reader knows the
            // two files, so the rig comes from the pair itself, with the flags on top.
            Some(c) => {
                c.check_size(w, h)?;
                let mut s = spec.clone();
                s.calib = None;
                let rig = c.to_rig()?;
                s.baseline = s.baseline.or(Some(Length::from_m(rig.baseline_m)));
                s.focal = s.focal.or(Some(FocalSpec::Pixels(rig.focal_px())));
                s.focal_flag = s.focal_flag.or(Some(c.source.clone()));
                s.cx_left = s.cx_left.or(Some(rig.left.cx));
                s.cx_right = s.cx_right.or(Some(rig.right.cx));
                s.cy = s.cy.or(Some(rig.left.cy));
                s.build(w, h, None)?
            }
            None => spec.build_with(loaded.as_ref(), w, h, Some(&pair.left_bytes))?,
        };
        match spec.convergence.filter(|c| c.rad() != 0.0) {
            Some(angle) => {
                if rig.left != rig.right {
                    return Err(Error::input_err(
                        Input::Convergence,
                        Message::new().name(Input::Convergence).text(
                            ": needs the same intrinsics for both cameras (give one principal point for both, or a calibration file with the rotation)",
                        ),
                    ));
                }
                let baseline = Length::from_m(rig.baseline_m);
                let rect = rectify_convergence(&rig.left, angle, baseline, (w, h))?;
                let source = format!(
                    "{}, convergence {}° removed by rectification",
                    rig.source,
                    angle.deg()
                );
                rig = rect.rig()?;
                rig.source = CameraSource(source);
                (rig, Some(rect))
            }
            None => (rig, None),
        }
    };
    Ok(assemble(name, pair, rig, rectified, notes))
}

/// The pair from its parts; with `rect`, the pictures matching happens in are made here.
pub(crate) fn assemble(
    name: String,
    pair: LoadedPair,
    rig: Rig,
    rect: Option<Rectification>,
    notes: Vec<String>,
) -> PreparedPair {
    let rectified = rect.map(|rect| {
        let (l, r) = rect.rectify_pair(&pair.left, &pair.right);
        Rectified {
            rect,
            left: l,
            right: r,
        }
    });
    PreparedPair {
        name,
        left: pair.left,
        right: pair.right,
        left_bytes: pair.left_bytes,
        right_bytes: pair.right_bytes,
        rig,
        rectified,
        aligned: None,
        notes,
    }
}

impl PreparedPair {
    /// What the pair was made from (file names), for titles.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The left picture as given (not rectified).
    pub fn left(&self) -> &GrayImage {
        &self.left
    }
    /// The right picture as given (not rectified).
    pub fn right(&self) -> &GrayImage {
        &self.right
    }
    /// The left view's encoded file (for EXIF, or to show it in colour); empty when the
    /// view was cut out of one side-by-side picture.
    pub fn left_file_bytes(&self) -> &[u8] {
        &self.left_bytes
    }
    /// The right file's bytes, empty when the views were cut out of one picture.
    pub fn right_file_bytes(&self) -> &[u8] {
        &self.right_bytes
    }
    /// The rig of the pictures matching happens in: the rectified cameras when
    /// [`PreparedPair::rectification`] is set.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }
    /// Remarks for the user: where constants came from, what was corrected.
    pub fn notes(&self) -> &[String] {
        &self.notes
    }
    /// The rig as measurements report it: its `camera_source` also names the remarks
    /// that say where constants came from (an MPO's BaselineLength), but not those each
    /// measurement's `note` already tells (rectification, alignment, warnings), so a
    /// point's JSON says where its metres came from on its own.
    pub fn reporting_rig(&self) -> Rig {
        let mut rig = self.rig.clone();
        let extra: Vec<&str> = self
            .notes
            .iter()
            .map(String::as_str)
            .filter(|n| {
                !(n.starts_with("rectified with")
                    || n.starts_with("right picture aligned")
                    || n.starts_with("warning: "))
            })
            .collect();
        if !extra.is_empty() {
            rig.source = CameraSource(format!("{}, {}", rig.source.0, extra.join(", ")));
        }
        rig
    }
    /// The rectification applied before matching, if any.
    pub fn rectification(&self) -> Option<&Rectification> {
        self.rectified.as_ref().map(|r| &r.rect)
    }
    /// The pictures matching happens in: rectified when needed, else the originals;
    /// the right one aligned after [`PreparedPair::align`].
    pub fn matching_pictures(&self) -> (&GrayImage, &GrayImage) {
        let (l, r) = match &self.rectified {
            Some(r) => (&r.left, &r.right),
            None => (&self.left, &self.right),
        };
        (l, self.aligned.as_ref().map_or(r, |a| &a.1))
    }
    /// What [`PreparedPair::align`] found, if it was called.
    pub fn alignment(&self) -> Option<&Alignment> {
        self.aligned.as_ref().map(|a| &a.0)
    }

    /// Estimates the right picture's vertical offset, roll and scale relative to the left
    /// one (for pairs taken without a calibration, e.g. hand-held one after the other)
    /// and matches in the corrected pair from then on. The summary and any warning join
    /// [`PreparedPair::notes`].
    pub fn align(&mut self, opts: &AlignOptions) -> Result<&Alignment> {
        self.aligned = None;
        let (l, r) = self.matching_pictures();
        let a = estimate_alignment(l, r, opts)?;
        let corrected = a.warp_right(r);
        self.notes
            .push(format!("right picture aligned: {}", a.summary()));
        for w in a.warnings() {
            self.notes.push(format!("warning: {w}"));
        }
        Ok(&self.aligned.insert((a, corrected)).0)
    }

    /// Corrects the right picture's vertical offset when the corners matched over the
    /// pair show one of at least [`ROW_OFFSET_MIN_PX`], and leaves the pair as it is
    /// otherwise ([`correct_rows`]); returns what was found and whether it was corrected.
    ///
    /// Rectified pairs, from a calibration or a dataset, often keep a fraction of a pixel
    /// between their rows: 0.3 px on Middlebury's Motorcycle, 0.2 and 0.4 px on the two
    /// KITTI frames. The window fit then matches oblique detail a little to the side.
    /// Only the offset is corrected, by resampling the right picture's columns: a roll
    /// or scale this small is not estimated well enough to pay for moving the columns
    /// too. Below the threshold the resampling costs more than it gains (on Reindeer,
    /// 0.1 px, it raised the gross errors), and an estimate with any warning (see
    /// [`Alignment::warnings`]) is not used.
    pub fn align_rows(&mut self, opts: &AlignOptions) -> Result<(Alignment, bool)> {
        self.aligned = None;
        let (l, r) = self.matching_pictures();
        let (found, corrected) = correct_rows(l, r, opts)?;
        let Some(corrected) = corrected else {
            return Ok((found, false));
        };
        self.notes.push(format!(
            "right picture aligned: its rows sat {:+.2} px off, corrected",
            found.dy_px
        ));
        self.aligned = Some(corrected);
        Ok((found, true))
    }

    /// A position in the right matching picture, in the right picture as given.
    fn right_to_original(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        let p = match &self.aligned {
            Some((a, _)) => a.to_original_right(p),
            None => p,
        };
        match &self.rectified {
            Some(r) => r.rect.right.to_original(p),
            None => Some(p),
        }
    }

    /// Measures `points` (left-picture pixels as given) with the pair's rig.
    pub fn measure(&self, points: &[LeftPx], opts: &MeasureOptions) -> Result<Vec<Measurement>> {
        self.measure_with_rig(&self.rig, points, opts)
    }

    /// Measures the surface filling each box `[x0, y0, x1, y1]` (left picture px as
    /// given, inclusive corners), as [`measure_boxes`]; on a rectified pair the box is
    /// carried into the rectified picture as the rectangle around its mapped corners.
    pub fn measure_boxes_with_rig(
        &self,
        rig: &Rig,
        boxes: &[[f64; 4]],
        opts: &MeasureOptions,
    ) -> Result<Vec<Measurement>> {
        let (ml, mr) = self.matching_pictures();
        let Some(r) = &self.rectified else {
            let mut out = measure_boxes(ml, mr, rig, boxes, opts)?;
            if self.aligned.is_some() {
                for m in &mut out {
                    if let (Some(xr), Some(yr)) = (m.x_right, m.y_right) {
                        let o = self.right_to_original([xr, yr]);
                        m.x_right = o.map(|o| o[0]);
                        m.y_right = o.map(|o| o[1]);
                    }
                }
            }
            return Ok(out);
        };
        // The centre goes through the same path as a point; the box is matched where
        // its corners land.
        let centres: Vec<LeftPx> = boxes
            .iter()
            .map(|b| LeftPx::new((b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0))
            .collect();
        let mut probe = self.measure_with_rig(
            rig,
            &centres,
            &MeasureOptions {
                method: crate::measure::Method::Window,
                ..opts.clone()
            },
        )?;
        let inside: Vec<[f64; 4]> = boxes
            .iter()
            .map(|b| {
                let corners = [[b[0], b[1]], [b[2], b[1]], [b[0], b[3]], [b[2], b[3]]];
                let mapped: Vec<[f64; 2]> = corners
                    .iter()
                    .map(|&c| r.rect.left.to_rectified(c))
                    .collect::<Option<_>>()
                    .ok_or_else(|| Error::Point {
                        x: b[0],
                        y: b[1],
                        message: "the box cannot be mapped through the lens model into the rectified picture".into(),
                    })?;
                let (w, h) = (ml.width() as f64 - 1.0, ml.height() as f64 - 1.0);
                let lo = |i: usize| mapped.iter().map(|m| m[i]).fold(f64::INFINITY, f64::min);
                let hi = |i: usize| mapped.iter().map(|m| m[i]).fold(f64::NEG_INFINITY, f64::max);
                Ok([lo(0).max(0.0), lo(1).max(0.0), hi(0).min(w), hi(1).min(h)])
            })
            .collect::<Result<_>>()?;
        let found = measure_boxes(ml, mr, rig, &inside, opts)?;
        let back = mat3_transpose(&r.rect.left.rotation);
        for ((m, f), b) in probe.iter_mut().zip(found).zip(boxes) {
            let pt = f.point_m.map(|p| mat3_vec(&back, p));
            m.status = f.status;
            m.disparity_px = f.disparity_px;
            m.disparity_sigma_px = f.disparity_sigma_px;
            m.candidate_disparity_px = f.candidate_disparity_px;
            m.confidence = f.confidence;
            m.window = f.window;
            m.method = f.method;
            m.x_right = None;
            m.y_right = None;
            if let (Some(xr), Some(yr)) = (f.x_right, f.y_right) {
                let o = self.right_to_original([xr, yr]);
                m.x_right = o.map(|o| o[0]);
                m.y_right = o.map(|o| o[1]);
            }
            m.distance_m = pt.map(|p| p[2]);
            m.uncertainty_m = match (f.uncertainty_m, f.distance_m, pt) {
                (Some(u), Some(z), Some(p)) => Some(u * p[2].abs() / z.abs().max(1e-12)),
                _ => None,
            };
            m.range_m = pt.map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt());
            m.point_m = pt;
            m.bbox = Some(*b);
            m.note = if f.note.is_empty() {
                "measured in the rectified pictures; positions and the 3-D point in the original ones".into()
            } else {
                format!("{}; measured in the rectified pictures", f.note)
            };
        }
        Ok(probe)
    }

    /// Measures with another rig for the matching pictures (e.g. a baseline the user
    /// corrected). Positions are reported in the original pictures and `point_m` in the
    /// original left camera's frame, `distance_m` its depth along that camera's axis.
    pub fn measure_with_rig(
        &self,
        rig: &Rig,
        points: &[LeftPx],
        opts: &MeasureOptions,
    ) -> Result<Vec<Measurement>> {
        self.measure_with_rig_progress(rig, points, opts, &|_| {})
    }

    /// [`PreparedPair::measure_with_rig`], telling `progress` the share done, 0 to 1, as
    /// in [`measure_points_with_progress`].
    pub fn measure_with_rig_progress(
        &self,
        rig: &Rig,
        points: &[LeftPx],
        opts: &MeasureOptions,
        progress: &(dyn Fn(f64) + Sync),
    ) -> Result<Vec<Measurement>> {
        let (w, h) = (self.left.width(), self.left.height());
        if (rig.width, rig.height) != (w, h) {
            return Err(Error::invalid(
                "rig",
                format!(
                    "made for {}x{} px pictures, these are {w}x{h}",
                    rig.width, rig.height
                ),
            ));
        }
        for p in points {
            p.check_inside(w, h)?;
        }
        let (ml, mr) = self.matching_pictures();
        if self.rectified.is_none() && self.aligned.is_none() {
            return measure_points_with_progress(ml, mr, rig, points, opts, progress);
        }
        let inside: Vec<LeftPx> =
            match &self.rectified {
                None => points.to_vec(),
                Some(r) => points
                    .iter()
                    .map(|p| {
                        let q = r.rect.left.to_rectified([p.x, p.y]).ok_or_else(|| {
                            Error::Point {
                        x: p.x,
                        y: p.y,
                        message:
                            "cannot be mapped through the lens model into the rectified picture"
                                .into(),
                    }
                        })?;
                        Ok(LeftPx::new(q[0], q[1]))
                    })
                    .collect::<Result<_>>()?,
            };
        let back = self
            .rectified
            .as_ref()
            .map(|r| mat3_transpose(&r.rect.left.rotation));
        let note = match (&self.rectified, &self.aligned) {
            (Some(_), None) => "measured in the rectified pictures; positions and the 3-D point in the original ones",
            (Some(_), Some(_)) => "measured in the rectified pictures, the right one aligned; positions and the 3-D point in the original ones",
            _ => "measured with the right picture aligned; x_right/y_right in the right picture as given",
        };
        let mut out = measure_points_with_progress(ml, mr, rig, &inside, opts, progress)?;
        for (m, p) in out.iter_mut().zip(points) {
            m.x = p.x;
            m.y = p.y;
            if let (Some(xr), Some(yr)) = (m.x_right, m.y_right) {
                let o = self.right_to_original([xr, yr]);
                m.x_right = o.map(|o| o[0]);
                m.y_right = o.map(|o| o[1]);
            }
            if let (Some(pt), Some(back)) = (m.point_m, &back) {
                let orig = mat3_vec(back, pt);
                if let (Some(u), Some(z)) = (m.uncertainty_m, m.distance_m) {
                    m.uncertainty_m = Some(u * orig[2].abs() / z.abs().max(1e-12));
                }
                m.distance_m = Some(orig[2]);
                m.point_m = Some(orig);
            }
            m.note = if m.note.is_empty() {
                note.to_string()
            } else {
                format!("{}; {note}", m.note)
            };
        }
        Ok(out)
    }
}
