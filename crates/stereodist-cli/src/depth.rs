//! `stereodist depth`: a dense disparity map of the whole picture, the depth it gives,
//! and the files other tools and people read (see the library's `write_depth_outputs`).
//!
//! The pair is read as `measure` reads it (two files or one stereo photograph, through
//! the library's `prepare`). When the calibration says the cameras are rotated or the
//! lenses distort, matching happens in the rectified pictures, but the maps are carried
//! back to the original left picture (`unrectify_disparity`): a depth map is only of
//! use in the pixels of the picture the user has.

use crate::measure::{
    align_options_for, correct_rows_of, given_range, prepare_for_known, solve_references,
    CameraArgs, KnownArgs, PairArgs,
};
use crate::progress::{show_bytes, Bar};
use anyhow::{Context, Result};
use clap::Args;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;
use stereodist::dense::Paths;
use stereodist::output::{
    decode_rgb, write_depth_outputs_with_lens, PointColors, RgbPicture, WrittenFiles,
    DEPTH_PNG_MAX_M,
};
use stereodist::{
    DenseCost, DenseMethod, DenseOptions, DisparityMap, MeasureOptions, PreparedPair, Rig,
};

/// The dense matcher's flags that `depth` and `eval` share, parsed by the library's
/// own `FromStr`s.
#[derive(Args, Debug)]
pub struct DenseArgs {
    /// Matching cost: census (default) or bt (Birchfield–Tomasi).
    #[arg(long, default_value = "census", value_parser = parse_cost)]
    pub cost: DenseCost,
    /// SGM paths: 8, or 4 (faster, streakier). SGM only.
    #[arg(long, default_value = "8", value_parser = parse_paths)]
    pub paths: Paths,
    /// Spacing, px, of the 9×7 neighbours SGM's census compares: auto (1 for pictures
    /// sharp at the pixel level or under a megapixel, more where the detail is several
    /// px wide, as in upscaled or soft camera pictures), or 1 to 4.
    #[arg(long, default_value = "auto", value_name = "auto|PX", value_parser = parse_census_step)]
    pub census_step: usize,
}

/// `auto` is 0, the library's "from the picture".
fn parse_census_step(s: &str) -> Result<usize, String> {
    let max = stereodist::dense::MAX_CENSUS_STEP;
    match s {
        "auto" => Ok(0),
        _ => match s.parse::<usize>() {
            Ok(n) if (1..=max).contains(&n) => Ok(n),
            _ => Err(format!("expected auto or 1 to {max} (px), found {s}")),
        },
    }
}

fn parse_cost(s: &str) -> Result<DenseCost, String> {
    s.parse().map_err(|e: stereodist::Error| e.to_string())
}

pub fn parse_method(s: &str) -> Result<DenseMethod, String> {
    s.parse().map_err(|e: stereodist::Error| e.to_string())
}

fn parse_paths(s: &str) -> Result<Paths, String> {
    match s {
        "4" => Ok(Paths::Four),
        "8" => Ok(Paths::Eight),
        _ => Err(format!("expected 4 or 8, found {s}")),
    }
}

