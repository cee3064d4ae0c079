//! `stereodist calibrate`: a folder of chessboard pictures to the calibration the other
//! commands read (`--calib`), and a report of how good it is.

use crate::depth::{check_file_target, prepare_folder};
use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use std::path::PathBuf;
use stereodist::calib::charuco::CharucoBoard;
use stereodist_calibrate::{
    calibrate, charuco_inner_board, detect_charuco_views, detect_views, find_pairs, parse_board,
    parse_charuco, parse_square, read_pairs_csv, to_opencv_mono_yaml, to_opencv_yaml,
    write_coverage_png, Board, Calibration, Detected, LensModel, Options, PictureSet, MODEL_NAMES,
};

#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// Folder of pictures: pairs named left*.EXT / right*.EXT with the same rest of the
    /// name (left01.jpg, right01.jpg), or with --mono any pictures of one camera.
    pub dir: PathBuf,
    /// Inner corners of the chessboard, COLSxROWS (a 10x7-square board has 9x6); or a
    /// ChArUco board as charuco:COLSxROWS in squares, as OpenCV's CharucoBoard((COLS,
    /// ROWS), ...), with --marker and --dict. A ChArUco board may be partly outside the
    /// picture: each picture needs 6 of its corners.
    #[arg(long, value_name = "COLSxROWS")]
    pub board: String,
    /// Side of one square, with its unit: 25mm, 2.5cm, 1in. It sets the scale of T
    /// (written in metres). Unknown? Give 1mm and read T as squares × 1000.
    #[arg(long, value_name = "LENGTH")]
    pub square: String,
    /// ChArUco: side of one marker (inside its square), with its unit: 22mm.
    #[arg(long, value_name = "LENGTH")]
    pub marker: Option<String>,
    /// ChArUco: the markers' dictionary, as OpenCV's DICT_5X5_100: 4x4_50, 5x5_100,
    /// 6x6_250, 7x7_1000 … (4x4 to 7x7, 50, 100, 250 or 1000 markers).
    #[arg(long, value_name = "NAME")]
    pub dict: Option<String>,
    /// Where to write the calibration: .yml/.yaml (OpenCV FileStorage: K1 D1 K2 D2 R T,
    /// R1 R2 P1 P2 Q) or .toml (the stereodist rig file). Both load with --calib.
    #[arg(short = 'o', long = "out", value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// CSV of pairs, `left,right` a line, paths relative to DIR (for other names).
    #[arg(long, value_name = "FILE", conflicts_with = "mono")]
    pub pairs: Option<PathBuf>,
    /// One camera: every picture of DIR; -o writes OpenCV's camera_matrix /
    /// distortion_coefficients YAML.
    #[arg(long)]
    pub mono: bool,
    /// Also fit the sixth-order radial coefficient k3 (wide or strongly distorting
    /// lenses; otherwise it is 0, as OpenCV's CALIB_FIX_K3).
    #[arg(long)]
    pub k3: bool,
    /// Lens model: pinhole (OpenCV's calibrateCamera model, k1 k2 p1 p2 [k3]) or
    /// fisheye (cv::fisheye's Kannala-Brandt model, k1 k2 k3 k4; wide lenses).
    #[arg(long, default_value = "pinhole", value_name = "MODEL")]
    pub model: String,
    /// Keep every view, even those whose error stands out.
    #[arg(long)]
    pub keep_outliers: bool,
    /// Folder for the report: summary.txt and a coverage picture per camera.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
}

pub fn run(a: CalibrateArgs) -> Result<()> {
    let square_m = parse_square(&a.square)?;
    let (charuco, cols, rows) = board_choice(&a, square_m)?;
    let model = LensModel::from_name(&a.model, a.k3).with_context(|| {
        format!(
            "--model '{}': expected one of {}",
            a.model,
            MODEL_NAMES.join(", ")
        )
    })?;
    if a.k3 && model == LensModel::Fisheye {
        bail!("--k3: the pinhole model's coefficient; --model fisheye always fits k1 k2 k3 k4");
    }
    let out = out_target(&a)?;
    if let Some(r) = &a.report {
        prepare_folder(r).with_context(|| format!("--report {}", r.display()))?;
    }
    let set = match &a.pairs {
        Some(csv) => read_pairs_csv(csv, &a.dir)?,
        None => find_pairs(&a.dir, a.mono)?,
    };
    let n_pictures = match &set {
        PictureSet::Pairs(p) => 2 * p.len(),
        PictureSet::Mono(p) => p.len(),
    };
    let start = std::time::Instant::now();
    let detected = match &charuco {
        Some(b) => detect_charuco_views(&set, b)?,
        None => detect_views(&set, cols, rows)?,
    };
    let found = n_pictures - detected.skipped.len();
    if found == 0 {
        return Err(no_board(
            &detected,
            charuco.as_ref(),
            cols,
            rows,
            n_pictures,
        ));
    }
    for (name, why) in &detected.skipped {
        eprintln!("skipped: {name}: {why}");
    }
    let board = match &charuco {
        Some(b) => charuco_inner_board(b),
        None => Board {
            cols,
            rows,
            square_m,
        },
    };
    let options = Options {
        model,
        drop_outliers: !a.keep_outliers,
    };
    let cal = calibrate(
        &detected.views,
        &board,
        detected.width,
        detected.height,
        &options,
    )?;
    let elapsed = start.elapsed();
    let board_text = board_text(charuco.as_ref(), cols, rows);
    let mut summary = format!(
        "pictures: {n_pictures} ({found} with the board), {}x{} px; {board_text}, square {:.3} mm\n",
        detected.width,
        detected.height,
        square_m * 1e3
    );
    summary += &cal.summary();
    summary += &format!("time: {:.2} s\n", elapsed.as_secs_f64());
    let files = write_outputs(&a, &cal, out.as_ref(), &summary)?;
    print!("{summary}");
    if !files.is_empty() {
        println!("files:");
        for f in &files {
            println!("  {}", f.display());
        }
    }
    Ok(())
}

