//! A small ray tracer for stereo pairs with exact ground truth.
//!
//! Real pictures never come with the true disparity of every pixel, so the tests and
//! the demo render their own: textured planar surfaces seen by two parallel pinhole
//! cameras. Because the geometry is known, the true disparity `f·B/Z`, the depth and
//! the occlusion mask are exact, not estimated.
//!
//! # Conventions
//!
//! - World frame = the left camera's frame: `X` right, `Y` down, `Z` forward, metres.
//!   The left camera sits at the origin, the right one at `(baseline, 0, 0)`; both look
//!   along `+Z` with the same focal length `f` (px) and the same principal point.
//! - Pixel centres are at integer coordinates; pixel `(x, y)` covers
//!   `[x − ½, x + ½] × [y − ½, y + ½]`. The principal point defaults to
//!   `((w − 1)/2, (h − 1)/2)`.
//! - A picture position `(x, y)` looks along the ray `(a, b, 1)` with
//!   `a = (x − cx)/f`, `b = (y − cy)/f` (undistorted), so a ray's parameter is the depth
//!   `Z` of what it hits. A point at depth `Z` has disparity `xL − xR = f·B/Z`.
//!
//! # Why the pictures are honest at sub-pixel level
//!
//! A matcher's sub-pixel accuracy can only be tested if shifting the scene by a fraction
//! of a pixel shifts the picture by the same fraction. Three things make that so:
//! each pixel is the mean of an `n×n` grid of rays (a box filter, the same filter
//! everywhere, so the picture is the scene convolved with one kernel and then sampled);
//! pixels where a surface edge passes are re-sampled on a finer grid, so silhouettes
//! move continuously instead of in steps of `1/n` px; and texture detail finer than
//! [`FADE_ZERO_PX`] on screen is faded out before it can alias, using the ray's
//! footprint (metres per pixel on the surface, from the depth, the focal length and the
//! angle of incidence). Everything is seeded: the same scene and options give the same
//! pictures bit for bit, whatever the number of threads.

use crate::camera::{CameraSource, Intrinsics, Rig};
use crate::error::{Error, Result};
use crate::geometry::{mat3_mul, mat3_transpose, mat3_vec, rodrigues, Mat3};
use crate::image::{check_size, GrayImage};
use crate::rectify::convergence_rotation;
use crate::units::Angle;
use crate::units::Length;
use rayon::prelude::*;

mod noise;
mod setup;
mod trace;
use noise::*;
use setup::*;
use trace::*;

/// A point or direction in the world frame, metres.
pub type Vec3 = [f64; 3];

/// The largest toe-in, pitch, yaw or roll the renderer takes, degrees: enough for any
/// rig a test needs, small enough that every ray of a 120° picture stays in front.
pub const MAX_TURN_DEG: f64 = 15.0;

/// Texture detail whose wavelength on screen is at or below this many pixels is removed
/// entirely; it could only alias.
pub const FADE_ZERO_PX: f64 = 2.0;
/// Texture detail at or above this many pixels on screen is kept at full contrast;
/// between [`FADE_ZERO_PX`] and this it fades in smoothly.
pub const FADE_FULL_PX: f64 = 4.0;

/// Band-limited gradient noise: a sum of octaves of Perlin-style noise, the finest with
/// lattice spacing `feature_m`, each further octave twice as coarse.
///
/// `contrast` is the standard deviation of the grey level when every octave is seen
/// (values are clamped to 0–255 in the picture); octaves too fine for the pixel grid are
/// faded out, which lowers the contrast of distant surfaces the way a real lens and
/// sensor do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    /// Lattice spacing of the finest octave, metres in the surface's own coordinates.
    pub feature_m: f64,
    /// Number of octaves (1 to 24); octave `k` has spacing `feature_m · 2^k`.
    pub octaves: u32,
    /// Amplitude of each finer octave relative to the next coarser one, in (0, 1]:
    /// 1 gives every octave equal weight, small values a smooth, blotchy texture.
    pub roughness: f64,
    /// Mean grey level.
    pub mean: f32,
    /// Standard deviation around the mean with all octaves present, grey levels.
    pub contrast: f32,
    /// Seed of the noise: the same seed gives the same texture.
    pub seed: u64,
}

