//! The Swin Transformer backbone (torchvision `swin_t/s/b().features` keys, any embed dim,
//! depths, heads and window inferred from the weights), with the per-output layer norms of the
//! reference segmentation model. Tokens are NHWC between layers; the four stage outputs are
//! returned NCHW for the feature pyramid.

use crate::backend::Backend;
use crate::core::error::{Error, Result};
use crate::core::shapes::{Activation, Conv2d, SliceAxis, WindowAttention};
use crate::nn::{Conv, Linear};
use crate::weights::Weights;
use crate::Tensor;

/// A layer norm's affine parameters on a backend.
struct LayerNorm<B: Backend> {
    gamma: B::Tensor,
    beta: B::Tensor,
}

impl<B: Backend> LayerNorm<B> {
    fn load(b: &B, w: &Weights, prefix: &str, dim: usize) -> Result<Self> {
        Ok(LayerNorm {
            gamma: b.upload(&w.get_shaped(&format!("{prefix}.weight"), &[dim])?)?,
            beta: b.upload(&w.get_shaped(&format!("{prefix}.bias"), &[dim])?)?,
        })
    }

    fn forward(&self, b: &B, x: &B::Tensor) -> Result<B::Tensor> {
        b.layer_norm(x, &self.gamma, &self.beta, 1e-5)
    }
}

/// One Swin block: LN, (shifted) window attention, projection, residual; LN, MLP, residual.
struct SwinBlock<B: Backend> {
    norm1: LayerNorm<B>,
    qkv: Linear<B>,
    qkv_bias: B::Tensor,
    rel_bias: B::Tensor,
    proj: Linear<B>,
    norm2: LayerNorm<B>,
    fc1: Linear<B>,
    fc2: Linear<B>,
    attn: WindowAttention,
}

/// The dense relative position bias `[heads, N, N]` of a `table` `[(2wh-1)(2ww-1), heads]`,
/// indexed as torchvision's `relative_position_index`.
pub fn dense_relative_bias(table: &Tensor, window: (usize, usize)) -> Result<Tensor> {
    let (wh, ww) = window;
    let rows = (2 * wh - 1) * (2 * ww - 1);
    if table.rank() != 2 || table.shape()[0] != rows {
        return Err(Error::Weights(format!(
            "relative_position_bias_table has shape {:?}, expected [{rows}, heads]",
            table.shape()
        )));
    }
    let heads = table.shape()[1];
    let n = wh * ww;
    Ok(Tensor::from_fn(&[heads, n, n], |idx| {
        let (h, i, j) = (idx / (n * n), (idx / n) % n, idx % n);
        let dy = i / ww + wh - 1 - j / ww;
        let dx = i % ww + ww - 1 - j % ww;
        table.data()[(dy * (2 * ww - 1) + dx) * heads + h]
    }))
}

impl<B: Backend> SwinBlock<B> {
    fn load(b: &B, w: &Weights, p: &str, dim: usize, shifted: bool) -> Result<Self> {
        let table_name = format!("{p}.attn.relative_position_bias_table");
        let table = w.get(&table_name)?;
        let side = ((table.shape()[0] as f64).sqrt().round() as usize).div_ceil(2);
        if table.rank() != 2 || (2 * side - 1) * (2 * side - 1) != table.shape()[0] {
            return Err(Error::Weights(format!(
                "{table_name} has shape {:?}, expected [(2w-1)^2, heads]",
                table.shape()
            )));
        }
        let heads = table.shape()[1];
        if heads == 0 || !dim.is_multiple_of(heads) {
            return Err(Error::Weights(format!("{table_name}: {heads} heads do not divide {dim} channels")));
        }
        let window = (side, side);
        let shift = if shifted { (side / 2, side / 2) } else { (0, 0) };
        let qkv_bias = w.get_shaped(&format!("{p}.attn.qkv.bias"), &[3 * dim])?;
        w.expect_shape(&format!("{p}.attn.qkv.weight"), &[3 * dim, dim])?;
        w.expect_shape(&format!("{p}.attn.proj.weight"), &[dim, dim])?;
        let hidden = w.shape_of(&format!("{p}.mlp.0.weight")).map_or(4 * dim, |s| s[0]);
        w.expect_shape(&format!("{p}.mlp.0.weight"), &[hidden, dim])?;
        w.expect_shape(&format!("{p}.mlp.3.weight"), &[dim, hidden])?;
        Ok(SwinBlock {
            norm1: LayerNorm::load(b, w, &format!("{p}.norm1"), dim)?,
            qkv: Linear::load(b, w, &format!("{p}.attn.qkv"), Activation::None)?,
            qkv_bias: b.upload(&qkv_bias)?,
            rel_bias: b.upload(&dense_relative_bias(&table, window)?)?,
            proj: Linear::load(b, w, &format!("{p}.attn.proj"), Activation::None)?,
            norm2: LayerNorm::load(b, w, &format!("{p}.norm2"), dim)?,
            fc1: Linear::load(b, w, &format!("{p}.mlp.0"), Activation::Gelu)?,
            fc2: Linear::load(b, w, &format!("{p}.mlp.3"), Activation::None)?,
            attn: WindowAttention { heads, window, shift },
        })
    }

