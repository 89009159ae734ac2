//! Layer building blocks shared by the models: batch-norm folding and backend-resident conv,
//! transposed-conv and linear layers loaded by state_dict prefix.

use crate::backend::Backend;
use crate::core::error::{Error, Result};
use crate::core::shapes::{Activation, Conv2d, ConvTranspose2d};
use crate::core::tensor::Tensor;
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
        Ok(BatchNorm {
            weight: get("weight")?,
            bias: get("bias")?,
            mean: get("running_mean")?,
            var: get("running_var")?,
            eps: 1e-5,
        })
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
        return Err(Error::shape(
            "fold_batch_norm",
            format!("batch norm over {} channels after a conv with {cout}", bn.weight.len()),
        ));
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
        return Err(Error::shape(
            "fold_batch_norm",
            format!("batch norm over {} channels after a transposed conv with {cout}", bn.weight.len()),
        ));
    }
    let (scale, shift) = bn.scale_shift();
    let khw = s[2] * s[3];
    let w = Tensor::from_fn(s, |i| weight.data()[i] * scale.data()[(i / khw) % cout]);
    let b = Tensor::from_fn(&[cout], |c| bias.map_or(0.0, |b| b.data()[c]) * scale.data()[c] + shift.data()[c]);
    Ok((w, b))
}

/// A convolution (batch norm folded in, when it had one) with its fused activation, resident on
/// a backend.
pub struct Conv<B: Backend> {
    weight: B::Tensor,
    bias: Option<B::Tensor>,
    params: Conv2d,
}

impl<B: Backend> Conv<B> {
    /// Loads `{prefix}.weight` (and `{prefix}.bias` when present), folding the batch norm at
    /// `bn` (a state_dict prefix) when given; the kernel size is read from the weight.
    pub fn load(b: &B, w: &Weights, prefix: &str, bn: Option<&str>, params: Conv2d) -> Result<Self> {
        let weight = w.get(&format!("{prefix}.weight"))?;
        if weight.rank() != 4 {
            return Err(Error::Weights(format!(
                "{prefix}.weight has shape {:?}, expected a 4-D conv weight",
                weight.shape()
            )));
        }
        let bias_name = format!("{prefix}.bias");
        let bias = if w.contains(&bias_name) { Some(w.get_shaped(&bias_name, &[weight.shape()[0]])?) } else { None };
        let (weight, bias) = match bn {
            Some(bn) => {
                let (fw, fb) = fold_batch_norm(&weight, bias.as_ref(), &BatchNorm::load(w, bn, weight.shape()[0])?)?;
                (fw, Some(fb))
            }
            None => (weight, bias),
        };
        Self::from_tensors(b, &weight, bias.as_ref(), params)
    }

    /// A convolution from host tensors.
    pub fn from_tensors(b: &B, weight: &Tensor, bias: Option<&Tensor>, params: Conv2d) -> Result<Self> {
        Ok(Conv { weight: b.upload(weight)?, bias: bias.map(|t| b.upload(t)).transpose()?, params })
    }

    /// `act(conv(x) + bias [+ residual])`.
    pub fn forward(&self, b: &B, x: &B::Tensor, residual: Option<&B::Tensor>) -> Result<B::Tensor> {
        b.conv2d(x, &self.weight, self.bias.as_ref(), residual, &self.params)
    }
}

/// A transposed convolution (batch norm folded in, when it had one) with its fused activation.
pub struct Deconv<B: Backend> {
    weight: B::Tensor,
    bias: Option<B::Tensor>,
    params: ConvTranspose2d,
}

impl<B: Backend> Deconv<B> {
    /// Loads `{prefix}.weight` `[Cin, Cout, kh, kw]` (and bias), folding the batch norm at `bn`.
    pub fn load(b: &B, w: &Weights, prefix: &str, bn: Option<&str>, params: ConvTranspose2d) -> Result<Self> {
        let weight = w.get(&format!("{prefix}.weight"))?;
        if weight.rank() != 4 {
            return Err(Error::Weights(format!(
                "{prefix}.weight has shape {:?}, expected a 4-D transposed conv weight",
                weight.shape()
            )));
        }
        let cout = weight.shape()[1] * params.groups;
        let bias_name = format!("{prefix}.bias");
        let bias = if w.contains(&bias_name) { Some(w.get_shaped(&bias_name, &[cout])?) } else { None };
        let (weight, bias) = match bn {
            Some(bn) => {
                let (fw, fb) = fold_batch_norm_transposed(&weight, bias.as_ref(), &BatchNorm::load(w, bn, cout)?)?;
                (fw, Some(fb))
            }
            None => (weight, bias),
        };
        Ok(Deconv { weight: b.upload(&weight)?, bias: bias.map(|t| b.upload(&t)).transpose()?, params })
    }

    /// `act(conv_transpose(x) + bias)`.
    pub fn forward(&self, b: &B, x: &B::Tensor) -> Result<B::Tensor> {
        b.conv_transpose2d(x, &self.weight, self.bias.as_ref(), &self.params)
    }
}

/// A fully connected layer (`nn.Linear`) with a fused activation.
pub struct Linear<B: Backend> {
    weight: B::Tensor,
    bias: Option<B::Tensor>,
    act: Activation,
}

impl<B: Backend> Linear<B> {
    /// Loads `{prefix}.weight` `[out, in]` and `{prefix}.bias` when present.
    pub fn load(b: &B, w: &Weights, prefix: &str, act: Activation) -> Result<Self> {
        let weight = w.get(&format!("{prefix}.weight"))?;
        if weight.rank() != 2 {
            return Err(Error::Weights(format!("{prefix}.weight has shape {:?}, expected [out, in]", weight.shape())));
        }
        let bias_name = format!("{prefix}.bias");
        let bias = if w.contains(&bias_name) {
            Some(b.upload(&w.get_shaped(&bias_name, &[weight.shape()[0]])?)?)
        } else {
            None
        };
        Ok(Linear { weight: b.upload_linear_weight(&weight)?, bias, act })
    }

    /// A linear layer from host tensors.
    pub fn from_tensors(b: &B, weight: &Tensor, bias: Option<&Tensor>, act: Activation) -> Result<Self> {
        Ok(Linear { weight: b.upload_linear_weight(weight)?, bias: bias.map(|t| b.upload(t)).transpose()?, act })
    }

    /// `act(x @ weightᵀ + bias)` over the last axis.
    pub fn forward(&self, b: &B, x: &B::Tensor) -> Result<B::Tensor> {
        b.linear(x, &self.weight, self.bias.as_ref(), self.act)
    }
}
