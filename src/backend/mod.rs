//! The backend trait that model code is written against, and the two backends under it.
//!
//! Model code takes `&B: Backend` and calls these ops; it never sees whether tensors live in
//! host memory ([`cpu::CpuBackend`]) or in GPU buffers ([`gpu::GpuBackend`], where ops are
//! recorded into one command encoder and only [`Backend::download`] submits and reads back).
//!
//! `Backend` is the front end: its one implementation, for every backend (a [`DomainKernels`],
//! and so a [`Kernels`]), checks each call's shapes with the rules of [`crate::core::shapes`] and
//! hands the backend's kernel the checked output shape or geometry. A backend implements those
//! two groups only: the general tensor operations and the cascade's domain operations.

pub mod choice;
pub mod counting;
pub mod cpu;
pub mod gpu;
pub mod kernels;

pub use kernels::{DomainKernels, Kernels};

use crate::core::error::{Error, Result};
use crate::core::shapes::{
    self, Activation, BinaryOp, Conv2d, ConvTranspose2d, MaskD, MaxPool2d, ResizeMode, RoiAlign, SliceAxis,
    WindowAttention,
};
use crate::core::tensor::Tensor;

/// The operations the models need, each taking and returning backend tensors.
///
/// Shapes follow PyTorch: images are NCHW, conv weights `[Cout, Cin/g, kh, kw]`, transposed
/// conv weights `[Cin, Cout/g, kh, kw]`, linear weights `[out, in]`.
pub trait Backend {
    /// A tensor resident on this backend. Cloning is cheap (shared storage).
    type Tensor: Clone;

    /// A short human-readable name, e.g. `cpu` or `gpu (llvmpipe, Vulkan)`.
    fn name(&self) -> String;

    /// Copies a host tensor to the backend.
    fn upload(&self, t: &Tensor) -> Result<Self::Tensor>;

    /// Finishes all recorded work and copies the given tensors back, in one readback.
    fn download(&self, ts: &[&Self::Tensor]) -> Result<Vec<Tensor>>;

