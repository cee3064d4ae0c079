//! The automatic disparity range on real pairs: it covers the truth, and measuring or
//! matching densely with it gives what the case's own range gives.

use crate::common::{data_dir, Rng};
use stereodist::prepare::{estimate_disparity_range, DisparityRange, RangeOptions, RangeSource};
use stereodist::tooling::{eval_options, evaluate, load_case};
use stereodist::{
    measure_points, prepare, Angle, CameraSource, DenseMethod, DenseOptions, FocalSpec, LeftPx,
    Length, MeasureOptions, Rig, RigSpec, Status, StereoInput,
};

/// Every shared case with ground truth, as `stereodist eval` names them.
fn cases() -> Vec<String> {
    let Some(dir) = data_dir() else {
        return Vec::new();
    };
    let mut out: Vec<String> = [
        "middlebury/2014Q/Motorcycle",
        "middlebury/2005-2006H/Cloth3",
        "middlebury/2005-2006H/Reindeer",
        "middlebury/2005-2006H/Wood2",
        "middlebury/2003Q/cones",
        "middlebury/2001/tsukuba",
    ]
    .iter()
    .map(|c| dir.join(c).display().to_string())
    .collect();
    for frame in ["000000_10", "000001_10"] {
        out.push(format!(
            "KITTI:{}:{frame}",
            dir.join("kitti/2015/training").display()
        ));
    }
    out
}

fn truth_quantile(t: &[f32], p: f64) -> f64 {
    let mut v: Vec<f32> = t.iter().copied().filter(|d| d.is_finite()).collect();
    v.sort_by(f32::total_cmp);
    v[((v.len() - 1) as f64 * p) as usize] as f64
}

#[test]
fn range_covers_the_truth_on_every_case() {
    for spec in cases() {
        let case = load_case(&spec).unwrap();
        let t0 = std::time::Instant::now();
        let r = estimate_disparity_range(&case.left, &case.right, &RangeOptions::default())
            .unwrap_or_else(|e| panic!("{spec}: {e}"));
        let ms = t0.elapsed().as_secs_f64() * 1000.0;
        let (lo, hi) = (
            truth_quantile(&case.truth, 0.001),
            truth_quantile(&case.truth, 0.999),
        );
        println!(
            "{}: auto {}..={} ({} of {} corners, quantiles {:?}) truth 0.1–99.9 % {lo:.1}..{hi:.1}, case 0..{} ({ms:.0} ms)",
            case.name, r.min_px, r.max_px, r.matches, r.features, r.quantiles_px, case.ndisp - 1
        );
        assert_eq!(r.source, RangeSource::Auto);
        assert!(
            r.min_px as f64 <= lo && r.max_px as f64 >= hi,
            "{spec}: {r:?}"
        );
    }
}

/// Share of `n` seeded truth points (as `points_eval.py` picks them: known truth, 32 px
/// from the borders and right of the case's range) where measuring without a range
/// gives the answer of the case's own range: both not ok, or both ok within 0.05 px.
fn same_answers(spec: &str, n: usize, seed: u64) -> (f64, usize, DisparityRange) {
    let case = load_case(spec).unwrap();
    let (w, h) = (case.width, case.height);
    let nd = case.ndisp;
    let candidates: Vec<usize> = (0..w * h)
        .filter(|&i| {
            let (x, y) = (i % w, i / w);
            !case.truth[i].is_nan() && y >= 32 && y + 32 < h && x >= nd + 32 && x + 32 < w
        })
        .collect();
    let mut rng = Rng(seed);
    let points: Vec<LeftPx> = (0..n)
        .map(|_| {
            let i = candidates[rng.below(candidates.len())];
            LeftPx::new((i % w) as f64, (i / w) as f64)
        })
        .collect();
    let rig = Rig::parallel(
        w,
        h,
        FocalSpec::Pixels(1000.0),
        Length::from_m(1.0),
        CameraSource("test".into()),
    )
    .unwrap();
    let mut manual = MeasureOptions::default();
    manual.matching.min_disp = 0;
    manual.matching.max_disp = nd as i32;
    let range =
        estimate_disparity_range(&case.left, &case.right, &RangeOptions::default()).unwrap();
    let mut auto = MeasureOptions::default();
    auto.matching.min_disp = range.min_px;
    auto.matching.max_disp = range.max_px;
    let a = measure_points(&case.left, &case.right, &rig, &points, &auto).unwrap();
    let m = measure_points(&case.left, &case.right, &rig, &points, &manual).unwrap();
    let ok_manual = m.iter().filter(|m| m.status == Status::Ok).count();
    let same = a
        .iter()
        .zip(&m)
        .filter(|(a, m)| match (a.status, m.status) {
            (Status::Ok, Status::Ok) => {
                (a.disparity_px.unwrap() - m.disparity_px.unwrap()).abs() <= 0.05
            }
            (x, y) => x != Status::Ok && y != Status::Ok,
        })
        .count();
    (same as f64 / n as f64, ok_manual, range)
}

