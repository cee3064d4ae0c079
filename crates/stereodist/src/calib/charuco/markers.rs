//! ArUco markers in a picture, and the ChArUco corners between them.

use super::{CharucoBoard, Dictionary};
use crate::calib::refine_corner;
use crate::image::GrayImage;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// One marker found: its id and its corners in the picture (px), top-left, top-right,
/// bottom-right, bottom-left as printed.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// The dictionary's id.
    pub id: usize,
    /// Corners, px.
    pub corners: [[f64; 2]; 4],
    /// Bits that differed from the dictionary's code (corrected).
    pub bit_errors: u32,
}

/// A pixel is dark when this many grey levels below its neighbourhood's mean (OpenCV's
/// `adaptiveThreshConstant`).
const THRESHOLD_OFFSET: f32 = 7.0;

/// Sides of the neighbourhoods thresholded against, px: a narrow one keeps small
/// markers apart from their squares, a wide one keeps large markers' borders whole.
const WINDOWS_PX: [usize; 2] = [15, 41];

/// A candidate's sides must be this long, px: shorter and the cells of a 7×7 marker
/// are under two pixels.
const MIN_SIDE_PX: f64 = 12.0;

/// Outline points may stray this share of the quadrilateral's mean side from it
/// (rounded corners from blur, pixel steps).
const OUTLINE_TOLERANCE: f64 = 0.06;

/// Border cells read white allowed, as a share of the border's cells (OpenCV's
/// `maxErroneousBitsInBorderRate` is 0.35; a ChArUco marker's border is printed).
const BORDER_ERROR_RATE: f64 = 0.2;

/// The markers of `dict` in `image`; a marker found twice (a stray copy) is dropped.
pub fn detect_markers(image: &GrayImage, dict: &Dictionary) -> Vec<Marker> {
    let (w, h) = (image.width(), image.height());
    let integral = Integral::new(image);
    let mut found: Vec<Marker> = Vec::new();
    for win in WINDOWS_PX {
        let dark = threshold(image, &integral, win);
        for quad in quads(&dark, w, h) {
            if let Some(m) = decode(image, &quad, dict) {
                let centre = mean4(&m.corners);
                let dup = found.iter().position(|f| f.id == m.id);
                match dup {
                    Some(i) if dist(mean4(&found[i].corners), centre) < side(&m.corners) => {
                        if m.bit_errors < found[i].bit_errors {
                            found[i] = m;
                        }
                    }
                    Some(_) => found.push(m),
                    None => found.push(m),
                }
            }
        }
    }
    // Two markers of one id far apart: neither can be trusted.
    let mut keep = vec![true; found.len()];
    for i in 0..found.len() {
        for j in i + 1..found.len() {
            if found[i].id == found[j].id {
                keep[i] = false;
                keep[j] = false;
            }
        }
    }
    let mut out: Vec<Marker> = found
        .into_iter()
        .zip(keep)
        .filter_map(|(m, k)| k.then_some(m))
        .collect();
    out.sort_by_key(|m| m.id);
    out
}

struct Integral {
    w: usize,
    sum: Vec<f64>,
}

impl Integral {
    fn new(image: &GrayImage) -> Self {
        let (w, h) = (image.width(), image.height());
        let mut sum = vec![0.0; (w + 1) * (h + 1)];
        for y in 0..h {
            let mut row = 0.0;
            let src = image.row(y);
            for x in 0..w {
                row += src[x] as f64;
                sum[(y + 1) * (w + 1) + x + 1] = sum[y * (w + 1) + x + 1] + row;
            }
        }
        Integral { w, sum }
    }

    /// Mean over `[x0, x1) × [y0, y1)`.
    fn mean(&self, x0: usize, y0: usize, x1: usize, y1: usize) -> f32 {
        let s = |x: usize, y: usize| self.sum[y * (self.w + 1) + x];
        let n = ((x1 - x0) * (y1 - y0)) as f64;
        ((s(x1, y1) - s(x0, y1) - s(x1, y0) + s(x0, y0)) / n) as f32
    }
}

fn threshold(image: &GrayImage, integral: &Integral, win: usize) -> Vec<bool> {
    let (w, h) = (image.width(), image.height());
    let r = win / 2;
    let mut out = vec![false; w * h];
    for y in 0..h {
        let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(h));
        let row = image.row(y);
        for x in 0..w {
            let (x0, x1) = (x.saturating_sub(r), (x + r + 1).min(w));
            out[y * w + x] = row[x] < integral.mean(x0, y0, x1, y1) - THRESHOLD_OFFSET;
        }
    }
    out
}