#[derive(Args, Debug)]
pub struct DepthArgs {
    #[command(flatten)]
    pub pair: PairArgs,
    /// Correct the right picture's vertical offset, roll and scale before matching (see
    /// `measure --align`); what was found is in the summary.
    #[arg(long, conflicts_with = "keep_rows")]
    pub align: bool,
    /// Match the pictures as given. By default, rows 0.2 px or more apart are corrected
    /// first, as `measure` does (see `measure --keep-rows`); the summary says so.
    #[arg(long)]
    pub keep_rows: bool,
    #[command(flatten)]
    pub camera: CameraArgs,
    /// Dense method: sgm (semi-global matching: accurate, sharp edges) or bm (block
    /// matching: several times faster, blurrier, more holes).
    #[arg(long, default_value = "sgm", value_parser = parse_method)]
    pub method: DenseMethod,
    /// Largest disparity searched, px, inclusive; less than the picture width (f·B /
    /// the nearest depth). Time and memory grow with the range. With neither
    /// --min-disp nor --max-disp, the range is estimated from corners matched over the
    /// whole pair, and the summary says which it was.
    #[arg(long, value_name = "PX", allow_negative_numbers = true)]
    pub max_disp: Option<i32>,
    /// Smallest disparity searched, px (negative for converging cameras); 0 when only
    /// --max-disp is given.
    #[arg(long, allow_negative_numbers = true, value_name = "PX")]
    pub min_disp: Option<i32>,
    #[command(flatten)]
    pub dense: DenseArgs,
    /// Fill holes from their farther neighbour along the row (filled pixels get
    /// confidence 0). Default: holes stay invalid.
    #[arg(long)]
    pub fill: bool,
    /// Folder for disparity.pfm, depth.pfm, depth.png, disparity.png, depth_color.png
    /// and confidence.png (created if missing). The maps are in the left picture's
    /// pixels, also when the pair is rectified before matching.
    #[arg(short = 'o', long = "out", value_name = "OUT_DIR")]
    pub out: PathBuf,
    /// Also write a coloured point cloud (binary PLY, metres) to FILE.
    #[arg(long, value_name = "FILE")]
    pub ply: Option<PathBuf>,
    /// The scale (and the frames' shift) from what is known of the scene, as `measure`
    /// takes them: the depth maps and the cloud are then in metres of the solved rig,
    /// and the summary gives the solved values with their σ.
    #[command(flatten)]
    pub known: KnownArgs,
    /// Most memory the matcher may use, with a unit (e.g. 2GiB, 800MB); a run that
    /// would need more is refused before matching. Default: half of this machine's.
    #[arg(long, value_name = "SIZE", value_parser = crate::progress::parse_memory)]
    pub memory_limit: Option<u64>,
}

impl DepthArgs {
    fn options(&self, (min_disp, max_disp): (i32, i32)) -> DenseOptions {
        DenseOptions {
            method: self.method,
            cost: self.dense.cost,
            paths: self.dense.paths,
            census_step: self.dense.census_step,
            fill: self.fill,
            memory_limit: self
                .memory_limit
                .unwrap_or_else(crate::progress::default_memory_limit),
            ..DenseOptions::with_range(min_disp, max_disp)
        }
    }
}

/// The dense matcher's settings for `batch` items, as `depth` builds them from flags.
pub fn dense_options(
    method: DenseMethod,
    cost: DenseCost,
    paths: Paths,
    fill: bool,
    min_disp: i32,
    max_disp: i32,
) -> DenseOptions {
    DenseOptions {
        method,
        cost,
        paths,
        fill,
        ..DenseOptions::with_range(min_disp, max_disp)
    }
}

/// The left picture in colour for a point cloud, when its file is at hand; `name`
/// for messages.
pub fn ply_colour(pair: &PreparedPair, name: &Path) -> Result<Option<RgbPicture>> {
    if pair.left_file_bytes().is_empty() {
        return Ok(None);
    }
    Ok(decode_rgb(pair.left_file_bytes(), name)?)
}

/// Writes `depth`'s files for `map` into `out`, and the point cloud at `ply` coloured
/// from `colour` (else the grey left picture).
pub fn write_maps(
    pair: &PreparedPair,
    map: &DisparityMap,
    rig: &Rig,
    out: &Path,
    ply: Option<&Path>,
    colour: Option<&RgbPicture>,
) -> Result<WrittenFiles> {
    let colors = match colour {
        Some(rgb) => PointColors::Rgb(rgb),
        None => PointColors::Grey(pair.left()),
    };
    // A rectified pair's map is in the original, distorting camera's pixels: its
    // cloud takes each pixel's undistorted ray.
    Ok(write_depth_outputs_with_lens(
        out,
        map,
        rig,
        pair.rectification(),
        ply.map(|p| (p, colors)),
    )?)
}

