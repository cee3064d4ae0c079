//! `stereodist demo`: the paper's experiment on a rendered scene, no input needed.

mod figures;

use anyhow::{bail, Context, Result};
use clap::Args;
use serde::Serialize;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;
use stereodist::io::write_atomic;
use stereodist::measure::PAPER_WINDOW;
use stereodist::tooling::{
    demo_focal_px, demo_options, measure_markers_in, render_right, render_view, worst_error,
    BoardKind, DemoScene, MarkerReading, RenderOptions, Scene, TargetScene, WorstError,
    DEMO_BASELINES_M, DEMO_DISTANCES_M, DEMO_HEIGHT, DEMO_HFOV_DEG, DEMO_WIDTH, PAPER_READINGS,
};
use stereodist::{paper_scene, GrayImage, Length, Measurement, Method, Status};

/// The baseline the project's target is set at: the paper's narrowest.
const TARGET_BASELINE_M: f64 = 0.2;
/// The target: the default method within this many percent at every marker.
const TARGET_PCT: f64 = 1.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DemoFormat {
    Table,
    Json,
}

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Folder for the rendered pictures (left/right PNG per baseline), a README.txt
    /// and markers.csv, so that `stereodist measure` can be tried on them.
    #[arg(long, value_name = "DIR", default_value = "stereodist-demo")]
    pub out: PathBuf,
    /// Only this baseline, with a unit (e.g. 0.2m); may repeat. Default: the paper's
    /// six, 0.2 m to 0.7 m.
    #[arg(long, value_name = "LENGTH", allow_hyphen_values = true)]
    pub baseline: Vec<Length>,
    /// Output: table (for people) or json.
    #[arg(long, default_value = "table")]
    pub format: DemoFormat,
}

pub fn run(a: DemoArgs) -> Result<()> {
    let baselines = baselines(&a.baseline)?;
    let markers = paper_scene().markers;
    std::fs::create_dir_all(&a.out).with_context(|| format!("--out {}", a.out.display()))?;
    let table = a.format == DemoFormat::Table;
    if table {
        print(&table_header())?;
    }
    let started = Instant::now();
    let targets = render_targets(&a.out)?;
    let mut readings: Vec<MarkerReading> = Vec::new();
    let mut target_readings: Vec<TargetReading> = Vec::new();
    let mut files = Vec::new();
    // The left picture is the same at every baseline: rendered once, as
    // `render_demo`'s own left picture.
    let demo_scene = paper_scene().scene;
    let mut demo_left: Option<GrayImage> = None;
    for &b in &baselines {
        let t = Instant::now();
        eprint!("B = {b} m: rendering the {DEMO_WIDTH}x{DEMO_HEIGHT} pair… ");
        let pair = DemoPair::render(&demo_scene, b, demo_left.take())?;
        eprint!(
            "{:.1} s; measuring {} markers twice… ",
            t.elapsed().as_secs_f64(),
            markers.len()
        );
        let t = Instant::now();
        let these = measure_markers_in(&pair.left, &pair.right, &pair.rig, &markers, false)?;
        eprint!("{:.2} s; saving… ", t.elapsed().as_secs_f64());
        let t = Instant::now();
        let (left, right) = (
            a.out.join(format!("{}_left.png", stem(b))),
            a.out.join(format!("{}_right.png", stem(b))),
        );
        pair.left.save_png(&left)?;
        pair.right.save_png(&right)?;
        eprintln!("{:.1} s", t.elapsed().as_secs_f64());
        eprint!("B = {b} m: the paper's targets, rendering ");
        let mut theirs = Vec::new();
        for tg in &targets {
            theirs.extend(tg.measure(b, &a.out)?);
        }
        eprintln!();
        if table {
            print(&table_block(b, &these))?;
            print(&targets_block(b, &theirs))?;
        }
        readings.extend(these);
        target_readings.extend(theirs);
        files.push((b, left, right));
        demo_left = Some(pair.left);
    }
    let markers_csv = write_tables(&a.out, &readings, &targets, &files)?;
    let figures_path = write_figures(&a.out, &readings, &target_readings, &baselines)?;
    eprintln!(
        "{} baseline(s) in {:.1} s",
        baselines.len(),
        started.elapsed().as_secs_f64()
    );

    let example = example_command(&files, &markers_csv);
    let summary = Summary::of(&readings);
    let target_summary = TargetSummary::of(&target_readings, &baselines);
    match a.format {
        DemoFormat::Table => {
            let mut s = summary.text();
            s.push_str(&target_summary.text());
            let _ = writeln!(
                s,
                "\npictures, README.txt, markers.csv, targets.csv and figures.png written to {}; measure them yourself:",
                a.out.display()
            );
            let _ = writeln!(s, "  {example}");
            print(&s)?;
        }
        DemoFormat::Json => {
            let doc = json_doc(
                &readings,
                &target_readings,
                &summary,
                &target_summary,
                &figures_path,
                &a.out,
                &example,
            );
            writeln!(
                std::io::stdout().lock(),
                "{}",
                serde_json::to_string_pretty(&doc)?
            )?;
            eprintln!("measure them yourself: {example}");
        }
    }
    Ok(())
}

