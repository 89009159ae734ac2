//! A backend wrapper that counts the floating-point operations of the GEMM-class ops
//! (convolutions, transposed convolutions, matmul, window attention) while delegating every op:
//! one forward through it gives a stage's FLOPs for `ssgd bench`'s GFLOP/s. A multiply-add is two
//! FLOPs; element-wise ops, norms, pooling and resampling are not counted (they are a small
//! fraction of these models' work and are memory-bound).

use super::Backend;
use crate::core::error::Result;
use crate::core::shapes::{
    self, Activation, BinaryOp, Conv2d, ConvTranspose2d, MaskD, MaxPool2d, ResizeMode, RoiAlign, SliceAxis,
    WindowAttention,
};
use crate::core::tensor::Tensor;
use std::sync::atomic::{AtomicU64, Ordering};

/// Counts the FLOPs of the ops run through it on `inner`.
pub struct FlopCounter<B: Backend> {
    inner: B,
    flops: AtomicU64,
}

impl<B: Backend> FlopCounter<B> {
    /// A counter at zero over `inner`.
    pub fn new(inner: B) -> Self {
        FlopCounter { inner, flops: AtomicU64::new(0) }
    }

    /// FLOPs counted so far.
    pub fn flops(&self) -> u64 {
        self.flops.load(Ordering::Relaxed)
    }

    fn count(&self, n: usize) {
        self.flops.fetch_add(n as u64, Ordering::Relaxed);
    }
}

impl<B: Backend> Backend for FlopCounter<B> {
    type Tensor = B::Tensor;

