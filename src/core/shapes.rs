//! Operation parameters and the shape rules shared by every backend.
//!
//! The backend front end (`backend::Backend`) validates every call's operands through these
//! functions, once, before any backend's kernel, so that the CPU and GPU paths accept and reject
//! exactly the same inputs with the same messages.

use crate::core::error::{Error, Result};

/// Activation fused into the epilogue of conv, conv-transpose and matmul, or applied alone.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Activation {
    /// Identity.
    #[default]
    None,
    /// max(x, 0).
    Relu,
    /// x * Φ(x) with the exact error function (PyTorch's default GELU).
    Gelu,
    /// 1 / (1 + e^-x).
    Sigmoid,
}

impl Activation {
    /// The code the WGSL kernels switch on.
    pub fn code(self) -> u32 {
        match self {
            Activation::None => 0,
            Activation::Relu => 1,
            Activation::Gelu => 2,
            Activation::Sigmoid => 3,
        }
    }
}

/// Elementwise binary operations (NumPy broadcasting).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinaryOp {
    /// a + b.
    Add,
    /// a * b.
    Mul,
}

impl BinaryOp {
    /// The code the WGSL kernel switches on.
    pub fn code(self) -> u32 {
        match self {
            BinaryOp::Add => 0,
            BinaryOp::Mul => 1,
        }
    }
}

/// 2-D convolution parameters (PyTorch `nn.Conv2d` semantics, NCHW, weight `[Cout, Cin/g, kh, kw]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Conv2d {
    /// Stride (rows, cols).
    pub stride: (usize, usize),
    /// Zero padding (rows, cols), on both sides.
    pub padding: (usize, usize),
    /// Dilation (rows, cols).
    pub dilation: (usize, usize),
    /// Channel groups.
    pub groups: usize,
    /// Activation applied after bias (and after the residual add, when there is one).
    pub activation: Activation,
}

impl Default for Conv2d {
    fn default() -> Self {
        Conv2d { stride: (1, 1), padding: (0, 0), dilation: (1, 1), groups: 1, activation: Activation::None }
    }
}

impl Conv2d {
    /// Square stride and padding, no dilation, one group.
    pub fn new(stride: usize, padding: usize) -> Self {
        Conv2d { stride: (stride, stride), padding: (padding, padding), ..Default::default() }
    }

    /// The same parameters with `activation` fused.
    pub fn with_activation(mut self, activation: Activation) -> Self {
        self.activation = activation;
        self
    }
}

/// Transposed 2-D convolution (PyTorch `nn.ConvTranspose2d`, weight `[Cin, Cout/g, kh, kw]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConvTranspose2d {
    /// Stride (rows, cols).
    pub stride: (usize, usize),
    /// Padding (rows, cols) removed from both sides of the full output.
    pub padding: (usize, usize),
    /// Extra rows/cols added on the bottom/right of the output.
    pub output_padding: (usize, usize),
    /// Dilation (rows, cols).
    pub dilation: (usize, usize),
    /// Channel groups.
    pub groups: usize,
    /// Activation applied after bias.
    pub activation: Activation,
}

impl Default for ConvTranspose2d {
    fn default() -> Self {
        ConvTranspose2d {
            stride: (1, 1),
            padding: (0, 0),
            output_padding: (0, 0),
            dilation: (1, 1),
            groups: 1,
            activation: Activation::None,
        }
    }
}

impl ConvTranspose2d {
    /// Square stride, padding and output padding, no dilation, one group.
    pub fn new(stride: usize, padding: usize, output_padding: usize) -> Self {
        ConvTranspose2d {
            stride: (stride, stride),
            padding: (padding, padding),
            output_padding: (output_padding, output_padding),
            ..Default::default()
        }
    }

    /// The same parameters with `activation` fused.
    pub fn with_activation(mut self, activation: Activation) -> Self {
        self.activation = activation;
        self
    }
}

/// 2-D max pooling (PyTorch `nn.MaxPool2d`, padding with -inf).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MaxPool2d {
    /// Window (rows, cols).
    pub kernel: (usize, usize),
    /// Stride (rows, cols).
    pub stride: (usize, usize),
    /// Padding (rows, cols), at most half the window.
    pub padding: (usize, usize),
    /// Dilation (rows, cols).
    pub dilation: (usize, usize),
    /// Round the output size up instead of down.
    pub ceil_mode: bool,
}

