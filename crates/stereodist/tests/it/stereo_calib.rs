//! Stereo calibration files: every format from its fixture, the native round trip,
//! and the bad cases.

use std::path::{Path, PathBuf};
use stereodist::calib::{
    load_ros_pair, load_stereo_calib, parse_ros_pair, parse_stereo_calib, DistortionModel, Keys,
    StereoFormat, TranslationUnit,
};
use stereodist::{Error, Length, StereoCalibration};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/calib")
        .join(name)
}

fn text(name: &str) -> String {
    std::fs::read_to_string(fixture(name)).unwrap()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

/// OpenCV 5.1's stereoCalibrate + stereoRectify of the chessboard pairs (see the
/// fixtures' README): the values printed by `peer_opencv.py calib`.
fn check_opencv_values(c: &StereoCalibration) {
    assert_eq!((c.width, c.height), (640, 480));
    assert!(close(c.k1[0][0], 536.065_375_229_484_5, 1e-9), "{:?}", c.k1);
    assert!(close(c.k1[1][2], 235.53241333135514, 1e-9));
    assert!(close(c.k2[0][2], 328.32642304525325, 1e-9));
    assert_eq!(c.d1.len(), 5);
    assert!(close(c.d1[0], -0.26511712265458426, 1e-12));
    assert!(close(c.d2[4], -0.023_823_960_874_661_61, 1e-12));
    assert!(close(c.r[0][1], 0.004_127_750_312_688_487, 1e-12));
    assert!(close(c.t[0], -3.3442122555571063, 1e-12));
    assert_eq!(c.unit, TranslationUnit::Unknown);
    assert!(close(c.baseline(), 3.344886, 1e-5), "{}", c.baseline());
    let r = c.rectified.as_ref().expect("R1 R2 P1 P2 in the file");
    assert!(close(r.p2[0][3], -1802.2431515793699, 1e-9));
    assert!(close(r.baseline(), c.baseline(), 1e-9), "{}", r.baseline());
    let q = r.q.expect("Q in the file");
    assert!(close(q[3][2], 0.298_963_574_295_992_4, 1e-12));
    assert!(
        close(c.rotation_angle_deg(), 0.311422, 1e-5),
        "{}",
        c.rotation_angle_deg()
    );
}

#[test]
fn stereo_calib_opencv_yaml_fixture() {
    let path = fixture("opencv_stereo.yml");
    let c = load_stereo_calib(&path).unwrap();
    check_opencv_values(&c);
    assert!(c.source.starts_with("OpenCV YAML") && c.source.contains("opencv_stereo.yml"));
    c.check_size(640, 480).unwrap();
}

#[test]
fn stereo_calib_opencv_xml_fixture() {
    let c = load_stereo_calib(&fixture("opencv_stereo.xml")).unwrap();
    check_opencv_values(&c);
    assert!(c.source.starts_with("OpenCV XML"));
    let yaml = load_stereo_calib(&fixture("opencv_stereo.yml")).unwrap();
    assert_eq!((c.k1, c.k2, c.r, c.t), (yaml.k1, yaml.k2, yaml.r, yaml.t));
    assert_eq!(c.rectified, yaml.rectified);
}

#[test]
fn stereo_calib_opencv_sample_style_m1_m2_and_image_size() {
    // OpenCV's stereo_calib sample writes M1/M2 under %YAML:1.0; sizes as imageSize.
    let t = text("opencv_stereo.yml")
        .replace("%YAML 1.2", "%YAML:1.0")
        .replace("K1:", "M1:")
        .replace("K2:", "M2:")
        .replace("image_width: 640\n", "")
        .replace("image_height: 480\n", "");
    let c = parse_stereo_calib(&t, Path::new("intrinsics.yml")).unwrap();
    check_opencv_values(&c);
    assert!(c.keys.k1.ends_with("M1"), "{}", c.keys.k1);
    // Without any size the calibration fits any picture that holds its principal points.
    let t = t.replace("imageSize: [ 640, 480 ]\n", "");
    let c = parse_stereo_calib(&t, Path::new("intrinsics.yml")).unwrap();
    assert_eq!((c.width, c.height), (0, 0));
    c.check_size(1280, 960).unwrap();
    assert!(c.check_size(320, 240).is_err());
    let mut metres = c.clone();
    metres.scale_translation(Length::from_mm(25.0));
    let msg = metres.to_rig().unwrap_err().to_string();
    assert!(msg.contains("picture size is not stated"), "{msg}");
}

#[test]
fn stereo_calib_opencv_to_rig_needs_metres() {
    let mut c = load_stereo_calib(&fixture("opencv_stereo.yml")).unwrap();
    let msg = c.to_rig().unwrap_err().to_string();
    assert!(
        msg.contains("opencv_stereo.yml: T") && msg.contains("unit"),
        "{msg}"
    );
    c.scale_translation(Length::from_mm(25.0));
    let rig = c.to_rig().unwrap();
    assert!(
        close(rig.baseline_m, 3.344886 * 0.025, 1e-6),
        "{}",
        rig.baseline_m
    );
    assert!(close(rig.focal_px(), 538.805_054_346_642_5, 1e-9));
    assert_eq!((rig.width, rig.height), (640, 480));
    // The rig's depth from disparity agrees with Q: Z = f·B/d.
    let q = c.rectified.as_ref().unwrap().q.unwrap();
    let d = 20.0;
    let z_q = q[2][3] / (q[3][2] * d);
    assert!(close(rig.depth_m(d).unwrap(), z_q, 1e-9), "{z_q}");
}

#[test]
fn stereo_calib_ros_pair_fixture() {
    let c = load_ros_pair(&fixture("ros_left.yaml"), &fixture("ros_right.yaml")).unwrap();
    let cv = load_stereo_calib(&fixture("opencv_stereo.yml")).unwrap();
    assert_eq!(c.unit, TranslationUnit::Metres);
    assert_eq!((c.width, c.height), (640, 480));
    assert!(close(c.k1[0][0], cv.k1[0][0], 1e-9));
    assert_eq!(c.d2.len(), 5);
    // R and T recovered from R1, R2, P2 match stereoCalibrate's (T at 25 mm squares).
    for i in 0..3 {
        for j in 0..3 {
            assert!(
                close(c.r[i][j], cv.r[i][j], 1e-9),
                "{:?} vs {:?}",
                c.r,
                cv.r
            );
        }
        assert!(close(c.t[i], cv.t[i] * 0.025, 1e-9), "{:?}", c.t);
    }
    let rig = c.to_rig().unwrap();
    assert!(close(rig.baseline_m, 0.0836222, 1e-6), "{}", rig.baseline_m);
    assert!(c.source.contains("ros_left.yaml") && c.source.contains("ros_right.yaml"));
    assert_eq!(
        StereoFormat::detect(&text("ros_left.yaml")),
        Some(StereoFormat::RosPair)
    );
    let msg = load_stereo_calib(&fixture("ros_left.yaml"))
        .unwrap_err()
        .to_string();
    assert!(msg.contains("left and the right file"), "{msg}");
}

#[test]
fn stereo_calib_kitti_raw_fixture() {
    let c = load_stereo_calib(&fixture("kitti_calib_cam_to_cam.txt")).unwrap();
    assert_eq!((c.width, c.height), (1392, 512));
    assert_eq!(c.unit, TranslationUnit::Metres);
    assert!(close(c.k1[0][0], 959.791, 1e-9));
    assert!(close(c.baseline(), 0.5327, 2e-3), "{}", c.baseline());
    assert!(c.rotation_angle_deg() < 3.0, "{}", c.rotation_angle_deg());
    let rig = c.to_rig().unwrap();
    // The same rectified rig as the KITTI object calib P2/P3 (0.532725 m).
    assert_eq!((rig.width, rig.height), (1242, 375));
    assert!(close(rig.baseline_m, 0.532725, 1e-5), "{}", rig.baseline_m);
    assert!(close(rig.focal_px(), 721.5377, 1e-9));
    c.check_size(1392, 512).unwrap();
    let msg = c.check_size(1242, 375).unwrap_err().to_string();
    assert!(msg.contains("S_02") && msg.contains("1392x512"), "{msg}");
}

#[test]
fn stereo_calib_native_round_trip_every_format() {
    let mut all = vec![
        load_stereo_calib(&fixture("opencv_stereo.yml")).unwrap(),
        load_stereo_calib(&fixture("opencv_stereo.xml")).unwrap(),
        load_ros_pair(&fixture("ros_left.yaml"), &fixture("ros_right.yaml")).unwrap(),
        load_stereo_calib(&fixture("kitti_calib_cam_to_cam.txt")).unwrap(),
    ];
    let mut scaled = all[0].clone();
    scaled.scale_translation(Length::from_mm(25.0));
    all.push(scaled);
    for c in all {
        let toml = c.to_toml();
        let back = parse_stereo_calib(&toml, Path::new("rig.toml"))
            .unwrap_or_else(|e| panic!("{e}\n{toml}"));
        assert_eq!((back.width, back.height), (c.width, c.height));
        assert_eq!((back.k1, back.k2), (c.k1, c.k2));
        assert_eq!((&back.d1, &back.d2), (&c.d1, &c.d2));
        assert_eq!((back.t, back.unit, back.model), (c.t, c.unit, c.model));
        // Rotations go through rotation vectors: re-orthonormalised, within 1e-6.
        let same = |a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]| {
            (0..3).all(|i| (0..3).all(|j| close(a[i][j], b[i][j], 1e-6)))
        };
        assert!(same(&back.r, &c.r), "{:?} vs {:?}", back.r, c.r);
        match (&back.rectified, &c.rectified) {
            (Some(a), Some(b)) => {
                assert_eq!((a.p1, a.p2, a.q), (b.p1, b.p2, b.q));
                assert_eq!((a.width, a.height), (b.width, b.height));
                assert!(same(&a.r1, &b.r1) && same(&a.r2, &b.r2));
            }
            (None, None) => {}
            _ => panic!("rectified lost in the round trip"),
        }
        assert!(back.source.contains(&c.source), "{}", back.source);
        // A second trip keeps everything (rotations to 1e-12°) and does not nest the source.
        let again = parse_stereo_calib(&back.to_toml(), Path::new("rig.toml")).unwrap();
        assert_eq!(again.source, back.source);
        assert_eq!((again.k1, again.t, &again.d2), (back.k1, back.t, &back.d2));
        let (a, b) = (again.rotation_deg(), back.rotation_deg());
        assert!((0..3).all(|i| close(a[i], b[i], 1e-12)), "{a:?} vs {b:?}");
    }
}

