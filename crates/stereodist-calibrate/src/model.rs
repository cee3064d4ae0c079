//! The camera model being estimated, with the derivatives the solver needs: a point of
//! the camera's frame to its pixel through OpenCV's pinhole + Brown–Conrady model
//! (`k1 k2 p1 p2 [k3]`) or OpenCV's equidistant fisheye (`k1 k2 k3 k4`), and the
//! Jacobians of the pixel with respect to the point and to the camera's parameters
//! `fx fy cx cy` followed by the distortion coefficients in OpenCV's order.

use nalgebra::{Matrix2x3, SMatrix, Vector2, Vector3};

/// Which lens model the calibration fits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LensModel {
    /// OpenCV's `calibrateCamera` model: radial `k1 k2` (and `k3` when `k3` is set),
    /// tangential `p1 p2`. Without `k3` the coefficient is written as 0, as OpenCV's
    /// `CALIB_FIX_K3`; ordinary lenses need no more and the extra term overfits.
    Pinhole {
        /// Fit the sixth-order radial term too (wide or strongly distorting lenses).
        k3: bool,
    },
    /// OpenCV's `cv::fisheye` model (Kannala–Brandt, equidistant): with `θ` the angle
    /// of the ray to the optical axis, `θ_d = θ·(1 + k1·θ² + k2·θ⁴ + k3·θ⁶ + k4·θ⁸)`
    /// and the normalised point `(θ_d / r)·(x, y)`; skew fixed at 0. Lenses of 100° and
    /// more, where the polynomial in `r` of the pinhole model cannot follow.
    Fisheye,
}

/// The models `--model` accepts, as a user types them.
pub const MODEL_NAMES: &[&str] = &["pinhole", "fisheye"];

impl LensModel {
    /// Distortion coefficients the model fits.
    pub fn n_dist(self) -> usize {
        match self {
            LensModel::Pinhole { k3: false } => 4,
            LensModel::Pinhole { k3: true } => 5,
            LensModel::Fisheye => 4,
        }
    }

    /// Parameters per camera: `fx fy cx cy` and the distortion coefficients.
    pub fn n_params(self) -> usize {
        4 + self.n_dist()
    }

    /// Names of the camera parameters, in the solver's order.
    pub fn param_names(self) -> &'static [&'static str] {
        match self {
            LensModel::Pinhole { .. } => {
                &["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"][..self.n_params()]
            }
            LensModel::Fisheye => &["fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"],
        }
    }

    /// The model as `--model NAME` with `--k3`: `None` for a name not in
    /// [`MODEL_NAMES`]. `k3` only means something to the pinhole model.
    pub fn from_name(name: &str, k3: bool) -> Option<Self> {
        match name {
            "pinhole" => Some(LensModel::Pinhole { k3 }),
            "fisheye" => Some(LensModel::Fisheye),
            _ => None,
        }
    }

    /// How the library reads the coefficients this model writes.
    pub fn distortion_model(self) -> stereodist::calib::DistortionModel {
        match self {
            LensModel::Pinhole { .. } => stereodist::calib::DistortionModel::BrownConrady,
            LensModel::Fisheye => stereodist::calib::DistortionModel::Equidistant,
        }
    }

    /// The coefficients as written to files: OpenCV's 5 for the pinhole model (`k3 = 0`
    /// when not fitted), `cv::fisheye`'s 4 for the fisheye model.
    pub fn written_distortion(self, fitted: &[f64]) -> Vec<f64> {
        let mut d = fitted.to_vec();
        d.resize(
            match self {
                LensModel::Pinhole { .. } => 5,
                LensModel::Fisheye => 4,
            },
            0.0,
        );
        d
    }

    /// The name printed to users.
    pub fn name(self) -> &'static str {
        match self {
            LensModel::Pinhole { k3: false } => "pinhole, k1 k2 p1 p2",
            LensModel::Pinhole { k3: true } => "pinhole, k1 k2 p1 p2 k3",
            LensModel::Fisheye => "fisheye (Kannala-Brandt, as cv::fisheye), k1 k2 k3 k4",
        }
    }
}

/// Largest number of parameters of one camera (pinhole with k3).
pub const MAX_CAMERA_PARAMS: usize = 9;

