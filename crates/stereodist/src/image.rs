//! Grey pictures as `f32` grey levels (0 to 255), and decoding them with a pixel limit
//! checked against the header before anything is allocated.

use crate::error::{Error, Result};
use std::io::Cursor;
use std::path::Path;

/// The largest picture the library decodes: 200 megapixels.
pub const MAX_PIXELS: u64 = 200_000_000;

/// A single-channel picture, row-major, grey levels in 0..=255 as `f32`.
///
/// Pixel `(x, y)` has its centre at integer coordinates; `x` runs right, `y` down.
#[derive(Clone, PartialEq)]
pub struct GrayImage {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl std::fmt::Debug for GrayImage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "GrayImage({}x{})", self.width, self.height)
    }
}

impl GrayImage {
    /// A picture from row-major data; `data.len()` must be `width * height`.
    pub fn from_vec(width: usize, height: usize, data: Vec<f32>) -> Result<Self> {
        if data.len() != width * height {
            return Err(Error::invalid(
                "image data",
                format!(
                    "expected {} values for {width}x{height}, found {}",
                    width * height,
                    data.len()
                ),
            ));
        }
        Ok(GrayImage {
            width,
            height,
            data,
        })
    }

    /// A picture whose pixel `(x, y)` is `f(x, y)`.
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> f32) -> Self {
        let mut data = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        GrayImage {
            width,
            height,
            data,
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }
    pub fn as_mut_slice(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// Row `y`; panics when `y` is out of range, like slice indexing.
    #[inline]
    pub fn row(&self, y: usize) -> &[f32] {
        &self.data[y * self.width..(y + 1) * self.width]
    }

    #[inline]
    pub fn get(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// The `width`×`height` part whose top-left pixel is `(x0, y0)`, clipped to the picture.
    pub fn crop(&self, x0: usize, y0: usize, width: usize, height: usize) -> GrayImage {
        let x0 = x0.min(self.width);
        let y0 = y0.min(self.height);
        let w = width.min(self.width - x0);
        let h = height.min(self.height - y0);
        let mut data = Vec::with_capacity(w * h);
        for y in y0..y0 + h {
            data.extend_from_slice(&self.row(y)[x0..x0 + w]);
        }
        GrayImage {
            width: w,
            height: h,
            data,
        }
    }

    /// Bilinear sample at a real position, clamped to the picture.
    pub fn sample(&self, x: f64, y: f64) -> f32 {
        let xf = x.clamp(0.0, (self.width - 1) as f64);
        let yf = y.clamp(0.0, (self.height - 1) as f64);
        let x0 = (xf.floor() as usize).min(self.width.saturating_sub(2));
        let y0 = (yf.floor() as usize).min(self.height.saturating_sub(2));
        let x1 = (x0 + 1).min(self.width - 1);
        let y1 = (y0 + 1).min(self.height - 1);
        let ax = (xf - x0 as f64) as f32;
        let ay = (yf - y0 as f64) as f32;
        let top = self.get(x0, y0) * (1.0 - ax) + self.get(x1, y0) * ax;
        let bottom = self.get(x0, y1) * (1.0 - ax) + self.get(x1, y1) * ax;
        top * (1.0 - ay) + bottom * ay
    }

    /// The picture as 8-bit grey (rounded, clamped), for writing out.
    pub fn to_luma8(&self) -> ::image::GrayImage {
        let bytes = self
            .data
            .iter()
            .map(|&v| v.round().clamp(0.0, 255.0) as u8)
            .collect();
        ::image::GrayImage::from_raw(self.width as u32, self.height as u32, bytes)
            .expect("sizes match")
    }

    /// Writes the picture as an 8-bit PNG, through a temporary file so a failed write
    /// leaves nothing half-written.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        let mut bytes = Vec::new();
        self.to_luma8()
            .write_to(&mut Cursor::new(&mut bytes), ::image::ImageFormat::Png)
            .map_err(|e| Error::invalid(path.display().to_string(), e.to_string()))?;
        crate::fsutil::write_atomic(path, &bytes)
    }
}

/// Checks a header's size against [`MAX_PIXELS`] before any pixel buffer is allocated.
pub fn check_size(what: &str, width: u64, height: u64) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(Error::invalid(
            what,
            format!("the picture is empty ({width}x{height})"),
        ));
    }
    if width.saturating_mul(height) > MAX_PIXELS {
        return Err(Error::TooLarge {
            what: what.to_string(),
            width,
            height,
            limit: MAX_PIXELS,
        });
    }
    Ok(())
}

/// A decoder for an encoded picture (PNG or JPEG) whose header has been read and whose
/// size has been checked against [`MAX_PIXELS`], with that size: nothing is allocated
/// for the pixels yet.
pub(crate) fn open_decoder<'a>(
    bytes: &'a [u8],
    what: &Path,
) -> Result<(impl ::image::ImageDecoder + 'a, u32, u32)> {
    use ::image::ImageDecoder;
    let reader = ::image::ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| Error::io(what, e))?;
    if reader.format().is_none() {
        return Err(Error::Decode {
            path: what.to_path_buf(),
            message: "not a PNG or JPEG file".into(),
        });
    }
    let decoder = reader.into_decoder().map_err(|e| Error::Decode {
        path: what.to_path_buf(),
        message: e.to_string(),
    })?;
    let (w, h) = decoder.dimensions();
    check_size(&what.display().to_string(), w as u64, h as u64)?;
    Ok((decoder, w, h))
}

