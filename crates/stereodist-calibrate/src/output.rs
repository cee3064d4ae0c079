//! What a calibration leaves on disk: OpenCV FileStorage YAML (what `cv2.FileStorage`
//! and stereodist's `--calib` read) and the coverage pictures of `--report`.

use crate::{Calibration, Error, Result};
use std::fmt::Write as _;
use std::path::Path;
use stereodist::calib::DistortionModel;
use stereodist::StereoCalibration;

/// Shortest text that reads back as the same `f64`, always with a `.` or an exponent so
/// OpenCV's reader takes it as a real.
fn real(v: f64) -> String {
    let s = format!("{v:?}");
    if s.contains(['.', 'e', 'E']) || !v.is_finite() {
        s
    } else {
        format!("{s}.")
    }
}

fn matrix(s: &mut String, key: &str, rows: usize, cols: usize, data: &[f64]) {
    let _ = writeln!(s, "{key}: !!opencv-matrix");
    let _ = writeln!(s, "   rows: {rows}\n   cols: {cols}\n   dt: d");
    let items: Vec<String> = data.iter().map(|v| real(*v)).collect();
    let _ = writeln!(s, "   data: [ {} ]", items.join(", "));
}

/// OpenCV FileStorage YAML of a stereo calibration, as OpenCV's `stereo_calib` sample
/// writes it (`%YAML:1.0`, `K1 D1 K2 D2 R T` and, when present, `R1 R2 P1 P2 Q`),
/// with `image_width`, `image_height`, the overall `rms_px` and
/// `translation_unit: "m"` (stereodist's reader then knows `T` is in metres; OpenCV
/// ignores it). A fisheye calibration has `D1`, `D2` as 4×1 and says its model.
pub fn to_opencv_yaml(calib: &StereoCalibration, rms_px: f64) -> String {
    let mut s = String::from("%YAML:1.0\n---\n");
    let _ = writeln!(
        s,
        "image_width: {}\nimage_height: {}",
        calib.width, calib.height
    );
    let flat3 = |m: &[[f64; 3]; 3]| m.iter().flatten().copied().collect::<Vec<f64>>();
    // cv::fisheye gives D as a 4×1 column; calibrateCamera as a 1×5 row.
    let fisheye = calib.model == DistortionModel::Equidistant;
    let d_shape = |n: usize| if fisheye { (n, 1) } else { (1, n) };
    matrix(&mut s, "K1", 3, 3, &flat3(&calib.k1));
    let (r, c) = d_shape(calib.d1.len());
    matrix(&mut s, "D1", r, c, &calib.d1);
    matrix(&mut s, "K2", 3, 3, &flat3(&calib.k2));
    let (r, c) = d_shape(calib.d2.len());
    matrix(&mut s, "D2", r, c, &calib.d2);
    matrix(&mut s, "R", 3, 3, &flat3(&calib.r));
    matrix(&mut s, "T", 3, 1, &calib.t);
    if let Some(r) = &calib.rectified {
        matrix(&mut s, "R1", 3, 3, &flat3(&r.r1));
        matrix(&mut s, "R2", 3, 3, &flat3(&r.r2));
        let flat = |m: &[[f64; 4]]| m.iter().flatten().copied().collect::<Vec<f64>>();
        matrix(&mut s, "P1", 3, 4, &flat(&r.p1));
        matrix(&mut s, "P2", 3, 4, &flat(&r.p2));
        if let Some(q) = &r.q {
            matrix(&mut s, "Q", 4, 4, &flat(q));
        }
    }
    let _ = writeln!(s, "rms_px: {}", real(rms_px));
    let _ = writeln!(s, "translation_unit: \"m\"");
    if fisheye {
        fisheye_keys(&mut s);
    }
    s
}

/// What says the coefficients are `cv::fisheye`'s: `fisheye_model: 1`, as OpenCV's
/// calibration tutorial program writes it, and ROS's `distortion_model: "equidistant"`.
/// stereodist's reader takes either; OpenCV's readers ignore keys they do not ask for.
fn fisheye_keys(s: &mut String) {
    let _ = writeln!(s, "fisheye_model: 1");
    let _ = writeln!(s, "distortion_model: \"equidistant\"");
}

