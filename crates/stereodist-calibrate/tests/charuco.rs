//! ChArUco boards drawn to OpenCV's layout by the crate's renderer: the detector's ids
//! and corners against the truth, no markers where there are none, and calibrations
//! from views that show part of the board.

use nalgebra::Vector3;
use std::sync::OnceLock;
use stereodist::calib::charuco::{find_charuco, CharucoBoard, Dictionary};
use stereodist::rectify::to_pixel;
use stereodist_calibrate::synthetic::{
    charuco_poses, example_rig, render_charuco_pairs, render_pairs, RenderBoard, Rng, TrueCamera,
    TrueRig,
};
use stereodist_calibrate::{
    calibrate, charuco_index, charuco_inner_board, LensModel, Options, ViewCorners,
};

fn board(dict: &str) -> CharucoBoard {
    let d: Dictionary = dict.parse().unwrap();
    CharucoBoard::new(10, 7, 0.04, 0.03, d).unwrap()
}

fn project(cam: &TrueCamera, p: Vector3<f64>) -> [f64; 2] {
    to_pixel(&cam.k, cam.dist.distort([p.x / p.z, p.y / p.z]))
}

const N_PAIRS: usize = 12;

/// The rig, the board, the poses and the corners found in 12 rendered pairs (every
/// third view partly outside the picture), found once for all tests.
fn views() -> &'static (TrueRig, CharucoBoard, Vec<ViewCorners>, f64) {
    static V: OnceLock<(TrueRig, CharucoBoard, Vec<ViewCorners>, f64)> = OnceLock::new();
    V.get_or_init(|| {
        let rig = example_rig(0.75);
        let b = board("5x5_100");
        let poses = charuco_poses(&rig, &b, N_PAIRS, 35.0, 11);
        let pairs = render_charuco_pairs(&rig, &b, N_PAIRS, 35.0, 2.0, 0.7, 11);
        assert_eq!(pairs.len(), N_PAIRS);
        let (mut ss, mut n) = (0.0, 0usize);
        let views = pairs
            .iter()
            .zip(&poses)
            .enumerate()
            .map(|(i, ((l, r), (rv, tv)))| {
                let mut corners = Vec::new();
                let mut ids = Vec::new();
                for (c, img) in [l, r].into_iter().enumerate() {
                    let (cam, pose) = if c == 0 {
                        (&rig.left, (*rv, *tv))
                    } else {
                        (&rig.right, (rig.r * rv, rig.r * tv + rig.t))
                    };
                    match find_charuco(img, &b) {
                        Ok(f) => {
                            for (id, p) in f.ids.iter().zip(&f.corners) {
                                let q = b.corner(*id);
                                let t =
                                    project(cam, pose.0 * Vector3::new(q[0], q[1], 0.0) + pose.1);
                                let e2 = (p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2);
                                ss += e2;
                                n += 1;
                            }
                            ids.push(Some(f.ids.iter().map(|&i| charuco_index(&b, i)).collect()));
                            corners.push(Some(f.corners));
                        }
                        Err(_) => {
                            ids.push(None);
                            corners.push(None);
                        }
                    }
                }
                ViewCorners {
                    names: vec![format!("left{i}"), format!("right{i}")],
                    corners,
                    ids,
                }
            })
            .collect();
        (rig, b, views, (ss / n as f64).sqrt())
    })
}

#[test]
fn corners_of_tilted_and_partial_boards_are_found_near_the_truth() {
    let (_, b, views, rms) = views();
    let counts: Vec<usize> = views
        .iter()
        .flat_map(|v| v.corners.iter().map(|c| c.as_ref().map_or(0, Vec::len)))
        .collect();
    println!(
        "corners per picture {counts:?} of {}, rms error {rms:.4} px",
        b.n_corners()
    );
    // Whole boards give nearly all corners; partial ones (every third view) some.
    let whole: Vec<usize> = counts
        .chunks(2)
        .enumerate()
        .filter(|(i, _)| i % 3 != 2)
        .flat_map(|(_, c)| c.to_vec())
        .collect();
    assert!(
        whole.iter().all(|&c| c >= b.n_corners() * 9 / 10),
        "{counts:?}"
    );
    assert!(counts.iter().all(|&c| c >= 6), "{counts:?}");
    // Measured 0.134 px (noise 2 grey levels, blur 0.7 px, squares down to 15 px).
    assert!(*rms < 0.14, "rms {rms}");
}

#[test]
fn a_rig_is_recovered_from_partial_charuco_views() {
    let (rig, b, views, _) = views();
    let opts = Options {
        model: LensModel::Pinhole { k3: false },
        drop_outliers: true,
    };
    let cal = calibrate(views, &charuco_inner_board(b), rig.width, rig.height, &opts).unwrap();
    println!("{}", cal.summary());
    let mut report = String::new();
    for (cam, truth) in cal.cameras.iter().zip([&rig.left, &rig.right]) {
        let t = [
            truth.k.fx,
            truth.k.fy,
            truth.k.cx,
            truth.k.cy,
            truth.dist.coefficients()[0],
        ];
        for (i, ti) in t.iter().enumerate() {
            report += &format!(
                "{}: error {:.6} sigma {:.6}\n",
                cam.names[i],
                cam.params[i] - ti,
                cam.sigma[i]
            );
        }
        assert!(((cam.params[0] - t[0]) / t[0]).abs() < 7e-4, "{report}");
        assert!(
            (cam.params[2] - t[2]).abs() < 0.7 && (cam.params[3] - t[3]).abs() < 0.7,
            "{report}"
        );
        assert!((cam.params[4] - t[4]).abs() < 1e-3, "{report}");
    }
    let st = cal.stereo.as_ref().unwrap();
    let eb = (st.baseline_m - rig.t.norm()) / rig.t.norm();
    println!("{report}baseline error {:.4} %", 100.0 * eb);
    // Measured 0.010 %.
    assert!(eb.abs() < 2e-4, "{eb}");
}

#[test]
fn a_plain_chessboard_and_noise_give_no_markers() {
    let rig = example_rig(0.75);
    let chess = RenderBoard {
        long: 9,
        short: 6,
        square_m: 0.04,
    };
    let pairs = render_pairs(&rig, &chess, 3, 35.0, 2.0, 3);
    let mut rng = Rng::new(9);
    let noise = stereodist::GrayImage::from_fn(640, 480, |_, _| rng.range(0.0, 255.0) as f32);
    for dict in ["4x4_50", "5x5_100", "6x6_250", "7x7_1000"] {
        let b = board(dict);
        for img in pairs.iter().flat_map(|(l, r)| [l, r]).chain([&noise]) {
            let e = find_charuco(img, &b).unwrap_err().to_string();
            assert!(e.contains("found 0 markers"), "{dict}: {e}");
        }
    }
}
