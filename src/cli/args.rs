//! The argument groups the commands share, each declared once and flattened into the commands
//! that take it (`#[command(flatten)]`), and the default weight files.

use crate::backend::choice::{backend_labels, AnyBackend, BackendChoice};
use crate::backend::Backend;
use crate::camera::{Extrinsic, Intrinsics};
use crate::core::error::{Error, Result};
use crate::frame::RgbdFrame;
use crate::grasp::pose::Approach;
use crate::io::image;
use crate::models::segmentation::SegConfig;
use crate::pipeline::{Detections, Detector, DetectorOptions, PoseOptions};
use crate::weights::{Shipped, Weights};
use crate::workspace::{WorkspaceBox, WorkspacePrior};
use std::path::PathBuf;

/// `--camera`: the frame's intrinsics.
#[derive(clap::Args, Clone)]
pub struct CameraArgs {
    /// Intrinsics JSON {"fx","fy","cx","cy","width","height"}; default: the example scenes'
    /// camera (fx = fy = 615 at 640 x 480) scaled to the image.
    #[arg(long)]
    pub camera: Option<PathBuf>,
}

impl CameraArgs {
    /// The intrinsics, read and checked (None when not given).
    pub fn load(&self) -> Result<Option<Intrinsics>> {
        self.camera.as_deref().map(Intrinsics::load).transpose()
    }
}

/// `--backend` and `--threads`: where to run.
#[derive(clap::Args, Clone)]
pub struct BackendArgs {
    /// Where to run: `auto` (a hardware GPU adapter, else the CPU), `gpu` (any adapter, lavapipe
    /// included) or `cpu`.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// CPU threads: rayon's pool, which runs the CPU backend and the host-side steps of either
    /// backend (also `RAYON_NUM_THREADS`); default: all cores.
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    pub threads: Option<u16>,
}

impl BackendArgs {
    /// Sizes the thread pool to `--threads` (once per process), then opens the chosen backend.
    pub fn select(&self) -> Result<AnyBackend> {
        if let Some(n) = self.threads {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n.into())
                .build_global()
                .map_err(|e| Error::Input(format!("--threads {n}: {e}")))?;
        }
        AnyBackend::select(self.backend)
    }
}

/// `--json`: where the JSON result goes.
#[derive(clap::Args, Clone)]
pub struct JsonArgs {
    /// Write the JSON result to this file (whole or not at all) instead of stdout.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// A positive, finite number.
fn positive<T>(s: &str) -> std::result::Result<T, String>
where
    T: std::str::FromStr + Copy + Into<f64>,
    T::Err: std::fmt::Display,
{
    let v: T = s.parse().map_err(|e| format!("{e}"))?;
    let x: f64 = v.into();
    if x.is_finite() && x > 0.0 {
        Ok(v)
    } else {
        Err(format!("{x} is not a positive number"))
    }
}

/// The RGB-D input files of `grasp` and `detect`.
#[derive(clap::Args)]
pub struct FrameArgs {
    /// RGB image (PNG or JPEG).
    #[arg(long)]
    pub rgb: PathBuf,
    /// Depth: 16-bit PNG (units of --depth-scale metres), float32 TIFF or .npy in metres.
    #[arg(long)]
    pub depth: PathBuf,
    /// Metres per unit of a PNG depth map.
    #[command(flatten)]
    pub depth_scale: DepthScaleArg,
}

/// `--depth-scale`, wherever a depth file is read.
#[derive(clap::Args, Clone, Copy)]
pub struct DepthScaleArg {
    /// Metres per unit of a PNG depth map (0.001: millimetres, as RealSense writes them).
    #[arg(long, default_value_t = 0.001, value_parser = positive::<f32>)]
    pub depth_scale: f32,
}

impl FrameArgs {
    /// The frame these files hold (see [`image::read_frame`]).
    pub fn load(&self) -> Result<RgbdFrame> {
        image::read_frame(&self.rgb, &self.depth, self.depth_scale.depth_scale)
    }
}

/// `--seg-weights`: the segmentation model.
#[derive(clap::Args, Clone)]
pub struct SegWeightsArgs {
    /// Segmentation weights (safetensors, the reference model's state_dict keys); default: the
    /// shipped model, $SSGD_WEIGHTS_DIR/ssgd_seg.safetensors when that is set, else the copy
    /// built into ssgd.
    #[arg(long)]
    pub seg_weights: Option<PathBuf>,
}

impl SegWeightsArgs {
    /// The weights, opened.
    pub fn open(&self) -> Result<Weights> {
        Weights::open_or_shipped(self.seg_weights.as_deref(), Shipped::Segmentation)
    }
}

/// How a frame is scaled for the networks (`--resize`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Resize {
    /// To the focal lengths the weights were trained at (their `ssgd.config` `focal_px`), from
    /// the camera's intrinsics: objects keep the size in pixels the networks learnt, whatever
    /// the camera's resolution and field of view. A frame already in that range, or weights
    /// that declare none, are resized by the sizes.
    Focal,
    /// By the sizes alone (torchvision's --min-size / --max-size rule), the grasp crops at the
    /// frame's own pixels.
    Size,
}

