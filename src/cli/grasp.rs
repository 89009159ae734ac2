//! `ssgd grasp`: the grasp stage alone on an RGB-D image, with optional object masks.

use super::{backend_labels, emit_json, AnyBackend, BackendChoice};
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::frame::{fill_depth_holes, Mask, RgbdFrame};
use crate::grasp::stage::{GraspRun, GraspStage};
use crate::models::{GraspArch, GraspNetwork};
use crate::weights::Weights;
use crate::{image_io, overlay, with_backend};
use clap::ValueEnum;
use serde_json::json;
use std::path::{Path, PathBuf};

/// Grasp network architecture named on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ModelChoice {
    /// The SS-GD grasp network (Mask-D input).
    Ssgd,
    /// GR-ConvNet grconvnet3 (RGB-D input).
    Grconvnet,
}

/// The RGB-D input files of `grasp` and `detect`.
#[derive(clap::Args)]
pub struct FrameArgs {
    /// RGB image (PNG or JPEG).
    #[arg(long)]
    pub rgb: PathBuf,
    /// Depth: 16-bit PNG (units of --depth-scale metres), float32 TIFF or .npy in metres.
    #[arg(long)]
    pub depth: PathBuf,
    /// Metres per unit of a PNG depth map.
    #[arg(long, default_value_t = 0.001)]
    pub depth_scale: f32,
}

impl FrameArgs {
    /// The frame these files hold (see [`load_frame`]).
    pub fn load(&self) -> Result<RgbdFrame> {
        load_frame(&self.rgb, &self.depth, self.depth_scale)
    }
}

/// Fails unless the closing-width ratio is in (0, 1].
pub fn check_lambda(lambda: f32) -> Result<()> {
    if lambda > 0.0 && lambda <= 1.0 {
        Ok(())
    } else {
        Err(Error::Input(format!("--lambda {lambda} must be in (0, 1]")))
    }
}

/// Arguments of `ssgd grasp`.
#[derive(clap::Args)]
pub struct GraspArgs {
    /// The RGB-D input.
    #[command(flatten)]
    pub frame: FrameArgs,
    /// Grasp network weights (safetensors).
    #[arg(long)]
    pub grasp_weights: PathBuf,
    /// Network architecture; by default the one the weights declare. A mismatch is an error.
    #[arg(long, value_enum)]
    pub model: Option<ModelChoice>,
    /// Object mask images (non-zero = object), one grasp each. Without masks the whole image
    /// goes through the network and GR-ConvNet's peak detection picks the grasps.
    #[arg(long, num_args = 1..)]
    pub mask: Vec<PathBuf>,
    /// Where to run.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// Side of the per-object crops, pixels (a multiple of 8).
    #[arg(long, default_value_t = 224)]
    pub crop_size: usize,
    /// Closing width as a fraction of the opening width.
    #[arg(long, default_value_t = crate::grasp::DEFAULT_LAMBDA)]
    pub lambda: f32,
    /// Grasps to report without masks (peaks, highest first).
    #[arg(long, default_value_t = 1)]
    pub max_grasps: usize,
    /// Write the JSON result here instead of stdout.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write a PNG of the RGB image with each grasp drawn.
    #[arg(long)]
    pub overlay: Option<PathBuf>,
    /// Write the network input, raw maps and decoded maps as .npy files in this folder.
    #[arg(long)]
    pub dump_dir: Option<PathBuf>,
}

/// Reads the RGB and depth files into a frame (depth holes kept), checking that they have the
/// same size and that the depth has at least one valid pixel.
pub fn load_frame(rgb: &Path, depth: &Path, depth_scale: f32) -> Result<RgbdFrame> {
    let (w, h, rgb_data) = image_io::read_rgb(rgb)?;
    let (dw, dh, d) = image_io::read_depth(depth, depth_scale)?;
    if (dw, dh) != (w, h) {
        return Err(Error::Input(format!("RGB {} is {w} x {h} but depth {} is {dw} x {dh}", rgb.display(), depth.display())));
    }
    if !d.iter().any(|v| v.is_finite() && *v > 0.0) {
        return Err(Error::Input(format!("depth {} has no valid pixel (all zero or NaN)", depth.display())));
    }
    RgbdFrame::new(w, h, rgb_data, d)
}

