//! Tracing: each camera's rays through the scene, the sensor, and the exact truth.

use super::*;

// Tracing.

/// One camera's picture: where it stands and what its sensor does to the grey levels.
pub(super) struct Shot {
    pub(super) camera_x: f64,
    pub(super) gain: f32,
    pub(super) bias: f32,
    pub(super) y_offset: f64,
    /// Camera frame to world frame; `None` looking straight along `+Z`.
    pub(super) rotation: Option<Mat3>,
    /// Which noise stream (0 left, 1 right) so the two pictures' noise is independent.
    pub(super) stream: u64,
}

impl Shot {
    pub(super) fn left(opts: &RenderOptions) -> Self {
        Shot {
            camera_x: 0.0,
            gain: 1.0,
            bias: 0.0,
            y_offset: 0.0,
            rotation: opts.rotations().0,
            stream: 0,
        }
    }
    pub(super) fn right(opts: &RenderOptions) -> Self {
        Shot {
            camera_x: opts.baseline_m,
            gain: opts.right_gain as f32,
            bias: opts.right_bias as f32,
            y_offset: opts.right_vertical_offset_px,
            rotation: opts.rotations().1,
            stream: 1,
        }
    }
}

/// A surface as seen from one camera centre `o`, with what rays of the form
/// `o + z·(a, b, 1)` need precomputed.
pub(super) struct Facing {
    /// `n·(c − o)`: the hit's depth is `k / (n·d)`.
    pub(super) k: f64,
    /// `(o − c)·u`, `(o − c)·v`: texture coordinates of the camera centre.
    pub(super) ou: f64,
    pub(super) ov: f64,
    /// Bounding box of the rectangle's projection in normalised coordinates
    /// `[a_min, a_max, b_min, b_max]`, when the whole rectangle is in front of the
    /// camera; rays outside it cannot hit.
    pub(super) bbox: Option<[f64; 4]>,
    /// The surface's own geometry, copied here so a hit test reads one record.
    pub(super) n: Vec3,
    pub(super) u: Vec3,
    pub(super) v: Vec3,
    pub(super) half: Option<(f64, f64)>,
}

pub(super) struct Camera<'a> {
    pub(super) scene: &'a Prepared,
    pub(super) facing: Vec<Facing>,
    pub(super) f: f64,
    pub(super) inv_f: f64,
    pub(super) cx: f64,
    pub(super) cy: f64,
    pub(super) k1: f64,
    pub(super) y_offset: f64,
    pub(super) rotation: Option<Mat3>,
}

impl<'a> Camera<'a> {
    pub(super) fn new(
        scene: &'a Prepared,
        opts: &RenderOptions,
        camera_x: f64,
        y_offset: f64,
        rotation: Option<Mat3>,
    ) -> Self {
        let o = [camera_x, 0.0, 0.0];
        let facing = scene
            .surfaces
            .iter()
            .map(|s| {
                let oc = sub(o, s.centre);
                let bbox = s.half.and_then(|(hu, hv)| {
                    let mut bb = [
                        f64::INFINITY,
                        f64::NEG_INFINITY,
                        f64::INFINITY,
                        f64::NEG_INFINITY,
                    ];
                    for (su, sv) in [(-hu, -hv), (hu, -hv), (-hu, hv), (hu, hv)] {
                        let p = sub([0.0; 3], oc);
                        let q = [
                            p[0] + su * s.u[0] + sv * s.v[0],
                            p[1] + su * s.u[1] + sv * s.v[1],
                            p[2] + su * s.u[2] + sv * s.v[2],
                        ];
                        if q[2].is_nan() || q[2] <= 1e-9 {
                            return None;
                        }
                        let (a, b) = (q[0] / q[2], q[1] / q[2]);
                        bb = [bb[0].min(a), bb[1].max(a), bb[2].min(b), bb[3].max(b)];
                    }
                    // A little slack for rounding: the exact test still follows.
                    let pad = 1e-9
                        * (1.0
                            + bb[1]
                                .abs()
                                .max(bb[0].abs())
                                .max(bb[2].abs())
                                .max(bb[3].abs()));
                    Some([bb[0] - pad, bb[1] + pad, bb[2] - pad, bb[3] + pad])
                });
                Facing {
                    k: -dot(s.n, oc),
                    ou: dot(oc, s.u),
                    ov: dot(oc, s.v),
                    bbox,
                    n: s.n,
                    u: s.u,
                    v: s.v,
                    half: s.half,
                }
            })
            .collect();
        let (cx, cy) = opts.principal_point_px();
        Camera {
            scene,
            facing,
            f: opts.focal_px,
            inv_f: 1.0 / opts.focal_px,
            cx,
            cy,
            k1: opts.barrel_k1,
            y_offset,
            rotation,
        }
    }

