//! `shaders/norm.wgsl`: the folded batch norm (a per-channel affine) and layer norm.

use crate::backend::gpu::params::{bindings, params};
use crate::backend::gpu::pipelines::Shader;
use crate::backend::gpu::{groups, GpuBackend, GpuTensor};
use crate::core::error::Result;

params! {
    /// `norm.wgsl`'s `Params`.
    pub struct NormParams {
        pub rows: u32,
        pub cols: u32,
        pub inner: u32,
        pub eps: f32,
    }
}

bindings! { X = 0, GAMMA = 1, BETA = 2, Y = 3 }

/// `x * scale[c] + shift[c]` over axis 1 (`c` channels).
pub fn batch_norm(b: &GpuBackend, x: &GpuTensor, scale: &GpuTensor, shift: &GpuTensor, c: usize) -> Result<GpuTensor> {
    let out = b.alloc(&x.shape)?;
    let prm = NormParams {
        rows: x.len() as u32,
        cols: c as u32,
        inner: x.shape[2..].iter().product::<usize>() as u32,
        eps: 0.0,
    };
    b.run(
        (Shader::Norm, "batch_norm"),
        &[(X, x.buffer()), (GAMMA, scale.buffer()), (BETA, shift.buffer()), (Y, out.buffer())],
        bytemuck::bytes_of(&prm),
        groups(x.len()),
    )?;
    Ok(out)
}

/// Layer norm over the last axis of `c` values, one workgroup per row.
pub fn layer_norm(
    b: &GpuBackend,
    x: &GpuTensor,
    gamma: &GpuTensor,
    beta: &GpuTensor,
    eps: f32,
    c: usize,
) -> Result<GpuTensor> {
    let out = b.alloc(&x.shape)?;
    let rows = x.len().checked_div(c).unwrap_or(0);
    let prm = NormParams { rows: rows as u32, cols: c as u32, inner: 1, eps };
    b.run(
        (Shader::Norm, "layer_norm"),
        &[(X, x.buffer()), (GAMMA, gamma.buffer()), (BETA, beta.buffer()), (Y, out.buffer())],
        bytemuck::bytes_of(&prm),
        rows as u64,
    )?;
    Ok(out)
}
