//! What a backend implements: each operation of [`Backend`](super::Backend) on operands the
//! front end has already checked, with the output shape (or geometry) it computed from them.
//!
//! A backend implements two groups: [`Kernels`], the general tensor operations, and
//! [`DomainKernels`], the operations only the cascade's models use. Model code calls
//! [`Backend`](super::Backend); every `DomainKernels` is a `Backend` through the one blanket impl
//! in `backend/mod.rs`, which runs the shape rules of [`crate::core::shapes`] once per
//! call, whatever the backend (as candle's front end validates and hands its storage a checked
//! layout). A kernel checks only what depends on its own limits or on the data (a GPU kernel's
//! largest head dimension, a row index read from a host tensor). The semantics of each operation
//! are documented on [`Backend`](super::Backend).

use crate::core::error::Result;
use crate::core::shapes::{
    Activation, BinaryOp, Conv2d, ConvTranspose2d, MaskD, MatmulShape, MaxPool2d, ResizeMode, RoiAlign, SliceAxis,
    WindowAttention, WindowGeometry,
};
use crate::core::tensor::Tensor;

/// The sizes of a checked Mask-D call: objects K, frame height H and width W, mask side M.
pub type MaskDDims = (usize, usize, usize, usize);

/// A backend's kernels, one per operation, on checked operands (see the module docs).
pub trait Kernels {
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

    /// 2-D convolution into `out`; a residual has the shape `out`.
    fn conv2d(
        &self,
        x: &Self::Tensor,
        w: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        residual: Option<&Self::Tensor>,
        p: &Conv2d,
        out: [usize; 4],
    ) -> Result<Self::Tensor>;

    /// Transposed 2-D convolution into `out`.
    fn conv_transpose2d(
        &self,
        x: &Self::Tensor,
        w: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        p: &ConvTranspose2d,
        out: [usize; 4],
    ) -> Result<Self::Tensor>;

    /// Folded batch norm over the `channels` of axis 1.
    fn batch_norm(
        &self,
        x: &Self::Tensor,
        scale: &Self::Tensor,
        shift: &Self::Tensor,
        channels: usize,
    ) -> Result<Self::Tensor>;

    /// Batched matmul of the checked layout `s`.
    fn matmul(
        &self,
        a: &Self::Tensor,
        b: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        transpose_b: bool,
        act: Activation,
        s: &MatmulShape,
    ) -> Result<Self::Tensor>;

    /// Whether [`Kernels::upload_linear_weight`] gives the tensor the shape `[in, out]` (a
    /// layout of its own, which the front end then checks for) rather than `[out, in]`.
    const LINEAR_WEIGHT_IN_OUT: bool = false;

    /// A checked `[out, in]` linear weight in the layout [`Kernels::linear`] takes (by default
    /// uploaded as it is).
    fn upload_linear_weight(&self, w: &Tensor) -> Result<Self::Tensor> {
        self.upload(w)
    }

    /// `x @ weightᵀ + bias`, `s` the layout of `x @ weightᵀ`.
    fn linear(
        &self,
        x: &Self::Tensor,
        weight: &Self::Tensor,
        bias: Option<&Self::Tensor>,
        act: Activation,
        s: &MatmulShape,
    ) -> Result<Self::Tensor> {
        self.matmul(x, weight, bias, true, act, s)
    }

    /// Layer norm over the last axis of `channels` values.
    fn layer_norm(
        &self,
        x: &Self::Tensor,
        gamma: &Self::Tensor,
        beta: &Self::Tensor,
        eps: f32,
        channels: usize,
    ) -> Result<Self::Tensor>;

    /// Softmax over the last axis of `cols` values.
    fn softmax(&self, x: &Self::Tensor, cols: usize) -> Result<Self::Tensor>;

    /// An elementwise activation.
    fn activation(&self, x: &Self::Tensor, act: Activation) -> Result<Self::Tensor>;

    /// `a op b` broadcast to `out`.
    fn binary(&self, a: &Self::Tensor, b: &Self::Tensor, op: BinaryOp, out: &[usize]) -> Result<Self::Tensor>;

    /// Spatial mean of an NCHW tensor.
    fn global_avg_pool(&self, x: &Self::Tensor) -> Result<Self::Tensor>;

    /// 2-D max pooling into `out`.
    fn max_pool2d(&self, x: &Self::Tensor, p: &MaxPool2d, out: [usize; 4]) -> Result<Self::Tensor>;

    /// Resize into `out` (`[N, C, H', W']`).
    fn resize(&self, x: &Self::Tensor, mode: ResizeMode, out: [usize; 4]) -> Result<Self::Tensor>;

    /// Concatenation along `dim` into `out`.
    fn concat(&self, xs: &[&Self::Tensor], dim: usize, out: &[usize]) -> Result<Self::Tensor>;

    /// Axis permutation into `out`.
    fn permute(&self, x: &Self::Tensor, dims: &[usize], out: &[usize]) -> Result<Self::Tensor>;

    /// The same elements (as many as `shape` holds) under `shape`.
    fn reshape(&self, x: &Self::Tensor, shape: &[usize]) -> Result<Self::Tensor>;

    /// Constant padding into `out`.
    fn pad(&self, x: &Self::Tensor, pads: &[(usize, usize)], value: f32, out: &[usize]) -> Result<Self::Tensor>;

    /// A strided slice along one axis into `out`.
    fn slice(&self, x: &Self::Tensor, s: SliceAxis, out: &[usize]) -> Result<Self::Tensor>;

    /// A row gather into `out` (row indices not yet checked against `x`).
    fn gather_rows(&self, x: &Self::Tensor, rows: &Self::Tensor, out: &[usize]) -> Result<Self::Tensor>;
}

/// The cascade's domain operations (Swin's shifted-window attention, the mask head's RoIAlign, the
/// grasp net's Mask-D inputs): a group of their own beside the general [`Kernels`], as candle
/// keeps such operations out of its storage trait. Every backend implements both; a
/// `DomainKernels` is a [`Backend`](super::Backend) through the front end's one blanket impl.
pub trait DomainKernels: Kernels {
    /// Shifted-window attention of the checked geometry `g`.
    fn window_attention(
        &self,
        qkv: &Self::Tensor,
        qkv_bias: &Self::Tensor,
        rel_bias: &Self::Tensor,
        p: &WindowAttention,
        g: &WindowGeometry,
    ) -> Result<Self::Tensor>;

    /// torchvision `roi_align` into `out` (`[K, C, oh, ow]`; batch indices not yet checked).
    fn roi_align(&self, x: &Self::Tensor, rois: &Self::Tensor, p: &RoiAlign, out: [usize; 4]) -> Result<Self::Tensor>;

    /// The grasp network's per-object inputs, `dims` the checked sizes.
    fn mask_d(
        &self,
        frame: &Self::Tensor,
        masks: &Self::Tensor,
        boxes: &Self::Tensor,
        crops: &Self::Tensor,
        p: &MaskD,
        dims: MaskDDims,
    ) -> Result<Self::Tensor>;
}
