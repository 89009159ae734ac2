//! `ssgd eval real`: the full cascade on real camera frames with hand-labelled objects (the
//! `../shared/real_frames` layout), scored by matching grasps to objects one-to-one: how many
//! objects get a grasp, how many grasps land on no object, how many are second grasps.

use super::detect::frame_size;
use crate::camera::Intrinsics;
use crate::cli::args::{Cascade, CascadeArgs, JsonArgs};
use crate::cli::{emit_json, progress};
use crate::core::error::{Error, Result};
use crate::eval::datasets::{real_frames, RealFrame};
use crate::eval::metrics::CircleMatch;
use crate::io::image;
use crate::overlay;
use serde_json::json;
use std::path::PathBuf;

/// Arguments of `ssgd eval real`.
#[derive(clap::Args)]
pub struct RealEvalArgs {
    /// Frames folder: `frameN-rgb.png`, `frameN-depth.png` (16-bit, millimetres), `camera.json`
    /// (optional; default intrinsics otherwise) and `objects.json` (`{"frameN": [[u, v, r,
    /// name], ...]}`: each object's centre pixel and radius).
    pub path: PathBuf,
    /// Models, thresholds, the workspace prior and the backend (default: the shipped models and
    /// their thresholds).
    #[command(flatten)]
    pub cascade: CascadeArgs,
    /// Write each frame's overlay here as `frameN.png`: masks, grasps by rank, each labelled
    /// object's circle (green: grasped, red: missed) and a white cross on each stray grasp.
    #[arg(long)]
    pub overlay_dir: Option<PathBuf>,
    /// Where the JSON goes.
    #[command(flatten)]
    pub out: JsonArgs,
}

fn eval_on(
    detector: &dyn Cascade,
    a: &RealEvalArgs,
    frames: &[RealFrame],
    camera: Option<&Intrinsics>,
) -> Result<serde_json::Value> {
    let (backend, adapter) = detector.labels();
    let camera_path = a.path.join("camera.json");
    if let Some(dir) = &a.overlay_dir {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let (mut objects, mut grasped, mut grasps, mut strays, mut seconds) = (0, 0, 0, 0, 0);
    let (mut per_frame, mut table) = (Vec::new(), Vec::new());
    for (i, f) in frames.iter().enumerate() {
        let frame = image::read_frame(&f.rgb, &f.depth, 0.001)?;
        if let Some(c) = &camera {
            if (c.width, c.height) != (frame.width, frame.height) {
                return Err(Error::Input(format!(
                    "{}: intrinsics for {} x {}, frame {} is {} x {}",
                    camera_path.display(),
                    c.width,
                    c.height,
                    f.name,
                    frame.width,
                    frame.height
                )));
            }
        }
        let d = detector.detect(&frame)?;
        let centres: Vec<(f64, f64)> = d.grasps.iter().map(|g| (g.image.x as f64, g.image.y as f64)).collect();
        let m = CircleMatch::new(&f.objects, &centres);
        let missed: Vec<&str> =
            f.objects.iter().zip(&m.object_grasp).filter(|(_, g)| g.is_none()).map(|(o, _)| o.name.as_str()).collect();
        (objects, grasped, grasps, strays, seconds) = (
            objects + f.objects.len(),
            grasped + m.grasped(),
            grasps + centres.len(),
            strays + m.strays,
            seconds + m.seconds,
        );
        table.push(format!(
            "{:<10} {:>7} {:>7} {:>6} {:>6} {:>7}  {}",
            f.name,
            f.objects.len(),
            m.grasped(),
            centres.len(),
            m.strays,
            m.seconds,
            missed.join(", ")
        ));
        per_frame.push(json!({
            "frame": f.name, "objects": f.objects.len(), "grasped": m.grasped(), "grasps": centres.len(),
            "strays": m.strays, "second_grasps": m.seconds, "missed": missed, "detections": d.objects.len(),
            "dropped_by_workspace": d.dropped_by_workspace,
        }));
        if let Some(dir) = &a.overlay_dir {
            let mut img = overlay::detections(&frame, &d, a.cascade.seg.mask_thresh);
            for (o, g) in f.objects.iter().zip(&m.object_grasp) {
                overlay::circle(
                    &mut img,
                    o.u as f32,
                    o.v as f32,
                    o.r as f32,
                    if g.is_some() { [40, 230, 40] } else { [255, 30, 30] },
                );
            }
            for &(x, y) in centres.iter().filter(|&&(x, y)| !f.objects.iter().any(|o| o.contains(x, y))) {
                let (x, y) = (x as f32, y as f32);
                overlay::line(&mut img, [x - 7.0, y - 7.0], [x + 7.0, y + 7.0], [255, 255, 255], 3);
                overlay::line(&mut img, [x - 7.0, y + 7.0], [x + 7.0, y - 7.0], [255, 255, 255], 3);
            }
            image::write_png(&dir.join(format!("{}.png", f.name)), &img)?;
        }
        progress("eval real", i + 1, frames.len());
    }
    let rate = |n: usize, of: usize| n as f64 / of.max(1) as f64;
    eprintln!(
        "{:<10} {:>7} {:>7} {:>6} {:>6} {:>7}  missed",
        "frame", "objects", "grasped", "grasps", "strays", "seconds"
    );
    for line in &table {
        eprintln!("{line}");
    }
    eprintln!(
        "{:<10} {objects:>7} {grasped:>7} {grasps:>6} {strays:>6} {seconds:>7}  ({:.1} % of the objects grasped, {:.1} % of the grasps stray)",
        "total",
        100.0 * rate(grasped, objects),
        100.0 * rate(strays, grasps)
    );
    Ok(json!({
        "frames": frames.len(), "objects": objects, "grasped": grasped, "recall": rate(grasped, objects),
        "grasps": grasps, "strays": strays, "stray_rate": rate(strays, grasps), "second_grasps": seconds,
        "metric": "grasps matched one-to-one to labelled objects (centre within the object's radius); strays: within no object's radius; second_grasps: within one, left unmatched",
        "backend": backend, "adapter": adapter, "per_frame": per_frame,
    }))
}

/// Runs `ssgd eval real`.
pub fn run(a: &RealEvalArgs) -> Result<()> {
    let frames = real_frames(&a.path)?;
    let camera_path = a.path.join("camera.json");
    let camera = camera_path.is_file().then(|| Intrinsics::load(&camera_path)).transpose()?;
    let (w, h) = frame_size(&frames[0].rgb)?;
    let v = a.cascade.with_detector(
        |seg, grasp| a.cascade.options(seg, grasp, w, h, camera),
        |det| eval_on(det, a, &frames, camera.as_ref()),
    )?;
    emit_json(&v, a.out.json.as_deref())
}
