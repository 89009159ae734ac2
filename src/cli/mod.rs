//! The `ssgd` command line: the commands, backend selection and output. The argument groups
//! several commands take are declared once, in [`args`].

pub mod args;
pub mod backbone;
pub mod bench;
pub mod detect;
pub mod eval;
pub mod grasp;
pub mod info;
#[cfg(feature = "ros2")]
pub mod ros2;
pub mod segment;

use crate::core::error::{Error, Result};
use clap::{Parser, Subcommand};
use std::path::Path;

/// SS-GD robot grasp detection on the GPU (wgpu) or the CPU.
#[derive(Parser)]
#[command(name = "ssgd", version, about, long_about = None)]
pub struct Cli {
    /// What to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// List GPU adapters, the one ssgd would choose, and its key limits and features.
    Info(info::InfoArgs),
    /// Run the grasp stage alone: one grasp per given mask, or the whole image without masks.
    Grasp(grasp::GraspArgs),
    /// The full cascade: segment every object, one grasp each, in camera and robot coordinates.
    Detect(detect::DetectArgs),
    /// Segment every object of an RGB image (class-agnostic Mask R-CNN on Swin + FPN).
    Segment(segment::SegmentArgs),
    /// Run the Swin backbone alone on a .npy tensor and dump every stage (parity tool).
    Backbone(backbone::BackboneArgs),
    /// Evaluate: grasp rectangle metric on a dataset, mask AP50 / mean IoU on COCO annotations,
    /// the full cascade on generated scenes.
    #[command(subcommand)]
    Eval(eval::EvalCommand),
    /// Time a stage: latency median/p90/min after warm-up, throughput, peak memory.
    Bench(bench::BenchArgs),
    /// Run as a ROS 2 node: colour, aligned depth and CameraInfo in, grasps in the planning frame
    /// out (GraspArray, PoseArray, MarkerArray); the camera's pose from /tf_static and /tf.
    #[cfg(feature = "ros2")]
    Ros2(ros2::Ros2Args),
    /// Run the cascade on every synchronised frame of a ROS 2 MCAP bag and write the node's
    /// messages to an MCAP file (Foxglove opens it).
    #[cfg(feature = "ros2")]
    Replay(ros2::replay::ReplayArgs),
}

/// Writes a JSON value to `path` (atomically) or to stdout when `path` is None.
pub fn emit_json(v: &serde_json::Value, path: Option<&Path>) -> Result<()> {
    let text = serde_json::to_string_pretty(v).map_err(|e| Error::Input(e.to_string()))?;
    match path {
        Some(p) => crate::io::files::write_atomic(p, format!("{text}\n").as_bytes()),
        None => {
            println!("{text}");
            Ok(())
        }
    }
}

/// Writes `(name, tensor)` pairs as `DIR/name.npy` (`--dump-dir`).
pub fn dump(dir: &Path, tensors: &[(&str, &crate::Tensor)]) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    for (name, t) in tensors {
        crate::io::npy::write_npy(&dir.join(format!("{name}.npy")), t)?;
    }
    Ok(())
}

/// A progress bar on stderr: `i` of `n` done.
pub fn progress(label: &str, i: usize, n: usize) {
    let filled = (i * 30) / n.max(1);
    eprint!("\r{label} [{}{}] {i}/{n}", "#".repeat(filled), ".".repeat(30 - filled));
    if i == n {
        eprintln!();
    }
}

/// Parses the arguments and runs the command.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Info(a) => info::run(&a),
        Command::Grasp(a) => grasp::run(&a),
        Command::Bench(a) => bench::run(&a),
        Command::Backbone(a) => backbone::run(&a),
        Command::Segment(a) => segment::run(&a),
        Command::Detect(a) => detect::run(&a),
        Command::Eval(c) => eval::run(&c),
        #[cfg(feature = "ros2")]
        Command::Ros2(a) => ros2::run(&a),
        #[cfg(feature = "ros2")]
        Command::Replay(a) => ros2::replay::run(&a),
    }
}
