//! The baseline and the frames' horizontal shift from what the user knows of the
//! scene, for pairs that come with neither (a consumer stereo camera, a phone pair).
//!
//! A depth is `Z = r_z·B/(d + doffs)`, where `r_z` is the point's ray (the focal
//! length for a parallel rig), `B` the baseline and `doffs` the principal points'
//! difference, which is also the shift a camera like the Nintendo 3DS stores its
//! frames with. So a point at a known depth says `d = r_z·B/Z − doffs`, and a point at
//! infinity `d = −doffs`: both are linear in `(B, doffs)`. The length between two
//! points is `B·|ray_a/(d_a + doffs) − ray_b/(d_b + doffs)|`, linear in `B` only. One
//! reference fixes one unknown; two different ones fix both. The solution weighs each
//! reference by its disparity's σ, and its own σ is the fit's (scaled up by the
//! scatter when there are more references than unknowns).

use crate::camera::{CameraSource, Rig};
use crate::error::{Input, Message};
use crate::matching::Status;
use crate::measure::{MeasureOptions, Measurement};
use crate::pixel::LeftPx;
use crate::prepare::PreparedPair;
use crate::units::Length;
use serde::Serialize;

/// Something the user knows of the scene.
#[derive(Debug, Clone, PartialEq)]
pub enum KnownKind {
    /// A point whose distance (depth along the optical axis, as `distance_m`) is known.
    Distance {
        /// The point in the left picture.
        at: LeftPx,
        /// Its distance.
        distance: Length,
    },
    /// Two points whose 3-D distance is known (the width of a door, a car's length).
    Length {
        /// One end in the left picture.
        a: LeftPx,
        /// The other end.
        b: LeftPx,
        /// The length between them.
        length: Length,
    },
    /// A point so far away (a mountain, the sky line) that its disparity is zero.
    Far {
        /// The point in the left picture.
        at: LeftPx,
    },
}

/// A reference and how the user gave it (`--known-distance 330,602=9.986m`), for
/// messages.
#[derive(Debug, Clone, PartialEq)]
pub struct Known {
    /// What is known.
    pub kind: KnownKind,
    /// How it was given, as the front end names it.
    pub given_as: String,
}

impl Known {
    /// The left-picture points it needs measured.
    pub fn points(&self) -> Vec<LeftPx> {
        match self.kind {
            KnownKind::Distance { at, .. } | KnownKind::Far { at } => vec![at],
            KnownKind::Length { a, b, .. } => vec![a, b],
        }
    }
}

/// Why the references solve nothing.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum KnownError {
    /// A reference's point did not match well enough to be used.
    #[error("{given_as}: the point ({x}, {y}) is {status}, not ok: {explain}", status = .status.name(), explain = .status.explain())]
    NotOk {
        /// How the reference was given.
        given_as: String,
        /// The point's column, px.
        x: f64,
        /// The point's row, px.
        y: f64,
        /// Its status.
        status: Status,
    },
    /// A value out of range (a distance of 0, a length between one point and itself).
    #[error("{given_as}: {message}")]
    Invalid {
        /// How the reference was given.
        given_as: String,
        /// What is wrong.
        message: String,
    },
    /// Fewer references than unknowns.
    #[error("{found} reference(s) cannot fix {unknowns}: {hint}")]
    TooFew {
        /// References given.
        found: usize,
        /// What was to be solved, in words.
        unknowns: String,
        /// What to add, naming the inputs (`Display` in the command line's words).
        hint: Message,
    },
    /// The references do not tell the unknowns apart (two distances nearly alike), or
    /// the solution puts a reference behind the cameras.
    #[error("the references cannot fix {unknowns}: {message}")]
    Unsolvable {
        /// What was to be solved.
        unknowns: String,
        /// Why not.
        message: String,
    },
    /// Measuring the references failed.
    #[error("{0}")]
    Measure(String),
}

/// What the references gave.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Solved {
    /// The baseline, metres: solved, or as given.
    pub baseline_m: f64,
    /// Its σ, metres; `None` when it was given, not solved.
    pub baseline_sigma_m: Option<f64>,
    /// The frames' horizontal shift `cx_right − cx_left` (`doffs`), px: solved, or as
    /// the rig had it.
    pub doffs_px: f64,
    /// Its σ, px; `None` when it was not solved.
    pub doffs_sigma_px: Option<f64>,
    /// How many references were used.
    pub references: usize,
    /// RMS of the references' residuals in their σ (about 1 for a fit as good as the
    /// matches; 0 when there are no more references than unknowns).
    pub chi_rms: f64,
}

