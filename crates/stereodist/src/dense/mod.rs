//! Dense disparity: a disparity for every pixel of the left picture.
//!
//! Two methods share one pipeline (matching cost → aggregation → winner-takes-all with
//! a uniqueness test and subpixel refinement → left-right check → speckle filter →
//! optional hole filling):
//! - [`DenseMethod::Sgm`], semi-global matching (Hirschmüller 2008): per-pixel costs
//!   aggregated along 8 (or 4) straight paths with a small penalty `P1` for ±1 px
//!   steps and a larger `P2` for jumps, `P2` lowered across intensity edges where
//!   depth discontinuities usually are;
//! - [`DenseMethod::Bm`], block matching: the same per-pixel costs summed over a
//!   square window; fast, but it fattens foreground edges and fails on texture-poor
//!   surfaces.
//!
//! Speed is designed in rather than added: the census transform is one `u64` per
//! pixel and its cost a `count_ones`; the inner loops run over the disparity axis in
//! SIMD chunks (SGM's path costs in bytes, 32 disparities per AVX2 instruction, their
//! sums in `u16`), compiled twice, portable and AVX2, and chosen at run time
//! ([`simd`]). SGM holds `u16` aggregated costs for a strip of rows at a time
//! (`W·D'` per row, `D'` being `D` rounded up to a multiple of 16), as many rows as
//! [`SGM_STRIP_BYTES`] and the memory limit allow — the whole picture for the usual
//! dataset sizes; the raw costs and the census transforms are made per strip and
//! never stored for the whole picture. Memory thus grows with `W·H` only through the
//! per-pixel maps, and a run that would not fit [`DenseOptions::memory_limit`] is
//! refused before anything is allocated ([`DenseOptions::memory_plan`]). Each strip's
//! two passes — top-left to bottom-right and back — run concurrently on two threads;
//! BM works on bands of rows in parallel with running box sums.
//!
//! After the clean-up, SGM gives plain surfaces bounded by edges the plane of their
//! rim ([`DenseOptions::fill_surfaces`]): inside a plain board the costs are flat and
//! SGM's own answer is a guess.
//!
//! The disparity range is `min_disp ..= max_disp` (inclusive; OpenCV's
//! `numDisparities` is `max_disp − min_disp + 1`). A pixel whose match would fall
//! outside the right picture is left invalid (nothing confirms it), as are pixels
//! that fail the left-right check and small speckles.

mod bm;
mod cost;
mod post;
mod sgm;
mod simd;

pub use cost::MAX_CENSUS_STEP;

use crate::error::{Error, Result};
use crate::image::GrayImage;
use serde::Serialize;
use std::path::Path;

pub(crate) use post::fill_rows;

/// Which dense method to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DenseMethod {
    /// Semi-global matching: accurate, smooth surfaces, sharp edges.
    #[default]
    Sgm,
    /// Block matching: several times faster, blurrier, more holes.
    Bm,
}

impl DenseMethod {
    /// The name the CLI and the JSON outputs use (`sgm`, `bm`).
    pub fn name(self) -> &'static str {
        match self {
            DenseMethod::Sgm => "sgm",
            DenseMethod::Bm => "bm",
        }
    }
}

impl std::str::FromStr for DenseMethod {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "sgm" => Ok(DenseMethod::Sgm),
            "bm" => Ok(DenseMethod::Bm),
            _ => Err(Error::invalid(
                format!("dense method '{s}'"),
                "expected sgm or bm",
            )),
        }
    }
}

/// The per-pixel matching cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DenseCost {
    /// Hamming distance of 9×7 census transforms (0 to 62): unaffected by any
    /// monotonic brightness change between the cameras, which real pairs always have.
    /// BM uses census bytes of 8 neighbours instead (0 to 8), summed over its window.
    #[default]
    Census,
    /// Birchfield–Tomasi sampling-insensitive absolute difference of grey levels,
    /// truncated at 62 so the same `P1`/`P2` suit it; faster to compute than census
    /// but hurt by exposure differences.
    BirchfieldTomasi,
}

