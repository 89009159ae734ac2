//! The wgpu backend: tensors in pooled storage buffers, ops recorded as WGSL compute dispatches
//! into one command encoder, read back once per [`Backend::download`].

pub mod context;
mod params;
mod pipelines;
mod pool;
mod recorder;

pub use context::{adapters, quiet_mesa_without_session, AdapterSummary, GpuContext};

use super::Backend;
use crate::core::error::{Error, Result};
use crate::core::shapes::{
    self, Activation, BinaryOp, Conv2d, ConvTranspose2d, MaskD, MaxPool2d, ResizeMode, RoiAlign, SliceAxis,
    WindowAttention,
};
use crate::core::tensor::{contiguous_strides, Tensor};
use params::*;
use pipelines::{Kernel, PipelineCache, Shader};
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

/// Geometry of one implicit-GEMM convolution dispatch.
struct ConvGeometry {
    stride: (usize, usize),
    padding: (usize, usize),
    dilation: (usize, usize),
    groups: usize,
    act: Activation,
    transposed: bool,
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

    fn run(&self, kernel: Kernel, storage: &[(u32, &wgpu::Buffer)], params: &[u8], workgroups: u64) -> Result<()> {
        self.recorder().dispatch(&self.ctx, &self.pipelines, kernel, storage, params, workgroups)
    }

    fn or_placeholder<'a>(&'a self, t: Option<&'a GpuTensor>) -> &'a wgpu::Buffer {
        t.map_or(&self.placeholder, |t| t.buffer())
    }

    /// A convolution or transposed convolution (already shape-checked) as one implicit-GEMM
    /// dispatch of `conv.wgsl`.
    fn conv_gemm(
        &self,
        x: &GpuTensor,
        w: &GpuTensor,
        bias: Option<&GpuTensor>,
        residual: Option<&GpuTensor>,
        out_shape: [usize; 4],
        g: &ConvGeometry,
    ) -> Result<GpuTensor> {
        let out = self.alloc(&out_shape)?;
        let cout_g = out_shape[1] / g.groups;
        let (tiles_m, tiles_n) = (cout_g.div_ceil(64), (out_shape[2] * out_shape[3]).div_ceil(64));
        let prm = ConvParams {
            cin: x.shape[1] as u32,
            ih: x.shape[2] as u32,
            iw: x.shape[3] as u32,
            cout: out_shape[1] as u32,
            oh: out_shape[2] as u32,
            ow: out_shape[3] as u32,
            kh: w.shape[2] as u32,
            kw: w.shape[3] as u32,
            stride_h: g.stride.0 as u32,
            stride_w: g.stride.1 as u32,
            pad_h: g.padding.0 as u32,
            pad_w: g.padding.1 as u32,
            dil_h: g.dilation.0 as u32,
            dil_w: g.dilation.1 as u32,
            groups: g.groups as u32,
            batch: x.shape[0] as u32,
            tiles_m: tiles_m as u32,
            tiles_n: tiles_n as u32,
            act: g.act.code(),
            has_bias: bias.is_some() as u32,
            has_residual: residual.is_some() as u32,
            transposed: g.transposed as u32,
            ..Default::default()
        };
        let wgs = (tiles_m * tiles_n * x.shape[0] * g.groups) as u64;
        self.run(
            (Shader::Conv, "conv2d"),
            &[
                (0, x.buffer()),
                (1, w.buffer()),
                (2, self.or_placeholder(bias)),
                (3, self.or_placeholder(residual)),
                (4, out.buffer()),
            ],
            bytemuck::bytes_of(&prm),
            if out.is_empty() { 0 } else { wgs },
        )?;
        Ok(out)
    }