impl MaxPool2d {
    /// Square window, stride and padding.
    pub fn new(kernel: usize, stride: usize, padding: usize) -> Self {
        MaxPool2d {
            kernel: (kernel, kernel),
            stride: (stride, stride),
            padding: (padding, padding),
            dilation: (1, 1),
            ceil_mode: false,
        }
    }
}

/// Interpolation for [`crate::backend::Backend::resize`] (PyTorch `F.interpolate` with `size=`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ResizeMode {
    /// `mode="nearest"`: source index floor(dst * in / out).
    Nearest,
    /// `mode="bilinear", align_corners=False`.
    Bilinear,
}

fn check(op: &'static str, ok: bool, msg: impl FnOnce() -> String) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(Error::shape(op, msg()))
    }
}

fn rank(op: &'static str, what: &str, shape: &[usize], r: usize) -> Result<()> {
    check(op, shape.len() == r, || format!("{what} must have rank {r}, got shape {shape:?}"))
}

/// One spatial output size of a convolution or pooling window.
fn window_out(
    op: &'static str,
    input: usize,
    pad: usize,
    dil: usize,
    k: usize,
    stride: usize,
    ceil: bool,
) -> Result<usize> {
    let span = dil * (k - 1) + 1;
    check(op, input + 2 * pad >= span, || format!("window {span} larger than the padded input {}", input + 2 * pad))?;
    let num = input + 2 * pad - span;
    let mut out = if ceil { num.div_ceil(stride) } else { num / stride } + 1;
    // PyTorch: in ceil mode the last window must start inside the input or left padding.
    if ceil && (out - 1) * stride >= input + pad {
        out -= 1;
    }
    Ok(out)
}

/// Output shape of a convolution of `x` `[N, Cin, H, W]` with `w` `[Cout, Cin/g, kh, kw]`.
pub fn conv2d_shape(x: &[usize], w: &[usize], bias: Option<&[usize]>, p: &Conv2d) -> Result<[usize; 4]> {
    const OP: &str = "conv2d";
    rank(OP, "input", x, 4)?;
    rank(OP, "weight", w, 4)?;
    check(OP, p.groups >= 1 && p.stride.0 >= 1 && p.stride.1 >= 1 && p.dilation.0 >= 1 && p.dilation.1 >= 1, || {
        "groups, stride and dilation must be at least 1".into()
    })?;
    check(OP, x[1].is_multiple_of(p.groups) && w[0].is_multiple_of(p.groups), || {
        format!("{} input and {} output channels are not divisible by {} groups", x[1], w[0], p.groups)
    })?;
    check(OP, w[1] * p.groups == x[1], || {
        format!("weight {w:?} expects {} input channels, input {x:?} has {}", w[1] * p.groups, x[1])
    })?;
    if let Some(b) = bias {
        check(OP, b == [w[0]], || format!("bias {b:?} must be [{}]", w[0]))?;
    }
    let h = window_out(OP, x[2], p.padding.0, p.dilation.0, w[2], p.stride.0, false)?;
    let wd = window_out(OP, x[3], p.padding.1, p.dilation.1, w[3], p.stride.1, false)?;
    Ok([x[0], w[0], h, wd])
}

/// Output shape of a transposed convolution of `x` `[N, Cin, H, W]` with `w` `[Cin, Cout/g, kh, kw]`.
pub fn conv_transpose2d_shape(
    x: &[usize],
    w: &[usize],
    bias: Option<&[usize]>,
    p: &ConvTranspose2d,
) -> Result<[usize; 4]> {
    const OP: &str = "conv_transpose2d";
    rank(OP, "input", x, 4)?;
    rank(OP, "weight", w, 4)?;
    check(OP, p.groups >= 1 && p.stride.0 >= 1 && p.stride.1 >= 1 && p.dilation.0 >= 1 && p.dilation.1 >= 1, || {
        "groups, stride and dilation must be at least 1".into()
    })?;
    check(OP, w[0] == x[1] && x[1].is_multiple_of(p.groups), || {
        format!("weight {w:?} expects {} input channels in {} groups, input {x:?}", w[0], p.groups)
    })?;
    check(
        OP,
        p.output_padding.0 < p.stride.0.max(p.dilation.0) && p.output_padding.1 < p.stride.1.max(p.dilation.1),
        || "output_padding must be smaller than stride or dilation".into(),
    )?;
    let cout = w[1] * p.groups;
    if let Some(b) = bias {
        check(OP, b == [cout], || format!("bias {b:?} must be [{cout}]"))?;
    }
    let size = |i: usize, s: usize, pad: usize, d: usize, k: usize, op: usize| -> Result<usize> {
        let full = (i - 1) * s + d * (k - 1) + 1 + op;
        check(OP, full > 2 * pad, || format!("padding {pad} removes the whole output of size {full}"))?;
        Ok(full - 2 * pad)
    };
    check(OP, x[2] > 0 && x[3] > 0, || format!("empty input {x:?}"))?;
    let h = size(x[2], p.stride.0, p.padding.0, p.dilation.0, w[2], p.output_padding.0)?;
    let wd = size(x[3], p.stride.1, p.padding.1, p.dilation.1, w[3], p.output_padding.1)?;
    Ok([x[0], cout, h, wd])
}

