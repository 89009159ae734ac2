//! What every layer stands on: the host tensor, the error type, the operations' parameters and
//! shape rules, the sampling rules the kernels share with the host code, and seeded randomness.

pub mod error;
pub mod host_memory;
pub mod sampling;
pub mod seeded;
pub mod shapes;
pub mod tensor;

/// A box `[x1, y1, x2, y2]`, pixels.
pub type Box4 = [f32; 4];