impl DenseCost {
    /// The name the CLI and the JSON outputs use (`census`, `bt`).
    pub fn name(self) -> &'static str {
        match self {
            DenseCost::Census => "census",
            DenseCost::BirchfieldTomasi => "bt",
        }
    }
}

impl std::str::FromStr for DenseCost {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "census" => Ok(DenseCost::Census),
            "bt" | "birchfield-tomasi" | "birchfield_tomasi" => Ok(DenseCost::BirchfieldTomasi),
            _ => Err(Error::invalid(
                format!("dense cost '{s}'"),
                "expected census or bt",
            )),
        }
    }
}

/// How many SGM paths are aggregated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub enum Paths {
    /// Left, right, up, down: about 40 % faster, streakier.
    Four,
    /// The four of `Four` and the four diagonals (Hirschmüller's recommendation).
    #[default]
    Eight,
}

/// Settings of [`compute_disparity`]. `Default` is SGM with census on 8 paths, every
/// check on, holes left invalid.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DenseOptions {
    /// SGM (the default) or BM.
    pub method: DenseMethod,
    /// Smallest disparity searched, px; negative for converging (toed-in) cameras.
    pub min_disp: i32,
    /// Largest disparity searched, px, **inclusive** (as `MatchOptions::max_disp`).
    /// OpenCV's `numDisparities` is `max_disp − min_disp + 1`, so OpenCV's range
    /// `minDisparity = 0, numDisparities = 128` is `min_disp 0, max_disp 127`.
    pub max_disp: i32,
    /// The per-pixel matching cost of both methods.
    pub cost: DenseCost,
    /// SGM only.
    pub paths: Paths,
    /// SGM penalty for a ±1 px disparity step between neighbours (slanted surfaces),
    /// in cost units (a census bit is 1).
    pub p1: u16,
    /// SGM penalty for a larger jump (depth discontinuities); greater than `p1`, at
    /// most [`MAX_PENALTY`] (193) so that path costs fit in a byte.
    pub p2: u16,
    /// Lower `P2` across intensity edges: `P2 / (1 + |ΔI| / 8)`, never below `P1 + 1`.
    /// Depth edges nearly always coincide with intensity edges, so jumps are made
    /// cheaper exactly where they belong and kept expensive inside textured surfaces.
    pub adaptive_p2: bool,
    /// BM window side, px (odd, 3 to 31).
    pub block: usize,
    /// Refine to a fraction of a pixel by a parabola through the three costs around
    /// the best disparity. Off: integer disparities.
    pub subpixel: bool,
    /// Uniqueness test: the best cost must beat every disparity outside best ± 1 by
    /// this percentage (OpenCV's `uniquenessRatio`); 0 (the default) turns it off.
    /// With the left-right check on it mostly removes right answers: a near-tie is
    /// usually a texture-poor surface whose aggregated winner is still right, and
    /// real mismatches fail the left-right check anyway.
    pub uniqueness_pct: u32,
    /// Left-right consistency check: the right picture's own best disparity at the
    /// matched pixel must agree within this many px (OpenCV's `disp12MaxDiff`);
    /// `None` turns it off. Removes most occluded pixels and mismatches.
    pub lr_max_diff: Option<u32>,
    /// 3×3 median of the valid disparities around each valid pixel: removes isolated
    /// outliers and smooths the integer staircase of slanted surfaces without moving
    /// edges.
    pub median: bool,
    /// Speckle filter: connected regions (neighbours within `speckle_range` px) of
    /// fewer than `speckle_size` pixels are made invalid; 0 turns it off. Small
    /// islands of a different disparity are nearly always mismatches.
    pub speckle_size: usize,
    /// Largest disparity difference between neighbours of one speckle region, px.
    pub speckle_range: f32,
    /// Fill invalid pixels with the background fill of KITTI's and Middlebury's
    /// evaluations (each run of holes in a row takes the smaller, i.e. farther, of the
    /// two valid values that bound it). Off by default: a hole says "unknown", which
    /// a filled value hides. Filled pixels have confidence 0.
    pub fill: bool,
    /// Fill the holes that lie inside one plain surface (uniform grey, a rim of valid
    /// disparities on one plane, not open to the picture's border) with that plane,
    /// as a plain board bounded by edges: there the answer is known from the rim,
    /// whereas occlusions and mismatches stay invalid. Filled pixels have confidence 0.
    /// On by default for SGM.
    pub fill_surfaces: bool,
    /// SGM's census compares each pixel with 9 × 7 neighbours this many px apart;
    /// 0 (the default) chooses from the picture: 1 where it is sharp at the pixel
    /// level or smaller than 1 MP, up to 4 where its detail is several px wide, as in
    /// upscaled or soft camera-resolution pictures (see `census_step` in
    /// `dense/cost.rs` for the measure and the figures). At most 4.
    pub census_step: usize,
    /// Most bytes the matcher may hold at once (its own buffers, not the caller's
    /// pictures); a run that would need more is refused before anything is allocated
    /// (see [`DenseOptions::memory_plan`]). SGM holds its aggregated costs for a
    /// strip of rows at a time, so wide ranges on large pictures fit by taking more,
    /// thinner strips; only the per-pixel maps and one minimal strip must fit.
    pub memory_limit: u64,
}

