use super::*;

#[test]
fn census_fast_path_equals_the_definition() {
    let img = GrayImage::from_fn(20, 12, |x, y| ((x * 37 + y * 91) % 23) as f32);
    let fast = census_block(&img, 0, 0, 20, 12);
    let (w, h) = (20isize, 12isize);
    for y in 0..h {
        for x in 0..w {
            let at = |x: isize, y: isize| {
                img.get(x.clamp(0, w - 1) as usize, y.clamp(0, h - 1) as usize)
            };
            let mut bits = 0u32;
            for dy in -2..=2 {
                for dx in -2..=2 {
                    if dx != 0 || dy != 0 {
                        bits = (bits << 1) | (at(x + dx, y + dy) < at(x, y)) as u32;
                    }
                }
            }
            assert_eq!(fast[(y * w + x) as usize], bits, "({x}, {y})");
        }
    }
}

#[test]
fn subpixel_fits_find_the_vertex() {
    // Parabola through (−1, 4), (0, 1), (1, 2) has its vertex at x = 1/4·... computed by hand:
    // c(x) = a x² + b x + c0 with a = (4 + 2 − 2)/2 = 2, b = (2 − 4)/2 = −1 → x* = 1/4.
    assert!((parabola(4.0, 1.0, 2.0) - 0.25).abs() < 1e-12);
    // V through (−1, 3), (0, 1), (1, 2): slopes ±2, vertex where lines cross: x = 0.25.
    assert!((equiangular(3.0, 1.0, 2.0) - 0.25).abs() < 1e-12);
    assert_eq!(parabola(1.0, 1.0, 1.0), 0.0);
}

#[test]
fn cubic_interpolates_samples_and_lines() {
    let row: Vec<f32> = (0..10).map(|i| 3.0 * i as f32 + 1.0).collect();
    let (v, dv) = cubic(&row, 4.3);
    assert!((v - (3.0 * 4.3 + 1.0)).abs() < 1e-9, "{v}");
    assert!((dv - 3.0).abs() < 1e-9);
    assert_eq!(cubic(&row, 5.0).0, 16.0);
}

#[test]
fn second_minimum_skips_the_best_basin() {
    let c = [5.0, 3.0, 1.0, 3.0, 5.0, 2.0, 5.0];
    // Vertices: the best at 1 − 0/(8·4) = 1, the second at 2 − 0/(8·6) = 2.
    assert_eq!(second_minimum(&c, 2), Some((5, 2.0)));
    assert!((uniqueness(&c, 2) - 0.5).abs() < 1e-12);
    // An asymmetric minimum's vertex lies below its sample: (4, 1, 2) → 1 − 4/32.
    assert!((vertex_value(&[4.0, 1.0, 2.0], 1) - 0.875).abs() < 1e-12);
    let flat = [5.0, 4.0, 1.0, 4.0, 5.0];
    assert_eq!(second_minimum(&flat, 2), None);
    assert_eq!(uniqueness(&flat, 2), 1.0);
}

/// A band-limited texture (a sum of sinusoids), so a fractional shift is exact.
fn texture(seed: u64) -> impl Fn(f64, f64) -> f32 {
    let mut state = seed;
    let mut next = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let waves: Vec<(f64, f64, f64, f64)> = (0..40)
        .map(|_| {
            let period = 3.0 + 20.0 * next();
            let angle = std::f64::consts::PI * next();
            let amp = 6.0 + 10.0 * next();
            (
                angle.cos() / period,
                angle.sin() / period,
                amp,
                std::f64::consts::TAU * next(),
            )
        })
        .collect();
    move |x, y| {
        let v: f64 = waves
            .iter()
            .map(|&(fx, fy, a, p)| a * (std::f64::consts::TAU * (fx * x + fy * y) + p).sin())
            .sum();
        (128.0 + v * 0.8) as f32
    }
}

fn shifted_pair(d: f64, dy: f64, gain: f32, seed: u64) -> (GrayImage, GrayImage) {
    let t = texture(seed);
    let left = GrayImage::from_fn(200, 80, |x, y| t(x as f64, y as f64));
    let right = GrayImage::from_fn(200, 80, |x, y| gain * t(x as f64 + d, y as f64 - dy) + 5.0);
    (left, right)
}

#[test]
fn subpixel_shifts_are_found_without_pixel_locking() {
    let mut errs = Vec::new();
    for (i, &d) in [10.0, 10.1, 10.25, 10.5, 10.75, 10.9, 23.3, 31.62]
        .iter()
        .enumerate()
    {
        let (l, r) = shifted_pair(d, 0.0, 1.0, i as u64);
        for &x in &[80.0, 120.0, 150.0] {
            let m = match_point(
                &l,
                &r,
                LeftPx::new(x, 40.0),
                &MatchOptions {
                    max_disp: 60,
                    ..MatchOptions::default()
                },
            )
            .unwrap();
            assert_eq!(m.status, Status::Ok, "d = {d}");
            errs.push(m.disparity_px.unwrap() - d);
        }
    }
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    assert!(rms < 0.02, "rms {rms}, errors {errs:?}");
}

