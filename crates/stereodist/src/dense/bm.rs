//! Block matching: per-pixel costs summed over a `block × block` window by running box
//! sums (one add and one subtract per cell and axis, whatever the window), then the
//! winner-takes-all and checks in the same pass as the horizontal sums.
//!
//! Bands of rows run in parallel; each keeps the column sums of its window's rows and
//! recomputes the row leaving the window rather than storing cost rows.

use super::cost::{inside, CostSource};
use super::post::decide;
use super::simd::{lanes_fn, simd_fn, Bytes, Lanes, BYTES, LANES};
use super::{DenseCost, DenseOptions, DisparityMap};
use rayon::prelude::*;

/// The census of block matching: 8 neighbours two pixels from the centre (the corners
/// and edge midpoints of a 5×5 square), one byte a pixel. Bit `k` is set when neighbour
/// `k` is darker than the centre. A byte's Hamming distance is a `pshufb` table look-up,
/// 32 disparities an instruction, where the 62-bit census of SGM takes about ten
/// instructions for 4; summed over the window it is as good a cost: on the shared
/// cases bad-2 was within ±0.8 points of the 9×7 census (better on 6 of the 8),
/// and better than the ring of 8 direct neighbours, the 16 of both rings or all 24
/// of the 5×5 square on most.
const OFFSETS: [(i64, i64); 8] = [
    (-2, -2),
    (0, -2),
    (2, -2),
    (-2, 0),
    (2, 0),
    (-2, 2),
    (0, 2),
    (2, 2),
];

/// The census bytes of a picture, rows of `stride` bytes, each row's `w` bytes from
/// `front` (the right picture's rows reversed and padded on both sides, so that every
/// lane of a pixel's chunks reads inside its row). Borders replicate the edge pixels.
fn census8(img: &[u8], w: usize, h: usize, stride: usize, front: usize, reverse: bool) -> Vec<u8> {
    const R: usize = 2;
    let mut out = vec![0u8; stride * h];
    out.par_chunks_mut(stride).enumerate().for_each(|(y, row)| {
        let mut pad = vec![0u8; w + 2 * R];
        let bits = &mut row[front..front + w];
        let centre = &img[y * w..(y + 1) * w];
        for (b, &(dx, dy)) in OFFSETS.iter().enumerate() {
            let yy = (y as i64 + dy).clamp(0, h as i64 - 1) as usize;
            let src = &img[yy * w..(yy + 1) * w];
            pad[..R].fill(src[0]);
            pad[R..R + w].copy_from_slice(src);
            pad[R + w..].fill(src[w - 1]);
            let nb = &pad[(R as i64 + dx) as usize..][..w];
            set_bits(bits, nb, centre, b as u32);
        }
        if reverse {
            bits.reverse();
        }
    });
    out
}

simd_fn! {
    fn set_bits(bits: &mut [u8], nb: &[u8], centre: &[u8], b: u32) {
        for ((o, &n), &c) in bits.iter_mut().zip(nb).zip(centre) {
            *o |= ((n < c) as u8) << b;
        }
    }
}

/// Where a band's cost rows come from.
enum Costs {
    /// Census bytes: `left[y·w + x]`, `right_rev[y·rs + front + w − 1 − x]`.
    Census {
        left: Vec<u8>,
        right_rev: Vec<u8>,
        rs: usize,
        front: usize,
    },
    /// Any other cost, one row at a time.
    Rows(CostSource),
}

/// The sizes of a run.
struct Geometry {
    w: usize,
    h: usize,
    min_disp: i32,
    nd: usize,
    /// Stride of a pixel in the column sums (a multiple of 16).
    np: usize,
    /// `nd` rounded up to 16: the lanes the winner-takes-all reads.
    np16: usize,
    /// Right shift of byte costs that would overflow [`NONE`] over a large window.
    shift: u32,
}

pub(crate) fn run(
    kind: DenseCost,
    left: &[u8],
    right: &[u8],
    w: usize,
    h: usize,
    opts: &DenseOptions,
    progress: &(dyn Fn(f64) + Sync),
) -> DisparityMap {
    let nd = opts.num_disparities();
    let g = Geometry {
        w,
        h,
        min_disp: opts.min_disp,
        nd,
        np: nd.div_ceil(LANES) * LANES,
        np16: nd.div_ceil(LANES) * LANES,
        shift: u32::from(super::cost::MAX_COST as usize * opts.block * opts.block >= NONE as usize),
    };
    let costs = match kind {
        DenseCost::Census => {
            // Pixel x's lanes read reversed indices front + w − 1 − x + min_disp + k,
            // k < np: from front + min_disp (x = w − 1) to front + w − 1 + min_disp + np
            // (x = 0).
            let front = (-opts.min_disp).max(0) as usize;
            let rs = front + w + opts.min_disp.max(0) as usize + g.np;
            let (left, right_rev) = rayon::join(
                || census8(left, w, h, w, 0, false),
                || census8(right, w, h, rs, front, true),
            );
            Costs::Census {
                left,
                right_rev,
                rs,
                front,
            }
        }
        DenseCost::BirchfieldTomasi => {
            Costs::Rows(CostSource::new(kind, left, right, w, h, opts.min_disp, nd))
        }
    };
    let r = opts.block / 2;
    let wta = Wta {
        nd,
        np16: g.np16,
        min_disp: opts.min_disp,
        uniqueness_pct: opts.uniqueness_pct,
        lr: opts.lr_max_diff.map(|m| (m as usize).min(nd)),
        subpixel: opts.subpixel,
    };
    // A few bands per thread balance the load (and survive a busy machine, where a
    // thread may stall); each band re-reads 2r rows.
    let bands = (rayon::current_num_threads() * 3).clamp(1, h.div_ceil(4 * r + 4).max(1));
    let band_h = h.div_ceil(bands);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let mut data = vec![f32::INFINITY; w * h];
    let mut confidence = vec![0f32; w * h];
    data.par_chunks_mut(band_h * w)
        .zip(confidence.par_chunks_mut(band_h * w))
        .enumerate()
        .for_each(|(b, (disp, conf))| {
            let y0 = b * band_h;
            let y1 = y0 + disp.len() / w;
            band(&costs, &g, y0, y1, r, &wta, disp, conf);
            let n = done.fetch_add(y1 - y0, std::sync::atomic::Ordering::Relaxed) + y1 - y0;
            progress(n as f64 / h as f64);
        });
    DisparityMap {
        width: w,
        height: h,
        data,
        confidence,
    }
}

