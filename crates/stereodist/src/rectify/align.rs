//! Auto-alignment of uncalibrated pairs: the vertical offset, roll and scale between
//! the two pictures, found from matched corners and removed by resampling the right
//! picture, as StereoPhoto Maker's auto-alignment does.
//!
//! # Model
//!
//! The right picture is an aligned one turned by `θ` and scaled by `s` about the
//! picture centre `c = ((w − 1)/2, (h − 1)/2)`, then moved down by `dy`:
//!
//! ```text
//! p_r = c + s·R(θ)·(p′ − c) + (0, dy),   R(θ) = [cos θ  −sin θ; sin θ  cos θ]
//! ```
//!
//! where `p′` is the point in the aligned right picture, on the same row as in the left
//! picture (`y′ = y_l`) but at an unknown column (the disparity). Eliminating the unknown
//! `x′` with the first row gives one equation per match that is exactly linear:
//!
//! ```text
//! y_r − c_y = tan θ · (x_r − c_x) + (s / cos θ) · (y_l − c_y) + dy
//! ```
//!
//! so three unknowns are fitted by least squares (after RANSAC) with no linearisation.
//! A horizontal shift between the pictures cannot be told from a disparity, so it is not
//! estimated and not corrected.

use crate::error::{Error, Result};
use crate::geometry::Mat3;
use crate::image::GrayImage;
use rayon::prelude::*;
use serde::Serialize;

/// Settings of [`estimate_alignment`].
#[derive(Debug, Clone, PartialEq)]
pub struct AlignOptions {
    /// Disparities `x_l − x_r` searched, `(min, max)` px of the full picture. `None`
    /// searches a quarter of the width either way: uncalibrated pairs come with any
    /// offset (the Nintendo 3DS stores its frames shifted by about −100 px of 640, a
    /// hand-held pair of a near subject has +10 % of the width), and corner matching
    /// costs little more for a wider range.
    pub disparity: Option<(i32, i32)>,
    /// How far the misalignment may move a point, as a fraction of the picture's larger
    /// side: the search reaches this far up and down, and this much beyond the disparity
    /// range sideways. 0.06 covers a 3 % vertical offset with 1.5° of roll and 3 % of
    /// scale at the picture's edges.
    pub search: f64,
    /// About how many corners of the left picture to match, spread over a grid.
    pub features: usize,
    /// Seed of the RANSAC sampling; the same seed gives the same answer.
    pub seed: u64,
}

impl Default for AlignOptions {
    fn default() -> Self {
        AlignOptions {
            disparity: None,
            search: 0.06,
            features: 500,
            seed: 0x5eed,
        }
    }
}

/// What [`estimate_alignment`] found: the right picture's misalignment relative to the
/// left one, and how well the matches support it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Alignment {
    /// Size of the pictures; the model turns and scales about their centre.
    pub width: usize,
    /// Height of the pictures, px.
    pub height: usize,
    /// The right picture's content sits this many px lower than in an aligned picture.
    pub dy_px: f64,
    /// The right picture's content is turned clockwise (as seen on screen) by this much.
    pub roll_deg: f64,
    /// The right picture's content is this many times larger.
    pub scale: f64,
    /// Corners of the left picture that were looked for in the right one.
    pub features: usize,
    /// Corners matched unambiguously both ways.
    pub matches: usize,
    /// Matches that agree with the fitted model within [`INLIER_PX`].
    pub inliers: usize,
    /// RMS vertical disparity `y_r − y_l` of the inliers before correction, px.
    pub residual_before_px: f64,
    /// RMS vertical disparity of the inliers in the corrected pair, px. Most of it is
    /// the scatter of the corner matches themselves (about 0.13 px at the resolution
    /// they were matched at), not a fault of the correction.
    pub residual_px: f64,
    /// The pictures were matched after averaging `pooling × pooling` blocks (1: at full
    /// resolution), which keeps large pictures fast; the figures above are all in full
    /// pictures' pixels.
    pub pooling: usize,
}

/// A match is an inlier when its vertical disparity after correction is within this
/// many px: subpixel corner matches on the demo pairs scatter by about 0.1 px, false
/// ones by tens of px.
pub const INLIER_PX: f64 = 1.0;

/// Fewest inliers for an estimate: three unknowns, and enough spare matches that one
/// bad match among them cannot carry the fit.
pub const MIN_INLIERS: usize = 12;

/// Limits beyond which [`Alignment::warnings`] says a distance measurement cannot be
/// trusted even after correction.
///
/// The correction is exact only for a pure similarity (a roll about the optical axis, a
/// zoom difference, a shift). Real hand-held misalignment is not pure: a vertical offset
/// comes from pitching the camera by `φ ≈ dy/f`, and a pitch also shears the picture
/// (`Δx ≈ x·y·φ/f`, measured from the centre), a disparity error the shift leaves in
/// place; a scale difference from stepping forward between the shots magnifies near
/// things more than far ones, so after the one scale is taken out a point at another
/// depth keeps a disparity error; a large roll rarely comes without
/// a comparable yaw, whose horizontal shift `f·ψ` no vertical evidence can reveal. For a
/// picture `w` wide with a normal lens (`f ≈ w`), at the corners (`x = w/2`,
/// `y = h/2`) of a 1600×1000 picture:
///
/// - `dy` at 3 % of the height (30 px, a 1.1° pitch) shears the corners by 4.7 px.
/// - scale 2 % off, from a step of `δ = 0.02·Z₀` towards a subject at `Z₀`, leaves
///   `(s − 1)·x·|1 − Z₀/Z|` at the side edges: 8 px for a point at twice the depth,
///   16 px at half the depth or at infinity.
/// - roll 1° moves the top and bottom rows sideways by ±8.7 px uncorrected; a yaw of a
///   tenth of it, which nothing vertical reveals, biases every disparity by 2.8 px.
///
/// Each of these is several pixels, where one pixel already costs the demo's 60 m
/// marker at the 0.2 m baseline (5.7 px of disparity) 17 % of its distance; so beyond
/// these limits the pair should be retaken, not corrected.
pub const WARN_ROLL_DEG: f64 = 1.0;
/// See [`WARN_ROLL_DEG`].
pub const WARN_SCALE: f64 = 0.02;
/// Fraction of the picture height; see [`WARN_ROLL_DEG`].
pub const WARN_DY_FRACTION: f64 = 0.03;
/// An RMS vertical residual after correction above this says the pictures differ by
/// more than a similarity (a step between the shots, a pitch, lens distortion), so the
/// corrected rows still disagree by about a pixel somewhere. Well-aligned real pairs
/// (KITTI, Middlebury, OAK-D, Nintendo 3DS) show 0.22 to 0.37 px, renders 0.13 px: the
/// scatter of the corner matches themselves.
pub const WARN_RESIDUAL_PX: f64 = 0.5;

