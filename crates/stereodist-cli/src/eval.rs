//! `stereodist eval`: dense disparity scored against ground truth, printed exactly as
//! `bench/peer_opencv.py dense` prints OpenCV's, so the two read side by side.

use crate::depth::DenseArgs;
use crate::measure::align_options_for;
use crate::progress::{show_bytes, Bar};
use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use serde::Serialize;
use std::fmt::Write as _;
use stereodist::rectify::correct_rows;
use stereodist::tooling::{eval_options, evaluate_with_progress, load_case, Case};
use stereodist::DenseMethod;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    Sgm,
    Bm,
    Both,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// A scene folder of ../shared/data (Middlebury 2014, 2005-2006, 2003 or 2001
    /// layout), or KITTI:ROOT:FRAME, e.g. KITTI:../shared/data/kitti/2015/training:000000_10.
    #[arg(required = true, value_name = "CASE")]
    pub cases: Vec<String>,
    /// Which method(s) to run.
    #[arg(long, default_value = "both")]
    pub method: MethodArg,
    /// Timed runs per method (the median is printed), after one untimed warm-up.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..))]
    pub runs: u32,
    /// Print one JSON array instead of `name: value` lines.
    #[arg(long)]
    pub json: bool,
    /// Disparities searched, 0 ..= N−1 (default: the case's own range, as the peer).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(2..))]
    pub ndisp: Option<u32>,
    /// Worker threads (default: one per core).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    pub threads: Option<u32>,
    #[command(flatten)]
    pub dense: DenseArgs,
    /// SGM penalty of a ±1 px step (default: the library's).
    #[arg(long)]
    pub p1: Option<u16>,
    /// SGM penalty of a larger jump (default: the library's).
    #[arg(long)]
    pub p2: Option<u16>,
    /// BM window side, px, odd (default: the library's).
    #[arg(long)]
    pub block: Option<usize>,
    /// Write each method's disparity map to DIR/METHOD.pfm (invalid = inf), as the
    /// peer's --save.
    #[arg(long, value_name = "DIR")]
    pub save: Option<std::path::PathBuf>,
    /// Most memory the matcher may use, with a unit (e.g. 2GiB, 800MB); a case that
    /// would need more is refused before matching. Default: half of this machine's.
    #[arg(long, value_name = "SIZE", value_parser = crate::progress::parse_memory)]
    pub memory_limit: Option<u64>,
    /// Score the pictures as given. By default, rows 0.2 px or more apart are corrected
    /// first, as `measure` and `depth` do (before the timed runs; the `case:` line says
    /// by how much). OpenCV's peer gets the pictures as given either way.
    #[arg(long)]
    pub keep_rows: bool,
}

#[derive(Serialize)]
struct CaseReport {
    case: String,
    width: usize,
    height: usize,
    ndisp: usize,
    threads: usize,
    mask: &'static str,
    /// The rows' offset corrected before matching, px (`None`: matched as given).
    rows_corrected_px: Option<f64>,
    metrics: serde_json::Map<String, serde_json::Value>,
}

pub fn run(a: EvalArgs) -> Result<()> {
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = a.threads {
        pool = pool.num_threads(n as usize);
    }
    let pool = pool.build().context("cannot start the worker threads")?;
    pool.install(|| run_in_pool(&a))
}

fn run_in_pool(a: &EvalArgs) -> Result<()> {
    let methods: &[DenseMethod] = match a.method {
        MethodArg::Sgm => &[DenseMethod::Sgm],
        MethodArg::Bm => &[DenseMethod::Bm],
        MethodArg::Both => &[DenseMethod::Bm, DenseMethod::Sgm],
    };
    let mut reports = Vec::new();
    for spec in &a.cases {
        let mut case = load_case(spec).with_context(|| format!("case {spec}"))?;
        let mut rows = None;
        if !a.keep_rows {
            let nd = a.ndisp.map_or(case.ndisp, |n| n as usize);
            let opts = align_options_for(0, Some(nd as i32 - 1));
            // An estimate that fails leaves the pair as it is.
            if let Ok((found, Some((_, right)))) = correct_rows(&case.left, &case.right, &opts) {
                case.right = right;
                rows = Some(found.dy_px);
            }
        }
        let report = eval_case(&case, rows, methods, a).with_context(|| format!("case {spec}"))?;
        if a.json {
            reports.push(report);
        } else {
            print!("{}", text(&report));
        }
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&reports)?);
    }
    Ok(())
}

