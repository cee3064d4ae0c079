//! Camera and stereo calibration from pictures of a chessboard, without OpenCV.
//!
//! A user with two cameras photographs a chessboard in a dozen poses; this crate turns
//! the pictures into the calibration the rest of stereodist measures with, and says how
//! good it is. The method is the one OpenCV's `calibrateCamera` + `stereoCalibrate`
//! follow, fitted jointly:
//!
//! 1. corners by stereodist's own detector ([`stereodist::find_chessboard`]), the right
//!    picture's numbering made to agree with the left one's ([`match_numbering`]);
//! 2. Zhang's closed-form start per camera (homographies, the image of the absolute
//!    conic, the poses), then a Levenberg–Marquardt fit of that camera alone;
//! 3. the stereo pose from the views both cameras saw, then one Levenberg–Marquardt
//!    fit of both cameras' intrinsics and distortion, every view's board pose and the
//!    right camera's `R, T` together;
//! 4. views whose reprojection error stands out are dropped and the fit repeated;
//! 5. one-sigma uncertainties of every parameter from the final Jacobian
//!    (`σ²·(JᵀJ)⁻¹`), and from them the depth error the calibration alone causes.
//!
//! Lengths are metres throughout: the board's square size fixes the scale, so `T` comes
//! out in metres.

#![deny(missing_docs)]

mod input;
mod model;
mod output;
mod solve;
pub mod synthetic;
mod zhang;

pub use crate::input::Detected;
pub use crate::input::{
    charuco_index, charuco_inner_board, detect_charuco_views, detect_views, find_pairs,
    match_numbering, parse_board, parse_charuco, parse_square, read_pairs_csv, PictureSet,
    MIN_CHARUCO_VIEW_CORNERS,
};
pub use crate::model::{LensModel, MODEL_NAMES};
pub use crate::output::{
    coverage, to_opencv_mono_yaml, to_opencv_yaml, write_coverage_png, Coverage, CELLS_X, CELLS_Y,
};

use nalgebra::{Matrix3, Vector2, Vector3};
use solve::{skew as solve_skew, Params, Pose, Problem, ViewObs};
use std::fmt::Write as _;
use stereodist::calib::{Keys, Rectified, TranslationUnit};
use stereodist::StereoCalibration;

/// What can go wrong; every message is one line naming the file or flag.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// From the library: a picture that cannot be read, and the like; also a user input
    /// at fault (`stereodist::Error::Input`), which each front end names in its words.
    #[error(transparent)]
    Library(#[from] stereodist::Error),
    /// Bad input or a calibration that cannot be made from it.
    #[error("{what}: {message}")]
    Invalid {
        /// The file, flag or stage.
        what: String,
        /// What was expected and what was found.
        message: String,
    },
}

impl Error {
    pub(crate) fn input(input: stereodist::Input, message: stereodist::Message) -> Self {
        Error::Library(stereodist::Error::Input { input, message })
    }

    pub(crate) fn invalid(what: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid {
            what: what.into(),
            message: message.into(),
        }
    }
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// A chessboard: inner corners and square size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Board {
    /// Inner corners along one side.
    pub cols: usize,
    /// Inner corners along the other side.
    pub rows: usize,
    /// Side of one square, metres.
    pub square_m: f64,
}

impl Board {
    /// Inner corners along the long side (the detector's rows run along it).
    pub fn long(&self) -> usize {
        self.cols.max(self.rows)
    }

    /// Inner corners along the short side.
    pub fn short(&self) -> usize {
        self.cols.min(self.rows)
    }

    /// The corners on the board's plane (`Z = 0`), metres, in the detector's order:
    /// row-major, `long()` corners a row.
    pub fn points(&self) -> Vec<Vector3<f64>> {
        let s = self.square_m;
        (0..self.short())
            .flat_map(|r| {
                (0..self.long()).map(move |c| Vector3::new(c as f64 * s, r as f64 * s, 0.0))
            })
            .collect()
    }
}

/// How to calibrate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// The lens model of both cameras.
    pub model: LensModel,
    /// Drop views whose RMS is over [`OUTLIER_FACTOR`] times the median view's (and over
    /// [`OUTLIER_FLOOR_PX`]) and fit again.
    pub drop_outliers: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            model: LensModel::Pinhole { k3: false },
            drop_outliers: true,
        }
    }
}

/// A view is an outlier when its RMS exceeds this many times the median view's: noise
/// alone spreads views' RMS by some ten percent (108 corners each), a misdetected or
/// moved board by far more.
pub const OUTLIER_FACTOR: f64 = 3.0;

/// ...and exceeds this, px: below it every view is good enough not to lose.
pub const OUTLIER_FLOOR_PX: f64 = 0.3;

/// Fewest views a camera can be calibrated from.
pub const MIN_VIEWS: usize = 3;

/// A view tilted less than this (board normal to optical axis) adds little about the
/// focal length: Zhang's constraints degenerate for boards facing the camera.
pub const TILT_DEG: f64 = 15.0;

/// Warn below this many tilted views.
pub const MIN_TILTED: usize = 3;