/// Output shape of a max pool over `x` `[N, C, H, W]`.
pub fn max_pool2d_shape(x: &[usize], p: &MaxPool2d) -> Result<[usize; 4]> {
    const OP: &str = "max_pool2d";
    rank(OP, "input", x, 4)?;
    check(
        OP,
        p.kernel.0 >= 1
            && p.kernel.1 >= 1
            && p.stride.0 >= 1
            && p.stride.1 >= 1
            && p.dilation.0 >= 1
            && p.dilation.1 >= 1,
        || "kernel, stride and dilation must be at least 1".into(),
    )?;
    check(OP, 2 * p.padding.0 <= p.kernel.0 && 2 * p.padding.1 <= p.kernel.1, || {
        "padding must be at most half the kernel".into()
    })?;
    let h = window_out(OP, x[2], p.padding.0, p.dilation.0, p.kernel.0, p.stride.0, p.ceil_mode)?;
    let w = window_out(OP, x[3], p.padding.1, p.dilation.1, p.kernel.1, p.stride.1, p.ceil_mode)?;
    Ok([x[0], x[1], h, w])
}

/// The operands of a batched matmul `a @ b` (+ bias over the last axis).
///
/// `a` is `[..., M, K]`; `b` is `[..., K, N]`, or `[..., N, K]` when `transpose_b` (a linear
/// layer's weight). Leading (batch) dimensions broadcast as in `torch.matmul`; a 2-D `b` makes
/// the whole batch one product of `batch * M` rows.
#[derive(Clone, Debug, PartialEq)]
pub struct MatmulShape {
    /// Output shape `[..., M, N]`.
    pub out: Vec<usize>,
    /// Rows of each product.
    pub m: usize,
    /// Inner dimension.
    pub k: usize,
    /// Columns of each product.
    pub n: usize,
    /// Number of products (the product of the broadcast batch dimensions).
    pub batch: usize,
    /// The broadcast batch dimensions.
    pub batch_shape: Vec<usize>,
    /// Per batch dimension, the step in `a`'s matrices (0 where `a` is broadcast).
    pub a_strides: Vec<usize>,
    /// Per batch dimension, the step in `b`'s matrices (0 where `b` is broadcast).
    pub b_strides: Vec<usize>,
}

impl MatmulShape {
    /// The indices of the `a` and `b` matrices of product `p`.
    pub fn operands(&self, p: usize) -> (usize, usize) {
        let (mut rem, mut ia, mut ib) = (p, 0, 0);
        for d in (0..self.batch_shape.len()).rev() {
            let c = rem % self.batch_shape[d];
            rem /= self.batch_shape[d];
            ia += c * self.a_strides[d];
            ib += c * self.b_strides[d];
        }
        (ia, ib)
    }
}

