//! How the cascade runs: [`DetectorOptions`] and the poses' [`PoseOptions`], each with its
//! defaults and its checks ([`DetectorOptions::validate`], which [`super::Detector::new`] calls),
//! so that a library user, the CLI and Python build the same detector from the same rules.

use crate::camera::{Extrinsic, Intrinsics};
use crate::core::error::{Error, Result};
use crate::grasp::decode::DecodeParams;
use crate::grasp::opening;
use crate::grasp::pose::Approach;
use crate::grasp::DEFAULT_LAMBDA;
use crate::models::segmentation::SegConfig;
use crate::weights::Weights;
use crate::workspace::{WorkspaceBox, WorkspacePrior};

/// How the cascade runs.
#[derive(Clone, Debug)]
pub struct DetectorOptions {
    /// Segmentation thresholds and sizes.
    pub seg: SegConfig,
    /// Grasp crop side (a multiple of 8).
    pub crop_size: usize,
    /// The focal lengths the grasp network was trained at, in pixels of its crops (its weights'
    /// `focal_px`). Given, an object's crop covers at least `crop_size x fx / fx'` frame pixels,
    /// fx' being the camera's fx brought into this range, so that the network sees objects at
    /// the scale it learnt on any camera; None: at least `crop_size` frame pixels.
    pub crop_focal_px: Option<[f64; 2]>,
    /// Closing width / opening width.
    pub lambda: f32,
    /// Grasp map smoothing.
    pub decode: DecodeParams,
    /// Intrinsics; None: [`Intrinsics::default_for`] the frame size.
    pub camera: Option<Intrinsics>,
    /// Camera to robot transform.
    pub extrinsic: Extrinsic,
    /// Fraction of the smaller of two masks lying inside the other above which they are the same
    /// object, the lower-scored dropped (`repeated_masks::repeated`: a part of an object beside the
    /// whole; 0.6 also takes every pair of mask IoU above 0.5).
    pub duplicate_overlap: f32,
    /// The support-plane workspace prior (drops detections that are not objects on the table).
    pub workspace: WorkspacePrior,
    /// Where the arm may grasp, a box in the robot frame (needs [`Self::extrinsic`]): detections
    /// mostly outside it and grasps outside it are dropped, with or without the prior.
    pub workspace_box: Option<WorkspaceBox>,
    /// Pre-grasp standoff, gripper width limit and frame names of the output poses.
    pub pose: PoseOptions,
    /// Keep the intermediate tensors (for `--dump-dir`).
    pub keep_tensors: bool,
}

/// How the grasps' poses are given: the pre-grasp standoff, the gripper's width limit, and the
/// names of the two frames (as a ROS user's TF tree has them).
#[derive(Clone, Debug, PartialEq)]
pub struct PoseOptions {
    /// Pre-grasp standoff along the approach axis, metres ([`super::RobotGrasp::pre_grasp_camera_xyz_m`]).
    pub approach_offset_m: f64,
    /// The gripper's largest opening, metres: with `fit_opening`, a wider opening is narrowed to
    /// it where the object's width on its mask, with the fit's clearance, fits within it
    /// ([`crate::grasp::opening::within_stroke`]); grasps still wider are dropped (and counted in
    /// [`super::Detections::dropped_over_max_width`]). None: no limit.
    pub max_width_m: Option<f64>,
    /// Narrow an opening whose closing width would not reach the object (wider than
    /// [`crate::grasp::opening::CLOSE_FRACTION_OF_WIDTH`] of its width along the grasp axis on its
    /// mask) to one that does ([`crate::grasp::opening::fit`]); false: the network's opening.
    pub fit_opening: bool,
    /// How far past the grasp point's surface along the approach the fingertips close, metres:
    /// the fit measures the object's width over the mask pixels no deeper than this
    /// ([`crate::grasp::opening::FINGER_REACH_M`] by default).
    pub finger_reach_m: f64,
    /// The camera frame's name (OpenCV optical: x right, y down, z forward).
    pub camera_frame_id: String,
    /// The robot frame's name (the frame `T_robot_camera` maps into).
    pub robot_frame_id: String,
    /// Along which direction the grasps are executed: against the support plane's normal (the
    /// camera's axis where no plane was found) or along the camera's axis
    /// ([`crate::grasp::pose`]'s convention).
    pub approach: Approach,
}

impl Default for PoseOptions {
    fn default() -> Self {
        PoseOptions {
            approach_offset_m: 0.1,
            max_width_m: None,
            fit_opening: true,
            finger_reach_m: opening::FINGER_REACH_M,
            camera_frame_id: "camera_color_optical_frame".into(),
            robot_frame_id: "base_link".into(),
            approach: Approach::Table,
        }
    }
}

impl DetectorOptions {
    /// The defaults with what the weights declare, as `ssgd detect` runs them: the
    /// segmentation's sizes, score threshold and focal lengths ([`SegConfig::declared_by`]) and
    /// the grasp network's focal lengths ([`Weights::focal_px`]).
    pub fn declared_by(seg: &Weights, grasp: &Weights) -> Result<Self> {
        Ok(DetectorOptions {
            seg: SegConfig::declared_by(seg)?,
            crop_focal_px: grasp.focal_px()?,
            ..DetectorOptions::default()
        })
    }
}