#[test]
fn stereo_calib_native_file_on_disk() {
    let c = load_stereo_calib(&fixture("native_rig.toml")).unwrap();
    assert_eq!(c.unit, TranslationUnit::Metres);
    assert!(close(c.baseline(), 0.12, 1e-12));
    assert!(c.rectified.is_none());
    // Parallel, distortion-free, equal cameras: a rig without rectification.
    let rig = c.to_rig().unwrap();
    assert!(close(rig.baseline_m, 0.12, 1e-12) && close(rig.focal_px(), 1400.0, 0.0));
    assert!(close(rig.doffs(), 4.0, 1e-12));
    assert!(c.warnings().is_empty(), "{:?}", c.warnings());
}

/// A change to a calibration, for the table-driven cases.
type Edit = Box<dyn Fn(&mut StereoCalibration)>;

/// A plain calibration for the summary and to_rig cases.
fn synthetic() -> StereoCalibration {
    StereoCalibration {
        width: 1000,
        height: 800,
        k1: [[1000.0, 0.0, 499.5], [0.0, 1000.0, 399.5], [0.0, 0.0, 1.0]],
        d1: vec![0.0; 5],
        k2: [[1000.0, 0.0, 499.5], [0.0, 1000.0, 399.5], [0.0, 0.0, 1.0]],
        d2: vec![0.0; 5],
        model: DistortionModel::BrownConrady,
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [-0.2, 0.0, 0.0],
        unit: TranslationUnit::Metres,
        rectified: None,
        source: "test".into(),
        keys: Keys::default(),
    }
}