/// Broadcast batch layout and sizes of `a @ b`.
pub fn matmul_shape(a: &[usize], b: &[usize], transpose_b: bool, bias: Option<&[usize]>) -> Result<MatmulShape> {
    const OP: &str = "matmul";
    check(OP, a.len() >= 2 && b.len() >= 2, || format!("operands need rank >= 2, got {a:?} and {b:?}"))?;
    let (m, k) = (a[a.len() - 2], a[a.len() - 1]);
    let (kb, n) = if transpose_b { (b[b.len() - 1], b[b.len() - 2]) } else { (b[b.len() - 2], b[b.len() - 1]) };
    check(OP, k == kb, || format!("inner dimensions differ: {a:?} @ {b:?}{}", if transpose_b { "^T" } else { "" }))?;
    if let Some(bs) = bias {
        check(OP, bs == [n], || format!("bias {bs:?} must be [{n}]"))?;
    }
    let ab = &a[..a.len() - 2];
    let bb = &b[..b.len() - 2];
    let batch_shape = broadcast_shapes(OP, ab, bb)?;
    let batch: usize = batch_shape.iter().product();
    let mut out = batch_shape.clone();
    out.extend([m, n]);
    if b.len() == 2 {
        // One weight for every batch (a linear layer): the contiguous batch of `a` is one tall
        // matrix, so the product is one GEMM of batch * m rows instead of many short ones.
        return Ok(MatmulShape {
            out,
            m: batch * m,
            k,
            n,
            batch: 1,
            a_strides: Vec::new(),
            b_strides: Vec::new(),
            batch_shape: Vec::new(),
        });
    }
    Ok(MatmulShape {
        out,
        m,
        k,
        n,
        batch,
        a_strides: broadcast_strides(ab, &batch_shape),
        b_strides: broadcast_strides(bb, &batch_shape),
        batch_shape,
    })
}

/// The NumPy broadcast of two shapes.
pub fn broadcast_shapes(op: &'static str, a: &[usize], b: &[usize]) -> Result<Vec<usize>> {
    let r = a.len().max(b.len());
    let mut out = vec![0; r];
    for i in 0..r {
        let da = if i + a.len() >= r { a[i + a.len() - r] } else { 1 };
        let db = if i + b.len() >= r { b[i + b.len() - r] } else { 1 };
        out[i] = match (da, db) {
            (x, y) if x == y => x,
            (1, y) => y,
            (x, 1) => x,
            _ => return Err(Error::shape(op, format!("cannot broadcast {a:?} with {b:?}"))),
        };
    }
    Ok(out)
}

/// Element strides that read a contiguous tensor of shape `src` as if broadcast to `out`
/// (stride 0 along broadcast dimensions). `src` must broadcast to `out`.
pub fn broadcast_strides(src: &[usize], out: &[usize]) -> Vec<usize> {
    let r = out.len();
    let mut strides = vec![0; r];
    let mut acc = 1;
    for i in (0..src.len()).rev() {
        let o = i + r - src.len();
        strides[o] = if src[i] == 1 && out[o] != 1 { 0 } else { acc };
        acc *= src[i];
    }
    strides
}

/// Checks an affine parameter (layer norm gamma/beta) against the normalised size.
pub fn layer_norm_check(x: &[usize], gamma: &[usize], beta: &[usize]) -> Result<usize> {
    const OP: &str = "layer_norm";
    check(OP, !x.is_empty(), || "input must have rank >= 1".into())?;
    let c = x[x.len() - 1];
    check(OP, gamma == [c] && beta == [c], || {
        format!("weight {gamma:?} and bias {beta:?} must be [{c}] for input {x:?}")
    })?;
    Ok(c)
}

/// Checks per-channel scale and shift `[C]` against `x` `[N, C, ...]`.
pub fn channel_affine_check(x: &[usize], scale: &[usize], shift: &[usize]) -> Result<usize> {
    const OP: &str = "batch_norm";
    check(OP, x.len() >= 2, || format!("input must be [N, C, ...], got {x:?}"))?;
    check(OP, scale == [x[1]] && shift == [x[1]], || {
        format!("scale {scale:?} and shift {shift:?} must be [{}]", x[1])
    })?;
    Ok(x[1])
}

/// Output shape of `concat` along `dim`.
pub fn concat_shape(shapes: &[&[usize]], dim: usize) -> Result<Vec<usize>> {
    const OP: &str = "concat";
    check(OP, !shapes.is_empty(), || "needs at least one tensor".into())?;
    let first = shapes[0];
    check(OP, dim < first.len(), || format!("dim {dim} out of range for {first:?}"))?;
    let mut out = first.to_vec();
    out[dim] = 0;
    for s in shapes {
        check(OP, s.len() == first.len() && (0..s.len()).all(|i| i == dim || s[i] == first[i]), || {
            format!("{s:?} does not match {first:?} outside dim {dim}")
        })?;
        out[dim] += s[dim];
    }
    Ok(out)
}

