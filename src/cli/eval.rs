//! `ssgd eval`: the grasp rectangle metric on a dataset, and mask AP50 / mean IoU of the
//! segmentation on COCO annotations.

use super::{backend_labels, emit_json, AnyBackend, BackendChoice};
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::frame::{fill_depth_holes, Mask};
use crate::grasp::stage::GraspStage;
use crate::metrics::{grasp_correct, MaskMetrics, Rect};
use crate::models::segmentation::SegmentationModel;
use crate::models::GraspNetwork;
use crate::weights::Weights;
use crate::{image_io, with_backend};
use clap::{Subcommand, ValueEnum};
use serde_json::json;
use std::path::{Path, PathBuf};

/// What to evaluate.
#[derive(Subcommand)]
pub enum EvalCommand {
    /// The rectangle metric (angle within 30 degrees, IoU above 0.25) of one grasp per object.
    Grasp(GraspEvalArgs),
    /// Mask AP50 and mean IoU of the segmentation against COCO annotations.
    Seg(SegEvalArgs),
}

/// Dataset layouts for `eval grasp`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DatasetKind {
    /// `tools/gen_scenes.py` output: scene folders with rgb.png, depth.png, mask.png, grasps.json.
    Ssgd,
}

/// Arguments of `ssgd eval grasp`.
#[derive(clap::Args)]
pub struct GraspEvalArgs {
    /// Dataset layout.
    #[arg(long, value_enum, default_value_t = DatasetKind::Ssgd)]
    pub dataset: DatasetKind,
    /// Dataset folder.
    pub path: PathBuf,
    /// Grasp network weights.
    #[arg(long, default_value = "weights/ssgd_grasp.safetensors")]
    pub weights: PathBuf,
    /// Where to run.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// Write the JSON summary here instead of stdout.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Arguments of `ssgd eval seg`.
#[derive(clap::Args)]
pub struct SegEvalArgs {
    /// COCO annotations (uncompressed RLE masks).
    #[arg(long)]
    pub coco: PathBuf,
    /// Folder the annotations' file names are relative to.
    #[arg(long)]
    pub images: PathBuf,
    /// Segmentation weights.
    #[arg(long, default_value = "weights/ssgd_seg.safetensors")]
    pub seg_weights: PathBuf,
    /// Where to run.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// Write the JSON summary here instead of stdout.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

fn progress(label: &str, i: usize, n: usize) {
    let filled = (i * 30) / n.max(1);
    eprint!("\r{label} [{}{}] {i}/{n}", "#".repeat(filled), ".".repeat(30 - filled));
    if i == n {
        eprintln!();
    }
}

fn scenes(root: &Path) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root)
        .map_err(|e| Error::io(root, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("grasps.json").is_file())
        .collect();
    v.sort();
    if v.is_empty() {
        return Err(Error::Input(format!("{} holds no scene folders with grasps.json", root.display())));
    }
    Ok(v)
}

fn eval_grasp_on<B: Backend>(b: &B, a: &GraspEvalArgs, w: &Weights) -> Result<serde_json::Value> {
    let stage = GraspStage::new(GraspNetwork::load(b, w, None)?);
    let list = scenes(&a.path)?;
    let (mut correct, mut total) = (0usize, 0usize);
    for (i, dir) in list.iter().enumerate() {
        let mut frame = super::grasp::load_frame(&dir.join("rgb.png"), &dir.join("depth.png"), 0.001)?;
        fill_depth_holes(&mut frame.depth, frame.width, frame.height)?;
        let inst = image_io::read_ids(&dir.join("mask.png"), frame.width, frame.height)?;
        let truth: Vec<serde_json::Value> = serde_json::from_str(&std::fs::read_to_string(dir.join("grasps.json")).map_err(|e| Error::io(dir.join("grasps.json"), e))?)
            .map_err(|e| Error::Input(format!("{}: {e}", dir.join("grasps.json").display())))?;
        let ids: Vec<u32> = truth.iter().filter_map(|t| t["object"].as_u64().map(|v| v as u32)).collect();
        let masks: Vec<Mask> = ids.iter().map(|&k| Mask { width: frame.width, height: frame.height, data: inst.iter().map(|&v| v == k).collect() }).collect();
        let run = stage.per_object(b, &frame, &masks)?;
        for g in &run.grasps {
            let t = &truth[g.object];
            let f = |k: &str| t[k].as_f64().unwrap_or(0.0) as f32;
            let gt = Rect { x: f("x"), y: f("y"), angle: f("angle_rad"), length: f("width_open_px"), width: f("jaw_px") };
            let pred = Rect { x: g.grasp.x, y: g.grasp.y, angle: g.grasp.angle, length: g.grasp.width_open, width: g.grasp.jaw };
            correct += grasp_correct(&pred, &[gt]) as usize;
        }
        total += masks.len();
        progress("eval grasp", i + 1, list.len());
    }
    let (backend, adapter) = backend_labels(b);
    Ok(json!({ "metric": "rectangle (angle < 30 deg, IoU > 0.25)", "dataset": a.path, "scenes": list.len(), "objects": total,
               "correct": correct, "accuracy": correct as f64 / total.max(1) as f64, "backend": backend, "adapter": adapter }))
}

/// Decodes a COCO uncompressed RLE (column-major counts starting with zeros) to a row-major mask.
pub fn decode_rle(counts: &[u64], h: usize, w: usize) -> Result<Vec<bool>> {
    let mut col_major = Vec::with_capacity(h * w);
    for (i, &c) in counts.iter().enumerate() {
        col_major.extend(std::iter::repeat_n(i % 2 == 1, c as usize));
    }
    if col_major.len() != h * w {
        return Err(Error::Input(format!("RLE covers {} pixels, the image {h} x {w}", col_major.len())));
    }
    Ok((0..h * w).map(|i| col_major[(i % w) * h + i / w]).collect())
}

fn eval_seg_on<B: Backend>(b: &B, a: &SegEvalArgs, w: &Weights) -> Result<serde_json::Value> {
    let cfg = super::segment::SegOptions::evaluation(a.seg_weights.clone()).config(w)?;
    let model = SegmentationModel::load(b, w, cfg)?;
    let coco: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&a.coco).map_err(|e| Error::io(&a.coco, e))?)
        .map_err(|e| Error::Input(format!("{}: {e}", a.coco.display())))?;
    let images = coco["images"].as_array().ok_or_else(|| Error::Input(format!("{}: no images list", a.coco.display())))?;
    let anns = coco["annotations"].as_array().cloned().unwrap_or_default();
    let mut m = MaskMetrics::default();
    for (i, img) in images.iter().enumerate() {
        let path = a.images.join(img["file_name"].as_str().unwrap_or(""));
        let (wd, h, rgb) = image_io::read_rgb(&path)?;
        let out = model.forward(b, &crate::frame::image_tensor(wd, h, &rgb), false)?;
        let preds: Vec<(f32, Vec<bool>)> = out.detections.iter().map(|d| (d.score, d.mask_prob.iter().map(|&p| p > 0.5).collect())).collect();
        let truth: Vec<Vec<bool>> = anns
            .iter()
            .filter(|x| x["image_id"] == img["id"])
            .map(|x| decode_rle(&x["segmentation"]["counts"].as_array().map(|c| c.iter().filter_map(|v| v.as_u64()).collect::<Vec<_>>()).unwrap_or_default(), h, wd))
            .collect::<Result<_>>()?;
        m.add(&preds, &truth);
        progress("eval seg", i + 1, images.len());
    }
    let (backend, adapter) = backend_labels(b);
    Ok(json!({ "images": images.len(), "objects": m.objects(), "mask_ap50": m.ap50(), "mean_iou": m.mean_iou(), "backend": backend, "adapter": adapter }))
}

/// Runs `ssgd eval`.
pub fn run(c: &EvalCommand) -> Result<()> {
    match c {
        EvalCommand::Grasp(a) => {
            let w = Weights::open(crate::weights::existing(&a.weights)?)?;
            let any = AnyBackend::select(a.backend)?;
            let v = with_backend!(&any, b => eval_grasp_on(b, a, &w)?);
            emit_json(&v, a.json.as_deref())
        }
        EvalCommand::Seg(a) => {
            let w = Weights::open(crate::weights::existing(&a.seg_weights)?)?;
            let any = AnyBackend::select(a.backend)?;
            let v = with_backend!(&any, b => eval_seg_on(b, a, &w)?);
            emit_json(&v, a.json.as_deref())
        }
    }
}
