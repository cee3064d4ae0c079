//! Shared test helpers.

use image::codecs::jpeg::JpegEncoder;
use image::ExtendedColorType;
use std::path::{Path, PathBuf};
use stereodist::{decode_gray, GrayImage};

/// `../shared/data` beside the project root. In CI (`CI` set) its absence fails the
/// test; elsewhere the test is skipped with a printed notice.
pub fn data_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    if dir.join("MANIFEST.md").exists() {
        return Some(dir);
    }
    if std::env::var_os("CI").is_some() {
        panic!("{} is missing; CI must have ../shared/data", dir.display());
    }
    eprintln!(
        "notice: {} not found, skipping a test that needs the shared data",
        dir.display()
    );
    None
}

/// A small deterministic generator (SplitMix64) so seeded picks are reproducible
/// without pulling in a random-number crate.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

pub use stereodist::tooling::blur;

/// The picture saved as a JPEG of quality `q` and decoded again by the library.
pub fn jpeg(img: &GrayImage, q: u8) -> GrayImage {
    let luma = img.to_luma8();
    let mut bytes = Vec::new();
    JpegEncoder::new_with_quality(&mut bytes, q)
        .encode(
            luma.as_raw(),
            luma.width(),
            luma.height(),
            ExtendedColorType::L8,
        )
        .unwrap();
    decode_gray(&bytes, Path::new("test.jpg")).unwrap()
}
