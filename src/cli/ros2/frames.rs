//! What the node and the bag replay share: pairing the latest colour and depth images with the
//! camera's info and its pose in the planning frame, and one frame through the cascade into the
//! messages they publish.

use super::convert;
use super::msgs::{CameraInfo, GraspArray, Header, Image, MarkerArray, PoseArray, TransformStamped};
use super::tf::TfTree;
use crate::camera::Extrinsic;
use crate::cli::args::Cascade;
use crate::core::error::{Error, Result};
use std::time::Instant;

/// One frame ready for the cascade.
pub struct Job {
    /// The colour image.
    pub colour: Image,
    /// The depth aligned to it.
    pub depth: Image,
    /// The colour camera's info.
    pub info: CameraInfo,
    /// The camera's pose in the planning frame.
    pub camera_in_planning: Extrinsic,
}

/// Why no frame is ready.
pub enum NotReady {
    /// No new colour and depth pair within the tolerance.
    Waiting,
    /// No CameraInfo yet.
    NoInfo,
    /// The camera's frame is not connected to the planning frame: its name.
    NoTransform(String),
}

/// The latest inputs, paired into frames.
pub struct Pairer {
    colour: Option<Image>,
    depth: Option<Image>,
    info: Option<CameraInfo>,
    tree: TfTree,
    tolerance_s: f64,
    planning_frame: String,
}

impl Pairer {
    /// Pairs images whose stamps are at most `tolerance_s` apart, posed in `planning_frame`.
    pub fn new(tolerance_s: f64, planning_frame: &str) -> Self {
        Pairer {
            colour: None,
            depth: None,
            info: None,
            tree: TfTree::default(),
            tolerance_s,
            planning_frame: planning_frame.to_string(),
        }
    }

    /// A colour image arrived.
    pub fn colour(&mut self, m: Image) {
        self.colour = Some(m);
    }

    /// A depth image arrived.
    pub fn depth(&mut self, m: Image) {
        self.depth = Some(m);
    }

    /// A CameraInfo arrived.
    pub fn info(&mut self, m: CameraInfo) {
        self.info = Some(m);
    }

    /// Transforms arrived (`/tf_static` or `/tf`).
    pub fn transforms(&mut self, t: &[TransformStamped]) {
        self.tree.insert(t);
    }

    /// The frame of the latest colour and depth images, when their stamps agree, the camera's
    /// info has come and its pose in the planning frame is known (the pair is then used up).
    pub fn take(&mut self) -> std::result::Result<Job, NotReady> {
        let (Some(c), Some(d)) = (&self.colour, &self.depth) else { return Err(NotReady::Waiting) };
        if (c.header.stamp.seconds() - d.header.stamp.seconds()).abs() > self.tolerance_s {
            return Err(NotReady::Waiting);
        }
        let Some(info) = &self.info else { return Err(NotReady::NoInfo) };
        let Some(t) = self.tree.lookup(&self.planning_frame, &c.header.frame_id) else {
            return Err(NotReady::NoTransform(c.header.frame_id.clone()));
        };
        let info = info.clone();
        let (colour, depth) = (self.colour.take().unwrap_or_default(), self.depth.take().unwrap_or_default());
        Ok(Job { colour, depth, info, camera_in_planning: Extrinsic(t) })
    }

    /// The warning for `r`, None for [`NotReady::Waiting`].
    pub fn warning(&self, r: &NotReady, info_topic: &str) -> Option<String> {
        match r {
            NotReady::Waiting => None,
            NotReady::NoInfo => Some(format!("no CameraInfo on {info_topic} yet")),
            NotReady::NoTransform(frame) => Some(format!(
                "no transform from {frame:?} to the planning frame {:?} (on /tf_static or /tf): no grasps published",
                self.planning_frame
            )),
        }
    }
}

/// The messages of one frame: its poses, grasps and markers.
pub type Outputs = (PoseArray, GraspArray, MarkerArray);

/// Runs the cascade on `job` and gives its messages in `planning_frame`: `Ok(Err(warning))` for a
/// bad frame (its messages or its depth: warned about, and the caller goes on), `Err` for a
/// failure of the cascade itself (the GPU lost, broken weights).
pub fn process(
    det: &mut dyn Cascade,
    job: &Job,
    planning_frame: &str,
    approach_offset_m: f64,
) -> Result<std::result::Result<Outputs, String>> {
    let t = Instant::now();
    let input =
        convert::intrinsics(&job.info).and_then(|intr| Ok((convert::frame(&job.colour, &job.depth, &job.info)?, intr)));
    let (frame, intr) = match input {
        Ok(v) => v,
        Err(e) => return Ok(Err(format!("{e}: frame skipped"))),
    };
    det.set_extrinsic(job.camera_in_planning);
    let d = match det.detect_seen_by(&frame, &intr) {
        Ok(d) => d,
        Err(e @ Error::Input(_)) => return Ok(Err(format!("{e}: frame skipped"))),
        Err(e) => return Err(e),
    };
    let header = Header { stamp: job.colour.header.stamp, frame_id: planning_frame.to_string() };
    let latency_ms = t.elapsed().as_secs_f64() * 1e3;
    Ok(Ok(convert::messages(&d, &header, approach_offset_m, latency_ms)))
}