    /// The world ray `(a, b, 1)` a picture position looks along, and the local
    /// magnification of the distortion and the camera's turn there (≥ the pixel's
    /// stretch in any direction).
    #[inline]
    pub(super) fn ray(&self, x: f64, y: f64) -> (f64, f64, f64) {
        let (a, b, mag) = self.camera_ray(x, y);
        let Some(r) = &self.rotation else {
            return (a, b, mag);
        };
        let d = mat3_vec(r, [a, b, 1.0]);
        // Validation keeps every ray in front (d[2] > |d|/4): dividing by d[2]
        // stretches a pixel by at most (|d|/d[2])² along the ray's tilt.
        let stretch = (a * a + b * b + 1.0) / (d[2] * d[2]);
        (d[0] / d[2], d[1] / d[2], mag * stretch.max(1.0))
    }

    /// The ray in the camera's own frame, before its turn.
    #[inline]
    fn camera_ray(&self, x: f64, y: f64) -> (f64, f64, f64) {
        let a0 = (x - self.cx) * self.inv_f;
        let b0 = (y - self.y_offset - self.cy) * self.inv_f;
        if self.k1 == 0.0 {
            return (a0, b0, 1.0);
        }
        let r2 = a0 * a0 + b0 * b0;
        let s = 1.0 + self.k1 * r2;
        let radial = 1.0 + 3.0 * self.k1 * r2;
        (a0 * s, b0 * s, s.abs().max(radial.abs()))
    }

    /// The surfaces that rays of picture row `y` can hit (in scene order, so ties
    /// still go to the earlier surface): a row crosses few boards.
    pub(super) fn row_candidates(&self, y: f64, width: usize) -> Vec<u32> {
        // With the validated distortion, b is monotonic in y and extreme at the
        // picture's sides or at x = cx; rays of the row lie within y ± ½. A turned
        // camera's row is a curve in (a, b): sampled densely, padded by a pixel.
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut widen = |x: f64| {
            for yy in [y - 0.5, y + 0.5] {
                let b = self.ray(x, yy).1;
                lo = lo.min(b);
                hi = hi.max(b);
            }
        };
        widen(self.cx.clamp(-0.5, width as f64 - 0.5));
        let steps = if self.rotation.is_some() { 64 } else { 1 };
        for k in 0..=steps {
            widen(-0.5 + (width as f64) * k as f64 / steps as f64);
        }
        let turn_pad = if self.rotation.is_some() {
            2.0 * self.inv_f
        } else {
            0.0
        };
        let pad = 1e-9 * (1.0 + lo.abs().max(hi.abs())) + turn_pad;
        (0..self.facing.len() as u32)
            .filter(|&i| {
                self.facing[i as usize]
                    .bbox
                    .is_none_or(|bb| bb[3] >= lo - pad && bb[2] <= hi + pad)
            })
            .collect()
    }

    /// The nearest surface along `(a, b, 1)` and its depth.
    #[inline]
    pub(super) fn hit(&self, a: f64, b: f64) -> (u32, f64) {
        self.hit_among(0..self.facing.len() as u32, a, b)
    }

    /// The nearest of the surfaces `candidates` along `(a, b, 1)`, and its depth.
    #[inline]
    pub(super) fn hit_among(
        &self,
        candidates: impl IntoIterator<Item = u32>,
        a: f64,
        b: f64,
    ) -> (u32, f64) {
        let mut best = (NO_SURFACE, f64::INFINITY);
        for i in candidates {
            let fc = &self.facing[i as usize];
            if let Some(bb) = fc.bbox {
                if a < bb[0] || a > bb[1] || b < bb[2] || b > bb[3] {
                    continue;
                }
            }
            // Depth z = k / (n·d); the tests are multiplied through by |n·d| so that
            // only an accepted hit costs a division.
            let nd = fc.n[0] * a + fc.n[1] * b + fc.n[2];
            let (k, dd) = if nd < 0.0 { (-fc.k, -nd) } else { (fc.k, nd) };
            if !(dd > 0.0 && k > 1e-9 * dd && k < best.1 * dd) {
                continue;
            }
            if let Some((hu, hv)) = fc.half {
                let su = fc.ou * dd + k * (fc.u[0] * a + fc.u[1] * b + fc.u[2]);
                let sv = fc.ov * dd + k * (fc.v[0] * a + fc.v[1] * b + fc.v[2]);
                if su.abs() > hu * dd || sv.abs() > hv * dd {
                    continue;
                }
            }
            best = (i, k / dd);
        }
        best
    }

