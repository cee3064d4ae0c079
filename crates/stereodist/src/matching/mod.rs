//! Finding one left-picture point in the right picture.
//!
//! Two matchers live here. [`match_paper`] is the paper's method to the letter: an
//! N×N patch, mean absolute difference over a centred strip of the same rows,
//! integer disparity (eq. 9). [`match_point`] is the default: a choice of costs,
//! subpixel disparity refined to remove pixel-locking, a vertical search for
//! slightly misaligned pairs, a window chosen per point, and a status that says
//! when the answer cannot be trusted.

use crate::error::{Error, Input, Message, Result};
use crate::image::GrayImage;
use crate::pixel::{LeftPx, RightPx};
use serde::Serialize;

mod costs;
mod paper;
mod slant;
pub(crate) mod support;
use costs::*;
pub use paper::match_paper;
use paper::*;
pub(crate) use slant::{confirm_slanted, fit_slanted, SlantFit};
pub use support::match_box;
mod status;
pub use status::Status;

/// How two windows are compared. All are turned into "lower is better".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Cost {
    /// Sum (mean) of absolute differences: fast, blind to nothing, hurt by exposure differences.
    Sad,
    /// Sum (mean) of squared differences.
    Ssd,
    /// Zero-mean normalised cross-correlation: unaffected by gain and offset between
    /// the two cameras, which real pairs always have.
    Zncc,
    /// Census transform (5×5) compared by Hamming distance: robust to any monotonic
    /// change of brightness.
    Census,
}

impl Cost {
    /// The cost's name on the command line and in `method` strings (`zncc`, …).
    pub fn name(self) -> &'static str {
        match self {
            Cost::Sad => "sad",
            Cost::Ssd => "ssd",
            Cost::Zncc => "zncc",
            Cost::Census => "census",
        }
    }
}

impl std::str::FromStr for Cost {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "sad" => Ok(Cost::Sad),
            "ssd" => Ok(Cost::Ssd),
            "zncc" => Ok(Cost::Zncc),
            "census" => Ok(Cost::Census),
            _ => Err(Error::invalid(
                format!("cost '{s}'"),
                "expected sad, ssd, zncc or census",
            )),
        }
    }
}

/// Settings of the default matcher.
#[derive(Debug, Clone, PartialEq)]
pub struct MatchOptions {
    /// The matching cost.
    pub cost: Cost,
    /// A fixed odd window size; `None` chooses one per point from [`WINDOW_LADDER`].
    pub window: Option<usize>,
    /// Smallest disparity searched, px (negative for converging cameras).
    pub min_disp: i32,
    /// Largest disparity searched, px.
    pub max_disp: i32,
    /// Rows searched above and below, px, for pairs that are not perfectly aligned.
    pub vertical_tolerance: usize,
    /// Refine the subpixel disparity by fitting the intensities (removes pixel-locking).
    pub refine: bool,
}

impl Default for MatchOptions {
    fn default() -> Self {
        MatchOptions {
            cost: Cost::Zncc,
            window: None,
            min_disp: 0,
            max_disp: 256,
            vertical_tolerance: 4,
            refine: true,
        }
    }
}

/// Window sizes tried, smallest first, when the window is chosen per point. Small
/// windows keep to one surface; larger ones are taken only when a small one cannot
/// give a textured, unique, consistent match.
pub const WINDOW_LADDER: [usize; 6] = [9, 13, 17, 23, 31, 41];

/// What a matcher found for one point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointMatch {
    /// Whether the match can be trusted; only [`Status::Ok`] gives a disparity to use.
    pub status: Status,
    /// The matched position in the right picture; `None` when no guess exists (border).
    pub right: Option<RightPx>,
    /// `y_right − y_left`, px.
    pub vertical_offset_px: f64,
    /// `x_left − x_right`, px.
    pub disparity_px: Option<f64>,
    /// One standard deviation of the disparity, px, from this match's own fit.
    pub disparity_sigma_px: Option<f64>,
    /// 0 (worthless) to 1 (certain); see [`match_point`].
    pub confidence: f64,
    /// Side of the square window used, px.
    pub window: usize,
    /// Cost along the search at the chosen row: `curve[i]` belongs to disparity
    /// `curve_min_disp + i`; lower is better.
    pub curve: Vec<f32>,
    /// The disparity of `curve[0]`, px.
    pub curve_min_disp: i32,
    /// The match rests on the surface grown from the point (or on a box), not on a
    /// square window: see [`crate::matching::match_box`] and the surface matching beside it.
    #[serde(skip)]
    pub surface: bool,
}

impl PointMatch {
    pub(crate) fn border(window: usize) -> Self {
        PointMatch {
            status: Status::Border,
            right: None,
            vertical_offset_px: 0.0,
            disparity_px: None,
            disparity_sigma_px: None,
            confidence: 0.0,
            window,
            curve: Vec::new(),
            curve_min_disp: 0,
            surface: false,
        }
    }
}

pub(crate) fn check_pair(left: &GrayImage, right: &GrayImage) -> Result<()> {
    if left.width() != right.width() || left.height() != right.height() {
        return Err(Error::SizeMismatch {
            left_w: left.width(),
            left_h: left.height(),
            right_w: right.width(),
            right_h: right.height(),
        });
    }
    Ok(())
}

fn check_point(left: &GrayImage, p: LeftPx) -> Result<(usize, usize)> {
    p.check_inside(left.width(), left.height())?;
    Ok((p.x.round() as usize, p.y.round() as usize))
}

/// The largest window side, px: far beyond any useful window (the ladder stops at
/// 41), and small enough that no window arithmetic can overflow.
pub const MAX_WINDOW: usize = 501;

/// A window side must be odd and within 3..=[`MAX_WINDOW`] px.
pub(crate) fn check_window(w: usize) -> Result<()> {
    if w % 2 == 0 || !(3..=MAX_WINDOW).contains(&w) {
        return Err(Error::invalid(
            "window",
            format!("must be odd and 3 to {MAX_WINDOW} px, found {w}"),
        ));
    }
    Ok(())
}

