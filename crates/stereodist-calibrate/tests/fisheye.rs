//! The fisheye model on renders through equidistant lenses of known truth (120° across
//! the picture): the parameters recovered and covered by their σ, the pictures
//! rectified with the calibration read back from its YAML and TOML files row-aligned,
//! and the files saying their model.

use std::path::Path;
use std::sync::OnceLock;
use stereodist::calib::{parse_stereo_calib, rectification_of, DistortionModel};
use stereodist::find_chessboard;
use stereodist_calibrate::synthetic::{example_fisheye_rig, render_pairs, RenderBoard, TrueRig};
use stereodist_calibrate::{
    calibrate, match_numbering, to_opencv_yaml, Board, Calibration, LensModel, Options, ViewCorners,
};

const BOARD: RenderBoard = RenderBoard {
    long: 9,
    short: 6,
    square_m: 0.04,
};

fn board() -> Board {
    Board {
        cols: 9,
        rows: 6,
        square_m: BOARD.square_m,
    }
}

type Pairs = Vec<(stereodist::GrayImage, stereodist::GrayImage)>;

/// 10 pairs at three quarters of the size (960×600), their corners and the
/// calibration, made once for all tests.
fn fixture() -> &'static (TrueRig, Pairs, Calibration) {
    static V: OnceLock<(TrueRig, Pairs, Calibration)> = OnceLock::new();
    V.get_or_init(|| {
        let rig = example_fisheye_rig(0.75);
        let pairs = render_pairs(&rig, &BOARD, 10, 35.0, 2.0, 7);
        assert_eq!(pairs.len(), 10);
        let views: Vec<ViewCorners> = pairs
            .iter()
            .enumerate()
            .map(|(i, (l, r))| {
                let cl = find_chessboard(l, 9, 6).ok();
                let cr = find_chessboard(r, 9, 6).ok();
                let cr = match (&cl, cr) {
                    (Some(l), Some(r)) => Some(match_numbering(l, &r, 9, 6)),
                    (_, r) => r,
                };
                ViewCorners {
                    names: vec![format!("left{i}"), format!("right{i}")],
                    corners: vec![cl, cr],
                    ids: Vec::new(),
                }
            })
            .collect();
        let options = Options {
            model: LensModel::Fisheye,
            drop_outliers: true,
        };
        let cal = calibrate(&views, &board(), rig.width, rig.height, &options).unwrap();
        (rig, pairs, cal)
    })
}