#[allow(clippy::too_many_arguments)]
fn band(
    costs: &Costs,
    g: &Geometry,
    y0: usize,
    y1: usize,
    r: usize,
    wta: &Wta,
    disp: &mut [f32],
    conf: &mut [f32],
) {
    let (w, h, np) = (g.w, g.h, g.np);
    let clamp = |p: i64| p.clamp(0, h as i64 - 1) as usize;
    // Census column sums fit a byte (at most 31 rows of costs ≤ 8), which halves
    // their memory and lets a row's costs be added 32 lanes an instruction; other
    // costs need 16 bits. The byte sums are padded for the winner search's 32-byte
    // loads.
    let census = matches!(costs, Costs::Census { .. });
    let mut col = Cols {
        wide: if census {
            Vec::new()
        } else {
            vec![0u16; w * np]
        },
        bytes: if census {
            vec![0u8; w * np + BYTES]
        } else {
            Vec::new()
        },
    };
    let mut scratch = Scratch::new(w, wta);
    let (mut fresh, mut stale) = match costs {
        Costs::Rows(src) => (src.new_row(0), src.new_row(0)),
        _ => (Vec::new(), Vec::new()),
    };
    for p in y0 as i64 - r as i64..=y0 as i64 + r as i64 {
        update(costs, g, &mut col, clamp(p), None, &mut fresh, &mut stale);
    }
    for y in y0..y1 {
        if y > y0 {
            let add = clamp((y + r) as i64);
            let sub = clamp(y as i64 - r as i64 - 1);
            update(costs, g, &mut col, add, Some(sub), &mut fresh, &mut stale);
        }
        let o = (y - y0) * w;
        wta_row(
            &col.wide,
            &col.bytes,
            np,
            w,
            r,
            wta,
            &mut scratch,
            &mut disp[o..o + w],
            &mut conf[o..o + w],
        );
    }
}

/// A band's column sums, `[x·np + k]`: `bytes` for the census, `wide` otherwise (the
/// other one empty).
struct Cols {
    wide: Vec<u16>,
    bytes: Vec<u8>,
}

/// Adds the costs of row `add` to the column sums and subtracts those of `sub`.
fn update(
    costs: &Costs,
    g: &Geometry,
    col: &mut Cols,
    add: usize,
    sub: Option<usize>,
    fresh: &mut [u8],
    stale: &mut [u8],
) {
    match costs {
        Costs::Census {
            left,
            right_rev,
            rs,
            front,
        } => {
            fn rowl(p: &[u8], y: usize, w: usize) -> &[u8] {
                &p[y * w..(y + 1) * w]
            }
            let w = g.w;
            let rs = *rs;
            census_update(
                &mut col.bytes[..w * g.np],
                rowl(left, add, w),
                rowl(right_rev, add, rs),
                sub.map(|s| rowl(left, s, w)).unwrap_or(&[]),
                sub.map(|s| rowl(right_rev, s, rs)).unwrap_or(&[]),
                g.min_disp,
                g.nd,
                g.np,
                *front,
            );
        }
        Costs::Rows(src) => {
            src.row(add, fresh);
            match sub {
                Some(s) => {
                    src.row(s, stale);
                    replace_row(&mut col.wide, g.np, stale, fresh, src.np, g.shift);
                }
                None => replace_row(&mut col.wide, g.np, &[], fresh, src.np, g.shift),
            }
        }
    }
}

/// The cost of a disparity outside the right picture: a little below that of unrelated
/// patches (half the bits), as [`super::cost::OUTSIDE_COST`] is for the 62-bit census.
const OUTSIDE_C: u8 = 3;

simd_fn! {
    /// Adds the census costs of one row to the column sums `col[x·np + k]` and, unless
    /// `l_sub` is empty, subtracts those of another: `l_*` a row of the left census,
    /// `r_*` the same row of the right one, reversed and padded (see [`Costs`]).
    ///
    /// Lanes outside the right picture cost [`OUTSIDE_C`], added once when a row
    /// enters without one leaving (the same lanes are outside in every row) and
    /// masked out otherwise.
    fn census_update(
        col: &mut [u8],
        l_add: &[u8], r_add: &[u8], l_sub: &[u8], r_sub: &[u8],
        min_disp: i32, nd: usize, np: usize, front: usize,
    ) {
        let w = l_add.len();
        let sub = !l_sub.is_empty();
        let avx2 = super::simd::has_avx2();
        // The pixels whose disparities all fall inside the right picture, in one call
        // for the whole span when a kernel for this many lanes exists.
        let (x0, x1) = ((min_disp as i64 + nd as i64 - 1).max(0), (w as i64 + min_disp as i64).min(w as i64));
        let interior = if x1 > x0 { x0 as usize..x1 as usize } else { 0..0 };
        let jb = |x: usize| (front as i64 + w as i64 - 1 - x as i64 + min_disp as i64) as usize;
        let done = avx2 && census_interior(col, l_add, r_add, l_sub, r_sub, interior.clone(), jb(0), np);
        for (x, c) in col.chunks_exact_mut(np).enumerate() {
            if done && interior.contains(&x) {
                continue;
            }
            let (lo, hi) = inside(x, w, min_disp, nd);
            // right pixel x − min_disp − k is reversed index jb(x) + k
            let j = jb(x);
            let (ls, rs) = if sub { (l_sub[x], &r_sub[j..j + np]) } else { (0, &[][..]) };
            census_lanes(c, l_add[x], &r_add[j..j + np], ls, rs, (lo, hi), avx2);
        }
    }
}

