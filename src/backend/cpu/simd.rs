//! The x86-64 vector types of the CPU backend's register-tiled kernels (`direct_conv`, `gemm`):
//! one trait over AVX-512 and AVX2 vectors, so that each kernel is written once and compiled per
//! instruction set. Inlined into `#[target_feature]` functions. The activations are the scalar
//! formulas of `cpu/activation.rs` ([`super::activation::activate`]) operation for operation (no fused multiply-adds),
//! so a vector lane gives the same bits as the scalar path.

use crate::core::shapes::Activation;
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
    /// Every lane `x`.
    unsafe fn set(x: f32) -> Self;
    unsafe fn sub(self, a: Self) -> Self;
    unsafe fn mul(self, a: Self) -> Self;
    unsafe fn div(self, a: Self) -> Self;
    unsafe fn min(self, a: Self) -> Self;
    unsafe fn max(self, a: Self) -> Self;
    unsafe fn abs(self) -> Self;
    /// `2^n` for lanes holding integers `n` in [-126, 127].
    unsafe fn pow2(self) -> Self;
    /// Per lane: `x` where `self < a`, else `y`.
    unsafe fn select_lt(self, a: Self, x: Self, y: Self) -> Self;

    /// The polynomial `c[0] + self * (c[1] + self * (c[2] + ...))`, unfused, as the scalar
    /// formulas write it.
    #[inline(always)]
    unsafe fn horner(self, c: &[f32]) -> Self {
        let (last, rest) = c.split_last().expect("a polynomial has a coefficient");
        rest.iter().rev().fold(Self::set(*last), |q, &a| Self::set(a).add(self.mul(q)))
    }

    /// [`super::activation::exp_f32`] per lane.
    #[inline(always)]
    unsafe fn exp(self) -> Self {
        const ROUND: f32 = 12_582_912.0;
        let x = self.max(Self::set(-87.0)).min(Self::set(88.7));
        let n = x.mul(Self::set(std::f32::consts::LOG2_E)).add(Self::set(ROUND)).sub(Self::set(ROUND));
        let r = x.sub(n.mul(Self::set(0.693_145_75))).sub(n.mul(Self::set(1.428_606_8e-6)));
        let p = r.horner(&[1.0, 1.0, 0.5, 0.166_666_67, 0.041_666_668, 0.008_333_334, 0.001_388_889]);
        n.pow2().mul(p)
    }

    /// [`super::activation::gelu`] per lane (erfc by the same Numerical Recipes formula).
    #[inline(always)]
    unsafe fn gelu(self) -> Self {
        let z = self.abs().mul(Self::set(std::f32::consts::FRAC_1_SQRT_2));
        let t = Self::set(1.0).div(Self::set(1.0).add(Self::set(0.5).mul(z)));
        let p = t.horner(&[
            -1.265_512_2,
            1.000_023_7,
            0.374_091_96,
            0.096_784_18,
            -0.186_288_06,
            0.278_868_07,
            -1.135_204,
            1.488_515_9,
            -0.822_152_2,
            0.170_872_77,
        ]);
        let e = t.mul(p.sub(z.mul(z)).exp());
        let c = z.select_lt(Self::set(9.0), e, Self::zero());
        let phi2 = self.select_lt(Self::zero(), c, Self::set(2.0).sub(c));
        Self::set(0.5).mul(self).mul(phi2)
    }

    /// [`super::activation::activate`] per lane.
    #[inline(always)]
    unsafe fn activate(self, act: Activation) -> Self {
        match act {
            Activation::None => self,
            Activation::Relu => self.relu(),
            Activation::Gelu => self.gelu(),
            Activation::Sigmoid => Self::set(1.0).div(Self::set(1.0).add(self.mul(Self::set(-1.0)).exp())),
        }
    }
    /// The first `n` lanes from `p`, `step` floats apart (contiguous for step 1), zeros after.
    #[inline(always)]
    unsafe fn load_strided(p: *const f32, n: usize, step: usize) -> Self {
        if step == 1 {
            return Self::load_first(p, n);
        }
        let mut lanes = [0.0f32; 16];
        for (i, v) in lanes.iter_mut().take(n).enumerate() {
            *v = *p.add(i * step);
        }
        Self::load_first(lanes.as_ptr(), n)
    }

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
    unsafe fn set(x: f32) -> Self {
        Zmm(_mm512_set1_ps(x))
    }
    #[inline(always)]
    unsafe fn sub(self, a: Self) -> Self {
        Zmm(_mm512_sub_ps(self.0, a.0))
    }
    #[inline(always)]
    unsafe fn mul(self, a: Self) -> Self {
        Zmm(_mm512_mul_ps(self.0, a.0))
    }
    #[inline(always)]
    unsafe fn div(self, a: Self) -> Self {
        Zmm(_mm512_div_ps(self.0, a.0))
    }
    #[inline(always)]
    unsafe fn min(self, a: Self) -> Self {
        Zmm(_mm512_min_ps(self.0, a.0))
    }
    #[inline(always)]
    unsafe fn max(self, a: Self) -> Self {
        Zmm(_mm512_max_ps(self.0, a.0))
    }
    #[inline(always)]
    unsafe fn abs(self) -> Self {
        Zmm(_mm512_abs_ps(self.0))
    }
    #[inline(always)]
    unsafe fn pow2(self) -> Self {
        let n = _mm512_add_epi32(_mm512_cvttps_epi32(self.0), _mm512_set1_epi32(127));
        Zmm(_mm512_castsi512_ps(_mm512_slli_epi32::<23>(n)))
    }
    #[inline(always)]
    unsafe fn select_lt(self, a: Self, x: Self, y: Self) -> Self {
        Zmm(_mm512_mask_blend_ps(_mm512_cmp_ps_mask::<_CMP_LT_OQ>(self.0, a.0), y.0, x.0))
    }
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
    unsafe fn set(x: f32) -> Self {
        Ymm(_mm256_set1_ps(x))
    }
    #[inline(always)]
    unsafe fn sub(self, a: Self) -> Self {
        Ymm(_mm256_sub_ps(self.0, a.0))
    }
    #[inline(always)]
    unsafe fn mul(self, a: Self) -> Self {
        Ymm(_mm256_mul_ps(self.0, a.0))
    }
    #[inline(always)]
    unsafe fn div(self, a: Self) -> Self {
        Ymm(_mm256_div_ps(self.0, a.0))
    }
    #[inline(always)]
    unsafe fn min(self, a: Self) -> Self {
        Ymm(_mm256_min_ps(self.0, a.0))
    }
    #[inline(always)]
    unsafe fn max(self, a: Self) -> Self {
        Ymm(_mm256_max_ps(self.0, a.0))
    }
    #[inline(always)]
    unsafe fn abs(self) -> Self {
        Ymm(_mm256_and_ps(self.0, _mm256_castsi256_ps(_mm256_set1_epi32(i32::MAX))))
    }
    #[inline(always)]
    unsafe fn pow2(self) -> Self {
        let n = _mm256_add_epi32(_mm256_cvttps_epi32(self.0), _mm256_set1_epi32(127));
        Ymm(_mm256_castsi256_ps(_mm256_slli_epi32::<23>(n)))
    }
    #[inline(always)]
    unsafe fn select_lt(self, a: Self, x: Self, y: Self) -> Self {
        Ymm(_mm256_blendv_ps(y.0, x.0, _mm256_cmp_ps::<_CMP_LT_OQ>(self.0, a.0)))
    }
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