pub(crate) fn check_range(min_disp: i32, max_disp: i32, width: usize) -> Result<()> {
    if max_disp < min_disp {
        return Err(Error::input_err(
            Input::MaxDisp,
            Message::new()
                .text("disparity range: ")
                .name(Input::MaxDisp)
                .text(format!(" ({max_disp}) must be ≥ "))
                .name(Input::MinDisp)
                .text(format!(" ({min_disp})")),
        ));
    }
    if max_disp.unsigned_abs() as usize >= width || min_disp.unsigned_abs() as usize >= width {
        let input = if max_disp.unsigned_abs() as usize >= width {
            Input::MaxDisp
        } else {
            Input::MinDisp
        };
        return Err(Error::input_err(
            input,
            Message::new().text(format!(
                "disparity range: |disparity| must be below the picture width ({width} px), found {min_disp}..{max_disp}"
            )),
        ));
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// The default matcher
// ---------------------------------------------------------------------------

/// Thresholds behind the statuses. They are in the units of the pictures (grey levels
/// 0–255) or of the normalised cost, and were set on rendered pairs and checked on the
/// shared real data; they are not tuned per scene.
pub(crate) mod limits {
    /// Effective number of pixels under the support weights, `(Σw)²/Σw²`, below which
    /// a window has too little of the centre's surface to match on.
    pub const MIN_SUPPORT_PX: f64 = 25.0;
    /// Standard deviation of the window's grey levels below which it is `low_texture`.
    pub const MIN_TEXTURE_STD: f64 = 2.0;
    /// A disparity standard deviation above this is too vague to count as a match.
    pub const MAX_SIGMA_PX: f64 = 0.75;
    /// The second minimum must cost at least this much more than the best, relative...
    pub const MIN_UNIQUENESS: f64 = 0.15;
    /// ...and absolutely, in units of the normalised cost (1 − ρ for ZNCC).
    pub const ABS_MARGIN: f64 = 0.004;
    /// Left-right check: how far the back-match may land, px.
    pub const LR_TOLERANCE_PX: i32 = 1;
    /// Floor added in quadrature to the fitted subpixel sigma, px: what the
    /// interpolation model itself cannot resolve.
    pub const SIGMA_FLOOR_PX: f64 = 0.02;
    /// Two window sizes agree when their disparities differ by at most this, px.
    pub const SCALE_AGREEMENT_PX: f64 = 1.0;
    /// A row other than the aligned one must cost at most this share of the aligned row's cost.
    pub const VERTICAL_GAIN: f32 = 0.8;
    /// Grey-level difference at which a pixel's support weight falls to 1/e.
    pub const GAMMA_GREY: f32 = 7.0;
    /// Another minimum of the intensity fit whose residual is at most this share more
    /// than the best's is a rival the sigma must take in.
    pub const RIVAL_EXCESS: f64 = 0.2;
    /// The share of the distance to a rival minimum added to the sigma, in quadrature.
    pub const RIVAL_SHARE: f64 = 0.5;
}

/// The default matcher: finds `p` in the right picture with the cost, window and
/// range of `opts`, refines the disparity to subpixel, checks the match and reports
/// a status.
///
/// The confidence multiplies three factors in 0..1: how well the windows agree after
/// fitting gain and offset (a correlation), how unique the minimum is
/// (`1 − best/second`), and a penalty when the back-match disagrees. It orders answers;
/// the status is the decision.
pub fn match_point(
    left: &GrayImage,
    right: &GrayImage,
    p: LeftPx,
    opts: &MatchOptions,
) -> Result<PointMatch> {
    check_pair(left, right)?;
    let (x, y) = check_point(left, p)?;
    check_range(opts.min_disp, opts.max_disp, left.width())?;
    if let Some(w) = opts.window {
        check_window(w)?;
        let mut m = match_window(left, right, x, y, w / 2, opts);
        if m.found.status == Status::Ok {
            m.widen_for_rival(left, right, x, y);
        }
        return Ok(m.found);
    }
    // A window is taken when its match is ok and the next size up agrees with it
    // (the last size: the one below). A false match that slips through every check
    // at one size seldom lands on the same disparity at another.
    // The sizes are matched in order and only as far as needed: the first confirmed
    // one ends the search.
    let agree =
        |a: &WindowMatch, b: &WindowMatch| match (a.found.disparity_px, b.found.disparity_px) {
            (Some(da), Some(db)) => {
                b.found.status != Status::Border && (da - db).abs() <= limits::SCALE_AGREEMENT_PX
            }
            _ => false,
        };
    let mut results: Vec<WindowMatch> = Vec::with_capacity(WINDOW_LADDER.len());
    let mut i = 0;
    let usable = loop {
        while results.len() < i + 2
            && results.len() < WINDOW_LADDER.len()
            && results
                .last()
                .is_none_or(|m| m.found.status != Status::Border)
        {
            let w = WINDOW_LADDER[results.len()];
            results.push(match_window(left, right, x, y, w / 2, opts));
        }
        let usable = results
            .iter()
            .take_while(|m| m.found.status != Status::Border)
            .count();
        if i >= usable {
            break usable;
        }
        if results[i].found.status == Status::Ok {
            let partner = if i + 1 < usable {
                i + 1
            } else {
                i.wrapping_sub(1)
            };
            if partner < usable && agree(&results[i], &results[partner]) {
                let mut m = results.swap_remove(i);
                m.widen_for_rival(left, right, x, y);
                return Ok(m.found);
            }
        }
        i += 1;
    };
    // Nothing confirmed: the most confident answer, marked as not trustworthy.
    let mut best = results
        .iter()
        .take(usable.max(1))
        .map(|m| &m.found)
        .max_by(|a, b| a.confidence.total_cmp(&b.confidence))
        .cloned()
        .unwrap_or_else(|| PointMatch::border(WINDOW_LADDER[0]));
    if best.status == Status::Ok {
        best.status = Status::Inconsistent;
    }
    // No window could answer for want of something to match: the surface the point
    // lies on may, by its outline and inner features.
    // Not where textured windows disagree with their back-match (an occlusion): only
    // where some window found too little to match on, or a repeated pattern.
    let plain = results[..usable.max(1).min(results.len())]
        .iter()
        .any(|m| m.found.status == Status::LowTexture);
    if best.status == Status::Ambiguous || plain {
        if let Some(m) = crate::matching::support::match_on_surface(left, right, x, y, opts) {
            if m.status == Status::Ok {
                return Ok(m);
            }
        }
    }
    Ok(best)
}

/// One window size's match, with what its sigma may still need: the support weights
/// and the intensity fit it was found with.
struct WindowMatch {
    found: PointMatch,
    weights: Vec<f32>,
    fit: Option<ShiftFit>,
}

impl WindowMatch {
    fn border(window: usize) -> Self {
        WindowMatch {
            found: PointMatch::border(window),
            weights: Vec::new(),
            fit: None,
        }
    }

    /// Widens the sigma of an `ok` window match where the intensity fit has another
    /// minimum nearly as good within a pixel or two: on fine or aliased texture the
    /// residual has ripples a pixel apart, the fit settles in one of them, and its own
    /// sigma, the curvature of that one ripple, knows nothing of the other. The truth
    /// lies in either about as often, so the sigma takes in the distance between them.
    fn widen_for_rival(&mut self, left: &GrayImage, right: &GrayImage, x: usize, y: usize) {
        let m = &mut self.found;
        let (Some(d), Some(sigma), Some(here)) = (m.disparity_px, m.disparity_sigma_px, &self.fit)
        else {
            return;
        };
        let h = m.window / 2;
        let yr = (y as f64 + m.vertical_offset_px) as usize;
        if let Some(spread) = rival_spread(left, right, x, y, yr, h, d, here, &self.weights) {
            m.disparity_sigma_px = Some(sigma.hypot(limits::RIVAL_SHARE * spread));
        }
    }
}

/// The distance from `here` (the intensity fit that gave `d`) to another minimum of
/// the fit started a pixel to either side of `d`, when its residual is at most
/// [`limits::RIVAL_EXCESS`] more than the one at `here`.
#[allow(clippy::too_many_arguments)]
fn rival_spread(
    left: &GrayImage,
    right: &GrayImage,
    x: usize,
    y: usize,
    yr: usize,
    h: usize,
    d: f64,
    here: &ShiftFit,
    weights: &[f32],
) -> Option<f64> {
    let mut spread: Option<f64> = None;
    // One smoothed view for both starts, a pixel either side of `d`.
    let view = FitView::new(left, right, x, y, yr, h, d, 1.0 + FIT_MOVE_PX);
    for step in [-1.0, 1.0] {
        let Some(f) = view.as_ref().and_then(|v| v.fit(x, h, d + step, weights)) else {
            continue;
        };
        let apart = (f.disparity - here.disparity).abs();
        let excess = (f.sse - here.sse) / here.sse.max(1e-9);
        if apart > 0.25 && (f.disparity - d).abs() < 2.0 && excess < limits::RIVAL_EXCESS {
            spread = Some(spread.map_or(apart, |s| s.max(apart)));
        }
    }
    spread
}

/// A subpixel disparity at `p` near a disparity `d0` found by other means (the dense
/// matcher), with its standard deviation and the window used: the intensity fit of the
/// default matcher started at `d0`, with the smallest window of the ladder that has
/// enough texture under its support weights. `None` when no window fits or the fit
/// wanders more than a pixel from `d0`.
pub(crate) fn refine_at(
    left: &GrayImage,
    right: &GrayImage,
    p: LeftPx,
    d0: f64,
) -> Option<(f64, f64, usize, f64)> {
    let (x, y) = check_point(left, p).ok()?;
    let (w, h, weights) = textured_windows(left, x, y).next()?;
    let fit = fit_shift(left, right, x, y, y, h, d0, &weights)?;
    if (fit.disparity - d0).abs() > 1.0 {
        return None;
    }
    let spread =
        rival_spread(left, right, x, y, y, h, fit.disparity, &fit, &weights).unwrap_or(0.0);
    Some((
        fit.disparity,
        fit.sigma
            .hypot(limits::SIGMA_FLOOR_PX)
            .hypot(limits::RIVAL_SHARE * spread),
        w,
        fit.correlation,
    ))
}

/// The window size at which a disparity `d` found by other means (the dense matcher)
/// is confirmed both ways at `p`: the first of the ladder, among those with enough
/// texture, where `d` is a local minimum of the forward cost curve and the right
/// window at `x − d` matches back to `p`. Where the window's best failed its
/// back-match at the size the ladder settled on (or the sizes disagreed), the same
/// best can still pass at one size; in an occlusion the right window at `x − d` shows
/// the nearer object, which matches back to where that object is in the left picture,
/// not to `p`.
pub(crate) fn confirms_both_ways(
    left: &GrayImage,
    right: &GrayImage,
    p: LeftPx,
    d: f64,
    opts: &MatchOptions,
) -> Option<usize> {
    let (x, y) = check_point(left, p).ok()?;
    let d_int = d.round() as i32;
    let (xi, width) = (x as i32, left.width() as i32);
    for (w, h, weights) in textured_windows(left, x, y) {
        let (d_lo, d_hi) = forward_range(xi, h as i32, width, opts.min_disp, opts.max_disp)?;
        if d_int <= d_lo || d_int >= d_hi {
            return None;
        }
        let probe = Probe::new(left, right, x, y, h, opts.cost, weights);
        if probe.row(0, d_int - 1, d_int + 1).best != 1 {
            continue;
        }
        let back = BackMatch {
            xr: xi - d_int,
            yr: y,
            y,
            h,
            d_lo,
        };
        if back.agrees(left, right, d_int, opts) {
            return Some(w);
        }
    }
    None
}

/// The windows of [`WINDOW_LADDER`] at (`x`, `y`) whose support weights leave enough
/// texture to match, smallest first, as (side, half-side, weights). The ladder ends
/// at the first window that does not fit inside the picture, since every larger one
/// would not fit either.
fn textured_windows(
    left: &GrayImage,
    x: usize,
    y: usize,
) -> impl Iterator<Item = (usize, usize, Vec<f32>)> + '_ {
    WINDOW_LADDER
        .iter()
        .map(|&w| (w, w / 2))
        .take_while(move |&(_, h)| {
            x >= h && y >= h && x + h < left.width() && y + h < left.height()
        })
        .filter_map(move |(w, h)| {
            let weights = support_weights(left, x, y, h);
            if window_std(left, x, y, h, &weights) < limits::MIN_TEXTURE_STD {
                None
            } else {
                Some((w, h, weights))
            }
        })
}

/// Integer search over the range at one row offset: costs in order of increasing
/// disparity (`curve[i]` is disparity `d_lo + i`).
struct RowSearch {
    dy: i32,
    d_lo: i32,
    curve: Vec<f32>,
    best: usize,
}

/// One point at one window size: what every search around it shares.
struct Probe<'a> {
    left: &'a GrayImage,
    right: &'a GrayImage,
    x: usize,
    y: usize,
    h: usize,
    cost: Cost,
    weights: Vec<f32>,
    /// The left window made ready for ZNCC, shared by every row searched.
    zncc: Option<ZnccWindow>,
}