#[test]
fn stereo_calib_summary() {
    let c = load_stereo_calib(&fixture("kitti_calib_cam_to_cam.txt")).unwrap();
    let s = c.summary();
    for want in [
        "picture size: 1392x512 px",
        "left camera: focal 959.791 x 956.925 px, principal point (696.022, 224.181) px",
        "field of view: ",
        "distortion (Brown-Conrady): k1 = -0.36915",
        "baseline: 0.53",
        " m (",
        "rotation between the cameras: ",
        "about x ",
        "rectified: 1242x375 px, focal 721.538 px",
    ] {
        assert!(s.contains(want), "{want:?} not in\n{s}");
    }
    assert!(!s.contains("warning"), "{s}");
    let s = synthetic().summary();
    assert!(
        s.contains("field of view: 53.13° horizontal, 43.60° vertical"),
        "{s}"
    );
    assert!(s.contains("rectified: no"), "{s}");
    let s = load_stereo_calib(&fixture("opencv_stereo.yml"))
        .unwrap()
        .summary();
    assert!(s.contains("file units"), "{s}");
}

#[test]
fn stereo_calib_warnings_for_implausible_values() {
    let cases: Vec<(Edit, &str)> = vec![
        (Box::new(|c| c.k1[0][2] = 900.0), "left principal point"),
        (Box::new(|c| c.k2[1][2] = 50.0), "right principal point"),
        (Box::new(|c| c.t = [-6.0, 0.0, 0.0]), "over 5 m"),
        (Box::new(|c| c.t = [-0.0005, 0.0, 0.0]), "under 1 mm"),
        (
            Box::new(|c| {
                let a = 12f64.to_radians();
                c.r = [
                    [a.cos(), 0.0, a.sin()],
                    [0.0, 1.0, 0.0],
                    [-a.sin(), 0.0, a.cos()],
                ];
            }),
            "rotated by 12.00°",
        ),
        (Box::new(|c| c.d1[0] = -1.5), "|k1| = 1.500"),
        (Box::new(|c| c.t = [0.2, 0.0, 0.0]), "swapped"),
    ];
    assert!(synthetic().warnings().is_empty());
    for (edit, want) in cases {
        let mut c = synthetic();
        edit(&mut c);
        let w = c.warnings();
        assert!(w.iter().any(|l| l.contains(want)), "{want:?}: {w:?}");
        assert!(c.summary().contains("warning: "), "{want}");
    }
}

