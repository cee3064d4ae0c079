//! Per-pixel matching costs, one row of the `W × D` cost slice at a time.
//!
//! Rows are computed where they are needed rather than stored for the whole picture:
//! a census cost is one XOR and one `count_ones`, and not storing them keeps SGM's
//! memory to its one `u16` volume (whose first pass keeps each cost in 6 spare bits
//! for the second; see the `sgm` module). Rows are bytes, `np` (a multiple of 32) per
//! pixel.

use super::simd::{simd_fn, BYTES, LANES};
use super::DenseCost;
use crate::image::GrayImage;
use rayon::prelude::*;

/// Highest cost of any kind: 62 census bits; Birchfield–Tomasi is truncated here too.
pub(crate) const MAX_COST: u8 = 62;

/// The cost given to a disparity whose match would fall outside the right picture: a
/// little below that of unrelated patches (about half the census bits differ), so it
/// neither attracts nor repels and the aggregation carries the neighbours' disparity
/// into the left band that the right camera does not see.
pub(crate) const OUTSIDE_COST: u8 = 24;

/// Grey levels rounded to bytes: the datasets are 8-bit and census compares only order.
pub(crate) fn to_u8(img: &GrayImage) -> Vec<u8> {
    let src = img.as_slice();
    let mut out = vec![0u8; src.len()];
    out.par_chunks_mut(1 << 16)
        .zip(src.par_chunks(1 << 16))
        .for_each(|(o, s)| to_u8_chunk(s, o));
    out
}

simd_fn! {
    fn to_u8_chunk(src: &[f32], out: &mut [u8]) {
        for (o, &v) in out.iter_mut().zip(src) {
            let r = if v.is_nan() { 0.0 } else { v.round().clamp(0.0, 255.0) };
            // SAFETY: `r` is a whole number in 0..=255. The saturating `as` checks every
            // lane on its own and stays scalar; this conversion vectorises.
            *o = unsafe { r.to_int_unchecked::<i32>() } as u8;
        }
    }
}

/// Census half-window: 9 wide, 7 high (62 bits plus the centre).
const CR_X: usize = 4;
const CR_Y: usize = 3;

/// The 9×7 census transform: bit `k` is set when neighbour `k` is darker than the
/// centre. Borders replicate the edge pixels.
#[cfg(test)]
pub(crate) fn census(img: &[u8], w: usize, h: usize) -> Vec<u64> {
    census_window::<CR_X, CR_Y>(img, w, h, 0..h, 1)
}

/// Largest [`census_step`]: a 33 × 25 px reach, tried up to pictures upscaled 4×.
pub const MAX_CENSUS_STEP: usize = 4;

/// Pictures smaller than this keep [`census_step`] 1 whatever their detail: there
/// objects are few pixels across, and the wider reach fattens depth edges more than
/// it steadies the costs. A rendered 200 × 120 board before a wall, whose texture is
/// 2 px wide, gave 60 of 420 occluded px a wrong value with step 2 (31 with step 1); a
/// rectified 640 × 480 chessboard lost 6 of 54 corners to holes.
const MIN_WIDE_CENSUS_PX: usize = 1_000_000;

/// Pictures of this size get [`census_step`] 1 without being looked at: under
/// [`MIN_WIDE_CENSUS_PX`], or too narrow or short for the widest comparison.
pub(crate) fn always_step_1(w: usize, h: usize) -> bool {
    let reach = 2 * MAX_CENSUS_STEP;
    w * h < MIN_WIDE_CENSUS_PX || w <= 2 * reach || h <= 2 * reach
}