/// One camera's calibration as OpenCV's `calibration` sample writes it:
/// `camera_matrix`, `distortion_coefficients`, `image_width`, `image_height`,
/// `avg_reprojection_error`.
pub fn to_opencv_mono_yaml(cal: &Calibration) -> String {
    let c = &cal.cameras[0];
    let mut s = String::from("%YAML:1.0\n---\n");
    let _ = writeln!(
        s,
        "image_width: {}\nimage_height: {}",
        cal.width, cal.height
    );
    let k = c.k();
    matrix(
        &mut s,
        "camera_matrix",
        3,
        3,
        &k.iter().flatten().copied().collect::<Vec<_>>(),
    );
    let d = c.distortion();
    matrix(&mut s, "distortion_coefficients", d.len(), 1, &d);
    let _ = writeln!(s, "avg_reprojection_error: {}", real(cal.rms_px));
    if cal.model == crate::LensModel::Fisheye {
        fisheye_keys(&mut s);
    }
    s
}

/// Where the boards fell in one camera's pictures.
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    /// Share of the picture inside at least one board's outline, 0 to 1.
    pub share: f64,
    /// Cells of a `CELLS_X`×`CELLS_Y` grid, row-major: how many boards cover each.
    pub cells: Vec<u32>,
}

/// Grid the coverage is counted on.
pub const CELLS_X: usize = 64;
/// Grid the coverage is counted on.
pub const CELLS_Y: usize = 40;

