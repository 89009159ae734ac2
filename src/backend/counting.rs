//! A backend wrapper that counts the floating-point operations of the GEMM-class ops
//! (convolutions, transposed convolutions, matmul, window attention) while delegating every op:
//! one forward through it gives a stage's FLOPs for `ssgd bench`'s GFLOP/s. A multiply-add is two
//! FLOPs; element-wise ops, norms, pooling and resampling are not counted (they are a small
//! fraction of these models' work and are memory-bound).

use super::kernels::{DomainKernels, Kernels, MaskDDims};
use crate::core::error::Result;
use crate::core::shapes::{
    Activation, BinaryOp, Conv2d, ConvTranspose2d, MaskD, MatmulShape, MaxPool2d, ResizeMode, RoiAlign, SliceAxis,
    WindowAttention, WindowGeometry,
};
use crate::core::tensor::Tensor;
use std::sync::atomic::{AtomicU64, Ordering};

/// Counts the FLOPs of the ops run through it on `inner`.
pub struct FlopCounter<B: Kernels> {
    inner: B,
    flops: AtomicU64,
}

impl<B: Kernels> FlopCounter<B> {
    /// A counter at zero over `inner`.
    pub fn new(inner: B) -> Self {
        FlopCounter { inner, flops: AtomicU64::new(0) }
    }

    /// FLOPs counted so far.
    pub fn flops(&self) -> u64 {
        self.flops.load(Ordering::Relaxed)
    }

    /// Passes on the inner op's result, counting its `n` FLOPs only when it ran (an op that
    /// failed did no work).
    fn counted<T>(&self, n: usize, result: Result<T>) -> Result<T> {
        if result.is_ok() {
            self.flops.fetch_add(n as u64, Ordering::Relaxed);
        }
        result
    }
}

/// The inner backend's kernels, on the operands the front end checked for the counter.
impl<B: Kernels> Kernels for FlopCounter<B> {
    type Tensor = B::Tensor;
    const LINEAR_WEIGHT_IN_OUT: bool = B::LINEAR_WEIGHT_IN_OUT;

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
        out: [usize; 4],
    ) -> Result<Self::Tensor> {
        let per_output: usize = self.inner.shape(w)[1..].iter().product();
        let flops = 2 * out.iter().product::<usize>() * per_output;
        self.counted(flops, self.inner.conv2d(x, w, bias, residual, p, out))
    }
    fn conv_transpose2d(
        &self,
        x: &Self::Tensor,
        w: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        p: &ConvTranspose2d,
        out: [usize; 4],
    ) -> Result<Self::Tensor> {
        // Every input value meets (Cout / groups) * kh * kw weights.
        let per_input: usize = self.inner.shape(w)[1..].iter().product();
        let flops = 2 * self.inner.shape(x).iter().product::<usize>() * per_input;
        self.counted(flops, self.inner.conv_transpose2d(x, w, bias, p, out))
    }
    fn batch_norm(
        &self,
        x: &Self::Tensor,
        scale: &Self::Tensor,
        shift: &Self::Tensor,
        channels: usize,
    ) -> Result<Self::Tensor> {
        self.inner.batch_norm(x, scale, shift, channels)
    }
    fn matmul(
        &self,
        a: &Self::Tensor,
        b: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        transpose_b: bool,
        act: Activation,
        s: &MatmulShape,
    ) -> Result<Self::Tensor> {
        let flops = 2 * s.batch * s.m * s.k * s.n;
        self.counted(flops, self.inner.matmul(a, b, bias, transpose_b, act, s))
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
        s: &MatmulShape,
    ) -> Result<Self::Tensor> {
        // All rows of x make one product.
        let flops = 2 * s.batch * s.m * s.k * s.n;
        self.counted(flops, self.inner.linear(x, weight, bias, act, s))
    }
    fn layer_norm(
        &self,
        x: &Self::Tensor,
        gamma: &Self::Tensor,
        beta: &Self::Tensor,
        eps: f32,
        channels: usize,
    ) -> Result<Self::Tensor> {
        self.inner.layer_norm(x, gamma, beta, eps, channels)
    }
    fn softmax(&self, x: &Self::Tensor, cols: usize) -> Result<Self::Tensor> {
        self.inner.softmax(x, cols)
    }
    fn activation(&self, x: &Self::Tensor, act: Activation) -> Result<Self::Tensor> {
        self.inner.activation(x, act)
    }
    fn binary(&self, a: &Self::Tensor, b: &Self::Tensor, op: BinaryOp, out: &[usize]) -> Result<Self::Tensor> {
        self.inner.binary(a, b, op, out)
    }
    fn global_avg_pool(&self, x: &Self::Tensor) -> Result<Self::Tensor> {
        self.inner.global_avg_pool(x)
    }
    fn max_pool2d(&self, x: &Self::Tensor, p: &MaxPool2d, out: [usize; 4]) -> Result<Self::Tensor> {
        self.inner.max_pool2d(x, p, out)
    }
    fn resize(&self, x: &Self::Tensor, mode: ResizeMode, out: [usize; 4]) -> Result<Self::Tensor> {
        self.inner.resize(x, mode, out)
    }
    fn concat(&self, xs: &[&Self::Tensor], dim: usize, out: &[usize]) -> Result<Self::Tensor> {
        self.inner.concat(xs, dim, out)
    }
    fn permute(&self, x: &Self::Tensor, dims: &[usize], out: &[usize]) -> Result<Self::Tensor> {
        self.inner.permute(x, dims, out)
    }
    fn reshape(&self, x: &Self::Tensor, shape: &[usize]) -> Result<Self::Tensor> {
        self.inner.reshape(x, shape)
    }
    fn pad(&self, x: &Self::Tensor, pads: &[(usize, usize)], value: f32, out: &[usize]) -> Result<Self::Tensor> {
        self.inner.pad(x, pads, value, out)
    }
    fn slice(&self, x: &Self::Tensor, s: SliceAxis, out: &[usize]) -> Result<Self::Tensor> {
        self.inner.slice(x, s, out)
    }
    fn gather_rows(&self, x: &Self::Tensor, rows: &Self::Tensor, out: &[usize]) -> Result<Self::Tensor> {
        self.inner.gather_rows(x, rows, out)
    }
}