simd_fn! {
    /// Adds the cost row `new` (stride `ns`) to the column sums (stride `np`) and
    /// subtracts `old` unless it is empty, each cost shifted right by `shift`.
    fn replace_row(col: &mut [u16], np: usize, old: &[u8], new: &[u8], ns: usize, shift: u32) {
        for (x, c) in col.chunks_exact_mut(np).enumerate() {
            let n = &new[x * ns..][..np];
            if old.is_empty() {
                for (s, &v) in c.iter_mut().zip(n) {
                    *s = s.wrapping_add(v as u16 >> shift);
                }
            } else {
                let o = &old[x * ns..][..np];
                for ((s, &o), &v) in c.iter_mut().zip(o).zip(n) {
                    *s = s.wrapping_add(v as u16 >> shift).wrapping_sub(o as u16 >> shift);
                }
            }
        }
    }
}

/// `c[i] += popcount(la ^ ra[i]) − popcount(ls ^ rs[i])` (the second term unless `rs`
/// is empty) for the lanes `i` in `lo..hi`, and [`OUTSIDE_C`] for the others when
/// nothing is subtracted; `c.len()` lanes, a multiple of 16; `avx2`: what
/// [`super::simd::has_avx2`] said, asked once per row.
#[inline(always)]
fn census_lanes(
    c: &mut [u8],
    la: u8,
    ra: &[u8],
    ls: u8,
    rs: &[u8],
    (lo, hi): (usize, usize),
    avx2: bool,
) {
    let n = c.len();
    let sub = !rs.is_empty();
    assert!(n % LANES == 0 && ra.len() >= n && (!sub || rs.len() >= n));
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        let (cp, ra, rsp) = (c.as_mut_ptr(), ra.as_ptr(), rs.as_ptr());
        // SAFETY: the CPU has AVX2; the slices hold n elements (asserted).
        unsafe {
            if sub {
                census_lanes_raw::<0, true>(cp, n, la, ra, ls, rsp, Some((lo, hi)));
            } else {
                census_lanes_raw::<0, false>(cp, n, la, ra, ls, rsp, Some((lo, hi)));
            }
        }
        return;
    }
    let _ = avx2;
    for i in 0..n {
        let a = (la ^ ra[i]).count_ones() as u8;
        let s = if sub {
            (ls ^ rs[i]).count_ones() as u8
        } else {
            0
        };
        let inside = i >= lo && i < hi;
        c[i] = c[i].wrapping_add(match (inside, sub) {
            (true, _) => a.wrapping_sub(s),
            (false, false) => OUTSIDE_C,
            (false, true) => 0,
        });
    }
}

/// [`census_lanes`] on pointers, for `N16` chunks of 16 lanes (`n` lanes when `N16`
/// is 0), subtracting when `SUB`; every lane inside the right picture unless
/// `bounds` says which are. Safety: AVX2, and `n` (or `16·N16`) bytes at `cp`, `ra`
/// and, when `SUB`, `rs`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn census_lanes_raw<const N16: usize, const SUB: bool>(
    cp: *mut u8,
    n: usize,
    la: u8,
    ra: *const u8,
    ls: u8,
    rs: *const u8,
    bounds: Option<(usize, usize)>,
) {
    use std::arch::x86_64::*;
    let n = if N16 > 0 { N16 * LANES } else { n };
    let lut = _mm256_setr_epi8(
        0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4, 0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3,
        3, 4,
    );
    let nib = _mm256_set1_epi8(0x0f);
    let pop = |v: __m256i| {
        _mm256_add_epi8(
            _mm256_shuffle_epi8(lut, _mm256_and_si256(v, nib)),
            _mm256_shuffle_epi8(lut, _mm256_and_si256(_mm256_srli_epi16::<4>(v), nib)),
        )
    };
    let (va, vs) = (_mm256_set1_epi8(la as i8), _mm256_set1_epi8(ls as i8));
    let idx = _mm256_setr_epi8(
        0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24,
        25, 26, 27, 28, 29, 30, 31,
    );
    let mut i = 0;
    while i < n {
        // 32 lanes, or the last 16 (the upper half then unused)
        let two = i + 32 <= n;
        let load = |p: *const u8| {
            if two {
                _mm256_loadu_si256(p as *const __m256i)
            } else {
                _mm256_castsi128_si256(_mm_loadu_si128(p as *const __m128i))
            }
        };
        let mut d = pop(_mm256_xor_si256(va, load(ra.add(i))));
        if SUB {
            // the difference of two costs ≤ 8 in a signed byte
            d = _mm256_sub_epi8(d, pop(_mm256_xor_si256(vs, load(rs.add(i)))));
        }
        if let Some((lo, hi)) = bounds {
            // this chunk's lanes j with lo ≤ i + j < hi, the bounds clamped to 0..=32
            let rel = |b: usize| b.saturating_sub(i).min(32) as i8;
            let above_lo = _mm256_cmpgt_epi8(idx, _mm256_set1_epi8(rel(lo) - 1));
            let below_hi = _mm256_cmpgt_epi8(_mm256_set1_epi8(rel(hi)), idx);
            let inside = _mm256_and_si256(above_lo, below_hi);
            let outside = if SUB {
                _mm256_setzero_si256()
            } else {
                _mm256_set1_epi8(OUTSIDE_C as i8)
            };
            d = _mm256_blendv_epi8(outside, d, inside);
        }
        // the true sums stay in 0..=248, so wrapping byte arithmetic is exact
        if two {
            let p = cp.add(i) as *mut __m256i;
            _mm256_storeu_si256(p, _mm256_add_epi8(_mm256_loadu_si256(p), d));
        } else {
            let p = cp.add(i) as *mut __m128i;
            _mm_storeu_si128(
                p,
                _mm_add_epi8(_mm_loadu_si128(p), _mm256_castsi256_si128(d)),
            );
        }
        i += if two { 32 } else { 16 };
    }
}

