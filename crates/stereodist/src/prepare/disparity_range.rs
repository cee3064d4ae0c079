//! The disparities a pair spans, estimated from corners matched over the whole
//! picture, so that nobody has to guess `--min-disp` / `--max-disp`.
//!
//! A search range that is too narrow cuts off the near (or, for frames shifted as the
//! Nintendo 3DS stores them, the far) part of the scene; one that is too wide costs
//! time in dense matching and lets repeated patterns match far away. Corners matched
//! both ways and unambiguously ([`crate::rectify`]'s alignment matcher, restricted to
//! the same rows) are right nearly everywhere, but a few per cent are wrong, and the
//! scene's extremes may have no corner at all; so the range is a pair of quantiles of
//! the corner disparities widened by a margin, and it goes below zero only where
//! corners say the scene does.

use crate::error::{CommandLine, Input, InputNames, Message};
use crate::image::GrayImage;
use crate::prepare::PreparedPair;
use crate::rectify::{sparse_matches, CornerMatch};
use serde::Serialize;

/// Where a disparity range came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RangeSource {
    /// Estimated from the pair ([`estimate_disparity_range`]).
    Auto,
    /// Given by the user.
    Given,
    /// The estimate failed and the front end fell back to its default range.
    Default,
}

impl RangeSource {
    /// The name in outputs: `auto`, `given`, `default`.
    pub fn name(self) -> &'static str {
        match self {
            RangeSource::Auto => "auto",
            RangeSource::Given => "given",
            RangeSource::Default => "default",
        }
    }
}

/// A disparity search range and where it came from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DisparityRange {
    /// Smallest disparity searched, px.
    pub min_px: i32,
    /// Largest disparity searched, px (inclusive).
    pub max_px: i32,
    /// Where the range came from.
    pub source: RangeSource,
    /// Corners looked for (0 unless estimated).
    pub features: usize,
    /// Corners matched, whose disparities the range covers (0 unless estimated).
    pub matches: usize,
    /// The low and high quantiles of the matched disparities before the margin, px.
    pub quantiles_px: Option<(f64, f64)>,
}

impl DisparityRange {
    /// A range the user gave.
    pub fn given(min_px: i32, max_px: i32) -> Self {
        DisparityRange {
            min_px,
            max_px,
            source: RangeSource::Given,
            features: 0,
            matches: 0,
            quantiles_px: None,
        }
    }

    /// A front end's default range, used when the estimate failed.
    pub fn fallback(min_px: i32, max_px: i32) -> Self {
        DisparityRange {
            source: RangeSource::Default,
            ..DisparityRange::given(min_px, max_px)
        }
    }

    /// One line for people, e.g. `disparity range -128..=0 px (auto: 512 of 1800 corners
    /// matched, 2–98 % quantiles -117.3..-9.6 px, widened)`.
    pub fn summary(&self) -> String {
        let head = format!("disparity range {}..={} px", self.min_px, self.max_px);
        match (self.source, self.quantiles_px) {
            (RangeSource::Auto, Some((lo, hi))) => format!(
                "{head} (auto: {} of {} corners matched, their disparities {lo:.1}..{hi:.1} px, widened by a margin)",
                self.matches, self.features
            ),
            (RangeSource::Given, _) => format!("{head} (given)"),
            _ => format!("{head} ({})", self.source.name()),
        }
    }
}

/// Why no range could be estimated.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum RangeError {
    /// The pictures are too small to find corners in.
    TooSmall {
        /// Width, px.
        width: usize,
        /// Height, px.
        height: usize,
    },
    /// Too few corners could be matched (a plain or tiny picture, pictures that do
    /// not overlap).
    TooFewMatches {
        /// Corners matched.
        matches: usize,
        /// Corners looked for.
        features: usize,
        /// Fewest matches for an estimate.
        needed: usize,
    },
}

impl RangeError {
    /// The one-line message with `names`' words for the range's ends (`Display` uses
    /// [`CommandLine`]'s).
    pub fn describe(&self, names: &dyn InputNames) -> String {
        let give = Message::new()
            .text("give ")
            .how(Input::MinDisp)
            .text(" and ")
            .how(Input::MaxDisp)
            .render(names);
        match self {
            RangeError::TooSmall { width, height } => format!(
                "disparity range: pictures of {width}x{height} px are too small to estimate it, need at least 32x32; {give}"
            ),
            RangeError::TooFewMatches {
                matches,
                features,
                needed,
            } => format!(
                "disparity range: only {matches} of {features} corners matched, need at least {needed}; the pictures may have too little texture or not overlap; {give}"
            ),
        }
    }
}

impl std::fmt::Display for RangeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.describe(&CommandLine))
    }
}

impl std::error::Error for RangeError {}