impl<'a> Probe<'a> {
    /// The window of half-side `h` at (`x`, `y`) with its support `weights`, made
    /// ready for `cost`.
    fn new(
        left: &'a GrayImage,
        right: &'a GrayImage,
        x: usize,
        y: usize,
        h: usize,
        cost: Cost,
        weights: Vec<f32>,
    ) -> Self {
        let zncc = (cost == Cost::Zncc).then(|| ZnccWindow::new(left, x, y, h, Some(&weights)));
        Probe {
            left,
            right,
            x,
            y,
            h,
            cost,
            weights,
            zncc,
        }
    }

    /// Costs for disparities `d_lo..=d_hi` with the right window `dy` rows lower.
    fn row(&self, dy: i32, d_lo: i32, d_hi: i32) -> RowSearch {
        // Candidate right centres x − d, i.e. from x − d_hi upward.
        let n = (d_hi - d_lo + 1) as usize;
        let xb0 = (self.x as i32 - d_hi) as usize;
        let yb = (self.y as i32 + dy) as usize;
        let mut costs = Vec::new();
        if let Some(win) = &self.zncc {
            costs.resize(n, 0.0);
            zncc_strip(win, self.right, yb, xb0, n, &mut costs);
        } else {
            strip_costs(
                self.cost,
                self.left,
                self.x,
                self.y,
                self.right,
                yb,
                xb0,
                n,
                self.h,
                Some(&self.weights),
                &mut costs,
            );
        }
        costs.reverse();
        let best = argmin(&costs);
        RowSearch {
            dy,
            d_lo,
            curve: costs,
            best,
        }
    }

