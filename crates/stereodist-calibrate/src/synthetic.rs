//! Rendered chessboard pairs with a known rig, to measure what a calibration recovers:
//! each pixel's footprint traced back through the true lens (distortion inverted by the
//! library's [`stereodist::Distortion::undistort`]) onto the board's plane, the board
//! sampled 4×4 per pixel (antialiasing), then Gaussian sensor noise.

use nalgebra::{Matrix3, Rotation3, Vector3};
use stereodist::calib::charuco::CharucoBoard;
use stereodist::rectify::{normalise, to_pixel, Distortion};
use stereodist::{GrayImage, Intrinsics};

/// One true camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueCamera {
    /// Pinhole part.
    pub k: Intrinsics,
    /// The lens: OpenCV's Brown–Conrady or `cv::fisheye`'s equidistant model.
    pub dist: Distortion,
}

/// A true stereo rig: `x_right = R·x_left + T`, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueRig {
    /// Picture width, px.
    pub width: usize,
    /// Picture height, px.
    pub height: usize,
    /// Left camera.
    pub left: TrueCamera,
    /// Right camera.
    pub right: TrueCamera,
    /// Rotation.
    pub r: Matrix3<f64>,
    /// Translation, metres.
    pub t: Vector3<f64>,
}

/// The rig of the experiment at `scale` (1: 1280×800 px, f ≈ 1000 px): a
/// 12 cm baseline, the right camera turned by about 1°, moderate barrel distortion.
pub fn example_rig(scale: f64) -> TrueRig {
    let (w, h) = ((1280.0 * scale).round(), (800.0 * scale).round());
    let cam = |f: f64, fy: f64, dcx: f64, dcy: f64, [k1, k2, p1, p2, k3]: [f64; 5]| TrueCamera {
        k: Intrinsics {
            fx: f * scale,
            fy: fy * scale,
            cx: (w - 1.0) / 2.0 + dcx * scale,
            cy: (h - 1.0) / 2.0 + dcy * scale,
        },
        dist: Distortion::BrownConrady { k1, k2, p1, p2, k3 },
    };
    TrueRig {
        width: w as usize,
        height: h as usize,
        left: cam(
            1000.0,
            1001.5,
            12.3,
            -7.8,
            [-0.12, 0.05, 0.0008, -0.0005, 0.0],
        ),
        right: cam(
            1004.0,
            1005.0,
            -9.1,
            6.2,
            [-0.11, 0.04, -0.0006, 0.0004, 0.0],
        ),
        r: *Rotation3::from_euler_angles(
            0.4f64.to_radians(),
            -0.9f64.to_radians(),
            0.3f64.to_radians(),
        )
        .matrix(),
        t: Vector3::new(-0.12, 0.0015, -0.002),
    }
}

/// A fisheye rig at `scale` (1: 1280×800 px): equidistant lenses of f ≈ 600 px with
/// `cv::fisheye` coefficients, 120° across the picture's width and 140° across its
/// diagonal (a pinhole lens of that focal length would see 94° and 103°), the same
/// 12 cm baseline and 1° turn as [`example_rig`].
pub fn example_fisheye_rig(scale: f64) -> TrueRig {
    let (w, h) = ((1280.0 * scale).round(), (800.0 * scale).round());
    let cam = |f: f64, fy: f64, dcx: f64, dcy: f64, [k1, k2, k3, k4]: [f64; 4]| TrueCamera {
        k: Intrinsics {
            fx: f * scale,
            fy: fy * scale,
            cx: (w - 1.0) / 2.0 + dcx * scale,
            cy: (h - 1.0) / 2.0 + dcy * scale,
        },
        dist: Distortion::Fisheye { k1, k2, k3, k4 },
    };
    TrueRig {
        width: w as usize,
        height: h as usize,
        left: cam(600.0, 600.8, 8.4, -5.1, [0.03, -0.012, 0.004, -0.0008]),
        right: cam(603.0, 603.5, -6.3, 4.2, [0.026, -0.009, 0.003, -0.0006]),
        ..example_rig(scale)
    }
}

/// A deterministic generator (SplitMix64), so renders are the same on every machine.
pub struct Rng(u64);

impl Rng {
    /// Seeded.
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }
    /// Uniform in `[0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in `[a, b)`.
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.uniform()
    }
    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// The board of the renders: `long`×`short` inner corners of `square_m`, a white margin
/// of one square around the squares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderBoard {
    /// Inner corners along the long side.
    pub long: usize,
    /// Inner corners along the short side.
    pub short: usize,
    /// Square side, metres.
    pub square_m: f64,
}