fn angle_deg(a: &[[f64; 3]; 3], b: &nalgebra::Matrix3<f64>) -> f64 {
    let a = nalgebra::Matrix3::from_fn(|i, j| a[i][j]);
    let r = a * b.transpose();
    ((r.trace() - 1.0) / 2.0)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn a_rendered_fisheye_rig_is_recovered_within_its_reported_sigma() {
    let (rig, _, cal) = fixture();
    println!("{}", cal.summary());
    assert_eq!(cal.model, LensModel::Fisheye);
    let used = cal
        .views
        .iter()
        .filter(|v| v.rms_total_px.is_finite() && !v.outlier)
        .count();
    assert!(used >= 9, "{used} of 10 views used");
    let mut report = String::new();
    let mut worst_z: f64 = 0.0;
    for (cam, truth) in cal.cameras.iter().zip([&rig.left, &rig.right]) {
        assert_eq!(cam.names, ["fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"]);
        let d = truth.dist.coefficients();
        let t = [
            truth.k.fx, truth.k.fy, truth.k.cx, truth.k.cy, d[0], d[1], d[2], d[3],
        ];
        for (i, truth_i) in t.iter().enumerate() {
            let e = cam.params[i] - truth_i;
            let z = e / cam.sigma[i];
            report += &format!(
                "{}: error {e:.6} sigma {:.6} ({z:+.2})\n",
                cam.names[i], cam.sigma[i]
            );
            worst_z = worst_z.max(z.abs());
        }
        // At 960×600 (f ≈ 450 px), the boards covering 30 % of the picture: fx within
        // 0.04 %, the principal point within 0.35 px (measured 0.031 %, 0.24 px).
        assert!(((cam.params[0] - t[0]) / t[0]).abs() < 4e-4, "{report}");
        assert!(
            (cam.params[2] - t[2]).abs() < 0.35 && (cam.params[3] - t[3]).abs() < 0.35,
            "{report}"
        );
        assert_eq!(cam.distortion().len(), 4);
    }
    let st = cal.stereo.as_ref().unwrap();
    let b = rig.t.norm();
    let eb = st.baseline_m - b;
    let er = angle_deg(&st.r, &rig.r);
    let sr = st
        .sigma_rotation_deg
        .iter()
        .map(|s| s * s)
        .sum::<f64>()
        .sqrt();
    report += &format!(
        "baseline error {eb:.6} m ({:.4} %) sigma {:.6}; rotation error {er:.4}° sigma {sr:.4}°\n",
        100.0 * eb / b,
        st.sigma_baseline_m
    );
    println!("{report}");
    // The σ cover the errors: 16 camera parameters, none beyond 3 σ (measured 1.8 σ).
    assert!(worst_z < 3.0, "{report}");
    // Measured 0.004 % (0.1 σ) and 0.030° (1.6 σ).
    assert!(
        eb.abs() < 3.0 * st.sigma_baseline_m && (eb / b).abs() < 1e-4,
        "{report}"
    );
    assert!(er < 3.0 * sr && er < 0.045, "{report}");
    // Measured 0.068 px.
    assert!(cal.rms_px < 0.08, "{}", cal.rms_px);
}

#[test]
fn the_fisheye_files_say_their_model_and_rectify_to_aligned_rows() {
    let (rig, pairs, cal) = fixture();
    let stereo = cal.to_stereo("test").unwrap();
    assert_eq!(stereo.model, DistortionModel::Equidistant);
    let yaml = to_opencv_yaml(&stereo, cal.rms_px);
    assert!(yaml.contains("fisheye_model: 1\n"), "{yaml}");
    assert!(
        yaml.contains("D1: !!opencv-matrix\n   rows: 4\n   cols: 1\n"),
        "{yaml}"
    );
    let from_yaml = parse_stereo_calib(&yaml, Path::new("stereo.yml")).unwrap();
    let from_toml = parse_stereo_calib(&stereo.to_toml(), Path::new("rig.toml")).unwrap();
    for back in [&from_yaml, &from_toml] {
        assert_eq!(back.model, DistortionModel::Equidistant);
        assert_eq!(back.d1, stereo.d1);
        assert_eq!(back.d2, stereo.d2);
        assert_eq!(back.k1, stereo.k1);
        assert_eq!(back.t, stereo.t);
    }
    // Without its model key the same file is read as Brown–Conrady: a different lens.
    let unmarked = yaml
        .replace("fisheye_model: 1\n", "")
        .replace("distortion_model: \"equidistant\"\n", "");
    let wrong = parse_stereo_calib(&unmarked, Path::new("stereo.yml")).unwrap();
    assert_eq!(wrong.model, DistortionModel::BrownConrady);

    let rect = rectification_of(&from_yaml, rig.width, rig.height).unwrap();
    let mut all = Vec::new();
    let mut report = String::new();
    for (i, (l, r)) in pairs.iter().enumerate() {
        let (lr, rr) = rect.rectify_pair(l, r);
        let (Ok(cl), Ok(cr)) = (find_chessboard(&lr, 9, 6), find_chessboard(&rr, 9, 6)) else {
            report += &format!("pair {i}: board not found after rectification\n");
            continue;
        };
        let cr = match_numbering(&cl, &cr, 9, 6);
        let dy: Vec<f64> = cl.iter().zip(&cr).map(|(a, b)| a[1] - b[1]).collect();
        report += &format!("pair {i}: dy RMS {:.3} px\n", rms(&dy));
        all.extend(dy);
    }
    let total = rms(&all);
    println!(
        "{report}rectified rows: {total:.4} px RMS over {} corners",
        all.len()
    );
    // The rectified pictures keep the central 94° of the 120° lens: boards near the
    // edges leave them (4 of 10 here).
    assert!(all.len() >= 6 * 54, "{report}");
    // Measured 0.059 px.
    assert!(total <= 0.075, "{report}{total}");
}