    /// Searches the other rows within the tolerance. A row other than the aligned one
    /// must beat it clearly: on an aligned pair, noise alone makes some neighbouring
    /// row win now and then, and each extra row is another chance of a false match.
    /// When the aligned row already matches well, only the neighbourhood of its
    /// minimum is searched at the other rows; otherwise every row is searched in full.
    fn vertical(&self, dys: &[i32], d_lo: i32, d_hi: i32, aligned: RowSearch) -> RowSearch {
        let c0 = aligned.curve[aligned.best];
        let needed = c0 * limits::VERTICAL_GAIN;
        // "Matches well": a cost a correct match on a textured window stays below.
        let good = c0
            < match self.cost {
                Cost::Zncc => 0.1,
                Cost::Census => 2.0,
                Cost::Sad => 4.0,
                Cost::Ssd => 25.0,
            };
        let mut best = aligned;
        let mut best_cost = needed;
        if !good {
            for &dy in dys.iter().filter(|&&dy| dy != 0) {
                let rs = self.row(dy, d_lo, d_hi);
                if rs.curve[rs.best] < best_cost {
                    best_cost = rs.curve[rs.best];
                    best = rs;
                }
            }
            return best;
        }
        let d0 = best.d_lo + best.best as i32;
        let (lo, hi) = ((d0 - 3).max(d_lo), (d0 + 3).min(d_hi));
        let mut best_dy = 0;
        let others: Vec<i32> = dys.iter().copied().filter(|&dy| dy != 0).collect();
        let lowest: Vec<f32> = match &self.zncc {
            Some(win) if hi - lo < 8 => {
                let ybs: Vec<usize> = others
                    .iter()
                    .map(|&dy| (self.y as i32 + dy) as usize)
                    .collect();
                let xb0 = (self.x as i32 - hi) as usize;
                zncc_short_rows(win, self.right, &ybs, xb0, (hi - lo + 1) as usize)
            }
            _ => others
                .iter()
                .map(|&dy| {
                    let rs = self.row(dy, lo, hi);
                    rs.curve[rs.best]
                })
                .collect(),
        };
        for (&dy, &c) in others.iter().zip(&lowest) {
            if c < best_cost {
                best_cost = c;
                best_dy = dy;
            }
        }
        if best_dy != 0 {
            best = self.row(best_dy, d_lo, d_hi);
        }
        best
    }
}

pub(crate) fn argmin(v: &[f32]) -> usize {
    let mut best = 0;
    for (i, &c) in v.iter().enumerate() {
        if c < v[best] {
            best = i;
        }
    }
    best
}

/// The disparities `d` in `min_disp..=max_disp` whose right window, centred at
/// `x − d`, fits in a picture `width` px wide with half-window `h`:
/// `h ≤ x − d ≤ width − 1 − h`. `None` when none does.
pub(crate) fn forward_range(
    x: i32,
    h: i32,
    width: i32,
    min_disp: i32,
    max_disp: i32,
) -> Option<(i32, i32)> {
    let lo = min_disp.max(x + h + 1 - width);
    let hi = max_disp.min(x - h);
    (lo <= hi).then_some((lo, hi))
}

/// The disparities of the back-match from the right window centred at `xr`: the left
/// window centred at `xr + d` must fit, `h ≤ xr + d ≤ width − 1 − h`, and the right
/// one too (`h ≤ xr ≤ width − 1 − h`). `None` when no disparity is left.
fn back_range(xr: i32, h: i32, width: i32, min_disp: i32, max_disp: i32) -> Option<(i32, i32)> {
    if xr < h || xr > width - 1 - h {
        return None;
    }
    let lo = min_disp.max(h - xr);
    let hi = max_disp.min(width - 1 - h - xr);
    (lo <= hi).then_some((lo, hi))
}