/// The default [`DenseOptions::memory_limit`]: 2 GiB.
pub const DEFAULT_MEMORY_LIMIT: u64 = 2 << 30;

/// SGM's aggregated costs are held for strips of at most this many bytes (when the
/// memory limit allows): the whole picture for the shared datasets' sizes (up to about
/// 1 MP at 128 disparities), strips of about 140 rows for a 3000 px wide picture at
/// 300 disparities. Larger strips would not be faster: the volume is far bigger
/// than any cache either way, and a fresh, larger one costs page faults.
pub const SGM_STRIP_BYTES: u64 = 240 << 20;

/// The thinnest SGM strip: below this, the upward warm-up of
/// [`sgm::WARMUP_ROWS`] rows costs more than the strip itself.
const MIN_STRIP_ROWS: usize = 16;

impl Default for DenseOptions {
    fn default() -> Self {
        DenseOptions::new(DenseMethod::Sgm)
    }
}

impl DenseOptions {
    /// The defaults of `method`, disparities `0 ..= 127`.
    pub fn new(method: DenseMethod) -> Self {
        DenseOptions {
            method,
            min_disp: 0,
            max_disp: 127,
            cost: DenseCost::Census,
            paths: Paths::Eight,
            p1: 10,
            p2: 120,
            adaptive_p2: true,
            block: 9,
            subpixel: true,
            uniqueness_pct: 0,
            lr_max_diff: Some(1),
            median: true,
            speckle_size: 100,
            speckle_range: 2.0,
            fill: false,
            // BM's windows already reach the plain surfaces' edges, and its holes are
            // mostly mismatches: measured on the shared cases, it gains little.
            fill_surfaces: method == DenseMethod::Sgm,
            census_step: 0,
            memory_limit: DEFAULT_MEMORY_LIMIT,
        }
    }

    /// The SGM defaults with the disparity range `min_disp ..= max_disp`.
    pub fn with_range(min_disp: i32, max_disp: i32) -> Self {
        DenseOptions {
            min_disp,
            max_disp,
            ..DenseOptions::default()
        }
    }

    /// Disparities searched: `max_disp − min_disp + 1`.
    pub fn num_disparities(&self) -> usize {
        (self.max_disp as i64 - self.min_disp as i64 + 1).max(0) as usize
    }

