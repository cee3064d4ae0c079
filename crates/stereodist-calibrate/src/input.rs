//! From a folder of pictures to corners: pairing the left and right pictures, finding
//! the board in each, checking sizes, and numbering the right picture's corners as the
//! left one's.

use crate::{Board, Error, Result, ViewCorners};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use stereodist::calib::charuco::{find_charuco, CharucoBoard, Dictionary};
use stereodist::{GrayImage, Input, Length, Message};

/// The pictures to calibrate from.
#[derive(Debug, Clone, PartialEq)]
pub enum PictureSet {
    /// Left and right pictures of each view.
    Pairs(Vec<(PathBuf, PathBuf)>),
    /// One camera's pictures.
    Mono(Vec<PathBuf>),
}

const EXTENSIONS: [&str; 3] = ["png", "jpg", "jpeg"];

fn is_picture(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

fn list(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|e| {
        Error::invalid(
            dir.display().to_string(),
            format!("cannot read the folder: {e}"),
        )
    })?;
    let mut files: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && is_picture(p))
        .collect();
    files.sort();
    Ok(files)
}

/// The pairs of `dir` named as OpenCV's samples: `left*.EXT` with `right*.EXT` of the
/// same rest of the name (`left01.jpg` / `right01.jpg`), sorted by name; with `mono`,
/// every picture of `dir`. A left picture without its right one is an error naming it.
pub fn find_pairs(dir: &Path, mono: bool) -> Result<PictureSet> {
    let files = list(dir)?;
    if mono {
        if files.is_empty() {
            return Err(Error::invalid(
                dir.display().to_string(),
                "no pictures (.png, .jpg) in the folder",
            ));
        }
        return Ok(PictureSet::Mono(files));
    }
    let mut pairs = Vec::new();
    for f in &files {
        let name = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let Some(rest) = name.strip_prefix("left") else {
            continue;
        };
        let right = f.with_file_name(format!("right{rest}"));
        if !right.is_file() {
            return Err(Error::invalid(
                f.display().to_string(),
                format!("no right picture right{rest} beside it"),
            ));
        }
        pairs.push((f.clone(), right));
    }
    if pairs.is_empty() {
        return Err(Error::input(
            Input::Pairs,
            Message::new()
                .text(format!(
                    "{}: no pairs named left*.png|jpg / right*.png|jpg (give ",
                    dir.display()
                ))
                .how(Input::Pairs)
                .text(" for other names, ")
                .name(Input::Mono)
                .text(" for one camera)"),
        ));
    }
    Ok(PictureSet::Pairs(pairs))
}

/// Pairs listed in a CSV file, `left,right` a line (a `left,right` header and `#`
/// comments allowed), paths relative to `base`.
pub fn read_pairs_csv(path: &Path, base: &Path) -> Result<PictureSet> {
    let bytes = stereodist::io::read_input(
        path,
        stereodist::io::MAX_POINTS_FILE_BYTES,
        "CSV of picture pairs",
    )?;
    let text = String::from_utf8(bytes).map_err(|_| {
        Error::invalid(
            path.display().to_string(),
            "not UTF-8 text; expected left,right lines",
        )
    })?;
    let mut pairs = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != 2 || fields.iter().any(|f| f.is_empty()) {
            return Err(Error::invalid(
                format!("{} line {}", path.display(), n + 1),
                format!("expected 'left,right', found '{line}'"),
            ));
        }
        if pairs.is_empty()
            && fields[0].eq_ignore_ascii_case("left")
            && fields[1].eq_ignore_ascii_case("right")
        {
            continue;
        }
        pairs.push((base.join(fields[0]), base.join(fields[1])));
    }
    if pairs.is_empty() {
        return Err(Error::invalid(
            path.display().to_string(),
            "no pairs listed",
        ));
    }
    Ok(PictureSet::Pairs(pairs))
}

/// `9x6`: inner corners, both at least 2.
pub fn parse_board(text: &str) -> Result<(usize, usize)> {
    let bad = || {
        Error::input(
            Input::Board,
            Message::new().name(Input::Board).text(format!(
                " '{text}': expected the inner corners as COLSxROWS, e.g. 9x6"
            )),
        )
    };
    let (a, b) = text.trim().split_once(['x', 'X']).ok_or_else(bad)?;
    let (a, b): (usize, usize) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if a < 2 || b < 2 || a > 100 || b > 100 {
        return Err(Error::input(
            Input::Board,
            Message::new()
                .name(Input::Board)
                .text(format!(" '{text}': each side needs 2 to 100 inner corners")),
        ));
    }
    Ok((a, b))
}

/// The square size with its unit (`25mm`, `0.025m`, `1in`), over 0.
pub fn parse_square(text: &str) -> Result<f64> {
    parse_length(Input::Square, "square", text)
}

