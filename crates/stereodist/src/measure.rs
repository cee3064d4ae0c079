//! From a matched point to metres: depth, 3-D point, slant range and their uncertainties.

use crate::camera::{paper_distance_m, paper_one_pixel_error_m, Rig};
use crate::error::{Error, Result};
use crate::image::GrayImage;
use crate::matching::{match_paper, match_point, MatchOptions, PointMatch, Status};
use crate::pixel::{CameraPoint, LeftPx, RightPx};
use serde::Serialize;

/// Which matcher measures the point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The paper's method to the letter: MAD, integer disparity, eq. (5) and (8).
    Paper,
    /// The default: subpixel, checked, window chosen per point.
    Window,
}

impl std::str::FromStr for Method {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "paper" => Ok(Method::Paper),
            "window" | "default" => Ok(Method::Window),
            _ => Err(Error::invalid(
                format!("method '{s}'"),
                "expected window (the default) or paper",
            )),
        }
    }
}

/// Settings of one measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasureOptions {
    pub method: Method,
    pub matching: MatchOptions,
}

impl Default for MeasureOptions {
    fn default() -> Self {
        MeasureOptions {
            method: Method::Window,
            matching: MatchOptions::default(),
        }
    }
}

/// The paper's patch when no window is given: 21×21 px (the paper gives no size).
pub const PAPER_WINDOW: usize = 21;

/// One measured point. Serialises to the JSON contract of `stereodist measure`:
/// fields may be added, none renamed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Measurement {
    /// The point as given, left picture px.
    pub x: f64,
    pub y: f64,
    pub label: Option<String>,
    pub status: Status,
    /// The match in the right picture, px (`None` when there is no guess at all).
    pub x_right: Option<f64>,
    pub y_right: Option<f64>,
    pub vertical_offset_px: f64,
    pub disparity_px: Option<f64>,
    pub disparity_sigma_px: Option<f64>,
    /// Depth along the left camera's optical axis (the paper's D), metres.
    pub distance_m: Option<f64>,
    /// One standard deviation of `distance_m`, metres.
    pub uncertainty_m: Option<f64>,
    /// Straight-line distance from the left camera's optical centre, metres.
    pub range_m: Option<f64>,
    /// `[X, Y, Z]` in the left camera's frame, metres (X right, Y down, Z forward).
    pub point_m: Option<[f64; 3]>,
    pub confidence: f64,
    /// Side of the square window used, px.
    pub window: usize,
    /// `paper`, or `window/<cost>` for the default matcher.
    pub method: String,
    pub camera_source: String,
    /// Match cost along the search (lower is better), for plotting.
    #[serde(skip)]
    pub curve: Vec<f32>,
    #[serde(skip)]
    pub curve_min_disp: i32,
}

impl Measurement {
    pub fn left_px(&self) -> LeftPx {
        LeftPx::new(self.x, self.y)
    }

    pub fn right_px(&self) -> Option<RightPx> {
        Some(RightPx::new(self.x_right?, self.y_right?))
    }

    pub fn point(&self) -> Option<CameraPoint> {
        self.point_m.map(CameraPoint)
    }

    /// The disparity's contribution to the 3-D point: `∂P/∂d = −P/(d + doffs)`.
    fn point_per_disparity(&self, rig: &Rig) -> Option<[f64; 3]> {
        let p = self.point_m?;
        let d = self.disparity_px? + rig.doffs();
        Some([-p[0] / d, -p[1] / d, -p[2] / d])
    }
}

/// The 3-D distance between two measured points, with its standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Between {
    pub between_m: f64,
    pub between_sigma_m: f64,
}

