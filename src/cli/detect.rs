//! `ssgd detect`: the full cascade on an RGB-D frame.

use super::args::{CameraArgs, CascadeArgs, FrameArgs, JsonArgs, PoseArgs};
use super::{dump, emit_json};
use crate::camera::{Extrinsic, Intrinsics};
use crate::core::error::Result;
use crate::io::image;
use crate::output::detections_json;
use crate::overlay;
use crate::pipeline::DetectorOptions;
use crate::weights::Weights;
use std::path::PathBuf;

/// Arguments of `ssgd detect`.
#[derive(clap::Args)]
pub struct DetectArgs {
    /// The RGB-D input.
    #[command(flatten)]
    pub frame: FrameArgs,
    /// The camera's intrinsics.
    #[command(flatten)]
    pub camera: CameraArgs,
    /// Hand-eye JSON: {"T_robot_camera": 4x4 row-major}, {"translation": [x, y, z],
    /// "quaternion_xyzw": [x, y, z, w]} or TF's {"translation": {x, y, z}, "rotation": {x, y, z,
    /// w}} (metres); default: identity (robot frame = camera frame).
    #[arg(long)]
    pub extrinsic: Option<PathBuf>,
    /// Pre-grasp standoff, gripper width limit, frame names.
    #[command(flatten)]
    pub pose: PoseArgs,
    /// Models, thresholds, the workspace prior and the backend.
    #[command(flatten)]
    pub cascade: CascadeArgs,
    /// Where the JSON goes.
    #[command(flatten)]
    pub out: JsonArgs,
    /// Write a PNG with the masks, each grasp's pre-grasp box, closing-width line and rank.
    #[arg(long)]
    pub overlay: Option<PathBuf>,
    /// Write the intermediate tensors as .npy files here.
    #[arg(long)]
    pub dump_dir: Option<PathBuf>,
}

/// Runs `ssgd detect`.
pub fn run(a: &DetectArgs) -> Result<()> {
    let frame = a.frame.load()?;
    let camera = a.camera.load()?;
    let pose = a.pose.options();
    let extrinsic = a.extrinsic.as_deref().map(Extrinsic::load).transpose()?.unwrap_or_default();
    let options = |seg: &Weights, grasp: &Weights| {
        let opts = a.cascade.options(seg, grasp, frame.width, frame.height, camera)?;
        Ok(DetectorOptions { extrinsic, pose: pose.clone(), keep_tensors: a.dump_dir.is_some(), ..opts })
    };
    let mut box_ = None;
    let options = |seg: &Weights, grasp: &Weights| {
        let opts = options(seg, grasp)?;
        box_ = opts.workspace_box;
        Ok(opts)
    };
    let (d, (backend, adapter)) = a.cascade.with_detector(options, |det| Ok((det.detect(&frame)?, det.labels())))?;
    if let Some(dir) = &a.dump_dir {
        let refs: Vec<(&str, &crate::Tensor)> = d.tensors.iter().map(|(n, t)| (n.as_str(), t)).collect();
        dump(dir, &refs)?;
    }
    if let Some(path) = &a.overlay {
        let mut img = overlay::detections(&frame, &d, a.cascade.seg.mask_thresh);
        if let Some(b) = &box_ {
            let intr = camera.unwrap_or_else(|| Intrinsics::default_for(frame.width, frame.height));
            overlay::workspace_box(&mut img, b, &intr, &extrinsic);
        }
        image::write_png(path, &img)?;
    }
    if d.grasps.is_empty() && (d.dropped_by_workspace.outside_box > 0 || d.grasps_outside_box > 0) {
        eprintln!(
            "ssgd: no grasp: --workspace-box dropped {} detections (mostly outside it) and {} grasps (outside it)",
            d.dropped_by_workspace.outside_box, d.grasps_outside_box
        );
    }
    emit_json(&detections_json(&d, &pose, backend, &adapter, frame.width, frame.height), a.out.json.as_deref())
}
