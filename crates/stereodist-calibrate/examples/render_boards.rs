//! Writes the rendered chessboard pairs of the benchmark (`bench/calibrate_vs_opencv.py`)
//! and their true rig: `OUT/left01.png`, `OUT/right01.png`, …, `OUT/truth.yml` (OpenCV
//! FileStorage, T in metres).
//!
//!     cargo run --release -p stereodist-calibrate --example render_boards -- OUT [PAIRS] [SCALE] [pinhole|fisheye]

use stereodist::calib::{DistortionModel, Keys, TranslationUnit};
use stereodist::StereoCalibration;
use stereodist_calibrate::synthetic::{
    example_fisheye_rig, example_rig, render_pairs, RenderBoard,
};
use stereodist_calibrate::to_opencv_yaml;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = std::path::PathBuf::from(
        args.get(1)
            .ok_or("usage: render_boards OUT [PAIRS] [SCALE] [pinhole|fisheye]")?,
    );
    let n: usize = args.get(2).map_or(Ok(14), |s| s.parse())?;
    let scale: f64 = args.get(3).map_or(Ok(1.0), |s| s.parse())?;
    std::fs::create_dir_all(&out)?;
    let (rig, model) = match args.get(4).map_or("pinhole", String::as_str) {
        "pinhole" => (example_rig(scale), DistortionModel::BrownConrady),
        "fisheye" => (example_fisheye_rig(scale), DistortionModel::Equidistant),
        m => return Err(format!("lens model '{m}': expected pinhole or fisheye").into()),
    };
    let board = RenderBoard {
        long: 9,
        short: 6,
        square_m: 0.04,
    };
    let pairs = render_pairs(&rig, &board, n, 35.0, 2.0, 11);
    for (i, (l, r)) in pairs.iter().enumerate() {
        l.save_png(&out.join(format!("left{:02}.png", i + 1)))?;
        r.save_png(&out.join(format!("right{:02}.png", i + 1)))?;
    }
    let k = |c: &stereodist::Intrinsics| [[c.fx, 0.0, c.cx], [0.0, c.fy, c.cy], [0.0, 0.0, 1.0]];
    let m = |r: &nalgebra::Matrix3<f64>| {
        [
            [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
            [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
            [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
        ]
    };
    let truth = StereoCalibration {
        width: rig.width,
        height: rig.height,
        k1: k(&rig.left.k),
        d1: rig.left.dist.coefficients(),
        k2: k(&rig.right.k),
        d2: rig.right.dist.coefficients(),
        model,
        r: m(&rig.r),
        t: [rig.t.x, rig.t.y, rig.t.z],
        unit: TranslationUnit::Metres,
        rectified: None,
        source: "rendered".into(),
        keys: Keys::default(),
    };
    std::fs::write(out.join("truth.yml"), to_opencv_yaml(&truth, 0.0))?;
    println!(
        "{} pairs {}x{} px, board 9x6 inner corners, square 40mm: {}",
        pairs.len(),
        rig.width,
        rig.height,
        out.display()
    );
    Ok(())
}
