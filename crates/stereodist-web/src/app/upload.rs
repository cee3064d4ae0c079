//! Uploads: a pair of pictures or one stereo photograph with its camera fields, read
//! within the server's byte and pixel budgets.

use super::*;
use crate::guard::DRAIN_LIMIT;

/// Reads the whole body, keeping at most `limit` bytes: an upload over the limit is
/// read to its end (up to [`DRAIN_LIMIT`]) so that the client gets the 413 answer
/// instead of a connection reset while it is still sending.
async fn read_limited(body: Body, limit: usize) -> Result<Vec<u8>, ApiError> {
    let mut body = body;
    let mut buf = Vec::new();
    let mut total: u64 = 0;
    while let Some(frame) = body.frame().await {
        let frame =
            frame.map_err(|e| ApiError::bad_request(format!("the upload broke off: {e}")))?;
        let Ok(data) = frame.into_data() else {
            continue;
        };
        total += data.len() as u64;
        if total > limit as u64 {
            buf = Vec::new();
            if total > DRAIN_LIMIT {
                break;
            }
            continue;
        }
        buf.extend_from_slice(&data);
    }
    if total > limit as u64 {
        return Err(ApiError::too_large(limit));
    }
    Ok(buf)
}

const FORM_FIELDS: &str =
    "left, right, photo, layout, baseline, baseline_m, hfov, hfov_deg, focal_px, cx_left_px, cx_right_px, cy_px, convergence, convergence_deg, align";

fn form_number(name: &str, text: &str) -> Result<f64, ApiError> {
    match text.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(ApiError::unprocessable(format!(
            "field {name}: expected a number, found '{}'",
            text.trim()
        ))
        .with_field(name)),
    }
}

pub(super) async fn upload(State(s): State<AppState>, req: Request) -> Result<Response, ApiError> {
    let limit = s.inner.config.upload_limit;
    // Before the body is read: each upload under way holds up to `limit` bytes and
    // then its decoded pictures.
    let _slot = s.inner.uploads.try_acquire().map_err(|_| {
        ApiError::busy(format!(
            "{} uploads are under way, the most this server takes at once; try again when one is done",
            s.inner.config.uploads_at_once.max(1)
        ))
    })?;
    let (parts, body) = req.into_parts();
    let bytes = read_limited(body, limit).await?;
    let req = Request::from_parts(parts, Body::from(bytes));
    let mut multipart = Multipart::from_request(req, &()).await?;
    let mut form = UploadForm::default();
    while let Some(field) = multipart.next_field().await? {
        let name = field.name().unwrap_or("").to_string();
        match name.as_str() {
            "left" | "right" | "photo" => form.file(&name, field).await?,
            _ => {
                let text = field.text().await?;
                if !text.trim().is_empty() {
                    form.text(&name, &text)?;
                }
            }
        }
    }
    let (input, spec, align) = form.finish()?;
    let (pixels, field, sizes) = crate::budget::upload_pixels(&input);
    s.check_upload_pixels(pixels, field, &sizes)?;
    let id = s.inner.next_id.fetch_add(1, Ordering::Relaxed).to_string();
    let state = s.clone();
    let entry = s
        .run_blocking("opening the pair", move || {
            let mut pair = crate::units::open_upload(input, &spec)?;
            if align {
                pair.align(&AlignOptions::default())
                    .map_err(|e| ApiError::request("field align", e).with_field("align"))?;
            } else {
                // Rows a fraction of a pixel apart, as `measure` corrects them; an
                // estimate that fails leaves the pair as it is.
                let _ = pair.align_rows(&AlignOptions::default());
            }
            build_entry(id, pair, None, &state.inner.config)
        })
        .await?;
    let entry = s.insert(entry);
    Ok((StatusCode::CREATED, Json(pair_json(&entry, &s.inner.token))).into_response())
}

/// What an upload's form says, field by field.
#[derive(Default)]
struct UploadForm {
    /// `left`, `right`, `photo`: the file's name (never a path) and bytes.
    files: HashMap<&'static str, (String, Vec<u8>)>,
    layout: Option<SbsLayout>,
    spec: RigSpec,
    hfov: Option<f64>,
    focal_px: Option<f64>,
    align: bool,
}

