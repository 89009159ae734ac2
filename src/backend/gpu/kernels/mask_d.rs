//! `shaders/mask_d.wgsl`: every object's Mask-D grasp input from the segmentation's masks on the
//! device, in three passes (sample the crops, per-object statistics, normalise).

use crate::backend::gpu::params::{bindings, params};
use crate::backend::gpu::pipelines::Shader;
use crate::backend::gpu::{groups, GpuBackend, GpuTensor};
use crate::backend::kernels::MaskDDims;
use crate::core::error::Result;
use crate::core::shapes::MaskD;

params! {
    /// `mask_d.wgsl`'s `Params`.
    pub struct MaskDParams {
        pub k: u32,
        pub h: u32,
        pub w: u32,
        pub m: u32,
        pub s: u32,
        pub input_layout: u32,
        pub thresh: f32,
        pub mask_source: u32,
    }
}

bindings! { FRAME = 0, MASKS = 1, BOXES = 2, CROPS = 3, OUT = 4, STATS = 5 }

/// The `[K, 5, S, S]` Mask-D inputs of the checked sizes `(k, h, w, m)`.
pub fn mask_d(
    b: &GpuBackend,
    frame: &GpuTensor,
    masks: &GpuTensor,
    boxes: &GpuTensor,
    crops: &GpuTensor,
    p: &MaskD,
    (k, h, w, m): MaskDDims,
) -> Result<GpuTensor> {
    let out = b.alloc(&[k, 5, p.size, p.size])?;
    let stats = b.alloc(&[k, 2])?;
    let prm = MaskDParams {
        k: k as u32,
        h: h as u32,
        w: w as u32,
        m: m as u32,
        s: p.size as u32,
        input_layout: p.layout.code(),
        thresh: p.mask_thresh,
        mask_source: p.source.code(),
    };
    let bytes = bytemuck::bytes_of(&prm);
    let pixels = k * p.size * p.size;
    b.run(
        (Shader::MaskD, "sample"),
        &[
            (FRAME, frame.buffer()),
            (MASKS, masks.buffer()),
            (BOXES, boxes.buffer()),
            (CROPS, crops.buffer()),
            (OUT, out.buffer()),
        ],
        bytes,
        groups(pixels),
    )?;
    b.run((Shader::MaskD, "stats_pass"), &[(OUT, out.buffer()), (STATS, stats.buffer())], bytes, k as u64)?;
    b.run((Shader::MaskD, "normalize"), &[(OUT, out.buffer()), (STATS, stats.buffer())], bytes, groups(pixels))?;
    Ok(out)
}