/// The board line of the summary, so a reader can check it against the printed board.
fn board_text(charuco: Option<&CharucoBoard>, cols: usize, rows: usize) -> String {
    match charuco {
        Some(b) => format!(
            "ChArUco board {}x{} squares ({}x{} inner corners), {}, marker {:.3} mm",
            b.cols,
            b.rows,
            cols,
            rows,
            b.dictionary.name(),
            b.marker_m * 1e3
        ),
        None => format!("board {cols}x{rows} inner corners"),
    }
}

/// Writes the `-o` file and the `--report` folder; the report's summary lists every
/// file, its own included, so the folder describes itself.
fn write_outputs(
    a: &CalibrateArgs,
    cal: &Calibration,
    out: Option<&Out>,
    summary: &str,
) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    match out {
        Some(Out::Yaml(p)) => {
            let text = if a.mono {
                to_opencv_mono_yaml(cal)
            } else {
                to_opencv_yaml(
                    &cal.to_stereo(&format!("stereodist calibrate {}", a.dir.display()))?,
                    cal.rms_px,
                )
            };
            stereodist::io::write_atomic(p, text.as_bytes())?;
            files.push(p.clone());
        }
        Some(Out::Toml(p)) => {
            let stereo = cal.to_stereo(&format!("stereodist calibrate {}", a.dir.display()))?;
            stereodist::io::write_atomic(p, stereo.to_toml().as_bytes())?;
            files.push(p.clone());
        }
        None => {}
    }
    if let Some(dir) = &a.report {
        for (c, corners) in cal.corners_used.iter().enumerate() {
            let p = dir.join(format!("coverage_{}.png", cal.camera_name(c)));
            write_coverage_png(&p, corners, cal.width, cal.height)?;
            files.push(p);
        }
        let p = dir.join("summary.txt");
        files.push(p.clone());
        let mut text = summary.to_string();
        text += "files:\n";
        for f in &files {
            text += &format!("  {}\n", f.display());
        }
        stereodist::io::write_atomic(&p, text.as_bytes())?;
    }
    Ok(files)
}

/// The board `--board` names: a ChArUco board's inner corners come from its squares,
/// and `--marker`/`--dict` are refused for a chessboard rather than ignored.
fn board_choice(a: &CalibrateArgs, square_m: f64) -> Result<(Option<CharucoBoard>, usize, usize)> {
    let charuco = match a.board.trim().strip_prefix("charuco:") {
        Some(squares) => Some(parse_charuco(
            squares,
            square_m,
            a.marker.as_deref(),
            a.dict.as_deref(),
        )?),
        None => {
            if a.marker.is_some() || a.dict.is_some() {
                bail!(
                    "--marker/--dict: only for a ChArUco board (--board charuco:COLSxROWS), found --board '{}'",
                    a.board
                );
            }
            None
        }
    };
    let (cols, rows) = match &charuco {
        Some(b) => (b.cols - 1, b.rows - 1),
        None => parse_board(&a.board)?,
    };
    Ok((charuco, cols, rows))
}

/// The error when no picture shows the board: the first picture's reason, since a
/// wrong `--board`/`--dict` fails every picture the same way.
fn no_board(
    detected: &Detected,
    charuco: Option<&CharucoBoard>,
    cols: usize,
    rows: usize,
    n_pictures: usize,
) -> anyhow::Error {
    let why = detected
        .skipped
        .first()
        .map(|s| format!("{}: {}", s.0, s.1))
        .unwrap_or_default();
    match charuco {
        Some(b) => anyhow!(
            "no {}x{} ChArUco board ({}) found in any of the {n_pictures} pictures (check --board, --dict, --marker): {why}",
            b.cols,
            b.rows,
            b.dictionary.name()
        ),
        None => anyhow!("no {cols}x{rows} chessboard found in any of the {n_pictures} pictures (check --board): {why}"),
    }
}

/// Where `-o` writes: its extension picks the format, checked before any picture is
/// read so a bad name fails at once rather than after the fit.
enum Out {
    Yaml(PathBuf),
    Toml(PathBuf),
}

/// `-o`'s target, refused before the pictures are read (see [`Out`]).
fn out_target(a: &CalibrateArgs) -> Result<Option<Out>> {
    Ok(match &a.out {
        None => None,
        Some(p) => {
            let ext = p
                .extension()
                .and_then(|e| e.to_str())
                .unwrap_or("")
                .to_ascii_lowercase();
            check_file_target(p).with_context(|| format!("-o {}", p.display()))?;
            match ext.as_str() {
                "yml" | "yaml" => Some(Out::Yaml(p.clone())),
                "toml" if a.mono => bail!(
                    "-o {}: the rig file holds two cameras; write one camera as .yml",
                    p.display()
                ),
                "toml" => Some(Out::Toml(p.clone())),
                _ => bail!(
                    "-o {}: expected a .yml, .yaml or .toml file name",
                    p.display()
                ),
            }
        }
    })
}
