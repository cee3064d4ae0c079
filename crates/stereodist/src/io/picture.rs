//! Decoding pictures (PNG, JPEG) to grey, with the size a header announces checked
//! against [`crate::image::MAX_PIXELS`] before anything is allocated, and turned upright as their
//! EXIF `Orientation` says (as every photo viewer shows them, so that the points a
//! user reads off a viewer are the points measured).

use crate::error::{Error, Result};
use crate::image::{check_size, to_gray, GrayImage};
use std::io::Cursor;
use std::path::Path;

impl GrayImage {
    /// Writes the picture as an 8-bit PNG, through a temporary file so a failed write
    /// leaves nothing half-written.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        crate::io::write_atomic(path, &self.to_png(path)?)
    }

    /// The picture as 8-bit PNG bytes (`path` names it in errors), for writing in a
    /// set of files.
    pub fn to_png(&self, path: &Path) -> Result<Vec<u8>> {
        let mut bytes = Vec::new();
        self.to_luma8()
            .write_to(&mut Cursor::new(&mut bytes), ::image::ImageFormat::Png)
            .map_err(|e| Error::invalid(path.display().to_string(), e.to_string()))?;
        Ok(bytes)
    }
}

/// A decoder for an encoded picture (PNG or JPEG) whose header has been read and whose
/// size has been checked against [`crate::image::MAX_PIXELS`], with that size: nothing is allocated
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

/// Decodes an encoded picture (PNG or JPEG) to grey, refusing oversized headers first,
/// and turns it upright by its EXIF `Orientation`. `what` names the source in errors
/// (usually the file's path).
pub fn decode_gray(bytes: &[u8], what: &Path) -> Result<GrayImage> {
    let img = decode_stored(bytes, what)?;
    Ok(match crate::io::orientation_from_exif(bytes) {
        Some(o) => upright(&img, o),
        None => img,
    })
}

/// The picture a viewer shows for EXIF `Orientation` `o` (1–8) of the stored `img`:
/// 2 mirrored, 3 half turn, 4 flipped, 5 transposed, 6 stored a quarter turn
/// anticlockwise (shown turned clockwise), 7 transverse, 8 the opposite of 6.
pub fn upright(img: &GrayImage, o: u8) -> GrayImage {
    let (w, h) = (img.width(), img.height());
    let transposed = (5..=8).contains(&o);
    let (ow, oh) = if transposed { (h, w) } else { (w, h) };
    GrayImage::from_fn(ow, oh, |x, y| {
        let (sx, sy) = match o {
            2 => (w - 1 - x, y),
            3 => (w - 1 - x, h - 1 - y),
            4 => (x, h - 1 - y),
            5 => (y, x),
            6 => (y, h - 1 - x),
            7 => (w - 1 - y, h - 1 - x),
            8 => (w - 1 - y, x),
            _ => (x, y),
        };
        img.get(sx, sy)
    })
}

fn decode_stored(bytes: &[u8], what: &Path) -> Result<GrayImage> {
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
    Ok(Some(GrayImage::from_vec(
        w,
        h,
        luma.into_iter().map(f32::from).collect(),
    )?))
}

/// Reads and decodes a picture file to grey.
pub fn load_gray(path: &Path) -> Result<GrayImage> {
    let bytes = crate::io::read_input(path, crate::io::MAX_PICTURE_FILE_BYTES, "picture")?;
    decode_gray(&bytes, path)
}
