//! What the cascade returns: [`Detections`], one [`RobotGrasp`] per object, and the
//! [`Scaling`] the networks saw the frame at.

use crate::grasp::pose::{Approach, Pose};
use crate::grasp::ImageGrasp;
use crate::models::segmentation::Detection;
use crate::workspace::{Dropped, SupportPlane, SurfaceFit};
use crate::Tensor;
use serde::Serialize;

/// One grasp, as the paper defines them: the image grasp `G_i` and the robot grasp `G_r`.
#[derive(Clone, Debug, Serialize)]
pub struct RobotGrasp {
    /// Index of the object among the segmentation's detections.
    pub object: usize,
    /// The object's segmentation score.
    pub score: f32,
    /// The object's box `[x1, y1, x2, y2]`, pixels.
    pub bbox: [f32; 4],
    /// Mask pixels.
    pub mask_area: usize,
    /// The image grasp.
    #[serde(skip)]
    pub image: ImageGrasp,
    /// Grasp point in the camera frame, metres.
    pub camera_xyz_m: [f64; 3],
    /// Grasp point in the robot frame, metres.
    pub robot_xyz_m: [f64; 3],
    /// Gripper rotation about the robot z axis, radians in (-π/2, π/2].
    pub robot_yaw_rad: f64,
    /// Opening width, metres.
    pub width_open_m: f64,
    /// Closing width, metres.
    pub width_close_m: f64,
    /// The gripper's full pose in the camera frame ([`crate::grasp::pose`]'s convention: z the
    /// approach along the optical axis, y the closing axis, origin at the fingertip centre).
    pub camera_pose: Pose,
    /// The same pose in the robot frame.
    pub robot_pose: Pose,
    /// The pre-grasp position ([`super::PoseOptions::approach_offset_m`] back along the approach), camera frame.
    pub pre_grasp_camera_xyz_m: [f64; 3],
    /// The pre-grasp position, robot frame.
    pub pre_grasp_robot_xyz_m: [f64; 3],
}

/// What [`super::Detector::detect`] returns.
pub struct Detections {
    /// One grasp per object, highest first: largest robot z, or with the identity extrinsic
    /// (robot frame = camera frame, z into the scene) smallest camera z.
    pub grasps: Vec<RobotGrasp>,
    /// The segmentation's detections that passed the workspace prior (original image
    /// coordinates); [`RobotGrasp::object`] indexes them.
    pub objects: Vec<Detection>,
    /// Detections the workspace prior dropped: flat (texture, shadow, floor), off the support
    /// region (furniture past the table), outside the user's workspace mask.
    pub dropped_by_workspace: Dropped,
    /// The fitted support plane (None with the prior off or no plane in the depth).
    pub support: Option<SupportPlane>,
    /// How well the support plane explains the frame: with [`SurfaceFit::Poor`] its verdicts
    /// were set aside and it added no depth objects.
    pub surface_fit: SurfaceFit,
    /// The approach the grasps' poses were given for: [`super::PoseOptions::approach`], or the camera's
    /// axis where the table's was asked for and no plane was found.
    pub approach: Approach,
    /// How many of `objects`, at the end, are raised patches of the depth that the segmentation
    /// did not report ([`crate::workspace::WorkspacePrior::depth_objects`]); their score is 0.
    pub depth_objects: usize,
    /// Milliseconds per stage.
    pub timings_ms: Vec<(String, f64)>,
    /// Depth pixels filled.
    pub depth_holes_filled: usize,
    /// Grasps dropped because they open wider than [`super::PoseOptions::max_width_m`].
    pub dropped_over_max_width: usize,
    /// Grasps dropped because their robot-frame position lies outside
    /// [`super::DetectorOptions::workspace_box`].
    pub grasps_outside_box: usize,
    /// Named intermediate tensors (with [`super::DetectorOptions::keep_tensors`]).
    pub tensors: Vec<(String, Tensor)>,
    /// The scales the networks saw the frame at.
    pub scaling: Scaling,
}

impl Detections {
    /// Where object `object` comes from: `"depth"` for a raised patch of the depth the
    /// segmentation did not report (the last [`Self::depth_objects`] of [`Self::objects`]), else
    /// `"segmentation"`.
    pub fn source_of(&self, object: usize) -> &'static str {
        if object + self.depth_objects >= self.objects.len() {
            "depth"
        } else {
            "segmentation"
        }
    }
}

/// The scales the networks saw a frame at ([`crate::models::segmentation::SegConfig::resize_scale`],
/// [`crate::core::sampling::crop_side`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Scaling {
    /// The segmentation's input before padding, (width, height).
    pub segmentation_input: (usize, usize),
    /// The least side of an object's grasp crop, frame pixels (larger objects get larger ones).
    pub grasp_crop_min_px: usize,
}
