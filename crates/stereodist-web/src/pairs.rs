//! The server's pairs (the demo scene; the rest through [`stereodist::prepare`]), and
//! the request's names for the library's inputs ([`Form`]), so that messages about
//! uploads and measure requests name the fields rather than the flags.

use stereodist::output::decode_rgb;
use stereodist::prepare::prepare_loaded;
use stereodist::tooling::{demo_focal_px, DEMO_HFOV_DEG};
use stereodist::{
    Angle, FocalSpec, Input, InputNames, Length, LoadedPair, PreparedPair, Result, RigSpec,
};

/// The request's words for the library's inputs: the upload form's and the measure
/// request's field names, so a message says `baseline_m` where the command line says
/// `--baseline`.
pub struct Form;

impl InputNames for Form {
    fn name(&self, input: &Input) -> String {
        field(input)
    }

    fn how(&self, input: &Input) -> String {
        match input {
            Input::Baseline => "the field baseline_m (metres between the cameras)".into(),
            Input::Focal => "the field hfov_deg (degrees across the width) or focal_px".into(),
            Input::Layout => "the field layout (parallel, cross or over-under)".into(),
            Input::KnownScale => "a known distance or length (the page's \"set scale\")".into(),
            // Uploads take no calibration file: no way to offer.
            Input::Calib | Input::Unit => String::new(),
            other => format!("the field {}", field(other)),
        }
    }
}

/// The request field an input is given in (`baseline_m`, `points[3]`), the `field` of
/// an error answer.
pub fn field(input: &Input) -> String {
    match input {
        Input::Baseline => "baseline_m",
        Input::Focal | Input::Hfov => "hfov_deg",
        Input::FocalPx | Input::FocalMm | Input::SensorWidth | Input::Focal35mm => "focal_px",
        Input::CxLeft => "cx_left_px",
        Input::CxRight => "cx_right_px",
        Input::Cy => "cy_px",
        Input::Convergence => "convergence_deg",
        Input::Calib => "calib",
        Input::Layout => "layout",
        Input::MinDisp => "min_disp_px",
        Input::MaxDisp => "max_disp_px",
        Input::Point(i) => return format!("points[{i}]"),
        Input::KnownScale => "scale",
        _ => "request",
    }
    .to_string()
}

/// The demo scene's pair at `baseline_m`, as `measure --baseline B --hfov 50deg` sees it.
pub fn demo(baseline_m: f64) -> Result<PreparedPair> {
    let rendered = stereodist::render_demo(baseline_m)?;
    let spec = RigSpec {
        baseline: Some(Length::from_m(baseline_m)),
        focal: Some(FocalSpec::Hfov(Angle::from_deg(DEMO_HFOV_DEG))),
        focal_flag: Some(format!("--hfov {DEMO_HFOV_DEG}deg (the demo scene)")),
        ..RigSpec::default()
    };
    let pair = LoadedPair {
        left: rendered.left,
        right: rendered.right,
        left_bytes: Vec::new(),
        right_bytes: Vec::new(),
    };
    let p = prepare_loaded(
        format!("demo scene (B = {baseline_m} m)"),
        pair,
        &spec,
        vec![format!(
            "rendered: marker boards at 10–60 m, focal {:.1} px",
            demo_focal_px()
        )],
    )?;
    Ok(p)
}

/// An 8-bit picture for the page: RGB when the file is in colour, else grey.
pub enum ShownPicture {
    Rgb {
        width: usize,
        height: usize,
        data: Vec<u8>,
    },
    Grey {
        width: usize,
        height: usize,
        data: Vec<u8>,
    },
}

/// The two views to show: in colour when both files decode to colour at the size of
/// the grey views, else the grey views the matching sees (before any rectification).
pub fn shown(pair: &PreparedPair) -> (ShownPicture, ShownPicture) {
    let (l, r) = (pair.left(), pair.right());
    let (w, h) = (l.width(), l.height());
    let colour = |bytes: &[u8]| -> Option<ShownPicture> {
        if bytes.is_empty() {
            return None;
        }
        match decode_rgb(bytes, std::path::Path::new("picture")) {
            Ok(Some(p)) if p.width == w && p.height == h => Some(ShownPicture::Rgb {
                width: w,
                height: h,
                data: p.data,
            }),
            _ => None,
        }
    };
    let grey = |g: &stereodist::GrayImage| ShownPicture::Grey {
        width: g.width(),
        height: g.height(),
        data: g.to_luma8().into_raw(),
    };
    match (
        colour(pair.left_file_bytes()),
        colour(pair.right_file_bytes()),
    ) {
        (Some(a), Some(b)) => (a, b),
        _ => (grey(l), grey(r)),
    }
}
