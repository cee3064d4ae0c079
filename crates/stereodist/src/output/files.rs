//! Files for a dense result: the disparity map and the depth it gives, in the formats
//! other tools read, plus pictures for people and a point cloud.
//!
//! | file | content | invalid |
//! |---|---|---|
//! | `disparity.pfm` | disparity, px, `f32` (Middlebury's convention) | `inf` |
//! | `depth.pfm` | depth along the optical axis, metres, `f32` | `inf` |
//! | `depth.png` | depth, millimetres, 16-bit grey (RealSense/ROS `16UC1`) | `0`, also beyond 65.535 m |
//! | `disparity.png`, `depth_color.png` | turbo colour map with a colour bar, 8-bit RGB | black |
//! | `confidence.png` | confidence × 255, 8-bit grey | `0` |
//! | `*.ply` | binary little-endian PLY, `x y z` float metres, `red green blue` uchar | left out |
//!
//! Every file goes through [`write_atomic`](crate::io::write_atomic) (a temporary name,
//! then a rename), so a reader never sees a half-written file; and
//! [`write_depth_outputs`] encodes everything before the first file is written, so a
//! failure part-way (a full disk) leaves only complete files from this run behind.
//!
//! The readers ([`read_depth_png`], [`read_ply`]; PFM is [`crate::io::read_pfm`]) read
//! back exactly these formats, checking the sizes a header announces against the bytes
//! present before allocating, so they can be used on files from elsewhere too.

use crate::camera::Rig;
use crate::dense::DisparityMap;
use crate::error::{Error, Result};
use crate::image::{check_size, GrayImage, MAX_PIXELS};
use crate::io::write_atomic;
use crate::rectify::original_left_point;
use crate::rectify::Rectification;
use std::io::Cursor;
use std::path::{Path, PathBuf};

/// File names [`write_depth_outputs`] writes into its folder.
pub const DISPARITY_PFM: &str = "disparity.pfm";
/// File name of the depth map (metres, PFM).
pub const DEPTH_PFM: &str = "depth.pfm";
/// File name of the 16-bit millimetre depth PNG.
pub const DEPTH_PNG: &str = "depth.png";
/// File name of the disparity colour map.
pub const DISPARITY_PNG: &str = "disparity.png";
/// File name of the depth colour map.
pub const DEPTH_COLOR_PNG: &str = "depth_color.png";
/// File name of the confidence picture.
pub const CONFIDENCE_PNG: &str = "confidence.png";

/// Largest depth a 16-bit millimetre PNG can hold, metres.
pub const DEPTH_PNG_MAX_M: f64 = 65.535;

/// Bytes of one PLY vertex: three `f32` and three `u8`.
const PLY_VERTEX_BYTES: usize = 15;
/// Longest PLY header read; ours is about 300 bytes.
const MAX_PLY_HEADER: usize = 4096;

// ---------------------------------------------------------------------------
// Depth from disparity
// ---------------------------------------------------------------------------

/// Depth of one disparity in metres (f64), `None` when invalid or at/after infinity.
fn depth_of(rig: &Rig, d: f32) -> Option<f64> {
    if d.is_finite() {
        rig.depth_m(d as f64).filter(|z| z.is_finite())
    } else {
        None
    }
}

/// Depth along the optical axis, metres, per pixel: `Z = f·B/(d + doffs)`; `INFINITY`
/// where the disparity is invalid or `d + doffs ≤ 0` (at or beyond infinity), the same
/// marker as the disparity map's so the two PFMs read alike.
pub fn depth_m(map: &DisparityMap, rig: &Rig) -> Vec<f32> {
    map.data
        .iter()
        .map(|&d| depth_of(rig, d).map_or(f32::INFINITY, |z| z as f32))
        .collect()
}

/// Depth in whole millimetres per pixel, as 16-bit depth images store it; 0 where the
/// depth is unknown or does not fit (beyond [`DEPTH_PNG_MAX_M`], or nearer than
/// 0.5 mm). Computed from the disparity in `f64`, so rounding does not depend on the
/// `f32` of [`depth_m`].
pub fn depth_mm(map: &DisparityMap, rig: &Rig) -> Vec<u16> {
    map.data
        .iter()
        .map(|&d| depth_of(rig, d).map_or(0, mm_of))
        .collect()
}

fn mm_of(z_m: f64) -> u16 {
    let mm = (z_m * 1000.0).round();
    if (1.0..=65535.0).contains(&mm) {
        mm as u16
    } else {
        0
    }
}

/// Summary figures of a dense result, for a report.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthStats {
    /// Map width, px.
    pub width: usize,
    /// Map height, px.
    pub height: usize,
    /// Pixels with a finite disparity.
    pub valid: usize,
    /// Smallest and largest valid disparity, px.
    pub disparity_px: Option<(f32, f32)>,
    /// Pixels with a finite depth (`d + doffs > 0`); these are the point cloud's points.
    pub with_depth: usize,
    /// Nearest and farthest depth, metres.
    pub depth_m: Option<(f64, f64)>,
    /// Pixels with a non-zero value in `depth.png` (within 65.535 m).
    pub in_depth_png: usize,
}

impl DepthStats {
    /// Share of pixels with a valid disparity, 0 to 1.
    pub fn valid_share(&self) -> f64 {
        self.valid as f64 / (self.width * self.height).max(1) as f64
    }
}

