//! The SS-GD cascade: RGB-D frame, depth hole filling, segmentation, per-object Mask-D batch
//! built on the backend from the masks already there, one batched grasp pass, one grasp per
//! object in image, camera and robot coordinates, highest first.
//!
//! [`Detector::detect`] runs the stages of `stages.rs` in turn, each a function with a named
//! output: `segment` (the detections with their device masks), the workspace prior
//! (`OnTable`: the objects on the support surface, with the depth's objects), the workspace box,
//! the batched grasp pass (`GraspMaps`) and the robot grasps (`RobotGrasps`). The options and
//! their checks are in `options.rs`, the result types in `result.rs`.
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

mod options;
mod result;
mod stages;

pub use options::{DetectorOptions, PoseOptions};
pub use result::{Detections, RobotGrasp, Scaling};

use crate::backend::gpu::{GpuBackend, GpuContext};
use crate::backend::Backend;
use crate::camera::{Extrinsic, Intrinsics};
use crate::core::error::{Error, Result};
use crate::core::sampling::crop_side;
use crate::frame::RgbdFrame;
use crate::grasp::pose::Approach;
use crate::models::segmentation::SegmentationModel;
use crate::models::{GraspArch, GraspNetwork};
use crate::weights::Weights;
use crate::Tensor;
use stages::RobotGrasps;
use std::sync::Arc;
use std::time::Instant;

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

/// Milliseconds since `t`.
fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// The stages' timings and kept tensors, in the order the stages ran.
#[derive(Default)]
struct StageLog {
    timings: Vec<(String, f64)>,
    tensors: Vec<(String, Tensor)>,
}

impl StageLog {
    /// Records stage `name` as having run since `t`.
    fn time(&mut self, name: &str, t: Instant) {
        self.timings.push((name.to_string(), ms(t)));
    }
}

impl<B: Backend> Detector<B> {
    /// Loads both models onto `backend`, once `opts` pass [`DetectorOptions::validate`] and the
    /// crop size is a multiple of what the grasp network takes.
    pub fn new(backend: B, seg: &Weights, grasp: &Weights, opts: DetectorOptions) -> Result<Self> {
        opts.validate()?;
        let mut seg_config = opts.seg.clone();
        if let Some(s) = opts.workspace.confirming_under(opts.seg.box_score_thresh) {
            // Down to the unsure detections, which the workspace prior sets apart.
            seg_config.box_score_thresh = s;
        }
        let seg_model = SegmentationModel::load(&backend, seg, seg_config)?;
        let grasp_net = GraspNetwork::load(&backend, grasp, None)?;
        if !opts.crop_size.is_multiple_of(grasp_net.size_multiple()) {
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

    /// The cascade's stages in turn (the intermediate tensors are freed when it returns).
    fn cascade(&self, frame: &RgbdFrame, intr: &Intrinsics) -> Result<Detections> {
        let mut log = StageLog::default();
        let t = Instant::now();
        let (depth, holes) = frame.filled_depth()?;
        log.time("depth_fill", t);
        let segmented = self.segment(frame, &depth, intr, &mut log)?;
        let t = Instant::now();
        let (mut table, unsure) = self.workspace_prior(segmented.detections, frame, intr)?;
        let relief = stages::relief(&table.support, table.fit, frame, intr);
        if let (Some(relief), true) = (&relief, self.opts.workspace.depth_objects) {
            let (w, h) = (frame.width, frame.height);
            table.depth_objects = self.add_depth_objects(&mut table.objects, relief, &unsure, w, h)?;
        }
        log.time("workspace_prior", t);
        // The detections the box drops are freed when the cascade returns, as the kept ones are
        // with the result, not inside the box's timing.
        let _outside_box = match &self.opts.workspace_box {
            Some(bx) => {
                let t = Instant::now();
                let (n, outside) = self.workspace_box(bx, &mut table.objects, &mut table.depth_objects, frame, intr)?;
                table.dropped.outside_box = n;
                log.time("workspace_box", t);
                outside
            }
            None => Vec::new(),
        };
        let scaling = Scaling {
            segmentation_input: segmented.resized,
            grasp_crop_min_px: crop_side(self.opts.crop_size, self.opts.crop_focal_px, intr.fx),
        };
        let grasps = match table.objects.masks.take() {
            Some(masks) => {
                let t = Instant::now();
                let maps = self.batched_grasp(&table.objects.dets, &masks, frame, &depth, scaling.grasp_crop_min_px)?;
                log.time("mask_d_and_grasp_network", t);
                let t = Instant::now();
                let grasps = self.robot_grasps(&table, relief.as_ref(), &maps, frame, &depth, intr);
                log.time("decode_and_transform", t);
                if self.opts.keep_tensors {
                    let names =
                        ["grasp.pos", "grasp.cos", "grasp.sin", "grasp.width", "grasp.crop_mask", "grasp.input"];
                    log.tensors.extend(names.iter().map(|n| n.to_string()).zip(maps.host));
                }
                grasps
            }
            None => RobotGrasps::none(if table.support.is_some() { self.opts.pose.approach } else { Approach::Camera }),
        };
        Ok(Detections {
            grasps: grasps.grasps,
            objects: table.objects.dets,
            dropped_by_workspace: table.dropped,
            support: table.support,
            surface_fit: table.fit,
            depth_objects: table.depth_objects,
            timings_ms: log.timings,
            depth_holes_filled: holes,
            dropped_over_max_width: grasps.over_max_width,
            grasps_outside_box: grasps.outside_box,
            approach: grasps.approach,
            tensors: log.tensors,
            scaling,
        })
    }
}
