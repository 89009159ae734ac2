//! The GPU's kernels, one file per WGSL kernel family (`shaders/<family>.wgsl`): each holds its
//! uniform block, its bindings and its dispatches. [`Kernels`] for [`GpuBackend`] is here, one
//! line per operation.

mod conv;
mod elementwise;
mod layout;
mod mask_d;
mod matmul;
mod norm;
mod pool;
mod roi_align;
mod softmax;
mod upsample;
mod window_attention;

use super::{GpuBackend, GpuTensor};
use crate::backend::kernels::{DomainKernels, Kernels, MaskDDims};
use crate::core::error::{Error, Result};
use crate::core::shapes::{
    Activation, BinaryOp, Conv2d, ConvTranspose2d, MaskD, MatmulShape, MaxPool2d, ResizeMode, RoiAlign, SliceAxis,
    WindowAttention, WindowGeometry,
};
use crate::core::tensor::Tensor;
use std::sync::Arc;

impl Kernels for GpuBackend {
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
        out: [usize; 4],
    ) -> Result<GpuTensor> {
        conv::conv2d(self, x, w, bias, residual, p, out)
    }

    fn conv_transpose2d(
        &self,
        x: &GpuTensor,
        w: &GpuTensor,
        bias: Option<&GpuTensor>,
        p: &ConvTranspose2d,
        out: [usize; 4],
    ) -> Result<GpuTensor> {
        conv::conv_transpose2d(self, x, w, bias, p, out)
    }

    fn batch_norm(&self, x: &GpuTensor, scale: &GpuTensor, shift: &GpuTensor, c: usize) -> Result<GpuTensor> {
        norm::batch_norm(self, x, scale, shift, c)
    }

    fn matmul(
        &self,
        a: &GpuTensor,
        b: &GpuTensor,
        bias: Option<&GpuTensor>,
        transpose_b: bool,
        act: Activation,
        s: &MatmulShape,
    ) -> Result<GpuTensor> {
        matmul::matmul(self, a, b, bias, transpose_b, act, s)
    }

    fn layer_norm(&self, x: &GpuTensor, gamma: &GpuTensor, beta: &GpuTensor, eps: f32, c: usize) -> Result<GpuTensor> {
        norm::layer_norm(self, x, gamma, beta, eps, c)
    }

    fn softmax(&self, x: &GpuTensor, c: usize) -> Result<GpuTensor> {
        softmax::softmax(self, x, c)
    }

    fn activation(&self, x: &GpuTensor, act: Activation) -> Result<GpuTensor> {
        elementwise::activation(self, x, act)
    }

    fn binary(&self, a: &GpuTensor, b: &GpuTensor, op: BinaryOp, out: &[usize]) -> Result<GpuTensor> {
        elementwise::binary(self, a, b, op, out)
    }

    fn global_avg_pool(&self, x: &GpuTensor) -> Result<GpuTensor> {
        pool::global_avg_pool(self, x)
    }

    fn max_pool2d(&self, x: &GpuTensor, p: &MaxPool2d, out: [usize; 4]) -> Result<GpuTensor> {
        pool::max_pool2d(self, x, p, out)
    }

    fn resize(&self, x: &GpuTensor, mode: ResizeMode, out: [usize; 4]) -> Result<GpuTensor> {
        upsample::resize(self, x, mode, out)
    }

    fn concat(&self, xs: &[&GpuTensor], dim: usize, out: &[usize]) -> Result<GpuTensor> {
        layout::concat(self, xs, dim, out)
    }

    fn permute(&self, x: &GpuTensor, dims: &[usize], out: &[usize]) -> Result<GpuTensor> {
        layout::permute(self, x, dims, out)
    }

    /// A view: the same buffer under another shape.
    fn reshape(&self, x: &GpuTensor, shape: &[usize]) -> Result<GpuTensor> {
        Ok(GpuTensor { buf: Arc::clone(&x.buf), shape: shape.to_vec() })
    }

    fn pad(&self, x: &GpuTensor, pads: &[(usize, usize)], value: f32, out: &[usize]) -> Result<GpuTensor> {
        layout::pad(self, x, pads, value, out)
    }

    fn slice(&self, x: &GpuTensor, s: SliceAxis, out: &[usize]) -> Result<GpuTensor> {
        layout::slice(self, x, s, out)
    }

    fn gather_rows(&self, x: &GpuTensor, rows: &GpuTensor, out: &[usize]) -> Result<GpuTensor> {
        layout::gather_rows(self, x, rows, out)
    }
}

/// The cascade's domain operations, each in its family's file.
impl DomainKernels for GpuBackend {
    fn window_attention(
        &self,
        qkv: &GpuTensor,
        qkv_bias: &GpuTensor,
        rel_bias: &GpuTensor,
        p: &WindowAttention,
        g: &WindowGeometry,
    ) -> Result<GpuTensor> {
        window_attention::window_attention(self, qkv, qkv_bias, rel_bias, p, g)
    }