    /// The bytes a run on a `width × height` pair holds at once with these options,
    /// and the rows of each SGM strip, or the one-line refusal when that exceeds
    /// [`DenseOptions::memory_limit`], saying what to change. Neither allocates.
    pub fn memory_plan(&self, width: usize, height: usize) -> Result<MemoryPlan> {
        let (w, h) = (width as u64, height as u64);
        let nd = self.num_disparities() as u64;
        let np = nd.div_ceil(32) * 32;
        let np16 = nd.div_ceil(16) * 16;
        // Per pixel: grey bytes of both pictures, the disparity and confidence maps,
        // the clean-up's copies and labels, and for BM both census transforms (or
        // the Birchfield–Tomasi planes) of the whole picture; SGM's are per strip.
        let costs_px = if self.cost == DenseCost::Census {
            16
        } else {
            6
        };
        let per_px = 2
            + 8
            + 12
            + match (self.method, self.cost) {
                (DenseMethod::Bm, DenseCost::Census) => 2,
                (DenseMethod::Bm, _) => costs_px,
                _ => 0,
            };
        let fixed = w * h * per_px;
        let row = w * np16 * 2
            + if self.method == DenseMethod::Sgm {
                w * costs_px
            } else {
                0
            };
        let per_pass = match self.method {
            // A pass's path rows (3, with room to drift), its cost rows and the
            // census rows of its strip's warm-up.
            DenseMethod::Sgm => {
                3 * (w + 2 + 2 * sgm::DRIFT_SLOTS as u64) * (np + 2)
                    + 2 * w * np
                    + sgm::WARMUP_ROWS as u64 * w * costs_px
            }
            DenseMethod::Bm => {
                // Per band: the column sums, two cost rows and the row's scratch.
                let band = w * np16 * 2 + 2 * w * np + 24 * w;
                band * rayon::current_num_threads() as u64 * 2
            }
        };
        let base = fixed + 2 * per_pass;
        let limit = self.memory_limit;
        let mib = |b: u64| (b as f64 / (1u64 << 20) as f64).ceil() as u64;
        let (strip_rows, total) = match self.method {
            DenseMethod::Sgm => {
                let min_rows = (MIN_STRIP_ROWS as u64).min(h);
                let need = base + min_rows * row;
                if need > limit {
                    return Err(Error::invalid(
                        "memory limit",
                        format!(
                            "{width}x{height} px with {nd} disparities needs at least {} MiB, over the limit of {} MiB: raise the memory limit, narrow the disparity range or use smaller pictures",
                            mib(need),
                            mib(limit)
                        ),
                    ));
                }
                let budget = SGM_STRIP_BYTES.min(limit - base).max(min_rows * row);
                let rows = (budget / row).clamp(min_rows, h);
                (rows as usize, base + rows * row)
            }
            DenseMethod::Bm => {
                if base > limit {
                    return Err(Error::invalid(
                        "memory limit",
                        format!(
                            "{width}x{height} px with {nd} disparities needs {} MiB, over the limit of {} MiB: raise the memory limit, narrow the disparity range or use smaller pictures",
                            mib(base),
                            mib(limit)
                        ),
                    ));
                }
                (height, base)
            }
        };
        Ok(MemoryPlan {
            bytes: total,
            strip_rows,
        })
    }

    /// Refuses settings that cannot work for a picture `width` px wide, naming the
    /// setting, the expected and the found value.
    pub fn validate(&self, width: usize) -> Result<()> {
        if self.max_disp <= self.min_disp {
            return Err(Error::invalid(
                "max disparity",
                format!(
                    "must be greater than the min disparity {}, found {}",
                    self.min_disp, self.max_disp
                ),
            ));
        }
        if self.max_disp as i64 >= width as i64 {
            return Err(Error::invalid(
                "max disparity",
                format!(
                    "must be less than the picture width {width} px, found {}",
                    self.max_disp
                ),
            ));
        }
        if (self.min_disp as i64) <= -(width as i64) {
            return Err(Error::invalid(
                "min disparity",
                format!(
                    "must be greater than minus the picture width (−{width} px), found {}",
                    self.min_disp
                ),
            ));
        }
        if self.num_disparities() > MAX_DISPARITIES {
            return Err(Error::invalid(
                "disparity range",
                format!(
                    "at most {MAX_DISPARITIES} disparities, found {} ({}..={})",
                    self.num_disparities(),
                    self.min_disp,
                    self.max_disp
                ),
            ));
        }
        if self.census_step > cost::MAX_CENSUS_STEP {
            return Err(Error::invalid(
                "census step",
                format!(
                    "must be 0 (from the picture) to {}, found {}",
                    cost::MAX_CENSUS_STEP,
                    self.census_step
                ),
            ));
        }
        if self.p1 == 0 || self.p1 > MAX_PENALTY {
            return Err(Error::invalid(
                "p1",
                format!("must be 1 to {MAX_PENALTY}, found {}", self.p1),
            ));
        }
        if self.p2 <= self.p1 || self.p2 > MAX_PENALTY {
            return Err(Error::invalid(
                "p2",
                format!(
                    "must be greater than p1 ({}) and at most {MAX_PENALTY}, found {}",
                    self.p1, self.p2
                ),
            ));
        }
        if self.block % 2 == 0 || !(3..=31).contains(&self.block) {
            return Err(Error::invalid(
                "block size",
                format!("must be odd, 3 to 31 px, found {}", self.block),
            ));
        }
        if self.uniqueness_pct >= 100 {
            return Err(Error::invalid(
                "uniqueness",
                format!("must be 0 to 99 %, found {}", self.uniqueness_pct),
            ));
        }
        if !(self.speckle_range.is_finite() && self.speckle_range >= 0.0) {
            return Err(Error::invalid(
                "speckle range",
                format!("must be ≥ 0 px, found {}", self.speckle_range),
            ));
        }
        Ok(())
    }
}