impl Alignment {
    /// No misalignment, for pictures of this size.
    pub fn identity(width: usize, height: usize) -> Self {
        Alignment {
            width,
            height,
            dy_px: 0.0,
            roll_deg: 0.0,
            scale: 1.0,
            features: 0,
            matches: 0,
            inliers: 0,
            residual_before_px: 0.0,
            residual_px: 0.0,
            pooling: 1,
        }
    }

    fn centre(&self) -> (f64, f64) {
        (
            (self.width as f64 - 1.0) / 2.0,
            (self.height as f64 - 1.0) / 2.0,
        )
    }

    /// The map from the corrected right picture to the original one (homogeneous, a
    /// similarity): the corrected pixel `p` shows the original at `H·p`.
    pub fn homography(&self) -> Mat3 {
        let (cx, cy) = self.centre();
        let t = self.roll_deg.to_radians();
        let (a, b) = (self.scale * t.cos(), self.scale * t.sin());
        [
            [a, -b, cx - a * cx + b * cy],
            [b, a, cy + self.dy_px - b * cx - a * cy],
            [0.0, 0.0, 1.0],
        ]
    }

    /// A point of the corrected right picture in the original right picture.
    pub fn to_original_right(&self, px: [f64; 2]) -> [f64; 2] {
        let h = self.homography();
        [
            h[0][0] * px[0] + h[0][1] * px[1] + h[0][2],
            h[1][0] * px[0] + h[1][1] * px[1] + h[1][2],
        ]
    }

    /// A point of the original right picture in the corrected one.
    pub fn to_corrected_right(&self, px: [f64; 2]) -> [f64; 2] {
        let (cx, cy) = self.centre();
        let t = self.roll_deg.to_radians();
        let (u, v) = (px[0] - cx, px[1] - cy - self.dy_px);
        let (c, s) = (t.cos() / self.scale, t.sin() / self.scale);
        [cx + c * u + s * v, cy - s * u + c * v]
    }

    /// The right picture resampled into alignment with the left one (0 where the
    /// original has no pixel). The whole similarity is applied, not only its vertical
    /// part: a scale difference moves columns too, and would otherwise bias every
    /// disparity by `(s − 1)·(x − c_x)`. Cubic rather than bilinear: bilinear blurs by
    /// an amount that changes across the picture (none where the map lands on pixel
    /// centres, most half-way between), which shifts the subpixel disparity; on the
    /// demo's 50 m marker it cost 0.13 px of disparity where cubic costs 0.10 px (both
    /// after a bilinear misalignment; 0.04 px without one).
    pub fn warp_right(&self, right: &GrayImage) -> GrayImage {
        warp_cubic(right, &self.homography())
    }

    /// Why a distance measured on the corrected pair may not be trusted; empty when the
    /// misalignment is within the limits of [`WARN_ROLL_DEG`] and its companions.
    pub fn warnings(&self) -> Vec<String> {
        let beyond = "beyond what a distance measurement can survive; retake the pair";
        let mut out = Vec::new();
        if self.roll_deg.abs() > WARN_ROLL_DEG {
            out.push(format!(
                "roll {:.2}° is over {WARN_ROLL_DEG}°: {beyond}",
                self.roll_deg
            ));
        }
        if (self.scale - 1.0).abs() > WARN_SCALE {
            out.push(format!(
                "scale {:.3} is off by over {:.0} %: {beyond}",
                self.scale,
                100.0 * WARN_SCALE
            ));
        }
        let dy_limit = WARN_DY_FRACTION * self.height as f64;
        if self.dy_px.abs() > dy_limit {
            out.push(format!(
                "vertical offset {:.1} px is over {:.0} % of the height ({dy_limit:.0} px): {beyond}",
                self.dy_px,
                100.0 * WARN_DY_FRACTION
            ));
        }
        // Matching on pooled pictures scatters by the pooling factor more, in full pixels.
        let residual_limit = WARN_RESIDUAL_PX * self.pooling.max(1) as f64;
        if self.residual_px > residual_limit {
            out.push(format!(
                "rows still disagree by {:.2} px RMS after correction (over {residual_limit} px): \
                 the pictures differ by more than a shift, roll and scale",
                self.residual_px
            ));
        }
        out
    }

    /// One line for people, e.g. `vertical offset 6.0 px, roll 0.80°, scale 1.015,
    /// 207 of 208 matches agree (rows 0.14 px RMS after correction, 10.5 px before)`.
    pub fn summary(&self) -> String {
        format!(
            "vertical offset {:.1} px, roll {:.2}°, scale {:.3}, {} of {} matches agree \
             (rows {:.2} px RMS after correction, {:.1} px before)",
            self.dy_px,
            self.roll_deg,
            self.scale,
            self.inliers,
            self.matches,
            self.residual_px,
            self.residual_before_px
        )
    }
}

