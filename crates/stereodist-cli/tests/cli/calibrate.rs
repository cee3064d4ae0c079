//! `stereodist calibrate` end to end on OpenCV's real chessboard pairs: the printed
//! report, the YAML and rig files loaded back by `rig show` and used by `rectify`, the
//! report folder; and bad input, each a one-line error naming the file or flag.

use super::{fails, ok, path_str, shared_data, stereodist, text, TempDir};
use std::path::{Path, PathBuf};

fn board_dir(data: &Path) -> PathBuf {
    data.join("calibration/opencv_chessboard")
}

#[test]
fn calibrate_writes_yaml_that_rig_show_and_rectify_load() {
    let Some(data) = shared_data() else { return };
    let dir = TempDir::new("calibrate");
    let yml = dir.path("stereo.yml");
    let report = dir.path("report");
    let printed = ok(&[
        "calibrate",
        path_str(&board_dir(&data)),
        "--board",
        "9x6",
        "--square",
        "25mm",
        "--k3",
        "-o",
        path_str(&yml),
        "--report",
        path_str(&report),
    ]);
    let rms: f64 = printed
        .lines()
        .find_map(|l| l.strip_prefix("rms_px: "))
        .expect("an rms_px line")
        .parse()
        .unwrap();
    // OpenCV's stereoCalibrate on these pairs: 0.447 px.
    assert!(rms < 0.23, "{printed}");
    for needle in [
        "worst views: left02.jpg + right02.jpg",
        "baseline: 0.083",
        "at    1 m: ±",
        "at   20 m: ±",
        "fx ",
        "k1 ",
    ] {
        assert!(printed.contains(needle), "{needle}: {printed}");
    }
    assert!(
        report.join("coverage_left.png").is_file() && report.join("coverage_right.png").is_file()
    );
    assert!(std::fs::read_to_string(report.join("summary.txt"))
        .unwrap()
        .contains("rms_px: "));
    let yaml = std::fs::read_to_string(&yml).unwrap();
    assert!(yaml.starts_with("%YAML:1.0\n---\n") && yaml.contains("\nQ: !!opencv-matrix"));

    // Loaded back: metres, the same baseline.
    let shown = ok(&["rig", "show", path_str(&yml)]);
    assert!(
        shown.contains("baseline: 0.083") && shown.contains(" m ("),
        "{shown}"
    );
    // rectify needs no --unit: the file says metres.
    let l = board_dir(&data).join("left01.jpg");
    let r = board_dir(&data).join("right01.jpg");
    let out = dir.path("rect");
    let printed = ok(&[
        "rectify",
        path_str(&l),
        path_str(&r),
        "--calib",
        path_str(&yml),
        "-o",
        path_str(&out),
    ]);
    assert!(
        printed.contains("baseline: 0.083") && printed.contains(" m\n"),
        "{printed}"
    );

    // The rig file too.
    let toml = dir.path("rig.toml");
    ok(&[
        "calibrate",
        path_str(&board_dir(&data)),
        "--board",
        "9x6",
        "--square",
        "25mm",
        "-o",
        path_str(&toml),
    ]);
    let shown = ok(&["rig", "show", path_str(&toml)]);
    assert!(
        shown.contains("stereodist rig") && shown.contains("baseline: 0.083"),
        "{shown}"
    );
}