#[test]
fn gain_and_vertical_offset_are_handled() {
    let (l, r) = shifted_pair(17.4, 3.0, 0.7, 9);
    let m = match_point(
        &l,
        &r,
        LeftPx::new(120.0, 40.0),
        &MatchOptions {
            max_disp: 60,
            ..MatchOptions::default()
        },
    )
    .unwrap();
    assert_eq!(m.status, Status::Ok);
    assert_eq!(m.vertical_offset_px, 3.0);
    assert!(
        (m.disparity_px.unwrap() - 17.4).abs() < 0.05,
        "{:?}",
        m.disparity_px
    );
}

#[test]
fn every_cost_finds_an_integer_shift() {
    let (l, r) = shifted_pair(12.0, 0.0, 1.0, 3);
    for cost in [Cost::Sad, Cost::Ssd, Cost::Zncc, Cost::Census] {
        let opts = MatchOptions {
            cost,
            max_disp: 40,
            window: Some(15),
            ..MatchOptions::default()
        };
        let m = match_point(&l, &r, LeftPx::new(100.0, 40.0), &opts).unwrap();
        assert!(
            (m.disparity_px.unwrap() - 12.0).abs() < 0.1,
            "{cost:?}: {:?}",
            m.disparity_px
        );
    }
}

/// A small deterministic generator for the seeded property loops below.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 33
    }
    /// Uniform in `lo..=hi`.
    fn range(&mut self, lo: i64, hi: i64) -> i64 {
        lo + (self.next() % (hi - lo + 1) as u64) as i64
    }
}

/// Every disparity the two ranges admit keeps both windows inside the picture, and
/// no admissible disparity is left out, over the whole range of flags.
#[test]
fn search_ranges_keep_every_window_inside() {
    let mut g = Lcg(7);
    for _ in 0..200_000 {
        let width = g.range(3, 4000) as i32;
        let h = g.range(0, 60) as i32;
        let x = g.range(0, width as i64 - 1) as i32;
        let a = g.range(-(width as i64) + 1, width as i64 - 1) as i32;
        let b = g.range(-(width as i64) + 1, width as i64 - 1) as i32;
        let (min_d, max_d) = (a.min(b), a.max(b));
        let fits = |c: i32| c >= h && c <= width - 1 - h;
        let want: Vec<i32> = (min_d..=max_d).filter(|&d| fits(x - d)).collect();
        match forward_range(x, h, width, min_d, max_d) {
            Some((lo, hi)) => {
                assert_eq!(
                    (want.first().copied(), want.last().copied()),
                    (Some(lo), Some(hi))
                );
            }
            None => assert!(want.is_empty(), "{x} {h} {width} {min_d}..{max_d}"),
        }
        let want: Vec<i32> = if fits(x) {
            (min_d..=max_d).filter(|&d| fits(x + d)).collect()
        } else {
            Vec::new()
        };
        match back_range(x, h, width, min_d, max_d) {
            Some((lo, hi)) => assert_eq!(
                (want.first().copied(), want.last().copied()),
                (Some(lo), Some(hi))
            ),
            None => assert!(want.is_empty()),
        }
    }
}

/// No flag values and no point make the matchers panic: each call either answers
/// or refuses the flags with an error.
#[test]
fn matchers_never_panic_on_any_flags() {
    let (l, r) = shifted_pair(12.3, 1.0, 0.9, 4);
    let (w, h) = (l.width() as i64, l.height() as i64);
    let mut g = Lcg(11);
    for i in 0..1500 {
        let p = LeftPx::new(g.range(0, w - 1) as f64, g.range(0, h - 1) as f64);
        let edge = [-(w - 1), -(w - 2), -1, 0, 1, 2, w - 2, w - 1, w];
        let pick = |g: &mut Lcg| {
            if g.next() % 3 == 0 {
                edge[g.range(0, edge.len() as i64 - 1) as usize]
            } else {
                g.range(-w, w)
            }
        };
        let (a, b) = (pick(&mut g) as i32, pick(&mut g) as i32);
        // Windows and tolerances over their whole type, not only useful values.
        let huge = [
            MAX_WINDOW - 1,
            MAX_WINDOW,
            MAX_WINDOW + 2,
            u32::MAX as usize + 2,
            i32::MAX as usize + 1,
            usize::MAX,
        ];
        let window = match g.next() % 5 {
            0 => None,
            1 => Some(huge[g.range(0, huge.len() as i64 - 1) as usize]),
            _ => Some(g.range(0, 120) as usize),
        };
        let vertical_tolerance = match g.next() % 6 {
            0 => huge[g.range(0, huge.len() as i64 - 1) as usize],
            _ => g.range(0, 12) as usize,
        };
        let (a, b) = match g.next() % 10 {
            0 => (i32::MIN, i32::MAX),
            1 => (i32::MIN, a),
            2 => (b, i32::MAX),
            _ => (a, b),
        };
        let cost = [Cost::Zncc, Cost::Sad, Cost::Ssd, Cost::Census][i % 4];
        let opts = MatchOptions {
            cost,
            window,
            min_disp: a.min(b),
            max_disp: a.max(b),
            vertical_tolerance,
            refine: g.next() % 2 == 0,
        };
        let m = match_point(&l, &r, p, &opts);
        if let Ok(m) = &m {
            assert!(m.disparity_px.is_none_or(f64::is_finite));
        }
        let paper_window = match g.next() % 4 {
            0 => huge[g.range(0, huge.len() as i64 - 1) as usize],
            _ => 2 * g.range(0, 30) as usize + 1,
        };
        let reach = match g.next() % 4 {
            0 => huge[g.range(0, huge.len() as i64 - 1) as usize],
            _ => g.range(0, w) as usize,
        };
        let _ = match_paper(&l, &r, p, paper_window, reach);
    }
}

