//! A matched disparity refined on a slanted surface.
//!
//! The window fit ([`super::fit_shift`]) shifts the whole window by one disparity: the
//! surface is taken as parallel to the picture. On a road, a floor or a wall seen at
//! an angle the disparity changes across the window, the two windows do not show the
//! same thing at any one shift, and the fit lands a few tenths of a pixel off. Here
//! the disparity may change linearly across the window as well, `d + sy·v + sx·u` at
//! window offset `(u, v)`.

use super::{cubic_taps, solve};
use crate::image::GrayImage;

/// A disparity found by [`fit_slanted`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SlantFit {
    /// At the window's centre, px.
    pub(crate) disparity: f64,
    /// Change of the disparity per pixel down the window.
    pub(crate) slope_y: f64,
    /// Change of the disparity per pixel across the window.
    pub(crate) slope_x: f64,
    /// Standard deviation of `disparity` from the fit's residuals, px.
    pub(crate) sigma: f64,
}

/// How far the slanted fit may move from where it starts, px, and the steepest slope
/// it may take: beyond either it has found another surface, not refined this one.
const MOVE_PX: f64 = 1.0;
const MAX_SLOPE: f64 = 1.0;

/// Fits `left(x + u, y + v) ≈ g · right(x + u − (d + sy·v + sx·u), yr + v) + o` over
/// the `(2h+1)²` window by Gauss–Newton in `(d, sy, sx, g, o)`, the right picture
/// interpolated by cubic convolution, from `d0` with no slope. Every pixel of the
/// window counts the same: the support weights of the window match keep to pixels of
/// the centre's grey level, which on a slanted surface are often a stripe along it
/// and leave the slope across the stripe unseen. `None` when the window or the
/// samples it needs leave a picture, the fit does not converge, moves more than
/// [`MOVE_PX`] or takes a slope steeper than [`MAX_SLOPE`].
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
pub(crate) fn fit_slanted(
    left: &GrayImage,
    right: &GrayImage,
    x: usize,
    y: usize,
    yr: usize,
    h: usize,
    d0: f64,
) -> Option<SlantFit> {
    let (w, hh) = (left.width(), left.height());
    if x < h || y < h || x + h >= w || y + h >= hh || yr < h || yr + h >= right.height() {
        return None;
    }
    let n = 2 * h + 1;
    let hi = h as i64;
    // Grey levels relative to the left window's mean: the offset takes up the rest,
    // and the normal equations stay well conditioned.
    let mut lv = Vec::with_capacity(n * n);
    for v in 0..n {
        lv.extend(left.row(y + v - h)[x - h..=x + h].iter().map(|&p| p as f64));
    }
    let level = lv.iter().sum::<f64>() / lv.len() as f64;
    for p in lv.iter_mut() {
        *p -= level;
    }
    let mut theta = [d0, 0.0, 0.0, 1.0, 0.0];
    let last_col = right.width() as f64 - 3.0;
    for it in 0..40 {
        let [d, sy, sx, g, o] = theta;
        let mut jtj = [[0.0f64; 5]; 5];
        let mut jtr = [0.0f64; 5];
        let mut rss = 0.0;
        for v in 0..n {
            let dv = v as i64 - hi;
            let row = right.row(yr + v - h);
            let base = d + sy * dv as f64;
            for u in 0..n {
                let du = u as i64 - hi;
                let s = (x as i64 + du) as f64 - (base + sx * du as f64);
                if !(1.0..=last_col).contains(&s) {
                    return None;
                }
                let i0 = s.floor();
                let (cv, cd) = cubic_taps(s - i0);
                let i0 = i0 as usize;
                let p = &row[i0 - 1..i0 + 3];
                let (mut rv, mut rd) = (0.0, 0.0);
                for t in 0..4 {
                    let q = p[t] as f64 - level;
                    rv += cv[t] * q;
                    rd += cd[t] * q;
                }
                let res = lv[v * n + u] - (g * rv + o);
                rss += res * res;
                // ∂(g·R(s) + o)/∂θ, with ∂s/∂(d, sy, sx) = −(1, v, u).
                let gd = -g * rd;
                let j = [gd, gd * dv as f64, gd * du as f64, rv, 1.0];
                for a in 0..5 {
                    jtr[a] += j[a] * res;
                    for b in a..5 {
                        jtj[a][b] += j[a] * j[b];
                    }
                }
            }
        }
        for a in 0..5 {
            for b in 0..a {
                jtj[a][b] = jtj[b][a];
            }
        }
        let step = solve(jtj, jtr)?;
        for (t, s) in theta.iter_mut().zip(step) {
            *t += s;
        }
        if !theta.iter().all(|t| t.is_finite())
            || theta[3] <= 0.0
            || (theta[0] - d0).abs() >= MOVE_PX
            || theta[1].abs() >= MAX_SLOPE
            || theta[2].abs() >= MAX_SLOPE
        {
            return None;
        }
        if it >= 1 && step[0].abs() < 2e-3 {
            // The disparity's variance: the residuals' over the degrees of freedom
            // left, times the first diagonal element of the normal matrix's inverse.
            let column = solve(jtj, [1.0, 0.0, 0.0, 0.0, 0.0])?;
            let dof = (n * n) as f64 - 5.0;
            return Some(SlantFit {
                disparity: theta[0],
                slope_y: theta[1],
                slope_x: theta[2],
                sigma: (rss / dof * column[0].max(0.0)).sqrt(),
            });
        }
    }
    None
}