/// Warn when the boards covered less than this share of a picture.
pub const MIN_COVERAGE: f64 = 0.5;

/// One view (a pair, or a picture in mono): the corners each camera found.
#[derive(Debug, Clone)]
pub struct ViewCorners {
    /// Names of the pictures, for the report (`left01.jpg`, `right01.jpg`).
    pub names: Vec<String>,
    /// Per camera: the corners in board order, or `None` where the board was not found.
    pub corners: Vec<Option<Vec<[f64; 2]>>>,
    /// Per camera: the index in [`Board::points`] of each of `corners` when the picture
    /// shows part of the board (ChArUco); empty or `None`: all of them, in order.
    pub ids: Vec<Option<Vec<usize>>>,
}

impl ViewCorners {
    /// Camera `c`'s corner indices, when it saw part of the board.
    pub fn ids(&self, c: usize) -> Option<&[usize]> {
        self.ids.get(c).and_then(Option::as_deref)
    }

    /// The view's name: its pictures' names joined.
    pub fn name(&self) -> String {
        self.names.join(" + ")
    }
}

/// One calibrated camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraEstimate {
    /// `fx fy cx cy` then the distortion in OpenCV's order (`k1 k2 p1 p2 [k3]`).
    pub params: Vec<f64>,
    /// One standard deviation of each of `params`.
    pub sigma: Vec<f64>,
    /// Parameter names, as `params`.
    pub names: Vec<&'static str>,
    /// Reprojection RMS of this camera's corners, px.
    pub rms_px: f64,
    /// Corners this camera saw in the views used.
    pub points: usize,
    /// The model `params` belong to.
    pub model: LensModel,
}

impl CameraEstimate {
    /// The camera matrix `[fx 0 cx; 0 fy cy; 0 0 1]`.
    pub fn k(&self) -> [[f64; 3]; 3] {
        let p = &self.params;
        [[p[0], 0.0, p[2]], [0.0, p[1], p[3]], [0.0, 0.0, 1.0]]
    }

    /// The distortion coefficients as OpenCV writes them: `k1 k2 p1 p2 k3` (k3 = 0 when
    /// not fitted) for the pinhole model, `k1 k2 k3 k4` for the fisheye model.
    pub fn distortion(&self) -> Vec<f64> {
        self.model.written_distortion(&self.params[4..])
    }
}

/// The right camera relative to the left, with uncertainties.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoEstimate {
    /// `x_right = R·x_left + T`.
    pub r: [[f64; 3]; 3],
    /// Metres.
    pub t: [f64; 3],
    /// One-sigma rotation error about the left camera's x, y, z axes, degrees (the
    /// tangent-space covariance of `R`).
    pub sigma_rotation_deg: [f64; 3],
    /// One sigma of `T`'s components, metres.
    pub sigma_t_m: [f64; 3],
    /// `|T|`, metres.
    pub baseline_m: f64,
    /// One sigma of `|T|`, metres.
    pub sigma_baseline_m: f64,
    /// One sigma of the disparity offset the calibration leaves (the disparity of a
    /// point at infinity on the left camera's axis), px, with all correlations.
    pub sigma_disparity_px: f64,
}

/// How one view fitted.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewReport {
    /// Its pictures' names.
    pub name: String,
    /// RMS per camera, px (`None`: that camera did not see the board).
    pub rms_px: Vec<Option<f64>>,
    /// RMS over both cameras, px.
    pub rms_total_px: f64,
    /// Angle between the board's normal and the left (or only) camera's axis, degrees.
    pub tilt_deg: f64,
    /// Distance of the board's centre from the left camera, metres.
    pub distance_m: f64,
    /// Dropped as an outlier (its figures are then those of the fit it was dropped
    /// from).
    pub outlier: bool,
}

/// The result: cameras, stereo pose, and what the fit says about itself.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// Picture size, px.
    pub width: usize,
    /// Picture size, px.
    pub height: usize,
    /// The lens model fitted.
    pub model: LensModel,
    /// The board.
    pub board: Board,
    /// One or two cameras (left first).
    pub cameras: Vec<CameraEstimate>,
    /// The right camera's pose (two cameras).
    pub stereo: Option<StereoEstimate>,
    /// Every view given, in order.
    pub views: Vec<ViewReport>,
    /// Reprojection RMS over every corner used, px.
    pub rms_px: f64,
    /// Solver iterations of the final fit.
    pub iterations: usize,
    /// The corners used, per camera and view (for coverage pictures).
    pub corners_used: Vec<Vec<Vec<[f64; 2]>>>,
}

fn rms(e: impl Iterator<Item = Vector2<f64>>) -> (f64, usize) {
    let (mut s, mut n) = (0.0, 0);
    for v in e {
        s += v.norm_squared();
        n += 1;
    }
    (if n > 0 { (s / n as f64).sqrt() } else { 0.0 }, n)
}

fn to_vec2(c: &[[f64; 2]]) -> Vec<Vector2<f64>> {
    c.iter().map(|p| Vector2::new(p[0], p[1])).collect()
}

