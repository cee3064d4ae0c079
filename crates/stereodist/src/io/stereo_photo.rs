//! Stereo photographs in one file: MPO files (CIPA DC-007, the Multi-Picture Format
//! that stereo cameras such as the Fujifilm W1/W3 and the Nintendo 3DS write) and
//! side-by-side or over-under pictures (`.jps` and any picture split on request).
//!
//! # MPO
//!
//! The first JPEG carries an APP2 segment `"MPF\0"` holding a TIFF-style structure
//! (`"II*\0"` or `"MM\0*"`): the MP Index IFD (`MPFVersion` 0xB000, `NumberOfImages`
//! 0xB001, `MPEntry` 0xB002: 16 bytes per image — attribute, size, data offset, two
//! dependent-image numbers) and, after it, the first image's MP Attribute IFD
//! (`MPIndividualNum` 0xB101, `BaseViewpointNum` 0xB204, `ConvergenceAngle` 0xB205 in
//! degrees, `BaselineLength` 0xB206 in metres; `0xFFFFFFFF/0xFFFFFFFF` means unknown).
//! Data offsets count from the MP header's byte-order mark; the first image's offset
//! is 0 (it starts the file). Every other image may carry its own APP2 `MPF` segment
//! with its MP Attribute IFD.
//!
//! The stereo pair is the first two entries of MP type *disparity image* (0x020002),
//! in viewpoint order: by `MPIndividualNum` when every one of them records it (DC-007
//! numbers viewpoints from the left as seen by the photographer), otherwise in file
//! order, so the first image is the left view. `BaselineLength` and
//! `ConvergenceAngle` are read from the left image's attributes, else the right's.
//!
//! Every size and offset is checked against the file before anything is sliced;
//! overlapping, empty or out-of-file entries, a `NumberOfImages` that does not match
//! the entry data and truncated segments are refused with one-line errors.
//!
//! # Side by side
//!
//! [`split_sbs`] cuts a picture into its two views. `.jps` files are side by side and
//! cross-eyed by convention (the right view on the left half); the JPS descriptor
//! (APP3 `_JPSJPS_`) is not read. Odd widths (or odd heights for over-under) are
//! refused rather than silently dropping a column: the halves would not be the same
//! picture size and the column lost would shift one of them.

use crate::error::{Error, Input, Message, Result};
use crate::image::{check_size, GrayImage};
use crate::io::decode_gray;
use crate::io::LoadedPair;
use crate::units::{Angle, Length};
use std::ops::Range;
use std::path::{Path, PathBuf};

const TAG_VERSION: u16 = 0xB000;
const TAG_NUMBER_OF_IMAGES: u16 = 0xB001;
const TAG_MP_ENTRY: u16 = 0xB002;
const TAG_INDIVIDUAL_NUM: u16 = 0xB101;
const TAG_BASE_VIEWPOINT: u16 = 0xB204;
const TAG_CONVERGENCE: u16 = 0xB205;
const TAG_BASELINE: u16 = 0xB206;

/// MP type code of a disparity image (a view of a stereo or multi-view set).
pub const MP_TYPE_DISPARITY: u32 = 0x02_0002;

/// The byte order of an MP header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ByteOrder {
    /// `"II*\0"`
    Little,
    /// `"MM\0*"`
    Big,
}

/// One MP entry: an image stored in the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MpEntry {
    /// The individual image attribute: flags (bits 31–27), data format (bits 26–24,
    /// 0 = JPEG) and MP type code (bits 23–0).
    pub attribute: u32,
    /// The image's bytes in the file (absolute).
    pub range: Range<usize>,
    /// The data offset as written (relative to the MP header; 0 for the first image).
    pub offset: u32,
}

impl MpEntry {
    /// The MP type code (bits 23–0 of the attribute).
    pub fn type_code(&self) -> u32 {
        self.attribute & 0x00FF_FFFF
    }

    /// The DC-007 name of the MP type.
    pub fn type_name(&self) -> &'static str {
        type_name(self.type_code())
    }
}

fn type_name(code: u32) -> &'static str {
    match code {
        0x03_0000 => "baseline MP primary image",
        0x01_0001 => "large thumbnail (VGA)",
        0x01_0002 => "large thumbnail (full HD)",
        0x02_0001 => "multi-frame panorama",
        0x02_0002 => "multi-frame disparity",
        0x02_0003 => "multi-frame multi-angle",
        0x00_0000 => "undefined",
        _ => "unknown type",
    }
}

/// A rational as written, before interpretation (`0xFFFFFFFF/0xFFFFFFFF` = unknown).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawRational {
    /// Numerator.
    pub num: u32,
    /// Denominator.
    pub den: u32,
}

impl RawRational {
    fn unknown(self) -> bool {
        self.num == u32::MAX && self.den == u32::MAX
    }
}

/// The MP Attribute IFD of one image; fields absent from the file are `None`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MpAttributes {
    /// `MPIndividualNum`: the image's number in the file, from 1.
    pub individual_num: Option<u32>,
    /// `BaseViewpointNum`: the number of the image taken from the reference viewpoint.
    pub base_viewpoint: Option<u32>,
    /// `ConvergenceAngle`, SRATIONAL degrees, as written.
    pub convergence: Option<RawRational>,
    /// `BaselineLength`, RATIONAL metres, as written.
    pub baseline: Option<RawRational>,
}

