//! From a row of aggregated costs to disparities, and the clean-up of the whole map:
//! winner-takes-all with uniqueness test and subpixel refinement, left-right check,
//! speckle filter, background fill.

use super::simd::{simd_fn, LANES, V};
use super::{DenseOptions, DisparityMap};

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
    pub(crate) fn new(opts: &DenseOptions, min_disp: i32, nd: usize) -> Self {
        WtaParams {
            nd,
            np: nd.div_ceil(LANES) * LANES,
            min_disp,
            uniqueness_pct: opts.uniqueness_pct,
            lr_max_diff: opts.lr_max_diff,
            subpixel: opts.subpixel,
        }
    }
}

/// Best (lowest cost, smallest index on ties) and second best outside best ± 1 of one
/// pixel's costs. `pad` has all ones in the lanes `nd..np`, which are ignored. Each
/// step is a SIMD operation per chunk: the minimum, then the chunk holding it, then
/// the minimum with best ± 1 masked.
#[inline(always)]
fn best_two(s: &[u16], pad: V, nd: usize) -> (usize, u16, u16) {
    let np = s.len();
    let last = np - LANES;
    let get = |o: usize| {
        let v = V::load(s, o);
        if o == last {
            v.or(pad)
        } else {
            v
        }
    };
    // Chunk minima by horizontal reductions (PHMINPOSUW), keeping the first best chunk.
    let mut best = u16::MAX;
    let mut bo = 0;
    for o in (0..np).step_by(LANES) {
        let h = get(o).hmin();
        if h < best {
            best = h;
            bo = o;
        }
    }
    let k = bo + get(bo).0.iter().position(|&x| x == best).unwrap_or(0);
    let k = k.min(nd - 1);
    // Lane index − (k − 1) is below 3 exactly for best ± 1.
    let three = V::splat(3);
    let mut sv = V::splat(u16::MAX);
    for o in (0..np).step_by(LANES) {
        let near = V::iota((o as u16).wrapping_sub(k as u16).wrapping_add(1)).lt(three);
        sv = sv.min(get(o).or(near));
    }
    (k, best, sv.hmin())
}

simd_fn! {
    /// Disparities and confidences of one row from its costs `s[x·np + k]`: left
    /// winner, uniqueness, subpixel, and the left-right check against the winner of
    /// the right picture's pixels, found from the same costs (`S_right(x_r, d) =
    /// S(x_r + d, d)`).
    pub(crate) fn wta_row(s: &[u16], w: usize, p: &WtaParams) -> (Vec<f32>, Vec<f32>) {
        let (nd, np) = (p.nd, p.np);
        let mut pad = V::splat(0);
        for i in 0..LANES {
            if np - LANES + i >= nd {
                pad.0[i] = u16::MAX;
            }
        }
        let mut disp = vec![f32::INFINITY; w];
        let mut conf = vec![0f32; w];
        let mut ks = vec![u16::MAX; w];
        // Right winners (cost, index), at `off + w − 1 − x_r`: reversed so that each
        // left pixel's update runs forward over contiguous memory, with room on both
        // sides for the lanes whose right pixel lies outside the picture.
        let check = p.lr_max_diff.is_some();
        let off = np + w;
        let len = if check { 3 * w + 3 * np } else { 0 };
        let mut rcost = vec![u16::MAX; len];
        let mut rk = vec![0u16; len];
        for x in 0..w {
            let sx = &s[x * np..(x + 1) * np];
            let (k, best, second) = best_two(sx, pad, nd);
            if check {
                let j0 = (off as i64 + w as i64 - 1 - x as i64 + p.min_disp as i64) as usize;
                for o in (0..np).step_by(LANES) {
                    let mut v = V::load(sx, o);
                    if o == np - LANES {
                        v = v.or(pad);
                    }
                    let rc = V::load(&rcost, j0 + o);
                    let better = v.lt(rc);
                    rc.min(v).store(&mut rcost, j0 + o);
                    V::load(&rk, j0 + o).select(better, V::iota(o as u16)).store(&mut rk, j0 + o);
                }
            }
            if p.uniqueness_pct > 0
                && (second as u32) * (100 - p.uniqueness_pct) < (best as u32) * 100
            {
                continue;
            }
            let mut d = k as f32;
            if p.subpixel && k > 0 && k + 1 < nd {
                let (c0, c1, c2) = (sx[k - 1] as i32, sx[k] as i32, sx[k + 1] as i32);
                let den = c0 + c2 - 2 * c1;
                if den > 0 {
                    d += (c0 - c2) as f32 / (2 * den) as f32;
                }
            }
            disp[x] = d + p.min_disp as f32;
            conf[x] = if second == u16::MAX {
                1.0
            } else if second == 0 {
                0.0
            } else {
                (1.0 - best as f32 / second as f32).clamp(0.0, 1.0)
            };
            ks[x] = k as u16;
        }
        if let Some(max_diff) = p.lr_max_diff {
            for x in 0..w {
                let k = ks[x];
                if k == u16::MAX {
                    continue;
                }
                let xr = x as i64 - p.min_disp as i64 - k as i64;
                if xr < 0 || xr >= w as i64 {
                    // The match lies outside the right picture, so the right camera
                    // does not see the point and nothing confirms the value, which
                    // the aggregation merely carried over from the neighbours.
                    disp[x] = f32::INFINITY;
                    conf[x] = 0.0;
                    continue;
                }
                let kr = rk[off + w - 1 - xr as usize];
                if (k as i64 - kr as i64).unsigned_abs() > max_diff as u64 {
                    disp[x] = f32::INFINITY;
                    conf[x] = 0.0;
                }
            }
        }
        (disp, conf)
    }
}

