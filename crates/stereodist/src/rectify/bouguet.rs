//! Stereo rectification (Bouguet's method, as OpenCV's `stereoRectify`) and the removal
//! of a known convergence (toe-in) angle.
//!
//! Input is a calibrated pair in OpenCV's convention: intrinsics and distortion of each
//! camera, and the pose of the right camera relative to the left, `x₂ = R·x₁ + T`
//! (a point's coordinates in the left camera's frame `x₁` and in the right camera's
//! frame `x₂`, metres; both frames X right, Y down, Z forward). For a right camera
//! beside the left one on its right, `T ≈ (−B, 0, 0)`.
//!
//! [`stereo_rectify`] turns each camera by half the rotation between them and then both
//! together so the baseline is horizontal ([`Rectification::r1`], [`Rectification::r2`]:
//! a point of the camera's frame to the rectified frame), and gives the new pinhole
//! cameras ([`Rectification::p1`], [`Rectification::p2`], [`Rectification::q`]) with a
//! common focal length and a common principal point, OpenCV's default
//! `CALIB_ZERO_DISPARITY` with `alpha = −1` (no extra scaling): a point at infinity has
//! disparity 0, and `Z = f·B/d` in the rectified left camera's frame. The rectified
//! pictures have the original size.
//!
//! Pixels are mapped both ways: [`RectifiedCamera::to_original`] (rectified ray →
//! rotate back → distort → original pixel; what [`RectifyMap`] tabulates for
//! [`remap`]) and [`RectifiedCamera::to_rectified`] (undistort → rotate → project), so
//! points matched in rectified pictures can be reported in the original pixels.

use crate::camera::{CameraSource, Intrinsics, Rig};
use crate::error::{Error, Result};
use crate::geometry::{
    check_rotation, cross, mat3_mul, mat3_transpose, mat3_vec, norm, rodrigues, rotation_about_y,
    rotation_vector, Mat3, IDENTITY,
};
use crate::image::GrayImage;
use crate::rectify::{normalise, to_pixel, Distortion};
use crate::units::{Angle, Length};

// ---- rectification -------------------------------------------------------------------

/// One camera of a rectified pair: the original camera, the rectifying rotation and the
/// new pinhole camera.
#[derive(Debug, Clone, PartialEq)]
pub struct RectifiedCamera {
    /// The original intrinsics.
    pub original: Intrinsics,
    /// The original lens distortion.
    pub distortion: Distortion,
    /// The rectifying rotation: a point in the original camera's frame to the rectified
    /// camera's frame (OpenCV's `R1` / `R2`).
    pub rotation: Mat3,
    /// The rectified pinhole camera (no distortion).
    pub rectified: Intrinsics,
}

impl RectifiedCamera {
    /// The rectified pixel showing what the original pixel `px` shows: undistort →
    /// rotate → project. `None` when undistortion fails or the ray turns behind the
    /// rectified camera.
    pub fn to_rectified(&self, px: [f64; 2]) -> Option<[f64; 2]> {
        let n = self.distortion.undistort(normalise(&self.original, px))?;
        let ray = mat3_vec(&self.rotation, [n[0], n[1], 1.0]);
        (ray[2] > 0.0).then(|| to_pixel(&self.rectified, [ray[0] / ray[2], ray[1] / ray[2]]))
    }

    /// The original pixel showing what the rectified pixel `px` shows: rectified ray →
    /// rotate back → distort → original pixel. `None` when the ray points behind the
    /// original camera.
    pub fn to_original(&self, px: [f64; 2]) -> Option<[f64; 2]> {
        let n = normalise(&self.rectified, px);
        let ray = mat3_vec(&mat3_transpose(&self.rotation), [n[0], n[1], 1.0]);
        if ray[2] <= 0.0 {
            return None;
        }
        let d = self.distortion.distort([ray[0] / ray[2], ray[1] / ray[2]]);
        let p = to_pixel(&self.original, d);
        (p[0].is_finite() && p[1].is_finite()).then_some(p)
    }