/// The hostile-input report's case: a negative range near the left edge, where the
/// back-match used to read left of the picture.
#[test]
fn negative_range_near_the_left_edge_answers() {
    let (l, r) = shifted_pair(-30.0, 0.0, 1.0, 6);
    for x in [4.0, 10.0, 20.0, 40.0, 60.0, 100.0] {
        let opts = MatchOptions {
            min_disp: -150,
            max_disp: 0,
            ..MatchOptions::default()
        };
        let m = match_point(&l, &r, LeftPx::new(x, 40.0), &opts).unwrap();
        if m.status == Status::Ok {
            assert!((m.disparity_px.unwrap() + 30.0).abs() < 0.1, "{m:?}");
        }
    }
}

#[test]
fn paper_method_gives_integer_disparity_by_eq9() {
    let (l, r) = shifted_pair(14.0, 0.0, 1.0, 5);
    let m = match_paper(&l, &r, LeftPx::new(100.0, 40.0), 11, 30).unwrap();
    assert_eq!(m.disparity_px, Some(14.0));
    assert_eq!(m.right.unwrap().x, 86.0);
    // Curve index of disparity 14 is the minimum.
    let i = (14 - m.curve_min_disp) as usize;
    assert_eq!(argmin(&m.curve), i);
}

/// The support weights' exponentials agree with the standard library's to a few
/// units in the last place over every exponent the weights take, tail included.
#[test]
fn vectorised_exp_matches_the_library() {
    for n in [1usize, 7, 8, 9, 961, 1681] {
        let xs: Vec<f32> = (0..n).map(|i| -40.0 * i as f32 / n as f32).collect();
        let mut ys = xs.clone();
        exp_in_place(&mut ys);
        for (&x, &y) in xs.iter().zip(&ys) {
            let want = x.exp();
            assert!(
                (y - want).abs() <= 4.0 * f32::EPSILON * want,
                "n {n}: e^{x} = {want}, got {y}"
            );
        }
    }
}

/// The intensity fit's sums in AVX registers (`f32`, the last columns of a row read
/// under a mask) equal the scalar `f64` sums for every row length to the precision
/// the fit needs.
#[test]
fn shift_sums_match_the_scalar_sums() {
    let mut g = Lcg(5);
    let mut val = move |lo: i64, hi: i64| g.range(lo, hi) as f32;
    for n in 1..=45usize {
        let rows_data: Vec<(Vec<f32>, Vec<f32>, Vec<f32>)> = (0..3)
            .map(|_| {
                (
                    (0..n).map(|_| val(0, 1000) / 1000.0).collect(),
                    (0..n).map(|_| val(-100, 100)).collect(),
                    (0..n + 3).map(|_| val(-100, 100)).collect(),
                )
            })
            .collect();
        let rows: Vec<ShiftRow> = rows_data
            .iter()
            .map(|(ks, l, r)| ShiftRow {
                ks,
                left: l,
                right: r,
            })
            .collect();
        let (cv, cd) = cubic_taps(0.37);
        let (gain, offset) = (0.93, 4.5);
        let fast = shift_sums(&rows, cv, cd, gain, offset);
        let mut slow = ShiftSums::default();
        for row in &rows {
            shift_row_tail(row, 0, cv, cd, gain, offset, &mut slow);
        }
        // Sums near zero are differences of large terms: the error is judged against
        // the largest sum, the scale of the normal equations.
        let scale = slow
            .jtr
            .iter()
            .chain(&slow.jtj)
            .fold(slow.sse, |m, v| m.max(v.abs()));
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * scale;
        for (a, b) in fast
            .jtr
            .iter()
            .zip(&slow.jtr)
            .chain(fast.jtj.iter().zip(&slow.jtj))
        {
            assert!(close(*a, *b), "n {n}: {a} vs {b}");
        }
        assert!(
            close(fast.sse, slow.sse),
            "n {n}: {} vs {}",
            fast.sse,
            slow.sse
        );
    }
}