fn match_window(
    left: &GrayImage,
    right: &GrayImage,
    x: usize,
    y: usize,
    h: usize,
    opts: &MatchOptions,
) -> WindowMatch {
    let width = left.width() as i32;
    let height = left.height() as i32;
    let (xi, yi, hi) = (x as i32, y as i32, h as i32);
    let w = 2 * h + 1;
    if xi < hi || xi + hi >= width || yi < hi || yi + hi >= height {
        return WindowMatch::border(w);
    }
    let Some((d_lo, d_hi)) =
        forward_range(xi, hi, width, opts.min_disp, opts.max_disp).filter(|(lo, hi)| hi - lo >= 2)
    else {
        return WindowMatch::border(w);
    };
    // Rows beyond the picture's height are never searched, so this bound loses nothing.
    let vt = opts.vertical_tolerance.min(height as usize) as i32;
    let dys: Vec<i32> = (-vt..=vt)
        .filter(|&dy| yi + dy - hi >= 0 && yi + dy + hi < height)
        .collect();

    let probe = Probe::new(
        left,
        right,
        x,
        y,
        h,
        opts.cost,
        support_weights(left, x, y, h),
    );
    let texture_std = window_std(left, x, y, h, &probe.weights);
    let mut rs = probe.row(0, d_lo, d_hi);
    if vt > 0 {
        rs = probe.vertical(&dys, d_lo, d_hi, rs);
    }
    let n = rs.curve.len();
    let best = rs.best;
    let d_int = rs.d_lo + best as i32;
    let c1 = rs.curve[best] as f64;
    let unique = uniqueness(&rs.curve, best);
    let c2 = second_minimum(&rs.curve, best).map_or(f64::INFINITY, |(_, c)| c);
    let c1_vertex = vertex_value(&rs.curve, best);

    // Subpixel: the fit that suits the cost, then (optionally) an intensity fit.
    let frac = subpixel_offset(&rs.curve, best, opts.cost);
    let yr = (yi + rs.dy) as usize;
    let coarse = d_int as f64 + frac;
    let fit = fit_shift(left, right, x, y, yr, h, coarse, &probe.weights);
    let (disparity, sigma, quality) = ShiftFit::refine(fit.as_ref(), coarse, c1, opts.refine);
    // Back-match from the right window into the left picture, with the right
    // window's own support weights.
    let back = BackMatch {
        xr: xi - d_int,
        yr,
        y,
        h,
        d_lo,
    };
    let consistent = back.agrees(left, right, d_int, opts);

    let status = window_status(
        texture_std,
        effective_support(&probe.weights),
        best == 0 || best + 1 == n,
        unique < limits::MIN_UNIQUENESS || c2 - c1_vertex < limits::ABS_MARGIN,
        consistent,
        sigma,
        disparity,
    );
    let confidence =
        (quality.clamp(0.0, 1.0) * unique.min(1.0).sqrt() * if consistent { 1.0 } else { 0.25 })
            .clamp(0.0, 1.0);
    let found = PointMatch {
        status,
        right: Some(RightPx::new(x as f64 - disparity, yr as f64)),
        vertical_offset_px: rs.dy as f64,
        disparity_px: Some(disparity),
        disparity_sigma_px: Some(sigma),
        confidence,
        window: w,
        curve: rs.curve,
        curve_min_disp: rs.d_lo,
        surface: false,
    };
    WindowMatch {
        found,
        weights: probe.weights,
        fit,
    }
}

/// A window match's status, the first that applies: too little texture or support,
/// the best match at the edge of the range, a rival nearly as good, no agreement back
/// or a vague fit, a disparity at or below zero.
fn window_status(
    texture_std: f64,
    support: f64,
    at_edge: bool,
    ambiguous: bool,
    consistent: bool,
    sigma: f64,
    disparity: f64,
) -> Status {
    if texture_std < limits::MIN_TEXTURE_STD || support < limits::MIN_SUPPORT_PX {
        Status::LowTexture
    } else if at_edge {
        Status::OutOfRange
    } else if ambiguous {
        Status::Ambiguous
    } else if !consistent || sigma > limits::MAX_SIGMA_PX {
        // A vague fit on a textured window: the two windows do not show the same thing.
        Status::Inconsistent
    } else if disparity <= 0.0 {
        Status::Infinite
    } else {
        Status::Ok
    }
}

/// The subpixel offset of the curve's minimum at `best`: the fit that suits the cost
/// (0 at the ends of the curve).
fn subpixel_offset(curve: &[f32], best: usize, cost: Cost) -> f64 {
    if best > 0 && best + 1 < curve.len() {
        let (cm, c0, cp) = (
            curve[best - 1] as f64,
            curve[best] as f64,
            curve[best + 1] as f64,
        );
        match cost {
            Cost::Ssd | Cost::Zncc => parabola(cm, c0, cp),
            Cost::Sad | Cost::Census => equiangular(cm, c0, cp),
        }
    } else {
        0.0
    }
}

/// The back-match of a match: from the right window at (`xr`, `yr`) into the left
/// picture's row `y`, searching disparities from `d_lo`.
struct BackMatch {
    xr: i32,
    yr: usize,
    y: usize,
    h: usize,
    d_lo: i32,
}

impl BackMatch {
    /// Whether the right window, with its own support weights, finds its way back to
    /// within the left-right tolerance of `d_int`.
    fn agrees(&self, left: &GrayImage, right: &GrayImage, d_int: i32, opts: &MatchOptions) -> bool {
        let (xr, h) = (self.xr, self.h);
        let width = left.width() as i32;
        let Some((back_lo, back_hi)) = back_range(xr, h as i32, width, self.d_lo, opts.max_disp)
        else {
            return false;
        };
        let mut back = Vec::new();
        let nb = (back_hi - back_lo + 1) as usize;
        let wr = support_weights(right, xr as usize, self.yr, h);
        strip_costs(
            opts.cost,
            right,
            xr as usize,
            self.yr,
            left,
            self.y,
            (xr + back_lo) as usize,
            nb,
            h,
            Some(&wr),
            &mut back,
        );
        let d_back = back_lo + argmin(&back) as i32;
        (d_back - d_int).abs() <= limits::LR_TOLERANCE_PX
    }
}

/// `K` sums over `n` terms, each in four interleaved partial sums: one running sum
/// waits on its own last addition at every term, four keep the adder busy.
#[inline(always)]
pub(crate) fn lane_sums<const K: usize>(n: usize, term: impl Fn(usize) -> [f64; K]) -> [f64; K] {
    let mut acc = [[0.0f64; 4]; K];
    let whole = n - n % 4;
    for i in (0..whole).step_by(4) {
        for (l, t) in (i..i + 4).map(&term).enumerate() {
            for q in 0..K {
                acc[q][l] += t[q];
            }
        }
    }
    let mut out = [0.0f64; K];
    for t in (whole..n).map(&term) {
        for q in 0..K {
            out[q] += t[q];
        }
    }
    for q in 0..K {
        out[q] += (acc[q][0] + acc[q][1]) + (acc[q][2] + acc[q][3]);
    }
    out
}

/// The number of pixels the support weights amount to: (Σk)² / Σk².
fn effective_support(weights: &[f32]) -> f64 {
    let [s1, s2] = lane_sums(weights.len(), |i| {
        let k = weights[i] as f64;
        [k, k * k]
    });
    s1 * s1 / s2.max(1e-30)
}