/// The clean-up common to both methods: speckle filter, then the optional fill.
pub(crate) fn finish(map: &mut DisparityMap, opts: &DenseOptions) {
    if opts.speckle_size > 0 {
        filter_speckles(map, opts.speckle_size, opts.speckle_range);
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

/// Makes invalid every 4-connected region (neighbours within `range` px of each
/// other) smaller than `min_size` pixels, as OpenCV's `filterSpeckles`.
pub(crate) fn filter_speckles(map: &mut DisparityMap, min_size: usize, range: f32) {
    let (w, h) = (map.width, map.height);
    let data = &mut map.data;
    let mut label = vec![0u32; w * h];
    let mut stack: Vec<u32> = Vec::new();
    let mut members: Vec<u32> = Vec::new();
    let mut next = 0u32;
    for start in 0..w * h {
        if label[start] != 0 || !data[start].is_finite() {
            continue;
        }
        next += 1;
        label[start] = next;
        stack.push(start as u32);
        members.clear();
        while let Some(i) = stack.pop() {
            let i = i as usize;
            members.push(i as u32);
            let d = data[i];
            let (x, y) = (i % w, i / w);
            let mut visit = |j: usize| {
                if label[j] == 0 && data[j].is_finite() && (data[j] - d).abs() <= range {
                    label[j] = next;
                    stack.push(j as u32);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < w {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - w);
            }
            if y + 1 < h {
                visit(i + w);
            }
        }
        if members.len() < min_size {
            for &i in &members {
                data[i as usize] = f32::INFINITY;
                map.confidence[i as usize] = 0.0;
            }
        }
    }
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
        let pad = |nd: usize| {
            let mut p = V::splat(0);
            for i in 0..LANES {
                if (nd.div_ceil(LANES) - 1) * LANES + i >= nd {
                    p.0[i] = u16::MAX;
                }
            }
            p
        };
        let mut s = [0u16; 16];
        s[..7].copy_from_slice(&[9, 3, 1, 2, 8, 4, 7]);
        assert_eq!(
            best_two(&s, pad(7), 7),
            (2, 1, 4),
            "padding lanes (0) are ignored"
        );
        let mut s = [9u16; 32];
        s[20] = 0;
        s[21] = 1;
        s[3] = 2;
        assert_eq!(best_two(&s, pad(32), 32), (20, 0, 2));
        assert_eq!(best_two(&[5u16; 16], pad(2), 2), (0, 5, u16::MAX));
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