#[test]
fn stereo_calib_to_rig_refuses_unrectified() {
    let c = synthetic();
    let rig = c.to_rig().unwrap();
    assert!(close(rig.baseline_m, 0.2, 1e-12));
    let cases: Vec<(Edit, &str)> = vec![
        (Box::new(|c| c.d1[0] = -0.1), "distortion"),
        (
            Box::new(|c| {
                let a = 1f64.to_radians();
                c.r = [
                    [a.cos(), 0.0, a.sin()],
                    [0.0, 1.0, 0.0],
                    [-a.sin(), 0.0, a.cos()],
                ];
            }),
            "rotated by 1.0000°",
        ),
        (Box::new(|c| c.t = [-0.2, 0.01, 0.0]), "not along -x"),
        (Box::new(|c| c.k2[0][0] = 1010.0), "differ in fx"),
    ];
    for (edit, want) in cases {
        let mut c = synthetic();
        edit(&mut c);
        let msg = c.to_rig().unwrap_err().to_string();
        assert!(
            msg.contains("rectification is needed") && msg.contains(want),
            "{want}: {msg}"
        );
    }
}

/// Applies `edits` (from → to) to `name`'s text, each of which must match.
fn edited(name: &str, edits: &[(&str, &str)]) -> String {
    let mut t = text(name);
    for (from, to) in edits {
        assert!(t.contains(from), "{from:?} not in {name}");
        t = t.replacen(from, to, 1);
    }
    t
}

fn expect_err(
    result: stereodist::Result<StereoCalibration>,
    want: &[&str],
    parse_line: Option<usize>,
) {
    let err = result.expect_err("should be refused");
    let msg = err.to_string();
    for w in want {
        assert!(msg.contains(w), "{msg:?} should contain {w:?}");
    }
    assert!(!msg.contains('\n'), "one line: {msg}");
    match (parse_line, &err) {
        (Some(n), Error::Parse { line, .. }) => assert_eq!(*line, n, "{msg}"),
        (None, Error::InvalidValue { .. }) => {}
        _ => panic!("wrong kind of error: {err:?}"),
    }
}

const K1_BLOCK: &str = "K1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 536.06537522948452, 0., 342.37039758323562, 0.,\n       536.00815519732441, 235.53241333135514, 0., 0., 1. ]\n";

