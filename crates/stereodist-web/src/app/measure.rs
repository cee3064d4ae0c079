//! Measuring points, boxes and rulers in a kept pair, and changing its camera.

use super::*;
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PointIn {
    #[serde(default)]
    x: Option<f64>,
    #[serde(default)]
    y: Option<f64>,
    /// A box `[x0, y0, x1, y1]` (inclusive corners) instead of a point.
    #[serde(default, rename = "box")]
    bbox: Option<[f64; 4]>,
    #[serde(default)]
    label: Option<String>,
}

/// Camera constants that replace the pair's; `source` (as in the pair's camera
/// object) is accepted and ignored, so the page may send the object back edited.
#[derive(Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CameraOverride {
    pub(crate) baseline_m: Option<f64>,
    pub(crate) hfov_deg: Option<f64>,
    pub(crate) focal_px: Option<f64>,
    pub(crate) cx_left_px: Option<f64>,
    pub(crate) cx_right_px: Option<f64>,
    pub(crate) cy_px: Option<f64>,
    #[allow(dead_code)]
    #[serde(skip_serializing)]
    pub(crate) source: Option<serde_json::Value>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct MeasureRequest {
    points: Vec<PointIn>,
    #[serde(default)]
    camera: Option<CameraOverride>,
    #[serde(default)]
    between: bool,
    #[serde(default)]
    curve: bool,
    #[serde(default)]
    method: Option<String>,
    /// The disparities searched, px (as `measure --min-disp/--max-disp`); the pair's
    /// range where not given.
    #[serde(default)]
    min_disp_px: Option<i32>,
    #[serde(default)]
    max_disp_px: Option<i32>,
}

#[derive(Debug, Serialize)]
struct CurveJson {
    min_disp_px: i32,
    cost: Vec<f32>,
}

/// The focal length the request asks for, px, and the field that gave it: `focal_px`
/// or `hfov_deg` (both only when they agree).
fn requested_focal(
    c: &CameraOverride,
    w: usize,
    h: usize,
) -> Result<Option<(f64, &'static str)>, ApiError> {
    let focal = match (c.focal_px, c.hfov_deg) {
        (Some(f), Some(a)) => {
            let from_angle = FocalSpec::Hfov(Angle::from_deg(a))
                .focal_px(w, h)
                .map_err(|e| ApiError::request("camera.hfov_deg", e))?;
            if (from_angle - f).abs() > 1e-6 * f.abs().max(1.0) {
                return Err(ApiError::unprocessable(format!(
                    "camera: focal_px {f} and hfov_deg {a} disagree ({a}° is {from_angle:.3} px across {w} px): give one of them"
                ))
                .with_field("focal_px"));
            }
            Some((f, "focal_px"))
        }
        (Some(f), None) => Some((f, "focal_px")),
        (None, Some(a)) => Some((
            FocalSpec::Hfov(Angle::from_deg(a))
                .focal_px(w, h)
                .map_err(|e| ApiError::request("camera.hfov_deg", e))?,
            "hfov_deg",
        )),
        (None, None) => None,
    };
    Ok(focal)
}