#[test]
fn points_without_a_range_answer_as_with_the_right_one() {
    let Some(dir) = data_dir() else { return };
    let kitti = dir.join("kitti/2015/training");
    for (spec, min_share) in [
        (
            dir.join("middlebury/2014Q/Motorcycle")
                .display()
                .to_string(),
            0.96,
        ),
        (format!("KITTI:{}:000000_10", kitti.display()), 0.96),
        (format!("KITTI:{}:000001_10", kitti.display()), 0.96),
    ] {
        let (share, ok, range) = same_answers(&spec, 100, 15);
        println!(
            "{spec}: same answers {:.0} % of 100 ({ok} ok with the case's range), auto {}..={}",
            100.0 * share,
            range.min_px,
            range.max_px
        );
        assert!(share >= min_share, "{spec}: {share}");
    }
}

#[test]
fn dense_without_a_range_scores_as_with_the_right_one() {
    for spec in cases() {
        let case = load_case(&spec).unwrap();
        let manual = eval_options(&case, DenseMethod::Sgm, None);
        let range =
            estimate_disparity_range(&case.left, &case.right, &RangeOptions::default()).unwrap();
        let auto = DenseOptions {
            min_disp: range.min_px,
            max_disp: range.max_px,
            ..manual.clone()
        };
        let m = evaluate(&case, &manual, 1).unwrap();
        let a = evaluate(&case, &auto, 1).unwrap();
        let (db2, dd1) = (
            a.score.bad2_raw_pct - m.score.bad2_raw_pct,
            a.score.d1_raw_pct - m.score.d1_raw_pct,
        );
        let (fb2, fd1) = (
            a.score.bad2_filled_pct - m.score.bad2_filled_pct,
            a.score.d1_filled_pct - m.score.d1_filled_pct,
        );
        println!(
            "{}: auto {}..={} ({} vs {} disparities): bad-2 raw {:.2} → {:.2}, D1 raw {:.2} → {:.2}, bad-2 filled {:.2} → {:.2}, D1 filled {:.2} → {:.2}; SGM {:.0} → {:.0} ms",
            case.name,
            range.min_px,
            range.max_px,
            auto.num_disparities(),
            manual.num_disparities(),
            m.score.bad2_raw_pct,
            a.score.bad2_raw_pct,
            m.score.d1_raw_pct,
            a.score.d1_raw_pct,
            m.score.bad2_filled_pct,
            a.score.bad2_filled_pct,
            m.score.d1_filled_pct,
            a.score.d1_filled_pct,
            m.time_ms_median,
            a.time_ms_median
        );
        for (what, d) in [
            ("bad-2", db2),
            ("D1", dd1),
            ("bad-2 filled", fb2),
            ("D1 filled", fd1),
        ] {
            assert!(d <= 0.3, "{}: {what} worse by {d:.2} points", case.name);
        }
    }
}

/// The Nintendo 3DS photos: a grid of points measured with the estimated range and
/// with −128..0 (right principal point moved by 130 px so that the frames' −100 px
/// shift leaves every point in front of the cameras).
#[test]
fn stereo_photos_without_a_range_answer_as_with_the_manual_one() {
    let Some(dir) = data_dir() else { return };
    // Measured: 30 of 35 and 34 of 37 (0.919) the same.
    for (name, min_share) in [("frozenpond", 0.85), ("sugarshack", 0.91)] {
        let spec = RigSpec {
            baseline: Some(Length::from_mm(35.0)),
            focal: Some(FocalSpec::Hfov(Angle::from_deg(60.0))),
            cx_right: Some(449.5),
            ..RigSpec::default()
        };
        let input = StereoInput::Photo {
            path: dir.join(format!("mpo/{name}.mpo")),
            layout: None,
        };
        let pair = prepare(input, &spec).unwrap();
        let (range, failed) = pair.resolve_disparity_range(None, (0, 256));
        assert!(failed.is_none() && range.source == RangeSource::Auto);
        assert!(range.min_px >= -128 && range.min_px <= -105, "{range:?}");
        assert!(range.max_px <= 0 && range.max_px >= -96, "{range:?}");
        let points: Vec<LeftPx> = (0..15)
            .flat_map(|i| {
                (0..11).map(move |j| LeftPx::new(40.0 + 40.0 * i as f64, 30.0 + 40.0 * j as f64))
            })
            .collect();
        let mut auto = MeasureOptions::default();
        auto.matching.min_disp = range.min_px;
        auto.matching.max_disp = range.max_px;
        let mut manual = MeasureOptions::default();
        manual.matching.min_disp = -128;
        manual.matching.max_disp = 0;
        let a = pair.measure(&points, &auto).unwrap();
        let m = pair.measure(&points, &manual).unwrap();
        let ok: Vec<_> = a
            .iter()
            .zip(&m)
            .filter(|(_, m)| m.status == Status::Ok)
            .collect();
        let same = ok
            .iter()
            .filter(|(a, m)| {
                a.status == Status::Ok
                    && (a.disparity_px.unwrap() - m.disparity_px.unwrap()).abs() <= 0.5
            })
            .count();
        let share = same as f64 / ok.len().max(1) as f64;
        println!(
            "{name}: {} ({same} of {} manual-ok points the same within 0.5 px; {} ok without a range)",
            range.summary(),
            ok.len(),
            a.iter().filter(|a| a.status == Status::Ok).count()
        );
        assert!(ok.len() >= 30 && share >= min_share, "{name}: {share}");
    }
}