impl UploadForm {
    /// Keeps a file field (`left`, `right` or `photo`); a file input left empty is
    /// skipped, one given twice refused.
    async fn file(
        &mut self,
        name: &str,
        field: axum::extract::multipart::Field<'_>,
    ) -> Result<(), ApiError> {
        let file_name = field
            .file_name()
            .filter(|n| !n.is_empty())
            .map(|n| {
                // Only the name, never a path the browser may add.
                n.rsplit(['/', '\\']).next().unwrap_or(n).to_string()
            })
            .unwrap_or_else(|| name.to_string());
        let data = field.bytes().await?;
        if data.is_empty() {
            return Ok(()); // a file input left empty
        }
        let key = match name {
            "left" => "left",
            "right" => "right",
            _ => "photo",
        };
        if self.files.insert(key, (file_name, data.to_vec())).is_some() {
            return Err(
                ApiError::unprocessable(format!("field {name} is given twice")).with_field(name),
            );
        }
        Ok(())
    }

    /// Reads a text field that is not empty.
    fn text(&mut self, name: &str, text: &str) -> Result<(), ApiError> {
        let spec = &mut self.spec;
        match name {
            "layout" => {
                self.layout = Some(
                    text.parse::<SbsLayout>()
                        .map_err(|e| ApiError::request("field layout", e).with_field("layout"))?,
                );
            }
            "baseline_m" => spec.baseline = Some(Length::from_m(form_number(name, text)?)),
            "baseline" => spec.baseline = Some(crate::units::length(name, text)?),
            "hfov" => self.hfov = Some(crate::units::angle(name, text)?.deg()),
            "convergence" => spec.convergence = Some(crate::units::angle(name, text)?),
            "hfov_deg" => self.hfov = Some(form_number(name, text)?),
            "focal_px" => self.focal_px = Some(form_number(name, text)?),
            "cx_left_px" => spec.cx_left = Some(form_number(name, text)?),
            "cx_right_px" => spec.cx_right = Some(form_number(name, text)?),
            "cy_px" => spec.cy = Some(form_number(name, text)?),
            "convergence_deg" => spec.convergence = Some(Angle::from_deg(form_number(name, text)?)),
            "align" => {
                self.align = match text.trim() {
                    "true" | "1" | "on" => true,
                    "false" | "0" | "off" => false,
                    t => {
                        return Err(ApiError::unprocessable(format!(
                            "field align: expected true or false, found '{t}'"
                        ))
                        .with_field("align"))
                    }
                }
            }
            _ => {
                return Err(ApiError::unprocessable(format!(
                    "unknown field '{name}': expected {FORM_FIELDS}"
                ))
                .with_field(name))
            }
        }
        Ok(())
    }

    /// The pair, its camera fields and whether to align it, once the whole form is read.
    fn finish(mut self) -> Result<(StereoInput, RigSpec, bool), ApiError> {
        match (self.hfov, self.focal_px) {
            (Some(_), Some(_)) => {
                return Err(
                    ApiError::unprocessable("give hfov_deg or focal_px, not both")
                        .with_field("focal_px"),
                )
            }
            (Some(a), None) => {
                self.spec.focal = Some(FocalSpec::Hfov(Angle::from_deg(a)));
                self.spec.focal_flag = Some("hfov_deg".into());
            }
            (None, Some(f)) => {
                self.spec.focal = Some(FocalSpec::Pixels(f));
                self.spec.focal_flag = Some("focal_px".into());
            }
            (None, None) => {}
        }
        let input = self.input()?;
        Ok((input, self.spec, self.align))
    }

    /// Two pictures or one stereo photo (with its layout), and nothing else.
    fn input(&mut self) -> Result<StereoInput, ApiError> {
        let files = &mut self.files;
        match (
            files.remove("left"),
            files.remove("right"),
            files.remove("photo"),
        ) {
            (Some(l), Some(r), None) => {
                if self.layout.is_some() {
                    return Err(ApiError::unprocessable(
                        "layout is for one stereo photo (field photo), not for two pictures",
                    )
                    .with_field("layout"));
                }
                Ok(StereoInput::Bytes {
                    left: l.1,
                    right: r.1,
                    left_name: l.0,
                    right_name: r.0,
                })
            }
            (None, None, Some(p)) => Ok(StereoInput::PhotoBytes {
                bytes: p.1,
                name: p.0,
                layout: self.layout,
            }),
            (None, None, None) => Err(ApiError::unprocessable(
                "no pictures: give the files left and right, or one stereo photo as photo",
            )),
            (Some(_), None, None) | (None, Some(_), None) => Err(ApiError::unprocessable(
                "give both left and right pictures, or one stereo photo as photo",
            )),
            _ => Err(ApiError::unprocessable(
                "give either left and right, or photo, not both",
            )),
        }
    }
}