impl Noise {
    /// Five octaves, roughness 0.7, grey 128 with standard deviation 40: strong texture
    /// for matching.
    pub fn new(feature_m: f64, seed: u64) -> Self {
        Noise {
            feature_m,
            octaves: 5,
            roughness: 0.7,
            mean: 128.0,
            contrast: 40.0,
            seed,
        }
    }

    /// The same noise with another mean and contrast.
    pub fn with_levels(self, mean: f32, contrast: f32) -> Self {
        Noise {
            mean,
            contrast,
            ..self
        }
    }

    /// The same noise with another number of octaves.
    pub fn with_octaves(self, octaves: u32) -> Self {
        Noise { octaves, ..self }
    }
}

/// Parallel stripes with a sinusoidal profile: a repeated pattern that defeats window
/// matching. Sinusoidal so that it is band-limited (a hard-edged bar pattern would alias).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stripes {
    /// Distance between two stripes, metres.
    pub period_m: f64,
    /// Direction in which the grey level varies, radians from the surface's `u` axis: 0
    /// on a fronto-parallel surface gives vertical stripes, the hard case for a
    /// horizontal search.
    pub angle_rad: f64,
    /// Mean grey level.
    pub mean: f32,
    /// Amplitude of the sinusoid, grey levels.
    pub contrast: f32,
}

/// A marker board like the paper's: a white frame around a panel, but with a noise
/// texture on the panel so that a window inside it has something to match on.
///
/// The frame runs along the border of the surface's rectangle; on an unbounded plane
/// there is no border and the whole surface is panel. The frame's inner edge is
/// pre-filtered over one pixel footprint so that it moves continuously with the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerBoard {
    /// Width of the white frame, metres.
    pub frame_m: f64,
    /// Grey level of the frame.
    pub frame_level: f32,
    /// The panel's texture.
    pub panel: Noise,
}

/// A survey target like the paper's boards: a light panel with a dark cross through
/// its centre and a dark frame along its border, nothing else. The centre of the
/// cross is a uniform patch: only the edges of the cross and the frame locate it.
/// Every edge is a ramp one pixel footprint wide, so it moves continuously with the
/// scene. With `cross_m` and `frame_m` 0 it is a plain board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossBoard {
    /// Width of each arm of the cross, metres (0: no cross).
    pub cross_m: f64,
    /// Width of the dark frame, metres (0: no frame).
    pub frame_m: f64,
    /// Grey level of the panel.
    pub light: f32,
    /// Grey level of the cross and the frame.
    pub dark: f32,
}

/// What a surface looks like, in the surface's own metric coordinates `(s, t)` along
/// its `u` and `v` axes (from its centre or origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Texture {
    /// One grey level everywhere: no texture at all, for low-texture tests.
    Flat(f32),
    /// Multi-octave gradient noise.
    Noise(Noise),
    /// Sinusoidal stripes.
    Stripes(Stripes),
    /// A framed panel like the paper's markers.
    MarkerBoard(MarkerBoard),
    /// A survey target: a light board with a dark cross and frame, or plain.
    CrossBoard(CrossBoard),
}

/// A textured planar surface: a finite rectangle or an unbounded plane.
///
/// `v_axis` is made orthogonal to `u_axis` (Gram–Schmidt) and both are normalised when
/// the scene is rendered, so any two non-parallel in-plane vectors will do.
#[derive(Debug, Clone, PartialEq)]
pub struct Surface {
    /// Centre of the rectangle, or any point of the plane (the texture's origin).
    pub centre: Vec3,
    /// First in-plane direction (the texture's `s`).
    pub u_axis: Vec3,
    /// Second in-plane direction (the texture's `t`).
    pub v_axis: Vec3,
    /// Half-width along `u` and half-height along `v`, metres; `None` for an unbounded
    /// plane.
    pub half_extents: Option<(f64, f64)>,
    /// What the surface looks like.
    pub texture: Texture,
}

impl Surface {
    /// A rectangle `2·half_u × 2·half_v` metres around `centre`.
    pub fn rect(
        centre: Vec3,
        u_axis: Vec3,
        v_axis: Vec3,
        half_u: f64,
        half_v: f64,
        texture: Texture,
    ) -> Self {
        Surface {
            centre,
            u_axis,
            v_axis,
            half_extents: Some((half_u, half_v)),
            texture,
        }
    }

