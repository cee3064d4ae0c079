//! From a matched point to metres: depth, 3-D point, slant range and their uncertainties.

use crate::camera::{paper_distance_m, paper_one_pixel_error_m, Rig};
use crate::dense::{compute_disparity, DenseOptions, DisparityMap};
use crate::error::{Error, Result};
use crate::image::GrayImage;
use crate::matching::support;
use crate::matching::{
    confirms_both_ways, match_box, match_paper, match_point, refine_at, Cost, MatchOptions,
    PointMatch, SlantFit, Status,
};
use crate::pixel::{CameraPoint, LeftPx, RightPx};
use std::cell::OnceCell;

use serde::Serialize;

/// Which matcher measures the point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The paper's method to the letter: MAD, integer disparity, eq. (5) and (8).
    Paper,
    /// Window matching alone: subpixel, checked, window chosen per point.
    Window,
    /// The default: window matching checked against a dense semi-global disparity map
    /// of the whole pair, which also answers where a window cannot (slanted or
    /// low-texture surfaces). Each point says which answer it carries (`method`, `note`).
    Auto,
}

impl Method {
    /// The method's name on the command line (`auto`, `paper`, `window`).
    pub fn name(self) -> &'static str {
        match self {
            Method::Paper => "paper",
            Method::Window => "window",
            Method::Auto => "auto",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "paper" => Ok(Method::Paper),
            "window" => Ok(Method::Window),
            "auto" | "default" => Ok(Method::Auto),
            _ => Err(Error::invalid(
                format!("method '{s}'"),
                "expected auto (the default), window or paper",
            )),
        }
    }
}

/// Settings of one measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasureOptions {
    /// Which matcher measures the point.
    pub method: Method,
    /// The matcher's settings.
    pub matching: MatchOptions,
}

impl Default for MeasureOptions {
    fn default() -> Self {
        MeasureOptions {
            method: Method::Auto,
            matching: MatchOptions::default(),
        }
    }
}

/// The paper's patch when no window is given: 21×21 px (the paper gives no size).
pub const PAPER_WINDOW: usize = 21;

/// What gave a measurement's disparity. Serialises to the strings of the JSON contract
/// (its `Display`): `paper`, `window/<cost>`, `window/<cost>+sgm`, `sgm+fit`, `sgm+slant`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Matched {
    /// The paper's matcher (`paper`).
    Paper,
    /// The window matcher alone, with its cost (`window/zncc`).
    Window(Cost),
    /// A window match confirmed by the dense map (`window/zncc+sgm`).
    WindowAndDense(Cost),
    /// The surface the point lies on, matched by its outline and inner features, where
    /// the window held too little to match (`surface/zncc`).
    Surface(Cost),
    /// A surface match confirmed by the dense map (`surface/zncc+sgm`).
    SurfaceAndDense(Cost),
    /// A window match confirmed by a match of its surface (`window/zncc+surface`).
    WindowAndSurface(Cost),
    /// The surface that fills a box (`box/zncc`).
    Box(Cost),
    /// The dense map's value refined by the window's intensity fit, where the window
    /// alone could not answer (`sgm+fit`).
    DenseFit,
    /// The dense map's value refined by a slanted window's fit and confirmed both ways
    /// by that window, where the window alone could not answer or disagreed with the
    /// map (`sgm+slant`).
    DenseSlant,
}

impl Matched {
    /// Whether the dense map gave the disparity or confirmed it.
    pub fn used_dense(self) -> bool {
        matches!(
            self,
            Matched::WindowAndDense(_)
                | Matched::SurfaceAndDense(_)
                | Matched::DenseFit
                | Matched::DenseSlant
        )
    }
}

impl std::fmt::Display for Matched {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Matched::Paper => f.write_str("paper"),
            Matched::Window(c) => write!(f, "window/{}", c.name()),
            Matched::WindowAndDense(c) => write!(f, "window/{}+sgm", c.name()),
            Matched::Surface(c) => write!(f, "surface/{}", c.name()),
            Matched::SurfaceAndDense(c) => write!(f, "surface/{}+sgm", c.name()),
            Matched::WindowAndSurface(c) => write!(f, "window/{}+surface", c.name()),
            Matched::Box(c) => write!(f, "box/{}", c.name()),
            Matched::DenseFit => f.write_str("sgm+fit"),
            Matched::DenseSlant => f.write_str("sgm+slant"),
        }
    }
}

/// Compares with the serialised string (`m.method == "paper"`).
impl PartialEq<&str> for Matched {
    fn eq(&self, other: &&str) -> bool {
        let name = self.to_string();
        name == *other
    }
}

impl Serialize for Matched {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// One measured point. Serialises to the JSON contract of `stereodist measure`:
/// fields may be added, none renamed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Measurement {
    /// The point as given, left picture px.
    pub x: f64,
    /// Row of the point as given, left picture px.
    pub y: f64,
    /// The label given with the point, if any.
    pub label: Option<String>,
    /// Whether the measurement can be trusted; only `ok` has a distance.
    pub status: Status,
    /// The match in the right picture, px (`None` when there is no guess at all).
    pub x_right: Option<f64>,
    /// Row of the match in the right picture, px.
    pub y_right: Option<f64>,
    /// `y_right − y`, px: how far off the rows the match was found.
    pub vertical_offset_px: f64,
    /// Disparity `x − x_right`, px.
    pub disparity_px: Option<f64>,
    /// One standard deviation of the disparity, px.
    pub disparity_sigma_px: Option<f64>,
    /// Depth along the left camera's optical axis (the paper's D), metres.
    pub distance_m: Option<f64>,
    /// One standard deviation of `distance_m`, metres.
    pub uncertainty_m: Option<f64>,
    /// Straight-line distance from the left camera's optical centre, metres.
    pub range_m: Option<f64>,
    /// `[X, Y, Z]` in the left camera's frame, metres (X right, Y down, Z forward).
    pub point_m: Option<[f64; 3]>,
    /// How distinct the match is, 0 to 1 (the cost curve's margin).
    pub confidence: f64,
    /// Side of the square window used, px.
    pub window: usize,
    /// What gave the disparity (serialised as `paper`, `window/<cost>`,
    /// `window/<cost>+sgm` or `sgm+fit`).
    pub method: Matched,
    /// Where the camera constants came from (flags, file, EXIF).
    pub camera_source: String,
    /// Why `auto` chose what it chose, or why a point that is not `ok` is not trusted.
    pub note: String,
    /// The disparity the matcher found where the status is not `ok`, px: what was
    /// found, kept apart so that no distance is read off an answer that cannot be
    /// trusted. `None` for `ok` points (their disparity is `disparity_px`).
    pub candidate_disparity_px: Option<f64>,
    /// For a box measurement, the box `[x0, y0, x1, y1]` (left picture px, inclusive
    /// corners); `x`, `y` are then its centre.
    #[serde(rename = "box", skip_serializing_if = "Option::is_none")]
    pub bbox: Option<[f64; 4]>,
    /// Match cost along the search (lower is better), for plotting.
    #[serde(skip)]
    pub curve: Vec<f32>,
    #[serde(skip)]
    /// The disparity of `curve[0]`, px.
    pub curve_min_disp: i32,
}

