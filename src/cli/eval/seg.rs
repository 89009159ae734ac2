//! `ssgd eval seg`: mask AP50 and mean IoU of the segmentation against COCO annotations or
//! GraspNet-1Billion's instance labels (RGB-D weights read the depth file beside each image, in
//! millimetres).

use crate::backend::choice::backend_labels;
use crate::backend::Backend;
use crate::cli::args::{BackendArgs, JsonArgs, SegOptions, SegWeightsArgs};
use crate::cli::{emit_json, progress};
use crate::core::error::{Error, Result};
use crate::eval::datasets::{self, SegImages};
use crate::eval::metrics::MaskMetrics;
use crate::frame::fill_depth_holes;
use crate::io::image;
use crate::models::segmentation::{SegInput, SegmentationModel};
use crate::weights::Weights;
use crate::with_backend;
use serde_json::json;
use std::path::PathBuf;

/// Arguments of `ssgd eval seg`.
#[derive(clap::Args)]
pub struct SegEvalArgs {
    /// COCO annotations (uncompressed RLE masks); needs --images.
    #[arg(long, required_unless_present = "graspnet", conflicts_with = "graspnet", requires = "images")]
    pub coco: Option<PathBuf>,
    /// Folder the annotations' file names are relative to.
    #[arg(long)]
    pub images: Option<PathBuf>,
    /// GraspNet-1Billion scenes folder (`scene_*/CAMERA/rgb/*.png` and `label/*.png` instance
    /// ids), instead of --coco.
    #[arg(long)]
    pub graspnet: Option<PathBuf>,
    /// GraspNet camera folder.
    #[arg(long, default_value = "realsense")]
    pub camera: String,
    /// Segmentation weights.
    #[command(flatten)]
    pub seg_weights: SegWeightsArgs,
    /// Where to run.
    #[command(flatten)]
    pub backend: BackendArgs,
    /// Where the JSON goes.
    #[command(flatten)]
    pub out: JsonArgs,
}

fn eval_seg_on<B: Backend>(b: &B, a: &SegEvalArgs, w: &Weights) -> Result<serde_json::Value> {
    let cfg = SegOptions::evaluation().config(w)?;
    let model = SegmentationModel::load(b, w, cfg)?;
    let set = match (&a.graspnet, &a.coco, &a.images) {
        (Some(dir), _, _) => SegImages::GraspNet(datasets::graspnet_samples(dir, &a.camera)?),
        (None, Some(path), Some(root)) => SegImages::coco(path, root)?,
        _ => return Err(Error::Input("give --coco ANN.json with --images DIR, or --graspnet SCENES_DIR".into())),
    };
    let mut m = MaskMetrics::default();
    for i in 0..set.len() {
        let (wd, h, rgb, truth) = set.get(i)?;
        let depth = match model.input() {
            SegInput::Rgb => None,
            SegInput::Rgbd => {
                let mut d = image::read_depth_of(&set.depth_path(i)?, 0.001, (wd, h), &set.rgb_path(i))?;
                fill_depth_holes(&mut d, wd, h)?;
                Some(d)
            }
        };
        let out = model.forward(b, &model.image(wd, h, &rgb, depth.as_deref())?, false)?;
        let preds: Vec<(f32, Vec<bool>)> =
            out.detections.iter().map(|d| (d.score, d.mask_prob.iter().map(|&p| p > 0.5).collect())).collect();
        m.add(&preds, &truth);
        progress("eval seg", i + 1, set.len());
    }
    let (backend, adapter) = backend_labels(b);
    let source = if a.graspnet.is_some() { "graspnet" } else { "coco" };
    Ok(
        json!({ "dataset": source, "images": set.len(), "objects": m.objects(), "mask_ap50": m.ap50(), "mean_iou": m.mean_iou(), "backend": backend, "adapter": adapter }),
    )
}

/// Runs `ssgd eval seg`.
pub fn run(a: &SegEvalArgs) -> Result<()> {
    let w = a.seg_weights.open()?;
    let any = a.backend.select()?;
    let v = with_backend!(&any, b => eval_seg_on(b, a, &w)?);
    emit_json(&v, a.out.json.as_deref())
}
