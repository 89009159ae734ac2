//! The kernel files and the compute pipeline cache (one pipeline per kernel and set of override
//! values, built on first use).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// A WGSL kernel family: one file under `shaders/`, prefixed with `shaders/common.wgsl` and, where
/// the family needs them, the GEMM core `shaders/gemm_tile.wgsl` (matmul, conv) or the workgroup
/// reductions `shaders/reduce.wgsl` (norm, softmax, pool, mask_d).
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
    ($($file:literal),+) => {
        concat!(include_str!("../../../shaders/common.wgsl"), $(include_str!(concat!("../../../shaders/", $file))),+)
    };
}

impl Shader {
    /// The WGSL text: the prelude, the shared pieces the family uses, then its own file.
    pub fn source(self) -> &'static str {
        match self {
            Shader::Elementwise => kernel_source!("elementwise.wgsl"),
            Shader::Matmul => kernel_source!("gemm_tile.wgsl", "matmul.wgsl"),
            Shader::Conv => kernel_source!("gemm_tile.wgsl", "conv.wgsl"),
            Shader::Norm => kernel_source!("reduce.wgsl", "norm.wgsl"),
            Shader::Softmax => kernel_source!("reduce.wgsl", "softmax.wgsl"),
            Shader::Pool => kernel_source!("reduce.wgsl", "pool.wgsl"),
            Shader::Upsample => kernel_source!("upsample.wgsl"),
            Shader::Layout => kernel_source!("layout.wgsl"),
            Shader::WindowAttention => kernel_source!("window_attention.wgsl"),
            Shader::RoiAlign => kernel_source!("roi_align.wgsl"),
            Shader::MaskD => kernel_source!("reduce.wgsl", "mask_d.wgsl"),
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

/// One entry point of one kernel file, specialised by the values of its WGSL `override`
/// constants (a pipeline per combination: the switches cost nothing at run time).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Kernel {
    /// The kernel file.
    pub shader: Shader,
    /// The entry point.
    pub entry: &'static str,
    /// (name, value) of the overrides set; the rest keep their WGSL defaults.
    overrides: [Option<(&'static str, u32)>; 4],
}

impl Kernel {
    /// Entry point `entry` of `shader`, its overrides at their defaults.
    pub fn new(shader: Shader, entry: &'static str) -> Self {
        Kernel { shader, entry, overrides: [None; 4] }
    }

    /// The same kernel with override `name` set to `value` (a `bool` override takes 0 or 1).
    pub fn with(mut self, name: &'static str, value: u32) -> Self {
        let slot = self.overrides.iter().position(Option::is_none).expect("at most 4 overrides per kernel");
        self.overrides[slot] = Some((name, value));
        self
    }
}

impl From<(Shader, &'static str)> for Kernel {
    fn from((shader, entry): (Shader, &'static str)) -> Self {
        Kernel::new(shader, entry)
    }
}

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
        let module = modules.entry(kernel.shader).or_insert_with(|| {
            self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(kernel.entry),
                source: wgpu::ShaderSource::Wgsl(kernel.shader.source().into()),
            })
        });
        let constants: Vec<(&str, f64)> = kernel.overrides.iter().flatten().map(|&(n, v)| (n, v as f64)).collect();
        let pipeline = Arc::new(self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(kernel.entry),
            layout: None,
            module,
            entry_point: Some(kernel.entry),
            compilation_options: wgpu::PipelineCompilationOptions { constants: &constants, ..Default::default() },
            cache: None,
        }));
        pipelines.insert(kernel, pipeline.clone());
        pipeline
    }
}