/// `rows`: the rows' offset corrected in `case` before it came here, px.
fn eval_case(
    case: &Case,
    rows: Option<f64>,
    methods: &[DenseMethod],
    a: &EvalArgs,
) -> Result<CaseReport> {
    let usable = case
        .truth
        .iter()
        .enumerate()
        .filter(|&(i, v)| v.is_finite() && case.mask.as_ref().is_none_or(|m| m[i]))
        .count();
    if usable == 0 {
        anyhow::bail!(
            "ground truth: expected at least one pixel with a finite disparity{}, found none of {}",
            if case.mask.is_some() {
                " inside the mask"
            } else {
                ""
            },
            case.truth.len()
        );
    }
    let ndisp = a.ndisp.map(|n| n as usize);
    let mut metrics = serde_json::Map::new();
    let mut nd = case.ndisp;
    for &m in methods {
        let mut opts = eval_options(case, m, ndisp);
        nd = opts.num_disparities();
        opts.cost = a.dense.cost;
        opts.paths = a.dense.paths;
        opts.census_step = a.dense.census_step;
        if let Some(p) = a.p1 {
            opts.p1 = p;
        }
        if let Some(p) = a.p2 {
            opts.p2 = p;
        }
        if let Some(b) = a.block {
            opts.block = b;
        }
        opts.memory_limit = a
            .memory_limit
            .unwrap_or_else(crate::progress::default_memory_limit);
        opts.memory_plan(case.width, case.height)
            .with_context(|| format!("--memory-limit {}", show_bytes(opts.memory_limit)))?;
        let bar = Bar::new();
        bar.measured(&format!("{} {}", case.name, m.name()));
        let r = evaluate_with_progress(case, &opts, a.runs as usize, &|f| bar.set(f))?;
        bar.finish();
        if let Some(dir) = &a.save {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            r.map.write_pfm(&dir.join(format!("{}.pfm", m.name())))?;
        }
        for (k, v) in r.metrics() {
            metrics.insert(k, serde_json::json!(v));
        }
    }
    Ok(CaseReport {
        case: case.name.clone(),
        width: case.width,
        height: case.height,
        ndisp: nd,
        threads: rayon::current_num_threads(),
        mask: if case.mask.is_some() {
            "non-occluded"
        } else {
            "all known"
        },
        rows_corrected_px: rows,
        metrics,
    })
}

/// The peer's layout: a `case:` line, then `METHOD.METRIC: value`, times with one
/// decimal and everything else with two (`nan` as Python prints it).
fn text(r: &CaseReport) -> String {
    let mut s = String::new();
    let rows = r
        .rows_corrected_px
        .map_or(String::new(), |dy| format!("  rows corrected: {dy:+.2} px"));
    let _ = writeln!(
        s,
        "case: {}  size: {}x{}  ndisp: {}  threads: {}  mask: {}{rows}",
        r.case, r.width, r.height, r.ndisp, r.threads, r.mask
    );
    for (k, v) in &r.metrics {
        let v = v.as_f64().unwrap_or(f64::NAN);
        let decimals = if k.ends_with(".time_ms_median") { 1 } else { 2 };
        let value = if v.is_nan() {
            "nan".to_string()
        } else {
            format!("{v:.decimals$}")
        };
        let _ = writeln!(s, "{k}: {value}");
    }
    s
}
