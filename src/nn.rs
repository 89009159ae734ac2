//! Layer building blocks shared by the models: batch-norm folding.

use crate::error::{Error, Result};
use crate::tensor::Tensor;
use crate::weights::Weights;

/// An inference-mode batch norm's parameters (`weight`, `bias`, `running_mean`, `running_var`).
#[derive(Clone, Debug)]
pub struct BatchNorm {
    /// gamma.
    pub weight: Tensor,
    /// beta.
    pub bias: Tensor,
    /// Running mean.
    pub mean: Tensor,
    /// Running variance.
    pub var: Tensor,
    /// epsilon (PyTorch default 1e-5).
    pub eps: f32,
}

impl BatchNorm {
    /// Loads `{prefix}.weight/bias/running_mean/running_var`, each `[channels]`.
    pub fn load(w: &Weights, prefix: &str, channels: usize) -> Result<Self> {
        let get = |s: &str| w.get_shaped(&format!("{prefix}.{s}"), &[channels]);
        Ok(BatchNorm { weight: get("weight")?, bias: get("bias")?, mean: get("running_mean")?, var: get("running_var")?, eps: 1e-5 })
    }

    /// The per-channel `(scale, shift)` with `bn(x) = x * scale + shift`.
    pub fn scale_shift(&self) -> (Tensor, Tensor) {
        let c = self.weight.len();
        let scale: Vec<f32> = (0..c)
            .map(|i| (self.weight.data()[i] as f64 / (self.var.data()[i] as f64 + self.eps as f64).sqrt()) as f32)
            .collect();
        let shift: Vec<f32> = (0..c)
            .map(|i| (self.bias.data()[i] as f64 - self.mean.data()[i] as f64 * scale[i] as f64) as f32)
            .collect();
        (Tensor::new(&[c], scale).expect("c values"), Tensor::new(&[c], shift).expect("c values"))
    }
}

/// Folds `bn` into the preceding convolution: returns `(w', b')` with
/// `conv(x, w', b') = bn(conv(x, w, b))`. Works for conv weights `[Cout, ...]`.
pub fn fold_batch_norm(weight: &Tensor, bias: Option<&Tensor>, bn: &BatchNorm) -> Result<(Tensor, Tensor)> {
    let cout = weight.shape()[0];
    if bn.weight.len() != cout {
        return Err(Error::shape("fold_batch_norm", format!("batch norm over {} channels after a conv with {cout}", bn.weight.len())));
    }
    let (scale, shift) = bn.scale_shift();
    let per = weight.len() / cout.max(1);
    let w = Tensor::from_fn(weight.shape(), |i| weight.data()[i] * scale.data()[i / per]);
    let b = Tensor::from_fn(&[cout], |c| bias.map_or(0.0, |b| b.data()[c]) * scale.data()[c] + shift.data()[c]);
    Ok((w, b))
}

/// Folds `bn` into a preceding transposed convolution (weight `[Cin, Cout/g, kh, kw]`, one group).
pub fn fold_batch_norm_transposed(weight: &Tensor, bias: Option<&Tensor>, bn: &BatchNorm) -> Result<(Tensor, Tensor)> {
    let s = weight.shape();
    let cout = s[1];
    if bn.weight.len() != cout {
        return Err(Error::shape("fold_batch_norm", format!("batch norm over {} channels after a transposed conv with {cout}", bn.weight.len())));
    }
    let (scale, shift) = bn.scale_shift();
    let khw = s[2] * s[3];
    let w = Tensor::from_fn(s, |i| weight.data()[i] * scale.data()[(i / khw) % cout]);
    let b = Tensor::from_fn(&[cout], |c| bias.map_or(0.0, |b| b.data()[c]) * scale.data()[c] + shift.data()[c]);
    Ok((w, b))
}
