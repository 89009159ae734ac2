//! The JSON of a detection result (docs/DESIGN.md's contract, plus the full poses), the same for the
//! CLI, the library and the Python package, and the instance label image.

use crate::grasp::pose::Pose;
use crate::grasp::stage::{GraspRun, ObjectGrasp};
use crate::models::segmentation::{Detection, SegOutput};
use crate::models::GraspArch;
use crate::pipeline::{Detections, PoseOptions};
use serde_json::{json, Value};

/// The JSON object of `(step, ms)` timings.
pub fn timings_json<K: ToString>(timings: &[(K, f64)]) -> Value {
    Value::Object(timings.iter().map(|(k, v)| (k.to_string(), json!(v))).collect())
}

fn pose_json(p: &Pose, frame_id: &str) -> Value {
    json!({ "frame_id": frame_id, "position_m": p.position_m, "quaternion_xyzw": p.quaternion_xyzw })
}

/// The detection result as JSON: backend and adapter, image size, what the workspace prior did,
/// and the grasps highest first, each with its pixel grasp, camera and robot positions, yaw,
/// widths, full poses in both frames and pre-grasp positions.
pub fn detections_json(d: &Detections, pose: &PoseOptions, backend: &str, adapter: &str, w: usize, h: usize) -> Value {
    let grasps: Vec<Value> = d
        .grasps
        .iter()
        .map(|g| {
            json!({
                "object": g.object,
                "source": d.source_of(g.object),
                "score": g.score,
                "bbox": g.bbox,
                "mask_area": g.mask_area,
                "pixel": { "x": g.image.x, "y": g.image.y },
                "angle_rad": g.image.angle,
                "width_open_px": g.image.width_open,
                "width_close_px": g.image.width_close,
                "quality": g.image.quality,
                "camera_xyz_m": g.camera_xyz_m,
                "robot_xyz_m": g.robot_xyz_m,
                "robot_yaw_rad": g.robot_yaw_rad,
                "width_open_m": g.width_open_m,
                "width_close_m": g.width_close_m,
                "pose": {
                    "camera": pose_json(&g.camera_pose, &pose.camera_frame_id),
                    "robot": pose_json(&g.robot_pose, &pose.robot_frame_id),
                },
                "pre_grasp": {
                    "approach_offset_m": pose.approach_offset_m,
                    "camera_xyz_m": g.pre_grasp_camera_xyz_m,
                    "robot_xyz_m": g.pre_grasp_robot_xyz_m,
                },
            })
        })
        .collect();
    json!({
        "backend": backend,
        "adapter": adapter,
        "image": { "width": w, "height": h },
        "objects_detected": d.objects.len(),
        "workspace": {
            "verdict": d.surface_fit.name(),
            "dropped_flat": d.dropped_by_workspace.flat,
            "dropped_off_support": d.dropped_by_workspace.off_support,
            "dropped_outside_mask": d.dropped_by_workspace.outside_mask,
            "dropped_outside_box": { "detections": d.dropped_by_workspace.outside_box, "grasps": d.grasps_outside_box },
            "depth_objects": d.depth_objects,
            "support_plane": d.support.as_ref().map(|s| json!({ "normal": [s.normal.x, s.normal.y, s.normal.z], "camera_height_m": s.offset, "inlier_share": s.points.1 as f64 / s.points.0.max(1) as f64 })),
        },
        "scaling": {
            "segmentation_input": { "width": d.scaling.segmentation_input.0, "height": d.scaling.segmentation_input.1 },
            "grasp_crop_min_px": d.scaling.grasp_crop_min_px,
        },
        "approach": { "requested": pose.approach.name(), "used": d.approach.name() },
        "max_width_m": pose.max_width_m,
        "fit_opening": pose.fit_opening,
        "finger_reach_m": pose.finger_reach_m,
        "dropped_over_max_width": d.dropped_over_max_width,
        "depth_holes_filled": d.depth_holes_filled,
        "timings_ms": timings_json(&d.timings_ms),
        "grasps": grasps,
    })
}

/// `ssgd segment`'s JSON: each detection's box, score and mask area.
pub fn segmentation_json(out: &SegOutput, mask_thresh: f32, backend: &str, adapter: &str, w: usize, h: usize) -> Value {
    let objects: Vec<Value> = out
        .detections
        .iter()
        .enumerate()
        .map(|(i, d)| json!({ "object": i, "bbox": d.bbox, "score": d.score, "mask_area": d.mask_prob.iter().filter(|&&p| p > mask_thresh).count() }))
        .collect();
    json!({
        "backend": backend, "adapter": adapter, "image": { "width": w, "height": h },
        "scaling": { "segmentation_input": { "width": out.resized.0, "height": out.resized.1 } },
        "timings_ms": timings_json(&out.timings_ms), "objects": objects,
    })
}

/// The JSON record of one grasp of the grasp stage alone.
pub fn stage_grasp_json(g: &ObjectGrasp) -> Value {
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

/// `ssgd grasp`'s JSON: the network, the depth holes filled and the grasps in pixels.
pub fn grasp_stage_json(
    run: &GraspRun,
    arch: GraspArch,
    holes: usize,
    backend: &str,
    adapter: &str,
    w: usize,
    h: usize,
) -> Value {
    json!({
        "backend": backend,
        "adapter": adapter,
        "model": arch,
        "image": { "width": w, "height": h },
        "depth_holes_filled": holes,
        "timings_ms": timings_json(&run.timings_ms),
        "grasps": run.grasps.iter().map(stage_grasp_json).collect::<Vec<_>>(),
    })
}

/// The instance image of detections, `width x height` row-major: 0 is background, `k + 1` the
/// pixels of object `k` (for the cascade [`crate::pipeline::RobotGrasp::object`]) whose mask
/// probability passes `mask_thresh`; where masks overlap the earlier (higher-scored) keeps the pixel.
pub fn label_image(objects: &[Detection], width: usize, height: usize, mask_thresh: f32) -> Vec<u16> {
    let mut labels = vec![0u16; width * height];
    for (k, o) in objects.iter().enumerate().take(u16::MAX as usize - 1) {
        for (l, &p) in labels.iter_mut().zip(&o.mask_prob) {
            if *l == 0 && p > mask_thresh {
                *l = k as u16 + 1;
            }
        }
    }
    labels
}
