//! Semi-global matching (Hirschmüller 2008) in two passes that run concurrently.
//!
//! Pass ↓ walks rows top to bottom, each row left to right, and aggregates the paths
//! that come from the left and from above (→, ↘, ↓, ↙); pass ↑ walks bottom to top,
//! right to left, with the four opposite paths. Every path at pixel `p` needs only
//! `p`'s predecessor along it, which the walk has already visited, so each pass keeps
//! just one row of path costs per direction. Both passes add into one `u16` volume
//! `S[y][x][d]` of the current strip of rows (see [`run`]), row by row under a per-row
//! lock (the first visit writes, the second adds); on 2 cores each pass has its own
//! core and the locks only meet around the strip's middle row. The pass that completes a
//! row (the second to visit it) takes the winner at once, while the row is in cache,
//! and frees it.
//!
//! Path recurrence, with `C` the cost, `r` the direction and `p − r` the predecessor:
//! `L(p, d) = C(p, d) + min(L(p−r, d), L(p−r, d±1) + P1, min_k L(p−r, k) + P2) − min_k L(p−r, k)`.
//! Subtracting the minimum keeps `L ≤ 62 + P2 ≤ 255` (`P2` is limited to 193 for
//! this), so the paths are computed in bytes, 32 disparities per AVX2 instruction,
//! and only their sums are `u16`. (At the previous pixel's best disparity `L = C`,
//! so `min L ≤ 62` and `min L + P2` fits a byte too.)
//!
//! The raw costs are computed once per row, by the first pass to visit it: that pass
//! stores `(sum of its 4 paths) << 6 | C` in each `u16` cell (the sum ≤ 4 · 255 fits
//! 10 bits, the cost ≤ 62 fits 6), and the second pass reads `C` back from there
//! instead of recomputing the census costs, then leaves the full sum of 8 paths.

use super::cost::CostSource;
use super::post::{wta_row, WtaParams};
use super::simd::{lanes_fn, prefetch, Bytes, Lanes, BYTES, LANES};
use super::{DenseCost, DenseOptions, DisparityMap, Paths};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering::Relaxed};
use std::sync::Mutex;

/// Padding of the byte path buffers at `d = −1` and `d = D` and of padding lanes:
/// never the minimum, and saturating additions keep it there.
const SENTINEL: u8 = 255;

/// One row of the aggregated volume and its outcome.
struct Row<'a> {
    /// `S[x·np16 + k]`, a slice of the caller's volume.
    s: &'a mut [u16],
    visits: u8,
    /// The winners are taken (`disp`, `conf` filled). The pass that completes a row
    /// takes them at once, while the row is in cache, except that the ↑ pass leaves
    /// them to the ↓ pass's core while that pass is still walking: the ↑ pass has the
    /// warm-up and, meeting the ↓ pass below the middle, more rows to complete, so
    /// otherwise the ↓ core idles (at 2964×1988 / 288 disparities the ↑ pass took
    /// 157 ms a strip against the ↓ pass's 92).
    decided: bool,
    disp: Vec<f32>,
    conf: Vec<f32>,
}

/// Pixels ahead along the walk whose volume cells are prefetched. A row of the volume
/// is read (or overwritten) long after it was last touched, from memory, and the
/// hardware prefetcher does not follow the right-to-left walk. On a 2964×1988 pair at
/// 288 disparities (2 threads) matching took 8.6 s without this and 5.5 s with it, the
/// same map; 2 to 6 pixels ahead measured the same.
const PREFETCH_PX: usize = 4;

/// A pass's working set (its path rows, its cost row and the row of the volume it
/// walks), in bytes, above which the path and cost rows are prefetched as well. Two
/// passes of more than this do not stay in a 32 MiB L3 beside the volume, and then
/// the walks wait on memory: at 4224×2833 / 400 disparities (10 MiB a pass, 2
/// threads) matching took 5.6 s without these prefetches and 4.4 s with them. While
/// the rows stay in the cache the extra instructions only cost: 2964×1988 / 288
/// (5 MiB a pass) took 1.43 s without and 1.52 s with them, cones 14.6 and 16.4 ms.
const PREFETCH_PATHS_ABOVE: usize = 8 << 20;

