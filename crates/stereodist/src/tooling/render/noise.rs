//! Noise functions and texture sampling.

use super::*;

// Noise functions.

/// SplitMix64: a tiny, well-mixed generator, enough for seeds and sensor noise.
pub(super) fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    mix64(*state)
}

pub(super) fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform number in [0, 1).
pub(super) fn unit(bits: u64) -> f64 {
    (bits >> 11) as f64 / (1u64 << 53) as f64
}

#[inline]
pub(super) fn hash2(ix: i32, iy: i32, seed: u32) -> u32 {
    let mut h =
        (ix as u32).wrapping_mul(0x8da6_b343) ^ (iy as u32).wrapping_mul(0xd816_3841) ^ seed;
    h ^= h >> 16;
    h = h.wrapping_mul(0x7feb_352d);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846c_a68b);
    h ^= h >> 16;
    h
}

/// 16 unit gradients, evenly spread and rotated off the lattice axes.
pub(super) const GRADIENTS: [(f32, f32); 16] = {
    // cos/sin of (k + 0.5)·22.5°, written out because const trigonometry isn't stable.
    const C: [f32; 4] = [0.980_785_3, 0.831_469_6, 0.555_570_2, 0.195_090_32];
    [
        (C[0], C[3]),
        (C[1], C[2]),
        (C[2], C[1]),
        (C[3], C[0]),
        (-C[3], C[0]),
        (-C[2], C[1]),
        (-C[1], C[2]),
        (-C[0], C[3]),
        (-C[0], -C[3]),
        (-C[1], -C[2]),
        (-C[2], -C[1]),
        (-C[3], -C[0]),
        (C[3], -C[0]),
        (C[2], -C[1]),
        (C[1], -C[2]),
        (C[0], -C[3]),
    ]
};

/// RMS of [`gradient_noise`] over the plane (measured; see the unit tests).
pub(super) const GRADIENT_NOISE_RMS: f64 = 0.304;

/// 2-D gradient noise in [−1, 1]: smooth (C² fade), zero at the lattice points.
#[inline(always)]
pub(super) fn gradient_noise(x: f64, y: f64, seed: u32) -> f32 {
    let (ix, fx) = floor_split(x);
    let (iy, fy) = floor_split(y);
    // The extreme of 2-D gradient noise with unit gradients is √½.
    interpolate_cell(&cell_gradients(ix, iy, seed), fx, fy) * std::f32::consts::SQRT_2
}

/// The gradients at the four corners of lattice cell `(ix, iy)`.
#[inline(always)]
pub(super) fn cell_gradients(ix: i32, iy: i32, seed: u32) -> [(f32, f32); 4] {
    let g = |i: i32, j: i32| {
        GRADIENTS[(hash2(ix.wrapping_add(i), iy.wrapping_add(j), seed) & 15) as usize]
    };
    [g(0, 0), g(1, 0), g(0, 1), g(1, 1)]
}

/// Gradient noise inside one cell, at fractional position `(fx, fy)`.
#[inline(always)]
pub(super) fn interpolate_cell(g: &[(f32, f32); 4], fx: f32, fy: f32) -> f32 {
    let n00 = g[0].0 * fx + g[0].1 * fy;
    let n10 = g[1].0 * (fx - 1.0) + g[1].1 * fy;
    let n01 = g[2].0 * fx + g[2].1 * (fy - 1.0);
    let n11 = g[3].0 * (fx - 1.0) + g[3].1 * (fy - 1.0);
    let u = fx * fx * fx * (fx * (fx * 6.0 - 15.0) + 10.0);
    let v = fy * fy * fy * (fy * (fy * 6.0 - 15.0) + 10.0);
    let a = n00 + (n10 - n00) * u;
    let b = n01 + (n11 - n01) * u;
    a + (b - a) * v
}

/// `(⌊x⌋, x − ⌊x⌋)`, without the libm call `f64::floor` costs on baseline x86-64.
/// The integer part wraps for |x| ≥ 2³¹, which only moves the lattice.
#[inline(always)]
pub(super) fn floor_split(x: f64) -> (i32, f32) {
    let t = x as i64;
    let t = if (t as f64) > x { t - 1 } else { t };
    (t as i32, (x - t as f64) as f32)
}