    /// An unbounded plane through `origin`.
    pub fn plane(origin: Vec3, u_axis: Vec3, v_axis: Vec3, texture: Texture) -> Self {
        Surface {
            centre: origin,
            u_axis,
            v_axis,
            half_extents: None,
            texture,
        }
    }

    /// A rectangle facing the cameras (constant depth `centre[2]`), `u` along `+X`, `v`
    /// along `+Y` (down).
    pub fn fronto_rect(centre: Vec3, width_m: f64, height_m: f64, texture: Texture) -> Self {
        Surface::rect(
            centre,
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            width_m / 2.0,
            height_m / 2.0,
            texture,
        )
    }

    /// An unbounded wall at depth `z_m` facing the cameras.
    pub fn fronto_plane(z_m: f64, texture: Texture) -> Self {
        Surface::plane([0.0, 0.0, z_m], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], texture)
    }

    /// Level ground `below_m` metres below the cameras (the plane `Y = below_m`),
    /// texture axes along `X` and `Z`.
    pub fn ground(below_m: f64, texture: Texture) -> Self {
        Surface::plane(
            [0.0, below_m, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            texture,
        )
    }
}

/// Surfaces and the grey level of the sky (what a ray that hits nothing sees).
///
/// Rays take the nearest hit; where two surfaces are hit at exactly the same depth
/// (a panel lying on a wall), the one earlier in `surfaces` wins.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The surfaces, earlier ones in front where they coincide.
    pub surfaces: Vec<Surface>,
    /// Grey level of rays that hit nothing.
    pub background: f32,
}

impl Scene {
    /// An empty scene: every ray sees `background`.
    pub fn new(background: f32) -> Self {
        Scene {
            surfaces: Vec::new(),
            background,
        }
    }

    /// The scene with one more surface.
    pub fn with(mut self, surface: Surface) -> Self {
        self.surfaces.push(surface);
        self
    }

    /// Adds a surface.
    pub fn push(&mut self, surface: Surface) {
        self.surfaces.push(surface);
    }

    /// An unbounded noise-textured wall at depth `z_m`: every pixel has disparity
    /// `f·B/z_m`, so a test picks `z_m` (see [`RenderOptions::depth_for_disparity`]) to
    /// get any fractional disparity it likes. `feature_m` is the finest noise detail;
    /// `feature_px · z_m / f` puts it at `feature_px` pixels.
    pub fn textured_wall(z_m: f64, feature_m: f64, seed: u64) -> Self {
        Scene::new(128.0).with(Surface::fronto_plane(
            z_m,
            Texture::Noise(Noise::new(feature_m, seed)),
        ))
    }

    /// A textured wall at `z_m` with a flat, textureless panel `panel_w_m × panel_h_m`
    /// of grey `level` lying on it, centred on the optical axis. The panel is coplanar
    /// with the wall, so the true disparity is the same everywhere and only the texture
    /// is missing.
    pub fn flat_panel(
        z_m: f64,
        panel_w_m: f64,
        panel_h_m: f64,
        level: f32,
        feature_m: f64,
        seed: u64,
    ) -> Self {
        let panel =
            Surface::fronto_rect([0.0, 0.0, z_m], panel_w_m, panel_h_m, Texture::Flat(level));
        let mut scene = Scene::textured_wall(z_m, feature_m, seed);
        scene.surfaces.insert(0, panel);
        scene
    }

    /// A textured wall at `z_m` with a panel of vertical stripes, period `period_m`,
    /// lying on it, centred on the optical axis: inside the panel a window matches
    /// equally well every `f·period_m/z_m` pixels.
    pub fn striped_panel(
        z_m: f64,
        panel_w_m: f64,
        panel_h_m: f64,
        period_m: f64,
        feature_m: f64,
        seed: u64,
    ) -> Self {
        let stripes = Stripes {
            period_m,
            angle_rad: 0.0,
            mean: 128.0,
            contrast: 80.0,
        };
        let panel = Surface::fronto_rect(
            [0.0, 0.0, z_m],
            panel_w_m,
            panel_h_m,
            Texture::Stripes(stripes),
        );
        let mut scene = Scene::textured_wall(z_m, feature_m, seed);
        scene.surfaces.insert(0, panel);
        scene
    }