/// Writes `markers.csv`, `targets.csv` and `README.txt` into `out`; returns the first.
fn write_tables(
    out: &Path,
    readings: &[MarkerReading],
    targets: &[Target],
    files: &[(f64, PathBuf, PathBuf)],
) -> Result<PathBuf> {
    let markers_csv = out.join("markers.csv");
    write_atomic(&markers_csv, markers_csv_text(readings).as_bytes())?;
    let targets_csv = out.join("targets.csv");
    write_atomic(&targets_csv, targets_csv_text(targets).as_bytes())?;
    let readme = out.join("README.txt");
    write_atomic(&readme, readme_text(files, readings).as_bytes())?;
    Ok(markers_csv)
}

/// Draws the paper's figures from the readings and writes them to `out/figures.png`.
fn write_figures(
    out: &Path,
    readings: &[MarkerReading],
    target_readings: &[TargetReading],
    baselines: &[f64],
) -> Result<PathBuf> {
    let figures_path = out.join("figures.png");
    let png = figures::figures_png(
        "Calculated distance against the baseline (the paper's Figs. 12-17), rendered boards",
        &panels(readings, target_readings, baselines),
        baselines,
    )?;
    write_atomic(&figures_path, &png)?;
    Ok(figures_path)
}

/// Renders the left pictures of the paper's targets (cross and plain boards) and saves
/// them in `out`.
fn render_targets(out: &Path) -> Result<Vec<Target>> {
    let t = Instant::now();
    eprint!("the paper's targets (cross and plain boards): rendering the left pictures… ");
    let targets = [BoardKind::Cross, BoardKind::Plain]
        .into_iter()
        .map(Target::new)
        .collect::<Result<Vec<_>>>()?;
    for tg in &targets {
        let path = out.join(format!("{}_left.png", tg.kind.name()));
        tg.left.save_png(&path)?;
    }
    eprintln!("{:.1} s", t.elapsed().as_secs_f64());
    Ok(targets)
}

/// The `--format json` document: the cameras, every reading, the summaries, the
/// paper's readings and where the files are.
fn json_doc(
    readings: &[MarkerReading],
    target_readings: &[TargetReading],
    summary: &Summary,
    target_summary: &TargetSummary,
    figures_path: &Path,
    out: &Path,
    example: &str,
) -> serde_json::Value {
    let rows: Vec<JsonRow> = readings.iter().map(JsonRow::of).collect();
    let target_rows: Vec<TargetJsonRow> = target_readings.iter().map(TargetJsonRow::of).collect();
    let t = TargetScene::default();
    serde_json::json!({
        "camera": {
            "width": DEMO_WIDTH,
            "height": DEMO_HEIGHT,
            "focal_px": demo_focal_px(),
            "hfov_deg": DEMO_HFOV_DEG,
        },
        "readings": rows,
        "summary": summary,
        "targets_camera": {
            "width": t.width,
            "height": t.height,
            "focal_px": t.focal_px(),
            "hfov_deg": t.hfov_deg,
            "board_m": t.board_m,
        },
        "targets": target_rows,
        "targets_summary": target_summary,
        "paper_2008": PAPER_READINGS,
        "figures": figures_path.display().to_string(),
        "out": out.display().to_string(),
        "example": example,
    })
}

