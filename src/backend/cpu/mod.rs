//! The CPU backend: host tensors, the kernels in AVX-512 / AVX2 where the CPU has them (direct
//! convolutions, GEMM, attention, activations) and in portable Rust elsewhere, on one rayon pool;
//! the oracle for the GPU path.

use super::kernels::{DomainKernels, Kernels, MaskDDims};
use crate::core::error::Result;
use crate::core::sampling::bilinear_taps;
use crate::core::shapes::{
    self, Activation, BinaryOp, Conv2d, ConvTranspose2d, MaskD, MatmulShape, MaxPool2d, ResizeMode, RoiAlign,
    SliceAxis, WindowAttention, WindowGeometry,
};
use crate::core::tensor::{contiguous_strides, Tensor};
use activation::{activate_in_place, exp_f32};

pub(crate) mod activation;
mod attention;
mod conv;
mod direct_conv;
mod epilogue;
mod gemm;
mod isa;
pub mod mask_d;
mod roi_align;
#[cfg(target_arch = "x86_64")]
mod simd;

/// The pure-Rust reference backend. Tensors are host [`Tensor`]s.
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuBackend;

impl CpuBackend {
    /// A CPU backend.
    pub fn new() -> Self {
        CpuBackend
    }
}

/// A copy of `src` made in parallel chunks of `chunk` floats, each chunk then transformed in
/// place by `f(chunk index, chunk)` on the task that copied it (no serial copy first).
fn copied_in_parallel(src: &[f32], chunk: usize, f: impl Fn(usize, &mut [f32]) + Sync) -> Vec<f32> {
    use rayon::prelude::*;
    let chunk = chunk.max(1);
    let mut out: Vec<f32> = Vec::with_capacity(src.len());
    out.spare_capacity_mut()[..src.len()].par_chunks_mut(chunk).zip(src.par_chunks(chunk)).enumerate().for_each(
        |(i, (dst, s))| {
            for (d, &v) in dst.iter_mut().zip(s) {
                d.write(v);
            }
            // SAFETY: every element of `dst` was written just above.
            let dst = unsafe { &mut *(dst as *mut [std::mem::MaybeUninit<f32>] as *mut [f32]) };
            f(i, dst);
        },
    );
    // SAFETY: the chunks cover all `src.len()` elements, each written above.
    unsafe { out.set_len(src.len()) };
    out
}

isa::per_isa! {
    /// Layer norm of each `c`-float row of `rows` in place: mean and variance in f64 (eight
    /// running partial sums, so that the sums vectorise), `(x - mean) / sqrt(var + eps) * gamma +
    /// beta`; compiled for the widest instruction set the CPU has.
    fn layer_norm_rows(rows: &mut [f32], c: usize, gamma: &[f32], beta: &[f32], eps: f32) => layer_norm_each
}

/// [`layer_norm_rows`], inlined into its caller.
#[inline(always)]
fn layer_norm_each(rows: &mut [f32], c: usize, gamma: &[f32], beta: &[f32], eps: f32) {
    /// `Σ f(v)` over `row` in f64, as eight interleaved partial sums.
    #[inline(always)]
    fn sum(row: &[f32], f: impl Fn(f64) -> f64) -> f64 {
        let mut acc = [0.0f64; 8];
        let mut chunks = row.chunks_exact(8);
        for ch in &mut chunks {
            for (a, &v) in acc.iter_mut().zip(ch) {
                *a += f(v as f64);
            }
        }
        acc.iter().sum::<f64>() + chunks.remainder().iter().map(|&v| f(v as f64)).sum::<f64>()
    }
    for row in rows.chunks_mut(c) {
        let mean = sum(row, |v| v) / c as f64;
        let var = sum(row, |v| (v - mean) * (v - mean)) / c as f64;
        let inv = 1.0 / (var + eps as f64).sqrt();
        for ((v, &g), &b) in row.iter_mut().zip(gamma).zip(beta) {
            *v = ((*v as f64 - mean) * inv) as f32 * g + b;
        }
    }
}