/// The least vertical offset between the rows of the two pictures, px, that
/// [`correct_rows`] corrects: the corner matches scatter by about 0.2 px, and a smaller
/// correction did not pay for resampling the right picture.
pub const ROW_OFFSET_MIN_PX: f64 = 0.2;

/// What [`estimate_alignment`] finds, and the right picture with its rows moved by the
/// vertical offset alone when that offset is at least [`ROW_OFFSET_MIN_PX`] and the
/// estimate raises no warning (with the offset-only alignment applied); `None` otherwise.
/// Rectified pairs, from a calibration or a dataset, often keep a fraction of a pixel
/// between their rows; roll and scale that small are not estimated well enough to pay
/// for moving the columns too (see `PreparedPair::align_rows` for the figures).
#[allow(clippy::type_complexity)]
pub fn correct_rows(
    left: &GrayImage,
    right: &GrayImage,
    opts: &AlignOptions,
) -> Result<(Alignment, Option<(Alignment, GrayImage)>)> {
    let found = estimate_alignment(left, right, opts)?;
    if found.dy_px.abs() < ROW_OFFSET_MIN_PX || !found.warnings().is_empty() {
        return Ok((found, None));
    }
    let rows = Alignment {
        roll_deg: 0.0,
        scale: 1.0,
        ..found.clone()
    };
    let corrected = rows.warp_right(right);
    Ok((found, Some((rows, corrected))))
}

/// Keys' cubic convolution weights (`a = −0.5`, Catmull–Rom) for the four samples
/// around a point `t` (0..1) past the second.
fn cubic_weights(t: f64) -> [f64; 4] {
    let t2 = t * t;
    let t3 = t2 * t;
    [
        -0.5 * t3 + t2 - 0.5 * t,
        1.5 * t3 - 2.5 * t2 + 1.0,
        -1.5 * t3 + 2.0 * t2 + 0.5 * t,
        0.5 * t3 - 0.5 * t2,
    ]
}

/// `out(p) = source(H·p)` for an affine `H`, cubic, edges clamped, 0 outside the
/// source's span `−0.5..w − 0.5`.
fn warp_cubic(source: &GrayImage, hm: &Mat3) -> GrayImage {
    let (w, h) = (source.width(), source.height());
    let src = source.as_slice();
    let mut out = vec![0f32; w * h];
    out.par_chunks_mut(w.max(1))
        .enumerate()
        .for_each(|(v, row)| {
            for (u, o) in row.iter_mut().enumerate() {
                let (uf, vf) = (u as f64, v as f64);
                let x = hm[0][0] * uf + hm[0][1] * vf + hm[0][2];
                let y = hm[1][0] * uf + hm[1][1] * vf + hm[1][2];
                if !(x >= -0.5 && x <= w as f64 - 0.5 && y >= -0.5 && y <= h as f64 - 0.5) {
                    continue;
                }
                let (fx, fy) = (x.floor(), y.floor());
                let (wx, wy) = (cubic_weights(x - fx), cubic_weights(y - fy));
                let mut acc = 0.0;
                for (j, wyj) in wy.iter().enumerate() {
                    let yy = (fy as i64 + j as i64 - 1).clamp(0, h as i64 - 1) as usize;
                    let line = &src[yy * w..(yy + 1) * w];
                    let mut r = 0.0;
                    for (i, wxi) in wx.iter().enumerate() {
                        let xx = (fx as i64 + i as i64 - 1).clamp(0, w as i64 - 1) as usize;
                        r += wxi * line[xx] as f64;
                    }
                    acc += wyj * r;
                }
                *o = acc as f32;
            }
        });
    GrayImage::from_vec(w, h, out).expect("sizes match")
}

/// Patch radius of the corner descriptors: 11×11 px, small enough that 1.5° of roll
/// moves its corners by under 0.15 px, so rotation need not be modelled in matching.
const PATCH_R: usize = 5;
/// Blur before detection and matching: suppresses sensor noise and aliasing, which makes
/// the correlation surface smooth enough for a parabola to find its peak.
const BLUR_SIGMA: f64 = 1.0;
/// Weakest corner kept: the smaller eigenvalue of the structure tensor (mean over a
/// 5×5 window of the blurred picture's squared gradients, (grey/px)²). Sensor noise of
/// σ = 1 grey level gives no corner above it (σ = 3 a few in 100 000 px, which then
/// match nothing); the demo's corners have a median of 9 and a tenth of them are over 33.
const MIN_CORNERNESS: f32 = 0.5;
/// Fewest ZNCC for a match.
const MIN_ZNCC: f32 = 0.8;
/// Lowe's ratio on descriptor distances, squared: the best match's `1 − ZNCC` must be
/// under this fraction of the runner-up's.
const RATIO2: f32 = 0.6;
const RANSAC_ITERATIONS: usize = 400;
/// A corner and its match differ in strength by less than this factor: it allows the
/// right picture to be 1.7 times as contrasty (strength goes as contrast squared), and
/// skips the weak corners that make up most candidates without correlating them.
const STRENGTH_RATIO: f32 = 3.0;