/// The pair's rig with the request's constants on top.
pub(crate) fn override_rig(rig: &Rig, c: &CameraOverride) -> Result<Rig, ApiError> {
    let (w, h) = (rig.width, rig.height);
    let mut changed = Vec::new();
    let mut left = rig.left;
    let mut right = rig.right;
    let focal = requested_focal(c, w, h)?;
    if let Some((f, name)) = focal {
        if !(f.is_finite() && f > 0.0) {
            return Err(ApiError::unprocessable(format!(
                "camera.focal_px: must be > 0 px, found {f}"
            ))
            .with_field(name));
        }
        if (f - rig.focal_px()).abs() > 1e-9 * f {
            changed.push(format!(
                "{name} {}",
                if name == "hfov_deg" {
                    c.hfov_deg.unwrap_or(f)
                } else {
                    f
                }
            ));
        }
        let scaled = rig.with_focal_px(f);
        (left, right) = (scaled.left, scaled.right);
    }
    for (name, v, target, limit) in [
        ("cx_left_px", c.cx_left_px, 0usize, w),
        ("cx_right_px", c.cx_right_px, 1, w),
        ("cy_px", c.cy_px, 2, h),
    ] {
        let Some(v) = v else { continue };
        if !(v.is_finite() && v >= 0.0 && v <= limit as f64) {
            return Err(ApiError::unprocessable(format!(
                "camera.{name}: the principal point must lie inside the picture (0 to {limit} px), found {v}"
            ))
            .with_field(name));
        }
        let old = match target {
            0 => left.cx,
            1 => right.cx,
            _ => left.cy,
        };
        if v != old {
            changed.push(format!("{name} {v}"));
        }
        match target {
            0 => left.cx = v,
            1 => right.cx = v,
            _ => {
                left.cy = v;
                right.cy = v;
            }
        }
    }
    let baseline = match c.baseline_m {
        Some(b) => {
            if !(b.is_finite() && b > 0.0) {
                return Err(ApiError::unprocessable(format!(
                    "camera.baseline_m: must be > 0 m, found {b}"
                ))
                .with_field("baseline_m"));
            }
            if b != rig.baseline_m {
                changed.push(format!("baseline_m {b}"));
            }
            b
        }
        None => rig.baseline_m,
    };
    let source = if changed.is_empty() {
        rig.source.clone()
    } else {
        CameraSource(format!(
            "{}; changed on the page: {}",
            rig.source,
            changed.join(", ")
        ))
    };
    Rig::new(w, h, left, right, Length::from_m(baseline), source)
        .map_err(|e| ApiError::request("camera", e))
}

fn point_name(i: usize, p: &PointIn) -> String {
    match &p.label {
        Some(l) => format!("points[{i}] ('{l}')"),
        None => format!("points[{i}]"),
    }
}

/// Refuses a request with no points, too many, or `between` without exactly two.
fn check_point_count(req: &MeasureRequest) -> Result<(), ApiError> {
    if req.points.is_empty() {
        return Err(ApiError::unprocessable("points: give at least one point").with_field("points"));
    }
    if req.points.len() > MAX_POINTS {
        return Err(ApiError::unprocessable(format!(
            "points: at most {MAX_POINTS} points per request, found {}",
            req.points.len()
        ))
        .with_field("points"));
    }
    if req.between && req.points.len() != 2 {
        return Err(ApiError::unprocessable(format!(
            "between needs exactly two points, found {}",
            req.points.len()
        )));
    }
    Ok(())
}

/// A point or a box, with its place in the request.
type Indexed<T> = Vec<(usize, T)>;

/// The request's points and boxes apart, each checked against the `w`×`h` picture.
fn points_and_boxes(
    points: &[PointIn],
    w: usize,
    h: usize,
) -> Result<(Indexed<LeftPx>, Indexed<[f64; 4]>), ApiError> {
    // Each item is a point or a box; the answers come back in the request's order.
    let mut pixels: Vec<(usize, LeftPx)> = Vec::new();
    let mut boxes: Vec<(usize, [f64; 4])> = Vec::new();
    for (i, p) in points.iter().enumerate() {
        match (p.x, p.y, p.bbox) {
            (Some(x), Some(y), None) => {
                let px = LeftPx::new(x, y);
                px.check_inside(w, h).map_err(|e| {
                    ApiError::request(&point_name(i, p), e).with_field(format!("points[{i}]"))
                })?;
                pixels.push((i, px));
            }
            (None, None, Some(b)) => {
                let inside = b.iter().all(|v| v.is_finite())
                    && b[0] <= b[2]
                    && b[1] <= b[3]
                    && b[0] >= -0.5
                    && b[1] >= -0.5
                    && b[2] <= w as f64 - 0.5
                    && b[3] <= h as f64 - 0.5;
                if !inside {
                    return Err(ApiError::unprocessable(format!(
                        "{}: box {b:?} must be [x0, y0, x1, y1] with x0 ≤ x1, y0 ≤ y1, inside the {w}x{h} px picture",
                        point_name(i, p)
                    )));
                }
                boxes.push((i, b));
            }
            _ => {
                return Err(ApiError::unprocessable(format!(
                    "{}: give either x and y, or box",
                    point_name(i, p)
                )))
            }
        }
    }
    Ok((pixels, boxes))
}

