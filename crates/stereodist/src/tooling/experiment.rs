//! The paper's experiment, scored: every marker of the demo scene measured with the
//! paper's method and with the default one, and the worst error of each.

use crate::camera::Rig;
use crate::error::Result;
use crate::image::GrayImage;
use crate::measure::{measure_boxes, measure_point, MeasureOptions, Measurement, Method};
use crate::pixel::LeftPx;
use crate::tooling::Marker;
use crate::tooling::RenderedPair;
use serde::Serialize;

/// What the paper reports for its real boards at one distance and baseline: the range
/// of its readings over its four locations, read from its tables (approximate).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PaperReading {
    /// The board's true distance, metres.
    pub true_distance_m: f64,
    /// The baseline, metres.
    pub baseline_m: f64,
    /// The lowest reading, metres.
    pub low_m: f64,
    /// The highest reading, metres.
    pub high_m: f64,
}

/// The paper's readings that `../shared/paper.md` gives (10, 30 and 60 m at the
/// narrowest and widest baselines); the paper's tables hold no others in numbers.
pub const PAPER_READINGS: [PaperReading; 6] = [
    PaperReading {
        true_distance_m: 10.0,
        baseline_m: 0.2,
        low_m: 10.1,
        high_m: 10.8,
    },
    PaperReading {
        true_distance_m: 30.0,
        baseline_m: 0.2,
        low_m: 29.6,
        high_m: 33.2,
    },
    PaperReading {
        true_distance_m: 60.0,
        baseline_m: 0.2,
        low_m: 53.6,
        high_m: 70.7,
    },
    PaperReading {
        true_distance_m: 10.0,
        baseline_m: 0.7,
        low_m: 9.8,
        high_m: 10.2,
    },
    PaperReading {
        true_distance_m: 30.0,
        baseline_m: 0.7,
        low_m: 30.3,
        high_m: 31.5,
    },
    PaperReading {
        true_distance_m: 60.0,
        baseline_m: 0.7,
        low_m: 60.6,
        high_m: 61.8,
    },
];

pub use crate::prepare::disparity_range::default_max_disp;

/// The options the experiment measures with: `method`'s defaults (for the paper's
/// method, its [`crate::measure::PAPER_WINDOW`] patch) and [`default_max_disp`].
pub fn experiment_options(method: Method, width: usize) -> MeasureOptions {
    let mut o = MeasureOptions {
        method,
        ..MeasureOptions::default()
    };
    o.matching.max_disp = default_max_disp(width);
    o
}

/// One marker at one baseline, read by both methods.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MarkerReading {
    /// The baseline of the pair, metres.
    pub baseline_m: f64,
    /// The marker's label, e.g. `"20 m"`.
    pub label: String,
    /// True depth of the marker, metres.
    pub true_distance_m: f64,
    /// The paper's method ([`Method::Paper`]).
    pub paper: Measurement,
    /// The default method ([`Method::Auto`]).
    pub default: Measurement,
    /// The default method on a box round the whole board (the paper's selection of an
    /// object), when asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub default_box: Option<Measurement>,
}

impl MarkerReading {
    /// The reading of `method`.
    pub fn of(&self, method: Method) -> &Measurement {
        match method {
            Method::Paper => &self.paper,
            Method::Window | Method::Auto => &self.default,
        }
    }

    /// Signed error of `method`'s distance, percent of the true distance; `None` when
    /// the method gave no distance.
    pub fn error_pct(&self, method: Method) -> Option<f64> {
        let d = self.of(method).distance_m?;
        Some(self.pct(d))
    }

    /// Signed error of the box reading, percent; `None` without a box or a distance.
    pub fn box_error_pct(&self) -> Option<f64> {
        let d = self.default_box.as_ref()?.distance_m?;
        Some(self.pct(d))
    }

    fn pct(&self, d: f64) -> f64 {
        (d - self.true_distance_m) / self.true_distance_m * 100.0
    }
}

/// Measures every marker of `markers` (at its `left_px`) in `pair` with both methods.
pub fn measure_markers(pair: &RenderedPair, markers: &[Marker]) -> Result<Vec<MarkerReading>> {
    measure_markers_in(&pair.left, &pair.right, &pair.rig, markers, false)
}

/// The box round `m` in the left picture `[x0, y0, x1, y1]`: the board's outline and
/// 3 px of what is beside it, as a user drags it.
pub fn marker_box(m: &Marker, focal_px: f64) -> [f64; 4] {
    let half_w = focal_px * m.width_m / 2.0 / m.distance_m + 3.0;
    let half_h = focal_px * m.height_m / 2.0 / m.distance_m + 3.0;
    [
        (m.left_px.0 - half_w).round(),
        (m.left_px.1 - half_h).round(),
        (m.left_px.0 + half_w).round(),
        (m.left_px.1 + half_h).round(),
    ]
}

