//! `figures.png`: the paper's Figs. 12–17 for the rendered experiment, the calculated
//! distance against the baseline for each board distance, both methods with their ±,
//! the true distance, and the paper's own readings where it gives them in numbers.
//!
//! Drawn into a buffer with `plotters` and a DejaVu Sans subset compiled in, so the
//! figure looks the same on every machine and needs no system fonts.

use anyhow::{anyhow, Result};
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use std::sync::Once;

/// Width of `figures.png`, px.
pub const FIGURES_WIDTH: u32 = 1800;
/// Height of `figures.png`, px.
pub const FIGURES_HEIGHT: u32 = 1180;
/// Panels per row and rows of panels.
pub const PANEL_GRID: (usize, usize) = (3, 2);
/// The band above the panels (title) and below them (legend), px.
const TITLE_H: u32 = 70;
const LEGEND_H: u32 = 110;

/// DejaVu Sans, cut to the Latin letters, digits, `±`, `°`, `σ`, `–` and `×` with
/// fonttools (licence beside it): 20 KB instead of 760.
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans-subset.ttf");
const FAMILY: &str = "sans-serif";

/// One reading to draw: the distance and its ±, or why there is none.
#[derive(Debug, Clone, PartialEq)]
pub struct Reading {
    /// The baseline, metres.
    pub baseline_m: f64,
    /// `(distance, ±)`, metres, for an `ok` reading; `None` for any other status.
    pub value: Option<(f64, f64)>,
}

/// One method on one kind of board, across the baselines.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// The legend's words, e.g. `"cross board, ours"`.
    pub name: String,
    /// The board kind's colour.
    pub colour: RGBColor,
    /// Ours (filled circles) or the paper's method (open squares).
    pub ours: bool,
    /// Where this series sits beside the others at one baseline, metres of baseline.
    pub offset_m: f64,
    /// One reading per baseline.
    pub readings: Vec<Reading>,
}

/// One figure: one board distance.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// The paper's figure number (12 for 10 m … 17 for 60 m).
    pub figure: u32,
    /// The boards' true distance, metres.
    pub true_m: f64,
    /// The series drawn.
    pub series: Vec<Series>,
    /// The paper's own readings at this distance: `(baseline, low, high)`, metres.
    pub paper_2008: Vec<(f64, f64, f64)>,
}

/// How far a panel's vertical axis reaches either side of the true distance, as a
/// fraction of it; readings beyond are drawn as a triangle at the edge.
const Y_SPAN: f64 = 0.25;

fn font() -> Result<()> {
    static ONCE: Once = Once::new();
    let mut failed = false;
    ONCE.call_once(|| failed = register_font(FAMILY, FontStyle::Normal, FONT).is_err());
    if failed {
        return Err(anyhow!("figures: the embedded font does not load"));
    }
    Ok(())
}

/// The figure as PNG bytes, `FIGURES_WIDTH × FIGURES_HEIGHT`, panels left to right,
/// top to bottom.
pub fn figures_png(title: &str, panels: &[Panel], baselines_m: &[f64]) -> Result<Vec<u8>> {
    font()?;
    let (w, h) = (FIGURES_WIDTH, FIGURES_HEIGHT);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    draw(&mut buf, title, panels, baselines_m).map_err(|e| anyhow!("drawing the figures: {e}"))?;
    let img = image::RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| anyhow!("figures: the buffer is not {w}×{h}"))?;
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)?;
    Ok(png)
}

type DrawResult = std::result::Result<(), Box<dyn std::error::Error>>;