#[test]
fn stereo_calib_bad_opencv_yaml() {
    let p = Path::new("bad/calib.yml");
    let yml = |edits: &[(&str, &str)]| parse_stereo_calib(&edited("opencv_stereo.yml", edits), p);
    expect_err(
        yml(&[(K1_BLOCK, "")]),
        &["bad/calib.yml: K1 or M1: missing key"],
        None,
    );
    expect_err(
        yml(&[("T: !!opencv-matrix", "U: !!opencv-matrix")]),
        &["calib.yml: T: missing key"],
        None,
    );
    expect_err(
        yml(&[(K1_BLOCK, "K1: !!opencv-matrix\n   rows: 2\n   cols: 3\n   dt: d\n   data: [ 536.0, 0., 342.3, 0., 536.0, 235.5 ]\n")]),
        &["calib.yml: K1", "expected a 3x3 matrix, found 2x3"],
        None,
    );
    expect_err(
        yml(&[("   rows: 1\n   cols: 5", "   rows: 1\n   cols: 4")]),
        &["calib.yml: D1", "rows x cols = 1x4 but data has 5 numbers"],
        None,
    );
    expect_err(
        yml(&[
            (
                "data: [ -0.26511712265458426, -0.046614764207233636,",
                "data: [ -0.26511712265458426,",
            ),
            ("   rows: 1\n   cols: 5", "   rows: 1\n   cols: 3"),
            ("0.25217982756490648 ]", "]"),
        ]),
        &[
            "calib.yml: D1",
            "expected a vector of 4, 5, 8, 12, 14 numbers, found 1x3",
        ],
        None,
    );
    expect_err(
        yml(&[("536.06537522948452", ".Nan")]),
        &["calib.yml: K1", "expected a finite number, found NaN"],
        None,
    );
    expect_err(
        yml(&[("536.06537522948452", "5x6")]),
        &["K1: expected a number, found '5x6'"],
        Some(10),
    );
    expect_err(
        yml(&[(
            "data: [ -3.3442122555571063, 0.041700079361238096,\n       0.052806846022269482 ]",
            "data: [ 0., 0., 0. ]",
        )]),
        &["calib.yml: T", "zero baseline"],
        None,
    );
    expect_err(
        yml(&[("image_width: 640", "image_width: 300")]),
        &[
            "calib.yml: K1",
            "principal point (342.37039758",
            "outside the 300x480 picture",
        ],
        None,
    );
    expect_err(
        yml(&[("image_width: 640", "image_width: 64.5")]),
        &["calib.yml: image_width", "picture size"],
        None,
    );
    expect_err(
        yml(&[("image_height: 480\n", "")]),
        &["calib.yml: image_height: missing key"],
        None,
    );
    // Not a rotation: a reflection (det = −1), then a matrix that is not orthonormal.
    expect_err(
        yml(&[(
            "data: [ 0.99998527130767645, 0.0041277503126884874,\n       0.0035240381764182595, -0.0041267197375746655,\n       0.99999144015654973, -0.0002996628724777261,\n       -0.0035252449447187237, 0.00028511574093692933,\n       0.99999374565898869 ]",
            "data: [ -1., 0., 0., 0., 1., 0., 0., 0., 1. ]",
        )]),
        &["calib.yml: R", "det = -1"],
        None,
    );
    expect_err(
        yml(&[("data: [ 0.99998527130767645,", "data: [ 0.9999,")]),
        &["calib.yml: R", "not a rotation", "more than 1e-6"],
        None,
    );
    expect_err(
        yml(&[("P2: !!opencv-matrix", "P9: !!opencv-matrix")]),
        &["calib.yml: P2: missing key (R1, R2, P1 and P2 come together"],
        None,
    );
    expect_err(
        yml(&[("-1802.2431515793699", "0.")]),
        &["calib.yml: P2", "zero baseline"],
        None,
    );
    expect_err(
        yml(&[("rms: ", "K1: ")]),
        &["'K1' is given again (first on line 6)"],
        Some(83),
    );
    expect_err(yml(&[("   data: [ 536.06537522948452, 0., 342.37039758323562, 0.,\n       536.00815519732441, 235.53241333135514, 0., 0., 1. ]\n", "")]), &["K1: the matrix has no 'data'"], Some(6));
    expect_err(
        yml(&[("0., 0., 1. ]", "0., 0., 1.")]),
        &["K1: '[' is never closed"],
        Some(10),
    );
    // The size check against the pictures.
    let c = parse_stereo_calib(&text("opencv_stereo.yml"), p).unwrap();
    let msg = c.check_size(1280, 960).unwrap_err().to_string();
    assert!(
        msg.contains("bad/calib.yml: image_width/image_height")
            && msg.contains("for 640x480 pictures, but the pictures are 1280x960"),
        "{msg}"
    );
    let msg = parse_stereo_calib("hello: 1\n", p).unwrap_err().to_string();
    assert!(msg.contains("unknown stereo calibration format"), "{msg}");
    let middlebury = "cam0=[999.421 0 294.182; 0 999.421 252.932; 0 0 1]\n\
                      cam1=[999.421 0 326.96; 0 999.421 252.932; 0 0 1]\nbaseline=193.001\n";
    let err = parse_stereo_calib(middlebury, Path::new("calib.txt")).unwrap_err();
    assert_eq!(err.input(), Some(&stereodist::Input::Calib), "{err}");
    let msg = err.to_string();
    assert!(
        msg.starts_with("calib.txt: ")
            && msg.contains("dataset calibration")
            && msg.contains("--calib reads it")
            && !msg.contains("load_calib"),
        "{msg}"
    );
}

