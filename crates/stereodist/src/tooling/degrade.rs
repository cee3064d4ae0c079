//! What a real camera does to a rendered picture, for tests and benchmarks that must
//! hold on more than clean renders.

use crate::GrayImage;

/// `image` blurred by a Gaussian of `sigma_px` (defocus, motion), edges clamped;
/// `sigma_px ≤ 0` leaves it as it is. Renders are sharp to the pixel, which flatters
/// every matcher, so the tests that vary blur and the calibration renders use this.
pub fn blur(image: &GrayImage, sigma_px: f64) -> GrayImage {
    if sigma_px <= 0.0 {
        return image.clone();
    }
    let r = (3.0 * sigma_px).ceil() as i64;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma_px * sigma_px)).exp())
        .collect();
    let sum: f64 = k.iter().sum();
    let (w, h) = (image.width() as i64, image.height() as i64);
    let pass = |src: &GrayImage, dx: i64, dy: i64| {
        GrayImage::from_fn(w as usize, h as usize, |x, y| {
            let mut acc = 0.0;
            for (j, kv) in k.iter().enumerate() {
                let o = j as i64 - r;
                let xs = (x as i64 + o * dx).clamp(0, w - 1) as usize;
                let ys = (y as i64 + o * dy).clamp(0, h - 1) as usize;
                acc += kv * src.get(xs, ys) as f64;
            }
            (acc / sum) as f32
        })
    };
    pass(&pass(image, 1, 0), 0, 1)
}