/// Measures every marker of `markers` (at its `left_px`) in a pair with both methods,
/// and with `boxes` also the default method on [`marker_box`] round each.
pub fn measure_markers_in(
    left: &GrayImage,
    right: &GrayImage,
    rig: &Rig,
    markers: &[Marker],
    boxes: bool,
) -> Result<Vec<MarkerReading>> {
    let width = left.width();
    let (paper_opts, default_opts) = (
        experiment_options(Method::Paper, width),
        experiment_options(Method::Auto, width),
    );
    let mut in_boxes = if boxes {
        let bs: Vec<[f64; 4]> = markers
            .iter()
            .map(|m| marker_box(m, rig.focal_px()))
            .collect();
        measure_boxes(left, right, rig, &bs, &default_opts)?
            .into_iter()
            .map(Some)
            .collect()
    } else {
        vec![None; markers.len()]
    };
    markers
        .iter()
        .zip(&mut in_boxes)
        .map(|(m, in_box)| {
            let p = LeftPx::new(m.left_px.0, m.left_px.1);
            let mut paper = measure_point(left, right, rig, p, &paper_opts)?;
            let mut default = measure_point(left, right, rig, p, &default_opts)?;
            paper.label = Some(m.label.clone());
            default.label = Some(m.label.clone());
            let mut default_box = in_box.take();
            if let Some(b) = &mut default_box {
                b.label = Some(m.label.clone());
            }
            Ok(MarkerReading {
                baseline_m: rig.baseline_m,
                label: m.label.clone(),
                true_distance_m: m.distance_m,
                paper,
                default,
                default_box,
            })
        })
        .collect()
}

/// The worst reading of one method over a set of readings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorstError {
    /// Readings considered.
    pub count: usize,
    /// Largest |error|, percent, over the readings that have a distance; `None` when none has.
    pub max_abs_error_pct: Option<f64>,
    /// Where the largest error is: baseline (m) and marker label.
    pub worst_baseline_m: Option<f64>,
    /// The label of the marker with the worst error.
    pub worst_label: Option<String>,
    /// Readings with no distance at all (border, infinite, …).
    pub missing: usize,
}

impl WorstError {
    /// True when every reading has a distance within `limit_pct` percent.
    pub fn within(&self, limit_pct: f64) -> bool {
        self.count > 0
            && self.missing == 0
            && self.max_abs_error_pct.is_some_and(|e| e <= limit_pct)
    }
}

/// The worst |error| of `method` over `readings`, or over those at baseline `baseline_m`
/// only (compared to within a micrometre).
pub fn worst_error(
    readings: &[MarkerReading],
    method: Method,
    baseline_m: Option<f64>,
) -> WorstError {
    let mut w = WorstError {
        count: 0,
        max_abs_error_pct: None,
        worst_baseline_m: None,
        worst_label: None,
        missing: 0,
    };
    for r in readings
        .iter()
        .filter(|r| baseline_m.is_none_or(|b| (r.baseline_m - b).abs() < 1e-6))
    {
        w.count += 1;
        match r.error_pct(method) {
            None => w.missing += 1,
            Some(e) if w.max_abs_error_pct.is_none_or(|m| e.abs() > m) => {
                w.max_abs_error_pct = Some(e.abs());
                w.worst_baseline_m = Some(r.baseline_m);
                w.worst_label = Some(r.label.clone());
            }
            Some(_) => {}
        }
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tooling::{paper_scene, render_demo, DEMO_DISTANCES_M, DEMO_WIDTH};

    #[test]
    fn default_range_is_capped_by_the_width() {
        assert_eq!(default_max_disp(1600), 256);
        assert_eq!(default_max_disp(300), 150);
        let o = experiment_options(Method::Paper, DEMO_WIDTH);
        assert_eq!(
            (o.method, o.matching.max_disp, o.matching.window),
            (Method::Paper, 256, None)
        );
    }

    /// The experiment at B = 0.2 m: every marker read by both methods, the default
    /// within 1 % of the truth everywhere (the project's target), the paper's method
    /// within its one-pixel error plus a pixel's worth of slack.
    #[test]
    fn the_default_method_is_within_one_percent_at_the_narrowest_baseline() {
        let pair = render_demo(0.2).unwrap();
        let markers = paper_scene().markers;
        let readings = measure_markers(&pair, &markers).unwrap();
        assert_eq!(readings.len(), DEMO_DISTANCES_M.len());
        for r in &readings {
            assert_eq!(r.paper.method, "paper");
            assert_eq!(r.default.label.as_deref(), Some(r.label.as_str()));
            let e = r.error_pct(Method::Window).unwrap();
            assert!(e.abs() < 1.0, "default at {}: {e:+.2} %", r.label);
            let paper = r.paper.distance_m.unwrap();
            let slack = 2.0 * r.paper.uncertainty_m.unwrap();
            assert!(
                (paper - r.true_distance_m).abs() <= slack,
                "paper at {}: {paper} m",
                r.label
            );
        }
        let w = worst_error(&readings, Method::Window, Some(0.2));
        assert!(w.within(1.0), "{w:?}");
        assert_eq!((w.count, w.missing), (6, 0));
        assert_eq!(worst_error(&readings, Method::Window, Some(0.3)).count, 0);
        assert!(!worst_error(&readings, Method::Window, Some(0.3)).within(1.0));
        let p = worst_error(&readings, Method::Paper, None);
        assert!(p.max_abs_error_pct.unwrap() >= w.max_abs_error_pct.unwrap());
    }
}