impl MpAttributes {
    /// The baseline, when recorded, known and positive.
    pub fn baseline_length(&self) -> Option<Length> {
        let r = self.baseline.filter(|r| !r.unknown() && r.den != 0)?;
        let m = f64::from(r.num) / f64::from(r.den);
        (m > 0.0 && m.is_finite()).then(|| Length::from_m(m))
    }

    /// The convergence angle, when recorded and known.
    pub fn convergence_angle(&self) -> Option<Angle> {
        let r = self.convergence.filter(|r| !r.unknown() && r.den != 0)?;
        let deg = f64::from(r.num as i32) / f64::from(r.den as i32);
        deg.is_finite().then(|| Angle::from_deg(deg))
    }
}

/// What an MPO file holds: where its two views are, and the stereo attributes the
/// camera wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoPhoto {
    /// The left view's JPEG bytes in the file.
    pub left: Range<usize>,
    /// The right view's JPEG bytes in the file.
    pub right: Range<usize>,
    /// `BaselineLength`, when the camera recorded one.
    pub baseline: Option<Length>,
    /// `ConvergenceAngle`, when the camera recorded one.
    pub convergence: Option<Angle>,
    /// Byte order of the MP structure.
    pub byte_order: ByteOrder,
    /// `MPFVersion` as written (`"0100"`), when present.
    pub version: Option<String>,
    /// Every MP entry, in file order.
    pub entries: Vec<MpEntry>,
    /// The MP Attribute IFD of each entry, when the image has one.
    pub attributes: Vec<Option<MpAttributes>>,
    /// Indices into `entries` of the left and right views.
    pub views: (usize, usize),
}

impl StereoPhoto {
    /// A one-line account of the file, for users.
    pub fn description(&self) -> String {
        let order = match self.byte_order {
            ByteOrder::Big => "big-endian",
            ByteOrder::Little => "little-endian",
        };
        let view = |i: usize| {
            let num = self
                .attributes
                .get(i)
                .and_then(|a| a.as_ref())
                .and_then(|a| a.individual_num)
                .map(|n| format!(", MPIndividualNum {n}"))
                .unwrap_or_default();
            format!("MPEntry {}{num}", i + 1)
        };
        let attrs = self.attributes.get(self.views.0).and_then(|a| a.as_ref());
        let raw = |r: Option<RawRational>, known: Option<String>| match (r, known) {
            (_, Some(v)) => v,
            (None, None) => "absent".to_string(),
            (Some(r), None) if r.unknown() => "unknown".to_string(),
            (Some(r), None) => format!("{}/{} ignored", r.num, r.den),
        };
        format!(
            "MPO ({order} MP index, version {}): {} images; left = {}, right = {}; BaselineLength {}; ConvergenceAngle {}",
            self.version.as_deref().unwrap_or("absent"),
            self.entries.len(),
            view(self.views.0),
            view(self.views.1),
            raw(
                attrs.and_then(|a| a.baseline),
                self.baseline.map(|b| format!("{} mm", b.mm()))
            ),
            raw(
                attrs.and_then(|a| a.convergence),
                self.convergence.map(|c| format!("{}°", c.deg()))
            ),
        )
    }

    /// Decodes the two views to grey; they must have the same size.
    pub fn decode(&self, bytes: &[u8], path: &Path) -> Result<(GrayImage, GrayImage)> {
        let frame = |i: usize, r: &Range<usize>| -> Result<GrayImage> {
            let what = PathBuf::from(format!("{} (MPEntry {})", path.display(), i + 1));
            let data = bytes.get(r.clone()).ok_or_else(|| Error::Decode {
                path: what.clone(),
                message: format!(
                    "bytes {}..{} lie outside the {} bytes given",
                    r.start,
                    r.end,
                    bytes.len()
                ),
            })?;
            decode_gray(data, &what)
        };
        let (l, r) = rayon::join(
            || frame(self.views.0, &self.left),
            || frame(self.views.1, &self.right),
        );
        let (l, r) = (l?, r?);
        if l.width() != r.width() || l.height() != r.height() {
            return Err(Error::SizeMismatch {
                left_w: l.width(),
                left_h: l.height(),
                right_w: r.width(),
                right_h: r.height(),
            });
        }
        Ok((l, r))
    }
}

