//! Uniform parameter blocks of the kernels, laid out exactly as the WGSL `Params` structs
//! (16-byte multiples; `[u32; 8]` is WGSL's `array<vec4<u32>, 2>`).

use crate::core::error::{Error, Result};
use bytemuck::{Pod, Zeroable};

/// Packs up to 8 values into the kernels' 8-slot arrays.
pub fn slots(op: &'static str, v: &[usize]) -> Result<[u32; 8]> {
    if v.len() > 8 {
        return Err(Error::shape(op, format!("at most 8 dimensions on the GPU, got {}", v.len())));
    }
    let mut out = [0u32; 8];
    for (o, &x) in out.iter_mut().zip(v) {
        *o = x as u32;
    }
    Ok(out)
}

/// Packs up to 4 values into a `vec4<u32>`.
pub fn quad(v: &[usize]) -> [u32; 4] {
    let mut out = [0u32; 4];
    for (o, &x) in out.iter_mut().zip(v) {
        *o = x as u32;
    }
    out
}

/// `elementwise.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Default, Pod, Zeroable)]
pub struct ElementwiseParams {
    pub n: u32,
    pub op: u32,
    pub rank: u32,
    pub _pad: u32,
    pub dims: [u32; 8],
    pub a_strides: [u32; 8],
    pub b_strides: [u32; 8],
}

/// `matmul.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Default, Pod, Zeroable)]
pub struct MatmulParams {
    pub m: u32,
    pub n: u32,
    pub k: u32,
    pub tiles_m: u32,
    pub tiles_n: u32,
    pub batch: u32,
    pub act: u32,
    pub has_bias: u32,
    pub b_trans: u32,
    pub batch_rank: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub batch_dims: [u32; 4],
    pub a_strides: [u32; 4],
    pub b_strides: [u32; 4],
}

/// `conv.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Default, Pod, Zeroable)]
pub struct ConvParams {
    pub cin: u32,
    pub ih: u32,
    pub iw: u32,
    pub cout: u32,
    pub oh: u32,
    pub ow: u32,
    pub kh: u32,
    pub kw: u32,
    pub stride_h: u32,
    pub stride_w: u32,
    pub pad_h: u32,
    pub pad_w: u32,
    pub dil_h: u32,
    pub dil_w: u32,
    pub groups: u32,
    pub batch: u32,
    pub tiles_m: u32,
    pub tiles_n: u32,
    pub act: u32,
    pub has_bias: u32,
    pub has_residual: u32,
    pub transposed: u32,
    pub _pad1: u32,
    pub _pad2: u32,
}

/// `norm.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Default, Pod, Zeroable)]
pub struct NormParams {
    pub rows: u32,
    pub cols: u32,
    pub inner: u32,
    pub eps: f32,
}

/// `softmax.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Default, Pod, Zeroable)]
pub struct SoftmaxParams {
    pub rows: u32,
    pub cols: u32,
    pub _pad0: u32,
    pub _pad1: u32,
}

/// `pool.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Default, Pod, Zeroable)]
pub struct PoolParams {
    pub planes: u32,
    pub ih: u32,
    pub iw: u32,
    pub oh: u32,
    pub ow: u32,
    pub kh: u32,
    pub kw: u32,
    pub stride_h: u32,
    pub stride_w: u32,
    pub pad_h: u32,
    pub pad_w: u32,
    pub dil_h: u32,
    pub dil_w: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
}

/// `upsample.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Default, Pod, Zeroable)]
pub struct ResizeParams {
    pub planes: u32,
    pub ih: u32,
    pub iw: u32,
    pub oh: u32,
    pub ow: u32,
    pub bilinear: u32,
    pub scale_h: f32,
    pub scale_w: f32,
}

/// `layout.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Default, Pod, Zeroable)]
pub struct LayoutParams {
    pub n: u32,
    pub rank: u32,
    pub src_offset: u32,
    pub dst_offset: u32,
    pub dims: [u32; 8],
    pub src_strides: [u32; 8],
    pub dst_strides: [u32; 8],
    pub pad_before: [u32; 8],
    pub pad_after: [u32; 8],
    pub value: f32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub _pad2: u32,
}

/// `window_attention.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Default, Pod, Zeroable)]
pub struct WindowAttentionParams {
    pub batch: u32,
    pub h: u32,
    pub w: u32,
    pub c: u32,
    pub heads: u32,
    pub hd: u32,
    pub wh: u32,
    pub ww: u32,
    pub pad_h: u32,
    pub pad_w: u32,
    pub shift_h: u32,
    pub shift_w: u32,
    pub masked: u32,
    pub n: u32,
    pub windows_x: u32,
    pub windows_y: u32,
    pub qblocks: u32,
    pub scale: f32,
    pub _pad0: u32,
    pub _pad1: u32,
}

/// `roi_align.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Default, Pod, Zeroable)]
pub struct RoiAlignParams {
    pub k: u32,
    pub c: u32,
    pub h: u32,
    pub w: u32,
    pub oh: u32,
    pub ow: u32,
    pub sampling: u32,
    pub aligned: u32,
    pub spatial_scale: f32,
    pub batch: u32,
    pub _pad0: u32,
    pub _pad1: u32,
}

/// `mask_d.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Default, Pod, Zeroable)]
pub struct MaskDParams {
    pub k: u32,
    pub h: u32,
    pub w: u32,
    pub m: u32,
    pub s: u32,
    pub input_layout: u32,
    pub thresh: f32,
    pub _pad0: u32,
}