/// Counts and ranges of `map` and the depth it gives on `rig`.
pub fn depth_stats(map: &DisparityMap, rig: &Rig) -> DepthStats {
    let mut s = DepthStats {
        width: map.width,
        height: map.height,
        valid: 0,
        disparity_px: None,
        with_depth: 0,
        depth_m: None,
        in_depth_png: 0,
    };
    for &d in &map.data {
        if !d.is_finite() {
            continue;
        }
        s.valid += 1;
        s.disparity_px = Some(s.disparity_px.map_or((d, d), |(a, b)| (a.min(d), b.max(d))));
        if let Some(z) = depth_of(rig, d) {
            s.with_depth += 1;
            s.depth_m = Some(s.depth_m.map_or((z, z), |(a, b)| (a.min(z), b.max(z))));
            if mm_of(z) != 0 {
                s.in_depth_png += 1;
            }
        }
    }
    s
}

// ---------------------------------------------------------------------------
// Writers
// ---------------------------------------------------------------------------

/// A map whose buffers do not match its size would make every writer index out of
/// bounds; it can only come from hand-built maps, but must not panic.
fn check_map(map: &DisparityMap, what: &Path) -> Result<()> {
    check_size(
        &what.display().to_string(),
        map.width as u64,
        map.height as u64,
    )?;
    let n = map.width * map.height;
    if map.data.len() != n || map.confidence.len() != n {
        return Err(Error::invalid(
            what.display().to_string(),
            format!(
                "disparity map of {}x{} needs {n} disparities and confidences, found {} and {}",
                map.width,
                map.height,
                map.data.len(),
                map.confidence.len()
            ),
        ));
    }
    Ok(())
}

/// `disparity.pfm`: disparities in px, `inf` where invalid, little-endian.
pub fn write_disparity_pfm(path: &Path, map: &DisparityMap) -> Result<()> {
    check_map(map, path)?;
    crate::io::write_pfm(path, map.width, map.height, &map.data)
}

/// `depth.pfm`: depth in metres, `inf` where invalid.
pub fn write_depth_pfm(path: &Path, map: &DisparityMap, rig: &Rig) -> Result<()> {
    check_map(map, path)?;
    crate::io::write_pfm(path, map.width, map.height, &depth_m(map, rig))
}

/// `depth.png`: 16-bit grey, depth in millimetres, 0 = invalid (see [`depth_mm`]).
pub fn write_depth_png(path: &Path, map: &DisparityMap, rig: &Rig) -> Result<()> {
    write_atomic(path, &encode_depth_png(map, rig, path)?)
}

/// `confidence.png`: 8-bit grey, confidence × 255 (0 for invalid and filled pixels).
pub fn write_confidence_png(path: &Path, map: &DisparityMap) -> Result<()> {
    write_atomic(path, &encode_confidence_png(map, path)?)
}

/// `disparity.png`: the turbo colour map from the smallest (blue) to the largest
/// (red) valid disparity, invalid pixels black, with a colour bar in px below.
pub fn write_disparity_png(path: &Path, map: &DisparityMap) -> Result<()> {
    write_atomic(path, &encode_disparity_png(map, path)?)
}

/// `depth_color.png`: depth in the turbo colour map, near red and far blue, invalid
/// pixels black, with a colour bar in metres below. Colour follows inverse depth
/// (i.e. disparity), not depth: stereo resolves near things finely and far ones
/// coarsely, and a linear depth scale spent on a 800 m horizon would paint the whole
/// near scene one colour. The bar's ticks are in metres, spaced accordingly.
pub fn write_depth_color_png(path: &Path, map: &DisparityMap, rig: &Rig) -> Result<()> {
    write_atomic(path, &encode_depth_color_png(map, rig, path)?)
}

/// Where a point cloud's colours come from: the left picture, grey or in colour.
#[derive(Debug, Clone, Copy)]
pub enum PointColors<'a> {
    /// Grey from the left picture (the same value in all three channels).
    Grey(&'a GrayImage),
    /// The left picture's colours.
    Rgb(&'a RgbPicture),
}

/// An 8-bit RGB picture, row-major, 3 bytes a pixel.
#[derive(Clone, PartialEq)]
pub struct RgbPicture {
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    /// RGB bytes, row-major, 3 per pixel.
    pub data: Vec<u8>,
}

impl RgbPicture {
    /// One channel (0 red, 1 green, 2 blue) as a grey picture.
    fn channel(&self, c: usize) -> GrayImage {
        GrayImage::from_fn(self.width, self.height, |x, y| {
            self.data[3 * (y * self.width + x) + c] as f32
        })
    }

    /// Resamples the picture through a rectification map, each channel as
    /// [`crate::rectify::remap`] does the grey picture (bilinear, black outside).
    pub fn remap(&self, map: &crate::rectify::RectifyMap) -> RgbPicture {
        let planes: Vec<GrayImage> = (0..3)
            .map(|c| crate::rectify::remap(&self.channel(c), map))
            .collect();
        let mut data = Vec::with_capacity(3 * map.width * map.height);
        for i in 0..map.width * map.height {
            for p in &planes {
                data.push(p.as_slice()[i].round().clamp(0.0, 255.0) as u8);
            }
        }
        RgbPicture {
            width: map.width,
            height: map.height,
            data,
        }
    }

    /// Writes the picture as an 8-bit RGB PNG, through a temporary file.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        write_atomic(path, &self.to_png(path)?)
    }

    /// The picture as 8-bit RGB PNG bytes (`path` names it in errors), for writing in
    /// a set of files.
    pub fn to_png(&self, path: &Path) -> Result<Vec<u8>> {
        let img =
            ::image::RgbImage::from_raw(self.width as u32, self.height as u32, self.data.clone())
                .ok_or_else(|| {
                Error::invalid(path.display().to_string(), "picture size and data disagree")
            })?;
        encode_png(::image::DynamicImage::ImageRgb8(img), path)
    }
}