/// Standard deviation of the window's grey levels under the support weights: the
/// contrast the match actually rests on. A window across an outline has plenty of
/// contrast, but with the weights on the centre's side of it there may be none left.
fn window_std(img: &GrayImage, x: usize, y: usize, h: usize, weights: &[f32]) -> f64 {
    let w = 2 * h + 1;
    let (mut s, mut s2, mut total) = (0.0f64, 0.0f64, 0.0f64);
    for r in 0..w {
        let row = &img.row(y + r - h)[x - h..=x + h];
        let ks = &weights[r * w..(r + 1) * w];
        let [a, b, c] = lane_sums(w, |i| {
            let (k, v) = (ks[i] as f64, row[i] as f64);
            [k * v, k * v * v, k]
        });
        s += a;
        s2 += b;
        total += c;
    }
    ((s2 - s * s / total) / total).max(0.0).sqrt()
}

/// Vertex of the parabola through three costs, as an offset from the middle one.
pub(crate) fn parabola(cm: f64, c0: f64, cp: f64) -> f64 {
    let den = cm - 2.0 * c0 + cp;
    if den > 0.0 {
        (0.5 * (cm - cp) / den).clamp(-0.5, 0.5)
    } else {
        0.0
    }
}

/// Equiangular (V-shaped) fit, which suits costs that grow linearly (SAD, census).
fn equiangular(cm: f64, c0: f64, cp: f64) -> f64 {
    let den = if cm < cp { cp - c0 } else { cm - c0 };
    if den > 0.0 {
        (0.5 * (cm - cp) / den).clamp(-0.5, 0.5)
    } else {
        0.0
    }
}

struct ShiftFit {
    disparity: f64,
    sigma: f64,
    correlation: f64,
    /// Weighted sum of squared residuals.
    sse: f64,
}

impl ShiftFit {
    /// The disparity, its σ and the match quality from the intensity fit, when there is
    /// one (its disparity taken only with `refine` and within 1 px of the cost curve's
    /// `coarse` one); else the curve's, with σ 0.5 px and the quality of its minimum
    /// cost `c1`.
    fn refine(fit: Option<&ShiftFit>, coarse: f64, c1: f64, refine: bool) -> (f64, f64, f64) {
        let Some(fit) = fit else {
            return (coarse, 0.5, (1.0 - c1).clamp(0.0, 1.0));
        };
        let disparity = if refine && (fit.disparity - coarse).abs() <= 1.0 {
            fit.disparity
        } else {
            coarse
        };
        (
            disparity,
            fit.sigma.hypot(limits::SIGMA_FLOOR_PX),
            fit.correlation,
        )
    }
}

/// Keys' cubic convolution (a = −0.5) at fractional `x` of a row: value and derivative.
/// [`fit_shift`] applies the same taps to whole rows at once; this checks them.
#[cfg(test)]
fn cubic(row: &[f32], x: f64) -> (f64, f64) {
    let i = x.floor() as isize;
    let (cv, cd) = cubic_taps(x - i as f64);
    let n = row.len() as isize;
    let (mut v, mut dv) = (0.0, 0.0);
    for k in 0..4 {
        let p = row[(i + k as isize - 1).clamp(0, n - 1) as usize] as f64;
        v += cv[k] * p;
        dv += cd[k] * p;
    }
    (v, dv)
}

/// The weights of Keys' cubic on the samples at `i − 1 ..= i + 2` for a point the
/// fraction `t` past sample `i`: for the value, and for the derivative.
#[inline]
pub(crate) fn cubic_taps(t: f64) -> ([f64; 4], [f64; 4]) {
    let (t2, t3) = (t * t, t * t * t);
    (
        [
            -0.5 * t3 + t2 - 0.5 * t,
            1.5 * t3 - 2.5 * t2 + 1.0,
            -1.5 * t3 + 2.0 * t2 + 0.5 * t,
            0.5 * t3 - 0.5 * t2,
        ],
        [
            -1.5 * t2 + 2.0 * t - 0.5,
            4.5 * t2 - 5.0 * t,
            -4.5 * t2 + 4.0 * t + 0.5,
            1.5 * t2 - t,
        ],
    )
}

/// The weights' sum and the window's weighted sum of squared deviations of `block`
/// (its grey levels, row by row; floored at 1e-9), which do not change between
/// [`fit_shift`]'s iterations.
fn left_moments(block: &[f32], weights: &[f32]) -> (f64, f64) {
    let [total, sl, sl2] = lane_sums(block.len().min(weights.len()), |i| {
        let (k, l) = (weights[i] as f64, block[i] as f64);
        [k, k * l, k * l * l]
    });
    (total, (sl2 - sl * sl / total).max(1e-9))
}

/// The sums behind one Gauss–Newton step of [`fit_shift`]: the normal equations of the
/// model `g·R + o` in `(d, g, o)` and the weighted sum of squared residuals.
#[derive(Default)]
struct ShiftSums {
    jtr: [f64; 3],
    /// `jtj[0][0]`, `jtj[0][1]`, `jtj[0][2]`, `jtj[1][1]`, `jtj[1][2]`; `jtj[2][2]` is
    /// the weights' sum, the same at every step.
    jtj: [f64; 5],
    sse: f64,
}

impl ShiftSums {
    /// One window sample: weight `k`, left grey level `l`, the interpolated right
    /// value `rv` and slope `rd`.
    #[inline(always)]
    fn add(&mut self, k: f64, l: f64, rv: f64, rd: f64, g: f64, o: f64) {
        let res = l - (g * rv + o);
        // ∂(g·R(x − d) + o)/∂(d, g, o)
        let j0 = -g * rd;
        let (kj0, krv) = (k * j0, k * rv);
        self.jtr[0] += kj0 * res;
        self.jtr[1] += krv * res;
        self.jtr[2] += k * res;
        self.jtj[0] += kj0 * j0;
        self.jtj[1] += kj0 * rv;
        self.jtj[2] += kj0;
        self.jtj[3] += krv * rv;
        self.jtj[4] += krv;
        self.sse += k * res * res;
    }
}

/// One window row of [`fit_shift`]: its weights and left grey levels, and the right
/// row from one sample before the first tap (`right[u..u + 4]` are the cubic's four
/// samples for window column `u`). The grey levels are relative to the left window's
/// mean ([`FitView`]), so that the sums keep their precision in `f32`.
struct ShiftRow<'a> {
    ks: &'a [f32],
    left: &'a [f32],
    right: &'a [f32],
}