/// The pair's options with the request's method and disparity range on top.
fn request_options(
    base: &MeasureOptions,
    req: &MeasureRequest,
    w: usize,
) -> Result<MeasureOptions, ApiError> {
    let mut opts = base.clone();
    if let Some(m) = &req.method {
        opts.method = m
            .parse::<Method>()
            .map_err(|e| ApiError::request("method", e).with_field("method"))?;
    }
    if let Some(d) = req.min_disp_px {
        opts.matching.min_disp = d;
    }
    if let Some(d) = req.max_disp_px {
        opts.matching.max_disp = d;
    }
    let (lo, hi) = (opts.matching.min_disp, opts.matching.max_disp);
    if lo >= hi || hi >= w as i32 || lo <= -(w as i32) {
        let field = if hi >= w as i32 {
            "max_disp_px"
        } else {
            "min_disp_px"
        };
        return Err(ApiError::unprocessable(format!(
            "min_disp_px {lo}, max_disp_px {hi}: need min < max, both within ±{} px (the picture width)",
            w - 1
        ))
        .with_field(field));
    }
    Ok(opts)
}

/// Measures the points and the boxes, answering in the request's order.
fn measure_items(
    pair: &PreparedPair,
    rig: &Rig,
    pixels: &[(usize, LeftPx)],
    boxes: &[(usize, [f64; 4])],
    opts: &MeasureOptions,
) -> Result<Vec<Measurement>, ApiError> {
    let n = pixels.len() + boxes.len();
    let mut out: Vec<Option<Measurement>> = vec![None; n];
    if !pixels.is_empty() {
        let pts: Vec<LeftPx> = pixels.iter().map(|p| p.1).collect();
        let got = pair
            .measure_with_rig(rig, &pts, opts)
            .map_err(|e| ApiError::request("", e))?;
        for ((i, _), m) in pixels.iter().zip(got) {
            out[*i] = Some(m);
        }
    }
    if !boxes.is_empty() {
        let bs: Vec<[f64; 4]> = boxes.iter().map(|b| b.1).collect();
        let got = pair
            .measure_boxes_with_rig(rig, &bs, opts)
            .map_err(|e| ApiError::request("box", e))?;
        for ((i, _), m) in boxes.iter().zip(got) {
            out[*i] = Some(m);
        }
    }
    Ok(out.into_iter().flatten().collect())
}

pub(super) async fn measure(
    State(s): State<AppState>,
    Path(id): Path<String>,
    body: Result<Json<MeasureRequest>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let entry = s.get(&id)?;
    let Json(req) = body?;
    check_point_count(&req)?;
    let (w, h) = (entry.pair.left().width(), entry.pair.left().height());
    let (pixels, boxes) = points_and_boxes(&req.points, w, h)?;
    let rig = match &req.camera {
        Some(c) => override_rig(entry.pair.rig(), c)?,
        None => entry.pair.rig().clone(),
    };
    let opts = request_options(&entry.opts, &req, w)?;
    let labels: Vec<Option<String>> = req.points.into_iter().map(|p| p.label).collect();
    let e2 = entry.clone();
    let rig2 = rig.clone();
    let mut results: Vec<Measurement> = s
        .run_blocking("measuring", move || {
            measure_items(&e2.pair, &rig2, &pixels, &boxes, &opts)
        })
        .await?;
    for (m, l) in results.iter_mut().zip(labels) {
        m.label = l;
    }
    let between = if req.between {
        stereodist::between(&results[0], &results[1], &rig)
    } else {
        None
    };
    let curves = req.curve.then(|| {
        results
            .iter()
            .map(|m| CurveJson {
                min_disp_px: m.curve_min_disp,
                cost: m.curve.clone(),
            })
            .collect::<Vec<_>>()
    });
    let status_text: Vec<&str> = results.iter().map(|m| m.status.explain()).collect();
    Ok(Json(serde_json::json!({
        "measurements": results,
        "between": between,
        "status_text": status_text,
        "curves": curves,
        "camera": CameraJson::of(&rig),
    })))
}