impl Solved {
    /// The rig with the solved baseline and shift (the right principal point moved).
    pub fn apply(&self, rig: &Rig) -> Rig {
        let mut r = rig.clone();
        r.baseline_m = self.baseline_m;
        r.right.cx = r.left.cx + self.doffs_px;
        r.source = CameraSource(format!("{}, {}", rig.source.0, self.summary()));
        r
    }

    /// One line for people, e.g. `baseline 0.2001 ± 0.0008 m and shift -97.4 ± 0.3 px
    /// solved from 2 references`.
    pub fn summary(&self) -> String {
        let mut parts = Vec::new();
        if let Some(s) = self.baseline_sigma_m {
            parts.push(format!("baseline {:.4} ± {s:.4} m", self.baseline_m));
        }
        if let Some(s) = self.doffs_sigma_px {
            parts.push(format!(
                "frame shift (doffs) {:.2} ± {s:.2} px",
                self.doffs_px
            ));
        }
        format!(
            "{} solved from {} known reference(s)",
            parts.join(" and "),
            self.references
        )
    }
}

/// One reference's measured part: each point's disparity, σ and ray (the 3-D point
/// per unit of `B/(d + doffs)`).
struct Observed {
    d: Vec<f64>,
    sigma: Vec<f64>,
    ray: Vec<[f64; 3]>,
}

/// The rig used to measure references: a shift so large that no point, however far,
/// is "behind infinity" while the shift is still unknown. Disparities do not depend
/// on the rig, only their metres do.
pub fn probe_rig(rig: &Rig) -> Rig {
    let mut r = rig.clone();
    r.right.cx = r.left.cx + 2.0 * rig.width as f64;
    r
}

/// Solves what `known` fixes from their points measured on `probe` (the matching rig
/// from [`probe_rig`]), `measured` holding each reference's points in order. `rig` is
/// the rig before solving: its baseline is kept unless it is solved; `baseline_known`
/// says whether that baseline is the user's (else a placeholder).
///
/// What is solved: a `Far` point fixes the shift; a `Distance` or a `Length` fixes
/// the baseline when none is known, else the shift; two distances (or a distance with
/// a length) fix both.
pub fn solve_known(
    rig: &Rig,
    probe: &Rig,
    known: &[Known],
    measured: &[Vec<Measurement>],
    baseline_known: bool,
) -> Result<Solved, KnownError> {
    let Plan {
        solve_b,
        solve_d,
        n_dist,
        n_far,
        unknowns,
        needed,
    } = plan(known, baseline_known)?;
    let obs = observe(probe, known, measured)?;
    let mut theta = [rig.baseline_m, rig.doffs()];
    // Distances and far points are linear in (B, doffs): start from their solution
    // where they fix the unknowns, else from the rig.
    if let Some(t) = linear_start(known, &obs, solve_b, solve_d, theta) {
        theta = t;
    }
    if solve_b && n_dist == 0 {
        // Lengths alone: B in proportion.
        if let Some(b) = length_start(known, &obs, theta[1]) {
            theta[0] = b;
        }
    }
    if solve_d && !solve_b && n_dist + n_far == 0 {
        // Lengths alone with the baseline known: a length is as far as its ends' rays
        // are apart times B/(d + doffs), which starts the shift in front of the cameras
        // (the fit alone could settle on the mirror solution behind them).
        if let Some(d) = length_shift_start(known, &obs, theta[0]) {
            theta[1] = d;
        }
    }
    let (theta, cov) = gauss_newton(known, &obs, theta, [solve_b, solve_d], &unknowns)?;
    let r = residuals(known, &obs, theta[0], theta[1]);
    let chi2: f64 = r.iter().map(|v| v * v).sum();
    let dof = r.len().saturating_sub(needed);
    let inflate = if dof > 0 {
        (chi2 / dof as f64).max(1.0)
    } else {
        1.0
    };
    let [b, doffs] = theta;
    let behind = known.iter().zip(&obs).any(|(k, o)| {
        !matches!(k.kind, KnownKind::Far { .. }) && o.d.iter().any(|d| d + doffs <= 0.0)
    });
    if !(b.is_finite() && b > 0.0 && doffs.is_finite())
        || behind
        || r.iter().any(|v| !v.is_finite())
    {
        return Err(KnownError::Unsolvable {
            unknowns,
            message: format!(
                "the best fit (baseline {b:.4} m, frame shift {doffs:.2} px) puts a reference at or beyond infinity; check the references' values and units"
            ),
        });
    }
    Ok(Solved {
        baseline_m: b,
        baseline_sigma_m: solve_b.then(|| (cov[0][0] * inflate).max(0.0).sqrt()),
        doffs_px: doffs,
        doffs_sigma_px: solve_d.then(|| (cov[1][1] * inflate).max(0.0).sqrt()),
        references: known.len(),
        chi_rms: if dof > 0 {
            (chi2 / dof as f64).sqrt()
        } else {
            0.0
        },
    })
}

