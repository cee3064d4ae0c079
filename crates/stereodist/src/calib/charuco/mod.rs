//! ChArUco boards: a chessboard whose white squares hold ArUco markers, laid out as
//! OpenCV's `cv2.aruco.CharucoBoard((cols, rows), square, marker, dictionary)` (OpenCV
//! ≥ 4.7, not the legacy pattern), so boards printed from OpenCV read here. Each marker
//! names the squares around it, so a board partly outside the picture, or partly
//! hidden, still gives numbered corners.
//!
//! OpenCV's layout, checked against `CharucoBoard.generateImage` (the fixtures of
//! `tests/it/charuco.rs`, written by `bench/gen_charuco_fixtures.py`): board
//! coordinates run from the board's top-left outer corner, `x` right, `y` down; square
//! `(0, 0)` is black and the markers sit in the white squares (`x + y` odd), numbered
//! row-major from the top; a marker's corners go top-left, top-right, bottom-right,
//! bottom-left; the chessboard corner `id` is at `((id % (cols−1)) + 1, (id / (cols−1))
//! + 1)` squares.
//!
//! Detection (as OpenCV's `CharucoDetector`, without a camera model):
//! 1. **Markers**: the picture thresholded against its local mean; each dark connected
//!    region whose outline is a quadrilateral is a candidate; its cells are sampled
//!    through the quadrilateral's homography, the border cells must be black, and the
//!    inner bits must match a marker of the dictionary in one of four turns within the
//!    dictionary's correction limit.
//! 2. **Corners**: each inner corner next to a found marker is predicted through that
//!    marker's homography (the mean over its found neighbours) and refined as OpenCV's
//!    `cornerSubPix` with a window kept clear of the markers' edges.

mod dictionaries;
mod markers;

use crate::error::{Error, Input, Message, Result};
use crate::image::GrayImage;
pub use markers::Marker;

/// One of OpenCV's predefined ArUco dictionaries (`DICT_4X4_50` … `DICT_7X7_1000`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dictionary {
    /// Bits along a marker's side, inside its one-cell black border.
    pub marker_bits: usize,
    /// Markers it holds.
    pub markers: usize,
    /// Wrong bits corrected when matching, OpenCV's `maxCorrectionBits`.
    pub max_correction_bits: u32,
}

impl Dictionary {
    /// Every dictionary this crate has, in OpenCV's order.
    pub fn all() -> impl Iterator<Item = Dictionary> {
        dictionaries::DICTIONARIES
            .iter()
            .map(|&(marker_bits, markers, max_correction_bits)| Dictionary {
                marker_bits,
                markers,
                max_correction_bits,
            })
    }

    /// The short name the command line takes: `5x5_100`.
    pub fn name(&self) -> String {
        format!("{0}x{0}_{1}", self.marker_bits, self.markers)
    }

    /// The codes, marker `id` at index `id`: bits row-major, the top-left one the most
    /// significant, 1 white.
    pub fn codes(&self) -> &'static [u64] {
        let all: &'static [u64] = match self.marker_bits {
            4 => &dictionaries::CODES_4X4,
            5 => &dictionaries::CODES_5X5,
            6 => &dictionaries::CODES_6X6,
            _ => &dictionaries::CODES_7X7,
        };
        &all[..self.markers]
    }

    /// Whether bit `(row, col)` of marker `id` is white.
    pub fn bit(&self, id: usize, row: usize, col: usize) -> bool {
        let n = self.marker_bits;
        (self.codes()[id] >> (n * n - 1 - (row * n + col))) & 1 == 1
    }
}

impl std::str::FromStr for Dictionary {
    type Err = Error;

    /// `5x5_100`, `DICT_5X5_100` or `5X5_100`.
    fn from_str(text: &str) -> Result<Self> {
        let t = text.trim().to_ascii_lowercase();
        let t = t.strip_prefix("dict_").unwrap_or(&t);
        Dictionary::all().find(|d| d.name() == t).ok_or_else(|| {
            let names: Vec<String> = Dictionary::all().map(|d| d.name()).collect();
            Error::input_err(
                Input::Dictionary,
                Message::new().name(Input::Dictionary).text(format!(
                    " '{text}': unknown dictionary; expected one of {}",
                    names.join(", ")
                )),
            )
        })
    }
}

/// A ChArUco board as OpenCV's `CharucoBoard((cols, rows), square, marker, dict)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CharucoBoard {
    /// Squares across.
    pub cols: usize,
    /// Squares down.
    pub rows: usize,
    /// Side of a square, metres.
    pub square_m: f64,
    /// Side of a marker (with its black border), metres.
    pub marker_m: f64,
    /// The markers' dictionary.
    pub dictionary: Dictionary,
}

