//! `stereodist rig`: what a calibration file says, and converting it to stereodist's own
//! rig file.

use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use std::path::PathBuf;
use stereodist::calib::{dataset_summary, load_any, load_ros_pair, load_stereo_calib, Calibration};
use stereodist::io::write_atomic;
use stereodist::{CommandLine, Length, StereoCalibration};

#[derive(Args, Debug)]
pub struct RigArgs {
    #[command(subcommand)]
    pub command: RigCommand,
}

#[derive(Subcommand, Debug)]
pub enum RigCommand {
    /// Print what a calibration file says: focal lengths, principal points, baseline,
    /// distortion, the rotation between the cameras, fields of view, and warnings.
    Show {
        #[command(flatten)]
        file: RigFile,
        /// The pictures' size, for a rectified dataset's file (Middlebury calib.txt,
        /// KITTI P2/P3) that does not state it: 1242x375.
        #[arg(long, value_name = "WxH", value_parser = parse_size)]
        size: Option<(usize, usize)>,
    },
    /// Write any calibration as stereodist's own rig file (TOML, units in the key names).
    Convert {
        #[command(flatten)]
        file: RigFile,
        /// The rig file to write.
        #[arg(short = 'o', long = "out", value_name = "FILE.toml")]
        out: PathBuf,
    },
}

#[derive(Args, Debug)]
pub struct RigFile {
    /// OpenCV YAML/XML (stereoCalibrate/stereoRectify), KITTI calib_cam_to_cam.txt, a
    /// stereodist rig file, the left camera_info YAML of a ROS pair (with --right), or
    /// (for show) a Middlebury calib.txt or KITTI P2/P3 calib file.
    pub file: PathBuf,
    /// The right camera_info YAML of a ROS pair.
    #[arg(long, value_name = "FILE")]
    pub right: Option<PathBuf>,
    /// Length of the file's translation unit when it is not metres, e.g. the chessboard
    /// square of an OpenCV calibration: 25mm.
    #[arg(long, value_name = "LENGTH")]
    pub unit: Option<Length>,
}

impl RigFile {
    fn load(&self) -> Result<StereoCalibration> {
        let mut calib = match &self.right {
            Some(right) => load_ros_pair(&self.file, right)?,
            None => load_stereo_calib(&self.file)?,
        };
        if let Some(unit) = self.unit {
            calib.set_unit(unit)?;
        }
        Ok(calib)
    }
}

/// `WxH` in pixels, e.g. `1242x375`.
fn parse_size(s: &str) -> std::result::Result<(usize, usize), String> {
    let bad = || format!("expected WIDTHxHEIGHT in pixels (e.g. 1242x375), found '{s}'");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (usize, usize) = (
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    );
    if w == 0 || h == 0 {
        return Err(bad());
    }
    Ok((w, h))
}

pub fn run(a: RigArgs) -> Result<()> {
    match a.command {
        RigCommand::Show { file, size } => {
            // Every format --calib reads; a rectified dataset's file is shown as the rig
            // it gives for the pictures' size.
            if file.right.is_none() {
                if let Calibration::Dataset { text, path, .. } = load_any(&file.file)? {
                    if file.unit.is_some() {
                        bail!(
                            "--unit: {} states its baseline in its own unit (Middlebury mm, KITTI m); --unit is for calibrations in chessboard squares",
                            path.display()
                        );
                    }
                    print!("{}", dataset_summary(&text, &path, size, &CommandLine)?);
                    return Ok(());
                }
            }
            if size.is_some() {
                bail!(
                    "--size: only for a rectified dataset's file (Middlebury calib.txt, KITTI P2/P3); {} states its own picture size",
                    file.file.display()
                );
            }
            print!("{}", file.load()?.summary());
            Ok(())
        }
        RigCommand::Convert { file, out } => {
            let calib = file.load()?;
            write_atomic(&out, calib.to_toml().as_bytes())?;
            println!("wrote {}", out.display());
            Ok(())
        }
    }
}
