//! Pixel positions tagged with the picture they belong to, so that a left-picture
//! coordinate cannot be passed where a right-picture one is meant.

use serde::Serialize;

/// A position in the left picture, px; pixel centres at integers, `x` right, `y` down.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LeftPx {
    pub x: f64,
    pub y: f64,
}

/// A position in the right picture, px; same conventions as [`LeftPx`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RightPx {
    pub x: f64,
    pub y: f64,
}

impl LeftPx {
    pub fn new(x: f64, y: f64) -> Self {
        LeftPx { x, y }
    }
}

impl RightPx {
    pub fn new(x: f64, y: f64) -> Self {
        RightPx { x, y }
    }
}

/// A point in the left camera's frame, metres: `X` right, `Y` down, `Z` forward.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CameraPoint(pub [f64; 3]);

impl CameraPoint {
    /// Straight-line distance from the left camera's optical centre (slant range).
    pub fn range_m(&self) -> f64 {
        let [x, y, z] = self.0;
        (x * x + y * y + z * z).sqrt()
    }

    pub fn distance_to(&self, other: &CameraPoint) -> f64 {
        let d: Vec<f64> = self
            .0
            .iter()
            .zip(other.0.iter())
            .map(|(a, b)| a - b)
            .collect();
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    }
}
