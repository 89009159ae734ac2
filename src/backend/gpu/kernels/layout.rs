//! `shaders/layout.wgsl`: strided copies (concatenation, permutation, slicing), constant padding
//! and row gathers.

use crate::backend::gpu::params::{bindings, params, slots};
use crate::backend::gpu::pipelines::Shader;
use crate::backend::gpu::{groups, GpuBackend, GpuTensor};
use crate::core::error::Result;
use crate::core::shapes::SliceAxis;
use crate::core::tensor::contiguous_strides;

params! {
    /// `layout.wgsl`'s `Params`.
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
}

bindings! { SRC = 0, DST = 1, ROWS = 3 }

/// Copies the `dims`-shaped strided view of `src` into a strided view of `dst`.
#[allow(clippy::too_many_arguments)]
fn strided_copy(
    b: &GpuBackend,
    src: &GpuTensor,
    src_offset: usize,
    src_strides: &[usize],
    dst: &GpuTensor,
    dst_offset: usize,
    dst_strides: &[usize],
    dims: &[usize],
) -> Result<()> {
    let n: usize = dims.iter().product();
    let p = LayoutParams {
        n: n as u32,
        rank: dims.len() as u32,
        src_offset: src_offset as u32,
        dst_offset: dst_offset as u32,
        dims: slots("strided_copy", dims)?,
        src_strides: slots("strided_copy", src_strides)?,
        dst_strides: slots("strided_copy", dst_strides)?,
        ..Default::default()
    };
    b.run(
        (Shader::Layout, "strided_copy"),
        &[(SRC, src.buffer()), (DST, dst.buffer())],
        bytemuck::bytes_of(&p),
        groups(n),
    )
}

/// Concatenation along `dim` into the checked `out_shape`: one strided copy per input.
pub fn concat(b: &GpuBackend, xs: &[&GpuTensor], dim: usize, out_shape: &[usize]) -> Result<GpuTensor> {
    let out = b.alloc(out_shape)?;
    let out_strides = contiguous_strides(out_shape);
    let mut start = 0;
    for t in xs {
        strided_copy(b, t, 0, &contiguous_strides(&t.shape), &out, start * out_strides[dim], &out_strides, &t.shape)?;
        start += t.shape[dim];
    }
    Ok(out)
}

/// Axis permutation into the checked `out_shape`.
pub fn permute(b: &GpuBackend, x: &GpuTensor, dims: &[usize], out_shape: &[usize]) -> Result<GpuTensor> {
    let out = b.alloc(out_shape)?;
    let in_strides = contiguous_strides(&x.shape);
    let src_strides: Vec<usize> = dims.iter().map(|&d| in_strides[d]).collect();
    strided_copy(b, x, 0, &src_strides, &out, 0, &contiguous_strides(out_shape), out_shape)?;
    Ok(out)
}

/// A strided slice along one axis into the checked `out_shape`.
pub fn slice(b: &GpuBackend, x: &GpuTensor, s: SliceAxis, out_shape: &[usize]) -> Result<GpuTensor> {
    let out = b.alloc(out_shape)?;
    let mut src_strides = contiguous_strides(&x.shape);
    let offset = s.start * src_strides[s.dim];
    src_strides[s.dim] *= s.step;
    strided_copy(b, x, offset, &src_strides, &out, 0, &contiguous_strides(out_shape), out_shape)?;
    Ok(out)
}

/// Constant padding into the checked `out_shape`.
pub fn pad(
    b: &GpuBackend,
    x: &GpuTensor,
    pads: &[(usize, usize)],
    value: f32,
    out_shape: &[usize],
) -> Result<GpuTensor> {
    let out = b.alloc(out_shape)?;
    let before: Vec<usize> = pads.iter().map(|p| p.0).collect();
    let after: Vec<usize> = pads.iter().map(|p| p.1).collect();
    let prm = LayoutParams {
        n: out.len() as u32,
        rank: out_shape.len() as u32,
        dims: slots("pad", out_shape)?,
        src_strides: slots("pad", &contiguous_strides(&x.shape))?,
        pad_before: slots("pad", &before)?,
        pad_after: slots("pad", &after)?,
        value,
        ..Default::default()
    };
    b.run(
        (Shader::Layout, "pad"),
        &[(SRC, x.buffer()), (DST, out.buffer())],
        bytemuck::bytes_of(&prm),
        groups(out.len()),
    )?;
    Ok(out)
}

/// Rows of `x` in the order of `rows` into the checked `shape`.
pub fn gather_rows(b: &GpuBackend, x: &GpuTensor, rows: &GpuTensor, shape: &[usize]) -> Result<GpuTensor> {
    let out = b.alloc(shape)?;
    let per: usize = x.shape[1..].iter().product();
    let prm = LayoutParams { n: out.len() as u32, src_offset: per as u32, ..Default::default() };
    b.run(
        (Shader::Layout, "gather_rows"),
        &[(SRC, x.buffer()), (DST, out.buffer()), (ROWS, rows.buffer())],
        bytemuck::bytes_of(&prm),
        groups(out.len()),
    )?;
    Ok(out)
}