/// Rows of upward-pass warm-up below a strip (see [`run`]): the ↑, ↖, ↗ paths that
/// enter a strip from below start this far under it, from zero. Influence along a
/// path decays by about `P1`…`P2` per pixel of texture, so a few dozen rows leave the
/// strip's result nearly the same as one pass over the whole picture. The warm-up is
/// work the downward pass has no share of, so its core idles meanwhile: with strips
/// of `n` rows, and a warm-up row costing `k` strip rows, two threads can be at most
/// `(2n + k·WARMUP_ROWS) / (n + k·WARMUP_ROWS)` times as fast as one (`k` is 0.8 to
/// 1.0 at 4224×2833 / 400 disparities: 24 ms for the warm-up of a 73-row strip whose
/// rows took 1.0–1.3 ms each). Measured with 48 → 24 rows: Motorcycle
/// upscaled 4× (strips of 140 rows) bad-2 filled 14.46 → 14.47 %, D1 5.26 → 5.27 %;
/// strips of about 60 rows against one pass, Motorcycle bad-2 4.24 → 4.24 %, KITTI
/// 000000 D1 7.12 → 7.15 %.
pub(crate) const WARMUP_ROWS: usize = 24;

/// SGM into `volume`, which holds `strip_rows` rows of aggregated costs
/// (`strip_rows · W · np16` `u16`s) and is kept by the caller so that repeated calls
/// do not fault in fresh pages.
///
/// The picture is matched in strips of `strip_rows` rows, top to bottom. The ↓ pass
/// runs through the strips without a break (its path buffers carry over), so its
/// result is exact; the ↑ pass of each strip starts [`WARMUP_ROWS`] below it. Both
/// passes of a strip run concurrently. When `strip_rows ≥ H` this is one pass each
/// over the whole picture. `census_step`: see [`super::cost::census_step`].
/// `progress` is told the share of rows finished.
#[allow(clippy::too_many_arguments)]
pub(crate) fn run(
    kind: DenseCost,
    img: &[u8],
    right: &[u8],
    w: usize,
    h: usize,
    opts: &DenseOptions,
    volume: &mut Vec<u16>,
    strip_rows: usize,
    census_step: usize,
    progress: &(dyn Fn(f64) + Sync),
) -> DisparityMap {
    let strip_rows = strip_rows.clamp(1, h);
    let (min_disp, nd) = (opts.min_disp, opts.num_disparities());
    // Costs of the rows a strip reads: its own and its warm-up's.
    let source = |y0: usize, y1: usize| {
        CostSource::rows(
            kind,
            img,
            right,
            w,
            h,
            min_disp,
            nd,
            y0..(y1 + WARMUP_ROWS).min(h),
            census_step,
        )
    };
    let first = source(0, strip_rows.min(h));
    let np16 = first.np16;
    let mut first = Some(first);
    // Never read before written: the first pass to visit a row writes, the second adds.
    volume.resize(w * strip_rows * np16, 0);
    let p2_lut = p2_table(opts);
    let wta = WtaParams::new(opts, min_disp, nd, np16);
    let p1 = opts.p1.min(255) as u8;
    let eight = opts.paths == Paths::Eight;
    let mut data = Vec::with_capacity(w * h);
    let mut confidence = Vec::with_capacity(w * h);
    let np = first.as_ref().map_or(0, |c| c.np);
    let mut down_bufs = PassBuffers::new(w, np);
    let pass_bytes = down_bufs.paths.iter().map(Vec::len).sum::<usize>() + w * np + w * np16 * 2;
    let prefetch_paths = pass_bytes > PREFETCH_PATHS_ABOVE;
    let mut down_crow = first.as_ref().unwrap().new_row(SENTINEL);
    let mut up_crow = down_crow.clone();
    let done = AtomicUsize::new(0);
    let row_img = |y: usize| &img[y * w..(y + 1) * w];
    for y0 in (0..h).step_by(strip_rows) {
        let y1 = (y0 + strip_rows).min(h);
        let costs = first.take().unwrap_or_else(|| source(y0, y1));
        let costs = &costs;
        let rows: Vec<Mutex<Row>> = volume[..(y1 - y0) * w * np16]
            .chunks_exact_mut(w * np16)
            .map(|s| {
                Mutex::new(Row {
                    s,
                    visits: 0,
                    decided: false,
                    disp: Vec::new(),
                    conf: Vec::new(),
                })
            })
            .collect();
        // Taken by whichever core gets to the row first; every row is decided once.
        let decide_row = |row: &mut Row| {
            if row.decided {
                return;
            }
            let (disp, conf) = wta_row(row.s, w, &wta);
            row.disp = disp;
            row.conf = conf;
            row.decided = true;
            let n = done.fetch_add(1, Relaxed) + 1;
            progress(n as f64 / h as f64);
        };
        let down_walking = AtomicBool::new(true);
        let deferred = Mutex::new(Vec::new());
        let visit = |y: usize, bufs: &mut PassBuffers, crow: &mut Vec<u8>, down: bool| {
            let prev_y = if down { y.wrapping_sub(1) } else { y + 1 };
            let prev_img = if prev_y < h {
                row_img(prev_y)
            } else {
                row_img(y)
            };
            let mut row = rows[y - y0].lock().unwrap_or_else(|e| e.into_inner());
            let row = &mut *row;
            if row.visits == 0 {
                costs.row(y, crow);
            }
            aggregate_row(
                crow,
                row.s,
                row_img(y),
                prev_img,
                bufs,
                &p2_lut,
                p1,
                eight,
                !down,
                row.visits == 0,
                false,
                prefetch_paths,
                costs.nd,
                np16,
            );
            bufs.advance(w, !down);
            row.visits += 1;
            if row.visits == 2 {
                if !down && down_walking.load(Relaxed) {
                    deferred.lock().unwrap_or_else(|e| e.into_inner()).push(y);
                } else {
                    decide_row(row);
                }
            }
        };
        // Rows whose winners the ↑ pass left for the ↓ pass's core (see `Row::decided`).
        let drain = || loop {
            let next = deferred.lock().unwrap_or_else(|e| e.into_inner()).pop();
            let Some(y) = next else { break };
            decide_row(&mut rows[y - y0].lock().unwrap_or_else(|e| e.into_inner()));
        };
        let down = || {
            for y in y0..y1 {
                visit(y, &mut down_bufs, &mut down_crow, true);
            }
            down_walking.store(false, Relaxed);
            drain();
        };
        let up = || {
            let mut bufs = PassBuffers::new(w, np);
            // Warm-up below the strip: the paths that enter it, nothing stored.
            for y in (y1..(y1 + WARMUP_ROWS).min(h)).rev() {
                costs.row(y, &mut up_crow);
                aggregate_row(
                    &up_crow,
                    &mut [],
                    row_img(y),
                    row_img((y + 1).min(h - 1)),
                    &mut bufs,
                    &p2_lut,
                    p1,
                    eight,
                    true,
                    true,
                    true,
                    prefetch_paths,
                    costs.nd,
                    np16,
                );
                bufs.advance(w, true);
            }
            for y in (y0..y1).rev() {
                visit(y, &mut bufs, &mut up_crow, false);
            }
            drain();
        };
        rayon::join(down, up);
        for row in rows {
            let mut row = row.into_inner().unwrap_or_else(|e| e.into_inner());
            // Both drains empty the list, so this only guards the map's size.
            decide_row(&mut row);
            data.extend_from_slice(&row.disp);
            confidence.extend_from_slice(&row.conf);
        }
    }
    DisparityMap {
        width: w,
        height: h,
        data,
        confidence,
    }
}

