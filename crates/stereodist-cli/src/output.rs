//! Printing measurements as a table for people, or JSON / CSV for programs.

use anyhow::Result;
use std::io::Write;
use stereodist::{Between, Measurement, Rig};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    Table,
    Json,
    Csv,
}

/// What the table shows where there is no number.
const NONE: &str = "–";

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| NONE.to_string(), |v| format!("{v:.digits$}"))
}

/// The measurements, with `extra` fields in every measurement's JSON object (the
/// search range, a solved baseline): what holds for all of them, kept beside each so
/// that a point's object says on its own where its metres came from.
pub fn print_measurements_with(
    format: Format,
    rig: &Rig,
    ms: &[Measurement],
    between: Option<Between>,
    extra: &serde_json::Map<String, serde_json::Value>,
) -> Result<()> {
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    match format {
        Format::Json => write_json(&mut out, ms, between, extra),
        Format::Csv => write_csv(&mut out, ms, between),
        Format::Table => write_table(&mut out, rig, ms, between),
    }
}

/// The measurements as one JSON array (with `between` last), `extra` in each object.
fn write_json(
    out: &mut impl Write,
    ms: &[Measurement],
    between: Option<Between>,
    extra: &serde_json::Map<String, serde_json::Value>,
) -> Result<()> {
    let mut values: Vec<serde_json::Value> = ms
        .iter()
        .map(|m| {
            let mut v = serde_json::to_value(m)?;
            if let Some(o) = v.as_object_mut() {
                o.extend(extra.clone());
            }
            Ok::<_, serde_json::Error>(v)
        })
        .collect::<Result<_, _>>()?;
    if let Some(b) = between {
        values.push(serde_json::to_value(b)?);
    }
    writeln!(out, "{}", serde_json::to_string_pretty(&values)?)?;
    Ok(())
}

/// The measurements as CSV, one row each, `between` in a comment line after them.
fn write_csv(out: &mut impl Write, ms: &[Measurement], between: Option<Between>) -> Result<()> {
    writeln!(
        out,
        "x,y,label,status,x_right,y_right,vertical_offset_px,disparity_px,disparity_sigma_px,distance_m,uncertainty_m,range_m,X_m,Y_m,Z_m,confidence,window,method,camera_source,note,candidate_disparity_px,box"
    )?;
    for m in ms {
        let p = m.point_m;
        let fields = [
            m.x.to_string(),
            m.y.to_string(),
            csv_text(m.label.as_deref().unwrap_or("")),
            m.status.name().to_string(),
            csv_num(m.x_right),
            csv_num(m.y_right),
            m.vertical_offset_px.to_string(),
            csv_num(m.disparity_px),
            csv_num(m.disparity_sigma_px),
            csv_num(m.distance_m),
            csv_num(m.uncertainty_m),
            csv_num(m.range_m),
            csv_num(p.map(|p| p[0])),
            csv_num(p.map(|p| p[1])),
            csv_num(p.map(|p| p[2])),
            format!("{:.3}", m.confidence),
            m.window.to_string(),
            m.method.to_string(),
            csv_text(&m.camera_source),
            csv_text(&m.note),
            csv_num(m.candidate_disparity_px),
            m.bbox
                .map(|b| format!("{} {} {} {}", b[0], b[1], b[2], b[3]))
                .unwrap_or_default(),
        ];
        writeln!(out, "{}", fields.join(","))?;
    }
    if let Some(b) = between {
        writeln!(
            out,
            "# between_m,{},between_sigma_m,{}",
            b.between_m, b.between_sigma_m
        )?;
    }
    Ok(())
}

