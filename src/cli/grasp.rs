//! `ssgd grasp`: the grasp stage alone on an RGB-D image, with optional object masks.

use super::args::{BackendArgs, FrameArgs, GraspOptions, JsonArgs};
use super::{dump, emit_json};
use crate::backend::choice::backend_labels;
use crate::backend::Backend;
use crate::core::error::Result;
use crate::frame::{Mask, RgbdFrame};
use crate::grasp::stage::{GraspRun, GraspStage};
use crate::io::image;
use crate::models::{GraspArch, GraspNetwork};
use crate::output::grasp_stage_json;
use crate::weights::Weights;
use crate::{overlay, with_backend};
use clap::ValueEnum;
use std::path::PathBuf;

/// Grasp network architecture named on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ModelChoice {
    /// The SS-GD grasp network (Mask-D input).
    Ssgd,
    /// GR-ConvNet grconvnet3 (RGB-D input).
    Grconvnet,
}

/// Arguments of `ssgd grasp`.
#[derive(clap::Args)]
pub struct GraspArgs {
    /// The RGB-D input.
    #[command(flatten)]
    pub frame: FrameArgs,
    /// Grasp network and options.
    #[command(flatten)]
    pub grasp: GraspOptions,
    /// Network architecture; by default the one the weights declare. A mismatch is an error.
    #[arg(long, value_enum)]
    pub model: Option<ModelChoice>,
    /// Object mask images (non-zero = object), one grasp each. Without masks the whole image
    /// goes through the network and GR-ConvNet's peak detection picks the grasps.
    #[arg(long, num_args = 1..)]
    pub mask: Vec<PathBuf>,
    /// Where to run.
    #[command(flatten)]
    pub backend: BackendArgs,
    /// Grasps to report without masks (peaks, highest first).
    #[arg(long, default_value_t = 1)]
    pub max_grasps: usize,
    /// Where the JSON goes.
    #[command(flatten)]
    pub out: JsonArgs,
    /// Write a PNG of the RGB image with each grasp drawn.
    #[arg(long)]
    pub overlay: Option<PathBuf>,
    /// Write the network input, raw maps and decoded maps as .npy files in this folder.
    #[arg(long)]
    pub dump_dir: Option<PathBuf>,
}

fn run_on<B: Backend>(
    b: &B,
    a: &GraspArgs,
    frame: &RgbdFrame,
    masks: &[Mask],
    weights: &Weights,
) -> Result<(GraspRun, GraspArch)> {
    let expected = a.model.map(|m| match m {
        ModelChoice::Ssgd => GraspArch::Ssgd,
        ModelChoice::Grconvnet => GraspArch::Grconvnet,
    });
    let net = GraspNetwork::load(b, weights, expected)?;
    let arch = net.arch();
    let mut stage = GraspStage::new(net);
    stage.crop_size = a.grasp.crop_size;
    stage.lambda = a.grasp.lambda;
    let run = if masks.is_empty() {
        stage.whole_image(b, frame, a.max_grasps)?
    } else {
        stage.per_object(b, frame, masks)?
    };
    Ok((run, arch))
}

/// Runs `ssgd grasp`.
pub fn run(a: &GraspArgs) -> Result<()> {
    let mut frame = a.frame.load()?;
    frame.check_depth_units()?;
    let holes = frame.fill_depth_holes()?;
    let masks = a.mask.iter().map(|p| image::read_mask(p, frame.width, frame.height)).collect::<Result<Vec<_>>>()?;
    let weights = a.grasp.open()?;
    let any = a.backend.select()?;
    let ((run, arch), (backend, adapter)) =
        with_backend!(&any, b => (run_on(b, a, &frame, &masks, &weights)?, backend_labels(b)));
    if let Some(dir) = &a.dump_dir {
        dump(
            dir,
            &[
                ("grasp.input", &run.input),
                ("grasp.pos", &run.maps[0]),
                ("grasp.cos", &run.maps[1]),
                ("grasp.sin", &run.maps[2]),
                ("grasp.width", &run.maps[3]),
                ("grasp.q", &run.decoded[0]),
                ("grasp.angle", &run.decoded[1]),
                ("grasp.width_px", &run.decoded[2]),
            ],
        )?;
    }
    if let Some(path) = &a.overlay {
        let mut img = overlay::base(&frame);
        for (i, m) in masks.iter().enumerate() {
            overlay::tint(&mut img, &m.data, overlay::colour(i), 0.35);
        }
        for (rank, g) in run.grasps.iter().enumerate() {
            overlay::draw_grasp(&mut img, &g.grasp, rank);
        }
        image::write_png(path, &img)?;
    }
    let v = grasp_stage_json(&run, arch, holes, backend, &adapter, frame.width, frame.height);
    emit_json(&v, a.out.json.as_deref())
}