impl Measurement {
    /// The point as given, as a left-picture position.
    pub fn left_px(&self) -> LeftPx {
        LeftPx::new(self.x, self.y)
    }

    /// The match, as a right-picture position.
    pub fn right_px(&self) -> Option<RightPx> {
        Some(RightPx::new(self.x_right?, self.y_right?))
    }

    /// The 3-D point, left camera's frame.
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
    /// Distance between the two points, metres.
    pub between_m: f64,
    /// One standard deviation of `between_m`, metres, from both points' disparity uncertainties.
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
    Ok(measure_points(left, right, rig, &[p], opts)?.remove(0))
}

/// Measures many points of one pair; with [`Method::Auto`] the dense map is computed
/// once for all of them.
pub fn measure_points(
    left: &GrayImage,
    right: &GrayImage,
    rig: &Rig,
    points: &[LeftPx],
    opts: &MeasureOptions,
) -> Result<Vec<Measurement>> {
    measure_points_with_progress(left, right, rig, points, opts, &|_| {})
}

/// [`measure_points`], telling `progress` the share of the work done, 0 to 1, as points
/// finish (from any thread), so a front end can show how far a long points file has
/// got. The points are measured in parallel: each is independent of the others once
/// the dense map is there.
pub fn measure_points_with_progress(
    left: &GrayImage,
    right: &GrayImage,
    rig: &Rig,
    points: &[LeftPx],
    opts: &MeasureOptions,
    progress: &(dyn Fn(f64) + Sync),
) -> Result<Vec<Measurement>> {
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicUsize, Ordering};
    check_rig_size(left, rig)?;
    let cost = opts.matching.cost;
    // `auto` passes each point twice (its window match, then the decision with the
    // dense map), the other methods once.
    let steps = points.len().max(1) * if opts.method == Method::Auto { 2 } else { 1 };
    let done = AtomicUsize::new(0);
    let tick = || progress((done.fetch_add(1, Ordering::Relaxed) + 1) as f64 / steps as f64);
    match opts.method {
        Method::Paper => {
            let reach = opts
                .matching
                .max_disp
                .unsigned_abs()
                .max(opts.matching.min_disp.unsigned_abs()) as usize;
            let n = opts.matching.window.unwrap_or(PAPER_WINDOW);
            points
                .par_iter()
                .map(|&p| {
                    let m = match_paper(left, right, p, n, reach)?;
                    tick();
                    Ok(to_measurement(rig, p, m, true, Matched::Paper))
                })
                .collect()
        }
        Method::Window => points
            .par_iter()
            .map(|&p| {
                let m = match_point(left, right, p, &opts.matching)?;
                tick();
                let out = to_measurement(rig, p, m, false, Matched::Window(cost));
                Ok(on_slant(left, right, rig, out))
            })
            .collect(),
        Method::Auto => measure_auto(left, right, rig, points, opts, &tick),
    }
}

/// `auto` for many points: each point's window match, then the decision against the
/// dense map (of the whole picture, or of a crop around each point when there are few
/// points on a large pair).
fn measure_auto(
    left: &GrayImage,
    right: &GrayImage,
    rig: &Rig,
    points: &[LeftPx],
    opts: &MeasureOptions,
    tick: &(dyn Fn() + Sync),
) -> Result<Vec<Measurement>> {
    use rayon::prelude::*;
    let cost = opts.matching.cost;
    let max_disp = opts.matching.max_disp.min(left.width() as i32 - 1);
    // A value that checks a window match must be a clear winner of its own.
    let range = DenseOptions {
        min_disp: opts.matching.min_disp,
        max_disp,
        uniqueness_pct: limits::DENSE_UNIQUENESS_PCT,
        ..DenseOptions::default()
    };
    // Every point's own checks first, so a bad flag fails before the dense map
    // is paid for.
    let matches: Vec<PointMatch> = points
        .par_iter()
        .map(|&p| {
            let m = match_point(left, right, p, &opts.matching);
            tick();
            m
        })
        .collect::<Result<_>>()?;
    let cells =
        left.width() as u64 * left.height() as u64 * (max_disp - opts.matching.min_disp + 1) as u64;
    // A map around each point costs about a crop's cells; past as many points
    // as crops the whole picture holds, one map of it all is cheaper. The dense
    // matcher works in strips, so the whole map's memory stays bounded.
    let crop_cells = (2 * limits::CROP_MARGIN_PX + 1) as u64
        * (2 * limits::CROP_MARGIN_PX + (max_disp - opts.matching.min_disp) as usize) as u64
        * (max_disp - opts.matching.min_disp + 1) as u64;
    let whole = if cells <= limits::WHOLE_PICTURE_CELLS {
        Some(compute_disparity(left, right, &range)?)
    } else if (points.len() as u64).saturating_mul(crop_cells) >= cells {
        // Where the whole map would not fit the dense matcher's memory limit,
        // the crops still do.
        compute_disparity(left, right, &range).ok()
    } else {
        None
    };
    // Maps of crops take the whole picture's census step, not each crop's own.
    let range = match whole {
        None => DenseOptions {
            census_step: crate::dense::census_step(left),
            ..range
        },
        Some(_) => range,
    };
    points
        .par_iter()
        .zip(matches)
        .map(|(&p, m)| {
            let local;
            let map = match &whole {
                Some(map) => Some((map, 0, 0)),
                None => match crop_around(left, right, p, &range) {
                    Some((l, r, x0, y0, crop)) => {
                        local = compute_disparity(&l, &r, &crop)?;
                        Some((&local, x0, y0))
                    }
                    None => None,
                },
            };
            let out = decide(left, right, rig, p, m, map, cost, &opts.matching);
            tick();
            Ok(on_slant(left, right, rig, out))
        })
        .collect()
}

