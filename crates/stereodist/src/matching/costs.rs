//! Matching costs along a strip of the right picture: SAD, SSD, census and ZNCC (the
//! last with its window sums made ready once per probe and kernels in wide blocks).

use super::*;

// Costs along a strip

/// Costs of the `(2h+1)²` window of `a` centred at `(xa, ya)` against windows of `b`
/// centred at `(xb0 + k, yb)` for `k in 0..n`. The caller guarantees every window fits.
/// `weights` (row-major, one per window pixel) make every cost a weighted one.
///
/// Loops run over the candidates innermost so that they vectorise (a dot product
/// per candidate would be a floating-point reduction, which the compiler keeps scalar).
#[allow(clippy::too_many_arguments)]
#[multiversion::multiversion(targets("x86_64+avx2+fma+popcnt", "x86_64+sse4.2+popcnt"))]
pub(super) fn strip_costs(
    cost: Cost,
    a: &GrayImage,
    xa: usize,
    ya: usize,
    b: &GrayImage,
    yb: usize,
    xb0: usize,
    n: usize,
    h: usize,
    weights: Option<&[f32]>,
    out: &mut Vec<f32>,
) {
    let w = 2 * h + 1;
    let span = n + w - 1;
    out.clear();
    out.resize(n, 0.0);
    let total = || -> f32 { weights.map_or((w * w) as f32, |ws| ws.iter().sum()) };
    let wt = |r: usize, c: usize| weights.map_or(1.0, |ws| ws[r * w + c]);
    match cost {
        Cost::Sad | Cost::Ssd => {
            for r in 0..w {
                let arow = &a.row(ya + r - h)[xa - h..xa + h + 1];
                let brow = &b.row(yb + r - h)[xb0 - h..xb0 - h + span];
                for (c, &av) in arow.iter().enumerate() {
                    let bs = &brow[c..c + n];
                    let k = wt(r, c);
                    if cost == Cost::Sad {
                        for (o, &bv) in out.iter_mut().zip(bs) {
                            *o += k * (av - bv).abs();
                        }
                    } else {
                        for (o, &bv) in out.iter_mut().zip(bs) {
                            let d = av - bv;
                            *o += k * d * d;
                        }
                    }
                }
            }
            let total = total();
            for o in out.iter_mut() {
                *o /= total;
            }
        }
        Cost::Zncc => zncc_costs(a, xa, ya, b, yb, xb0, n, h, weights, out),
        Cost::Census => {
            let ca = census_block(a, xa - h, ya - h, w, w);
            let cb = census_block(b, xb0 - h, yb - h, span, w);
            for r in 0..w {
                let arow = &ca[r * w..(r + 1) * w];
                let brow = &cb[r * span..(r + 1) * span];
                for (c, &av) in arow.iter().enumerate() {
                    let k = wt(r, c);
                    for (o, &bv) in out.iter_mut().zip(&brow[c..c + n]) {
                        *o += k * (av ^ bv).count_ones() as f32;
                    }
                }
            }
            let total = total();
            for o in out.iter_mut() {
                *o /= total;
            }
        }
    }
}

/// The left window of a (weighted) ZNCC search, made ready once for any number of
/// strips: its weights, their sum, its weighted mean, and the window relative to that
/// mean with its weighted sum of squares.
pub(super) struct ZnccWindow {
    pub(super) h: usize,
    pub(super) ws: Vec<f32>,
    pub(super) total: f64,
    pub(super) mean: f64,
    pub(super) norm_a: f64,
    pub(super) patch: Vec<f32>,
}

impl ZnccWindow {
    pub(super) fn new(
        a: &GrayImage,
        xa: usize,
        ya: usize,
        h: usize,
        weights: Option<&[f32]>,
    ) -> Self {
        let w = 2 * h + 1;
        let ws: Vec<f32> = weights.map_or_else(|| vec![1.0f32; w * w], <[f32]>::to_vec);
        let mut patch = Vec::with_capacity(w * w);
        for r in 0..w {
            patch.extend_from_slice(&a.row(ya + r - h)[xa - h..xa + h + 1]);
        }
        let [total, sum] = lane_sums(patch.len(), |i| [ws[i] as f64, (patch[i] * ws[i]) as f64]);
        let mean = sum / total;
        for v in patch.iter_mut() {
            *v -= mean as f32;
        }
        let [norm_a] = lane_sums(patch.len(), |i| [(ws[i] * patch[i] * patch[i]) as f64]);
        ZnccWindow {
            h,
            ws,
            total,
            mean,
            norm_a,
            patch,
        }
    }
}