#[test]
fn stereo_calib_bad_opencv_xml() {
    let p = Path::new("bad/calib.xml");
    let xml = |edits: &[(&str, &str)]| parse_stereo_calib(&edited("opencv_stereo.xml", edits), p);
    expect_err(
        xml(&[("<K2 type_id", "<K7 type_id"), ("</K2>", "</K7>")]),
        &["calib.xml: K2 or M2: missing key"],
        None,
    );
    expect_err(
        xml(&[("<rows>3</rows>", "<rows>2</rows>")]),
        &["calib.xml: K1", "rows x cols = 2x3 but data has 9"],
        None,
    );
    expect_err(
        xml(&[("536.06537522948452", "nan")]),
        &["calib.xml: K1", "finite number"],
        None,
    );
    expect_err(
        xml(&[("536.06537522948452", "abc")]),
        &["K1: expected a number, found 'abc'"],
        Some(11),
    );
    let no_size = xml(&[
        ("<imageSize>\n  640 480</imageSize>\n", ""),
        ("<image_width>640</image_width>\n", ""),
        ("<image_height>480</image_height>\n", ""),
    ])
    .unwrap();
    assert_eq!((no_size.width, no_size.height), (0, 0));
    expect_err(xml(&[("</K1>", "")]), &["malformed XML element"], Some(7));
    expect_err(
        xml(&[("</opencv_storage>", "")]),
        &["never closed"],
        Some(2),
    );
}

#[test]
fn stereo_calib_bad_ros_pair() {
    let (lp, rp) = (Path::new("cam/left.yaml"), Path::new("cam/right.yaml"));
    let left = text("ros_left.yaml");
    let pair = |r: String| parse_ros_pair(&left, lp, &r, rp);
    expect_err(
        pair(edited("ros_right.yaml", &[("-45.056078789484246", "0.0")])),
        &["cam/right.yaml: projection_matrix", "zero baseline"],
        None,
    );
    expect_err(
        pair(edited(
            "ros_right.yaml",
            &[("image_width: 640", "image_width: 1280")],
        )),
        &[
            "cam/right.yaml: image_width/image_height",
            "1280x480 differs from the left camera's 640x480",
        ],
        None,
    );
    expect_err(
        pair(edited(
            "ros_right.yaml",
            &[("distortion_model: plumb_bob\n", "distortion_model: polka\n")],
        )),
        &["cam/right.yaml: distortion_model", "unknown model 'polka'"],
        None,
    );
    expect_err(
        pair(edited(
            "ros_right.yaml",
            &[("rows: 3\n  cols: 4", "rows: 4\n  cols: 3")],
        )),
        &[
            "cam/right.yaml: projection_matrix",
            "expected a 3x4 matrix, found 4x3",
        ],
        None,
    );
    expect_err(
        pair(edited(
            "ros_right.yaml",
            &[(
                "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [0.9997976491258155",
                "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [0.9",
            )],
        )),
        &["cam/right.yaml: rectification_matrix", "not a rotation"],
        None,
    );
    let no_k = edited("ros_right.yaml", &[("camera_matrix:", "camera_matrx:")]);
    expect_err(
        pair(no_k),
        &["cam/right.yaml: camera_matrix: missing key"],
        None,
    );
    expect_err(
        pair(edited(
            "ros_right.yaml",
            &[("data: [542.3411104430127", "data: [NaN")],
        )),
        &["cam/right.yaml: camera_matrix", "finite"],
        None,
    );
}

