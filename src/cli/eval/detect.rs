//! `ssgd eval detect`: the full cascade on `tools/gen_scenes.py` scenes, scored by where its
//! grasps land on the ground-truth objects (`mask.png`): does every visible object get one grasp,
//! on it, and does that grasp pass the rectangle metric against the object's label?

use super::eval::{progress, read_labels, scenes};
use super::segment::SegOptions;
use super::{backend_labels, emit_json, AnyBackend, BackendChoice};
use crate::backend::Backend;
use crate::error::Result;
use crate::metrics::{grasp_correct, CascadeMetrics, GraspPolygon, Rect, SceneGrasps};
use crate::pipeline::{Detector, DetectorOptions};
use crate::weights::Weights;
use crate::image_io;
use serde_json::json;
use std::path::PathBuf;

/// Arguments of `ssgd eval detect`.
#[derive(clap::Args)]
pub struct DetectEvalArgs {
    /// Scenes folder (`tools/gen_scenes.py` output: rgb.png, depth.png, mask.png and grasps.json
    /// per scene; pixels are scored, so the default intrinsics serve).
    pub path: PathBuf,
    /// Segmentation model and thresholds (default: the shipped model and its threshold).
    #[command(flatten)]
    pub seg: SegOptions,
    /// Grasp network weights.
    #[arg(long, default_value = "weights/ssgd_grasp.safetensors")]
    pub grasp_weights: PathBuf,
    /// An object needs a grasp when at least this many of its pixels are in view (800 = 0.26 % of
    /// 640 x 480: slivers under the pile have nothing for a gripper to close on).
    #[arg(long, default_value_t = 800)]
    pub min_visible: usize,
    /// The support-plane workspace prior.
    #[command(flatten)]
    pub workspace: super::detect::WorkspaceArgs,
    /// Where to run.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// Write the JSON summary here instead of stdout.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

fn eval_on<B: Backend>(b: B, a: &DetectEvalArgs, seg: &Weights, grasp: &Weights) -> Result<serde_json::Value> {
    let (backend, adapter) = backend_labels(&b);
    let list = scenes(&a.path)?;
    let (w, h) = image_io::read_rgb(&list[0].join("rgb.png")).map(|(w, h, _)| (w, h))?;
    let opts = DetectorOptions { seg: a.seg.config(seg)?, workspace: a.workspace.prior(w, h)?, ..Default::default() };
    let detector = Detector::new(b, seg, grasp, opts)?;
    let (mut m, mut rect_correct) = (CascadeMetrics::default(), 0usize);
    let mut per_scene = Vec::new();
    for (i, dir) in list.iter().enumerate() {
        let frame = super::grasp::load_frame(&dir.join("rgb.png"), &dir.join("depth.png"), 0.001)?;
        let d = detector.detect(&frame)?;
        let ids = image_io::read_ids(&dir.join("mask.png"), frame.width, frame.height)?;
        let labels = read_labels(dir)?;
        let centres: Vec<(f32, f32)> = d.grasps.iter().map(|g| (g.image.x, g.image.y)).collect();
        let s = SceneGrasps::new(&ids, frame.width, &centres);
        let mut correct = 0usize;
        for (g, &on) in d.grasps.iter().zip(&s.on) {
            if let Some((_, truth)) = labels.iter().find(|(k, _)| on != 0 && *k == on) {
                correct += grasp_correct(&Rect::from(&g.image), &[GraspPolygon::from(truth)]) as usize;
            }
        }
        rect_correct += correct;
        m.add(&s, a.min_visible);
        per_scene.push(json!({
            "scene": dir.file_name().map(|n| n.to_string_lossy().into_owned()), "visible_objects": s.visible(a.min_visible).len(),
            "visible_grasped": s.visible_grasped(a.min_visible), "grasps": d.grasps.len(), "off_object": s.off_object(),
            "duplicates": s.duplicates(), "rect_correct": correct, "one_per_object": s.one_per_object(a.min_visible),
        }));
        progress("eval detect", i + 1, list.len());
    }
    Ok(json!({
        "scenes": m.scenes, "min_visible_px": a.min_visible,
        "one_per_object_scenes": m.one_per_object_scenes,
        "visible_objects": m.visible_objects, "visible_grasped": m.visible_grasped, "recall": m.recall(),
        "grasps": m.grasps, "off_object": m.off_object, "duplicates": m.duplicates, "on_object": m.on_object(),
        "rect_correct": rect_correct, "rect_accuracy": rect_correct as f64 / m.grasps.max(1) as f64,
        "metric": "a grasp is on the object under its centre; rect_correct: it also passes the rectangle metric (angle < 30 deg, IoU > 0.25) against that object's label",
        "backend": backend, "adapter": adapter, "per_scene": per_scene,
    }))
}

/// Runs `ssgd eval detect`.
pub fn run(a: &DetectEvalArgs) -> Result<()> {
    let seg = Weights::open(crate::weights::existing(&a.seg.seg_weights)?)?;
    let grasp = Weights::open(crate::weights::existing(&a.grasp_weights)?)?;
    let v = match AnyBackend::select(a.backend)? {
        AnyBackend::Cpu(b) => eval_on(b, a, &seg, &grasp)?,
        AnyBackend::Gpu(b) => eval_on(*b, a, &seg, &grasp)?,
    };
    emit_json(&v, a.json.as_deref())
}