/// Quadrilaterals (corners in the picture's clockwise order, `y` down) outlining dark
/// 4-connected regions.
fn quads(dark: &[bool], w: usize, h: usize) -> Vec<[[f64; 2]; 4]> {
    let mut label = vec![false; w * h];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    let max_pixels = w * h / 4;
    for start in 0..w * h {
        if !dark[start] || label[start] {
            continue;
        }
        label[start] = true;
        stack.push(start);
        // The region's leftmost and rightmost pixel in each row it spans.
        let mut rows: std::collections::BTreeMap<usize, (usize, usize)> = Default::default();
        let mut n = 0usize;
        let mut touches_edge = false;
        while let Some(p) = stack.pop() {
            n += 1;
            let (x, y) = (p % w, p / w);
            if x == 0 || y == 0 || x == w - 1 || y == h - 1 {
                touches_edge = true;
            }
            let e = rows.entry(y).or_insert((x, x));
            e.0 = e.0.min(x);
            e.1 = e.1.max(x);
            let mut visit = |q: usize| {
                if dark[q] && !label[q] {
                    label[q] = true;
                    stack.push(q);
                }
            };
            if x > 0 {
                visit(p - 1);
            }
            if x + 1 < w {
                visit(p + 1);
            }
            if y > 0 {
                visit(p - w);
            }
            if y + 1 < h {
                visit(p + w);
            }
        }
        let min_px = (MIN_SIDE_PX * MIN_SIDE_PX * 0.3) as usize;
        if touches_edge || n < min_px || n > max_pixels {
            continue;
        }
        let mut pts = Vec::with_capacity(rows.len() * 4);
        for (&y, &(x0, x1)) in &rows {
            let (yt, yb) = (y as f64 - 0.5, y as f64 + 0.5);
            pts.push([x0 as f64 - 0.5, yt]);
            pts.push([x0 as f64 - 0.5, yb]);
            pts.push([x1 as f64 + 0.5, yt]);
            pts.push([x1 as f64 + 0.5, yb]);
        }
        let hull = convex_hull(pts);
        if let Some(q) = quad_of(&hull) {
            out.push(q);
        }
    }
    out
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn mean4(q: &[[f64; 2]; 4]) -> [f64; 2] {
    [
        q.iter().map(|p| p[0]).sum::<f64>() / 4.0,
        q.iter().map(|p| p[1]).sum::<f64>() / 4.0,
    ]
}

fn side(q: &[[f64; 2]; 4]) -> f64 {
    (0..4).map(|i| dist(q[i], q[(i + 1) % 4])).sum::<f64>() / 4.0
}

/// Andrew's monotone chain, counter-clockwise in `x`-right `y`-up terms.
fn convex_hull(mut pts: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let mut lower: Vec<[f64; 2]> = Vec::new();
    for &p in &pts {
        while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], p) <= 0.0 {
            lower.pop();
        }
        lower.push(p);
    }
    let mut upper: Vec<[f64; 2]> = Vec::new();
    for &p in pts.iter().rev() {
        while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], p) <= 0.0 {
            upper.pop();
        }
        upper.push(p);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

fn seg_dist(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0);
    dist(p, [a[0] + t * dx, a[1] + t * dy])
}

/// The hull's four corners when it is a quadrilateral: the two farthest-apart points,
/// then the farthest from their line on either side; every hull point must lie near an
/// edge and every side be long enough.
fn quad_of(hull: &[[f64; 2]]) -> Option<[[f64; 2]; 4]> {
    if hull.len() < 4 {
        return None;
    }
    let mut best = (0.0, 0, 0);
    for i in 0..hull.len() {
        for j in i + 1..hull.len() {
            let d = dist(hull[i], hull[j]);
            if d > best.0 {
                best = (d, i, j);
            }
        }
    }
    let (a, c) = (hull[best.1], hull[best.2]);
    let (mut bp, mut bn) = ((0.0, a), (0.0, a));
    for &p in hull {
        let s = cross(a, c, p);
        if s > bp.0 {
            bp = (s, p);
        }
        if s < bn.0 {
            bn = (s, p);
        }
    }
    // `cross > 0` is clockwise on screen (y down): a → c → (that side) runs the wrong
    // way, so the clockwise order is a, bn, c, bp.
    let q = [a, bn.1, c, bp.1];
    let s = side(&q);
    if (0..4).any(|i| dist(q[i], q[(i + 1) % 4]) < MIN_SIDE_PX) {
        return None;
    }
    let tol = (OUTLINE_TOLERANCE * s).max(1.5);
    let near = |p: &[f64; 2]| (0..4).any(|i| seg_dist(*p, q[i], q[(i + 1) % 4]) <= tol);
    if !hull.iter().all(near) {
        return None;
    }
    // Convex, and clockwise on screen.
    if (0..4).any(|i| cross(q[i], q[(i + 1) % 4], q[(i + 2) % 4]) <= 0.0) {
        return None;
    }
    Some(q)
}

