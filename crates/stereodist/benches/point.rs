//! Speed of one point measurement and of decoding, on synthetic pictures so the
//! figures do not depend on the shared data being present.
//!
//! `cargo bench -p stereodist --bench point`

use std::hint::black_box;
use stereodist::{
    decode_gray, match_point, measure_points, render_demo, Cost, GrayImage, LeftPx, MatchOptions,
    MeasureOptions,
};

fn main() {
    divan::main();
}

/// A band-limited random texture shifted by `d` px between the two pictures.
fn pair(width: usize, height: usize, d: f64) -> (GrayImage, GrayImage) {
    let mut s = 0x1234_5678_u64;
    let mut next = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let waves: Vec<(f64, f64, f64, f64)> = (0..24)
        .map(|_| {
            let period = 3.0 + 25.0 * next();
            let a = std::f64::consts::PI * next();
            (
                a.cos() / period,
                a.sin() / period,
                5.0 + 8.0 * next(),
                std::f64::consts::TAU * next(),
            )
        })
        .collect();
    let t = |x: f64, y: f64| -> f32 {
        (128.0
            + waves
                .iter()
                .map(|&(fx, fy, a, p)| a * (std::f64::consts::TAU * (fx * x + fy * y) + p).sin())
                .sum::<f64>()
                * 0.8) as f32
    };
    (
        GrayImage::from_fn(width, height, |x, y| t(x as f64, y as f64)),
        GrayImage::from_fn(width, height, |x, y| t(x as f64 + d, y as f64)),
    )
}

/// The target: 31×31 window, 256 disparities, all checks on (vertical search,
/// back-match, refinement), one core.
#[divan::bench(args = [Cost::Zncc, Cost::Sad, Cost::Census])]
fn point_31px_256disp(bencher: divan::Bencher, cost: Cost) {
    let (l, r) = pair(800, 200, 57.3);
    let opts = MatchOptions {
        cost,
        window: Some(31),
        max_disp: 256,
        min_disp: 0,
        ..MatchOptions::default()
    };
    bencher.bench(|| {
        match_point(
            black_box(&l),
            black_box(&r),
            LeftPx::new(500.0, 100.0),
            &opts,
        )
        .unwrap()
    });
}

/// The peer's setting (`peer_opencv.py points`: 15 px window, 128 disparities), for the
/// side-by-side time per point; ours still runs every check.
#[divan::bench]
fn point_15px_128disp_zncc(bencher: divan::Bencher) {
    let (l, r) = pair(800, 200, 57.3);
    let opts = MatchOptions {
        window: Some(15),
        max_disp: 128,
        ..MatchOptions::default()
    };
    bencher.bench(|| {
        match_point(
            black_box(&l),
            black_box(&r),
            LeftPx::new(500.0, 100.0),
            &opts,
        )
        .unwrap()
    });
}

/// The default: the window chosen per point.
#[divan::bench]
fn point_adaptive_window(bencher: divan::Bencher) {
    let (l, r) = pair(800, 200, 57.3);
    let opts = MatchOptions::default();
    bencher.bench(|| {
        match_point(
            black_box(&l),
            black_box(&r),
            LeftPx::new(500.0, 100.0),
            &opts,
        )
        .unwrap()
    });
}

/// What `measure --points` does by default (`auto`: the window chosen per point, every
/// check, the dense map) on 400 points spread over the 1600×1000 demo scene at a 0.5 m
/// baseline — sky, ground, backdrop, poles and boards, as a user's points land — with
/// the search range the command estimates for it (0..182 px). The time per point is
/// this divided by 400; `one_core` is the per-core figure, `all_cores` what
/// the command gets.
#[divan::bench(args = ["one_core", "all_cores"], sample_count = 5)]
fn points_400_auto_demo(bencher: divan::Bencher, cores: &str) {
    let pair = render_demo(0.5).unwrap();
    let points: Vec<LeftPx> = (0..400)
        .map(|i| LeftPx::new(40.0 + (i % 20) as f64 * 80.0, 40.0 + (i / 20) as f64 * 48.0))
        .collect();
    let mut opts = MeasureOptions::default();
    opts.matching.max_disp = 182;
    let threads = if cores == "one_core" { 1 } else { 0 };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    bencher.bench(|| {
        pool.install(|| measure_points(&pair.left, &pair.right, &pair.rig, &points, &opts).unwrap())
    });
}

fn jpeg_12mp() -> Vec<u8> {
    let (l, _) = pair(4000, 3000, 0.0);
    let rgb = image::RgbImage::from_fn(4000, 3000, |x, y| {
        let v = l.get(x as usize, y as usize) as u8;
        image::Rgb([v, v.wrapping_add(30), v / 2])
    });
    let mut bytes = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, 90)
        .encode_image(&rgb)
        .unwrap();
    bytes
}

/// Our decode (header check, decode, grey) against the image crate's decode alone.
#[divan::bench(sample_count = 10)]
fn decode_12mp_jpeg_stereodist(bencher: divan::Bencher) {
    let bytes = jpeg_12mp();
    bencher.bench(|| decode_gray(black_box(&bytes), std::path::Path::new("bench.jpg")).unwrap());
}

#[divan::bench(sample_count = 10)]
fn decode_12mp_jpeg_image_crate(bencher: divan::Bencher) {
    let bytes = jpeg_12mp();
    bencher.bench(|| image::load_from_memory(black_box(&bytes)).unwrap());
}
