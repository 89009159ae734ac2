//! The command recorder: every op of a forward pass becomes a compute pass in one command
//! encoder, its parameters a slice of a uniform arena; [`Recorder::finish_and_read`] submits
//! once and reads all requested buffers back through one staging buffer.

use super::context::GpuContext;
use super::pipelines::{Kernel, PipelineCache};
use crate::core::error::{Error, Result};
use std::num::NonZeroU64;

const PARAM_CHUNK: u64 = 64 * 1024;

/// A uniform buffer filled from host bytes at submit time.
struct ParamChunk {
    buffer: wgpu::Buffer,
    bytes: Vec<u8>,
}

/// Passes timed per submit at most (two timestamps each; wgpu allows 4096 queries per set).
const TIMED_PASSES: u32 = 2048;

/// GPU timestamps at the start and end of every pass (adapters with `TIMESTAMP_QUERY`).
struct Timestamps {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    read: wgpu::Buffer,
    /// Kernel of each timed pass since the last submit.
    labels: Vec<&'static str>,
    /// (kernel, milliseconds) of the passes of earlier submits.
    done: Vec<(&'static str, f64)>,
}

impl Timestamps {
    fn new(ctx: &GpuContext) -> Self {
        let bytes = TIMED_PASSES as u64 * 16;
        let buffer = |label, usage| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes,
                usage,
                mapped_at_creation: false,
            })
        };
        Timestamps {
            set: ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("ssgd timestamps"),
                ty: wgpu::QueryType::Timestamp,
                count: 2 * TIMED_PASSES,
            }),
            resolve: buffer("ssgd timestamp resolve", wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC),
            read: buffer("ssgd timestamp readback", wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST),
            labels: Vec::new(),
            done: Vec::new(),
        }
    }
}

/// The encoder in `slot`, created there on first use after a submit.
fn open_encoder<'a>(slot: &'a mut Option<wgpu::CommandEncoder>, ctx: &GpuContext) -> &'a mut wgpu::CommandEncoder {
    slot.get_or_insert_with(|| {
        ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("ssgd forward") })
    })
}

/// Work recorded since the last submit.
pub struct Recorder {
    encoder: Option<wgpu::CommandEncoder>,
    chunks: Vec<ParamChunk>,
    used_chunks: usize,
    staging: Option<wgpu::Buffer>,
    dispatches: usize,
    timestamps: Option<Timestamps>,
}

impl Recorder {
    /// An empty recorder.
    pub fn new() -> Self {
        Recorder { encoder: None, chunks: Vec::new(), used_chunks: 0, staging: None, dispatches: 0, timestamps: None }
    }

    /// Starts (or stops) timing every pass with GPU timestamps; false when the adapter cannot.
    pub fn set_profiling(&mut self, ctx: &GpuContext, on: bool) -> bool {
        if !on {
            self.timestamps = None;
            return true;
        }
        if !ctx.features.contains(wgpu::Features::TIMESTAMP_QUERY) {
            return false;
        }
        self.timestamps.get_or_insert_with(|| Timestamps::new(ctx));
        true
    }

    /// (kernel, GPU milliseconds) of every pass timed and read back since the last call.
    pub fn take_profile(&mut self) -> Vec<(&'static str, f64)> {
        self.timestamps.as_mut().map(|t| std::mem::take(&mut t.done)).unwrap_or_default()
    }

    /// The open command encoder, created on first use after a submit.
    pub fn encoder(&mut self, ctx: &GpuContext) -> &mut wgpu::CommandEncoder {
        open_encoder(&mut self.encoder, ctx)
    }

    /// Dispatches recorded since the last submit.
    pub fn pending_dispatches(&self) -> usize {
        self.dispatches
    }