    /// The rectified pixel of a point in the original camera's frame, metres.
    pub fn project(&self, point: [f64; 3]) -> Option<[f64; 2]> {
        let q = mat3_vec(&self.rotation, point);
        (q[2] > 0.0).then(|| to_pixel(&self.rectified, [q[0] / q[2], q[1] / q[2]]))
    }

    /// The lookup table for [`remap`]: for every pixel of a `width`×`height` rectified
    /// picture, the original pixel it shows (NaN where none).
    pub fn map(&self, width: usize, height: usize) -> RectifyMap {
        let n = width * height;
        let mut x = Vec::with_capacity(n);
        let mut y = Vec::with_capacity(n);
        for v in 0..height {
            for u in 0..width {
                match self.to_original([u as f64, v as f64]) {
                    Some(p) => {
                        x.push(p[0] as f32);
                        y.push(p[1] as f32);
                    }
                    None => {
                        x.push(f32::NAN);
                        y.push(f32::NAN);
                    }
                }
            }
        }
        RectifyMap {
            width,
            height,
            x,
            y,
        }
    }
}

/// A rectified stereo pair, as OpenCV's `stereoRectify` gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct Rectification {
    /// Size of the original and of the rectified pictures, px.
    pub width: usize,
    /// Picture height, px (the rectified pictures have the original size).
    pub height: usize,
    /// The left camera, original and rectified.
    pub left: RectifiedCamera,
    /// The right camera, original and rectified.
    pub right: RectifiedCamera,
    /// OpenCV's `R1`: left camera frame → rectified left frame.
    pub r1: Mat3,
    /// OpenCV's `R2`: right camera frame → rectified right frame.
    pub r2: Mat3,
    /// OpenCV's `P1 = [f 0 cx 0; 0 f cy 0; 0 0 1 0]`.
    pub p1: [[f64; 4]; 3],
    /// OpenCV's `P2 = [f 0 cx f·Tx; 0 f cy 0; 0 0 1 0]`, `Tx = −B`.
    pub p2: [[f64; 4]; 3],
    /// OpenCV's disparity-to-depth matrix: `Q·(x, y, d, 1)ᵀ = W·(X, Y, Z, 1)ᵀ` in the
    /// rectified left camera's frame.
    pub q: [[f64; 4]; 4],
    /// The right rectified camera's centre is at `(B, 0, 0)` in the rectified left frame.
    pub baseline_m: f64,
}

/// Lookup tables for [`remap`]: rectified pixel `(u, v)` shows the original pixel
/// `(x[v·width + u], y[v·width + u])`; NaN where no original pixel does.
#[derive(Debug, Clone, PartialEq)]
pub struct RectifyMap {
    /// Width of the output picture, px.
    pub width: usize,
    /// Height of the output picture, px.
    pub height: usize,
    /// Source column of each output pixel, row-major.
    pub x: Vec<f32>,
    /// Source row of each output pixel, row-major.
    pub y: Vec<f32>,
}

/// The maps of both cameras of a [`Rectification`].
#[derive(Debug, Clone, PartialEq)]
pub struct RectifyMaps {
    /// The map of the left picture.
    pub left: RectifyMap,
    /// The map of the right picture.
    pub right: RectifyMap,
}

/// Resamples `source` through `map` (bilinear). Rectified pixels whose source lies
/// outside the picture (beyond its span `−0.5..w − 0.5`, `−0.5..h − 0.5`) or have no
/// source (NaN in the map) are 0 (black), as OpenCV's `remap` with a constant border.
pub fn remap(source: &GrayImage, map: &RectifyMap) -> GrayImage {
    let (w, h) = (source.width() as f64, source.height() as f64);
    GrayImage::from_fn(map.width, map.height, |u, v| {
        let i = v * map.width + u;
        let (x, y) = (map.x[i] as f64, map.y[i] as f64);
        if x >= -0.5 && x <= w - 0.5 && y >= -0.5 && y <= h - 0.5 {
            source.sample(x, y)
        } else {
            0.0
        }
    })
}

