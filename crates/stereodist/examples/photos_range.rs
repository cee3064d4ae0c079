//! scratch timing
use stereodist::prepare::{estimate_disparity_range, RangeOptions};
use stereodist::tooling::load_case;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let maxp: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(150_000);
    let feats: usize = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(1000);
    let case = load_case(&args[1]).unwrap();
    let opts = RangeOptions {
        max_pixels: maxp,
        features: feats,
        ..RangeOptions::default()
    };
    let mut best = f64::MAX;
    let mut r = None;
    let iters: usize = std::env::var("ITERS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(7);
    for _ in 0..iters {
        let t = std::time::Instant::now();
        r = Some(estimate_disparity_range(&case.left, &case.right, &opts));
        best = best.min(t.elapsed().as_secs_f64() * 1e3);
    }
    let r = r.unwrap().unwrap();
    println!(
        "{} {}x{}: {:.1} ms  {}..={} q {:?} {} of {}  case 0..{}",
        case.name,
        case.width,
        case.height,
        best,
        r.min_px,
        r.max_px,
        r.quantiles_px,
        r.matches,
        r.features,
        case.ndisp - 1
    );
}