    /// The shape of a backend tensor.
    fn shape<'a>(&self, t: &'a Self::Tensor) -> &'a [usize];

    /// 2-D convolution with optional bias, a fused residual add (same shape as the output,
    /// added before the activation) and the fused activation of `p`.
    fn conv2d(
        &self,
        x: &Self::Tensor,
        w: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        residual: Option<&Self::Tensor>,
        p: &Conv2d,
    ) -> Result<Self::Tensor>;

    /// Transposed 2-D convolution with optional bias and the fused activation of `p`.
    fn conv_transpose2d(
        &self,
        x: &Self::Tensor,
        w: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        p: &ConvTranspose2d,
    ) -> Result<Self::Tensor>;

    /// `x * scale[c] + shift[c]` over axis 1: an inference-mode batch norm whose statistics
    /// have been folded into `scale` and `shift` (see [`crate::nn::fold_batch_norm`]).
    fn batch_norm(&self, x: &Self::Tensor, scale: &Self::Tensor, shift: &Self::Tensor) -> Result<Self::Tensor>;

    /// Batched `a @ b` (or `a @ bᵀ` with `transpose_b`) with optional bias over the last axis
    /// and a fused activation; batch dimensions broadcast as in `torch.matmul`.
    fn matmul(
        &self,
        a: &Self::Tensor,
        b: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        transpose_b: bool,
        act: Activation,
    ) -> Result<Self::Tensor>;

    /// A linear layer's `[out, in]` weight in the layout this backend's [`Backend::linear`] takes
    /// (the CPU packs it and labels it `[in, out]`, so that a plainly uploaded weight given to
    /// `linear` is refused there rather than misread).
    fn upload_linear_weight(&self, w: &Tensor) -> Result<Self::Tensor>;

    /// `nn.Linear`: `x @ weightᵀ + bias` over the last axis of `x`, `weight` from
    /// [`Backend::upload_linear_weight`].
    fn linear(
        &self,
        x: &Self::Tensor,
        weight: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        act: Activation,
    ) -> Result<Self::Tensor>;

    /// Layer norm over the last axis with affine `gamma`, `beta`.
    fn layer_norm(&self, x: &Self::Tensor, gamma: &Self::Tensor, beta: &Self::Tensor, eps: f32)
        -> Result<Self::Tensor>;

    /// Softmax over the last axis.
    fn softmax(&self, x: &Self::Tensor) -> Result<Self::Tensor>;

    /// An elementwise activation.
    fn activation(&self, x: &Self::Tensor, act: Activation) -> Result<Self::Tensor>;

    /// `a op b` with NumPy broadcasting.
    fn binary(&self, a: &Self::Tensor, b: &Self::Tensor, op: BinaryOp) -> Result<Self::Tensor>;

    /// `a + b` with broadcasting.
    fn add(&self, a: &Self::Tensor, b: &Self::Tensor) -> Result<Self::Tensor> {
        self.binary(a, b, BinaryOp::Add)
    }

    /// `a * b` with broadcasting.
    fn mul(&self, a: &Self::Tensor, b: &Self::Tensor) -> Result<Self::Tensor> {
        self.binary(a, b, BinaryOp::Mul)
    }

    /// Mean over the spatial axes: `[N, C, H, W]` to `[N, C, 1, 1]`.
    fn global_avg_pool(&self, x: &Self::Tensor) -> Result<Self::Tensor>;

    /// 2-D max pooling.
    fn max_pool2d(&self, x: &Self::Tensor, p: &MaxPool2d) -> Result<Self::Tensor>;

    /// Resize `[N, C, H, W]` to `size = (H', W')`.
    fn resize(&self, x: &Self::Tensor, size: (usize, usize), mode: ResizeMode) -> Result<Self::Tensor>;

    /// Concatenation along `dim`.
    fn concat(&self, xs: &[&Self::Tensor], dim: usize) -> Result<Self::Tensor>;

    /// Axis permutation (`torch.permute`), materialised contiguously.
    fn permute(&self, x: &Self::Tensor, dims: &[usize]) -> Result<Self::Tensor>;

    /// The same elements under another shape (no copy).
    fn reshape(&self, x: &Self::Tensor, shape: &[usize]) -> Result<Self::Tensor>;

    /// Constant padding, `(before, after)` per axis.
    fn pad(&self, x: &Self::Tensor, pads: &[(usize, usize)], value: f32) -> Result<Self::Tensor>;

    /// A strided slice along one axis, materialised contiguously.
    fn slice(&self, x: &Self::Tensor, s: SliceAxis) -> Result<Self::Tensor>;

    /// Rows of `x` (along axis 0) in the order of `rows`, a `[n]` tensor of row indices.
    fn gather_rows(&self, x: &Self::Tensor, rows: &Self::Tensor) -> Result<Self::Tensor>;

    /// Shifted-window attention: `qkv` `[B, H, W, 3C]` (tokens in place, unpadded), `qkv_bias`
    /// `[3C]` (what padding tokens project to), `rel_bias` `[heads, N, N]`; returns the heads'
    /// outputs `[B, H, W, C]` before the output projection, exactly as torchvision's
    /// `shifted_window_attention` (zero padding to whole windows, cyclic shift, mask of -100
    /// between shifted regions, softmax, reverse shift, crop).
    fn window_attention(
        &self,
        qkv: &Self::Tensor,
        qkv_bias: &Self::Tensor,
        rel_bias: &Self::Tensor,
        p: &WindowAttention,
    ) -> Result<Self::Tensor>;

    /// torchvision `roi_align` of `rois` `[K, 5]` (batch index, x1, y1, x2, y2 in image pixels)
    /// over features `[B, C, H, W]`: `[K, C, oh, ow]`.
    fn roi_align(&self, x: &Self::Tensor, rois: &Self::Tensor, p: &RoiAlign) -> Result<Self::Tensor>;

    /// The grasp network's per-object inputs built on the backend: `frame` `[1, 4, H, W]` (RGB
    /// 0-255, depth m), masks (the segmentation's probabilities `[K, M, M]` pasted at boxes
    /// `[K, 4]`, or `[K, H, W]` frame masks, as `p.source` says), crops `[K, 3]` (x0, y0,
    /// scale); returns `[K, 5, S, S]` (four input channels, then the crop mask). See
    /// [`crate::backend::cpu::mask_d::mask_d_input`] for one object.
    fn mask_d(
        &self,
        frame: &Self::Tensor,
        masks: &Self::Tensor,
        boxes: &Self::Tensor,
        crops: &Self::Tensor,
        p: &MaskD,
    ) -> Result<Self::Tensor>;
}

/// The front end: every call's shapes checked once, here, then the backend's kernel.
impl<K: DomainKernels> Backend for K {
    type Tensor = K::Tensor;

    fn name(&self) -> String {
        Kernels::name(self)
    }

    fn upload(&self, t: &Tensor) -> Result<Self::Tensor> {
        Kernels::upload(self, t)
    }

    fn download(&self, ts: &[&Self::Tensor]) -> Result<Vec<Tensor>> {
        Kernels::download(self, ts)
    }