/// Calibrates one camera (`views[i].corners` of length 1) or a stereo pair (length 2)
/// from the corners of `board` in pictures `width`×`height`.
///
/// Errors: fewer than [`MIN_VIEWS`] usable views (for a pair: seen by both cameras), a
/// camera whose closed-form start fails (all views facing the camera, or collinear
/// corners), or a fit that cannot be made.
pub fn calibrate(
    views: &[ViewCorners],
    board: &Board,
    width: usize,
    height: usize,
    options: &Options,
) -> Result<Calibration> {
    let n_cams = check_views(views, board)?;
    let points = board.points();
    let centre = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let fitted = fit_without_outliers(views, &points, &centre, n_cams, width, height, options)?;
    let (fit, problem_views) = &fitted.fit;
    let model = options.model;
    let nc = model.n_params();
    let sd = |i: usize| fit.covariance[(i, i)].max(0.0).sqrt();
    let cameras = (0..n_cams)
        .map(|c| {
            let (r, n) = rms(fit.residuals.iter().flat_map(|v| v[c].iter().copied()));
            CameraEstimate {
                params: fit.params.cams[c][..nc].to_vec(),
                sigma: (0..nc).map(|i| sd(c * nc + i)).collect(),
                names: model.param_names().to_vec(),
                rms_px: r,
                points: n,
                model,
            }
        })
        .collect();
    let stereo = (n_cams == 2).then(|| stereo_estimate(fit, model));
    let (total, _) = rms(fit.residuals.iter().flatten().flatten().copied());
    let mut reports: Vec<Option<ViewReport>> = vec![None; views.len()];
    for (k, r) in view_reports(views, &fitted.active, fit, &centre)
        .into_iter()
        .enumerate()
    {
        reports[fitted.active[k]] = Some(r);
    }
    for (i, r) in fitted.outliers {
        reports[i] = Some(r);
    }
    let corners_used = (0..n_cams)
        .map(|c| {
            problem_views
                .iter()
                .filter_map(|v| v.px[c].as_ref())
                .map(|p| p.iter().map(|q| [q.x, q.y]).collect())
                .collect()
        })
        .collect();
    Ok(Calibration {
        width,
        height,
        model,
        board: *board,
        cameras,
        stereo,
        views: views
            .iter()
            .zip(reports)
            .map(|(v, r)| {
                r.unwrap_or(ViewReport {
                    name: v.name(),
                    rms_px: vec![None; n_cams],
                    rms_total_px: f64::NAN,
                    tilt_deg: f64::NAN,
                    distance_m: f64::NAN,
                    outlier: false,
                })
            })
            .collect(),
        rms_px: total,
        iterations: fit.iterations,
        corners_used,
    })
}

/// The number of cameras per view (1 or 2), once every view has that many, every found
/// board has all its corners, and enough views see the board in every camera.
fn check_views(views: &[ViewCorners], board: &Board) -> Result<usize> {
    let n_cams = views.first().map_or(1, |v| v.corners.len());
    if !(1..=2).contains(&n_cams) || views.iter().any(|v| v.corners.len() != n_cams) {
        return Err(Error::invalid(
            "views",
            "expected one or two cameras per view",
        ));
    }
    let n_pts = board.long() * board.short();
    for v in views {
        for (k, (c, name)) in v.corners.iter().zip(&v.names).enumerate() {
            if let (Some(c), Some(ids)) = (c, v.ids(k)) {
                if ids.len() != c.len() || ids.iter().any(|&i| i >= n_pts) {
                    return Err(Error::invalid(
                        name.clone(),
                        format!(
                            "expected an index under {n_pts} for each of {} corners, found {} indices",
                            c.len(),
                            ids.len()
                        ),
                    ));
                }
            } else if let Some(c) = c {
                if c.len() != n_pts {
                    return Err(Error::invalid(
                        name.clone(),
                        format!("expected {n_pts} corners, found {}", c.len()),
                    ));
                }
            }
        }
    }
    let both = views
        .iter()
        .filter(|v| v.corners.iter().all(Option::is_some))
        .count();
    if both < MIN_VIEWS {
        let what = if n_cams == 2 {
            "pairs with the board found in both pictures"
        } else {
            "pictures with the board found"
        };
        return Err(Error::invalid(
            "calibration",
            format!(
                "too few usable views: {both} {what}, at least {MIN_VIEWS} needed (of {} given)",
                views.len()
            ),
        ));
    }
    Ok(n_cams)
}

/// The final fit, the views it used, and the views dropped as outliers with their
/// reports from the fit that found them.
struct Fitted {
    fit: (solve::Fit, Vec<ViewObs>),
    active: Vec<usize>,
    outliers: Vec<(usize, ViewReport)>,
}

