//! Dense disparity on the shared real scenes, scored as the OpenCV peer scores, and the
//! disparity map's PFM round trip.
//!
//! The thresholds sit just above the figures reached when they were set (so that a
//! regression fails) and are all below OpenCV's own figures on the same scenes
//! (StereoSGBM and StereoBM as `bench/peer_opencv.py dense` configures them), which is
//! what the project promises. Timing is left to `benches/dense.rs`.

use crate::common::data_dir;
use stereodist::dense::DenseMatcher;
use stereodist::io::read_pfm;
use stereodist::tooling::{eval_options, evaluate, load_case, render_pair, RenderOptions, Scene};
use stereodist::DenseMethod;

/// `(case, method, bad-2 filled ≤, D1 filled ≤, OpenCV's bad-2 filled, OpenCV's D1
/// filled)`, in %. Our limits: the figure reached plus 0.3 points.
const LIMITS: [(&str, DenseMethod, f64, f64, f64, f64); 16] = {
    use DenseMethod::{Bm, Sgm};
    [
        ("middlebury/2014Q/Motorcycle", Sgm, 4.55, 3.6, 6.33, 5.30),
        ("middlebury/2005-2006H/Cloth3", Sgm, 4.55, 3.7, 16.26, 15.13),
        (
            "middlebury/2005-2006H/Reindeer",
            Sgm,
            7.7,
            6.1,
            16.34,
            13.56,
        ),
        ("middlebury/2005-2006H/Wood2", Sgm, 1.3, 0.7, 5.73, 4.98),
        ("middlebury/2003Q/cones", Sgm, 8.2, 6.8, 11.43, 10.22),
        ("middlebury/2001/tsukuba", Sgm, 2.85, 1.7, 3.10, 1.72),
        ("kitti:000000_10", Sgm, 11.9, 7.45, 18.58, 12.36),
        ("kitti:000001_10", Sgm, 8.65, 4.3, 17.83, 12.16),
        ("middlebury/2014Q/Motorcycle", Bm, 5.25, 4.2, 11.00, 10.00),
        ("middlebury/2005-2006H/Cloth3", Bm, 4.55, 3.95, 19.34, 18.02),
        (
            "middlebury/2005-2006H/Reindeer",
            Bm,
            7.3,
            5.65,
            26.96,
            22.88,
        ),
        ("middlebury/2005-2006H/Wood2", Bm, 1.25, 0.9, 5.56, 5.35),
        ("middlebury/2003Q/cones", Bm, 8.55, 7.1, 16.99, 15.81),
        ("middlebury/2001/tsukuba", Bm, 4.55, 3.15, 5.46, 4.18),
        ("kitti:000000_10", Bm, 15.5, 10.05, 23.79, 13.92),
        ("kitti:000001_10", Bm, 11.45, 6.0, 21.93, 14.37),
    ]
};

fn spec(data: &std::path::Path, case: &str) -> String {
    match case.strip_prefix("kitti:") {
        Some(frame) => format!(
            "KITTI:{}:{frame}",
            data.join("kitti/2015/training").display()
        ),
        None => data.join(case).display().to_string(),
    }
}