/// What the references are to solve and how many unknowns that is.
struct Plan {
    solve_b: bool,
    solve_d: bool,
    n_dist: usize,
    n_far: usize,
    unknowns: String,
    needed: usize,
}

/// Which unknowns `known` fix (see [`solve_known`]), refusing references too few for
/// them.
fn plan(known: &[Known], baseline_known: bool) -> Result<Plan, KnownError> {
    let n_dist = count(known, |k| matches!(k, KnownKind::Distance { .. }));
    let n_len = count(known, |k| matches!(k, KnownKind::Length { .. }));
    let n_far = count(known, |k| matches!(k, KnownKind::Far { .. }));
    // A distance or a length fixes the baseline when none is known, else the shift (as
    // a camera from the table needs: its baseline is published, its shift is not).
    let solve_b = !baseline_known || n_dist >= 2 || (n_len > 0 && n_dist > 0);
    let solve_d = n_far > 0
        || (baseline_known && n_dist + n_len >= 1)
        || n_dist >= 2
        || (n_len > 0 && n_dist > 0);
    let unknowns = match (solve_b, solve_d) {
        (true, true) => "both the baseline and the frame shift",
        (true, false) => "the baseline",
        (false, true) => "the frame shift",
        (false, false) => "nothing",
    }
    .to_string();
    let needed = solve_b as usize + solve_d as usize;
    if solve_b && n_dist + n_len == 0 {
        return Err(KnownError::TooFew {
            found: known.len(),
            unknowns,
            hint: Message::new()
                .text("a point at infinity gives no scale: give ")
                .name(Input::Baseline)
                .text(", a ")
                .name(Input::KnownDistance)
                .text(" or a ")
                .name(Input::KnownLength),
        });
    }
    if known.len() < needed {
        return Err(KnownError::TooFew {
            found: known.len(),
            unknowns,
            hint: Message::new()
                .text("give another ")
                .name(Input::KnownDistance)
                .text(", or ")
                .name(Input::Baseline)
                .text(", or a ")
                .name(Input::FarAt),
        });
    }
    Ok(Plan {
        solve_b,
        solve_d,
        n_dist,
        n_far,
        unknowns,
        needed,
    })
}

/// Each reference's points as disparities, σ and rays, after checking its values; the
/// first reference whose point did not match ok is refused by name.
fn observe(
    probe: &Rig,
    known: &[Known],
    measured: &[Vec<Measurement>],
) -> Result<Vec<Observed>, KnownError> {
    if measured.len() != known.len() {
        return Err(KnownError::Measure(format!(
            "{} references but {} measured",
            known.len(),
            measured.len()
        )));
    }
    let mut obs = Vec::new();
    for (k, ms) in known.iter().zip(measured) {
        check_values(k)?;
        let mut o = Observed {
            d: Vec::new(),
            sigma: Vec::new(),
            ray: Vec::new(),
        };
        for (m, p) in ms.iter().zip(k.points()) {
            let (Status::Ok, Some(d), Some(s), Some(pt)) =
                (m.status, m.disparity_px, m.disparity_sigma_px, m.point_m)
            else {
                return Err(KnownError::NotOk {
                    given_as: k.given_as.clone(),
                    x: p.x,
                    y: p.y,
                    status: if m.status == Status::Ok {
                        Status::Infinite
                    } else {
                        m.status
                    },
                });
            };
            let per = (d + probe.doffs()) / probe.baseline_m;
            o.d.push(d);
            o.sigma.push(s.max(1e-3));
            o.ray.push([pt[0] * per, pt[1] * per, pt[2] * per]);
        }
        obs.push(o);
    }
    Ok(obs)
}

