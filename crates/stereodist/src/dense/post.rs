//! From a row of aggregated costs to disparities, and the clean-up of the whole map:
//! winner-takes-all with uniqueness test and subpixel refinement, left-right check,
//! speckle filter, background fill.

use super::simd::{lanes_fn, simd_fn, Lanes, LANES};
use super::{DenseOptions, DisparityMap};
use rayon::prelude::*;

/// The winner-takes-all settings, copied out of [`DenseOptions`].
pub(crate) struct WtaParams {
    nd: usize,
    np: usize,
    min_disp: i32,
    uniqueness_pct: u32,
    lr_max_diff: Option<u32>,
    subpixel: bool,
}

impl WtaParams {
    /// `np`: the stride of a pixel in the rows given to [`wta_row`], a multiple of 16.
    pub(crate) fn new(opts: &DenseOptions, min_disp: i32, nd: usize, np: usize) -> Self {
        WtaParams {
            nd,
            np,
            min_disp,
            uniqueness_pct: opts.uniqueness_pct,
            lr_max_diff: opts.lr_max_diff,
            subpixel: opts.subpixel,
        }
    }
}

/// All ones in the lanes of the chunk at `o` that lie at or beyond `nd`.
#[inline(always)]
fn pad_mask<L: Lanes>(o: usize, nd: usize) -> L {
    L::iota(o as u16).lt(L::splat(nd as u16)).eq(L::splat(0))
}

/// The chunk at `o` with the lanes at or beyond `nd` set to `u16::MAX`.
#[inline(always)]
fn masked<L: Lanes>(s: &[u16], o: usize, nd: usize) -> L {
    let v = L::load(s, o);
    if o + LANES > nd {
        v.or(pad_mask(o, nd))
    } else {
        v
    }
}

/// Best (lowest cost, smallest index on ties) and second best outside best ± 1 of one
/// pixel's costs; the lanes `nd..` are ignored. Each
/// step is a SIMD operation per chunk: the minimum, then the chunk holding it, then
/// the minimum with best ± 1 masked.
#[inline(always)]
fn best_two<L: Lanes>(s: &[u16], nd: usize) -> (usize, u16, u16) {
    let np = s.len();
    // Per lane: the minimum over the chunks and the first chunk holding it; then the
    // smallest disparity among the lanes that hold the overall minimum. No branches.
    let mut mv = L::splat(u16::MAX);
    let mut mo = L::splat(0);
    for o in (0..np / LANES).map(|c| c * LANES) {
        let v = masked::<L>(s, o, nd);
        // `v < mv` exactly where the minimum does not stay: one comparison, not three.
        let nm = mv.min(v);
        mo = L::splat(o as u16).select(nm.eq(mv), mo);
        mv = nm;
    }
    let (best, k) = mv.argmin(mo.add(L::iota(0)));
    let k = (k as usize).min(nd - 1);
    // Lane index − (k − 1) is below 3 exactly for best ± 1.
    let three = L::splat(3);
    let mut sv = L::splat(u16::MAX);
    for o in (0..np / LANES).map(|c| c * LANES) {
        let mut v = masked::<L>(s, o, nd);
        // Only the one or two chunks that hold best ± 1 need the mask.
        if o <= k + 1 && k <= o + LANES {
            v = v.or(L::iota((o as u16).wrapping_sub(k as u16).wrapping_add(1)).lt(three));
        }
        sv = sv.min(v);
    }
    (k, best, sv.hmin())
}

lanes_fn! {
    /// Disparities and confidences of one row from its costs `s[x·np + k]`: left
    /// winner, uniqueness, subpixel, and the left-right check against the winner of
    /// the right picture's pixels, found from the same costs (`S_right(x_r, d) =
    /// S(x_r + d, d)`).
    pub(crate) fn wta_row<L>(s: &[u16], w: usize, p: &WtaParams) -> (Vec<f32>, Vec<f32>) {
        let (nd, np) = (p.nd, p.np);
        let mut disp = vec![f32::INFINITY; w];
        let mut conf = vec![0f32; w];
        let mut ks = vec![0u16; w];
        // Right winners (cost, index), at `off + w − 1 − x_r`: reversed so that each
        // left pixel's update runs forward over contiguous memory, with room on both
        // sides for the lanes whose right pixel lies outside the picture.
        let check = p.lr_max_diff.is_some();
        let off = np + w;
        let len = if check { 3 * w + 3 * np } else { 0 };
        let mut rcost = vec![u16::MAX; len];
        let mut rk = vec![0u16; len];
        if check {
            // Left pixel x updates the right winners at j0(x) + 0..np, and j0 falls by
            // one per pixel: in plain order every load would overlap the previous
            // pixel's stores shifted by one lane, which defeats store forwarding and
            // stalls. In the order x = r, r + 16, r + 32, … the overlaps are whole
            // chunks. Ties go to whichever pixel comes first in this order.
            for r in 0..LANES.min(w) {
                for x in (r..w).step_by(LANES) {
                    let sx = &s[x * np..(x + 1) * np];
                    let j0 = (off as i64 + w as i64 - 1 - x as i64 + p.min_disp as i64) as usize;
                    for o in (0..np / LANES).map(|c| c * LANES) {
                        let v = masked::<L>(sx, o, nd);
                        let rc = L::load(&rcost, j0 + o);
                        let nm = rc.min(v);
                        nm.store(&mut rcost, j0 + o);
                        // `v < rc` exactly where the minimum moved.
                        L::iota(o as u16)
                            .select(nm.eq(rc), L::load(&rk, j0 + o))
                            .store(&mut rk, j0 + o);
                    }
                }
            }
        }
        let (mut best, mut second) = (vec![0u16; w], vec![0u16; w]);
        let (mut lo, mut hi) = (vec![0u16; w], vec![0u16; w]);
        for x in 0..w {
            let sx = &s[x * np..(x + 1) * np];
            let (k, b, s2) = best_two::<L>(sx, nd);
            (ks[x], best[x], second[x]) = (k as u16, b, s2);
            // Read unconditionally (used only for 0 < k < nd − 1).
            lo[x] = sx[k.max(1) - 1];
            hi[x] = sx[(k + 1).min(np - 1)];
        }
        let mut agree = vec![1u16; w];
        if let Some(max_diff) = p.lr_max_diff {
            for x in 0..w {
                let k = ks[x];
                let xr = x as i64 - p.min_disp as i64 - k as i64;
                // A match outside the right picture: the right camera does not see the
                // point, so nothing confirms the value, which the aggregation merely
                // carried over from the neighbours.
                let inside = xr >= 0 && xr < w as i64;
                let kr = if inside { rk[off + w - 1 - xr as usize] } else { 0 };
                agree[x] = (inside && (k as i64 - kr as i64).unsigned_abs() <= max_diff as u64) as u16;
            }
        }
        decide(
            &ks,
            &best,
            &second,
            &lo,
            &hi,
            &mut agree,
            p.uniqueness_pct as i32,
            p.subpixel,
            p.min_disp as f32,
            nd,
            u16::MAX,
            &mut disp,
            &mut conf,
        );
        (disp, conf)
    }
}