/// `P2` for each grey-level difference along a path.
fn p2_table(opts: &DenseOptions) -> [u8; 256] {
    let p2 = opts.p2.min(255) as u8;
    let mut t = [p2; 256];
    if opts.adaptive_p2 {
        for (di, v) in t.iter_mut().enumerate() {
            let p = (p2 as u32 * 8 / (8 + di as u32)) as u8;
            *v = p.max(opts.p1 as u8 + 1);
        }
    }
    t
}

/// Slots of spare room on each side of a pass's path rows, for their drift (see
/// [`PassBuffers`]); a row is moved back to the middle when it reaches the edge.
pub(crate) const DRIFT_SLOTS: usize = 48;

/// One pass's path costs (bytes) of the three directions that come from the row
/// before (predecessor at `x − 1`, `x`, `x + 1` there), one row each, in slots of
/// `np + 2` bytes: each pixel's `np` values between two sentinels, with a slot of
/// zeros (so that paths start with `L = C`) for pixel −1 of the first direction and
/// pixel `w` of the third, the only ones read beyond the row.
///
/// Each row is overwritten in place as the next one is made: a pixel's new values go
/// into the slot of the previous row that the walk no longer needs, the one just
/// behind the slot it read (one slot to the left on a left-to-right walk), so a row
/// starts up to two slots further along than the one before. One row per direction
/// instead of a previous and a current one halves the pass's working set, which
/// decides whether it stays in the cache on wide pictures with many disparities.
struct PassBuffers {
    np: usize,
    paths: [Vec<u8>; 3],
    /// The slot of pixel −1 of each direction's row.
    base: [usize; 3],
    prev_min: [Vec<u8>; 3],
    cur_min: [Vec<u8>; 3],
    /// The horizontal path at the previous pixel of the row, `np` values.
    h: Vec<u8>,
}