impl std::fmt::Debug for RgbPicture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RgbPicture({}x{})", self.width, self.height)
    }
}

/// Decodes a picture's colours for the point cloud, or `None` when the picture is grey
/// (its [`GrayImage`] then serves). Matching works on grey, so colour is decoded only
/// for this; the size is checked against [`crate::image::MAX_PIXELS`] before decoding.
pub fn decode_rgb(bytes: &[u8], what: &Path) -> Result<Option<RgbPicture>> {
    use ::image::ImageDecoder;
    let decode_err = |e: ::image::ImageError| Error::Decode {
        path: what.to_path_buf(),
        message: e.to_string(),
    };
    let (decoder, _, _) = crate::io::open_decoder(bytes, what)?;
    if !decoder.color_type().has_color() {
        return Ok(None);
    }
    let mut picture = ::image::DynamicImage::from_decoder(decoder).map_err(decode_err)?;
    // Upright, as the grey picture the depth was measured in.
    if let Some(o) =
        crate::io::orientation_from_exif(bytes).and_then(::image::metadata::Orientation::from_exif)
    {
        picture.apply_orientation(o);
    }
    let rgb = picture.into_rgb8();
    Ok(Some(RgbPicture {
        width: rgb.width() as usize,
        height: rgb.height() as usize,
        data: rgb.into_raw(),
    }))
}

/// A coloured point cloud as binary little-endian PLY: one vertex per pixel with a
/// finite depth, `x y z` in metres in the left camera's frame (X right, Y down, Z
/// forward), `red green blue` from `colors`. Returns the number of points.
///
/// Binary rather than ASCII: a megapixel cloud is 15 MB instead of about 40, and
/// MeshLab, CloudCompare and Open3D read it alike.
pub fn write_ply(
    path: &Path,
    map: &DisparityMap,
    rig: &Rig,
    colors: PointColors<'_>,
) -> Result<usize> {
    let (bytes, n) = encode_ply(map, rig, None, colors, path)?;
    write_atomic(path, &bytes)?;
    Ok(n)
}

/// What [`write_depth_outputs`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct WrittenFiles {
    /// Every file, in the order written.
    pub files: Vec<PathBuf>,
    /// Points in the PLY, if one was asked for.
    pub ply_points: Option<usize>,
}

/// Writes [`DISPARITY_PFM`], [`DEPTH_PFM`], [`DEPTH_PNG`], [`DISPARITY_PNG`],
/// [`DEPTH_COLOR_PNG`] and [`CONFIDENCE_PNG`] into `dir` (created if missing), and a
/// point cloud at `ply.0` when asked.
///
/// Everything is encoded in memory first and written afterwards as one set
/// ([`crate::io::write_all_atomic`]): an error in encoding or in writing a temporary
/// (disk full) changes no file, and the new files replace the old ones together.
pub fn write_depth_outputs(
    dir: &Path,
    map: &DisparityMap,
    rig: &Rig,
    ply: Option<(&Path, PointColors<'_>)>,
) -> Result<WrittenFiles> {
    write_depth_outputs_with_lens(dir, map, rig, None, ply)
}

/// Refuses, before any matching, a run whose files could not be written: the folder
/// `dir` must be a folder (or not exist yet) and each of its outputs and `ply` a file
/// name that is not a folder ([`crate::io::check_target`]).
pub fn check_depth_targets(dir: &Path, ply: Option<&Path>) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(Error::invalid(
            dir.display().to_string(),
            "is not a folder; expected the output folder",
        ));
    }
    for name in [
        DISPARITY_PFM,
        DEPTH_PFM,
        DEPTH_PNG,
        DISPARITY_PNG,
        DEPTH_COLOR_PNG,
        CONFIDENCE_PNG,
    ] {
        crate::io::check_target(&dir.join(name))?;
    }
    if let Some(ply) = ply {
        crate::io::check_target(ply)?;
    }
    Ok(())
}

