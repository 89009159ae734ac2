//! `shaders/pool.wgsl`: global average pooling (one workgroup per plane) and max pooling.

use crate::backend::gpu::params::{bindings, params};
use crate::backend::gpu::pipelines::Shader;
use crate::backend::gpu::{groups, GpuBackend, GpuTensor};
use crate::core::error::Result;
use crate::core::shapes::MaxPool2d;

params! {
    /// `pool.wgsl`'s `Params`.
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
}

bindings! { X = 0, Y = 1 }

/// The spatial mean of an NCHW tensor: `[N, C, 1, 1]`.
pub fn global_avg_pool(b: &GpuBackend, x: &GpuTensor) -> Result<GpuTensor> {
    let planes = x.shape[0] * x.shape[1];
    let out = b.alloc(&[x.shape[0], x.shape[1], 1, 1])?;
    let prm = PoolParams { planes: planes as u32, ih: x.shape[2] as u32, iw: x.shape[3] as u32, ..Default::default() };
    b.run(
        (Shader::Pool, "global_avg_pool"),
        &[(X, x.buffer()), (Y, out.buffer())],
        bytemuck::bytes_of(&prm),
        planes as u64,
    )?;
    Ok(out)
}

/// 2-D max pooling into the checked `out_shape`.
pub fn max_pool2d(b: &GpuBackend, x: &GpuTensor, p: &MaxPool2d, out_shape: [usize; 4]) -> Result<GpuTensor> {
    let out = b.alloc(&out_shape)?;
    let prm = PoolParams {
        planes: (x.shape[0] * x.shape[1]) as u32,
        ih: x.shape[2] as u32,
        iw: x.shape[3] as u32,
        oh: out_shape[2] as u32,
        ow: out_shape[3] as u32,
        kh: p.kernel.0 as u32,
        kw: p.kernel.1 as u32,
        stride_h: p.stride.0 as u32,
        stride_w: p.stride.1 as u32,
        pad_h: p.padding.0 as u32,
        pad_w: p.padding.1 as u32,
        dil_h: p.dilation.0 as u32,
        dil_w: p.dilation.1 as u32,
        ..Default::default()
    };
    b.run(
        (Shader::Pool, "max_pool2d"),
        &[(X, x.buffer()), (Y, out.buffer())],
        bytemuck::bytes_of(&prm),
        groups(out.len()),
    )?;
    Ok(out)
}