    fn roi_align(&self, x: &GpuTensor, rois: &GpuTensor, p: &RoiAlign, out: [usize; 4]) -> Result<GpuTensor> {
        roi_align::roi_align(self, x, rois, p, out)
    }

    fn mask_d(
        &self,
        frame: &GpuTensor,
        masks: &GpuTensor,
        boxes: &GpuTensor,
        crops: &GpuTensor,
        p: &MaskD,
        dims: MaskDDims,
    ) -> Result<GpuTensor> {
        mask_d::mask_d(self, frame, masks, boxes, crops, p, dims)
    }
}

#[cfg(test)]
mod tests {
    use crate::backend::gpu::pipelines::Shader;
    use naga::TypeInner;

    fn module(shader: Shader) -> naga::Module {
        naga::front::wgsl::parse_str(shader.source()).unwrap_or_else(|e| panic!("{shader:?}: {e}"))
    }

    /// The members (name, byte offset) and size of the `Params` struct of `shader`'s WGSL.
    fn wgsl_params(shader: Shader) -> (Vec<(String, usize)>, usize) {
        let module = module(shader);
        let params = module.types.iter().find(|(_, t)| t.name.as_deref() == Some("Params"));
        match params.map(|(_, t)| &t.inner) {
            Some(TypeInner::Struct { members, span }) => (
                members.iter().map(|m| (m.name.clone().unwrap_or_default(), m.offset as usize)).collect(),
                *span as usize,
            ),
            _ => panic!("{shader:?}: no struct Params"),
        }
    }

    #[test]
    fn every_params_struct_is_laid_out_as_its_wgsl_struct() {
        macro_rules! pairs {
            ($($shader:ident => $params:ty),* $(,)?) => {
                [$((Shader::$shader, stringify!($params), <$params>::LAYOUT, std::mem::size_of::<$params>())),*]
            };
        }
        let pairs = pairs![
            Elementwise => super::elementwise::ElementwiseParams,
            Matmul => super::matmul::MatmulParams,
            Conv => super::conv::ConvParams,
            Norm => super::norm::NormParams,
            Softmax => super::softmax::SoftmaxParams,
            Pool => super::pool::PoolParams,
            Upsample => super::upsample::ResizeParams,
            Layout => super::layout::LayoutParams,
            WindowAttention => super::window_attention::WindowAttentionParams,
            RoiAlign => super::roi_align::RoiAlignParams,
            MaskD => super::mask_d::MaskDParams,
        ];
        for (shader, name, layout, size) in pairs {
            let (members, span) = wgsl_params(shader);
            let ours: Vec<(String, usize)> = layout.iter().map(|(n, o)| (n.to_string(), *o)).collect();
            assert_eq!(ours, members, "{name} against the Params struct of {shader:?} (names, byte offsets)");
            assert_eq!(size, span, "{name}: {size} bytes, the WGSL struct {span}");
            println!("{name}: {} fields, {size} bytes, as in {shader:?}'s WGSL", ours.len());
        }
    }

    /// Each family's binding constants name its WGSL file's storage buffers at their bindings
    /// (every one of them), and `Shader::uniform_binding` is the binding of its `Params`.
    #[test]
    fn every_binding_is_the_wgsl_variable_of_its_name() {
        let families = [
            (Shader::Elementwise, super::elementwise::BINDINGS),
            (Shader::Matmul, super::matmul::BINDINGS),
            (Shader::Conv, super::conv::BINDINGS),
            (Shader::Norm, super::norm::BINDINGS),
            (Shader::Softmax, super::softmax::BINDINGS),
            (Shader::Pool, super::pool::BINDINGS),
            (Shader::Upsample, super::upsample::BINDINGS),
            (Shader::Layout, super::layout::BINDINGS),
            (Shader::WindowAttention, super::window_attention::BINDINGS),
            (Shader::RoiAlign, super::roi_align::BINDINGS),
            (Shader::MaskD, super::mask_d::BINDINGS),
        ];
        for (shader, ours) in families {
            let module = module(shader);
            let mut storage = Vec::new();
            for (_, var) in module.global_variables.iter() {
                let (Some(name), Some(binding)) = (&var.name, &var.binding) else { continue };
                assert_eq!(binding.group, 0, "{shader:?}: {name} outside group 0");
                match var.space {
                    naga::AddressSpace::Uniform => assert_eq!(
                        binding.binding,
                        shader.uniform_binding(),
                        "{shader:?}: the Params block is at binding {}",
                        binding.binding
                    ),
                    _ => storage.push((name.to_uppercase(), binding.binding)),
                }
            }
            let mut ours: Vec<(String, u32)> = ours.iter().map(|(n, b)| (n.to_string(), *b)).collect();
            storage.sort();
            ours.sort();
            assert_eq!(ours, storage, "{shader:?}: the family's bindings against its WGSL's storage buffers");
            println!("{shader:?}: {} storage bindings as in its WGSL", ours.len());
        }
    }
}