impl CharucoBoard {
    /// The board, once it fits: at least 2×2 squares (one inner corner), a marker
    /// smaller than its square, and no more marker squares than the dictionary has
    /// markers.
    pub fn new(
        cols: usize,
        rows: usize,
        square_m: f64,
        marker_m: f64,
        dictionary: Dictionary,
    ) -> Result<Self> {
        if !(2..=100).contains(&cols) || !(2..=100).contains(&rows) {
            return Err(Error::input_err(
                Input::Board,
                Message::new().name(Input::Board).text(format!(
                    ": a ChArUco board needs 2 to 100 squares a side, found {cols}x{rows}"
                )),
            ));
        }
        if !(marker_m > 0.0 && marker_m < square_m) {
            return Err(Error::input_err(
                Input::Marker,
                Message::new().name(Input::Marker).text(format!(
                    ": the marker must be smaller than the square ({:.3} mm), found {:.3} mm",
                    square_m * 1e3,
                    marker_m * 1e3
                )),
            ));
        }
        let b = CharucoBoard {
            cols,
            rows,
            square_m,
            marker_m,
            dictionary,
        };
        if b.n_markers() > dictionary.markers {
            return Err(Error::input_err(
                Input::Dictionary,
                Message::new().name(Input::Dictionary).text(format!(
                    ": a {cols}x{rows} board has {} markers, {} holds {}",
                    b.n_markers(),
                    dictionary.name(),
                    dictionary.markers
                )),
            ));
        }
        Ok(b)
    }

    /// Markers on the board (one per white square).
    pub fn n_markers(&self) -> usize {
        self.cols * self.rows / 2
    }

    /// Inner chessboard corners, the ids `0..n_corners()`.
    pub fn n_corners(&self) -> usize {
        (self.cols - 1) * (self.rows - 1)
    }

    /// The square `(x, y)` that marker `id` sits in.
    pub fn marker_square(&self, id: usize) -> (usize, usize) {
        // Row y holds the white squares x ≡ y + 1 (mod 2): cols/2 of them, one more on
        // odd rows of odd-width boards.
        let mut k = id;
        for y in 0..self.rows {
            let first = (y + 1) % 2;
            let n = (self.cols - first).div_ceil(2);
            if k < n {
                return (first + 2 * k, y);
            }
            k -= n;
        }
        (usize::MAX, usize::MAX)
    }

    /// The marker in square `(x, y)`, if that square holds one.
    pub fn marker_at(&self, x: usize, y: usize) -> Option<usize> {
        if x >= self.cols || y >= self.rows || (x + y) % 2 == 0 {
            return None;
        }
        let before: usize = (0..y).map(|r| (self.cols - (r + 1) % 2).div_ceil(2)).sum();
        Some(before + x / 2)
    }

    /// Marker `id`'s corners on the board (metres), top-left, top-right, bottom-right,
    /// bottom-left.
    pub fn marker_corners(&self, id: usize) -> [[f64; 2]; 4] {
        let (x, y) = self.marker_square(id);
        let off = (self.square_m - self.marker_m) / 2.0;
        let (x0, y0) = (
            x as f64 * self.square_m + off,
            y as f64 * self.square_m + off,
        );
        let m = self.marker_m;
        [[x0, y0], [x0 + m, y0], [x0 + m, y0 + m], [x0, y0 + m]]
    }

    /// Chessboard corner `id` on the board, metres.
    pub fn corner(&self, id: usize) -> [f64; 2] {
        let per = self.cols - 1;
        [
            ((id % per) + 1) as f64 * self.square_m,
            ((id / per) + 1) as f64 * self.square_m,
        ]
    }

    /// Whether the board is white at `p` (metres, board coordinates); `None` off the
    /// board. What a printed board shows, for renders.
    pub fn is_white(&self, p: [f64; 2]) -> Option<bool> {
        let s = self.square_m;
        let (u, v) = (p[0] / s, p[1] / s);
        if !(u >= 0.0 && v >= 0.0 && u < self.cols as f64 && v < self.rows as f64) {
            return None;
        }
        let (x, y) = (u.floor() as usize, v.floor() as usize);
        let Some(id) = self.marker_at(x, y) else {
            return Some(false);
        };
        let off = (s - self.marker_m) / 2.0;
        let (mx, my) = (p[0] - x as f64 * s - off, p[1] - y as f64 * s - off);
        if !(mx >= 0.0 && my >= 0.0 && mx < self.marker_m && my < self.marker_m) {
            return Some(true);
        }
        let g = self.dictionary.marker_bits + 2;
        let cell = self.marker_m / g as f64;
        let (cx, cy) = (
            ((mx / cell) as usize).min(g - 1),
            ((my / cell) as usize).min(g - 1),
        );
        if cx == 0 || cy == 0 || cx == g - 1 || cy == g - 1 {
            return Some(false);
        }
        Some(self.dictionary.bit(id, cy - 1, cx - 1))
    }
}