/// The homography taking `from[i]` to `to[i]` (four points, no three collinear).
pub(super) fn homography4(from: &[[f64; 2]; 4], to: &[[f64; 2]; 4]) -> Option<Matrix3<f64>> {
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut b = SVector::<f64, 8>::zeros();
    for i in 0..4 {
        let ([x, y], [u, v]) = (from[i], to[i]);
        let r = 2 * i;
        a.row_mut(r)
            .copy_from_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y]);
        a.row_mut(r + 1)
            .copy_from_slice(&[0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y]);
        b[r] = u;
        b[r + 1] = v;
    }
    let hv = a.lu().solve(&b)?;
    let m = Matrix3::new(hv[0], hv[1], hv[2], hv[3], hv[4], hv[5], hv[6], hv[7], 1.0);
    m.iter().all(|v| v.is_finite()).then_some(m)
}

pub(super) fn apply(h: &Matrix3<f64>, p: [f64; 2]) -> Option<[f64; 2]> {
    let q = h * Vector3::new(p[0], p[1], 1.0);
    (q.z.abs() > 1e-12).then(|| [q.x / q.z, q.y / q.z])
}

/// The marker outlined by `quad`, if its border is black and its bits a marker of
/// `dict` in some turn.
fn decode(image: &GrayImage, quad: &[[f64; 2]; 4], dict: &Dictionary) -> Option<Marker> {
    let n = dict.marker_bits;
    let g = n + 2;
    let gf = g as f64;
    let unit = [[0.0, 0.0], [gf, 0.0], [gf, gf], [0.0, gf]];
    let h = homography4(&unit, quad)?;
    let sample = |u: f64, v: f64| -> Option<f64> {
        let p = apply(&h, [u, v])?;
        let inside = p[0] >= 0.0
            && p[1] >= 0.0
            && p[0] <= (image.width() - 1) as f64
            && p[1] <= (image.height() - 1) as f64;
        inside.then(|| image.sample(p[0], p[1]) as f64)
    };
    // Each cell: the mean of 3×3 samples over its middle half.
    let mut cells = vec![0.0; g * g];
    for cy in 0..g {
        for cx in 0..g {
            let mut s = 0.0;
            for j in 0..3 {
                for i in 0..3 {
                    let u = cx as f64 + 0.25 + 0.25 * i as f64;
                    let v = cy as f64 + 0.25 + 0.25 * j as f64;
                    s += sample(u, v)?;
                }
            }
            cells[cy * g + cx] = s / 9.0;
        }
    }
    // White: the paper just outside the border, a third of a cell out.
    let mut white = Vec::new();
    for k in 0..g {
        let t = k as f64 + 0.5;
        for (u, v) in [(t, -0.35), (t, gf + 0.35), (-0.35, t), (gf + 0.35, t)] {
            white.push(sample(u, v)?);
        }
    }
    white.sort_by(f64::total_cmp);
    let white = white[white.len() / 2];
    let border: Vec<usize> = (0..g * g)
        .filter(|&i| {
            let (x, y) = (i % g, i / g);
            x == 0 || y == 0 || x == g - 1 || y == g - 1
        })
        .collect();
    let mut bvals: Vec<f64> = border.iter().map(|&i| cells[i]).collect();
    bvals.sort_by(f64::total_cmp);
    let black = bvals[bvals.len() / 2];
    if white - black < 20.0 {
        return None;
    }
    let thr = 0.5 * (white + black);
    let border_errors = border.iter().filter(|&&i| cells[i] > thr).count();
    if border_errors as f64 > BORDER_ERROR_RATE * border.len() as f64 {
        return None;
    }
    let bit = |r: usize, c: usize| cells[(r + 1) * g + c + 1] > thr;
    // Turn k reads the marker with its top-left at quad corner k.
    let mut best: Option<(u32, usize, usize)> = None;
    for k in 0..4 {
        let mut code = 0u64;
        for r in 0..n {
            for c in 0..n {
                // The cell at marker (r, c) when the marker's top-left is quad corner k:
                // each turn moves the top-left one corner clockwise.
                let (rr, cc) = match k {
                    0 => (r, c),
                    1 => (c, n - 1 - r),
                    2 => (n - 1 - r, n - 1 - c),
                    _ => (n - 1 - c, r),
                };
                code = (code << 1) | bit(rr, cc) as u64;
            }
        }
        for (id, &m) in dict.codes().iter().enumerate() {
            let e = (m ^ code).count_ones();
            if best.is_none_or(|b| e < b.0) {
                best = Some((e, id, k));
            }
        }
    }
    let (e, id, k) = best?;
    if e > dict.max_correction_bits {
        return None;
    }
    Some(Marker {
        id,
        corners: [
            quad[k],
            quad[(k + 1) % 4],
            quad[(k + 2) % 4],
            quad[(k + 3) % 4],
        ],
        bit_errors: e,
    })
}