    fn shape<'a>(&self, t: &'a Self::Tensor) -> &'a [usize] {
        Kernels::shape(self, t)
    }

    fn conv2d(
        &self,
        x: &Self::Tensor,
        w: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        residual: Option<&Self::Tensor>,
        p: &Conv2d,
    ) -> Result<Self::Tensor> {
        let out = shapes::conv2d_shape(
            Kernels::shape(self, x),
            Kernels::shape(self, w),
            bias.map(|b| Kernels::shape(self, b)),
            p,
        )?;
        if let Some(r) = residual {
            if Kernels::shape(self, r) != out {
                return Err(Error::shape("conv2d", format!("residual {:?} must be {out:?}", Kernels::shape(self, r))));
            }
        }
        Kernels::conv2d(self, x, w, bias, residual, p, out)
    }

    fn conv_transpose2d(
        &self,
        x: &Self::Tensor,
        w: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        p: &ConvTranspose2d,
    ) -> Result<Self::Tensor> {
        let out = shapes::conv_transpose2d_shape(
            Kernels::shape(self, x),
            Kernels::shape(self, w),
            bias.map(|b| Kernels::shape(self, b)),
            p,
        )?;
        Kernels::conv_transpose2d(self, x, w, bias, p, out)
    }

    fn batch_norm(&self, x: &Self::Tensor, scale: &Self::Tensor, shift: &Self::Tensor) -> Result<Self::Tensor> {
        let c = shapes::channel_affine_check(
            Kernels::shape(self, x),
            Kernels::shape(self, scale),
            Kernels::shape(self, shift),
        )?;
        Kernels::batch_norm(self, x, scale, shift, c)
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
            Kernels::shape(self, a),
            Kernels::shape(self, b),
            transpose_b,
            bias.map(|t| Kernels::shape(self, t)),
        )?;
        Kernels::matmul(self, a, b, bias, transpose_b, act, &s)
    }

    fn upload_linear_weight(&self, w: &Tensor) -> Result<Self::Tensor> {
        if w.rank() != 2 {
            return Err(Error::shape("linear", format!("weight {:?} must be [out, in]", w.shape())));
        }
        Kernels::upload_linear_weight(self, w)
    }

    fn linear(
        &self,
        x: &Self::Tensor,
        weight: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        act: Activation,
    ) -> Result<Self::Tensor> {
        // A weight from `upload_linear_weight`: `[out, in]`, or `[in, out]` where the backend packs
        // it (so that a weight uploaded plainly is refused there, not misread).
        let layout = if K::LINEAR_WEIGHT_IN_OUT { "[in, out] (from upload_linear_weight)" } else { "[out, in]" };
        if Kernels::shape(self, weight).len() != 2 {
            return Err(Error::shape("linear", format!("weight {:?} must be {layout}", Kernels::shape(self, weight))));
        }
        let s = shapes::matmul_shape(
            Kernels::shape(self, x),
            Kernels::shape(self, weight),
            !K::LINEAR_WEIGHT_IN_OUT,
            bias.map(|t| Kernels::shape(self, t)),
        )?;
        Kernels::linear(self, x, weight, bias, act, &s)
    }

    fn layer_norm(
        &self,
        x: &Self::Tensor,
        gamma: &Self::Tensor,
        beta: &Self::Tensor,
        eps: f32,
    ) -> Result<Self::Tensor> {
        let c =
            shapes::layer_norm_check(Kernels::shape(self, x), Kernels::shape(self, gamma), Kernels::shape(self, beta))?;
        Kernels::layer_norm(self, x, gamma, beta, eps, c)
    }

    fn softmax(&self, x: &Self::Tensor) -> Result<Self::Tensor> {
        let c = *Kernels::shape(self, x).last().ok_or_else(|| Error::shape("softmax", "input must have rank >= 1"))?;
        Kernels::softmax(self, x, c)
    }

    fn activation(&self, x: &Self::Tensor, act: Activation) -> Result<Self::Tensor> {
        Kernels::activation(self, x, act)
    }

    fn binary(&self, a: &Self::Tensor, b: &Self::Tensor, op: BinaryOp) -> Result<Self::Tensor> {
        let out = shapes::broadcast_shapes("binary", Kernels::shape(self, a), Kernels::shape(self, b))?;
        Kernels::binary(self, a, b, op, &out)
    }

    fn global_avg_pool(&self, x: &Self::Tensor) -> Result<Self::Tensor> {
        if Kernels::shape(self, x).len() != 4 {
            return Err(Error::shape(
                "global_avg_pool",
                format!("input must be NCHW, got {:?}", Kernels::shape(self, x)),
            ));
        }
        Kernels::global_avg_pool(self, x)
    }

    fn max_pool2d(&self, x: &Self::Tensor, p: &MaxPool2d) -> Result<Self::Tensor> {
        let out = shapes::max_pool2d_shape(Kernels::shape(self, x), p)?;
        Kernels::max_pool2d(self, x, p, out)
    }

    fn resize(&self, x: &Self::Tensor, size: (usize, usize), mode: ResizeMode) -> Result<Self::Tensor> {
        let out = shapes::resize_shape(Kernels::shape(self, x), size)?;
        Kernels::resize(self, x, mode, out)
    }

    fn concat(&self, xs: &[&Self::Tensor], dim: usize) -> Result<Self::Tensor> {
        let shapes: Vec<&[usize]> = xs.iter().map(|t| Kernels::shape(self, t)).collect();
        let out = shapes::concat_shape(&shapes, dim)?;
        Kernels::concat(self, xs, dim, &out)
    }

    fn permute(&self, x: &Self::Tensor, dims: &[usize]) -> Result<Self::Tensor> {
        let out = shapes::permute_shape(Kernels::shape(self, x), dims)?;
        Kernels::permute(self, x, dims, &out)
    }

    fn reshape(&self, x: &Self::Tensor, shape: &[usize]) -> Result<Self::Tensor> {
        let n: usize = Kernels::shape(self, x).iter().product();
        if shape.iter().product::<usize>() != n {
            return Err(Error::shape(
                "reshape",
                format!("cannot view {:?} ({n} elements) as {shape:?}", Kernels::shape(self, x)),
            ));
        }
        Kernels::reshape(self, x, shape)
    }

    fn pad(&self, x: &Self::Tensor, pads: &[(usize, usize)], value: f32) -> Result<Self::Tensor> {
        let out = shapes::pad_shape(Kernels::shape(self, x), pads)?;
        Kernels::pad(self, x, pads, value, &out)
    }

    fn slice(&self, x: &Self::Tensor, s: SliceAxis) -> Result<Self::Tensor> {
        let out = shapes::slice_shape(Kernels::shape(self, x), &s)?;
        Kernels::slice(self, x, s, &out)
    }

    fn gather_rows(&self, x: &Self::Tensor, rows: &Self::Tensor) -> Result<Self::Tensor> {
        let out = shapes::gather_rows_shape(Kernels::shape(self, x), Kernels::shape(self, rows))?;
        Kernels::gather_rows(self, x, rows, &out)
    }

    fn window_attention(
        &self,
        qkv: &Self::Tensor,
        qkv_bias: &Self::Tensor,
        rel_bias: &Self::Tensor,
        p: &WindowAttention,
    ) -> Result<Self::Tensor> {
        let g = shapes::window_attention_shape(
            Kernels::shape(self, qkv),
            Kernels::shape(self, qkv_bias),
            Kernels::shape(self, rel_bias),
            p,
        )?;
        DomainKernels::window_attention(self, qkv, qkv_bias, rel_bias, p, &g)
    }

    fn roi_align(&self, x: &Self::Tensor, rois: &Self::Tensor, p: &RoiAlign) -> Result<Self::Tensor> {
        let out = shapes::roi_align_shape(Kernels::shape(self, x), Kernels::shape(self, rois), p)?;
        DomainKernels::roi_align(self, x, rois, p, out)
    }

    fn mask_d(
        &self,
        frame: &Self::Tensor,
        masks: &Self::Tensor,
        boxes: &Self::Tensor,
        crops: &Self::Tensor,
        p: &MaskD,
    ) -> Result<Self::Tensor> {
        let dims = shapes::mask_d_shape(
            Kernels::shape(self, frame),
            Kernels::shape(self, masks),
            Kernels::shape(self, boxes),
            Kernels::shape(self, crops),
            p.source,
        )?;
        DomainKernels::mask_d(self, frame, masks, boxes, crops, p, dims)
    }
}

#[cfg(test)]
mod tests {
    use super::Backend;
    use crate::backend::cpu::CpuBackend;
    use crate::core::shapes::Activation;
    use crate::core::tensor::Tensor;

    /// The CPU's packed linear weight is labelled `[in, out]`: a weight uploaded as it is (`[out,
    /// in]`, what the GPU's `linear` takes) is refused by the CPU's `linear`, not misread.
    #[test]
    fn a_plainly_uploaded_weight_is_refused_by_the_cpu_linear() {
        let b = CpuBackend;
        let x = Tensor::zeros(&[7, 5]);
        let plain = b.upload(&Tensor::zeros(&[9, 5])).unwrap();
        let e = b.linear(&x, &plain, None, Activation::None).unwrap_err().to_string();
        assert!(e.contains("inner dimensions"), "{e}");
        let packed = b.upload_linear_weight(&Tensor::zeros(&[9, 5])).unwrap();
        assert_eq!(b.shape(&packed), [5, 9]);
        assert_eq!(b.shape(&b.linear(&x, &packed, None, Activation::None).unwrap()), [7, 9]);
    }
}