    /// Copies the `dims`-shaped strided view of `src` into a strided view of `dst`.
    #[allow(clippy::too_many_arguments)]
    fn strided_copy(
        &self,
        src: &GpuTensor,
        src_offset: usize,
        src_strides: &[usize],
        dst: &GpuTensor,
        dst_offset: usize,
        dst_strides: &[usize],
        dims: &[usize],
    ) -> Result<()> {
        let n: usize = dims.iter().product();
        let p = LayoutParams {
            n: n as u32,
            rank: dims.len() as u32,
            src_offset: src_offset as u32,
            dst_offset: dst_offset as u32,
            dims: slots("strided_copy", dims)?,
            src_strides: slots("strided_copy", src_strides)?,
            dst_strides: slots("strided_copy", dst_strides)?,
            ..Default::default()
        };
        self.run(
            (Shader::Layout, "strided_copy"),
            &[(0, src.buffer()), (1, dst.buffer())],
            bytemuck::bytes_of(&p),
            groups(n),
        )
    }
}

impl Backend for GpuBackend {
    type Tensor = GpuTensor;

    fn name(&self) -> String {
        format!("gpu ({}, {:?})", self.ctx.info.name, self.ctx.info.backend)
    }

    fn upload(&self, t: &Tensor) -> Result<GpuTensor> {
        let out = self.alloc(t.shape())?;
        if !t.is_empty() {
            // Filled through a mapping made here (not wgpu's `create_buffer_init`, which panics when
            // the device is lost): a lost device is an error for the caller.
            let bytes: &[u8] = bytemuck::cast_slice(t.data());
            let staging = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("ssgd upload"),
                size: bytes.len() as u64,
                usage: wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: true,
            });
            staging
                .get_mapped_range_mut(..)
                .map_err(|e| Error::gpu("cannot fill an upload buffer (device lost?)", e))?
                .copy_from_slice(bytes);
            staging.unmap();
            let mut rec = self.recorder();
            rec.encoder(&self.ctx).copy_buffer_to_buffer(&staging, 0, out.buffer(), 0, out.bytes());
        }
        Ok(out)
    }

    fn download(&self, ts: &[&GpuTensor]) -> Result<Vec<Tensor>> {
        let reads: Vec<(&wgpu::Buffer, u64)> = ts.iter().map(|t| (t.buffer(), t.bytes())).collect();
        let data = self.recorder().finish_and_read(&self.ctx, &reads)?;
        ts.iter().zip(data).map(|(t, d)| Tensor::new(t.shape(), d)).collect()
    }

    fn shape<'a>(&self, t: &'a GpuTensor) -> &'a [usize] {
        &t.shape
    }

    fn conv2d(
        &self,
        x: &GpuTensor,
        w: &GpuTensor,
        bias: Option<&GpuTensor>,
        residual: Option<&GpuTensor>,
        p: &Conv2d,
    ) -> Result<GpuTensor> {
        let out_shape = shapes::conv2d_shape(&x.shape, &w.shape, bias.map(|b| b.shape()), p)?;
        if let Some(r) = residual {
            if r.shape != out_shape {
                return Err(Error::shape("conv2d", format!("residual {:?} must be {out_shape:?}", r.shape)));
            }
        }
        let geometry = ConvGeometry {
            stride: p.stride,
            padding: p.padding,
            dilation: p.dilation,
            groups: p.groups,
            act: p.activation,
            transposed: false,
        };
        self.conv_gemm(x, w, bias, residual, out_shape, &geometry)
    }

    fn conv_transpose2d(
        &self,
        x: &GpuTensor,
        w: &GpuTensor,
        bias: Option<&GpuTensor>,
        p: &ConvTranspose2d,
    ) -> Result<GpuTensor> {
        let out_shape = shapes::conv_transpose2d_shape(&x.shape, &w.shape, bias.map(|b| b.shape()), p)?;
        let geometry = ConvGeometry {
            stride: p.stride,
            padding: p.padding,
            dilation: p.dilation,
            groups: p.groups,
            act: p.activation,
            transposed: true,
        };
        self.conv_gemm(x, w, bias, None, out_shape, &geometry)
    }

    fn batch_norm(&self, x: &GpuTensor, scale: &GpuTensor, shift: &GpuTensor) -> Result<GpuTensor> {
        let c = shapes::channel_affine_check(&x.shape, &scale.shape, &shift.shape)?;
        let out = self.alloc(&x.shape)?;
        let prm = NormParams {
            rows: x.len() as u32,
            cols: c as u32,
            inner: x.shape[2..].iter().product::<usize>() as u32,
            eps: 0.0,
        };
        self.run(
            (Shader::Norm, "batch_norm"),
            &[(0, x.buffer()), (1, scale.buffer()), (2, shift.buffer()), (3, out.buffer())],
            bytemuck::bytes_of(&prm),
            groups(x.len()),
        )?;
        Ok(out)
    }

    fn matmul(
        &self,
        a: &GpuTensor,
        b: &GpuTensor,
        bias: Option<&GpuTensor>,
        transpose_b: bool,
        act: Activation,
    ) -> Result<GpuTensor> {
        let s = shapes::matmul_shape(&a.shape, &b.shape, transpose_b, bias.map(|t| t.shape()))?;
        if s.batch_shape.len() > 4 {
            return Err(Error::shape(
                "matmul",
                format!("at most 4 batch dimensions on the GPU, got {:?}", s.batch_shape),
            ));
        }
        let out = self.alloc(&s.out)?;
        let (tiles_m, tiles_n) = (s.m.div_ceil(64), s.n.div_ceil(64));
        let prm = MatmulParams {
            m: s.m as u32,
            n: s.n as u32,
            k: s.k as u32,
            tiles_m: tiles_m as u32,
            tiles_n: tiles_n as u32,
            batch: s.batch as u32,
            act: act.code(),
            has_bias: bias.is_some() as u32,
            b_trans: transpose_b as u32,
            batch_rank: s.batch_shape.len() as u32,
            batch_dims: quad(&s.batch_shape),
            a_strides: quad(&s.a_strides),
            b_strides: quad(&s.b_strides),
            ..Default::default()
        };
        self.run(
            (Shader::Matmul, "matmul"),
            &[(0, a.buffer()), (1, b.buffer()), (2, self.or_placeholder(bias)), (3, out.buffer())],
            bytemuck::bytes_of(&prm),
            if out.is_empty() { 0 } else { (tiles_m * tiles_n * s.batch) as u64 },
        )?;
        Ok(out)
    }

    fn layer_norm(&self, x: &GpuTensor, gamma: &GpuTensor, beta: &GpuTensor, eps: f32) -> Result<GpuTensor> {
        let c = shapes::layer_norm_check(&x.shape, &gamma.shape, &beta.shape)?;
        let out = self.alloc(&x.shape)?;
        let rows = x.len().checked_div(c).unwrap_or(0);
        let prm = NormParams { rows: rows as u32, cols: c as u32, inner: 1, eps };
        self.run(
            (Shader::Norm, "layer_norm"),
            &[(0, x.buffer()), (1, gamma.buffer()), (2, beta.buffer()), (3, out.buffer())],
            bytemuck::bytes_of(&prm),
            rows as u64,
        )?;
        Ok(out)
    }

    fn softmax(&self, x: &GpuTensor) -> Result<GpuTensor> {
        let c = *x.shape.last().ok_or_else(|| Error::shape("softmax", "input must have rank >= 1"))?;
        let out = self.alloc(&x.shape)?;
        let rows = x.len().checked_div(c).unwrap_or(0);
        let prm = SoftmaxParams { rows: rows as u32, cols: c as u32, ..Default::default() };
        self.run(
            (Shader::Softmax, "softmax"),
            &[(0, x.buffer()), (1, out.buffer())],
            bytemuck::bytes_of(&prm),
            rows as u64,
        )?;
        Ok(out)
    }

    fn activation(&self, x: &GpuTensor, act: Activation) -> Result<GpuTensor> {
        let out = self.alloc(&x.shape)?;
        let prm = ElementwiseParams { n: x.len() as u32, op: act.code(), ..Default::default() };
        self.run(
            (Shader::Elementwise, "unary"),
            &[(0, x.buffer()), (2, out.buffer())],
            bytemuck::bytes_of(&prm),
            groups(x.len()),
        )?;
        Ok(out)
    }

    fn binary(&self, a: &GpuTensor, b: &GpuTensor, op: BinaryOp) -> Result<GpuTensor> {
        let shape = shapes::broadcast_shapes("binary", &a.shape, &b.shape)?;
        let out = self.alloc(&shape)?;
        let prm = ElementwiseParams {
            n: out.len() as u32,
            op: op.code(),
            rank: shape.len() as u32,
            _pad: 0,
            dims: slots("binary", &shape)?,
            a_strides: slots("binary", &shapes::broadcast_strides(&a.shape, &shape))?,
            b_strides: slots("binary", &shapes::broadcast_strides(&b.shape, &shape))?,
        };
        self.run(
            (Shader::Elementwise, "binary"),
            &[(0, a.buffer()), (1, b.buffer()), (2, out.buffer())],
            bytemuck::bytes_of(&prm),
            groups(out.len()),
        )?;
        Ok(out)
    }

    fn global_avg_pool(&self, x: &GpuTensor) -> Result<GpuTensor> {
        if x.shape.len() != 4 {
            return Err(Error::shape("global_avg_pool", format!("input must be NCHW, got {:?}", x.shape)));
        }
        let planes = x.shape[0] * x.shape[1];
        let out = self.alloc(&[x.shape[0], x.shape[1], 1, 1])?;
        let prm =
            PoolParams { planes: planes as u32, ih: x.shape[2] as u32, iw: x.shape[3] as u32, ..Default::default() };
        self.run(
            (Shader::Pool, "global_avg_pool"),
            &[(0, x.buffer()), (1, out.buffer())],
            bytemuck::bytes_of(&prm),
            planes as u64,
        )?;
        Ok(out)
    }

    fn max_pool2d(&self, x: &GpuTensor, p: &MaxPool2d) -> Result<GpuTensor> {
        let out_shape = shapes::max_pool2d_shape(&x.shape, p)?;
        let out = self.alloc(&out_shape)?;
        let prm = PoolParams {
            planes: (x.shape[0] * x.shape[1]) as u32,
            ih: x.shape[2] as u32,
            iw: x.shape[3] as u32,
            oh: out_shape[2] as u32,
            ow: out_shape[3] as u32,
            kh: p.kernel.0 as u32,
            kw: p.kernel.1 as u32,
            stride_h: p.stride.0 as u32,
            stride_w: p.stride.1 as u32,
            pad_h: p.padding.0 as u32,
            pad_w: p.padding.1 as u32,
            dil_h: p.dilation.0 as u32,
            dil_w: p.dilation.1 as u32,
            ..Default::default()
        };
        self.run(
            (Shader::Pool, "max_pool2d"),
            &[(0, x.buffer()), (1, out.buffer())],
            bytemuck::bytes_of(&prm),
            groups(out.len()),
        )?;
        Ok(out)
    }

    fn resize(&self, x: &GpuTensor, size: (usize, usize), mode: ResizeMode) -> Result<GpuTensor> {
        let out_shape = shapes::resize_shape(&x.shape, size)?;
        let out = self.alloc(&out_shape)?;
        let prm = ResizeParams {
            planes: (x.shape[0] * x.shape[1]) as u32,
            ih: x.shape[2] as u32,
            iw: x.shape[3] as u32,
            oh: size.0 as u32,
            ow: size.1 as u32,
            bilinear: (mode == ResizeMode::Bilinear) as u32,
            scale_h: x.shape[2] as f32 / size.0 as f32,
            scale_w: x.shape[3] as f32 / size.1 as f32,
        };
        self.run(
            (Shader::Upsample, "resize"),
            &[(0, x.buffer()), (1, out.buffer())],
            bytemuck::bytes_of(&prm),
            groups(out.len()),
        )?;
        Ok(out)
    }

    fn concat(&self, xs: &[&GpuTensor], dim: usize) -> Result<GpuTensor> {
        let shapes: Vec<&[usize]> = xs.iter().map(|t| t.shape()).collect();
        let out_shape = shapes::concat_shape(&shapes, dim)?;
        let out = self.alloc(&out_shape)?;
        let out_strides = contiguous_strides(&out_shape);
        let mut start = 0;
        for t in xs {
            self.strided_copy(
                t,
                0,
                &contiguous_strides(&t.shape),
                &out,
                start * out_strides[dim],
                &out_strides,
                &t.shape,
            )?;
            start += t.shape[dim];
        }
        Ok(out)
    }

    fn permute(&self, x: &GpuTensor, dims: &[usize]) -> Result<GpuTensor> {
        let out_shape = shapes::permute_shape(&x.shape, dims)?;
        let out = self.alloc(&out_shape)?;
        let in_strides = contiguous_strides(&x.shape);
        let src_strides: Vec<usize> = dims.iter().map(|&d| in_strides[d]).collect();
        self.strided_copy(x, 0, &src_strides, &out, 0, &contiguous_strides(&out_shape), &out_shape)?;
        Ok(out)
    }

    fn reshape(&self, x: &GpuTensor, shape: &[usize]) -> Result<GpuTensor> {
        if shape.iter().product::<usize>() != x.len() {
            return Err(Error::shape(
                "reshape",
                format!("cannot view {:?} ({} elements) as {shape:?}", x.shape, x.len()),
            ));
        }
        Ok(GpuTensor { buf: x.buf.clone(), shape: shape.to_vec() })
    }

    fn pad(&self, x: &GpuTensor, pads: &[(usize, usize)], value: f32) -> Result<GpuTensor> {
        let out_shape = shapes::pad_shape(&x.shape, pads)?;
        let out = self.alloc(&out_shape)?;
        let before: Vec<usize> = pads.iter().map(|p| p.0).collect();
        let after: Vec<usize> = pads.iter().map(|p| p.1).collect();
        let prm = LayoutParams {
            n: out.len() as u32,
            rank: out_shape.len() as u32,
            dims: slots("pad", &out_shape)?,
            src_strides: slots("pad", &contiguous_strides(&x.shape))?,
            pad_before: slots("pad", &before)?,
            pad_after: slots("pad", &after)?,
            value,
            ..Default::default()
        };
        self.run(
            (Shader::Layout, "pad"),
            &[(0, x.buffer()), (1, out.buffer())],
            bytemuck::bytes_of(&prm),
            groups(out.len()),
        )?;
        Ok(out)
    }

    fn window_attention(
        &self,
        qkv: &GpuTensor,
        qkv_bias: &GpuTensor,
        rel_bias: &GpuTensor,
        p: &WindowAttention,
    ) -> Result<GpuTensor> {
        let g = shapes::window_attention_shape(&qkv.shape, &qkv_bias.shape, &rel_bias.shape, p)?;
        let hd = g.channels / p.heads;
        if hd > 64 {
            return Err(Error::shape("window_attention", format!("head dimension {hd} above the kernel's 64")));
        }
        let out = self.alloc(&[g.batch, g.h, g.w, g.channels])?;
        let n = p.window.0 * p.window.1;
        let prm = WindowAttentionParams {
            batch: g.batch as u32,
            h: g.h as u32,
            w: g.w as u32,
            c: g.channels as u32,
            heads: p.heads as u32,
            hd: hd as u32,
            wh: p.window.0 as u32,
            ww: p.window.1 as u32,
            pad_h: g.pad_h as u32,
            pad_w: g.pad_w as u32,
            shift_h: g.shift.0 as u32,
            shift_w: g.shift.1 as u32,
            masked: g.masked() as u32,
            n: n as u32,
            windows_x: (g.pad_w / p.window.1) as u32,
            windows_y: (g.pad_h / p.window.0) as u32,
            qblocks: n.div_ceil(64) as u32,
            scale: (hd as f32).powf(-0.5),
            ..Default::default()
        };
        let wgs = (g.batch * (g.pad_h / p.window.0) * (g.pad_w / p.window.1) * p.heads * n.div_ceil(64)) as u64;
        self.run(
            (Shader::WindowAttention, "window_attention"),
            &[(0, qkv.buffer()), (1, qkv_bias.buffer()), (2, rel_bias.buffer()), (3, out.buffer())],
            bytemuck::bytes_of(&prm),
            if out.is_empty() { 0 } else { wgs },
        )?;
        Ok(out)
    }

    fn roi_align(&self, x: &GpuTensor, rois: &GpuTensor, p: &RoiAlign) -> Result<GpuTensor> {
        let out_shape = shapes::roi_align_shape(&x.shape, &rois.shape, p)?;
        let out = self.alloc(&out_shape)?;
        let prm = RoiAlignParams {
            k: out_shape[0] as u32,
            c: out_shape[1] as u32,
            h: x.shape[2] as u32,
            w: x.shape[3] as u32,
            oh: p.output.0 as u32,
            ow: p.output.1 as u32,
            sampling: p.sampling_ratio as u32,
            aligned: p.aligned as u32,
            spatial_scale: p.spatial_scale,
            batch: x.shape[0] as u32,
            ..Default::default()
        };
        self.run(
            (Shader::RoiAlign, "roi_align"),
            &[(0, x.buffer()), (1, rois.buffer()), (2, out.buffer())],
            bytemuck::bytes_of(&prm),
            groups(out.len()),
        )?;
        Ok(out)
    }

    fn mask_d(
        &self,
        frame: &GpuTensor,
        masks: &GpuTensor,
        boxes: &GpuTensor,
        crops: &GpuTensor,
        p: &MaskD,
    ) -> Result<GpuTensor> {
        let (k, h, w, m) = shapes::mask_d_shape(&frame.shape, &masks.shape, &boxes.shape, &crops.shape)?;
        let out = self.alloc(&[k, 5, p.size, p.size])?;
        let stats = self.alloc(&[k, 2])?;
        let prm = MaskDParams {
            k: k as u32,
            h: h as u32,
            w: w as u32,
            m: m as u32,
            s: p.size as u32,
            input_layout: p.layout.code(),
            thresh: p.mask_thresh,
            _pad0: 0,
        };
        let bytes = bytemuck::bytes_of(&prm);
        let pixels = k * p.size * p.size;
        self.run(
            (Shader::MaskD, "sample"),
            &[(0, frame.buffer()), (1, masks.buffer()), (2, boxes.buffer()), (3, crops.buffer()), (4, out.buffer())],
            bytes,
            groups(pixels),
        )?;
        self.run((Shader::MaskD, "stats_pass"), &[(4, out.buffer()), (5, stats.buffer())], bytes, k as u64)?;
        self.run((Shader::MaskD, "normalize"), &[(4, out.buffer()), (5, stats.buffer())], bytes, groups(pixels))?;
        Ok(out)
    }

    fn gather_rows(&self, x: &GpuTensor, rows: &GpuTensor) -> Result<GpuTensor> {
        let shape = shapes::gather_rows_shape(&x.shape, &rows.shape)?;
        let out = self.alloc(&shape)?;
        let per: usize = x.shape[1..].iter().product();
        let prm = LayoutParams { n: out.len() as u32, src_offset: per as u32, ..Default::default() };
        self.run(
            (Shader::Layout, "gather_rows"),
            &[(0, x.buffer()), (1, out.buffer()), (3, rows.buffer())],
            bytemuck::bytes_of(&prm),
            groups(out.len()),
        )?;
        Ok(out)
    }

    fn slice(&self, x: &GpuTensor, s: SliceAxis) -> Result<GpuTensor> {
        let out_shape = shapes::slice_shape(&x.shape, &s)?;
        let out = self.alloc(&out_shape)?;
        let mut src_strides = contiguous_strides(&x.shape);
        let offset = s.start * src_strides[s.dim];
        src_strides[s.dim] *= s.step;
        self.strided_copy(x, offset, &src_strides, &out, 0, &contiguous_strides(&out_shape), &out_shape)?;
        Ok(out)
    }
}
