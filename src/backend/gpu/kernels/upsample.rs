//! `shaders/upsample.wgsl`: nearest and bilinear resizing (PyTorch's `interpolate`).

use crate::backend::gpu::params::{bindings, params};
use crate::backend::gpu::pipelines::Shader;
use crate::backend::gpu::{groups, GpuBackend, GpuTensor};
use crate::core::error::Result;
use crate::core::shapes::ResizeMode;

params! {
    /// `upsample.wgsl`'s `Params`.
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
}

bindings! { X = 0, Y = 1 }

/// Resize into the checked `out_shape` (`[N, C, H', W']`).
pub fn resize(b: &GpuBackend, x: &GpuTensor, mode: ResizeMode, out_shape: [usize; 4]) -> Result<GpuTensor> {
    let out = b.alloc(&out_shape)?;
    let (oh, ow) = (out_shape[2], out_shape[3]);
    let prm = ResizeParams {
        planes: (x.shape[0] * x.shape[1]) as u32,
        ih: x.shape[2] as u32,
        iw: x.shape[3] as u32,
        oh: oh as u32,
        ow: ow as u32,
        bilinear: (mode == ResizeMode::Bilinear) as u32,
        scale_h: x.shape[2] as f32 / oh as f32,
        scale_w: x.shape[3] as f32 / ow as f32,
    };
    b.run(
        (Shader::Upsample, "resize"),
        &[(X, x.buffer()), (Y, out.buffer())],
        bytemuck::bytes_of(&prm),
        groups(out.len()),
    )?;
    Ok(out)
}
