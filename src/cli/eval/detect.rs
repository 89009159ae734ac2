//! `ssgd eval detect`: the full cascade on `tools/scenes/gen_scenes.py` scenes, scored by where its
//! grasps land on the ground-truth objects (`mask.png`): does every visible object get one grasp,
//! on it, and does that grasp pass the rectangle metric against the object's label?

use crate::camera::Intrinsics;
use crate::cli::args::{Cascade, CascadeArgs, JsonArgs};
use crate::cli::{emit_json, progress};
use crate::core::error::Result;
use crate::eval::datasets::{read_scene_labels, scene_dirs};
use crate::eval::metrics::{grasp_correct, CascadeMetrics, SceneGrasps};
use crate::grasp::rectangle::{GraspPolygon, Rect};
use crate::io::image;
use serde_json::json;
use std::path::{Path, PathBuf};

/// Arguments of `ssgd eval detect`.
#[derive(clap::Args)]
pub struct DetectEvalArgs {
    /// Scenes folder (`tools/scenes/gen_scenes.py` output: rgb.png, depth.png, mask.png, grasps.json
    /// and camera.json per scene; a scene without camera.json is seen through the default
    /// intrinsics).
    pub path: PathBuf,
    /// Models, thresholds, the workspace prior and the backend (default: the shipped models and
    /// their thresholds).
    #[command(flatten)]
    pub cascade: CascadeArgs,
    /// An object needs a grasp when at least this many of its pixels are in view (800 = 0.26 % of
    /// 640 x 480: slivers under the pile have nothing for a gripper to close on), at the example
    /// camera's focal length (fx 615 px); a scene's own camera scales it by (fx / 615)², so that
    /// it stays the same area on the object (1,790 px for a 1280 x 720 RealSense at fx 920).
    #[arg(long, default_value_t = 800)]
    pub min_visible: usize,
    /// Where the JSON goes.
    #[command(flatten)]
    pub out: JsonArgs,
}

fn eval_on(detector: &dyn Cascade, a: &DetectEvalArgs, list: &[PathBuf]) -> Result<serde_json::Value> {
    let (backend, adapter) = detector.labels();
    let (mut m, mut rect_correct) = (CascadeMetrics::default(), 0usize);
    let mut per_scene = Vec::new();
    for (i, dir) in list.iter().enumerate() {
        let frame = image::read_frame(&dir.join("rgb.png"), &dir.join("depth.png"), 0.001)?;
        let camera = dir.join("camera.json");
        let intr = if camera.exists() {
            Intrinsics::load(&camera)?
        } else {
            Intrinsics::default_for(frame.width, frame.height)
        };
        let d = detector.detect_seen_by(&frame, &intr)?;
        let min_visible = visible_px_seen_by(a.min_visible, intr.fx);
        let ids = image::read_ids(&dir.join("mask.png"), frame.width, frame.height)?;
        let labels = read_scene_labels(dir)?;
        let centres: Vec<(f32, f32)> = d.grasps.iter().map(|g| (g.image.x, g.image.y)).collect();
        let s = SceneGrasps::new(&ids, frame.width, &centres);
        let mut correct = 0usize;
        for (g, &on) in d.grasps.iter().zip(&s.on) {
            if let Some((_, truth)) = labels.iter().find(|(k, _)| on != 0 && *k == on) {
                correct += grasp_correct(&Rect::from(&g.image), &[GraspPolygon::from(truth)]) as usize;
            }
        }
        rect_correct += correct;
        m.add(&s, min_visible);
        per_scene.push(json!({
            "scene": dir.file_name().map(|n| n.to_string_lossy().into_owned()), "visible_objects": s.visible(min_visible).len(),
            "visible_grasped": s.visible_grasped(min_visible), "grasps": d.grasps.len(), "off_object": s.off_object(),
            "duplicates": s.duplicates(), "rect_correct": correct, "one_per_object": s.one_per_object(min_visible),
            "min_visible_px": min_visible,
        }));
        progress("eval detect", i + 1, list.len());
    }
    Ok(json!({
        "scenes": m.scenes, "min_visible_px": a.min_visible, "min_visible_at_fx_px": VISIBLE_AT_FX,
        "one_per_object_scenes": m.one_per_object_scenes,
        "visible_objects": m.visible_objects, "visible_grasped": m.visible_grasped, "recall": m.recall(),
        "grasps": m.grasps, "off_object": m.off_object, "duplicates": m.duplicates, "on_object": m.on_object(),
        "rect_correct": rect_correct, "rect_accuracy": rect_correct as f64 / m.grasps.max(1) as f64,
        "metric": "a grasp is on the object under its centre; rect_correct: it also passes the rectangle metric (angle < 30 deg, IoU > 0.25) against that object's label",
        "backend": backend, "adapter": adapter, "per_scene": per_scene,
    }))
}

/// The focal length (pixels) at which `--min-visible` is given: the example scenes' camera.
const VISIBLE_AT_FX: f64 = 615.0;

/// `px` pixels in view at fx [`VISIBLE_AT_FX`] as pixels of a camera of focal length `fx`: the
/// same area on an object at the same distance.
fn visible_px_seen_by(px: usize, fx: f64) -> usize {
    (px as f64 * (fx / VISIBLE_AT_FX).powi(2)).round() as usize
}

/// Runs `ssgd eval detect`.
pub fn run(a: &DetectEvalArgs) -> Result<()> {
    let list = scene_dirs(&a.path)?;
    let (w, h) = frame_size(&list[0].join("rgb.png"))?;
    let v = a
        .cascade
        .with_detector(|seg, grasp| a.cascade.options(seg, grasp, w, h, None), |det| eval_on(det, a, &list))?;
    emit_json(&v, a.out.json.as_deref())
}

/// The size of the first frame, which the workspace mask is read at.
pub(super) fn frame_size(rgb: &Path) -> Result<(usize, usize)> {
    image::read_rgb(rgb).map(|(w, h, _)| (w, h))
}

#[cfg(test)]
mod tests {
    use super::visible_px_seen_by;

    #[test]
    fn the_visible_area_scales_with_the_focal_length_squared() {
        assert_eq!(visible_px_seen_by(800, 615.0), 800, "the example camera: as given");
        assert_eq!(visible_px_seen_by(800, 920.0), 1790, "a 1280 x 720 RealSense sees 2.24 times the pixels");
        assert_eq!(visible_px_seen_by(800, 307.5), 200, "half the focal length, a quarter of the pixels");
    }
}