pub fn run(a: DepthArgs) -> Result<()> {
    let started = Instant::now();
    let progress = Bar::new();
    progress.spin("reading the pictures");
    let input = a.pair.input();
    let known = a.known.list();
    let (mut pair, baseline_known) = prepare_for_known(input, &a.camera.spec(), &known)?;
    let mut remarks: Vec<String> = stereodist::calib::plausible::rig_warnings(pair.rig())
        .into_iter()
        .map(|w| format!("warning: {w}"))
        .collect();
    if a.align {
        align(&mut pair, &a, &progress, &mut remarks)?;
    } else if !a.keep_rows {
        let opts = align_options_for(a.min_disp.unwrap_or(0), a.max_disp);
        remarks.extend(correct_rows_of(&mut pair, &opts));
    }
    let (w, h) = (pair.left().width(), pair.left().height());
    progress.spin("estimating the disparity range");
    let range = pair.resolve_disparity_range(
        given_range(a.min_disp, a.max_disp, w),
        (0, stereodist::tooling::default_max_disp(w)),
    );
    if let Some(e) = &range.1 {
        remarks.push(format!("warning: {e}; searching the default range instead"));
    }
    let range = range.0;
    remarks.push(range.summary());
    if !known.is_empty() {
        progress.spin("solving the known references");
    }
    let mut refs = MeasureOptions::default();
    (refs.matching.min_disp, refs.matching.max_disp) = (range.min_px, range.max_px);
    let (rig, solved) = solve_references(&pair, pair.rig().clone(), &known, &refs, baseline_known)?;
    if let Some(s) = &solved {
        remarks.push(format!("solved: {}", s.summary()));
    }
    let mut opts = a.options((range.min_px, range.max_px));
    // Chosen here rather than by the matcher, so that the summary can say which.
    let auto_step = opts.census_step == 0;
    if auto_step && opts.method == DenseMethod::Sgm && opts.cost == DenseCost::Census {
        opts.census_step = stereodist::dense::census_step(pair.matching_pictures().0);
    }
    opts.validate(w).with_context(|| {
        format!(
            "--min-disp {} --max-disp {} ({})",
            range.min_px,
            range.max_px,
            range.source.name()
        )
    })?;
    let plan = opts.memory_plan(w, h).with_context(|| {
        format!(
            "--memory-limit {} with --min-disp {} --max-disp {}",
            show_bytes(opts.memory_limit),
            range.min_px,
            range.max_px
        )
    })?;

    refuse_bad_targets(&a)?;
    let colour = match &a.ply {
        Some(_) => ply_colour(&pair, &a.pair.left)?,
        None => None,
    };

    progress.measured(&format!(
        "matching ({}, {w}x{h} px, {} disparities, {})",
        opts.method.name(),
        opts.num_disparities(),
        show_bytes(plan.bytes)
    ));
    let t = Instant::now();
    let depth = pair.depth_with_progress(&opts, &|f| progress.set(f))?;
    let map = &depth.map;
    let stats = match solved {
        Some(_) => stereodist::output::depth_stats(map, &rig),
        None => depth.stats.clone(),
    };
    let matching = t.elapsed();

    progress.spin("writing the files");
    let t = Instant::now();
    let written = write_maps(&pair, map, &rig, &a.out, a.ply.as_deref(), colour.as_ref())?;
    let writing = t.elapsed();
    progress.finish();

    let s = report(
        &pair,
        &opts,
        &rig,
        &stats,
        &remarks,
        &written,
        a.ply.as_deref(),
        [matching, writing],
        started,
        auto_step,
    );
    let mut out = std::io::stdout().lock();
    out.write_all(s.as_bytes())?;
    out.flush()?;
    Ok(())
}

/// `--align` in the searched range, its findings and warnings kept as remarks.
fn align(
    pair: &mut PreparedPair,
    a: &DepthArgs,
    progress: &Bar,
    remarks: &mut Vec<String>,
) -> Result<()> {
    progress.spin("aligning the pictures");
    let opts = align_options_for(a.min_disp.unwrap_or(0), a.max_disp);
    let found = pair.align(&opts).context("--align")?;
    remarks.push(format!("align: {}", found.summary()));
    remarks.extend(
        found
            .warnings()
            .iter()
            .map(|w| format!("warning: --align: {w}")),
    );
    Ok(())
}

/// Everything that can be refused is refused before the long computation.
fn refuse_bad_targets(a: &DepthArgs) -> Result<()> {
    prepare_folder(&a.out).with_context(|| format!("--out {}", a.out.display()))?;
    stereodist::output::check_depth_targets(&a.out, None)
        .with_context(|| format!("--out {}", a.out.display()))?;
    if let Some(ply) = &a.ply {
        check_file_target(ply).with_context(|| format!("--ply {}", ply.display()))?;
    }
    Ok(())
}