simd_fn! {
    /// Each pixel's disparity and confidence from its winner `ks` (an index into the
    /// disparities from `md`), its cost `best`, the lowest cost away from it
    /// `second` (`none` when there is none), the costs `lo`, `hi` beside it, and the
    /// left-right check's verdict `agree` (0 or 1, which becomes whether the pixel is
    /// kept), in plain arithmetic that LLVM vectorises: the last step of both
    /// methods' winner-takes-all.
    pub(crate) fn decide(
        ks: &[u16], best: &[u16], second: &[u16], lo: &[u16], hi: &[u16], agree: &mut [u16],
        uniq: i32, subpixel: bool, md: f32, nd: usize, none: u16, disp: &mut [f32], conf: &mut [f32],
    ) {
        let w = disp.len();
        let (ks, best, second) = (&ks[..w], &best[..w], &second[..w]);
        let (lo, hi, agree, conf) = (&lo[..w], &hi[..w], &mut agree[..w], &mut conf[..w]);
        // Bitwise `&` rather than `&&` throughout, and three loops: LLVM's cost model
        // vectorises each alone but not the three as one.
        for x in 0..w {
            let (b, s2) = (best[x] as i32, second[x] as i32);
            let has2 = s2 < none as i32;
            let unique = !((uniq > 0) & has2 & (s2 * (100 - uniq) < b * 100));
            agree[x] = (unique & (agree[x] != 0)) as u16;
        }
        for x in 0..w {
            // i32, not u32: AVX2 converts only signed integers to floats.
            let (k, b) = (ks[x] as i32, best[x] as i32);
            // the parabola's vertex through the costs at k − 1, k, k + 1
            let (c0, c2) = (lo[x] as i32, hi[x] as i32);
            let den = c0 + c2 - 2 * b;
            let curved = subpixel & (k > 0) & (k + 1 < nd as i32) & (den > 0);
            let step = (c0 - c2) as f32 / (2 * den.max(1)) as f32;
            let v = k as f32 + if curved { step } else { 0.0 };
            // +∞ when rejected, −∞ when kept (v + md is finite): a plain select here
            // kept the loop scalar.
            let bound = (1 - 2 * agree[x] as i32) as f32 * f32::INFINITY;
            disp[x] = (v + md).max(bound);
        }
        for x in 0..w {
            // 1 − best / second: 1 with no second candidate, 0 when it costs 0 too
            let (b, s2) = (best[x] as i32, second[x] as i32);
            let u = (1.0 - b as f32 / s2.max(1) as f32).clamp(0.0, 1.0);
            let u = if s2 < none as i32 { u } else { 1.0 };
            let u = if s2 == 0 { 0.0 } else { u };
            conf[x] = if agree[x] != 0 { u } else { 0.0 };
        }
    }
}

/// The clean-up common to both methods: median, speckle filter, the surface fill,
/// then the optional background fill. `img`: the left picture's grey bytes. The plain
/// surfaces depend on the picture alone, so they are found while the median and the
/// speckle filter run.
pub(crate) fn finish(map: &mut DisparityMap, img: &[u8], opts: &DenseOptions) {
    let (w, h) = (map.width, map.height);
    let (_, surfaces) = rayon::join(
        || {
            if opts.median {
                median3(map);
            }
            if opts.speckle_size > 0 {
                filter_speckles(map, opts.speckle_size, opts.speckle_range);
            }
        },
        || opts.fill_surfaces.then(|| plain_surfaces(img, w, h)),
    );
    if let Some(surfaces) = surfaces {
        fill_surfaces(map, &surfaces);
    }
    if opts.fill {
        fill_rows(&mut map.data, map.width);
        for (c, d) in map.confidence.iter_mut().zip(&map.data) {
            if !d.is_finite() {
                *c = 0.0;
            }
        }
        // confidences of filled pixels were already 0 (they were invalid)
    }
}