/// The spacing of the census neighbours that suits a picture: 1 for pictures sharp at
/// the pixel level, about `k` for pictures whose detail is `k` px wide (upscaled,
/// soft lenses, heavy demosaicing, as camera-resolution pictures often are). There a
/// 9 × 7 px census sees too little to tell neighbouring disparities apart, and the
/// map is speckled; spreading the same 62 comparisons over `k` times the reach costs
/// nothing extra. Motorcycle upscaled 2×, 3× and 4× gave bad-2 (filled) of
/// 7.10 / 11.18 / 16.96 % with step 1 and 6.55 / 10.45 / 14.46 % with the step chosen
/// here (2, 2, 3); on the shared pictures a step of 2 costs up to 1.6 points, and they
/// all get 1 (all are below [`MIN_WIDE_CENSUS_PX`] too, but the measure gives them 1
/// by itself).
///
/// The measure: `S(s)`, the mean squared difference of pixels `s` apart (rows and
/// columns) less twice the noise variance (Immerkær's estimate, so that noise does
/// not pass for detail). Detail `k` px wide makes differences grow almost in
/// proportion up to `s ≈ k`: `√(S(2s) / S(s))` is near 2 there and falls to 1.4–1.8
/// beyond (1.48–1.79 at `s = 1` on every picture of `../shared/data`, 1.85–1.95 on
/// the upscaled ones). The step is the first `s` where it is at most 1.82.
pub(crate) fn census_step(img: &[u8], w: usize, h: usize) -> usize {
    if always_step_1(w, h) {
        return 1;
    }
    let row = |y: usize| &img[y * w..(y + 1) * w];
    let lap: u64 = (1..h - 1)
        .into_par_iter()
        .map(|y| laplacian_abs_sum(row(y - 1), row(y), row(y + 1)))
        .sum();
    let sigma = (std::f64::consts::PI / 2.0).sqrt() / 6.0 * lap as f64 / ((w - 2) * (h - 2)) as f64;
    let detail = |s: usize| {
        let along: u64 = (0..h)
            .into_par_iter()
            .map(|y| squared_diff_sum(&row(y)[s..], &row(y)[..w - s]))
            .sum();
        let across: u64 = (0..h - s)
            .into_par_iter()
            .map(|y| squared_diff_sum(row(y + s), row(y)))
            .sum();
        let m = (along as f64 / ((w - s) * h) as f64 + across as f64 / (w * (h - s)) as f64) / 2.0;
        (m - 2.0 * sigma * sigma).max(1e-6)
    };
    // Each spacing once, and only as far as the answer needs (a sharp picture stops
    // at s = 1, which reads spacings 1 and 2).
    let mut known = [None; 2 * MAX_CENSUS_STEP + 1];
    let mut d = |s: usize| *known[s].get_or_insert_with(|| detail(s));
    (1..=MAX_CENSUS_STEP)
        .find(|&s| (d(2 * s) / d(s)).sqrt() <= 1.82)
        .unwrap_or(MAX_CENSUS_STEP)
}

simd_fn! {
    /// `Σ (a − b)²`.
    fn squared_diff_sum(a: &[u8], b: &[u8]) -> u64 {
        // Chunks of 4096 keep each partial sum within a `u32` (4096 · 255² < 2³²).
        a.chunks(4096)
            .zip(b.chunks(4096))
            .map(|(a, b)| {
                a.iter()
                    .zip(b)
                    .map(|(&x, &y)| {
                        let d = x as i32 - y as i32;
                        (d * d) as u32
                    })
                    .sum::<u32>() as u64
            })
            .sum()
    }
}

simd_fn! {
    /// `Σ |L|` over the inner pixels of row `mid`, `L` Immerkær's noise mask
    /// `[1 −2 1; −2 4 −2; 1 −2 1]`, which cancels any plane and most edges.
    fn laplacian_abs_sum(up: &[u8], mid: &[u8], down: &[u8]) -> u64 {
        let w = mid.len();
        let mut sum = 0u64;
        for x0 in (1..w - 1).step_by(4096) {
            let x1 = (x0 + 4096).min(w - 1);
            let mut part = 0u32;
            for x in x0..x1 {
                let p = |r: &[u8], i: usize| r[i] as i32;
                let edge = |r: &[u8]| p(r, x - 1) - 2 * p(r, x) + p(r, x + 1);
                part += (edge(up) - 2 * edge(mid) + edge(down)).unsigned_abs();
            }
            sum += part as u64;
        }
        sum
    }
}