/// [`floor_split`] for `f32`.
#[inline(always)]
pub(super) fn floor_split_f32(x: f32) -> (i32, f32) {
    let t = x as i32;
    let t = if (t as f32) > x { t - 1 } else { t };
    (t, x - t as f32)
}

/// How much of a detail with `wavelength_px` on screen survives: 0 at or below
/// [`FADE_ZERO_PX`], 1 at or above [`FADE_FULL_PX`], smooth between.
#[inline]
pub(super) fn fade_weight(wavelength_px: f64) -> f32 {
    let t = ((wavelength_px - FADE_ZERO_PX) / (FADE_FULL_PX - FADE_ZERO_PX)).clamp(0.0, 1.0) as f32;
    t * t * (3.0 - 2.0 * t)
}

impl PreparedNoise {
    /// The noise at `(s, t)` for a footprint of `footprint_m` metres per pixel.
    #[inline]
    pub(super) fn eval(&self, s: f64, t: f64, footprint_m: f64) -> f32 {
        let inv_fp = 1.0 / footprint_m;
        let mut sum = 0.0f32;
        for o in &self.octaves {
            let w = fade_weight(o.spacing_m * inv_fp);
            if w > 0.0 {
                let x = o.r00 * s + o.r01 * t + o.off_x;
                let y = o.r10 * s + o.r11 * t + o.off_y;
                sum += w * o.amplitude * gradient_noise(x, y, o.seed);
            }
        }
        self.mean + self.contrast * sum
    }

    /// The sum of [`PreparedNoise::eval`] over the rays of one pixel (at most
    /// [`MAX_RAYS`]), octave by octave: the rays' lattice positions are offsets from the
    /// first ray's, and when all rays fall in one lattice cell (the common case for all
    /// but the finest octaves) they share its gradients in one vectorisable loop.
    pub(super) fn eval_sum(&self, rays: &[Sample], scratch: &mut Scratch) -> f32 {
        if rays.is_empty() {
            return 0.0;
        }
        let k = rays.len().min(MAX_RAYS);
        let rays = &rays[..k];
        // Lanes are processed four at a time with explicit per-lane sums (float sums
        // in a fixed order, so the compiler may vectorise); lanes past `k` are padding
        // with weight 0.
        let kk = k.div_ceil(LANES) * LANES;
        let (s0, t0) = (rays[0].s, rays[0].t);
        let Scratch {
            ds,
            dt,
            fx,
            fy,
            cx,
            cy,
            wt,
        } = scratch;
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for (i, r) in rays.iter().enumerate() {
            ds[i] = (r.s - s0) as f32;
            dt[i] = (r.t - t0) as f32;
            lo = lo.min(r.inv_footprint);
            hi = hi.max(r.inv_footprint);
        }
        for i in k..kk {
            ds[i] = 0.0;
            dt[i] = 0.0;
            wt[i] = 0.0;
        }
        let mut sum = 0.0f32;
        for o in &self.octaves {
            if o.spacing_m * hi <= FADE_ZERO_PX {
                continue; // too fine for every ray of the pixel
            }
            // Full weight for every ray (the common case) needs no per-ray fade.
            let all_full = o.spacing_m * lo >= FADE_FULL_PX;
            for (w, r) in wt.iter_mut().zip(rays) {
                *w = if all_full {
                    1.0
                } else {
                    fade_weight(o.spacing_m * r.inv_footprint)
                };
            }
            let (ix0, fx0) = floor_split(o.r00 * s0 + o.r01 * t0 + o.off_x);
            let (iy0, fy0) = floor_split(o.r10 * s0 + o.r11 * t0 + o.off_y);
            let (a00, a01, a10, a11) = (o.r00 as f32, o.r01 as f32, o.r10 as f32, o.r11 as f32);
            let mut outside = 0u32;
            for i in 0..kk {
                fx[i] = fx0 + a00 * ds[i] + a01 * dt[i];
                fy[i] = fy0 + a10 * ds[i] + a11 * dt[i];
                outside |= u32::from(!(fx[i] >= 0.0 && fx[i] < 1.0 && fy[i] >= 0.0 && fy[i] < 1.0));
            }
            let mut acc = [0.0f32; LANES];
            if outside == 0 {
                // All rays in one lattice cell: one set of gradients for all.
                let g = cell_gradients(ix0, iy0, o.seed);
                for c in (0..kk).step_by(LANES) {
                    for (l, a) in acc.iter_mut().enumerate() {
                        *a += wt[c + l] * interpolate_cell(&g, fx[c + l], fy[c + l]);
                    }
                }
            } else {
                let (rays, cells) = ([&mut *fx, &mut *fy], [&mut *cx, &mut *cy]);
                straddling_sum(o, (ix0, iy0), kk, rays, cells, wt, &mut acc);
            }
            sum += o.amplitude * ((acc[0] + acc[1]) + (acc[2] + acc[3]));
        }
        k as f32 * self.mean + self.contrast * sum * std::f32::consts::SQRT_2
    }
}

