//! `shaders/softmax.wgsl`: softmax over the last axis, one workgroup per row.

use crate::backend::gpu::params::{bindings, params};
use crate::backend::gpu::pipelines::Shader;
use crate::backend::gpu::{GpuBackend, GpuTensor};
use crate::core::error::Result;

params! {
    /// `softmax.wgsl`'s `Params`.
    pub struct SoftmaxParams {
        pub rows: u32,
        pub cols: u32,
        pub _pad0: u32,
        pub _pad1: u32,
    }
}

bindings! { X = 0, Y = 1 }

/// Softmax over rows of `c` values.
pub fn softmax(b: &GpuBackend, x: &GpuTensor, c: usize) -> Result<GpuTensor> {
    let out = b.alloc(&x.shape)?;
    let rows = x.len().checked_div(c).unwrap_or(0);
    let prm = SoftmaxParams { rows: rows as u32, cols: c as u32, ..Default::default() };
    b.run((Shader::Softmax, "softmax"), &[(X, x.buffer()), (Y, out.buffer())], bytemuck::bytes_of(&prm), rows as u64)?;
    Ok(out)
}
