//! `stereodist calibrate --model fisheye` end to end on renders through equidistant
//! lenses of known truth: the YAML and rig files say the model, `rig show` reads it,
//! `rectify` with either file row-aligns the board, `measure` through the fisheye
//! calibration gives the true range of a corner; and an unknown model name.

use super::{fails, json, ok, path_str, TempDir};
use stereodist::find_chessboard;
use stereodist::io::load_gray;
use stereodist_calibrate::synthetic::{
    board_poses, example_fisheye_rig, render_pairs, RenderBoard,
};

const BOARD: RenderBoard = RenderBoard {
    long: 9,
    short: 6,
    square_m: 0.04,
};

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn a_fisheye_calibration_is_written_read_and_used() {
    let dir = TempDir::new("calibrate-fisheye");
    let pics = dir.path("pictures");
    std::fs::create_dir_all(&pics).unwrap();
    let rig = example_fisheye_rig(0.6);
    let (n, seed) = (8, 3);
    let pairs = render_pairs(&rig, &BOARD, n, 35.0, 2.0, seed);
    assert_eq!(pairs.len(), n);
    for (i, (l, r)) in pairs.iter().enumerate() {
        l.save_png(&pics.join(format!("left{:02}.png", i + 1)))
            .unwrap();
        r.save_png(&pics.join(format!("right{:02}.png", i + 1)))
            .unwrap();
    }
    let (yml, toml) = (dir.path("stereo.yml"), dir.path("rig.toml"));
    for out in [&yml, &toml] {
        let printed = ok(&[
            "calibrate",
            path_str(&pics),
            "--board",
            "9x6",
            "--square",
            "40mm",
            "--model",
            "fisheye",
            "-o",
            path_str(out),
        ]);
        assert!(printed.contains("model: fisheye"), "{printed}");
        assert!(printed.contains("  k4 "), "{printed}");
    }
    let yaml = std::fs::read_to_string(&yml).unwrap();
    assert!(yaml.contains("fisheye_model: 1\n"), "{yaml}");
    assert!(std::fs::read_to_string(&toml)
        .unwrap()
        .contains("distortion_model = \"equidistant\""),);
    for file in [&yml, &toml] {
        let shown = ok(&["rig", "show", path_str(file)]);
        assert!(
            shown.contains("distortion (equidistant fisheye)"),
            "{shown}"
        );
    }

    // Rectified with either file, the board's corners share their rows.
    let pick = [0usize, 2, 5];
    for file in [&yml, &toml] {
        let mut all = Vec::new();
        for &i in &pick {
            let out = dir.path(&format!("rect{i}"));
            ok(&[
                "rectify",
                path_str(&pics.join(format!("left{:02}.png", i + 1))),
                path_str(&pics.join(format!("right{:02}.png", i + 1))),
                "--calib",
                path_str(file),
                "-o",
                path_str(&out),
            ]);
            let l = load_gray(&out.join("left.png")).unwrap();
            let r = load_gray(&out.join("right.png")).unwrap();
            let (Ok(cl), Ok(cr)) = (find_chessboard(&l, 9, 6), find_chessboard(&r, 9, 6)) else {
                continue;
            };
            let cr = stereodist_calibrate::match_numbering(&cl, &cr, 9, 6);
            all.extend(cl.iter().zip(&cr).map(|(a, b)| a[1] - b[1]));
        }
        println!(
            "{file:?}: rows {:.4} px RMS over {} corners",
            rms(&all),
            all.len()
        );
        assert!(all.len() >= 2 * 54, "{} corners", all.len());
        // 8-bit rectified pictures at 768×480; measured 0.058 px.
        assert!(rms(&all) < 0.08, "{file:?}: rows {:.3} px RMS", rms(&all));
    }

    // A corner's range measured in the raw left picture through the calibration.
    let poses = board_poses(&rig, &BOARD, n, 35.0, seed);
    let i = 2;
    let (rv, tv) = &poses[i];
    let corner = rv.column(0) * (4.0 * 0.04) + rv.column(1) * (2.0 * 0.04) + tv;
    let q = rig
        .left
        .dist
        .distort([corner.x / corner.z, corner.y / corner.z]);
    let px = stereodist::rectify::to_pixel(&rig.left.k, q);
    let at = format!("{:.2},{:.2}", px[0], px[1]);
    let out = json(&ok(&[
        "measure",
        path_str(&pics.join(format!("left{:02}.png", i + 1))),
        path_str(&pics.join(format!("right{:02}.png", i + 1))),
        "--calib",
        path_str(&yml),
        "--at",
        &at,
        "--format",
        "json",
    ]));
    let m = &out[0];
    assert_eq!(m["status"], "ok", "{m}");
    // The range (from the left camera's centre) does not depend on the rectified
    // frame's turn, unlike the depth; measured 0.02 % off.
    let d = m["range_m"].as_f64().unwrap();
    let truth = corner.norm();
    assert!((d - truth).abs() < 1e-3 * truth, "{d} vs {truth} m: {m}");
}

#[test]
fn an_unknown_model_is_a_one_line_error_listing_the_models() {
    let dir = TempDir::new("calibrate-model");
    let d = path_str(&dir.0);
    fails(
        &[
            "calibrate",
            d,
            "--board",
            "9x6",
            "--square",
            "25mm",
            "--model",
            "fisheyes",
        ],
        &["--model 'fisheyes'", "expected one of pinhole, fisheye"],
    );
    fails(
        &[
            "calibrate",
            d,
            "--board",
            "9x6",
            "--square",
            "25mm",
            "--model",
            "fisheye",
            "--k3",
        ],
        &["--k3", "k1 k2 k3 k4"],
    );
}