/// [`write_depth_outputs`] of a map in an original, distorting camera's pixels (see
/// [`crate::rectify::unrectify_disparity`]): with `lens`, the point cloud takes each pixel's
/// undistorted ray at its depth instead of the pinhole `rig`'s.
pub fn write_depth_outputs_with_lens(
    dir: &Path,
    map: &DisparityMap,
    rig: &Rig,
    lens: Option<&Rectification>,
    ply: Option<(&Path, PointColors<'_>)>,
) -> Result<WrittenFiles> {
    check_map(map, dir)?;
    let depth = depth_m(map, rig);
    let at = |name: &str| dir.join(name);
    let mut encoded: Vec<(PathBuf, Vec<u8>)> = vec![
        (at(DEPTH_PNG), encode_depth_png(map, rig, &at(DEPTH_PNG))?),
        (
            at(DISPARITY_PNG),
            encode_disparity_png(map, &at(DISPARITY_PNG))?,
        ),
        (
            at(DEPTH_COLOR_PNG),
            encode_depth_color_png(map, rig, &at(DEPTH_COLOR_PNG))?,
        ),
        (
            at(CONFIDENCE_PNG),
            encode_confidence_png(map, &at(CONFIDENCE_PNG))?,
        ),
    ];
    let mut ply_points = None;
    if let Some((path, colors)) = ply {
        let (bytes, n) = encode_ply(map, rig, lens, colors, path)?;
        encoded.push((path.to_path_buf(), bytes));
        ply_points = Some(n);
    }
    for (name, data) in [(DEPTH_PFM, &depth), (DISPARITY_PFM, &map.data)] {
        let bytes = crate::io::encode_pfm(&at(name), map.width, map.height, data)?;
        encoded.insert(0, (at(name), bytes));
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let set: Vec<(&Path, &[u8])> = encoded
        .iter()
        .map(|(p, b)| (p.as_path(), b.as_slice()))
        .collect();
    crate::io::write_all_atomic(&set)?;
    let files = encoded.into_iter().map(|(p, _)| p).collect();
    Ok(WrittenFiles { files, ply_points })
}

// ---------------------------------------------------------------------------
// Encoders
// ---------------------------------------------------------------------------

fn png_error(path: &Path, e: ::image::ImageError) -> Error {
    Error::invalid(
        path.display().to_string(),
        format!("cannot encode PNG: {e}"),
    )
}

fn encode_png(img: ::image::DynamicImage, path: &Path) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    img.write_to(&mut Cursor::new(&mut bytes), ::image::ImageFormat::Png)
        .map_err(|e| png_error(path, e))?;
    Ok(bytes)
}

fn encode_depth_png(map: &DisparityMap, rig: &Rig, path: &Path) -> Result<Vec<u8>> {
    check_map(map, path)?;
    let buf = ::image::ImageBuffer::<::image::Luma<u16>, Vec<u16>>::from_raw(
        map.width as u32,
        map.height as u32,
        depth_mm(map, rig),
    )
    .ok_or_else(|| Error::invalid(path.display().to_string(), "depth buffer size"))?;
    encode_png(::image::DynamicImage::ImageLuma16(buf), path)
}

fn encode_confidence_png(map: &DisparityMap, path: &Path) -> Result<Vec<u8>> {
    check_map(map, path)?;
    let bytes: Vec<u8> = map
        .confidence
        .iter()
        .map(|&c| {
            if c.is_finite() {
                (c * 255.0).round().clamp(0.0, 255.0) as u8
            } else {
                0
            }
        })
        .collect();
    let buf = ::image::GrayImage::from_raw(map.width as u32, map.height as u32, bytes)
        .ok_or_else(|| Error::invalid(path.display().to_string(), "confidence buffer size"))?;
    encode_png(::image::DynamicImage::ImageLuma8(buf), path)
}

fn encode_disparity_png(map: &DisparityMap, path: &Path) -> Result<Vec<u8>> {
    check_map(map, path)?;
    let range = depth_or_disparity_range(map.data.iter().map(|&d| d as f64));
    let (lo, hi) = range.unwrap_or((0.0, 1.0));
    let span = if hi > lo { hi - lo } else { 1.0 };
    let colour_of = |pos: f64| map_colour(pos);
    let pixels: Vec<Option<[u8; 3]>> = map
        .data
        .iter()
        .map(|&d| d.is_finite().then(|| colour_of((d as f64 - lo) / span)))
        .collect();
    let ticks = match range {
        Some(_) => linear_tick_sets(lo, lo + span),
        None => Vec::new(),
    };
    let bar = Bar {
        unit: "disparity px",
        colour: &colour_of,
        ticks: Ticks::Alternatives(
            ticks
                .into_iter()
                .map(|set| {
                    set.into_iter()
                        .map(|(v, label)| ((v - lo) / span, label))
                        .collect()
                })
                .collect(),
        ),
    };
    encode_png(picture_with_bar(map.width, map.height, &pixels, &bar), path)
}

fn encode_depth_color_png(map: &DisparityMap, rig: &Rig, path: &Path) -> Result<Vec<u8>> {
    check_map(map, path)?;
    let depth: Vec<Option<f64>> = map.data.iter().map(|&d| depth_of(rig, d)).collect();
    let range = depth_or_disparity_range(depth.iter().flatten().copied());
    let (zmin, zmax) = range.unwrap_or((1.0, 2.0));
    // Bar position 0 (nearest, left) to 1 (farthest, right), linear in 1/Z.
    let (inv_near, inv_far) = (1.0 / zmin, 1.0 / zmax);
    let inv_span = inv_near - inv_far;
    let pos_of = move |z: f64| {
        if inv_span > 0.0 {
            ((inv_near - 1.0 / z) / inv_span).clamp(0.0, 1.0)
        } else {
            0.5
        }
    };
    let colour_of = |pos: f64| map_colour(1.0 - pos);
    let pixels: Vec<Option<[u8; 3]>> = depth
        .iter()
        .map(|z| z.map(|z| colour_of(pos_of(z))))
        .collect();
    let at_pos = |set: Vec<(f64, String)>| set.into_iter().map(|(z, l)| (pos_of(z), l)).collect();
    let ticks = match range.map(|(a, b)| depth_ticks(a, b)) {
        Some(Ticks::Alternatives(sets)) => {
            Ticks::Alternatives(sets.into_iter().map(at_pos).collect())
        }
        Some(Ticks::Priority(set)) => Ticks::Priority(at_pos(set)),
        None => Ticks::Alternatives(Vec::new()),
    };
    let bar = Bar {
        unit: "depth m",
        colour: &colour_of,
        ticks,
    };
    encode_png(picture_with_bar(map.width, map.height, &pixels, &bar), path)
}

/// Smallest and largest finite value.
fn depth_or_disparity_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values.filter(|v| v.is_finite()).fold(None, |r, v| {
        Some(r.map_or((v, v), |(a, b): (f64, f64)| (a.min(v), b.max(v))))
    })
}

