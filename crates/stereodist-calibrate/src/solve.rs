//! The least-squares problem: every corner of every view in one or two cameras, the
//! residual its pixel minus the model's projection of the board point. Unknowns: each
//! camera's parameters, each view's board pose in the left camera's frame, and (two
//! cameras) the right camera's pose relative to the left, `x_r = R·x_l + T`. A view
//! seen by the right camera alone still counts: its pose is in the left frame, reached
//! through `R, T`.
//!
//! Rotations are updated multiplicatively, `R ← exp([δ]×)·R`, so the solver works in
//! the tangent space (no singularities of a rotation vector) and the rotation's
//! covariance comes out in radians about the camera's axes.

use crate::model::{project, LensModel, MAX_CAMERA_PARAMS};
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector2, Vector3};

/// A rigid transform `x' = R·x + t`.
pub type Pose = (Matrix3<f64>, Vector3<f64>);

/// The corners one view gave each camera (`None`: not seen by that camera).
#[derive(Debug, Clone)]
pub struct ViewObs {
    /// Per camera (left, right): the pixels of the board's corners in board order.
    pub px: Vec<Option<Vec<Vector2<f64>>>>,
    /// Per camera: the board point of each pixel of `px` (a board seen in part);
    /// missing or `None`: every point in board order.
    pub ids: Vec<Option<Vec<usize>>>,
}

/// The unknowns.
#[derive(Debug, Clone)]
pub struct Params {
    /// `fx fy cx cy` + distortion, per camera (unused tail zero).
    pub cams: Vec<[f64; MAX_CAMERA_PARAMS]>,
    /// The right camera relative to the left (identity for one camera).
    pub stereo: Pose,
    /// Each view's board pose in the left camera's frame.
    pub poses: Vec<Pose>,
}

/// The problem's fixed data.
pub struct Problem<'a> {
    /// The lens model of both cameras.
    pub model: LensModel,
    /// Board points (metres, `Z = 0`), in corner order.
    pub board: &'a [Vector3<f64>],
    /// One entry per view.
    pub views: &'a [ViewObs],
    /// 1 or 2.
    pub n_cams: usize,
}

/// What the fit leaves: the parameters, the residuals and the covariance.
pub struct Fit {
    /// The estimate.
    pub params: Params,
    /// Residuals (px), `[view][camera]` → per corner `(dx, dy)`; empty where unseen.
    pub residuals: Vec<Vec<Vec<Vector2<f64>>>>,
    /// Covariance of all unknowns in the solver's order, scaled by the residuals'
    /// variance (`σ² = SSR / (2N − n)`).
    pub covariance: DMatrix<f64>,
    /// Iterations taken.
    pub iterations: usize,
}

/// `[v]×`, the cross-product matrix.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

fn exp_so3(d: &Vector3<f64>) -> Matrix3<f64> {
    *Rotation3::new(*d).matrix()
}

