//! One integration-test binary for the library (one link step on 2 cores).

mod common;
mod formats;
mod measure;
mod real_data;
mod render;