/// Decodes an encoded picture (PNG or JPEG) to grey, refusing oversized headers first.
/// `what` names the source in errors (usually the file's path).
pub fn decode_gray(bytes: &[u8], what: &Path) -> Result<GrayImage> {
    let decode_err = |e: ::image::ImageError| Error::Decode {
        path: what.to_path_buf(),
        message: e.to_string(),
    };
    if bytes.starts_with(&[0xFF, 0xD8]) {
        if !jpeg_is_complete(bytes) {
            return Err(Error::Decode {
                path: what.to_path_buf(),
                message: "the JPEG data ends before its end-of-image marker (truncated file)"
                    .into(),
            });
        }
        if let Some(img) = decode_jpeg_luma(bytes, what)? {
            return Ok(img);
        }
    }
    let (decoder, _, _) = open_decoder(bytes, what)?;
    let dynamic = ::image::DynamicImage::from_decoder(decoder).map_err(decode_err)?;
    Ok(to_gray(&dynamic))
}

/// Walks a JPEG's segments from its start-of-image marker to its end-of-image marker.
/// Decoders fill a truncated scan with grey without complaint; a measurement on half a
/// picture must not happen silently, so a file whose data stops before the marker is
/// refused. Only the first picture is walked: in an MPO the second follows the marker.
pub(crate) fn jpeg_is_complete(bytes: &[u8]) -> bool {
    let mut i = 2;
    while i + 1 < bytes.len() {
        if bytes[i] != 0xFF {
            return false;
        }
        let marker = bytes[i + 1];
        match marker {
            0xD9 => return true,
            0xFF => i += 1,
            0x01 | 0xD0..=0xD7 => i += 2,
            _ => {
                if i + 3 >= bytes.len() {
                    return false;
                }
                let len = u16::from_be_bytes([bytes[i + 2], bytes[i + 3]]) as usize;
                i += 2 + len;
                if marker == 0xDA {
                    // Entropy-coded data: runs until a marker that is not a stuffed
                    // zero or a restart marker.
                    while i + 1 < bytes.len()
                        && !(bytes[i] == 0xFF
                            && bytes[i + 1] != 0
                            && !(0xD0..=0xD7).contains(&bytes[i + 1]))
                    {
                        i += 1;
                    }
                }
            }
        }
    }
    false
}

/// JPEG straight to its luma channel: JPEG stores Y (Rec. 601 luma) itself, so
/// asking the decoder for grey skips the colour conversion and the RGB buffer that a
/// decode to RGB followed by a grey conversion would spend. `None` when the decoder
/// cannot give luma for this file (the general path then decodes it).
fn decode_jpeg_luma(bytes: &[u8], what: &Path) -> Result<Option<GrayImage>> {
    use zune_core::bytestream::ZCursor;
    use zune_core::colorspace::ColorSpace;
    use zune_core::options::DecoderOptions;
    let options = DecoderOptions::default()
        .jpeg_set_out_colorspace(ColorSpace::Luma)
        .set_strict_mode(false)
        .set_max_width(usize::MAX)
        .set_max_height(usize::MAX);
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(bytes), options);
    let decode_err = |e: zune_jpeg::errors::DecodeErrors| Error::Decode {
        path: what.to_path_buf(),
        message: e.to_string(),
    };
    decoder.decode_headers().map_err(decode_err)?;
    let Some((w, h)) = decoder.dimensions() else {
        return Ok(None);
    };
    check_size(&what.display().to_string(), w as u64, h as u64)?;
    if decoder.output_colorspace() != Some(ColorSpace::Luma) {
        return Ok(None);
    }
    let luma = decoder.decode().map_err(decode_err)?;
    if luma.len() != w * h {
        return Ok(None);
    }
    Ok(Some(GrayImage {
        width: w,
        height: h,
        data: luma.into_iter().map(f32::from).collect(),
    }))
}

/// Reads and decodes a picture file to grey.
pub fn load_gray(path: &Path) -> Result<GrayImage> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    decode_gray(&bytes, path)
}

/// Luma by Rec. 601 weights, the same as OpenCV's and Pillow's `convert("L")`, so that
/// grey values agree with the peers we compare against.
pub fn to_gray(img: &::image::DynamicImage) -> GrayImage {
    use ::image::DynamicImage as D;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let data: Vec<f32> = match img {
        D::ImageLuma8(g) => g.as_raw().iter().map(|&v| v as f32).collect(),
        D::ImageRgb8(rgb) => rgb
            .as_raw()
            .chunks_exact(3)
            .map(|p| luma(p[0] as f32, p[1] as f32, p[2] as f32))
            .collect(),
        D::ImageRgba8(rgba) => rgba
            .as_raw()
            .chunks_exact(4)
            .map(|p| luma(p[0] as f32, p[1] as f32, p[2] as f32))
            .collect(),
        D::ImageLuma16(g) => g.as_raw().iter().map(|&v| v as f32 / 257.0).collect(),
        other => other
            .to_rgb8()
            .as_raw()
            .chunks_exact(3)
            .map(|p| luma(p[0] as f32, p[1] as f32, p[2] as f32))
            .collect(),
    };
    GrayImage {
        width: w,
        height: h,
        data,
    }
}

#[inline]
fn luma(r: f32, g: f32, b: f32) -> f32 {
    0.299 * r + 0.587 * g + 0.114 * b
}