/// Estimates the right picture's vertical offset, roll and scale relative to the left
/// picture from corners matched between them.
///
/// Refused: pictures of different sizes, smaller than 32×32 px, options out of range,
/// and pairs with too little texture or too few consistent matches for a trustworthy
/// estimate (an `Error::InvalidValue` naming how many were found).
///
/// # Example
///
/// ```
/// use stereodist::tooling::render_demo_with;
/// use stereodist::{estimate_alignment, measure_point, paper_scene};
/// use stereodist::{AlignOptions, LeftPx, MeasureOptions};
///
/// // The right camera shows everything 5 px too low (the paper's Fig. 1 b).
/// let pair = render_demo_with(0.2, |o| o.right_vertical_offset_px = 5.0).unwrap();
/// let found = estimate_alignment(&pair.left, &pair.right, &AlignOptions::default()).unwrap();
/// assert!((found.dy_px - 5.0).abs() < 0.05, "{}", found.summary());
/// assert!(found.warnings().is_empty());
///
/// let right = found.warp_right(&pair.right);
/// let marker = &paper_scene().markers[5];
/// let (x, y) = marker.left_px;
/// let opts = MeasureOptions::default();
/// let m = measure_point(&pair.left, &right, &pair.rig, LeftPx::new(x, y), &opts).unwrap();
/// let z = m.distance_m.unwrap();
/// assert!((z - 60.0).abs() < 0.6, "{z} m");
/// ```
pub fn estimate_alignment(
    left: &GrayImage,
    right: &GrayImage,
    opts: &AlignOptions,
) -> Result<Alignment> {
    let (w, h) = (left.width(), left.height());
    if right.width() != w || right.height() != h {
        return Err(Error::SizeMismatch {
            left_w: w,
            left_h: h,
            right_w: right.width(),
            right_h: right.height(),
        });
    }
    let min_side = 32;
    if w < min_side || h < min_side {
        return Err(Error::invalid(
            "alignment",
            format!("pictures of {w}x{h} px are too small, need at least {min_side}x{min_side}"),
        ));
    }
    let quarter = (w / 4) as i32;
    let (min_d, max_d) = opts.disparity.unwrap_or((-quarter, quarter));
    if min_d > max_d {
        return Err(Error::invalid(
            "alignment disparity range",
            format!("min {min_d} is above max {max_d}"),
        ));
    }
    if !(opts.search.is_finite() && (0.0..=0.5).contains(&opts.search)) {
        return Err(Error::invalid(
            "alignment search",
            format!("must be 0 to 0.5 of the picture, found {}", opts.search),
        ));
    }
    if opts.features < MIN_INLIERS {
        return Err(Error::invalid(
            "alignment features",
            format!("must be at least {MIN_INLIERS}, found {}", opts.features),
        ));
    }

    let k = pool_factor(w, h);
    if k == 1 {
        return estimate_at(left, right, opts, (min_d, max_d));
    }
    let (ls, rs) = rayon::join(|| pool(left, k), || pool(right, k));
    let ki = k as i32;
    let range = (min_d.div_euclid(ki), max_d.div_euclid(ki) + 1);
    let small = estimate_at(&ls, &rs, opts, range)?;
    // The small picture's pixel i covers the full picture's k·i .. k·i + k − 1, so its
    // centre is not quite the full picture's when k does not divide the size; the turn
    // and scale about the one centre are the same about the other plus a shift, whose
    // vertical part goes into the offset (the horizontal part is under 0.05 px for any
    // roll and scale that pass the warnings).
    let kf = k as f64;
    let (csx, csy) = (
        kf * (ls.width() as f64 - 1.0) / 2.0 + (kf - 1.0) / 2.0,
        kf * (ls.height() as f64 - 1.0) / 2.0 + (kf - 1.0) / 2.0,
    );
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let t = small.roll_deg.to_radians();
    let (a, b) = (small.scale * t.cos(), small.scale * t.sin());
    let (ex, ey) = (csx - cx, csy - cy);
    Ok(Alignment {
        width: w,
        height: h,
        dy_px: kf * small.dy_px + ey - (b * ex + a * ey),
        residual_before_px: kf * small.residual_before_px,
        residual_px: kf * small.residual_px,
        pooling: k,
        ..small
    })
}

/// Largest picture searched at full resolution: beyond it, corners and their
/// candidates would need hundreds of MB, and a 2×2 or 3×3 average loses little of the
/// precision that hundreds of matches average out.
const MAX_ALIGN_PIXELS: usize = 2_600_000;

fn pool_factor(w: usize, h: usize) -> usize {
    pool_factor_within(w, h, MAX_ALIGN_PIXELS)
}

fn pool_factor_within(w: usize, h: usize, max_pixels: usize) -> usize {
    let mut k = 1;
    while (w / k) * (h / k) > max_pixels.max(1024) {
        k += 1;
    }
    k
}

/// The picture averaged over `k×k` blocks (a remainder at the right and bottom is
/// dropped).
fn pool(img: &GrayImage, k: usize) -> GrayImage {
    let (ws, hs) = (img.width() / k, img.height() / k);
    let n = (k * k) as f32;
    GrayImage::from_fn(ws, hs, |x, y| {
        let mut s = 0.0;
        for yy in y * k..(y + 1) * k {
            s += img.row(yy)[x * k..(x + 1) * k].iter().sum::<f32>();
        }
        s / n
    })
}