#[test]
fn boards_not_found_are_listed_and_skipped_and_too_few_views_is_an_error() {
    let Some(data) = shared_data() else { return };
    let dir = TempDir::new("calibrate-bad");
    let b = board_dir(&data);
    let tsukuba = data.join("middlebury/2001/tsukuba");
    let csv = dir.path("pairs.csv");
    let mut lines = String::from("left,right\n");
    for n in [1, 3, 4, 5] {
        lines += &format!(
            "{},{}\n",
            b.join(format!("left{n:02}.jpg")).display(),
            b.join(format!("right{n:02}.jpg")).display()
        );
    }
    lines += &format!(
        "{},{}\n",
        tsukuba.join("tsukuba_l.png").display(),
        tsukuba.join("tsukuba_r.png").display()
    );
    std::fs::write(&csv, &lines).unwrap();
    let out = stereodist(&[
        "calibrate",
        path_str(dir.0.as_path()),
        "--pairs",
        path_str(&csv),
        "--board",
        "9x6",
        "--square",
        "25mm",
    ]);
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    // The tsukuba pair differs in size from the board pictures: a size mismatch.
    assert!(!out.status.success());
    assert!(
        stderr.contains("tsukuba_l.png: the picture is 384x288, but")
            && stderr.lines().count() == 1,
        "{stderr}"
    );
    let _ = stdout;

    // A picture of the right size without a board: listed, skipped, the rest calibrate.
    let blank = dir.path("blank.png");
    image::GrayImage::from_pixel(640, 480, image::Luma([128u8]))
        .save(&blank)
        .unwrap();
    let mut lines = String::new();
    for n in [1, 3, 4, 5] {
        lines += &format!(
            "{},{}\n",
            b.join(format!("left{n:02}.jpg")).display(),
            b.join(format!("right{n:02}.jpg")).display()
        );
    }
    lines += &format!("{},{}\n", b.join("left06.jpg").display(), blank.display());
    std::fs::write(&csv, &lines).unwrap();
    let out = stereodist(&[
        "calibrate",
        path_str(dir.0.as_path()),
        "--pairs",
        path_str(&csv),
        "--board",
        "9x6",
        "--square",
        "25mm",
    ]);
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("skipped: ") && stderr.contains("blank.png: chessboard: no 9x6 board"),
        "{stderr}"
    );
    assert!(
        stdout.contains("pictures: 10 (9 with the board)") && stdout.contains("rms_px: "),
        "{stdout}"
    );

    // Two pairs are not enough.
    let two: String = lines.lines().take(2).map(|l| format!("{l}\n")).collect();
    std::fs::write(&csv, two).unwrap();
    fails(
        &[
            "calibrate",
            path_str(dir.0.as_path()),
            "--pairs",
            path_str(&csv),
            "--board",
            "9x6",
            "--square",
            "25mm",
        ],
        &["too few usable views: 2 pairs", "at least 3"],
    );
}

#[test]
fn bad_flags_and_folders_are_one_line_errors() {
    let Some(data) = shared_data() else { return };
    let b = board_dir(&data);
    let bs = path_str(&b);
    fails(
        &["calibrate", bs, "--board", "9x6", "--square", "25"],
        &["--square", "unit"],
    );
    fails(
        &["calibrate", bs, "--board", "9", "--square", "25mm"],
        &["--board", "COLSxROWS"],
    );
    fails(
        &["calibrate", bs, "--board", "8x6", "--square", "25mm"],
        &[
            "no 8x6 chessboard found in any of the 26 pictures",
            "check --board",
            "left01.jpg",
        ],
    );
    fails(
        &[
            "calibrate",
            bs,
            "--board",
            "9x6",
            "--square",
            "25mm",
            "-o",
            "/tmp/x.txt",
        ],
        &["-o", "expected a .yml, .yaml or .toml"],
    );
    let dir = TempDir::new("calibrate-sizes");
    image::GrayImage::from_pixel(64, 48, image::Luma([0u8]))
        .save(dir.path("left01.png"))
        .unwrap();
    image::GrayImage::from_pixel(80, 48, image::Luma([0u8]))
        .save(dir.path("right01.png"))
        .unwrap();
    image::GrayImage::from_pixel(64, 48, image::Luma([0u8]))
        .save(dir.path("left02.png"))
        .unwrap();
    fails(
        &[
            "calibrate",
            path_str(&dir.0),
            "--board",
            "9x6",
            "--square",
            "25mm",
        ],
        &["left02.png", "no right picture right02.png"],
    );
    std::fs::remove_file(dir.path("left02.png")).unwrap();
    fails(
        &[
            "calibrate",
            path_str(&dir.0),
            "--board",
            "9x6",
            "--square",
            "25mm",
        ],
        &[
            "right01.png: the picture is 80x48, but",
            "left01.png is 64x48",
        ],
    );
    let empty = TempDir::new("calibrate-empty");
    fails(
        &[
            "calibrate",
            path_str(&empty.0),
            "--board",
            "9x6",
            "--square",
            "25mm",
        ],
        &["no pairs named left*", "--pairs FILE", "--mono"],
    );
}

