//! `shaders/elementwise.wgsl`: activations and broadcasting binary operations.

use crate::backend::gpu::params::{bindings, params, slots};
use crate::backend::gpu::pipelines::Shader;
use crate::backend::gpu::{groups, GpuBackend, GpuTensor};
use crate::core::error::Result;
use crate::core::shapes::{self, Activation, BinaryOp};

params! {
    /// `elementwise.wgsl`'s `Params`.
    pub struct ElementwiseParams {
        pub n: u32,
        pub op: u32,
        pub rank: u32,
        pub _pad: u32,
        pub dims: [u32; 8],
        pub a_strides: [u32; 8],
        pub b_strides: [u32; 8],
    }
}

bindings! { A = 0, B = 1, OUT = 2 }

/// An elementwise activation.
pub fn activation(b: &GpuBackend, x: &GpuTensor, act: Activation) -> Result<GpuTensor> {
    let out = b.alloc(&x.shape)?;
    let prm = ElementwiseParams { n: x.len() as u32, op: act.code(), ..Default::default() };
    b.run(
        (Shader::Elementwise, "unary"),
        &[(A, x.buffer()), (OUT, out.buffer())],
        bytemuck::bytes_of(&prm),
        groups(x.len()),
    )?;
    Ok(out)
}

/// `x op y` broadcast to `shape`.
pub fn binary(b: &GpuBackend, x: &GpuTensor, y: &GpuTensor, op: BinaryOp, shape: &[usize]) -> Result<GpuTensor> {
    let out = b.alloc(shape)?;
    let prm = ElementwiseParams {
        n: out.len() as u32,
        op: op.code(),
        rank: shape.len() as u32,
        _pad: 0,
        dims: slots("binary", shape)?,
        a_strides: slots("binary", &shapes::broadcast_strides(&x.shape, shape))?,
        b_strides: slots("binary", &shapes::broadcast_strides(&y.shape, shape))?,
    };
    b.run(
        (Shader::Elementwise, "binary"),
        &[(A, x.buffer()), (B, y.buffer()), (OUT, out.buffer())],
        bytemuck::bytes_of(&prm),
        groups(out.len()),
    )?;
    Ok(out)
}