/// Jacobian of a pixel with respect to one camera's parameters (unused columns zero).
pub type CameraJacobian = SMatrix<f64, 2, MAX_CAMERA_PARAMS>;

/// A projected pixel and its derivatives.
pub struct Projection {
    /// The pixel, OpenCV's convention (pixel centres at integers).
    pub px: Vector2<f64>,
    /// `∂px/∂X` for the point `X` of the camera's frame.
    pub d_point: Matrix2x3<f64>,
    /// `∂px/∂θ` for the camera's parameters `θ` (first `n_params` columns).
    pub d_camera: CameraJacobian,
}

/// Projects `point` (camera frame, `Z > 0`) with camera parameters `cam`
/// (`fx fy cx cy` + distortion). `None` behind the camera.
pub fn project(model: LensModel, cam: &[f64], point: &Vector3<f64>) -> Option<Projection> {
    let z = point.z;
    if z.is_nan() || z <= 1e-9 {
        return None;
    }
    let (x, y) = (point.x / z, point.y / z);
    let d_norm = Matrix2x3::new(1.0 / z, 0.0, -x / z, 0.0, 1.0 / z, -y / z);
    let (fx, fy, cx, cy) = (cam[0], cam[1], cam[2], cam[3]);
    let mut d_camera = CameraJacobian::zeros();
    let (xd, yd, jxy) = match model {
        LensModel::Pinhole { k3: with_k3 } => {
            let (k1, k2, p1, p2) = (cam[4], cam[5], cam[6], cam[7]);
            let k3 = if with_k3 { cam[8] } else { 0.0 };
            let r2 = x * x + y * y;
            let r4 = r2 * r2;
            let r6 = r4 * r2;
            let g = 1.0 + k1 * r2 + k2 * r4 + k3 * r6;
            let dg = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4; // dg/d(r²)
            let xd = x * g + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let yd = y * g + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            let cross = 2.0 * x * y * dg + 2.0 * p1 * x + 2.0 * p2 * y;
            let jxy = nalgebra::Matrix2::new(
                g + 2.0 * x * x * dg + 2.0 * p1 * y + 6.0 * p2 * x,
                cross,
                cross,
                g + 2.0 * y * y * dg + 6.0 * p1 * y + 2.0 * p2 * x,
            );
            // Distortion columns: ∂(xd, yd)/∂(k1 k2 p1 p2 k3), scaled by f below.
            let cols: [(f64, f64); 5] = [
                (x * r2, y * r2),
                (x * r4, y * r4),
                (2.0 * x * y, r2 + 2.0 * y * y),
                (r2 + 2.0 * x * x, 2.0 * x * y),
                (x * r6, y * r6),
            ];
            for (i, (a, b)) in cols.iter().take(model.n_dist()).enumerate() {
                d_camera[(0, 4 + i)] = fx * a;
                d_camera[(1, 4 + i)] = fy * b;
            }
            (xd, yd, jxy)
        }
        LensModel::Fisheye => fisheye(&cam[4..8], x, y, fx, fy, &mut d_camera),
    };
    d_camera[(0, 0)] = xd;
    d_camera[(1, 1)] = yd;
    d_camera[(0, 2)] = 1.0;
    d_camera[(1, 3)] = 1.0;
    let scale = nalgebra::Matrix2::new(fx, 0.0, 0.0, fy);
    let d_point = scale * jxy * d_norm;
    Some(Projection {
        px: Vector2::new(fx * xd + cx, fy * yd + cy),
        d_point,
        d_camera,
    })
}