/// One baseline's pictures of the textured boards, and the rig they are measured with.
struct DemoPair {
    left: GrayImage,
    right: GrayImage,
    rig: stereodist::Rig,
}

impl DemoPair {
    /// Renders the pair at baseline `b` m; `left`, when given, is the left picture
    /// already rendered (the same at every baseline).
    fn render(scene: &Scene, b: f64, left: Option<GrayImage>) -> Result<DemoPair> {
        let opts = demo_options(b);
        let left = match left {
            Some(l) => l,
            None => render_view(scene, &opts, 0.0)
                .with_context(|| format!("rendering the demo at B = {b} m"))?,
        };
        Ok(DemoPair {
            right: render_right(scene, &opts)
                .with_context(|| format!("rendering the demo at B = {b} m"))?,
            rig: opts.rig()?,
            left,
        })
    }
}

/// One kind of the paper's boards: its scene (the issue's: 1600×1200 px, 50°, 0.6 m
/// boards on poles before a far backdrop) and its left picture, the same at every
/// baseline, so each baseline costs one picture.
struct Target {
    kind: BoardKind,
    scene: TargetScene,
    demo: DemoScene,
    left: GrayImage,
}

impl Target {
    fn new(kind: BoardKind) -> Result<Self> {
        let scene = TargetScene {
            kind,
            ..TargetScene::default()
        };
        let demo = scene.build();
        let left = render_view(
            &demo.scene,
            &target_options(&scene, DEMO_BASELINES_M[0]),
            0.0,
        )
        .with_context(|| format!("rendering the {} boards", kind.name()))?;
        Ok(Target {
            kind,
            scene,
            demo,
            left,
        })
    }

    /// Renders the right picture at baseline `b`, saves it beside the left one and
    /// reads every board with both methods and with a box.
    fn measure(&self, b: f64, out: &Path) -> Result<Vec<TargetReading>> {
        let opts = target_options(&self.scene, b);
        let t = Instant::now();
        let right = render_right(&self.demo.scene, &opts)
            .with_context(|| format!("rendering the {} boards at B = {b} m", self.kind.name()))?;
        right.save_png(&out.join(format!("{}_{}_right.png", self.kind.name(), stem(b))))?;
        let rig = opts.rig()?;
        eprint!("{} {:.1} s, ", self.kind.name(), t.elapsed().as_secs_f64());
        let t = Instant::now();
        let readings = measure_markers_in(&self.left, &right, &rig, &self.demo.markers, true)?;
        eprint!("measuring {:.1} s; ", t.elapsed().as_secs_f64());
        Ok(readings
            .into_iter()
            .map(|reading| TargetReading {
                board: self.kind,
                reading,
            })
            .collect())
    }
}

/// The target scene's camera at baseline `b` with 2×2 rays a pixel instead of 3×3:
/// the backdrop's and the ground's noise make these pictures the dearest to render,
/// and the demo must stay quick.
fn target_options(scene: &TargetScene, b: f64) -> RenderOptions {
    RenderOptions {
        supersample: 2,
        ..scene.options(b)
    }
}

/// One of the paper's boards at one baseline.
struct TargetReading {
    board: BoardKind,
    reading: MarkerReading,
}

/// Writes to stdout and flushes, so that each block shows as soon as it is ready.
fn print(s: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(s.as_bytes())?;
    out.flush()?;
    Ok(())
}

/// The baselines asked for, in metres, checked and without repeats.
fn baselines(given: &[Length]) -> Result<Vec<f64>> {
    if given.is_empty() {
        return Ok(DEMO_BASELINES_M.to_vec());
    }
    let mut out: Vec<f64> = Vec::new();
    for l in given {
        let b = l.m();
        if !(b.is_finite() && b > 0.0) {
            bail!("--baseline: must be > 0, found {b} m");
        }
        if !out.iter().any(|&o| (o - b).abs() < 1e-9) {
            out.push(b);
        }
    }
    Ok(out)
}

/// `B0.20m` for 0.2 m; more digits only when two would lose some.
fn stem(b: f64) -> String {
    let two = format!("{b:.2}");
    if (two.parse::<f64>().unwrap_or(f64::NAN) - b).abs() < 1e-9 {
        format!("B{two}m")
    } else {
        format!("B{b}m")
    }
}

