use super::*;

#[test]
fn align_model_maps_round_trip() {
    let a = Alignment {
        dy_px: 7.5,
        roll_deg: -0.9,
        scale: 1.02,
        ..Alignment::identity(640, 480)
    };
    for p in [[0.0, 0.0], [639.0, 479.0], [100.0, 300.0]] {
        let q = a.to_original_right(a.to_corrected_right(p));
        assert!((q[0] - p[0]).hypot(q[1] - p[1]) < 1e-9, "{p:?} → {q:?}");
    }
    // The centre moves only by the offset.
    let c = a.to_original_right([319.5, 239.5]);
    assert!((c[0] - 319.5).abs() < 1e-9 && (c[1] - 247.0).abs() < 1e-9);
}

#[test]
fn align_linear_model_is_exact() {
    // Points on rows of the aligned picture at any column fit the linear equation
    // exactly, whatever their disparity.
    let a = Alignment {
        dy_px: -4.0,
        roll_deg: 1.3,
        scale: 0.97,
        ..Alignment::identity(800, 600)
    };
    let (cx, cy) = (399.5, 299.5);
    let rows: Vec<[f64; 4]> = (0..20)
        .map(|k| {
            let yl = 20.0 + 27.0 * k as f64;
            let x_aligned = 50.0 + 137.0 * ((k * 7) % 5) as f64;
            let pr = a.to_original_right([x_aligned, yl]);
            [pr[0] - cx, yl - cy, 1.0, pr[1] - cy]
        })
        .collect();
    let [p, q, dy] = least_squares(&rows).unwrap();
    let t = p.atan();
    assert!((t.to_degrees() - 1.3).abs() < 1e-9);
    assert!((q * t.cos() - 0.97).abs() < 1e-12);
    assert!((dy + 4.0).abs() < 1e-9);
}

#[test]
fn align_sensor_noise_is_not_a_corner() {
    let mut state = 7u64;
    let mut uniform = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    let mut gauss = move || {
        let (a, b) = (uniform(), uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    };
    let img = GrayImage::from_fn(400, 300, |_, _| (120.0 + gauss()) as f32);
    assert!(candidates(&blur(&img), 400, 300).is_empty());
}

#[test]
fn align_degenerate_inputs_do_not_panic() {
    assert!(least_squares(&[]).is_none());
    assert!(ransac(&[[0.0, 0.0, 1.0, 0.0]; 5], 1).is_none());
    let flat = GrayImage::from_fn(40, 40, |_, _| 100.0);
    assert!(estimate_alignment(&flat, &flat, &AlignOptions::default()).is_err());
    let nan = GrayImage::from_fn(64, 64, |x, _| if x % 7 == 0 { f32::NAN } else { 3.0 });
    assert!(estimate_alignment(&nan, &nan, &AlignOptions::default()).is_err());
    let tiny = GrayImage::from_fn(3, 2, |x, y| (x * y) as f32);
    assert!(estimate_alignment(&tiny, &tiny, &AlignOptions::default()).is_err());
}