/// Zero-mean normalised correlation of the window of `a` at (`xa`, `y`), half-side
/// `h`, against `b` sampled at `xa + u − sign·(d + sy·v + sx·u)` on the same rows,
/// linearly interpolated. `None` when a sample leaves `b` or a window is flat.
#[allow(clippy::too_many_arguments)]
fn warped_zncc(
    a: &GrayImage,
    b: &GrayImage,
    xa: usize,
    y: usize,
    h: usize,
    d: f64,
    sy: f64,
    sx: f64,
    sign: f64,
) -> Option<f64> {
    if xa < h || xa + h >= a.width() || y < h || y + h >= a.height() || y + h >= b.height() {
        return None;
    }
    let hi = h as i64;
    let last = b.width() as f64 - 2.0;
    let (mut sa, mut sb, mut saa, mut sbb, mut sab) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for v in -hi..=hi {
        let ra = a.row((y as i64 + v) as usize);
        let rb = b.row((y as i64 + v) as usize);
        for u in -hi..=hi {
            let s = (xa as i64 + u) as f64 - sign * (d + sy * v as f64 + sx * u as f64);
            if !(0.0..=last).contains(&s) {
                return None;
            }
            let i0 = s.floor();
            let f = s - i0;
            let i0 = i0 as usize;
            let pb = rb[i0] as f64 * (1.0 - f) + rb[i0 + 1] as f64 * f;
            let pa = ra[(xa as i64 + u) as usize] as f64;
            sa += pa;
            sb += pb;
            saa += pa * pa;
            sbb += pb * pb;
            sab += pa * pb;
        }
    }
    let n = ((2 * h + 1) * (2 * h + 1)) as f64;
    let va = saa - sa * sa / n;
    let vb = sbb - sb * sb / n;
    (va > 1e-6 && vb > 1e-6).then(|| (sab - sa * sb / n) / (va * vb).sqrt())
}

