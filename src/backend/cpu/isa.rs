//! The x86-64 vector instruction sets the CPU backend's explicit SIMD paths (direct
//! convolutions, elementwise activations) run on, detected once at run time.

/// A vector instruction set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// AVX-512F: 16 lanes, 32 registers.
    Avx512,
    /// AVX2 + FMA: 8 lanes, 16 registers.
    Avx2,
}

/// The best instruction set of this CPU (`None`: not x86-64, or neither AVX-512F nor AVX2 +
/// FMA; the portable paths run instead). `SSGD_CPU_SIMD=off` in the environment turns the
/// explicit SIMD paths off (to compare them with the portable ones).
pub fn best() -> Option<Isa> {
    static BEST: std::sync::OnceLock<Option<Isa>> = std::sync::OnceLock::new();
    *BEST.get_or_init(|| {
        if std::env::var("SSGD_CPU_SIMD").is_ok_and(|v| v == "off") {
            return None;
        }
        supported().first().copied()
    })
}

/// Every instruction set this CPU supports, best first.
#[cfg(target_arch = "x86_64")]
pub fn supported() -> Vec<Isa> {
    let mut v = Vec::new();
    if is_x86_feature_detected!("avx512f") {
        v.push(Isa::Avx512);
    }
    if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
        v.push(Isa::Avx2);
    }
    v
}

/// Every instruction set this CPU supports: none off x86-64.
#[cfg(not(target_arch = "x86_64"))]
pub fn supported() -> Vec<Isa> {
    Vec::new()
}