/// What a run holds in memory, from [`DenseOptions::memory_plan`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryPlan {
    /// Bytes held at once by the matcher (not counting the caller's pictures).
    pub bytes: u64,
    /// Rows of each SGM strip (the picture's height when it is matched in one).
    pub strip_rows: usize,
}

/// The largest disparity range: the packed cost·index of the winner-takes-all keeps
/// the index in 16 bits, and beyond this the volume would not fit in memory anyway.
pub const MAX_DISPARITIES: usize = 4096;

/// The largest penalty: path costs are at most `62 + P2`, and SGM's first pass stores
/// the sum of 4 of them in 10 bits beside the 6-bit cost (see the `sgm` module).
pub const MAX_PENALTY: u16 = 255 - cost::MAX_COST as u16;

/// A left-referenced disparity map.
#[derive(Clone, PartialEq, Serialize)]
pub struct DisparityMap {
    /// Columns, px.
    pub width: usize,
    /// Rows, px.
    pub height: usize,
    /// `x_left − x_right`, px, row-major; `f32::INFINITY` where no disparity was found
    /// (Middlebury's convention for unknown values in PFM).
    pub data: Vec<f32>,
    /// 0 (worthless) to 1 (certain), row-major: `1 − best / second` of the aggregated
    /// costs, the second taken outside best ± 1 px; 0 for invalid and filled pixels.
    pub confidence: Vec<f32>,
}

impl std::fmt::Debug for DisparityMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "DisparityMap({}x{}, {} valid)",
            self.width,
            self.height,
            self.valid_count()
        )
    }
}

impl DisparityMap {
    /// The disparity at `(x, y)`, `INFINITY` when invalid; panics out of range.
    pub fn get(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Pixels with a finite disparity.
    pub fn valid_count(&self) -> usize {
        self.data.iter().filter(|d| d.is_finite()).count()
    }

    /// Writes the disparities as a little-endian PFM (invalid = `inf`), atomically.
    pub fn write_pfm(&self, path: &Path) -> Result<()> {
        crate::io::write_pfm(path, self.width, self.height, &self.data)
    }
}

/// The census step that [`DenseOptions::census_step`] 0 chooses for this (left)
/// picture: for maps of parts of a picture, which should use the whole picture's.
pub fn census_step(left: &GrayImage) -> usize {
    let (w, h) = (left.width(), left.height());
    if cost::always_step_1(w, h) {
        return 1;
    }
    cost::census_step(&cost::to_u8(left), w, h)
}

/// Dense left-referenced disparity of a rectified pair: [`DenseMatcher`] used once.
///
/// Errors: pictures of different sizes, an empty picture, a range that does not fit
/// the picture (`max_disp ≥ width`, `max_disp ≤ min_disp`), or bad settings.
pub fn compute_disparity(
    left: &GrayImage,
    right: &GrayImage,
    opts: &DenseOptions,
) -> Result<DisparityMap> {
    DenseMatcher::new(opts.clone()).compute(left, right)
}

/// A dense matcher that keeps its large buffers (SGM's cost volume) between calls, for
/// video or repeated runs: allocating and faulting in a fresh strip of costs each time costs
/// about a third of an SGM run.
#[derive(Debug, Clone)]
pub struct DenseMatcher {
    opts: DenseOptions,
    volume: Vec<u16>,
}

impl DenseMatcher {
    /// A matcher with these settings; nothing is allocated until the first run.
    pub fn new(opts: DenseOptions) -> Self {
        DenseMatcher {
            opts,
            volume: Vec::new(),
        }
    }

