//! `shaders/roi_align.wgsl`: torchvision's `roi_align`, one invocation per output value.

use crate::backend::gpu::params::{bindings, params};
use crate::backend::gpu::pipelines::Shader;
use crate::backend::gpu::{groups, GpuBackend, GpuTensor};
use crate::core::error::Result;
use crate::core::shapes::RoiAlign;

params! {
    /// `roi_align.wgsl`'s `Params`.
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
}

bindings! { X = 0, ROIS = 1, Y = 2 }

/// `roi_align` of `rois` over `x` into the checked `out_shape`.
pub fn roi_align(
    b: &GpuBackend,
    x: &GpuTensor,
    rois: &GpuTensor,
    p: &RoiAlign,
    out_shape: [usize; 4],
) -> Result<GpuTensor> {
    let out = b.alloc(&out_shape)?;
    let prm = RoiAlignParams {
        k: out_shape[0] as u32,
        c: out_shape[1] as u32,
        h: x.shape[2] as u32,
        w: x.shape[3] as u32,
        oh: p.output.0 as u32,
        ow: p.output.1 as u32,
        sampling: p.sampling_ratio as u32,
        aligned: p.aligned as u32,
        spatial_scale: p.spatial_scale,
        batch: x.shape[0] as u32,
        ..Default::default()
    };
    b.run(
        (Shader::RoiAlign, "roi_align"),
        &[(X, x.buffer()), (ROIS, rois.buffer()), (Y, out.buffer())],
        bytemuck::bytes_of(&prm),
        groups(out.len()),
    )?;
    Ok(out)
}