/// `1 − ρ` for the (weighted) zero-mean normalised cross-correlation.
///
/// `b` is taken relative to the mean of `a`: ZNCC ignores a constant offset, and the
/// smaller magnitudes keep the `f32` sums of squares from cancelling.
#[allow(clippy::too_many_arguments)]
pub(super) fn zncc_costs(
    a: &GrayImage,
    xa: usize,
    ya: usize,
    b: &GrayImage,
    yb: usize,
    xb0: usize,
    n: usize,
    h: usize,
    weights: Option<&[f32]>,
    out: &mut [f32],
) {
    zncc_strip(&ZnccWindow::new(a, xa, ya, h, weights), b, yb, xb0, n, out);
}

/// [`zncc_costs`] for a window made ready beforehand.
#[multiversion::multiversion(targets("x86_64+avx2+fma", "x86_64+sse4.2"))]
pub(super) fn zncc_strip(
    win: &ZnccWindow,
    b: &GrayImage,
    yb: usize,
    xb0: usize,
    n: usize,
    out: &mut [f32],
) {
    let h = win.h;
    let w = 2 * h + 1;
    let span = n + w - 1;
    let mean = win.mean;
    // The strip, relative to the patch mean, padded so that every block of candidates
    // (up to 32) can be read as a whole.
    let stride = span + 32;
    let mut strip = Vec::with_capacity(w * stride);
    for r in 0..w {
        let src = &b.row(yb + r - h)[xb0 - h..xb0 - h + span];
        strip.extend(src.iter().map(|&v| v - mean as f32));
        strip.resize((r + 1) * stride, 0.0);
    }
    let mut sb = vec![0.0f32; n];
    let mut sbb = vec![0.0f32; n];
    let acc = Accumulate {
        strip: &strip,
        stride,
        w,
        ws: &win.ws,
        patch: &win.patch,
    };
    acc.run(out, &mut sb, &mut sbb);
    zncc_finish(win, &sb, &sbb, out);
}

/// `1 − ρ` from the sums: `out` holds `Σ w·a'·b` on entry.
pub(super) fn zncc_finish(win: &ZnccWindow, sb: &[f32], sbb: &[f32], out: &mut [f32]) {
    let (total, norm_a) = (win.total, win.norm_a);
    for i in 0..out.len() {
        let (s, s2) = (sb[i] as f64, sbb[i] as f64);
        let var_b = (s2 - s * s / total).max(0.0);
        let denom = (norm_a * var_b).sqrt();
        let rho = if denom > 1e-9 {
            out[i] as f64 / denom
        } else {
            0.0
        };
        out[i] = (1.0 - rho.clamp(-1.0, 1.0)) as f32;
    }
}

/// Candidates per block of the ZNCC accumulation.
pub(super) const LANES: usize = 16;

/// The weighted sums behind ZNCC for every candidate `k`: `Σ w·a'·b`, `Σ w·b`, `Σ w·b²`
/// over the window, `b` read from the padded strip at column `k + c`.
pub(super) struct Accumulate<'a> {
    pub(super) strip: &'a [f32],
    pub(super) stride: usize,
    pub(super) w: usize,
    pub(super) ws: &'a [f32],
    pub(super) patch: &'a [f32],
}