    fn forward(&self, b: &B, x: &B::Tensor) -> Result<B::Tensor> {
        let qkv = self.qkv.forward(b, &self.norm1.forward(b, x)?)?;
        let a = b.window_attention(&qkv, &self.qkv_bias, &self.rel_bias, &self.attn)?;
        let x = b.add(x, &self.proj.forward(b, &a)?)?;
        let m = self.fc2.forward(b, &self.fc1.forward(b, &self.norm2.forward(b, &x)?)?)?;
        b.add(&x, &m)
    }
}

/// Patch merging: 2x2 neighbourhoods concatenated in torchvision's order (x0 = even rows and
/// cols, x1 = odd rows, x2 = odd cols, x3 = both), layer norm, linear 4C to 2C.
struct PatchMerging<B: Backend> {
    norm: LayerNorm<B>,
    reduction: Linear<B>,
}

impl<B: Backend> PatchMerging<B> {
    fn forward(&self, b: &B, x: &B::Tensor) -> Result<B::Tensor> {
        let s = b.shape(x).to_vec();
        let x = b.pad(x, &[(0, 0), (0, s[1] % 2), (0, s[2] % 2), (0, 0)], 0.0)?;
        let pick = |dy: usize, dx: usize| -> Result<B::Tensor> {
            let r = b.slice(&x, SliceAxis { dim: 1, start: dy, end: usize::MAX, step: 2 })?;
            b.slice(&r, SliceAxis { dim: 2, start: dx, end: usize::MAX, step: 2 })
        };
        let parts = [pick(0, 0)?, pick(1, 0)?, pick(0, 1)?, pick(1, 1)?];
        let cat = b.concat(&[&parts[0], &parts[1], &parts[2], &parts[3]], 3)?;
        self.reduction.forward(b, &self.norm.forward(b, &cat)?)
    }
}

/// Hyper-parameters read from the weights.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct SwinConfig {
    /// Channels after the patch embedding.
    pub embed_dim: usize,
    /// Blocks per stage.
    pub depths: Vec<usize>,
    /// Heads per stage.
    pub heads: Vec<usize>,
    /// Window side.
    pub window: usize,
    /// Patch side.
    pub patch: usize,
    /// Input channels: 3 (RGB), or 4 for a backbone that also reads depth.
    pub in_channels: usize,
}

/// The Swin backbone on backend `B`.
pub struct SwinBackbone<B: Backend> {
    patch_embed: Conv<B>,
    patch_norm: LayerNorm<B>,
    stages: Vec<Vec<SwinBlock<B>>>,
    merges: Vec<PatchMerging<B>>,
    out_norms: Option<Vec<LayerNorm<B>>>,
    config: SwinConfig,
}

/// What one forward pass produced: the output of every `features.i` module (NHWC) and the four
/// normed stage outputs (NCHW).
pub struct SwinOutputs<T> {
    /// `features.0` .. `features.7`, each `[B, H, W, C]`.
    pub features: Vec<T>,
    /// The outputs of features 1, 3, 5, 7 after `norms.i` (when the weights have them), `[B, C, H, W]`.
    pub stages: Vec<T>,
}

