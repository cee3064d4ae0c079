//! Semi-global matching (Hirschmüller 2008) in two passes that run concurrently.
//!
//! Pass ↓ walks rows top to bottom, each row left to right, and aggregates the paths
//! that come from the left and from above (→, ↘, ↓, ↙); pass ↑ walks bottom to top,
//! right to left, with the four opposite paths. Every path at pixel `p` needs only
//! `p`'s predecessor along it, which the walk has already visited, so each pass keeps
//! just one row of path costs per direction. Both passes add into one `u16` volume
//! `S[y][x][d]`, row by row under a per-row lock (the first visit writes, the second adds); on 2 cores each pass has its own
//! core and the locks only meet around the middle row. The pass that completes a
//! row (the second to visit it) takes the winner at once, while the row is in cache,
//! and frees it.
//!
//! Path recurrence, with `C` the cost, `r` the direction and `p − r` the predecessor:
//! `L(p, d) = C(p, d) + min(L(p−r, d), L(p−r, d±1) + P1, min_k L(p−r, k) + P2) − min_k L(p−r, k)`.
//! Subtracting the minimum keeps `L ≤ 62 + P2`, so 8 paths sum within `u16`.

use super::cost::CostSource;
use super::post::{wta_row, WtaParams};
use super::simd::{lanes_fn, Lanes, LANES};
use super::{DenseOptions, DisparityMap, Paths};
use std::sync::Mutex;

/// Padding value of the path buffers at `d = −1` and `d = D`: large enough never to
/// be the minimum, small enough that adding `P1` stays inside `u16`.
const SENTINEL: u16 = 0x3fff;

/// One row of the aggregated volume and its outcome.
struct Row<'a> {
    /// `S[x·np + k]`, a slice of the caller's volume.
    s: &'a mut [u16],
    visits: u8,
    disp: Vec<f32>,
    conf: Vec<f32>,
}

/// SGM into `volume`, which is resized to `W·H·np` and kept by the caller so that
/// repeated calls do not fault in fresh pages (about a third of the time otherwise).
pub(crate) fn run(
    costs: &CostSource,
    img: &[u8],
    opts: &DenseOptions,
    volume: &mut Vec<u16>,
) -> DisparityMap {
    let (w, h, np) = (costs.w, costs.h, costs.np);
    // Never read before written: the first pass to visit a row writes, the second adds.
    volume.resize(w * h * np, 0);
    let rows: Vec<Mutex<Row>> = volume
        .chunks_exact_mut(w * np)
        .map(|s| {
            Mutex::new(Row {
                s,
                visits: 0,
                disp: Vec::new(),
                conf: Vec::new(),
            })
        })
        .collect();
    let p2_lut = p2_table(opts);
    let wta = WtaParams::new(opts, costs.min_disp, costs.nd);
    let pass = |down: bool| {
        let mut bufs = PassBuffers::new(w, np);
        let mut crow = costs.new_row(SENTINEL);
        for i in 0..h {
            let y = if down { i } else { h - 1 - i };
            costs.row(y, &mut crow);
            let prev_y = if down { y.wrapping_sub(1) } else { y + 1 };
            let cur_img = &img[y * w..(y + 1) * w];
            let prev_img = if prev_y < h {
                &img[prev_y * w..(prev_y + 1) * w]
            } else {
                cur_img
            };
            let mut row = rows[y].lock().unwrap_or_else(|e| e.into_inner());
            let row = &mut *row;
            aggregate_row(
                &crow,
                row.s,
                cur_img,
                prev_img,
                &mut bufs,
                &p2_lut,
                opts.p1,
                opts.paths == Paths::Eight,
                !down,
                row.visits == 0,
            );
            bufs.swap();
            row.visits += 1;
            if row.visits == 2 {
                let (disp, conf) = wta_row(row.s, w, &wta);
                row.disp = disp;
                row.conf = conf;
            }
        }
    };
    rayon::join(|| pass(true), || pass(false));
    let mut data = Vec::with_capacity(w * h);
    let mut confidence = Vec::with_capacity(w * h);
    for row in rows {
        let row = row.into_inner().unwrap_or_else(|e| e.into_inner());
        data.extend_from_slice(&row.disp);
        confidence.extend_from_slice(&row.conf);
    }
    DisparityMap {
        width: w,
        height: h,
        data,
        confidence,
    }
}