/// Scores of the slanted window at every whole-pixel shift `t` of `d` (so that
/// `d + t` stays within `lo..=hi`): (best t, best score, best score at |t| ≥ 2).
#[allow(clippy::too_many_arguments)]
fn warped_scan(
    a: &GrayImage,
    b: &GrayImage,
    xa: usize,
    y: usize,
    h: usize,
    d: f64,
    sy: f64,
    sx: f64,
    sign: f64,
    lo: f64,
    hi: f64,
) -> Option<(i64, f64, f64)> {
    let (t0, t1) = ((lo - d).ceil() as i64, (hi - d).floor() as i64);
    let mut scores = Vec::new();
    for t in t0..=t1 {
        if let Some(z) = warped_zncc(a, b, xa, y, h, d + t as f64, sy, sx, sign) {
            scores.push((t, z));
        }
    }
    let &(bt, bz) = scores.iter().max_by(|p, q| p.1.total_cmp(&q.1))?;
    let second = scores
        .iter()
        .filter(|(t, _)| (t - bt).abs() >= 2)
        .map(|p| p.1)
        .fold(f64::NEG_INFINITY, f64::max);
    Some((bt, bz, second))
}

/// Least margin by which a slanted window's correlation at its disparity must beat
/// its best at any other whole pixel (two or more away), both ways, and the least
/// correlation it must reach. At the seeded truth pixels of `../shared/data` (3 seeds
/// × 16 samples, the points the window alone could not answer) a margin of 0.03 let
/// 458 answers through, 3 of them more than 3 px off; 0.05 let 407 through, 2 off.
const CONFIRM_MARGIN: f64 = 0.03;
const CONFIRM_MIN_ZNCC: f64 = 0.3;