impl PassBuffers {
    fn new(w: usize, np: usize) -> Self {
        let stride = np + 2;
        let mut row = vec![0u8; (w + 2 + 2 * DRIFT_SLOTS) * stride];
        for px in row.chunks_exact_mut(stride) {
            px[0] = SENTINEL;
            px[stride - 1] = SENTINEL;
        }
        let mins = vec![0u8; w + 2];
        PassBuffers {
            np,
            paths: [row.clone(), row.clone(), row],
            base: [DRIFT_SLOTS; 3],
            prev_min: [mins.clone(), mins.clone(), mins.clone()],
            cur_min: [mins.clone(), mins.clone(), mins],
            h: vec![0u8; np],
        }
    }

    /// After a row of `w` pixels walked in the direction given by `reverse`: where
    /// the new rows start, their padding slots cleared, moved back to the middle when
    /// the next row could run off the buffer.
    fn advance(&mut self, w: usize, reverse: bool) {
        std::mem::swap(&mut self.prev_min, &mut self.cur_min);
        let stride = self.np + 2;
        for n in 0..3 {
            let b = &mut self.base[n];
            // The write slot is one behind the read slot `b + x + n`.
            *b = if reverse { *b + n } else { *b + n - 2 };
            let row = &mut self.paths[n];
            if *b < 2 || *b + w + 4 > row.len() / stride {
                row.copy_within(*b * stride..(*b + w + 2) * stride, DRIFT_SLOTS * stride);
                *b = DRIFT_SLOTS;
            }
            let pad = match n {
                0 => Some(*b),
                2 => Some(*b + w + 1),
                _ => None,
            };
            if let Some(p) = pad {
                row[p * stride + 1..(p + 1) * stride - 1].fill(0);
            }
        }
    }
}

/// The two slots of `row` from slot `lo` on, as (the one a pixel reads, the one it
/// writes): on a left-to-right walk the written slot is the lower one.
#[inline(always)]
fn slots<const REV: bool>(row: &mut [u8], lo: usize, stride: usize) -> (&[u8], &mut [u8]) {
    let (a, b) = row[lo * stride..(lo + 2) * stride].split_at_mut(stride);
    if REV {
        (a, b)
    } else {
        (b, a)
    }
}

