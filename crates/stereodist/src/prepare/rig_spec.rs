//! Putting a rig together from whatever the user has: flags, a calibration file, or
//! the pictures' EXIF (its focal length, and the published figures of a known stereo
//! camera named by its Make/Model) — in that order of precedence — and saying which
//! was used.

use crate::calib::plausible::{check_hfov_deg, check_rig, Origin};
use crate::calib::{load_any, Calibration};
use crate::camera::{CameraSource, FocalSpec, Intrinsics, Rig};
use crate::error::{Error, Input, Message, Result};
use crate::io::{camera_from_exif, focal_from_exif, known_camera, ExifCamera, KnownCamera};
use crate::units::{Angle, Length};
use std::path::PathBuf;

/// The camera constants a user may give; every field is optional.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RigSpec {
    /// Distance between the cameras' optical centres.
    pub baseline: Option<Length>,
    /// The focal length, in any of the accepted forms.
    pub focal: Option<FocalSpec>,
    /// Name of the flag that gave `focal`, for the output's `camera_source`.
    pub focal_flag: Option<String>,
    /// Left principal point's column, px.
    pub cx_left: Option<f64>,
    /// Right principal point's column, px.
    pub cx_right: Option<f64>,
    /// Principal points' row, px (both cameras).
    pub cy: Option<f64>,
    /// A calibration file (or a ROS pair `LEFT,RIGHT`).
    pub calib: Option<PathBuf>,
    /// Toe-in of the cameras (positive when their axes cross in front), removed by a
    /// rectifying rotation before matching.
    pub convergence: Option<Angle>,
}

impl RigSpec {
    /// Builds the rig for pictures `width`×`height`. `exif` holds the left picture's
    /// file bytes, read for EXIF only when no flag or file gives the focal length.
    pub fn build(&self, width: usize, height: usize, exif: Option<&[u8]>) -> Result<Rig> {
        let calib = self.calib.as_deref().map(load_any).transpose()?;
        self.build_with(calib.as_ref(), width, height, exif)
    }

    /// [`RigSpec::build`] with the calibration file already read (`calib`, from
    /// [`load_any`] of `self.calib`), so no file is read twice.
    pub fn build_with(
        &self,
        calib: Option<&Calibration>,
        width: usize,
        height: usize,
        exif: Option<&[u8]>,
    ) -> Result<Rig> {
        let (mut rig, focal_origin, baseline_origin) = match calib {
            Some(calib) => self.rig_from_calibration(calib, width, height)?,
            None => self.rig_from_camera(exif, width, height)?,
        };
        if let Some(cx) = self.cx_left {
            rig.left.cx = cx;
        }
        if let Some(cx) = self.cx_right {
            rig.right.cx = cx;
        }
        if let Some(cy) = self.cy {
            rig.left.cy = cy;
            rig.right.cy = cy;
        }
        for (name, v, limit) in [
            (Input::CxLeft, rig.left.cx, width),
            (Input::CxRight, rig.right.cx, width),
            (Input::Cy, rig.left.cy, height),
        ] {
            if !(v.is_finite() && v >= 0.0 && v <= limit as f64) {
                return Err(Error::input_err(
                    name.clone(),
                    Message::new().name(name).text(format!(
                        ": principal point must lie inside the picture (0 to {limit} px), found {v}"
                    )),
                ));
            }
        }
        if let Some(FocalSpec::Hfov(a)) = self.focal {
            check_hfov_deg(a.deg(), &Origin::Input(Input::Hfov))?;
        }
        check_rig(&rig, &focal_origin, &baseline_origin)?;
        Ok(rig)
    }

    /// The rig of a calibration file, with the baseline and focal length given beside
    /// it, and where its focal length and baseline came from.
    fn rig_from_calibration(
        &self,
        calib: &Calibration,
        width: usize,
        height: usize,
    ) -> Result<(Rig, Origin, Origin)> {
        let (mut focal_origin, mut baseline_origin) = (
            Origin::Input(self.focal_input()),
            Origin::Input(Input::Baseline),
        );
        let mut rig = calib.rig(width, height)?;
        let file = Origin::Field(rig.source.0.clone());
        if self.baseline.is_none() {
            baseline_origin = file.clone();
        }
        if self.focal.is_none() {
            focal_origin = file;
        }
        if let Some(b) = self.baseline {
            rig = Rig::new(
                width,
                height,
                rig.left,
                rig.right,
                b,
                CameraSource(format!("{}, baseline as given", rig.source)),
            )?;
        }
        if let Some(f) = self.focal {
            rig = rig.with_focal_px(f.focal_px(width, height)?);
            rig.source = CameraSource(format!("{}, focal from {}", rig.source, self.flag()));
        }
        Ok((rig, focal_origin, baseline_origin))
    }

