//! `ssgd detect`: the full cascade on an RGB-D frame.

use super::args::{CascadeArgs, FrameArgs, JsonArgs};
use super::{dump, emit_json, timings_json};
use crate::camera::{Extrinsic, Intrinsics};
use crate::core::error::{Error, Result};
use crate::io::image;
use crate::overlay;
use crate::pipeline::{Detections, DetectorOptions};
use crate::weights::Weights;
use serde_json::json;
use std::path::PathBuf;

/// Arguments of `ssgd detect`.
#[derive(clap::Args)]
pub struct DetectArgs {
    /// The RGB-D input.
    #[command(flatten)]
    pub frame: FrameArgs,
    /// Intrinsics JSON {"fx","fy","cx","cy","width","height"}; default: the example scenes'
    /// camera (fx = fy = 615 at 640 x 480) scaled to the image.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Hand-eye JSON {"T_robot_camera": 4x4 row-major}; default: identity.
    #[arg(long)]
    pub extrinsic: Option<PathBuf>,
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

/// The JSON of a detection result (DESIGN.md's contract).
pub fn detections_json(d: &Detections, backend: &str, adapter: &str, w: usize, h: usize) -> serde_json::Value {
    let grasps: Vec<serde_json::Value> = d
        .grasps
        .iter()
        .map(|g| {
            json!({
                "object": g.object,
                "source": if g.object + d.depth_objects >= d.objects.len() { "depth" } else { "segmentation" },
                "score": g.score,
                "bbox": g.bbox,
                "mask_area": g.mask_area,
                "pixel": { "x": g.image.x, "y": g.image.y },
                "angle_rad": g.image.angle,
                "width_open_px": g.image.width_open,
                "width_close_px": g.image.width_close,
                "quality": g.image.quality,
                "camera_xyz_m": g.camera_xyz_m,
                "robot_xyz_m": g.robot_xyz_m,
                "robot_yaw_rad": g.robot_yaw_rad,
                "width_open_m": g.width_open_m,
                "width_close_m": g.width_close_m,
            })
        })
        .collect();
    json!({
        "backend": backend,
        "adapter": adapter,
        "image": { "width": w, "height": h },
        "objects_detected": d.objects.len(),
        "workspace": {
            "dropped_flat": d.dropped_by_workspace[0],
            "dropped_off_support": d.dropped_by_workspace[1],
            "dropped_outside_mask": d.dropped_by_workspace[2],
            "depth_objects": d.depth_objects,
            "support_plane": d.support.as_ref().map(|s| json!({ "normal": [s.normal.x, s.normal.y, s.normal.z], "camera_height_m": s.offset })),
        },
        "depth_holes_filled": d.depth_holes_filled,
        "timings_ms": timings_json(&d.timings_ms),
        "grasps": grasps,
    })
}

/// Runs `ssgd detect`.
pub fn run(a: &DetectArgs) -> Result<()> {
    let frame = a.frame.load()?;
    let camera = a.camera.as_deref().map(Intrinsics::load).transpose()?;
    if let Some(c) = &camera {
        if (c.width, c.height) != (frame.width, frame.height) {
            return Err(Error::Input(format!(
                "camera intrinsics are for {} x {}, the image is {} x {}",
                c.width, c.height, frame.width, frame.height
            )));
        }
    }
    let extrinsic = a.extrinsic.as_deref().map(Extrinsic::load).transpose()?.unwrap_or_default();
    let options = |seg: &Weights| {
        let opts = a.cascade.options(seg, frame.width, frame.height, camera)?;
        Ok(DetectorOptions { extrinsic, keep_tensors: a.dump_dir.is_some(), ..opts })
    };
    let (d, (backend, adapter)) = a.cascade.with_detector(options, |det| Ok((det.detect(&frame)?, det.labels())))?;
    if let Some(dir) = &a.dump_dir {
        let refs: Vec<(&str, &crate::Tensor)> = d.tensors.iter().map(|(n, t)| (n.as_str(), t)).collect();
        dump(dir, &refs)?;
    }
    if let Some(path) = &a.overlay {
        image::write_png(path, &overlay::detections(&frame, &d, a.cascade.seg.mask_thresh))?;
    }
    emit_json(&detections_json(&d, backend, &adapter, frame.width, frame.height), a.out.json.as_deref())
}