/// 3×3 median of the disparities, invalid ones counted as `+∞`; pixels that were
/// invalid stay invalid, and a valid pixel whose median is `+∞` (5 or more invalid
/// neighbours) keeps its value. Removes isolated outliers and smooths the integer
/// staircase of slanted surfaces without moving edges.
///
/// Exact median of 9 by the column-sort method: sort each column of 3, then the median
/// is `med3(max of the minima, med3 of the middles, min of the maxima)`; every step is
/// a `min`/`max` over a row slice, which LLVM vectorises.
pub(crate) fn median3(map: &mut DisparityMap) {
    let (w, h) = (map.width, map.height);
    if w < 3 || h < 3 {
        return;
    }
    let src = map.data.clone();
    map.data.par_chunks_mut(w).enumerate().for_each_init(
        || {
            [
                vec![0f32; w + 2],
                vec![0f32; w + 2],
                vec![0f32; w + 2],
                vec![0f32; w],
            ]
        },
        |[lo, mid, hi, out], (y, row)| {
            let r = |dy: i64| {
                let yy = (y as i64 + dy).clamp(0, h as i64 - 1) as usize;
                &src[yy * w..(yy + 1) * w]
            };
            median_row(r(-1), r(0), r(1), lo, mid, hi, out);
            for (d, &m) in row.iter_mut().zip(&*out) {
                if d.is_finite() && m.is_finite() {
                    *d = m;
                }
            }
        },
    );
}

simd_fn! {
    fn median_row(
        a: &[f32], b: &[f32], c: &[f32],
        lo: &mut [f32], mid: &mut [f32], hi: &mut [f32], out: &mut [f32],
    ) {
        let w = a.len();
        // Sorted columns, one column of padding (the edge replicated) on each side.
        for x in 0..w {
            let (p, q, r) = (a[x], b[x], c[x]);
            let (l1, h1) = (p.min(q), p.max(q));
            lo[x + 1] = l1.min(r);
            let h2 = l1.max(r);
            mid[x + 1] = h1.min(h2);
            hi[x + 1] = h1.max(h2);
        }
        for v in [&mut *lo, &mut *mid, &mut *hi] {
            v[0] = v[1];
            v[w + 1] = v[w];
        }
        let med3 = |p: f32, q: f32, r: f32| p.min(q).max(p.max(q).min(r));
        for x in 0..w {
            let l = lo[x].max(lo[x + 1]).max(lo[x + 2]);
            let m = med3(mid[x], mid[x + 1], mid[x + 2]);
            let u = hi[x].min(hi[x + 1]).min(hi[x + 2]);
            out[x] = med3(l, m, u);
        }
    }
}

/// Makes invalid every 4-connected region (neighbours within `range` px of each
/// other) smaller than `min_size` pixels, as OpenCV's `filterSpeckles`.
///
/// The regions are found as [`RunRegions`]: each row is cut into runs of valid
/// pixels joined to their left neighbour, and a run joins the runs of the row above
/// that it touches through one joined pixel.
pub(crate) fn filter_speckles(map: &mut DisparityMap, min_size: usize, range: f32) {
    let (w, h) = (map.width, map.height);
    if w == 0 || h == 0 || w * h > u32::MAX as usize {
        return;
    }
    let data = &map.data;
    let row = |y: usize| &data[y * w..(y + 1) * w];
    let runs: Vec<Vec<(u32, u32)>> = (0..h)
        .into_par_iter()
        .map_init(
            || vec![0u8; w + 1],
            |marks, y| {
                speckle_marks(row(y), range, marks);
                row_runs(marks)
            },
        )
        .collect();
    let regions = RunRegions::new(&runs, |y, join| {
        let (up, down) = (row(y - 1), row(y));
        join_rows(
            &runs[y - 1],
            &runs[y],
            |x| (up[x] - down[x]).abs() <= range,
            join,
        );
    });
    let regions = &regions;
    map.data
        .par_chunks_mut(w)
        .zip(map.confidence.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, (d, c))| {
            for (k, &(a, b)) in runs[y].iter().enumerate() {
                if (regions.size_of(regions.first[y] + k) as usize) < min_size {
                    let (a, b) = (a as usize, b as usize);
                    d[a..b].fill(f32::INFINITY);
                    c[a..b].fill(0.0);
                }
            }
        });
}

/// The runs `[a, b)` of a row from its marks (see [`speckle_marks`]): bit 0 of
/// `marks[x]` where a run starts at `x`, bit 1 where one ends just before `x`
/// (`marks.len()` is the row's length + 1). Most marks are 0, so they are read eight
/// at a time and the branches are taken only at the runs' ends.
fn row_runs(marks: &[u8]) -> Vec<(u32, u32)> {
    let mut runs = Vec::new();
    let mut start = 0u32;
    let mut visit = |x: usize, m: u8| {
        if m & 2 != 0 {
            runs.push((start, x as u32));
        }
        if m & 1 != 0 {
            start = x as u32;
        }
    };
    let words = marks.chunks_exact(8);
    let tail = words.remainder();
    for (k, word) in words.enumerate() {
        let mut bits = u64::from_le_bytes(word.try_into().unwrap());
        while bits != 0 {
            let byte = bits.trailing_zeros() as usize / 8;
            visit(k * 8 + byte, word[byte]);
            bits &= !(0xff << (byte * 8));
        }
    }
    let base = marks.len() - tail.len();
    for (j, &m) in tail.iter().enumerate() {
        if m != 0 {
            visit(base + j, m);
        }
    }
    runs
}

/// The mark of [`row_runs`] at a pixel that is `valid`, whose left neighbour is
/// valid (`before`), and that continues its neighbour's run (`cont`).
#[inline(always)]
fn mark(valid: bool, before: bool, cont: bool) -> u8 {
    (valid & !cont) as u8 | (((before & !cont) as u8) << 1)
}