/// Every reference's misfit in its σ for baseline `b` and shift `doffs`.
fn residuals(known: &[Known], obs: &[Observed], b: f64, doffs: f64) -> Vec<f64> {
    known
        .iter()
        .zip(obs)
        .map(|(k, o)| residual(&k.kind, o, b, doffs))
        .collect()
}

/// Gauss–Newton from `theta` on the `free` unknowns (numeric Jacobian, halving steps
/// that do not lower the cost): the solution and the inverse normal matrix of the last
/// step, which is its covariance before scaling by the scatter.
fn gauss_newton(
    known: &[Known],
    obs: &[Observed],
    mut theta: [f64; 2],
    free: [bool; 2],
    unknowns: &str,
) -> Result<([f64; 2], [[f64; 2]; 2]), KnownError> {
    let residuals = |b: f64, doffs: f64| residuals(known, obs, b, doffs);
    let mut cov = [[0.0; 2]; 2];
    for _ in 0..30 {
        let r0 = residuals(theta[0], theta[1]);
        let steps = [1e-6 * theta[0].abs().max(1e-3), 1e-4];
        let mut jac = vec![[0.0; 2]; r0.len()];
        for p in 0..2 {
            if !free[p] {
                continue;
            }
            let mut t = theta;
            t[p] += steps[p];
            let r1 = residuals(t[0], t[1]);
            for (j, (a, b)) in jac.iter_mut().zip(r1.iter().zip(&r0)) {
                j[p] = (a - b) / steps[p];
            }
        }
        let (mut a, mut g) = ([[0.0; 2]; 2], [0.0; 2]);
        for (j, r) in jac.iter().zip(&r0) {
            for p in 0..2 {
                g[p] += j[p] * r;
                for q in 0..2 {
                    a[p][q] += j[p] * j[q];
                }
            }
        }
        for p in 0..2 {
            if !free[p] {
                a[p] = [0.0; 2];
                a[0][p] = 0.0;
                a[1][p] = 0.0;
                a[p][p] = 1.0;
                g[p] = 0.0;
            }
        }
        let Some(inv) = inverse2(a) else {
            return Err(KnownError::Unsolvable {
                unknowns: unknowns.to_string(),
                message: "the references say the same thing (two distances nearly alike, or points that do not move with the unknown); give references at clearly different distances".into(),
            });
        };
        cov = inv;
        let step = [
            -(inv[0][0] * g[0] + inv[0][1] * g[1]),
            -(inv[1][0] * g[0] + inv[1][1] * g[1]),
        ];
        let cost = |t: [f64; 2]| residuals(t[0], t[1]).iter().map(|r| r * r).sum::<f64>();
        let c0 = cost(theta);
        let mut k = 1.0;
        let mut next = [theta[0] + step[0], theta[1] + step[1]];
        while k > 1e-3 && cost(next) > c0 {
            k *= 0.5;
            next = [theta[0] + k * step[0], theta[1] + k * step[1]];
        }
        let done = (next[0] - theta[0]).abs() <= 1e-12 * theta[0].abs().max(1e-9)
            && (next[1] - theta[1]).abs() <= 1e-9;
        if cost(next) <= c0 {
            theta = next;
        }
        if done {
            break;
        }
    }
    Ok((theta, cov))
}

fn count(known: &[Known], f: impl Fn(&KnownKind) -> bool) -> usize {
    known.iter().filter(|k| f(&k.kind)).count()
}

fn check_values(k: &Known) -> Result<(), KnownError> {
    let bad = |message: String| {
        Err(KnownError::Invalid {
            given_as: k.given_as.clone(),
            message,
        })
    };
    match &k.kind {
        KnownKind::Distance { distance, .. }
            if !(distance.m() > 0.0 && distance.m().is_finite()) =>
        {
            bad(format!(
                "the distance must be > 0, found {} m",
                distance.m()
            ))
        }
        KnownKind::Length { length, .. } if !(length.m() > 0.0 && length.m().is_finite()) => {
            bad(format!("the length must be > 0, found {} m", length.m()))
        }
        KnownKind::Length { a, b, .. } if (a.x - b.x).hypot(a.y - b.y) < 2.0 => bad(format!(
            "the two ends ({}, {}) and ({}, {}) must be apart",
            a.x, a.y, b.x, b.y
        )),
        _ => Ok(()),
    }
}

