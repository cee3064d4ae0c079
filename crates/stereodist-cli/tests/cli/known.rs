//! Scale from what the user knows (`--known-distance`, `--known-length`, `--far-at`) and
//! the automatic disparity range, on the demo's pictures with no baseline given.

use super::{demo, fails, json, markers, ok, path_str, stereodist, text, within_pct, TempDir};
use stereodist::io::read_pfm;

/// `measure` on the demo with `--hfov 50deg` only (no baseline), every other board
/// measured; returns the JSON and stderr.
fn measure_known(extra: &[&str]) -> (serde_json::Value, String) {
    let d = demo();
    let (l, r) = (d.left(), d.right());
    let mut args = vec!["measure", l.as_str(), r.as_str(), "--hfov", "50deg"];
    let ats: Vec<String> = markers()[1..]
        .iter()
        .flat_map(|m| ["--at".into(), format!("{},{}", m.left_px.0, m.left_px.1)])
        .collect();
    args.extend(ats.iter().map(String::as_str));
    args.extend(extra);
    args.extend(["--format", "json"]);
    let out = stereodist(&args);
    let stderr = text(&out.stderr);
    assert!(out.status.success(), "{args:?}: {stderr}");
    (json(&text(&out.stdout)), stderr)
}

/// The largest error of the boards' distances, %.
fn worst_pct(v: &serde_json::Value) -> f64 {
    let got = v.as_array().unwrap();
    markers()[1..]
        .iter()
        .zip(got)
        .map(|(m, g)| {
            assert_eq!(g["status"], "ok", "{g}");
            let z = g["distance_m"].as_f64().unwrap();
            assert!(within_pct(z, m.distance_m, 5.0), "{} m: {z}", m.distance_m);
            100.0 * (z / m.distance_m - 1.0).abs()
        })
        .fold(0.0, f64::max)
}

#[test]
fn a_known_distance_scales_every_other_board() {
    let (v, stderr) = measure_known(&["--known-distance", "330,602=9.986m"]);
    let worst = worst_pct(&v);
    println!("--known-distance: worst board {worst:.2} %");
    // 0.27 % measured.
    assert!(worst < 0.35, "{worst} %");
    let first = &v[0];
    let b = first["solved"]["baseline_m"].as_f64().unwrap();
    let s = first["solved"]["baseline_sigma_m"].as_f64().unwrap();
    assert!((b - 0.2).abs() < 2.0 * s && s < 0.005, "{b} ± {s}");
    assert!(first["solved"]["doffs_sigma_px"].is_null());
    assert!(first["camera_source"].as_str().unwrap().contains("solved"));
    assert!(
        reported_baseline(&stderr, "baseline ").is_some_and(|b| (b - 0.2).abs() < 0.004),
        "{stderr}"
    );
    // No range was given: it was estimated, and says so.
    assert_eq!(first["disparity_range_source"], "auto");
    let range = first["disparity_range_px"].as_array().unwrap();
    let (lo, hi) = (range[0].as_i64().unwrap(), range[1].as_i64().unwrap());
    assert!(lo == 0 && (61..=90).contains(&hi), "{range:?}");
    assert!(stderr.contains("disparity range"), "{stderr}");
}

#[test]
fn a_known_length_across_a_board_scales_every_board() {
    // Across the 10 m board's textured panel, 200 and 210 px wide.
    for known in ["230,602:430,602=1.1658m", "225,602:435,602=1.2241m"] {
        let (v, _) = measure_known(&["--known-length", known]);
        let worst = worst_pct(&v);
        println!("--known-length {known}: worst board {worst:.2} %");
        // 0.77 % and 1.19 % measured.
        assert!(worst < 1.3, "{known}: {worst} %");
        assert!(v[0]["solved"]["baseline_sigma_m"].as_f64().unwrap() < 0.01);
    }
}

#[test]
fn references_that_cannot_be_used_are_named() {
    let d = demo();
    let (l, r) = (d.left(), d.right());
    let base = [
        "measure",
        l.as_str(),
        r.as_str(),
        "--hfov",
        "50deg",
        "--at",
        "900,525",
    ];
    let with = |extra: &[&str]| -> Vec<String> {
        base.iter().chain(extra).map(|s| s.to_string()).collect()
    };
    let run = |extra: &[&str], needles: &[&str]| {
        let a = with(extra);
        let refs: Vec<&str> = a.iter().map(String::as_str).collect();
        fails(&refs, needles)
    };
    // The plain sky matches nothing.
    run(
        &["--known-distance", "800,100=10m"],
        &["--known-distance 800,100=10m", "low_texture"],
    );
    run(
        &["--known-distance", "330,602=10"],
        &["--known-distance", "unit"],
    );
    run(
        &["--known-distance", "330,602"],
        &["--known-distance", "X,Y"],
    );
    run(
        &["--known-length", "330,602=1m"],
        &["--known-length", "X1,Y1:X2,Y2"],
    );
    // A point at infinity gives no scale.
    run(
        &["--far-at", "1000,200"],
        &["--baseline", "--known-distance"],
    );
}

