//! The SS-GD cascade: RGB-D frame, depth hole filling, segmentation, per-object Mask-D batch
//! built on the backend from the masks already there, one batched grasp pass, one grasp per
//! object in image, camera and robot coordinates, highest first.
//!
//! ```no_run
//! use ssgd::backend::gpu::GpuBackend;
//! use ssgd::frame::RgbdFrame;
//! use ssgd::pipeline::{Detector, DetectorOptions};
//! use ssgd::weights::{Shipped, Weights};
//!
//! # fn main() -> ssgd::Result<()> {
//! let seg = Shipped::Segmentation.open()?; // the shipped models, built into ssgd
//! let grasp = Weights::open("my_grasp_net.safetensors")?; // or a file
//! // The sizes, score threshold and focal lengths the weights declare, as `ssgd detect` runs.
//! let detector = Detector::new(GpuBackend::new()?, &seg, &grasp, DetectorOptions::declared_by(&seg, &grasp)?)?;
//! let frame = RgbdFrame::new(640, 480, vec![0; 640 * 480 * 3], vec![0.6; 640 * 480])?;
//! for g in detector.detect(&frame)?.grasps {
//!     println!("object {} at {:?} m, yaw {:.2} rad, open {:.3} m", g.object, g.robot_xyz_m, g.robot_yaw_rad, g.width_open_m);
//! }
//! # Ok(())
//! # }
//! ```

use crate::backend::gpu::{GpuBackend, GpuContext};
use crate::backend::Backend;
use crate::camera::{Extrinsic, Intrinsics};
use crate::core::error::{Error, Result};
use crate::core::sampling::{crop_side, Crop};
use crate::core::shapes::{MaskD, SliceAxis};
use crate::frame::{has_depth, RgbdFrame};
use crate::grasp::decode::{object_grasp, DecodeParams};
use crate::grasp::input::crops_tensor;
use crate::grasp::opening;
use crate::grasp::pose::{point_below_top, Approach, Pose};
use crate::grasp::{ImageGrasp, DEFAULT_LAMBDA};
use crate::models::segmentation::{Detection, SegConfig, SegmentationModel};
use crate::models::{GraspArch, GraspNetwork};
use crate::weights::Weights;
use crate::workspace::{Dropped, Relief, SupportPlane, SurfaceFit, Verdict, WorkspaceBox, WorkspacePrior};
use crate::Tensor;
use nalgebra::{Point3, Vector3};
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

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
    /// Pre-grasp standoff along the approach axis, metres ([`RobotGrasp::pre_grasp_camera_xyz_m`]).
    pub approach_offset_m: f64,
    /// The gripper's largest opening, metres: with `fit_opening`, a wider opening is narrowed to
    /// it where the object's width on its mask, with the fit's clearance, fits within it
    /// ([`crate::grasp::opening::within_stroke`]); grasps still wider are dropped (and counted in
    /// [`Detections::dropped_over_max_width`]). None: no limit.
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
    /// The pre-grasp position ([`PoseOptions::approach_offset_m`] back along the approach), camera frame.
    pub pre_grasp_camera_xyz_m: [f64; 3],
    /// The pre-grasp position, robot frame.
    pub pre_grasp_robot_xyz_m: [f64; 3],
}

/// What [`Detector::detect`] returns.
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
    /// The approach the grasps' poses were given for: [`PoseOptions::approach`], or the camera's
    /// axis where the table's was asked for and no plane was found.
    pub approach: Approach,
    /// How many of `objects`, at the end, are raised patches of the depth that the segmentation
    /// did not report ([`WorkspacePrior::depth_objects`]); their score is 0.
    pub depth_objects: usize,
    /// Milliseconds per stage.
    pub timings_ms: Vec<(String, f64)>,
    /// Depth pixels filled.
    pub depth_holes_filled: usize,
    /// Grasps dropped because they open wider than [`PoseOptions::max_width_m`].
    pub dropped_over_max_width: usize,
    /// Grasps dropped because their robot-frame position lies outside
    /// [`DetectorOptions::workspace_box`].
    pub grasps_outside_box: usize,
    /// Named intermediate tensors (with [`DetectorOptions::keep_tensors`]).
    pub tensors: Vec<(String, Tensor)>,
    /// The scales the networks saw the frame at.
    pub scaling: Scaling,
}