/// The reference's misfit in its σ for baseline `b` and shift `doffs`.
fn residual(kind: &KnownKind, o: &Observed, b: f64, doffs: f64) -> f64 {
    match kind {
        KnownKind::Distance { distance, .. } => {
            let predicted = o.ray[0][2] * b / distance.m() - doffs;
            (o.d[0] - predicted) / o.sigma[0]
        }
        KnownKind::Far { .. } => (o.d[0] + doffs) / o.sigma[0],
        KnownKind::Length { length, .. } => {
            let at = |d: f64, s: usize| {
                let k = b / (d + doffs);
                [o.ray[s][0] * k, o.ray[s][1] * k, o.ray[s][2] * k]
            };
            let len = |da: f64, db: f64| {
                let (p, q) = (at(da, 0), at(db, 1));
                ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
            };
            let l = len(o.d[0], o.d[1]);
            let h = 1e-4;
            let ga = (len(o.d[0] + h, o.d[1]) - l) / h;
            let gb = (len(o.d[0], o.d[1] + h) - l) / h;
            let sigma = (ga * o.sigma[0]).hypot(gb * o.sigma[1]).max(1e-12);
            (l - length.m()) / sigma
        }
    }
}

/// The weighted linear solution of the distance and far references, when they alone
/// fix the free unknowns.
fn linear_start(
    known: &[Known],
    obs: &[Observed],
    solve_b: bool,
    solve_d: bool,
    theta: [f64; 2],
) -> Option<[f64; 2]> {
    // Rows: d = a·B − doffs, weight 1/σ².
    let rows: Vec<(f64, f64, f64)> = known
        .iter()
        .zip(obs)
        .filter_map(|(k, o)| match &k.kind {
            KnownKind::Distance { distance, .. } => {
                Some((o.ray[0][2] / distance.m(), o.d[0], o.sigma[0]))
            }
            KnownKind::Far { .. } => Some((0.0, o.d[0], o.sigma[0])),
            KnownKind::Length { .. } => None,
        })
        .collect();
    let w = |s: f64| 1.0 / (s * s);
    match (solve_b, solve_d) {
        (true, true) => {
            let (mut a, mut g) = ([[0.0; 2]; 2], [0.0; 2]);
            for &(ai, d, s) in &rows {
                let j = [ai, -1.0];
                for p in 0..2 {
                    g[p] += w(s) * j[p] * d;
                    for q in 0..2 {
                        a[p][q] += w(s) * j[p] * j[q];
                    }
                }
            }
            let inv = inverse2(a)?;
            Some([
                inv[0][0] * g[0] + inv[0][1] * g[1],
                inv[1][0] * g[0] + inv[1][1] * g[1],
            ])
        }
        (true, false) => {
            let (num, den) = rows
                .iter()
                .filter(|r| r.0 > 0.0)
                .fold((0.0, 0.0), |(n, dd), &(ai, d, s)| {
                    (n + w(s) * ai * (d + theta[1]), dd + w(s) * ai * ai)
                });
            (den > 0.0).then(|| [num / den, theta[1]])
        }
        (false, true) => {
            let (num, den) = rows.iter().fold((0.0, 0.0), |(n, dd), &(ai, d, s)| {
                (n + w(s) * (ai * theta[0] - d), dd + w(s))
            });
            (den > 0.0).then(|| [theta[0], num / den])
        }
        (false, false) => None,
    }
}

/// The baseline the first length gives with shift `doffs`.
fn length_start(known: &[Known], obs: &[Observed], doffs: f64) -> Option<f64> {
    known.iter().zip(obs).find_map(|(k, o)| match &k.kind {
        KnownKind::Length { length, .. } => {
            let (ka, kb) = (1.0 / (o.d[0] + doffs), 1.0 / (o.d[1] + doffs));
            if !(ka > 0.0 && kb > 0.0) {
                return None;
            }
            let per_b = (0..3)
                .map(|i| (o.ray[0][i] * ka - o.ray[1][i] * kb).powi(2))
                .sum::<f64>()
                .sqrt();
            (per_b > 0.0).then(|| length.m() / per_b)
        }
        _ => None,
    })
}

/// The shift the first length gives with baseline `b`, taking its two ends at their
/// mean disparity.
fn length_shift_start(known: &[Known], obs: &[Observed], b: f64) -> Option<f64> {
    known.iter().zip(obs).find_map(|(k, o)| match &k.kind {
        KnownKind::Length { length, .. } => {
            let apart = (0..3)
                .map(|i| (o.ray[0][i] - o.ray[1][i]).powi(2))
                .sum::<f64>()
                .sqrt();
            let d = b * apart / length.m() - 0.5 * (o.d[0] + o.d[1]);
            d.is_finite().then_some(d)
        }
        _ => None,
    })
}