/// A disparity found by other means (the dense matcher) near `d0` at (`x`, `y`),
/// refined by [`fit_slanted`] and confirmed both ways with the fitted slant: over the
/// whole search `lo..=hi`, the slanted left window correlates best with the right
/// picture at the fitted disparity, and the right window there best with the left
/// picture back at (`x`, `y`), each by [`CONFIRM_MARGIN`]. A fronto-parallel window on
/// a road or a floor seen from above sees its rows at different disparities, its
/// best wanders and its back-match lands elsewhere; shaped by the slant, both windows
/// show the same patch of the surface. In an occlusion the right window shows the
/// nearer object, which matches back to that object. With the fit, its correlation.
#[allow(clippy::too_many_arguments)]
pub(crate) fn confirm_slanted(
    left: &GrayImage,
    right: &GrayImage,
    x: usize,
    y: usize,
    h: usize,
    d0: f64,
    lo: f64,
    hi: f64,
) -> Option<(SlantFit, f64)> {
    let f = fit_slanted(left, right, x, y, y, h, d0)?;
    let xr = (x as f64 - f.disparity).round();
    if xr < 0.0 {
        return None;
    }
    let (sy, sx) = (f.slope_y, f.slope_x);
    let clear = |(t, best, other): (i64, f64, f64)| {
        t == 0 && best >= CONFIRM_MIN_ZNCC && best - other >= CONFIRM_MARGIN
    };
    let forward = warped_scan(left, right, x, y, h, f.disparity, sy, sx, 1.0, lo, hi)?;
    let back = warped_scan(
        right,
        left,
        xr as usize,
        y,
        h,
        f.disparity,
        sy,
        sx,
        -1.0,
        lo,
        hi,
    )?;
    (clear(forward) && clear(back)).then_some((f, forward.1))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A textured plane whose disparity grows down the picture, as a road's does.
    fn slanted_pair(d0: f64, slope: f64) -> (GrayImage, GrayImage) {
        let tex = |x: f64, y: f64| -> f32 {
            (128.0
                + 40.0 * (0.37 * x + 0.11 * y).sin()
                + 30.0 * (0.23 * x - 0.41 * y + 1.0).sin()
                + 20.0 * (0.71 * x + 0.53 * y + 2.0).sin()) as f32
        };
        let (w, h) = (240, 160);
        let left = GrayImage::from_fn(w, h, |x, y| tex(x as f64, y as f64));
        // A left pixel (x, y) shows the plane point that the right camera sees at
        // x − d(y), so the right picture at (xr, y) shows texture position xr + d(y).
        let right = GrayImage::from_fn(w, h, |x, y| {
            let d = d0 + slope * (y as f64 - 80.0);
            tex(x as f64 + d, y as f64)
        });
        (left, right)
    }

    #[test]
    fn finds_the_disparity_and_slope_of_a_slanted_plane() {
        for slope in [-0.3, -0.1, 0.0, 0.15, 0.4] {
            let (l, r) = slanted_pair(20.3, slope);
            for h in [6, 10, 15] {
                let y = 80;
                let truth = 20.3;
                // Started half a pixel off, as a fronto-parallel fit leaves it.
                let f = fit_slanted(&l, &r, 120, y, y, h, truth + 0.5).expect("converges");
                assert!(
                    (f.disparity - truth).abs() < 0.02,
                    "slope {slope} h {h}: {} px",
                    f.disparity
                );
                assert!(
                    (f.slope_y - slope).abs() < 0.01,
                    "slope {slope}: {}",
                    f.slope_y
                );
                assert!(
                    f.slope_x.abs() < 0.01,
                    "slope {slope}: across {}",
                    f.slope_x
                );
            }
        }
    }

    #[test]
    fn confirms_a_slanted_plane_both_ways() {
        for slope in [-0.3, 0.0, 0.4] {
            let (l, r) = slanted_pair(20.3, slope);
            // Started where a dense map might put it, 0.6 px off.
            let (f, zncc) = confirm_slanted(&l, &r, 120, 80, 7, 20.9, 0.0, 60.0)
                .unwrap_or_else(|| panic!("slope {slope}: not confirmed"));
            assert!(
                (f.disparity - 20.3).abs() < 0.02,
                "slope {slope}: {}",
                f.disparity
            );
            assert!(
                f.sigma > 0.0 && f.sigma < 0.05,
                "slope {slope}: sigma {}",
                f.sigma
            );
            assert!(zncc > 0.95, "slope {slope}: {zncc}");
        }
    }

    #[test]
    fn refuses_a_pattern_that_repeats_within_the_search() {
        // Stripes 8 px apart: every eighth shift fits as well.
        let tex = |x: f64, y: f64| {
            (128.0 + 60.0 * (std::f64::consts::TAU * x / 8.0).sin() + 5.0 * (0.3 * y).sin()) as f32
        };
        let l = GrayImage::from_fn(240, 160, |x, y| tex(x as f64, y as f64));
        let r = GrayImage::from_fn(240, 160, |x, y| tex(x as f64 + 20.0, y as f64));
        assert!(fit_slanted(&l, &r, 120, 80, 80, 7, 20.3).is_some());
        assert!(confirm_slanted(&l, &r, 120, 80, 7, 20.3, 0.0, 60.0).is_none());
    }

    #[test]
    fn refuses_where_the_right_picture_shows_another_surface() {
        let (l, _) = slanted_pair(20.0, 0.0);
        let tex = |x: f64, y: f64| -> f32 {
            (128.0 + 50.0 * (0.29 * x - 0.17 * y).sin() + 30.0 * (0.61 * x + 0.37 * y).cos()) as f32
        };
        // A nearer object covers the right camera's view of the point.
        let (_, r) = slanted_pair(20.0, 0.0);
        let r = GrayImage::from_fn(240, 160, |x, y| {
            if (85..115).contains(&x) && (60..100).contains(&y) {
                tex(x as f64, y as f64)
            } else {
                r.get(x, y)
            }
        });
        assert!(confirm_slanted(&l, &r, 120, 80, 7, 20.0, 0.0, 60.0).is_none());
        // Uncovered, the same point is confirmed.
        let (_, r) = slanted_pair(20.0, 0.0);
        assert!(confirm_slanted(&l, &r, 120, 80, 7, 20.0, 0.0, 60.0).is_some());
    }

    #[test]
    fn refuses_windows_that_leave_the_picture() {
        let (l, r) = slanted_pair(20.0, 0.1);
        assert!(fit_slanted(&l, &r, 5, 80, 80, 6, 20.0).is_none());
        assert!(fit_slanted(&l, &r, 120, 155, 155, 6, 20.0).is_none());
        // The right samples would lie left of the picture.
        assert!(fit_slanted(&l, &r, 20, 80, 80, 6, 20.0).is_none());
    }
}