/// An angle folded into (-π/2, π/2] (a closing axis's two directions are one grasp).
fn fold_half_turn(yaw: f64) -> f64 {
    if yaw > std::f64::consts::FRAC_PI_2 {
        yaw - std::f64::consts::PI
    } else if yaw <= -std::f64::consts::FRAC_PI_2 {
        yaw + std::f64::consts::PI
    } else {
        yaw
    }
}

/// How far from the grasp point, along the table, the object's top over it is looked for
/// (metres): about a fingertip's width.
const TOP_RADIUS_M: f64 = 0.015;

/// The grid step, pixels, on which a detection's points are checked against the workspace box.
const BOX_STEP: usize = 2;

/// What the workspace prior leaves of the segmentation's detections
/// ([`Detector::workspace_filter`]).
struct Filtered<T> {
    /// The detections kept.
    kept: Vec<Detection>,
    /// Their device masks (None when none is left).
    masks: Option<T>,
    /// Those dropped, by reason.
    dropped: Dropped,
    /// The support plane, where one was found.
    support: Option<SupportPlane>,
    /// How well it explains the frame.
    fit: SurfaceFit,
}

/// The scales the networks saw a frame at ([`crate::models::segmentation::SegConfig::resize_scale`],
/// [`crop_side`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Scaling {
    /// The segmentation's input before padding, (width, height).
    pub segmentation_input: (usize, usize),
    /// The least side of an object's grasp crop, frame pixels (larger objects get larger ones).
    pub grasp_crop_min_px: usize,
}

/// The loaded cascade on backend `B`; reusable across frames, `Send` for the GPU and CPU backends.
pub struct Detector<B: Backend> {
    backend: B,
    seg: SegmentationModel<B>,
    grasp: GraspNetwork<B>,
    opts: DetectorOptions,
}