fn encode_ply(
    map: &DisparityMap,
    rig: &Rig,
    lens: Option<&Rectification>,
    colors: PointColors<'_>,
    path: &Path,
) -> Result<(Vec<u8>, usize)> {
    check_map(map, path)?;
    let (cw, ch) = match colors {
        PointColors::Grey(g) => (g.width(), g.height()),
        PointColors::Rgb(c) => (c.width, c.height),
    };
    if (cw, ch) != (map.width, map.height) {
        return Err(Error::invalid(
            path.display().to_string(),
            format!(
                "point colours: the picture is {cw}x{ch}, the disparity map {}x{}",
                map.width, map.height
            ),
        ));
    }
    if let PointColors::Rgb(c) = colors {
        if c.data.len() != cw * ch * 3 {
            return Err(Error::invalid(
                path.display().to_string(),
                format!(
                    "point colours: expected {} bytes for {cw}x{ch} RGB, found {}",
                    cw * ch * 3,
                    c.data.len()
                ),
            ));
        }
    }
    let mut body = Vec::new();
    for y in 0..map.height {
        for x in 0..map.width {
            let i = y * map.width + x;
            let (px, d) = ([x as f64, y as f64], map.data[i]);
            let point = match lens {
                // The depth as depth.pfm stores it (f32), as the cloud has always used.
                Some(rect) => {
                    depth_of(rig, d).and_then(|z| original_left_point(rect, px, z as f32 as f64))
                }
                None => depth_of(rig, d).and_then(|_| rig.triangulate(px[0], px[1], d as f64)),
            };
            let Some(p) = point else {
                continue;
            };
            for c in p {
                body.extend_from_slice(&(c as f32).to_le_bytes());
            }
            match colors {
                PointColors::Grey(g) => {
                    let v = g.as_slice()[i].round().clamp(0.0, 255.0) as u8;
                    body.extend_from_slice(&[v, v, v]);
                }
                PointColors::Rgb(c) => body.extend_from_slice(&c.data[i * 3..i * 3 + 3]),
            }
        }
    }
    let n = body.len() / PLY_VERTEX_BYTES;
    let header = format!(
        "ply\nformat binary_little_endian 1.0\n\
         comment stereodist point cloud: metres, left camera frame (X right, Y down, Z forward)\n\
         element vertex {n}\n\
         property float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\n\
         end_header\n"
    );
    let mut bytes = header.into_bytes();
    bytes.extend_from_slice(&body);
    Ok((bytes, n))
}

// ---------------------------------------------------------------------------
// Readers
// ---------------------------------------------------------------------------

/// Reads a 16-bit grey PNG (a depth image in millimetres) to `(width, height,
/// values)`. Other kinds of PNG are refused rather than converted: an 8-bit picture
/// read as millimetres would give depths that look plausible and are wrong.
pub fn read_depth_png(path: &Path) -> Result<(usize, usize, Vec<u16>)> {
    use ::image::ImageDecoder;
    // Deflate can make incompressible data slightly larger than raw, never 50 % larger.
    let limit = MAX_PIXELS * 3 + (1 << 20);
    let bytes = crate::io::read_limited(path, limit, "16-bit PNG")?;
    let decode_err = |e: ::image::ImageError| Error::Decode {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let decoder =
        ::image::codecs::png::PngDecoder::new(Cursor::new(&bytes[..])).map_err(decode_err)?;
    let (w, h) = decoder.dimensions();
    check_size(&path.display().to_string(), w as u64, h as u64)?;
    let kind = decoder.color_type();
    if kind != ::image::ColorType::L16 {
        return Err(Error::Decode {
            path: path.to_path_buf(),
            message: format!("expected a 16-bit grey PNG (depth in mm), found {kind:?}"),
        });
    }
    let img = ::image::DynamicImage::from_decoder(decoder).map_err(decode_err)?;
    let buf = img.into_luma16();
    Ok((w as usize, h as usize, buf.into_raw()))
}

/// A point cloud as read back by [`read_ply`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCloud {
    /// `[x, y, z]`, metres.
    pub points: Vec<[f32; 3]>,
    /// `[red, green, blue]`, one per point.
    pub colors: Vec<[u8; 3]>,
}

/// Reads a PLY written by [`write_ply`]; see [`decode_ply`].
pub fn read_ply(path: &Path) -> Result<PointCloud> {
    let limit = MAX_PIXELS * PLY_VERTEX_BYTES as u64 + MAX_PLY_HEADER as u64;
    let bytes = crate::io::read_limited(path, limit, "point cloud")?;
    decode_ply(&bytes, path)
}

