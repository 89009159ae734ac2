//! The x86-64 vector types of the CPU backend's register-tiled kernels (`direct_conv`, `gemm`):
//! one trait over AVX-512 and AVX2 vectors, so that each kernel is written once and compiled per
//! instruction set. Inlined into `#[target_feature]` functions.

use std::arch::x86_64::*;

/// The vector operations the register tiles need, over 16 (AVX-512) or 8 (AVX2) f32 lanes.
/// Every method is `unsafe`: the CPU must support the type's instructions, and pointers must be
/// valid for the lanes they touch.
pub trait Vector: Copy {
    const LANES: usize;
    unsafe fn zero() -> Self;
    unsafe fn load(p: *const f32) -> Self;
    unsafe fn splat(p: *const f32) -> Self;
    /// `self + a * b`.
    unsafe fn fma(self, a: Self, b: Self) -> Self;
    unsafe fn add(self, a: Self) -> Self;
    unsafe fn relu(self) -> Self;
    /// The first `n` lanes from `p`, zeros after.
    unsafe fn load_first(p: *const f32, n: usize) -> Self;
    /// Stores the first `n` lanes contiguously.
    unsafe fn store(self, p: *mut f32, n: usize);
    /// Stores the first `n` lanes `step` floats apart (contiguously for step 1).
    #[inline(always)]
    unsafe fn store_strided(self, p: *mut f32, n: usize, step: usize) {
        if step == 1 {
            return self.store(p, n);
        }
        let mut lanes = [0.0f32; 16];
        self.store(lanes.as_mut_ptr(), Self::LANES);
        for (i, v) in lanes.iter().take(n).enumerate() {
            *p.add(i * step) = *v;
        }
    }
}

/// 16 lanes in a zmm register.
#[derive(Clone, Copy)]
pub struct Zmm(__m512);

impl Vector for Zmm {
    const LANES: usize = 16;
    #[inline(always)]
    unsafe fn zero() -> Self {
        Zmm(_mm512_setzero_ps())
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self {
        Zmm(_mm512_loadu_ps(p))
    }
    #[inline(always)]
    unsafe fn splat(p: *const f32) -> Self {
        Zmm(_mm512_set1_ps(*p))
    }
    #[inline(always)]
    unsafe fn fma(self, a: Self, b: Self) -> Self {
        Zmm(_mm512_fmadd_ps(a.0, b.0, self.0))
    }
    #[inline(always)]
    unsafe fn add(self, a: Self) -> Self {
        Zmm(_mm512_add_ps(self.0, a.0))
    }
    #[inline(always)]
    unsafe fn relu(self) -> Self {
        Zmm(_mm512_max_ps(self.0, _mm512_setzero_ps()))
    }
    #[inline(always)]
    unsafe fn load_first(p: *const f32, n: usize) -> Self {
        Zmm(_mm512_maskz_loadu_ps(((1u32 << n) - 1) as __mmask16, p))
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f32, n: usize) {
        if n == 16 {
            _mm512_storeu_ps(p, self.0)
        } else {
            _mm512_mask_storeu_ps(p, ((1u32 << n) - 1) as __mmask16, self.0)
        }
    }
}

/// 8 lanes in a ymm register.
#[derive(Clone, Copy)]
pub struct Ymm(__m256);

impl Vector for Ymm {
    const LANES: usize = 8;
    #[inline(always)]
    unsafe fn zero() -> Self {
        Ymm(_mm256_setzero_ps())
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self {
        Ymm(_mm256_loadu_ps(p))
    }
    #[inline(always)]
    unsafe fn splat(p: *const f32) -> Self {
        Ymm(_mm256_broadcast_ss(&*p))
    }
    #[inline(always)]
    unsafe fn fma(self, a: Self, b: Self) -> Self {
        Ymm(_mm256_fmadd_ps(a.0, b.0, self.0))
    }
    #[inline(always)]
    unsafe fn add(self, a: Self) -> Self {
        Ymm(_mm256_add_ps(self.0, a.0))
    }
    #[inline(always)]
    unsafe fn relu(self) -> Self {
        Ymm(_mm256_max_ps(self.0, _mm256_setzero_ps()))
    }
    #[inline(always)]
    unsafe fn load_first(p: *const f32, n: usize) -> Self {
        if n == 8 {
            return Self::load(p);
        }
        let mut lanes = [0.0f32; 8];
        std::ptr::copy_nonoverlapping(p, lanes.as_mut_ptr(), n);
        Self::load(lanes.as_ptr())
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f32, n: usize) {
        if n == 8 {
            _mm256_storeu_ps(p, self.0)
        } else {
            let mut lanes = [0.0f32; 8];
            _mm256_storeu_ps(lanes.as_mut_ptr(), self.0);
            std::ptr::copy_nonoverlapping(lanes.as_ptr(), p, n);
        }
    }
}