fn decode_err(path: &Path, message: impl Into<String>) -> Error {
    Error::Decode {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// What a walk over a JPEG's header segments found.
enum Scan<'a> {
    /// The MP header's absolute position (its byte-order mark) and its bytes up to the
    /// segment's end.
    Found(usize, &'a [u8]),
    /// An APP2 `MPF` segment that announces more bytes than there are.
    Truncated { at: usize, len: usize, left: usize },
    /// Another segment that cannot be walked (the decoder will say more).
    Broken(String),
    /// No MPF segment before the image data.
    Absent,
}

fn scan_mpf(bytes: &[u8], start: usize, end: usize) -> Scan<'_> {
    let end = end.min(bytes.len());
    if start + 2 > end || bytes[start..start + 2] != [0xFF, 0xD8] {
        return Scan::Absent;
    }
    let mut i = start + 2;
    while i + 4 <= end {
        if bytes[i] != 0xFF {
            return Scan::Absent;
        }
        let marker = bytes[i + 1];
        match marker {
            0xFF => {
                i += 1;
                continue;
            }
            0x01 | 0xD0..=0xD7 => {
                i += 2;
                continue;
            }
            0xD9 | 0xDA => return Scan::Absent,
            _ => {}
        }
        let len = usize::from(u16::from_be_bytes([bytes[i + 2], bytes[i + 3]]));
        if len < 2 {
            return Scan::Broken(format!(
                "JPEG segment 0xFF{marker:02X} at byte {i}: length {len}, expected at least 2"
            ));
        }
        let seg_end = i + 2 + len;
        let id = &bytes[i + 4..(i + 8).min(end)];
        let is_mpf = marker == 0xE2 && len >= 6 && !id.is_empty() && b"MPF\0".starts_with(id);
        if seg_end > end {
            if is_mpf {
                return Scan::Truncated {
                    at: i,
                    len,
                    left: end - i - 2,
                };
            }
            return Scan::Broken(format!(
                "JPEG segment 0xFF{marker:02X} at byte {i} is truncated: it announces {len} bytes, {} remain",
                end - i - 2
            ));
        }
        if is_mpf {
            return Scan::Found(i + 8, &bytes[i + 8..seg_end]);
        }
        i = seg_end;
    }
    Scan::Absent
}

/// The APP2 `MPF` segment of the JPEG in `bytes[start..end]` (see [`Scan::Found`]);
/// `None` when the picture's header segments hold none.
fn find_mpf<'a>(
    bytes: &'a [u8],
    start: usize,
    end: usize,
    path: &Path,
) -> Result<Option<(usize, &'a [u8])>> {
    match scan_mpf(bytes, start, end) {
        Scan::Found(base, data) => Ok(Some((base, data))),
        Scan::Absent => Ok(None),
        Scan::Broken(message) => Err(decode_err(path, message)),
        Scan::Truncated { at, len, left } => Err(decode_err(
            path,
            format!(
                "APP2 MPF segment at byte {at} is truncated: it announces {len} bytes, the file has {left} after its marker"
            ),
        )),
    }
}

/// True when the bytes are a JPEG whose header holds an APP2 `MPF` segment (complete
/// or cut short): an MPO file, or a JPEG with other MP images (e.g. a phone's gain map).
pub fn has_mpf_segment(bytes: &[u8]) -> bool {
    matches!(
        scan_mpf(bytes, 0, bytes.len()),
        Scan::Found(..) | Scan::Truncated { .. }
    )
}

/// A field of an IFD as stored.
struct IfdField {
    tag: u16,
    kind: u16,
    count: u32,
    /// Position of the field's 12 bytes in the TIFF data.
    at: usize,
}

/// The TIFF-style data of an MP header, read with bounds checks.
struct Tiff<'a> {
    data: &'a [u8],
    order: ByteOrder,
    /// Absolute position of the data in the file, for messages.
    base: usize,
    path: &'a Path,
}

impl<'a> Tiff<'a> {
    fn new(data: &'a [u8], base: usize, path: &'a Path) -> Result<Self> {
        let order = match data.get(..4) {
            Some(b"II*\0") => ByteOrder::Little,
            Some(b"MM\0*") => ByteOrder::Big,
            found => {
                return Err(decode_err(
                    path,
                    format!(
                        "MP header at byte {base}: expected the byte order \"II*\\0\" or \"MM\\0*\", found {:02X?}",
                        found.unwrap_or(data)
                    ),
                ))
            }
        };
        Ok(Tiff {
            data,
            order,
            base,
            path,
        })
    }

    fn err(&self, message: String) -> Error {
        decode_err(
            self.path,
            format!("MP header at byte {}: {message}", self.base),
        )
    }

