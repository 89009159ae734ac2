//! The output side of the CPU kernels: the pointer that parallel tasks writing disjoint blocks
//! share, and the bias / residual / activation epilogue of the convolutions.

use super::activation::activate_in_place;
use crate::core::shapes::Activation;
use rayon::prelude::*;

/// An output pointer shared by tasks that write disjoint blocks of it.
#[derive(Clone, Copy)]
pub struct SharedOut(pub(super) *mut f32);

// SAFETY: every task writes a block no other task touches (see the call sites).
unsafe impl Send for SharedOut {}
unsafe impl Sync for SharedOut {}

impl SharedOut {
    /// Wraps `out`.
    pub fn new(out: &mut [f32]) -> Self {
        SharedOut(out.as_mut_ptr())
    }

    /// Wraps the allocation at `p` (e.g. a vector's spare capacity).
    pub fn from_ptr(p: *mut f32) -> Self {
        SharedOut(p)
    }

    /// The pointer `offset` floats in.
    ///
    /// # Safety
    /// `offset` must be inside the wrapped slice.
    pub unsafe fn at(self, offset: usize) -> *mut f32 {
        self.0.add(offset)
    }
}

/// Bias, residual and activation applied to a convolution's output.
#[derive(Clone, Copy)]
pub struct Epilogue<'a> {
    /// Per output channel.
    pub bias: Option<&'a [f32]>,
    /// Shaped as the output.
    pub residual: Option<&'a [f32]>,
    /// Applied last.
    pub act: Activation,
}

impl Epilogue<'_> {
    /// Whether it changes nothing.
    pub fn is_identity(&self) -> bool {
        self.bias.is_none() && self.residual.is_none() && self.act == Activation::None
    }

    /// Applies it in place over `[N, C, H*W]` planes.
    pub fn apply(&self, out: &mut [f32], npix: usize, cout: usize) {
        if self.is_identity() {
            return;
        }
        out.par_chunks_mut(npix.max(1)).enumerate().for_each(|(plane, vals)| {
            let bv = self.bias.map_or(0.0, |b| b[plane % cout]);
            match self.residual {
                Some(r) => vals.iter_mut().zip(&r[plane * npix..(plane + 1) * npix]).for_each(|(v, r)| *v += bv + r),
                None if bv != 0.0 => vals.iter_mut().for_each(|v| *v += bv),
                None => {}
            }
            activate_in_place(vals, self.act);
        });
    }
}
