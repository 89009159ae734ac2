//! ssgd: SS-GD robot grasp detection on any GPU through wgpu, with a pure-Rust CPU reference.
//!
//! Model code is written once against [`backend::Backend`]; [`backend::cpu::CpuBackend`] is the
//! oracle and fallback, [`backend::gpu::GpuBackend`] records WGSL kernels into one command
//! encoder per forward pass. The modules, lowest layer first (each imports only from those
//! above it in this list; `tests/architecture.rs` checks it, ARCHITECTURE.md explains it):
//! [`core`], [`frame`] and [`camera`], [`io`], [`weights`], [`backend`], [`segmentation`],
//! [`workspace`], [`nn`], [`models`], [`grasp`], [`pipeline`], [`output`], [`eval`], [`overlay`], [`cli`].

pub mod backend;
pub mod camera;
pub mod cli;
pub mod core;
pub mod eval;
pub mod frame;
pub mod grasp;
pub mod io;
pub mod models;
pub mod nn;
pub mod output;
pub mod overlay;
pub mod pipeline;
pub mod segmentation;
pub mod weights;
pub mod workspace;

pub use crate::core::error::{Error, Result};
pub use crate::core::tensor::Tensor;