    /// The sum of the grey levels of rays that all see surface `id` (or nothing).
    #[inline]
    pub(super) fn shade_run(&self, id: u32, rays: &[Sample], scratch: &mut Scratch) -> f32 {
        if id == NO_SURFACE {
            return self.scene.background * rays.len() as f32;
        }
        let s = &self.scene.surfaces[id as usize];
        s.texture.shade_sum(rays, s.half, scratch)
    }

    /// Texture coordinates and footprint of the hit at depth `z` on surface `id`
    /// along `(a, b, 1)`.
    #[inline]
    pub(super) fn sample(&self, id: u32, a: f64, b: f64, z: f64, mag: f64) -> Sample {
        let s = &self.scene.surfaces[id as usize];
        let fc = &self.facing[id as usize];
        let su = fc.ou + z * (s.u[0] * a + s.u[1] * b + s.u[2]);
        let sv = fc.ov + z * (s.v[0] * a + s.v[1] * b + s.v[2]);
        let footprint = if matches!(s.texture, PreparedTexture::Flat(_)) {
            1.0
        } else {
            // d(hit)/d(pixel) along x and y: (z/f)·(e − d·n_e/(n·d)); the larger of
            // the two is the footprint (conservative against aliasing).
            let inv_nd = 1.0 / (s.n[0] * a + s.n[1] * b + s.n[2]);
            let qx = s.n[0] * inv_nd;
            let qy = s.n[1] * inv_nd;
            let ex = (1.0 - a * qx).powi(2) + (b * qx).powi(2) + qx * qx;
            let ey = (a * qy).powi(2) + (1.0 - b * qy).powi(2) + qy * qy;
            z * self.inv_f * ex.max(ey).sqrt() * mag
        };
        Sample {
            s: su,
            t: sv,
            footprint_m: footprint,
            inv_footprint: 1.0 / footprint,
        }
    }
}

/// Sensor noise for the pixel pair `index` of noise stream `stream`: two independent
/// standard normal numbers (both halves of a Box–Muller draw), a pure function of its
/// arguments so threads cannot change it.
pub(super) fn gaussian_pair(seed: u64, stream: u64, index: u64) -> (f64, f64) {
    let h = mix64(
        seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ mix64(stream.wrapping_add(1).wrapping_mul(0xD1B5_4A32_D192_ED03) ^ index),
    );
    let u1 = ((h >> 32) as f64 + 0.5) / 4_294_967_296.0;
    let u2 = (h & 0xffff_ffff) as f64 / 4_294_967_296.0;
    let r = (-2.0 * u1.ln()).sqrt();
    let (sn, cs) = (std::f64::consts::TAU * u2).sin_cos();
    (r * cs, r * sn)
}

