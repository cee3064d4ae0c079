//! Speed of dense disparity (SGM, BM) on real pairs of the shared data: Middlebury
//! 2014 Motorcycle (741×497, 80 disparities), KITTI 2015 frame 000000 (1242×375,
//! 128 disparities) and Middlebury 2001 Tsukuba (384×288, 16 disparities: the small
//! picture, where the costs that do not grow with W·H·D show), each with the range
//! the OpenCV peer uses.
//!
//! `cargo bench -p stereodist --bench dense`; set `RAYON_NUM_THREADS=2` to compare
//! with `peer_opencv.py dense --threads 2`; `sgm_one_thread` against `sgm` gives the
//! speed-up from one thread to the pool's. Skipped, with a notice, when
//! `../shared/data` is missing.

use std::path::PathBuf;
use std::sync::OnceLock;
use stereodist::dense::DenseMatcher;
use stereodist::tooling::{eval_options, load_case, Case};
use stereodist::DenseMethod;

fn main() {
    divan::main();
}

fn data_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    dir.join("MANIFEST.md").exists().then_some(dir)
}

const CASES: [&str; 3] = ["motorcycle", "kitti_000000", "tsukuba"];

fn case(name: &str) -> Option<&'static Case> {
    static CASES: OnceLock<Vec<(String, Case)>> = OnceLock::new();
    let all = CASES.get_or_init(|| {
        let Some(d) = data_dir() else {
            eprintln!("notice: ../shared/data not found, skipping the dense benchmarks");
            return Vec::new();
        };
        let specs = [
            (
                "motorcycle",
                d.join("middlebury/2014Q/Motorcycle").display().to_string(),
            ),
            (
                "kitti_000000",
                format!(
                    "KITTI:{}:000000_10",
                    d.join("kitti/2015/training").display()
                ),
            ),
            (
                "tsukuba",
                d.join("middlebury/2001/tsukuba").display().to_string(),
            ),
        ];
        specs
            .into_iter()
            .filter_map(|(n, s)| match load_case(&s) {
                Ok(c) => Some((n.to_string(), c)),
                Err(e) => {
                    eprintln!("notice: skipping {n}: {e}");
                    None
                }
            })
            .collect()
    });
    all.iter().find(|(n, _)| n == name).map(|(_, c)| c)
}

fn run(bencher: divan::Bencher, name: &str, method: DenseMethod) {
    let Some(c) = case(name) else {
        return;
    };
    let mut matcher = DenseMatcher::new(eval_options(c, method, None));
    // Warm-up: the matcher keeps its buffers, as the timed runs of `eval` do.
    matcher.compute(&c.left, &c.right).expect("dense disparity");
    bencher.bench_local(|| matcher.compute(&c.left, &c.right).expect("dense disparity"));
}

#[divan::bench(args = CASES, sample_count = 20)]
fn sgm(bencher: divan::Bencher, name: &str) {
    run(bencher, name, DenseMethod::Sgm);
}

/// SGM on a pool of one thread, for the speed-up of [`sgm`]'s threads.
#[divan::bench(args = CASES, sample_count = 20)]
fn sgm_one_thread(bencher: divan::Bencher, name: &str) {
    let Some(c) = case(name) else {
        return;
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("thread pool");
    let mut matcher = DenseMatcher::new(eval_options(c, DenseMethod::Sgm, None));
    pool.install(|| matcher.compute(&c.left, &c.right).expect("dense disparity"));
    bencher.bench_local(|| {
        pool.install(|| matcher.compute(&c.left, &c.right).expect("dense disparity"))
    });
}

/// SGM under a memory limit that makes it work in strips of about 60 rows: the cost
/// of the upward warm-up below each strip (camera-sized pictures work this way).
#[divan::bench(args = CASES, sample_count = 20)]
fn sgm_strips(bencher: divan::Bencher, name: &str) {
    let Some(c) = case(name) else {
        return;
    };
    let mut opts = eval_options(c, DenseMethod::Sgm, None);
    while opts
        .memory_plan(c.width, c.height)
        .expect("plan")
        .strip_rows
        > 64
    {
        opts.memory_limit = opts
            .memory_limit
            .min(opts.memory_plan(c.width, c.height).expect("plan").bytes)
            * 15
            / 16;
    }
    let mut matcher = DenseMatcher::new(opts);
    matcher.compute(&c.left, &c.right).expect("dense disparity");
    bencher.bench_local(|| matcher.compute(&c.left, &c.right).expect("dense disparity"));
}

#[divan::bench(args = CASES, sample_count = 20)]
fn bm(bencher: divan::Bencher, name: &str) {
    run(bencher, name, DenseMethod::Bm);
}