/// Checks a permutation of `rank` axes and returns the permuted shape.
pub fn permute_shape(x: &[usize], dims: &[usize]) -> Result<Vec<usize>> {
    let mut seen = vec![false; x.len()];
    check(
        "permute",
        dims.len() == x.len() && dims.iter().all(|&d| d < x.len() && !std::mem::replace(&mut seen[d], true)),
        || format!("{dims:?} is not a permutation of the {} axes of {x:?}", x.len()),
    )?;
    Ok(dims.iter().map(|&d| x[d]).collect())
}

/// Checks per-axis (before, after) padding and returns the padded shape.
pub fn pad_shape(x: &[usize], pads: &[(usize, usize)]) -> Result<Vec<usize>> {
    check("pad", pads.len() == x.len(), || format!("{} pads for rank {} input {x:?}", pads.len(), x.len()))?;
    Ok(x.iter().zip(pads).map(|(d, (a, b))| d + a + b).collect())
}

/// A strided slice `start..end` step `step` along one axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SliceAxis {
    /// The axis.
    pub dim: usize,
    /// First index.
    pub start: usize,
    /// One past the last index (clamped to the axis size).
    pub end: usize,
    /// Step, at least 1.
    pub step: usize,
}

/// Checks a slice and returns the sliced shape.
pub fn slice_shape(x: &[usize], s: &SliceAxis) -> Result<Vec<usize>> {
    check("slice", s.dim < x.len() && s.step >= 1, || format!("bad slice {s:?} of {x:?}"))?;
    let end = s.end.min(x[s.dim]);
    check("slice", s.start <= end, || format!("slice start {} beyond end {end} of {x:?}", s.start))?;
    let mut out = x.to_vec();
    out[s.dim] = (end - s.start).div_ceil(s.step);
    Ok(out)
}

/// Checks a resize of `[N, C, H, W]` to `(oh, ow)`.
pub fn resize_shape(x: &[usize], size: (usize, usize)) -> Result<[usize; 4]> {
    rank("resize", "input", x, 4)?;
    check("resize", size.0 > 0 && size.1 > 0 && x[2] > 0 && x[3] > 0, || format!("cannot resize {x:?} to {size:?}"))?;
    Ok([x[0], x[1], size.0, size.1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conv_shapes_follow_pytorch() {
        let p = Conv2d { stride: (2, 2), padding: (1, 1), dilation: (2, 2), groups: 2, activation: Activation::None };
        assert_eq!(conv2d_shape(&[1, 4, 9, 8], &[6, 2, 3, 3], None, &p).unwrap(), [1, 6, 4, 3]);
        assert!(conv2d_shape(&[1, 4, 9, 8], &[6, 3, 3, 3], None, &p).is_err());
        let t = ConvTranspose2d::new(2, 1, 1);
        assert_eq!(conv_transpose2d_shape(&[2, 3, 5, 7], &[3, 4, 4, 4], None, &t).unwrap(), [2, 4, 11, 15]);
    }

    #[test]
    fn pool_ceil_mode_matches_pytorch() {
        let mut p = MaxPool2d::new(3, 2, 0);
        assert_eq!(max_pool2d_shape(&[1, 1, 6, 6], &p).unwrap(), [1, 1, 2, 2]);
        p.ceil_mode = true;
        assert_eq!(max_pool2d_shape(&[1, 1, 6, 6], &p).unwrap(), [1, 1, 3, 3]);
        let p = MaxPool2d { ceil_mode: true, ..MaxPool2d::new(2, 2, 1) };
        assert_eq!(max_pool2d_shape(&[1, 1, 4, 4], &p).unwrap(), [1, 1, 3, 3]);
    }

    #[test]
    fn matmul_broadcasts_batches() {
        let s = matmul_shape(&[2, 1, 3, 4], &[5, 4, 6], false, None).unwrap();
        assert_eq!(s.out, vec![2, 5, 3, 6]);
        let pairs: Vec<(usize, usize)> = (0..s.batch).map(|p| s.operands(p)).collect();
        assert_eq!(pairs[..6], [(0, 0), (0, 1), (0, 2), (0, 3), (0, 4), (1, 0)]);
        assert!(matmul_shape(&[3, 4], &[5, 6], false, None).is_err());
        assert_eq!(matmul_shape(&[3, 4], &[6, 4], true, Some(&[6])).unwrap().out, vec![3, 6]);
    }

    #[test]
    fn broadcast_rules() {
        assert_eq!(broadcast_shapes("t", &[2, 1, 4], &[3, 1]).unwrap(), vec![2, 3, 4]);
        assert!(broadcast_shapes("t", &[2, 3], &[4]).is_err());
        assert_eq!(broadcast_strides(&[3, 1], &[2, 3, 4]), vec![0, 1, 0]);
    }
}

/// Shifted-window multi-head self-attention over a `[B, H, W, 3C]` tensor of q, k, v
/// projections (torchvision's `shifted_window_attention` between its qkv and proj linears).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WindowAttention {
    /// Attention heads.
    pub heads: usize,
    /// Window (rows, cols).
    pub window: (usize, usize),
    /// Requested cyclic shift (rows, cols); switched off per axis where the window covers the
    /// padded map, as torchvision does.
    pub shift: (usize, usize),
}

/// The geometry of one window-attention call after torchvision's padding and shift rules.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WindowGeometry {
    /// Batch.
    pub batch: usize,
    /// Rows.
    pub h: usize,
    /// Columns.
    pub w: usize,
    /// Channels C (q, k and v each).
    pub channels: usize,
    /// Rows padded to a multiple of the window.
    pub pad_h: usize,
    /// Columns padded to a multiple of the window.
    pub pad_w: usize,
    /// Effective shift (rows, cols).
    pub shift: (usize, usize),
}