    /// The settings it runs with.
    pub fn options(&self) -> &DenseOptions {
        &self.opts
    }

    /// See [`compute_disparity`].
    pub fn compute(&mut self, left: &GrayImage, right: &GrayImage) -> Result<DisparityMap> {
        self.compute_with_progress(left, right, &|_| {})
    }

    /// [`DenseMatcher::compute`], telling `progress` the share done (0 to 1, rising)
    /// from the worker threads as the rows are finished, for a progress bar on long
    /// runs; it is called often (about once per row), so it should be cheap.
    pub fn compute_with_progress(
        &mut self,
        left: &GrayImage,
        right: &GrayImage,
        progress: &(dyn Fn(f64) + Sync),
    ) -> Result<DisparityMap> {
        let opts = &self.opts;
        if (left.width(), left.height()) != (right.width(), right.height()) {
            return Err(Error::SizeMismatch {
                left_w: left.width(),
                left_h: left.height(),
                right_w: right.width(),
                right_h: right.height(),
            });
        }
        let (w, h) = (left.width(), left.height());
        if w == 0 || h == 0 {
            return Err(Error::invalid(
                "picture",
                format!("the picture is empty ({w}x{h})"),
            ));
        }
        opts.validate(w)?;
        let plan = opts.memory_plan(w, h)?;
        let (l8, r8) = rayon::join(|| cost::to_u8(left), || cost::to_u8(right));
        let mut raw = match opts.method {
            DenseMethod::Sgm => sgm::run(
                opts.cost,
                &l8,
                &r8,
                w,
                h,
                opts,
                &mut self.volume,
                plan.strip_rows,
                match opts.census_step {
                    0 => cost::census_step(&l8, w, h),
                    s => s,
                },
                progress,
            ),
            DenseMethod::Bm => bm::run(opts.cost, &l8, &r8, w, h, opts, progress),
        };
        post::finish(&mut raw, &l8, opts);
        Ok(raw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tooling::{render_pair, RenderOptions, RenderedPair, Scene};

    const F: f64 = 500.0;
    const B: f64 = 0.1;

    /// A noise wall at disparity `d` (features of about 2 px), `w × h`.
    fn wall(d: f64, w: usize, h: usize, seed: u64) -> RenderedPair {
        let o = RenderOptions::new(w, h, F, B);
        let z = o.depth_for_disparity(d);
        render_pair(&Scene::textured_wall(z, 2.0 * z / F, seed), &o).unwrap()
    }

    /// Errors against the truth at the matchable pixels away from the borders and the
    /// left band the right camera does not see: (share valid, worst error, share
    /// within `tol`).
    fn check(map: &DisparityMap, pair: &RenderedPair, margin: usize, tol: f32) -> (f64, f32, f64) {
        let (w, h) = (map.width, map.height);
        let (mut n, mut valid, mut close, mut worst) = (0, 0, 0, 0f32);
        for y in margin..h - margin {
            for x in margin..w - margin {
                if !pair.matchable(x, y) || (x as f32) < pair.truth_at(x, y) + margin as f32 {
                    continue;
                }
                n += 1;
                let d = map.get(x, y);
                if d.is_finite() {
                    valid += 1;
                    let e = (d - pair.truth_at(x, y)).abs();
                    worst = worst.max(e);
                    if e <= tol {
                        close += 1;
                    }
                }
            }
        }
        assert!(n > 0);
        (
            valid as f64 / n as f64,
            worst,
            close as f64 / valid.max(1) as f64,
        )
    }

    #[test]
    fn integer_disparity_is_exact() {
        let pair = wall(8.0, 160, 96, 3);
        for method in [DenseMethod::Sgm, DenseMethod::Bm] {
            let opts = DenseOptions::with_range(0, 23);
            let opts = DenseOptions { method, ..opts };
            let map = compute_disparity(&pair.left, &pair.right, &opts).unwrap();
            // The parabola through the aggregated costs is not quite symmetric, so
            // "exact" is a tenth of a pixel.
            let (valid, worst, close) = check(&map, &pair, 6, 0.1);
            assert!(valid > 0.99, "{method:?}: {valid}");
            assert!(worst < 0.2, "{method:?}: worst error {worst}");
            assert!(close > 0.99, "{method:?}: {close} within 0.1 px");
        }
    }

    #[test]
    fn fractional_disparities() {
        for d in [5.25, 9.5, 12.8] {
            let pair = wall(d, 160, 96, 11);
            let map = compute_disparity(&pair.left, &pair.right, &DenseOptions::with_range(0, 23))
                .unwrap();
            let (valid, worst, close) = check(&map, &pair, 6, 0.3);
            assert!(valid > 0.98, "d {d}: valid {valid}");
            assert!(worst < 0.6, "d {d}: worst error {worst}");
            assert!(close > 0.95, "d {d}: {close} within 0.3 px");
            // Without subpixel refinement the answer is the nearest whole pixel.
            let opts = DenseOptions {
                subpixel: false,
                median: false,
                ..DenseOptions::with_range(0, 23)
            };
            let map = compute_disparity(&pair.left, &pair.right, &opts).unwrap();
            let (_, worst, _) = check(&map, &pair, 6, 0.0);
            assert!(worst <= 0.8, "d {d}: integer worst {worst}");
        }
    }

    #[test]
    fn occlusion_beside_a_board() {
        // Board at disparity 20 before a wall at disparity 6.
        let o = RenderOptions::new(200, 120, F, B);
        let (zb, zw) = (o.depth_for_disparity(20.0), o.depth_for_disparity(6.0));
        let scene = Scene::board_before_wall(
            zb,
            0.4 * zb * 100.0 / F,
            0.5 * zb * 60.0 / F,
            zw,
            2.0 * zw / F,
            5,
        );
        let pair = render_pair(&scene, &o).unwrap();
        let occluded = pair.occluded.iter().filter(|&&o| o).count();
        assert!(occluded > 300, "the scene has an occlusion ({occluded} px)");
        for method in [DenseMethod::Sgm, DenseMethod::Bm] {
            let opts = DenseOptions {
                method,
                ..DenseOptions::with_range(0, 31)
            };
            let map = compute_disparity(&pair.left, &pair.right, &opts).unwrap();
            // Occluded pixels are left invalid (or, near the edge, take the wall's value).
            let mut occ_bad = 0;
            for (i, &occ) in pair.occluded.iter().enumerate() {
                if occ && map.data[i].is_finite() && (map.data[i] - 6.0).abs() > 1.0 {
                    occ_bad += 1;
                }
            }
            assert!(
                occ_bad * 10 < occluded,
                "{method:?}: {occ_bad} of {occluded} occluded px got a wrong value"
            );
            // Board and wall are right away from the edge.
            let (valid, _, close) = check(&map, &pair, 8, 0.5);
            assert!(
                valid > 0.9 && close > 0.97,
                "{method:?}: valid {valid}, close {close}"
            );
        }
    }

    #[test]
    fn negative_disparities() {
        // Crop the left picture 10 px further right: l(x) = L(x + 10) = R(x + 4), so
        // disparity 6 becomes −4.
        let pair = wall(6.0, 180, 80, 21);
        let w = 160;
        let crop = |img: &GrayImage, x0: usize| {
            GrayImage::from_fn(w, img.height(), |x, y| img.get(x + x0, y))
        };
        let (l, r) = (crop(&pair.left, 10), crop(&pair.right, 0));
        let map = compute_disparity(&l, &r, &DenseOptions::with_range(-12, 11)).unwrap();
        let mut good = 0;
        let mut n = 0;
        for y in 6..74 {
            for x in 6..w - 20 {
                n += 1;
                if (map.get(x, y) + 4.0).abs() < 0.1 {
                    good += 1;
                }
            }
        }
        assert!(good as f64 > 0.98 * n as f64, "{good} of {n}");
    }

    #[test]
    fn options_change_the_work_not_the_answer_on_easy_scenes() {
        let pair = wall(10.0, 128, 72, 9);
        let base = DenseOptions::with_range(0, 19);
        for opts in [
            DenseOptions {
                paths: Paths::Four,
                ..base.clone()
            },
            DenseOptions {
                cost: DenseCost::BirchfieldTomasi,
                ..base.clone()
            },
            DenseOptions {
                adaptive_p2: false,
                lr_max_diff: None,
                uniqueness_pct: 0,
                speckle_size: 0,
                ..base.clone()
            },
            DenseOptions {
                fill: true,
                ..base.clone()
            },
        ] {
            let map = compute_disparity(&pair.left, &pair.right, &opts).unwrap();
            let (valid, worst, _) = check(&map, &pair, 6, 0.1);
            assert!(
                valid > 0.98 && worst < 0.3,
                "{opts:?}: valid {valid}, worst {worst}"
            );
            if opts.fill {
                assert_eq!(
                    map.valid_count(),
                    map.width * map.height,
                    "filled map has no hole"
                );
            }
            assert!(map.confidence.iter().all(|c| (0.0..=1.0).contains(c)));
        }
    }

    #[test]
    fn bad_input_is_refused() {
        let a = GrayImage::from_fn(40, 30, |x, y| ((x * 7 + y * 13) % 255) as f32);
        let b = GrayImage::from_fn(41, 30, |_, _| 0.0);
        let opts = DenseOptions::with_range(0, 15);
        let msg = compute_disparity(&a, &b, &opts).unwrap_err().to_string();
        assert!(msg.contains("40x30") && msg.contains("41x30"), "{msg}");
        let empty = GrayImage::from_vec(0, 0, vec![]).unwrap();
        let msg = compute_disparity(&empty, &empty, &opts)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("empty"), "{msg}");
        let msg = compute_disparity(&a, &a, &DenseOptions::with_range(0, 40))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("width 40") && msg.contains("found 40"),
            "{msg}"
        );
        let msg = compute_disparity(&a, &a, &DenseOptions::with_range(5, 5))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("greater than the min disparity 5, found 5"),
            "{msg}"
        );
        for (opts, want) in [
            (
                DenseOptions {
                    p2: 5,
                    ..opts.clone()
                },
                "p2",
            ),
            (
                DenseOptions {
                    p2: 250,
                    ..opts.clone()
                },
                "at most 193",
            ),
            (
                DenseOptions {
                    p1: 0,
                    ..opts.clone()
                },
                "p1",
            ),
            (
                DenseOptions {
                    block: 4,
                    ..opts.clone()
                },
                "block",
            ),
            (
                DenseOptions {
                    uniqueness_pct: 100,
                    ..opts.clone()
                },
                "uniqueness",
            ),
            (
                DenseOptions {
                    speckle_range: f32::NAN,
                    ..opts.clone()
                },
                "speckle",
            ),
        ] {
            let msg = compute_disparity(&a, &a, &opts).unwrap_err().to_string();
            assert!(msg.contains(want), "{want}: {msg}");
        }
        assert!("sgm".parse::<DenseMethod>().is_ok() && "x".parse::<DenseMethod>().is_err());
        assert!("bt".parse::<DenseCost>().is_ok() && "x".parse::<DenseCost>().is_err());
    }

    #[test]
    fn the_matcher_reuses_its_volume() {
        let pair = wall(7.0, 96, 64, 2);
        let mut m = DenseMatcher::new(DenseOptions::with_range(0, 15));
        let a = m.compute(&pair.left, &pair.right).unwrap();
        let b = m.compute(&pair.left, &pair.right).unwrap();
        assert_eq!(a, b, "a second run on the reused volume gives the same map");
    }
}