/// Projective resampling of a picture by a homography `h` (3×3): the output pixel `p`
/// takes the source at `h·p` (homogeneous), bilinear, 0 outside. With
/// `h = K_src·R·K_out⁻¹` this renders a camera turned by `R` (camera-to-source frame).
pub fn warp_homography(
    source: &GrayImage,
    h: &Mat3,
    out_width: usize,
    out_height: usize,
) -> GrayImage {
    let (w, hh) = (source.width() as f64, source.height() as f64);
    GrayImage::from_fn(out_width, out_height, |u, v| {
        let q = mat3_vec(h, [u as f64, v as f64, 1.0]);
        if q[2] <= 0.0 {
            return 0.0;
        }
        let (x, y) = (q[0] / q[2], q[1] / q[2]);
        if x >= -0.5 && x <= w - 0.5 && y >= -0.5 && y <= hh - 0.5 {
            source.sample(x, y)
        } else {
            0.0
        }
    })
}

fn check_intrinsics(what: &str, k: &Intrinsics, width: usize, height: usize) -> Result<()> {
    if !(k.fx.is_finite() && k.fy.is_finite() && k.fx > 0.0 && k.fy > 0.0) {
        return Err(Error::invalid(
            format!("{what} focal length"),
            format!("must be > 0 px, found fx = {}, fy = {}", k.fx, k.fy),
        ));
    }
    if !(k.cx.is_finite() && k.cy.is_finite()) {
        return Err(Error::invalid(
            format!("{what} principal point"),
            format!("must be finite, found ({}, {})", k.cx, k.cy),
        ));
    }
    if width == 0 || height == 0 {
        return Err(Error::invalid(
            "image size",
            format!("must be at least 1x1, found {width}x{height}"),
        ));
    }
    Ok(())
}