/// [`estimate_alignment`] on pictures already checked, for disparities `range`.
fn estimate_at(
    left: &GrayImage,
    right: &GrayImage,
    opts: &AlignOptions,
    range: (i32, i32),
) -> Result<Alignment> {
    let (w, h) = (left.width(), left.height());
    let (lb, rb) = rayon::join(|| blur(left), || blur(right));
    let (lc, rc) = rayon::join(|| candidates(&lb, w, h), || candidates(&rb, w, h));
    let chosen = spread(&lc, w, h, opts.features);
    if chosen.len() < MIN_INLIERS {
        return Err(Error::invalid(
            "alignment",
            format!(
                "too little texture: {} corners found in the left picture, need at least {MIN_INLIERS}",
                chosen.len()
            ),
        ));
    }
    let reach = (opts.search * w.max(h) as f64).round() as i64;
    let (min_d, max_d) = (range.0 as i64, range.1 as i64);
    let matches = match_corners(
        (&lb, &rb),
        (&lc, &rc),
        &chosen,
        (w, h),
        [-max_d - reach, -min_d + reach],
        reach,
    );
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let too_few = |found: usize, what: &str| {
        Error::invalid(
            "alignment",
            format!(
                "too few {what}: {found} of {} corners, need at least {MIN_INLIERS}; \
                 the pictures may have too little texture, not overlap, or differ by more \
                 than the search reaches",
                chosen.len()
            ),
        )
    };
    if matches.len() < MIN_INLIERS {
        return Err(too_few(matches.len(), "matches"));
    }
    let rows: Vec<[f64; 4]> = matches
        .iter()
        .map(|m| [m.xr - cx, m.yl - cy, 1.0, m.yr - cy])
        .collect();
    let model = ransac(&rows, opts.seed).ok_or_else(|| too_few(0, "consistent matches"))?;
    let mut inliers = inliers_of(&rows, &model);
    let mut fit = model;
    for _ in 0..3 {
        let subset: Vec<[f64; 4]> = inliers.iter().map(|&k| rows[k]).collect();
        match least_squares(&subset) {
            Some(f) => fit = f,
            None => break,
        }
        let next = inliers_of(&rows, &fit);
        if next == inliers {
            break;
        }
        inliers = next;
    }
    if inliers.len() < MIN_INLIERS {
        return Err(too_few(inliers.len(), "consistent matches"));
    }
    let [p, q, dy] = fit;
    let theta = p.atan();
    let mut found = Alignment {
        width: w,
        height: h,
        dy_px: dy,
        roll_deg: theta.to_degrees(),
        scale: q * theta.cos(),
        features: chosen.len(),
        matches: matches.len(),
        inliers: inliers.len(),
        residual_before_px: 0.0,
        residual_px: 0.0,
        pooling: 1,
    };
    if !(found.scale.is_finite() && found.scale > 0.0 && found.dy_px.is_finite()) {
        return Err(too_few(0, "consistent matches"));
    }
    let rms = |v: &mut dyn Iterator<Item = f64>| {
        let (s, n) = v.fold((0.0, 0usize), |(s, n), e| (s + e * e, n + 1));
        (s / n.max(1) as f64).sqrt()
    };
    found.residual_before_px = rms(&mut inliers.iter().map(|&k| matches[k].yr - matches[k].yl));
    found.residual_px = rms(&mut inliers.iter().map(|&k| {
        let m = &matches[k];
        found.to_corrected_right([m.xr, m.yr])[1] - m.yl
    }));
    Ok(found)
}

/// Matches the `chosen` left corners among the right corners, each searched at
/// `x_l + dx` for `dx` in `xs` and within `reach` rows, kept where the match is
/// unambiguous both ways, with subpixel right positions.
fn match_corners(
    (lb, rb): (&[f32], &[f32]),
    (lc, rc): (&[Corner], &[Corner]),
    chosen: &[usize],
    (w, h): (usize, usize),
    xs: [i64; 2],
    reach: i64,
) -> Vec<Match> {
    let ld = Descriptors::new(lb, w, lc);
    let rd = Descriptors::new(rb, w, rc);
    let lgrid = Buckets::new(lc, w, h);
    let rgrid = Buckets::new(rc, w, h);
    chosen
        .par_iter()
        .filter_map(|&i| {
            let (xl, yl) = (lc[i].x as i64, lc[i].y as i64);
            let j = best_in(
                ld.get(i),
                lc[i].strength,
                &rd,
                rc,
                &rgrid,
                [xl + xs[0], xl + xs[1]],
                [yl - reach, yl + reach],
            )?;
            let (xr, yr) = (rc[j].x as i64, rc[j].y as i64);
            let back = best_in(
                rd.get(j),
                rc[j].strength,
                &ld,
                lc,
                &lgrid,
                [xr - xs[1], xr - xs[0]],
                [yr - reach, yr + reach],
            )?;
            if back != i {
                return None;
            }
            let (sx, sy) = subpixel(lb, rb, w, h, [lc[i].x, lc[i].y], [rc[j].x, rc[j].y])?;
            Some(Match {
                xl: xl as f64,
                yl: yl as f64,
                xr: sx,
                yr: sy,
            })
        })
        .collect()
}

/// A corner of the left picture and where it was found in the right one, px of the
/// full pictures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CornerMatch {
    /// Left corner's column.
    pub xl: f64,
    /// Left corner's row.
    pub yl: f64,
    /// Its match in the right picture (subpixel).
    pub xr: f64,
    /// Row of the match in the right picture (subpixel).
    pub yr: f64,
}

/// Corners of the left picture (about `features` of them, spread over the picture)
/// matched in the right one for disparities `x_l − x_r` in `disparity` and within
/// `rows` px of the same row, for estimating what a pair's disparities span. Pictures
/// over `max_pixels` are matched pooled; positions are in full pictures' pixels. Also
/// returns how many corners were looked for.
pub(crate) fn sparse_matches(
    left: &GrayImage,
    right: &GrayImage,
    disparity: (i32, i32),
    rows: f64,
    features: usize,
    max_pixels: usize,
) -> (usize, Vec<CornerMatch>) {
    let (w, h) = (left.width(), left.height());
    if right.width() != w || right.height() != h || w < 32 || h < 32 {
        return (0, Vec::new());
    }
    let k = pool_factor_within(w, h, max_pixels);
    let pooled;
    let (l, r) = if k == 1 {
        (left, right)
    } else {
        pooled = rayon::join(|| pool(left, k), || pool(right, k));
        (&pooled.0, &pooled.1)
    };
    let ki = k as i32;
    let (min_d, max_d) = (disparity.0.div_euclid(ki), disparity.1.div_euclid(ki) + 1);
    let (ws, hs) = (l.width(), l.height());
    let (lb, rb) = rayon::join(|| blur(l), || blur(r));
    let (lc, rc) = rayon::join(|| candidates(&lb, ws, hs), || candidates(&rb, ws, hs));
    let chosen = spread(&lc, ws, hs, features);
    let reach = (rows / k as f64).ceil().max(1.0) as i64;
    let found = match_corners(
        (&lb, &rb),
        (&lc, &rc),
        &chosen,
        (ws, hs),
        [-(max_d as i64), -(min_d as i64)],
        reach,
    );
    // A pooled pixel i covers the full pixels k·i .. k·i + k − 1.
    let kf = k as f64;
    let full = |v: f64| kf * v + (kf - 1.0) / 2.0;
    let out = found
        .iter()
        .map(|m| CornerMatch {
            xl: full(m.xl),
            yl: full(m.yl),
            xr: full(m.xr),
            yr: full(m.yr),
        })
        .collect();
    (chosen.len(), out)
}