fn parse_length(input: Input, what: &str, text: &str) -> Result<f64> {
    let l: Length = text.parse().map_err(|e: stereodist::Error| {
        Error::input(
            input.clone(),
            Message::new().name(input.clone()).text(format!(": {e}")),
        )
    })?;
    let m = l.m();
    if m.is_nan() || m <= 0.0 {
        return Err(Error::input(
            input.clone(),
            Message::new().name(input).text(format!(
                ": the {what} must be larger than 0, found '{text}'"
            )),
        ));
    }
    Ok(m)
}

/// A ChArUco board from the command line: `squares` as OpenCV's `CharucoBoard` size
/// (`7x5` squares, the part after `charuco:`), the square side in metres, the marker
/// side with its unit (`22mm`) and the dictionary (`5x5_100`).
pub fn parse_charuco(
    squares: &str,
    square_m: f64,
    marker: Option<&str>,
    dict: Option<&str>,
) -> Result<CharucoBoard> {
    let bad = || {
        Error::input(
            Input::Board,
            Message::new().name(Input::Board).text(format!(
                " 'charuco:{squares}': expected the squares as charuco:COLSxROWS, e.g. charuco:7x5"
            )),
        )
    };
    let (a, b) = squares.trim().split_once(['x', 'X']).ok_or_else(bad)?;
    let (cols, rows): (usize, usize) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    let names = || {
        Dictionary::all()
            .map(|d| d.name())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let marker = marker.ok_or_else(|| {
        Error::input(
            Input::Marker,
            Message::new()
                .name(Input::Marker)
                .text(": a ChArUco board needs the marker's side with its unit, e.g. ")
                .name(Input::Marker)
                .text(" 22mm"),
        )
    })?;
    let marker_m = parse_length(Input::Marker, "marker", marker)?;
    let dict = dict.ok_or_else(|| {
        Error::input(
            Input::Dictionary,
            Message::new().name(Input::Dictionary).text(format!(
                ": a ChArUco board needs its dictionary, one of {}",
                names()
            )),
        )
    })?;
    let dictionary: Dictionary = dict.parse()?;
    Ok(CharucoBoard::new(
        cols, rows, square_m, marker_m, dictionary,
    )?)
}

/// The chessboard of a ChArUco board's inner corners, as the calibration fits it.
pub fn charuco_inner_board(b: &CharucoBoard) -> Board {
    Board {
        cols: b.cols - 1,
        rows: b.rows - 1,
        square_m: b.square_m,
    }
}

/// ChArUco corner `id`'s index in [`Board::points`] of [`charuco_inner_board`]: the
/// same grid, transposed when the board is taller than wide (the points' rows run
/// along the long side; a transposed plane is the same plane turned over).
pub fn charuco_index(b: &CharucoBoard, id: usize) -> usize {
    let (per, tall) = (b.cols - 1, b.rows > b.cols);
    let (x, y) = (id % per, id / per);
    if tall {
        x * (b.rows - 1) + y
    } else {
        y * per + x
    }
}

/// Fewest ChArUco corners a picture must show to be used, on at least two rows and
/// two columns of the board (corners on one line give no homography).
pub const MIN_CHARUCO_VIEW_CORNERS: usize = 6;

/// The corners found in every picture, the picture size, and the pictures where the
/// board was not found with the detector's reason. Every picture must have the first
/// one's size: a picture that does not is an error naming it.
pub struct Detected {
    /// One per view, in the set's order.
    pub views: Vec<ViewCorners>,
    /// Pictures without the board: name and why.
    pub skipped: Vec<(String, String)>,
    /// Picture width, px.
    pub width: usize,
    /// Picture height, px.
    pub height: usize,
}

/// Corners, their board indices when a part of the board was seen, or why none.
type Corners = std::result::Result<(Vec<[f64; 2]>, Option<Vec<usize>>), String>;

/// A picture's size and its corners.
type Found = (usize, usize, Corners);

/// Grid position `(row, column)` → the position it is renumbered from.
type Renumber = Box<dyn Fn(usize, usize) -> (usize, usize)>;

/// Finds the `cols`×`rows` board in every picture of `set` (in parallel), and numbers
/// each right picture's corners as its left one's ([`match_numbering`]).
pub fn detect_views(set: &PictureSet, cols: usize, rows: usize) -> Result<Detected> {
    detect_with(
        set,
        |g| {
            stereodist::find_chessboard(g, cols, rows)
                .map(|c| (c, None))
                .map_err(|e| e.to_string())
        },
        Some((cols.max(rows), cols.min(rows))),
    )
}

/// Finds the ChArUco `board` in every picture of `set` (in parallel): the corners each
/// picture shows, numbered by [`charuco_index`] on [`charuco_inner_board`]. A picture
/// with fewer than [`MIN_CHARUCO_VIEW_CORNERS`] corners, or all on one line of the
/// board, is skipped.
pub fn detect_charuco_views(set: &PictureSet, board: &CharucoBoard) -> Result<Detected> {
    let per = board.cols - 1;
    detect_with(
        set,
        |g| {
            let found = find_charuco(g, board).map_err(|e| e.to_string())?;
            let n = found.ids.len();
            let mut xs: Vec<usize> = found.ids.iter().map(|i| i % per).collect();
            let mut ys: Vec<usize> = found.ids.iter().map(|i| i / per).collect();
            xs.sort_unstable();
            xs.dedup();
            ys.sort_unstable();
            ys.dedup();
            if n < MIN_CHARUCO_VIEW_CORNERS || xs.len() < 2 || ys.len() < 2 {
                return Err(format!(
                    "{n} ChArUco corners on {} rows and {} columns of the board ({} markers), at least {MIN_CHARUCO_VIEW_CORNERS} on two rows and columns needed",
                    ys.len(),
                    xs.len(),
                    found.markers.len()
                ));
            }
            let ids = found.ids.iter().map(|&i| charuco_index(board, i)).collect();
            Ok((found.corners, Some(ids)))
        },
        None,
    )
}

/// Runs `detect` on every picture; `renumber` (long, short) for a chessboard, whose
/// right picture's numbering is matched to the left one's.
fn detect_with(
    set: &PictureSet,
    detect: impl Fn(&GrayImage) -> Corners + Sync,
    renumber: Option<(usize, usize)>,
) -> Result<Detected> {
    let groups: Vec<Vec<PathBuf>> = match set {
        PictureSet::Pairs(p) => p.iter().map(|(l, r)| vec![l.clone(), r.clone()]).collect(),
        PictureSet::Mono(p) => p.iter().map(|f| vec![f.clone()]).collect(),
    };
    let files: Vec<&PathBuf> = groups.iter().flatten().collect();
    let found: Vec<Result<Found>> = files
        .par_iter()
        .map(|f| {
            let g = stereodist::load_gray(f)?;
            let c = detect(&g);
            Ok((g.width(), g.height(), c))
        })
        .collect();
    let mut size = None;
    let mut out = Vec::new();
    let mut skipped = Vec::new();
    let mut it = found.into_iter();
    for g in &groups {
        let mut names = Vec::new();
        let mut corners = Vec::new();
        let mut ids = Vec::new();
        for f in g {
            let (w, h, c) = it.next().expect("one result per file")?;
            match size {
                None => size = Some((w, h, f.clone())),
                Some((w0, h0, ref first)) if (w0, h0) != (w, h) => {
                    return Err(Error::invalid(
                        f.display().to_string(),
                        format!("the picture is {w}x{h}, but {} is {w0}x{h0}: every picture must come from the same camera setting", first.display()),
                    ))
                }
                _ => {}
            }
            let name = f
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| f.display().to_string());
            match c {
                Ok((c, i)) => {
                    corners.push(Some(c));
                    ids.push(i);
                }
                Err(e) => {
                    skipped.push((f.display().to_string(), e));
                    corners.push(None);
                    ids.push(None);
                }
            }
            names.push(name);
        }
        if let (Some((long, short)), [Some(l), Some(r)]) = (renumber, corners.as_mut_slice()) {
            *r = match_numbering(l, r, long, short);
        }
        out.push(ViewCorners {
            names,
            corners,
            ids,
        });
    }
    let (width, height, _) = size.ok_or_else(|| Error::invalid("pictures", "none given"))?;
    Ok(Detected {
        views: out,
        skipped,
        width,
        height,
    })
}