    fn bytes(&self, at: usize, n: usize, what: &str) -> Result<&'a [u8]> {
        at.checked_add(n)
            .and_then(|end| self.data.get(at..end))
            .ok_or_else(|| {
                self.err(format!(
                    "{what}: {n} bytes at offset {at} run past the end of the MPF segment ({} bytes)",
                    self.data.len()
                ))
            })
    }

    fn u16(&self, at: usize, what: &str) -> Result<u16> {
        let b = self.bytes(at, 2, what)?;
        Ok(match self.order {
            ByteOrder::Little => u16::from_le_bytes([b[0], b[1]]),
            ByteOrder::Big => u16::from_be_bytes([b[0], b[1]]),
        })
    }

    fn u32(&self, at: usize, what: &str) -> Result<u32> {
        let b = self.bytes(at, 4, what)?;
        let b = [b[0], b[1], b[2], b[3]];
        Ok(match self.order {
            ByteOrder::Little => u32::from_le_bytes(b),
            ByteOrder::Big => u32::from_be_bytes(b),
        })
    }

    /// The offset of the first IFD, after checking the magic number.
    fn first_ifd(&self) -> Result<u32> {
        self.u32(4, "first IFD offset")
    }

    /// The fields of the IFD at `offset` and the offset of the next IFD (0 = none).
    fn ifd(&self, offset: u32, name: &str) -> Result<(Vec<IfdField>, u32)> {
        let at = offset as usize;
        let n = self.u16(at, &format!("{name} entry count"))?;
        let table = at + 2;
        self.bytes(table, usize::from(n) * 12 + 4, name)?;
        let mut fields = Vec::with_capacity(usize::from(n));
        for k in 0..usize::from(n) {
            let f = table + 12 * k;
            fields.push(IfdField {
                tag: self.u16(f, name)?,
                kind: self.u16(f + 2, name)?,
                count: self.u32(f + 4, name)?,
                at: f,
            });
        }
        let next = self.u32(table + 12 * usize::from(n), name)?;
        Ok((fields, next))
    }

    /// The value bytes of a field: inline when they fit in 4 bytes, else at its offset.
    fn value(&self, f: &IfdField, name: &str) -> Result<&'a [u8]> {
        let unit = match f.kind {
            1 | 2 | 6 | 7 => 1u64,
            3 | 8 => 2,
            4 | 9 | 11 => 4,
            5 | 10 | 12 => 8,
            k => return Err(self.err(format!("{name}: unknown field type {k}"))),
        };
        let size = unit * u64::from(f.count);
        if size <= 4 {
            return self.bytes(f.at + 8, size as usize, name);
        }
        let offset = self.u32(f.at + 8, name)? as usize;
        if size > self.data.len() as u64 {
            return Err(self.err(format!(
                "{name}: {} values of {unit} bytes ({size} bytes) do not fit in the MPF segment ({} bytes)",
                f.count,
                self.data.len()
            )));
        }
        self.bytes(offset, size as usize, name)
    }

    fn expect(&self, f: &IfdField, name: &str, kinds: &[u16], count: Option<u32>) -> Result<()> {
        let kind_ok = kinds.contains(&f.kind);
        let count_ok = count.is_none_or(|c| c == f.count);
        if kind_ok && count_ok {
            return Ok(());
        }
        Err(self.err(format!(
            "{name} (0x{:04X}): expected type {:?}{}, found type {} with count {}",
            f.tag,
            kinds,
            count
                .map(|c| format!(" with count {c}"))
                .unwrap_or_default(),
            f.kind,
            f.count
        )))
    }

    /// A LONG (or SHORT) field with one value.
    fn long(&self, f: &IfdField, name: &str) -> Result<u32> {
        self.expect(f, name, &[3, 4], Some(1))?;
        if f.kind == 3 {
            Ok(u32::from(self.u16(f.at + 8, name)?))
        } else {
            self.u32(f.at + 8, name)
        }
    }

    /// A RATIONAL (5) or SRATIONAL (10) field with one value, as raw words.
    fn rational(&self, f: &IfdField, name: &str, kind: u16) -> Result<RawRational> {
        self.expect(f, name, &[kind], Some(1))?;
        let off = self.u32(f.at + 8, name)? as usize;
        Ok(RawRational {
            num: self.u32(off, name)?,
            den: self.u32(off + 4, name)?,
        })
    }

    fn attributes(&self, offset: u32, name: &str) -> Result<MpAttributes> {
        let (fields, _) = self.ifd(offset, name)?;
        let mut a = MpAttributes::default();
        for f in &fields {
            match f.tag {
                TAG_INDIVIDUAL_NUM => {
                    a.individual_num = Some(self.long(f, &format!("{name}: MPIndividualNum"))?)
                }
                TAG_BASE_VIEWPOINT => {
                    a.base_viewpoint = Some(self.long(f, &format!("{name}: BaseViewpointNum"))?)
                }
                TAG_CONVERGENCE => {
                    a.convergence =
                        Some(self.rational(f, &format!("{name}: ConvergenceAngle"), 10)?)
                }
                TAG_BASELINE => {
                    a.baseline = Some(self.rational(f, &format!("{name}: BaselineLength"), 5)?)
                }
                _ => {}
            }
        }
        Ok(a)
    }
}

