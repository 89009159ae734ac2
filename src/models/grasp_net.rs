//! The SS-GD grasp network (reference module `SSGDGraspNet` in `tools/ref/grasp_models.py`):
//! encoder, SE-Bottleneck blocks, decoder, quality/angle/width heads. Channels, block count and
//! whether the blocks have SE are read from the weights.

use super::{check_input, split_heads, GraspMaps};
use crate::backend::Backend;
use crate::core::error::{Error, Result};
use crate::core::shapes::{Activation, Conv2d, ConvTranspose2d};
use crate::nn::{Conv, Deconv, Linear};
use crate::weights::Weights;
use crate::Tensor;

/// Squeeze-and-excitation: global average pool, fc + ReLU, fc + sigmoid, channel rescale.
struct SqueezeExcitation<B: Backend> {
    fc1: Linear<B>,
    fc2: Linear<B>,
}

/// 1x1 reduce, 3x3, 1x1 restore, optional SE, identity add, ReLU.
struct SeBottleneck<B: Backend> {
    reduce: Conv<B>,
    spatial: Conv<B>,
    restore: Conv<B>,
    se: Option<SqueezeExcitation<B>>,
}

impl<B: Backend> SeBottleneck<B> {
    fn load(b: &B, w: &Weights, p: &str) -> Result<Self> {
        let relu = Activation::Relu;
        let se_name = format!("{p}.se.fc1.weight");
        let se = if w.contains(&se_name) {
            Some(SqueezeExcitation {
                fc1: Linear::load(b, w, &format!("{p}.se.fc1"), Activation::Relu)?,
                fc2: Linear::load(b, w, &format!("{p}.se.fc2"), Activation::Sigmoid)?,
            })
        } else {
            None
        };
        // Without SE the add and ReLU fuse into the restoring conv's epilogue.
        let restore_act = if se.is_some() { Activation::None } else { relu };
        Ok(SeBottleneck {
            reduce: Conv::load(
                b,
                w,
                &format!("{p}.conv1"),
                Some(&format!("{p}.bn1")),
                Conv2d::new(1, 0).with_activation(relu),
            )?,
            spatial: Conv::load(
                b,
                w,
                &format!("{p}.conv2"),
                Some(&format!("{p}.bn2")),
                Conv2d::new(1, 1).with_activation(relu),
            )?,
            restore: Conv::load(
                b,
                w,
                &format!("{p}.conv3"),
                Some(&format!("{p}.bn3")),
                Conv2d::new(1, 0).with_activation(restore_act),
            )?,
            se,
        })
    }

    fn forward(&self, b: &B, x: &B::Tensor) -> Result<B::Tensor> {
        let y = self.spatial.forward(b, &self.reduce.forward(b, x, None)?, None)?;
        let Some(se) = &self.se else {
            return self.restore.forward(b, &y, Some(x));
        };
        let y = self.restore.forward(b, &y, None)?;
        let s = b.shape(&y).to_vec();
        let squeezed = b.reshape(&b.global_avg_pool(&y)?, &[s[0], s[1]])?;
        let scale = se.fc2.forward(b, &se.fc1.forward(b, &squeezed)?)?;
        let rescaled = b.mul(&y, &b.reshape(&scale, &[s[0], s[1], 1, 1])?)?;
        b.activation(&b.add(&rescaled, x)?, Activation::Relu)
    }
}

/// The SS-GD grasp network on backend `B`.
pub struct SsgdGraspNet<B: Backend> {
    encoder: Vec<Conv<B>>,
    blocks: Vec<SeBottleneck<B>>,
    decoder: Vec<Deconv<B>>,
    heads: Conv<B>,
    channels: usize,
    rgbd_input: bool,
}