/// The outline of the corners one picture found: their convex hull, anticlockwise in
/// the picture's axes. A whole board's hull is its four outer corners (bowed a little
/// by the lens); a ChArUco picture that shows part of the board is outlined by the part
/// it shows.
fn outline(c: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = c
        .iter()
        .copied()
        .filter(|q| q[0].is_finite() && q[1].is_finite())
        .collect();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    // Andrew's monotone chain: the lower chain left to right, then the upper back.
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for backwards in [false, true] {
        let start = hull.len();
        let order: Vec<[f64; 2]> = if backwards {
            p.iter().rev().copied().collect()
        } else {
            p.clone()
        };
        for q in order {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Whether `p` lies in the convex polygon `q` (in order around it, either way).
fn inside(q: &[[f64; 2]], p: [f64; 2]) -> bool {
    if q.len() < 3 {
        return false;
    }
    let mut sign = 0.0;
    for i in 0..q.len() {
        let (a, b) = (q[i], q[(i + 1) % q.len()]);
        let cross = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
        if cross != 0.0 {
            if sign != 0.0 && cross.signum() != sign {
                return false;
            }
            sign = cross.signum();
        }
    }
    true
}

/// The coverage of the boards `views` (each the corners one picture found) in a
/// `width`×`height` picture: the cells inside each picture's outline.
pub fn coverage(views: &[Vec<[f64; 2]>], width: usize, height: usize) -> Coverage {
    let mut cells = vec![0u32; CELLS_X * CELLS_Y];
    for v in views {
        let q = outline(v);
        for (i, cell) in cells.iter_mut().enumerate() {
            let (cx, cy) = (i % CELLS_X, i / CELLS_X);
            let p = [
                (cx as f64 + 0.5) * width as f64 / CELLS_X as f64 - 0.5,
                (cy as f64 + 0.5) * height as f64 / CELLS_Y as f64 - 0.5,
            ];
            if inside(&q, p) {
                *cell += 1;
            }
        }
    }
    let share = cells.iter().filter(|&&c| c > 0).count() as f64 / cells.len() as f64;
    Coverage { share, cells }
}

/// A picture of where the corners fell: the picture's frame, the area the boards
/// covered shaded by how many boards covered it, each view's corners as dots and its
/// outline; what the user should fill is what stays white.
pub fn write_coverage_png(
    path: &Path,
    views: &[Vec<[f64; 2]>],
    width: usize,
    height: usize,
) -> Result<()> {
    let scale = (800.0 / width.max(height) as f64).min(1.0);
    let (w, h) = (
        ((width as f64) * scale).round().max(1.0) as u32,
        ((height as f64) * scale).round().max(1.0) as u32,
    );
    let cov = coverage(views, width, height);
    let max = cov.cells.iter().copied().max().unwrap_or(1).max(1) as f64;
    let mut img = image::RgbImage::from_fn(w, h, |x, y| {
        let cx = ((x as f64 + 0.5) / w as f64 * CELLS_X as f64) as usize;
        let cy = ((y as f64 + 0.5) / h as f64 * CELLS_Y as f64) as usize;
        let n = cov.cells[cy.min(CELLS_Y - 1) * CELLS_X + cx.min(CELLS_X - 1)] as f64;
        if n == 0.0 {
            image::Rgb([255, 255, 255])
        } else {
            let t = 0.35 + 0.65 * n / max;
            let g = (255.0 - 120.0 * t) as u8;
            image::Rgb([g, (255.0 - 40.0 * t) as u8, g])
        }
    });
    let palette = [
        [200u8, 30, 30],
        [30, 60, 200],
        [200, 120, 0],
        [120, 0, 160],
        [0, 130, 130],
    ];
    for (i, v) in views.iter().enumerate() {
        let colour = image::Rgb(palette[i % palette.len()]);
        let mut dot = |p: [f64; 2], r: i64| {
            let (x0, y0) = ((p[0] * scale).round() as i64, (p[1] * scale).round() as i64);
            for dy in -r..=r {
                for dx in -r..=r {
                    let (x, y) = (x0 + dx, y0 + dy);
                    if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
                        img.put_pixel(x as u32, y as u32, colour);
                    }
                }
            }
        };
        for &p in v {
            dot(p, 1);
        }
        let q = outline(v);
        if q.len() >= 3 {
            for k in 0..q.len() {
                let (a, b) = (q[k], q[(k + 1) % q.len()]);
                let steps = ((b[0] - a[0]).hypot(b[1] - a[1]) * scale).ceil().max(1.0) as usize;
                for s in 0..=steps {
                    let t = s as f64 / steps as f64;
                    dot([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])], 0);
                }
            }
        }
    }
    for x in 0..w {
        img.put_pixel(x, 0, image::Rgb([0, 0, 0]));
        img.put_pixel(x, h - 1, image::Rgb([0, 0, 0]));
    }
    for y in 0..h {
        img.put_pixel(0, y, image::Rgb([0, 0, 0]));
        img.put_pixel(w - 1, y, image::Rgb([0, 0, 0]));
    }
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| Error::invalid(path.display().to_string(), e.to_string()))?;
    stereodist::io::write_atomic(path, &bytes)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Corners over the top-left quarter of a 1280×800 picture, in no board order (as a
    /// ChArUco picture of part of the board gives them), cover that quarter and nothing
    /// else; the same corners as a full board in board order cover the same.
    #[test]
    fn a_partial_view_covers_the_hull_of_its_corners() {
        let mut grid: Vec<[f64; 2]> = (0..9)
            .flat_map(|j| {
                (0..7).map(move |i| [-0.5 + i as f64 * 640.0 / 6.0, -0.5 + j as f64 * 400.0 / 8.0])
            })
            .collect();
        let board_order = coverage(&[grid.clone()], 1280, 800);
        assert!(
            (board_order.share - 0.25).abs() < 1e-9,
            "{}",
            board_order.share
        );
        // Shuffled deterministically, and with the outer corners gone from the ends.
        grid.swap(0, 31);
        grid.reverse();
        grid.swap(3, 40);
        let shuffled = coverage(&[grid], 1280, 800);
        assert_eq!(shuffled.cells, board_order.cells);
        // A triangle covers about half of its bounding quarter.
        let tri = coverage(
            &[vec![[0.0, 0.0], [639.0, 0.0], [0.0, 399.0], [100.0, 50.0]]],
            1280,
            800,
        );
        assert!(tri.share > 0.10 && tri.share < 0.15, "{}", tri.share);
        // Two points outline nothing.
        assert_eq!(
            coverage(&[vec![[0.0, 0.0], [10.0, 10.0]]], 1280, 800).share,
            0.0
        );
    }
}