/// Fits, and with `drop_outliers` refits without the views whose residual is far above
/// the median, as long as enough views remain.
fn fit_without_outliers(
    views: &[ViewCorners],
    points: &[Vector3<f64>],
    centre: &Vector3<f64>,
    n_cams: usize,
    width: usize,
    height: usize,
    options: &Options,
) -> Result<Fitted> {
    let mut active: Vec<usize> = (0..views.len())
        .filter(|&i| views[i].corners.iter().any(Option::is_some))
        .collect();
    let mut outliers: Vec<(usize, ViewReport)> = Vec::new();
    loop {
        let fit_result = fit(views, &active, points, n_cams, width, height, options)?;
        if !options.drop_outliers {
            return Ok(Fitted {
                fit: fit_result,
                active,
                outliers,
            });
        }
        let (fit, _) = &fit_result;
        let totals: Vec<f64> = fit
            .residuals
            .iter()
            .map(|r| rms(r.iter().flatten().copied()).0)
            .collect();
        let mut sorted = totals.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        let limit = (OUTLIER_FACTOR * median).max(OUTLIER_FLOOR_PX);
        let worst: Vec<usize> = (0..active.len()).filter(|&k| totals[k] > limit).collect();
        let remaining_both = active
            .iter()
            .enumerate()
            .filter(|(k, &i)| !worst.contains(k) && views[i].corners.iter().all(Option::is_some))
            .count();
        if worst.is_empty() || remaining_both < MIN_VIEWS {
            return Ok(Fitted {
                fit: fit_result,
                active,
                outliers,
            });
        }
        let reports = view_reports(views, &active, fit, centre);
        for &k in worst.iter().rev() {
            let mut r = reports[k].clone();
            r.outlier = true;
            outliers.push((active[k], r));
            active.remove(k);
        }
    }
}

/// The right camera's pose with σ from the fit's covariance.
fn stereo_estimate(fit: &solve::Fit, model: LensModel) -> StereoEstimate {
    let nc = model.n_params();
    let sd = |i: usize| fit.covariance[(i, i)].max(0.0).sqrt();
    let so = 2 * nc;
    let (rs, ts) = &fit.params.stereo;
    let b = ts.norm();
    let g = ts / b;
    let cov_t = fit.covariance.view((so + 3, so + 3), (3, 3));
    let var_b = (g.transpose() * cov_t * g)[(0, 0)];
    // The disparity at infinity of the left camera's central ray: cx_left minus
    // where the right camera sees that direction. Its σ, with every correlation
    // (the right camera's cx and the rotation about y are nearly interchangeable),
    // is the disparity offset the calibration leaves in rectified pictures.
    let dir = rs * Vector3::z();
    let sigma_disparity_px =
        model::project(model, &fit.params.cams[1][..nc], &dir).map_or(f64::NAN, |pr| {
            let n = fit.covariance.nrows();
            let mut a = nalgebra::DVector::<f64>::zeros(n);
            a[2] = 1.0;
            for i in 0..nc {
                a[nc + i] = -pr.d_camera[(0, i)];
            }
            let js = pr.d_point * -solve_skew(&dir);
            for i in 0..3 {
                a[so + i] = -js[(0, i)];
            }
            (a.transpose() * &fit.covariance * &a)[(0, 0)]
                .max(0.0)
                .sqrt()
        });
    StereoEstimate {
        sigma_disparity_px,
        r: mat_to_array(rs),
        t: [ts.x, ts.y, ts.z],
        sigma_rotation_deg: [
            sd(so).to_degrees(),
            sd(so + 1).to_degrees(),
            sd(so + 2).to_degrees(),
        ],
        sigma_t_m: [sd(so + 3), sd(so + 4), sd(so + 5)],
        baseline_m: b,
        sigma_baseline_m: var_b.max(0.0).sqrt(),
    }
}

fn mat_to_array(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

fn view_reports(
    views: &[ViewCorners],
    active: &[usize],
    fit: &solve::Fit,
    centre: &Vector3<f64>,
) -> Vec<ViewReport> {
    active
        .iter()
        .enumerate()
        .map(|(k, &i)| {
            let res = &fit.residuals[k];
            let (rv, tv) = &fit.params.poses[k];
            ViewReport {
                name: views[i].name(),
                rms_px: res
                    .iter()
                    .map(|r| (!r.is_empty()).then(|| rms(r.iter().copied()).0))
                    .collect(),
                rms_total_px: rms(res.iter().flatten().copied()).0,
                tilt_deg: rv[(2, 2)].abs().clamp(0.0, 1.0).acos().to_degrees(),
                distance_m: (rv * centre + tv).norm(),
                outlier: false,
            }
        })
        .collect()
}

/// Fits the views `active`: closed-form start and a fit per camera, the stereo pose,
/// then the joint fit. Returns the fit and the views as the problem saw them.
fn fit(
    views: &[ViewCorners],
    active: &[usize],
    points: &[Vector3<f64>],
    n_cams: usize,
    width: usize,
    height: usize,
    options: &Options,
) -> Result<(solve::Fit, Vec<ViewObs>)> {
    let model = options.model;
    let board2: Vec<[f64; 2]> = points.iter().map(|p| [p.x, p.y]).collect();
    // Per camera: closed form, then that camera alone.
    let mut cams = Vec::new();
    let mut mono_poses: Vec<Vec<Option<Pose>>> = Vec::new();
    for c in 0..n_cams {
        let side = if n_cams == 2 {
            ["left", "right"][c]
        } else {
            "camera"
        };
        let mono = Mono {
            views,
            active,
            points,
            board2: &board2,
            camera: c,
            side,
            model,
        };
        let (cam, by_view) = mono.fit(width, height)?;
        cams.push(cam);
        mono_poses.push(by_view);
    }
    fit_joint(views, active, points, model, cams, &mono_poses)
}

/// One camera's views, for its closed-form start and its fit alone.
struct Mono<'a> {
    views: &'a [ViewCorners],
    active: &'a [usize],
    points: &'a [Vector3<f64>],
    /// The board's points in its plane.
    board2: &'a [[f64; 2]],
    camera: usize,
    /// The camera's name in messages.
    side: &'a str,
    model: LensModel,
}