/// Parses an MPO file's MP index and attributes and finds its two views.
///
/// `path` names the file in errors. Nothing is decoded; see [`StereoPhoto::decode`].
pub fn parse_mpo(bytes: &[u8], path: &Path) -> Result<StereoPhoto> {
    if !bytes.starts_with(&[0xFF, 0xD8]) {
        return Err(decode_err(
            path,
            "not an MPO file: no JPEG start-of-image marker at byte 0",
        ));
    }
    let (base, data) = find_mpf(bytes, 0, bytes.len(), path)?.ok_or_else(|| {
        decode_err(
            path,
            "not an MPO file: the first picture has no MP Format (APP2 \"MPF\") segment",
        )
    })?;
    let tiff = Tiff::new(data, base, path)?;
    let index = read_mp_index(&tiff)?;
    let entries = read_mp_entries(&tiff, &index, bytes)?;
    check_entry_layout(&tiff, &entries, bytes)?;
    let attributes = read_mp_attributes(&tiff, index.next, &entries, bytes)?;
    let (l, r) = pick_views(&tiff, &entries, &attributes)?;
    let (al, ar) = (attributes[l].as_ref(), attributes[r].as_ref());
    let baseline = al
        .and_then(MpAttributes::baseline_length)
        .or_else(|| ar.and_then(MpAttributes::baseline_length));
    let convergence = al
        .and_then(MpAttributes::convergence_angle)
        .or_else(|| ar.and_then(MpAttributes::convergence_angle));
    Ok(StereoPhoto {
        left: entries[l].range.clone(),
        right: entries[r].range.clone(),
        baseline,
        convergence,
        byte_order: tiff.order,
        version: index.version,
        entries,
        attributes,
        views: (l, r),
    })
}

/// What the MP Index IFD says: the version, the image count, the raw entry table and
/// where the first image's attribute IFD is (0 = none).
struct MpIndex<'a> {
    version: Option<String>,
    count: u32,
    entry_data: &'a [u8],
    next: u32,
}

/// Reads the MP Index IFD and checks that its entry table holds `NumberOfImages`
/// entries, at least two.
fn read_mp_index<'a>(tiff: &Tiff<'a>) -> Result<MpIndex<'a>> {
    let (index, next) = tiff.ifd(tiff.first_ifd()?, "MP Index IFD")?;
    let mut version = None;
    let mut count = None;
    let mut entry_data = None;
    for f in &index {
        match f.tag {
            TAG_VERSION => {
                tiff.expect(f, "MPFVersion", &[7], Some(4))?;
                let v = tiff.value(f, "MPFVersion")?;
                version = Some(String::from_utf8_lossy(v).into_owned());
            }
            TAG_NUMBER_OF_IMAGES => count = Some(tiff.long(f, "NumberOfImages")?),
            TAG_MP_ENTRY => {
                tiff.expect(f, "MPEntry", &[7], None)?;
                entry_data = Some(tiff.value(f, "MPEntry")?);
            }
            _ => {}
        }
    }
    let count =
        count.ok_or_else(|| tiff.err("MP Index IFD has no NumberOfImages (0xB001)".into()))?;
    let entry_data =
        entry_data.ok_or_else(|| tiff.err("MP Index IFD has no MPEntry (0xB002)".into()))?;
    if u64::from(count) * 16 != entry_data.len() as u64 {
        return Err(tiff.err(format!(
            "NumberOfImages is {count}, so MPEntry should hold {} bytes, found {} bytes ({} entries)",
            u64::from(count) * 16,
            entry_data.len(),
            entry_data.len() / 16
        )));
    }
    if count < 2 {
        return Err(tiff.err(format!(
            "NumberOfImages is {count}, expected at least 2 for a stereo pair"
        )));
    }
    Ok(MpIndex {
        version,
        count,
        entry_data,
        next,
    })
}

/// Reads the 16-byte entries and places each image in the file, refusing empty
/// images, misplaced offsets and images past the end of the file.
fn read_mp_entries(tiff: &Tiff, index: &MpIndex, bytes: &[u8]) -> Result<Vec<MpEntry>> {
    let base = tiff.base;
    let entry_reader = Tiff {
        data: index.entry_data,
        order: tiff.order,
        base,
        path: tiff.path,
    };
    let mut entries = Vec::with_capacity(index.count as usize);
    for k in 0..index.count as usize {
        let name = format!("MPEntry {}", k + 1);
        let attribute = entry_reader.u32(16 * k, &name)?;
        let size = entry_reader.u32(16 * k + 4, &name)?;
        let offset = entry_reader.u32(16 * k + 8, &name)?;
        if size == 0 {
            return Err(tiff.err(format!(
                "{name}: size is 0, expected the byte count of the image"
            )));
        }
        let start = if k == 0 {
            if offset != 0 {
                return Err(tiff.err(format!(
                    "{name}: the first image's data offset must be 0, found {offset}"
                )));
            }
            0u64
        } else {
            if offset == 0 {
                return Err(tiff.err(format!(
                    "{name}: data offset 0 is reserved for the first image, expected an offset past it"
                )));
            }
            base as u64 + u64::from(offset)
        };
        let end = start + u64::from(size);
        if end > bytes.len() as u64 {
            return Err(tiff.err(format!(
                "{name}: offset {offset} and size {size} put the image at bytes {start}..{end}, past the end of the file ({} bytes)",
                bytes.len()
            )));
        }
        entries.push(MpEntry {
            attribute,
            range: start as usize..end as usize,
            offset,
        });
    }
    Ok(entries)
}

