//! `ssgd segment`: class-agnostic instance segmentation of an RGB image.

use super::{backend_labels, emit_json, AnyBackend, BackendChoice};
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::models::segmentation::{SegConfig, SegOutput, SegmentationModel};
use crate::weights::Weights;
use crate::{image_io, overlay, with_backend, Tensor};
use serde_json::json;
use std::path::{Path, PathBuf};

/// Segmentation thresholds shared by `segment` and `detect`.
#[derive(clap::Args, Clone)]
pub struct SegOptions {
    /// Segmentation weights (safetensors, the reference model's state_dict keys).
    #[arg(long, default_value = "weights/ssgd_seg.safetensors")]
    pub seg_weights: PathBuf,
    /// Resize so that the shorter side is this (unless the longer would pass --max-size);
    /// default: the weights' `ssgd.config` min_size, else torchvision's 800.
    #[arg(long)]
    pub min_size: Option<usize>,
    /// Longest side after resizing; default: the weights' `ssgd.config` max_size, else 1333.
    #[arg(long)]
    pub max_size: Option<usize>,
    /// Detection score threshold; default: the weights' `ssgd.config` score_thresh, else
    /// torchvision's 0.05.
    #[arg(long)]
    pub score_thresh: Option<f32>,
    /// Detection NMS IoU threshold.
    #[arg(long, default_value_t = 0.5)]
    pub nms_thresh: f32,
    /// Maximum detections per image.
    #[arg(long, default_value_t = 100)]
    pub detections: usize,
    /// Mask probability threshold.
    #[arg(long, default_value_t = 0.5)]
    pub mask_thresh: f32,
}

impl SegOptions {
    /// torchvision's evaluation thresholds (score 0.05, NMS 0.5, 100 detections, masks at 0.5)
    /// with the sizes the weights were trained at.
    pub fn evaluation(seg_weights: PathBuf) -> Self {
        SegOptions { seg_weights, min_size: None, max_size: None, score_thresh: Some(0.05), nms_thresh: 0.5, detections: 100, mask_thresh: 0.5 }
    }

    /// The model configuration these options describe, sizes defaulting to those the weights
    /// were trained at (`ssgd.config` metadata).
    pub fn config(&self, weights: &Weights) -> Result<SegConfig> {
        let trained = weights.config();
        let from_meta = |k: &str| trained.as_ref().and_then(|c| c[k].as_u64()).map(|v| v as usize);
        let min_size = self.min_size.or_else(|| from_meta("min_size")).unwrap_or(800);
        let max_size = self.max_size.or_else(|| from_meta("max_size")).unwrap_or(1333);
        let score_thresh = self.score_thresh.or_else(|| trained.as_ref().and_then(|c| c["score_thresh"].as_f64()).map(|v| v as f32)).unwrap_or(0.05);
        if min_size == 0 || max_size == 0 {
            return Err(Error::Input("--min-size and --max-size must be positive".into()));
        }
        for (name, v) in [("--score-thresh", score_thresh), ("--nms-thresh", self.nms_thresh), ("--mask-thresh", self.mask_thresh)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(Error::Input(format!("{name} {v} must be in [0, 1]")));
            }
        }
        Ok(SegConfig {
            min_size,
            max_size,
            box_score_thresh: score_thresh,
            box_nms_thresh: self.nms_thresh,
            detections_per_img: self.detections,
            mask_thresh: self.mask_thresh,
            ..SegConfig::default()
        })
    }
}

/// Arguments of `ssgd segment`.
#[derive(clap::Args)]
pub struct SegmentArgs {
    /// RGB image (PNG or JPEG).
    #[arg(long)]
    pub rgb: PathBuf,
    /// Model and thresholds.
    #[command(flatten)]
    pub seg: SegOptions,
    /// Where to run.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// Write the JSON result here instead of stdout.
    #[arg(long)]
    pub json: Option<PathBuf>,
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
    super::grasp::dump(dir, &refs)
}

fn run_on<B: Backend>(b: &B, a: &SegmentArgs, w: &Weights, image: &Tensor) -> Result<SegOutput> {
    let model = SegmentationModel::load(b, w, a.seg.config(w)?)?;
    model.forward(b, image, a.dump_dir.is_some())
}

/// Runs `ssgd segment`.
pub fn run(a: &SegmentArgs) -> Result<()> {
    let (w, h, rgb) = image_io::read_rgb(&a.rgb)?;
    let weights = Weights::open(crate::weights::existing(&a.seg.seg_weights)?)?;
    let image = crate::frame::image_tensor(w, h, &rgb);
    let any = AnyBackend::select(a.backend)?;
    let (out, (backend, adapter)) = with_backend!(&any, b => (run_on(b, a, &weights, &image)?, backend_labels(b)));
    if let Some(dir) = &a.dump_dir {
        dump_segmentation(dir, &out, h, w)?;
    }
    let thresh = a.seg.mask_thresh;
    if let Some(path) = &a.overlay {
        let frame = crate::frame::RgbdFrame::new(w, h, rgb.clone(), vec![1.0; w * h])?;
        let mut img = overlay::base(&frame);
        for (i, d) in out.detections.iter().enumerate() {
            let m: Vec<bool> = d.mask_prob.iter().map(|&p| p > thresh).collect();
            overlay::tint(&mut img, &m, overlay::colour(i), 0.5);
        }
        image_io::write_png(path, &img)?;
    }
    let objects: Vec<serde_json::Value> = out
        .detections
        .iter()
        .enumerate()
        .map(|(i, d)| json!({ "object": i, "bbox": d.bbox, "score": d.score, "mask_area": d.mask_prob.iter().filter(|&&p| p > thresh).count() }))
        .collect();
    let timings: serde_json::Map<String, serde_json::Value> = out.timings_ms.iter().map(|(k, v)| (k.to_string(), json!(v))).collect();
    emit_json(&json!({ "backend": backend, "adapter": adapter, "image": { "width": w, "height": h }, "timings_ms": timings, "objects": objects }), a.json.as_deref())
}