/// [`census_update`]'s pixels `xs`, all of whose disparities fall inside the right
/// picture, with the lane count fixed at compile time (so that each pixel's chunks
/// unroll) and no bounds checks inside the pixel loop. False, doing nothing, when no
/// kernel fits `np` or the CPU lacks AVX2.
#[allow(clippy::too_many_arguments)]
fn census_interior(
    col: &mut [u8],
    l_add: &[u8],
    r_add: &[u8],
    l_sub: &[u8],
    r_sub: &[u8],
    xs: std::ops::Range<usize>,
    jb0: usize,
    np: usize,
) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        if xs.is_empty() || !super::simd::has_avx2() {
            return xs.is_empty();
        }
        let w = l_add.len();
        let sub = !l_sub.is_empty();
        // `jb0 − x`: the reversed index of pixel x's k = 0, decreasing with x
        let start = jb0.checked_sub(xs.start).expect("pixels in the row");
        assert!(jb0 >= xs.end - 1 && xs.end <= w && col.len() >= xs.end * np);
        assert!(r_add.len() >= start + np);
        assert!(!sub || (l_sub.len() >= xs.end && r_sub.len() >= start + np));
        macro_rules! run {
            ($n:literal, $sub:literal) => {{
                // SAFETY: AVX2 was checked; every index the loop forms was bounded by
                // the assertions: x < w ≤ len of the left rows, (x + 1)·np ≤ col.len(),
                // j + np ≤ jb0 − xs.start + np ≤ len of the right rows, and j ≥ 0.
                unsafe {
                    census_interior_avx2::<$n, $sub>(col, l_add, r_add, l_sub, r_sub, xs, jb0)
                };
                true
            }};
        }
        macro_rules! by_size {
            ($sub:literal) => {
                match np / LANES {
                    1 => run!(1, $sub),
                    2 => run!(2, $sub),
                    3 => run!(3, $sub),
                    4 => run!(4, $sub),
                    5 => run!(5, $sub),
                    6 => run!(6, $sub),
                    7 => run!(7, $sub),
                    8 => run!(8, $sub),
                    _ => false,
                }
            };
        }
        if sub {
            by_size!(true)
        } else {
            by_size!(false)
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (col, l_add, r_add, l_sub, r_sub, jb0, np);
        xs.is_empty()
    }
}

/// The loop of [`census_interior`] for `N16` chunks of 16 lanes, subtracting when
/// `SUB`. Safety: AVX2, and the bounds [`census_interior`] asserts.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn census_interior_avx2<const N16: usize, const SUB: bool>(
    col: &mut [u8],
    l_add: &[u8],
    r_add: &[u8],
    l_sub: &[u8],
    r_sub: &[u8],
    xs: std::ops::Range<usize>,
    jb0: usize,
) {
    let np = N16 * LANES;
    for x in xs {
        // jb0 ≥ x for every x of the span
        let j = jb0 - x;
        let ls = if SUB { *l_sub.get_unchecked(x) } else { 0 };
        let rs = if SUB {
            r_sub.as_ptr().add(j)
        } else {
            std::ptr::null()
        };
        census_lanes_raw::<N16, SUB>(
            col.as_mut_ptr().add(x * np),
            np,
            *l_add.get_unchecked(x),
            r_add.as_ptr().add(j),
            ls,
            rs,
            None,
        );
    }
}

/// The winner-takes-all settings.
struct Wta {
    nd: usize,
    np16: usize,
    min_disp: i32,
    uniqueness_pct: u32,
    /// The left-right check's tolerance, at most `nd`.
    lr: Option<usize>,
    subpixel: bool,
}

/// Above every window sum (they stay below `0x8000`, so signed comparisons work):
/// the padding lanes and "none".
const NONE: u16 = 0x7fff;