/// Adds every row's samples to the sums, the right picture interpolated with the
/// cubic taps `cv` (value) and `cd` (slope) shared by the whole window.
fn shift_sums(rows: &[ShiftRow], cv: [f64; 4], cd: [f64; 4], g: f64, o: f64) -> ShiftSums {
    #[cfg(target_arch = "x86_64")]
    if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has the features the function is compiled for.
        return unsafe { shift_sums_avx2(rows, cv, cd, g, o) };
    }
    let mut s = ShiftSums::default();
    for row in rows {
        shift_row_tail(row, 0, cv, cd, g, o, &mut s);
    }
    s
}

/// The samples of `row` from column `from` on, one at a time.
#[inline(always)]
fn shift_row_tail(
    row: &ShiftRow,
    from: usize,
    cv: [f64; 4],
    cd: [f64; 4],
    g: f64,
    o: f64,
    s: &mut ShiftSums,
) {
    for u in from..row.ks.len() {
        let p = &row.right[u..u + 4];
        let (p0, p1, p2, p3) = (p[0] as f64, p[1] as f64, p[2] as f64, p[3] as f64);
        let rv = cv[0] * p0 + cv[1] * p1 + cv[2] * p2 + cv[3] * p3;
        let rd = cd[0] * p0 + cd[1] * p1 + cd[2] * p2 + cd[3] * p3;
        s.add(row.ks[u] as f64, row.left[u] as f64, rv, rd, g, o);
    }
}

/// [`shift_sums`] eight columns at a time in AVX registers: scalar, the eleven sums
/// wait on each other's additions and the interpolation is done twice over. In `f32`,
/// twice the samples per instruction of `f64`: each lane sums an eighth of the window
/// (120 samples at 31 px) of grey levels centred on the left window's mean, and on the
/// 4,800 seeded truth points of the real cases no status changed and no `ok`
/// disparity moved by more than 10⁻³ px, against a step threshold of 2·10⁻³ px. A
/// row's last columns are read under a mask rather than one at a time: every term
/// carries the weight, which the mask makes zero.
///
/// # Safety
/// The CPU has AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn shift_sums_avx2(
    rows: &[ShiftRow],
    cv: [f64; 4],
    cd: [f64; 4],
    g: f64,
    o: f64,
) -> ShiftSums {
    use std::arch::x86_64::*;
    let cvv = cv.map(|c| _mm256_set1_ps(c as f32));
    let cdv = cd.map(|c| _mm256_set1_ps(c as f32));
    let (gv, ov, ngv) = (
        _mm256_set1_ps(g as f32),
        _mm256_set1_ps(o as f32),
        _mm256_set1_ps(-g as f32),
    );
    let mut acc = [_mm256_setzero_ps(); 9];
    let lanes = _mm256_set_epi32(7, 6, 5, 4, 3, 2, 1, 0);
    for row in rows {
        let n = row.ks.len();
        assert!(row.left.len() >= n && row.right.len() >= n + 3);
        let (kp, lp, rp) = (row.ks.as_ptr(), row.left.as_ptr(), row.right.as_ptr());
        let mut u = 0;
        while u < n {
            // Lanes `u + j < n` are read; the others are zero and read nothing.
            let mask = _mm256_cmpgt_epi32(_mm256_set1_epi32((n - u) as i32), lanes);
            let k = _mm256_maskload_ps(kp.add(u), mask);
            let l = _mm256_maskload_ps(lp.add(u), mask);
            let p: [__m256; 4] = std::array::from_fn(|t| _mm256_maskload_ps(rp.add(u + t), mask));
            let mut rv = _mm256_mul_ps(cvv[0], p[0]);
            let mut rd = _mm256_mul_ps(cdv[0], p[0]);
            for t in 1..4 {
                rv = _mm256_fmadd_ps(cvv[t], p[t], rv);
                rd = _mm256_fmadd_ps(cdv[t], p[t], rd);
            }
            let res = _mm256_sub_ps(l, _mm256_fmadd_ps(gv, rv, ov));
            let j0 = _mm256_mul_ps(ngv, rd);
            let (kj0, krv) = (_mm256_mul_ps(k, j0), _mm256_mul_ps(k, rv));
            acc[0] = _mm256_fmadd_ps(kj0, res, acc[0]);
            acc[1] = _mm256_fmadd_ps(krv, res, acc[1]);
            acc[2] = _mm256_fmadd_ps(k, res, acc[2]);
            acc[3] = _mm256_fmadd_ps(kj0, j0, acc[3]);
            acc[4] = _mm256_fmadd_ps(kj0, rv, acc[4]);
            acc[5] = _mm256_add_ps(acc[5], kj0);
            acc[6] = _mm256_fmadd_ps(krv, rv, acc[6]);
            acc[7] = _mm256_add_ps(acc[7], krv);
            acc[8] = _mm256_fmadd_ps(_mm256_mul_ps(k, res), res, acc[8]);
            u += 8;
        }
    }
    let mut t = [0.0f64; 9];
    for (q, v) in acc.iter().enumerate() {
        let mut lanes = [0.0f32; 8];
        _mm256_storeu_ps(lanes.as_mut_ptr(), *v);
        t[q] = lanes.iter().map(|&x| x as f64).sum();
    }
    ShiftSums {
        jtr: [t[0], t[1], t[2]],
        jtj: std::array::from_fn(|q| t[3 + q]),
        sse: t[8],
    }
}

/// Fits `left(x + u, y + v) ≈ g · right(x + u − d, yr + v) + o` over the window by
/// weighted Gauss–Newton in `(d, g, o)`, with the right picture interpolated by cubic
/// convolution. Fitting the intensities instead of a parabola through three costs
/// removes the bias towards integer disparities (pixel-locking). The disparity's
/// standard deviation follows from the residual and the normal equations.
///
/// The window's pictures are not smoothed as the surface fit's are
/// ([`support::smoothed_block`]): on real pairs that lost fine texture (Motorcycle: 1.3 points
/// fewer `ok`, median error 0.22 → 0.25 px) and, without a gate for uniform windows
/// that none found general, let a toed-in cross board at 60 m match a pixel off.
#[allow(clippy::too_many_arguments)]
fn fit_shift(
    left: &GrayImage,
    right: &GrayImage,
    x: usize,
    y: usize,
    yr: usize,
    h: usize,
    d0: f64,
    weights: &[f32],
) -> Option<ShiftFit> {
    FitView::new(left, right, x, y, yr, h, d0, FIT_MOVE_PX)?.fit(x, h, d0, weights)
}

