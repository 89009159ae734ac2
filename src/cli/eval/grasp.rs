//! `ssgd eval grasp`: the rectangle metric of the grasp network, one grasp per ground-truth
//! object of generated scenes, or GR-ConvNet's protocol on Cornell and Jacquard.

use crate::backend::choice::backend_labels;
use crate::backend::Backend;
use crate::cli::args::{BackendArgs, GraspOptions, JsonArgs};
use crate::cli::{emit_json, progress};
use crate::core::error::{Error, Result};
use crate::eval::datasets::{self, read_scene_labels, scene_dirs, GraspSample};
use crate::eval::metrics::grasp_correct;
use crate::frame::{fill_depth_holes, Mask, RgbdFrame};
use crate::grasp::rectangle::{GraspPolygon, Rect};
use crate::grasp::stage::GraspStage;
use crate::io::image;
use crate::models::GraspNetwork;
use crate::weights::Weights;
use crate::with_backend;
use clap::ValueEnum;
use serde_json::json;
use std::path::PathBuf;

/// Dataset layouts for `eval grasp`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DatasetKind {
    /// `tools/scenes/gen_scenes.py` output: scene folders with rgb.png, depth.png, mask.png, grasps.json;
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
    /// Grasp network and options (`--weights` is the older name of `--grasp-weights`).
    #[command(flatten)]
    pub grasp: GraspOptions,
    /// Where to run.
    #[command(flatten)]
    pub backend: BackendArgs,
    /// Where the JSON goes.
    #[command(flatten)]
    pub out: JsonArgs,
}

fn eval_grasp_on<B: Backend>(b: &B, a: &GraspEvalArgs, w: &Weights) -> Result<serde_json::Value> {
    let mut stage = GraspStage::new(GraspNetwork::load(b, w, None)?);
    (stage.crop_size, stage.lambda) = (a.grasp.crop_size, a.grasp.lambda);
    let list = scene_dirs(&a.path)?;
    let (mut correct, mut total) = (0usize, 0usize);
    for (i, dir) in list.iter().enumerate() {
        let mut frame = image::read_frame(&dir.join("rgb.png"), &dir.join("depth.png"), 0.001)?;
        frame.fill_depth_holes()?;
        let inst = image::read_ids(&dir.join("mask.png"), frame.width, frame.height)?;
        let truth = read_scene_labels(dir)?;
        let masks: Vec<Mask> = truth
            .iter()
            .map(|&(k, _)| Mask {
                width: frame.width,
                height: frame.height,
                data: inst.iter().map(|&v| v == k).collect(),
            })
            .collect();
        let run = stage.per_object(b, &frame, &masks)?;
        for g in &run.grasps {
            correct += grasp_correct(&Rect::from(&g.grasp), &[GraspPolygon::from(&truth[g.object].1)]) as usize;
        }
        total += masks.len();
        progress("eval grasp", i + 1, list.len());
    }
    let (backend, adapter) = backend_labels(b);
    Ok(
        json!({ "metric": "rectangle (angle < 30 deg, IoU > 0.25)", "dataset": a.path, "scenes": list.len(), "objects": total,
               "correct": correct, "accuracy": correct as f64 / total.max(1) as f64, "backend": backend, "adapter": adapter }),
    )
}

/// The `size x size` window at (left, top) of a frame.
fn window(f: &RgbdFrame, left: usize, top: usize, size: usize) -> Result<RgbdFrame> {
    let rgb = (top..top + size)
        .flat_map(|r| f.rgb[(r * f.width + left) * 3..(r * f.width + left + size) * 3].to_vec())
        .collect();
    let depth =
        (top..top + size).flat_map(|r| f.depth[r * f.width + left..r * f.width + left + size].to_vec()).collect();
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
    let (w, h, rgb) = image::read_rgb(&s.rgb)?;
    let mut depth = image::read_depth_of(&s.depth, 1.0, (w, h), &s.rgb)?;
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
            Ok((
                window(&frame, left, top, size)?,
                rects.iter().map(|r| r.offset(-(left as f64), -(top as f64))).collect(),
            ))
        }
        _ => Ok((resize_area(&frame, size)?, datasets::read_jacquard_rects(&s.rects, size as f64 / w as f64)?)),
    }
}

fn eval_rect_dataset_on<B: Backend>(b: &B, a: &GraspEvalArgs, w: &Weights) -> Result<serde_json::Value> {
    let mut stage = GraspStage::new(GraspNetwork::load(b, w, None)?);
    (stage.crop_size, stage.lambda) = (a.grasp.crop_size, a.grasp.lambda);
    let list = if a.dataset == DatasetKind::Cornell {
        datasets::cornell_samples(&a.path)?
    } else {
        datasets::jacquard_samples(&a.path)?
    };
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
    Ok(
        json!({ "metric": "rectangle (angle < 30 deg, IoU > 0.25), GR-ConvNet's evaluation", "dataset": format!("{:?}", a.dataset).to_lowercase(),
               "path": a.path, "samples": list.len(), "samples_with_rectangles": with_truth, "correct": correct,
               "accuracy": correct as f64 / with_truth.max(1) as f64, "model": stage.net.arch(), "backend": backend, "adapter": adapter, "per_sample": per_sample }),
    )
}

/// Runs `ssgd eval grasp`.
pub fn run(a: &GraspEvalArgs) -> Result<()> {
    let w = a.grasp.open()?;
    let any = a.backend.select()?;
    let v = match a.dataset {
        DatasetKind::Ssgd => with_backend!(&any, b => eval_grasp_on(b, a, &w)?),
        _ => with_backend!(&any, b => eval_rect_dataset_on(b, a, &w)?),
    };
    emit_json(&v, a.out.json.as_deref())
}
