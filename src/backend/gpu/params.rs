//! How a kernel family (`gpu/kernels/<family>.rs`) declares what its WGSL file expects: its
//! uniform block (`params!`, laid out exactly as the WGSL `Params` struct: 16-byte multiples,
//! `[u32; 8]` is WGSL's `array<vec4<u32>, 2>`) and its storage bindings (`bindings!`). The tests
//! of `gpu/kernels/mod.rs` compare both with the WGSL as naga reflects it.

use crate::core::error::{Error, Result};

/// Declares a kernel's uniform block: `#[repr(C)]`, `Pod`, and (in tests) its field names and
/// byte offsets, which `kernels::tests::every_params_struct_is_laid_out_as_its_wgsl_struct`
/// compares with the WGSL `Params` struct of its shader.
macro_rules! params {
    ($(#[$meta:meta])* pub struct $name:ident { $(pub $field:ident: $ty:ty,)* }) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
        pub struct $name {
            $(pub $field: $ty,)*
        }

        #[cfg(test)]
        impl $name {
            /// Field names and byte offsets.
            pub(crate) const LAYOUT: &'static [(&'static str, usize)] =
                &[$((stringify!($field), std::mem::offset_of!($name, $field)),)*];
        }
    };
}
pub(crate) use params;

/// Declares a kernel file's storage bindings as constants named after its WGSL variables
/// (upper case), and (in tests) the list `BINDINGS` that
/// `kernels::tests::every_binding_is_the_wgsl_variable_of_its_name` compares with the WGSL.
macro_rules! bindings {
    ($($name:ident = $slot:literal),* $(,)?) => {
        $(const $name: u32 = $slot;)*

        /// (WGSL variable, upper case; binding) of each storage buffer.
        #[cfg(test)]
        pub(crate) const BINDINGS: &[(&str, u32)] = &[$((stringify!($name), $slot)),*];
    };
}
pub(crate) use bindings;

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
