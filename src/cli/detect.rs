//! `ssgd detect`: the full cascade on an RGB-D frame.

use super::grasp::{check_lambda, dump, FrameArgs};
use super::segment::SegOptions;
use super::{backend_labels, emit_json, AnyBackend, BackendChoice};
use crate::backend::Backend;
use crate::camera::{Extrinsic, Intrinsics};
use crate::error::{Error, Result};
use crate::pipeline::{Detections, Detector, DetectorOptions};
use crate::weights::Weights;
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

/// The JSON of a detection result (DESIGN.md's contract).
pub fn detections_json(d: &Detections, backend: &str, adapter: &str, w: usize, h: usize) -> serde_json::Value {
    let timings: serde_json::Map<String, serde_json::Value> = d.timings_ms.iter().map(|(k, v)| (k.clone(), json!(v))).collect();
    let grasps: Vec<serde_json::Value> = d
        .grasps
        .iter()
        .map(|g| {
            json!({
                "object": g.object,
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
    let opts = DetectorOptions { seg: a.seg.config(&seg)?, crop_size: a.crop_size, lambda: a.lambda, camera, extrinsic, keep_tensors: a.dump_dir.is_some(), ..Default::default() };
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
        let mut img = overlay::base(&frame);
        for (i, o) in d.objects.iter().enumerate() {
            let m: Vec<bool> = o.mask_prob.iter().map(|&p| p > a.seg.mask_thresh).collect();
            overlay::tint(&mut img, &m, overlay::colour(i), 0.35);
        }
        for (rank, g) in d.grasps.iter().enumerate() {
            overlay::draw_grasp(&mut img, &g.image, rank);
        }
        image_io::write_png(path, &img)?;
    }
    emit_json(&detections_json(&d, backend, &adapter, frame.width, frame.height), a.json.as_deref())
}