fn same(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-6
}

fn table_header() -> String {
    let f = demo_focal_px();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "The paper's experiment, rendered: marker boards at 10-60 m, {DEMO_WIDTH}x{DEMO_HEIGHT} px, hfov {DEMO_HFOV_DEG}°, f = {f:.1} px."
    );
    let _ = writeln!(
        s,
        "paper = MAD on a {PAPER_WINDOW}x{PAPER_WINDOW} patch, integer disparity, eq. (5), ± its one-pixel error (8); default = subpixel, checked, ± one standard deviation."
    );
    s
}

/// One baseline's block: a row per marker.
fn table_block(b: f64, readings: &[MarkerReading]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "\nB = {b} m");
    let _ = writeln!(
        s,
        "{:>8}  {:>18} {:>8}  {:>20} {:>8}  status",
        "true_m", "paper_m", "err_%", "default_m", "err_%"
    );
    for r in readings {
        let status =
            if r.paper.status == r.default.status || r.paper.status == stereodist::Status::Ok {
                r.default.status.name().to_string()
            } else {
                format!(
                    "{} (paper: {})",
                    r.default.status.name(),
                    r.paper.status.name()
                )
            };
        let _ = writeln!(
            s,
            "{:>8.1}  {:>18} {:>8}  {:>20} {:>8}  {}",
            r.true_distance_m,
            reading(&r.paper, 2),
            pct(r.error_pct(Method::Paper)),
            reading(&r.default, 3),
            pct(r.error_pct(Method::Auto)),
            status
        );
    }
    s
}

fn reading(m: &Measurement, digits: usize) -> String {
    match (m.distance_m, m.uncertainty_m) {
        (Some(d), Some(u)) => format!("{d:.digits$} ± {u:.digits$}"),
        (Some(d), None) => format!("{d:.digits$}"),
        _ => "-".to_string(),
    }
}

fn pct(e: Option<f64>) -> String {
    e.map_or_else(|| "-".to_string(), |e| format!("{e:+.2}"))
}

/// Worst errors of both methods, over everything and at the target baseline.
#[derive(Serialize)]
struct Summary {
    paper: MethodSummary,
    default: MethodSummary,
    /// The default method within 1 % at every marker at B = 0.2 m; `None` when 0.2 m
    /// was not run.
    target_met: Option<bool>,
}

#[derive(Serialize)]
struct MethodSummary {
    method: String,
    all: WorstError,
    at_0_2_m: Option<WorstError>,
}

impl Summary {
    fn of(readings: &[MarkerReading]) -> Self {
        let one = |method: Method| {
            let name = match method {
                Method::Paper => format!("MAD {PAPER_WINDOW}x{PAPER_WINDOW}, integer"),
                Method::Window | Method::Auto => readings
                    .first()
                    .map_or_else(String::new, |r| r.of(method).method.to_string()),
            };
            let at = worst_error(readings, method, Some(TARGET_BASELINE_M));
            MethodSummary {
                method: name,
                all: worst_error(readings, method, None),
                at_0_2_m: (at.count > 0).then_some(at),
            }
        };
        let (paper, default) = (one(Method::Paper), one(Method::Auto));
        let target_met = default.at_0_2_m.as_ref().map(|w| w.within(TARGET_PCT));
        Summary {
            paper,
            default,
            target_met,
        }
    }

    fn text(&self) -> String {
        let mut s = String::from("\n");
        for (name, m) in [("paper", &self.paper), ("default", &self.default)] {
            let _ = write!(
                s,
                "{name:<8} ({}): worst |error| {}",
                m.method,
                worst(&m.all, true)
            );
            match &m.at_0_2_m {
                Some(w) => {
                    let _ = write!(s, "; at B = {TARGET_BASELINE_M} m: {}", worst(w, false));
                }
                None => {
                    let _ = write!(s, "; B = {TARGET_BASELINE_M} m not run");
                }
            }
            s.push('\n');
        }
        match self.target_met {
            Some(true) => {
                let _ = writeln!(s, "target met: the default method is within {TARGET_PCT} % at every marker at B = {TARGET_BASELINE_M} m");
            }
            Some(false) => {
                let _ = writeln!(s, "target NOT met: the default method is not within {TARGET_PCT} % at every marker at B = {TARGET_BASELINE_M} m");
            }
            None => {}
        }
        s
    }
}