impl Detector<GpuBackend> {
    /// A detector on the caller's wgpu device and queue (e.g. an application's renderer).
    pub fn with_device(
        device: wgpu::Device,
        queue: wgpu::Queue,
        info: wgpu::AdapterInfo,
        seg: &Weights,
        grasp: &Weights,
        opts: DetectorOptions,
    ) -> Result<Self> {
        Self::new(GpuBackend::with_context(Arc::new(GpuContext::from_device(device, queue, info))), seg, grasp, opts)
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Median of the valid depth values in the 5 x 5 window at (x, y) of the raw map, or None.
fn robust_depth(raw: &[f32], w: usize, h: usize, x: usize, y: usize) -> Option<f32> {
    let mut v: Vec<f32> = Vec::new();
    for yy in y.saturating_sub(2)..(y + 3).min(h) {
        for xx in x.saturating_sub(2)..(x + 3).min(w) {
            let d = raw[yy * w + xx];
            if has_depth(d) {
                v.push(d);
            }
        }
    }
    v.sort_by(f32::total_cmp);
    v.get(v.len() / 2).copied()
}

impl<B: Backend> Detector<B> {
    /// Loads both models onto `backend`.
    pub fn new(backend: B, seg: &Weights, grasp: &Weights, opts: DetectorOptions) -> Result<Self> {
        let mut seg_config = opts.seg.clone();
        if let Some(s) = opts.workspace.confirming_under(opts.seg.box_score_thresh) {
            // Down to the unsure detections, which `cascade` sets apart.
            seg_config.box_score_thresh = s;
        }
        let seg_model = SegmentationModel::load(&backend, seg, seg_config)?;
        let grasp_net = GraspNetwork::load(&backend, grasp, None)?;
        if opts.crop_size == 0 || !opts.crop_size.is_multiple_of(grasp_net.size_multiple()) {
            return Err(Error::Input(format!(
                "crop size {} must be a positive multiple of {}",
                opts.crop_size,
                grasp_net.size_multiple()
            )));
        }
        Ok(Detector { backend, seg: seg_model, grasp: grasp_net, opts })
    }

    /// The options the detector runs with.
    pub fn options(&self) -> &DetectorOptions {
        &self.opts
    }

    /// Sets the camera of the next frames (None: [`Intrinsics::default_for`] their size), as a
    /// live camera or a caller with per-frame intrinsics needs.
    pub fn set_camera(&mut self, camera: Option<Intrinsics>) {
        self.opts.camera = camera;
    }

    /// Sets the camera-to-robot transform of the next frames.
    pub fn set_extrinsic(&mut self, extrinsic: Extrinsic) {
        self.opts.extrinsic = extrinsic;
    }

    /// The backend the detector runs on.
    pub fn backend(&self) -> &B {
        &self.backend
    }

    /// The grasp network's architecture.
    pub fn grasp_arch(&self) -> GraspArch {
        self.grasp.arch()
    }

    /// Runs the cascade on one frame from the detector's camera ([`DetectorOptions::camera`]).
    /// Its `timings_ms` end with `total`: the whole call, the release of its intermediate
    /// tensors included.
    pub fn detect(&self, frame: &RgbdFrame) -> Result<Detections> {
        let intr = self.opts.camera.unwrap_or_else(|| Intrinsics::default_for(frame.width, frame.height));
        self.detect_seen_by(frame, &intr)
    }

    /// [`Self::detect`] on a frame from camera `intr` (a data set whose frames each have their
    /// own intrinsics).
    pub fn detect_seen_by(&self, frame: &RgbdFrame, intr: &Intrinsics) -> Result<Detections> {
        let (w, h) = (frame.width, frame.height);
        let t_all = Instant::now();
        frame.check_depth_units()?;
        intr.check_size(w, h)?;
        if self.opts.workspace_box.is_some() && self.opts.extrinsic.is_identity() {
            return Err(Error::Input(
                "--workspace-box is a box in the robot frame: give the camera's pose in it (--extrinsic; Python T_robot_camera)"
                    .into(),
            ));
        }
        let mut d = self.cascade(frame, intr)?;
        d.timings_ms.push(("total".to_string(), ms(t_all)));
        Ok(d)
    }

    /// The cascade's stages (the intermediate tensors are freed when it returns).
    fn cascade(&self, frame: &RgbdFrame, intr: &Intrinsics) -> Result<Detections> {
        let b = &self.backend;
        let (w, h) = (frame.width, frame.height);
        let mut timings = Vec::new();
        let t = Instant::now();
        let (depth, holes) = frame.filled_depth()?;
        timings.push(("depth_fill".to_string(), ms(t)));

        let t = Instant::now();
        let image = self.seg.image(w, h, &frame.rgb, Some(&depth))?;
        let (seg, device_masks) = self.seg.forward_keeping_masks(b, &image, Some(intr.fx), self.opts.keep_tensors)?;
        timings.push(("segmentation".to_string(), ms(t)));
        for (k, v) in &seg.timings_ms {
            timings.push((format!("segmentation.{k}"), *v));
        }
        let mut tensors = Vec::new();
        if self.opts.keep_tensors {
            tensors.push(("transform.input".to_string(), seg.input.clone()));
            tensors.push(("rpn.proposals".to_string(), seg.proposals.clone()));
            for (i, f) in seg.fpn.iter().enumerate() {
                tensors.push((format!("backbone.fpn.{}", ["0", "1", "2", "3", "pool"][i]), f.clone()));
            }
        }
        let t = Instant::now();
        let (sure, device_masks, unsure) = self.set_apart_unsure(seg.detections, device_masks)?;
        let Filtered { kept: mut objects, masks: mut device_masks, dropped, support, fit: surface_fit } =
            self.workspace_filter(sure, device_masks, &frame.depth, intr, w, h)?;
        // A plane that explains the frame badly judges no pixel's height: no depth objects, no
        // raised grasp centres, no parts of one object.
        let relief = support
            .as_ref()
            .filter(|_| surface_fit == SurfaceFit::Fits)
            .map(|plane| Relief::new(&frame.depth, w, intr, plane));
        let mut depth_objects = 0;
        if let (Some(relief), true) = (&relief, self.opts.workspace.depth_objects) {
            let kept: Vec<(Vec<bool>, [f32; 4])> = objects
                .iter()
                .map(|o| (o.mask_prob.iter().map(|&p| p > self.opts.seg.mask_thresh).collect(), o.bbox))
                .collect();
            let min_area = (self.opts.workspace.min_object_px * (w * h) as f64 / (640.0 * 480.0)).ceil() as usize;
            let found = self.opts.workspace.uncovered_objects(relief, &kept, min_area.max(1), &unsure);
            if !found.is_empty() {
                let m = 28;
                let host = Tensor::new(&[found.len(), m, m], found.iter().flat_map(|o| o.box_mask(w, m)).collect())?;
                let up = b.upload(&host)?;
                device_masks = Some(match &device_masks {
                    Some(d) => b.concat(&[d, &up], 0)?,
                    None => up,
                });
                depth_objects = found.len();
                objects.extend(found.into_iter().map(|o| Detection {
                    bbox: o.bbox,
                    score: 0.0,
                    mask_prob: o.mask.iter().map(|&v| v as u8 as f32).collect(),
                }));
            }
        }
        timings.push(("workspace_prior".to_string(), ms(t)));
        let (mut dropped, mut _freed_on_return) = (dropped, Vec::new());
        if let Some(bx) = &self.opts.workspace_box {
            let t = Instant::now();
            let first_depth = objects.len() - depth_objects;
            let (thresh, extrinsic, raw) = (self.opts.seg.mask_thresh, &self.opts.extrinsic, &frame.depth);
            use rayon::prelude::*;
            let outside: Vec<bool> = objects
                .par_iter()
                .map(|o| {
                    // The mask's pixels within its box, on a grid of every second row and
                    // column: a share to well under a percent, at a quarter of the cost.
                    let [x1, y1, x2, y2] = o.bbox;
                    let (xs, ys) = (
                        (x1.max(0.0) as usize..(x2.ceil() as usize).min(w)).step_by(BOX_STEP),
                        (y1.max(0.0) as usize..(y2.ceil() as usize).min(h)).step_by(BOX_STEP),
                    );
                    let px = ys
                        .flat_map(|y| xs.clone().map(move |x| (x, y)))
                        .filter(|&(x, y)| o.mask_prob[y * w + x] > thresh);
                    bx.excludes(px, raw, w, intr, extrinsic)
                })
                .collect();
            dropped.outside_box = outside.iter().filter(|&&o| o).count();
            depth_objects -= outside[first_depth..].iter().filter(|&&o| o).count();
            let kept: Vec<usize> = (0..objects.len()).filter(|&i| !outside[i]).collect();
            if kept.len() < objects.len() {
                device_masks = match (&device_masks, kept.is_empty()) {
                    (Some(m), false) => Some(b.gather_rows(
                        m,
                        &b.upload(&Tensor::new(&[kept.len()], kept.iter().map(|&i| i as f32).collect())?)?,
                    )?),
                    _ => None,
                };
                // The dropped detections' full-frame masks are freed when the cascade returns,
                // as the kept ones are with the result, not inside this stage's timing.
                let (kept, out): (Vec<_>, Vec<_>) =
                    std::mem::take(&mut objects).into_iter().zip(&outside).partition(|(_, &o)| !o);
                objects = kept.into_iter().map(|(d, _)| d).collect();
                _freed_on_return = out.into_iter().map(|(d, _)| d).collect();
            }
            timings.push(("workspace_box".to_string(), ms(t)));
        }
        let scaling = Scaling {
            segmentation_input: seg.resized,
            grasp_crop_min_px: crop_side(self.opts.crop_size, self.opts.crop_focal_px, intr.fx),
        };
        let Some(device_masks) = device_masks else {
            let approach = if support.is_some() { self.opts.pose.approach } else { Approach::Camera };
            return Ok(Detections {
                grasps: Vec::new(),
                objects,
                dropped_by_workspace: dropped,
                support,
                surface_fit,
                depth_objects,
                timings_ms: timings,
                depth_holes_filled: holes,
                dropped_over_max_width: 0,
                grasps_outside_box: 0,
                approach,
                tensors,
                scaling,
            });
        };

        // Mask-D on the backend from the masks still there, then one batched grasp pass.
        let t = Instant::now();
        let s = self.opts.crop_size;
        let min_side = scaling.grasp_crop_min_px;
        let crops: Vec<Crop> = objects
            .iter()
            .map(|d| {
                let bb = [
                    d.bbox[0].max(0.0) as usize,
                    d.bbox[1].max(0.0) as usize,
                    (d.bbox[2].ceil() as usize).clamp(1, w) - 1,
                    (d.bbox[3].ceil() as usize).clamp(1, h) - 1,
                ];
                let bb = [bb[0].min(bb[2]), bb[1].min(bb[3]), bb[2], bb[3]];
                Crop::around(bb, w, h, s, min_side)
            })
            .collect();
        let boxes = Tensor::new(&[objects.len(), 4], objects.iter().flat_map(|d| d.bbox).collect())?;
        let n = w * h;
        let frame_t = Tensor::from_fn(&[1, 4, h, w], |i| {
            if i < 3 * n {
                frame.rgb[(i % n) * 3 + i / n] as f32
            } else {
                depth[i - 3 * n]
            }
        });
        let p = MaskD { size: s, layout: self.grasp.input_layout(), mask_thresh: self.opts.seg.mask_thresh };
        let batch =
            b.mask_d(&b.upload(&frame_t)?, &device_masks, &b.upload(&boxes)?, &b.upload(&crops_tensor(&crops))?, &p)?;
        let input = b.slice(&batch, SliceAxis { dim: 1, start: 0, end: 4, step: 1 })?;
        let crop_masks = b.slice(&batch, SliceAxis { dim: 1, start: 4, end: 5, step: 1 })?;
        let maps = self.grasp.forward(b, &input)?;
        let mut reads: Vec<&B::Tensor> = maps.as_array().to_vec();
        reads.push(&crop_masks);
        if self.opts.keep_tensors {
            reads.push(&input);
        }
        let host = b.download(&reads)?;
        crate::grasp::stage::check_maps(&host[..4])?;
        timings.push(("mask_d_and_grasp_network".to_string(), ms(t)));

        let t = Instant::now();
        let thresh = self.opts.seg.mask_thresh;
        // Each object's maps decoded in parallel (repeated objects and empty crops skipped), then the
        // grasps in object order.
        use rayon::prelude::*;
        let masks: Vec<&[f32]> = objects.iter().map(|o| o.mask_prob.as_slice()).collect();
        let repeated = crate::segmentation::repeated_masks::repeated(&masks, w, thresh, self.opts.duplicate_overlap);
        let (params, lambda) = (&self.opts.decode, self.opts.lambda);
        let prior = &self.opts.workspace;
        // Each object's first part, where touching masks of one height and colour are parts of one
        // object.
        let part_of = relief.as_ref().filter(|_| prior.merge_parts).map(|relief| {
            let kept: Vec<Vec<bool>> =
                masks.iter().zip(&repeated).map(|(m, &r)| m.iter().map(|&p| !r && p > thresh).collect()).collect();
            crate::workspace::first_part_of(&kept, &frame.rgb, relief)
        });
        let raised = relief.as_ref().filter(|_| prior.raised_grasp_centres).map(|r| r.raised(prior.min_height_m));
        let image_grasps: Vec<Option<ImageGrasp>> = (0..objects.len())
            .into_par_iter()
            .map(|i| {
                let crop = &crops[i];
                let mut cm: Vec<bool> = host[4].data()[i * s * s..(i + 1) * s * s].iter().map(|&v| v > 0.5).collect();
                if repeated[i] || !cm.iter().any(|&v| v) {
                    return None;
                }
                if let Some(raised) = &raised {
                    let on_raised: Vec<bool> =
                        crop.sample_nearest(raised, w, h).iter().zip(&cm).map(|(&r, &m)| r && m).collect();
                    if on_raised.iter().any(|&v| v) {
                        cm = on_raised;
                    }
                }
                object_grasp([&host[0], &host[1], &host[2], &host[3]], i, crop, &cm, params, lambda).1
            })
            .collect();
        // The table's normal for the approach, where a plane was found.
        let on_table = support.as_ref().filter(|_| self.opts.pose.approach == Approach::Table);
        let approach_used = if on_table.is_some() { Approach::Table } else { Approach::Camera };
        let mut grasps = Vec::new();
        for (i, g) in image_grasps.into_iter().enumerate() {
            if let Some(g) = g {
                grasps.push(self.robot_grasp(i, &objects[i], g, intr, &frame.depth, &depth, w, h, on_table));
            }
        }
        let found = grasps.len();
        if let Some(max) = self.opts.pose.max_width_m {
            grasps.retain(|g| g.width_open_m <= max);
        }
        let dropped_over_max_width = found - grasps.len();
        let before_box = grasps.len();
        if let Some(bx) = &self.opts.workspace_box {
            grasps.retain(|g| bx.contains(&Point3::from(g.robot_xyz_m)));
        }
        let grasps_outside_box = before_box - grasps.len();
        if let Some(part_of) = &part_of {
            // One grasp per object of several parts: the first part's that is left (in object order).
            let mut taken = vec![false; objects.len()];
            grasps.retain(|g| !std::mem::replace(&mut taken[part_of[g.object]], true));
        }
        if self.opts.extrinsic.is_identity() {
            // No hand-eye transform: the robot frame is the camera frame, whose z points into the
            // scene, so the highest object is the nearest to the camera.
            grasps.sort_by(|a, b| a.camera_xyz_m[2].total_cmp(&b.camera_xyz_m[2]));
        } else {
            grasps.sort_by(|a, b| b.robot_xyz_m[2].total_cmp(&a.robot_xyz_m[2]));
        }
        timings.push(("decode_and_transform".to_string(), ms(t)));
        if self.opts.keep_tensors {
            for (k, name) in ["grasp.pos", "grasp.cos", "grasp.sin", "grasp.width", "grasp.crop_mask", "grasp.input"]
                .iter()
                .enumerate()
            {
                tensors.push((name.to_string(), host[k].clone()));
            }
        }
        Ok(Detections {
            grasps,
            objects,
            dropped_by_workspace: dropped,
            support,
            surface_fit,
            depth_objects,
            timings_ms: timings,
            depth_holes_filled: holes,
            dropped_over_max_width,
            grasps_outside_box,
            approach: approach_used,
            tensors,
            scaling,
        })
    }

    /// The detections above the score threshold (the segmentation's own test) with their device
    /// masks (None when none is left), and the masks of those under it: the unsure detections
    /// that the segmentation ran down to [`WorkspacePrior::confirm_score`] for, which only
    /// confirm depth objects. The detections come by descending score, so the sure ones are the
    /// first rows.
    #[allow(clippy::type_complexity)]
    fn set_apart_unsure(
        &self,
        mut dets: Vec<Detection>,
        masks: Option<B::Tensor>,
    ) -> Result<(Vec<Detection>, Option<B::Tensor>, Vec<Vec<bool>>)> {
        let sure = dets.iter().take_while(|d| d.score > self.opts.seg.box_score_thresh).count();
        if sure == dets.len() {
            return Ok((dets, masks, Vec::new()));
        }
        let thresh = self.opts.seg.mask_thresh;
        let unsure = dets.split_off(sure).iter().map(|d| d.mask_prob.iter().map(|&p| p > thresh).collect()).collect();
        let masks = match masks {
            Some(m) if sure > 0 => Some(self.backend.slice(&m, SliceAxis { dim: 0, start: 0, end: sure, step: 1 })?),
            _ => None,
        };
        Ok((dets, masks, unsure))
    }

    /// The detections the workspace prior keeps (all of them with the prior off or a poor fit),
    /// their device masks (None when none is left), the dropped counts, the support plane and
    /// how well it fits ([`SurfaceFit`]).
    fn workspace_filter(
        &self,
        dets: Vec<Detection>,
        masks: Option<B::Tensor>,
        raw: &[f32],
        intr: &Intrinsics,
        w: usize,
        h: usize,
    ) -> Result<Filtered<B::Tensor>> {
        let prior = &self.opts.workspace;
        let masks = match masks {
            Some(m) if prior.enabled => m,
            other => {
                let fit = SurfaceFit::Off;
                return Ok(Filtered { kept: dets, masks: other, dropped: Dropped::default(), support: None, fit });
            }
        };
        if let Some(m) = &prior.mask {
            if m.len() != w * h {
                return Err(Error::Input(format!("the workspace mask has {} pixels, the frame {w} x {h}", m.len())));
            }
        }
        let support = SupportPlane::fit(raw, w, h, intr, prior.plane_tolerance_m, &self.opts.extrinsic);
        let thresh = self.opts.seg.mask_thresh;
        use rayon::prelude::*;
        let mut verdicts: Vec<Verdict> = dets
            .par_iter()
            .map(|d| {
                let m: Vec<bool> = d.mask_prob.iter().map(|&p| p > thresh).collect();
                prior.judge(&m, raw, w, intr, support.as_ref())
            })
            .collect();
        let fit = if support.is_some() { SurfaceFit::judge(&verdicts) } else { SurfaceFit::NoPlane };
        if fit == SurfaceFit::Poor {
            // The plane's verdicts are set aside; the user's mask still applies.
            verdicts.iter_mut().filter(|v| **v != Verdict::OutsideMask).for_each(|v| *v = Verdict::Object);
        }
        let dropped = Dropped::of(&verdicts);
        let keep: Vec<usize> = (0..dets.len()).filter(|&i| verdicts[i] == Verdict::Object).collect();
        if keep.len() == dets.len() {
            return Ok(Filtered { kept: dets, masks: Some(masks), dropped, support, fit });
        }
        let b = &self.backend;
        let kept_masks = if keep.is_empty() {
            None
        } else {
            Some(b.gather_rows(
                &masks,
                &b.upload(&Tensor::new(&[keep.len()], keep.iter().map(|&i| i as f32).collect())?)?,
            )?)
        };
        let kept: Vec<Detection> =
            dets.into_iter().zip(&verdicts).filter(|(_, v)| **v == Verdict::Object).map(|(d, _)| d).collect();
        Ok(Filtered { kept, masks: kept_masks, dropped, support, fit })
    }

    #[allow(clippy::too_many_arguments)]
    fn robot_grasp(
        &self,
        object: usize,
        d: &Detection,
        g: ImageGrasp,
        intr: &Intrinsics,
        raw: &[f32],
        filled: &[f32],
        w: usize,
        h: usize,
        table: Option<&SupportPlane>,
    ) -> RobotGrasp {
        let (xi, yi) = ((g.x.round().max(0.0) as usize).min(w - 1), (g.y.round().max(0.0) as usize).min(h - 1));
        let z = robust_depth(raw, w, h, xi, yi).unwrap_or(filled[yi * w + xi]) as f64;
        let surface = intr.deproject(g.x as f64, g.y as f64, z);
        // The gripper's opening axis in the image is (cos θ, -sin θ) (rows grow downwards).
        let (ct, st) = ((g.angle as f64).cos(), (g.angle as f64).sin());
        let axis = self.opts.extrinsic.direction(&Vector3::new(ct, -st, 0.0));
        let mut yaw = fold_half_turn(axis.y.atan2(axis.x));
        let metres_per_px = z * ((ct / intr.fx).powi(2) + (st / intr.fy).powi(2)).sqrt();
        // The pixels within the fingers' reach: no deeper than it below the grasp point along
        // the approach (the camera's axis, as `camera_pose`); a pixel without depth counts as
        // its mask says.
        let reach = z + self.opts.pose.finger_reach_m;
        let within = |i: usize| !has_depth(raw[i]) || raw[i] as f64 <= reach;
        let chord = self
            .opts
            .pose
            .fit_opening
            .then(|| opening::chord_px(&d.mask_prob, self.opts.seg.mask_thresh, w, h, &g, within));
        let clearance_px = (opening::MIN_CLEARANCE_M / metres_per_px) as f32;
        let g = match chord.flatten() {
            Some(chord) => {
                let g = opening::fit(&g, chord, clearance_px, self.opts.lambda);
                match self.opts.pose.max_width_m {
                    // A hair under the stroke, so that the round trip through pixels keeps it within.
                    Some(max) => {
                        let max_px = (max / metres_per_px) as f32 * (1.0 - 1e-5);
                        opening::within_stroke(&g, chord, clearance_px, max_px, self.opts.lambda)
                    }
                    None => g,
                }
            }
            None => g,
        };
        let (pc, camera_pose) = match table {
            Some(plane) => {
                // The object's points within its box, for its top over the grasp point.
                let thresh = self.opts.seg.mask_thresh;
                let [x1, y1, x2, y2] = d.bbox;
                let (xs, ys) = (
                    x1.max(0.0) as usize..(x2.ceil() as usize).min(w),
                    y1.max(0.0) as usize..(y2.ceil() as usize).min(h),
                );
                let points = ys
                    .flat_map(|y| xs.clone().map(move |x| (x, y)))
                    .filter(|&(x, y)| d.mask_prob[y * w + x] > thresh && has_depth(raw[y * w + x]))
                    .map(|(x, y)| intr.deproject(x as f64, y as f64, raw[y * w + x] as f64));
                let reach = self.opts.pose.finger_reach_m;
                let pc = point_below_top(&surface, points, &plane.normal, plane.offset, reach, TOP_RADIUS_M);
                (pc, Pose::on_table(&pc, g.angle as f64, intr, &plane.normal))
            }
            None => (surface, Pose::in_camera(&surface, g.angle as f64, intr)),
        };
        let pr = self.opts.extrinsic.point(&pc);
        let robot_pose = camera_pose.transformed(&self.opts.extrinsic);
        if table.is_some() {
            // The closing axis as the pose has it, parallel to the table.
            let y = robot_pose.axes().column(1).into_owned();
            yaw = fold_half_turn(y.y.atan2(y.x));
        }
        let offset = self.opts.pose.approach_offset_m;
        RobotGrasp {
            object,
            score: d.score,
            bbox: d.bbox,
            mask_area: d.mask_prob.iter().filter(|&&p| p > self.opts.seg.mask_thresh).count(),
            camera_xyz_m: [pc.x, pc.y, pc.z],
            robot_xyz_m: [pr.x, pr.y, pr.z],
            robot_yaw_rad: yaw,
            width_open_m: g.width_open as f64 * metres_per_px,
            width_close_m: g.width_close as f64 * metres_per_px,
            pre_grasp_camera_xyz_m: camera_pose.backed_off(offset),
            pre_grasp_robot_xyz_m: robot_pose.backed_off(offset),
            camera_pose,
            robot_pose,
            image: g,
        }
    }
}