pub(super) fn render_camera(scene: &Prepared, opts: &RenderOptions, shot: &Shot) -> GrayImage {
    let (w, h) = (opts.width, opts.height);
    let cam = Camera::new(scene, opts, shot.camera_x, shot.y_offset, shot.rotation);
    let n = opts.supersample;
    let offsets: Vec<f64> = (0..n).map(|i| (i as f64 + 0.5) / n as f64 - 0.5).collect();
    let m = if n > 1 { (4 * n).min(16) } else { 1 };
    let fine = n_rooks(m);
    let mut data = vec![0.0f32; w * h];
    data.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let yf = y as f64;
        let cands = cam.row_candidates(yf, w);
        let (top, bottom) = if n > 1 {
            corner_hits(&cam, &cands, yf, w)
        } else {
            (Vec::new(), Vec::new())
        };
        let mut rays = [(0.0f64, 0.0f64, 0.0f64, 0.0f64); MAX_RAYS];
        let mut samples = [Sample::default(); MAX_RAYS];
        let mut scratch = Scratch::new();
        let mut near = Vec::with_capacity(cands.len());
        for (x, out) in row.iter_mut().enumerate() {
            let xf = x as f64;
            let pixel_cands: &[u32] = if n > 1 {
                let c = [top[x], top[x + 1], bottom[x], bottom[x + 1]];
                near_corner_rays(&cam, &cands, &c, &mut near);
                &near
            } else {
                &cands
            };
            let first = if n > 1 { top[x].0 } else { NO_SURFACE };
            let mut id0 = first;
            let mut mixed = n > 1
                && (top[x + 1].0 != first || bottom[x].0 != first || bottom[x + 1].0 != first);
            let mut k = 0;
            for &oy in &offsets {
                for &ox in &offsets {
                    let (a, b, mag) = cam.ray(xf + ox, yf + oy);
                    let (id, z) = cam.hit_among(pixel_cands.iter().copied(), a, b);
                    if k == 0 && n == 1 {
                        id0 = id;
                    }
                    mixed |= id != id0;
                    rays[k] = (a, b, mag, z);
                    k += 1;
                }
            }
            let value = if mixed && m > n {
                let at = (xf, yf);
                shade_fine(&cam, &fine, at, pixel_cands, &mut samples, &mut scratch)
            } else if id0 == NO_SURFACE {
                scene.background
            } else {
                for (smp, &(a, b, mag, z)) in samples.iter_mut().zip(&rays[..k]) {
                    *smp = cam.sample(id0, a, b, z, mag);
                }
                cam.shade_run(id0, &samples[..k], &mut scratch) / k as f32
            };
            *out = value * shot.gain + shot.bias;
        }
        if opts.noise_sigma > 0.0 {
            add_row_noise(row, y, opts, shot);
        }
        for g in row.iter_mut() {
            *g = g.clamp(0.0, 255.0);
        }
    });
    GrayImage::from_vec(w, h, data).expect("the buffer has w·h values")
}

/// The "n-rooks" lattice of m×m rays: ray (i, j) at
/// ((i + (j + ½)/m)/m − ½, (j + (i + ½)/m)/m − ½).
fn n_rooks(m: usize) -> Vec<(f64, f64)> {
    (0..m * m)
        .map(|k| {
            let (i, j) = ((k % m) as f64, (k / m) as f64);
            let mf = m as f64;
            (
                (i + (j + 0.5) / mf) / mf - 0.5,
                (j + (i + 0.5) / mf) / mf - 0.5,
            )
        })
        .collect()
}

/// A surface and its ray's direction.
type CornerHit = (u32, f64, f64);

/// The surfaces at the pixel corners above and below row `yf`: an edge that crosses a
/// pixel separates some of its corners, even when it slips between the n×n rays.
fn corner_hits(cam: &Camera, cands: &[u32], yf: f64, w: usize) -> (Vec<CornerHit>, Vec<CornerHit>) {
    let corner = |x: f64, y: f64| {
        let (a, b, _) = cam.ray(x, y);
        (cam.hit_among(cands.iter().copied(), a, b).0, a, b)
    };
    (0..=w)
        .map(|xc| {
            let xcf = xc as f64 - 0.5;
            (corner(xcf, yf - 0.5), corner(xcf, yf + 0.5))
        })
        .unzip()
}

/// Fills `near` with the surfaces a pixel's rays can hit: those whose box meets the box
/// of its corner rays (padded for the distortion's curvature inside a pixel).
fn near_corner_rays(cam: &Camera, cands: &[u32], corners: &[CornerHit; 4], near: &mut Vec<u32>) {
    let (mut a_lo, mut a_hi, mut b_lo, mut b_hi) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(_, a, b) in corners {
        a_lo = a_lo.min(a);
        a_hi = a_hi.max(a);
        b_lo = b_lo.min(b);
        b_hi = b_hi.max(b);
    }
    let pad = 1e-9 * (1.0 + a_lo.abs().max(a_hi.abs()).max(b_lo.abs()).max(b_hi.abs()))
        + cam.k1.abs() / (cam.f * cam.f);
    near.clear();
    near.extend(cands.iter().copied().filter(|&i| {
        cam.facing[i as usize].bbox.is_none_or(|bb| {
            bb[1] >= a_lo - pad && bb[0] <= a_hi + pad && bb[3] >= b_lo - pad && bb[2] <= b_hi + pad
        })
    }));
}