impl Accumulate<'_> {
    pub(super) fn run(&self, out: &mut [f32], sb: &mut [f32], sbb: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has the features the function is compiled for.
            unsafe { self.run_avx2(out, sb, sbb) };
            return;
        }
        self.run_portable(out, sb, sbb);
    }

    pub(super) fn run_portable(&self, out: &mut [f32], sb: &mut [f32], sbb: &mut [f32]) {
        let (n, w, stride) = (out.len(), self.w, self.stride);
        for k0 in (0..n).step_by(LANES) {
            let mut acc = [0.0f32; LANES];
            let mut s1 = [0.0f32; LANES];
            let mut s2 = [0.0f32; LANES];
            for r in 0..w {
                let row = &self.strip[r * stride..(r + 1) * stride];
                for c in 0..w {
                    let k = self.ws[r * w + c];
                    let ka = k * self.patch[r * w + c];
                    let bs: &[f32; LANES] = row[k0 + c..k0 + c + LANES].try_into().expect("padded");
                    for j in 0..LANES {
                        let kb = k * bs[j];
                        acc[j] += ka * bs[j];
                        s1[j] += kb;
                        s2[j] += kb * bs[j];
                    }
                }
            }
            let m = LANES.min(n - k0);
            out[k0..k0 + m].copy_from_slice(&acc[..m]);
            sb[k0..k0 + m].copy_from_slice(&s1[..m]);
            sbb[k0..k0 + m].copy_from_slice(&s2[..m]);
        }
    }

    /// The same sums with the candidates in blocks of `V` × 8 lanes, three sums of `V`
    /// AVX registers each: the compiler left to itself spills the accumulators to the
    /// stack, which costs several times more. Wide blocks keep enough independent
    /// accumulators in flight to hide the FMA latency; narrow ones serve the short
    /// searches. Every lane sums in the same order whatever the block, so the sums do
    /// not depend on the blocking.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn run_avx2(&self, out: &mut [f32], sb: &mut [f32], sbb: &mut [f32]) {
        let n = out.len();
        let ka: Vec<f32> = self
            .ws
            .iter()
            .zip(self.patch)
            .map(|(&k, &a)| k * a)
            .collect();
        let mut k0 = 0;
        while k0 < n {
            let left = n - k0;
            k0 += if left > 16 {
                self.block_avx2::<4>(k0, &ka, out, sb, sbb)
            } else if left > 8 {
                self.block_avx2::<2>(k0, &ka, out, sb, sbb)
            } else {
                self.block_avx2::<1>(k0, &ka, out, sb, sbb)
            };
        }
    }

    /// Candidates `k0..k0 + 8·V` (those below `n`); returns how many it covered.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn block_avx2<const V: usize>(
        &self,
        k0: usize,
        ka: &[f32],
        out: &mut [f32],
        sb: &mut [f32],
        sbb: &mut [f32],
    ) -> usize {
        use std::arch::x86_64::*;
        let (n, w, stride) = (out.len(), self.w, self.stride);
        // In bounds: the strip is padded by 32 past every start below n.
        assert!(self.strip.len() >= w * stride && k0 + w - 1 + 8 * V <= stride);
        let bases: [*const f32; V] = std::array::from_fn(|j| self.strip.as_ptr().add(k0 + 8 * j));
        let sums = window_sums_avx2::<V>(self.ws, ka, w, stride, bases);
        let mut buf = [0.0f32; 32];
        let m = (8 * V).min(n - k0);
        for (src, dst) in sums.iter().zip([&mut *out, &mut *sb, &mut *sbb]) {
            for (j, &v) in src.iter().enumerate() {
                _mm256_storeu_ps(buf.as_mut_ptr().add(8 * j), v);
            }
            dst[k0..k0 + m].copy_from_slice(&buf[..m]);
        }
        8 * V
    }
}