/// Measures the surface that fills each box `[x0, y0, x1, y1]` (left picture px,
/// inclusive corners): the paper's selection of an object. The box's own support
/// (the board it holds with its outline, or the whole box for a textured object) is
/// matched and robustly fitted; `x`, `y` of the answer are the box's centre.
pub fn measure_boxes(
    left: &GrayImage,
    right: &GrayImage,
    rig: &Rig,
    boxes: &[[f64; 4]],
    opts: &MeasureOptions,
) -> Result<Vec<Measurement>> {
    check_rig_size(left, rig)?;
    boxes
        .iter()
        .map(|&b| {
            let m = match_box(left, right, b, &opts.matching)?;
            let c = LeftPx::new((b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0);
            let mut out = to_measurement(rig, c, m, false, Matched::Box(Cost::Zncc));
            out.bbox = Some(b);
            Ok(out)
        })
        .collect()
}

/// The part of the pair a dense map around `p` needs: rows a margin above and below,
/// columns from the farthest possible match to a margin right of the point; and the
/// range searched there (no disparity beyond the point's own column). `None` when no
/// range is left.
fn crop_around(
    left: &GrayImage,
    right: &GrayImage,
    p: LeftPx,
    range: &DenseOptions,
) -> Option<(GrayImage, GrayImage, usize, usize, DenseOptions)> {
    let m = limits::CROP_MARGIN_PX;
    let (x, y) = (p.x.round().max(0.0) as usize, p.y.round().max(0.0) as usize);
    let max_disp = range.max_disp.min(x as i32);
    if max_disp <= range.min_disp {
        return None;
    }
    let x0 = x.saturating_sub(max_disp.max(0) as usize + m);
    let x1 = (x + m + range.min_disp.min(0).unsigned_abs() as usize).min(left.width());
    let y0 = y.saturating_sub(m);
    let y1 = (y + m + 1).min(left.height());
    let (w, h) = (x1 - x0, y1 - y0);
    if max_disp >= w as i32 {
        return None;
    }
    let local = DenseOptions {
        max_disp,
        ..range.clone()
    };
    Some((
        left.crop(x0, y0, w, h),
        right.crop(x0, y0, w, h),
        x0,
        y0,
        local,
    ))
}

/// Thresholds of the `auto` decision, px.
pub(crate) mod limits {
    /// Largest cost volume (pixels × disparities) computed for the whole pair for any
    /// number of points; larger pairs get a dense map around each point instead, unless
    /// there are so many points that the crops would cost more.
    pub const WHOLE_PICTURE_CELLS: u64 = 64_000_000;
    /// Margin of the dense map around a point, px: enough for the semi-global paths to
    /// settle before they reach it.
    pub const CROP_MARGIN_PX: usize = 64;
    /// The dense matcher's uniqueness test for the values that check window matches, %.
    pub const DENSE_UNIQUENESS_PCT: u32 = 5;
    /// The window match and the dense map agree within this.
    pub const DENSE_AGREEMENT_PX: f64 = 1.5;
    /// A window too plain to match on its own confirms a matched dense value when its
    /// best lies this near it, px. Tighter than [`DENSE_AGREEMENT_PX`]: a plain
    /// window's best wanders with the noise, and within 1.5 px it met the dense value
    /// by chance often enough to pass a wrong one (at the seeded truth pixels of
    /// `../shared/data`, 15 of 200 such answers were more than 1 px off, 5 of 160
    /// within 0.5 px).
    pub const PLAIN_AGREEMENT_PX: f64 = 0.5;
    /// Valid dense values needed in the 5×5 neighbourhood.
    pub const DENSE_MIN_NEIGHBOURS: usize = 13;
    /// How many times the fit's own disparity sigma the reported one is (see
    /// [`super::reported_sigma`]).
    pub const SIGMA_SCALE: f64 = 3.0;
    /// What every reported disparity sigma holds at least, px.
    pub const SIGMA_MODEL_PX: f64 = 0.25;
    /// A disparity (with the rig's offset) within this many reported sigmas of zero
    /// is `infinite`: the interval it gives reaches past infinity.
    pub const FINITE_SIGMAS: f64 = 2.0;
    /// Disparity sigma given to a dense value the window fit could not refine: the
    /// semi-global matcher's subpixel precision on real pictures.
    pub const DENSE_SIGMA_PX: f64 = 0.5;
    /// One standard deviation of a matched dense value's subpixel disparity, px, when
    /// it is weighed against a window's (see [`super::with_dense_value`]): at the seeded
    /// truth pixels of the real cases the map's median error was 0.06–0.37 px on
    /// Middlebury and 0.43–0.53 px on KITTI.
    pub const DENSE_SUBPIXEL_SIGMA_PX: f64 = 0.5;
    /// The two values are weighed together only when they lie within this many of
    /// their joint standard deviations: a map value further off is a different answer
    /// (a board's face smoothed over by the paths, a rim), not a second measurement.
    pub const WEIGH_IN_SIGMAS: f64 = 2.0;
    /// A dense value this near either end of the searched range is not used, px.
    pub const RANGE_EDGE_PX: f64 = 1.0;
    /// How far along the row the dense map's neighbours are asked whether a match
    /// would hide the point, px: past the band a near object's disparity is carried
    /// beyond its outline, and as wide as the widest occlusion worth finding.
    pub const HIDDEN_REACH_PX: usize = 64;
    /// How much faster than one pixel per pixel the disparity must change between a
    /// point and its neighbour to call the point hidden, px: room for the dense map's
    /// own subpixel error at both ends.
    pub const HIDDEN_SLACK_PX: f64 = 1.0;
    /// How far, px, a window and the dense map both carry a nearer surface's disparity
    /// into the occlusion band on its left: a point that much inside the band still
    /// counts as hidden (measured at the seeded truth pixels of `../shared/data`, the
    /// rims that took a nearer surface's disparity reached 2 to 4 px into the band).
    pub const HIDDEN_RIM_PX: f64 = 4.0;
    /// A change of disparity along the row larger than this is a depth edge, px.
    pub const DEPTH_JUMP_PX: f64 = 2.0;
    /// How far either side of a point a depth edge in the dense map makes its window
    /// suspect, in half-sides of the window: its support and the band the dense map
    /// itself carries a nearer surface past its outline.
    pub const EDGE_REACH_HALF_SIDES: f64 = 1.5;
    /// The slanted fit's disparity replaces an `ok` answer's where the disparity
    /// changes by more than this per pixel down the window (see [`super::on_slant`]).
    pub const SLANT_MIN_SLOPE: f64 = 0.05;
    /// The slanted fit's window, in half-sides: the window match's own, within these.
    pub const SLANT_MIN_HALF: usize = 6;
    pub const SLANT_MAX_HALF: usize = 15;
    /// Half-side of the slanted window that confirms a dense value where the window
    /// match failed (see [`super::slanted_at`]). At the seeded truth pixels of
    /// `../shared/data` (seed 11, with a margin of 0.05) half-sides of 5, 7 and 10
    /// confirmed 111, 117 and 118 answers, 94, 106 and 109 of them within 1 px; at 10,
    /// 2 were more than 3 px off.
    pub const SLANT_CONFIRM_HALF: usize = 7;
    /// Least share of valid dense values in that window for the slanted confirmation
    /// to be tried. A point at the rim of the hole the dense map's left–right check
    /// leaves in an occlusion may be hidden in the right picture; the dense map and the
    /// slanted window can then agree on the nearer surface beside it. At the seeded
    /// truth pixels (seed 11, with a margin of 0.05) the two of 129 confirmed answers
    /// that were more than 3 px off were both such rim pixels, with shares of 0.6 to
    /// 0.7; at 0.7, 117 of the 129 stay.
    pub const SLANT_MIN_VALID: f64 = 0.7;
}

/// The pixel of a dense map whose top-left pixel lies at `(x0, y0)` of the picture
/// that holds `p` (negative or past the map's size when `p` lies outside it).
fn map_px(p: LeftPx, x0: usize, y0: usize) -> (isize, isize) {
    (
        p.x.round() as isize - x0 as isize,
        p.y.round() as isize - y0 as isize,
    )
}

/// The dense map's value at `p` and its confidence, used only where its neighbourhood
/// agrees with it: an isolated value in a ragged patch of the map is as likely a
/// mismatch as not. `(x0, y0)` is where the map's top-left pixel lies in the picture.
fn dense_at(map: &DisparityMap, p: LeftPx, x0: usize, y0: usize) -> Option<(f64, f64)> {
    let (x, y) = map_px(p, x0, y0);
    let index = |x: isize, y: isize| {
        (x >= 0 && y >= 0 && (x as usize) < map.width && (y as usize) < map.height)
            .then(|| y as usize * map.width + x as usize)
    };
    let at = |x: isize, y: isize| index(x, y).map(|i| map.data[i]).filter(|v| v.is_finite());
    let centre = at(x, y)? as f64;
    let mut near: Vec<f32> = (-2..=2)
        .flat_map(|dy| (-2..=2).map(move |dx| (dx, dy)))
        .filter_map(|(dx, dy)| at(x + dx, y + dy))
        .collect();
    if near.len() < limits::DENSE_MIN_NEIGHBOURS {
        return None;
    }
    near.sort_by(f32::total_cmp);
    let median = near[near.len() / 2] as f64;
    let confidence = map.confidence[index(x, y)?] as f64;
    ((median - centre).abs() <= limits::DENSE_AGREEMENT_PX).then_some((centre, confidence))
}

/// True when a disparity `d` at `p` contradicts the dense map's neighbours on its row:
/// a pixel `k` columns to the left whose disparity is smaller than `d` by more than
/// `k`, or one `k` to the right larger by more than `k`. A visible surface never
/// changes disparity faster than one pixel per pixel, so either means that `p`, matched
/// at `d`, would be covered in the right picture: the window has taken the disparity
/// of a nearer object beside a point that object hides (or the reverse). Windows and
/// the dense matcher both carry a near object's disparity a few pixels past its
/// outline; the neighbours beyond that band still say where the point belongs.
/// Two neighbours in a row must agree, so one stray dense value does not decide.
///
/// On the left, where the band a nearer surface hides lies, the test reaches
/// [`limits::HIDDEN_RIM_PX`] further: left of a surface `s` px nearer in disparity the
/// band is `s` px wide, and windows and the dense map carry the nearer disparity up to
/// the rim into it. A point at the nearer disparity with farther neighbours less than
/// `s` plus the rim away may lie in that rim; a genuine point that near the nearer
/// surface's edge, whose window straddles it, is not trusted either.
fn hidden_at(map: &DisparityMap, p: LeftPx, x0: usize, y0: usize, d: f64) -> bool {
    let (x, y) = map_px(p, x0, y0);
    if y < 0 || y as usize >= map.height || x < 0 || x as usize >= map.width {
        return false;
    }
    // The row's value at column `c`: the median of the rows above and below as well,
    // when at least two of the three are valid.
    let at = |c: isize| -> Option<f64> {
        if c < 0 || c as usize >= map.width {
            return None;
        }
        let mut v: Vec<f32> = (-1..=1)
            .map(|dy| y + dy)
            .filter(|&r| r >= 0 && (r as usize) < map.height)
            .map(|r| map.data[r as usize * map.width + c as usize])
            .filter(|v| v.is_finite())
            .collect();
        if v.len() < 2 {
            return None;
        }
        v.sort_by(f32::total_cmp);
        Some(v[v.len() / 2] as f64)
    };
    let reach = limits::HIDDEN_REACH_PX as isize;
    for side in [-1isize, 1] {
        let mut run = 0;
        for k in 1..=reach {
            let conflict = at(x + side * k).is_some_and(|dn| {
                if side < 0 {
                    let step = d - dn;
                    step > limits::DEPTH_JUMP_PX && step > k as f64 - limits::HIDDEN_RIM_PX
                } else {
                    dn - d > k as f64 + limits::HIDDEN_SLACK_PX
                }
            });
            run = if conflict { run + 1 } else { 0 };
            if run >= 2 {
                return true;
            }
        }
    }
    false
}

/// The `auto` decision for one point, between the window match and the dense map.
#[allow(clippy::too_many_arguments)]
fn decide(
    left: &GrayImage,
    right: &GrayImage,
    rig: &Rig,
    p: LeftPx,
    mut m: PointMatch,
    map: Option<(&DisparityMap, usize, usize)>,
    cost: Cost,
    opts: &MatchOptions,
) -> Measurement {
    let (min_disp, max_disp) = (opts.min_disp, opts.max_disp);
    let dense = map.and_then(|(map, x0, y0)| dense_at(map, p, x0, y0));
    let dense_conf = dense.map_or(0.0, |(_, c)| c);
    // A dense value at the edge of the search is no answer: the true disparity may lie
    // beyond it, and the semi-global matcher's best inside the range is then wrong.
    let dense = dense.map(|(d, _)| d).filter(|&d| {
        d > min_disp as f64 + limits::RANGE_EDGE_PX && d < max_disp as f64 - limits::RANGE_EDGE_PX
    });
    // The surface under the point, grown and matched at most once, and only when a
    // branch below asks (see `match_on_surface`).
    let (px, py) = (p.x.round() as usize, p.y.round() as usize);
    let (grown, matched, slanted) = (OnceCell::new(), OnceCell::new(), OnceCell::new());
    let slant = || {
        *slanted.get_or_init(|| {
            let (map, x0, y0) = map?;
            if valid_share(map, p, x0, y0, limits::SLANT_CONFIRM_HALF) < limits::SLANT_MIN_VALID {
                return None;
            }
            slanted_at(left, right, p, dense?, opts)
        })
    };
    let grown = || {
        grown
            .get_or_init(|| support::surface_at(left, px, py))
            .as_ref()
    };
    let surface = || {
        matched
            .get_or_init(|| grown().map(|s| support::match_grown(left, right, px, py, s, opts)))
            .as_ref()
    };
    let ok_near = |s: &PointMatch, d: f64| {
        s.status == Status::Ok
            && s.disparity_px
                .is_some_and(|ds| (ds - d).abs() <= limits::DENSE_AGREEMENT_PX)
    };
    // A surface match resting on a support wider than the window's side.
    let window = m.window;
    let wide = |s: &PointMatch| s.status == Status::Ok && s.window * 3 >= window * 2;
    // Where the window's `d` is confirmed, the surface's match is the better value when
    // it agrees and `p` lies in the surface's middle: a window on a board sees a few of
    // its printed edges, sharp and so aliased, and its fit settles a fraction of a pixel
    // off the same way for every window size (0.27 px on a cross 4.6 px wide); the
    // surface's fit sees every edge of the board, on smoothed pictures, and drops what
    // does not fit.
    let surface_over = |d: f64| {
        grown()
            .filter(|s| s.is_central(px, py))
            .and_then(|_| surface())
            .filter(|s| wide(s) && ok_near(s, d))
            .cloned()
    };
    // A matched dense value that confirms the window's, weighed in once the checks
    // below have passed on the window's own disparity.
    let mut weigh_in = None;
    let (method, note) = match (m.status, m.disparity_px, dense) {
        (Status::Ok, Some(dw), Some(ds))
            if m.surface && (dw - ds).abs() <= limits::DENSE_AGREEMENT_PX =>
        {
            (
                Matched::SurfaceAndDense(cost),
                "matched on the surface the point lies on, confirmed by the dense map".to_string(),
            )
        }
        (Status::Ok, Some(dw), Some(ds)) if (dw - ds).abs() <= limits::DENSE_AGREEMENT_PX => {
            match surface_over(dw) {
                Some(s) if ok_near(&s, ds) => {
                    m = s;
                    (
                        Matched::SurfaceAndDense(cost),
                        "matched on the surface the point lies on (the window's match agrees), confirmed by the dense map".to_string(),
                    )
                }
                _ => {
                    weigh_in = (dense_conf > 0.0).then_some(ds);
                    (
                        Matched::WindowAndDense(cost),
                        "window match confirmed by the dense map".to_string(),
                    )
                }
            }
        }
        // On a surface seen at a slant (a road, a floor) a fronto-parallel window can
        // settle on a wrong best; the dense value, confirmed by a window shaped by
        // the slant (see `slanted_at`), is then the answer.
        (Status::Ok, Some(dw), Some(ds)) => match slant() {
            Some(fit) => {
                m = slanted_match(rig, p, m, fit);
                (
                    Matched::DenseSlant,
                    format!("the window match ({dw:.2} px) disagreed with the dense map; {}", slanted_note(fit.0)),
                )
            }
            None => {
                m.status = Status::Inconsistent;
                (
                    Matched::Window(cost),
                    format!(
                        "the window match ({dw:.2} px) and the dense map ({ds:.2} px) disagree"
                    ),
                )
            }
        },
        (Status::Ok, _, None) if m.surface => (
            Matched::Surface(cost),
            "matched on the surface the point lies on, by its outline and inner features; the dense map has no value here".to_string(),
        ),
        // No dense value to check the window by (a plain surface leaves the dense map
        // a hole): the surface the point lies on, matched by its outline, may confirm it.
        (Status::Ok, Some(dw), None)
            if surface().is_some_and(|s| ok_near(s, dw)) =>
        {
            if let Some(s) = surface_over(dw) {
                m = s;
            }
            (
                Matched::WindowAndSurface(cost),
                "window match confirmed by a match of the surface the point lies on".to_string(),
            )
        }
        // The window alone is not confirmed, and the surface it lies on, matched with
        // more of its outline than the window holds, says otherwise: a window on a
        // board can match a board like it elsewhere.
        (Status::Ok, Some(dw), None)
            if surface().is_some_and(|s| wide(s) && !ok_near(s, dw)) =>
        {
            m = surface().cloned().expect("checked");
            (
                Matched::Surface(cost),
                format!("the window match ({dw:.2} px) was not confirmed by the dense map; the surface the point lies on, matched by its outline, is used"),
            )
        }
        (Status::Ok, _, None) => {
            m.status = Status::Inconsistent;
            (
                Matched::Window(cost),
                "the dense map has no consistent value here: the point may be hidden in the right picture".to_string(),
            )
        }
        // Not where the window's own back-match failed: that is the mark of an occlusion,
        // where the dense map has no better answer than the window.
        // Nor where the window's best lies at the edge of the search: the dense map
        // searched the same range and cannot see beyond it either.
        // And on a plain patch only where the window's fit can refine the dense value,
        // or where the dense value was matched (not filled in from a plain surface's
        // rim), the window's own best lands on it, and no closed plain surface lies
        // under the point: there a value the pictures cannot confirm locally may be the
        // semi-global smoothing's guess, carried in from the patch's edges, and a
        // window too plain to trust on its own that agrees with a matched value is a
        // second witness. On a closed plain surface (a board) both are located by the
        // same outline, so they are not; the surface's own match, tried first, decides.
        (status, _, Some(ds))
            if !matches!(
                status,
                Status::Border | Status::Inconsistent | Status::OutOfRange
            ) && (status != Status::LowTexture
                || (dense_conf > 0.0
                    && m.disparity_px
                        .is_some_and(|dw| (dw - ds).abs() <= limits::PLAIN_AGREEMENT_PX)
                    && grown().is_none())
                || refine_at(left, right, p, ds).is_some()) =>
        {
            m = dense_fit(left, right, rig, p, ds, m, dense_conf);
            (
                Matched::DenseFit,
                format!("the window match alone was {}; the dense map's value, refined by the window's fit, is used", status.name()),
            )
        }
        // Where the window's best agrees with a matched dense value but failed its
        // back-match at the size the ladder settled on, the value may still be
        // confirmed both ways at one of the ladder's sizes: at the seeded truth pixels of
        // `../shared/data` (3 seeds) 116 of 142 such answers were within 1 px and 4
        // more than 3 px off, mostly in gaps narrower than the window.
        (Status::Inconsistent, Some(dw), Some(ds))
            if dense_conf > 0.0
                && (dw - ds).abs() <= limits::DENSE_AGREEMENT_PX
                && confirms_both_ways(left, right, p, ds, opts).is_some() =>
        {
            m = dense_fit(left, right, rig, p, ds, m, dense_conf);
            (
                Matched::DenseFit,
                "the window's match did not match back at its size, but the dense map's value agrees with it and is confirmed both ways by a window; refined by the window's fit".to_string(),
            )
        }
        // A window that failed on a surface seen at a slant: the dense value, confirmed
        // by a window shaped by the slant (see `slanted_at`). Not where the window's
        // best lay at the edge of the search: the dense map cannot see beyond it
        // either.
        (Status::Inconsistent | Status::LowTexture | Status::Ambiguous, _, Some(_))
            if slant().is_some() =>
        {
            let (status, fit) = (m.status, slant().expect("checked"));
            m = slanted_match(rig, p, m, fit);
            (
                Matched::DenseSlant,
                format!("the window match alone was {}; {}", status.name(), slanted_note(fit.0)),
            )
        }
        (Status::Border, _, _) => (Matched::Window(cost), String::new()),
        _ => (
            Matched::Window(cost),
            "the dense map has no reliable value here either".to_string(),
        ),
    };
    // A window across a depth edge may have been located by the nearer object's
    // outline, and the dense map carries that object's disparity past its outline as
    // well, so the two agree on a wrong answer. The surface the point lies on tells:
    // grown in the right picture at the match, a surface seen whole there keeps its
    // shape; one partly hidden there, or taken for another, does not.
    let reach = (limits::EDGE_REACH_HALF_SIDES * (m.window / 2) as f64).round() as usize;
    let straddles = m.status == Status::Ok
        && !m.surface
        && m.disparity_px
            .zip(map)
            .is_some_and(|(d, (map, x0, y0))| depth_edge_near(map, p, x0, y0, d, reach))
        && surface().is_some_and(|s| s.status == Status::Inconsistent);
    let note = if straddles {
        m.status = Status::Inconsistent;
        "the window lies across a depth edge of the dense map, and the surface the point lies on does not keep its shape in the right picture at this disparity: the point may be hidden there, or the window located by a nearer object's outline".to_string()
    } else {
        note
    };
    let note = mark_hidden(&mut m, map, p).unwrap_or(note);
    if let (Status::Ok, Some(ds)) = (m.status, weigh_in) {
        m = with_dense_value(m, ds);
    }
    with_note(to_measurement(rig, p, m, false, method), note)
}

/// The share of valid values in the dense `map` (of the rectangle from `x0`, `y0`)
/// over the square of half-side `h` round `p`; pixels outside the map count as
/// invalid.
fn valid_share(map: &DisparityMap, p: LeftPx, x0: usize, y0: usize, h: usize) -> f64 {
    let (x, y) = map_px(p, x0, y0);
    let h = h as isize;
    let mut valid = 0usize;
    for v in y - h..=y + h {
        for u in x - h..=x + h {
            if v >= 0
                && u >= 0
                && (v as usize) < map.height
                && (u as usize) < map.width
                && map.data[v as usize * map.width + u as usize].is_finite()
            {
                valid += 1;
            }
        }
    }
    valid as f64 / ((2 * h + 1) * (2 * h + 1)) as f64
}

/// True when the dense `map` (of the rectangle from `x0`, `y0`) has, on `p`'s row
/// within `reach` px of it, a value more than [`limits::DEPTH_JUMP_PX`] from `d`.
fn depth_edge_near(
    map: &DisparityMap,
    p: LeftPx,
    x0: usize,
    y0: usize,
    d: f64,
    reach: usize,
) -> bool {
    let (x, y) = map_px(p, x0, y0);
    if y < 0 || y as usize >= map.height {
        return false;
    }
    let row = &map.data[y as usize * map.width..(y as usize + 1) * map.width];
    let lo = (x - reach as isize).max(0);
    let hi = (x + reach as isize).min(map.width as isize - 1);
    lo <= hi
        && row[lo as usize..=hi as usize]
            .iter()
            .any(|&v| v.is_finite() && (v as f64 - d).abs() > limits::DEPTH_JUMP_PX)
}

/// Marks an ok match inconsistent where at its disparity the point would lie behind
/// its neighbours in the dense `map` (of the rectangle from `x0`, `y0`), and says why.
fn mark_hidden(
    m: &mut PointMatch,
    map: Option<(&DisparityMap, usize, usize)>,
    p: LeftPx,
) -> Option<String> {
    let (Status::Ok, Some(d), Some((map, x0, y0))) = (m.status, m.disparity_px, map) else {
        return None;
    };
    if !hidden_at(map, p, x0, y0, d) {
        return None;
    }
    m.status = Status::Inconsistent;
    Some(format!("at {d:.2} px the point would lie behind its neighbours in the dense map, so it is likely hidden in the right picture (beside a nearer object)"))
}

/// An `ok` answer on a tilted surface, refined by the slanted fit
/// ([`crate::matching::fit_slanted`]) on the answer's window (its size kept within
/// [`limits::SLANT_MIN_HALF`]…[`limits::SLANT_MAX_HALF`] half-sides): where the fit
/// finds the disparity changing down the window by more than
/// [`limits::SLANT_MIN_SLOPE`] a pixel, its disparity is taken. Only the slope down
/// the window decides: roads, floors and tables, seen from above, tilt that way, and
/// the slope across a window is as often a depth edge the window straddles. At the
/// seeded truth pixels of `../shared/data` (3 seeds × 16 samples) the median error
/// fell on 30 samples and rose on 14: on the least textured fifth of Wood2 (slanted
/// planks) from 0.27–0.33 to 0.21–0.23 px, on KITTI by 0.03 px on average (one sample
/// rose by 0.04), elsewhere by 0.01 px on average (at most +0.011 px, on tsukuba's
/// fronto-parallel layers). The sigma stays the answer's: it already allows for a
/// model that leaves the slant out ([`reported_sigma`]), the fit moves an answer by
/// less than a pixel, and the coverage within 2σ′ and 3σ′ stayed above 94 % and 96 %.
fn on_slant(left: &GrayImage, right: &GrayImage, rig: &Rig, out: Measurement) -> Measurement {
    // A slanted window's answer has been through the same fit already.
    let Some(d0) = out
        .disparity_px
        .filter(|_| out.status == Status::Ok && out.method != Matched::DenseSlant)
    else {
        return out;
    };
    let (x, y) = (out.x.round(), out.y.round());
    let yr = y + out.vertical_offset_px.round();
    if x < 0.0 || y < 0.0 || yr < 0.0 {
        return out;
    }
    let h = (out.window / 2).clamp(limits::SLANT_MIN_HALF, limits::SLANT_MAX_HALF);
    let fit = crate::matching::fit_slanted(left, right, x as usize, y as usize, yr as usize, h, d0);
    match fit {
        Some(f) if f.slope_y.abs() > limits::SLANT_MIN_SLOPE => {
            let note = format!(
                "refined on a tilted surface (disparity {:+.2} px per px down)",
                f.slope_y
            );
            let mut out = out;
            if with_disparity(rig, &mut out, f.disparity) {
                with_note(out, note)
            } else {
                out
            }
        }
        _ => out,
    }
}

/// Gives `out` the disparity `d` and all that follows from it; `false`, and `out`
/// untouched, when `d` triangulates to no point.
fn with_disparity(rig: &Rig, out: &mut Measurement, d: f64) -> bool {
    let (Some(pt), Some(sigma)) = (rig.triangulate(out.x, out.y, d), out.disparity_sigma_px) else {
        return false;
    };
    out.disparity_px = Some(d);
    out.x_right = Some(out.x - d);
    out.distance_m = Some(pt[2]);
    out.uncertainty_m = Some(rig.depth_sigma_m(pt[2], sigma));
    out.range_m = Some(CameraPoint(pt).range_m());
    out.point_m = Some(pt);
    true
}

/// The measurement with `note` after its own note (if any).
fn with_note(mut out: Measurement, note: String) -> Measurement {
    if out.note.is_empty() {
        out.note = note;
    } else if !note.is_empty() {
        out.note = format!("{}; {note}", out.note);
    }
    out
}

/// The point's match taken from the dense map's value `ds` (of confidence
/// `dense_conf`), refined by the window's fit where it can be; the window match `m`
/// gives its cost curve (and its window size when there is no fit).
fn dense_fit(
    left: &GrayImage,
    right: &GrayImage,
    rig: &Rig,
    p: LeftPx,
    ds: f64,
    m: PointMatch,
    dense_conf: f64,
) -> PointMatch {
    let (d, sigma, window, quality) =
        refine_at(left, right, p, ds).unwrap_or((ds, limits::DENSE_SIGMA_PX, m.window, 0.5));
    PointMatch {
        status: if d + rig.doffs() > 0.0 {
            Status::Ok
        } else {
            Status::Infinite
        },
        right: Some(RightPx::new(p.x - d, p.y)),
        vertical_offset_px: 0.0,
        disparity_px: Some(d),
        disparity_sigma_px: Some(sigma),
        confidence: (quality * dense_conf).sqrt().clamp(0.0, 1.0),
        window,
        curve: m.curve,
        curve_min_disp: m.curve_min_disp,
        surface: false,
    }
}

/// The dense value `ds` at `p` refined and confirmed by a slanted window
/// ([`crate::matching::confirm_slanted`]) of [`limits::SLANT_CONFIRM_HALF`] half-side,
/// with its correlation.
fn slanted_at(
    left: &GrayImage,
    right: &GrayImage,
    p: LeftPx,
    ds: f64,
    opts: &MatchOptions,
) -> Option<(SlantFit, f64)> {
    let (px, py) = (p.x.round(), p.y.round());
    if px < 0.0 || py < 0.0 {
        return None;
    }
    crate::matching::confirm_slanted(
        left,
        right,
        px as usize,
        py as usize,
        limits::SLANT_CONFIRM_HALF,
        ds,
        opts.min_disp as f64,
        opts.max_disp as f64,
    )
}

/// What [`Matched::DenseSlant`] says of its fit.
fn slanted_note(f: SlantFit) -> String {
    format!(
        "the dense map's value, refined on a window slanted by {:+.2} px per px down and {:+.2} across that confirms it both ways over the whole search, is used",
        f.slope_y, f.slope_x
    )
}

/// The point's match from a slanted window's confirmed fit; the window match `m`
/// gives its cost curve.
fn slanted_match(rig: &Rig, p: LeftPx, m: PointMatch, (f, zncc): (SlantFit, f64)) -> PointMatch {
    let d = f.disparity;
    PointMatch {
        status: if d + rig.doffs() > 0.0 {
            Status::Ok
        } else {
            Status::Infinite
        },
        right: Some(RightPx::new(p.x - d, p.y)),
        vertical_offset_px: 0.0,
        disparity_px: Some(d),
        // The value is the dense map's, refined and confirmed by a window on the same
        // pictures: its reported sigma holds the map's own subpixel error as well
        // (`reported_sigma` widens this by SIGMA_SCALE).
        disparity_sigma_px: Some(
            f.sigma
                .hypot(crate::matching::limits::SIGMA_FLOOR_PX)
                .hypot(limits::DENSE_SIGMA_PX / limits::SIGMA_SCALE),
        ),
        confidence: zncc.clamp(0.0, 1.0),
        window: 2 * limits::SLANT_CONFIRM_HALF + 1,
        curve: m.curve,
        curve_min_disp: m.curve_min_disp,
        surface: false,
    }
}

/// A confirmed window match `m` with the dense map's matched value `ds` at the point
/// taken in, each weighted by the inverse of its variance (the window's as reported,
/// see [`reported_sigma`]'s scale, the map's [`limits::DENSE_SUBPIXEL_SIGMA_PX`]).
/// The semi-global map's subpixel value rests on the whole neighbourhood's costs and,
/// at the seeded truth pixels of `../shared/data`, was nearer the truth than the
/// window's fit on all but two of the 14 real samples (median error 0.19 against
/// 0.22 px on Motorcycle); a precise window (a rendered board, a sharp texture) keeps
/// nearly all the weight. The sigma stays the window's: the two share their pictures,
/// so the weighted mean is not known to be better than either.
fn with_dense_value(mut m: PointMatch, ds: f64) -> PointMatch {
    let (Some(dw), Some(fit)) = (m.disparity_px, m.disparity_sigma_px) else {
        return m;
    };
    let sw = limits::SIGMA_SCALE * fit;
    let sd = limits::DENSE_SUBPIXEL_SIGMA_PX;
    if (ds - dw).abs() > limits::WEIGH_IN_SIGMAS * sw.hypot(sd) {
        return m;
    }
    let wd = sw * sw / (sw * sw + sd * sd);
    let d = dw + wd * (ds - dw);
    m.disparity_px = Some(d);
    if let Some(r) = &mut m.right {
        r.x -= d - dw;
    }
    m
}

/// The disparity's standard deviation as reported, from the fit's own: widened by
/// [`limits::SIGMA_SCALE`] and [`limits::SIGMA_MODEL_PX`] in quadrature. A fit sees
/// the noise of its pictures, not what its model leaves out (a slanted surface, lens
/// blur, compression, a window touching a depth edge); measured on the real pairs of
/// `../shared/data` at seeded truth pixels, the errors of `ok` points are about three
/// times the fit's sigma with a floor of a quarter pixel.
pub(crate) fn reported_sigma(fit_sigma: f64) -> f64 {
    (limits::SIGMA_SCALE * fit_sigma).hypot(limits::SIGMA_MODEL_PX)
}

/// `paper`: distance by eq. (5) and the one-pixel error of eq. (8), literally.
fn to_measurement(
    rig: &Rig,
    p: LeftPx,
    m: PointMatch,
    paper: bool,
    method_name: Matched,
) -> Measurement {
    let mut m = m;
    if !paper {
        m.disparity_sigma_px = m.disparity_sigma_px.map(reported_sigma);
    }
    let (mut distance, mut uncertainty, mut point, mut range) = (None, None, None, None);
    if let (Some(d), Some(sigma)) = (m.disparity_px, m.disparity_sigma_px) {
        if let Some(pt) = rig.triangulate(p.x, p.y, d) {
            let z = pt[2];
            let (z, dz) = if paper {
                let (w, fov) = (rig.width as f64, rig.hfov());
                let z = paper_distance_m(rig.baseline_m, w, fov, d + rig.doffs());
                (z, paper_one_pixel_error_m(z, rig.baseline_m, w, fov))
            } else {
                (z, rig.depth_sigma_m(z, sigma))
            };
            distance = Some(z);
            uncertainty = Some(dz);
            range = Some(CameraPoint(pt).range_m());
            point = Some(pt);
        }
    }
    // The checks judge the match before its last refinements, which can still carry a
    // disparity near zero to zero or below, where no distance exists. And a disparity
    // within two standard deviations of zero leaves the distance without an upper
    // bound: its ± would be a number that means nothing (0.000 ± 0.257 px reads as
    // 1.2e10 m ± 1e17 m).
    let unbounded = !paper
        && m.disparity_px
            .zip(m.disparity_sigma_px)
            .is_some_and(|(d, s)| d + rig.doffs() <= limits::FINITE_SIGMAS * s);
    if m.status == Status::Ok && (distance.is_none() || unbounded) {
        m.status = Status::Infinite;
    }
    // An answer that cannot be trusted is not a number: what was found is kept as the
    // candidate, the distance and everything derived from it stay empty.
    let candidate = (m.status != Status::Ok).then_some(m.disparity_px).flatten();
    let note = if m.status != Status::Ok {
        (distance, uncertainty, point, range) = (None, None, None, None);
        m.status.explain().to_string()
    } else {
        String::new()
    };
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
        note,
        candidate_disparity_px: candidate,
        bbox: None,
        curve: m.curve,
        curve_min_disp: m.curve_min_disp,
    }
}

