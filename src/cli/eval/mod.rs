//! `ssgd eval`: the grasp rectangle metric, the segmentation's mask AP50 / mean IoU, and the full
//! cascade on generated scenes and on real frames.

pub mod detect;
pub mod grasp;
pub mod real;
pub mod seg;

use crate::core::error::Result;
use clap::Subcommand;

/// What to evaluate.
#[derive(Subcommand)]
pub enum EvalCommand {
    /// The rectangle metric (angle within 30 degrees, IoU above 0.25) of one grasp per object.
    Grasp(grasp::GraspEvalArgs),
    /// Mask AP50 and mean IoU of the segmentation against COCO annotations or GraspNet labels.
    Seg(seg::SegEvalArgs),
    /// The full cascade on generated scenes: does every visible object get one grasp, on it?
    Detect(detect::DetectEvalArgs),
    /// The full cascade on real frames with hand-labelled objects (`../shared/real_frames`
    /// layout): objects grasped, stray grasps, second grasps, per frame and in total.
    Real(real::RealEvalArgs),
}

/// Runs `ssgd eval`.
pub fn run(c: &EvalCommand) -> Result<()> {
    match c {
        EvalCommand::Grasp(a) => grasp::run(a),
        EvalCommand::Seg(a) => seg::run(a),
        EvalCommand::Detect(a) => detect::run(a),
        EvalCommand::Real(a) => real::run(a),
    }
}