/// Copies the elements of a `shape`-shaped strided view of `src` into a strided view of `dst`,
/// one innermost row at a time (a slice copy where both rows are contiguous).
fn strided_copy(
    src: &[f32],
    src_offset: usize,
    src_strides: &[usize],
    dst: &mut [f32],
    dst_offset: usize,
    dst_strides: &[usize],
    shape: &[usize],
) {
    let Some((&len, outer)) = shape.split_last() else {
        dst[dst_offset] = src[src_offset];
        return;
    };
    let (ss, ds) = (src_strides[outer.len()], dst_strides[outer.len()]);
    let rows: usize = outer.iter().product();
    if len == 0 {
        return;
    }
    for r in 0..rows {
        let (mut rem, mut s, mut d) = (r, src_offset, dst_offset);
        for a in (0..outer.len()).rev() {
            let c = rem % outer[a];
            rem /= outer[a];
            s += c * src_strides[a];
            d += c * dst_strides[a];
        }
        if ss == 1 && ds == 1 {
            dst[d..d + len].copy_from_slice(&src[s..s + len]);
        } else {
            for j in 0..len {
                dst[d + j * ds] = src[s + j * ss];
            }
        }
    }
}

impl Kernels for CpuBackend {
    type Tensor = Tensor;

    fn name(&self) -> String {
        "cpu".into()
    }

    fn upload(&self, t: &Tensor) -> Result<Tensor> {
        Ok(t.clone())
    }

    fn download(&self, ts: &[&Tensor]) -> Result<Vec<Tensor>> {
        Ok(ts.iter().map(|t| (*t).clone()).collect())
    }