/// Refuses images that overlap or that do not start with a JPEG start-of-image marker.
fn check_entry_layout(tiff: &Tiff, entries: &[MpEntry], bytes: &[u8]) -> Result<()> {
    let mut by_start: Vec<usize> = (0..entries.len()).collect();
    by_start.sort_by_key(|&i| entries[i].range.start);
    for w in by_start.windows(2) {
        let (a, b) = (&entries[w[0]], &entries[w[1]]);
        if a.range.end > b.range.start {
            return Err(tiff.err(format!(
                "MPEntry {} (bytes {}..{}) and MPEntry {} (bytes {}..{}) overlap",
                w[0] + 1,
                a.range.start,
                a.range.end,
                w[1] + 1,
                b.range.start,
                b.range.end
            )));
        }
    }
    for (k, e) in entries.iter().enumerate() {
        let head = &bytes[e.range.start..e.range.start + 2.min(e.range.len())];
        if head != [0xFF, 0xD8] {
            return Err(tiff.err(format!(
                "MPEntry {}: expected a JPEG start-of-image marker FF D8 at byte {}, found {head:02X?}",
                k + 1,
                e.range.start
            )));
        }
    }
    Ok(())
}

/// The attributes of every entry: the first image's follow its index IFD (at `next`);
/// the other disparity images' are in their own MPF segments, whose first IFD is the
/// attribute IFD.
fn read_mp_attributes(
    tiff: &Tiff,
    next: u32,
    entries: &[MpEntry],
    bytes: &[u8],
) -> Result<Vec<Option<MpAttributes>>> {
    let path = tiff.path;
    let mut attributes = Vec::with_capacity(entries.len());
    attributes.push(if next != 0 {
        Some(tiff.attributes(next, "MP Attribute IFD of MPEntry 1")?)
    } else {
        None
    });
    for (k, e) in entries.iter().enumerate().skip(1) {
        let a = if e.type_code() == MP_TYPE_DISPARITY {
            match find_mpf(bytes, e.range.start, e.range.end, path)? {
                Some((b, d)) => {
                    let t = Tiff::new(d, b, path)?;
                    Some(t.attributes(
                        t.first_ifd()?,
                        &format!("MP Attribute IFD of MPEntry {}", k + 1),
                    )?)
                }
                None => None,
            }
        } else {
            None
        };
        attributes.push(a);
    }
    Ok(attributes)
}

/// The left and right views: the first two disparity images, in `MPIndividualNum`
/// order when every one records it, else in file order; both must be JPEG.
fn pick_views(
    tiff: &Tiff,
    entries: &[MpEntry],
    attributes: &[Option<MpAttributes>],
) -> Result<(usize, usize)> {
    let mut views: Vec<usize> = (0..entries.len())
        .filter(|&i| entries[i].type_code() == MP_TYPE_DISPARITY)
        .collect();
    if views.len() < 2 {
        let types: Vec<String> = entries
            .iter()
            .enumerate()
            .map(|(k, e)| format!("{}: {} (0x{:06X})", k + 1, e.type_name(), e.type_code()))
            .collect();
        return Err(tiff.err(format!(
            "not a stereo pair: expected 2 disparity images (MP type 0x{MP_TYPE_DISPARITY:06X}), found {}",
            types.join(", ")
        )));
    }
    let nums: Option<Vec<u32>> = views
        .iter()
        .map(|&i| attributes[i].as_ref().and_then(|a| a.individual_num))
        .collect();
    if let Some(nums) = nums {
        let mut order: Vec<(u32, usize)> = nums.into_iter().zip(views.iter().copied()).collect();
        order.sort();
        views = order.into_iter().map(|(_, i)| i).collect();
    }
    let (l, r) = (views[0], views[1]);
    for &i in &[l, r] {
        if entries[i].attribute >> 24 & 0x7 != 0 {
            return Err(tiff.err(format!(
                "MPEntry {}: image data format {} is not JPEG (0)",
                i + 1,
                entries[i].attribute >> 24 & 0x7
            )));
        }
    }
    Ok((l, r))
}

/// How the two views share one picture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SbsLayout {
    /// Side by side, left view on the left half (parallel viewing).
    Parallel,
    /// Side by side, right view on the left half (cross-eyed viewing; `.jps`).
    Cross,
    /// Left view on top, right view below.
    OverUnder,
}

impl SbsLayout {
    fn describe(self) -> &'static str {
        match self {
            SbsLayout::Parallel => "side by side, parallel (left view on the left half)",
            SbsLayout::Cross => "side by side, cross-eyed (left view on the right half)",
            SbsLayout::OverUnder => "over-under (left view on top)",
        }
    }
}

impl std::str::FromStr for SbsLayout {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "parallel" => Ok(SbsLayout::Parallel),
            "cross" => Ok(SbsLayout::Cross),
            "over-under" | "overunder" => Ok(SbsLayout::OverUnder),
            _ => Err(Error::invalid(
                format!("layout '{s}'"),
                "expected parallel, cross or over-under",
            )),
        }
    }
}