    /// A noise-textured board `board_w_m × board_h_m` at `board_z_m`, centred on the
    /// optical axis, in front of a textured wall at `wall_z_m`: beside the board the
    /// right camera cannot see part of the wall (occlusion), and the disparity jumps.
    /// `feature_m` is the wall's finest detail; the board's is scaled by
    /// `board_z_m / wall_z_m` so both look alike on screen.
    pub fn board_before_wall(
        board_z_m: f64,
        board_w_m: f64,
        board_h_m: f64,
        wall_z_m: f64,
        feature_m: f64,
        seed: u64,
    ) -> Self {
        let board_noise = Noise::new(feature_m * board_z_m / wall_z_m, seed.wrapping_add(0x5eed))
            .with_levels(120.0, 40.0);
        let board = Surface::fronto_rect(
            [0.0, 0.0, board_z_m],
            board_w_m,
            board_h_m,
            Texture::Noise(board_noise),
        );
        Scene::textured_wall(wall_z_m, feature_m, seed).with(board)
    }
}

/// How to photograph a scene: the cameras, the anti-aliasing, and the imperfections of
/// real cameras (sensor noise, exposure difference, misalignment, distortion).
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Picture width, px.
    pub width: usize,
    /// Picture height, px.
    pub height: usize,
    /// Focal length of both cameras, px.
    pub focal_px: f64,
    /// Distance between the cameras, metres (> 0).
    pub baseline_m: f64,
    /// Principal point `(cx, cy)` of both cameras, px; `None` for the picture centre
    /// `((w − 1)/2, (h − 1)/2)`.
    pub principal_point: Option<(f64, f64)>,
    /// Rays per pixel along each axis (1 to 8): an `n×n` grid of rays, box filter. When
    /// `n > 1`, pixels that a surface edge crosses are re-sampled with `m² = min(4n, 16)²`
    /// rays on a skewed grid whose `m²` rays all have different `x` and different `y`
    /// offsets, so a horizontal or vertical edge moves in steps of `1/m²` px.
    pub supersample: usize,
    /// Standard deviation of the Gaussian sensor noise added to each pixel of both
    /// pictures, grey levels; independent between pixels and pictures, seeded.
    pub noise_sigma: f64,
    /// The right picture's grey levels become `gain · g + bias` (before noise): an
    /// exposure difference between the cameras.
    pub right_gain: f64,
    /// Added to the right picture's grey levels, after `right_gain`.
    pub right_bias: f64,
    /// The right picture's content appears this many pixels lower (larger `y`) than a
    /// perfectly aligned camera would show it: the paper's Fig. 1 misalignment. Rendered
    /// exactly (the rays move), not by resampling.
    pub right_vertical_offset_px: f64,
    /// Radial distortion of both pictures. The picture position with undistorted
    /// normalised coordinates `p = ((x − cx)/f, (y − cy)/f)`, radius `r = |p|`, shows
    /// the scene along the ideal ray `p · (1 + k1·r²)`. So `k1 > 0` is barrel distortion
    /// (magnification falls off towards the edges, a scene point appears nearer the
    /// centre than it should), `k1 < 0` is pincushion. This maps picture to scene, the
    /// inverse direction of OpenCV's `k1`, so the signs are opposite. Applied before the
    /// vertical offset: the offset shifts the distorted right picture.
    pub barrel_k1: f64,
    /// Toe-in, degrees: each camera turned inwards by half this angle about its
    /// vertical axis (the left one towards `+X`), positive when the optical axes cross
    /// in front of the rig; the pose `--convergence` undoes (see
    /// [`crate::rectify::convergence_rotation`]).
    pub convergence_deg: f64,
    /// The right camera tilted about its own `X` axis, degrees (right-handed: positive
    /// turns its optical axis towards `−Y`, up, so the scene appears lower in its picture):
    /// the paper's Fig. 1 misalignment as a real rig has it, a pitch rather than a shift.
    pub right_pitch_deg: f64,
    /// The right camera turned about its own `Y` axis, degrees, after the toe-in
    /// (right-handed: positive turns its optical axis towards `+X`).
    pub right_yaw_deg: f64,
    /// The right camera rolled about its own optical axis, degrees (right-handed:
    /// positive turns its `X` axis towards `+Y`, down, so the scene appears turned
    /// counter-clockwise in its picture).
    pub right_roll_deg: f64,
    /// Seed of the sensor noise (textures carry their own seeds).
    pub seed: u64,
}