/// Settings of [`estimate_disparity_range`].
#[derive(Debug, Clone, PartialEq)]
pub struct RangeOptions {
    /// Disparities the corners are looked for at, px; `None`: from minus a quarter to
    /// half of the width, which holds a near subject of a hand-held pair and the
    /// 3DS's −100 px shift.
    pub search: Option<(i32, i32)>,
    /// Rows above and below a corner its match may lie on, px: the pair is rectified,
    /// but a consumer camera's rows may disagree by a few px.
    pub rows_px: f64,
    /// About how many corners to match, spread over the picture.
    pub features: usize,
    /// Pictures larger than this many pixels are matched after averaging blocks: a
    /// range needs no subpixel precision, and the estimate should cost little beside
    /// the dense matching it bounds.
    pub max_pixels: usize,
    /// Pictures of at least this many pixels are matched at least halved (2×2 blocks
    /// averaged), also below [`RangeOptions::max_pixels`]: dense matching of a small
    /// picture takes a few tens of ms, and an estimate at full resolution would add a
    /// quarter to that, while halved its corners still put the range within a pixel.
    pub halve_from_pixels: usize,
    /// The share of matched disparities left out at each end before the margin: false
    /// matches that pass both checks are a few per cent, at any disparity.
    pub tail: f64,
    /// The margin added at each end, px, at least …
    pub margin_px: f64,
    /// … or this share of the span between the quantiles, if more.
    pub margin_share: f64,
}

impl Default for RangeOptions {
    fn default() -> Self {
        RangeOptions {
            search: None,
            rows_px: 4.0,
            features: 1000,
            max_pixels: 150_000,
            halve_from_pixels: 100_000,
            tail: 0.01,
            margin_px: 6.0,
            margin_share: 0.2,
        }
    }
}

/// How far a true corner match's row may stray from the pair's common vertical
/// offset, px: subpixel corner matches scatter by about 0.1–0.3 px on real pairs.
const ROW_SCATTER_PX: f64 = 1.0;

/// Fewest corner matches for an estimate: fewer leave the quantiles to chance.
pub const MIN_RANGE_MATCHES: usize = 30;

/// The disparities `x_l − x_r` the pair spans, from corners matched over the whole
/// pair: the [`RangeOptions::tail`] quantiles of their disparities, widened by the
/// margin; the low end is 0 unless the corners themselves go below zero. The
/// range is also kept inside the picture (`|d| < width`) and at least 16 disparities
/// wide.
pub fn estimate_disparity_range(
    left: &GrayImage,
    right: &GrayImage,
    opts: &RangeOptions,
) -> Result<DisparityRange, RangeError> {
    let (w, h) = (left.width(), left.height());
    if w < 32 || h < 32 {
        return Err(RangeError::TooSmall {
            width: w,
            height: h,
        });
    }
    let search = opts.search.unwrap_or((-((w / 4) as i32), (w / 2) as i32));
    let budget = if w * h >= opts.halve_from_pixels {
        opts.max_pixels.min(w * h / 4)
    } else {
        opts.max_pixels
    };
    let (features, matches) =
        sparse_matches(left, right, search, opts.rows_px, opts.features, budget);
    range_of(&matches, features, w, opts)
}

/// The range covering `matches`' disparities, for pictures `width` px wide.
fn range_of(
    matches: &[CornerMatch],
    features: usize,
    width: usize,
    opts: &RangeOptions,
) -> Result<DisparityRange, RangeError> {
    // The rows of a pair agree up to a common offset (a consumer camera's frames may
    // sit a few px apart); a match off that offset by more than a corner's scatter is
    // most likely false.
    let mut dy: Vec<f64> = matches.iter().map(|m| m.yr - m.yl).collect();
    dy.sort_by(f64::total_cmp);
    let common = dy.get(dy.len() / 2).copied().unwrap_or(0.0);
    let mut d: Vec<f64> = matches
        .iter()
        .filter(|m| (m.yr - m.yl - common).abs() <= ROW_SCATTER_PX)
        .map(|m| m.xl - m.xr)
        .filter(|v| v.is_finite())
        .collect();
    if d.len() < MIN_RANGE_MATCHES {
        return Err(RangeError::TooFewMatches {
            matches: d.len(),
            features,
            needed: MIN_RANGE_MATCHES,
        });
    }
    d.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let pos = p.clamp(0.0, 1.0) * (d.len() - 1) as f64;
        let (i, t) = (pos.floor() as usize, pos - pos.floor());
        d[i] * (1.0 - t) + d[(i + 1).min(d.len() - 1)] * t
    };
    let (lo, hi) = (q(opts.tail), q(1.0 - opts.tail));
    let margin = opts.margin_px.max(opts.margin_share * (hi - lo));
    let limit = width as f64 - 1.0;
    // A scene in front of a parallel rig starts at 0: a low end above it would only
    // leave the left border's columns without any disparity to search.
    let mut min = if lo >= 0.0 {
        0.0
    } else {
        (lo - margin).floor().max(-limit)
    };
    let mut max = (hi + margin).ceil().min(limit);
    if max - min < 15.0 {
        max = (min + 15.0).min(limit);
        min = (max - 15.0).max(-limit);
    }
    Ok(DisparityRange {
        min_px: min as i32,
        max_px: max as i32,
        source: RangeSource::Auto,
        features,
        matches: d.len(),
        quantiles_px: Some((lo, hi)),
    })
}

