//! `shaders/conv.wgsl`: convolution and transposed convolution as one implicit-GEMM dispatch
//! (64 output channels x 64 output pixels per workgroup), with bias, a fused residual add and a
//! fused activation.

use crate::backend::gpu::params::{bindings, params};
use crate::backend::gpu::pipelines::{Kernel, Shader};
use crate::backend::gpu::{GpuBackend, GpuTensor};
use crate::core::error::Result;
use crate::core::shapes::{Activation, Conv2d, ConvTranspose2d};

params! {
    /// `conv.wgsl`'s `Params`.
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
        pub _pad1: u32,
        pub _pad2: u32,
    }
}

bindings! { X = 0, W = 1, BIAS = 2, RESIDUAL = 3, Y = 4 }

/// Geometry of one implicit-GEMM convolution dispatch.
struct ConvGeometry {
    stride: (usize, usize),
    padding: (usize, usize),
    dilation: (usize, usize),
    groups: usize,
    act: Activation,
    transposed: bool,
}

/// 2-D convolution into the checked `out_shape`.
pub fn conv2d(
    b: &GpuBackend,
    x: &GpuTensor,
    w: &GpuTensor,
    bias: Option<&GpuTensor>,
    residual: Option<&GpuTensor>,
    p: &Conv2d,
    out_shape: [usize; 4],
) -> Result<GpuTensor> {
    let g = ConvGeometry {
        stride: p.stride,
        padding: p.padding,
        dilation: p.dilation,
        groups: p.groups,
        act: p.activation,
        transposed: false,
    };
    conv_gemm(b, x, w, bias, residual, out_shape, &g)
}

/// Transposed 2-D convolution into the checked `out_shape`.
pub fn conv_transpose2d(
    b: &GpuBackend,
    x: &GpuTensor,
    w: &GpuTensor,
    bias: Option<&GpuTensor>,
    p: &ConvTranspose2d,
    out_shape: [usize; 4],
) -> Result<GpuTensor> {
    let g = ConvGeometry {
        stride: p.stride,
        padding: p.padding,
        dilation: p.dilation,
        groups: p.groups,
        act: p.activation,
        transposed: true,
    };
    conv_gemm(b, x, w, bias, None, out_shape, &g)
}

fn conv_gemm(
    b: &GpuBackend,
    x: &GpuTensor,
    w: &GpuTensor,
    bias: Option<&GpuTensor>,
    residual: Option<&GpuTensor>,
    out_shape: [usize; 4],
    g: &ConvGeometry,
) -> Result<GpuTensor> {
    let out = b.alloc(&out_shape)?;
    let cout_g = out_shape[1] / g.groups;
    let (tiles_m, tiles_n) = (cout_g.div_ceil(64), (out_shape[2] * out_shape[3]).div_ceil(64));
    let prm = ConvParams {
        cin: x.shape[1] as u32,
        ih: x.shape[2] as u32,
        iw: x.shape[3] as u32,
        cout: out_shape[1] as u32,
        oh: out_shape[2] as u32,
        ow: out_shape[3] as u32,
        kh: w.shape[2] as u32,
        kw: w.shape[3] as u32,
        stride_h: g.stride.0 as u32,
        stride_w: g.stride.1 as u32,
        pad_h: g.padding.0 as u32,
        pad_w: g.padding.1 as u32,
        dil_h: g.dilation.0 as u32,
        dil_w: g.dilation.1 as u32,
        groups: g.groups as u32,
        batch: x.shape[0] as u32,
        tiles_m: tiles_m as u32,
        tiles_n: tiles_n as u32,
        ..Default::default()
    };
    let wgs = (tiles_m * tiles_n * x.shape[0] * g.groups) as u64;
    b.run(
        Kernel::new(Shader::Conv, "conv2d")
            .with("ACT", g.act.code())
            .with("HAS_BIAS", bias.is_some() as u32)
            .with("HAS_RESIDUAL", residual.is_some() as u32)
            .with("TRANSPOSED", g.transposed as u32),
        &[
            (X, x.buffer()),
            (W, w.buffer()),
            (BIAS, b.or_placeholder(bias)),
            (RESIDUAL, b.or_placeholder(residual)),
            (Y, out.buffer()),
        ],
        bytemuck::bytes_of(&prm),
        if out.is_empty() { 0 } else { wgs },
    )?;
    Ok(out)
}