    fn name(&self) -> String {
        self.inner.name()
    }
    fn upload(&self, t: &Tensor) -> Result<Self::Tensor> {
        self.inner.upload(t)
    }
    fn download(&self, ts: &[&Self::Tensor]) -> Result<Vec<Tensor>> {
        self.inner.download(ts)
    }
    fn shape<'a>(&self, t: &'a Self::Tensor) -> &'a [usize] {
        self.inner.shape(t)
    }
    fn conv2d(
        &self,
        x: &Self::Tensor,
        w: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        residual: Option<&Self::Tensor>,
        p: &Conv2d,
    ) -> Result<Self::Tensor> {
        let y = self.inner.conv2d(x, w, bias, residual, p)?;
        let per_output: usize = self.inner.shape(w)[1..].iter().product();
        self.count(2 * self.inner.shape(&y).iter().product::<usize>() * per_output);
        Ok(y)
    }
    fn conv_transpose2d(
        &self,
        x: &Self::Tensor,
        w: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        p: &ConvTranspose2d,
    ) -> Result<Self::Tensor> {
        let y = self.inner.conv_transpose2d(x, w, bias, p)?;
        // Every input value meets (Cout / groups) * kh * kw weights.
        let per_input: usize = self.inner.shape(w)[1..].iter().product();
        self.count(2 * self.inner.shape(x).iter().product::<usize>() * per_input);
        Ok(y)
    }
    fn batch_norm(&self, x: &Self::Tensor, scale: &Self::Tensor, shift: &Self::Tensor) -> Result<Self::Tensor> {
        self.inner.batch_norm(x, scale, shift)
    }
    fn matmul(
        &self,
        a: &Self::Tensor,
        b: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        transpose_b: bool,
        act: Activation,
    ) -> Result<Self::Tensor> {
        let s = shapes::matmul_shape(
            self.inner.shape(a),
            self.inner.shape(b),
            transpose_b,
            bias.map(|t| self.inner.shape(t)),
        )?;
        self.count(2 * s.batch * s.m * s.k * s.n);
        self.inner.matmul(a, b, bias, transpose_b, act)
    }
    fn upload_linear_weight(&self, w: &Tensor) -> Result<Self::Tensor> {
        self.inner.upload_linear_weight(w)
    }
    fn linear(
        &self,
        x: &Self::Tensor,
        weight: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        act: Activation,
    ) -> Result<Self::Tensor> {
        // Whatever the backend's weight layout, it holds in * out values, and x's last axis is in.
        let y = self.inner.linear(x, weight, bias, act)?;
        let rows: usize = self.inner.shape(x).iter().rev().skip(1).product();
        self.count(2 * rows * self.inner.shape(weight).iter().product::<usize>());
        Ok(y)
    }
    fn layer_norm(
        &self,
        x: &Self::Tensor,
        gamma: &Self::Tensor,
        beta: &Self::Tensor,
        eps: f32,
    ) -> Result<Self::Tensor> {
        self.inner.layer_norm(x, gamma, beta, eps)
    }
    fn softmax(&self, x: &Self::Tensor) -> Result<Self::Tensor> {
        self.inner.softmax(x)
    }
    fn activation(&self, x: &Self::Tensor, act: Activation) -> Result<Self::Tensor> {
        self.inner.activation(x, act)
    }
    fn binary(&self, a: &Self::Tensor, b: &Self::Tensor, op: BinaryOp) -> Result<Self::Tensor> {
        self.inner.binary(a, b, op)
    }
    fn global_avg_pool(&self, x: &Self::Tensor) -> Result<Self::Tensor> {
        self.inner.global_avg_pool(x)
    }
    fn max_pool2d(&self, x: &Self::Tensor, p: &MaxPool2d) -> Result<Self::Tensor> {
        self.inner.max_pool2d(x, p)
    }
    fn resize(&self, x: &Self::Tensor, size: (usize, usize), mode: ResizeMode) -> Result<Self::Tensor> {
        self.inner.resize(x, size, mode)
    }
    fn concat(&self, xs: &[&Self::Tensor], dim: usize) -> Result<Self::Tensor> {
        self.inner.concat(xs, dim)
    }
    fn permute(&self, x: &Self::Tensor, dims: &[usize]) -> Result<Self::Tensor> {
        self.inner.permute(x, dims)
    }
    fn reshape(&self, x: &Self::Tensor, shape: &[usize]) -> Result<Self::Tensor> {
        self.inner.reshape(x, shape)
    }
    fn pad(&self, x: &Self::Tensor, pads: &[(usize, usize)], value: f32) -> Result<Self::Tensor> {
        self.inner.pad(x, pads, value)
    }
    fn slice(&self, x: &Self::Tensor, s: SliceAxis) -> Result<Self::Tensor> {
        self.inner.slice(x, s)
    }
    fn gather_rows(&self, x: &Self::Tensor, rows: &Self::Tensor) -> Result<Self::Tensor> {
        self.inner.gather_rows(x, rows)
    }
    fn window_attention(
        &self,
        qkv: &Self::Tensor,
        qkv_bias: &Self::Tensor,
        rel_bias: &Self::Tensor,
        p: &WindowAttention,
    ) -> Result<Self::Tensor> {
        let g = shapes::window_attention_shape(
            self.inner.shape(qkv),
            self.inner.shape(qkv_bias),
            self.inner.shape(rel_bias),
            p,
        )?;
        let n = p.window.0 * p.window.1;
        let windows = g.batch * (g.pad_h / p.window.0) * (g.pad_w / p.window.1);
        // q·kᵀ and p·v: 2 x (n x n x C) multiply-adds per window over all heads.
        self.count(2 * 2 * windows * n * n * g.channels);
        self.inner.window_attention(qkv, qkv_bias, rel_bias, p)
    }
    fn roi_align(&self, x: &Self::Tensor, rois: &Self::Tensor, p: &RoiAlign) -> Result<Self::Tensor> {
        self.inner.roi_align(x, rois, p)
    }
    fn mask_d(
        &self,
        frame: &Self::Tensor,
        masks: &Self::Tensor,
        boxes: &Self::Tensor,
        crops: &Self::Tensor,
        p: &MaskD,
    ) -> Result<Self::Tensor> {
        self.inner.mask_d(frame, masks, boxes, crops, p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::cpu::CpuBackend;

    #[test]
    fn counts_conv_deconv_and_matmul() {
        let b = FlopCounter::new(CpuBackend);
        let x = Tensor::zeros(&[2, 3, 8, 8]);
        let w = Tensor::zeros(&[4, 3, 3, 3]);
        b.conv2d(&x, &w, None, None, &Conv2d::new(1, 1)).unwrap();
        assert_eq!(b.flops(), 2 * (2 * 4 * 8 * 8) * (3 * 9) as u64);
        let wt = Tensor::zeros(&[3, 5, 4, 4]);
        b.conv_transpose2d(&x, &wt, None, &ConvTranspose2d::new(2, 1, 0)).unwrap();
        assert_eq!(b.flops(), 2 * (2 * 4 * 64 * 27) as u64 + 2 * (2 * 3 * 64 * 5 * 16) as u64);
        let before = b.flops();
        b.matmul(&Tensor::zeros(&[7, 5]), &Tensor::zeros(&[5, 9]), None, false, Activation::None).unwrap();
        assert_eq!(b.flops() - before, 2 * 7 * 5 * 9);
    }
}