/// The `bw`×`bh` px of `img` from column `x0`, rows centred on `yc` (all inside),
/// less `level`.
fn block(img: &GrayImage, x0: usize, yc: usize, bw: usize, bh: usize, level: f32) -> Vec<f32> {
    let y0 = yc - bh / 2;
    let mut out = Vec::with_capacity(bw * bh);
    for y in y0..y0 + bh {
        out.extend(img.row(y)[x0..x0 + bw].iter().map(|&v| v - level));
    }
    out
}

/// How far [`fit_shift`] may move from where it starts, px: a fit that moves farther
/// is no refinement.
const FIT_MOVE_PX: f64 = 2.5;

/// What [`fit_shift`] looks at, copied out of the pictures: the window on the left,
/// and on the right the window's rows over the columns the cubic reaches for
/// disparities within `span` of a centre, both less the left window's mean (the
/// model's offset takes the difference up, and small levels keep the `f32` sums
/// exact enough). Made once for fits from several starts.
struct FitView {
    left: Vec<f32>,
    right: Vec<f32>,
    /// First column of `right` in the picture, and its width.
    rx0: usize,
    rw: usize,
}

impl FitView {
    #[allow(clippy::too_many_arguments)]
    fn new(
        left: &GrayImage,
        right: &GrayImage,
        x: usize,
        y: usize,
        yr: usize,
        h: usize,
        d: f64,
        span: f64,
    ) -> Option<FitView> {
        let (hi, w, width) = (h as f64, 2 * h + 1, right.width() as f64);
        if x < h || y < h || x + h >= left.width() || y + h >= left.height() {
            return None;
        }
        if yr < h || yr + h >= right.height() {
            return None;
        }
        let xs0 = x as f64 - d;
        if xs0 - hi - span < 1.0 || xs0 + hi + span > width - 3.0 {
            return None;
        }
        let rx0 = (xs0 - hi - span).floor() as usize - 1;
        let rw = (xs0 + hi + span).floor() as usize + 3 - rx0;
        let lblock = block(left, x - h, y, w, w, 0.0);
        let [sum] = lane_sums(lblock.len(), |i| [lblock[i] as f64]);
        let level = (sum / lblock.len() as f64) as f32;
        Some(FitView {
            left: lblock.iter().map(|&v| v - level).collect(),
            right: block(right, rx0, yr, rw, w, level),
            rx0,
            rw,
        })
    }

    /// Fits `left(x + u, y + v) ≈ g · right(x + u − d, yr + v) + o` from `d0`, as
    /// [`fit_shift`] describes.
    #[allow(clippy::needless_range_loop)]
    fn fit(&self, x: usize, h: usize, d0: f64, weights: &[f32]) -> Option<ShiftFit> {
        const P: usize = 3; // d, g, o
        let hi = h as f64;
        let w = 2 * h + 1;
        let (lblock, rblock, rx0, rw) = (&self.left, &self.right, self.rx0, self.rw);
        let mut theta = [d0, 1.0, 0.0];
        let xs0 = x as f64 - d0;
        const MOVE: f64 = FIT_MOVE_PX;
        let (total, sst) = left_moments(lblock, weights);
        let mut last = None;
        for it in 0..6 {
            let [d, g, o] = theta;
            let xs = x as f64 - d;
            if (xs - xs0).abs() > MOVE {
                return None;
            }
            let start = xs - hi;
            let i0 = start.floor();
            let t = start - i0;
            let i0 = i0 as usize;
            // Every sample of the window lies the same fraction `t` past a whole pixel, so
            // the four taps of the cubic (for the value and for the derivative) are shared;
            // the test above keeps every tap inside the smoothed block.
            let (cv, cd) = cubic_taps(t);
            if i0 < rx0 + 1 || i0 + w + 2 > rx0 + rw {
                return None;
            }
            let (c0, c1) = (i0 - 1 - rx0, i0 + w + 2 - rx0);
            let rows: Vec<ShiftRow> = (0..w)
                .map(|v| ShiftRow {
                    ks: &weights[v * w..(v + 1) * w],
                    left: &lblock[v * w..(v + 1) * w],
                    right: &rblock[v * rw + c0..v * rw + c1],
                })
                .collect();
            let sums = shift_sums(&rows, cv, cd, g, o);
            let (jtr, sse, q) = (sums.jtr, sums.sse, sums.jtj);
            let mut jtj = [[q[0], q[1], q[2]], [0.0, q[3], q[4]], [0.0, 0.0, total]];
            for a in 0..P {
                for b in 0..a {
                    jtj[a][b] = jtj[b][a];
                }
            }
            let step = solve(jtj, jtr)?;
            let mut e0 = [0.0; P];
            e0[0] = 1.0;
            let inv00 = solve(jtj, e0)?[0];
            let dof = (total - P as f64).max(1.0);
            last = Some(ShiftFit {
                disparity: d,
                sigma: (sse / dof * inv00).max(0.0).sqrt(),
                correlation: (1.0 - sse / sst).max(0.0).sqrt(),
                sse,
            });
            for (t, s) in theta.iter_mut().zip(step) {
                *t += s;
            }
            if !theta.iter().all(|t| t.is_finite()) || theta[1] <= 0.0 {
                return None;
            }
            // Not before the gain and offset have been fitted once: the residual (and the
            // sigma from it) are those of the fitted model, even when `d0` was already right.
            if it >= 1 && step[0].abs() < 2e-3 {
                break;
            }
        }
        let mut fit = last?;
        fit.disparity = theta[0];
        Some(fit)
    }
}

/// Solves a small symmetric positive system by Gaussian elimination with partial pivoting.
#[allow(clippy::needless_range_loop)]
pub(crate) fn solve<const N: usize>(mut m: [[f64; N]; N], mut r: [f64; N]) -> Option<[f64; N]> {
    let scale = (0..N)
        .map(|i| m[i][i].abs())
        .fold(0.0, f64::max)
        .max(1e-300);
    for col in 0..N {
        let pivot = (col..N).max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs()))?;
        if m[pivot][col].abs() < 1e-12 * scale {
            return None;
        }
        m.swap(col, pivot);
        r.swap(col, pivot);
        for row in col + 1..N {
            let f = m[row][col] / m[col][col];
            for k in col..N {
                m[row][k] -= f * m[col][k];
            }
            r[row] -= f * r[col];
        }
    }
    let mut x = [0.0; N];
    for row in (0..N).rev() {
        let s: f64 = (row + 1..N).map(|k| m[row][k] * x[k]).sum();
        x[row] = (r[row] - s) / m[row][row];
    }
    Some(x)
}

#[cfg(test)]
mod tests;
