//! Writes the rendered ChArUco pairs of `tests/charuco.rs` (a 10×7 board of 40 mm
//! squares, 30 mm 5x5_100 markers, seen by `example_rig(0.75)`, every third view partly
//! outside the picture, 0.7 px blur, noise 2) for `bench/charuco_vs_opencv.py`:
//! `OUT/left01.png`, `OUT/right01.png`, …, `OUT/truth.csv` (every corner's true
//! position) and `OUT/ours.csv` (the corners stereodist finds), lines
//! `picture,id,x_px,y_px` with pixel centres at whole numbers.
//!
//!     cargo run --release -p stereodist-calibrate --example charuco_corners -- OUT

use nalgebra::Vector3;
use std::fmt::Write as _;
use stereodist::calib::charuco::{find_charuco, CharucoBoard, Dictionary};
use stereodist::rectify::to_pixel;
use stereodist_calibrate::synthetic::{charuco_poses, example_rig, render_charuco_pairs};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::path::PathBuf::from(
        std::env::args()
            .nth(1)
            .ok_or("usage: charuco_corners OUT")?,
    );
    std::fs::create_dir_all(&out)?;
    let rig = example_rig(0.75);
    let d: Dictionary = "5x5_100".parse()?;
    let board = CharucoBoard::new(10, 7, 0.04, 0.03, d)?;
    let poses = charuco_poses(&rig, &board, 12, 35.0, 11);
    let pairs = render_charuco_pairs(&rig, &board, 12, 35.0, 2.0, 0.7, 11);
    let (mut truth, mut ours) = (
        String::from("picture,id,x_px,y_px\n"),
        String::from("picture,id,x_px,y_px\n"),
    );
    for (i, ((l, r), (rv, tv))) in pairs.iter().zip(&poses).enumerate() {
        for (side, img) in [("left", l), ("right", r)] {
            let name = format!("{side}{:02}.png", i + 1);
            img.save_png(&out.join(&name))?;
            let (cam, (pr, pt)) = if side == "left" {
                (&rig.left, (*rv, *tv))
            } else {
                (&rig.right, (rig.r * rv, rig.r * tv + rig.t))
            };
            let dist = cam.dist;
            for id in 0..board.n_corners() {
                let c = board.corner(id);
                let p = pr * Vector3::new(c[0], c[1], 0.0) + pt;
                let q = to_pixel(&cam.k, dist.distort([p.x / p.z, p.y / p.z]));
                if q[0] >= 0.0
                    && q[1] >= 0.0
                    && q[0] <= (rig.width - 1) as f64
                    && q[1] <= (rig.height - 1) as f64
                {
                    let _ = writeln!(truth, "{name},{id},{:.6},{:.6}", q[0], q[1]);
                }
            }
            if let Ok(f) = find_charuco(img, &board) {
                for (id, c) in f.ids.iter().zip(&f.corners) {
                    let _ = writeln!(ours, "{name},{id},{:.6},{:.6}", c[0], c[1]);
                }
            }
        }
    }
    std::fs::write(out.join("truth.csv"), truth)?;
    std::fs::write(out.join("ours.csv"), ours)?;
    println!("{} pairs in {}", pairs.len(), out.display());
    Ok(())
}
