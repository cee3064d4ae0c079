//! Points on level ground, where the disparity grows down the picture: rendered with
//! exact truth, under the imperfections of real pictures (noise, blur, JPEG, an
//! exposure difference), for the slanted refinement of `ok` answers.

use crate::common::{blur, jpeg};
use stereodist::tooling::{render_pair, Noise, RenderOptions, Scene, Surface, Texture};
use stereodist::{
    measure_points, CameraSource, FocalSpec, LeftPx, Length, MatchOptions, MeasureOptions, Rig,
    Status,
};

const W: usize = 800;
const H: usize = 600;
const F: f64 = 692.8;
const B: f64 = 0.2;

/// One render of the ground and what was done to the pictures.
#[derive(Debug, Clone, Copy)]
struct Case {
    /// How far below the cameras the ground lies, metres: the disparity grows by
    /// `B / height` px a row.
    height_m: f64,
    /// The ground texture's finest detail, metres.
    feature_m: f64,
    noise: f64,
    blur_px: f64,
    jpeg: Option<u8>,
    right_gain: f64,
    right_bias: f64,
    /// Limits, just beyond what was measured: the largest median |error| of the `ok`
    /// answers, px (without the slanted fit they measured 0.12–0.27 px); the fewest
    /// `ok` answers and the fewest of them refined, shares.
    max_median_px: f64,
    min_ok: f64,
    min_refined: f64,
}

/// What the `ok` answers at a grid of ground points came to.
#[derive(Debug)]
struct Outcome {
    /// Share of the points answered `ok`.
    ok: f64,
    /// Share of the `ok` answers the slanted fit refined.
    refined: f64,
    /// Median |error|, px.
    median_px: f64,
    /// Worst |error|, px.
    worst_px: f64,
    /// Shares of the `ok` answers within 2 and 3 of their own σ.
    within_2s: f64,
    within_3s: f64,
}

fn ground(c: &Case) -> Outcome {
    let ground = Surface::ground(
        c.height_m,
        Texture::Noise(Noise::new(c.feature_m, 7).with_levels(120.0, 35.0)),
    );
    let backdrop = Surface::fronto_plane(300.0, Texture::Noise(Noise::new(2.0, 8)));
    let scene = Scene::new(200.0).with(ground).with(backdrop);
    let mut o = RenderOptions::new(W, H, F, B);
    o.noise_sigma = c.noise;
    o.right_gain = c.right_gain;
    o.right_bias = c.right_bias;
    o.seed = 3;
    let pair = render_pair(&scene, &o).unwrap();
    let finish = |g| {
        let g = blur(&g, c.blur_px);
        match c.jpeg {
            Some(q) => jpeg(&g, q),
            None => g,
        }
    };
    let (left, right) = (finish(pair.left.clone()), finish(pair.right.clone()));
    let mut points = Vec::new();
    for y in (360..=580).step_by(20) {
        for x in (80..=720).step_by(40) {
            if pair.matchable(x, y) && x as f32 > pair.truth_at(x, y) + 20.0 {
                points.push((x, y));
            }
        }
    }
    assert!(points.len() > 150, "{} points", points.len());
    let rig = Rig::parallel(
        W,
        H,
        FocalSpec::Pixels(F),
        Length::from_m(B),
        CameraSource("test".into()),
    )
    .unwrap();
    let opts = MeasureOptions {
        matching: MatchOptions {
            max_disp: 80,
            ..MatchOptions::default()
        },
        ..MeasureOptions::default()
    };
    let at: Vec<LeftPx> = points
        .iter()
        .map(|&(x, y)| LeftPx::new(x as f64, y as f64))
        .collect();
    let out = measure_points(&left, &right, &rig, &at, &opts).unwrap();
    let (mut errs, mut refined, mut z) = (Vec::new(), 0, Vec::new());
    for (&(x, y), m) in points.iter().zip(&out) {
        if m.status != Status::Ok {
            continue;
        }
        let e = (m.disparity_px.unwrap() - pair.truth_at(x, y) as f64).abs();
        errs.push(e);
        z.push(e / m.disparity_sigma_px.unwrap());
        refined += usize::from(m.note.contains("tilted"));
    }
    let n = errs.len();
    assert!(n > 0, "{c:?}: no ok answer");
    errs.sort_by(f64::total_cmp);
    let share = |k: f64| z.iter().filter(|&&v| v <= k).count() as f64 / n as f64;
    Outcome {
        ok: n as f64 / points.len() as f64,
        refined: refined as f64 / n as f64,
        median_px: errs[n / 2],
        worst_px: errs[n - 1],
        within_2s: share(2.0),
        within_3s: share(3.0),
    }
}
#[test]
fn level_ground_in_varied_pictures() {
    let base = Case {
        height_m: 1.2,
        feature_m: 0.02,
        noise: 1.0,
        blur_px: 0.0,
        jpeg: None,
        right_gain: 1.0,
        right_bias: 0.0,
        // Measured 0.038 px, 88.2 % ok, 91.7 % of them refined (0.168 px unrefined).
        max_median_px: 0.045,
        min_ok: 0.85,
        min_refined: 0.88,
    };
    let cases = [
        base,
        // A steeper slope, 0.25 px a row: 0.049 px, 88.6 %, 96.6 % (0.240 px).
        Case {
            height_m: 0.8,
            max_median_px: 0.055,
            min_refined: 0.93,
            ..base
        },
        // 0.11 px a row: 0.028 px, 82.4 %, 90.5 % (0.124 px).
        Case {
            height_m: 1.8,
            max_median_px: 0.035,
            min_ok: 0.79,
            min_refined: 0.87,
            ..base
        },
        // Coarser texture: 0.067 px, 97.1 %, 90.4 % (0.184 px).
        Case {
            feature_m: 0.04,
            max_median_px: 0.075,
            min_ok: 0.94,
            min_refined: 0.87,
            ..base
        },
        // Noise of 4 grey levels against the ground's faint horizontal detail (grey
        // differences between neighbours in a row of about 3): 0.241 px, 73.0 %,
        // 45.0 % (0.270 px).
        Case {
            noise: 4.0,
            max_median_px: 0.25,
            min_ok: 0.70,
            min_refined: 0.42,
            ..base
        },
        // 0.038 px, 90.2 %, 94.6 % (0.180 px).
        Case {
            blur_px: 1.2,
            min_ok: 0.87,
            min_refined: 0.91,
            ..base
        },
        // 0.080 px, 87.3 %, 92.7 % (0.214 px).
        Case {
            jpeg: Some(75),
            max_median_px: 0.09,
            min_ok: 0.84,
            min_refined: 0.89,
            ..base
        },
        // 0.032 px, 88.7 %, 91.7 % (0.161 px).
        Case {
            right_gain: 1.15,
            right_bias: -12.0,
            max_median_px: 0.04,
            ..base
        },
    ];
    for c in &cases {
        let o = ground(c);
        println!("{c:?}: {o:?}");
        assert!(o.median_px <= c.max_median_px, "{c:?}: {o:?}");
        assert!(
            o.ok >= c.min_ok && o.refined >= c.min_refined,
            "{c:?}: {o:?}"
        );
        // The σ holds: measured 97.3–100 % within 2σ and 97.8–100 % within 3σ.
        assert!(o.within_2s >= 0.96 && o.within_3s >= 0.97, "{c:?}: {o:?}");
        assert!(o.worst_px < 4.0, "{c:?}: {o:?}");
    }
}
