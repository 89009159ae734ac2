//! `ssgd eval`: the grasp rectangle metric on a dataset, and mask AP50 / mean IoU of the
//! segmentation on COCO annotations.

use super::{backend_labels, emit_json, AnyBackend, BackendChoice};
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::frame::{fill_depth_holes, Mask};
use crate::grasp::stage::GraspStage;
use crate::datasets::{self, GraspSample};
use crate::frame::RgbdFrame;
use crate::metrics::{grasp_correct, GraspPolygon, MaskMetrics, Rect};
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
    /// Mask AP50 and mean IoU of the segmentation against COCO annotations or GraspNet labels.
    Seg(SegEvalArgs),
    /// The full cascade on generated scenes: does every visible object get one grasp, on it?
    Detect(super::eval_detect::DetectEvalArgs),
    /// The full cascade on real frames with hand-labelled objects (`../shared/real_frames`
    /// layout): objects grasped, stray grasps, second grasps, per frame and in total.
    Real(super::eval_real::RealEvalArgs),
}

/// Dataset layouts for `eval grasp`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DatasetKind {
    /// `tools/gen_scenes.py` output: scene folders with rgb.png, depth.png, mask.png, grasps.json;
    /// one grasp per ground-truth object mask (SS-GD's cascade with true masks).
    Ssgd,
    /// The Cornell grasp dataset (`pcdNNNNr.png`, `pcdNNNNd.tiff`, `pcdNNNNcpos.txt`, in any
    /// folders below PATH): GR-ConvNet's protocol, the 224 crop around the rectangles' mean
    /// point, the best peak as the grasp.
    Cornell,
    /// The Jacquard dataset (`*_RGB.png`, `*_perfect_depth.tiff`, `*_grasps.txt`): GR-ConvNet's
    /// protocol, the whole image resized to 224 (area averaging), the best peak as the grasp.
    Jacquard,
}