/// Decodes the PLY layout [`write_ply`] writes (binary little-endian, one `vertex`
/// element of `float x y z, uchar red green blue`), and nothing else: a general PLY
/// reader is not this crate's business, and a file it half-understood would give
/// wrong points. The vertex count is checked against the bytes present before
/// anything is allocated.
pub fn decode_ply(bytes: &[u8], what: &Path) -> Result<PointCloud> {
    let bad = |message: String| Error::Decode {
        path: what.to_path_buf(),
        message,
    };
    let window = &bytes[..bytes.len().min(MAX_PLY_HEADER)];
    let end_marker = b"end_header\n";
    let end = window
        .windows(end_marker.len())
        .position(|w| w == end_marker)
        .map(|p| p + end_marker.len())
        .ok_or_else(|| {
            bad(format!(
                "not a PLY header: no 'end_header' line in the first {MAX_PLY_HEADER} bytes"
            ))
        })?;
    let header =
        std::str::from_utf8(&window[..end]).map_err(|_| bad("PLY header is not text".into()))?;
    let mut lines = header
        .lines()
        .map(str::trim)
        .filter(|l| !l.starts_with("comment") && !l.starts_with("obj_info"));
    let mut expect = |want: &str| -> Result<()> {
        match lines.next() {
            Some(l) if l.split_whitespace().eq(want.split_whitespace()) => Ok(()),
            found => Err(bad(format!(
                "PLY header: expected '{want}', found '{}'",
                found.unwrap_or("the end of the header")
            ))),
        }
    };
    expect("ply")?;
    expect("format binary_little_endian 1.0")?;
    let count_line = lines
        .next()
        .ok_or_else(|| bad("PLY header ends before 'element vertex N'".into()))?;
    let count: u64 = match count_line.split_whitespace().collect::<Vec<_>>()[..] {
        ["element", "vertex", n] => n.parse().map_err(|_| {
            bad(format!(
                "PLY vertex count: expected a whole number, found '{n}'"
            ))
        })?,
        _ => {
            return Err(bad(format!(
                "PLY header: expected 'element vertex N', found '{count_line}'"
            )))
        }
    };
    for p in [
        "property float x",
        "property float y",
        "property float z",
        "property uchar red",
        "property uchar green",
        "property uchar blue",
        "end_header",
    ] {
        let mut e = |w: &str| -> Result<()> {
            match lines.next() {
                Some(l) if l.split_whitespace().eq(w.split_whitespace()) => Ok(()),
                found => Err(bad(format!(
                    "PLY header: expected '{w}' (stereodist's layout), found '{}'",
                    found.unwrap_or("the end of the header")
                ))),
            }
        };
        e(p)?;
    }
    let body = &bytes[end..];
    let expected = count.checked_mul(PLY_VERTEX_BYTES as u64);
    if expected != Some(body.len() as u64) {
        return Err(bad(format!(
            "PLY data: {count} vertices need {} bytes, found {}",
            expected.map_or_else(|| "more than 2^64".to_string(), |e| e.to_string()),
            body.len()
        )));
    }
    let n = count as usize;
    let mut cloud = PointCloud {
        points: Vec::with_capacity(n),
        colors: Vec::with_capacity(n),
    };
    for v in body.chunks_exact(PLY_VERTEX_BYTES) {
        let f = |k: usize| f32::from_le_bytes([v[k], v[k + 1], v[k + 2], v[k + 3]]);
        cloud.points.push([f(0), f(4), f(8)]);
        cloud.colors.push([v[12], v[13], v[14]]);
    }
    Ok(cloud)
}

// ---------------------------------------------------------------------------
// Colour map
// ---------------------------------------------------------------------------

/// Google's Turbo colour map (Mikhailov 2019) at `t` in 0..1 (clamped; NaN gives 0),
/// by its published degree-5 polynomial fit. Turbo rather than jet: its lightness
/// rises and falls smoothly, with no false edges, yet it keeps jet's many
/// distinguishable hues, which a depth picture needs more than viridis's monotony.
pub fn turbo(t: f32) -> [u8; 3] {
    const R: [f64; 6] = [
        0.135_721_38,
        4.615_392_60,
        -42.660_322_58,
        132.131_082_34,
        -152.942_393_96,
        59.286_379_43,
    ];
    const G: [f64; 6] = [
        0.091_402_61,
        2.194_188_39,
        4.842_966_58,
        -14.185_033_33,
        4.277_298_57,
        2.829_566_04,
    ];
    const B: [f64; 6] = [
        0.106_673_30,
        12.641_946_08,
        -60.582_048_36,
        110.362_767_71,
        -89.903_109_12,
        27.348_249_73,
    ];
    let x = if t.is_nan() {
        0.0
    } else {
        t.clamp(0.0, 1.0) as f64
    };
    let poly = |c: &[f64; 6]| {
        let v = c.iter().rev().fold(0.0, |acc, &k| acc * x + k);
        (v.clamp(0.0, 1.0) * 255.0).round() as u8
    };
    [poly(&R), poly(&G), poly(&B)]
}

// ---------------------------------------------------------------------------
// The picture with its colour bar
// ---------------------------------------------------------------------------

/// Where turbo starts for the maps: its very first colours are nearly black, and
/// black means "invalid" here.
const TURBO_START: f64 = 0.04;

/// The maps' colour at `t` in 0..1.
fn map_colour(t: f64) -> [u8; 3] {
    turbo((TURBO_START + (1.0 - TURBO_START) * t.clamp(0.0, 1.0)) as f32)
}

/// A colour bar: its unit, the colour at each position 0..1, and its ticks.
struct Bar<'a> {
    unit: &'a str,
    colour: &'a dyn Fn(f64) -> [u8; 3],
    ticks: Ticks,
}

/// Ticks `(position 0..1, label)` of a colour bar.
#[derive(Debug)]
enum Ticks {
    /// Evenly spaced sets, densest first: the first whose labels all fit is drawn, so
    /// the spacing stays regular.
    Alternatives(Vec<Vec<(f64, String)>>),
    /// Ticks by importance: each is drawn if its label fits beside those before it;
    /// for scales where even spacing means nothing (1/Z).
    Priority(Vec<(f64, String)>),
}

