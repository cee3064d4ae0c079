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
//! pixel and its cost a `count_ones`; every inner loop runs over a contiguous slice of
//! the disparity axis in `u16` (or `u32` packed cost·index) so that LLVM vectorises
//! it, and the hot functions are compiled twice, plain and with AVX2, chosen at run
//! time ([`simd`]). SGM keeps one `u16` volume of `W·H·D` aggregated costs (the raw
//! costs are recomputed per row, never stored) and runs its two passes — top-left to
//! bottom-right and back — concurrently on two threads; BM works on bands of rows in
//! parallel with running box sums.

mod bm;
mod cost;
mod post;
mod sgm;
mod simd;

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
    #[default]
    Census,
    /// Birchfield–Tomasi sampling-insensitive absolute difference of grey levels,
    /// truncated at 62 so the same `P1`/`P2` suit it; faster to compute than census
    /// but hurt by exposure differences.
    BirchfieldTomasi,
}

impl DenseCost {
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
    pub method: DenseMethod,
    /// Smallest disparity searched, px; negative for converging (toed-in) cameras.
    pub min_disp: i32,
    /// Largest disparity searched, px, **inclusive** (as `MatchOptions::max_disp`).
    /// OpenCV's `numDisparities` is `max_disp − min_disp + 1`, so OpenCV's range
    /// `minDisparity = 0, numDisparities = 128` is `min_disp 0, max_disp 127`.
    pub max_disp: i32,
    pub cost: DenseCost,
    /// SGM only.
    pub paths: Paths,
    /// SGM penalty for a ±1 px disparity step between neighbours (slanted surfaces),
    /// in cost units (a census bit is 1).
    pub p1: u16,
    /// SGM penalty for a larger jump (depth discontinuities); ≥ `p1`.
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
    /// this percentage (OpenCV's `uniquenessRatio`); 0 turns it off.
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
    pub speckle_range: f32,
    /// Fill invalid pixels with the background fill of KITTI's and Middlebury's
    /// evaluations (each run of holes in a row takes the smaller, i.e. farther, of the
    /// two valid values that bound it). Off by default: a hole says "unknown", which
    /// a filled value hides. Filled pixels have confidence 0.
    pub fill: bool,
}

impl Default for DenseOptions {
    fn default() -> Self {
        DenseOptions {
            method: DenseMethod::Sgm,
            min_disp: 0,
            max_disp: 127,
            cost: DenseCost::Census,
            paths: Paths::Eight,
            p1: 10,
            p2: 120,
            adaptive_p2: true,
            block: 9,
            subpixel: true,
            uniqueness_pct: 5,
            lr_max_diff: Some(1),
            median: true,
            speckle_size: 100,
            speckle_range: 2.0,
            fill: false,
        }
    }
}

impl DenseOptions {
    /// Defaults with the disparity range `min_disp ..= max_disp`.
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

/// The largest disparity range: the packed cost·index of the winner-takes-all keeps
/// the index in 16 bits, and beyond this the volume would not fit in memory anyway.
pub const MAX_DISPARITIES: usize = 4096;

/// Penalties above this could overflow the `u16` sums of 8 paths
/// (8 · (62 + P2) < 65 535 with room for the sentinels).
const MAX_PENALTY: u16 = 4000;

/// A left-referenced disparity map.
#[derive(Clone, PartialEq, Serialize)]
pub struct DisparityMap {
    pub width: usize,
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
        crate::pfm::write_pfm(path, self.width, self.height, &self.data)
    }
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
/// video or repeated runs: allocating and faulting in `W·H·D·2` fresh bytes costs
/// about a third of an SGM run.
#[derive(Debug, Clone)]
pub struct DenseMatcher {
    opts: DenseOptions,
    volume: Vec<u16>,
}

impl DenseMatcher {
    pub fn new(opts: DenseOptions) -> Self {
        DenseMatcher {
            opts,
            volume: Vec::new(),
        }
    }

    pub fn options(&self) -> &DenseOptions {
        &self.opts
    }

    /// See [`compute_disparity`].
    pub fn compute(&mut self, left: &GrayImage, right: &GrayImage) -> Result<DisparityMap> {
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
        let l8 = cost::to_u8(left);
        let r8 = cost::to_u8(right);
        let costs = cost::CostSource::new(
            opts.cost,
            &l8,
            &r8,
            w,
            h,
            opts.min_disp,
            opts.num_disparities(),
        );
        let mut raw = match opts.method {
            DenseMethod::Sgm => sgm::run(&costs, &l8, opts, &mut self.volume),
            DenseMethod::Bm => bm::run(&costs, opts),
        };
        post::finish(&mut raw, opts);
        Ok(raw)
    }
}
