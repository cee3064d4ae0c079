//! Calibrations of rendered pairs whose rig is known: the parameters recovered, the
//! reported σ covering the errors, a disturbed view found as an outlier, one camera
//! alone, and the errors for too few views. Smaller pictures (960×600, f ≈ 750 px) and
//! 8 pairs keep the tests fast; the full-size experiment is `bench/calibrate_vs_opencv.py`.

use std::sync::OnceLock;
use stereodist::find_chessboard;
use stereodist_calibrate::synthetic::{example_rig, render_pairs, RenderBoard, TrueRig};
use stereodist_calibrate::{calibrate, match_numbering, Board, LensModel, Options, ViewCorners};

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

/// The rig and the corners of 8 rendered pairs, found once for all tests.
fn views() -> &'static (TrueRig, Vec<ViewCorners>) {
    static V: OnceLock<(TrueRig, Vec<ViewCorners>)> = OnceLock::new();
    V.get_or_init(|| {
        let rig = example_rig(0.75);
        let pairs = render_pairs(&rig, &BOARD, 8, 35.0, 2.0, 5);
        assert_eq!(pairs.len(), 8);
        let views = pairs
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
        (rig, views)
    })
}

fn options() -> Options {
    Options {
        model: LensModel::Pinhole { k3: false },
        drop_outliers: true,
    }
}

fn angle_deg(a: &[[f64; 3]; 3], b: &nalgebra::Matrix3<f64>) -> f64 {
    let a = nalgebra::Matrix3::from_fn(|i, j| a[i][j]);
    let r = a * b.transpose();
    ((r.trace() - 1.0) / 2.0)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

#[test]
fn a_rendered_rig_is_recovered_within_its_reported_sigma() {
    let (rig, views) = views();
    let found = views
        .iter()
        .flat_map(|v| &v.corners)
        .filter(|c| c.is_some())
        .count();
    assert!(found >= 15, "{found} of 16 boards found");
    let cal = calibrate(views, &board(), rig.width, rig.height, &options()).unwrap();
    println!("{}", cal.summary());
    assert!(cal.views.iter().all(|v| !v.outlier));
    let mut report = String::new();
    let mut worst_z: f64 = 0.0;
    for (cam, truth) in cal.cameras.iter().zip([&rig.left, &rig.right]) {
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
        // At three quarters of the size, the boards covering a quarter of the
        // picture: fx within 0.07 %, the principal point within 0.7 px, k1 within 0.001
        // (measured 0.047 %, 0.40 px, 0.00003).
        assert!(((cam.params[0] - t[0]) / t[0]).abs() < 7e-4, "{report}");
        assert!(
            (cam.params[2] - t[2]).abs() < 0.7 && (cam.params[3] - t[3]).abs() < 0.7,
            "{report}"
        );
        assert!((cam.params[4] - t[4]).abs() < 1e-3, "{report}");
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
        "baseline error {eb:.6} m sigma {:.6}; rotation error {er:.4}° sigma {sr:.4}°\n",
        st.sigma_baseline_m
    );
    println!("{report}");
    // The σ cover the errors: 16 parameters, none beyond 3 σ.
    assert!(worst_z < 3.0, "{report}");
    // Measured 0.032 % (1.3 σ) and 0.038° (0.8 σ).
    assert!(
        eb.abs() < 3.0 * st.sigma_baseline_m && (eb / b).abs() < 6e-4,
        "{report}"
    );
    assert!(er < 3.0 * sr && er < 0.07, "{report}");
    // A good calibration of a picture this size: well below 0.2 px.
    assert!(cal.rms_px < 0.1, "{}", cal.rms_px);
}

#[test]
fn a_view_whose_corners_were_disturbed_is_found_and_left_out() {
    let (rig, views) = views();
    let mut views = views.clone();
    // A board that moved between the two exposures: the right corners shifted by 2 px.
    if let Some(c) = views[3].corners[1].as_mut() {
        for p in c.iter_mut() {
            p[0] += 2.0;
            p[1] -= 1.0;
        }
    }
    let cal = calibrate(&views, &board(), rig.width, rig.height, &options()).unwrap();
    let out: Vec<&str> = cal
        .views
        .iter()
        .filter(|v| v.outlier)
        .map(|v| v.name.as_str())
        .collect();
    assert_eq!(out, ["left3 + right3"]);
    assert!(cal.summary().contains("OUTLIER"));
    assert!(cal
        .warnings()
        .iter()
        .any(|w| w.contains("left3 + right3 left out")));
    assert!(cal.rms_px < 0.1);
    assert_eq!(cal.worst_views(1)[0].name, "left3 + right3");
    // Kept when asked: the fit absorbs it and is worse.
    let kept = calibrate(
        &views,
        &board(),
        rig.width,
        rig.height,
        &Options {
            drop_outliers: false,
            ..options()
        },
    )
    .unwrap();
    assert!(
        kept.rms_px > 2.0 * cal.rms_px,
        "{} vs {}",
        kept.rms_px,
        cal.rms_px
    );
}

#[test]
fn one_camera_alone_is_calibrated_too() {
    let (rig, views) = views();
    let mono: Vec<ViewCorners> = views
        .iter()
        .map(|v| ViewCorners {
            names: vec![v.names[0].clone()],
            corners: vec![v.corners[0].clone()],
            ids: Vec::new(),
        })
        .collect();
    let cal = calibrate(&mono, &board(), rig.width, rig.height, &options()).unwrap();
    assert!(cal.stereo.is_none());
    let c = &cal.cameras[0];
    assert!(
        ((c.params[0] - rig.left.k.fx) / rig.left.k.fx).abs() < 1e-3,
        "{}",
        cal.summary()
    );
    assert!(cal.summary().starts_with("model: pinhole"));
    assert!(cal.to_stereo("x").is_err());
}

#[test]
fn fewer_than_three_views_is_a_clear_error() {
    let (rig, views) = views();
    let mut two = views[..2].to_vec();
    two.push(ViewCorners {
        names: vec!["left9".into(), "right9".into()],
        corners: vec![views[2].corners[0].clone(), None],
        ids: Vec::new(),
    });
    let e = calibrate(&two, &board(), rig.width, rig.height, &options())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("too few usable views: 2 pairs") && e.contains("at least 3"),
        "{e}"
    );
    let mut wrong = views.clone();
    wrong[0].corners[0].as_mut().unwrap().pop();
    let e = calibrate(&wrong, &board(), rig.width, rig.height, &options())
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("left0: expected 54 corners, found 53"), "{e}");
}