    /// The rig of the given baseline and focal length, else of the picture's EXIF and
    /// the camera table, and where its focal length and baseline came from.
    fn rig_from_camera(
        &self,
        exif: Option<&[u8]>,
        width: usize,
        height: usize,
    ) -> Result<(Rig, Origin, Origin)> {
        let (mut focal_origin, mut baseline_origin) = (
            Origin::Input(self.focal_input()),
            Origin::Input(Input::Baseline),
        );
        let camera = exif.and_then(camera_from_exif);
        let known = camera.as_ref().and_then(known_camera);
        let table_baseline = known.and_then(|k| Some((k, k.baseline()?)));
        let (baseline, baseline_note) = match (self.baseline, table_baseline) {
            (Some(b), _) => (b, None),
            (None, Some((k, b))) => (
                b,
                Some(format!(
                    "baseline {} mm from the camera table: {} ({})",
                    b.mm(),
                    k.name,
                    k.source
                )),
            ),
            (None, None) => return Err(unknown_baseline(camera.as_ref(), known)),
        };
        let (fx, mut source) = match self.focal {
            Some(f) => (f.focal_px(width, height)?, format!("flag {}", self.flag())),
            None => match exif.and_then(|bytes| focal_from_exif(bytes, width, height)) {
                Some(e) => {
                    focal_origin = Origin::Field(e.description.clone());
                    (e.spec.focal_px(width, height)?, e.description)
                }
                None => match known.and_then(|k| k.focal_35mm_mm.map(|f| (k, f))) {
                    Some((k, f35)) => (
                        FocalSpec::Equivalent35mm(Length::from_mm(f35)).focal_px(width, height)?,
                        format!(
                            "focal {f35} mm (35 mm equivalent) from the camera table: {} ({})",
                            k.name, k.source
                        ),
                    ),
                    None => return Err(unknown_focal(known)),
                },
            },
        };
        if self.focal.is_none() {
            focal_origin = Origin::Field(source.clone());
        }
        if let Some(note) = baseline_note {
            baseline_origin = Origin::Field(note.clone());
            source = format!("{source}, {note}");
        }
        let k = Intrinsics::centred(fx, width, height);
        let mut rig = Rig::new(width, height, k, k, baseline, CameraSource(source))?;
        if let Some(k) = known.filter(|_| self.cx_right.is_none()) {
            rig.source = CameraSource(match k.frame_shift_px {
                Some(shift) => {
                    rig.right.cx = rig.left.cx + shift;
                    format!("{}, frame shift {shift} px from the camera table", rig.source)
                }
                None => format!(
                    "{}, frame shift of the {} not published: principal points taken as centred \
                     (give the right principal point, or solve it from a far point or one of known distance)",
                    rig.source, k.name
                ),
            });
        }
        Ok((rig, focal_origin, baseline_origin))
    }

    /// The input the focal length was given as, for messages about it.
    fn focal_input(&self) -> Input {
        match self.focal {
            Some(FocalSpec::Hfov(_)) | None => Input::Hfov,
            Some(FocalSpec::Pixels(_)) => Input::FocalPx,
            Some(FocalSpec::Millimetres { .. }) => Input::FocalMm,
            Some(FocalSpec::Equivalent35mm(_)) => Input::Focal35mm,
        }
    }

    fn flag(&self) -> &str {
        self.focal_flag
            .as_deref()
            .unwrap_or("the focal length option")
    }
}

/// The camera the EXIF names, for messages: `the Nintendo 3DS (known camera)`.
fn camera_words(camera: Option<&ExifCamera>, known: Option<&KnownCamera>) -> String {
    match (camera, known) {
        (_, Some(k)) => format!(" for the {} (a known camera, EXIF Make/Model)", k.name),
        (Some(c), None) => format!(
            " (EXIF camera {} {}: not in the table of known stereo cameras)",
            c.make, c.model
        ),
        (None, None) => String::new(),
    }
}

fn unknown_baseline(camera: Option<&ExifCamera>, known: Option<&KnownCamera>) -> Error {
    Error::input_err(
        Input::Baseline,
        Message::new()
            .text(format!(
                "baseline: unknown{}: give ",
                camera_words(camera, known)
            ))
            .any_of(&[Input::Baseline, Input::Calib, Input::KnownScale]),
    )
}

fn unknown_focal(known: Option<&KnownCamera>) -> Error {
    let what = match known {
        Some(k) => format!(
            "no focal length: the {} (a known camera, EXIF Make/Model) has no published field of view and its pictures carry no usable EXIF focal length; give ",
            k.name
        ),
        None => "no focal length: the pictures carry no usable EXIF focal length; give ".into(),
    };
    Error::input_err(
        Input::Focal,
        Message::new()
            .text(what)
            .any_of(&[Input::Focal, Input::Calib]),
    )
}