/// The printed report, built whole so it reaches stdout in one write after the files
/// exist; "in all" is timed up to that write.
#[allow(clippy::too_many_arguments)]
fn report(
    pair: &PreparedPair,
    opts: &DenseOptions,
    rig: &Rig,
    stats: &stereodist::output::DepthStats,
    remarks: &[String],
    written: &WrittenFiles,
    ply: Option<&Path>,
    [matching, writing]: [std::time::Duration; 2],
    started: Instant,
    auto_step: bool,
) -> String {
    let (w, h) = (pair.left().width(), pair.left().height());
    let mut s = String::new();
    let _ = writeln!(s, "size: {w}x{h} px");
    for r in remarks {
        let _ = writeln!(s, "{r}");
    }
    let _ = writeln!(
        s,
        "method: {}{}, disparities {}..={} px, holes {}",
        opts.method.name(),
        match opts.method {
            DenseMethod::Sgm => format!(
                " ({}{}, {} paths)",
                opts.cost.name(),
                match opts.cost {
                    DenseCost::Census => format!(
                        ", step {} px{}",
                        opts.census_step,
                        if auto_step { " from the picture" } else { "" }
                    ),
                    _ => String::new(),
                },
                if opts.paths == Paths::Four { 4 } else { 8 }
            ),
            DenseMethod::Bm => format!(" ({}, {} px blocks)", opts.cost.name(), opts.block),
        },
        opts.min_disp,
        opts.max_disp,
        if opts.fill { "filled" } else { "left invalid" }
    );
    let _ = writeln!(
        s,
        "camera: focal {:.1} px, baseline {:.4} m, doffs {:.2} px (from {})",
        rig.focal_px(),
        rig.baseline_m,
        rig.doffs(),
        rig.source
    );
    for note in pair.notes() {
        let _ = writeln!(s, "note: {note}");
    }
    if pair.rectification().is_some() {
        let _ = writeln!(
            s,
            "maps: in the original left picture's pixels; depth along the original left camera's axis; disparity is the rectified rig's equivalent f·B/Z"
        );
    }
    let _ = writeln!(
        s,
        "valid: {} of {} px ({:.1} %)",
        stats.valid,
        w * h,
        100.0 * stats.valid_share()
    );
    match stats.disparity_px {
        Some((lo, hi)) => {
            let _ = writeln!(s, "disparity: {lo:.2} to {hi:.2} px");
        }
        None => {
            let _ = writeln!(s, "disparity: none found");
        }
    }
    match stats.depth_m {
        Some((near, far)) => {
            let _ = writeln!(
                s,
                "depth: {near:.3} to {far:.3} m ({} px within the {DEPTH_PNG_MAX_M} m of depth.png)",
                stats.in_depth_png
            );
        }
        None => {
            let _ = writeln!(s, "depth: none");
        }
    }
    let _ = writeln!(
        s,
        "time: {:.2} s matching, {:.2} s writing, {:.2} s in all",
        matching.as_secs_f64(),
        writing.as_secs_f64(),
        started.elapsed().as_secs_f64()
    );
    if let (Some(p), Some(n)) = (ply, written.ply_points) {
        let _ = writeln!(s, "point cloud: {n} points in {}", p.display());
    }
    let _ = writeln!(s, "files:");
    for f in &written.files {
        let _ = writeln!(s, "  {}", f.display());
    }
    s
}

/// Creates the output folder and proves it writable with a file that is removed
/// again, so an unwritable folder is reported before minutes of matching, not after.
pub(crate) fn prepare_folder(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).context("cannot create the folder")?;
    if !dir.is_dir() {
        anyhow::bail!("not a folder");
    }
    probe(dir)
}

/// The point cloud's folder must exist and be writable, and the path must not be a
/// folder itself.
pub(crate) fn check_file_target(file: &Path) -> Result<()> {
    if file.is_dir() {
        anyhow::bail!("is a folder; expected a file name such as cloud.ply");
    }
    let dir = file
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.is_dir() {
        anyhow::bail!("the folder {} does not exist", dir.display());
    }
    probe(dir)
}

fn probe(dir: &Path) -> Result<()> {
    stereodist::io::probe_writable(dir).context("cannot write there")
}