/// What [`find_charuco`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct CharucoCorners {
    /// The chessboard corners found, ascending.
    pub ids: Vec<usize>,
    /// Their subpixel positions, px, as `ids`.
    pub corners: Vec<[f64; 2]>,
    /// The markers found, by id.
    pub markers: Vec<Marker>,
}

/// Corners fewer than this are no board: a homography needs four, a calibration
/// view some more to be worth its six pose unknowns.
pub const MIN_CHARUCO_CORNERS: usize = 4;

/// The markers and chessboard corners of `board` in `image`. Partial boards count:
/// every inner corner next to a found marker whose subpixel refinement succeeds. An
/// error when fewer than [`MIN_CHARUCO_CORNERS`] corners are found, saying how many
/// markers were.
pub fn find_charuco(image: &GrayImage, board: &CharucoBoard) -> Result<CharucoCorners> {
    let markers = markers::detect_markers(image, &board.dictionary)
        .into_iter()
        .filter(|m| m.id < board.n_markers())
        .collect::<Vec<_>>();
    let (ids, corners) = markers::interpolate_corners(image, board, &markers);
    if ids.len() < MIN_CHARUCO_CORNERS {
        return Err(Error::input_err(
            Input::Board,
            Message::new()
                .text(format!(
                    "charuco: found {} markers of {} and {} chessboard corners (at least {MIN_CHARUCO_CORNERS} needed; check ",
                    markers.len(),
                    board.dictionary.name(),
                    ids.len()
                ))
                .name(Input::Board)
                .text(", ")
                .name(Input::Dictionary)
                .text(")"),
        ));
    }
    Ok(CharucoCorners {
        ids,
        corners,
        markers,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    /// `board` seen through the homography `h` (board metres → px), 8×8 samples a
    /// pixel, dark 30 on light 220, grey 120 off the board.
    fn flat_render(board: &CharucoBoard, h: &Matrix3<f64>, w: usize, hgt: usize) -> GrayImage {
        let inv = h.try_inverse().unwrap();
        GrayImage::from_fn(w, hgt, |x, y| {
            let mut s = 0.0;
            for j in 0..8 {
                for i in 0..8 {
                    let p = [
                        x as f64 - 0.4375 + 0.125 * i as f64,
                        y as f64 - 0.4375 + 0.125 * j as f64,
                    ];
                    let b = markers::apply(&inv, p).unwrap();
                    s += match board.is_white(b) {
                        Some(true) => 220.0,
                        Some(false) => 30.0,
                        None => 120.0,
                    };
                }
            }
            s / 64.0
        })
    }

    fn view(board: &CharucoBoard, quad: [[f64; 2]; 4]) -> Matrix3<f64> {
        let (w, h) = (
            board.cols as f64 * board.square_m,
            board.rows as f64 * board.square_m,
        );
        markers::homography4(&[[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]], &quad).unwrap()
    }

    #[test]
    fn a_tilted_board_gives_every_corner_and_marker() {
        for (dict, cols, rows, quad) in [
            (
                "4x4_50",
                7,
                5,
                [[80.0, 60.0], [560.0, 90.0], [600.0, 420.0], [50.0, 400.0]],
            ),
            (
                "5x5_100",
                6,
                6,
                [[300.0, 30.0], [590.0, 240.0], [330.0, 460.0], [60.0, 230.0]],
            ),
            (
                "6x6_250",
                8,
                5,
                [[40.0, 100.0], [620.0, 40.0], [560.0, 330.0], [120.0, 450.0]],
            ),
        ] {
            let d: Dictionary = dict.parse().unwrap();
            let b = CharucoBoard::new(cols, rows, 0.03, 0.022, d).unwrap();
            let h = view(&b, quad);
            let img = flat_render(&b, &h, 640, 480);
            let found = find_charuco(&img, &b).unwrap();
            assert_eq!(found.markers.len(), b.n_markers(), "{dict}");
            assert_eq!(found.ids, (0..b.n_corners()).collect::<Vec<_>>(), "{dict}");
            let (mut worst, mut ss): (f64, f64) = (0.0, 0.0);
            for (id, c) in found.ids.iter().zip(&found.corners) {
                let t = markers::apply(&h, b.corner(*id)).unwrap();
                let e = (c[0] - t[0]).hypot(c[1] - t[1]);
                worst = worst.max(e);
                ss += e * e;
            }
            let rms = (ss / found.ids.len() as f64).sqrt();
            eprintln!("{dict}: corner error rms {rms:.4} px, worst {worst:.4} px");
            assert!(
                rms < 0.065 && worst < 0.135,
                "{dict}: rms {rms}, worst {worst}"
            );
        }
    }

    #[test]
    fn layout_numbers_markers_row_major_in_white_squares() {
        let d: Dictionary = "4x4_50".parse().unwrap();
        for (c, r) in [(7, 5), (5, 7), (6, 6), (7, 6), (2, 2)] {
            let b = CharucoBoard::new(c, r, 0.03, 0.022, d).unwrap();
            let mut seen = 0;
            for y in 0..r {
                for x in 0..c {
                    if let Some(id) = b.marker_at(x, y) {
                        assert_eq!(id, seen, "{c}x{r} square {x},{y}");
                        assert_eq!(b.marker_square(id), (x, y));
                        seen += 1;
                    }
                }
            }
            assert_eq!(seen, b.n_markers(), "{c}x{r}");
        }
    }

    #[test]
    fn dictionaries_parse_and_unknown_ones_are_listed() {
        let d: Dictionary = "DICT_5X5_100".parse().unwrap();
        assert_eq!(
            (d.marker_bits, d.markers, d.max_correction_bits),
            (5, 100, 3)
        );
        assert_eq!(d.codes().len(), 100);
        let err = "5x5_99".parse::<Dictionary>().unwrap_err();
        assert_eq!(err.input(), Some(&Input::Dictionary));
        let e = err.describe(&Plain);
        assert!(
            e.starts_with("marker dictionary '5x5_99': unknown") && e.contains("6x6_250"),
            "{e}"
        );
        assert!(!e.contains('\n') && !e.contains("--"), "{e}");
        // OpenCV's DICT_4X4_50 marker 0 (cv2.aruco.Dictionary.getBitsFromByteList).
        let d: Dictionary = "4x4_50".parse().unwrap();
        let row0: Vec<bool> = (0..4).map(|c| d.bit(0, 0, c)).collect();
        assert_eq!(row0, [true, false, true, true]);
    }

    #[test]
    fn a_marker_as_large_as_its_square_is_refused() {
        let d: Dictionary = "4x4_50".parse().unwrap();
        let err = CharucoBoard::new(7, 5, 0.03, 0.03, d).unwrap_err();
        assert_eq!(err.input(), Some(&Input::Marker));
        let e = err.describe(&Plain);
        assert!(
            e.starts_with("marker side: ") && e.contains("smaller"),
            "{e}"
        );
        assert!(!e.contains("--"), "{e}");
        let err = CharucoBoard::new(20, 20, 0.03, 0.02, d).unwrap_err();
        assert_eq!(err.input(), Some(&Input::Dictionary));
        let e = err.describe(&Plain);
        assert!(e.contains("200 markers") && !e.contains("--"), "{e}");
        let err = CharucoBoard::new(1, 5, 0.03, 0.02, d).unwrap_err();
        assert_eq!(err.input(), Some(&Input::Board));
        let e = err.describe(&Plain);
        assert!(e.starts_with("board: ") && e.contains("1x5"), "{e}");
        assert!(!e.contains("--"), "{e}");
    }

    #[test]
    fn no_board_names_the_board_and_dictionary_as_inputs() {
        let d: Dictionary = "5x5_100".parse().unwrap();
        let b = CharucoBoard::new(7, 5, 0.03, 0.022, d).unwrap();
        let err = find_charuco(&GrayImage::from_fn(64, 48, |_, _| 128.0), &b).unwrap_err();
        assert_eq!(err.input(), Some(&Input::Board));
        let e = err.describe(&Plain);
        assert!(e.contains("found 0 markers of 5x5_100"), "{e}");
        assert!(
            e.contains("check board, marker dictionary") && !e.contains("--"),
            "{e}"
        );
    }

    /// A front end that names inputs in plain words, to see the library's own text
    /// apart from the command line's flag names.
    struct Plain;

    impl crate::error::InputNames for Plain {
        fn name(&self, input: &Input) -> String {
            input.plain()
        }
    }
}
