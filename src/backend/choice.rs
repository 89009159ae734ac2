//! Where to run, chosen at run time: the CPU, a GPU adapter, or the best there is (`auto`), and
//! the backend so chosen behind one type ([`AnyBackend`], [`crate::with_backend`]).

use super::cpu::CpuBackend;
use super::gpu::GpuBackend;
use super::Backend;
use crate::core::error::{Error, Result};
use clap::ValueEnum;

/// Where to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BackendChoice {
    /// A hardware GPU adapter when there is one, else the CPU (with a notice): a software
    /// adapter such as lavapipe is slower than the CPU backend, so it runs only with `gpu`.
    Auto,
    /// A GPU adapter; an error when there is none.
    Gpu,
    /// The CPU reference backend.
    Cpu,
}

/// The backend chosen at run time.
pub enum AnyBackend {
    /// CPU.
    Cpu(CpuBackend),
    /// GPU.
    Gpu(Box<GpuBackend>),
}

impl AnyBackend {
    /// Opens the backend `choice` asks for.
    pub fn select(choice: BackendChoice) -> Result<Self> {
        match choice {
            BackendChoice::Cpu => Ok(AnyBackend::Cpu(CpuBackend)),
            BackendChoice::Gpu => GpuBackend::new()
                .map(|g| AnyBackend::Gpu(Box::new(g)))
                .map_err(|e| Error::Gpu(format!("--backend gpu, but {e}"))),
            BackendChoice::Auto => match GpuBackend::new() {
                Ok(g) if g.context().info.device_type == wgpu::DeviceType::Cpu => {
                    eprintln!("notice: the only GPU adapter is a software one ({}); running on the faster CPU backend (--backend gpu to use it)", g.context().info.name);
                    Ok(AnyBackend::Cpu(CpuBackend))
                }
                Ok(g) => Ok(AnyBackend::Gpu(Box::new(g))),
                Err(e) => {
                    eprintln!("notice: no usable GPU ({e}); running on the CPU backend");
                    Ok(AnyBackend::Cpu(CpuBackend))
                }
            },
        }
    }
}

/// Runs `$body` with `$b` bound to the concrete backend inside `$any`.
#[macro_export]
macro_rules! with_backend {
    ($any:expr, $b:ident => $body:expr) => {
        match $any {
            $crate::backend::choice::AnyBackend::Cpu($b) => $body,
            $crate::backend::choice::AnyBackend::Gpu($b) => {
                let $b = &**$b;
                $body
            }
        }
    };
}

/// `"cpu"` or `"gpu"`, and the adapter name.
pub fn backend_labels<B: Backend>(b: &B) -> (&'static str, String) {
    let name = b.name();
    if name == "cpu" {
        ("cpu", "cpu".into())
    } else {
        ("gpu", name.trim_start_matches("gpu (").trim_end_matches(')').to_string())
    }
}