/// The census transform of the rows `rows` over a `(2 RX + 1) × (2 RY + 1)` grid of
/// neighbours `step` px apart (at most 64 bits).
fn census_window<const RX: usize, const RY: usize>(
    img: &[u8],
    w: usize,
    h: usize,
    rows: std::ops::Range<usize>,
    step: usize,
) -> Vec<u64> {
    const { assert!((2 * RX + 1) * (2 * RY + 1) <= 65) };
    let (ex, ey) = (RX * step, RY * step);
    let pw = w + 2 * ex;
    let ph = rows.len() + 2 * ey;
    let mut padded = vec![0u8; pw * ph];
    for py in 0..ph {
        let sy = (rows.start + py).saturating_sub(ey).min(h - 1);
        let src = &img[sy * w..(sy + 1) * w];
        let dst = &mut padded[py * pw..(py + 1) * pw];
        dst[..ex].fill(src[0]);
        dst[ex..ex + w].copy_from_slice(src);
        dst[ex + w..].fill(src[w - 1]);
    }
    let mut out = vec![0u64; w * rows.len()];
    out.par_chunks_mut(w)
        .enumerate()
        .for_each(|(y, row)| census_row(&padded, pw, y, RX, RY, step, row));
    out
}

simd_fn! {
    /// Eight neighbours at a time are compared in byte lanes (32 per AVX2 register)
    /// into one byte plane each; the planes are then interleaved into the `u64`s in
    /// one pass.
    fn census_row(padded: &[u8], pw: usize, y: usize, rx: usize, ry: usize, step: usize, out: &mut [u64]) {
        let w = out.len();
        let centre = &padded[(y + ry * step) * pw + rx * step..][..w];
        let mut planes = vec![0u8; 8 * w];
        let offsets = (0..=2 * ry)
            .flat_map(|dy| (0..=2 * rx).map(move |dx| (dy, dx)))
            .filter(|&o| o != (ry, rx));
        for (k, (dy, dx)) in offsets.enumerate() {
            let nb = &padded[(y + dy * step) * pw + dx * step..][..w];
            let (plane, bit) = (&mut planes[(k / 8) * w..][..w], k % 8);
            if bit == 0 {
                for ((b, &n), &c) in plane.iter_mut().zip(nb).zip(centre) {
                    *b = (n < c) as u8;
                }
            } else {
                for ((b, &n), &c) in plane.iter_mut().zip(nb).zip(centre) {
                    *b |= ((n < c) as u8) << bit;
                }
            }
        }
        let p: [&[u8]; 8] = std::array::from_fn(|g| &planes[g * w..(g + 1) * w]);
        for (x, o) in out.iter_mut().enumerate() {
            *o = u64::from_le_bytes([p[0][x], p[1][x], p[2][x], p[3][x], p[4][x], p[5][x], p[6][x], p[7][x]]);
        }
    }
}

/// Everything needed to produce cost rows of one pair for one disparity range.
pub(crate) struct CostSource {
    pub(crate) w: usize,
    pub(crate) min_disp: i32,
    pub(crate) nd: usize,
    /// `nd` rounded up to whole byte chunks (32): the stride of a pixel in cost rows
    /// and in SGM's path buffers.
    pub(crate) np: usize,
    /// `nd` rounded up to whole `u16` chunks (16): the stride of SGM's volume, which
    /// is thus at most `W·H·(D + 15)·2` bytes.
    pub(crate) np16: usize,
    /// The first row held: costs exist for rows `y0 .. y0 + rows`.
    y0: usize,
    kind: Kind,
}

enum Kind {
    /// Left census, and right census with each row reversed so that the right pixels
    /// `x − d` for increasing `d` are contiguous and increasing.
    Census { left: Vec<u64>, right_rev: Vec<u64> },
    /// Grey level, and the min and max of the half-pixel interpolants around it, for
    /// the left picture and the row-reversed right one.
    Bt {
        left: [Vec<u8>; 3],
        right_rev: [Vec<u8>; 3],
    },
}

impl CostSource {
    pub(crate) fn new(
        kind: DenseCost,
        left: &[u8],
        right: &[u8],
        w: usize,
        h: usize,
        min_disp: i32,
        nd: usize,
    ) -> Self {
        Self::rows(kind, left, right, w, h, min_disp, nd, 0..h, 1)
    }

