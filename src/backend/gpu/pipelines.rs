//! The kernel files and the compute pipeline cache (one pipeline per kernel, built on first use).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// A WGSL kernel family: one file under `shaders/`, prefixed with `shaders/common.wgsl`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Shader {
    /// `elementwise.wgsl`: activations, broadcasting binary ops.
    Elementwise,
    /// `matmul.wgsl`: tiled batched matmul.
    Matmul,
    /// `conv.wgsl`: implicit-GEMM convolution and transposed convolution.
    Conv,
    /// `norm.wgsl`: layer norm, batch norm affine.
    Norm,
    /// `softmax.wgsl`: softmax over the last axis.
    Softmax,
    /// `pool.wgsl`: global average pool, max pool.
    Pool,
    /// `upsample.wgsl`: nearest and bilinear resize.
    Upsample,
    /// `layout.wgsl`: strided copy, padding.
    Layout,
    /// `window_attention.wgsl`: fused shifted-window attention.
    WindowAttention,
    /// `roi_align.wgsl`: torchvision roi_align.
    RoiAlign,
    /// `mask_d.wgsl`: per-object grasp inputs from segmentation masks.
    MaskD,
}

macro_rules! kernel_source {
    ($file:literal) => {
        concat!(include_str!("../../../shaders/common.wgsl"), include_str!(concat!("../../../shaders/", $file)))
    };
}

impl Shader {
    /// The WGSL text (prelude included).
    pub fn source(self) -> &'static str {
        match self {
            Shader::Elementwise => kernel_source!("elementwise.wgsl"),
            Shader::Matmul => kernel_source!("matmul.wgsl"),
            Shader::Conv => kernel_source!("conv.wgsl"),
            Shader::Norm => kernel_source!("norm.wgsl"),
            Shader::Softmax => kernel_source!("softmax.wgsl"),
            Shader::Pool => kernel_source!("pool.wgsl"),
            Shader::Upsample => kernel_source!("upsample.wgsl"),
            Shader::Layout => kernel_source!("layout.wgsl"),
            Shader::WindowAttention => kernel_source!("window_attention.wgsl"),
            Shader::RoiAlign => kernel_source!("roi_align.wgsl"),
            Shader::MaskD => kernel_source!("mask_d.wgsl"),
        }
    }

    /// The binding of the file's uniform parameter block.
    pub fn uniform_binding(self) -> u32 {
        match self {
            Shader::Elementwise | Shader::RoiAlign => 3,
            Shader::Matmul => 4,
            Shader::Conv => 5,
            Shader::Norm | Shader::WindowAttention => 4,
            Shader::MaskD => 6,
            Shader::Softmax | Shader::Pool | Shader::Upsample | Shader::Layout => 2,
        }
    }
}

/// One entry point of one kernel file.
pub type Kernel = (Shader, &'static str);

/// Shader modules and compute pipelines, created once per kernel and shared.
pub struct PipelineCache {
    device: wgpu::Device,
    modules: Mutex<HashMap<Shader, wgpu::ShaderModule>>,
    pipelines: Mutex<HashMap<Kernel, Arc<wgpu::ComputePipeline>>>,
}

impl PipelineCache {
    /// An empty cache on `device`.
    pub fn new(device: wgpu::Device) -> Self {
        PipelineCache { device, modules: Mutex::default(), pipelines: Mutex::default() }
    }

    /// The pipeline of `kernel`, compiled on first request.
    pub fn get(&self, kernel: Kernel) -> Arc<wgpu::ComputePipeline> {
        let mut pipelines = self.pipelines.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(p) = pipelines.get(&kernel) {
            return p.clone();
        }
        let mut modules = self.modules.lock().unwrap_or_else(|e| e.into_inner());
        let module = modules.entry(kernel.0).or_insert_with(|| {
            self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(kernel.1),
                source: wgpu::ShaderSource::Wgsl(kernel.0.source().into()),
            })
        });
        let pipeline = Arc::new(self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(kernel.1),
            layout: None,
            module,
            entry_point: Some(kernel.1),
            compilation_options: Default::default(),
            cache: None,
        }));
        pipelines.insert(kernel, pipeline.clone());
        pipeline
    }
}