/// A band's buffers for [`wta_row`], reused across its rows.
struct Scratch {
    /// The window sums of the row: `s[x·np + k]`.
    s: Vec<u16>,
    /// Per pixel, three vectors: each lane's lowest sum over the chunks, its second
    /// lowest, and the disparity (index) of the lowest.
    fold: Vec<u16>,
    /// Per right pixel's chain through the disparities: see [`wta_row`].
    chain: Vec<u16>,
    /// Per pixel, the chain of the last chunk of a [`sweep`]'s group before that
    /// pixel updated it: where the next group's chain begins.
    tail: Vec<u16>,
    /// Per left pixel: its winner, the best and second-best sums, the sums at
    /// `k ± 1`, the lowest sum on its diagonal within the tolerance, and whether the
    /// left-right check passed (0 or 1).
    ks: Vec<u16>,
    best: Vec<u16>,
    second: Vec<u16>,
    lo: Vec<u16>,
    hi: Vec<u16>,
    near: Vec<u16>,
    agree: Vec<u16>,
    /// Per right pixel: its lowest window sum over the disparities.
    rmin: Vec<u16>,
}

impl Scratch {
    fn new(w: usize, p: &Wta) -> Self {
        Scratch {
            s: vec![0; w * p.np16],
            fold: vec![0; w * 3 * LANES],
            chain: vec![NONE; p.np16],
            tail: if p.np16 > GROUP * LANES {
                vec![NONE; w * LANES]
            } else {
                Vec::new()
            },
            ks: vec![0; w],
            best: vec![0; w],
            second: vec![0; w],
            lo: vec![0; w],
            hi: vec![0; w],
            near: vec![NONE; w],
            agree: vec![1; w],
            rmin: vec![NONE; w],
        }
    }
}

lanes_fn! {
    /// Disparities and confidences of one row from the column sums `[x·cs + k]`, of
    /// `wide` or else of `bytes` (see [`Cols`]):
    /// the horizontal window sums, the left winner with uniqueness and subpixel, and
    /// the left-right check.
    ///
    /// Three passes over the row's pixels: the window sums with everything that is
    /// carried from pixel to pixel (the sums themselves and the chains below), held
    /// in registers by [`sweep`], a group of disparities at a time; then each
    /// pixel's winner from the per-lane minima it left, which depends on no other
    /// pixel, so that the processor overlaps the horizontal minima of many pixels
    /// (done inside the first pass, their latency was most of the time, whatever the
    /// number of disparities); then the decisions, in plain arithmetic over arrays
    /// that the compiler vectorises ([`decide`]).
    ///
    /// The check needs each right pixel's lowest sum over the disparities,
    /// `min_k S(x_r + min_disp + k, k)`: a diagonal across the pixels. A vector
    /// `chain` of `nd` lanes carries it: after pixel `x`, lane `k` holds the lowest
    /// sum so far of right pixel `x − min_disp − k`; moving to `x + 1` shifts the
    /// lanes up by one and takes the minimum with the new sums, and the lane `nd − 1`
    /// is then complete. A left pixel passes when some disparity within the tolerance
    /// on its own diagonal reaches that minimum: the right picture's winner is then
    /// within the tolerance (ties count as agreement).
    fn wta_row<L>(
        wide: &[u16], bytes: &[u8], cs: usize, w: usize, r: usize, p: &Wta, sc: &mut Scratch,
        disp: &mut [f32], conf: &mut [f32],
    ) {
        let (nd, np) = (p.nd, p.np16);
        let last = (np / LANES - 1) * LANES;
        let pad = L::iota(last as u16).lt(L::splat(nd as u16)).eq(L::splat(0)).and(L::splat(NONE));
        let check = p.lr.is_some();
        let m = p.lr.unwrap_or(0);
        let at = |x: i64| x.clamp(0, w as i64 - 1) as usize;
        let Scratch { s, fold, chain, tail, ks, best, second, lo, hi, near, agree, rmin } = sc;
        let s = &mut s[..w * np];
        rmin.fill(NONE);
        let row = Row { wide, bytes, cs, w, r, np, nd, min_disp: p.min_disp, pad };
        // Groups of up to GROUP chunks, each a sweep over the row with its running sums
        // and chains in registers.
        let mut base = 0;
        while base < np {
            let n = ((np - base) / LANES).min(GROUP);
            let g = Sweep {
                s: &mut s[..],
                fold: &mut fold[..],
                chain: &mut chain[..np],
                tail: &mut tail[..],
                rmin: &mut rmin[..],
            };
            // Monomorphised per group size and per kind of column sums and check, so
            // that the pixel loop has no branches on them.
            macro_rules! by_size {
                ($b:literal, $c:literal) => {
                    match n {
                        1 => sweep::<L, 1, $b, $c>(&row, base, g),
                        2 => sweep::<L, 2, $b, $c>(&row, base, g),
                        3 => sweep::<L, 3, $b, $c>(&row, base, g),
                        4 => sweep::<L, 4, $b, $c>(&row, base, g),
                        5 => sweep::<L, 5, $b, $c>(&row, base, g),
                        6 => sweep::<L, 6, $b, $c>(&row, base, g),
                        7 => sweep::<L, 7, $b, $c>(&row, base, g),
                        _ => sweep::<L, GROUP, $b, $c>(&row, base, g),
                    }
                };
            }
            match (wide.is_empty(), check) {
                (true, true) => by_size!(true, true),
                (true, false) => by_size!(true, false),
                (false, true) => by_size!(false, true),
                (false, false) => by_size!(false, false),
            }
            base += n * LANES;
        }
        if check {
            // The right pixels whose chains end before lane nd − 1.
            for (k, &c) in chain[..nd - 1].iter().enumerate() {
                let xr = w as i64 - 1 - p.min_disp as i64 - k as i64;
                if xr >= 0 && xr < w as i64 {
                    rmin[xr as usize] = c;
                }
            }
        }
        let s = &*s;
        let three = L::splat(3);
        for x in 0..w {
            let f = &fold[x * 3 * LANES..][..3 * LANES];
            let (m1, m2, c1) = (L::load(f, 0), L::load(f, LANES), L::load(f, 2 * LANES));
            let (b, k) = m1.argmin(c1);
            let k = (k as usize).min(nd - 1);
            let close = c1.add(L::splat(1u16.wrapping_sub(k as u16))).lt(three);
            second[x] = m1.select(close, m2).hmin();
            ks[x] = k as u16;
            best[x] = b;
            let sx = &s[x * np..][..np];
            // Read unconditionally (used only for 0 < k < nd − 1).
            lo[x] = sx[k.max(1) - 1];
            hi[x] = sx[(k + 1).min(np - 1)];
            if check && m == 1 {
                // The default tolerance without a loop: S(x ± 1, k ± 1) where inside
                // the picture and the range, else S(x, k) = b again.
                let here = x * np + k;
                let i0 = if x >= 1 && k >= 1 { here - np - 1 } else { here };
                let i1 = if x + 1 < w && k + 1 < nd { here + np + 1 } else { here };
                near[x] = b.min(s[i0]).min(s[i1]);
            } else if check {
                // S(x + j, k + j) for the j within the tolerance and the picture
                let (a, z) = (m.min(x).min(k), m.min(w - 1 - x).min(nd - 1 - k));
                let mut v = NONE;
                let mut i = (x - a) * np + k - a;
                for _ in 0..=a + z {
                    v = v.min(s[i]);
                    i += np + 1;
                }
                near[x] = v;
            }
        }
        let agree = &mut agree[..w];
        if check {
            for x in 0..w {
                let xr = x as i64 - p.min_disp as i64 - ks[x] as i64;
                // A match outside the right picture: the right camera does not see
                // the point, so nothing confirms the value.
                let inside = xr >= 0 && xr < w as i64;
                agree[x] = (inside & (near[x] <= rmin[at(xr)])) as u16;
            }
        } else {
            agree.fill(1);
        }
        decide(
            &ks[..w],
            &best[..w],
            &second[..w],
            &lo[..w],
            &hi[..w],
            &mut agree[..w],
            p.uniqueness_pct as i32,
            p.subpixel,
            p.min_disp as f32,
            p.nd,
            NONE,
            &mut disp[..w],
            &mut conf[..w],
        );
    }
}