/// `P2` for each grey-level difference along a path.
fn p2_table(opts: &DenseOptions) -> [u16; 256] {
    let mut t = [opts.p2; 256];
    if opts.adaptive_p2 {
        for (di, v) in t.iter_mut().enumerate() {
            let p = (opts.p2 as u32 * 8 / (8 + di as u32)) as u16;
            *v = p.max(opts.p1 + 1);
        }
    }
    t
}

/// One pass's path costs of the previous row (three directions: predecessor at
/// `x − 1`, `x`, `x + 1` in the row before) and of the current one, each padded by one
/// pixel at both ends (always zero, so paths start with `L = C`) and each pixel's
/// `np` values by one sentinel at both ends.
struct PassBuffers {
    np: usize,
    prev: [Vec<u16>; 3],
    cur: [Vec<u16>; 3],
    prev_min: [Vec<u16>; 3],
    cur_min: [Vec<u16>; 3],
    h_prev: Vec<u16>,
    h_cur: Vec<u16>,
}

impl PassBuffers {
    fn new(w: usize, np: usize) -> Self {
        let stride = np + 2;
        let mut row = vec![0u16; (w + 2) * stride];
        for px in row.chunks_exact_mut(stride) {
            px[0] = SENTINEL;
            px[stride - 1] = SENTINEL;
        }
        let mut h = vec![0u16; stride];
        h[0] = SENTINEL;
        h[stride - 1] = SENTINEL;
        let mins = vec![0u16; w + 2];
        PassBuffers {
            np,
            prev: [row.clone(), row.clone(), row.clone()],
            cur: [row.clone(), row.clone(), row],
            prev_min: [mins.clone(), mins.clone(), mins.clone()],
            cur_min: [mins.clone(), mins.clone(), mins],
            h_prev: h.clone(),
            h_cur: h,
        }
    }

    fn swap(&mut self) {
        std::mem::swap(&mut self.prev, &mut self.cur);
        std::mem::swap(&mut self.prev_min, &mut self.cur_min);
    }
}

/// One step of `N` paths at one pixel, fused so that the costs and the sum are read
/// and written once: `cur_n = C + min(prev_n(d), prev_n(d ± 1) + P1, min prev_n + P2_n)
/// − min prev_n`, all added into `acc`; returns each `min_d cur_n`. `prev_n`, `cur_n`
/// are padded by one sentinel on each side; `c.len()` is a whole number of chunks.
///
/// Bounds: `prev ≤ SENTINEL + P2`, so adding `P1` stays in `u16`; `v ≥ min prev`, so
/// the subtraction does not wrap; real lanes stay ≤ 62 + P2 and 8 of them fit in
/// `acc`, whose padding lanes (cost `SENTINEL`) saturate.
#[inline(always)]
fn pixel<L: Lanes, const N: usize>(
    c: &[u16],
    acc: &mut [u16],
    prev: [&[u16]; N],
    pmin: [u16; N],
    p2: [u16; N],
    p1: u16,
    cur: [&mut [u16]; N],
    first: bool,
) -> [u16; N] {
    let np = c.len();
    let [c0, c1, c2, c3] = pad4(cur);
    let p1 = L::splat(p1);
    let pm = |n: usize| L::splat(pmin[n % N]);
    let lim = |n: usize| L::splat(pmin[n % N] + p2[n % N]);
    let (pm0, pm1, pm2, pm3) = (pm(0), pm(1), pm(2), pm(3));
    let (l0, l1, l2, l3) = (lim(0), lim(1), lim(2), lim(3));
    let mut m = [L::splat(u16::MAX); 4];
    for o in (0..np / LANES).map(|c| c * LANES) {
        let cv = L::load(c, o);
        let mut a = if first { L::splat(0) } else { L::load(acc, o) };
        // Written out per direction (not a loop over `n`) so that the sums and minima
        // stay in registers.
        let l = lane_step(cv, prev[0], o, pm0, l0, p1, c0);
        a = a.adds(l);
        m[0] = m[0].min(l);
        let l = lane_step(cv, prev[1 % N], o, pm1, l1, p1, c1);
        a = a.adds(l);
        m[1] = m[1].min(l);
        if N == 4 {
            let l = lane_step(cv, prev[2 % N], o, pm2, l2, p1, c2);
            a = a.adds(l);
            m[2] = m[2].min(l);
            let l = lane_step(cv, prev[3 % N], o, pm3, l3, p1, c3);
            a = a.adds(l);
            m[3] = m[3].min(l);
        }
        a.store(acc, o);
    }
    let mut r = [0u16; N];
    for n in 0..N {
        r[n] = m[n].hmin();
    }
    r
}