impl RenderOptions {
    /// Ideal cameras: 3×3 supersampling, no noise, equal exposure, no misalignment, no
    /// distortion, seed 0.
    pub fn new(width: usize, height: usize, focal_px: f64, baseline_m: f64) -> Self {
        RenderOptions {
            width,
            height,
            focal_px,
            baseline_m,
            principal_point: None,
            supersample: 3,
            noise_sigma: 0.0,
            right_gain: 1.0,
            right_bias: 0.0,
            right_vertical_offset_px: 0.0,
            barrel_k1: 0.0,
            convergence_deg: 0.0,
            right_pitch_deg: 0.0,
            right_yaw_deg: 0.0,
            right_roll_deg: 0.0,
            seed: 0,
        }
    }

    /// Each camera's orientation, camera frame to world frame (`None` for a camera
    /// that looks straight along `+Z`): the toe-in, then the right camera's own yaw,
    /// pitch and roll, in that order.
    pub fn rotations(&self) -> (Option<Mat3>, Option<Mat3>) {
        let (r1, r2) = convergence_rotation(Angle::from_deg(self.convergence_deg));
        let about = |axis: [f64; 3], deg: f64| {
            let r = deg.to_radians();
            rodrigues([axis[0] * r, axis[1] * r, axis[2] * r])
        };
        let right = [
            about([0.0, 1.0, 0.0], self.right_yaw_deg),
            about([1.0, 0.0, 0.0], self.right_pitch_deg),
            about([0.0, 0.0, 1.0], self.right_roll_deg),
        ]
        .iter()
        .fold(r2, |acc, r| mat3_mul(&acc, r));
        let turned = |on: bool, r: Mat3| on.then_some(r);
        (
            turned(self.convergence_deg != 0.0, r1),
            turned(
                self.convergence_deg != 0.0
                    || self.right_pitch_deg != 0.0
                    || self.right_yaw_deg != 0.0
                    || self.right_roll_deg != 0.0,
                right,
            ),
        )
    }

    /// Where the left camera sees the world point `p`, px, without distortion; `None`
    /// behind it. With a toe-in this is not where the parallel rig would see it, so a
    /// test clicks here.
    pub fn project_left(&self, p: Vec3) -> Option<(f64, f64)> {
        let q = match self.rotations().0 {
            Some(r) => mat3_vec(&mat3_transpose(&r), p),
            None => p,
        };
        if q[2].is_nan() || q[2] <= 0.0 {
            return None;
        }
        let (cx, cy) = self.principal_point_px();
        Some((
            cx + self.focal_px * q[0] / q[2],
            cy + self.focal_px * q[1] / q[2],
        ))
    }

    /// The principal point in use.
    pub fn principal_point_px(&self) -> (f64, f64) {
        self.principal_point.unwrap_or((
            (self.width as f64 - 1.0) / 2.0,
            (self.height as f64 - 1.0) / 2.0,
        ))
    }

    /// Both cameras' intrinsics.
    pub fn intrinsics(&self) -> Intrinsics {
        let (cx, cy) = self.principal_point_px();
        Intrinsics {
            fx: self.focal_px,
            fy: self.focal_px,
            cx,
            cy,
        }
    }

    /// The ideal rig the pictures are rendered for (principal points, focal length,
    /// baseline), knowing nothing of the simulated misalignment or distortion, as a
    /// user's typed-in constants wouldn't.
    pub fn rig(&self) -> Result<Rig> {
        let k = self.intrinsics();
        Rig::new(
            self.width,
            self.height,
            k,
            k,
            Length::from_m(self.baseline_m),
            CameraSource("rendered scene".into()),
        )
    }

    /// The disparity of a point at depth `depth_m`: `f·B/Z`.
    pub fn disparity_px(&self, depth_m: f64) -> f64 {
        self.focal_px * self.baseline_m / depth_m
    }

    /// The depth whose disparity is `disparity_px`: `f·B/d`.
    pub fn depth_for_disparity(&self, disparity_px: f64) -> f64 {
        self.focal_px * self.baseline_m / disparity_px
    }