/// The fisheye model's distorted normalised point, its Jacobian `∂(xd, yd)/∂(x, y)`,
/// and the distortion columns of `d_camera` (scaled by `fx`, `fy`).
fn fisheye(
    k: &[f64],
    x: f64,
    y: f64,
    fx: f64,
    fy: f64,
    d_camera: &mut CameraJacobian,
) -> (f64, f64, nalgebra::Matrix2<f64>) {
    let r2 = x * x + y * y;
    let r = r2.sqrt();
    let t = r.atan();
    let t2 = t * t;
    let poly = 1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3])));
    let td = t * poly;
    let dtd = 1.0 + t2 * (3.0 * k[0] + t2 * (5.0 * k[1] + t2 * (7.0 * k[2] + t2 * 9.0 * k[3])));
    // s = θ_d / r and (ds/dr) / r; near the axis their limits (θ ≈ r − r³/3).
    let (s, ds_r, t_r) = if r > 1e-8 {
        let s = td / r;
        let ds = (dtd / (1.0 + r2) * r - td) / r2;
        (s, ds / r, t / r)
    } else {
        (1.0, 2.0 * (k[0] - 1.0 / 3.0), 1.0)
    };
    let jxy = nalgebra::Matrix2::new(
        s + ds_r * x * x,
        ds_r * x * y,
        ds_r * x * y,
        s + ds_r * y * y,
    );
    // ∂θ_d/∂k_i = θ^(2i+3), times (x, y)/r.
    let mut p = t_r * t2;
    for i in 0..4 {
        d_camera[(0, 4 + i)] = fx * x * p;
        d_camera[(1, 4 + i)] = fy * y * p;
        p *= t2;
    }
    (x * s, y * s, jxy)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(
        model: LensModel,
        cam: &[f64],
        lens: stereodist::rectify::Distortion,
        p: Vector3<f64>,
    ) {
        let pr = project(model, cam, &p).unwrap();
        let k = stereodist::Intrinsics {
            fx: cam[0],
            fy: cam[1],
            cx: cam[2],
            cy: cam[3],
        };
        let lib = stereodist::rectify::to_pixel(&k, lens.distort([p.x / p.z, p.y / p.z]));
        assert!((lib[0] - pr.px.x).abs() < 1e-9 && (lib[1] - pr.px.y).abs() < 1e-9);
        for i in 0..model.n_params() {
            let h = 1e-6 * cam[i].abs().max(1e-3);
            let (mut a, mut b) = (cam.to_vec(), cam.to_vec());
            a[i] += h;
            b[i] -= h;
            let num = (project(model, &a, &p).unwrap().px - project(model, &b, &p).unwrap().px)
                / (2.0 * h);
            for r in 0..2 {
                let e = (num[r] - pr.d_camera[(r, i)]).abs();
                assert!(
                    e < 1e-5 * (1.0 + num[r].abs()),
                    "{model:?} param {i} row {r}: {num} vs {}",
                    pr.d_camera
                );
            }
        }
        for i in 0..3 {
            let h = 1e-7;
            let (mut a, mut b) = (p, p);
            a[i] += h;
            b[i] -= h;
            let num = (project(model, cam, &a).unwrap().px - project(model, cam, &b).unwrap().px)
                / (2.0 * h);
            for r in 0..2 {
                let e = (num[r] - pr.d_point[(r, i)]).abs();
                assert!(
                    e < 1e-4 * (1.0 + num[r].abs()),
                    "{model:?} point {i} row {r}"
                );
            }
        }
        assert!(project(model, cam, &Vector3::new(0.0, 0.0, -1.0)).is_none());
    }

    /// The analytic derivatives against central differences, and the pixel against the
    /// library's own distortion model (the one rectification uses).
    #[test]
    fn derivatives_match_finite_differences_and_the_library_model() {
        let cam = [
            812.0, 809.0, 330.0, 241.0, -0.21, 0.08, 0.0012, -0.0007, 0.03,
        ];
        let lens = stereodist::rectify::Distortion::from_opencv(&cam[4..]).unwrap();
        check(
            LensModel::Pinhole { k3: true },
            &cam,
            lens,
            Vector3::new(0.21, -0.13, 0.9),
        );
    }

    /// The same for the fisheye model, near the axis, at 40° and at 62° off it.
    #[test]
    fn fisheye_derivatives_match_finite_differences_and_the_library_model() {
        let cam = [455.0, 452.5, 641.3, 398.2, 0.021, -0.013, 0.004, -0.0011];
        let lens = stereodist::rectify::Distortion::Fisheye {
            k1: cam[4],
            k2: cam[5],
            k3: cam[6],
            k4: cam[7],
        };
        for p in [
            Vector3::new(1e-10, -2e-10, 1.0),
            Vector3::new(0.21, -0.13, 0.29),
            Vector3::new(-1.4, 0.9, 0.88),
        ] {
            check(LensModel::Fisheye, &cam, lens, p);
        }
    }
}