impl<B: Backend> SsgdGraspNet<B> {
    /// Loads the reference module's keys (`encoder.*`, `bottleneck.*`, `decoder.*`, `*_head`).
    pub fn load(b: &B, w: &Weights) -> Result<Self> {
        let s = w
            .shape_of("encoder.0.0.weight")
            .ok_or_else(|| Error::Weights(format!("{}: missing tensor encoder.0.0.weight", w.source())))?;
        if s.len() != 4 || s[1] != 4 || s[2] != 9 {
            return Err(Error::Weights(format!(
                "{}: encoder.0.0.weight has shape {s:?}, expected [C, 4, 9, 9]",
                w.source()
            )));
        }
        let c = s[0];
        Self::check_shapes(w, c)?;
        let relu = Activation::Relu;
        let encoder = vec![
            Conv::load(b, w, "encoder.0.0", Some("encoder.0.1"), Conv2d::new(1, 4).with_activation(relu))?,
            Conv::load(b, w, "encoder.1.0", Some("encoder.1.1"), Conv2d::new(2, 1).with_activation(relu))?,
            Conv::load(b, w, "encoder.2.0", Some("encoder.2.1"), Conv2d::new(2, 1).with_activation(relu))?,
            Conv::load(b, w, "encoder.3.0", Some("encoder.3.1"), Conv2d::new(2, 1).with_activation(relu))?,
        ];
        let mut blocks = Vec::new();
        while w.contains(&format!("bottleneck.{}.conv1.weight", blocks.len())) {
            blocks.push(SeBottleneck::load(b, w, &format!("bottleneck.{}", blocks.len()))?);
        }
        if blocks.is_empty() {
            return Err(Error::Weights(format!("{}: missing tensor bottleneck.0.conv1.weight", w.source())));
        }
        let decoder = vec![
            Deconv::load(
                b,
                w,
                "decoder.0.0",
                Some("decoder.0.1"),
                ConvTranspose2d::new(2, 1, 0).with_activation(relu),
            )?,
            Deconv::load(
                b,
                w,
                "decoder.1.0",
                Some("decoder.1.1"),
                ConvTranspose2d::new(2, 1, 0).with_activation(relu),
            )?,
            Deconv::load(
                b,
                w,
                "decoder.2.0",
                Some("decoder.2.1"),
                ConvTranspose2d::new(2, 1, 0).with_activation(relu),
            )?,
            Deconv::load(b, w, "decoder.3", None, ConvTranspose2d::new(1, 4, 0))?,
        ];
        // Heads: quality (1), angle (cos, sin), width (1) stacked into one 1x1 conv of 4 outputs.
        let q = (w.get_shaped("quality_head.weight", &[1, c, 1, 1])?, w.get_shaped("quality_head.bias", &[1])?);
        let a = (w.get_shaped("angle_head.weight", &[2, c, 1, 1])?, w.get_shaped("angle_head.bias", &[2])?);
        let wd = (w.get_shaped("width_head.weight", &[1, c, 1, 1])?, w.get_shaped("width_head.bias", &[1])?);
        let hw: Vec<f32> = [q.0.data(), a.0.data(), wd.0.data()].concat();
        let hb: Vec<f32> = [q.1.data(), a.1.data(), wd.1.data()].concat();
        let heads =
            Conv::from_tensors(b, &Tensor::new(&[4, c, 1, 1], hw)?, Some(&Tensor::new(&[4], hb)?), Conv2d::new(1, 0))?;
        // The RGB-D ablation's weights say so in their training config.
        let rgbd_input = w.config().is_some_and(|c| c["input"].as_str() == Some("rgbd"));
        Ok(SsgdGraspNet { encoder, blocks, decoder, heads, channels: c, rgbd_input })
    }

    /// Checks that the encoder, blocks and decoder chain for base width `c`.
    fn check_shapes(w: &Weights, c: usize) -> Result<()> {
        for (i, (co, ci, k)) in [(2 * c, c, 4), (4 * c, 2 * c, 4), (8 * c, 4 * c, 4)].iter().enumerate() {
            w.expect_shape(&format!("encoder.{}.0.weight", i + 1), &[*co, *ci, *k, *k])?;
        }
        let mut i = 0;
        while let Some(s) = w.shape_of(&format!("bottleneck.{i}.conv1.weight")) {
            let p = format!("bottleneck.{i}");
            let mid = s[0];
            w.expect_shape(&format!("{p}.conv1.weight"), &[mid, 8 * c, 1, 1])?;
            w.expect_shape(&format!("{p}.conv2.weight"), &[mid, mid, 3, 3])?;
            w.expect_shape(&format!("{p}.conv3.weight"), &[8 * c, mid, 1, 1])?;
            if let Some(h) = w.shape_of(&format!("{p}.se.fc1.weight")) {
                w.expect_shape(&format!("{p}.se.fc1.weight"), &[h[0], 8 * c])?;
                w.expect_shape(&format!("{p}.se.fc2.weight"), &[8 * c, h[0]])?;
            }
            i += 1;
        }
        for (i, (ci, co)) in [(8 * c, 4 * c), (4 * c, 2 * c), (2 * c, c)].iter().enumerate() {
            w.expect_shape(&format!("decoder.{i}.0.weight"), &[*ci, *co, 4, 4])?;
        }
        w.expect_shape("decoder.3.weight", &[c, c, 9, 9])
    }

    /// The base channel count C.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Number of SE-Bottleneck blocks.
    pub fn blocks(&self) -> usize {
        self.blocks.len()
    }

    /// Whether the weights were trained on plain RGB-D rather than Mask-D (the ablation).
    pub fn rgbd_input(&self) -> bool {
        self.rgbd_input
    }