/// Segmentation thresholds shared by `segment`, `detect` and the cascade evaluations.
#[derive(clap::Args, Clone)]
pub struct SegOptions {
    /// How frames are scaled for the segmentation and, in the cascade, the grasp crops:
    /// `focal` brings the camera's focal length to the one the weights were trained at (a
    /// 1280 x 720 frame is not shrunk to --max-size as a 640 x 480 one is), `size` uses the
    /// sizes alone. Frames of the cameras the weights were trained at (fx 600-630 at 640 x 480)
    /// come out the same either way.
    #[arg(long, value_enum, default_value_t = Resize::Focal)]
    pub resize: Resize,
    /// Resize so that the shorter side is this (unless the longer would pass --max-size);
    /// default: the weights' `ssgd.config` min_size, else torchvision's 800.
    #[arg(long)]
    pub min_size: Option<usize>,
    /// Longest side after resizing; default: the weights' `ssgd.config` max_size, else 1333.
    #[arg(long)]
    pub max_size: Option<usize>,
    /// Detection score threshold; default: the weights' `ssgd.config` score_thresh, else
    /// torchvision's 0.05.
    #[arg(long)]
    pub score_thresh: Option<f32>,
    /// Detection NMS IoU threshold.
    #[arg(long, default_value_t = SegConfig::default().box_nms_thresh)]
    pub nms_thresh: f32,
    /// Maximum detections per image (at least 1).
    #[arg(long, default_value_t = SegConfig::default().detections_per_img)]
    pub detections: usize,
    /// Mask probability threshold.
    #[arg(long, default_value_t = SegConfig::default().mask_thresh)]
    pub mask_thresh: f32,
}

impl SegOptions {
    /// `ssgd detect`'s defaults: the thresholds of the command line, the score threshold and
    /// sizes the weights declare.
    pub fn detection() -> Self {
        let d = SegConfig::default();
        SegOptions {
            resize: Resize::Focal,
            min_size: None,
            max_size: None,
            score_thresh: None,
            nms_thresh: d.box_nms_thresh,
            detections: d.detections_per_img,
            mask_thresh: d.mask_thresh,
        }
    }

    /// torchvision's evaluation thresholds (score 0.05, NMS 0.5, 100 detections, masks at 0.5)
    /// with the sizes the weights were trained at.
    pub fn evaluation() -> Self {
        SegOptions { score_thresh: Some(0.05), ..Self::detection() }
    }

