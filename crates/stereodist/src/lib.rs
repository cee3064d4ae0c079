//! Distances from stereoscopic picture pairs.
//!
//! (crate docs: written at the end)

mod calib;
mod camera;
mod demo;
mod dense;
mod error;
mod eval;
mod exif;
mod experiment;
mod fsutil;
mod image;
mod matching;
mod measure;
mod pfm;
mod pixel;
mod render;
mod setup;
mod truth;
mod units;

pub use crate::calib::{load_calib, parse_calib, CalibFormat};
pub use crate::camera::{
    paper_distance_m, paper_one_pixel_error_m, CameraSource, FocalSpec, Intrinsics, Rig,
};
pub use crate::demo::{
    demo_focal_px, demo_options, paper_scene, render_demo, render_demo_with, DemoScene, Marker,
    DEMO_BASELINES_M, DEMO_BOARD_H_M, DEMO_BOARD_W_M, DEMO_CAMERA_HEIGHT_M, DEMO_DISTANCES_M,
    DEMO_HEIGHT, DEMO_HFOV_DEG, DEMO_WIDTH,
};
pub use crate::dense::{
    compute_disparity, DenseCost, DenseMethod, DenseOptions, DisparityMap, Paths, MAX_DISPARITIES,
};
pub use crate::error::{Error, Result};
pub use crate::eval::{eval_options, evaluate, fill_background, score, MethodReport, Score};
pub use crate::exif::{focal_from_exif, ExifFocal};
pub use crate::experiment::{
    default_max_disp, experiment_options, measure_markers, worst_error, MarkerReading, WorstError,
};
pub use crate::fsutil::write_atomic;
pub use crate::image::{check_size, decode_gray, load_gray, to_gray, GrayImage, MAX_PIXELS};
pub use crate::matching::{
    match_paper, match_point, Cost, MatchOptions, PointMatch, Status, WINDOW_LADDER,
};
pub use crate::measure::{
    between, measure_point, Between, MeasureOptions, Measurement, Method, PAPER_WINDOW,
};
pub use crate::pfm::{decode_pfm, read_pfm, write_pfm};
pub use crate::pixel::{CameraPoint, LeftPx, RightPx};
pub use crate::render::{
    render_pair, render_view, MarkerBoard, Noise, RenderOptions, RenderedPair, Scene, Stripes,
    Surface, Texture, Vec3, FADE_FULL_PX, FADE_ZERO_PX,
};
pub use crate::setup::{load_pair, LoadedPair, RigSpec, FOCAL_OPTIONS};
pub use crate::truth::{load_case, Case};
pub use crate::units::{Angle, Length};