#[test]
fn accuracy_on_the_shared_scenes() {
    let Some(data) = data_dir() else { return };
    let mut failures = Vec::new();
    for (case, method, bad2, d1, cv_bad2, cv_d1) in LIMITS {
        // Our limits must themselves keep the promise of beating OpenCV: SGM on
        // bad-2 and D1, BM on bad-2.
        assert!(
            bad2 < cv_bad2,
            "{case} {method:?}: limit {bad2} ≥ OpenCV's {cv_bad2}"
        );
        assert!(
            method == DenseMethod::Bm || d1 < cv_d1,
            "{case}: limit {d1} ≥ OpenCV's {cv_d1}"
        );
        let c = load_case(&spec(&data, case)).unwrap();
        let r = evaluate(&c, &eval_options(&c, method, None), 1).unwrap();
        let s = r.score;
        eprintln!(
            "{case} {}: bad2_filled {:.2} (≤ {bad2}, OpenCV {cv_bad2}), d1_filled {:.2} (≤ {d1}, OpenCV {cv_d1}), density {:.1} %",
            method.name(),
            s.bad2_filled_pct,
            s.d1_filled_pct,
            s.density_pct
        );
        if !(s.bad2_filled_pct <= bad2 && s.d1_filled_pct <= d1) {
            failures.push(format!(
                "{case} {}: bad2_filled {:.2} (limit {bad2}), d1_filled {:.2} (limit {d1})",
                method.name(),
                s.bad2_filled_pct,
                s.d1_filled_pct
            ));
        }
        // SGM's holes are few and its estimates good before any fill too.
        if method == DenseMethod::Sgm && s.density_pct < 70.0 {
            failures.push(format!("{case}: SGM density {:.1} % < 70 %", s.density_pct));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn disparity_map_pfm_round_trip() {
    let o = RenderOptions::new(120, 64, 500.0, 0.1);
    let z = o.depth_for_disparity(6.5);
    let pair = render_pair(&Scene::textured_wall(z, 2.0 * z / 500.0, 4), &o).unwrap();
    let mut m = DenseMatcher::new(stereodist::DenseOptions::with_range(0, 15));
    let map = m.compute(&pair.left, &pair.right).unwrap();
    assert!(
        map.data.iter().any(|d| d.is_infinite()),
        "the left band is invalid"
    );
    let dir = std::env::temp_dir().join(format!("stereodist-dense-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("disparity.pfm");
    map.write_pfm(&path).unwrap();
    let (w, h, back) = read_pfm(&path).unwrap();
    assert_eq!((w, h), (map.width, map.height));
    assert!(
        back.iter()
            .zip(&map.data)
            .all(|(a, b)| a.to_bits() == b.to_bits()),
        "every value, inf included, reads back bit for bit"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The memory limit that makes SGM match `c` in strips of at most `rows` rows.
fn limit_for_strips(
    c: &stereodist::tooling::Case,
    rows: usize,
) -> (stereodist::DenseOptions, usize) {
    let mut opts = eval_options(c, DenseMethod::Sgm, None);
    let full = opts.memory_plan(c.width, c.height).unwrap();
    assert_eq!(
        full.strip_rows, c.height,
        "the shared cases fit in one strip"
    );
    let mut limit = full.bytes;
    loop {
        opts.memory_limit = limit;
        let plan = opts.memory_plan(c.width, c.height).unwrap();
        if plan.strip_rows <= rows {
            assert!(plan.bytes <= limit);
            return (opts, plan.strip_rows);
        }
        limit = limit * 15 / 16;
    }
}

#[test]
fn strips_keep_the_accuracy() {
    // Thin strips restart SGM's upward paths below each strip; with the warm-up the
    // map hardly changes. Measured: Motorcycle 4.24 → 4.24 % bad-2 filled with
    // strips of 58 rows, KITTI 000000 7.12 → 7.15 % D1 with strips of 62.
    let Some(data) = data_dir() else { return };
    for (case, limit_pts) in [
        ("middlebury/2014Q/Motorcycle", 0.1),
        ("kitti:000000_10", 0.1),
    ] {
        let c = load_case(&spec(&data, case)).unwrap();
        let whole = evaluate(&c, &eval_options(&c, DenseMethod::Sgm, None), 1).unwrap();
        let (opts, rows) = limit_for_strips(&c, 64);
        assert!((16..=64).contains(&rows), "{case}: {rows} rows");
        let strips = evaluate(&c, &opts, 1).unwrap();
        let (a, b) = (whole.score, strips.score);
        eprintln!(
            "{case}: strips of {rows} rows: bad2 filled {:.2} → {:.2} %, d1 filled {:.2} → {:.2} %",
            a.bad2_filled_pct, b.bad2_filled_pct, a.d1_filled_pct, b.d1_filled_pct
        );
        assert!(
            b.bad2_filled_pct <= a.bad2_filled_pct + limit_pts
                && b.d1_filled_pct <= a.d1_filled_pct + limit_pts,
            "{case}: strips lose accuracy"
        );
        let same = whole
            .map
            .data
            .iter()
            .zip(&strips.map.data)
            .filter(|(x, y)| x.to_bits() == y.to_bits() || (*x - *y).abs() < 0.5)
            .count();
        assert!(
            same as f64 > 0.97 * c.width as f64 * c.height as f64,
            "{case}: only {same} px agree within 0.5 px"
        );
    }
}

/// `c` upscaled `k`× (pictures bilinear, truth and mask nearest, disparities × `k`),
/// as a camera-resolution picture whose detail spans several pixels.
fn upscaled(c: &stereodist::tooling::Case, k: usize) -> stereodist::tooling::Case {
    let (w, h) = (c.width * k, c.height * k);
    let up = |img: &stereodist::GrayImage| {
        stereodist::GrayImage::from_fn(w, h, |x, y| {
            let at = |v: usize| (v as f64 + 0.5) / k as f64 - 0.5;
            img.sample(at(x), at(y))
        })
    };
    let near = |x: usize, y: usize| (y / k) * c.width + x / k;
    let mut out = c.clone();
    out.left = up(&c.left);
    out.right = up(&c.right);
    out.truth = (0..w * h)
        .map(|i| c.truth[near(i % w, i / w)] * k as f32)
        .collect();
    out.mask = c
        .mask
        .as_ref()
        .map(|m| (0..w * h).map(|i| m[near(i % w, i / w)]).collect());
    out.ndisp = c.ndisp * k;
    out.width = w;
    out.height = h;
    out
}

#[test]
fn upscaled_pictures_take_a_wider_census() {
    // Motorcycle 2× (1482 × 994, bilinear): its detail spans 2 px, and the 9 × 7
    // census of neighbours 2 px apart tells disparities apart where adjacent ones
    // cannot. Measured: step 2 chosen, bad-2 filled 6.49 % against 6.93 % with step 1;
    // the picture at its own size keeps step 1.
    let Some(data) = data_dir() else { return };
    let c = load_case(&spec(&data, "middlebury/2014Q/Motorcycle")).unwrap();
    assert_eq!(stereodist::dense::census_step(&c.left), 1);
    let big = upscaled(&c, 2);
    assert_eq!(stereodist::dense::census_step(&big.left), 2);
    let auto = eval_options(&big, DenseMethod::Sgm, None);
    assert_eq!(auto.census_step, 0, "the default chooses from the picture");
    let narrow = stereodist::DenseOptions {
        census_step: 1,
        ..auto.clone()
    };
    let (a, n) = (
        evaluate(&big, &auto, 1).unwrap().score,
        evaluate(&big, &narrow, 1).unwrap().score,
    );
    eprintln!(
        "Motorcycle 2x: bad2 filled {:.2} % (chosen step), {:.2} % (step 1); d1 {:.2} / {:.2} %",
        a.bad2_filled_pct, n.bad2_filled_pct, a.d1_filled_pct, n.d1_filled_pct
    );
    assert!(
        a.bad2_filled_pct < n.bad2_filled_pct - 0.3,
        "bad-2 {:.2} vs {:.2}",
        a.bad2_filled_pct,
        n.bad2_filled_pct
    );
    assert!(
        a.d1_filled_pct < n.d1_filled_pct,
        "D1 {:.2} vs {:.2}",
        a.d1_filled_pct,
        n.d1_filled_pct
    );
    let wide = stereodist::DenseOptions {
        census_step: 5,
        ..auto
    };
    let e = wide.validate(big.width).unwrap_err().to_string();
    assert!(e.contains("census step") && e.contains("found 5"), "{e}");
}

#[test]
fn memory_limit_refuses_before_allocating() {
    // 1600 px wide, 1600 disparities: about 5 GB of costs in one volume. In strips it
    // fits the default limit; below what the per-pixel maps need it is refused with
    // a line naming the limit and what to change.
    let mut opts = stereodist::DenseOptions::with_range(0, 1599);
    let plan = opts.memory_plan(1600, 1200).unwrap();
    assert!(
        plan.bytes <= stereodist::dense::DEFAULT_MEMORY_LIMIT,
        "{plan:?}"
    );
    assert!(plan.strip_rows < 1200, "{plan:?}");
    opts.memory_limit = 64 << 20;
    let msg = opts.memory_plan(1600, 1200).unwrap_err().to_string();
    assert!(
        msg.starts_with("memory limit: 1600x1200 px with 1600 disparities needs at least")
            && msg.contains("over the limit of 64 MiB")
            && msg.contains("raise the memory limit")
            && !msg.contains('\n'),
        "{msg}"
    );
    // The matcher refuses the same way, before touching the pictures' pixels.
    let img = stereodist::GrayImage::from_fn(1600, 1200, |x, y| ((x ^ y) & 255) as f32);
    let msg = DenseMatcher::new(opts)
        .compute(&img, &img)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("over the limit of 64 MiB"), "{msg}");
}

/// Share of the pixels of `inside` that are valid, and of those within 1 px of the truth.
fn on_board(
    map: &stereodist::DisparityMap,
    pair: &stereodist::tooling::RenderedPair,
    inside: impl Fn(usize, usize) -> bool,
) -> (f64, f64) {
    let (mut n, mut valid, mut right) = (0, 0, 0);
    for y in 0..map.height {
        for x in 0..map.width {
            if !inside(x, y) {
                continue;
            }
            n += 1;
            let d = map.get(x, y);
            if d.is_finite() {
                valid += 1;
                if (d - pair.truth_at(x, y)).abs() <= 1.0 {
                    right += 1;
                }
            }
        }
    }
    (valid as f64 / n as f64, right as f64 / valid.max(1) as f64)
}

#[test]
fn plain_boards_are_filled_and_the_unknown_is_not() {
    // Plain white boards (one fronto-parallel, one slanted) on thin-edged frames before
    // a textured wall, with sensor noise: SGM alone leaves holes inside them; the
    // surface fill gives them the board's plane. The occluded band beside each board
    // stays invalid or takes the wall's value, never the board's.
    use stereodist::tooling::{Surface, Texture};
    use stereodist::DenseOptions;
    let o = RenderOptions {
        noise_sigma: 1.0,
        ..RenderOptions::new(320, 200, 400.0, 0.1)
    };
    let (zw, zb) = (o.depth_for_disparity(6.0), o.depth_for_disparity(22.0));
    let px = |n: f64, z: f64| n * z / 400.0;
    let mut scene = Scene::textured_wall(zw, 2.0 * zw / 400.0, 17);
    // Fronto board 90×70 px left of centre at disparity 22.
    scene.push(Surface::fronto_rect(
        [px(-70.0, zb), 0.0, zb],
        px(90.0, zb),
        px(70.0, zb),
        Texture::Flat(225.0),
    ));
    // A board slanted in depth to the right (disparity about 14 to 18 across it).
    let zs = o.depth_for_disparity(16.0);
    let (c, s) = (0.5f64.cos(), 0.5f64.sin());
    scene.push(Surface::rect(
        [px(80.0, zs), 0.0, zs],
        [c, 0.0, s],
        [0.0, 1.0, 0.0],
        px(35.0, zs),
        px(35.0, zs),
        Texture::Flat(40.0),
    ));
    let pair = render_pair(&scene, &o).unwrap();
    let plain = |x: usize, y: usize| {
        // pixels of a board (truth above the wall's) at least 4 px inside its outline
        (x >= 4 && y >= 4 && x + 4 < 320 && y + 4 < 200)
            && (0..9).all(|k| {
                let (xx, yy) = (x + k % 3 * 4 - 4, y + k / 3 * 4 - 4);
                pair.truth_at(xx, yy) > 10.0
            })
    };
    let base = DenseOptions::with_range(0, 31);
    let off = DenseOptions {
        fill_surfaces: false,
        ..base.clone()
    };
    let map_off = stereodist::compute_disparity(&pair.left, &pair.right, &off).unwrap();
    let map_on = stereodist::compute_disparity(&pair.left, &pair.right, &base).unwrap();
    let (v_off, r_off) = on_board(&map_off, &pair, plain);
    let (v_on, r_on) = on_board(&map_on, &pair, plain);
    eprintln!(
        "plain boards: valid {:.1} % → {:.1} %, within 1 px {:.1} % → {:.1} %",
        100.0 * v_off,
        100.0 * v_on,
        100.0 * r_off,
        100.0 * r_on
    );
    // Measured: valid 9.0 % → 100 %, within 1 px 20.9 % → 99.6 %.
    assert!(v_on >= 0.99 && r_on >= 0.99, "valid {v_on}, right {r_on}");
    assert!(v_on > v_off, "the fill adds pixels");
    // Occluded wall pixels: the fill gives none of them a wrong value (SGM's own
    // fattening of the boards' edges is what is left).
    let wrong = |m: &stereodist::DisparityMap| {
        pair.occluded
            .iter()
            .enumerate()
            .filter(|&(i, &oc)| {
                oc && m.data[i].is_finite() && (m.data[i] - pair.truth_disparity[i]).abs() > 2.0
            })
            .count()
    };
    let occ = pair.occluded.iter().filter(|&&o| o).count();
    let (w_off, w_on) = (wrong(&map_off), wrong(&map_on));
    eprintln!("occluded: {occ} px, wrong without the fill {w_off}, with it {w_on}");
    assert!(occ > 500, "the scene has occlusions ({occ} px)");
    assert!(
        w_on <= w_off,
        "the fill made occluded px wrong: {w_off} → {w_on}"
    );
    assert!(
        w_on * 10 < occ,
        "{w_on} of {occ} occluded px got a wrong value"
    );
}