    /// Reserves room for `params` in the uniform arena; returns (chunk, offset).
    fn push_params(&mut self, ctx: &GpuContext, params: &[u8]) -> (usize, u64) {
        let align = ctx.limits.min_uniform_buffer_offset_alignment as u64;
        loop {
            if self.used_chunks == 0 {
                self.used_chunks = 1;
            }
            let idx = self.used_chunks - 1;
            if idx == self.chunks.len() {
                self.chunks.push(ParamChunk {
                    buffer: ctx.device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("ssgd params"),
                        size: PARAM_CHUNK,
                        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                        mapped_at_creation: false,
                    }),
                    bytes: Vec::with_capacity(PARAM_CHUNK as usize),
                });
            }
            let chunk = &mut self.chunks[idx];
            let offset = (chunk.bytes.len() as u64).div_ceil(align) * align;
            if offset + params.len() as u64 <= PARAM_CHUNK {
                chunk.bytes.resize(offset as usize, 0);
                chunk.bytes.extend_from_slice(params);
                return (idx, offset);
            }
            self.used_chunks += 1;
        }
    }

    /// Records one dispatch of `kernel` over `workgroups` workgroups (split over two dimensions
    /// when above the per-dimension limit) with `storage` buffers at their bindings and `params`
    /// at the kernel's uniform binding.
    pub fn dispatch(
        &mut self,
        ctx: &GpuContext,
        pipelines: &PipelineCache,
        kernel: Kernel,
        storage: &[(u32, &wgpu::Buffer)],
        params: &[u8],
        workgroups: u64,
    ) -> Result<()> {
        if workgroups == 0 {
            return Ok(());
        }
        let max = ctx.limits.max_compute_workgroups_per_dimension as u64;
        let x = workgroups.min(max);
        let y = workgroups.div_ceil(x);
        if y > max {
            return Err(Error::Gpu(format!("{}: {workgroups} workgroups exceed {max} x {max}", kernel.entry)));
        }
        let pipeline = pipelines.get(kernel);
        let (chunk, offset) = self.push_params(ctx, params);
        let mut entries: Vec<wgpu::BindGroupEntry> = storage
            .iter()
            .map(|(b, buf)| wgpu::BindGroupEntry { binding: *b, resource: buf.as_entire_binding() })
            .collect();
        entries.push(wgpu::BindGroupEntry {
            binding: kernel.shader.uniform_binding(),
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: &self.chunks[chunk].buffer,
                offset,
                size: NonZeroU64::new(params.len() as u64),
            }),
        });
        let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(kernel.entry),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        let timed = match &mut self.timestamps {
            Some(t) if (t.labels.len() as u32) < TIMED_PASSES => {
                t.labels.push(kernel.entry);
                Some(t.labels.len() as u32 - 1)
            }
            _ => None,
        };
        let encoder = open_encoder(&mut self.encoder, ctx);
        let timestamp_writes = match (&self.timestamps, timed) {
            (Some(t), Some(i)) => Some(wgpu::ComputePassTimestampWrites {
                query_set: &t.set,
                beginning_of_pass_write_index: Some(2 * i),
                end_of_pass_write_index: Some(2 * i + 1),
            }),
            _ => None,
        };
        let mut pass =
            encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(kernel.entry), timestamp_writes });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind_group, &[]);
        pass.dispatch_workgroups(x as u32, y as u32, 1);
        drop(pass);
        self.dispatches += 1;
        Ok(())
    }

    /// Submits everything recorded, copying `reads` (buffer, byte length) to one staging buffer,
    /// waits, and returns their bytes as f32s.
    pub fn finish_and_read(&mut self, ctx: &GpuContext, reads: &[(&wgpu::Buffer, u64)]) -> Result<Vec<Vec<f32>>> {
        let mut offsets = Vec::with_capacity(reads.len());
        let mut total = 0u64;
        for (_, len) in reads {
            offsets.push(total);
            total += len.div_ceil(256) * 256;
        }
        let staging_size = total.max(256);
        if self.staging.as_ref().is_none_or(|s| s.size() < staging_size) {
            self.staging = Some(ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("ssgd readback"),
                size: staging_size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        let staging = self.staging.clone().expect("staging buffer created above");
        open_encoder(&mut self.encoder, ctx);
        let mut encoder = self.encoder.take().expect("encoder opened above");
        for ((buf, len), off) in reads.iter().zip(&offsets) {
            if *len > 0 {
                encoder.copy_buffer_to_buffer(buf, 0, &staging, *off, *len);
            }
        }
        let timed = self.timestamps.as_ref().map_or(0, |t| t.labels.len() as u64);
        if let (Some(t), true) = (&self.timestamps, timed > 0) {
            encoder.resolve_query_set(&t.set, 0..2 * timed as u32, &t.resolve, 0);
            encoder.copy_buffer_to_buffer(&t.resolve, 0, &t.read, 0, 16 * timed);
        }
        for chunk in &mut self.chunks[..self.used_chunks] {
            ctx.queue.write_buffer(&chunk.buffer, 0, &chunk.bytes);
            chunk.bytes.clear();
        }
        self.used_chunks = 0;
        self.dispatches = 0;
        ctx.queue.submit([encoder.finish()]);
        let slice = staging.slice(..staging_size);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        let (ttx, trx) = std::sync::mpsc::channel();
        if let (Some(t), true) = (&self.timestamps, timed > 0) {
            t.read.slice(..16 * timed).map_async(wgpu::MapMode::Read, move |r| {
                let _ = ttx.send(r);
            });
        }
        ctx.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| Error::gpu("waiting for the GPU failed", e))?;
        ctx.take_error()?;
        rx.recv()
            .map_err(|_| Error::Gpu("readback callback dropped".into()))?
            .map_err(|e| Error::gpu("readback failed", e))?;
        let out = {
            let view = slice.get_mapped_range().map_err(|e| Error::gpu("readback mapping failed", e))?;
            reads
                .iter()
                .zip(&offsets)
                .map(|((_, len), off)| {
                    bytemuck::pod_collect_to_vec::<u8, f32>(&view[*off as usize..(*off + *len) as usize])
                })
                .collect()
        };
        staging.unmap();
        if let (Some(t), true) = (&mut self.timestamps, timed > 0) {
            trx.recv()
                .map_err(|_| Error::Gpu("timestamp readback callback dropped".into()))?
                .map_err(|e| Error::gpu("timestamp readback failed", e))?;
            let period_ms = ctx.queue.get_timestamp_period() as f64 * 1e-6;
            {
                let view = t
                    .read
                    .slice(..16 * timed)
                    .get_mapped_range()
                    .map_err(|e| Error::gpu("timestamp mapping failed", e))?;
                let ticks: Vec<u64> = bytemuck::pod_collect_to_vec(&view[..]);
                for (i, label) in t.labels.drain(..).enumerate() {
                    t.done.push((label, ticks[2 * i + 1].saturating_sub(ticks[2 * i]) as f64 * period_ms));
                }
            }
            t.read.unmap();
        }
        Ok(out)
    }
}

impl Default for Recorder {
    fn default() -> Self {
        Self::new()
    }
}