impl Mono<'_> {
    /// The camera's parameters fitted alone and its pose in each view it sees
    /// (`None` in the others).
    fn fit(
        &self,
        width: usize,
        height: usize,
    ) -> Result<([f64; model::MAX_CAMERA_PARAMS], Vec<Option<Pose>>)> {
        let (views, c) = (self.views, self.camera);
        let seen: Vec<usize> = self
            .active
            .iter()
            .copied()
            .filter(|&i| views[i].corners[c].is_some())
            .collect();
        let (k, poses) = self.start(&seen, width, height)?;
        let mut cam = [0.0; model::MAX_CAMERA_PARAMS];
        cam[0] = k[(0, 0)];
        cam[1] = k[(1, 1)];
        cam[2] = k[(0, 2)];
        cam[3] = k[(1, 2)];
        let obs: Vec<ViewObs> = seen
            .iter()
            .map(|&i| ViewObs {
                px: vec![Some(to_vec2(views[i].corners[c].as_ref().expect("seen")))],
                ids: vec![views[i].ids(c).map(<[usize]>::to_vec)],
            })
            .collect();
        let problem = Problem {
            model: self.model,
            board: self.points,
            views: &obs,
            n_cams: 1,
        };
        let f = problem
            .solve(Params {
                cams: vec![cam],
                stereo: (Matrix3::identity(), Vector3::zeros()),
                poses,
            })
            .ok_or_else(|| {
                Error::invalid(
                    format!("{} camera", self.side),
                    "the fit of this camera alone failed to converge",
                )
            })?;
        let mut by_view = vec![None; views.len()];
        for (&i, p) in seen.iter().zip(f.params.poses) {
            by_view[i] = Some(p);
        }
        Ok((f.params.cams[0], by_view))
    }

    /// The closed-form start from the views `seen`: the camera matrix (Zhang's for a
    /// pinhole, [`fisheye_start`] for a fisheye) and a pose per view.
    fn start(
        &self,
        seen: &[usize],
        width: usize,
        height: usize,
    ) -> Result<(Matrix3<f64>, Vec<Pose>)> {
        let (views, c, side) = (self.views, self.camera, self.side);
        // A ChArUco view holds the corners it found, by id; a chessboard view all.
        let on_board = |i: usize| -> Vec<[f64; 2]> {
            match views[i].ids(c) {
                Some(ids) => ids.iter().map(|&k| self.board2[k]).collect(),
                None => self.board2.to_vec(),
            }
        };
        let hs: Vec<Matrix3<f64>> = seen
            .iter()
            .map(|&i| {
                zhang::homography(&on_board(i), views[i].corners[c].as_ref().expect("seen"))
                    .ok_or_else(|| {
                        Error::invalid(
                            views[i].names[c].clone(),
                            "the corners do not define a homography (all on a line?)",
                        )
                    })
            })
            .collect::<Result<_>>()?;
        match self.model {
            LensModel::Pinhole { .. } => {
                let k = zhang::intrinsics(&hs, width, height).ok_or_else(|| {
                    Error::invalid(
                        format!("{side} camera"),
                        "no closed-form start: the views do not determine the focal length (tilt the board in some pictures)",
                    )
                })?;
                let poses: Vec<Pose> = hs
                    .iter()
                    .zip(seen)
                    .map(|(h, &i)| {
                        zhang::pose(&k, h).ok_or_else(|| {
                            Error::invalid(views[i].names[c].clone(), "no pose from the homography")
                        })
                    })
                    .collect::<Result<_>>()?;
                Ok((k, poses))
            }
            LensModel::Fisheye => {
                let k = fisheye_start(&hs, width, height);
                let poses: Vec<Pose> = seen
                    .iter()
                    .map(|&i| {
                        let px = views[i].corners[c].as_ref().expect("seen");
                        let rays = equidistant_rays(&k, px);
                        zhang::homography(&on_board(i), &rays)
                            .and_then(|h| zhang::pose(&Matrix3::identity(), &h))
                            .ok_or_else(|| {
                                Error::invalid(
                                    views[i].names[c].clone(),
                                    "no pose from the homography",
                                )
                            })
                    })
                    .collect::<Result<_>>()?;
                Ok((k, poses))
            }
        }
    }
}