fn inverse2(a: [[f64; 2]; 2]) -> Option<[[f64; 2]; 2]> {
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let scale = a[0][0].abs().max(a[1][1].abs()).max(1e-300);
    if !det.is_finite() || det.abs() <= 1e-12 * scale * scale {
        return None;
    }
    Some([
        [a[1][1] / det, -a[0][1] / det],
        [-a[1][0] / det, a[0][0] / det],
    ])
}

impl PreparedPair {
    /// Measures the references' points with `opts` and solves what they fix (see
    /// [`solve_known`]); `baseline_known` says whether the pair's baseline is the
    /// user's. The rig to measure with afterwards is [`Solved::apply`] of the pair's.
    pub fn solve_known(
        &self,
        known: &[Known],
        opts: &MeasureOptions,
        baseline_known: bool,
    ) -> Result<Solved, KnownError> {
        let probe = probe_rig(self.rig());
        let mut measured = Vec::new();
        for k in known {
            let ms = self
                .measure_with_rig(&probe, &k.points(), opts)
                .map_err(|e| KnownError::Measure(format!("{}: {e}", k.given_as)))?;
            measured.push(ms);
        }
        solve_known(self.rig(), &probe, known, &measured, baseline_known)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::FocalSpec;

    fn rig() -> Rig {
        Rig::parallel(
            640,
            480,
            FocalSpec::Pixels(600.0),
            Length::from_m(1.0),
            CameraSource("test".into()),
        )
        .unwrap()
    }

    /// A measurement on the probe rig of a point at depth `z` seen with a true
    /// baseline `b` and shift `doffs`.
    fn seen(probe: &Rig, x: f64, y: f64, z: f64, b: f64, doffs: f64) -> Measurement {
        let d = probe.focal_px() * b / z - doffs;
        let pt = probe.triangulate(x, y, d).unwrap();
        Measurement {
            x,
            y,
            label: None,
            status: Status::Ok,
            x_right: Some(x - d),
            y_right: Some(y),
            vertical_offset_px: 0.0,
            disparity_px: Some(d),
            disparity_sigma_px: Some(0.25),
            distance_m: Some(pt[2]),
            uncertainty_m: None,
            range_m: None,
            point_m: Some(pt),
            confidence: 1.0,
            window: 9,
            method: crate::measure::Matched::DenseFit,
            camera_source: String::new(),
            note: String::new(),
            candidate_disparity_px: None,
            bbox: None,
            curve: Vec::new(),
            curve_min_disp: 0,
        }
    }

    fn dist(x: f64, y: f64, z: f64) -> Known {
        Known {
            kind: KnownKind::Distance {
                at: LeftPx::new(x, y),
                distance: Length::from_m(z),
            },
            given_as: format!("--known-distance {x},{y}={z}m"),
        }
    }

    #[test]
    fn one_distance_solves_baseline_and_two_solve_both() {
        let (r, (b, doffs)) = (rig(), (0.035, -100.0));
        let p = probe_rig(&r);
        let k = vec![dist(100.0, 200.0, 2.0)];
        let m = vec![vec![seen(&p, 100.0, 200.0, 2.0, b, 0.0)]];
        let s = solve_known(&r, &p, &k, &m, false).unwrap();
        assert!(
            (s.baseline_m - b).abs() < 1e-9 && s.doffs_sigma_px.is_none(),
            "{s:?}"
        );
        // σ: Z·σ_d/f.
        assert!((s.baseline_sigma_m.unwrap() - 2.0 * 0.25 / 600.0).abs() < 1e-6);

        let k = vec![dist(100.0, 200.0, 1.5), dist(400.0, 100.0, 6.0)];
        let m: Vec<Vec<Measurement>> = [(100.0, 200.0, 1.5), (400.0, 100.0, 6.0)]
            .iter()
            .map(|&(x, y, z)| vec![seen(&p, x, y, z, b, doffs)])
            .collect();
        let s = solve_known(&r, &p, &k, &m, false).unwrap();
        assert!((s.baseline_m - b).abs() < 1e-6, "{s:?}");
        assert!((s.doffs_px - doffs).abs() < 1e-6, "{s:?}");
        assert!(s.doffs_sigma_px.unwrap() > 0.25);
    }

    #[test]
    fn far_point_and_length_solve_shift_and_baseline() {
        let (r, (b, doffs)) = (rig(), (0.2, -37.5));
        let p = probe_rig(&r);
        let far = Known {
            kind: KnownKind::Far {
                at: LeftPx::new(300.0, 50.0),
            },
            given_as: "--far-at 300,50".into(),
        };
        let m_far = seen(&p, 300.0, 50.0, 1e12, b, doffs);
        let (a, c) = ((200.0, 240.0), (260.0, 240.0));
        let len = Known {
            kind: KnownKind::Length {
                a: LeftPx::new(a.0, a.1),
                b: LeftPx::new(c.0, c.1),
                length: Length::from_m(60.0 * 5.0 / 600.0),
            },
            given_as: "--known-length".into(),
        };
        let m_len = vec![
            seen(&p, a.0, a.1, 5.0, b, doffs),
            seen(&p, c.0, c.1, 5.0, b, doffs),
        ];
        let s = solve_known(&r, &p, &[far, len], &[vec![m_far], m_len], false).unwrap();
        assert!((s.doffs_px - doffs).abs() < 1e-6, "{s:?}");
        assert!((s.baseline_m - b).abs() < 1e-6, "{s:?}");
    }

    #[test]
    fn a_length_with_a_known_baseline_solves_the_shift() {
        // A 3DS-like rig: the baseline from the camera table, the frames shifted.
        let (r, (b, doffs)) = (rig(), (0.035, -100.0));
        let r = Rig { baseline_m: b, ..r };
        let p = probe_rig(&r);
        let (a, c, z) = ((200.0, 240.0), (320.0, 250.0), 3.0);
        let len = Known {
            kind: KnownKind::Length {
                a: LeftPx::new(a.0, a.1),
                b: LeftPx::new(c.0, c.1),
                length: Length::from_m(z * (120.0f64).hypot(10.0) / 600.0),
            },
            given_as: "--known-length".into(),
        };
        let m = vec![
            seen(&p, a.0, a.1, z, b, doffs),
            seen(&p, c.0, c.1, z, b, doffs),
        ];
        let s = solve_known(&r, &p, &[len], &[m], true).unwrap();
        assert!((s.doffs_px - doffs).abs() < 1e-6, "{s:?}");
        assert!(s.baseline_sigma_m.is_none() && s.doffs_sigma_px.unwrap() > 0.0);
        assert_eq!(s.baseline_m, b);
    }

    #[test]
    fn refusals_name_the_reference() {
        let r = rig();
        let p = probe_rig(&r);
        let k = vec![dist(100.0, 200.0, 2.0)];
        let mut m = seen(&p, 100.0, 200.0, 2.0, 0.1, 0.0);
        m.status = Status::Inconsistent;
        let e = solve_known(&r, &p, &k, &[vec![m]], false).unwrap_err();
        assert!(matches!(
            e,
            KnownError::NotOk {
                status: Status::Inconsistent,
                ..
            }
        ));
        assert!(
            e.to_string().starts_with("--known-distance 100,200=2m: "),
            "{e}"
        );
        // A far point alone gives no scale.
        let far = Known {
            kind: KnownKind::Far {
                at: LeftPx::new(1.0, 1.0),
            },
            given_as: "--far-at 1,1".into(),
        };
        let m = seen(&p, 1.0, 1.0, 1e9, 0.1, 0.0);
        assert!(matches!(
            solve_known(&r, &p, &[far], &[vec![m]], false),
            Err(KnownError::TooFew { .. })
        ));
        // Two equal distances cannot tell baseline from shift.
        let k = vec![dist(100.0, 200.0, 3.0), dist(300.0, 200.0, 3.0)];
        let m: Vec<Vec<Measurement>> = [100.0, 300.0]
            .iter()
            .map(|&x| vec![seen(&p, x, 200.0, 3.0, 0.1, 0.0)])
            .collect();
        assert!(matches!(
            solve_known(&r, &p, &k, &m, false),
            Err(KnownError::Unsolvable { .. })
        ));
        let zero = vec![dist(100.0, 200.0, 0.0)];
        let m = vec![vec![seen(&p, 100.0, 200.0, 3.0, 0.1, 0.0)]];
        assert!(matches!(
            solve_known(&r, &p, &zero, &m, false),
            Err(KnownError::Invalid { .. })
        ));
    }
}