impl Problem<'_> {
    /// Parameters per camera.
    pub fn nc(&self) -> usize {
        self.model.n_params()
    }

    /// Offset of the stereo pose (2 cameras) in the parameter vector.
    pub fn stereo_offset(&self) -> usize {
        self.n_cams * self.nc()
    }

    /// Offset of view `v`'s pose.
    pub fn pose_offset(&self, v: usize) -> usize {
        self.stereo_offset() + if self.n_cams == 2 { 6 } else { 0 } + 6 * v
    }

    /// Number of unknowns.
    pub fn n_params(&self) -> usize {
        self.pose_offset(self.views.len())
    }

    fn n_rows(&self) -> usize {
        self.views
            .iter()
            .flat_map(|v| v.px.iter().take(self.n_cams))
            .map(|o| o.as_ref().map_or(0, |p| 2 * p.len()))
            .sum()
    }

    /// Residuals and, when `jac` is given, the Jacobian's rows. `None` when a point
    /// falls behind a camera.
    fn evaluate(&self, p: &Params, mut jac: Option<&mut DMatrix<f64>>) -> Option<DVector<f64>> {
        let nc = self.nc();
        let mut r = DVector::zeros(self.n_rows());
        let mut row = 0;
        let (rs, ts) = &p.stereo;
        for (v, view) in self.views.iter().enumerate() {
            let (rv, tv) = &p.poses[v];
            let po = self.pose_offset(v);
            for (c, obs) in view.px.iter().enumerate().take(self.n_cams) {
                let Some(obs) = obs else { continue };
                let cam = &p.cams[c][..nc];
                let ids = view.ids.get(c).and_then(Option::as_deref);
                for (k, o) in obs.iter().enumerate() {
                    let x = &self.board[ids.map_or(k, |i| i[k])];
                    let rx = rv * x;
                    let xl = rx + tv;
                    let pc = if c == 0 { xl } else { rs * xl + ts };
                    let pr = project(self.model, cam, &pc)?;
                    let e = pr.px - o;
                    r[row] = e.x;
                    r[row + 1] = e.y;
                    if let Some(j) = jac.as_deref_mut() {
                        for a in 0..2 {
                            for i in 0..nc {
                                j[(row + a, c * nc + i)] = pr.d_camera[(a, i)];
                            }
                        }
                        // ∂pc/∂(δ_view, t_view), and for the right camera ∂pc/∂(δ_s, T).
                        let (d_rot, d_t) = if c == 0 {
                            (-skew(&rx), Matrix3::identity())
                        } else {
                            (rs * -skew(&rx), *rs)
                        };
                        let jr = pr.d_point * d_rot;
                        let jt = pr.d_point * d_t;
                        for a in 0..2 {
                            for i in 0..3 {
                                j[(row + a, po + i)] = jr[(a, i)];
                                j[(row + a, po + 3 + i)] = jt[(a, i)];
                            }
                        }
                        if c == 1 {
                            let so = self.stereo_offset();
                            let js = pr.d_point * -skew(&(rs * xl));
                            for a in 0..2 {
                                for i in 0..3 {
                                    j[(row + a, so + i)] = js[(a, i)];
                                    j[(row + a, so + 3 + i)] = pr.d_point[(a, i)];
                                }
                            }
                        }
                    }
                    row += 2;
                }
            }
        }
        r.iter().all(|v| v.is_finite()).then_some(r)
    }

    fn apply(&self, p: &Params, d: &DVector<f64>) -> Params {
        let nc = self.nc();
        let mut q = p.clone();
        for c in 0..self.n_cams {
            for i in 0..nc {
                q.cams[c][i] += d[c * nc + i];
            }
        }
        let step = |pose: &mut Pose, o: usize| {
            let dr = Vector3::new(d[o], d[o + 1], d[o + 2]);
            pose.0 = exp_so3(&dr) * pose.0;
            pose.1 += Vector3::new(d[o + 3], d[o + 4], d[o + 5]);
        };
        if self.n_cams == 2 {
            step(&mut q.stereo, self.stereo_offset());
        }
        for v in 0..self.views.len() {
            step(&mut q.poses[v], self.pose_offset(v));
        }
        q
    }

    /// Levenberg–Marquardt (Marquardt's scaling by the normal matrix's diagonal) from
    /// `start` until the cost stops falling (relative change below 1e-12) or 200
    /// iterations. `None` when the start itself cannot be evaluated or the normal
    /// equations are singular at the end (a parameter the views do not determine).
    pub fn solve(&self, start: Params) -> Option<Fit> {
        let n = self.n_params();
        let m = self.n_rows();
        if m <= n {
            return None;
        }
        let mut p = start;
        let mut j = DMatrix::zeros(m, n);
        let mut r = self.evaluate(&p, Some(&mut j))?;
        let mut cost = r.norm_squared();
        let mut lambda = 1e-3;
        let mut iterations = 0;
        for it in 0..200 {
            iterations = it + 1;
            let jtj = j.tr_mul(&j);
            let g = j.tr_mul(&r);
            let mut improved = false;
            let mut small = false;
            while lambda < 1e12 {
                let mut a = jtj.clone();
                for i in 0..n {
                    a[(i, i)] += lambda * jtj[(i, i)].max(1e-12);
                }
                let Some(ch) = a.cholesky() else {
                    lambda *= 10.0;
                    continue;
                };
                let d = -ch.solve(&g);
                let q = self.apply(&p, &d);
                match self.evaluate(&q, None) {
                    Some(rq) if rq.norm_squared() < cost => {
                        let new_cost = rq.norm_squared();
                        small = (cost - new_cost) <= 1e-12 * cost;
                        p = q;
                        cost = new_cost;
                        lambda = (lambda / 10.0).max(1e-15);
                        improved = true;
                        break;
                    }
                    _ => lambda *= 10.0,
                }
            }
            r = self.evaluate(&p, Some(&mut j))?;
            if !improved || small {
                break;
            }
        }
        let jtj = j.tr_mul(&j);
        let dof = (m - n) as f64;
        let sigma2 = cost / dof;
        let covariance = jtj.cholesky()?.inverse() * sigma2;
        let residuals = self.split(&r);
        Some(Fit {
            params: p,
            residuals,
            covariance,
            iterations,
        })
    }

    fn split(&self, r: &DVector<f64>) -> Vec<Vec<Vec<Vector2<f64>>>> {
        let mut row = 0;
        self.views
            .iter()
            .map(|view| {
                (0..self.n_cams)
                    .map(|c| match &view.px[c] {
                        Some(obs) => (0..obs.len())
                            .map(|_| {
                                let e = Vector2::new(r[row], r[row + 1]);
                                row += 2;
                                e
                            })
                            .collect(),
                        None => Vec::new(),
                    })
                    .collect()
            })
            .collect()
    }
}