/// `Σ w·a'·b`, `Σ w·b`, `Σ w·b²` for `V` blocks of 8 candidates, block `j` reading its
/// window row `r` at `bases[j] + r·stride + c`.
///
/// # Safety
/// The CPU has AVX2 and FMA, `ws` and `ka` hold `w²` values, and every block can read
/// `w` rows of `w − 1 + 8` values.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn window_sums_avx2<const V: usize>(
    ws: &[f32],
    ka: &[f32],
    w: usize,
    stride: usize,
    bases: [*const f32; V],
) -> [[std::arch::x86_64::__m256; V]; 3] {
    use std::arch::x86_64::*;
    let mut a = [_mm256_setzero_ps(); V];
    let mut p = [_mm256_setzero_ps(); V];
    let mut q = [_mm256_setzero_ps(); V];
    assert!(ka.len() == w * w && ws.len() == w * w);
    for r in 0..w {
        let (kr, kar) = (&ws[r * w..(r + 1) * w], &ka[r * w..(r + 1) * w]);
        for c in 0..w {
            let k = _mm256_set1_ps(*kr.get_unchecked(c));
            let kav = _mm256_set1_ps(*kar.get_unchecked(c));
            for j in 0..V {
                let bv = _mm256_loadu_ps(bases[j].add(r * stride + c));
                let kb = _mm256_mul_ps(k, bv);
                a[j] = _mm256_fmadd_ps(kav, bv, a[j]);
                p[j] = _mm256_add_ps(p[j], kb);
                q[j] = _mm256_fmadd_ps(kb, bv, q[j]);
            }
        }
    }
    [a, p, q]
}

/// The lowest ZNCC cost of at most 8 candidates `xb0 + k` on each of several rows
/// `ybs` of `b`: what [`zncc_strip`] would give, row by row, with the rows' candidates
/// side by side in the AVX registers (one row alone would leave the FMA units idle,
/// waiting on each other's results).
pub(super) fn zncc_short_rows(
    win: &ZnccWindow,
    b: &GrayImage,
    ybs: &[usize],
    xb0: usize,
    n: usize,
) -> Vec<f32> {
    let lowest = |costs: &[f32]| costs[argmin(costs)];
    #[cfg(target_arch = "x86_64")]
    if n <= 8 && is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
        let h = win.h;
        let w = 2 * h + 1;
        let span = n + w - 1;
        let stride = span + 8;
        let mean = win.mean as f32;
        let mut strips = vec![0.0f32; ybs.len() * w * stride];
        for (strip, &yb) in strips.chunks_exact_mut(w * stride).zip(ybs) {
            for r in 0..w {
                let src = &b.row(yb + r - h)[xb0 - h..xb0 - h + span];
                for (t, &v) in strip[r * stride..].iter_mut().zip(src) {
                    *t = v - mean;
                }
            }
        }
        let ka: Vec<f32> = win
            .ws
            .iter()
            .zip(&win.patch)
            .map(|(&k, &a)| k * a)
            .collect();
        let mut sums = vec![[[0.0f32; 8]; 3]; ybs.len()];
        for (g, group) in sums.chunks_mut(4).enumerate() {
            let base = |j: usize| strips[(4 * g + j) * w * stride..].as_ptr();
            // SAFETY: the CPU has the features; each strip holds w rows of stride ≥ w − 1 + 8.
            unsafe {
                use std::arch::x86_64::*;
                let m = group.len();
                let mut put = |src: &[[__m256; 4]; 3], m: usize| {
                    for (k, sum) in src.iter().enumerate() {
                        for (j, &v) in sum.iter().enumerate().take(m) {
                            _mm256_storeu_ps(group[j][k].as_mut_ptr(), v);
                        }
                    }
                };
                let zero = _mm256_setzero_ps();
                let pad = |s: [[__m256; 1]; 3]| s.map(|v| [v[0], zero, zero, zero]);
                match m {
                    1 => put(
                        &pad(window_sums_avx2::<1>(&win.ws, &ka, w, stride, [base(0)])),
                        1,
                    ),
                    _ => {
                        let bases: [*const f32; 4] = std::array::from_fn(|j| base(j.min(m - 1)));
                        put(&window_sums_avx2::<4>(&win.ws, &ka, w, stride, bases), m)
                    }
                }
            }
        }
        return sums
            .iter()
            .map(|[a, p, q]| {
                let mut out = a[..n].to_vec();
                zncc_finish(win, &p[..n], &q[..n], &mut out);
                lowest(&out)
            })
            .collect();
    }
    ybs.iter()
        .map(|&yb| {
            let mut out = vec![0.0f32; n];
            zncc_strip(win, b, yb, xb0, n, &mut out);
            lowest(&out)
        })
        .collect()
}