impl<B: Backend> SwinBackbone<B> {
    /// Loads `{prefix}features.*` (and `{prefix}norms.{0..3}` when present), e.g. with prefix
    /// `backbone.body.` for the segmentation model or `` for a torchvision state_dict.
    pub fn load(b: &B, w: &Weights, prefix: &str) -> Result<Self> {
        let f = |s: &str| format!("{prefix}features.{s}");
        let pe = w
            .shape_of(&f("0.0.weight"))
            .ok_or_else(|| Error::Weights(format!("{}: missing tensor {}", w.source(), f("0.0.weight"))))?;
        if pe.len() != 4 || !(3..=4).contains(&pe[1]) || pe[2] != pe[3] {
            return Err(Error::Weights(format!(
                "{}: {} has shape {pe:?}, expected [C, 3, p, p] (RGB) or [C, 4, p, p] (RGB-D)",
                w.source(),
                f("0.0.weight")
            )));
        }
        let (mut dim, patch, in_channels) = (pe[0], pe[2], pe[1]);
        let patch_embed = Conv::load(b, w, &f("0.0"), None, Conv2d::new(patch, 0))?;
        let patch_norm = LayerNorm::load(b, w, &f("0.2"), dim)?;
        let mut config = SwinConfig { embed_dim: dim, depths: vec![], heads: vec![], window: 0, patch, in_channels };
        let mut stages = Vec::new();
        let mut merges = Vec::new();
        for s in 0..4 {
            let idx = 2 * s + 1;
            let mut blocks = Vec::new();
            while w.contains(&f(&format!("{idx}.{}.norm1.weight", blocks.len()))) {
                let i = blocks.len();
                blocks.push(SwinBlock::load(b, w, &f(&format!("{idx}.{i}")), dim, i % 2 == 1)?);
            }
            if blocks.is_empty() {
                return Err(Error::Weights(format!(
                    "{}: missing tensor {}",
                    w.source(),
                    f(&format!("{idx}.0.norm1.weight"))
                )));
            }
            config.depths.push(blocks.len());
            config.heads.push(blocks[0].attn.heads);
            config.window = blocks[0].attn.window.0;
            stages.push(blocks);
            if s < 3 {
                let m = 2 * s + 2;
                w.expect_shape(&f(&format!("{m}.reduction.weight")), &[2 * dim, 4 * dim])?;
                merges.push(PatchMerging {
                    norm: LayerNorm::load(b, w, &f(&format!("{m}.norm")), 4 * dim)?,
                    reduction: Linear::load(b, w, &f(&format!("{m}.reduction")), Activation::None)?,
                });
                dim *= 2;
            }
        }
        let out_norms = if w.contains(&format!("{prefix}norms.0.weight")) {
            Some(
                (0..4)
                    .map(|i| LayerNorm::load(b, w, &format!("{prefix}norms.{i}"), config.embed_dim << i))
                    .collect::<Result<Vec<_>>>()?,
            )
        } else {
            None
        };
        Ok(SwinBackbone { patch_embed, patch_norm, stages, merges, out_norms, config })
    }

    /// The hyper-parameters found in the weights.
    pub fn config(&self) -> &SwinConfig {
        &self.config
    }

    /// Channels of the four stage outputs.
    pub fn out_channels(&self) -> [usize; 4] {
        let c = self.config.embed_dim;
        [c, 2 * c, 4 * c, 8 * c]
    }

