//! GR-ConvNet grconvnet3 (`GenerativeResnet`), loading the official state_dict keys; the channel
//! size is read from `conv1.weight`. Batch norms are folded into their convs at load.

use super::{check_input, split_heads, stack_heads, GraspMaps};
use crate::backend::Backend;
use crate::core::error::{Error, Result};
use crate::core::shapes::{Activation, Conv2d, ConvTranspose2d};
use crate::nn::{Conv, Deconv};
use crate::weights::Weights;

/// grconvnet3 on backend `B`.
pub struct GrConvNet<B: Backend> {
    stem: [Conv<B>; 3],
    res: Vec<(Conv<B>, Conv<B>)>,
    up: [Deconv<B>; 3],
    heads: Conv<B>,
    channels: usize,
}

impl<B: Backend> GrConvNet<B> {
    /// Loads the official keys (`conv1..6`, `bn1..5`, `res1..5.*`, `*_output`).
    pub fn load(b: &B, w: &Weights) -> Result<Self> {
        let c1 = w
            .shape_of("conv1.weight")
            .ok_or_else(|| Error::Weights(format!("{}: missing tensor conv1.weight", w.source())))?;
        if c1.len() != 4 || c1[1] != 4 || c1[2] != 9 {
            return Err(Error::Weights(format!(
                "{}: conv1.weight has shape {c1:?}, expected [C, 4, 9, 9]",
                w.source()
            )));
        }
        let c = c1[0];
        for (name, shape) in [
            ("conv2.weight", [2 * c, c, 4, 4]),
            ("conv3.weight", [4 * c, 2 * c, 4, 4]),
            ("conv4.weight", [4 * c, 2 * c, 4, 4]),
            ("conv5.weight", [2 * c, c, 4, 4]),
            ("conv6.weight", [c, c, 9, 9]),
        ] {
            w.expect_shape(name, &shape)?;
        }
        for i in 1..=5 {
            w.expect_shape(&format!("res{i}.conv1.weight"), &[4 * c, 4 * c, 3, 3])?;
            w.expect_shape(&format!("res{i}.conv2.weight"), &[4 * c, 4 * c, 3, 3])?;
        }
        for head in ["pos_output", "cos_output", "sin_output", "width_output"] {
            w.expect_shape(&format!("{head}.weight"), &[1, c, 2, 2])?;
        }
        let relu = Activation::Relu;
        let stem = [
            Conv::load(b, w, "conv1", Some("bn1"), Conv2d::new(1, 4).with_activation(relu))?,
            Conv::load(b, w, "conv2", Some("bn2"), Conv2d::new(2, 1).with_activation(relu))?,
            Conv::load(b, w, "conv3", Some("bn3"), Conv2d::new(2, 1).with_activation(relu))?,
        ];
        let mut res = Vec::new();
        for i in 1..=5 {
            let p = format!("res{i}");
            res.push((
                Conv::load(
                    b,
                    w,
                    &format!("{p}.conv1"),
                    Some(&format!("{p}.bn1")),
                    Conv2d::new(1, 1).with_activation(relu),
                )?,
                Conv::load(b, w, &format!("{p}.conv2"), Some(&format!("{p}.bn2")), Conv2d::new(1, 1))?,
            ));
        }
        let up = [
            Deconv::load(b, w, "conv4", Some("bn4"), ConvTranspose2d::new(2, 1, 1).with_activation(relu))?,
            Deconv::load(b, w, "conv5", Some("bn5"), ConvTranspose2d::new(2, 2, 1).with_activation(relu))?,
            Deconv::load(b, w, "conv6", None, ConvTranspose2d::new(1, 4, 0))?,
        ];
        let (hw, hb) = stack_heads(w, &["pos_output", "cos_output", "sin_output", "width_output"])?;
        let heads = Conv::from_tensors(b, &hw, Some(&hb), Conv2d::new(1, 0))?;
        Ok(GrConvNet { stem, res, up, heads, channels: c })
    }

    /// The channel size (16 or 32 in the published models).
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// The four raw maps for a `[N, 4, H, W]` input (H, W multiples of 4).
    pub fn forward(&self, b: &B, x: &B::Tensor) -> Result<GraspMaps<B::Tensor>> {
        check_input(b.shape(x), 4, "GR-ConvNet")?;
        let mut h = x.clone();
        for conv in &self.stem {
            h = conv.forward(b, &h, None)?;
        }
        for (c1, c2) in &self.res {
            let t = c1.forward(b, &h, None)?;
            h = c2.forward(b, &t, Some(&h))?;
        }
        for d in &self.up {
            h = d.forward(b, &h)?;
        }
        split_heads(b, &self.heads.forward(b, &h, None)?)
    }
}