const WHITE: [u8; 3] = [255, 255, 255];
const BLACK: [u8; 3] = [0, 0, 0];

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Canvas {
    fn new(w: usize, h: usize, bg: [u8; 3]) -> Self {
        Canvas {
            w,
            h,
            px: bg.repeat(w * h),
        }
    }
    fn set(&mut self, x: usize, y: usize, c: [u8; 3]) {
        if x < self.w && y < self.h {
            let i = (y * self.w + x) * 3;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }
    fn fill(&mut self, x0: usize, y0: usize, w: usize, h: usize, c: [u8; 3]) {
        for y in y0..y0 + h {
            for x in x0..x0 + w {
                self.set(x, y, c);
            }
        }
    }
    /// Draws `text` with its top-left at `(x, y)`, each font pixel `s`×`s`.
    fn text(&mut self, x: usize, y: usize, s: usize, text: &str, c: [u8; 3]) {
        for (k, ch) in text.chars().enumerate() {
            let rows = glyph(ch).unwrap_or([0; 7]);
            let gx = x + k * GLYPH_ADVANCE * s;
            for (r, bits) in rows.iter().enumerate() {
                for col in 0..5 {
                    if bits & (0x10 >> col) != 0 {
                        self.fill(gx + col * s, y + r * s, s, s, c);
                    }
                }
            }
        }
    }
}

/// Horizontal distance from one glyph to the next, font pixels (5 wide + 1 space).
const GLYPH_ADVANCE: usize = 6;

/// Width of `text` drawn at scale `s`, px.
fn text_width(text: &str, s: usize) -> usize {
    (text.chars().count() * GLYPH_ADVANCE).saturating_sub(1) * s
}

/// The map's pixels (`None` = invalid, black) with a white strip below holding the
/// colour bar, its ticks and labels, and its unit. The strip is never narrower than
/// what its unit and a readable bar need, so a very narrow map gets a wider canvas.
fn picture_with_bar(
    w: usize,
    h: usize,
    pixels: &[Option<[u8; 3]>],
    bar: &Bar<'_>,
) -> ::image::DynamicImage {
    // Font scale: 7 px glyphs are legible on a 500 px picture; grow with the width.
    let s = (w / 480).clamp(1, 4);
    let unit_w = text_width(bar.unit, s);
    let margin = 6 * s;
    let min_bar = 100 * s;
    let canvas_w = w.max(margin + min_bar + margin + unit_w + margin);
    let (bar_top, bar_h, tick_h) = (4 * s, 10 * s, 3 * s);
    let label_top = bar_top + bar_h + tick_h + 2 * s;
    let strip_h = label_top + 7 * s + 4 * s;
    let mut c = Canvas::new(canvas_w, h + strip_h, WHITE);
    for y in 0..h {
        for x in 0..w {
            c.set(x, y, pixels[y * w + x].unwrap_or(BLACK));
        }
    }
    // A black background beside a narrow map, so it reads as "no picture here".
    if canvas_w > w {
        c.fill(w, 0, canvas_w - w, h, BLACK);
    }
    let top = h + bar_top;
    let bar_x0 = margin;
    let bar_len = canvas_w - 3 * margin - unit_w;
    for i in 0..bar_len {
        let pos = i as f64 / (bar_len - 1).max(1) as f64;
        c.fill(bar_x0 + i, top, 1, bar_h, (bar.colour)(pos));
    }
    c.text(
        bar_x0 + bar_len + margin,
        top + (bar_h.saturating_sub(7 * s)) / 2,
        s,
        bar.unit,
        BLACK,
    );
    // Labels centred on their ticks, kept inside the canvas, never closer than two
    // glyphs to each other.
    let at = |pos: f64, label: &str| -> (usize, usize) {
        let tx = bar_x0 + (pos.clamp(0.0, 1.0) * (bar_len - 1) as f64).round() as usize;
        let lw = text_width(label, s);
        let lx = tx
            .saturating_sub(lw / 2)
            .clamp(s, canvas_w.saturating_sub(lw + s).max(s));
        (tx, lx)
    };
    let gap = 2 * GLYPH_ADVANCE * s;
    let clear = |placed: &[(usize, usize, String)], lx: usize, label: &str| {
        placed.iter().all(|(_, px, pl)| {
            lx >= px + text_width(pl, s) + gap || lx + text_width(label, s) + gap <= *px
        })
    };
    let chosen: Vec<(usize, usize, String)> = match &bar.ticks {
        Ticks::Alternatives(sets) => {
            let place = |set: &[(f64, String)]| -> Option<Vec<(usize, usize, String)>> {
                let mut placed: Vec<(usize, usize, String)> = Vec::new();
                for (pos, label) in set {
                    let (tx, lx) = at(*pos, label);
                    if !clear(&placed, lx, label) {
                        return None;
                    }
                    placed.push((tx, lx, label.clone()));
                }
                Some(placed)
            };
            sets.iter()
                .find_map(|set| place(set))
                // Nothing fits: the sparsest set's first tick alone.
                .or_else(|| sets.last().and_then(|set| place(&set[..set.len().min(1)])))
                .unwrap_or_default()
        }
        Ticks::Priority(list) => {
            let mut placed: Vec<(usize, usize, String)> = Vec::new();
            for (pos, label) in list {
                let (tx, lx) = at(*pos, label);
                if clear(&placed, lx, label) {
                    placed.push((tx, lx, label.clone()));
                }
            }
            placed
        }
    };
    for (tx, lx, label) in chosen {
        c.fill(tx, top + bar_h, s, tick_h, BLACK);
        c.text(lx, h + label_top, s, &label, BLACK);
    }
    let img = ::image::RgbImage::from_raw(canvas_w as u32, (h + strip_h) as u32, c.px)
        .expect("the canvas holds width × height × 3 bytes");
    ::image::DynamicImage::ImageRgb8(img)
}

/// A 1-2-5 step near `span / target`.
fn nice_step(span: f64, target: f64) -> f64 {
    let raw = (span / target).max(f64::MIN_POSITIVE);
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let k = if f < 1.5 {
        1.0
    } else if f < 3.5 {
        2.0
    } else if f < 7.5 {
        5.0
    } else {
        10.0
    };
    k * mag
}

/// Decimals enough to tell ticks `step` apart.
fn decimals_for(step: f64) -> usize {
    (-step.log10().floor()).clamp(0.0, 6.0) as usize
}

fn label(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        // No "-0".
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// Evenly spaced ticks at 1-2-5 steps over `lo..=hi`, from about 12 down to 2.
fn linear_tick_sets(lo: f64, hi: f64) -> Vec<Vec<(f64, String)>> {
    let span = hi - lo;
    let mut sets: Vec<Vec<(f64, String)>> = Vec::new();
    let mut last_step = 0.0;
    for target in [12.0, 8.0, 6.0, 4.0, 3.0, 2.0, 1.0] {
        let step = nice_step(span, target);
        if step == last_step {
            continue;
        }
        last_step = step;
        let d = decimals_for(step);
        let first = (lo / step).ceil() as i64;
        let last = (hi / step + 1e-9).floor() as i64;
        let set: Vec<(f64, String)> = (first..=last)
            .map(|k| {
                let v = k as f64 * step;
                (v, label(v, d))
            })
            .collect();
        if !set.is_empty() {
            sets.push(set);
        }
    }
    sets
}

/// Ticks for a depth bar that is linear in 1/Z: by importance, the powers of ten,
/// the two ends of the range, then the 5s and the 2s of each decade. A narrow range
/// (under a factor 3) is nearly linear and gets evenly spaced ticks.
fn depth_ticks(zmin: f64, zmax: f64) -> Ticks {
    if zmax < zmin * 3.0 {
        return Ticks::Alternatives(linear_tick_sets(zmin, zmax));
    }
    let (k0, k1) = (zmin.log10().floor() as i32, zmax.log10().ceil() as i32);
    let inside = |z: f64| z >= zmin * (1.0 - 1e-9) && z <= zmax * (1.0 + 1e-9);
    let decade = |m: f64| {
        (k0..=k1)
            .map(move |k| (m * 10f64.powi(k), (-k).max(0) as usize))
            .filter(move |&(z, _)| inside(z))
            .map(|(z, d)| (z, label(z, d)))
    };
    let ends = [zmin, zmax].map(|z| (z, significant(z, 3)));
    Ticks::Priority(
        decade(1.0)
            .chain(ends)
            .chain(decade(5.0))
            .chain(decade(2.0))
            .collect(),
    )
}

/// `v` with `digits` significant digits, e.g. 4.977 → "4.98", 682.9 → "683".
fn significant(v: f64, digits: i32) -> String {
    let d = (digits - 1 - v.abs().log10().floor() as i32).clamp(0, 9) as usize;
    label(v, d)
}

/// 5×7 bitmap glyphs, one `u8` a row, bit 4 the leftmost column: the digits and the
/// few letters the colour bars write. No font crate is available offline, and these
/// are all the bars need.
fn glyph(c: char) -> Option<[u8; 7]> {
    Some(match c {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        '-' => [0x00, 0x00, 0x00, 0x0E, 0x00, 0x00, 0x00],
        '+' => [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00],
        ' ' => [0x00; 7],
        'a' => [0x00, 0x00, 0x0E, 0x01, 0x0F, 0x11, 0x0F],
        'c' => [0x00, 0x00, 0x0E, 0x10, 0x10, 0x11, 0x0E],
        'd' => [0x01, 0x01, 0x0D, 0x13, 0x11, 0x11, 0x0F],
        'e' => [0x00, 0x00, 0x0E, 0x11, 0x1F, 0x10, 0x0E],
        'f' => [0x06, 0x09, 0x08, 0x1C, 0x08, 0x08, 0x08],
        'h' => [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x11],
        'i' => [0x04, 0x00, 0x0C, 0x04, 0x04, 0x04, 0x0E],
        'l' => [0x0C, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'm' => [0x00, 0x00, 0x1A, 0x15, 0x15, 0x11, 0x11],
        'n' => [0x00, 0x00, 0x16, 0x19, 0x11, 0x11, 0x11],
        'o' => [0x00, 0x00, 0x0E, 0x11, 0x11, 0x11, 0x0E],
        'p' => [0x00, 0x00, 0x1E, 0x11, 0x1E, 0x10, 0x10],
        'r' => [0x00, 0x00, 0x16, 0x19, 0x10, 0x10, 0x10],
        's' => [0x00, 0x00, 0x0E, 0x10, 0x0E, 0x01, 0x1E],
        't' => [0x08, 0x08, 0x1C, 0x08, 0x08, 0x09, 0x06],
        'u' => [0x00, 0x00, 0x11, 0x11, 0x11, 0x13, 0x0D],
        'v' => [0x00, 0x00, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'x' => [0x00, 0x00, 0x11, 0x0A, 0x04, 0x0A, 0x11],
        'y' => [0x00, 0x00, 0x11, 0x11, 0x0F, 0x01, 0x0E],
        _ => return None,
    })
}

#[cfg(test)]
mod tests;