/// One step of the horizontal path and `N` others at one pixel, fused so that the
/// costs and the sum are read and written once:
/// `cur_n = C + min(prev_n(d), prev_n(d ± 1) + P1, min prev_n + P2_n) − min prev_n`,
/// all added into `acc` (stride `np16`, which may end half-way through the last byte
/// chunk); returns each `min_d cur_n` and the horizontal one. `prev_n`, `cur_n` are
/// padded by one sentinel on each side; `c.len()` is a whole number of byte chunks.
/// `WARM`: only the `N` paths, for the warm-up below a strip, which needs nothing
/// else (`acc` and `h` are left alone, `FIRST` must be true). `FIRST`: the row's
/// first visit (see [`aggregate_row`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn pixel<L: Lanes, const N: usize, const WARM: bool, const FIRST: bool>(
    c: &[u8],
    acc: &mut [u16],
    h: (&mut [u8], u8, u8),
    prev: [&[u8]; N],
    pmin: [u8; N],
    p2: [u8; N],
    p1: u8,
    cur: [&mut [u8]; N],
    nd: usize,
) -> ([u8; N], u8) {
    let np = c.len();
    let np16 = acc.len();
    let (h, h_pmin, h_p2) = h;
    let [c0, c1, c2] = pad3(cur);
    let p1 = L::B::splat(p1);
    let pm = |n: usize| L::B::splat(pmin[n % N]);
    // min L ≤ 62 and P2 ≤ 193 (checked by the options), so this does not saturate.
    let lim = |n: usize| L::B::splat(pmin[n % N].saturating_add(p2[n % N]));
    let (pm0, pm1, pm2) = (pm(0), pm(1), pm(2));
    let (l0, l1, l2) = (lim(0), lim(1), lim(2));
    let (h_pm, h_lim) = (
        L::B::splat(h_pmin),
        L::B::splat(h_pmin.saturating_add(h_p2)),
    );
    let mut m = [L::B::splat(u8::MAX); 4];
    // The horizontal path reads what it wrote one pixel ago: it is kept in whole
    // aligned chunks and its d ± 1 neighbours are made by lane shifts, because
    // unaligned loads over fresh stores defeat store forwarding and stall.
    let sentinel = L::B::splat(SENTINEL);
    let mut h_before = sentinel;
    let mut h_same = L::B::load(h, 0);
    let six = L::splat(63);
    for o in (0..np / BYTES).map(|c| c * BYTES) {
        let has_hi = o + LANES < np16;
        // First visit: costs from the cost row, sums from 0, stored as `sum << 6 | C`.
        // Second visit: both from those words (padding lanes back to the sentinel).
        let (cv, mut a_lo, mut a_hi) = if FIRST {
            (L::B::load(c, o), L::splat(0), L::splat(0))
        } else {
            let w_lo = L::load(acc, o);
            let w_hi = if has_hi {
                L::load(acc, o + LANES)
            } else {
                L::splat(u16::MAX)
            };
            let mut c_lo = w_lo.and(six);
            let mut c_hi = w_hi.and(six);
            if o + BYTES > nd {
                let pad = |o: usize| L::iota(o as u16).lt(L::splat(nd as u16)).eq(L::splat(0));
                c_lo = c_lo.select(pad(o), L::splat(SENTINEL as u16));
                c_hi = c_hi.select(pad(o + LANES), L::splat(SENTINEL as u16));
            }
            (L::B::narrow(c_lo, c_hi), w_lo.shr6(), w_hi.shr6())
        };
        let h_after = if o + BYTES < np {
            L::B::load(h, o + BYTES)
        } else {
            sentinel
        };
        let v = h_same
            .min(h_same.shift_up(h_before).adds(p1))
            .min(h_same.shift_down(h_after).adds(p1))
            .min(h_lim);
        let lh = cv.adds(v.sub(h_pm));
        if !WARM {
            lh.store(h, o);
        }
        h_before = h_same;
        h_same = h_after;
        m[3] = m[3].min(lh);
        // Written out per direction (not a loop over `n`) so that the sums and minima
        // stay in registers; the paths are added in pairs, in the raw lane order.
        let l = lane_step(cv, prev[0], o, pm0, l0, p1, c0);
        m[0] = m[0].min(l);
        let (mut s_lo, mut s_hi) = lh.sum_raw(l);
        if N == 3 {
            let q1 = lane_step(cv, prev[1 % N], o, pm1, l1, p1, c1);
            m[1] = m[1].min(q1);
            let q2 = lane_step(cv, prev[2 % N], o, pm2, l2, p1, c2);
            m[2] = m[2].min(q2);
            let (lo, hi) = q1.sum_raw(q2);
            s_lo = s_lo.add(lo);
            s_hi = s_hi.add(hi);
        }
        if FIRST {
            let (c_lo, c_hi) = cv.widen_raw();
            let cap = L::splat(1023);
            (a_lo, a_hi) = L::B::unraw(
                s_lo.min(cap).shl6().or(c_lo.min(six)),
                s_hi.min(cap).shl6().or(c_hi.min(six)),
            );
        } else {
            let (lo, hi) = L::B::unraw(s_lo, s_hi);
            a_lo = a_lo.add(lo);
            a_hi = a_hi.add(hi);
        }
        if !WARM {
            a_lo.store(acc, o);
            if has_hi {
                a_hi.store(acc, o + LANES);
            }
        }
    }
    let mut r = [0u8; N];
    for n in 0..N {
        r[n] = m[n].hmin();
    }
    (r, m[3].hmin())
}