    /// Refuses options the renderer cannot honour, naming the option.
    pub fn validate(&self) -> Result<()> {
        check_size("rendered picture", self.width as u64, self.height as u64)?;
        let positive = |what: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::invalid(
                    what,
                    format!("must be a positive number, found {v}"),
                ))
            }
        };
        let finite = |what: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(Error::invalid(
                    what,
                    format!("must be a finite number, found {v}"),
                ))
            }
        };
        positive("focal length", self.focal_px)?;
        positive("baseline", self.baseline_m)?;
        if !(1..=8).contains(&self.supersample) {
            return Err(Error::invalid(
                "supersample",
                format!("must be 1 to 8 rays per axis, found {}", self.supersample),
            ));
        }
        if !(self.noise_sigma.is_finite() && self.noise_sigma >= 0.0) {
            return Err(Error::invalid(
                "noise sigma",
                format!("must be ≥ 0 grey levels, found {}", self.noise_sigma),
            ));
        }
        if !(self.right_gain.is_finite() && self.right_gain >= 0.0) {
            return Err(Error::invalid(
                "right gain",
                format!("must be ≥ 0, found {}", self.right_gain),
            ));
        }
        finite("right bias", self.right_bias)?;
        finite("right vertical offset", self.right_vertical_offset_px)?;
        finite("barrel k1", self.barrel_k1)?;
        for (what, v) in [
            ("convergence", self.convergence_deg),
            ("right pitch", self.right_pitch_deg),
            ("right yaw", self.right_yaw_deg),
            ("right roll", self.right_roll_deg),
        ] {
            if !(v.is_finite() && v.abs() <= MAX_TURN_DEG) {
                return Err(Error::invalid(
                    what,
                    format!("must lie within ±{MAX_TURN_DEG}°, found {v}°"),
                ));
            }
        }
        let (cx, cy) = self.principal_point_px();
        finite("principal point x", cx)?;
        finite("principal point y", cy)?;
        self.check_geometry(cx, cy)
    }

    /// Refuses a barrel distortion that folds the picture over and a turn that takes its
    /// corners out of view (principal point at `cx`, `cy`).
    fn check_geometry(&self, cx: f64, cy: f64) -> Result<()> {
        // The mapping r → r(1 + k1 r²) must stay increasing over the whole picture, or
        // the picture would fold over itself.
        let (w, h) = (self.width as f64, self.height as f64);
        let dx = cx.abs().max((w - 1.0 - cx).abs()) + 0.5;
        let dy = cy.abs().max((h - 1.0 - cy).abs()) + 0.5 + self.right_vertical_offset_px.abs();
        let r2 = (dx * dx + dy * dy) / (self.focal_px * self.focal_px);
        if 1.0 + 3.0 * self.barrel_k1 * r2 <= 0.0 {
            return Err(Error::invalid(
                "barrel k1",
                format!(
                    "{} folds the picture over at its corners (needs k1 > {:.4} for this size and focal length)",
                    self.barrel_k1,
                    -1.0 / (3.0 * r2)
                ),
            ));
        }
        // A turned camera must still see its whole picture in front of it (the rays of a
        // pixel are divided by their depth).
        let (rl, rr) = self.rotations();
        let corner = 1.0 + self.barrel_k1.max(0.0) * r2;
        for r in [rl, rr].into_iter().flatten() {
            for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
                let p = [
                    sx * dx / self.focal_px * corner,
                    sy * dy / self.focal_px * corner,
                    1.0,
                ];
                let d = mat3_vec(&r, p);
                let reach = 0.25 * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                if d[2].is_nan() || d[2] <= reach {
                    return Err(Error::invalid(
                        "camera turn",
                        "turns the picture's corners to the side of or behind the camera: \
                         use a narrower field of view or a smaller turn",
                    ));
                }
            }
        }
        Ok(())
    }
}

