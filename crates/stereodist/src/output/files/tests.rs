use super::*;

#[test]
fn glyphs_are_distinct_and_cover_every_label_character() {
    let chars: Vec<char> = "0123456789.-+acdefhilmnoprstuvxy".chars().collect();
    let mut seen = std::collections::HashSet::new();
    for &c in &chars {
        let g = glyph(c).unwrap_or_else(|| panic!("no glyph for {c:?}"));
        assert!(g.iter().any(|&r| r != 0), "{c:?} is blank");
        assert!(g.iter().all(|&r| r < 0x20), "{c:?} wider than 5");
        assert!(seen.insert(g), "{c:?} looks like another glyph");
    }
    for text in ["disparity px", "depth m"] {
        assert!(text.chars().all(|c| glyph(c).is_some()), "{text}");
    }
    assert!(glyph('Q').is_none());
}

#[test]
fn turbo_runs_from_dark_blue_through_green_to_dark_red() {
    // The polynomial fit is poor at the very end (a dark grey-violet), so blue is
    // looked for a little way in; the end itself must still be dark.
    let [r0, g0, b0] = turbo(0.1);
    assert!(b0 > r0 && b0 > g0, "{:?}", turbo(0.1));
    assert!(turbo(0.0).iter().map(|&v| v as u32).sum::<u32>() < 150);
    let [r, g, b] = turbo(0.5);
    assert!(g > 200 && g > r && g > b, "{:?}", turbo(0.5));
    let [r1, g1, b1] = turbo(1.0);
    assert!(r1 > 100 && r1 > 4 * g1 && r1 > 4 * b1, "{:?}", turbo(1.0));
    // Blue peaks early, red late.
    let blue_peak = (0..=100)
        .max_by_key(|&i| turbo(i as f32 / 100.0)[2])
        .unwrap();
    let red_peak = (0..=100)
        .max_by_key(|&i| turbo(i as f32 / 100.0)[0])
        .unwrap();
    assert!(blue_peak < 30 && red_peak > 60, "{blue_peak} {red_peak}");
    assert_eq!(turbo(-1.0), turbo(0.0));
    assert_eq!(turbo(2.0), turbo(1.0));
    assert_eq!(turbo(f32::NAN), turbo(0.0));
}

#[test]
fn ticks_are_nice_numbers_inside_the_range() {
    let sets = linear_tick_sets(3.2, 66.7);
    assert!(sets.len() >= 3);
    for set in &sets {
        for (v, l) in set {
            assert!((3.2..=66.7).contains(v), "{v}");
            assert!((l.parse::<f64>().unwrap() - v).abs() < 1e-9, "{l} {v}");
        }
    }
    let labels: Vec<&str> = sets[0].iter().map(|t| t.1.as_str()).collect();
    assert_eq!(
        labels,
        ["5", "10", "15", "20", "25", "30", "35", "40", "45", "50", "55", "60", "65"]
    );
    let fine = linear_tick_sets(0.21, 0.29);
    assert!(fine[1].iter().any(|t| t.1 == "0.25"), "{fine:?}");
    assert_eq!(fine[0][1].1, "0.215");
    let Ticks::Priority(depth) = depth_ticks(4.977, 682.9) else {
        panic!("a wide depth range gets ticks by importance");
    };
    let labels: Vec<&str> = depth.iter().map(|t| t.1.as_str()).collect();
    assert_eq!(
        labels,
        ["10", "100", "4.98", "683", "5", "50", "500", "20", "200"]
    );
    let Ticks::Priority(small) = depth_ticks(0.3, 4.0) else {
        panic!("0.3 to 4 m is wide");
    };
    assert!(small.iter().any(|t| t.1 == "0.5"), "{small:?}");
    assert!(matches!(depth_ticks(9.5, 10.5), Ticks::Alternatives(_)));
    assert_eq!(label(-0.0001, 2), "0.00");
    assert_eq!(significant(0.012345, 3), "0.0123");
}

#[test]
fn the_bar_strip_is_drawn_below_and_never_too_narrow() {
    let colour = |p: f64| turbo(p as f32);
    let bar = Bar {
        unit: "disparity px",
        colour: &colour,
        ticks: Ticks::Alternatives(
            linear_tick_sets(0.0, 10.0)
                .into_iter()
                .map(|s| s.into_iter().map(|(v, l)| (v / 10.0, l)).collect())
                .collect(),
        ),
    };
    let pixels = vec![Some([10, 200, 30]); 20 * 10];
    let img = picture_with_bar(20, 10, &pixels, &bar).into_rgb8();
    assert!(img.width() > 20 && img.height() > 10);
    assert_eq!(img.get_pixel(3, 3).0, [10, 200, 30]);
    assert_eq!(img.get_pixel(img.width() - 1, 3).0, BLACK);
    // Some black label pixels in the strip's text rows.
    let dark = (10..img.height())
        .flat_map(|y| (0..img.width()).map(move |x| (x, y)))
        .filter(|&(x, y)| img.get_pixel(x, y).0 == BLACK)
        .count();
    assert!(dark > 50, "{dark}");
}