/// Checks `qkv` `[B, H, W, 3C]`, the qkv bias `[3C]` (the projection of a zero padding token)
/// and the dense relative-position bias `[heads, N, N]` (N = window area); returns the geometry.
pub fn window_attention_shape(
    qkv: &[usize],
    qkv_bias: &[usize],
    rel_bias: &[usize],
    p: &WindowAttention,
) -> Result<WindowGeometry> {
    const OP: &str = "window_attention";
    rank(OP, "qkv", qkv, 4)?;
    let c3 = qkv[3];
    check(OP, c3.is_multiple_of(3) && (c3 / 3).is_multiple_of(p.heads.max(1)) && p.heads > 0, || {
        format!("qkv last axis {c3} must be 3 x C with C divisible by {} heads", p.heads)
    })?;
    check(OP, p.window.0 > 0 && p.window.1 > 0, || "window must be at least 1 x 1".into())?;
    check(OP, qkv_bias == [c3], || format!("qkv bias {qkv_bias:?} must be [{c3}]"))?;
    let n = p.window.0 * p.window.1;
    check(OP, rel_bias == [p.heads, n, n], || {
        format!("relative position bias {rel_bias:?} must be [{}, {n}, {n}]", p.heads)
    })?;
    let (h, w) = (qkv[1], qkv[2]);
    let pad_h = h.div_ceil(p.window.0) * p.window.0;
    let pad_w = w.div_ceil(p.window.1) * p.window.1;
    let shift = (if p.window.0 >= pad_h { 0 } else { p.shift.0 }, if p.window.1 >= pad_w { 0 } else { p.shift.1 });
    Ok(WindowGeometry { batch: qkv[0], h, w, channels: c3 / 3, pad_h, pad_w, shift })
}

impl WindowGeometry {
    /// Whether the attention mask of shifted regions applies (torchvision: any shift).
    pub fn masked(&self) -> bool {
        self.shift.0 + self.shift.1 > 0
    }

    /// The region id of shifted-frame position (ys, xs) for the attention mask.
    pub fn region(&self, window: (usize, usize), ys: usize, xs: usize) -> usize {
        let class = |v: usize, pad: usize, win: usize, shift: usize| {
            if shift == 0 {
                2
            } else if v < pad - win {
                0
            } else if v < pad - shift {
                1
            } else {
                2
            }
        };
        3 * class(ys, self.pad_h, window.0, self.shift.0) + class(xs, self.pad_w, window.1, self.shift.1)
    }
}

/// RoIAlign parameters (torchvision `roi_align`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RoiAlign {
    /// Output (rows, cols).
    pub output: (usize, usize),
    /// Feature pixels per image pixel.
    pub spatial_scale: f32,
    /// Samples per bin side; 0 = adaptive (ceil of the bin size).
    pub sampling_ratio: usize,
    /// Half-pixel offset (`aligned=True`); torchvision's MultiScaleRoIAlign uses False.
    pub aligned: bool,
}