fn project(cam: &TrueCamera, p: &Vector3<f64>) -> Option<[f64; 2]> {
    if p.z <= 1e-6 {
        return None;
    }
    let q = cam.dist.distort([p.x / p.z, p.y / p.z]);
    Some(to_pixel(&cam.k, q))
}

/// Board poses in the left camera's frame for `n` views: distance 0.45–1 m (for a
/// focal length of 1000 px at 1280 px wide; in proportion for others), tilted up
/// to `max_tilt_deg` about both of the board's axes, placed so the whole board (with
/// its margin and 3 % of the picture to spare) is in both pictures.
pub fn board_poses(
    rig: &TrueRig,
    board: &RenderBoard,
    n: usize,
    max_tilt_deg: f64,
    seed: u64,
) -> Vec<(Matrix3<f64>, Vector3<f64>)> {
    let mut rng = Rng::new(seed);
    let s = board.square_m;
    let centre = Vector3::new(
        (board.long - 1) as f64 * s / 2.0,
        (board.short - 1) as f64 * s / 2.0,
        0.0,
    );
    // The board's outer edge: the squares and a margin of one square.
    let (x0, x1) = (-2.0 * s, (board.long + 1) as f64 * s);
    let (y0, y1) = (-2.0 * s, (board.short + 1) as f64 * s);
    let outline = [
        Vector3::new(x0, y0, 0.0),
        Vector3::new(x1, y0, 0.0),
        Vector3::new(x1, y1, 0.0),
        Vector3::new(x0, y1, 0.0),
    ];
    let (w, h) = (rig.width as f64, rig.height as f64);
    let margin = 0.03 * w.max(h);
    // Distances in proportion to the focal length (1 for the 1000 px lens of 1280 px
    // pictures), so a wide lens sees the board as large as the lens does.
    let near = rig.left.k.fx / (1000.0 * w / 1280.0);
    let mut poses = Vec::new();
    let mut tries = 0;
    while poses.len() < n && tries < 100_000 {
        tries += 1;
        let z = rng.range(0.45, 1.0) * near;
        let (u, v) = (rng.range(0.15, 0.85) * w, rng.range(0.15, 0.85) * h);
        let k = &rig.left.k;
        // The board's centre on the ray of pixel (u, v): through the pinhole part alone
        // for a Brown–Conrady lens (its distortion moves a ray little), through the lens
        // for a fisheye, whose rays at the picture's edge a pinhole could not reach.
        let c = match rig.left.dist {
            Distortion::Fisheye { .. } => match rig.left.dist.undistort(normalise(k, [u, v])) {
                Some(q) => Vector3::new(q[0] * z, q[1] * z, z),
                None => continue,
            },
            _ => Vector3::new((u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z),
        };
        // Alternate the sign of the tilts so every view set has both.
        let i = poses.len();
        let sx = if i % 2 == 0 { 1.0 } else { -1.0 };
        let sy = if (i / 2) % 2 == 0 { 1.0 } else { -1.0 };
        let ax = sx * rng.range(0.3, 1.0) * max_tilt_deg.to_radians();
        let ay = sy * rng.range(0.3, 1.0) * max_tilt_deg.to_radians();
        let az = rng.range(-0.3, 0.3);
        let r = *Rotation3::from_euler_angles(ax, ay, az).matrix();
        let t = c - r * centre;
        let fits = |cam: &TrueCamera, to: &dyn Fn(Vector3<f64>) -> Vector3<f64>| {
            outline.iter().all(|p| {
                project(cam, &to(r * p + t)).is_some_and(|q| {
                    q[0] > margin && q[1] > margin && q[0] < w - margin && q[1] < h - margin
                })
            })
        };
        if fits(&rig.left, &|p| p) && fits(&rig.right, &|p| rig.r * p + rig.t) {
            poses.push((r, t));
        }
    }
    poses
}

/// The board seen by `cam` from pose `(r, t)` (board → camera frame), with noise of
/// `noise` grey levels (one sigma) from `rng`.
pub fn render_view(
    cam: &TrueCamera,
    width: usize,
    height: usize,
    board: &RenderBoard,
    pose: &(Matrix3<f64>, Vector3<f64>),
    noise: f64,
    rng: &mut Rng,
) -> GrayImage {
    let s = board.square_m;
    let (lo_x, hi_x) = (-2.0 * s, board.long as f64 * s + s);
    let (lo_y, hi_y) = (-2.0 * s, board.short as f64 * s + s);
    let shade = |b: [f64; 2]| -> f64 {
        if !(b[0].is_finite() && b[1].is_finite()) {
            return 90.0;
        }
        let (u, v) = (b[0] / s, b[1] / s);
        if b[0] >= lo_x + s && b[0] < hi_x - s && b[1] >= lo_y + s && b[1] < hi_y - s {
            if (u.floor() as i64 + v.floor() as i64).rem_euclid(2) == 0 {
                35.0
            } else {
                215.0
            }
        } else if b[0] >= lo_x && b[0] < hi_x && b[1] >= lo_y && b[1] < hi_y {
            215.0
        } else {
            90.0
        }
    };
    render_with(cam, width, height, pose, noise, rng, shade)
}

/// A ChArUco board seen by `cam` from pose `(r, t)` (board → camera frame; board
/// coordinates as OpenCV's, from the top-left outer corner, `y` down), on white paper
/// with a margin of half a square, noise of `noise` grey levels.
pub fn render_charuco_view(
    cam: &TrueCamera,
    width: usize,
    height: usize,
    board: &CharucoBoard,
    pose: &(Matrix3<f64>, Vector3<f64>),
    noise: f64,
    rng: &mut Rng,
) -> GrayImage {
    let m = board.square_m / 2.0;
    let (w, h) = (
        board.cols as f64 * board.square_m,
        board.rows as f64 * board.square_m,
    );
    let shade = |b: [f64; 2]| -> f64 {
        match board.is_white(b) {
            Some(true) => 215.0,
            Some(false) => 35.0,
            None if b[0] >= -m && b[1] >= -m && b[0] < w + m && b[1] < h + m => 215.0,
            None => 90.0,
        }
    };
    render_with(cam, width, height, pose, noise, rng, shade)
}

pub use stereodist::tooling::blur;

/// The picture of a plane seen by `cam` from `pose`, `shade` its grey at each point of
/// the plane (metres; non-finite off the picture's rays), 4×4 samples a pixel.
fn render_with(
    cam: &TrueCamera,
    width: usize,
    height: usize,
    pose: &(Matrix3<f64>, Vector3<f64>),
    noise: f64,
    rng: &mut Rng,
    shade: impl Fn([f64; 2]) -> f64,
) -> GrayImage {
    let d = cam.dist;
    let (r, t) = pose;
    let n = r.column(2).into_owned();
    let rt = r.transpose();
    // Board coordinates of the pixel grid's corners (pixel (x, y) spans x ± 0.5).
    let (gw, gh) = (width + 1, height + 1);
    let mut grid = vec![[f64::NAN; 2]; gw * gh];
    grid.iter_mut().enumerate().for_each(|(i, g)| {
        let px = [(i % gw) as f64 - 0.5, (i / gw) as f64 - 0.5];
        let q = normalise(&cam.k, px);
        if let Some(u) = d.undistort(q) {
            let ray = Vector3::new(u[0], u[1], 1.0);
            let den = n.dot(&ray);
            if den.abs() > 1e-12 {
                let lam = n.dot(t) / den;
                if lam > 0.0 {
                    let b = rt * (ray * lam - t);
                    *g = [b.x, b.y];
                }
            }
        }
    });
    const SS: usize = 4;
    GrayImage::from_fn(width, height, |x, y| {
        let c = [
            grid[y * gw + x],
            grid[y * gw + x + 1],
            grid[(y + 1) * gw + x],
            grid[(y + 1) * gw + x + 1],
        ];
        let mut sum = 0.0;
        for j in 0..SS {
            for i in 0..SS {
                let (a, b) = ((i as f64 + 0.5) / SS as f64, (j as f64 + 0.5) / SS as f64);
                let p = [
                    (1.0 - a) * (1.0 - b) * c[0][0]
                        + a * (1.0 - b) * c[1][0]
                        + (1.0 - a) * b * c[2][0]
                        + a * b * c[3][0],
                    (1.0 - a) * (1.0 - b) * c[0][1]
                        + a * (1.0 - b) * c[1][1]
                        + (1.0 - a) * b * c[2][1]
                        + a * b * c[3][1],
                ];
                sum += shade(p);
            }
        }
        (sum / (SS * SS) as f64 + noise * rng.normal()).clamp(0.0, 255.0) as f32
    })
}

/// `n` rendered pairs of `board` seen by `rig`, and the board poses used.
pub fn render_pairs(
    rig: &TrueRig,
    board: &RenderBoard,
    n: usize,
    max_tilt_deg: f64,
    noise: f64,
    seed: u64,
) -> Vec<(GrayImage, GrayImage)> {
    let poses = board_poses(rig, board, n, max_tilt_deg, seed);
    let mut rng = Rng::new(seed ^ 0x5eed);
    poses
        .iter()
        .map(|(r, t)| {
            let l = render_view(
                &rig.left,
                rig.width,
                rig.height,
                board,
                &(*r, *t),
                noise,
                &mut rng,
            );
            let right_pose = (rig.r * r, rig.r * t + rig.t);
            let rr = render_view(
                &rig.right,
                rig.width,
                rig.height,
                board,
                &right_pose,
                noise,
                &mut rng,
            );
            (l, rr)
        })
        .collect()
}

/// Poses of a ChArUco board in the left camera's frame for `n` views, as
/// [`board_poses`] but every third view placed so that part of the board (at least a
/// fifth of its corners) is outside the left picture; every view shows at least
/// `MIN_SHOWN` of the corners in both pictures.
pub fn charuco_poses(
    rig: &TrueRig,
    board: &CharucoBoard,
    n: usize,
    max_tilt_deg: f64,
    seed: u64,
) -> Vec<(Matrix3<f64>, Vector3<f64>)> {
    const MIN_SHOWN: f64 = 0.35;
    let mut rng = Rng::new(seed);
    let s = board.square_m;
    let centre = Vector3::new(
        board.cols as f64 * s / 2.0,
        board.rows as f64 * s / 2.0,
        0.0,
    );
    let corners: Vec<Vector3<f64>> = (0..board.n_corners())
        .map(|i| {
            let c = board.corner(i);
            Vector3::new(c[0], c[1], 0.0)
        })
        .collect();
    let (w, h) = (rig.width as f64, rig.height as f64);
    let margin = 0.02 * w.max(h);
    let mut poses = Vec::new();
    let mut tries = 0;
    while poses.len() < n && tries < 100_000 {
        tries += 1;
        let i = poses.len();
        let partial = i % 3 == 2;
        let z = rng.range(0.45, 1.0);
        let spread = if partial { (-0.1, 1.1) } else { (0.2, 0.8) };
        let (u, v) = (
            rng.range(spread.0, spread.1) * w,
            rng.range(spread.0, spread.1) * h,
        );
        let k = &rig.left.k;
        let c = Vector3::new((u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z);
        let sx = if i % 2 == 0 { 1.0 } else { -1.0 };
        let sy = if (i / 2) % 2 == 0 { 1.0 } else { -1.0 };
        let ax = sx * rng.range(0.3, 1.0) * max_tilt_deg.to_radians();
        let ay = sy * rng.range(0.3, 1.0) * max_tilt_deg.to_radians();
        let az = rng.range(-0.3, 0.3);
        let r = *Rotation3::from_euler_angles(ax, ay, az).matrix();
        let t = c - r * centre;
        let shown = |cam: &TrueCamera, to: &dyn Fn(Vector3<f64>) -> Vector3<f64>| {
            corners
                .iter()
                .filter(|p| {
                    project(cam, &to(r * *p + t)).is_some_and(|q| {
                        q[0] > margin && q[1] > margin && q[0] < w - margin && q[1] < h - margin
                    })
                })
                .count() as f64
                / corners.len() as f64
        };
        let (l, rr) = (
            shown(&rig.left, &|p| p),
            shown(&rig.right, &|p| rig.r * p + rig.t),
        );
        let ok = l >= MIN_SHOWN
            && rr >= MIN_SHOWN
            && if partial {
                l <= 0.8
            } else {
                l == 1.0 && rr == 1.0
            };
        if ok {
            poses.push((r, t));
        }
    }
    poses
}

/// `n` rendered pairs of a ChArUco `board` seen by `rig` ([`charuco_poses`]), blurred
/// by `blur_px` (the lens), then `noise` grey levels of noise (the sensor).
pub fn render_charuco_pairs(
    rig: &TrueRig,
    board: &CharucoBoard,
    n: usize,
    max_tilt_deg: f64,
    noise: f64,
    blur_px: f64,
    seed: u64,
) -> Vec<(GrayImage, GrayImage)> {
    let poses = charuco_poses(rig, board, n, max_tilt_deg, seed);
    let mut rng = Rng::new(seed ^ 0x5eed);
    poses
        .iter()
        .map(|(r, t)| {
            let l = render_charuco_view(
                &rig.left,
                rig.width,
                rig.height,
                board,
                &(*r, *t),
                0.0,
                &mut rng,
            );
            let right_pose = (rig.r * r, rig.r * t + rig.t);
            let rr = render_charuco_view(
                &rig.right,
                rig.width,
                rig.height,
                board,
                &right_pose,
                0.0,
                &mut rng,
            );
            (
                add_noise(&blur(&l, blur_px), noise, &mut rng),
                add_noise(&blur(&rr, blur_px), noise, &mut rng),
            )
        })
        .collect()
}

/// `image` with Gaussian noise of `sigma` grey levels, clamped to 0–255.
pub fn add_noise(image: &GrayImage, sigma: f64, rng: &mut Rng) -> GrayImage {
    GrayImage::from_fn(image.width(), image.height(), |x, y| {
        (image.get(x, y) as f64 + sigma * rng.normal()).clamp(0.0, 255.0) as f32
    })
}