#[test]
fn stereo_calib_bad_kitti_raw() {
    let p = Path::new("raw/calib_cam_to_cam.txt");
    let kitti = |edits: &[(&str, &str)]| {
        parse_stereo_calib(&edited("kitti_calib_cam_to_cam.txt", edits), p)
    };
    expect_err(
        kitti(&[("T_03: -4.731050e-01 5.551470e-03 -5.250882e-03\n", "")]),
        &["calib_cam_to_cam.txt: T_03: missing key"],
        None,
    );
    expect_err(
        kitti(&[("D_02: -3.691481e-01 1.968681e-01 ", "D_02: ")]),
        &[
            "calib_cam_to_cam.txt: D_02",
            "expected a vector of 4, 5, 8, 12, 14 numbers, found 1x3",
        ],
        None,
    );
    expect_err(
        kitti(&[("R_02: 9.999758e-01", "R_02: 9.9e-01")]),
        &["calib_cam_to_cam.txt: R_02", "not a rotation"],
        None,
    );
    expect_err(
        kitti(&[("K_03: 9.037596e+02", "K_03: x")]),
        &["K_03: expected numbers, found 'x"],
        Some(20),
    );
    expect_err(
        kitti(&[(
            "K_03: 9.037596e+02 0.000000e+00 6.957519e+02",
            "K_03: 9.037596e+02 0.000000e+00 1.957519e+03",
        )]),
        &[
            "calib_cam_to_cam.txt: K_03",
            "principal point (1957.519",
            "1392x512",
        ],
        None,
    );
    expect_err(
        kitti(&[("S_rect_03: 1.242000e+03", "S_rect_03: 1.240000e+03")]),
        &["S_rect_03", "differs from S_rect_02"],
        None,
    );
    expect_err(
        kitti(&[(
            "P_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02",
            "P_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01",
        )]),
        &["P_rect_03", "zero baseline"],
        None,
    );
    expect_err(
        kitti(&[("S_02: 1.392000e+03 5.120000e+02", "S_02: 1.392000e+03")]),
        &["S_02", "expected a vector of 2 numbers"],
        None,
    );
}

#[test]
fn stereo_calib_bad_native() {
    let p = Path::new("my/rig.toml");
    let good = text("native_rig.toml");
    let native = |from: &str, to: &str| {
        assert!(good.contains(from), "{from}");
        parse_stereo_calib(&good.replacen(from, to, 1), p)
    };
    expect_err(
        native("cx_px = 642.0\n", ""),
        &["my/rig.toml: left.cx_px: missing key"],
        None,
    );
    expect_err(
        native("cx_px = 642.0", "cx_px = 642.0\ncx_px = 1"),
        &["not valid TOML: duplicate key", "'cx_px = 1'"],
        Some(15),
    );
    expect_err(
        native("cx_px = 642.0", "centre_x = 642.0"),
        &["unknown key 'left.centre_x'"],
        Some(14),
    );
    expect_err(
        native("cx_px = 642.0", "cx_px = 1642.0"),
        &["my/rig.toml: [left]", "principal point (1642"],
        None,
    );
    expect_err(
        native(
            "translation_m = [-0.12, 0.0, 0.0]",
            "translation_m = [0.0, 0.0, 0.0]",
        ),
        &["my/rig.toml: pose.translation_m", "zero baseline"],
        None,
    );
    expect_err(
        native(
            "translation_m = [-0.12, 0.0, 0.0]",
            "translation_m = [-0.12, 0.0]",
        ),
        &["pose.translation_m", "expected a vector of 3 numbers"],
        None,
    );
    expect_err(
        native("translation_unit = \"m\"", "translation_unit = \"ft\""),
        &["translation_unit", "expected \"m\" or \"unknown\""],
        None,
    );
    expect_err(
        native("focal_x_px = 1400.0", "focal_x_px = nan"),
        &["left.focal_x_px", "finite"],
        None,
    );
    expect_err(
        native("focal_x_px = 1400.0", "focal_x_px = 14OO"),
        &["not valid TOML", "'focal_x_px = 14OO'"],
        Some(11),
    );
    expect_err(
        native("version = 1", "version = 2"),
        &["my/rig.toml: version", "expected 1, found 2"],
        None,
    );
    expect_err(
        native(
            "distortion = [0.0, 0.0, 0.0, 0.0, 0.0]",
            "distortion = [0.0, 0.0,\n  0.0",
        ),
        &["not valid TOML", "expected `,`"],
        Some(19),
    );
    expect_err(
        native("width_px = 1280", "width_px = 1280.5"),
        &["my/rig.toml: width_px", "whole number"],
        None,
    );
    let c = parse_stereo_calib(&good, p).unwrap();
    let msg = c.check_size(640, 480).unwrap_err().to_string();
    assert!(
        msg.contains("my/rig.toml: width_px/height_px") && msg.contains("1280x960"),
        "{msg}"
    );
}