    /// A source of the rows `rows` only (census transforms take 16 bytes a pixel, so
    /// SGM's strips make theirs as they go).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn rows(
        kind: DenseCost,
        left: &[u8],
        right: &[u8],
        w: usize,
        h: usize,
        min_disp: i32,
        nd: usize,
        rows: std::ops::Range<usize>,
        census_step: usize,
    ) -> Self {
        let y0 = rows.start;
        let reverse_rows = |v: &mut [u64]| v.chunks_mut(w).for_each(|r| r.reverse());
        let kind = match kind {
            DenseCost::Census => {
                let c = |img| census_window::<CR_X, CR_Y>(img, w, h, rows.clone(), census_step);
                let (left, mut right_rev) = rayon::join(|| c(left), || c(right));
                reverse_rows(&mut right_rev);
                Kind::Census { left, right_rev }
            }
            DenseCost::BirchfieldTomasi => {
                let part = |img: &[u8]| img[rows.start * w..rows.end * w].to_vec();
                let (left, right) = (part(left), part(right));
                let mut r = bt_planes(&right, w);
                for plane in &mut r {
                    plane.chunks_mut(w).for_each(|row| row.reverse());
                }
                Kind::Bt {
                    left: bt_planes(&left, w),
                    right_rev: r,
                }
            }
        };
        CostSource {
            w,
            min_disp,
            nd,
            np: nd.div_ceil(BYTES) * BYTES,
            np16: nd.div_ceil(LANES) * LANES,
            y0,
            kind,
        }
    }

    /// A cost row buffer whose padding lanes (`nd..np` of each pixel) hold `pad`.
    pub(crate) fn new_row(&self, pad: u8) -> Vec<u8> {
        let mut v = vec![0u8; self.w * self.np];
        for px in v.chunks_exact_mut(self.np) {
            px[self.nd..].fill(pad);
        }
        v
    }

    /// Costs of row `y`, `out[x·np + k]` for disparity `min_disp + k`, `k < nd`; the
    /// padding lanes are left as they are.
    pub(crate) fn row(&self, y: usize, out: &mut [u8]) {
        let (w, nd, np) = (self.w, self.nd, self.np);
        match &self.kind {
            Kind::Census { left, right_rev } => {
                let y = y - self.y0;
                census_cost_row(
                    &left[y * w..(y + 1) * w],
                    &right_rev[y * w..(y + 1) * w],
                    self.min_disp,
                    nd,
                    np,
                    out,
                )
            }
            Kind::Bt { left, right_rev } => {
                let y = y - self.y0;
                let r = y * w..(y + 1) * w;
                bt_cost_row(
                    &left[0][r.clone()],
                    &left[1][r.clone()],
                    &left[2][r.clone()],
                    &right_rev[0][r.clone()],
                    &right_rev[1][r.clone()],
                    &right_rev[2][r],
                    self.min_disp,
                    nd,
                    np,
                    out,
                )
            }
        }
    }
}

/// The disparity indices `k` whose right pixel `x − min_disp − k` lies in `0..w`.
#[inline(always)]
pub(crate) fn inside(x: usize, w: usize, min_disp: i32, nd: usize) -> (usize, usize) {
    let base = x as i64 - min_disp as i64; // right pixel of k = 0
    let lo = (base - w as i64 + 1).clamp(0, nd as i64) as usize;
    let hi = (base + 1).clamp(0, nd as i64) as usize;
    (lo, hi.max(lo))
}

simd_fn! {
    fn census_cost_row(left: &[u64], right_rev: &[u64], min_disp: i32, nd: usize, np: usize, out: &mut [u8]) {
        let w = left.len();
        for (x, (o, &cl)) in out.chunks_exact_mut(np).zip(left).enumerate() {
            let (lo, hi) = inside(x, w, min_disp, nd);
            // Both are empty away from the picture's sides: skip the `memset` calls.
            if lo > 0 {
                o[..lo].fill(OUTSIDE_COST);
            }
            if hi < nd {
                o[hi..nd].fill(OUTSIDE_COST);
            }
            if hi > lo {
                // right pixel x − min_disp − k is reversed index w − 1 − x + min_disp + k
                let j0 = (w as i64 - 1 - x as i64 + min_disp as i64 + lo as i64) as usize;
                let r = &right_rev[j0..j0 + (hi - lo)];
                for (c, &cr) in o[lo..hi].iter_mut().zip(r) {
                    *c = (cl ^ cr).count_ones() as u8;
                }
            }
        }
    }
}