struct Match {
    xl: f64,
    yl: f64,
    xr: f64,
    yr: f64,
}

#[derive(Clone, Copy)]
struct Corner {
    x: usize,
    y: usize,
    strength: f32,
}

fn gaussian_kernel(sigma: f64) -> Vec<f32> {
    let r = (3.0 * sigma).ceil() as i64;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = k.iter().sum();
    k.iter().map(|v| (v / sum) as f32).collect()
}

/// `out[x] = Σ k[t]·line[x + t − r]`, the line's ends repeated; the interior loop runs
/// over `x` for each tap, which the compiler vectorises.
fn convolve_line(line: &[f32], k: &[f32], out: &mut [f32]) {
    let n = line.len();
    let r = k.len() / 2;
    out.iter_mut().for_each(|o| *o = 0.0);
    if n > 2 * r {
        let inner = n - 2 * r;
        for (t, &kt) in k.iter().enumerate() {
            for (o, &v) in out[r..r + inner].iter_mut().zip(&line[t..t + inner]) {
                *o += kt * v;
            }
        }
    }
    let edge = |x: usize| {
        k.iter()
            .enumerate()
            .map(|(t, &kt)| kt * line[(x + t).saturating_sub(r).min(n - 1)])
            .sum::<f32>()
    };
    for x in (0..r.min(n)).chain(n.saturating_sub(r).max(r.min(n))..n) {
        out[x] = edge(x);
    }
}

/// Separable Gaussian blur, edges clamped; non-finite grey levels become 0 so that one
/// bad pixel cannot poison its neighbourhood's correlations.
fn blur(img: &GrayImage) -> Vec<f32> {
    let (w, h) = (img.width(), img.height());
    let k = gaussian_kernel(BLUR_SIGMA);
    let r = k.len() / 2;
    let cleaned;
    let src = if img.as_slice().iter().all(|v| v.is_finite()) {
        img.as_slice()
    } else {
        cleaned = img
            .as_slice()
            .iter()
            .map(|&v| if v.is_finite() { v } else { 0.0 })
            .collect::<Vec<f32>>();
        &cleaned
    };
    let mut tmp = vec![0f32; w * h];
    tmp.par_chunks_mut(w)
        .zip(src.par_chunks(w))
        .for_each(|(row, line)| convolve_line(line, &k, row));
    let mut out = vec![0f32; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (t, &kv) in k.iter().enumerate() {
            let yy = (y + t).saturating_sub(r).min(h - 1);
            for (o, &v) in row.iter_mut().zip(&tmp[yy * w..(yy + 1) * w]) {
                *o += kv * v;
            }
        }
    });
    out
}

/// Corners: local maxima (5×5) of the structure tensor's smaller eigenvalue, far
/// enough from the border for a patch and its subpixel neighbours.
fn candidates(b: &[f32], w: usize, h: usize) -> Vec<Corner> {
    const BOX: usize = 2;
    let ones = [1.0f32; 2 * BOX + 1];
    // Gradient products of each row, summed over 5 columns.
    let mut sxx = vec![0f32; w * h];
    let mut syy = vec![0f32; w * h];
    let mut sxy = vec![0f32; w * h];
    sxx.par_chunks_mut(w)
        .zip(syy.par_chunks_mut(w))
        .zip(sxy.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, ((oxx, oyy), oxy))| {
            if y == 0 || y + 1 >= h {
                return;
            }
            let (mut pxx, mut pyy, mut pxy) = (vec![0f32; w], vec![0f32; w], vec![0f32; w]);
            let (up, mid, down) = (
                &b[(y - 1) * w..y * w],
                &b[y * w..(y + 1) * w],
                &b[(y + 1) * w..(y + 2) * w],
            );
            for x in 1..w - 1 {
                let gx = 0.5 * (mid[x + 1] - mid[x - 1]);
                let gy = 0.5 * (down[x] - up[x]);
                pxx[x] = gx * gx;
                pyy[x] = gy * gy;
                pxy[x] = gx * gy;
            }
            convolve_line(&pxx, &ones, oxx);
            convolve_line(&pyy, &ones, oyy);
            convolve_line(&pxy, &ones, oxy);
        });
    let n = ((2 * BOX + 1) * (2 * BOX + 1)) as f32;
    let mut lambda = vec![0f32; w * h];
    lambda.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        if y < BOX || y + BOX >= h {
            return;
        }
        let (mut a, mut c, mut d) = (vec![0f32; w], vec![0f32; w], vec![0f32; w]);
        for yy in y - BOX..=y + BOX {
            let span = yy * w..(yy + 1) * w;
            for (o, &v) in a.iter_mut().zip(&sxx[span.clone()]) {
                *o += v;
            }
            for (o, &v) in c.iter_mut().zip(&syy[span.clone()]) {
                *o += v;
            }
            for (o, &v) in d.iter_mut().zip(&sxy[span]) {
                *o += v;
            }
        }
        for (x, o) in row.iter_mut().enumerate() {
            let (a, c, bxy) = (a[x] / n, c[x] / n, d[x] / n);
            let half = 0.5 * (a + c);
            let disc = (0.25 * (a - c) * (a - c) + bxy * bxy).sqrt();
            *o = half - disc;
        }
    });
    let margin = PATCH_R + 2 + BOX;
    if w <= 2 * margin || h <= 2 * margin {
        return Vec::new();
    }
    let rows: Vec<Vec<Corner>> = (margin..h - margin)
        .into_par_iter()
        .map(|y| {
            let mut found = Vec::new();
            for x in margin..w - margin {
                let v = lambda[y * w + x];
                if v.is_nan() || v < MIN_CORNERNESS {
                    continue;
                }
                let mut is_max = true;
                'scan: for yy in y - 2..=y + 2 {
                    for xx in x - 2..=x + 2 {
                        let u = lambda[yy * w + xx];
                        let earlier = (yy, xx) < (y, x);
                        if u > v || (earlier && u == v) {
                            is_max = false;
                            break 'scan;
                        }
                    }
                }
                if is_max {
                    found.push(Corner { x, y, strength: v });
                }
            }
            found
        })
        .collect();
    rows.into_iter().flatten().collect()
}

