//! Seeded uniform values (a 64-bit LCG) for the random weights of benchmarks without a trained
//! file and for test inputs: the same seed gives the same values on every machine.

/// Values uniform in `[-1, 1)` from a seed.
pub struct Uniform {
    state: u64,
}

impl Uniform {
    const MUL: u64 = 6364136223846793005;
    const ADD: u64 = 1442695040888963407;

    /// The generator for `seed`.
    pub fn new(seed: u64) -> Self {
        Uniform { state: seed.wrapping_mul(Self::MUL).wrapping_add(Self::ADD) }
    }

    /// The next value times `scale`.
    pub fn next(&mut self, scale: f32) -> f32 {
        self.state = self.state.wrapping_mul(Self::MUL).wrapping_add(Self::ADD);
        ((self.state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * scale
    }

    /// The next `n` values times `scale`.
    pub fn values(&mut self, n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|_| self.next(scale)).collect()
    }
}
