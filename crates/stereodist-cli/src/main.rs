//! The `stereodist` command: a thin layer of subcommands over the library.

mod demo;
mod measure;
mod output;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Distances from stereoscopic picture pairs.
///
/// Pick a point in the left picture; stereodist finds it in the right picture and
/// tells how far away it is, how sure it is, and how precise the distance is.
#[derive(Parser)]
#[command(name = "stereodist", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the paper's experiment on a rendered scene: marker boards at 10–60 m.
    Demo(demo::DemoArgs),
    /// Measure the distance of points picked in the left picture.
    Measure(measure::MeasureArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(a) => demo::run(a),
        Command::Measure(a) => measure::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the chain of causes joined, never a backtrace.
            eprintln!("error: {}", format!("{e:#}").replace('\n', " "));
            ExitCode::FAILURE
        }
    }
}
