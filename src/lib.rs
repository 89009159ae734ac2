//! ssgd: SS-GD robot grasp detection on any GPU through wgpu, with a pure-Rust CPU reference.
//!
//! Model code is written once against [`backend::Backend`]; [`backend::cpu::CpuBackend`] is the
//! oracle and fallback, [`backend::gpu::GpuBackend`] records WGSL kernels into one command
//! encoder per forward pass.

pub mod backend;
pub mod camera;
pub mod cli;
pub mod datasets;
pub mod detection;
pub mod duplicates;
pub mod error;
pub mod frame;
pub mod grasp;
pub mod host_memory;
pub mod image_io;
pub mod io;
pub mod metrics;
pub mod models;
pub mod nn;
pub mod overlay;
pub mod pipeline;
pub mod seeded;
pub mod ops;
pub mod tensor;
pub mod weights;
pub mod workspace;

pub use error::{Error, Result};
pub use tensor::Tensor;