/// Indices of the strongest corner in each cell of a grid of about `n` cells, so the
/// fit sees the whole picture rather than its busiest part.
fn spread(c: &[Corner], w: usize, h: usize, n: usize) -> Vec<usize> {
    let cols = ((n as f64 * w as f64 / h as f64).sqrt().round() as usize).clamp(1, w);
    let rows = (n / cols).clamp(1, h);
    let mut best: Vec<Option<usize>> = vec![None; cols * rows];
    for (i, k) in c.iter().enumerate() {
        let cell = (k.y * rows / h) * cols + k.x * cols / w;
        match best[cell] {
            Some(j) if c[j].strength >= k.strength => {}
            _ => best[cell] = Some(i),
        }
    }
    best.into_iter().flatten().collect()
}

/// Zero-mean, unit-norm patches of every corner, so a dot product is the ZNCC.
struct Descriptors {
    data: Vec<f32>,
}

const PATCH_LEN: usize = (2 * PATCH_R + 1) * (2 * PATCH_R + 1);

impl Descriptors {
    fn new(b: &[f32], w: usize, c: &[Corner]) -> Self {
        let mut data = vec![0f32; c.len() * PATCH_LEN];
        data.par_chunks_mut(PATCH_LEN)
            .zip(c)
            .for_each(|(d, k)| patch(b, w, k.x, k.y, d));
        Descriptors { data }
    }

    fn get(&self, i: usize) -> &[f32] {
        &self.data[i * PATCH_LEN..(i + 1) * PATCH_LEN]
    }
}

/// The normalised patch centred at pixel `(x, y)`; all zeros for a flat patch, which
/// then correlates with nothing. The caller keeps the patch inside the picture.
fn patch(b: &[f32], w: usize, x: usize, y: usize, out: &mut [f32]) {
    for (dy, row) in out.chunks_exact_mut(2 * PATCH_R + 1).enumerate() {
        let start = (y + dy - PATCH_R) * w + x - PATCH_R;
        row.copy_from_slice(&b[start..start + 2 * PATCH_R + 1]);
    }
    let mean = out.iter().sum::<f32>() / PATCH_LEN as f32;
    let mut ss = 0.0;
    for v in out.iter_mut() {
        *v -= mean;
        ss += *v * *v;
    }
    let norm = ss.sqrt();
    if norm > 1e-3 {
        out.iter_mut().for_each(|v| *v /= norm);
    } else {
        out.iter_mut().for_each(|v| *v = 0.0);
    }
}

/// Eight partial sums so that the compiler can vectorise the correlations, which are
/// most of the matching time.
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    for (ca, cb) in a.chunks_exact(8).zip(b.chunks_exact(8)) {
        for ((s, x), y) in acc.iter_mut().zip(ca).zip(cb) {
            *s += x * y;
        }
    }
    let tail = a.len() - a.len() % 8;
    let rest: f32 = a[tail..].iter().zip(&b[tail..]).map(|(x, y)| x * y).sum();
    acc.iter().sum::<f32>() + rest
}

/// Corners in coarse square cells, for finding those inside a search box quickly.
struct Buckets {
    cols: usize,
    rows: usize,
    cells: Vec<Vec<usize>>,
}

const BUCKET: usize = 32;

impl Buckets {
    fn new(c: &[Corner], w: usize, h: usize) -> Self {
        let (cols, rows) = (w.div_ceil(BUCKET), h.div_ceil(BUCKET));
        let mut cells = vec![Vec::new(); cols * rows];
        for (i, k) in c.iter().enumerate() {
            cells[(k.y / BUCKET) * cols + k.x / BUCKET].push(i);
        }
        Buckets { cols, rows, cells }
    }
}