/// Cuts a side-by-side or over-under picture into its (left, right) views.
///
/// An odd width (side by side) or odd height (over-under) is refused: the two halves
/// would differ by a column or a row.
pub fn split_sbs(img: &GrayImage, layout: SbsLayout) -> Result<(GrayImage, GrayImage)> {
    let (w, h) = (img.width(), img.height());
    let what = format!("{} picture {w}x{h}", layout.describe());
    let (a, b) = match layout {
        SbsLayout::Parallel | SbsLayout::Cross => {
            if w % 2 != 0 {
                return Err(Error::invalid(
                    what,
                    format!("expected an even width so that both halves are the same size, found {w} px"),
                ));
            }
            check_size(&what, (w / 2) as u64, h as u64)?;
            (img.crop(0, 0, w / 2, h), img.crop(w / 2, 0, w / 2, h))
        }
        SbsLayout::OverUnder => {
            if h % 2 != 0 {
                return Err(Error::invalid(
                    what,
                    format!("expected an even height so that both halves are the same size, found {h} px"),
                ));
            }
            check_size(&what, w as u64, (h / 2) as u64)?;
            (img.crop(0, 0, w, h / 2), img.crop(0, h / 2, w, h / 2))
        }
    };
    Ok(match layout {
        SbsLayout::Cross => (b, a),
        _ => (a, b),
    })
}

/// Where a stereo photograph's two views came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StereoKind {
    /// An MPO file's first two frames.
    Mpo,
    /// One picture cut into two views.
    Split(SbsLayout),
}

/// A stereo photograph read from one file: the pair, and what the file said.
pub struct StereoPicture {
    /// The views. `left_bytes` holds the first MPO frame (its EXIF gives the focal
    /// length); it is empty for split pictures, whose EXIF describes the joined
    /// picture and not either half.
    pub pair: LoadedPair,
    /// The baseline the file records (MPO `BaselineLength`), if any.
    pub baseline: Option<Length>,
    /// The convergence angle the file records (MPO `ConvergenceAngle`), if any.
    pub convergence: Option<Angle>,
    /// Where the views came from.
    pub kind: StereoKind,
    /// One line for users: the format, the views chosen, the attributes found.
    pub description: String,
}

impl std::fmt::Debug for StereoPicture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StereoPicture")
            .field("left", &self.pair.left)
            .field("right", &self.pair.right)
            .field("left_bytes", &self.pair.left_bytes.len())
            .field("baseline", &self.baseline)
            .field("convergence", &self.convergence)
            .field("kind", &self.kind)
            .field("description", &self.description)
            .finish()
    }
}

/// Reads a stereo photograph from one file.
///
/// With `layout`, the picture is split as asked (an MPO file is refused: it already
/// holds two views). Without, an MPO is recognised by its APP2 `MPF` segment (whatever
/// its name), and a `.jps` file is split cross-eyed; anything else is refused with a
/// message saying what to give.
pub fn load_stereo_photo(path: &Path, layout: Option<SbsLayout>) -> Result<StereoPicture> {
    let bytes =
        crate::io::read_input(path, crate::io::MAX_PICTURE_FILE_BYTES, "stereo photograph")?;
    decode_stereo_photo(&bytes, path, layout)
}

