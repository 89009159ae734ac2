//! `ssgd detect`: the full cascade on an RGB-D frame.

use super::grasp::{check_lambda, dump, FrameArgs};
use super::segment::SegOptions;
use super::{backend_labels, emit_json, AnyBackend, BackendChoice};
use crate::backend::Backend;
use crate::camera::{Extrinsic, Intrinsics};
use crate::error::{Error, Result};
use crate::pipeline::{Detections, Detector, DetectorOptions};
use crate::weights::Weights;
use crate::workspace::WorkspacePrior;
use crate::{image_io, overlay};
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
    /// Segmentation model and thresholds.
    #[command(flatten)]
    pub seg: SegOptions,
    /// Grasp network weights (SS-GD or GR-ConvNet).
    #[arg(long, default_value = "weights/ssgd_grasp.safetensors")]
    pub grasp_weights: PathBuf,
    /// The support-plane workspace prior.
    #[command(flatten)]
    pub workspace: WorkspaceArgs,
    /// Where to run.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// Side of the per-object grasp crops (a multiple of 8).
    #[arg(long, default_value_t = 224)]
    pub crop_size: usize,
    /// Closing width as a fraction of the opening width.
    #[arg(long, default_value_t = crate::grasp::DEFAULT_LAMBDA)]
    pub lambda: f32,
    /// Write the JSON result here instead of stdout.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write a PNG with the masks, each grasp's pre-grasp box, closing-width line and rank.
    #[arg(long)]
    pub overlay: Option<PathBuf>,
    /// Write the intermediate tensors as .npy files here.
    #[arg(long)]
    pub dump_dir: Option<PathBuf>,
}

/// The workspace prior's options, shared by `detect` and `eval real`.
#[derive(clap::Args, Clone)]
pub struct WorkspaceArgs {
    /// Keep every detection: no support-plane fit, no dropping of flat detections (table texture,
    /// shadows, the floor) or of those whose foot lies past the table's edge (furniture, people).
    #[arg(long)]
    pub no_workspace_prior: bool,
    /// Do not add, as objects, the raised patches of the depth on the support surface that no
    /// detection covers (objects the segmentation missed; their grasps have "source": "depth").
    #[arg(long)]
    pub no_depth_objects: bool,
    /// Workspace mask image of the frame's size (non-zero = workspace, as GraspNet's
    /// workspace_mask.png): detections with less than half of their pixels inside are dropped.
    #[arg(long)]
    pub workspace: Option<PathBuf>,
    /// RANSAC inlier distance of the support-plane fit, metres.
    #[arg(long, default_value_t = 0.008)]
    pub plane_tolerance: f64,
    /// Height above the support plane from which a pixel belongs to an object, metres; a
    /// detection needs half of its pixels with depth above it.
    #[arg(long, default_value_t = 0.012)]
    pub min_height: f64,
}

impl WorkspaceArgs {
    /// The prior these options describe, the workspace mask read at `width x height`.
    pub fn prior(&self, width: usize, height: usize) -> Result<WorkspacePrior> {
        for (name, v) in [("--plane-tolerance", self.plane_tolerance), ("--min-height", self.min_height)] {
            if !(v.is_finite() && v > 0.0 && v < 1.0) {
                return Err(Error::Input(format!("{name} {v} must be in (0, 1) metres")));
            }
        }
        let mask = self.workspace.as_deref().map(|p| image_io::read_mask(p, width, height).map(|m| m.data)).transpose()?;
        Ok(WorkspacePrior { enabled: !self.no_workspace_prior, plane_tolerance_m: self.plane_tolerance, min_height_m: self.min_height, mask, depth_objects: !self.no_depth_objects, ..WorkspacePrior::default() })
    }
}

/// The JSON of a detection result (DESIGN.md's contract).
pub fn detections_json(d: &Detections, backend: &str, adapter: &str, w: usize, h: usize) -> serde_json::Value {
    let timings: serde_json::Map<String, serde_json::Value> = d.timings_ms.iter().map(|(k, v)| (k.clone(), json!(v))).collect();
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
        "timings_ms": timings,
        "grasps": grasps,
    })
}

fn run_on<B: Backend>(b: B, seg: &Weights, grasp: &Weights, opts: DetectorOptions, frame: &crate::frame::RgbdFrame) -> Result<(Detections, (&'static str, String))> {
    let labels = backend_labels(&b);
    let detector = Detector::new(b, seg, grasp, opts)?;
    Ok((detector.detect(frame)?, labels))
}

/// Runs `ssgd detect`.
pub fn run(a: &DetectArgs) -> Result<()> {
    check_lambda(a.lambda)?;
    let frame = a.frame.load()?;
    let camera = a.camera.as_deref().map(Intrinsics::load).transpose()?;
    if let Some(c) = &camera {
        if (c.width, c.height) != (frame.width, frame.height) {
            return Err(Error::Input(format!("camera intrinsics are for {} x {}, the image is {} x {}", c.width, c.height, frame.width, frame.height)));
        }
    }
    let extrinsic = a.extrinsic.as_deref().map(Extrinsic::load).transpose()?.unwrap_or_default();
    let seg = Weights::open(crate::weights::existing(&a.seg.seg_weights)?)?;
    let grasp = Weights::open(crate::weights::existing(&a.grasp_weights)?)?;
    let workspace = a.workspace.prior(frame.width, frame.height)?;
    let opts = DetectorOptions { seg: a.seg.config(&seg)?, workspace, crop_size: a.crop_size, lambda: a.lambda, camera, extrinsic, keep_tensors: a.dump_dir.is_some(), ..Default::default() };
    let any = AnyBackend::select(a.backend)?;
    let (d, (backend, adapter)) = match any {
        AnyBackend::Cpu(b) => run_on(b, &seg, &grasp, opts, &frame)?,
        AnyBackend::Gpu(b) => run_on(*b, &seg, &grasp, opts, &frame)?,
    };
    if let Some(dir) = &a.dump_dir {
        let refs: Vec<(&str, &crate::Tensor)> = d.tensors.iter().map(|(n, t)| (n.as_str(), t)).collect();
        dump(dir, &refs)?;
    }
    if let Some(path) = &a.overlay {
        image_io::write_png(path, &overlay::detections(&frame, &d, a.seg.mask_thresh))?;
    }
    emit_json(&detections_json(&d, backend, &adapter, frame.width, frame.height), a.json.as_deref())
}