/// Bouguet's rectification, as OpenCV's `stereoRectify` with `CALIB_ZERO_DISPARITY`
/// and `alpha = −1` (no scaling to keep or crop the picture's valid area).
///
/// `r`, `t`: the right camera relative to the left, `x₂ = R·x₁ + T`, `T` in metres.
/// The focal length is the mean of the two cameras' `fy` (as OpenCV 4 and later); the
/// principal point puts the mean of the four rectified
/// corners at the picture centre, averaged over both cameras.
///
/// Refused (`Error::InvalidValue`): `r` not a rotation (det = +1, orthonormal within
/// [`ROTATION_TOLERANCE`](crate::geometry::ROTATION_TOLERANCE)), a zero or non-finite baseline, a baseline mostly vertical
/// (over-under rigs are not handled), a right camera that is left of the left one
/// (swap the pictures), bad intrinsics or distortion coefficients.
pub fn stereo_rectify(
    k1: &Intrinsics,
    d1: &Distortion,
    k2: &Intrinsics,
    d2: &Distortion,
    r: &Mat3,
    t: &[f64; 3],
    size: (usize, usize),
) -> Result<Rectification> {
    let (width, height) = size;
    check_intrinsics("left camera", k1, width, height)?;
    check_intrinsics("right camera", k2, width, height)?;
    d1.validate()?;
    d2.validate()?;
    check_rotation("rotation R between the cameras", r)?;
    if t.iter().any(|v| !v.is_finite()) || norm(*t) == 0.0 {
        return Err(Error::invalid(
            "baseline",
            format!(
                "the translation T between the cameras must be a non-zero vector of finite numbers, found {t:?} m"
            ),
        ));
    }
    let (r1, r2) = rectifying_rotations(r, t)?;
    let t_new = mat3_vec(&r2, *t);
    let tx = t_new[0];

    // Common focal length: the mean of the two cameras' fy, as OpenCV 4 and later
    // (OpenCV 2–3 took the smaller one, shrunk for barrel distortion).
    let fc = (k1.fy + k2.fy) / 2.0;
    if !(fc.is_finite() && fc > 0.0) {
        return Err(Error::invalid(
            "rectified focal length",
            format!("the distortion leaves no usable focal length ({fc} px)"),
        ));
    }

    // Principal points: the mean of the rectified corners at the picture centre.
    let cc = [
        centred_principal_point(k1, d1, &r1, fc, size),
        centred_principal_point(k2, d2, &r2, fc, size),
    ];
    // CALIB_ZERO_DISPARITY: one principal point for both.
    let cx = (cc[0][0] + cc[1][0]) / 2.0;
    let cy = (cc[0][1] + cc[1][1]) / 2.0;
    let rect = Intrinsics {
        fx: fc,
        fy: fc,
        cx,
        cy,
    };
    let p1 = [[fc, 0.0, cx, 0.0], [0.0, fc, cy, 0.0], [0.0, 0.0, 1.0, 0.0]];
    let p2 = [
        [fc, 0.0, cx, fc * tx],
        [0.0, fc, cy, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ];
    let q = [
        [1.0, 0.0, 0.0, -cx],
        [0.0, 1.0, 0.0, -cy],
        [0.0, 0.0, 0.0, fc],
        [0.0, 0.0, -1.0 / tx, 0.0],
    ];
    Ok(Rectification {
        width,
        height,
        left: RectifiedCamera {
            original: *k1,
            distortion: *d1,
            rotation: r1,
            rectified: rect,
        },
        right: RectifiedCamera {
            original: *k2,
            distortion: *d2,
            rotation: r2,
            rectified: rect,
        },
        r1,
        r2,
        p1,
        p2,
        q,
        baseline_m: -tx,
    })
}

/// The rectifying rotations of the left and right cameras: half of `r` each
/// (`r_r = R^(−1/2)`), then both together so the baseline lies along X. Refuses a
/// baseline mostly vertical or a right camera left of the left one.
fn rectifying_rotations(r: &Mat3, t: &[f64; 3]) -> Result<(Mat3, Mat3)> {
    // Half the rotation for each camera: r_r = R^(−1/2).
    let om = rotation_vector(r);
    let r_r = rodrigues([-0.5 * om[0], -0.5 * om[1], -0.5 * om[2]]);
    let tt = mat3_vec(&r_r, *t);
    if tt[1].abs() >= tt[0].abs() {
        return Err(Error::invalid(
            "baseline",
            format!("T = {t:?} m is mostly vertical; only side-by-side rigs are rectified"),
        ));
    }
    if tt[0] > 0.0 {
        return Err(Error::invalid(
            "baseline",
            format!(
                "T = {t:?} m puts the right camera to the left of the left camera (OpenCV's T has x < 0 for a right camera on the right); swap the pictures"
            ),
        ));
    }
    // Then both together so the baseline lies along X.
    let nt = norm(tt);
    let uu = [if tt[0] > 0.0 { 1.0 } else { -1.0 }, 0.0, 0.0];
    let ww = cross(tt, uu);
    let nw = norm(ww);
    let wr = if nw > 0.0 {
        let a = (tt[0].abs() / nt).clamp(-1.0, 1.0).acos() / nw;
        rodrigues([ww[0] * a, ww[1] * a, ww[2] * a])
    } else {
        IDENTITY
    };
    let r1 = mat3_mul(&wr, &mat3_transpose(&r_r));
    let r2 = mat3_mul(&wr, &r_r);
    Ok((r1, r2))
}

/// The principal point of one rectified camera (rotation `rk`, focal length `fc`) that
/// puts the mean of its rectified picture corners at the picture centre.
fn centred_principal_point(
    k: &Intrinsics,
    d: &Distortion,
    rk: &Mat3,
    fc: f64,
    (width, height): (usize, usize),
) -> [f64; 2] {
    let (nx, ny) = (width as f64, height as f64);
    let corners = [
        [0.0, 0.0],
        [nx - 1.0, 0.0],
        [0.0, ny - 1.0],
        [nx - 1.0, ny - 1.0],
    ];
    let mut c = [(nx - 1.0) / 2.0, (ny - 1.0) / 2.0];
    let mut sum = [0.0, 0.0];
    let mut n = 0usize;
    for p in corners {
        let Some(u) = d.undistort(normalise(k, p)) else {
            continue;
        };
        let q = mat3_vec(rk, [u[0], u[1], 1.0]);
        if q[2] > 0.0 {
            sum[0] += fc * q[0] / q[2];
            sum[1] += fc * q[1] / q[2];
            n += 1;
        }
    }
    if n > 0 {
        c[0] -= sum[0] / n as f64;
        c[1] -= sum[1] / n as f64;
    }
    c
}

impl Rectification {
    /// The rectified pair as a [`Rig`], for [`crate::measure::measure_point`] and
    /// [`crate::dense::compute_disparity`] on pictures passed through [`Rectification::rectify_pair`].
    pub fn rig(&self) -> Result<Rig> {
        Rig::new(
            self.width,
            self.height,
            self.left.rectified,
            self.right.rectified,
            Length::from_m(self.baseline_m),
            CameraSource("rectified (Bouguet)".into()),
        )
    }

    /// Both cameras' lookup tables.
    pub fn maps(&self) -> RectifyMaps {
        RectifyMaps {
            left: self.left.map(self.width, self.height),
            right: self.right.map(self.width, self.height),
        }
    }

    /// Rectifies both pictures (bilinear, 0 outside, see [`remap`]).
    pub fn rectify_pair(&self, left: &GrayImage, right: &GrayImage) -> (GrayImage, GrayImage) {
        let maps = self.maps();
        (remap(left, &maps.left), remap(right, &maps.right))
    }

    /// The 3-D point in the rectified left camera's frame for a rectified left pixel and
    /// its disparity, through `Q`; `None` for `d ≤ 0`.
    pub fn reproject(&self, px: [f64; 2], disparity_px: f64) -> Option<[f64; 3]> {
        let v = [px[0], px[1], disparity_px, 1.0];
        let h: Vec<f64> = self
            .q
            .iter()
            .map(|row| row.iter().zip(v).map(|(a, b)| a * b).sum())
            .collect();
        (h[3] > 0.0).then(|| [h[0] / h[3], h[1] / h[3], h[2] / h[3]])
    }
}

/// The rectifying rotations of a toed-in pair: each camera turned inwards by half the
/// convergence `angle` about its Y axis, the left one to the right (+X) and the right
/// one to the left, so their optical axes cross in front of the rig.
///
/// Returns `(R1, R2)` as [`Rectification::r1`] / [`Rectification::r2`]: a point of the
/// toed-in camera's frame to the parallel (rectified) frame, `R1 = R_y(+angle/2)`,
/// `R2 = R_y(−angle/2)` (see [`rotation_about_y`]). The pose of the pair in OpenCV's
/// convention is then `R = R_y(angle)`, `T = −R_y(angle/2)·(B, 0, 0)`, and
/// [`stereo_rectify`] of that pose gives these same rotations. A negative angle is a
/// divergent pair.
pub fn convergence_rotation(angle: Angle) -> (Mat3, Mat3) {
    let half = Angle::from_rad(angle.rad() / 2.0);
    let minus = Angle::from_rad(-angle.rad() / 2.0);
    (rotation_about_y(half), rotation_about_y(minus))
}

/// Rectification of a toed-in pair of identical distortion-free cameras with a known
/// convergence `angle` and baseline: [`stereo_rectify`] of the pose described at
/// [`convergence_rotation`].
pub fn rectify_convergence(
    k: &Intrinsics,
    angle: Angle,
    baseline: Length,
    size: (usize, usize),
) -> Result<Rectification> {
    let b = baseline.m();
    if !(b.is_finite() && b > 0.0) {
        return Err(Error::invalid(
            "baseline",
            format!("must be > 0, found {b} m"),
        ));
    }
    let a = angle.rad();
    if !(a.is_finite() && a.abs() < std::f64::consts::FRAC_PI_2) {
        return Err(Error::invalid(
            "convergence angle",
            format!("must lie within ±90°, found {}°", a.to_degrees()),
        ));
    }
    let r = rotation_about_y(angle);
    let half = rotation_about_y(Angle::from_rad(a / 2.0));
    let c = mat3_vec(&half, [b, 0.0, 0.0]);
    let t = [-c[0], -c[1], -c[2]];
    stereo_rectify(k, &Distortion::None, k, &Distortion::None, &r, &t, size)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{mat3_det, mat3_inverse};

    fn max_diff(a: &Mat3, b: &Mat3) -> f64 {
        a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn rectify_rodrigues_round_trip() {
        for v in [
            [0.0, 0.0, 0.0],
            [1e-9, -2e-9, 0.5e-9],
            [0.01, -0.02, 0.03],
            [0.3, 1.0, -0.7],
            [0.0, std::f64::consts::PI - 1e-6, 0.0],
            [std::f64::consts::PI / 3f64.sqrt(); 3],
        ] {
            let r = rodrigues(v);
            check_rotation("R", &r).unwrap();
            let back = rodrigues(rotation_vector(&r));
            assert!(max_diff(&r, &back) < 1e-9, "{v:?}");
        }
        // Y down: a positive turn about Y takes the optical axis towards +X.
        let z = mat3_vec(&rotation_about_y(Angle::from_deg(10.0)), [0.0, 0.0, 1.0]);
        assert!(z[0] > 0.17 && z[0] < 0.18);
        let ry = rodrigues([0.0, 0.3, 0.0]);
        assert!(max_diff(&ry, &rotation_about_y(Angle::from_rad(0.3))) < 1e-15);
    }

    #[test]
    fn rectify_invert_and_det() {
        let m = [[2.0, 1.0, 0.0], [0.0, 3.0, 1.0], [1.0, 0.0, 1.0]];
        assert_eq!(mat3_det(&m), 7.0);
        let inv = mat3_inverse(&m).unwrap();
        assert!(max_diff(&mat3_mul(&m, &inv), &IDENTITY) < 1e-15);
        assert!(mat3_inverse(&[[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]]).is_none());
    }

    fn rig_pose() -> (Intrinsics, Intrinsics, Mat3, [f64; 3]) {
        let k1 = Intrinsics {
            fx: 700.0,
            fy: 702.0,
            cx: 318.0,
            cy: 243.0,
        };
        let k2 = Intrinsics {
            fx: 705.0,
            fy: 704.0,
            cx: 325.0,
            cy: 236.0,
        };
        (
            k1,
            k2,
            rodrigues([0.01, -0.03, 0.008]),
            [-0.12, 0.004, -0.002],
        )
    }

    #[test]
    fn rectify_rows_align_and_depth_from_disparity() {
        let (k1, k2, r, t) = rig_pose();
        let rect = stereo_rectify(
            &k1,
            &Distortion::None,
            &k2,
            &Distortion::None,
            &r,
            &t,
            (640, 480),
        )
        .unwrap();
        // R2·R = R1 and R2·T along −X.
        assert!(max_diff(&mat3_mul(&rect.r2, &r), &rect.r1) < 1e-12);
        let tn = mat3_vec(&rect.r2, t);
        assert!(tn[1].abs() < 1e-12 && tn[2].abs() < 1e-12 && tn[0] < 0.0);
        assert!((rect.baseline_m - norm(t)).abs() < 1e-12);
        let f = rect.p1[0][0];
        assert!(f == 703.0 && rect.p2[0][3] == f * tn[0]);
        for (i, x1) in [[0.3, -0.2, 2.0], [-1.0, 0.5, 7.5], [0.0, 0.0, 40.0]]
            .into_iter()
            .enumerate()
        {
            let x2 = {
                let a = mat3_vec(&r, x1);
                [a[0] + t[0], a[1] + t[1], a[2] + t[2]]
            };
            let pl = rect.left.project(x1).unwrap();
            let pr = rect.right.project(x2).unwrap();
            assert!((pl[1] - pr[1]).abs() < 1e-9, "{i}: {pl:?} {pr:?}");
            let d = pl[0] - pr[0];
            let z = mat3_vec(&rect.r1, x1)[2];
            assert!(d > 0.0 && (f * rect.baseline_m / d - z).abs() < 1e-9 * z);
            let p = rect.reproject(pl, d).unwrap();
            assert!((p[2] - z).abs() < 1e-9 * z);
        }
    }

    /// `cv2.stereoRectify(K1, D1, K2, D2, (640, 480), R, T,
    /// flags=cv2.CALIB_ZERO_DISPARITY, alpha=-1)` from OpenCV 5.1.0 (Python), with
    /// `R = cv2.Rodrigues([0.01, -0.03, 0.008])`, `T = [-0.12, 0.004, -0.002]`, the
    /// cameras of `rig_pose` and the distortions below.
    #[test]
    fn rectify_matches_opencv_stereo_rectify() {
        let (k1, k2, r, t) = rig_pose();
        let d1 = Distortion::BrownConrady {
            k1: -0.283_408_11,
            k2: 0.073_959_07,
            p1: 0.000_193_59,
            p2: 0.001_761_87,
            k3: -0.024_095_5,
        };
        let d2 = Distortion::BrownConrady {
            k1: -0.25,
            k2: 0.06,
            p1: 0.0005,
            p2: -0.0008,
            k3: 0.0,
        };
        let rect = stereo_rectify(&k1, &d1, &k2, &d2, &r, &t, (640, 480)).unwrap();
        let r1_cv = [
            [
                0.9990634475305978,
                -0.04128587026658526,
                -0.012950085891885246,
            ],
            [
                0.04121687246432596,
                0.9991348064728814,
                -0.0055504881458536244,
            ],
            [0.013168038294901888, 0.005011527783866342, 0.99990073875197],
        ];
        let r2_cv = [
            [
                0.9993062780989564,
                -0.033310209269967604,
                0.016655104634982713,
            ],
            [
                0.03322175278985193,
                0.9994325402486256,
                0.005559913106279492,
            ],
            [
                -0.016830855402540437,
                -0.005002744303917247,
                0.9998458355445845,
            ],
        ];
        assert!(max_diff(&rect.r1, &r1_cv) < 1e-12, "{:?}", rect.r1);
        assert!(max_diff(&rect.r2, &r2_cv) < 1e-12, "{:?}", rect.r2);
        let (f, cx, cy) = (rect.p1[0][0], rect.p1[0][2], rect.p1[1][2]);
        assert_eq!(f, 703.0);
        // OpenCV undistorts the corners in f32 with 5 fixed-point steps; ours converge.
        println!("principal point ({cx}, {cy}), OpenCV (320.79159927368164, 239.89531135559082)");
        assert!((cx - 320.791_599_273_681_64).abs() < 0.005, "{cx}");
        assert!((cy - 239.895_311_355_590_82).abs() < 0.005, "{cy}");
        assert!(
            (rect.p2[0][3] - -84.418_563_006_011_9).abs() < 1e-9,
            "{:?}",
            rect.p2
        );
        assert!(
            (rect.q[3][2] - 8.327_552_317_491_303).abs() < 1e-9,
            "{:?}",
            rect.q
        );
    }

    #[test]
    fn rectify_refuses_bad_rotations_and_baselines() {
        let (k1, k2, r, t) = rig_pose();
        let n = Distortion::None;
        let mut reflect = r;
        for v in reflect[0].iter_mut() {
            *v = -*v;
        }
        let e = stereo_rectify(&k1, &n, &k2, &n, &reflect, &t, (640, 480))
            .unwrap_err()
            .to_string();
        assert!(e.contains("rotation") && e.contains("det = -1.0"), "{e}");
        let mut skew = r;
        skew[0][1] += 1e-3;
        let e = stereo_rectify(&k1, &n, &k2, &n, &skew, &t, (640, 480))
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a rotation") && e.contains("det ="), "{e}");
        let e = stereo_rectify(&k1, &n, &k2, &n, &r, &[0.0; 3], (640, 480))
            .unwrap_err()
            .to_string();
        assert!(e.contains("baseline"), "{e}");
        assert!(stereo_rectify(&k1, &n, &k2, &n, &r, &[0.12, 0.0, 0.0], (640, 480)).is_err());
        assert!(stereo_rectify(&k1, &n, &k2, &n, &r, &[0.0, -0.12, 0.0], (640, 480)).is_err());
        assert!(matches!(
            stereo_rectify(
                &k1,
                &n,
                &k2,
                &n,
                &IDENTITY,
                &[f64::NAN, 0.0, 0.0],
                (640, 480)
            ),
            Err(Error::InvalidValue { .. })
        ));
    }

    #[test]
    fn rectify_identity_rig_keeps_pixels() {
        let k = Intrinsics::centred(500.0, 64, 48);
        let n = Distortion::None;
        let rect = stereo_rectify(&k, &n, &k, &n, &IDENTITY, &[-0.1, 0.0, 0.0], (64, 48)).unwrap();
        assert_eq!(rect.left.rectified, k);
        let img = GrayImage::from_fn(64, 48, |x, y| (x * 3 + y * 5) as f32);
        let (l, r) = rect.rectify_pair(&img, &img);
        assert_eq!(l, img);
        assert_eq!(r, img);
        let p = rect.left.to_rectified([10.25, 20.5]).unwrap();
        assert!((p[0] - 10.25).abs() < 1e-12 && (p[1] - 20.5).abs() < 1e-12);
    }

    #[test]
    fn rectify_convergence_matches_stereo_rectify() {
        let a = Angle::from_deg(2.2);
        let (r1, r2) = convergence_rotation(a);
        let k = Intrinsics::centred(800.0, 640, 480);
        let rect = rectify_convergence(&k, a, Length::from_m(0.077), (640, 480)).unwrap();
        assert!(max_diff(&rect.r1, &r1) < 1e-12);
        assert!(max_diff(&rect.r2, &r2) < 1e-12);
        assert!((rect.baseline_m - 0.077).abs() < 1e-12);
        // The toe-in's principal-point shifts cancel: still centred.
        assert!((rect.left.rectified.cx - 319.5).abs() < 1e-9);
        assert!(rectify_convergence(&k, a, Length::from_m(0.0), (640, 480)).is_err());
    }

    #[test]
    fn rectify_map_agrees_with_to_original() {
        let (k1, k2, r, t) = rig_pose();
        let d = Distortion::BrownConrady {
            k1: -0.2,
            k2: 0.05,
            p1: 0.001,
            p2: -0.0005,
            k3: 0.0,
        };
        let rect = stereo_rectify(&k1, &d, &k2, &d, &r, &t, (64, 48)).unwrap();
        let map = rect.left.map(64, 48);
        let p = rect.left.to_original([13.0, 7.0]).unwrap();
        assert_eq!(map.x[7 * 64 + 13], p[0] as f32);
        assert_eq!(map.y[7 * 64 + 13], p[1] as f32);
    }
}