/// A rendered stereo pair and its exact ground truth.
///
/// The truth is left-referenced and per pixel (row-major, like the pictures): what the
/// ray through the left pixel's centre hits in the ideal geometry (no distortion, no
/// vertical offset; the left camera's toe-in kept, depth along the world's `Z`). Where
/// the ray hits nothing the disparity is 0 and the depth infinite.
#[derive(Debug, Clone)]
pub struct RenderedPair {
    /// The left camera's picture.
    pub left: GrayImage,
    /// The right camera's picture.
    pub right: GrayImage,
    /// `f·B/Z`, px.
    pub truth_disparity: Vec<f32>,
    /// `Z`, depth along the optical axis, metres.
    pub truth_depth_m: Vec<f32>,
    /// True where the left pixel's surface point is hidden from the right camera by
    /// another surface. A point that merely falls outside the right picture is not
    /// counted here (see [`RenderedPair::matchable`]).
    pub occluded: Vec<bool>,
    /// The ideal rig (principal points, focal length, baseline); it knows nothing of
    /// the simulated misalignment or distortion, as a user's typed-in constants wouldn't.
    pub rig: Rig,
}

impl RenderedPair {
    /// The true disparity at left pixel `(x, y)`; panics when out of range, like
    /// indexing.
    pub fn truth_at(&self, x: usize, y: usize) -> f32 {
        self.truth_disparity[y * self.left.width() + x]
    }

    /// True when the left pixel `(x, y)` sees a surface that the right camera sees too,
    /// inside the right picture: the pixels a matcher can be asked to get right.
    pub fn matchable(&self, x: usize, y: usize) -> bool {
        let i = y * self.left.width() + x;
        let d = self.truth_disparity[i];
        d > 0.0 && !self.occluded[i] && {
            let xr = x as f64 - d as f64;
            xr >= 0.0 && xr <= (self.left.width() - 1) as f64
        }
    }
}

/// Renders the scene from both cameras, with the ground truth.
pub fn render_pair(scene: &Scene, opts: &RenderOptions) -> Result<RenderedPair> {
    opts.validate()?;
    let prepared = prepare(scene)?;
    let left = render_camera(&prepared, opts, &Shot::left(opts));
    let right = render_camera(&prepared, opts, &Shot::right(opts));
    let (truth_disparity, truth_depth_m, occluded) = truth(&prepared, opts);
    let rig = opts.rig()?;
    Ok(RenderedPair {
        left,
        right,
        truth_disparity,
        truth_depth_m,
        occluded,
        rig,
    })
}

/// Renders the right picture of [`render_pair`] exactly, without the left one and the
/// truth: with the left picture from [`render_view`] at 0, a series of baselines costs
/// one picture each, not two and a truth.
pub fn render_right(scene: &Scene, opts: &RenderOptions) -> Result<GrayImage> {
    opts.validate()?;
    let prepared = prepare(scene)?;
    Ok(render_camera(&prepared, opts, &Shot::right(opts)))
}