fn worst(w: &WorstError, with_baseline: bool) -> String {
    let mut s = match (w.max_abs_error_pct, &w.worst_label) {
        (Some(e), Some(l)) if with_baseline => format!(
            "{e:.2} % ({l}, B = {} m)",
            w.worst_baseline_m.unwrap_or(f64::NAN)
        ),
        (Some(e), Some(l)) => format!("{e:.2} % ({l})"),
        _ => "-".to_string(),
    };
    let _ = write!(s, " over {} markers", w.count);
    if w.missing > 0 {
        let _ = write!(s, ", {} without a distance", w.missing);
    }
    s
}

#[derive(Serialize)]
struct JsonRow<'a> {
    #[serde(flatten)]
    reading: &'a MarkerReading,
    paper_error_pct: Option<f64>,
    default_error_pct: Option<f64>,
}

impl<'a> JsonRow<'a> {
    fn of(r: &'a MarkerReading) -> Self {
        JsonRow {
            reading: r,
            paper_error_pct: r.error_pct(Method::Paper),
            default_error_pct: r.error_pct(Method::Auto),
        }
    }
}

/// `x,y,label,true_distance_m` of every marker (the same for every baseline).
fn markers_csv_text(readings: &[MarkerReading]) -> String {
    let mut s = String::from("x,y,label\n");
    let first_b = readings.first().map(|r| r.baseline_m);
    for r in readings
        .iter()
        .filter(|r| first_b.is_some_and(|b| same(b, r.baseline_m)))
    {
        let _ = writeln!(s, "{},{},{}", r.default.x, r.default.y, r.label);
    }
    s
}

fn measure_command(left: &Path, right: &Path, b: f64, tail: &str) -> String {
    format!(
        "stereodist measure {} {} --baseline {b}m --hfov {DEMO_HFOV_DEG}deg {tail}",
        quote(left),
        quote(right)
    )
}

fn example_command(files: &[(f64, PathBuf, PathBuf)], markers_csv: &Path) -> String {
    let (b, l, r) = files
        .iter()
        .find(|f| same(f.0, TARGET_BASELINE_M))
        .or(files.first())
        .expect("at least one baseline");
    measure_command(l, r, *b, &format!("--points {}", quote(markers_csv)))
}