/// `right`'s corners renumbered by the symmetry of the board's grid (a half turn, a
/// mirror, and for square boards a quarter turn) that makes their layout most like
/// `left`'s: both cameras see the board from nearly the same direction, so the same
/// physical corner has the same place in both layouts. The detector numbers each
/// picture from its own top-left corner, which can differ between the two pictures
/// when the board is turned by about 45°.
pub fn match_numbering(
    left: &[[f64; 2]],
    right: &[[f64; 2]],
    long: usize,
    short: usize,
) -> Vec<[f64; 2]> {
    let n = long * short;
    if left.len() != n || right.len() != n {
        return right.to_vec();
    }
    let centred = |p: &[[f64; 2]]| {
        let m = p.iter().fold([0.0, 0.0], |a, q| [a[0] + q[0], a[1] + q[1]]);
        let m = [m[0] / n as f64, m[1] / n as f64];
        p.iter()
            .map(|q| [q[0] - m[0], q[1] - m[1]])
            .collect::<Vec<_>>()
    };
    let (cl, cr) = (centred(left), centred(right));
    let mut maps: Vec<Renumber> = vec![
        Box::new(|r, c| (r, c)),
        Box::new(move |r, c| (short - 1 - r, long - 1 - c)),
        Box::new(move |r, c| (r, long - 1 - c)),
        Box::new(move |r, c| (short - 1 - r, c)),
    ];
    if long == short {
        maps.push(Box::new(|r, c| (c, r)));
        maps.push(Box::new(move |r, c| (short - 1 - c, long - 1 - r)));
        maps.push(Box::new(move |r, c| (c, long - 1 - r)));
        maps.push(Box::new(move |r, c| (short - 1 - c, r)));
    }
    let mut best: Option<(f64, Vec<[f64; 2]>)> = None;
    for m in &maps {
        let renumbered: Vec<[f64; 2]> = (0..n)
            .map(|k| {
                let (r, c) = m(k / long, k % long);
                right[r * long + c]
            })
            .collect();
        let cr2 = centred(&renumbered);
        let cost: f64 = cl
            .iter()
            .zip(&cr2)
            .map(|(a, b)| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2))
            .sum();
        let _ = &cr;
        if best.as_ref().is_none_or(|b| cost < b.0) {
            best = Some((cost, renumbered));
        }
    }
    best.map(|b| b.1).unwrap_or_else(|| right.to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn board_and_square_need_their_forms() {
        assert_eq!(parse_board("9x6").unwrap(), (9, 6));
        assert!(parse_board("9")
            .unwrap_err()
            .to_string()
            .contains("COLSxROWS"));
        assert!(parse_board("1x6")
            .unwrap_err()
            .to_string()
            .contains("2 to 100"));
        assert!((parse_square("25mm").unwrap() - 0.025).abs() < 1e-15);
        let e = parse_square("25").unwrap_err().to_string();
        assert!(e.contains("--square") && e.contains("unit"), "{e}");
        assert!(parse_square("0mm").is_err());
    }

    /// The inputs' names in plain words: what the messages say apart from the command
    /// line's flag names, which are the front end's.
    struct Plain;

    impl stereodist::InputNames for Plain {
        fn name(&self, input: &Input) -> String {
            input.plain()
        }
    }

    /// The library's error about an input, rendered in plain words.
    fn plain(e: Error) -> (Input, String) {
        match e {
            Error::Library(e) => (e.input().expect("an input").clone(), e.describe(&Plain)),
            e => panic!("not about an input: {e}"),
        }
    }

    #[test]
    fn bad_board_flags_name_the_input_not_a_flag() {
        let cases: [(Error, Input, &str); 7] = [
            (parse_board("9").unwrap_err(), Input::Board, "board '9'"),
            (
                parse_square("25").unwrap_err(),
                Input::Square,
                "square side: ",
            ),
            (
                parse_charuco("7", 0.03, Some("22mm"), Some("5x5_100")).unwrap_err(),
                Input::Board,
                "board 'charuco:7'",
            ),
            (
                parse_charuco("7x5", 0.03, None, Some("5x5_100")).unwrap_err(),
                Input::Marker,
                "marker side: ",
            ),
            (
                parse_charuco("7x5", 0.03, Some("22"), Some("5x5_100")).unwrap_err(),
                Input::Marker,
                "marker side: length '22'",
            ),
            (
                parse_charuco("7x5", 0.03, Some("22mm"), None).unwrap_err(),
                Input::Dictionary,
                "marker dictionary: ",
            ),
            (
                parse_charuco("7x5", 0.03, Some("22mm"), Some("5x5_99")).unwrap_err(),
                Input::Dictionary,
                "marker dictionary '5x5_99'",
            ),
        ];
        for (e, want, start) in cases {
            let (input, text) = plain(e);
            assert_eq!(input, want, "{text}");
            assert!(text.starts_with(start), "{text}");
            assert!(!text.contains("--"), "{text}");
        }
        let dir = std::env::temp_dir().join(format!("sd-calib-empty-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (input, text) = plain(find_pairs(&dir, false).unwrap_err());
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(input, Input::Pairs, "{text}");
        assert!(
            text.contains("no pairs named") && !text.contains("--"),
            "{text}"
        );
    }

    #[test]
    fn a_right_board_numbered_from_the_other_end_is_renumbered() {
        let (long, short) = (4, 3);
        let left: Vec<[f64; 2]> = (0..short)
            .flat_map(|r| (0..long).map(move |c| [100.0 + 20.0 * c as f64, 50.0 + 21.0 * r as f64]))
            .collect();
        let shifted: Vec<[f64; 2]> = left.iter().map(|p| [p[0] - 40.0, p[1] + 1.0]).collect();
        let reversed: Vec<[f64; 2]> = shifted.iter().rev().copied().collect();
        assert_eq!(match_numbering(&left, &reversed, long, short), shifted);
        assert_eq!(match_numbering(&left, &shifted, long, short), shifted);
    }
}