/// Adds octave `o`'s weighted noise at rays `0..kk` to `acc` (lane by lane) when the
/// rays straddle lattice cells: the few lattice points they need, around the first
/// ray's cell `(ix0, iy0)`, are hashed once. `fx`, `fy` hold the rays' positions
/// relative to that cell and are left holding their fractions within their own cells,
/// `cx`, `cy` those cells.
fn straddling_sum(
    o: &Octave,
    (ix0, iy0): (i32, i32),
    kk: usize,
    [fx, fy]: [&mut [f32; MAX_RAYS]; 2],
    [cx, cy]: [&mut [i32; MAX_RAYS]; 2],
    wt: &[f32; MAX_RAYS],
    acc: &mut [f32; LANES],
) {
    let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (i32::MAX, i32::MIN, i32::MAX, i32::MIN);
    for i in 0..kk {
        let (c, u) = floor_split_f32(fx[i]);
        (cx[i], fx[i]) = (c, u);
        let (c, u) = floor_split_f32(fy[i]);
        (cy[i], fy[i]) = (c, u);
        x_lo = x_lo.min(cx[i]);
        x_hi = x_hi.max(cx[i]);
        y_lo = y_lo.min(cy[i]);
        y_hi = y_hi.max(cy[i]);
    }
    let (nx, ny) = (x_hi as i64 - x_lo as i64 + 2, y_hi as i64 - y_lo as i64 + 2);
    let mut grid = [(0.0f32, 0.0f32); 16];
    let small = nx * ny <= 16;
    if small {
        for j in 0..ny as i32 {
            for i in 0..nx as i32 {
                let h = hash2(
                    ix0.wrapping_add(x_lo + i),
                    iy0.wrapping_add(y_lo + j),
                    o.seed,
                );
                grid[(j as i64 * nx + i as i64) as usize] = GRADIENTS[(h & 15) as usize];
            }
        }
    }
    let nx = nx as usize;
    for c in (0..kk).step_by(LANES) {
        for (l, a) in acc.iter_mut().enumerate() {
            let i = c + l;
            let g = if small {
                let base = (cy[i] - y_lo) as usize * nx + (cx[i] - x_lo) as usize;
                [
                    grid[base],
                    grid[base + 1],
                    grid[base + nx],
                    grid[base + nx + 1],
                ]
            } else {
                cell_gradients(ix0.wrapping_add(cx[i]), iy0.wrapping_add(cy[i]), o.seed)
            };
            *a += wt[i] * interpolate_cell(&g, fx[i], fy[i]);
        }
    }
}

/// The most rays one pixel's batch holds: 8×8, the largest supersampling.
pub(super) const MAX_RAYS: usize = 64;

/// Rays evaluated side by side in [`PreparedNoise::eval_sum`].
pub(super) const LANES: usize = 4;