/// Largest refinement window, half side, px.
const MAX_HALF_WINDOW_PX: usize = 10;

/// The board's inner corners next to a found marker: predicted through the found
/// neighbours' homographies, refined with a window clear of the markers' edges, kept
/// when the refinement stays near the prediction.
pub fn interpolate_corners(
    image: &GrayImage,
    board: &CharucoBoard,
    markers: &[Marker],
) -> (Vec<usize>, Vec<[f64; 2]>) {
    let homs: Vec<(usize, Matrix3<f64>)> = markers
        .iter()
        .filter_map(|m| Some((m.id, homography4(&board.marker_corners(m.id), &m.corners)?)))
        .collect();
    let hom_of = |id: usize| homs.iter().find(|h| h.0 == id).map(|h| &h.1);
    let margin = (board.square_m - board.marker_m) / 2.0;
    let mut ids = Vec::new();
    let mut out = Vec::new();
    let per = board.cols - 1;
    for id in 0..board.n_corners() {
        let (cx, cy) = (id % per, id / per);
        let c = board.corner(id);
        let mut preds = Vec::new();
        let mut half = f64::INFINITY;
        for (sx, sy) in [(cx, cy), (cx + 1, cy), (cx, cy + 1), (cx + 1, cy + 1)] {
            let Some(h) = board.marker_at(sx, sy).and_then(hom_of) else {
                continue;
            };
            let Some(p) = apply(h, c) else { continue };
            // The window's half side: under the image distance to the nearest marker
            // edge, so the refinement sees only the four squares' edges.
            for (dx, dy) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
                if let Some(q) = apply(h, [c[0] + dx * margin, c[1] + dy * margin]) {
                    half = half.min(dist(p, q));
                }
            }
            preds.push(p);
        }
        if preds.is_empty() {
            continue;
        }
        let p = [
            preds.iter().map(|q| q[0]).sum::<f64>() / preds.len() as f64,
            preds.iter().map(|q| q[1]).sum::<f64>() / preds.len() as f64,
        ];
        let hw = ((half - 1.5).floor() as usize).clamp(2, MAX_HALF_WINDOW_PX);
        let Some(q) = refine_corner(image, p, hw).and_then(|q| refine_on_grid(image, q, hw)) else {
            continue;
        };
        if dist(p, q) > 0.5 * hw as f64 + 1.0 {
            continue;
        }
        ids.push(id);
        out.push(q);
    }
    (ids, out)
}

/// The saddle point near `start` as [`refine_corner`] finds it, but from the gradients
/// at whole pixels (no interpolation, whose smoothing depends on the fractional offset
/// and biases the point by some hundredths of a pixel), weighted by a Gaussian about the current
/// estimate.
fn refine_on_grid(image: &GrayImage, start: [f64; 2], hw: usize) -> Option<[f64; 2]> {
    let (w, h) = (image.width() as i64, image.height() as i64);
    let r = hw as i64;
    let sigma2 = (hw * hw) as f64;
    let mut q = start;
    for _ in 0..20 {
        let (x0, y0) = (q[0].round() as i64, q[1].round() as i64);
        if x0 - r - 1 < 0 || y0 - r - 1 < 0 || x0 + r + 1 >= w || y0 + r + 1 >= h {
            return None;
        }
        let (mut a, mut b, mut c, mut bx, mut by) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let px = |x: i64, y: i64| image.get(x as usize, y as usize) as f64;
        for y in y0 - r..=y0 + r {
            for x in x0 - r..=x0 + r {
                let (fx, fy) = (x as f64, y as f64);
                let d2 = (fx - q[0]).powi(2) + (fy - q[1]).powi(2);
                let wgt = (-d2 / sigma2).exp();
                let gx = 0.5 * (px(x + 1, y) - px(x - 1, y));
                let gy = 0.5 * (px(x, y + 1) - px(x, y - 1));
                let (gxx, gxy, gyy) = (wgt * gx * gx, wgt * gx * gy, wgt * gy * gy);
                a += gxx;
                b += gxy;
                c += gyy;
                bx += gxx * fx + gxy * fy;
                by += gxy * fx + gyy * fy;
            }
        }
        let det = a * c - b * b;
        if det.is_nan() || det.abs() <= 1e-9 * (a * c).max(1e-300) {
            return None;
        }
        let next = [(c * bx - b * by) / det, (a * by - b * bx) / det];
        let moved = dist(next, q);
        q = next;
        if dist(q, start) > hw as f64 {
            return None;
        }
        if moved < 0.001 {
            break;
        }
    }
    Some(q)
}
