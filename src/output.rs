//! The JSON of a detection result (DESIGN.md's contract, plus the full poses), the same for the
//! CLI, the library and the Python package, and the instance label image.

use crate::grasp::pose::Pose;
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
                "source": if g.object + d.depth_objects >= d.objects.len() { "depth" } else { "segmentation" },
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
            "dropped_flat": d.dropped_by_workspace[0],
            "dropped_off_support": d.dropped_by_workspace[1],
            "dropped_outside_mask": d.dropped_by_workspace[2],
            "depth_objects": d.depth_objects,
            "support_plane": d.support.as_ref().map(|s| json!({ "normal": [s.normal.x, s.normal.y, s.normal.z], "camera_height_m": s.offset })),
        },
        "max_width_m": pose.max_width_m,
        "dropped_over_max_width": d.dropped_over_max_width,
        "depth_holes_filled": d.depth_holes_filled,
        "timings_ms": timings_json(&d.timings_ms),
        "grasps": grasps,
    })
}

/// The instance image of a detection, `width x height` row-major: 0 is background, `k + 1` the
/// pixels of object `k` ([`crate::pipeline::RobotGrasp::object`]) whose mask probability passes
/// `mask_thresh`; where masks overlap the earlier (higher-scored) object keeps the pixel.
pub fn label_image(d: &Detections, width: usize, height: usize, mask_thresh: f32) -> Vec<u16> {
    let mut labels = vec![0u16; width * height];
    for (k, o) in d.objects.iter().enumerate().take(u16::MAX as usize - 1) {
        for (l, &p) in labels.iter_mut().zip(&o.mask_prob) {
            if *l == 0 && p > mask_thresh {
                *l = k as u16 + 1;
            }
        }
    }
    labels
}