/// Grey level, min and max of `{I(x − ½), I(x), I(x + ½)}` (linear interpolation).
fn bt_planes(img: &[u8], w: usize) -> [Vec<u8>; 3] {
    let mut lo = vec![0u8; img.len()];
    let mut hi = vec![0u8; img.len()];
    for ((row, lo), hi) in img.chunks(w).zip(lo.chunks_mut(w)).zip(hi.chunks_mut(w)) {
        for x in 0..w {
            let c = row[x] as u16;
            let a = (c + row[x.saturating_sub(1)] as u16) / 2;
            let b = (c + row[(x + 1).min(w - 1)] as u16) / 2;
            lo[x] = c.min(a).min(b) as u8;
            hi[x] = c.max(a).max(b) as u8;
        }
    }
    [img.to_vec(), lo, hi]
}

simd_fn! {
    fn bt_cost_row(
        l: &[u8], l_lo: &[u8], l_hi: &[u8],
        r: &[u8], r_lo: &[u8], r_hi: &[u8],
        min_disp: i32, nd: usize, np: usize, out: &mut [u8],
    ) {
        let w = l.len();
        for (x, o) in out.chunks_exact_mut(np).enumerate() {
            let (lo, hi) = inside(x, w, min_disp, nd);
            // Both are empty away from the picture's sides: skip the `memset` calls.
            if lo > 0 {
                o[..lo].fill(OUTSIDE_COST);
            }
            if hi < nd {
                o[hi..nd].fill(OUTSIDE_COST);
            }
            if hi > lo {
                let j0 = (w as i64 - 1 - x as i64 + min_disp as i64 + lo as i64) as usize;
                let n = hi - lo;
                let (il, il_lo, il_hi) = (l[x], l_lo[x], l_hi[x]);
                let rr = &r[j0..j0 + n];
                let rlo = &r_lo[j0..j0 + n];
                let rhi = &r_hi[j0..j0 + n];
                for (i, c) in o[lo..hi].iter_mut().enumerate() {
                    let d_lr = il.saturating_sub(rhi[i]).max(rlo[i].saturating_sub(il));
                    let d_rl = rr[i].saturating_sub(il_hi).max(il_lo.saturating_sub(rr[i]));
                    *c = d_lr.min(d_rl).min(MAX_COST);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grey_bytes_round_and_clamp() {
        // Every rounding case on both sides of each limit, NaN and the infinities,
        // in a picture long enough for the vector body and its tail.
        let mut v: Vec<f32> = vec![f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.5, -0.49];
        v.extend((0..1100).map(|i| i as f32 * 0.25 - 5.0));
        v.extend([254.49, 254.5, 255.49, 255.5, 1e9, -1e9]);
        let img = GrayImage::from_vec(v.len(), 1, v.clone()).unwrap();
        let want: Vec<u8> = v
            .iter()
            .map(|&x| {
                if x.is_nan() {
                    0
                } else {
                    x.round().clamp(0.0, 255.0) as u8
                }
            })
            .collect();
        assert_eq!(to_u8(&img), want);
    }

    #[test]
    fn census_bits_and_costs() {
        // A single bright pixel: its census has no darker... all 62 neighbours darker.
        let (w, h) = (12, 9);
        let mut img = vec![10u8; w * h];
        img[4 * w + 6] = 200;
        let c = census(&img, w, h);
        assert_eq!(c[4 * w + 6].count_ones(), 62);
        assert_eq!(
            c[4 * w + 5].count_ones(),
            0,
            "the bright neighbour is not darker"
        );
        // Identical pictures: cost 0 at disparity 0, outside cost where x − d < 0.
        let src = CostSource::new(DenseCost::Census, &img, &img, w, h, 0, 4);
        let mut row = src.new_row(99);
        assert_eq!(src.np, 32);
        src.row(4, &mut row);
        assert_eq!(row[31], 99, "padding lanes are kept");
        let row: Vec<u8> = row.chunks(32).flat_map(|p| p[..4].to_vec()).collect();
        let o = OUTSIDE_COST;
        assert_eq!(&row[0..4], &[0, o, o, o]);
        assert_eq!(row[6 * 4], 0);
        assert_eq!(row[6 * 4 + 1], 62, "bright centre vs its dark neighbour");
    }

    #[test]
    fn census_matches_its_definition() {
        // Bit k of each pixel against the k-th neighbour in row-major order (the centre
        // skipped), edges replicated, for every spacing and a strip of rows, on a
        // width that leaves a vector tail.
        let (w, h) = (45, 23);
        let img = lattice(w, h, 2, 30.0, 7);
        let at = |x: i64, y: i64| {
            img[y.clamp(0, h as i64 - 1) as usize * w + x.clamp(0, w as i64 - 1) as usize]
        };
        for step in 1..=MAX_CENSUS_STEP {
            let rows = 5..17;
            let got = census_window::<CR_X, CR_Y>(&img, w, h, rows.clone(), step);
            for (i, y) in rows.enumerate() {
                for x in 0..w {
                    let c = at(x as i64, y as i64);
                    let mut want = 0u64;
                    let mut k = 0;
                    for dy in -(CR_Y as i64)..=CR_Y as i64 {
                        for dx in -(CR_X as i64)..=CR_X as i64 {
                            if (dx, dy) == (0, 0) {
                                continue;
                            }
                            let s = step as i64;
                            want |= ((at(x as i64 + dx * s, y as i64 + dy * s) < c) as u64) << k;
                            k += 1;
                        }
                    }
                    assert_eq!(got[i * w + x], want, "step {step}, pixel ({x}, {y})");
                }
            }
        }
    }

    /// A `w × h` picture of random grey levels on a lattice `k` px apart, bilinear in
    /// between (detail `k` px wide), plus uniform noise of ± `noise` grey levels.
    fn lattice(w: usize, h: usize, k: usize, noise: f64, seed: u64) -> Vec<u8> {
        let mut state = seed;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (lw, lh) = (w / k + 2, h / k + 2);
        let grid: Vec<f64> = (0..lw * lh).map(|_| 40.0 + 170.0 * next()).collect();
        let mut img = vec![0u8; w * h];
        for y in 0..h {
            for x in 0..w {
                let (gx, gy) = (x as f64 / k as f64, y as f64 / k as f64);
                let (x0, y0) = (gx as usize, gy as usize);
                let (ax, ay) = (gx - x0 as f64, gy - y0 as f64);
                let g = |i: usize, j: usize| grid[j * lw + i];
                let v = (g(x0, y0) * (1.0 - ax) + g(x0 + 1, y0) * ax) * (1.0 - ay)
                    + (g(x0, y0 + 1) * (1.0 - ax) + g(x0 + 1, y0 + 1) * ax) * ay;
                img[y * w + x] = (v + noise * (2.0 * next() - 1.0)).round().clamp(0.0, 255.0) as u8;
            }
        }
        img
    }

    #[test]
    fn census_step_needs_wide_detail_and_a_megapixel() {
        // Random grey levels k px apart, bilinear between them, get steps that grow
        // with k (a lattice's differences stop growing sooner than those of a natural
        // picture upscaled k×, so the steps are below k). Pixel-sized detail gets 1.
        let (w, h) = (1200, 900);
        let steps: Vec<usize> = [1, 3, 6, 9]
            .map(|k| census_step(&lattice(w, h, k, 0.0, 3), w, h))
            .to_vec();
        assert_eq!(steps, [1, 1, 2, 3]);
        // Noise does not pass for detail, nor hide it.
        assert_eq!(census_step(&lattice(w, h, 1, 8.0, 4), w, h), 1);
        assert_eq!(census_step(&lattice(w, h, 9, 4.0, 4), w, h), 3);
        // The same soft detail in a picture under a megapixel keeps step 1.
        let soft = lattice(w, h, 9, 0.0, 3);
        let part: Vec<u8> = soft.chunks(w).flat_map(|r| r[..1000].to_vec()).collect();
        assert_eq!(census_step(&part, 1000, h), 1);
    }

    #[test]
    fn inside_range() {
        assert_eq!(inside(0, 10, 0, 4), (0, 1));
        assert_eq!(inside(5, 10, 0, 4), (0, 4));
        // negative disparities: x − d may pass the right edge
        assert_eq!(inside(9, 10, -2, 4), (2, 4));
        assert_eq!(inside(0, 10, 3, 4), (0, 0));
    }
}