/// The `N` output rows as three, the missing ones empty (never touched when `N < 3`).
#[inline(always)]
fn pad3<const N: usize>(cur: [&mut [u8]; N]) -> [&mut [u8]; 3] {
    let mut it = cur.into_iter();
    [
        it.next().unwrap_or(&mut []),
        it.next().unwrap_or(&mut []),
        it.next().unwrap_or(&mut []),
    ]
}

/// One chunk of 32 disparities of one path; see [`pixel`] for the bounds.
#[inline(always)]
fn lane_step<B: Bytes<W>, W>(
    cv: B,
    prev: &[u8],
    o: usize,
    pmin: B,
    lim: B,
    p1: B,
    cur: &mut [u8],
) -> B {
    let lower = B::load(prev, o);
    let same = B::load(prev, o + 1);
    let upper = B::load(prev, o + 2);
    let v = same.min(lower.adds(p1)).min(upper.adds(p1)).min(lim);
    let l = cv.adds(v.sub(pmin));
    l.store(cur, o + 1);
    l
}

/// [`aggregate_row`]'s walk, compiled for each direction (`REV`: right to left) and
/// kind of row (`WARM`: the warm-up's; `FIRST`: a first visit), path set (`EIGHT`)
/// and prefetching (see [`PREFETCH_PATHS_ABOVE`]), so that the pixel loop tests none
/// of them: as run-time flags they were re-read from the stack at every pixel, and
/// one thread took about 12 % longer on tsukuba (the same map).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn walk_row<
    L: Lanes,
    const REV: bool,
    const WARM: bool,
    const FIRST: bool,
    const EIGHT: bool,
    const PREFETCH_PATHS: bool,