fn draw(buf: &mut [u8], title: &str, panels: &[Panel], baselines_m: &[f64]) -> DrawResult {
    let root = BitMapBackend::with_buffer(buf, (FIGURES_WIDTH, FIGURES_HEIGHT)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, rest) = root.split_vertically(TITLE_H);
    let (grid, legend) = rest.split_vertically(FIGURES_HEIGHT - TITLE_H - LEGEND_H);
    top.draw_text(
        title,
        &TextStyle::from((FAMILY, 28).into_font()).color(&BLACK),
        (24, 20),
    )?;
    let (b_lo, b_hi) = baselines_m
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &b| {
            (lo.min(b), hi.max(b))
        });
    let (b_lo, b_hi) = if b_lo.is_finite() {
        (b_lo - 0.08, b_hi + 0.08)
    } else {
        (0.1, 0.8)
    };
    let areas = grid.split_evenly((PANEL_GRID.1, PANEL_GRID.0));
    for (area, p) in areas.iter().zip(panels) {
        panel(area, p, (b_lo, b_hi), baselines_m)?;
    }
    draw_legend(&legend, panels.first())?;
    root.present()?;
    Ok(())
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    p: &Panel,
    (b_lo, b_hi): (f64, f64),
    baselines_m: &[f64],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (y_lo, y_hi) = (p.true_m * (1.0 - Y_SPAN), p.true_m * (1.0 + Y_SPAN));
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("Fig. {}: boards at {} m", p.figure, p.true_m),
            (FAMILY, 22),
        )
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(b_lo..b_hi, y_lo..y_hi)?;
    chart
        .configure_mesh()
        .x_desc("baseline B, m")
        .y_desc("calculated distance, m")
        .x_labels(baselines_m.len().max(2) + 2)
        .y_labels(6)
        .x_label_formatter(&|v| format!("{v:.1}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    // The true distance.
    chart.draw_series(DashedLineSeries::new(
        [(b_lo, p.true_m), (b_hi, p.true_m)],
        8,
        5,
        BLACK.stroke_width(2),
    ))?;
    // The paper's readings of its real boards: grey bands from the lowest to the
    // highest over its four locations.
    let grey = RGBColor(150, 150, 150);
    for &(b, lo, hi) in &p.paper_2008 {
        chart.draw_series(std::iter::once(Rectangle::new(
            [(b - 0.012, lo.max(y_lo)), (b + 0.012, hi.min(y_hi))],
            grey.mix(0.45).filled(),
        )))?;
    }
    for s in &p.series {
        for r in &s.readings {
            draw_reading(&mut chart, p, s, r, (y_lo, y_hi))?;
        }
    }
    Ok(())
}

/// The chart of one panel: baseline against distance, metres.
type PanelChart<'a, DB> = ChartContext<
    'a,
    DB,
    plotters::coord::cartesian::Cartesian2d<
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
    >,
>;

/// One reading of a series: its error bar and mark inside the axis `y_lo..y_hi`, a
/// triangle at the edge pointing the way when off it, a cross on the bottom axis when
/// there is no reliable distance.
fn draw_reading<DB: DrawingBackend>(
    chart: &mut PanelChart<'_, DB>,
    p: &Panel,
    s: &Series,
    r: &Reading,
    (y_lo, y_hi): (f64, f64),
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let style = ShapeStyle::from(&s.colour).stroke_width(2);
    let x = r.baseline_m + s.offset_m;
    match r.value {
        Some((d, pm)) if d >= y_lo && d <= y_hi => {
            chart.draw_series(std::iter::once(ErrorBar::new_vertical(
                x,
                (d - pm).max(y_lo),
                d,
                (d + pm).min(y_hi),
                style,
                8,
            )))?;
            if s.ours {
                chart.draw_series(std::iter::once(Circle::new((x, d), 5, s.colour.filled())))?;
            } else {
                chart.draw_series(std::iter::once(Rectangle::new(
                    [
                        (x - 0.006, d - 0.006 * p.true_m),
                        (x + 0.006, d + 0.006 * p.true_m),
                    ],
                    WHITE.filled(),
                )))?;
                chart.draw_series(std::iter::once(Rectangle::new(
                    [
                        (x - 0.006, d - 0.006 * p.true_m),
                        (x + 0.006, d + 0.006 * p.true_m),
                    ],
                    style,
                )))?;
            }
        }
        Some((d, _)) => {
            // Off the axis: a triangle at the edge, pointing the way.
            let up = d > y_hi;
            let y = if up { y_hi } else { y_lo };
            let tip = if up { -9 } else { 9 };
            chart.draw_series(std::iter::once(
                EmptyElement::at((x, y))
                    + Polygon::new(vec![(0, tip), (-6, 0), (6, 0)], s.colour.filled()),
            ))?;
        }
        None => {
            // No reliable distance: a cross on the bottom axis, no number.
            chart.draw_series(std::iter::once(Cross::new(
                (x, y_lo + 0.03 * (y_hi - y_lo)),
                6,
                s.colour.stroke_width(2),
            )))?;
        }
    }
    Ok(())
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    first: Option<&Panel>,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let text = TextStyle::from((FAMILY, 17).into_font()).color(&BLACK);
    let Some(p) = first else { return Ok(()) };
    let per_row = 3usize;
    for (i, s) in p.series.iter().enumerate() {
        let (col, row) = ((i % per_row) as i32, (i / per_row) as i32);
        let (x, y) = (40 + col * 430, 10 + row * 26);
        if s.ours {
            area.draw(&Circle::new((x + 10, y + 9), 5, s.colour.filled()))?;
        } else {
            area.draw(&Rectangle::new(
                [(x + 5, y + 4), (x + 15, y + 14)],
                ShapeStyle::from(&s.colour).stroke_width(2),
            ))?;
        }
        area.draw_text(&s.name, &text, (x + 26, y))?;
    }
    let y = 10 + p.series.len().div_ceil(per_row) as i32 * 26 + 6;
    area.draw(&Rectangle::new(
        [(1330, 14), (1348, 30)],
        RGBColor(150, 150, 150).mix(0.45).filled(),
    ))?;
    area.draw_text("the paper's readings (its tables)", &text, (1356, 12))?;
    area.draw(&PathElement::new(
        vec![(1330, 48), (1348, 48)],
        BLACK.stroke_width(2),
    ))?;
    area.draw_text("true distance", &text, (1356, 38))?;
    area.draw_text(
        "bars: ± one pixel of disparity (paper's method, eq. 8), ± σ (ours); × on the axis: no reliable distance (status not ok); triangles: off the axis",
        &text,
        (40, y),
    )?;
    Ok(())
}
