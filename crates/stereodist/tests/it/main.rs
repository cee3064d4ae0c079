//! One integration-test binary for the library (one link step on 2 cores).

mod align;
mod cameras;
mod charuco;
mod chessboard;
mod common;
mod dense;
mod disparity_range;
mod formats;
mod known;
mod measure;
mod output;
mod poses;
mod prepared;
mod real_data;
mod rectify;
mod render;
mod stereo_calib;
mod stereo_photo;
mod targets;
mod tilted;