#[test]
fn depth_needs_no_range_and_says_which_it_used() {
    let d = demo();
    let (l, r) = (d.left(), d.right());
    let dir = tempfile_dir();
    let out = stereodist(&[
        "depth",
        &l,
        &r,
        "--baseline",
        "0.2m",
        "--hfov",
        "50deg",
        "-o",
        &dir,
        "--method",
        "bm",
    ]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(stdout.contains("disparity range 0..="), "{stdout}");
    assert!(stdout.contains("auto"), "{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The median of the finite depths in the 5×5 pixels around `(x, y)`.
fn depth_near(depth: &[f32], width: usize, (x, y): (f64, f64)) -> f64 {
    let (x, y) = (x as usize, y as usize);
    let mut v: Vec<f64> = (y - 2..=y + 2)
        .flat_map(|yy| (x - 2..=x + 2).map(move |xx| depth[yy * width + xx] as f64))
        .filter(|z| z.is_finite())
        .collect();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// `depth` with no baseline and a known distance: the maps come out in the metres a
/// known baseline gives, and the summary says what was solved.
#[test]
fn depth_takes_its_scale_from_a_known_distance() {
    let d = demo();
    let (l, r) = (d.left(), d.right());
    let dir = TempDir::new("depth-known");
    let depth_of = |name: &str, extra: &[&str]| {
        let out = dir.path(name);
        let mut args = vec![
            "depth",
            l.as_str(),
            r.as_str(),
            "--hfov",
            "50deg",
            "-o",
            path_str(&out),
        ];
        args.extend(extra);
        let summary = ok(&args);
        let (width, _, depth) = read_pfm(&out.join("depth.pfm")).unwrap();
        let z: Vec<f64> = markers()[1..]
            .iter()
            .map(|m| depth_near(&depth, width, m.left_px))
            .collect();
        (summary, z)
    };
    let (summary, solved) = depth_of("solved", &["--known-distance", "330,602=9.986m"]);
    let (_, given) = depth_of("given", &["--baseline", "0.2m"]);
    assert!(
        reported_baseline(&summary, "solved: baseline ").is_some_and(|b| (b - 0.2).abs() < 0.004),
        "{summary}"
    );
    assert!(summary.contains(" ± "), "{summary}");
    assert!(summary.contains("disparity range 0..="), "{summary}");
    let scale = solved
        .iter()
        .zip(&given)
        .map(|(s, g)| 100.0 * (s / g - 1.0).abs())
        .fold(0.0, f64::max);
    let m = &markers()[1];
    let near = 100.0 * (solved[0] / m.distance_m - 1.0).abs();
    println!(
        "depth --known-distance: boards {solved:.3?} m, worst {scale:.3} % from --baseline 0.2m; {} m board {near:.2} % from the truth",
        m.distance_m
    );
    // Measured: 0.12 % (the reference's 9.986 m is 0.14 % short of the board's 10 m,
    // which the point now reads at 9.998 m, and the solved baseline follows the
    // reference) and 0.35 %.
    assert!(scale < 0.2, "{scale} %");
    assert!(near < 0.45, "{near} %");
    // A reference that gives no scale is refused before matching, named as given.
    let out = dir.path("far");
    fails(
        &[
            "depth",
            l.as_str(),
            r.as_str(),
            "--hfov",
            "50deg",
            "--far-at",
            "1000,200",
            "-o",
            path_str(&out),
        ],
        &["--baseline", "--known-distance"],
    );
}

#[test]
fn a_given_range_is_used_and_reported_as_given() {
    let (v, stderr) =
        measure_known(&["--baseline", "0.2m", "--min-disp", "0", "--max-disp", "100"]);
    assert_eq!(v[0]["disparity_range_source"], "given");
    assert_eq!(v[0]["disparity_range_px"], serde_json::json!([0, 100]));
    assert!(v[0].get("solved").is_none());
    assert!(!stderr.contains("disparity range"), "{stderr}");
}

fn tempfile_dir() -> String {
    let d = std::env::temp_dir().join(format!("stereodist-known-depth-{}", std::process::id()));
    d.display().to_string()
}

/// The baseline, m, that `text` reports right after the first `prefix`.
fn reported_baseline(text: &str, prefix: &str) -> Option<f64> {
    let rest = &text[text.find(prefix)? + prefix.len()..];
    rest.split_whitespace().next()?.parse().ok()
}
