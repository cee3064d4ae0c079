//! The ChArUco layout against OpenCV's: boards drawn by OpenCV's own
//! `CharucoBoard.generateImage` (written by `bench/gen_charuco_fixtures.py`, 60 px a
//! square, 30 px margin) compared cell by cell with [`CharucoBoard::is_white`], then
//! found by the detector with every marker and corner where OpenCV put them.

use std::path::PathBuf;
use stereodist::calib::charuco::{find_charuco, CharucoBoard, Dictionary};

const SQUARE_PX: f64 = 60.0;
const MARGIN_PX: f64 = 30.0;

fn fixtures() -> Vec<(CharucoBoard, stereodist::GrayImage, String)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/charuco");
    let mut out = Vec::new();
    for name in [
        "charuco_7x5_4x4_50",
        "charuco_6x6_5x5_100",
        "charuco_5x8_6x6_250",
        "charuco_4x3_7x7_1000",
    ] {
        let parts: Vec<&str> = name.split('_').collect();
        let (c, r) = parts[1].split_once('x').unwrap();
        let dict: Dictionary = format!("{}_{}", parts[2], parts[3]).parse().unwrap();
        let board =
            CharucoBoard::new(c.parse().unwrap(), r.parse().unwrap(), 0.03, 0.0225, dict).unwrap();
        let img = stereodist::load_gray(&dir.join(format!("{name}.png"))).unwrap();
        out.push((board, img, name.to_string()));
    }
    out
}

/// OpenCV's pixel `i` spans `[i, i + 1)` of its drawing; board metres to that.
fn to_px(b: [f64; 2]) -> [f64; 2] {
    [
        MARGIN_PX + b[0] / 0.03 * SQUARE_PX,
        MARGIN_PX + b[1] / 0.03 * SQUARE_PX,
    ]
}

#[test]
fn the_layout_is_opencvs_cell_by_cell() {
    for (board, img, name) in fixtures() {
        let g = board.dictionary.marker_bits + 2;
        let cell = board.marker_m / g as f64;
        let mut checked = 0;
        let mut check = |b: [f64; 2]| {
            let p = to_px(b);
            let white = img.get(p[0] as usize, p[1] as usize) > 128.0;
            assert_eq!(board.is_white(b), Some(white), "{name} at {b:?} (px {p:?})");
            checked += 1;
        };
        for y in 0..board.rows {
            for x in 0..board.cols {
                let s = board.square_m;
                // Near a square's corner: outside any marker.
                check([x as f64 * s + 0.1 * s, y as f64 * s + 0.1 * s]);
            }
        }
        for id in 0..board.n_markers() {
            let tl = board.marker_corners(id)[0];
            for cy in 0..g {
                for cx in 0..g {
                    check([
                        tl[0] + (cx as f64 + 0.5) * cell,
                        tl[1] + (cy as f64 + 0.5) * cell,
                    ]);
                }
            }
        }
        assert!(checked > board.n_markers() * g * g, "{name}");
    }
}

#[test]
fn opencvs_boards_are_found_with_every_marker_and_corner() {
    for (board, img, name) in fixtures() {
        let found = find_charuco(&img, &board).unwrap();
        let ids: Vec<usize> = found.markers.iter().map(|m| m.id).collect();
        assert_eq!(ids, (0..board.n_markers()).collect::<Vec<_>>(), "{name}");
        assert_eq!(
            found.ids,
            (0..board.n_corners()).collect::<Vec<_>>(),
            "{name}"
        );
        for m in &found.markers {
            // The marker's top-left corner as printed is its first.
            let t = to_px(board.marker_corners(m.id)[0]);
            let c = m.corners[0];
            assert!(
                (c[0] + 0.5 - t[0]).hypot(c[1] + 0.5 - t[1]) < 1.5,
                "{name} marker {} {c:?} {t:?}",
                m.id
            );
        }
        let mut worst: f64 = 0.0;
        for (id, c) in found.ids.iter().zip(&found.corners) {
            let t = to_px(board.corner(*id));
            // Our pixel centres are whole numbers: OpenCV's pixel i is centred on i.
            worst = worst.max((c[0] + 0.5 - t[0]).hypot(c[1] + 0.5 - t[1]));
        }
        println!("{name}: worst corner {worst:.4} px");
        assert!(worst < 0.01, "{name}: {worst}");
    }
}
