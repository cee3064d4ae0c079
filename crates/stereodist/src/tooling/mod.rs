//! Tooling around the measuring core, not part of it: the ray tracer that renders
//! pairs with exact truth ([`render_pair`]), the paper's demo scene ([`render_demo`])
//! and experiment ([`measure_markers`]), benchmark cases with ground truth
//! ([`load_case`]) and their scores ([`evaluate`]), and a camera's blur for renders
//! ([`blur`]).

mod degrade;
mod demo;
mod eval;
mod experiment;
mod render;
mod truth;

pub use degrade::blur;
pub use demo::{
    demo_focal_px, demo_options, paper_scene, render_demo, render_demo_with, BoardKind, DemoScene,
    Marker, TargetScene, DEMO_BASELINES_M, DEMO_BOARD_H_M, DEMO_BOARD_W_M, DEMO_CAMERA_HEIGHT_M,
    DEMO_DISTANCES_M, DEMO_HEIGHT, DEMO_HFOV_DEG, DEMO_WIDTH,
};
pub use eval::{
    eval_options, evaluate, evaluate_with_progress, fill_background, score, MethodReport, Score,
};
pub use experiment::{
    default_max_disp, experiment_options, marker_box, measure_markers, measure_markers_in,
    worst_error, MarkerReading, PaperReading, WorstError, PAPER_READINGS,
};
pub use render::{
    render_pair, render_right, render_view, CrossBoard, MarkerBoard, Noise, RenderOptions,
    RenderedPair, Scene, Stripes, Surface, Texture, Vec3, FADE_FULL_PX, FADE_ZERO_PX,
};
pub use truth::{load_case, Case};