/// The straight-line distance between two measured points (an object's size), with its
/// standard deviation from both disparities' uncertainties (first order). Where the two
/// windows share pixels their disparity errors are correlated (the same noise and the
/// same mismatch enter both); the correlation is taken as the share of pixels in common,
/// `overlap / √(area_a · area_b)`. No size when either end is not `ok`.
pub fn between(a: &Measurement, b: &Measurement, rig: &Rig) -> Option<Between> {
    if a.status != Status::Ok || b.status != Status::Ok {
        return None;
    }
    let (pa, pb) = (a.point_m?, b.point_m?);
    let diff = [pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]];
    let len = (diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]).sqrt();
    let (ja, jb) = (a.point_per_disparity(rig)?, b.point_per_disparity(rig)?);
    let (sa, sb) = (a.disparity_sigma_px?, b.disparity_sigma_px?);
    let sigma = if len > 0.0 {
        let dot = |j: [f64; 3]| (diff[0] * j[0] + diff[1] * j[1] + diff[2] * j[2]) / len;
        // ∂len/∂d_a and ∂len/∂d_b (diff = P_a − P_b).
        let (ga, gb) = (dot(ja) * sa, -dot(jb) * sb);
        let rho = support_overlap(a, b);
        (ga * ga + gb * gb + 2.0 * rho * ga * gb).max(0.0).sqrt()
    } else {
        0.0
    };
    Some(Between {
        between_m: len,
        between_sigma_m: sigma,
    })
}