    fn shape<'a>(&self, t: &'a Tensor) -> &'a [usize] {
        t.shape()
    }

    fn conv2d(
        &self,
        x: &Tensor,
        w: &Tensor,
        bias: Option<&Tensor>,
        residual: Option<&Tensor>,
        p: &Conv2d,
        out: [usize; 4],
    ) -> Result<Tensor> {
        Ok(conv::conv2d(x, w, bias, residual, p, out))
    }

    fn conv_transpose2d(
        &self,
        x: &Tensor,
        w: &Tensor,
        bias: Option<&Tensor>,
        p: &ConvTranspose2d,
        out: [usize; 4],
    ) -> Result<Tensor> {
        Ok(conv::conv_transpose2d(x, w, bias, p, out))
    }

    fn batch_norm(&self, x: &Tensor, scale: &Tensor, shift: &Tensor, c: usize) -> Result<Tensor> {
        let inner: usize = x.shape()[2..].iter().product();
        let (s, t) = (scale.data(), shift.data());
        Ok(Tensor::from_fn(x.shape(), |i| {
            let ch = (i / inner) % c;
            x.data()[i] * s[ch] + t[ch]
        }))
    }

    fn matmul(
        &self,
        a: &Tensor,
        b: &Tensor,
        bias: Option<&Tensor>,
        transpose_b: bool,
        act: Activation,
        s: &MatmulShape,
    ) -> Result<Tensor> {
        let (m, k, n) = (s.m, s.k, s.n);
        let mut out = vec![0.0f32; s.batch * m * n];
        for p in 0..s.batch {
            let (ia, ib) = s.operands(p);
            let am = &a.data()[ia * m * k..][..m * k];
            let bm = &b.data()[ib * k * n..][..k * n];
            let cm = &mut out[p * m * n..][..m * n];
            // b is [k, n] (row stride n) or, transposed, [n, k] read as k x n with strides (1, k).
            let (rs, cs) = if transpose_b { (1, k) } else { (n, 1) };
            let g = gemm::Gemm {
                m,
                k,
                n,
                a: am,
                lda: k,
                b: gemm::Rhs::Strided { b: bm, rs, cs },
                bias: bias.map(Tensor::data),
                act,
            };
            gemm::gemm(&g, cm, n, true);
        }
        Tensor::new(&s.out, out)
    }

    const LINEAR_WEIGHT_IN_OUT: bool = true;

    /// Packed once for the GEMM (`gemm::pack_rhs`: `weightᵀ`, `[in, out]`, panel after panel of
    /// output columns), so that [`Kernels::linear`] streams it in order and never repacks it.
    /// The tensor has the shape `[in, out]`; only [`Kernels::linear`] reads its data.
    fn upload_linear_weight(&self, w: &Tensor) -> Result<Tensor> {
        let (o, i) = (w.shape()[0], w.shape()[1]);
        Tensor::new(&[i, o], gemm::pack_rhs(w.data(), 1, i, i, o))
    }

    fn linear(
        &self,
        x: &Tensor,
        weight: &Tensor,
        bias: Option<&Tensor>,
        act: Activation,
        s: &MatmulShape,
    ) -> Result<Tensor> {
        let g = gemm::Gemm {
            m: s.m,
            k: s.k,
            n: s.n,
            a: x.data(),
            lda: s.k,
            b: gemm::Rhs::Panels(weight.data()),
            bias: bias.map(Tensor::data),
            act,
        };
        Tensor::new(&s.out, gemm::gemm_new(&g, true))
    }

    fn layer_norm(&self, x: &Tensor, gamma: &Tensor, beta: &Tensor, eps: f32, c: usize) -> Result<Tensor> {
        let c = c.max(1);
        let rows_per_task = (x.len() / c).div_ceil(rayon::current_num_threads() * 4).max(1);
        // Each task copies its rows into the output and normalises them there.
        let out = copied_in_parallel(x.data(), c * rows_per_task, |_, rows| {
            layer_norm_rows(rows, c, gamma.data(), beta.data(), eps)
        });
        Tensor::new(x.shape(), out)
    }

    fn softmax(&self, x: &Tensor, c: usize) -> Result<Tensor> {
        let mut out = x.data().to_vec();
        for row in out.chunks_mut(c.max(1)) {
            let max = row.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
            let mut sum = 0.0f64;
            for v in row.iter_mut() {
                *v = exp_f32(*v - max);
                sum += *v as f64;
            }
            row.iter_mut().for_each(|v| *v = (*v as f64 / sum) as f32);
        }
        Tensor::new(x.shape(), out)
    }

    fn activation(&self, x: &Tensor, act: Activation) -> Result<Tensor> {
        let mut out = x.data().to_vec();
        use rayon::prelude::*;
        out.par_chunks_mut(16_384).for_each(|c| activate_in_place(c, act));
        Tensor::new(x.shape(), out)
    }

    fn binary(&self, a: &Tensor, b: &Tensor, op: BinaryOp, out: &[usize]) -> Result<Tensor> {
        let apply = move |x: f32, y: f32| match op {
            BinaryOp::Add => x + y,
            BinaryOp::Mul => x * y,
        };
        if a.shape() == b.shape() {
            const CHUNK: usize = 16_384;
            let data = copied_in_parallel(a.data(), CHUNK, |i, x| {
                x.iter_mut().zip(&b.data()[i * CHUNK..]).for_each(|(x, y)| *x = apply(*x, *y))
            });
            return Tensor::new(out, data);
        }
        let (sa, sb) = (shapes::broadcast_strides(a.shape(), out), shapes::broadcast_strides(b.shape(), out));
        let Some((&last, outer)) = out.split_last() else {
            return Tensor::new(out, vec![apply(a.data()[0], b.data()[0])]);
        };
        let total: usize = out.iter().product();
        if total == 0 {
            return Tensor::new(out, Vec::new());
        }
        // Row by row of the last axis (each operand's row contiguous or one broadcast value),
        // rows in parallel.
        let (la, lb) = (sa[outer.len()], sb[outer.len()]);
        let rows_per_task = (16_384 / last).max(1);
        use rayon::prelude::*;
        let mut data = vec![0.0f32; total];
        data.par_chunks_mut(last * rows_per_task).enumerate().for_each(|(t, chunk)| {
            for (r, row) in chunk.chunks_mut(last).enumerate() {
                let (mut rem, mut ia, mut ib) = (t * rows_per_task + r, 0, 0);
                for d in (0..outer.len()).rev() {
                    let c = rem % outer[d];
                    rem /= outer[d];
                    ia += c * sa[d];
                    ib += c * sb[d];
                }
                let (ad, bd) = (a.data(), b.data());
                match (la, lb) {
                    (0, 0) => row.fill(apply(ad[ia], bd[ib])),
                    (0, _) => row.iter_mut().zip(&bd[ib..ib + last]).for_each(|(o, &y)| *o = apply(ad[ia], y)),
                    (_, 0) => row.iter_mut().zip(&ad[ia..ia + last]).for_each(|(o, &x)| *o = apply(x, bd[ib])),
                    _ => row
                        .iter_mut()
                        .zip(ad[ia..ia + last].iter().zip(&bd[ib..ib + last]))
                        .for_each(|(o, (&x, &y))| *o = apply(x, y)),
                }
            }
        });
        Tensor::new(out, data)
    }

    fn global_avg_pool(&self, x: &Tensor) -> Result<Tensor> {
        let hw = x.shape()[2] * x.shape()[3];
        let data =
            x.data().chunks(hw.max(1)).map(|p| (p.iter().map(|&v| v as f64).sum::<f64>() / hw as f64) as f32).collect();
        Tensor::new(&[x.shape()[0], x.shape()[1], 1, 1], data)
    }

    fn max_pool2d(&self, x: &Tensor, p: &MaxPool2d, out_shape: [usize; 4]) -> Result<Tensor> {
        let [_, _, oh, ow] = out_shape;
        let (ih, iw) = (x.shape()[2], x.shape()[3]);
        Ok(Tensor::from_fn(&out_shape, |i| {
            let (ox, oy, plane) = (i % ow, (i / ow) % oh, i / (oh * ow));
            let mut m = f32::NEG_INFINITY;
            for ky in 0..p.kernel.0 {
                let iy = (oy * p.stride.0 + ky * p.dilation.0) as isize - p.padding.0 as isize;
                for kx in 0..p.kernel.1 {
                    let ix = (ox * p.stride.1 + kx * p.dilation.1) as isize - p.padding.1 as isize;
                    if iy >= 0 && iy < ih as isize && ix >= 0 && ix < iw as isize {
                        let v = x.data()[(plane * ih + iy as usize) * iw + ix as usize];
                        if v > m || v.is_nan() {
                            m = v;
                        }
                    }
                }
            }
            m
        }))
    }

    fn resize(&self, x: &Tensor, mode: ResizeMode, out_shape: [usize; 4]) -> Result<Tensor> {
        let (ih, iw) = (x.shape()[2], x.shape()[3]);
        let [_, _, oh, ow] = out_shape;
        let (sy, sx) = (ih as f32 / oh as f32, iw as f32 / ow as f32);
        let total: usize = out_shape.iter().product();
        if total == 0 {
            return Tensor::new(&out_shape, Vec::new());
        }
        // Output rows in parallel; each column's taps computed once, for the mode in use only.
        let nearest = |o: usize, s: f32, n: usize| ((o as f32 * s).floor() as usize).min(n - 1);
        let x_near: Vec<usize> =
            if mode == ResizeMode::Nearest { (0..ow).map(|ox| nearest(ox, sx, iw)).collect() } else { Vec::new() };
        let x_taps: Vec<(usize, usize, f32)> = if mode == ResizeMode::Bilinear {
            (0..ow).map(|ox| bilinear_taps(ox, sx, iw)).collect()
        } else {
            Vec::new()
        };
        use rayon::prelude::*;
        let mut data = vec![0.0f32; total];
        data.par_chunks_mut(ow).enumerate().for_each(|(r, row)| {
            let (oy, plane) = (r % oh, r / oh);
            let src = &x.data()[plane * ih * iw..][..ih * iw];
            match mode {
                ResizeMode::Nearest => {
                    let line = &src[nearest(oy, sy, ih) * iw..][..iw];
                    row.iter_mut().zip(&x_near).for_each(|(o, &ix)| *o = line[ix]);
                }
                ResizeMode::Bilinear => {
                    let (y0, y1, ly) = bilinear_taps(oy, sy, ih);
                    for (o, &(x0, x1, lx)) in row.iter_mut().zip(&x_taps) {
                        *o = (1.0 - ly) * ((1.0 - lx) * src[y0 * iw + x0] + lx * src[y0 * iw + x1])
                            + ly * ((1.0 - lx) * src[y1 * iw + x0] + lx * src[y1 * iw + x1]);
                    }
                }
            }
        });
        Tensor::new(&out_shape, data)
    }

    fn concat(&self, xs: &[&Tensor], dim: usize, out_shape: &[usize]) -> Result<Tensor> {
        let out_strides = contiguous_strides(out_shape);
        let mut out = vec![0.0f32; out_shape.iter().product()];
        let mut start = 0;
        for t in xs {
            strided_copy(t.data(), 0, &t.strides(), &mut out, start * out_strides[dim], &out_strides, t.shape());
            start += t.shape()[dim];
        }
        Tensor::new(out_shape, out)
    }

    fn permute(&self, x: &Tensor, dims: &[usize], out_shape: &[usize]) -> Result<Tensor> {
        let in_strides = x.strides();
        let src_strides: Vec<usize> = dims.iter().map(|&d| in_strides[d]).collect();
        let mut out = vec![0.0f32; x.len()];
        strided_copy(x.data(), 0, &src_strides, &mut out, 0, &contiguous_strides(out_shape), out_shape);
        Tensor::new(out_shape, out)
    }

    fn reshape(&self, x: &Tensor, shape: &[usize]) -> Result<Tensor> {
        x.reshape(shape)
    }

    fn pad(&self, x: &Tensor, pads: &[(usize, usize)], value: f32, out_shape: &[usize]) -> Result<Tensor> {
        let out_strides = contiguous_strides(out_shape);
        let mut out = vec![value; out_shape.iter().product()];
        let offset: usize = pads.iter().zip(&out_strides).map(|((b, _), s)| b * s).sum();
        strided_copy(x.data(), 0, &x.strides(), &mut out, offset, &out_strides, x.shape());
        Tensor::new(out_shape, out)
    }

    fn gather_rows(&self, x: &Tensor, rows: &Tensor, shape: &[usize]) -> Result<Tensor> {
        let per: usize = x.shape()[1..].iter().product();
        let mut out = Vec::with_capacity(rows.len() * per);
        for &r in rows.data() {
            let r = r as usize;
            if r >= x.shape()[0] {
                return Err(crate::Error::shape("gather_rows", format!("row {r} of {:?}", x.shape())));
            }
            out.extend_from_slice(&x.data()[r * per..(r + 1) * per]);
        }
        Tensor::new(shape, out)
    }

    fn slice(&self, x: &Tensor, s: SliceAxis, out_shape: &[usize]) -> Result<Tensor> {
        let mut src_strides = x.strides();
        let offset = s.start * src_strides[s.dim];
        src_strides[s.dim] *= s.step;
        let mut out = vec![0.0f32; out_shape.iter().product()];
        strided_copy(x.data(), offset, &src_strides, &mut out, 0, &contiguous_strides(out_shape), out_shape);
        Tensor::new(out_shape, out)
    }
}

/// The cascade's domain operations on the host.
impl DomainKernels for CpuBackend {
    fn window_attention(
        &self,
        qkv: &Tensor,
        qkv_bias: &Tensor,
        rel_bias: &Tensor,
        p: &WindowAttention,
        g: &WindowGeometry,
    ) -> Result<Tensor> {
        attention::window_attention(qkv, qkv_bias, rel_bias, p, g)
    }

    fn roi_align(&self, x: &Tensor, rois: &Tensor, p: &RoiAlign, out: [usize; 4]) -> Result<Tensor> {
        roi_align::roi_align(x, rois, p, out)
    }

    fn mask_d(
        &self,
        frame: &Tensor,
        masks: &Tensor,
        boxes: &Tensor,
        crops: &Tensor,
        p: &MaskD,
        dims: MaskDDims,
    ) -> Result<Tensor> {
        mask_d::mask_d(frame, masks, boxes, crops, p, dims)
    }
}