    /// Whether the blocks have squeeze-and-excitation (false for the ablation without SE).
    pub fn has_se(&self) -> bool {
        self.blocks.iter().all(|b| b.se.is_some())
    }

    /// The four raw maps for a `[N, 4, H, W]` Mask-D batch (H, W multiples of 8).
    pub fn forward(&self, b: &B, x: &B::Tensor) -> Result<GraspMaps<B::Tensor>> {
        check_input(b.shape(x), 8, "the SS-GD grasp net")?;
        let mut h = x.clone();
        for conv in &self.encoder {
            h = conv.forward(b, &h, None)?;
        }
        for block in &self.blocks {
            h = block.forward(b, &h)?;
        }
        for d in &self.decoder {
            h = d.forward(b, &h)?;
        }
        split_heads(b, &self.heads.forward(b, &h, None)?)
    }
}

/// Adds one named tensor to a weight list.
type Push<'a> = dyn FnMut(String, &[usize], Vec<f32>) + 'a;

/// Seeded random weights of an SS-GD grasp net with `channels` base channels and `blocks`
/// SE-Bottleneck blocks, under the reference module's keys (for benchmarks without a trained
/// file; batch norms get non-trivial statistics).
pub fn random_weights(channels: usize, blocks: usize, seed: u64) -> Vec<(String, Tensor)> {
    let mut generator = crate::core::seeded::Uniform::new(seed);
    let mut uniform = move |n: usize, scale: f32| -> Vec<f32> { generator.values(n, scale) };
    let mut out: Vec<(String, Tensor)> = Vec::new();
    let mut push =
        |name: String, shape: &[usize], data: Vec<f32>| out.push((name, Tensor::new(shape, data).expect("sized")));
    let c = channels;
    let mut conv = |push: &mut Push, name: &str, shape: [usize; 4], fan_in: usize| {
        let n = shape.iter().product();
        push(format!("{name}.weight"), &shape, uniform(n, (1.0 / fan_in as f32).sqrt()));
    };
    let bn = |push: &mut Push, name: &str, n: usize| {
        push(format!("{name}.weight"), &[n], vec![1.0; n]);
        push(format!("{name}.bias"), &[n], vec![0.01; n]);
        push(format!("{name}.running_mean"), &[n], vec![0.0; n]);
        push(format!("{name}.running_var"), &[n], vec![1.0; n]);
    };
    let enc = [(4, c, 9), (c, 2 * c, 4), (2 * c, 4 * c, 4), (4 * c, 8 * c, 4)];
    for (i, (ci, co, k)) in enc.iter().enumerate() {
        conv(&mut push, &format!("encoder.{i}.0"), [*co, *ci, *k, *k], ci * k * k);
        bn(&mut push, &format!("encoder.{i}.1"), *co);
    }
    let (wide, mid, hidden) = (8 * c, 2 * c, (8 * c / 16).max(1));
    for b in 0..blocks {
        let p = format!("bottleneck.{b}");
        conv(&mut push, &format!("{p}.conv1"), [mid, wide, 1, 1], wide);
        bn(&mut push, &format!("{p}.bn1"), mid);
        conv(&mut push, &format!("{p}.conv2"), [mid, mid, 3, 3], mid * 9);
        bn(&mut push, &format!("{p}.bn2"), mid);
        conv(&mut push, &format!("{p}.conv3"), [wide, mid, 1, 1], mid);
        bn(&mut push, &format!("{p}.bn3"), wide);
        push(format!("{p}.se.fc1.weight"), &[hidden, wide], vec![0.05; hidden * wide]);
        push(format!("{p}.se.fc1.bias"), &[hidden], vec![0.0; hidden]);
        push(format!("{p}.se.fc2.weight"), &[wide, hidden], vec![0.05; hidden * wide]);
        push(format!("{p}.se.fc2.bias"), &[wide], vec![0.0; wide]);
    }
    let dec = [(8 * c, 4 * c), (4 * c, 2 * c), (2 * c, c)];
    for (i, (ci, co)) in dec.iter().enumerate() {
        conv(&mut push, &format!("decoder.{i}.0"), [*ci, *co, 4, 4], ci * 16);
        bn(&mut push, &format!("decoder.{i}.1"), *co);
    }
    conv(&mut push, "decoder.3", [c, c, 9, 9], c * 81);
    push("decoder.3.bias".into(), &[c], vec![0.0; c]);
    for (name, k) in [("quality_head", 1), ("angle_head", 2), ("width_head", 1)] {
        conv(&mut push, name, [k, c, 1, 1], c);
        push(format!("{name}.bias"), &[k], vec![0.0; k]);
    }
    out
}