/// Work space of [`PreparedNoise::eval_sum`], allocated once per row rather than per
/// pixel.
pub(super) struct Scratch {
    pub(super) wt: [f32; MAX_RAYS],
    pub(super) ds: [f32; MAX_RAYS],
    pub(super) dt: [f32; MAX_RAYS],
    pub(super) fx: [f32; MAX_RAYS],
    pub(super) fy: [f32; MAX_RAYS],
    pub(super) cx: [i32; MAX_RAYS],
    pub(super) cy: [i32; MAX_RAYS],
}

impl Scratch {
    pub(super) fn new() -> Self {
        Scratch {
            wt: [0.0; MAX_RAYS],
            ds: [0.0; MAX_RAYS],
            dt: [0.0; MAX_RAYS],
            fx: [0.0; MAX_RAYS],
            fy: [0.0; MAX_RAYS],
            cx: [0; MAX_RAYS],
            cy: [0; MAX_RAYS],
        }
    }
}

/// A ray's hit in the surface's texture coordinates, with its footprint.
#[derive(Clone, Copy, Default)]
pub(super) struct Sample {
    pub(super) s: f64,
    pub(super) t: f64,
    pub(super) footprint_m: f64,
    pub(super) inv_footprint: f64,
}

impl PreparedTexture {
    /// The sum of the grey levels of one pixel's rays, all on this surface.
    pub(super) fn shade_sum(
        &self,
        rays: &[Sample],
        half: Option<(f64, f64)>,
        scratch: &mut Scratch,
    ) -> f32 {
        match self {
            PreparedTexture::Flat(g) => g * rays.len() as f32,
            PreparedTexture::Noise(n) => n.eval_sum(rays, scratch),
            PreparedTexture::MarkerBoard { frame_m, panel, .. }
                if half.is_none_or(|(hu, hv)| {
                    rays.iter().all(|r| {
                        (hu - r.s.abs()).min(hv - r.t.abs()) - frame_m >= 0.5 * r.footprint_m
                    })
                }) =>
            {
                // Wholly inside the panel: batch it.
                panel.eval_sum(rays, scratch)
            }
            _ => rays
                .iter()
                .map(|r| self.shade(r.s, r.t, half, r.footprint_m))
                .sum(),
        }
    }

    /// The grey level at `(s, t)`; `half` is the rectangle's half-extents (for the
    /// marker frame) and `footprint_m` the metres one pixel covers there.
    #[inline]
    pub(super) fn shade(&self, s: f64, t: f64, half: Option<(f64, f64)>, footprint_m: f64) -> f32 {
        match self {
            PreparedTexture::Flat(g) => *g,
            PreparedTexture::Noise(n) => n.eval(s, t, footprint_m),
            PreparedTexture::Stripes {
                ks,
                kt,
                period_m,
                mean,
                contrast,
            } => {
                let w = fade_weight(period_m / footprint_m);
                mean + contrast * w * (ks * s + kt * t).sin() as f32
            }
            PreparedTexture::MarkerBoard {
                frame_m,
                frame_level,
                panel,
            } => {
                let inside = match half {
                    // Distance from the frame's inner edge, positive inside the panel,
                    // in pixels: the edge is a ramp one pixel wide.
                    Some((hu, hv)) => {
                        ((hu - s.abs()).min(hv - t.abs()) - frame_m) / footprint_m + 0.5
                    }
                    None => 1.0,
                };
                let cover = inside.clamp(0.0, 1.0) as f32;
                if cover <= 0.0 {
                    *frame_level
                } else {
                    frame_level + (panel.eval(s, t, footprint_m) - frame_level) * cover
                }
            }
            PreparedTexture::CrossBoard(cb) => {
                // Distance to the nearest dark part, positive on the light panel.
                let mut light = f64::INFINITY;
                if let (Some((hu, hv)), true) = (half, cb.frame_m > 0.0) {
                    light = light.min((hu - s.abs()).min(hv - t.abs()) - cb.frame_m);
                }
                if cb.cross_m > 0.0 {
                    light = light.min((s.abs() - cb.cross_m / 2.0).min(t.abs() - cb.cross_m / 2.0));
                }
                let cover = (light / footprint_m + 0.5).clamp(0.0, 1.0) as f32;
                cb.dark + (cb.light - cb.dark) * cover
            }
        }
    }
}
