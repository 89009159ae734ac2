//! `shaders/matmul.wgsl`: the tiled batched matmul (64 x 64 output tiles) with bias and a fused
//! activation.

use crate::backend::gpu::params::{bindings, params, quad};
use crate::backend::gpu::pipelines::{Kernel, Shader};
use crate::backend::gpu::{GpuBackend, GpuTensor};
use crate::core::error::{Error, Result};
use crate::core::shapes::{Activation, MatmulShape};

params! {
    /// `matmul.wgsl`'s `Params`.
    pub struct MatmulParams {
        pub m: u32,
        pub n: u32,
        pub k: u32,
        pub tiles_m: u32,
        pub tiles_n: u32,
        pub batch: u32,
        pub batch_rank: u32,
        pub _pad0: u32,
        pub batch_dims: [u32; 4],
        pub a_strides: [u32; 4],
        pub b_strides: [u32; 4],
    }
}

bindings! { A = 0, B = 1, BIAS = 2, C = 3 }

/// `x @ y` (or `x @ yᵀ`) of the checked layout `s`; at most 4 batch dimensions.
pub fn matmul(
    b: &GpuBackend,
    x: &GpuTensor,
    y: &GpuTensor,
    bias: Option<&GpuTensor>,
    transpose_b: bool,
    act: Activation,
    s: &MatmulShape,
) -> Result<GpuTensor> {
    if s.batch_shape.len() > 4 {
        return Err(Error::shape("matmul", format!("at most 4 batch dimensions on the GPU, got {:?}", s.batch_shape)));
    }
    let out = b.alloc(&s.out)?;
    let (tiles_m, tiles_n) = (s.m.div_ceil(64), s.n.div_ceil(64));
    let prm = MatmulParams {
        m: s.m as u32,
        n: s.n as u32,
        k: s.k as u32,
        tiles_m: tiles_m as u32,
        tiles_n: tiles_n as u32,
        batch: s.batch as u32,
        batch_rank: s.batch_shape.len() as u32,
        batch_dims: quad(&s.batch_shape),
        a_strides: quad(&s.a_strides),
        b_strides: quad(&s.b_strides),
        ..Default::default()
    };
    b.run(
        Kernel::new(Shader::Matmul, "matmul")
            .with("ACT", act.code())
            .with("HAS_BIAS", bias.is_some() as u32)
            .with("B_TRANS", transpose_b as u32),
        &[(A, x.buffer()), (B, y.buffer()), (BIAS, b.or_placeholder(bias)), (C, out.buffer())],
        bytemuck::bytes_of(&prm),
        if out.is_empty() { 0 } else { (tiles_m * tiles_n * s.batch) as u64 },
    )?;
    Ok(out)
}
