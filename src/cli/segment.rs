//! `ssgd segment`: class-agnostic instance segmentation of an RGB image (and its depth, for
//! RGB-D weights).

use super::args::{BackendArgs, CameraArgs, DepthScaleArg, JsonArgs, SegOptions, SegWeightsArgs};
use super::{dump, emit_json};
use crate::backend::choice::backend_labels;
use crate::backend::Backend;
use crate::camera::Intrinsics;
use crate::core::error::Result;
use crate::frame::RgbdFrame;
use crate::io::image;
use crate::models::segmentation::{SegOutput, SegmentationModel};
use crate::output::segmentation_json;
use crate::weights::Weights;
use crate::{overlay, with_backend, Tensor};
use std::path::{Path, PathBuf};

/// Arguments of `ssgd segment`.
#[derive(clap::Args)]
pub struct SegmentArgs {
    /// RGB image (PNG or JPEG).
    #[arg(long)]
    pub rgb: PathBuf,
    /// Depth of the same view, for RGB-D segmentation weights (`"input": "rgbd"`; RGB weights
    /// ignore it): 16-bit PNG (units of --depth-scale metres), float32 TIFF or .npy in metres.
    #[arg(long)]
    pub depth: Option<PathBuf>,
    /// Metres per unit of a PNG depth map.
    #[command(flatten)]
    pub depth_scale: DepthScaleArg,
    /// Segmentation weights.
    #[command(flatten)]
    pub seg_weights: SegWeightsArgs,
    /// Segmentation thresholds.
    #[command(flatten)]
    pub seg: SegOptions,
    /// The camera: with `--resize focal`, its focal length sets the scale the image is seen at.
    #[command(flatten)]
    pub camera: CameraArgs,
    /// Where to run.
    #[command(flatten)]
    pub backend: BackendArgs,
    /// Where the JSON goes.
    #[command(flatten)]
    pub out: JsonArgs,
    /// Write a PNG with every mask in its own colour.
    #[arg(long)]
    pub overlay: Option<PathBuf>,
    /// Write the input, FPN maps, proposals, boxes, scores and masks as .npy files here.
    #[arg(long)]
    pub dump_dir: Option<PathBuf>,
}

/// Writes the segmentation tensors of `out` under their module paths.
pub fn dump_segmentation(dir: &Path, out: &SegOutput, h: usize, w: usize) -> Result<()> {
    let k = out.detections.len();
    let boxes = Tensor::new(&[k, 4], out.detections.iter().flat_map(|d| d.bbox).collect())?;
    let scores = Tensor::new(&[k], out.detections.iter().map(|d| d.score).collect())?;
    let masks = Tensor::new(&[k, h, w], out.detections.iter().flat_map(|d| d.mask_prob.iter().cloned()).collect())?;
    let mut named: Vec<(String, &Tensor)> = vec![
        ("transform.input".into(), &out.input),
        ("rpn.proposals".into(), &out.proposals),
        ("roi_heads.boxes".into(), &boxes),
        ("roi_heads.scores".into(), &scores),
        ("roi_heads.masks".into(), &masks),
    ];
    for (i, f) in out.fpn.iter().enumerate() {
        named.push((format!("backbone.fpn.{}", ["0", "1", "2", "3", "pool"][i]), f));
    }
    let refs: Vec<(&str, &Tensor)> = named.iter().map(|(n, t)| (n.as_str(), *t)).collect();
    dump(dir, &refs)
}

fn run_on<B: Backend>(
    b: &B,
    a: &SegmentArgs,
    w: &Weights,
    frame: &RgbdFrame,
    depth: Option<&[f32]>,
    fx: f64,
) -> Result<SegOutput> {
    let model = SegmentationModel::load(b, w, a.seg.config(w)?)?;
    let image = model.image(frame.width, frame.height, &frame.rgb, depth)?;
    Ok(model.forward_keeping_masks(b, &image, Some(fx), a.dump_dir.is_some())?.0)
}

/// Runs `ssgd segment`.
pub fn run(a: &SegmentArgs) -> Result<()> {
    let weights = a.seg_weights.open()?;
    let (frame, depth) = match &a.depth {
        Some(path) => {
            let frame = image::read_frame(&a.rgb, path, a.depth_scale.depth_scale)?;
            let filled = frame.filled_depth()?.0;
            (frame, Some(filled))
        }
        None => {
            let (w, h, rgb) = image::read_rgb(&a.rgb)?;
            (RgbdFrame::new(w, h, rgb, vec![1.0; w * h])?, None)
        }
    };
    let (w, h) = (frame.width, frame.height);
    let camera = a.camera.load()?.unwrap_or_else(|| Intrinsics::default_for(w, h));
    camera.check_size(w, h)?;
    let any = a.backend.select()?;
    let (out, (backend, adapter)) =
        with_backend!(&any, b => (run_on(b, a, &weights, &frame, depth.as_deref(), camera.fx)?, backend_labels(b)));
    if let Some(dir) = &a.dump_dir {
        dump_segmentation(dir, &out, h, w)?;
    }
    let thresh = a.seg.mask_thresh;
    if let Some(path) = &a.overlay {
        let mut img = overlay::base(&frame);
        for (i, d) in out.detections.iter().enumerate() {
            let m: Vec<bool> = d.mask_prob.iter().map(|&p| p > thresh).collect();
            overlay::tint(&mut img, &m, overlay::colour(i), 0.5);
        }
        image::write_png(path, &img)?;
    }
    emit_json(&segmentation_json(&out, thresh, backend, &adapter, w, h), a.out.json.as_deref())
}