/// The table for people: the camera, one row per measurement with its notes below it,
/// and the length between the two points.
fn write_table(
    out: &mut impl Write,
    rig: &Rig,
    ms: &[Measurement],
    between: Option<Between>,
) -> Result<()> {
    writeln!(
        out,
        "camera: focal {:.1} px (horizontal field of view {:.2}°), baseline {:.4} m, principal points x {:.1} / {:.1} px, y {:.1} px — from {}",
        rig.focal_px(),
        rig.hfov().deg(),
        rig.baseline_m,
        rig.left.cx,
        rig.right.cx,
        rig.left.cy,
        rig.source
    )?;
    writeln!(out, "distance = depth along the optical axis; range = straight line from the left camera; ± one standard deviation")?;
    writeln!(
        out,
        "{:<10} {:>8} {:>8}  {:<13} {:>16}  {:>20}  {:>9} {:>5} {:>6}",
        "label",
        "x_px",
        "y_px",
        "status",
        "disparity_px",
        "distance_m",
        "range_m",
        "conf",
        "window"
    )?;
    for m in ms {
        write_table_row(out, m)?;
    }
    if let Some(b) = between {
        writeln!(
            out,
            "between the two points: {:.3} ± {:.3} m",
            b.between_m, b.between_sigma_m
        )?;
    }
    Ok(())
}

/// One measurement's row of the table and the lines below it: the vertical offset, the
/// box, why a status is not ok, and the note.
fn write_table_row(out: &mut impl Write, m: &Measurement) -> Result<()> {
    let disp = match (m.status, m.disparity_px, m.disparity_sigma_px) {
        (stereodist::Status::Ok, Some(d), Some(s)) => format!("{d:.3} ± {s:.3}"),
        _ => NONE.into(),
    };
    let dist = match (m.distance_m, m.uncertainty_m) {
        (Some(d), Some(s)) => format!("{d:.3} ± {s:.3}"),
        _ => NONE.into(),
    };
    writeln!(
        out,
        "{:<10} {:>8.1} {:>8.1}  {:<13} {:>16}  {:>20}  {:>9} {:>5.2} {:>6}",
        m.label.as_deref().unwrap_or(NONE),
        m.x,
        m.y,
        m.status.name(),
        disp,
        dist,
        opt(m.range_m, 3),
        m.confidence,
        m.window
    )?;
    if m.vertical_offset_px != 0.0 {
        let dy = m.vertical_offset_px;
        let way = if dy > 0.0 { "lower" } else { "higher" };
        writeln!(
            out,
            "{:<10} vertical offset found: {dy:+} px (right picture {} px {way})",
            "",
            dy.abs()
        )?;
    }
    if let Some(b) = m.bbox {
        writeln!(
            out,
            "{:<10} box {},{} to {},{} px",
            "", b[0], b[1], b[2], b[3]
        )?;
    }
    if m.status != stereodist::Status::Ok {
        writeln!(out, "{:<10} {}", "", explain(m.status))?;
        if let Some(d) = m.candidate_disparity_px {
            writeln!(
                out,
                "{:<10} no reliable distance (candidate disparity {d:.3} px, not trusted)",
                ""
            )?;
        }
    }
    // The status's own explanation is printed above; the rest of the note here.
    let note = m
        .note
        .strip_prefix(m.status.explain())
        .unwrap_or(&m.note)
        .trim_start_matches("; ");
    if !note.is_empty()
        && (m.status != stereodist::Status::Ok
            || m.method.used_dense()
            || matches!(m.method, stereodist::Matched::Surface(_)))
    {
        writeln!(out, "{:<10} ({}: {})", "", m.method, note)?;
    }
    Ok(())
}

/// A status's sentence for people, in the command's words: where the library says to
/// widen the disparity range, the flags that do it.
fn explain(status: stereodist::Status) -> &'static str {
    match status {
        stereodist::Status::OutOfRange => {
            "out of range: the best match is at the edge of the search — widen --min-disp/--max-disp"
        }
        other => other.explain(),
    }
}

fn csv_num(v: Option<f64>) -> String {
    v.map_or_else(String::new, |v| v.to_string())
}

fn csv_text(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}