/// The joint fit of every camera, the stereo pose and the board's poses, started from
/// the cameras fitted alone (`cams`, `mono_poses` by camera and view). Returns the fit
/// and the views as the problem saw them.
fn fit_joint(
    views: &[ViewCorners],
    active: &[usize],
    points: &[Vector3<f64>],
    model: LensModel,
    cams: Vec<[f64; model::MAX_CAMERA_PARAMS]>,
    mono_poses: &[Vec<Option<Pose>>],
) -> Result<(solve::Fit, Vec<ViewObs>)> {
    let n_cams = cams.len();
    let stereo = if n_cams == 2 {
        stereo_start(active, mono_poses)
            .ok_or_else(|| Error::invalid("stereo", "no view seen by both cameras"))?
    } else {
        (Matrix3::identity(), Vector3::zeros())
    };
    let poses: Vec<Pose> = active
        .iter()
        .map(|&i| {
            match (
                &mono_poses[0][i],
                mono_poses.get(1).and_then(|m| m[i].as_ref()),
            ) {
                (Some(p), _) => *p,
                (None, Some((rr, tr))) => {
                    let rst = stereo.0.transpose();
                    (rst * rr, rst * (tr - stereo.1))
                }
                (None, None) => unreachable!("active views are seen by some camera"),
            }
        })
        .collect();
    let obs: Vec<ViewObs> = active
        .iter()
        .map(|&i| ViewObs {
            px: views[i]
                .corners
                .iter()
                .map(|c| c.as_deref().map(to_vec2))
                .collect(),
            ids: (0..views[i].corners.len())
                .map(|c| views[i].ids(c).map(<[usize]>::to_vec))
                .collect(),
        })
        .collect();
    let problem = Problem {
        model,
        board: points,
        views: &obs,
        n_cams,
    };
    let f = problem
        .solve(Params {
            cams,
            stereo,
            poses,
        })
        .ok_or_else(|| {
            Error::invalid(
                "calibration",
                "the joint fit failed (a parameter the views do not determine)",
            )
        })?;
    Ok((f, obs))
}