    /// Runs the backbone on `[B, C, H, W]` (normalised) images, C its input channels.
    pub fn forward(&self, b: &B, x: &B::Tensor) -> Result<SwinOutputs<B::Tensor>> {
        let s = b.shape(x);
        let (c, p) = (self.config.in_channels, self.config.patch);
        if s.len() != 4 || s[1] != c || s[2] < p || s[3] < p {
            return Err(Error::shape("swin", format!("input must be [B, {c}, H, W] with H, W >= {p}, got {s:?}")));
        }
        let e = self.patch_embed.forward(b, x, None)?;
        let mut h = self.patch_norm.forward(b, &b.permute(&e, &[0, 2, 3, 1])?)?;
        let mut features = vec![h.clone()];
        let mut stages = Vec::new();
        for (si, blocks) in self.stages.iter().enumerate() {
            for blk in blocks {
                h = blk.forward(b, &h)?;
            }
            features.push(h.clone());
            let out = match &self.out_norms {
                Some(n) => n[si].forward(b, &h)?,
                None => h.clone(),
            };
            stages.push(b.permute(&out, &[0, 3, 1, 2])?);
            if let Some(m) = self.merges.get(si) {
                h = m.forward(b, &h)?;
                features.push(h.clone());
            }
        }
        Ok(SwinOutputs { features, stages })
    }
}

/// Seeded random weights of a Swin body under `{prefix}features.*` and `{prefix}norms.*` (for
/// benchmarks without a trained file), e.g. `swin_t`: embed 96, depths [2, 2, 6, 2], heads
/// [3, 6, 12, 24], window 7.
pub fn random_weights(
    prefix: &str,
    embed_dim: usize,
    depths: &[usize],
    heads: &[usize],
    window: usize,
    seed: u64,
) -> Vec<(String, Tensor)> {
    let mut uniform = crate::core::seeded::Uniform::new(seed);
    let mut rnd = move |shape: &[usize], scale: f32| -> Tensor { Tensor::from_fn(shape, |_| uniform.next(scale)) };
    let mut out = Vec::new();
    let f = |s: String| format!("{prefix}features.{s}");
    let ln = |out: &mut Vec<(String, Tensor)>, name: String, d: usize| {
        out.push((format!("{name}.weight"), Tensor::full(&[d], 1.0)));
        out.push((format!("{name}.bias"), Tensor::zeros(&[d])));
    };
    out.push((f("0.0.weight".into()), rnd(&[embed_dim, 3, 4, 4], 0.15)));
    out.push((f("0.0.bias".into()), Tensor::zeros(&[embed_dim])));
    ln(&mut out, f("0.2".into()), embed_dim);
    let mut d = embed_dim;
    for (s, (&depth, &h)) in depths.iter().zip(heads).enumerate() {
        for i in 0..depth {
            let p = f(format!("{}.{i}", 2 * s + 1));
            ln(&mut out, format!("{p}.norm1"), d);
            out.push((format!("{p}.attn.qkv.weight"), rnd(&[3 * d, d], (1.0 / d as f32).sqrt())));
            out.push((format!("{p}.attn.qkv.bias"), rnd(&[3 * d], 0.02)));
            out.push((format!("{p}.attn.proj.weight"), rnd(&[d, d], (1.0 / d as f32).sqrt())));
            out.push((format!("{p}.attn.proj.bias"), Tensor::zeros(&[d])));
            out.push((
                format!("{p}.attn.relative_position_bias_table"),
                rnd(&[(2 * window - 1) * (2 * window - 1), h], 0.02),
            ));
            ln(&mut out, format!("{p}.norm2"), d);
            out.push((format!("{p}.mlp.0.weight"), rnd(&[4 * d, d], (1.0 / d as f32).sqrt())));
            out.push((format!("{p}.mlp.0.bias"), Tensor::zeros(&[4 * d])));
            out.push((format!("{p}.mlp.3.weight"), rnd(&[d, 4 * d], (0.25 / d as f32).sqrt())));
            out.push((format!("{p}.mlp.3.bias"), Tensor::zeros(&[d])));
        }
        out.push((format!("{prefix}norms.{s}.weight"), Tensor::full(&[d], 1.0)));
        out.push((format!("{prefix}norms.{s}.bias"), Tensor::zeros(&[d])));
        if s < 3 {
            let p = f(format!("{}", 2 * s + 2));
            ln(&mut out, format!("{p}.norm"), 4 * d);
            out.push((format!("{p}.reduction.weight"), rnd(&[2 * d, 4 * d], (0.25 / d as f32).sqrt())));
            d *= 2;
        }
    }
    out
}