/// Measures the point `p` of the left picture: finds it in the right one and turns
/// the disparity into metres with `rig`.
///
/// ```
/// use stereodist::{measure_point, paper_scene, render_demo, LeftPx, MeasureOptions};
///
/// let pair = render_demo(0.2).unwrap();
/// let marker = &paper_scene().markers[0];
/// let (x, y) = marker.left_px;
/// let m = measure_point(&pair.left, &pair.right, &pair.rig, LeftPx::new(x, y), &MeasureOptions::default()).unwrap();
/// let d = m.distance_m.unwrap();
/// assert!((d - marker.distance_m).abs() < 0.01 * marker.distance_m, "{d} m");
/// ```
pub fn measure_point(
    left: &GrayImage,
    right: &GrayImage,
    rig: &Rig,
    p: LeftPx,
    opts: &MeasureOptions,
) -> Result<Measurement> {
    if left.width() != rig.width || left.height() != rig.height {
        return Err(Error::invalid(
            "camera",
            format!(
                "the calibration is for {}x{} pictures, the pictures are {}x{}",
                rig.width,
                rig.height,
                left.width(),
                left.height()
            ),
        ));
    }
    let (m, method) = match opts.method {
        Method::Paper => {
            let reach = opts
                .matching
                .max_disp
                .unsigned_abs()
                .max(opts.matching.min_disp.unsigned_abs()) as usize;
            let n = opts.matching.window.unwrap_or(PAPER_WINDOW);
            (match_paper(left, right, p, n, reach)?, "paper".to_string())
        }
        Method::Window => (
            match_point(left, right, p, &opts.matching)?,
            format!("window/{}", opts.matching.cost.name()),
        ),
    };
    Ok(to_measurement(rig, p, m, opts.method, method))
}

fn to_measurement(
    rig: &Rig,
    p: LeftPx,
    m: PointMatch,
    method: Method,
    method_name: String,
) -> Measurement {
    let (mut distance, mut uncertainty, mut point, mut range) = (None, None, None, None);
    if let (Some(d), Some(sigma)) = (m.disparity_px, m.disparity_sigma_px) {
        if let Some(pt) = rig.triangulate(p.x, p.y, d) {
            let z = pt[2];
            let (z, dz) = match method {
                Method::Paper => {
                    let (w, fov) = (rig.width as f64, rig.hfov());
                    let z = paper_distance_m(rig.baseline_m, w, fov, d + rig.doffs());
                    (z, paper_one_pixel_error_m(z, rig.baseline_m, w, fov))
                }
                Method::Window => (z, rig.depth_sigma_m(z, sigma)),
            };
            distance = Some(z);
            uncertainty = Some(dz);
            range = Some(CameraPoint(pt).range_m());
            point = Some(pt);
        }
    }
    Measurement {
        x: p.x,
        y: p.y,
        label: None,
        status: m.status,
        x_right: m.right.map(|r| r.x),
        y_right: m.right.map(|r| r.y),
        vertical_offset_px: m.vertical_offset_px,
        disparity_px: m.disparity_px,
        disparity_sigma_px: m.disparity_sigma_px,
        distance_m: distance,
        uncertainty_m: uncertainty,
        range_m: range,
        point_m: point,
        confidence: m.confidence,
        window: m.window,
        method: method_name,
        camera_source: rig.source.to_string(),
        curve: m.curve,
        curve_min_disp: m.curve_min_disp,
    }
}

/// The straight-line distance between two measured points (an object's size), with its
/// standard deviation from both disparities' uncertainties (first order).
pub fn between(a: &Measurement, b: &Measurement, rig: &Rig) -> Option<Between> {
    let (pa, pb) = (a.point_m?, b.point_m?);
    let diff = [pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]];
    let len = (diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]).sqrt();
    let (ja, jb) = (a.point_per_disparity(rig)?, b.point_per_disparity(rig)?);
    let (sa, sb) = (a.disparity_sigma_px?, b.disparity_sigma_px?);
    let sigma = if len > 0.0 {
        let dot = |j: [f64; 3]| (diff[0] * j[0] + diff[1] * j[1] + diff[2] * j[2]) / len;
        ((dot(ja) * sa).powi(2) + (dot(jb) * sb).powi(2)).sqrt()
    } else {
        0.0
    };
    Some(Between {
        between_m: len,
        between_sigma_m: sigma,
    })
}