    /// The model configuration these options describe, sizes defaulting to those the weights
    /// were trained at (`ssgd.config` metadata); checked where it is used
    /// ([`SegConfig::validate`], by [`crate::models::segmentation::SegmentationModel::load`]).
    pub fn config(&self, weights: &Weights) -> Result<SegConfig> {
        let declared = SegConfig::declared_by(weights)?;
        let min_size = self.min_size.unwrap_or(declared.min_size);
        let max_size = self.max_size.unwrap_or(declared.max_size);
        let score_thresh = self.score_thresh.unwrap_or(declared.box_score_thresh);
        let focal_px = match self.resize {
            Resize::Focal => declared.focal_px,
            Resize::Size => None,
        };
        Ok(SegConfig {
            min_size,
            max_size,
            focal_px,
            box_score_thresh: score_thresh,
            box_nms_thresh: self.nms_thresh,
            detections_per_img: self.detections,
            mask_thresh: self.mask_thresh,
            ..SegConfig::default()
        })
    }
}

/// The grasp stage's model and options, shared by `grasp`, `detect` and the cascade evaluations.
#[derive(clap::Args, Clone)]
pub struct GraspOptions {
    /// Grasp network weights (SS-GD or GR-ConvNet, safetensors); default: the shipped SS-GD net,
    /// $SSGD_WEIGHTS_DIR/ssgd_grasp.safetensors when that is set, else the copy built into ssgd.
    #[arg(long, alias = "weights")]
    pub grasp_weights: Option<PathBuf>,
    /// Side of the per-object grasp crops, pixels (a multiple of 8).
    #[arg(long, default_value_t = DetectorOptions::default().crop_size)]
    pub crop_size: usize,
    /// Closing width as a fraction of the opening width (the paper's λ), in (0, 1].
    #[arg(long, default_value_t = crate::grasp::DEFAULT_LAMBDA)]
    pub lambda: f32,
}

impl GraspOptions {
    /// The weights file, opened (λ is checked where it is used: [`crate::grasp::check_lambda`]).
    pub fn open(&self) -> Result<Weights> {
        Weights::open_or_shipped(self.grasp_weights.as_deref(), Shipped::Grasp)
    }
}

/// The workspace prior's options, shared by `detect` and the cascade evaluations.
#[derive(clap::Args, Clone)]
pub struct WorkspaceArgs {
    /// Keep every detection: no support-plane fit, no dropping of flat detections (table texture,
    /// shadows, the floor) or of those whose foot lies past the table's edge (furniture, people).
    #[arg(long)]
    pub no_workspace_prior: bool,
    /// Do not add, as objects, the raised patches of the depth on the support surface that no
    /// detection covers (objects the segmentation missed; their grasps have "source": "depth").
    #[arg(long)]
    pub no_depth_objects: bool,
    /// Let a grasp's centre lie anywhere on its object's mask; by default it lies on a mask pixel
    /// that rises above the support plane (not on the table seen through a ring or a handle, or
    /// where the mask spills onto the table), unless the mask has none.
    #[arg(long)]
    pub grasp_anywhere_on_mask: bool,
    /// Give every mask its own grasp; by default touching masks that meet at one height and in one
    /// colour (a box's faces reported as two detections, the rest of an object found in the
    /// depth) are parts of one object and get one grasp, that of the first of them left with one.
    #[arg(long)]
    pub grasp_every_part: bool,
    /// Workspace mask image of the frame's size (non-zero = workspace, as GraspNet's
    /// workspace_mask.png): detections with less than half of their pixels inside are dropped.
    #[arg(long)]
    pub workspace: Option<PathBuf>,
    /// Where the arm may grasp, a box in the robot frame of --extrinsic:
    /// xmin,xmax,ymin,ymax,zmin,zmax (metres). Detections with fewer than half of their points
    /// (their mask's depth, carried to the robot frame) inside, and grasps whose position lies
    /// outside, are dropped (JSON workspace.dropped_outside_box), with or without the prior: no
    /// grasp on the robot itself or past the table's edge.
    #[arg(long, value_name = "XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX", allow_hyphen_values = true)]
    pub workspace_box: Option<String>,
    /// RANSAC inlier distance of the support-plane fit, metres.
    #[arg(long, default_value_t = WorkspacePrior::default().plane_tolerance_m)]
    pub plane_tolerance: f64,
    /// Height above the support plane from which a pixel belongs to an object, metres; a
    /// detection needs half of its pixels with depth above it.
    #[arg(long, default_value_t = WorkspacePrior::default().min_height_m)]
    pub min_height: f64,
    /// Detections scored from this up to the score threshold count as no object by themselves,
    /// but confirm a depth object they and the depth agree on: an uncovered part of a detected
    /// object's core that touches the detections too long to count as another object by its
    /// shape alone (a drill's battery against a bowl), when each covers half of the other. At or
    /// above the score threshold: off.
    #[arg(long, default_value_t = WorkspacePrior::default().confirm_score)]
    pub confirm_score: f32,
}