/// The pixels two measurements' windows (or boxes) have in common, as a share of the
/// geometric mean of their areas: 0 for separate windows, 1 for the same one.
pub fn support_overlap(a: &Measurement, b: &Measurement) -> f64 {
    let rect = |m: &Measurement| -> [f64; 4] {
        match m.bbox {
            Some(r) => [r[0] - 0.5, r[1] - 0.5, r[2] + 0.5, r[3] + 0.5],
            None => {
                let h = m.window as f64 / 2.0;
                [m.x - h, m.y - h, m.x + h, m.y + h]
            }
        }
    };
    let (ra, rb) = (rect(a), rect(b));
    let area = |r: [f64; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    let common = area([
        ra[0].max(rb[0]),
        ra[1].max(rb[1]),
        ra[2].min(rb[2]),
        ra[3].min(rb[3]),
    ]);
    let denom = (area(ra) * area(rb)).sqrt();
    if denom > 0.0 {
        (common / denom).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// The rig must be for pictures of this size: its principal points and focal length
/// are in their pixels.
fn check_rig_size(left: &GrayImage, rig: &Rig) -> Result<()> {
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
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `h` copies of `row`.
    fn rows(row: &[f32], h: usize) -> DisparityMap {
        DisparityMap {
            width: row.len(),
            height: h,
            data: row.repeat(h),
            confidence: vec![1.0; row.len() * h],
        }
    }

    /// A farther surface (30 px) up to column 19, no values across a gap, then a
    /// nearer one (46 px). Left of the nearer surface 16 px of the farther one are
    /// hidden; its first pixel is trusted only with the gap at least that plus the rim.
    #[test]
    fn a_nearer_surface_beside_a_narrow_gap_is_not_trusted() {
        for (gap, hidden) in [(10, true), (14, true), (17, true), (19, false), (24, false)] {
            let start = 20 + gap;
            let mut row = vec![30.0f32; start];
            row[20..].fill(f32::INFINITY);
            row.extend([46.0f32; 20]);
            let map = rows(&row, 3);
            let p = LeftPx::new(start as f64, 1.0);
            assert_eq!(hidden_at(&map, p, 0, 0, 46.0), hidden, "gap {gap}");
            // At the farther surface's own disparity nothing is hidden on the left.
            assert!(!hidden_at(&map, LeftPx::new(10.0, 1.0), 0, 0, 30.0));
        }
    }

    #[test]
    fn depth_edges_are_found_within_the_reach_only() {
        let mut row = vec![30.0f32; 80];
        row[40] = 46.0;
        row[60] = 31.5;
        let map = rows(&row, 1);
        for (x, near) in [
            (31, true),
            (30, false),
            (49, true),
            (50, false),
            (62, false),
        ] {
            let p = LeftPx::new(x as f64, 0.0);
            assert_eq!(depth_edge_near(&map, p, 0, 0, 30.0, 9), near, "x {x}");
        }
        // Outside the map's rows, or a crop's offset moving the point off it.
        assert!(!depth_edge_near(
            &map,
            LeftPx::new(40.0, 1.0),
            0,
            0,
            30.0,
            9
        ));
        assert!(depth_edge_near(&map, LeftPx::new(45.0, 3.0), 5, 3, 30.0, 0));
    }

    #[test]
    fn valid_share_counts_holes_and_the_map_edge() {
        let mut row = vec![20.0f32; 40];
        for v in &mut row[..10] {
            *v = f32::INFINITY;
        }
        let map = rows(&row, 15);
        // A 5×5 square: all valid, then two of its five columns in the hole.
        assert_eq!(valid_share(&map, LeftPx::new(20.0, 7.0), 0, 0, 2), 1.0);
        assert_eq!(valid_share(&map, LeftPx::new(10.0, 7.0), 0, 0, 2), 0.6);
        // Rows beyond the map count as invalid: 3 of 5 rows lie on it.
        assert_eq!(valid_share(&map, LeftPx::new(20.0, 0.0), 0, 0, 2), 0.6);
        // A crop's offset moves the point onto the map.
        assert_eq!(
            valid_share(&map, LeftPx::new(120.0, 107.0), 100, 100, 2),
            1.0
        );
    }

    #[test]
    fn methods_read_as_the_json_contract_says() {
        let names: Vec<String> = [
            Matched::Paper,
            Matched::Window(Cost::Zncc),
            Matched::WindowAndDense(Cost::Zncc),
            Matched::Surface(Cost::Zncc),
            Matched::SurfaceAndDense(Cost::Zncc),
            Matched::WindowAndSurface(Cost::Zncc),
            Matched::Box(Cost::Zncc),
            Matched::DenseFit,
            Matched::DenseSlant,
        ]
        .iter()
        .map(|m| m.to_string())
        .collect();
        assert_eq!(
            names,
            [
                "paper",
                "window/zncc",
                "window/zncc+sgm",
                "surface/zncc",
                "surface/zncc+sgm",
                "window/zncc+surface",
                "box/zncc",
                "sgm+fit",
                "sgm+slant"
            ]
        );
        assert!(Matched::DenseSlant.used_dense() && !Matched::Window(Cost::Sad).used_dense());
    }
}
