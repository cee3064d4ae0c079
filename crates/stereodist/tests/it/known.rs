//! The frames' shift of a 3DS-like pair (640×480, 60° field of view, 35 mm baseline,
//! the right frame stored shifted by 100 px) recovered from a known distance, a known
//! length or a point at infinity.

use stereodist::io::LoadedPair;
use stereodist::prepare::{prepare_loaded, Known, KnownError, KnownKind};
use stereodist::tooling::{render_pair, Noise, RenderOptions, Scene, Surface, Texture};
use stereodist::{FocalSpec, LeftPx, Length, MeasureOptions, PreparedPair, RigSpec, Status};

const W: usize = 640;
const H: usize = 480;
const BASELINE_M: f64 = 0.035;

fn noise(feature_m: f64, seed: u64) -> Texture {
    Texture::Noise(Noise {
        feature_m,
        octaves: 4,
        roughness: 0.8,
        mean: 115.0,
        contrast: 40.0,
        seed,
    })
}

/// The pair with its frames shifted by `shift` px (the left frame cut `shift` px
/// further right than the right one, as the 3DS stores them), noise `sigma`; and the
/// focal length.
fn shifted_pair(shift: usize, sigma: f64, seed: u64) -> (PreparedPair, f64) {
    let f = W as f64 / (2.0 * 30f64.to_radians().tan());
    let mut opts = RenderOptions::new(W + shift, H, f, BASELINE_M);
    opts.noise_sigma = sigma;
    opts.seed = seed;
    let (cx, cy) = opts.principal_point_px();
    // Positions in the shifted left picture, as the user sees it.
    let at = |x: f64, y: f64, z: f64| [(x + shift as f64 - cx) * z / f, (y - cy) * z / f, z];
    let mountain_z = 3000.0;
    let top = (0.0 - cy) * mountain_z / f;
    let bottom = (210.0 - cy) * mountain_z / f;
    let scene = Scene::new(200.0)
        .with(Surface::fronto_rect(
            [0.0, (top + bottom) / 2.0, mountain_z],
            40_000.0,
            bottom - top,
            noise(25.0, 7 + seed),
        ))
        .with(Surface::fronto_rect(
            at(200.0, 330.0, 2.5),
            0.9,
            0.6,
            noise(0.02, 8 + seed),
        ))
        .with(Surface::fronto_rect(
            at(470.0, 320.0, 5.0),
            1.4,
            0.9,
            noise(0.04, 9 + seed),
        ));
    let r = render_pair(&scene, &opts).unwrap();
    let pair = LoadedPair {
        left: r.left.crop(shift, 0, W, H),
        right: r.right.crop(0, 0, W, H),
        left_bytes: Vec::new(),
        right_bytes: Vec::new(),
    };
    let spec = RigSpec {
        baseline: Some(Length::from_m(BASELINE_M)),
        focal: Some(FocalSpec::Pixels(f)),
        ..RigSpec::default()
    };
    (
        prepare_loaded("3ds-like".into(), pair, &spec, Vec::new()).unwrap(),
        f,
    )
}

fn options(pair: &PreparedPair) -> MeasureOptions {
    let (range, failed) = pair.resolve_disparity_range(None, (0, 256));
    assert!(failed.is_none(), "{failed:?}");
    let mut o = MeasureOptions::default();
    o.matching.min_disp = range.min_px;
    o.matching.max_disp = range.max_px;
    o
}

fn distance(x: f64, y: f64, z: f64) -> Known {
    Known {
        kind: KnownKind::Distance {
            at: LeftPx::new(x, y),
            distance: Length::from_m(z),
        },
        given_as: format!("--known-distance {x},{y}={z}m"),
    }
}

fn far(x: f64, y: f64) -> Known {
    Known {
        kind: KnownKind::Far {
            at: LeftPx::new(x, y),
        },
        given_as: format!("--far-at {x},{y}"),
    }
}

/// Two points on the near board (2.5 m away), `px` apart along its row 330.
fn across_near_board(f: f64, x0: f64, px: f64) -> Known {
    let length = Length::from_m(px * 2.5 / f);
    Known {
        kind: KnownKind::Length {
            a: LeftPx::new(x0, 330.0),
            b: LeftPx::new(x0 + px, 330.0),
            length,
        },
        given_as: format!("--known-length {x0},330:{},330={}m", x0 + px, length.m()),
    }
}

#[test]
fn the_frames_shift_comes_from_a_known_distance_length_or_far_point() {
    for (shift, sigma, seed) in [(100usize, 1.0, 1u64), (96, 2.0, 2), (104, 0.5, 3)] {
        let (pair, f) = shifted_pair(shift, sigma, seed);
        let opts = options(&pair);
        assert!(
            opts.matching.min_disp < -(shift as i32)
                && opts.matching.max_disp > -(shift as i32) + 7,
            "{:?}",
            (opts.matching.min_disp, opts.matching.max_disp)
        );
        for (name, known) in [
            ("near board", vec![distance(200.0, 330.0, 2.5)]),
            ("far board", vec![distance(470.0, 320.0, 5.0)]),
            ("far point", vec![far(320.0, 100.0)]),
            ("both", vec![distance(200.0, 330.0, 2.5), far(320.0, 100.0)]),
            ("length", vec![across_near_board(f, 120.0, 160.0)]),
        ] {
            let s = pair.solve_known(&known, &opts, true).unwrap();
            let err = s.doffs_px - shift as f64;
            println!(
                "shift {shift} px, noise {sigma}: {name}: {} (error {err:.3} px)",
                s.summary()
            );
            assert!(err.abs() < 0.3, "{name}: {s:?}");
            assert_eq!(s.baseline_sigma_m, None);
            let sd = s.doffs_sigma_px.unwrap();
            assert!(sd > 0.0 && err.abs() < 3.0 * sd.max(0.05), "{name}: {s:?}");
        }
        // Two distances, no baseline: both.
        let both = [distance(200.0, 330.0, 2.5), distance(470.0, 320.0, 5.0)];
        let s = pair.solve_known(&both, &opts, false).unwrap();
        println!("shift {shift} px: two distances: {}", s.summary());
        assert!((s.doffs_px - shift as f64).abs() < 1.0, "{s:?}");
        assert!((s.baseline_m / BASELINE_M - 1.0).abs() < 0.15, "{s:?}");
    }
}

#[test]
fn a_reference_on_the_plain_sky_is_refused_with_its_status() {
    let (pair, _) = shifted_pair(100, 1.0, 4);
    let opts = options(&pair);
    let e = pair
        .solve_known(&[far(320.0, 400.0)], &opts, true)
        .unwrap_err();
    match &e {
        KnownError::NotOk { status, .. } => assert_ne!(*status, Status::Ok),
        other => panic!("{other:?}"),
    }
    assert!(e.to_string().starts_with("--far-at 320,400: "), "{e}");
}