impl Default for DetectorOptions {
    fn default() -> Self {
        DetectorOptions {
            seg: SegConfig::default(),
            crop_size: 224,
            crop_focal_px: None,
            lambda: DEFAULT_LAMBDA,
            decode: DecodeParams::default(),
            camera: None,
            extrinsic: Extrinsic::default(),
            duplicate_overlap: 0.6,
            workspace: WorkspacePrior::default(),
            workspace_box: None,
            pose: PoseOptions::default(),
            keep_tensors: false,
        }
    }
}

impl PoseOptions {
    /// Fails, with the CLI's message, on a negative or infinite standoff, a gripper limit or a
    /// finger reach that is not a positive number of metres, or an empty frame name.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Input(m));
        if !(self.approach_offset_m.is_finite() && self.approach_offset_m >= 0.0) {
            return bad(format!(
                "--approach-offset {} must be a number of metres at or above 0",
                self.approach_offset_m
            ));
        }
        if let Some(m) = self.max_width_m.filter(|m| !(m.is_finite() && *m > 0.0)) {
            return bad(format!("--max-width {m} must be a positive number of metres"));
        }
        if !(self.finger_reach_m.is_finite() && self.finger_reach_m > 0.0) {
            return bad(format!("--finger-reach {} must be a positive number of metres", self.finger_reach_m));
        }
        for (name, id) in [("--camera-frame-id", &self.camera_frame_id), ("--robot-frame-id", &self.robot_frame_id)] {
            if id.trim().is_empty() {
                return bad(format!("{name} must name a frame"));
            }
        }
        Ok(())
    }
}

impl DetectorOptions {
    /// Fails, with the CLI's message, on any option out of its range: the segmentation's sizes
    /// and thresholds ([`SegConfig::validate`]), the workspace prior's
    /// ([`WorkspacePrior::validate`]), the poses' ([`PoseOptions::validate`]), the crop size,
    /// λ, the duplicate overlap, the focal lengths, the decoding and the workspace box. The crop
    /// size's multiple depends on the grasp network and is checked by [`super::Detector::new`].
    pub fn validate(&self) -> Result<()> {
        self.seg.validate()?;
        self.workspace.validate()?;
        self.pose.validate()?;
        let bad = |m: String| Err(Error::Input(m));
        if self.crop_size == 0 {
            return bad("--crop-size 0: the grasp crops need a positive side".into());
        }
        crate::grasp::check_lambda(self.lambda)?;
        if !(self.duplicate_overlap > 0.0 && self.duplicate_overlap <= 1.0) {
            return bad(format!("duplicate_overlap {} must be in (0, 1]", self.duplicate_overlap));
        }
        if let Some([lo, hi]) = self.crop_focal_px {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
                return bad(format!(
                    "the grasp crops' focal lengths [{lo}, {hi}] must be positive pixels, low to high"
                ));
            }
        }
        let d = &self.decode;
        if ![d.sigma_q, d.sigma_angle, d.sigma_width].iter().all(|s| s.is_finite() && *s >= 0.0)
            || !d.threshold_abs.is_finite()
        {
            return bad(format!("the grasp maps' smoothing {d:?} must be finite, its sigmas at or above 0"));
        }
        if let Some(c) = &self.camera {
            c.validate()?;
        }
        if let Some(b) = &self.workspace_box {
            WorkspaceBox::new(b.min, b.max)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The message `edit` of the defaults fails with.
    fn refused(edit: impl FnOnce(&mut DetectorOptions)) -> String {
        let mut o = DetectorOptions::default();
        edit(&mut o);
        o.validate().expect_err("refused").to_string()
    }

    #[test]
    fn the_defaults_pass_and_every_bad_option_is_refused_with_the_clis_message() {
        DetectorOptions::default().validate().unwrap();
        type Edit = fn(&mut DetectorOptions);
        let cases: [(Edit, &str); 14] = [
            (|o| o.lambda = 1.5, "--lambda 1.5 must be in (0, 1]"),
            (|o| o.lambda = f32::NAN, "--lambda NaN must be in (0, 1]"),
            (|o| o.crop_size = 0, "--crop-size 0"),
            (|o| o.duplicate_overlap = 0.0, "duplicate_overlap 0 must be in (0, 1]"),
            (|o| o.seg.detections_per_img = 0, "--detections 0"),
            (|o| o.seg.mask_thresh = 2.0, "--mask-thresh 2 must be in [0, 1]"),
            (|o| o.seg.min_size = 0, "--min-size and --max-size must be positive"),
            (|o| o.workspace.plane_tolerance_m = 0.0, "--plane-tolerance 0 must be in (0, 1) metres"),
            (|o| o.workspace.confirm_score = -0.1, "--confirm-score -0.1 must be in [0, 1]"),
            (|o| o.pose.finger_reach_m = 0.0, "--finger-reach 0 must be a positive number of metres"),
            (|o| o.pose.max_width_m = Some(-1.0), "--max-width -1 must be a positive number of metres"),
            (|o| o.pose.approach_offset_m = f64::INFINITY, "--approach-offset inf must be"),
            (|o| o.crop_focal_px = Some([630.0, 600.0]), "low to high"),
            (
                |o| o.workspace_box = Some(WorkspaceBox { min: [1.0, 0.0, 0.0], max: [0.0, 1.0, 1.0] }),
                "xmin 1 is above xmax 0",
            ),
        ];
        for (edit, message) in cases {
            let got = refused(edit);
            assert!(got.contains(message), "{got:?} should say {message:?}");
        }
        assert!(
            refused(|o| o.camera = Some(Intrinsics { fx: 0.0, ..Intrinsics::default_for(640, 480) })).contains("fx")
        );
    }
}