/// [`load_stereo_photo`] of a file already in memory (e.g. uploaded); `path` names it
/// in messages and its extension tells a `.jps`.
pub fn decode_stereo_photo(
    bytes: &[u8],
    path: &Path,
    layout: Option<SbsLayout>,
) -> Result<StereoPicture> {
    let is_mpo = has_mpf_segment(bytes);
    let jps = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("jps"));
    let layout = match layout {
        Some(l) => {
            if is_mpo && parse_mpo(bytes, path).is_ok() {
                return Err(Error::input_err(
                    Input::Layout,
                    Message::new()
                        .text(format!(
                            "{}: an MPO file already holds two views; a layout (",
                            path.display()
                        ))
                        .how(Input::Layout)
                        .text(") is for a single side-by-side or over-under picture"),
                ));
            }
            l
        }
        None if is_mpo => {
            let photo = parse_mpo(bytes, path)?;
            let (left, right) = photo.decode(bytes, path)?;
            let description = photo.description();
            return Ok(StereoPicture {
                pair: LoadedPair {
                    left,
                    right,
                    left_bytes: bytes[photo.left.clone()].to_vec(),
                    right_bytes: bytes[photo.right.clone()].to_vec(),
                },
                baseline: photo.baseline,
                convergence: photo.convergence,
                kind: StereoKind::Mpo,
                description,
            });
        }
        None if jps => SbsLayout::Cross,
        None => {
            return Err(Error::input_err(
                Input::Layout,
                Message::new()
                    .text(format!(
                        "{}: one picture that is neither an MPO file (no MP Format APP2 segment) nor a .jps: give the right picture too, or ",
                        path.display()
                    ))
                    .how(Input::Layout)
                    .text(" for a side-by-side or over-under picture"),
            ))
        }
    };
    let img = decode_gray(bytes, path)?;
    let (left, right) = split_sbs(&img, layout)?;
    Ok(StereoPicture {
        description: format!(
            "{}{}: {}x{} views",
            layout.describe(),
            if jps { " (.jps)" } else { "" },
            left.width(),
            left.height()
        ),
        pair: LoadedPair {
            left,
            right,
            left_bytes: Vec::new(),
            right_bytes: Vec::new(),
        },
        baseline: None,
        convergence: None,
        kind: StereoKind::Split(layout),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A minimal MPO-like header: SOI, an APP2 MPF segment holding `tiff`, then `rest`.
    fn with_app2(tiff: &[u8], rest: &[u8]) -> Vec<u8> {
        let mut b = vec![0xFF, 0xD8, 0xFF, 0xE2];
        b.extend_from_slice(&((tiff.len() + 6) as u16).to_be_bytes());
        b.extend_from_slice(b"MPF\0");
        b.extend_from_slice(tiff);
        b.extend_from_slice(rest);
        b
    }

    #[test]
    fn the_mpf_segment_is_found_after_other_segments() {
        let mut b = vec![0xFF, 0xD8, 0xFF, 0xE1, 0x00, 0x06, b'E', b'x', 0, 0];
        b.extend_from_slice(&with_app2(b"MM\0*\0\0\0\x08", &[0xFF, 0xD9])[2..]);
        let (base, data) = find_mpf(&b, 0, b.len(), Path::new("x")).unwrap().unwrap();
        assert_eq!(base, 18);
        assert_eq!(data, b"MM\0*\0\0\0\x08");
        assert!(has_mpf_segment(&b));
        // Image data before any MPF segment: none.
        let sos = [0xFF, 0xD8, 0xFF, 0xDA, 0x00, 0x02, 0xFF, 0xD9];
        assert!(find_mpf(&sos, 0, sos.len(), Path::new("x"))
            .unwrap()
            .is_none());
        // A segment of length 1 is broken.
        let bad = [0xFF, 0xD8, 0xFF, 0xE0, 0x00, 0x01, 0, 0];
        let e = find_mpf(&bad, 0, bad.len(), Path::new("x")).unwrap_err();
        assert!(e.to_string().contains("length 1"), "{e}");
    }

    #[test]
    fn tiff_reads_both_byte_orders_and_checks_bounds() {
        let p = Path::new("x");
        let le = Tiff::new(b"II*\0\x08\0\0\0", 0, p).unwrap();
        let be = Tiff::new(b"MM\0*\0\0\0\x08", 0, p).unwrap();
        assert_eq!(le.first_ifd().unwrap(), 8);
        assert_eq!(be.first_ifd().unwrap(), 8);
        assert_eq!(be.u16(2, "magic").unwrap(), 42);
        assert_eq!(le.u16(2, "magic").unwrap(), 42);
        let e = le.u32(6, "field").unwrap_err().to_string();
        assert!(e.contains("field") && e.contains("past the end"), "{e}");
        assert!(le.bytes(usize::MAX, 4, "x").is_err());
        assert!(le.ifd(8, "IFD").is_err());
        assert!(Tiff::new(b"MM\0", 0, p).is_err());
    }

    #[test]
    fn an_ifd_whose_entries_run_past_the_segment_is_refused() {
        // 0xFFFF entries announced, none there.
        let tiff = b"MM\0*\0\0\0\x08\xFF\xFF";
        let b = with_app2(tiff, &[0xFF, 0xD9]);
        let e = parse_mpo(&b, Path::new("f.mpo")).unwrap_err().to_string();
        assert!(
            e.contains("MP Index IFD") && e.contains("past the end"),
            "{e}"
        );
    }

    #[test]
    fn rationals_all_ones_mean_unknown() {
        let unknown = RawRational {
            num: u32::MAX,
            den: u32::MAX,
        };
        let a = MpAttributes {
            baseline: Some(unknown),
            convergence: Some(unknown),
            ..MpAttributes::default()
        };
        assert_eq!(a.baseline_length(), None);
        assert_eq!(a.convergence_angle(), None);
        let a = MpAttributes {
            baseline: Some(RawRational { num: 35, den: 1000 }),
            convergence: Some(RawRational {
                num: (-3i32) as u32,
                den: 2,
            }),
            ..MpAttributes::default()
        };
        assert!((a.baseline_length().unwrap().mm() - 35.0).abs() < 1e-12);
        assert!((a.convergence_angle().unwrap().deg() + 1.5).abs() < 1e-12);
    }

    #[test]
    fn layouts_parse_and_halves_are_exact() {
        assert_eq!("cross".parse::<SbsLayout>().unwrap(), SbsLayout::Cross);
        assert_eq!(
            "Over-Under".parse::<SbsLayout>().unwrap(),
            SbsLayout::OverUnder
        );
        assert!("diagonal".parse::<SbsLayout>().is_err());
        let img = GrayImage::from_fn(4, 2, |x, y| (10 * y + x) as f32);
        let (l, r) = split_sbs(&img, SbsLayout::Parallel).unwrap();
        assert_eq!(l.as_slice(), &[0.0, 1.0, 10.0, 11.0]);
        assert_eq!(r.as_slice(), &[2.0, 3.0, 12.0, 13.0]);
        let (l, r) = split_sbs(&img, SbsLayout::OverUnder).unwrap();
        assert_eq!(l.as_slice(), &[0.0, 1.0, 2.0, 3.0]);
        assert_eq!(r.as_slice(), &[10.0, 11.0, 12.0, 13.0]);
    }
}
