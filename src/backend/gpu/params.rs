//! Uniform parameter blocks of the kernels, laid out exactly as the WGSL `Params` structs
//! (16-byte multiples; `[u32; 8]` is WGSL's `array<vec4<u32>, 2>`).

use crate::core::error::{Error, Result};
use bytemuck::{Pod, Zeroable};

/// Declares a kernel's uniform block: `#[repr(C)]`, `Pod`, and (in tests) its field names and
/// byte offsets, which `tests::every_params_struct_is_laid_out_as_its_wgsl_struct` compares with
/// the WGSL `Params` struct of its shader (reflected by naga).
macro_rules! params {
    ($(#[$meta:meta])* pub struct $name:ident { $(pub $field:ident: $ty:ty,)* }) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Clone, Copy, Default, Pod, Zeroable)]
        pub struct $name {
            $(pub $field: $ty,)*
        }

        #[cfg(test)]
        impl $name {
            /// Field names and byte offsets.
            const LAYOUT: &'static [(&'static str, usize)] = &[$((stringify!($field), std::mem::offset_of!($name, $field)),)*];
        }
    };
}

/// Packs up to 8 values into the kernels' 8-slot arrays.
pub fn slots(op: &'static str, v: &[usize]) -> Result<[u32; 8]> {
    if v.len() > 8 {
        return Err(Error::shape(op, format!("at most 8 dimensions on the GPU, got {}", v.len())));
    }
    let mut out = [0u32; 8];
    for (o, &x) in out.iter_mut().zip(v) {
        *o = x as u32;
    }
    Ok(out)
}

/// Packs up to 4 values into a `vec4<u32>`.
pub fn quad(v: &[usize]) -> [u32; 4] {
    let mut out = [0u32; 4];
    for (o, &x) in out.iter_mut().zip(v) {
        *o = x as u32;
    }
    out
}

params! {
    /// `elementwise.wgsl`.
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

params! {
    /// `matmul.wgsl`.
    pub struct MatmulParams {
        pub m: u32,
        pub n: u32,
        pub k: u32,
        pub tiles_m: u32,
        pub tiles_n: u32,
        pub batch: u32,
        pub act: u32,
        pub has_bias: u32,
        pub b_trans: u32,
        pub batch_rank: u32,
        pub _pad0: u32,
        pub _pad1: u32,
        pub batch_dims: [u32; 4],
        pub a_strides: [u32; 4],
        pub b_strides: [u32; 4],
    }
}

params! {
    /// `conv.wgsl`.
    pub struct ConvParams {
        pub cin: u32,
        pub ih: u32,
        pub iw: u32,
        pub cout: u32,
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
        pub groups: u32,
        pub batch: u32,
        pub tiles_m: u32,
        pub tiles_n: u32,
        pub act: u32,
        pub has_bias: u32,
        pub has_residual: u32,
        pub transposed: u32,
        pub _pad1: u32,
        pub _pad2: u32,
    }
}

params! {
    /// `norm.wgsl`.
    pub struct NormParams {
        pub rows: u32,
        pub cols: u32,
        pub inner: u32,
        pub eps: f32,
    }
}

params! {
    /// `softmax.wgsl`.
    pub struct SoftmaxParams {
        pub rows: u32,
        pub cols: u32,
        pub _pad0: u32,
        pub _pad1: u32,
    }
}

params! {
    /// `pool.wgsl`.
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

params! {
    /// `upsample.wgsl`.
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

params! {
    /// `layout.wgsl`.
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

params! {
    /// `window_attention.wgsl`.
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

params! {
    /// `roi_align.wgsl`.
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

params! {
    /// `mask_d.wgsl`.
    pub struct MaskDParams {
        pub k: u32,
        pub h: u32,
        pub w: u32,
        pub m: u32,
        pub s: u32,
        pub input_layout: u32,
        pub thresh: f32,
        pub _pad0: u32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::gpu::pipelines::Shader;
    use naga::TypeInner;

    /// The members (name, byte offset) and size of the `Params` struct of `shader`'s WGSL.
    fn wgsl_params(shader: Shader) -> (Vec<(String, usize)>, usize) {
        let module = naga::front::wgsl::parse_str(shader.source()).unwrap_or_else(|e| panic!("{shader:?}: {e}"));
        let params = module.types.iter().find(|(_, t)| t.name.as_deref() == Some("Params"));
        match params.map(|(_, t)| &t.inner) {
            Some(TypeInner::Struct { members, span }) => (
                members.iter().map(|m| (m.name.clone().unwrap_or_default(), m.offset as usize)).collect(),
                *span as usize,
            ),
            _ => panic!("{shader:?}: no struct Params"),
        }
    }

    #[test]
    fn every_params_struct_is_laid_out_as_its_wgsl_struct() {
        macro_rules! pairs {
            ($($shader:ident => $params:ty),* $(,)?) => {
                [$((Shader::$shader, stringify!($params), <$params>::LAYOUT, std::mem::size_of::<$params>())),*]
            };
        }
        let pairs = pairs![
            Elementwise => ElementwiseParams,
            Matmul => MatmulParams,
            Conv => ConvParams,
            Norm => NormParams,
            Softmax => SoftmaxParams,
            Pool => PoolParams,
            Upsample => ResizeParams,
            Layout => LayoutParams,
            WindowAttention => WindowAttentionParams,
            RoiAlign => RoiAlignParams,
            MaskD => MaskDParams,
        ];
        for (shader, name, layout, size) in pairs {
            let (members, span) = wgsl_params(shader);
            let ours: Vec<(String, usize)> = layout.iter().map(|(n, o)| (n.to_string(), *o)).collect();
            assert_eq!(ours, members, "{name} against the Params struct of {shader:?} (names, byte offsets)");
            assert_eq!(size, span, "{name}: {size} bytes, the WGSL struct {span}");
            println!("{name}: {} fields, {size} bytes, as in {shader:?}'s WGSL", ours.len());
        }
    }
}