/// Rendered ChArUco pairs (every third view partly outside the picture) and a pair
/// without the board: calibrated, the pair without it listed and skipped.
#[test]
fn calibrate_reads_charuco_boards_seen_in_part() {
    use stereodist_calibrate::synthetic::{example_rig, render_charuco_pairs};
    let dir = TempDir::new("calibrate-charuco");
    let rig = example_rig(0.75);
    let d: stereodist::calib::charuco::Dictionary = "4x4_50".parse().unwrap();
    let board = stereodist::calib::charuco::CharucoBoard::new(10, 7, 0.04, 0.03, d).unwrap();
    let pairs = render_charuco_pairs(&rig, &board, 6, 35.0, 1.5, 0.5, 21);
    for (i, (l, r)) in pairs.iter().enumerate() {
        l.save_png(&dir.path(&format!("left{i:02}.png"))).unwrap();
        r.save_png(&dir.path(&format!("right{i:02}.png"))).unwrap();
    }
    for side in ["left", "right"] {
        image::GrayImage::from_pixel(rig.width as u32, rig.height as u32, image::Luma([128u8]))
            .save(dir.path(&format!("{side}99.png")))
            .unwrap();
    }
    let yml = dir.path("stereo.yml");
    let out = stereodist(&[
        "calibrate",
        path_str(&dir.0),
        "--board",
        "charuco:10x7",
        "--square",
        "40mm",
        "--marker",
        "30mm",
        "--dict",
        "4x4_50",
        "-o",
        path_str(&yml),
    ]);
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("skipped:") && stderr.contains("left99.png"),
        "{stderr}"
    );
    assert!(
        stdout.contains("ChArUco board 10x7 squares (9x6 inner corners), 4x4_50"),
        "{stdout}"
    );
    let rms: f64 = stdout
        .lines()
        .find_map(|l| l.strip_prefix("rms_px: "))
        .unwrap()
        .parse()
        .unwrap();
    assert!(rms < 0.2, "{stdout}");
    let baseline_mm: f64 = stdout
        .lines()
        .find_map(|l| {
            l.strip_prefix("baseline: ")
                .and_then(|l| l.split_once("m ("))
                .and_then(|(_, r)| r.split(' ').next())
        })
        .unwrap()
        .parse()
        .unwrap();
    assert!((baseline_mm - rig.t.norm() * 1e3).abs() < 0.2, "{stdout}");
    assert!(yml.is_file());
}

#[test]
fn bad_charuco_flags_are_one_line_errors() {
    let base = [
        "calibrate",
        "/nonexistent",
        "--board",
        "charuco:7x5",
        "--square",
        "30mm",
    ];
    let with = |extra: &[&'static str]| -> Vec<&'static str> {
        base.iter().copied().chain(extra.iter().copied()).collect()
    };
    // The library names the input; the command line words it as its flag, first.
    let names_flag = |line: String, flag: &str| {
        assert!(line.starts_with(&format!("error: {flag}")), "{line}");
    };
    names_flag(
        fails(
            &with(&["--marker", "22mm", "--dict", "5x5_99"]),
            &["--dict '5x5_99'", "unknown dictionary", "4x4_50", "6x6_250"],
        ),
        "--dict '5x5_99'",
    );
    names_flag(
        fails(
            &with(&["--marker", "30mm", "--dict", "5x5_100"]),
            &["--marker", "smaller than the square"],
        ),
        "--marker: ",
    );
    names_flag(
        fails(
            &with(&["--marker", "22", "--dict", "5x5_100"]),
            &["--marker", "unit"],
        ),
        "--marker: ",
    );
    names_flag(
        fails(&with(&["--dict", "5x5_100"]), &["--marker", "22mm"]),
        "--marker: ",
    );
    names_flag(
        fails(&with(&["--marker", "22mm"]), &["--dict", "5x5_100"]),
        "--dict: ",
    );
    let squares = |board: &'static str, dict: &'static str| {
        [
            "calibrate",
            "/nonexistent",
            "--board",
            board,
            "--square",
            "30mm",
            "--marker",
            "22mm",
            "--dict",
            dict,
        ]
    };
    names_flag(
        fails(
            &squares("charuco:1x5", "5x5_100"),
            &["2 to 100 squares", "1x5"],
        ),
        "--board: ",
    );
    names_flag(
        fails(
            &squares("charuco:20x20", "4x4_50"),
            &["200 markers", "4x4_50 holds 50"],
        ),
        "--dict: ",
    );
    names_flag(
        fails(
            &[
                "calibrate",
                "/nonexistent",
                "--board",
                "9x6",
                "--square",
                "25",
            ],
            &["unit"],
        ),
        "--square: ",
    );
    fails(
        &[
            "calibrate",
            "/nonexistent",
            "--board",
            "charuco:7",
            "--square",
            "30mm",
        ],
        &["--board", "charuco:COLSxROWS"],
    );
    fails(
        &[
            "calibrate",
            "/nonexistent",
            "--board",
            "9x6",
            "--square",
            "25mm",
            "--dict",
            "4x4_50",
        ],
        &["--dict", "only for a ChArUco board"],
    );
}