/// Arguments of `ssgd eval grasp`.
#[derive(clap::Args)]
pub struct GraspEvalArgs {
    /// Dataset layout.
    #[arg(long, value_enum, default_value_t = DatasetKind::Ssgd)]
    pub dataset: DatasetKind,
    /// Dataset folder (searched recursively for Cornell and Jacquard samples).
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
    #[arg(long, default_value = "weights/ssgd_seg.safetensors")]
    pub seg_weights: PathBuf,
    /// Where to run.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// Write the JSON summary here instead of stdout.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// A progress bar on stderr: `i` of `n` done.
pub(super) fn progress(label: &str, i: usize, n: usize) {
    let filled = (i * 30) / n.max(1);
    eprint!("\r{label} [{}{}] {i}/{n}", "#".repeat(filled), ".".repeat(30 - filled));
    if i == n {
        eprintln!();
    }
}

/// The scene folders (with grasps.json) of a `tools/gen_scenes.py` dataset, sorted.
pub(super) fn scenes(root: &Path) -> Result<Vec<PathBuf>> {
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

/// A scene's grasp labels (grasps.json): (object id in mask.png, rectangle).
pub(super) fn read_labels(dir: &Path) -> Result<Vec<(u32, Rect)>> {
    let path = dir.join("grasps.json");
    let truth: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?).map_err(|e| Error::Input(format!("{}: {e}", path.display())))?;
    truth
        .iter()
        .map(|t| {
            let f = |k: &str| t[k].as_f64().map(|v| v as f32).ok_or_else(|| Error::Input(format!("{}: a label without a numeric {k:?}", path.display())));
            let id = t["object"].as_u64().ok_or_else(|| Error::Input(format!("{}: a label without an object id", path.display())))?;
            Ok((id as u32, Rect { x: f("x")?, y: f("y")?, angle: f("angle_rad")?, length: f("width_open_px")?, width: f("jaw_px")? }))
        })
        .collect()
}

fn eval_grasp_on<B: Backend>(b: &B, a: &GraspEvalArgs, w: &Weights) -> Result<serde_json::Value> {
    let stage = GraspStage::new(GraspNetwork::load(b, w, None)?);
    let list = scenes(&a.path)?;
    let (mut correct, mut total) = (0usize, 0usize);
    for (i, dir) in list.iter().enumerate() {
        let mut frame = super::grasp::load_frame(&dir.join("rgb.png"), &dir.join("depth.png"), 0.001)?;
        fill_depth_holes(&mut frame.depth, frame.width, frame.height)?;
        let inst = image_io::read_ids(&dir.join("mask.png"), frame.width, frame.height)?;
        let truth = read_labels(dir)?;
        let masks: Vec<Mask> = truth.iter().map(|&(k, _)| Mask { width: frame.width, height: frame.height, data: inst.iter().map(|&v| v == k).collect() }).collect();
        let run = stage.per_object(b, &frame, &masks)?;
        for g in &run.grasps {
            correct += grasp_correct(&Rect::from(&g.grasp), &[GraspPolygon::from(&truth[g.object].1)]) as usize;
        }
        total += masks.len();
        progress("eval grasp", i + 1, list.len());
    }
    let (backend, adapter) = backend_labels(b);
    Ok(json!({ "metric": "rectangle (angle < 30 deg, IoU > 0.25)", "dataset": a.path, "scenes": list.len(), "objects": total,
               "correct": correct, "accuracy": correct as f64 / total.max(1) as f64, "backend": backend, "adapter": adapter }))
}

/// The `size x size` window at (left, top) of a frame.
fn window(f: &RgbdFrame, left: usize, top: usize, size: usize) -> Result<RgbdFrame> {
    let rgb = (top..top + size).flat_map(|r| f.rgb[(r * f.width + left) * 3..(r * f.width + left + size) * 3].to_vec()).collect();
    let depth = (top..top + size).flat_map(|r| f.depth[r * f.width + left..r * f.width + left + size].to_vec()).collect();
    RgbdFrame::new(size, size, rgb, depth)
}

/// The frame resized to `size x size` by area averaging.
fn resize_area(f: &RgbdFrame, size: usize) -> Result<RgbdFrame> {
    let (sx, sy) = (f.width as f64 / size as f64, f.height as f64 / size as f64);
    let mut rgb = Vec::with_capacity(size * size * 3);
    let mut depth = Vec::with_capacity(size * size);
    for r in 0..size {
        let (y0, y1) = ((r as f64 * sy) as usize, (((r + 1) as f64 * sy).ceil() as usize).min(f.height));
        for c in 0..size {
            let (x0, x1) = ((c as f64 * sx) as usize, (((c + 1) as f64 * sx).ceil() as usize).min(f.width));
            let mut acc = [0.0f64; 4];
            for y in y0..y1 {
                for x in x0..x1 {
                    let i = y * f.width + x;
                    (0..3).for_each(|k| acc[k] += f.rgb[i * 3 + k] as f64);
                    acc[3] += f.depth[i] as f64;
                }
            }
            let n = ((y1 - y0) * (x1 - x0)).max(1) as f64;
            rgb.extend((0..3).map(|k| (acc[k] / n).round() as u8));
            depth.push((acc[3] / n) as f32);
        }
    }
    RgbdFrame::new(size, size, rgb, depth)
}

/// One Cornell or Jacquard sample as the network sees it: the frame and the ground truth in its
/// coordinates.
fn rect_sample(kind: DatasetKind, s: &GraspSample, size: usize) -> Result<(RgbdFrame, Vec<GraspPolygon>)> {
    let (w, h, rgb) = image_io::read_rgb(&s.rgb)?;
    let (dw, dh, mut depth) = image_io::read_depth(&s.depth, 1.0)?;
    if (dw, dh) != (w, h) {
        return Err(Error::Input(format!("{}: depth is {dw} x {dh}, the RGB image {w} x {h}", s.name)));
    }
    if depth.iter().any(|v| !v.is_finite()) {
        fill_depth_holes(&mut depth, w, h)?;
    }
    let frame = RgbdFrame::new(w, h, rgb, depth)?;
    if w < size || h < size {
        return Err(Error::Input(format!("{}: the image is {w} x {h}, smaller than the {size} crop", s.name)));
    }
    match kind {
        DatasetKind::Cornell => {
            let rects = datasets::read_cornell_rects(&s.rects)?;
            let (left, top) = datasets::cornell_crop(&rects, w, h, size);
            Ok((window(&frame, left, top, size)?, rects.iter().map(|r| r.offset(-(left as f64), -(top as f64))).collect()))
        }
        _ => Ok((resize_area(&frame, size)?, datasets::read_jacquard_rects(&s.rects, size as f64 / w as f64)?)),
    }
}

fn eval_rect_dataset_on<B: Backend>(b: &B, a: &GraspEvalArgs, w: &Weights) -> Result<serde_json::Value> {
    let stage = GraspStage::new(GraspNetwork::load(b, w, None)?);
    let list = if a.dataset == DatasetKind::Cornell { datasets::cornell_samples(&a.path)? } else { datasets::jacquard_samples(&a.path)? };
    let (mut correct, mut with_truth) = (0usize, 0usize);
    let mut per_sample = Vec::new();
    for (i, s) in list.iter().enumerate() {
        let (frame, truth) = rect_sample(a.dataset, s, stage.crop_size)?;
        let run = stage.whole_image(b, &frame, 1)?;
        let best = run.grasps.first().map(|g| Rect::from(&g.grasp));
        let ok = !truth.is_empty() && best.is_some_and(|p| grasp_correct(&p, &truth));
        with_truth += !truth.is_empty() as usize;
        correct += ok as usize;
        per_sample.push(json!({ "sample": s.name, "rectangles": truth.len(), "correct": ok }));
        progress("eval grasp", i + 1, list.len());
    }
    let (backend, adapter) = backend_labels(b);
    Ok(json!({ "metric": "rectangle (angle < 30 deg, IoU > 0.25), GR-ConvNet's evaluation", "dataset": format!("{:?}", a.dataset).to_lowercase(),
               "path": a.path, "samples": list.len(), "samples_with_rectangles": with_truth, "correct": correct,
               "accuracy": correct as f64 / with_truth.max(1) as f64, "model": stage.net.arch(), "backend": backend, "adapter": adapter, "per_sample": per_sample }))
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

/// One image to segment: width, height, RGB and its ground-truth masks.
type SegImage = (usize, usize, Vec<u8>, Vec<Vec<bool>>);

/// The images to segment, each with its ground-truth masks (read when needed).
enum SegImages {
    Coco { root: PathBuf, images: Vec<serde_json::Value>, anns: Vec<serde_json::Value> },
    GraspNet(Vec<datasets::SegSample>),
}

impl SegImages {
    fn open(a: &SegEvalArgs) -> Result<Self> {
        if let Some(dir) = &a.graspnet {
            return Ok(SegImages::GraspNet(datasets::graspnet_samples(dir, &a.camera)?));
        }
        let (Some(path), Some(root)) = (&a.coco, &a.images) else {
            return Err(Error::Input("give --coco ANN.json with --images DIR, or --graspnet SCENES_DIR".into()));
        };
        let coco: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?).map_err(|e| Error::Input(format!("{}: {e}", path.display())))?;
        let images = coco["images"].as_array().cloned().ok_or_else(|| Error::Input(format!("{}: no images list", path.display())))?;
        Ok(SegImages::Coco { root: root.clone(), images, anns: coco["annotations"].as_array().cloned().unwrap_or_default() })
    }

    fn len(&self) -> usize {
        match self {
            SegImages::Coco { images, .. } => images.len(),
            SegImages::GraspNet(v) => v.len(),
        }
    }

    /// Image `i`.
    fn get(&self, i: usize) -> Result<SegImage> {
        match self {
            SegImages::Coco { root, images, anns } => {
                let img = &images[i];
                let (wd, h, rgb) = image_io::read_rgb(&root.join(img["file_name"].as_str().unwrap_or("")))?;
                let truth = anns
                    .iter()
                    .filter(|x| x["image_id"] == img["id"])
                    .map(|x| decode_rle(&x["segmentation"]["counts"].as_array().map(|c| c.iter().filter_map(|v| v.as_u64()).collect::<Vec<_>>()).unwrap_or_default(), h, wd))
                    .collect::<Result<_>>()?;
                Ok((wd, h, rgb, truth))
            }
            SegImages::GraspNet(v) => {
                let (wd, h, rgb) = image_io::read_rgb(&v[i].rgb)?;
                let ids = image_io::read_ids(&v[i].label, wd, h)?;
                let mut present: Vec<u32> = ids.iter().cloned().filter(|&k| k > 0).collect();
                present.sort_unstable();
                present.dedup();
                Ok((wd, h, rgb, present.iter().map(|&k| ids.iter().map(|&v| v == k).collect()).collect()))
            }
        }
    }
}

fn eval_seg_on<B: Backend>(b: &B, a: &SegEvalArgs, w: &Weights) -> Result<serde_json::Value> {
    let cfg = super::segment::SegOptions::evaluation(a.seg_weights.clone()).config(w)?;
    let model = SegmentationModel::load(b, w, cfg)?;
    let set = SegImages::open(a)?;
    let mut m = MaskMetrics::default();
    for i in 0..set.len() {
        let (wd, h, rgb, truth) = set.get(i)?;
        let out = model.forward(b, &crate::frame::image_tensor(wd, h, &rgb), false)?;
        let preds: Vec<(f32, Vec<bool>)> = out.detections.iter().map(|d| (d.score, d.mask_prob.iter().map(|&p| p > 0.5).collect())).collect();
        m.add(&preds, &truth);
        progress("eval seg", i + 1, set.len());
    }
    let (backend, adapter) = backend_labels(b);
    let source = if a.graspnet.is_some() { "graspnet" } else { "coco" };
    Ok(json!({ "dataset": source, "images": set.len(), "objects": m.objects(), "mask_ap50": m.ap50(), "mean_iou": m.mean_iou(), "backend": backend, "adapter": adapter }))
}

/// Runs `ssgd eval`.
pub fn run(c: &EvalCommand) -> Result<()> {
    match c {
        EvalCommand::Grasp(a) => {
            let w = Weights::open(crate::weights::existing(&a.weights)?)?;
            let any = AnyBackend::select(a.backend)?;
            let v = match a.dataset {
                DatasetKind::Ssgd => with_backend!(&any, b => eval_grasp_on(b, a, &w)?),
                _ => with_backend!(&any, b => eval_rect_dataset_on(b, a, &w)?),
            };
            emit_json(&v, a.json.as_deref())
        }
        EvalCommand::Seg(a) => {
            let w = Weights::open(crate::weights::existing(&a.seg_weights)?)?;
            let any = AnyBackend::select(a.backend)?;
            let v = with_backend!(&any, b => eval_seg_on(b, a, &w)?);
            emit_json(&v, a.json.as_deref())
        }
        EvalCommand::Detect(a) => super::eval_detect::run(a),
        EvalCommand::Real(a) => super::eval_real::run(a),
    }
}
