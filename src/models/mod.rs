//! The networks, written once over [`Backend`]: the grasp networks (SS-GD's and GR-ConvNet's)
//! and the Swin backbone.

pub mod grasp_net;
pub mod grconvnet;
pub mod segmentation;
pub mod swin;

use crate::backend::Backend;
use crate::core::error::{Error, Result};
use crate::core::shapes::{InputLayout, SliceAxis};
use crate::weights::Weights;

/// The four raw per-pixel output maps of a grasp network, each `[N, 1, H, W]`.
pub struct GraspMaps<T> {
    /// Grasp quality.
    pub pos: T,
    /// cos 2θ.
    pub cos: T,
    /// sin 2θ.
    pub sin: T,
    /// Opening width as a fraction of [`WIDTH_SCALE_PX`] pixels.
    pub width: T,
}

/// Pixels per unit of the width map (GR-ConvNet's convention, kept by SS-GD).
pub const WIDTH_SCALE_PX: f32 = 150.0;

impl<T> GraspMaps<T> {
    /// The maps in the order pos, cos, sin, width.
    pub fn as_array(&self) -> [&T; 4] {
        [&self.pos, &self.cos, &self.sin, &self.width]
    }
}

/// Which network a grasp weight file holds, and so how its input is normalised.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum GraspArch {
    /// The SS-GD grasp network: Mask-D input (masked RGB, then depth).
    Ssgd,
    /// GR-ConvNet grconvnet3: RGB-D input (depth, then RGB).
    Grconvnet,
}

impl GraspArch {
    /// The architecture of `w`: its `ssgd.arch` metadata, else recognised from its tensor names.
    pub fn of(w: &Weights) -> Result<Self> {
        match w.meta("ssgd.arch") {
            Some("grconvnet3") => return Ok(GraspArch::Grconvnet),
            Some("ssgd_grasp") => return Ok(GraspArch::Ssgd),
            _ => {}
        }
        if w.contains("encoder.0.0.weight") && w.contains("quality_head.weight") {
            Ok(GraspArch::Ssgd)
        } else if w.contains("conv1.weight") && w.contains("pos_output.weight") && w.contains("res1.conv1.weight") {
            Ok(GraspArch::Grconvnet)
        } else {
            Err(Error::Weights(format!(
                "{} holds neither an SS-GD grasp net nor a GR-ConvNet (ssgd.arch = {:?})",
                w.source(),
                w.meta("ssgd.arch")
            )))
        }
    }
}

/// A loaded grasp network of either architecture.
#[allow(clippy::large_enum_variant)] // one value per loaded model; boxing buys nothing
pub enum GraspNetwork<B: Backend> {
    /// SS-GD.
    Ssgd(grasp_net::SsgdGraspNet<B>),
    /// GR-ConvNet.
    Grconvnet(grconvnet::GrConvNet<B>),
}

impl<B: Backend> GraspNetwork<B> {
    /// Loads `w`, which must hold the architecture `expected` when given.
    pub fn load(b: &B, w: &Weights, expected: Option<GraspArch>) -> Result<Self> {
        let arch = GraspArch::of(w)?;
        if let Some(e) = expected {
            if e != arch {
                return Err(Error::Weights(format!(
                    "{} holds a {arch:?} network, but --model asks for {e:?}",
                    w.source()
                )));
            }
        }
        Ok(match arch {
            GraspArch::Ssgd => GraspNetwork::Ssgd(grasp_net::SsgdGraspNet::load(b, w)?),
            GraspArch::Grconvnet => GraspNetwork::Grconvnet(grconvnet::GrConvNet::load(b, w)?),
        })
    }

    /// The architecture.
    pub fn arch(&self) -> GraspArch {
        match self {
            GraspNetwork::Ssgd(_) => GraspArch::Ssgd,
            GraspNetwork::Grconvnet(_) => GraspArch::Grconvnet,
        }
    }

    /// The channels the network takes: GR-ConvNet's depth-then-RGB, SS-GD's Mask-D, or plain
    /// RGB-D for SS-GD weights trained on it (`"input": "rgbd"` in their `ssgd.config`).
    pub fn input_layout(&self) -> InputLayout {
        match self {
            GraspNetwork::Ssgd(n) if n.rgbd_input() => InputLayout::RgbD,
            GraspNetwork::Ssgd(_) => InputLayout::MaskD,
            GraspNetwork::Grconvnet(_) => InputLayout::DepthRgb,
        }
    }

    /// The input size must be a multiple of this.
    pub fn size_multiple(&self) -> usize {
        match self {
            GraspNetwork::Ssgd(_) => 8,
            GraspNetwork::Grconvnet(_) => 4,
        }
    }

    /// Runs the network on a `[N, 4, H, W]` batch.
    pub fn forward(&self, b: &B, x: &B::Tensor) -> Result<GraspMaps<B::Tensor>> {
        match self {
            GraspNetwork::Ssgd(n) => n.forward(b, x),
            GraspNetwork::Grconvnet(n) => n.forward(b, x),
        }
    }
}

/// Splits a `[N, 4, H, W]` head output into its four maps.
pub(crate) fn split_heads<B: Backend>(b: &B, heads: &B::Tensor) -> Result<GraspMaps<B::Tensor>> {
    let ch = |i: usize| b.slice(heads, SliceAxis { dim: 1, start: i, end: i + 1, step: 1 });
    Ok(GraspMaps { pos: ch(0)?, cos: ch(1)?, sin: ch(2)?, width: ch(3)? })
}

/// Checks that `x` is a `[N, 4, H, W]` batch with H and W multiples of `multiple`.
pub(crate) fn check_input(shape: &[usize], multiple: usize, model: &str) -> Result<()> {
    if shape.len() != 4
        || shape[1] != 4
        || !shape[2].is_multiple_of(multiple)
        || !shape[3].is_multiple_of(multiple)
        || shape[2] == 0
        || shape[3] == 0
    {
        return Err(Error::shape(
            "grasp network",
            format!("{model} needs [N, 4, H, W] with H, W multiples of {multiple}, got {shape:?}"),
        ));
    }
    Ok(())
}

/// Stacks the `[1, Cin, kh, kw]` weights and `[1]` biases of single-channel heads into one
/// `[heads, Cin, kh, kw]` conv, so that all heads run as one dispatch.
pub(crate) fn stack_heads(w: &Weights, prefixes: &[&str]) -> Result<(crate::Tensor, crate::Tensor)> {
    let mut weights = Vec::new();
    let mut biases = Vec::new();
    let mut shape: Option<Vec<usize>> = None;
    for p in prefixes {
        let t = w.get(&format!("{p}.weight"))?;
        let s = shape.get_or_insert_with(|| t.shape()[1..].to_vec()).clone();
        if t.rank() != 4 || t.shape()[1..] != s[..] {
            return Err(Error::Weights(format!("{p}.weight has shape {:?}, expected [k, {s:?}...]", t.shape())));
        }
        let b = w.get_shaped(&format!("{p}.bias"), &[t.shape()[0]])?;
        weights.extend_from_slice(t.data());
        biases.extend_from_slice(b.data());
    }
    let mut full = vec![biases.len()];
    full.extend(shape.unwrap_or_default());
    Ok((crate::Tensor::new(&full, weights)?, crate::Tensor::new(&[biases.len()], biases)?))
}