/// Checks features `[B, C, H, W]` and rois `[K, 5]` (batch index, x1, y1, x2, y2); returns the
/// output shape `[K, C, oh, ow]`.
pub fn roi_align_shape(x: &[usize], rois: &[usize], p: &RoiAlign) -> Result<[usize; 4]> {
    rank("roi_align", "features", x, 4)?;
    check("roi_align", rois.len() == 2 && rois[1] == 5, || format!("rois must be [K, 5], got {rois:?}"))?;
    check("roi_align", p.output.0 > 0 && p.output.1 > 0, || "output size must be positive".into())?;
    Ok([rois[0], x[1], p.output.0, p.output.1])
}

/// The channels a grasp network takes (RGB normalised as rgb/255 minus its mean, depth as
/// clip(d - mean, -1, 1)).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InputLayout {
    /// SS-GD's Mask-D: RGB zeroed outside the object's mask, then depth.
    MaskD,
    /// RGB (not masked), then depth: the SS-GD ablation fed RGB-D.
    RgbD,
    /// GR-ConvNet's RGB-D: depth, then RGB.
    DepthRgb,
}

impl InputLayout {
    /// The code the `mask_d` kernel reads.
    pub fn code(self) -> u32 {
        match self {
            InputLayout::DepthRgb => 0,
            InputLayout::MaskD => 1,
            InputLayout::RgbD => 2,
        }
    }
}

/// What the masks operand of [`crate::backend::Backend::mask_d`] holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MaskSource {
    /// The segmentation's `[K, M, M]` mask probabilities, each pasted at its box as torchvision's
    /// `paste_masks_in_image` does.
    Pasted,
    /// `[K, H, W]` masks of the whole frame (a caller's, `ssgd grasp --mask`), read at the pixel.
    Frame,
}

impl MaskSource {
    /// The code the `mask_d` kernel reads.
    pub fn code(self) -> u32 {
        match self {
            MaskSource::Pasted => 0,
            MaskSource::Frame => 1,
        }
    }
}

/// Building the grasp network's per-object inputs from masks
/// ([`crate::backend::Backend::mask_d`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MaskD {
    /// Crop side, pixels.
    pub size: usize,
    /// The channels to produce.
    pub layout: InputLayout,
    /// Mask probability threshold.
    pub mask_thresh: f32,
    /// What the masks are.
    pub source: MaskSource,
}

/// Checks frame `[1, 4, H, W]` (RGB 0-255, depth m), masks `[K, M, M]` (or `[K, H, W]` for
/// [`MaskSource::Frame`]), boxes `[K, 4]`, crops `[K, 3]`; returns (K, H, W, M), M = 0 for
/// frame masks.
pub fn mask_d_shape(
    frame: &[usize],
    masks: &[usize],
    boxes: &[usize],
    crops: &[usize],
    source: MaskSource,
) -> Result<(usize, usize, usize, usize)> {
    const OP: &str = "mask_d";
    check(OP, frame.len() == 4 && frame[0] == 1 && frame[1] == 4, || {
        format!("frame must be [1, 4, H, W], got {frame:?}")
    })?;
    let m = match source {
        MaskSource::Pasted => {
            check(OP, masks.len() == 3 && masks[1] == masks[2] && masks[1] > 0, || {
                format!("masks must be [K, M, M], got {masks:?}")
            })?;
            masks[1]
        }
        MaskSource::Frame => {
            check(OP, masks.len() == 3 && masks[1..] == frame[2..], || {
                format!("frame masks must be [K, {}, {}], got {masks:?}", frame[2], frame[3])
            })?;
            0
        }
    };
    let k = masks[0];
    check(OP, boxes == [k, 4] && crops == [k, 3], || {
        format!("boxes {boxes:?} and crops {crops:?} must be [{k}, 4] and [{k}, 3]")
    })?;
    Ok((k, frame[2], frame[3], m))
}

/// Checks a row gather of `x` by the `[n]` index tensor `rows`; returns the output shape.
pub fn gather_rows_shape(x: &[usize], rows: &[usize]) -> Result<Vec<usize>> {
    check("gather_rows", !x.is_empty() && rows.len() == 1, || format!("cannot gather rows {rows:?} of {x:?}"))?;
    let mut out = x.to_vec();
    out[0] = rows[0];
    Ok(out)
}