/// Adaptive support weights (Yoon & Kweon 2006): pixels of the window that look like
/// its centre count more, so a window reaching across a depth edge is ruled by the
/// centre's own surface rather than by whatever has more contrast.
pub(super) fn support_weights(img: &GrayImage, x: usize, y: usize, h: usize) -> Vec<f32> {
    let w = 2 * h + 1;
    let mut centre = 0.0;
    let mut count = 0.0;
    for yy in y.saturating_sub(1)..=(y + 1).min(img.height() - 1) {
        for xx in x.saturating_sub(1)..=(x + 1).min(img.width() - 1) {
            centre += img.get(xx, yy);
            count += 1.0;
        }
    }
    centre /= count;
    let per_px = 1.0 / (h as f32).max(1.0);
    let per_grey = 1.0 / limits::GAMMA_GREY;
    let mut out = vec![0.0f32; w * w];
    // The exponents first, in loops the compiler can vectorise, then the exponentials.
    for (r, dst) in out.chunks_exact_mut(w).enumerate() {
        let row = &img.row(y + r - h)[x - h..=x + h];
        let dr = (r as f32 - h as f32).powi(2);
        for (c, (o, &v)) in dst.iter_mut().zip(row).enumerate() {
            let dist = (dr + (c as f32 - h as f32).powi(2)).sqrt() * per_px;
            let diff = (v - centre).abs() * per_grey;
            *o = -(diff + dist);
        }
    }
    exp_in_place(&mut out);
    out
}

/// `v ← eᵛ` eight at a time (the tail padded, so that every value goes through the
/// same approximation): a call to the C library's `expf` per window pixel cost as
/// much as the rest of the weights together.
pub(super) fn exp_in_place(values: &mut [f32]) {
    let mut chunks = values.chunks_exact_mut(8);
    for c in &mut chunks {
        let v: [f32; 8] = (*c).try_into().expect("chunks of eight");
        c.copy_from_slice(&wide::f32x8::from(v).exp().to_array());
    }
    let tail = chunks.into_remainder();
    if !tail.is_empty() {
        let mut v = [0.0f32; 8];
        v[..tail.len()].copy_from_slice(tail);
        let e = wide::f32x8::from(v).exp().to_array();
        tail.copy_from_slice(&e[..tail.len()]);
    }
}

/// 5×5 census bits (24 per pixel) for a `cols`×`rows` block whose top-left pixel is
/// `(x0, y0)`; neighbours outside the picture are clamped to its edge.
pub(super) fn census_block(
    img: &GrayImage,
    x0: usize,
    y0: usize,
    cols: usize,
    rows: usize,
) -> Vec<u32> {
    let (w, h) = (img.width() as isize, img.height() as isize);
    let clamped =
        |x: isize, y: isize| img.get(x.clamp(0, w - 1) as usize, y.clamp(0, h - 1) as usize);
    let mut out = Vec::with_capacity(cols * rows);
    for r in 0..rows as isize {
        let y = y0 as isize + r;
        let interior_rows = y >= 2 && y + 2 < h;
        let near: Option<[&[f32]; 5]> =
            interior_rows.then(|| std::array::from_fn(|k| img.row((y + k as isize - 2) as usize)));
        for c in 0..cols as isize {
            let x = x0 as isize + c;
            let mut bits = 0u32;
            match near {
                // The common case, without clamping: slices of the five rows.
                Some(rows5) if x >= 2 && x + 2 < w => {
                    let xu = x as usize;
                    let centre = rows5[2][xu];
                    for row in &rows5 {
                        for &v in &row[xu - 2..=xu + 2] {
                            bits = (bits << 1) | (v < centre) as u32;
                        }
                    }
                    // 25 comparisons were shifted in, the centre's among them (bit 12,
                    // counting from the last): remove it to keep 24 bits.
                    bits = ((bits >> 13) << 12) | (bits & 0xFFF);
                }
                _ => {
                    let centre = clamped(x, y);
                    for dy in -2..=2 {
                        for dx in -2..=2 {
                            if dx == 0 && dy == 0 {
                                continue;
                            }
                            bits = (bits << 1) | (clamped(x + dx, y + dy) < centre) as u32;
                        }
                    }
                }
            }
            out.push(bits);
        }
    }
    out
}