/// A pixel that straddles an edge, shaded on the fine lattice: runs of rays on one
/// surface are shaded together.
fn shade_fine(
    cam: &Camera,
    fine: &[(f64, f64)],
    (xf, yf): (f64, f64),
    pixel_cands: &[u32],
    samples: &mut [Sample; MAX_RAYS],
    scratch: &mut Scratch,
) -> f32 {
    let mut total = 0.0f32;
    let mut run = 0;
    let mut run_id = NO_SURFACE;
    for &(ox, oy) in fine {
        let (a, b, mag) = cam.ray(xf + ox, yf + oy);
        let (id, z) = cam.hit_among(pixel_cands.iter().copied(), a, b);
        if run > 0 && (id != run_id || run == MAX_RAYS) {
            total += cam.shade_run(run_id, &samples[..run], scratch);
            run = 0;
        }
        run_id = id;
        samples[run] = if id == NO_SURFACE {
            Sample::default()
        } else {
            cam.sample(id, a, b, z, mag)
        };
        run += 1;
    }
    total += cam.shade_run(run_id, &samples[..run], scratch);
    total / fine.len() as f32
}

/// Adds row `y`'s sensor noise: pixels (2j, 2j + 1) of a row share one Box–Muller draw.
fn add_row_noise(row: &mut [f32], y: usize, opts: &RenderOptions, shot: &Shot) {
    let first_pair = (y * opts.width.div_ceil(2)) as u64;
    for (j, pair) in row.chunks_mut(2).enumerate() {
        let (g0, g1) = gaussian_pair(opts.seed, shot.stream, first_pair + j as u64);
        pair[0] += (opts.noise_sigma * g0) as f32;
        if let Some(p) = pair.get_mut(1) {
            *p += (opts.noise_sigma * g1) as f32;
        }
    }
}

/// The left-referenced truth: disparity, depth and occlusion through each left pixel
/// centre, in the ideal geometry.
pub(super) fn truth(scene: &Prepared, opts: &RenderOptions) -> (Vec<f32>, Vec<f32>, Vec<bool>) {
    let (w, h) = (opts.width, opts.height);
    let ideal = RenderOptions {
        barrel_k1: 0.0,
        ..opts.clone()
    };
    let cam = Camera::new(scene, &ideal, 0.0, 0.0, opts.rotations().0);
    let fb = opts.focal_px * opts.baseline_m;
    let right_centre = [opts.baseline_m, 0.0, 0.0];
    let rows: Vec<(Vec<f32>, Vec<f32>, Vec<bool>)> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut disp = Vec::with_capacity(w);
            let mut depth = Vec::with_capacity(w);
            let mut occ = Vec::with_capacity(w);
            for x in 0..w {
                let (a, b, _) = cam.ray(x as f64, y as f64);
                let (id, z) = cam.hit(a, b);
                if id == NO_SURFACE {
                    disp.push(0.0);
                    depth.push(f32::INFINITY);
                    occ.push(false);
                } else {
                    disp.push((fb / z) as f32);
                    depth.push(z as f32);
                    occ.push(blocked(scene, right_centre, [a * z, b * z, z], id));
                }
            }
            (disp, depth, occ)
        })
        .collect();
    let mut disp = Vec::with_capacity(w * h);
    let mut depth = Vec::with_capacity(w * h);
    let mut occ = Vec::with_capacity(w * h);
    for (d, z, o) in rows {
        disp.extend(d);
        depth.extend(z);
        occ.extend(o);
    }
    (disp, depth, occ)
}

/// Whether any surface other than `own` crosses the segment from `from` to `to`
/// (strictly before `to`, so a surface coplanar with the point does not hide it).
pub(super) fn blocked(scene: &Prepared, from: Vec3, to: Vec3, own: u32) -> bool {
    let d = sub(to, from);
    scene.surfaces.iter().enumerate().any(|(i, s)| {
        if i as u32 == own {
            return false;
        }
        let nd = dot(s.n, d);
        if nd == 0.0 {
            return false;
        }
        let t = dot(s.n, sub(s.centre, from)) / nd;
        if !(t > 1e-9 && t < 1.0 - 1e-7) {
            return false;
        }
        match s.half {
            None => true,
            Some((hu, hv)) => {
                let q = sub(
                    [from[0] + t * d[0], from[1] + t * d[1], from[2] + t * d[2]],
                    s.centre,
                );
                dot(q, s.u).abs() <= hu && dot(q, s.v).abs() <= hv
            }
        }
    })
}