/// `--calib` takes the stereo formats too when they describe a parallel pair: the
/// native rig file gives the same rig as its numbers say.
#[test]
fn load_calib_accepts_a_parallel_native_rig_file() {
    let rig = stereodist::load_calib(&fixture("native_rig.toml"), 1280, 960).unwrap();
    assert!(close(rig.focal_px(), 1400.0, 1e-9));
    assert!(close(rig.baseline_m, 0.12, 1e-9));
    assert!(close(rig.doffs(), 4.0, 1e-9));
    // A picture of another size is refused, naming the sizes.
    let e = stereodist::load_calib(&fixture("native_rig.toml"), 640, 480)
        .unwrap_err()
        .to_string();
    assert!(e.contains("1280") && e.contains("640"), "{e}");
    // OpenCV's cameras are rotated and distorted: a rig alone cannot describe them.
    let e = stereodist::load_calib(&fixture("opencv_stereo.yml"), 640, 480)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not rectified"), "{e}");
}

/// OpenCV's stereo fixture with `cv::fisheye`'s 4×1 coefficients and `marks` appended.
fn fisheye_yaml(marks: &str) -> String {
    let mut t = edited(
        "opencv_stereo.yml",
        &[
            (
                "   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.26511712265458426, -0.046614764207233636,\n       0.001831896581373702, -0.00031472901621811905,\n       0.25217982756490648 ]",
                "   rows: 4\n   cols: 1\n   dt: d\n   data: [ 0.021, -0.013, 0.004, -0.0011 ]",
            ),
            (
                "   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.2805963309101136, 0.10444008752096982,\n       -0.00055832990382878459, 0.0012987125889230987,\n       -0.023823960874661609 ]",
                "   rows: 4\n   cols: 1\n   dt: d\n   data: [ 0.025, -0.01, 0.003, -0.0007 ]",
            ),
        ],
    );
    t.push_str(marks);
    t
}

#[test]
fn stereo_calib_opencv_yaml_says_fisheye() {
    let p = Path::new("fe/stereo.yml");
    for marks in [
        "fisheye_model: 1\n",
        "distortion_model: \"fisheye\"\n",
        "distortion_model: equidistant\nfisheye_model: 1\n",
    ] {
        let c = parse_stereo_calib(&fisheye_yaml(marks), p).unwrap();
        assert_eq!(c.model, DistortionModel::Equidistant, "{marks}");
        assert_eq!(c.d1, [0.021, -0.013, 0.004, -0.0011]);
        assert_eq!(c.d2, [0.025, -0.01, 0.003, -0.0007]);
        assert!(c.summary().contains("distortion (equidistant fisheye)"));
    }
    // The fisheye's own angles: at f = 536 px over 640 px, 68.0° across (by bisection
    // of θ_d(θ) in Python) where a pinhole lens would see 61.6°.
    let fov = parse_stereo_calib(&fisheye_yaml("fisheye_model: 1\n"), p)
        .unwrap()
        .fields_of_view_deg()
        .unwrap();
    let pinhole = parse_stereo_calib(&fisheye_yaml(""), p)
        .unwrap()
        .fields_of_view_deg()
        .unwrap();
    assert!((fov[0].0 - 67.997).abs() < 1e-3, "{fov:?}");
    assert!((pinhole[0].0 - 61.602).abs() < 1e-3, "{pinhole:?}");
    for marks in ["", "fisheye_model: 0\n", "distortion_model: plumb_bob\n"] {
        let c = parse_stereo_calib(&fisheye_yaml(marks), p).unwrap();
        assert_eq!(c.model, DistortionModel::BrownConrady, "{marks}");
    }
    expect_err(
        parse_stereo_calib(
            &fisheye_yaml("fisheye_model: 0\ndistortion_model: fisheye\n"),
            p,
        ),
        &[
            "fe/stereo.yml: distortion_model",
            "says fisheye (equidistant) but fisheye_model says pinhole",
        ],
        None,
    );
    expect_err(
        parse_stereo_calib(&fisheye_yaml("distortion_model: kannala\n"), p),
        &[
            "fe/stereo.yml: distortion_model",
            "expected one of plumb_bob, rational_polynomial, pinhole, equidistant, fisheye, found \"kannala\"",
        ],
        None,
    );
    expect_err(
        parse_stereo_calib(&fisheye_yaml("fisheye_model: 2\n"), p),
        &[
            "fisheye_model",
            "expected 0 (pinhole) or 1 (fisheye), found 2",
        ],
        None,
    );
    let five = format!("{}fisheye_model: 1\n", text("opencv_stereo.yml"));
    expect_err(
        parse_stereo_calib(&five, p),
        &[
            "fe/stereo.yml: D1",
            "expected a vector of 4 numbers, found 1x5",
        ],
        None,
    );
}