/// Chunks of disparities a [`sweep`] holds in registers: sixteen AVX2 registers take
/// the sums and chains of eight (the default 128 disparities) with some spilling.
const GROUP: usize = 8;

/// What a [`sweep`] writes (see there), the row's [`Scratch`] buffers.
struct Sweep<'a> {
    s: &'a mut [u16],
    fold: &'a mut [u16],
    chain: &'a mut [u16],
    tail: &'a mut [u16],
    rmin: &'a mut [u16],
}

/// What every [`sweep`] of a row reads.
struct Row<'a, L> {
    wide: &'a [u16],
    bytes: &'a [u8],
    cs: usize,
    w: usize,
    r: usize,
    np: usize,
    nd: usize,
    min_disp: i32,
    /// [`NONE`] in the lanes of the last chunk past `nd`.
    pad: L,
}

/// The first pass of [`wta_row`] for the `N` chunks from lane `base`, over every
/// pixel of the row: the window sums `s`, the per-lane minima `fold` (combined with
/// those of earlier groups), the right pixels' minima `rmin` and, for the next group,
/// each pixel's chain before it was updated (`tail`). The running sums and chains are
/// `N`-element arrays that the compiler keeps in registers, with no bounds checks
/// left inside the pixel loop.
// The chunk index j also picks the lanes' offset: indexing reads better than zips.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn sweep<L: Lanes, const N: usize, const BYTE_SUMS: bool, const CHECK: bool>(
    row: &Row<L>,
    base: usize,
    out: Sweep,
) {
    let Sweep {
        s,
        fold,
        chain,
        tail,
        rmin,
    } = out;
    let Row {
        wide,
        bytes,
        cs,
        w,
        r,
        np,
        nd,
        min_disp,
        pad,
    } = *row;
    let (byte_sums, check) = (BYTE_SUMS, CHECK);
    let at = |x: i64| x.clamp(0, w as i64 - 1) as usize;
    let span = N * LANES;
    // The column sums of pixel column c from lane base, and chunk j of them widened.
    let colv = |c: usize| -> (&[u8], &[u16]) {
        let o = c * cs + base;
        if byte_sums {
            // 32-byte loads for 16 lanes: the sums are padded by BYTES.
            (&bytes[o..o + span + LANES], &[])
        } else {
            (&[], &wide[o..o + span])
        }
    };
    let chunk = |c: (&[u8], &[u16]), j: usize| -> L {
        if byte_sums {
            <L::B as Bytes<L>>::load(c.0, j * LANES).widen().0
        } else {
            L::load(c.1, j * LANES)
        }
    };
    let first = base == 0;
    let last_group = base + span == np;
    // Sums at pixel −1, such that adding pixel 0's entering and leaving columns gives
    // pixel 0's window (wrapping arithmetic is exact).
    let mut acc = [L::splat(0); N];
    for dx in -(r as i64)..=r as i64 {
        let c = colv(at(dx));
        for j in 0..N {
            acc[j] = acc[j].add(chunk(c, j));
        }
    }
    {
        let (a, b) = (colv(at(r as i64)), colv(at(-(r as i64) - 1)));
        for j in 0..N {
            acc[j] = acc[j].sub(chunk(a, j)).add(chunk(b, j));
        }
    }
    let mut ch = [L::splat(NONE); N];
    // lane nd − 1 in the last chunk
    let tail_at = nd - 1 - (np - LANES);
    for x in 0..w {
        let (a, b) = (
            colv(at(x as i64 + r as i64)),
            colv(at(x as i64 - r as i64 - 1)),
        );
        let sx = &mut s[x * np + base..][..span];
        let f = &mut fold[x * 3 * LANES..][..3 * LANES];
        let (mut m1, mut m2, mut c1) = if first {
            (L::splat(NONE), L::splat(NONE), L::splat(0))
        } else {
            (L::load(f, 0), L::load(f, LANES), L::load(f, 2 * LANES))
        };
        let mut before = if first {
            L::splat(NONE)
        } else {
            L::load(tail, x * LANES)
        };
        for j in 0..N {
            // add − sub in full first: the window sum minus a column may wrap
            let mut v = acc[j].add(chunk(a, j).sub(chunk(b, j)));
            acc[j] = v;
            v.store(sx, j * LANES);
            if last_group && j == N - 1 {
                v = v.or(pad);
            }
            if check {
                let old = ch[j];
                ch[j] = old.shift_up(before).min(v);
                before = old;
            }
            let lt = v.lts(m1);
            c1 = c1.select(lt, L::iota((base + j * LANES) as u16));
            m2 = m2.min(v.max(m1));
            m1 = m1.min(v);
        }
        m1.store(f, 0);
        m2.store(f, LANES);
        c1.store(f, 2 * LANES);
        if check {
            if last_group {
                let xr = x as i64 - min_disp as i64 - (nd as i64 - 1);
                if xr >= 0 && xr < w as i64 {
                    let mut t = [0u16; LANES];
                    ch[N - 1].store(&mut t, 0);
                    rmin[xr as usize] = t[tail_at];
                }
            } else {
                before.store(tail, x * LANES);
            }
        }
    }
    if check {
        for j in 0..N {
            ch[j].store(chain, base + j * LANES);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Window sums, winner, uniqueness, subpixel and left-right check computed the
    /// plain way, from the definition, for `run` to match exactly.
    fn reference(l: &[u8], r: &[u8], w: usize, h: usize, o: &DenseOptions) -> Vec<(f32, f32)> {
        let (lc, rc) = (census8(l, w, h, w, 0, false), census8(r, w, h, w, 0, false));
        let nd = o.num_disparities();
        let rad = (o.block / 2) as i64;
        let at = |v: i64, n: usize| v.clamp(0, n as i64 - 1) as usize;
        let cost = |x: usize, y: usize, k: usize| {
            let xr = x as i64 - o.min_disp as i64 - k as i64;
            if xr < 0 || xr >= w as i64 {
                OUTSIDE_C as u32
            } else {
                (lc[y * w + x] ^ rc[y * w + xr as usize]).count_ones()
            }
        };
        let s = |x: usize, y: usize, k: usize| {
            let mut t = 0;
            for dy in -rad..=rad {
                for dx in -rad..=rad {
                    t += cost(at(x as i64 + dx, w), at(y as i64 + dy, h), k);
                }
            }
            t
        };
        let mut out = Vec::new();
        for y in 0..h {
            let sums: Vec<Vec<u32>> = (0..w)
                .map(|x| (0..nd).map(|k| s(x, y, k)).collect())
                .collect();
            for x in 0..w {
                let v = &sums[x];
                let best = *v.iter().min().unwrap();
                let k = v.iter().position(|&c| c == best).unwrap();
                let second = (0..nd)
                    .filter(|&j| j + 1 < k || j > k + 1)
                    .map(|j| v[j])
                    .min();
                if let Some(s2) = second {
                    if o.uniqueness_pct > 0 && s2 * (100 - o.uniqueness_pct) < best * 100 {
                        out.push((f32::INFINITY, 0.0));
                        continue;
                    }
                }
                if let Some(m) = o.lr_max_diff {
                    let m = m as i64;
                    let xr = x as i64 - o.min_disp as i64 - k as i64;
                    let near = (-m..=m)
                        .filter_map(|j| {
                            let (xx, kk) = (x as i64 + j, k as i64 + j);
                            (xx >= 0 && xx < w as i64 && kk >= 0 && kk < nd as i64)
                                .then(|| sums[xx as usize][kk as usize])
                        })
                        .min()
                        .unwrap();
                    let rmin = (0..nd)
                        .filter_map(|kk| {
                            let xx = xr + o.min_disp as i64 + kk as i64;
                            (xx >= 0 && xx < w as i64).then(|| sums[xx as usize][kk])
                        })
                        .min();
                    if xr < 0 || xr >= w as i64 || rmin.is_none_or(|r| near > r) {
                        out.push((f32::INFINITY, 0.0));
                        continue;
                    }
                }
                let mut d = k as f32;
                if o.subpixel && k > 0 && k + 1 < nd {
                    let (c0, c1, c2) = (v[k - 1] as i32, v[k] as i32, v[k + 1] as i32);
                    let den = c0 + c2 - 2 * c1;
                    if den > 0 {
                        d += (c0 - c2) as f32 / (2 * den) as f32;
                    }
                }
                let conf = match second {
                    None => 1.0,
                    Some(0) => 0.0,
                    Some(s2) => (1.0 - best as f32 / s2 as f32).clamp(0.0, 1.0),
                };
                out.push((d + o.min_disp as f32, conf));
            }
        }
        out
    }

    #[test]
    fn matches_the_plain_computation() {
        let mut seed = 5u32;
        let mut rnd = || {
            seed = seed.wrapping_mul(1103515245).wrapping_add(12345);
            (seed >> 16) as u8
        };
        // Blocky noise, the right picture shifted by 4 px with a little noise of its own.
        for (w, h, min_disp, max_disp, block, lr, uniq) in [
            (40, 19, 0, 11, 5, Some(1), 0),
            (37, 14, -3, 14, 3, Some(0), 15),
            (52, 11, 2, 33, 7, Some(2), 0),
            (29, 9, 0, 5, 9, None, 10),
            // the largest window: byte column sums up to 31 · 8
            (70, 36, 0, 7, 31, Some(1), 0),
            // seven and eight chunks of 16 disparities (the default range)
            (140, 9, 0, 99, 5, Some(1), 0),
            (160, 8, 1, 128, 7, Some(2), 0),
            // more disparities than one sweep holds: two groups, the second partial
            (190, 10, -2, 157, 5, Some(1), 0),
            (150, 8, 0, 143, 3, None, 10),
        ] {
            let base: Vec<u8> = (0..(w + 8) * h).map(|_| rnd()).collect();
            let pix = |x: usize, y: usize| base[y * (w + 8) + x / 2 * 2 % (w + 8)];
            let l: Vec<u8> = (0..w * h).map(|i| pix(i % w + 4, i / w)).collect();
            let r: Vec<u8> = (0..w * h)
                .map(|i| pix(i % w + 8, i / w).saturating_add(rnd() % 6))
                .collect();
            let o = DenseOptions {
                method: super::super::DenseMethod::Bm,
                min_disp,
                max_disp,
                block,
                lr_max_diff: lr,
                uniqueness_pct: uniq,
                ..DenseOptions::new(super::super::DenseMethod::Bm)
            };
            let map = run(DenseCost::Census, &l, &r, w, h, &o, &|_| {});
            let want = reference(&l, &r, w, h, &o);
            let got: Vec<(f32, f32)> = map
                .data
                .iter()
                .copied()
                .zip(map.confidence.iter().copied())
                .collect();
            let valid = got.iter().filter(|p| p.0.is_finite()).count();
            assert!(valid > w * h / 4, "{w}x{h}: only {valid} valid");
            for (i, (g, e)) in got.iter().zip(&want).enumerate() {
                assert_eq!(
                    g,
                    e,
                    "{w}x{h} {min_disp}..={max_disp}: pixel ({}, {})",
                    i % w,
                    i / w
                );
            }
        }
    }

    #[test]
    fn census_lanes_agree_with_and_without_avx2() {
        let mut seed = 3u32;
        let mut rnd = || {
            seed = seed.wrapping_mul(1103515245).wrapping_add(12345);
            (seed >> 16) as u8
        };
        for n in [16, 48, 80] {
            let ra: Vec<u8> = (0..n).map(|_| rnd()).collect();
            let rs: Vec<u8> = (0..n).map(|_| rnd()).collect();
            let base: Vec<u8> = (0..n).map(|_| rnd() % 100 + 20).collect();
            let (la, ls) = (rnd(), rnd());
            for bounds in [(0, n), (3, n - 5), (0, 0), (17, 40.min(n)), (n, n)] {
                for sub in [false, true] {
                    let rs = if sub { &rs[..] } else { &[][..] };
                    let (mut plain, mut fast) = (base.clone(), base.clone());
                    census_lanes(&mut plain, la, &ra, ls, rs, bounds, false);
                    census_lanes(
                        &mut fast,
                        la,
                        &ra,
                        ls,
                        rs,
                        bounds,
                        super::super::simd::has_avx2(),
                    );
                    assert_eq!(plain, fast, "n {n} bounds {bounds:?} sub {sub}");
                    let inside = (bounds.0..bounds.1).next().unwrap_or(0);
                    if bounds.1 > bounds.0 {
                        let want = (la ^ ra[inside]).count_ones() as i32
                            - if sub {
                                (ls ^ rs[inside]).count_ones() as i32
                            } else {
                                0
                            };
                        assert_eq!(plain[inside] as i32 - base[inside] as i32, want);
                    }
                    if bounds.0 > 0 {
                        let out = if sub { 0 } else { OUTSIDE_C as i32 };
                        assert_eq!(plain[0] as i32 - base[0] as i32, out);
                    }
                }
            }
        }
    }

    #[test]
    fn birchfield_tomasi_and_a_large_block() {
        // Noise of 2 px features shifted by 6 px; block 25 needs the halved costs.
        let (w, h) = (90, 40);
        let mut seed = 9u32;
        let base: Vec<u8> = (0..(w + 12) * h)
            .map(|_| {
                seed = seed.wrapping_mul(1103515245).wrapping_add(12345);
                (seed >> 16) as u8
            })
            .collect();
        let pix = |x: usize, y: usize| base[y * (w + 12) + x / 2 * 2];
        let l: Vec<u8> = (0..w * h).map(|i| pix(i % w + 6, i / w)).collect();
        let r: Vec<u8> = (0..w * h).map(|i| pix(i % w + 12, i / w)).collect();
        for block in [5, 25] {
            let o = DenseOptions {
                max_disp: 15,
                block,
                subpixel: false,
                ..DenseOptions::new(super::super::DenseMethod::Bm)
            };
            let map = run(DenseCost::BirchfieldTomasi, &l, &r, w, h, &o, &|_| {});
            let inner = (0..w * h).filter(|&i| i % w >= 20 && i % w + 2 < w);
            let (n, good) = inner.fold((0, 0), |(n, g), i| {
                (n + 1, g + (map.data[i] == 6.0) as usize)
            });
            assert!(good * 100 > 95 * n, "block {block}: {good} of {n} at 6 px");
        }
    }
}
