//! The activations on the CPU: `e^x`, PyTorch's exact GELU, ReLU and sigmoid, value by value and
//! in AVX-512 / AVX2 vectors with the same bits.

use super::isa;
#[cfg(target_arch = "x86_64")]
use super::simd;
use crate::core::shapes::Activation;

/// `e^x` in f32 without a library call, so that loops over it vectorise: round-to-nearest range
/// reduction by ln 2 (Cody-Waite, two constants) and a degree-6 Taylor polynomial on
/// [-ln2/2, ln2/2]; relative error below 2.5e-7. Arguments are clamped to [-87, 88.7] (the
/// result stays a normal float, 0 is never returned).
#[inline(always)]
pub fn exp_f32(x: f32) -> f32 {
    const ROUND: f32 = 12_582_912.0; // 1.5 * 2^23: adding and subtracting it rounds to an integer.
    let x = x.clamp(-87.0, 88.7);
    let n = (x * std::f32::consts::LOG2_E + ROUND) - ROUND;
    let r = x - n * 0.693_145_75 - n * 1.428_606_8e-6;
    let p = 1.0
        + r * (1.0 + r * (0.5 + r * (0.166_666_67 + r * (0.041_666_668 + r * (0.008_333_334 + r * 0.001_388_889)))));
    f32::from_bits(((n as i32 + 127) as u32) << 23) * p
}

/// `erfc(z)` for `z >= 0` with fractional error below 1.2e-7 (Numerical Recipes' erfcc, the
/// formula of `shaders/common.wgsl`), so that GELU keeps its relative accuracy in the far negative
/// tail too; 0 beyond z = 9 (erfc(9) < 5e-37).
#[inline(always)]
fn erfc_pos(z: f32) -> f32 {
    let t = 1.0 / (1.0 + 0.5 * z);
    let p = -1.265_512_2
        + t * (1.000_023_7
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_204 + t * (1.488_515_9 + t * (-0.822_152_2 + t * 0.170_872_77))))))));
    let e = t * exp_f32(-z * z + p);
    if z < 9.0 {
        e
    } else {
        0.0
    }
}

/// `x * Φ(x)` = `x/2 (1 + erf(x / √2))`, PyTorch's exact GELU.
#[inline(always)]
pub fn gelu(x: f32) -> f32 {
    let c = erfc_pos(x.abs() * std::f32::consts::FRAC_1_SQRT_2);
    0.5 * x * if x >= 0.0 { 2.0 - c } else { c }
}

/// One value through an activation.
#[inline(always)]
pub fn activate(x: f32, act: Activation) -> f32 {
    match act {
        Activation::None => x,
        Activation::Relu => x.max(0.0),
        Activation::Gelu => gelu(x),
        Activation::Sigmoid => 1.0 / (1.0 + exp_f32(-x)),
    }
}

/// Applies an activation to every value: in vectors of the widest instruction set the CPU has
/// (the same bits as [`activate`]), else value by value.
pub fn activate_in_place(v: &mut [f32], act: Activation) {
    if act == Activation::None {
        return;
    }
    match isa::best() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the instruction set was detected at run time.
        Some(isa::Isa::Avx512) => unsafe { activate_avx512(v, act) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Some(isa::Isa::Avx2) => unsafe { activate_avx2(v, act) },
        _ => v.iter_mut().for_each(|x| *x = activate(*x, act)),
    }
}

/// # Safety
/// The CPU supports AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn activate_avx512(v: &mut [f32], act: Activation) {
    activate_vectors::<simd::Zmm>(v, act)
}

/// # Safety
/// The CPU supports AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn activate_avx2(v: &mut [f32], act: Activation) {
    activate_vectors::<simd::Ymm>(v, act)
}

/// [`simd::Vector::activate`] over `v`, a vector at a time (a masked one for the tail).
///
/// # Safety
/// The CPU supports `V`'s instructions.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn activate_vectors<V: simd::Vector>(v: &mut [f32], act: Activation) {
    let mut chunks = v.chunks_exact_mut(V::LANES);
    for c in &mut chunks {
        V::load(c.as_ptr()).activate(act).store(c.as_mut_ptr(), V::LANES);
    }
    let rest = chunks.into_remainder();
    if !rest.is_empty() {
        V::load_first(rest.as_ptr(), rest.len()).activate(act).store(rest.as_mut_ptr(), rest.len());
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    /// The vector activations give the scalar formulas' bits on every instruction set this CPU
    /// has, over [-120, 120] (both clamps of exp, erfc's cut-off at z = 9, signed zeros) and on a
    /// length that leaves a masked tail.
    #[test]
    fn vector_activations_match_the_scalar_formulas() {
        let mut xs: Vec<f32> = (0..24_001).map(|i| (i as f32 - 12_000.0) * 0.01).collect();
        xs.extend([
            0.0,
            -0.0,
            9.0 * std::f32::consts::SQRT_2,
            -9.0 * std::f32::consts::SQRT_2,
            87.0,
            -87.0,
            88.7,
            1e-30,
            -1e-30,
            7.0,
        ]);
        let isas = isa::supported();
        println!("vector activations checked on {isas:?}");
        assert!(!xs.len().is_multiple_of(16), "the sweep must end in a partial vector");
        for act in [Activation::Relu, Activation::Gelu, Activation::Sigmoid] {
            let want: Vec<u32> = xs.iter().map(|&x| activate(x, act).to_bits()).collect();
            for &isa in &isas {
                let mut got = xs.clone();
                // SAFETY: `isa` is one this CPU supports.
                unsafe {
                    match isa {
                        isa::Isa::Avx512 => activate_avx512(&mut got, act),
                        isa::Isa::Avx2 => activate_avx2(&mut got, act),
                    }
                }
                for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert_eq!(
                        g.to_bits(),
                        *w,
                        "{act:?} on {isa:?} at x = {}: {g} instead of {}",
                        xs[i],
                        f32::from_bits(*w)
                    );
                }
            }
        }
    }
}