simd_fn! {
    /// The marks of [`row_runs`] for a row of disparities: runs of valid (finite)
    /// values, each within `range` of its left neighbour. `marks.len() = d.len() + 1`.
    fn speckle_marks(d: &[f32], range: f32, marks: &mut [u8]) {
        let n = d.len();
        let marks = &mut marks[..n + 1];
        if n == 0 {
            marks[0] = 0;
            return;
        }
        marks[0] = d.first().is_some_and(|v| v.is_finite()) as u8;
        for ((m, &v), &u) in marks[1..n].iter_mut().zip(&d[1..]).zip(&d[..n - 1]) {
            let (valid, before) = (v.is_finite(), u.is_finite());
            *m = mark(valid, before, valid & before & ((v - u).abs() <= range));
        }
        marks[n] = (d.last().is_some_and(|v| v.is_finite()) as u8) << 1;
    }
}

simd_fn! {
    /// The marks of [`row_runs`] for a row of grey levels `g` whose plain pixels are
    /// `p[x] ≠ 0`: runs of plain pixels, each within [`PLAIN_STEP`] of its left
    /// neighbour. `marks.len() = g.len() + 1`.
    fn plain_marks(g: &[u8], p: &[u8], marks: &mut [u8]) {
        let n = g.len();
        let (p, marks) = (&p[..n], &mut marks[..n + 1]);
        if n == 0 {
            marks[0] = 0;
            return;
        }
        marks[0] = p.first().is_some_and(|&v| v != 0) as u8;
        let pairs = g[1..].iter().zip(&g[..n - 1]).zip(p[1..].iter().zip(&p[..n - 1]));
        for (m, ((&v, &u), (&pv, &pu))) in marks[1..n].iter_mut().zip(pairs) {
            let (valid, before) = (pv != 0, pu != 0);
            *m = mark(valid, before, valid & before & (v.abs_diff(u) <= PLAIN_STEP));
        }
        marks[n] = (p.last().is_some_and(|&v| v != 0) as u8) << 1;
    }
}

/// Calls `join(i, j)` (run indices within the two rows) for each run `i` of the upper
/// row and `j` of the lower row that touch through a column `x` where the two pixels
/// are `close(x)`: the two rows' runs are walked together in order of position.
#[inline(always)]
fn join_rows(
    up_runs: &[(u32, u32)],
    down_runs: &[(u32, u32)],
    close: impl Fn(usize) -> bool,
    join: &mut dyn FnMut(usize, usize),
) {
    let (mut i, mut j) = (0, 0);
    while i < up_runs.len() && j < down_runs.len() {
        let ((a0, a1), (b0, b1)) = (up_runs[i], down_runs[j]);
        let (lo, hi) = (a0.max(b0) as usize, a1.min(b1) as usize);
        if (lo..hi).any(&close) {
            join(i, j);
        }
        if a1 <= b1 {
            i += 1;
        } else {
            j += 1;
        }
    }
}