/// The fisheye model's start, as `cv::fisheye::calibrate` makes it: the principal
/// point at the picture's centre (distortion pulls Zhang's off it), the focal length
/// from the homographies with that centre, or `max(width, height)/π` (a 180° lens
/// across the picture) when they do not give one. The coefficients start at 0.
fn fisheye_start(hs: &[Matrix3<f64>], width: usize, height: usize) -> Matrix3<f64> {
    let (cx, cy) = ((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
    let f = zhang::intrinsics(hs, width, height)
        .map(|k| (k[(0, 0)] * k[(1, 1)]).sqrt())
        .filter(|f| f.is_finite() && *f > 0.0)
        .unwrap_or(width.max(height) as f64 / std::f64::consts::PI);
    Matrix3::new(f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0)
}

/// The corners' rays `(X/Z, Y/Z)` through an equidistant lens without distortion
/// (`θ = r/f`) of camera matrix `k`, for the poses of the start; angles are capped
/// short of 90° so a focal length that starts too short still gives finite rays.
fn equidistant_rays(k: &Matrix3<f64>, px: &[[f64; 2]]) -> Vec<[f64; 2]> {
    px.iter()
        .map(|p| {
            let q = [
                (p[0] - k[(0, 2)]) / k[(0, 0)],
                (p[1] - k[(1, 2)]) / k[(1, 1)],
            ];
            let td = q[0].hypot(q[1]);
            let s = if td > 1e-12 {
                td.min(1.45).tan() / td
            } else {
                1.0
            };
            [q[0] * s, q[1] * s]
        })
        .collect()
}

/// `R, T` from the views both cameras saw: the chordal mean of `R_r·R_lᵀ` and the
/// component-wise median of `t_r − R·t_l`.
fn stereo_start(active: &[usize], mono: &[Vec<Option<Pose>>]) -> Option<Pose> {
    let mut sum = Matrix3::zeros();
    let mut rs = Vec::new();
    for &i in active {
        if let (Some((rl, _)), Some((rr, _))) = (&mono[0][i], &mono[1][i]) {
            let r = rr * rl.transpose();
            sum += r;
            rs.push(i);
        }
    }
    if rs.is_empty() {
        return None;
    }
    let r = zhang::nearest_rotation(&sum)?;
    let mut ts: [Vec<f64>; 3] = Default::default();
    for &i in &rs {
        let (Some((_, tl)), Some((_, tr))) = (&mono[0][i], &mono[1][i]) else {
            continue;
        };
        let t = tr - r * tl;
        for a in 0..3 {
            ts[a].push(t[a]);
        }
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let [mut a, mut b, mut c] = ts;
    Some((r, Vector3::new(med(&mut a), med(&mut b), med(&mut c))))
}

/// Expected depth error (one sigma, metres) at `depth_m` that the calibration's own
/// uncertainty causes, from the paper's eq. 8 and `Z = f·B/d`: relative errors of the
/// focal length and the baseline scale every depth, `Z·√((σ_f/f)² + (σ_B/B)²)`, and
/// the calibration's disparity offset `σ_d` (the right camera's principal point and
/// its rotation about the vertical axis together,
/// [`StereoEstimate::sigma_disparity_px`]) shifts every disparity, `Z²·σ_d/(f·B)`.
/// Independent terms, added in quadrature.
pub fn depth_error_m(cal: &Calibration, depth_m: f64) -> Option<DepthError> {
    let st = cal.stereo.as_ref()?;
    let l = &cal.cameras[0];
    let f = l.params[0];
    let sf = l.sigma[0];
    let b = st.baseline_m;
    let sb = st.sigma_baseline_m;
    let scale = depth_m * ((sf / f).powi(2) + (sb / b).powi(2)).sqrt();
    let disparity = depth_m * depth_m * st.sigma_disparity_px / (f * b);
    Some(DepthError {
        depth_m,
        scale_m: scale,
        disparity_m: disparity,
        total_m: scale.hypot(disparity),
    })
}

/// [`depth_error_m`]'s answer, by term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthError {
    /// The depth, metres.
    pub depth_m: f64,
    /// From `σ_f/f` and `σ_B/B`: `Z·√((σ_f/f)² + (σ_B/B)²)`.
    pub scale_m: f64,
    /// From the disparity offset: `Z²·σ_d/(f·B)`.
    pub disparity_m: f64,
    /// Both in quadrature.
    pub total_m: f64,
}

impl Calibration {
    /// The views with the largest RMS, worst first (outliers included), at most `n`.
    pub fn worst_views(&self, n: usize) -> Vec<&ViewReport> {
        let mut v: Vec<&ViewReport> = self
            .views
            .iter()
            .filter(|v| v.rms_total_px.is_finite())
            .collect();
        v.sort_by(|a, b| b.rms_total_px.total_cmp(&a.rms_total_px));
        v.truncate(n);
        v
    }

    /// Warnings a user can act on: poor coverage, too few tilted views, outliers.
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        for (c, corners) in self.corners_used.iter().enumerate() {
            let cov = coverage(corners, self.width, self.height);
            let side = self.camera_name(c);
            if cov.share < MIN_COVERAGE {
                out.push(format!(
                    "the boards cover {:.0} % of the {side} picture (less than {:.0} %): add views with the board near the edges and corners",
                    100.0 * cov.share,
                    100.0 * MIN_COVERAGE
                ));
            }
        }
        let used: Vec<&ViewReport> = self
            .views
            .iter()
            .filter(|v| v.tilt_deg.is_finite() && !v.outlier)
            .collect();
        let tilted = used.iter().filter(|v| v.tilt_deg >= TILT_DEG).count();
        if tilted < MIN_TILTED {
            out.push(format!(
                "only {tilted} of {} views tilt the board by {TILT_DEG:.0}° or more: tilt it (up to about 45°) in at least {MIN_TILTED}, or the focal length is poorly determined",
                used.len()
            ));
        }
        for v in &self.views {
            if v.outlier {
                out.push(format!(
                    "view {} left out: RMS {:.3} px, over {OUTLIER_FACTOR} times the median view's (a moved board, a blurred picture or misfound corners)",
                    v.name, v.rms_total_px
                ));
            }
            if v.rms_px.iter().all(Option::is_none) {
                out.push(format!("view {} skipped: the board was not found", v.name));
            }
        }
        out
    }

    /// "left", "right", or "camera" for one camera.
    pub fn camera_name(&self, c: usize) -> &'static str {
        if self.cameras.len() == 2 {
            ["left", "right"][c]
        } else {
            "camera"
        }
    }

    /// The library's calibration: what `--calib` reads, with the rectification
    /// (`stereoRectify`'s `R1 R2 P1 P2 Q`) computed by the library. Two cameras only.
    pub fn to_stereo(&self, source: &str) -> Result<StereoCalibration> {
        let st = self
            .stereo
            .as_ref()
            .ok_or_else(|| Error::invalid("calibration", "one camera has no stereo calibration"))?;
        let (l, r) = (&self.cameras[0], &self.cameras[1]);
        let mut calib = StereoCalibration {
            width: self.width,
            height: self.height,
            k1: l.k(),
            d1: l.distortion(),
            k2: r.k(),
            d2: r.distortion(),
            model: self.model.distortion_model(),
            r: st.r,
            t: st.t,
            unit: TranslationUnit::Metres,
            rectified: None,
            source: source.to_string(),
            keys: Keys {
                k1: "K1".into(),
                d1: "D1".into(),
                k2: "K2".into(),
                d2: "D2".into(),
                r: "R".into(),
                t: "T".into(),
                r1: "R1".into(),
                r2: "R2".into(),
                p1: "P1".into(),
                p2: "P2".into(),
                size: "image_width/image_height".into(),
            },
        };
        let rect = stereodist::calib::rectification_of(&calib, self.width, self.height)?;
        calib.rectified = Some(Rectified {
            width: self.width,
            height: self.height,
            r1: rect.r1,
            r2: rect.r2,
            p1: rect.p1,
            p2: rect.p2,
            q: Some(rect.q),
        });
        calib.validate()?;
        Ok(calib)
    }

    /// What `stereodist calibrate` prints: the overall RMS (`rms_px: X` on its own line),
    /// each camera's parameters with their σ, the stereo pose, the views, the worst
    /// ones, the expected depth errors, and the warnings.
    pub fn summary(&self) -> String {
        let mut s = String::new();
        let n_views = self
            .views
            .iter()
            .filter(|v| v.rms_total_px.is_finite() && !v.outlier)
            .count();
        let _ = writeln!(
            s,
            "model: {}; {n_views} views used of {}; picture {}x{} px; {} iterations",
            self.model.name(),
            self.views.len(),
            self.width,
            self.height,
            self.iterations
        );
        let _ = writeln!(s, "rms_px: {:.4}", self.rms_px);
        self.write_cameras(&mut s);
        if let Some(st) = &self.stereo {
            self.write_stereo(&mut s, st);
        }
        self.write_views(&mut s);
        let worst: Vec<String> = self
            .worst_views(3)
            .iter()
            .map(|v| format!("{} ({:.3} px)", v.name, v.rms_total_px))
            .collect();
        let _ = writeln!(s, "worst views: {}", worst.join(", "));
        for w in self.warnings() {
            let _ = writeln!(s, "warning: {w}");
        }
        s
    }

    /// Each camera's intrinsics with their one-sigma errors, so a reader sees which
    /// parameter the views left loose.
    fn write_cameras(&self, s: &mut String) {
        for (c, cam) in self.cameras.iter().enumerate() {
            let _ = writeln!(
                s,
                "{} camera: rms {:.4} px over {} corners (± one sigma)",
                self.camera_name(c),
                cam.rms_px,
                cam.points
            );
            for ((n, v), e) in cam.names.iter().zip(&cam.params).zip(&cam.sigma) {
                let unit = if n.starts_with('f') || n.starts_with('c') {
                    " px"
                } else {
                    ""
                };
                let _ = writeln!(s, "  {n:<3} {v:>14.6} ± {e:.6}{unit}");
            }
        }
    }

    /// The baseline, rotation and the depth error they alone imply, in the units a
    /// distance is judged in rather than the solver's.
    fn write_stereo(&self, s: &mut String, st: &StereoEstimate) {
        let rv = stereodist::geometry::rotation_vector(&st.r).map(f64::to_degrees);
        let angle = (rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2]).sqrt();
        let _ = writeln!(
            s,
            "baseline: {:.6} ± {:.6} m ({:.3} ± {:.3} mm)",
            st.baseline_m,
            st.sigma_baseline_m,
            st.baseline_m * 1e3,
            st.sigma_baseline_m * 1e3
        );
        let _ = writeln!(
            s,
            "T: [{:.6}, {:.6}, {:.6}] ± [{:.6}, {:.6}, {:.6}] m (x_right = R·x_left + T)",
            st.t[0], st.t[1], st.t[2], st.sigma_t_m[0], st.sigma_t_m[1], st.sigma_t_m[2]
        );
        let _ = writeln!(
            s,
            "rotation: {angle:.4}° (about x {:.4}°, y {:.4}°, z {:.4}°) ± ({:.4}°, {:.4}°, {:.4}°)",
            rv[0],
            rv[1],
            rv[2],
            st.sigma_rotation_deg[0],
            st.sigma_rotation_deg[1],
            st.sigma_rotation_deg[2]
        );
        let _ = writeln!(
            s,
            "disparity offset: ± {:.4} px (one sigma; the principal points and the rotation about y together)",
            st.sigma_disparity_px
        );
        let _ = writeln!(s, "expected depth error from the calibration alone (one sigma; matching adds Z²·σ_d/(f·B)):");
        let f = self.cameras[0].params[0];
        for z in [1.0, 5.0, 20.0] {
            if let Some(e) = depth_error_m(self, z) {
                let matching = z * z * 0.25 / (f * st.baseline_m);
                let _ = writeln!(
                    s,
                    "  at {z:>4.0} m: ± {:.4} m ({:.3} %; scale {:.4} m, disparity offset {:.4} m); with 0.25 px matching ± {:.4} m",
                    e.total_m,
                    100.0 * e.total_m / z,
                    e.scale_m,
                    e.disparity_m,
                    e.total_m.hypot(matching)
                );
            }
        }
    }

    /// One line per view, so the view to reshoot or drop can be picked out.
    fn write_views(&self, s: &mut String) {
        let _ = writeln!(
            s,
            "views (rms px{}, tilt, distance):",
            if self.cameras.len() == 2 {
                " left/right"
            } else {
                ""
            }
        );
        for v in &self.views {
            let per: Vec<String> = v
                .rms_px
                .iter()
                .map(|r| r.map_or("-".to_string(), |r| format!("{r:.3}")))
                .collect();
            if v.rms_total_px.is_finite() {
                let _ = writeln!(
                    s,
                    "  {:<32} {:.3} ({}) {:5.1}° {:.3} m{}",
                    v.name,
                    v.rms_total_px,
                    per.join("/"),
                    v.tilt_deg,
                    v.distance_m,
                    if v.outlier { "  OUTLIER, left out" } else { "" }
                );
            } else {
                let _ = writeln!(s, "  {:<32} not used (board not found)", v.name);
            }
        }
    }
}