/// Writes `(name, tensor)` pairs as `DIR/name.npy`.
pub fn dump(dir: &Path, tensors: &[(&str, &crate::Tensor)]) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    for (name, t) in tensors {
        crate::io::write_npy(&dir.join(format!("{name}.npy")), t)?;
    }
    Ok(())
}

/// The JSON record of one grasp.
pub fn grasp_json(g: &crate::grasp::stage::ObjectGrasp) -> serde_json::Value {
    let i = &g.grasp;
    json!({
        "object": g.object,
        "bbox": g.bbox,
        "mask_area": g.mask_area,
        "pixel": { "x": i.x, "y": i.y },
        "angle_rad": i.angle,
        "width_open_px": i.width_open,
        "width_close_px": i.width_close,
        "jaw_px": i.jaw,
        "quality": i.quality,
        "rectangle": i.rectangle(),
    })
}

fn run_on<B: Backend>(b: &B, a: &GraspArgs, frame: &RgbdFrame, masks: &[Mask], weights: &Weights) -> Result<(GraspRun, GraspArch)> {
    let expected = a.model.map(|m| match m {
        ModelChoice::Ssgd => GraspArch::Ssgd,
        ModelChoice::Grconvnet => GraspArch::Grconvnet,
    });
    let net = GraspNetwork::load(b, weights, expected)?;
    let arch = net.arch();
    let mut stage = GraspStage::new(net);
    stage.crop_size = a.crop_size;
    stage.lambda = a.lambda;
    let run = if masks.is_empty() { stage.whole_image(b, frame, a.max_grasps)? } else { stage.per_object(b, frame, masks)? };
    Ok((run, arch))
}

/// Runs `ssgd grasp`.
pub fn run(a: &GraspArgs) -> Result<()> {
    check_lambda(a.lambda)?;
    let mut frame = a.frame.load()?;
    let holes = fill_depth_holes(&mut frame.depth, frame.width, frame.height)?;
    let masks = a.mask.iter().map(|p| image_io::read_mask(p, frame.width, frame.height)).collect::<Result<Vec<_>>>()?;
    let weights = Weights::open(crate::weights::existing(&a.grasp_weights)?)?;
    let any = AnyBackend::select(a.backend)?;
    let ((run, arch), (backend, adapter)) = with_backend!(&any, b => (run_on(b, a, &frame, &masks, &weights)?, backend_labels(b)));
    if let Some(dir) = &a.dump_dir {
        dump(dir, &[
            ("grasp.input", &run.input),
            ("grasp.pos", &run.maps[0]),
            ("grasp.cos", &run.maps[1]),
            ("grasp.sin", &run.maps[2]),
            ("grasp.width", &run.maps[3]),
            ("grasp.q", &run.decoded[0]),
            ("grasp.angle", &run.decoded[1]),
            ("grasp.width_px", &run.decoded[2]),
        ])?;
    }
    if let Some(path) = &a.overlay {
        let mut img = overlay::base(&frame);
        for (i, m) in masks.iter().enumerate() {
            overlay::tint(&mut img, &m.data, overlay::colour(i), 0.35);
        }
        for (rank, g) in run.grasps.iter().enumerate() {
            overlay::draw_grasp(&mut img, &g.grasp, rank);
        }
        image_io::write_png(path, &img)?;
    }
    let timings: serde_json::Map<String, serde_json::Value> = run.timings_ms.iter().map(|(k, v)| (k.to_string(), json!(v))).collect();
    let v = json!({
        "backend": backend,
        "adapter": adapter,
        "model": arch,
        "image": { "width": frame.width, "height": frame.height },
        "depth_holes_filled": holes,
        "timings_ms": timings,
        "grasps": run.grasps.iter().map(grasp_json).collect::<Vec<_>>(),
    });
    emit_json(&v, a.json.as_deref())
}