/// The corner in the box `x ∈ xs, y ∈ ys` (inclusive) whose patch best correlates with
/// `d`, if it is good and clearly better than any other not beside it.
fn best_in(
    d: &[f32],
    strength: f32,
    desc: &Descriptors,
    c: &[Corner],
    grid: &Buckets,
    xs: [i64; 2],
    ys: [i64; 2],
) -> Option<usize> {
    let cell = |v: i64, n: usize| (v.max(0) as usize / BUCKET).min(n - 1);
    if xs[1] < 0 || ys[1] < 0 {
        return None;
    }
    let (cx0, cx1) = (cell(xs[0], grid.cols), cell(xs[1], grid.cols));
    let (cy0, cy1) = (cell(ys[0], grid.rows), cell(ys[1], grid.rows));
    let mut scored: Vec<(f32, usize)> = Vec::new();
    for gy in cy0..=cy1 {
        for gx in cx0..=cx1 {
            for &i in &grid.cells[gy * grid.cols + gx] {
                let (x, y) = (c[i].x as i64, c[i].y as i64);
                if x < xs[0] || x > xs[1] || y < ys[0] || y > ys[1] {
                    continue;
                }
                let ratio = c[i].strength / strength;
                if !(ratio > 1.0 / STRENGTH_RATIO && ratio < STRENGTH_RATIO) {
                    continue;
                }
                scored.push((dot(d, desc.get(i)), i));
            }
        }
    }
    let (b1, i1) = scored
        .iter()
        .copied()
        .max_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)))?;
    if b1.is_nan() || b1 < MIN_ZNCC {
        return None;
    }
    let (x1, y1) = (c[i1].x as i64, c[i1].y as i64);
    let b2 = scored
        .iter()
        .filter(|&&(_, i)| (c[i].x as i64 - x1).abs().max((c[i].y as i64 - y1).abs()) > 4)
        .map(|&(s, _)| s)
        .fold(-1.0f32, f32::max);
    if (1.0 - b1) > RATIO2 * (1.0 - b2) {
        return None;
    }
    Some(i1)
}

/// The right position matching the left corner to a fraction of a pixel: ZNCC on the
/// 3×3 pixels around the integer match (moving to a better neighbour up to twice),
/// then a parabola through each axis's three values.
fn subpixel(
    lb: &[f32],
    rb: &[f32],
    w: usize,
    h: usize,
    l: [usize; 2],
    r: [usize; 2],
) -> Option<(f64, f64)> {
    let mut lp = [0f32; PATCH_LEN];
    patch(lb, w, l[0], l[1], &mut lp);
    let mut rp = [0f32; PATCH_LEN];
    let lo = PATCH_R + 1;
    let (mut x, mut y) = (r[0], r[1]);
    for _ in 0..3 {
        if x < lo || y < lo || x + lo >= w || y + lo >= h {
            return None;
        }
        let mut s = [[0f32; 3]; 3];
        for (j, row) in s.iter_mut().enumerate() {
            for (i, v) in row.iter_mut().enumerate() {
                patch(rb, w, x + i - 1, y + j - 1, &mut rp);
                *v = dot(&lp, &rp);
            }
        }
        let mut best = (1, 1);
        for j in 0..3 {
            for i in 0..3 {
                if s[j][i] > s[best.1][best.0] {
                    best = (i, j);
                }
            }
        }
        if best != (1, 1) {
            x = x + best.0 - 1;
            y = y + best.1 - 1;
            continue;
        }
        let peak = |m: f32, c: f32, p: f32| {
            let den = m - 2.0 * c + p;
            if den < 0.0 {
                (0.5 * (m - p) / den).clamp(-0.5, 0.5) as f64
            } else {
                0.0
            }
        };
        let ox = peak(s[1][0], s[1][1], s[1][2]);
        let oy = peak(s[0][1], s[1][1], s[2][1]);
        return Some((x as f64 + ox, y as f64 + oy));
    }
    None
}

/// Rows `[x_r − c_x, y_l − c_y, 1, y_r − c_y]`; the model `[p, q, dy]` predicts the last
/// from the first three.
fn residual(row: &[f64; 4], m: &[f64; 3]) -> f64 {
    row[3] - (m[0] * row[0] + m[1] * row[1] + m[2] * row[2])
}

fn inliers_of(rows: &[[f64; 4]], m: &[f64; 3]) -> Vec<usize> {
    // Residuals in the right picture are s times those of the corrected one; q ≈ s.
    let limit = INLIER_PX * m[1].abs().max(1e-9);
    (0..rows.len())
        .filter(|&k| residual(&rows[k], m).abs() <= limit)
        .collect()
}

fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&a);
    let scale: f64 = a.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    if d.is_nan() || d.abs() <= 1e-12 * scale.powi(3) {
        return None;
    }
    let mut x = [0.0; 3];
    for (k, xk) in x.iter_mut().enumerate() {
        let mut m = a;
        for r in 0..3 {
            m[r][k] = b[r];
        }
        *xk = det(&m) / d;
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

fn least_squares(rows: &[[f64; 4]]) -> Option<[f64; 3]> {
    if rows.len() < 3 {
        return None;
    }
    let mut a = [[0.0; 3]; 3];
    let mut b = [0.0; 3];
    for r in rows {
        for i in 0..3 {
            for j in 0..3 {
                a[i][j] += r[i] * r[j];
            }
            b[i] += r[i] * r[3];
        }
    }
    solve3(a, b)
}

/// RANSAC over triples of matches with a seeded SplitMix64, so the same pair and seed
/// always give the same model; the model with most inliers wins, ties to the first.
fn ransac(rows: &[[f64; 4]], seed: u64) -> Option<[f64; 3]> {
    let n = rows.len();
    if n < 3 {
        return None;
    }
    let mut state = seed;
    let mut next = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) % n as u64) as usize
    };
    let mut best: Option<([f64; 3], usize)> = None;
    for _ in 0..RANSAC_ITERATIONS {
        let (i, j, k) = (next(), next(), next());
        if i == j || j == k || i == k {
            continue;
        }
        let a = [
            [rows[i][0], rows[i][1], rows[i][2]],
            [rows[j][0], rows[j][1], rows[j][2]],
            [rows[k][0], rows[k][1], rows[k][2]],
        ];
        let Some(m) = solve3(a, [rows[i][3], rows[j][3], rows[k][3]]) else {
            continue;
        };
        // Only plausible cameras: under 20° of roll, scale within a factor 1.5.
        if m[0].abs() > 0.36 || !(0.66..1.5).contains(&m[1]) {
            continue;
        }
        let count = inliers_of(rows, &m).len();
        if best.is_none_or(|(_, c)| count > c) {
            best = Some((m, count));
        }
    }
    best.map(|(m, _)| m)
}

#[cfg(test)]
mod tests;