/// The `N` output rows as four, the missing ones empty (never touched when `N < 4`).
#[inline(always)]
fn pad4<const N: usize>(cur: [&mut [u16]; N]) -> [&mut [u16]; 4] {
    let mut it = cur.into_iter();
    [
        it.next().unwrap_or(&mut []),
        it.next().unwrap_or(&mut []),
        it.next().unwrap_or(&mut []),
        it.next().unwrap_or(&mut []),
    ]
}

/// One chunk of `LANES` disparities of one path; see [`pixel`] for the bounds.
#[inline(always)]
fn lane_step<L: Lanes>(
    cv: L,
    prev: &[u16],
    o: usize,
    pmin: L,
    lim: L,
    p1: L,
    cur: &mut [u16],
) -> L {
    let lower = L::load(prev, o);
    let same = L::load(prev, o + 1);
    let upper = L::load(prev, o + 2);
    let v = same.min(lower.add(p1)).min(upper.add(p1)).min(lim);
    let l = cv.add(v).sub(pmin);
    l.store(cur, o + 1);
    l
}

lanes_fn! {
    /// Aggregates one row of one pass into `s`. `reverse`: the pass walks right to
    /// left (and, by the caller, bottom to top).
    fn aggregate_row<L>(
        crow: &[u16],
        s: &mut [u16],
        img: &[u8],
        prev_img: &[u8],
        bufs: &mut PassBuffers,
        p2_lut: &[u16; 256],
        p1: u16,
        eight: bool,
        reverse: bool,
        first: bool,
    ) {
        let w = img.len();
        let np = bufs.np;
        let stride = np + 2;
        let PassBuffers { prev, cur, prev_min, cur_min, h_prev, h_cur, .. } = bufs;
        let [prev0, prev1, prev2] = &*prev;
        let [cur0, cur1, cur2] = cur;
        // The horizontal path restarts at each row's first pixel.
        h_prev[1..np + 1].fill(0);
        let mut h_min = 0u16;
        let mut last_i = 0u8;
        for i in 0..w {
            let x = if reverse { w - 1 - i } else { i };
            let c = &crow[x * np..(x + 1) * np];
            let acc = &mut s[x * np..(x + 1) * np];
            let ix = img[x];
            let p2h = if i == 0 { p2_lut[0] } else { p2_lut[ix.abs_diff(last_i) as usize] };
            last_i = ix;
            // Predecessors in the previous row at padded index x + j (pixel x − 1 + j).
            let p2v = |j: usize| {
                let px = x + j;
                let pi = if (1..=w).contains(&px) { prev_img[px - 1] } else { ix };
                p2_lut[ix.abs_diff(pi) as usize]
            };
            let cx = (x + 1) * stride..(x + 2) * stride;
            if eight {
                let m = pixel::<L, 4>(
                    c,
                    acc,
                    [
                        &h_prev[..],
                        &prev0[x * stride..(x + 1) * stride],
                        &prev1[(x + 1) * stride..(x + 2) * stride],
                        &prev2[(x + 2) * stride..(x + 3) * stride],
                    ],
                    [h_min, prev_min[0][x], prev_min[1][x + 1], prev_min[2][x + 2]],
                    [p2h, p2v(0), p2v(1), p2v(2)],
                    p1,
                    [
                        &mut h_cur[..],
                        &mut cur0[cx.clone()],
                        &mut cur1[cx.clone()],
                        &mut cur2[cx],
                    ],
                    first,
                );
                h_min = m[0];
                cur_min[0][x + 1] = m[1];
                cur_min[1][x + 1] = m[2];
                cur_min[2][x + 1] = m[3];
            } else {
                let m = pixel::<L, 2>(
                    c,
                    acc,
                    [&h_prev[..], &prev1[(x + 1) * stride..(x + 2) * stride]],
                    [h_min, prev_min[1][x + 1]],
                    [p2h, p2v(1)],
                    p1,
                    [&mut h_cur[..], &mut cur1[cx]],
                    first,
                );
                h_min = m[0];
                cur_min[1][x + 1] = m[1];
            }
            std::mem::swap(h_prev, h_cur);
        }
    }
}