impl PreparedPair {
    /// The disparity range of the pictures matching happens in (rectified, aligned),
    /// estimated as [`estimate_disparity_range`] does.
    pub fn disparity_range(&self, opts: &RangeOptions) -> Result<DisparityRange, RangeError> {
        let (l, r) = self.matching_pictures();
        estimate_disparity_range(l, r, opts)
    }

    /// The range the user gave, else the estimate, else `fallback` (with the reason
    /// the estimate failed): what every front end searches when the user gave no range.
    pub fn resolve_disparity_range(
        &self,
        given: Option<(i32, i32)>,
        fallback: (i32, i32),
    ) -> (DisparityRange, Option<RangeError>) {
        if let Some((lo, hi)) = given {
            return (DisparityRange::given(lo, hi), None);
        }
        match self.disparity_range(&RangeOptions::default()) {
            Ok(r) => (r, None),
            Err(e) => (DisparityRange::fallback(fallback.0, fallback.1), Some(e)),
        }
    }
}

/// The range a user gave with one or both ends (the missing end 0, or
/// [`default_max_disp`] of the picture's `width`); `None` when neither end was given
/// and the range is to be estimated.
pub fn given_range(min: Option<i32>, max: Option<i32>, width: usize) -> Option<(i32, i32)> {
    match (min, max) {
        (None, None) => None,
        (min, max) => Some((
            min.unwrap_or(0),
            max.unwrap_or_else(|| default_max_disp(width)),
        )),
    }
}

/// The largest disparity searched by default for pictures `width` px wide: 256 px,
/// capped at half the width (the same default as `stereodist measure`). Every front
/// end falls back to it.
pub fn default_max_disp(width: usize) -> i32 {
    256.min(width as i32 / 2)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(d: f64, k: usize) -> CornerMatch {
        CornerMatch {
            xl: 300.0 + k as f64,
            yl: 50.0,
            xr: 300.0 + k as f64 - d,
            yr: 50.0,
        }
    }

    #[test]
    fn range_is_quantiles_with_a_margin_and_stays_positive() {
        let m: Vec<CornerMatch> = (0..200).map(|k| at(10.0 + (k % 50) as f64, k)).collect();
        let r = range_of(&m, 400, 640, &RangeOptions::default()).unwrap();
        let (lo, hi) = r.quantiles_px.unwrap();
        assert!(lo >= 10.0 && hi <= 59.0, "{lo} {hi}");
        // A fifth of the span above the high quantile; 0 below, no corner being negative.
        assert_eq!((r.min_px, r.max_px), (0, 69), "{r:?}");
    }

    #[test]
    fn range_goes_negative_only_where_matches_do() {
        let m: Vec<CornerMatch> = (0..100).map(|k| at(-110.0 + k as f64, k)).collect();
        let r = range_of(&m, 200, 640, &RangeOptions::default()).unwrap();
        assert!(r.min_px < -110 && r.min_px > -140, "{r:?}");
        assert!(r.max_px > -11 && r.max_px < 20, "{r:?}");
    }

    #[test]
    fn range_ignores_a_few_wild_matches() {
        let mut m: Vec<CornerMatch> = (0..300).map(|k| at(20.0 + (k % 10) as f64, k)).collect();
        m.push(at(250.0, 1));
        m.push(at(-150.0, 2));
        let r = range_of(&m, 400, 640, &RangeOptions::default()).unwrap();
        assert_eq!((r.min_px, r.max_px), (0, 35), "{r:?}");
    }

    #[test]
    fn range_refuses_too_few_and_tiny_pictures() {
        let m: Vec<CornerMatch> = (0..5).map(|k| at(5.0, k)).collect();
        assert!(matches!(
            range_of(&m, 10, 640, &RangeOptions::default()),
            Err(RangeError::TooFewMatches { matches: 5, .. })
        ));
        let tiny = GrayImage::from_fn(20, 10, |x, y| (x * y) as f32);
        assert!(matches!(
            estimate_disparity_range(&tiny, &tiny, &RangeOptions::default()),
            Err(RangeError::TooSmall { .. })
        ));
        let flat = GrayImage::from_fn(200, 100, |_, _| 90.0);
        let e = estimate_disparity_range(&flat, &flat, &RangeOptions::default()).unwrap_err();
        assert!(e.to_string().contains("--min-disp"), "{e}");
    }
}