>(
    crow: &[u8],
    s: &mut [u16],
    img: &[u8],
    prev_img: &[u8],
    bufs: &mut PassBuffers,
    p2_lut: &[u8; 256],
    p1: u8,
    nd: usize,
    np16: usize,
) {
    let w = img.len();
    let np = bufs.np;
    let stride = np + 2;
    let PassBuffers {
        paths,
        base,
        prev_min,
        cur_min,
        h,
        ..
    } = bufs;
    let [row0, row1, row2] = paths;
    // Pixel x of direction `n` reads slot `base[n] + x + n` of the previous row
    // and writes the slot beside it (see `PassBuffers`): the lower of the two is
    // `x + lo[n]`.
    let back = usize::from(!REV);
    let lo = [base[0] - back, base[1] + 1 - back, base[2] + 2 - back];
    let read = |n: usize, x: usize| base[n] + x + n;
    // The horizontal path restarts at each row's first pixel.
    h.fill(0);
    let mut h_min = 0u8;
    let mut last_i = 0u8;
    for i in 0..w {
        let x = if REV { w - 1 - i } else { i };
        if i + PREFETCH_PX < w {
            let xa = if REV {
                x - PREFETCH_PX
            } else {
                x + PREFETCH_PX
            };
            if !WARM {
                prefetch(&s[xa * np16..(xa + 1) * np16]);
            }
            if PREFETCH_PATHS {
                prefetch(&crow[xa * np..(xa + 1) * np]);
                let dirs: &[usize] = if EIGHT { &[0, 1, 2] } else { &[1] };
                for &n in dirs {
                    let r = read(n, xa) * stride;
                    prefetch(&[&*row0, &*row1, &*row2][n][r..r + stride]);
                }
            }
        }
        // Unused on the second visit, which reads the costs back from `s`.
        let c = &crow[x * np..(x + 1) * np];
        let acc = if WARM {
            &mut [][..]
        } else {
            &mut s[x * np16..(x + 1) * np16]
        };
        let ix = img[x];
        let p2h = if i == 0 {
            p2_lut[0]
        } else {
            p2_lut[ix.abs_diff(last_i) as usize]
        };
        last_i = ix;
        // Predecessors in the previous row at padded index x + j (pixel x − 1 + j).
        let p2v = |j: usize| {
            let px = x + j;
            let pi = if (1..=w).contains(&px) {
                prev_img[px - 1]
            } else {
                ix
            };
            p2_lut[ix.abs_diff(pi) as usize]
        };
        if EIGHT {
            let (prev0, cur0) = slots::<REV>(row0, x + lo[0], stride);
            let (prev1, cur1) = slots::<REV>(row1, x + lo[1], stride);
            let (prev2, cur2) = slots::<REV>(row2, x + lo[2], stride);
            let (m, hm) = pixel::<L, 3, WARM, FIRST>(
                c,
                acc,
                (&mut h[..], h_min, p2h),
                [prev0, prev1, prev2],
                [prev_min[0][x], prev_min[1][x + 1], prev_min[2][x + 2]],
                [p2v(0), p2v(1), p2v(2)],
                p1,
                [cur0, cur1, cur2],
                nd,
            );
            h_min = hm;
            cur_min[0][x + 1] = m[0];
            cur_min[1][x + 1] = m[1];
            cur_min[2][x + 1] = m[2];
        } else {
            let (prev1, cur1) = slots::<REV>(row1, x + lo[1], stride);
            let (m, hm) = pixel::<L, 1, WARM, FIRST>(
                c,
                acc,
                (&mut h[..], h_min, p2h),
                [prev1],
                [prev_min[1][x + 1]],
                [p2v(1)],
                p1,
                [cur1],
                nd,
            );
            h_min = hm;
            cur_min[1][x + 1] = m[0];
        }
    }
}

lanes_fn! {
    /// Aggregates one row of one pass into `s`. `reverse`: the pass walks right to
    /// left (and, by the caller, bottom to top). `first`: the row's first visit, which
    /// takes the costs from `crow` and stores them with its sums; the second reads
    /// them back from `s`. `warm`: only the paths that continue
    /// into the next row, for the warm-up below a strip; `s` is not touched (and may
    /// be empty) and the costs come from `crow`. `prefetch_paths`: prefetch the path
    /// and cost rows too (see [`PREFETCH_PATHS_ABOVE`]).
    fn aggregate_row<L>(
        crow: &[u8],
        s: &mut [u16],
        img: &[u8],
        prev_img: &[u8],
        bufs: &mut PassBuffers,
        p2_lut: &[u8; 256],
        p1: u8,
        eight: bool,
        reverse: bool,
        first: bool,
        warm: bool,
        prefetch_paths: bool,
        nd: usize,
        np16: usize,
    ) {
        macro_rules! walk {
            ($rev:literal, $warm:literal, $first:literal) => {
                match (eight, prefetch_paths) {
                    (true, true) => walk_row::<L, $rev, $warm, $first, true, true>(
                        crow, s, img, prev_img, bufs, p2_lut, p1, nd, np16,
                    ),
                    (true, false) => walk_row::<L, $rev, $warm, $first, true, false>(
                        crow, s, img, prev_img, bufs, p2_lut, p1, nd, np16,
                    ),
                    (false, true) => walk_row::<L, $rev, $warm, $first, false, true>(
                        crow, s, img, prev_img, bufs, p2_lut, p1, nd, np16,
                    ),
                    (false, false) => walk_row::<L, $rev, $warm, $first, false, false>(
                        crow, s, img, prev_img, bufs, p2_lut, p1, nd, np16,
                    ),
                }
            };
        }
        // The warm-up's rows are always first visits.
        match (reverse, warm, first || warm) {
            (true, true, _) => walk!(true, true, true),
            (false, true, _) => walk!(false, true, true),
            (true, false, true) => walk!(true, false, true),
            (true, false, false) => walk!(true, false, false),
            (false, false, true) => walk!(false, false, true),
            (false, false, false) => walk!(false, false, false),
        }
    }
}
