//! `shaders/window_attention.wgsl`: Swin's fused shifted-window attention, one workgroup per
//! (image, window, head, block of 64 queries).

use crate::backend::gpu::params::{bindings, params};
use crate::backend::gpu::pipelines::Shader;
use crate::backend::gpu::{GpuBackend, GpuTensor};
use crate::core::error::{Error, Result};
use crate::core::shapes::{WindowAttention, WindowGeometry};

params! {
    /// `window_attention.wgsl`'s `Params`.
    pub struct WindowAttentionParams {
        pub batch: u32,
        pub h: u32,
        pub w: u32,
        pub c: u32,
        pub heads: u32,
        pub hd: u32,
        pub wh: u32,
        pub ww: u32,
        pub pad_h: u32,
        pub pad_w: u32,
        pub shift_h: u32,
        pub shift_w: u32,
        pub masked: u32,
        pub n: u32,
        pub windows_x: u32,
        pub windows_y: u32,
        pub qblocks: u32,
        pub scale: f32,
        pub _pad0: u32,
        pub _pad1: u32,
    }
}

bindings! { QKV = 0, QKV_BIAS = 1, REL_BIAS = 2, OUT = 3 }

/// Window attention of the checked geometry `g`; head dimensions up to the kernel's 64.
pub fn window_attention(
    b: &GpuBackend,
    qkv: &GpuTensor,
    qkv_bias: &GpuTensor,
    rel_bias: &GpuTensor,
    p: &WindowAttention,
    g: &WindowGeometry,
) -> Result<GpuTensor> {
    let hd = g.channels / p.heads;
    if hd > 64 {
        return Err(Error::shape("window_attention", format!("head dimension {hd} above the kernel's 64")));
    }
    let out = b.alloc(&[g.batch, g.h, g.w, g.channels])?;
    let n = p.window.0 * p.window.1;
    let prm = WindowAttentionParams {
        batch: g.batch as u32,
        h: g.h as u32,
        w: g.w as u32,
        c: g.channels as u32,
        heads: p.heads as u32,
        hd: hd as u32,
        wh: p.window.0 as u32,
        ww: p.window.1 as u32,
        pad_h: g.pad_h as u32,
        pad_w: g.pad_w as u32,
        shift_h: g.shift.0 as u32,
        shift_w: g.shift.1 as u32,
        masked: g.masked() as u32,
        n: n as u32,
        windows_x: (g.pad_w / p.window.1) as u32,
        windows_y: (g.pad_h / p.window.0) as u32,
        qblocks: n.div_ceil(64) as u32,
        scale: (hd as f32).powf(-0.5),
        ..Default::default()
    };
    let wgs = (g.batch * (g.pad_h / p.window.0) * (g.pad_w / p.window.1) * p.heads * n.div_ceil(64)) as u64;
    b.run(
        (Shader::WindowAttention, "window_attention"),
        &[(QKV, qkv.buffer()), (QKV_BIAS, qkv_bias.buffer()), (REL_BIAS, rel_bias.buffer()), (OUT, out.buffer())],
        bytemuck::bytes_of(&prm),
        if out.is_empty() { 0 } else { wgs },
    )?;
    Ok(out)
}