/// Renders one picture from a camera at `(camera_x_m, 0, 0)` turned as the left one, with
/// the options' supersampling, distortion and noise but none of the right camera's
/// gain, bias or offset. `render_view(scene, opts, 0.0)` is the left picture of
/// [`render_pair`] exactly; other positions give views for multi-baseline tests.
pub fn render_view(scene: &Scene, opts: &RenderOptions, camera_x_m: f64) -> Result<GrayImage> {
    opts.validate()?;
    if !camera_x_m.is_finite() {
        return Err(Error::invalid(
            "camera position",
            format!("must be a finite number, found {camera_x_m}"),
        ));
    }
    let prepared = prepare(scene)?;
    let shot = Shot {
        camera_x: camera_x_m,
        ..Shot::left(opts)
    };
    Ok(render_camera(&prepared, opts, &shot))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_noise_is_bounded_smooth_and_seeded() {
        let mut lo = f32::INFINITY;
        let mut hi = f32::NEG_INFINITY;
        for i in 0..20_000 {
            let x = i as f64 * 0.0173 - 50.0;
            let y = i as f64 * 0.0311 + 7.0;
            let v = gradient_noise(x, y, 7);
            lo = lo.min(v);
            hi = hi.max(v);
            // Continuity: a tiny step changes the value a tiny amount.
            let dv = (gradient_noise(x + 1e-4, y, 7) - v).abs();
            assert!(dv < 1e-3, "jump of {dv} at ({x}, {y})");
        }
        assert!(lo >= -1.0 && hi <= 1.0, "range {lo}..{hi}");
        assert!(lo < -0.4 && hi > 0.4, "range {lo}..{hi} is too narrow");
        assert_eq!(gradient_noise(3.3, 4.4, 1), gradient_noise(3.3, 4.4, 1));
        assert_ne!(gradient_noise(3.3, 4.4, 1), gradient_noise(3.3, 4.4, 2));
    }

    #[test]
    fn gradient_noise_rms_matches_the_constant() {
        let mut ss = 0.0f64;
        let n = 1000;
        for i in 0..n {
            for j in 0..n {
                let v = gradient_noise(i as f64 * 0.0371 + 0.1, j as f64 * 0.0433 + 0.3, 5) as f64;
                ss += v * v;
            }
        }
        let rms = (ss / (n * n) as f64).sqrt();
        assert!((rms - GRADIENT_NOISE_RMS).abs() < 0.01, "{rms}");
    }

    #[test]
    fn noise_contrast_is_its_standard_deviation() {
        let noise = prepare_noise("t", &Noise::new(0.1, 4).with_levels(100.0, 30.0)).unwrap();
        let v: Vec<f64> = (0..400 * 400)
            .map(|k| noise.eval((k % 400) as f64 * 0.037, (k / 400) as f64 * 0.041, 1e-6) as f64)
            .collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        assert!((mean - 100.0).abs() < 3.0, "{mean}");
        assert!((sd - 30.0).abs() < 4.0, "{sd}");
    }

    #[test]
    fn fine_octaves_fade_with_distance() {
        let n = prepare_noise("t", &Noise::new(0.01, 3)).unwrap();
        // Footprint so large that every octave is under 2 px: only the mean is left.
        assert_eq!(n.eval(1.234, 5.678, 1.0), 128.0);
        // Footprint so small that every octave is kept: the full texture.
        let near: Vec<f32> = (0..100)
            .map(|i| n.eval(i as f64 * 0.013, 0.5, 1e-4))
            .collect();
        assert!(near.iter().any(|&v| (v - 128.0).abs() > 10.0));
        assert_eq!(fade_weight(FADE_ZERO_PX), 0.0);
        assert_eq!(fade_weight(FADE_FULL_PX), 1.0);
    }

    #[test]
    fn bad_options_and_surfaces_are_refused() {
        let ok = RenderOptions::new(64, 48, 100.0, 0.1);
        assert!(ok.validate().is_ok());
        let bad = [
            RenderOptions {
                width: 0,
                ..ok.clone()
            },
            RenderOptions {
                height: 0,
                ..ok.clone()
            },
            RenderOptions {
                width: 1 << 20,
                height: 1 << 20,
                ..ok.clone()
            },
            RenderOptions {
                focal_px: 0.0,
                ..ok.clone()
            },
            RenderOptions {
                focal_px: f64::NAN,
                ..ok.clone()
            },
            RenderOptions {
                baseline_m: 0.0,
                ..ok.clone()
            },
            RenderOptions {
                supersample: 0,
                ..ok.clone()
            },
            RenderOptions {
                supersample: 9,
                ..ok.clone()
            },
            RenderOptions {
                noise_sigma: -1.0,
                ..ok.clone()
            },
            RenderOptions {
                barrel_k1: -10.0,
                ..ok.clone()
            },
        ];
        let scene = Scene::textured_wall(5.0, 0.01, 1);
        for o in &bad {
            assert!(render_pair(&scene, o).is_err(), "{o:?}");
        }
        let degenerate = Scene::new(0.0).with(Surface::rect(
            [0.0; 3],
            [1.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            1.0,
            1.0,
            Texture::Flat(0.0),
        ));
        assert!(render_pair(&degenerate, &ok).is_err());
        let no_feature = Scene::new(0.0).with(Surface::fronto_plane(
            3.0,
            Texture::Noise(Noise::new(0.0, 1)),
        ));
        assert!(render_pair(&no_feature, &ok).is_err());
    }

    #[test]
    fn sensor_noise_is_standard_normal() {
        let n = 200_000;
        let v: Vec<f64> = (0..n / 2)
            .flat_map(|i| {
                let (a, b) = gaussian_pair(42, 1, i);
                [a, b]
            })
            .collect();
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.02, "{var}");
        assert_ne!(gaussian_pair(42, 0, 5), gaussian_pair(42, 1, 5));
        // The two halves of a pair are uncorrelated.
        let c = (0..n / 2)
            .map(|i| gaussian_pair(7, 0, i))
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / (n / 2) as f64;
        assert!(c.abs() < 0.02, "{c}");
    }
}