impl WorkspaceArgs {
    /// The prior these options describe, the workspace mask read at `width x height` (checked
    /// by [`WorkspacePrior::validate`] when a detector is built).
    pub fn prior(&self, width: usize, height: usize) -> Result<WorkspacePrior> {
        let mask = self.workspace.as_deref().map(|p| image::read_mask(p, width, height).map(|m| m.data)).transpose()?;
        Ok(WorkspacePrior {
            enabled: !self.no_workspace_prior,
            plane_tolerance_m: self.plane_tolerance,
            min_height_m: self.min_height,
            mask,
            depth_objects: !self.no_depth_objects,
            raised_grasp_centres: !self.grasp_anywhere_on_mask,
            merge_parts: !self.grasp_every_part,
            confirm_score: self.confirm_score,
            ..WorkspacePrior::default()
        })
    }
}

/// How `detect` gives the grasps' poses.
#[derive(clap::Args, Clone)]
pub struct PoseArgs {
    /// Along which direction the gripper approaches: "table", against the support plane's normal
    /// (straight down onto the table from any camera; the fingers' line parallel to the table;
    /// the grasp point the finger reach below the object's top at its middle along the view; the
    /// camera's axis where no plane is found, as the JSON's "approach" says), or "camera", along
    /// the camera's optical axis from the grasp pixel's surface point.
    #[arg(long, default_value = "table", value_parser = approach_of)]
    pub approach: Approach,
    /// Pre-grasp standoff along the approach axis, metres (each grasp's "pre_grasp" position).
    #[arg(long, default_value_t = PoseOptions::default().approach_offset_m)]
    pub approach_offset: f64,
    /// The gripper's largest opening, metres: a wider opening is narrowed to it where the
    /// object's width along the grasp axis on its mask, with 5 mm beside each finger, fits within
    /// it (not with --opening-as-predicted); grasps still wider are dropped (and counted in
    /// "dropped_over_max_width"); default: no limit.
    #[arg(long)]
    pub max_width: Option<f64>,
    /// Keep the grasp network's opening even where its closing width (0.4 x the opening) would
    /// stay wider than the object and never squeeze it; by default such an opening is narrowed
    /// until the closing width is 0.8 x the object's width along the grasp axis on its mask,
    /// within --finger-reach of depth past the grasp point, where the fingertips close (leaving
    /// at least 5 mm beside each finger).
    #[arg(long)]
    pub opening_as_predicted: bool,
    /// How far past the grasp point's surface, along the approach, the gripper's fingertips
    /// close, metres: the opening fit measures the object's width over the mask pixels no
    /// deeper than this below the grasp point (the fingers of the benchmark's gripper: 0.02).
    #[arg(long, default_value_t = PoseOptions::default().finger_reach_m)]
    pub finger_reach: f64,
    /// The camera frame's name in the poses (OpenCV optical frame: x right, y down, z forward).
    #[arg(long, default_value_t = PoseOptions::default().camera_frame_id)]
    pub camera_frame_id: String,
    /// The robot frame's name in the poses (the frame the extrinsic maps into).
    #[arg(long, default_value_t = PoseOptions::default().robot_frame_id)]
    pub robot_frame_id: String,
}

/// `--approach table|camera`.
fn approach_of(s: &str) -> std::result::Result<Approach, String> {
    Approach::from_name(s).ok_or_else(|| format!("{s:?}: expected table or camera"))
}