/// The inner backend's domain kernels; window attention's two GEMMs are counted.
impl<B: DomainKernels> DomainKernels for FlopCounter<B> {
    fn window_attention(
        &self,
        qkv: &Self::Tensor,
        qkv_bias: &Self::Tensor,
        rel_bias: &Self::Tensor,
        p: &WindowAttention,
        g: &WindowGeometry,
    ) -> Result<Self::Tensor> {
        let n = p.window.0 * p.window.1;
        let windows = g.batch * (g.pad_h / p.window.0) * (g.pad_w / p.window.1);
        // q·kᵀ and p·v: 2 x (n x n x C) multiply-adds per window over all heads.
        let flops = 2 * 2 * windows * n * n * g.channels;
        self.counted(flops, self.inner.window_attention(qkv, qkv_bias, rel_bias, p, g))
    }

    fn roi_align(&self, x: &Self::Tensor, rois: &Self::Tensor, p: &RoiAlign, out: [usize; 4]) -> Result<Self::Tensor> {
        self.inner.roi_align(x, rois, p, out)
    }

    fn mask_d(
        &self,
        frame: &Self::Tensor,
        masks: &Self::Tensor,
        boxes: &Self::Tensor,
        crops: &Self::Tensor,
        p: &MaskD,
        dims: MaskDDims,
    ) -> Result<Self::Tensor> {
        self.inner.mask_d(frame, masks, boxes, crops, p, dims)
    }
}

#[cfg(test)]
mod tests {
    use super::{Activation, Conv2d, ConvTranspose2d, FlopCounter, Tensor};
    use crate::backend::cpu::CpuBackend;
    use crate::backend::Backend;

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
        let before = b.flops();
        let w = b.upload_linear_weight(&Tensor::zeros(&[9, 5])).unwrap();
        b.linear(&Tensor::zeros(&[7, 5]), &w, None, Activation::None).unwrap();
        assert_eq!(b.flops() - before, 2 * 7 * 5 * 9);
    }

    #[test]
    fn an_op_that_fails_counts_nothing() {
        let b = FlopCounter::new(CpuBackend);
        let failed: crate::core::error::Result<()> = Err(crate::core::error::Error::shape("conv2d", "probe"));
        assert!(b.counted(100, failed).is_err());
        assert_eq!(b.flops(), 0);
        b.counted(100, Ok(())).unwrap();
        assert_eq!(b.flops(), 100);
    }
}
