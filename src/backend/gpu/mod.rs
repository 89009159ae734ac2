//! The wgpu backend: tensors in pooled storage buffers, ops recorded as WGSL compute dispatches
//! into one command encoder, read back once per [`Backend::download`](crate::backend::Backend::download).
//! This file holds the tensor and the backend's state (buffer pool, pipeline cache, recorder);
//! `kernels/` the operations, one file per WGSL kernel family.

pub mod context;
mod kernels;
mod params;
mod pipelines;
mod pool;
mod recorder;

pub use context::{adapters, quiet_mesa_without_session, AdapterSummary, GpuContext};

use crate::core::error::{Error, Result};
use pipelines::{Kernel, PipelineCache};
use pool::{BufferPool, PooledBuffer};
use recorder::Recorder;
use std::sync::{Arc, Mutex, MutexGuard};

/// A tensor resident in a GPU buffer. Cloning shares the buffer; the buffer returns to the
/// pool when the last clone is dropped.
#[derive(Clone)]
pub struct GpuTensor {
    buf: Arc<PooledBuffer>,
    shape: Vec<usize>,
}

impl GpuTensor {
    /// The dimensions.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// The number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether the tensor has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The wgpu buffer holding the elements (possibly larger than needed).
    pub fn buffer(&self) -> &wgpu::Buffer {
        self.buf.buffer()
    }

    fn bytes(&self) -> u64 {
        self.len() as u64 * 4
    }
}

/// The GPU backend on a [`GpuContext`].
pub struct GpuBackend {
    ctx: Arc<GpuContext>,
    pool: Arc<BufferPool>,
    pipelines: PipelineCache,
    recorder: Mutex<Recorder>,
    placeholder: wgpu::Buffer,
}

const WG: u64 = 256;

fn groups(n: usize) -> u64 {
    (n as u64).div_ceil(WG)
}

impl GpuBackend {
    /// A backend on the best adapter found (see [`GpuContext::new`]).
    pub fn new() -> Result<Self> {
        Ok(Self::with_context(Arc::new(GpuContext::new()?)))
    }

    /// A backend on an existing context, e.g. one built from the caller's device and queue.
    pub fn with_context(ctx: Arc<GpuContext>) -> Self {
        ctx.activate();
        let placeholder = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("ssgd unused binding"),
            size: 16,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        GpuBackend {
            pool: BufferPool::new(ctx.device.clone()),
            pipelines: PipelineCache::new(ctx.device.clone()),
            recorder: Mutex::new(Recorder::new()),
            placeholder,
            ctx,
        }
    }

    /// The device context.
    pub fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    /// Bytes of device memory held by the buffer pool (in use and free).
    pub fn pool_bytes(&self) -> u64 {
        self.pool.allocated_bytes()
    }

    /// Dispatches recorded and not yet submitted.
    pub fn pending_dispatches(&self) -> usize {
        self.recorder().pending_dispatches()
    }

    /// Starts (or stops) timing every compute pass with GPU timestamps; false when the adapter
    /// has no `TIMESTAMP_QUERY`.
    pub fn set_profiling(&self, on: bool) -> bool {
        self.recorder().set_profiling(&self.ctx, on)
    }

    /// (kernel, GPU milliseconds) of every pass timed and read back since the last call.
    pub fn take_profile(&self) -> Vec<(&'static str, f64)> {
        self.recorder().take_profile()
    }

    fn recorder(&self) -> MutexGuard<'_, Recorder> {
        self.ctx.activate();
        self.recorder.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A new uninitialised tensor of `shape`, or an error when it exceeds the adapter's limits.
    fn alloc(&self, shape: &[usize]) -> Result<GpuTensor> {
        self.ctx.activate();
        let bytes = shape.iter().product::<usize>() as u64 * 4;
        let class = pool::size_class(bytes);
        let max = self.ctx.max_binding_bytes();
        if class > max {
            return Err(Error::Gpu(format!(
                "a tensor of shape {shape:?} needs {bytes} bytes, over the adapter's storage binding limit of {max} bytes"
            )));
        }
        Ok(GpuTensor { buf: Arc::new(self.pool.alloc(bytes)), shape: shape.to_vec() })
    }

    /// Records one dispatch of `kernel` (see [`recorder::Recorder::dispatch`]).
    fn run(
        &self,
        kernel: impl Into<Kernel>,
        storage: &[(u32, &wgpu::Buffer)],
        params: &[u8],
        workgroups: u64,
    ) -> Result<()> {
        self.recorder().dispatch(&self.ctx, &self.pipelines, kernel.into(), storage, params, workgroups)
    }

    fn or_placeholder<'a>(&'a self, t: Option<&'a GpuTensor>) -> &'a wgpu::Buffer {
        t.map_or(&self.placeholder, |t| t.buffer())
    }
}