impl PoseArgs {
    /// The pose options these arguments describe.
    pub fn options(&self) -> PoseOptions {
        PoseOptions {
            approach: self.approach,
            approach_offset_m: self.approach_offset,
            max_width_m: self.max_width,
            fit_opening: !self.opening_as_predicted,
            finger_reach_m: self.finger_reach,
            camera_frame_id: self.camera_frame_id.clone(),
            robot_frame_id: self.robot_frame_id.clone(),
        }
    }
}

/// Everything the full cascade takes besides its input: models, thresholds, the workspace prior
/// and the backend (`detect`, `eval detect`, `eval real`).
#[derive(clap::Args)]
pub struct CascadeArgs {
    /// Segmentation weights.
    #[command(flatten)]
    pub seg_weights: SegWeightsArgs,
    /// Segmentation thresholds.
    #[command(flatten)]
    pub seg: SegOptions,
    /// Grasp network and options.
    #[command(flatten)]
    pub grasp: GraspOptions,
    /// The support-plane workspace prior.
    #[command(flatten)]
    pub workspace: WorkspaceArgs,
    /// Where to run.
    #[command(flatten)]
    pub backend: BackendArgs,
}

impl CascadeArgs {
    /// The detector options for `width x height` frames seen through `camera` (default
    /// intrinsics when None), with the weights' declared sizes, score threshold and focal
    /// lengths.
    pub fn options(
        &self,
        seg: &Weights,
        grasp: &Weights,
        width: usize,
        height: usize,
        camera: Option<Intrinsics>,
    ) -> Result<DetectorOptions> {
        Ok(DetectorOptions {
            seg: self.seg.config(seg)?,
            workspace: self.workspace.prior(width, height)?,
            crop_size: self.grasp.crop_size,
            crop_focal_px: match self.seg.resize {
                Resize::Focal => grasp.focal_px()?,
                Resize::Size => None,
            },
            lambda: self.grasp.lambda,
            camera,
            workspace_box: self.workspace.workspace_box.as_deref().map(WorkspaceBox::parse).transpose()?,
            ..Default::default()
        })
    }

    /// Opens both weight files, then the backend, and hands them to `f` with a detector built
    /// on that backend from `opts(seg weights, grasp weights)`.
    pub fn with_detector<T>(
        &self,
        opts: impl FnOnce(&Weights, &Weights) -> Result<DetectorOptions>,
        f: impl FnOnce(&mut dyn Cascade) -> Result<T>,
    ) -> Result<T> {
        let seg = self.seg_weights.open()?;
        let grasp = self.grasp.open()?;
        let opts = opts(&seg, &grasp)?;
        match self.backend.select()? {
            AnyBackend::Cpu(b) => f(&mut Detector::new(b, &seg, &grasp, opts)?),
            AnyBackend::Gpu(b) => f(&mut Detector::new(*b, &seg, &grasp, opts)?),
        }
    }
}

/// A detector on whichever backend was chosen.
pub trait Cascade {
    /// Runs the cascade on one frame from the detector's camera.
    fn detect(&self, frame: &RgbdFrame) -> Result<Detections>;
    /// Runs the cascade on one frame from camera `camera`.
    fn detect_seen_by(&self, frame: &RgbdFrame, camera: &Intrinsics) -> Result<Detections>;
    /// `"cpu"` or `"gpu"`, and the adapter name.
    fn labels(&self) -> (&'static str, String);
    /// Sets the camera-to-robot transform of the next frames.
    fn set_extrinsic(&mut self, extrinsic: Extrinsic);
}

impl<B: Backend> Cascade for Detector<B> {
    fn detect(&self, frame: &RgbdFrame) -> Result<Detections> {
        Detector::detect(self, frame)
    }
    fn detect_seen_by(&self, frame: &RgbdFrame, camera: &Intrinsics) -> Result<Detections> {
        Detector::detect_seen_by(self, frame, camera)
    }
    fn labels(&self) -> (&'static str, String) {
        backend_labels(self.backend())
    }
    fn set_extrinsic(&mut self, extrinsic: Extrinsic) {
        Detector::set_extrinsic(self, extrinsic)
    }
}
