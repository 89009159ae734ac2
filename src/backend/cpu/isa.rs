//! The x86-64 vector instruction sets the CPU backend's explicit SIMD paths (direct
//! convolutions, GEMM, activations) run on, detected once at run time, and [`per_isa!`], which
//! compiles a function's plain loops once per instruction set and calls the one the CPU has.

/// A vector instruction set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// AVX-512F: 16 lanes, 32 registers.
    Avx512,
    /// AVX2 + FMA: 8 lanes, 16 registers.
    Avx2,
}

/// Rows per AVX-512 register tile: 8 x 3 vectors are 24 of the 32 zmm registers.
pub const AVX512_TILE_ROWS: usize = 8;

/// Rows per AVX2 register tile: 3 x 3 accumulators, the 3 vectors loaded per step and the
/// broadcasts fit the 16 ymm registers. With 4 rows (12 accumulators) the compiler kept one or
/// two accumulators on the stack, a store and a load in every step's FMA chain: the grasp network
/// ran 1.3 times and `swin_t` at 640 x 480 1.6 times slower on an AVX2 CPU (README, Benchmarks).
/// The sums are the same either way: each output is one FMA chain in the same order.
pub const AVX2_TILE_ROWS: usize = 3;

/// A direct convolution's register tile: output channels times vectors of output pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvTile {
    /// Output channels per tile (the weights are packed in blocks of this many).
    pub channels: usize,
    /// Pixel vectors per tile.
    pub vectors: usize,
}

/// The AVX-512 direct-convolution tile: 8 x 3 accumulators, 24 of the 32 zmm registers.
pub const AVX512_CONV_TILE: ConvTile = ConvTile { channels: AVX512_TILE_ROWS, vectors: 3 };

/// The AVX2 direct-convolution tile: [`AVX2_TILE_ROWS`] x 3 accumulators.
pub const AVX2_CONV_TILE: ConvTile = ConvTile { channels: AVX2_TILE_ROWS, vectors: 3 };

/// The AVX2 tile for channel counts that are multiples of 4 but not of 3: 4 x 2 accumulators.
/// 16 channels take 4 of its tiles where [`AVX2_CONV_TILE`] computes 18 in 6 (the grasp
/// network's full-resolution layers); both keep all their accumulators in registers.
pub const AVX2_NARROW_CONV_TILE: ConvTile = ConvTile { channels: 4, vectors: 2 };

impl Isa {
    /// The direct convolutions' register tile for `cout` output channels.
    pub fn conv_tile(self, cout: usize) -> ConvTile {
        match self {
            Isa::Avx512 => AVX512_CONV_TILE,
            Isa::Avx2 if cout.is_multiple_of(4) && !cout.is_multiple_of(AVX2_TILE_ROWS) => AVX2_NARROW_CONV_TILE,
            Isa::Avx2 => AVX2_CONV_TILE,
        }
    }

    /// f32 lanes per vector.
    pub fn lanes(self) -> usize {
        match self {
            Isa::Avx512 => 16,
            Isa::Avx2 => 8,
        }
    }

    /// Rows per register tile of the SGEMM (the direct convolutions: [`Isa::conv_tile`]).
    pub fn tile_rows(self) -> usize {
        match self {
            Isa::Avx512 => AVX512_TILE_ROWS,
            Isa::Avx2 => AVX2_TILE_ROWS,
        }
    }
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

/// Defines `fn $name(args)` that calls `$body` (an `#[inline(always)]` function taking the same
/// arguments) compiled for AVX-512F or for AVX2 + FMA, whichever [`best`] chose, else for the
/// baseline target: plain loops in `$body` then vectorise at the width the CPU has.
macro_rules! per_isa {
    ($(#[$attr:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) => $body:path) => {
        $(#[$attr])*
        $vis fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                unsafe fn avx512($($arg: $ty),*) {
                    $body($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                unsafe fn avx2($($arg: $ty),*) {
                    $body($($arg),*)
                }
                match $crate::backend::cpu::isa::best() {
                    // SAFETY: the instruction set was detected at run time.
                    Some($crate::backend::cpu::isa::Isa::Avx512) => return unsafe { avx512($($arg),*) },
                    // SAFETY: as above.
                    Some($crate::backend::cpu::isa::Isa::Avx2) => return unsafe { avx2($($arg),*) },
                    None => {}
                }
            }
            $body($($arg),*)
        }
    };
}
pub(crate) use per_isa;