/// The 4-connected regions of a picture's runs (see [`row_runs`]), by union–find
/// over runs rather than pixels: a run joins the runs of the row above that it
/// touches, bands of rows in parallel, then their boundaries, and a region's size is
/// the sum of its runs' lengths. A map's or a picture's regions are long runs, so
/// this touches most pixels only in the row scan: the same regions as a flood fill,
/// without its serial walk or a label per pixel.
struct RunRegions {
    /// `first[y]`: the index of row `y`'s first run among all runs.
    first: Vec<usize>,
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl RunRegions {
    /// `touch(y, join)` calls `join(i, j)` for the runs `i` of row `y − 1` and `j` of
    /// row `y` (indices within their rows) that belong together.
    fn new(
        runs: &[Vec<(u32, u32)>],
        touch: impl Fn(usize, &mut dyn FnMut(usize, usize)) + Sync,
    ) -> Self {
        let h = runs.len();
        let mut first = Vec::with_capacity(h + 1);
        first.push(0usize);
        for r in runs {
            first.push(first.last().unwrap() + r.len());
        }
        let n = first[h];
        let mut parent: Vec<u32> = (0..n as u32).collect();
        let mut size: Vec<u32> = runs.iter().flatten().map(|&(a, b)| b - a).collect();
        let starts = &first;
        let joins = |y: usize, parent: &mut [u32], size: &mut [u32], base: usize| {
            touch(y, &mut |i, j| {
                union(parent, size, base, starts[y - 1] + i, starts[y] + j)
            });
        };
        // Bands of rows in parallel, each on its own runs' slice of `parent` and `size`.
        let band = h.div_ceil(rayon::current_num_threads()).max(32);
        {
            let mut jobs = Vec::new();
            let (mut p, mut s) = (&mut parent[..], &mut size[..]);
            for y0 in (0..h).step_by(band) {
                let y1 = (y0 + band).min(h);
                let (bp, rest_p) = p.split_at_mut(first[y1] - first[y0]);
                let (bs, rest_s) = s.split_at_mut(first[y1] - first[y0]);
                jobs.push((y0, y1, bp, bs));
                (p, s) = (rest_p, rest_s);
            }
            jobs.into_par_iter().for_each(|(y0, y1, bp, bs)| {
                for y in y0 + 1..y1 {
                    joins(y, bp, bs, first[y0]);
                }
            });
        }
        for y in (band..h).step_by(band) {
            joins(y, &mut parent, &mut size, 0);
        }
        RunRegions {
            first,
            parent,
            size,
        }
    }

    /// The root run of run `i`'s region.
    fn root(&self, mut i: usize) -> usize {
        while self.parent[i] as usize != i {
            i = self.parent[i] as usize;
        }
        i
    }

    /// The pixels of run `i`'s region.
    fn size_of(&self, i: usize) -> u32 {
        self.size[self.root(i)]
    }
}

/// Joins the regions of runs `a` and `b` (global indices; `parent` and `size` begin at
/// run `base`), the smaller under the larger, halving the paths walked.
#[inline(always)]
fn union(parent: &mut [u32], size: &mut [u32], base: usize, a: usize, b: usize) {
    let mut find = |mut i: usize| loop {
        let p = parent[i - base] as usize;
        if p == i {
            return i;
        }
        let gp = parent[p - base];
        parent[i - base] = gp;
        i = gp as usize;
    };
    let (ra, rb) = (find(a), find(b));
    if ra == rb {
        return;
    }
    let (big, small) = if size[ra - base] >= size[rb - base] {
        (ra, rb)
    } else {
        (rb, ra)
    };
    parent[small - base] = big as u32;
    size[big - base] += size[small - base];
}

/// A pixel is plain when the grey levels of its 3×3 neighbourhood span at most this
/// many levels: sensor noise on a plain print or paint stays below, texture and
/// edges do not.
const PLAIN_RANGE: u8 = 8;
/// Neighbouring plain pixels belong to one surface when their grey levels differ by
/// at most this.
const PLAIN_STEP: u8 = 3;
/// Plain regions smaller than this are left to the aggregation, which bridges them.
const PLAIN_MIN_PX: usize = 150;
/// Share of a region's valid rim that must lie within [`RIM_TOL_PX`] of the plane
/// fitted to it: one surface all round. A region spanning two depths fails.
const RIM_INLIERS: f64 = 0.85;
const RIM_TOL_PX: f64 = 1.0;
/// Gives the plain surfaces bounded by edges the plane of their rim. Inside a plain
/// board the matching costs are flat (noise only), so SGM's answer there is a guess
/// that the left-right check mostly rejects and that is wrong where it survives;
/// the board's outline and inner features, just inside its rim, are matched well.
/// So: a 4-connected region of plain pixels (grey range ≤ [`PLAIN_RANGE`] around
/// each, steps ≤ [`PLAIN_STEP`]) of at least [`PLAIN_MIN_PX`] pixels, not touching
/// the picture's border, whose valid rim (the pixels just outside it) lies on one
/// plane `d = a·x + b·y + c` (≥ [`RIM_INLIERS`] within [`RIM_TOL_PX`], fitted by
/// least squares and refitted to its inliers) takes that plane wherever its own
/// value is missing or more than [`RIM_TOL_PX`] off. Everything else — occlusions,
/// textured mismatches, plain areas open to the border (sky) or between two depths
/// — is left as it was. Filled pixels have confidence 0.
///
/// The regions come from [`plain_surfaces`], which needs only the picture.
pub(crate) fn fill_surfaces(map: &mut DisparityMap, surfaces: &[Surface]) {
    let w = map.width;
    let mut rim: Vec<u32> = Vec::new();
    for s in surfaces {
        rim.clear();
        rim.extend(
            s.rim
                .iter()
                .copied()
                .filter(|&j| map.data[j as usize].is_finite()),
        );
        if rim.len() < 12 {
            continue;
        }
        rim.dedup();
        let Some(plane) = rim_plane(&rim, &map.data, w) else {
            continue;
        };
        for &i in &s.px {
            let i = i as usize;
            let (x, y) = (i % w, i / w);
            let d = plane[0] * x as f64 + plane[1] * y as f64 + plane[2];
            if !map.data[i].is_finite() || (map.data[i] as f64 - d).abs() > RIM_TOL_PX {
                map.data[i] = d as f32;
                map.confidence[i] = 0.0;
            }
        }
    }
}

/// A plain region of [`fill_surfaces`] that is closed off from the picture's border
/// and large enough, found from the picture alone.
pub(crate) struct Surface {
    /// Its pixels' indices (not coordinates: these are held while the speckle
    /// filter runs, and half the bytes keep that within the memory plan).
    px: Vec<u32>,
    /// The indices of its non-plain 4-neighbours, once for each member beside one
    /// (the count of the valid ones decides whether the rim is enough), sorted.
    rim: Vec<u32>,
}

/// The regions [`fill_surfaces`] may fill in a `w × h` picture: the regions of runs
/// of plain pixels (see [`RunRegions`]), their pixels and rim gathered only for the
/// regions that qualify.
pub(crate) fn plain_surfaces(img: &[u8], w: usize, h: usize) -> Vec<Surface> {
    if img.len() != w * h || w < 3 || h < 3 || w * h > u32::MAX as usize {
        return Vec::new();
    }
    let plain = plain_pixels(img, w, h);
    let at = |y: usize| (&img[y * w..(y + 1) * w], &plain[y * w..(y + 1) * w]);
    let step = |a: u8, b: u8| a.abs_diff(b) <= PLAIN_STEP;
    let runs: Vec<Vec<(u32, u32)>> = (0..h)
        .into_par_iter()
        .map_init(
            || vec![0u8; w + 1],
            |marks, y| {
                let (g, p) = at(y);
                plain_marks(g, p, marks);
                row_runs(marks)
            },
        )
        .collect();
    let regions = RunRegions::new(&runs, |y, join| {
        let (up, down) = (at(y - 1).0, at(y).0);
        join_rows(&runs[y - 1], &runs[y], |x| step(up[x], down[x]), join);
    });
    // A region touching the picture's outer two pixels is open: its outline may lie
    // outside the picture.
    let roots: Vec<usize> = (0..regions.parent.len()).map(|i| regions.root(i)).collect();
    let mut open = vec![false; roots.len()];
    for (y, row) in runs.iter().enumerate() {
        for (k, &(a, b)) in row.iter().enumerate() {
            if y <= 1 || y + 2 >= h || a <= 1 || b as usize + 1 >= w {
                open[roots[regions.first[y] + k]] = true;
            }
        }
    }
    // Surface index of each qualifying root, in raster order of their first runs.
    let mut index = vec![u32::MAX; roots.len()];
    let mut surfaces: Vec<Surface> = Vec::new();
    for (y, row) in runs.iter().enumerate() {
        for (k, &(a, b)) in row.iter().enumerate() {
            let r = roots[regions.first[y] + k];
            if open[r] || (regions.size[r] as usize) < PLAIN_MIN_PX {
                continue;
            }
            if index[r] == u32::MAX {
                index[r] = surfaces.len() as u32;
                surfaces.push(Surface {
                    px: Vec::with_capacity(regions.size[r] as usize),
                    rim: Vec::new(),
                });
            }
            let s = &mut surfaces[index[r] as usize];
            for x in a as usize..b as usize {
                let i = y * w + x;
                s.px.push(i as u32);
                // Plain pixels are never on the border: all four neighbours exist.
                for j in [i - 1, i + 1, i - w, i + w] {
                    if plain[j] == 0 {
                        s.rim.push(j as u32);
                    }
                }
            }
        }
    }
    surfaces.retain(|s| s.rim.len() >= 12);
    for s in &mut surfaces {
        s.rim.sort_unstable();
    }
    surfaces
}

/// 1 at the plain pixels, those whose 3×3 neighbourhood spans at most
/// [`PLAIN_RANGE`] grey levels, 0 elsewhere (the picture's border is never plain).
fn plain_pixels(img: &[u8], w: usize, h: usize) -> Vec<u8> {
    let mut plain = vec![0u8; w * h];
    plain[w..(h - 1) * w]
        .par_chunks_mut(w)
        .enumerate()
        .for_each_init(
            || (vec![0u8; w], vec![0u8; w]),
            |(lo, hi), (k, out)| {
                let row = |y: usize| &img[y * w..(y + 1) * w];
                plain_row(row(k), row(k + 1), row(k + 2), lo, hi, out);
            },
        );
    plain
}

simd_fn! {
    /// One row of [`plain_pixels`] from the rows above, at and below it: the column
    /// ranges first, then three columns at a time.
    fn plain_row(a: &[u8], b: &[u8], c: &[u8], lo: &mut [u8], hi: &mut [u8], out: &mut [u8]) {
        for ((((l, u), &p), &q), &r) in lo.iter_mut().zip(hi.iter_mut()).zip(a).zip(b).zip(c) {
            *l = p.min(q).min(r);
            *u = p.max(q).max(r);
        }
        let w = out.len();
        let lows = lo[..w - 2].iter().zip(&lo[1..w - 1]).zip(&lo[2..]);
        let highs = hi[..w - 2].iter().zip(&hi[1..w - 1]).zip(&hi[2..]);
        for (o, (((&l0, &l1), &l2), ((&u0, &u1), &u2))) in out[1..w - 1].iter_mut().zip(lows.zip(highs)) {
            *o = (u0.max(u1).max(u2) - l0.min(l1).min(l2) <= PLAIN_RANGE) as u8;
        }
    }
}

/// The plane of a region's valid rim, fitted to all of it and refitted twice to its
/// inliers (within 3 × then 1 × [`RIM_TOL_PX`]), or `None` when the rim does not lie on
/// one plane: too few inliers to refit, or fewer than [`RIM_INLIERS`] of it within
/// [`RIM_TOL_PX`].
fn rim_plane(rim: &[u32], data: &[f32], w: usize) -> Option<[f64; 3]> {
    let mut plane = fit_plane(rim, data, w)?;
    let at = |p: &[f64; 3], i: usize| p[0] * (i % w) as f64 + p[1] * (i / w) as f64 + p[2];
    for tol in [3.0 * RIM_TOL_PX, RIM_TOL_PX] {
        let inl: Vec<u32> = rim
            .iter()
            .copied()
            .filter(|&i| (data[i as usize] as f64 - at(&plane, i as usize)).abs() <= tol)
            .collect();
        match fit_plane(&inl, data, w) {
            Some(p) if inl.len() >= 12 => plane = p,
            _ => return None,
        }
    }
    let inliers = rim
        .iter()
        .filter(|&&i| (data[i as usize] as f64 - at(&plane, i as usize)).abs() <= RIM_TOL_PX)
        .count();
    if (inliers as f64) < RIM_INLIERS * rim.len() as f64 {
        return None;
    }
    Some(plane)
}

/// Least-squares plane `d = a·x + b·y + c` through the pixels `idx` of `data`
/// (coordinates centred for conditioning); `None` when degenerate (a line of pixels).
fn fit_plane(idx: &[u32], data: &[f32], w: usize) -> Option<[f64; 3]> {
    let n = idx.len() as f64;
    let (mut mx, mut my) = (0f64, 0f64);
    for &i in idx {
        mx += (i as usize % w) as f64;
        my += (i as usize / w) as f64;
    }
    mx /= n;
    my /= n;
    let (mut sxx, mut sxy, mut syy, mut sd, mut sxd, mut syd) =
        (0f64, 0f64, 0f64, 0f64, 0f64, 0f64);
    for &i in idx {
        let x = (i as usize % w) as f64 - mx;
        let y = (i as usize / w) as f64 - my;
        let d = data[i as usize] as f64;
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
        sd += d;
        sxd += x * d;
        syd += y * d;
    }
    let det = sxx * syy - sxy * sxy;
    let (a, b) = if det > 1e-9 * (sxx * syy).max(1.0) {
        ((sxd * syy - syd * sxy) / det, (syd * sxx - sxd * sxy) / det)
    } else {
        return None;
    };
    let c = sd / n - a * mx - b * my;
    Some([a, b, c])
}

/// The background fill of KITTI's and Middlebury's evaluations, in place: in each row,
/// every run of non-finite values takes the smaller of the two finite values that
/// bound it, or the one finite neighbour at a row's end; a row with no finite value
/// stays as it is. The smaller disparity is the farther surface, which is what an
/// occluded pixel beside a foreground edge usually sees.
pub(crate) fn fill_rows(data: &mut [f32], width: usize) {
    if width == 0 {
        return;
    }
    for row in data.chunks_mut(width) {
        let mut last: Option<usize> = None; // last finite index seen
        let mut x = 0;
        while x < row.len() {
            if row[x].is_finite() {
                last = Some(x);
                x += 1;
                continue;
            }
            let start = x;
            while x < row.len() && !row[x].is_finite() {
                x += 1;
            }
            let left = last.map(|i| row[i]);
            let right = (x < row.len()).then(|| row[x]);
            let v = match (left, right) {
                (Some(a), Some(b)) => a.min(b),
                (Some(a), None) => a,
                (None, Some(b)) => b,
                (None, None) => continue,
            };
            row[start..x].fill(v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn best_two_skips_the_neighbours() {
        use super::super::simd::V;
        let mut s = [0u16; 16];
        s[..7].copy_from_slice(&[9, 3, 1, 2, 8, 4, 7]);
        assert_eq!(
            best_two::<V>(&s, 7),
            (2, 1, 4),
            "padding lanes (0) are ignored"
        );
        let mut s = [9u16; 32];
        s[20] = 0;
        s[21] = 1;
        s[3] = 2;
        assert_eq!(best_two::<V>(&s, 32), (20, 0, 2));
        assert_eq!(best_two::<V>(&[5u16; 16], 2), (0, 5, u16::MAX));
        let mut s = [0u16; 32];
        s[..3].copy_from_slice(&[4, 6, 5]);
        assert_eq!(
            best_two::<V>(&s, 3),
            (0, 4, 5),
            "a whole padding chunk is ignored"
        );
    }

    #[test]
    fn median_of_nine() {
        let (w, h) = (5, 4);
        let mut data: Vec<f32> = (0..w * h).map(|i| (i % w) as f32).collect();
        data[2 * w + 2] = 50.0; // an outlier on a ramp
        data[w + 1] = f32::INFINITY; // a hole stays a hole
        let mut map = DisparityMap {
            width: w,
            height: h,
            data,
            confidence: vec![1.0; w * h],
        };
        median3(&mut map);
        // neighbours of (2, 2): inf, 2, 3 / 1, 50, 3 / 1, 2, 3: the 5th of 9 is 3
        assert_eq!(map.get(2, 2), 3.0, "the outlier takes a neighbour's value");
        assert!(map.get(1, 1).is_infinite());
        assert_eq!(map.get(3, 2), 3.0, "the ramp is kept");
        assert_eq!(map.get(0, 0), 0.0, "edges replicate");
        // brute force on every pixel of a pseudo-random map
        let mut s = 7u32;
        let data: Vec<f32> = (0..w * h)
            .map(|_| {
                s = s.wrapping_mul(1103515245).wrapping_add(12345);
                ((s >> 16) % 9) as f32
            })
            .collect();
        let mut map = DisparityMap {
            width: w,
            height: h,
            data: data.clone(),
            confidence: vec![0.0; w * h],
        };
        median3(&mut map);
        for y in 0..h {
            for x in 0..w {
                let mut v: Vec<f32> = (0..9)
                    .map(|i| {
                        let xx = (x as i64 + i % 3 - 1).clamp(0, w as i64 - 1) as usize;
                        let yy = (y as i64 + i / 3 - 1).clamp(0, h as i64 - 1) as usize;
                        data[yy * w + xx]
                    })
                    .collect();
                v.sort_by(f32::total_cmp);
                assert_eq!(map.get(x, y), v[4], "({x}, {y})");
            }
        }
    }

    /// A small linear congruential generator: the same pseudo-random pictures on
    /// every run.
    fn lcg(seed: u32) -> impl FnMut() -> u32 {
        let mut s = seed;
        move || {
            s = s.wrapping_mul(1103515245).wrapping_add(12345);
            s >> 16
        }
    }

    /// Plain surfaces by a flood fill from each plain pixel, for comparison: each
    /// region's sorted pixels and its rim, in raster order of their first pixels.
    fn surfaces_by_flood(img: &[u8], w: usize, h: usize) -> Vec<(Vec<u32>, Vec<u32>)> {
        let plain = plain_pixels(img, w, h);
        let mut seen = vec![false; w * h];
        let mut out = Vec::new();
        for start in 0..w * h {
            if plain[start] == 0 || seen[start] {
                continue;
            }
            seen[start] = true;
            let (mut px, mut rim, mut stack) = (Vec::new(), Vec::new(), vec![start]);
            while let Some(i) = stack.pop() {
                px.push(i as u32);
                for j in [i - 1, i + 1, i - w, i + w] {
                    if plain[j] == 0 {
                        rim.push(j as u32);
                    } else if !seen[j] && img[j].abs_diff(img[i]) <= PLAIN_STEP {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
            let open = px.iter().any(|&i| {
                let (x, y) = (i as usize % w, i as usize / w);
                x <= 1 || y <= 1 || x + 2 >= w || y + 2 >= h
            });
            if !open && px.len() >= PLAIN_MIN_PX && rim.len() >= 12 {
                px.sort_unstable();
                rim.sort_unstable();
                out.push((px, rim));
            }
        }
        out
    }

    #[test]
    fn plain_surfaces_match_a_flood_fill() {
        // Flat patches of many sizes and grey levels, some touching the border, some
        // split by a gentle ramp into steps, on noise that is not plain; tall enough
        // for several bands of rows.
        for (w, h, seed) in [(90, 140, 3u32), (61, 77, 8), (200, 64, 21)] {
            let mut rnd = lcg(seed);
            let img: Vec<u8> = (0..w * h)
                .map(|i| {
                    let (x, y) = (i % w, i / w);
                    let (cx, cy) = (x / 23, y / 17);
                    if (cx + 2 * cy) % 3 == 0 {
                        (rnd() % 200) as u8
                    } else {
                        // plain cells, some with a ramp of 1 level per 3 px
                        let base = ((cx * 37 + cy * 53) % 180) as u8 + 20;
                        base + if cx % 2 == 0 {
                            (x % 23 / 3) as u8 * 2
                        } else {
                            0
                        } + (rnd() % 2) as u8
                    }
                })
                .collect();
            let want = surfaces_by_flood(&img, w, h);
            assert!(want.len() >= 2, "{w}x{h}: only {} surfaces", want.len());
            let got: Vec<(Vec<u32>, Vec<u32>)> = plain_surfaces(&img, w, h)
                .into_iter()
                .map(|s| {
                    let mut px = s.px;
                    px.sort_unstable();
                    (px, s.rim)
                })
                .collect();
            assert_eq!(got.len(), want.len(), "{w}x{h}");
            for (k, (g, e)) in got.iter().zip(&want).enumerate() {
                assert_eq!(g, e, "{w}x{h} surface {k}");
            }
        }
    }

    /// Speckle regions by a plain flood fill, for comparison.
    fn speckles_by_flood(data: &[f32], w: usize, min_size: usize, range: f32) -> Vec<bool> {
        let h = data.len() / w;
        let mut seen = vec![false; w * h];
        let mut removed = vec![false; w * h];
        for start in 0..w * h {
            if seen[start] || !data[start].is_finite() {
                continue;
            }
            seen[start] = true;
            let (mut stack, mut members) = (vec![start], Vec::new());
            while let Some(i) = stack.pop() {
                members.push(i);
                let (x, y) = (i % w, i / w);
                let mut nb = Vec::new();
                if x > 0 {
                    nb.push(i - 1);
                }
                if x + 1 < w {
                    nb.push(i + 1);
                }
                if y > 0 {
                    nb.push(i - w);
                }
                if y + 1 < h {
                    nb.push(i + w);
                }
                for j in nb {
                    if !seen[j] && data[j].is_finite() && (data[j] - data[i]).abs() <= range {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
            if members.len() < min_size {
                for i in members {
                    removed[i] = true;
                }
            }
        }
        removed
    }

    #[test]
    fn speckle_regions_match_a_flood_fill_across_bands() {
        // Tall enough for several bands of rows, with regions crossing their borders.
        for (w, h, seed, holes) in [(37, 150, 5u32, 7), (64, 97, 11, 3), (5, 300, 2, 4)] {
            let mut rnd = lcg(seed);
            let data: Vec<f32> = (0..w * h)
                .map(|i| {
                    let (x, y) = ((i % w) as f32, (i / w) as f32);
                    if rnd() % holes == 0 {
                        f32::INFINITY
                    } else {
                        // Slanted patches with jumps and noise: regions of many sizes.
                        ((x / 9.0).floor() * 3.0 + (y / 13.0).floor() * 5.0) % 17.0
                            + (rnd() % 3) as f32 * 0.4
                    }
                })
                .collect();
            let want = speckles_by_flood(&data, w, 40, 1.0);
            let mut map = DisparityMap {
                width: w,
                height: h,
                data: data.clone(),
                confidence: vec![1.0; w * h],
            };
            filter_speckles(&mut map, 40, 1.0);
            let removed = want.iter().filter(|&&r| r).count();
            assert!(
                removed > 100 && removed < w * h / 2,
                "{w}x{h}: {removed} removed"
            );
            for i in 0..w * h {
                assert_eq!(
                    map.data[i].is_infinite(),
                    !data[i].is_finite() || want[i],
                    "{w}x{h} px {i}"
                );
                if want[i] {
                    assert_eq!(map.confidence[i], 0.0);
                }
            }
        }
    }

    #[test]
    fn speckles_are_removed() {
        let (w, h) = (6, 4);
        let mut data = vec![10.0f32; w * h];
        data[7] = 30.0; // a single-pixel island
        data[8] = 31.0; // and its neighbour within range: a 2-pixel island
        let mut map = DisparityMap {
            width: w,
            height: h,
            data,
            confidence: vec![1.0; w * h],
        };
        filter_speckles(&mut map, 3, 2.0);
        assert!(map.data[7].is_infinite() && map.data[8].is_infinite());
        assert_eq!(map.confidence[7], 0.0);
        assert_eq!(map.valid_count(), w * h - 2);
    }
}