/// A path as a shell word: quoted only when it needs to be.
fn quote(p: &Path) -> String {
    let s = p.display().to_string();
    if s.chars()
        .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,".contains(c))
    {
        s
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

fn readme_text(files: &[(f64, PathBuf, PathBuf)], readings: &[MarkerReading]) -> String {
    let name = |p: &Path| PathBuf::from(p.file_name().unwrap_or_default());
    let o = demo_options(TARGET_BASELINE_M);
    let t = TargetScene::default();
    let (cx, cy) = (
        (DEMO_WIDTH as f64 - 1.0) / 2.0,
        (DEMO_HEIGHT as f64 - 1.0) / 2.0,
    );
    let (mut pairs, mut commands, mut boards) = (String::new(), String::new(), String::new());
    for (b, l, r) in files {
        let (l, r) = (name(l), name(r));
        let _ = writeln!(
            pairs,
            "  {} / {}   baseline {b} m",
            l.display(),
            r.display()
        );
        let _ = writeln!(
            commands,
            "  {}",
            measure_command(&l, &r, *b, "--points markers.csv")
        );
    }
    let first_b = readings.first().map(|r| r.baseline_m);
    for r in readings
        .iter()
        .filter(|r| first_b.is_some_and(|b| same(b, r.baseline_m)))
    {
        let _ = writeln!(
            boards,
            "  {:>5}, {:>4}   {} m",
            r.default.x, r.default.y, r.true_distance_m
        );
    }
    format!(
        "\
stereodist demo: the paper's experiment (Mrovlje & Vrančić 2008), rendered

Rendered stereo pairs of a scene with white-framed marker boards at 10, 20, ... 60 m
(depth along the optical axis), ground, hills and sky. The cameras are parallel and
horizontally aligned; the right one's grey levels are {gain}·g {bias:+}, and both have
sensor noise of σ = {noise} grey levels, as real cameras would.

Camera (both):
  pictures        {DEMO_WIDTH} x {DEMO_HEIGHT} px, grey
  focal length    {f:.4} px
  field of view   {DEMO_HFOV_DEG} deg horizontal (--hfov {DEMO_HFOV_DEG}deg gives the focal length above exactly)
  principal point the picture centre ({cx:.1}, {cy:.1})

Files (left / right picture; baseline = distance between the cameras):
{pairs}  markers.csv   the boards' centres in the left pictures (x,y,label; label = true distance)

Markers (left-picture pixel of the board's centre, true distance):
{boards}
Measure them yourself, from this folder:
{commands}or one point: ... --at 330,602 (add --method paper for the paper's method,
--format json or csv for programs).

The paper's own targets: white boards {board} m square, plain (plain_left.png,
plain_B*_right.png) or with a dark cross 16 % of the side wide and a dark frame
(cross_left.png, cross_B*_right.png), at the same distances on thin poles before a
textured backdrop at {backdrop} m; {tw} x {th} px, the same {DEMO_HFOV_DEG} deg, so
f = {tf:.4} px (2x2 rays a pixel, the rest as above). Their centres are in targets.csv; e.g.
  stereodist measure cross_left.png cross_B0.20m_right.png --baseline 0.2m --hfov {DEMO_HFOV_DEG}deg --points targets.csv
and a box round a board with --box X0,Y0,X1,Y1.

figures.png: the paper's Figs. 12-17 for these renders, the calculated distance against
the baseline for each board distance, both methods with their ± and the true distance.
",
        f = demo_focal_px(),
        board = t.board_m,
        backdrop = t.backdrop_m,
        tw = t.width,
        th = t.height,
        tf = t.focal_px(),
        gain = o.right_gain,
        bias = o.right_bias,
        noise = o.noise_sigma,
    )
}

/// One baseline's block of the paper's targets: a row per board, the click at its
/// centre by both methods and our box round it; the paper's readings where it has them.
fn targets_block(b: f64, rows: &[TargetReading]) -> String {
    let mut s = String::new();
    let t = TargetScene::default();
    let _ = writeln!(
        s,
        "  the paper's targets ({}x{} px, {} m boards): a click on the centre; box = ours on a box round the board",
        t.width, t.height, t.board_m
    );
    let _ = writeln!(
        s,
        "  {:>6} {:>7}  {:>16} {:>8}  {:>18} {:>8}  {:>18} {:>8}  status",
        "board", "true_m", "paper_m", "err_%", "default_m", "err_%", "box_m", "err_%"
    );
    for r in rows {
        let m = &r.reading;
        let b = m.default_box.as_ref();
        let _ = writeln!(
            s,
            "  {:>6} {:>7.1}  {:>16} {:>8}  {:>18} {:>8}  {:>18} {:>8}  {}",
            r.board.name(),
            m.true_distance_m,
            reading(&m.paper, 2),
            pct(m.error_pct(Method::Paper)),
            reading(&m.default, 3),
            pct(m.error_pct(Method::Auto)),
            b.map_or_else(|| "-".to_string(), |b| reading(b, 3)),
            pct(m.box_error_pct()),
            statuses(m)
        );
    }
    let theirs: Vec<String> = PAPER_READINGS
        .iter()
        .filter(|p| same(p.baseline_m, b))
        .map(|p| format!("{} m: {}-{} m", p.true_distance_m, p.low_m, p.high_m))
        .collect();
    if !theirs.is_empty() {
        let _ = writeln!(
            s,
            "  the paper's own readings of its real boards at B = {b} m: {}",
            theirs.join(", ")
        );
    }
    s
}

/// `ok`, or each method's status where they differ from `ok`.
fn statuses(m: &MarkerReading) -> String {
    let mut parts = Vec::new();
    for (name, st) in [
        ("paper", Some(m.paper.status)),
        ("default", Some(m.default.status)),
        ("box", m.default_box.as_ref().map(|b| b.status)),
    ] {
        if let Some(st) = st.filter(|&st| st != Status::Ok) {
            parts.push(format!("{name}: {}", st.name()));
        }
    }
    if parts.is_empty() {
        "ok".to_string()
    } else {
        parts.join(", ")
    }
}

/// The worst of one reading of one kind of board, over the baselines run.
#[derive(Serialize)]
struct TargetWorst {
    board: &'static str,
    /// `"paper"` (a click, the paper's method), `"default"` (a click) or `"box"`.
    reading: &'static str,
    #[serde(flatten)]
    worst: WorstError,
}

/// Issue 9's targets on the paper's boards, as far as the demo's renders test them.
#[derive(Serialize)]
struct TargetSummary {
    worst: Vec<TargetWorst>,
    /// Every cross board's click within 1 % (and `ok`).
    cross_click_within_1_pct: bool,
    /// Every plain board's `ok` click within 2 %, and at least 4 of 6 `ok` at each
    /// baseline.
    plain_click_within_2_pct_4_of_6: bool,
    /// Every box (both kinds) within 1 % (and `ok`).
    boxes_within_1_pct: bool,
}

fn worst_of(rows: &[&TargetReading], of: impl Fn(&MarkerReading) -> Option<f64>) -> WorstError {
    let mut w = WorstError {
        count: 0,
        max_abs_error_pct: None,
        worst_baseline_m: None,
        worst_label: None,
        missing: 0,
    };
    for r in rows {
        w.count += 1;
        match of(&r.reading) {
            None => w.missing += 1,
            Some(e) if w.max_abs_error_pct.is_none_or(|m| e.abs() > m) => {
                w.max_abs_error_pct = Some(e.abs());
                w.worst_baseline_m = Some(r.reading.baseline_m);
                w.worst_label = Some(r.reading.label.clone());
            }
            Some(_) => {}
        }
    }
    w
}

impl TargetSummary {
    fn of(rows: &[TargetReading], baselines: &[f64]) -> Self {
        let mut worst = Vec::new();
        for kind in [BoardKind::Cross, BoardKind::Plain] {
            let these: Vec<&TargetReading> = rows.iter().filter(|r| r.board == kind).collect();
            worst.push(TargetWorst {
                board: kind.name(),
                reading: "paper",
                worst: worst_of(&these, |m| m.error_pct(Method::Paper)),
            });
            worst.push(TargetWorst {
                board: kind.name(),
                reading: "default",
                worst: worst_of(&these, |m| m.error_pct(Method::Auto)),
            });
            worst.push(TargetWorst {
                board: kind.name(),
                reading: "box",
                worst: worst_of(&these, MarkerReading::box_error_pct),
            });
        }
        let find = |board: &str, reading: &str| {
            worst
                .iter()
                .find(|w| w.board == board && w.reading == reading)
                .map(|w| &w.worst)
        };
        let cross_click_within_1_pct = find("cross", "default").is_some_and(|w| w.within(1.0));
        let boxes_within_1_pct = find("cross", "box").is_some_and(|w| w.within(1.0))
            && find("plain", "box").is_some_and(|w| w.within(1.0));
        let plain_ok =
            find("plain", "default").is_some_and(|w| w.max_abs_error_pct.is_none_or(|e| e <= 2.0));
        let plain_enough = baselines.iter().all(|&b| {
            rows.iter()
                .filter(|r| {
                    r.board == BoardKind::Plain
                        && same(r.reading.baseline_m, b)
                        && r.reading.default.status == Status::Ok
                })
                .count()
                >= 4
        });
        TargetSummary {
            worst,
            cross_click_within_1_pct,
            plain_click_within_2_pct_4_of_6: plain_ok && plain_enough,
            boxes_within_1_pct,
        }
    }

    fn text(&self) -> String {
        let mut s = String::from("\nthe paper's targets:\n");
        for w in &self.worst {
            let what = match w.reading {
                "paper" => "click, paper's method",
                "default" => "click, default",
                _ => "box, default",
            };
            let _ = writeln!(
                s,
                "  {:<6} {what:<22} worst |error| {}",
                w.board,
                worst(&w.worst, true)
            );
        }
        let met = |b: bool| if b { "met" } else { "NOT met" };
        let _ = writeln!(
            s,
            "issue 9's targets on them: cross boards' clicks within 1 %: {}; plain boards' ok clicks within 2 % with at least 4 of 6 ok: {}; boxes within 1 %: {}",
            met(self.cross_click_within_1_pct),
            met(self.plain_click_within_2_pct_4_of_6),
            met(self.boxes_within_1_pct)
        );
        s
    }
}

#[derive(Serialize)]
struct TargetJsonRow<'a> {
    board: &'static str,
    #[serde(flatten)]
    reading: &'a MarkerReading,
    paper_error_pct: Option<f64>,
    default_error_pct: Option<f64>,
    box_error_pct: Option<f64>,
}

impl<'a> TargetJsonRow<'a> {
    fn of(r: &'a TargetReading) -> Self {
        TargetJsonRow {
            board: r.board.name(),
            reading: &r.reading,
            paper_error_pct: r.reading.error_pct(Method::Paper),
            default_error_pct: r.reading.error_pct(Method::Auto),
            box_error_pct: r.reading.box_error_pct(),
        }
    }
}

/// `x,y,label` of the target boards' centres, the same for both kinds (label: the
/// true distance).
fn targets_csv_text(targets: &[Target]) -> String {
    let mut s = String::from("x,y,label\n");
    for m in targets.iter().take(1).flat_map(|tg| &tg.demo.markers) {
        let _ = writeln!(s, "{},{},{} m", m.left_px.0, m.left_px.1, m.distance_m);
    }
    s
}

/// The figures' panels: one per board distance, the textured, cross and plain boards
/// by both methods.
fn panels(
    readings: &[MarkerReading],
    targets: &[TargetReading],
    baselines: &[f64],
) -> Vec<figures::Panel> {
    use plotters::style::RGBColor;
    let kinds: [(&str, RGBColor, Option<BoardKind>); 3] = [
        ("textured board", RGBColor(31, 119, 180), None),
        ("cross board", RGBColor(214, 39, 40), Some(BoardKind::Cross)),
        ("plain board", RGBColor(44, 160, 44), Some(BoardKind::Plain)),
    ];
    let value = |m: &Measurement| {
        (m.status == Status::Ok)
            .then_some(m.distance_m.zip(m.uncertainty_m))
            .flatten()
    };
    DEMO_DISTANCES_M
        .iter()
        .enumerate()
        .map(|(i, &z)| {
            let mut series = Vec::new();
            for (k, &(name, colour, kind)) in kinds.iter().enumerate() {
                for ours in [false, true] {
                    let pick = |r: &MarkerReading| {
                        if ours {
                            value(&r.default)
                        } else {
                            value(&r.paper)
                        }
                    };
                    let points: Vec<figures::Reading> = baselines
                        .iter()
                        .filter_map(|&b| {
                            let r = match kind {
                                None => readings
                                    .iter()
                                    .find(|r| same(r.baseline_m, b) && same(r.true_distance_m, z)),
                                Some(kind) => targets
                                    .iter()
                                    .find(|t| {
                                        t.board == kind
                                            && same(t.reading.baseline_m, b)
                                            && same(t.reading.true_distance_m, z)
                                    })
                                    .map(|t| &t.reading),
                            }?;
                            Some(figures::Reading {
                                baseline_m: b,
                                value: pick(r),
                            })
                        })
                        .collect();
                    series.push(figures::Series {
                        name: format!(
                            "{name}, {}",
                            if ours {
                                "ours (default)"
                            } else {
                                "paper's method"
                            }
                        ),
                        colour,
                        ours,
                        offset_m: (k as f64 * 2.0 + ours as u8 as f64 - 2.5) * 0.008,
                        readings: points,
                    });
                }
            }
            figures::Panel {
                figure: 12 + i as u32,
                true_m: z,
                series,
                paper_2008: PAPER_READINGS
                    .iter()
                    .filter(|p| same(p.true_distance_m, z))
                    .map(|p| (p.baseline_m, p.low_m, p.high_m))
                    .collect(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stems_and_quotes() {
        assert_eq!(stem(0.2), "B0.20m");
        assert_eq!(stem(0.7), "B0.70m");
        assert_eq!(stem(0.125), "B0.125m");
        assert_eq!(quote(Path::new("a/b.png")), "a/b.png");
        assert_eq!(quote(Path::new("my dir/b.png")), "'my dir/b.png'");
    }
}
