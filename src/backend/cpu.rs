//! The CPU reference backend: plain Rust loops over host tensors, the oracle for the GPU path.

use super::Backend;
use crate::error::Result;
use crate::ops::{self, Activation, BinaryOp, Conv2d, ConvTranspose2d, MaskD, MaxPool2d, ResizeMode, RoiAlign, SliceAxis, WindowAttention};
use crate::tensor::{contiguous_strides, Tensor};

/// The pure-Rust reference backend. Tensors are host [`Tensor`]s.
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuBackend;

impl CpuBackend {
    /// A CPU backend.
    pub fn new() -> Self {
        CpuBackend
    }
}

/// `x * Φ(x)`, Φ the standard normal CDF via the exact error function.
pub fn gelu(x: f32) -> f32 {
    let x = x as f64;
    (0.5 * x * (1.0 + libm::erf(x * std::f64::consts::FRAC_1_SQRT_2))) as f32
}

/// Applies an activation to one value.
pub fn activate(x: f32, act: Activation) -> f32 {
    match act {
        Activation::None => x,
        Activation::Relu => x.max(0.0),
        Activation::Gelu => gelu(x),
        Activation::Sigmoid => 1.0 / (1.0 + (-x).exp()),
    }
}

/// Copies the elements of a `shape`-shaped strided view of `src` into a strided view of `dst`.
fn strided_copy(src: &[f32], src_offset: usize, src_strides: &[usize], dst: &mut [f32], dst_offset: usize, dst_strides: &[usize], shape: &[usize]) {
    let n: usize = shape.iter().product();
    for i in 0..n {
        let (mut rem, mut s, mut d) = (i, src_offset, dst_offset);
        for a in (0..shape.len()).rev() {
            let c = rem % shape[a];
            rem /= shape[a];
            s += c * src_strides[a];
            d += c * dst_strides[a];
        }
        dst[d] = src[s];
    }
}

impl Backend for CpuBackend {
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

    fn conv2d(&self, x: &Tensor, w: &Tensor, bias: Option<&Tensor>, residual: Option<&Tensor>, p: &Conv2d) -> Result<Tensor> {
        let out_shape = ops::conv2d_shape(x.shape(), w.shape(), bias.map(|b| b.shape()), p)?;
        if let Some(r) = residual {
            if r.shape() != out_shape {
                return Err(crate::Error::shape("conv2d", format!("residual {:?} must be {out_shape:?}", r.shape())));
            }
        }
        let g = Geometry { stride: p.stride, padding: p.padding, dilation: p.dilation, groups: p.groups, transposed: false };
        // The weight [Cout, Cin/g, kh, kw] is already, per group, the [cout_g, K] GEMM operand.
        Ok(conv_gemm(x, w.data(), (w.shape()[2], w.shape()[3]), bias, residual, out_shape, &g, p.activation))
    }

    fn conv_transpose2d(&self, x: &Tensor, w: &Tensor, bias: Option<&Tensor>, p: &ConvTranspose2d) -> Result<Tensor> {
        let out_shape = ops::conv_transpose2d_shape(x.shape(), w.shape(), bias.map(|b| b.shape()), p)?;
        // Reorder the weight [Cin, Cout/g, kh, kw] to per-group [cout_g, cin_g * kh * kw] rows.
        let (cin, cout_g, khw) = (w.shape()[0], w.shape()[1], w.shape()[2] * w.shape()[3]);
        let cin_g = cin / p.groups;
        let mut wm = vec![0.0f32; w.len()];
        for ci in 0..cin {
            let (grp, cg) = (ci / cin_g, ci % cin_g);
            for co in 0..cout_g {
                let src = &w.data()[(ci * cout_g + co) * khw..][..khw];
                wm[((grp * cout_g + co) * cin_g + cg) * khw..][..khw].copy_from_slice(src);
            }
        }
        let g = Geometry { stride: p.stride, padding: p.padding, dilation: p.dilation, groups: p.groups, transposed: true };
        Ok(conv_gemm(x, &wm, (w.shape()[2], w.shape()[3]), bias, None, out_shape, &g, p.activation))
    }

    fn batch_norm(&self, x: &Tensor, scale: &Tensor, shift: &Tensor) -> Result<Tensor> {
        let c = ops::channel_affine_check(x.shape(), scale.shape(), shift.shape())?;
        let inner: usize = x.shape()[2..].iter().product();
        let (s, t) = (scale.data(), shift.data());
        Ok(Tensor::from_fn(x.shape(), |i| {
            let ch = (i / inner) % c;
            x.data()[i] * s[ch] + t[ch]
        }))
    }

    fn matmul(&self, a: &Tensor, b: &Tensor, bias: Option<&Tensor>, transpose_b: bool, act: Activation) -> Result<Tensor> {
        let s = ops::matmul_shape(a.shape(), b.shape(), transpose_b, bias.map(|t| t.shape()))?;
        let (m, k, n) = (s.m, s.k, s.n);
        let mut out = vec![0.0f32; s.batch * m * n];
        for p in 0..s.batch {
            let (ia, ib) = s.operands(p);
            let am = &a.data()[ia * m * k..][..m * k];
            let bm = &b.data()[ib * k * n..][..k * n];
            let cm = &mut out[p * m * n..][..m * n];
            // b is [k, n] (row stride n) or, transposed, [n, k] read as k x n with strides (1, k).
            let (rsb, csb) = if transpose_b { (1, k as isize) } else { (n as isize, 1) };
            // SAFETY: am is m x k, bm holds k x n under (rsb, csb), cm is m x n; all in bounds.
            unsafe {
                matrixmultiply::sgemm(m, k, n, 1.0, am.as_ptr(), k as isize, 1, bm.as_ptr(), rsb, csb, 0.0, cm.as_mut_ptr(), n as isize, 1);
            }
            for crow in cm.chunks_mut(n.max(1)) {
                for (j, c) in crow.iter_mut().enumerate() {
                    *c = activate(*c + bias.map_or(0.0, |b| b.data()[j]), act);
                }
            }
        }
        Tensor::new(&s.out, out)
    }

    fn layer_norm(&self, x: &Tensor, gamma: &Tensor, beta: &Tensor, eps: f32) -> Result<Tensor> {
        let c = ops::layer_norm_check(x.shape(), gamma.shape(), beta.shape())?;
        let mut out = x.data().to_vec();
        for row in out.chunks_mut(c.max(1)) {
            let mean = row.iter().map(|&v| v as f64).sum::<f64>() / c as f64;
            let var = row.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / c as f64;
            let inv = 1.0 / (var + eps as f64).sqrt();
            for (j, v) in row.iter_mut().enumerate() {
                *v = ((*v as f64 - mean) * inv) as f32 * gamma.data()[j] + beta.data()[j];
            }
        }
        Tensor::new(x.shape(), out)
    }

    fn softmax(&self, x: &Tensor) -> Result<Tensor> {
        let c = *x.shape().last().ok_or_else(|| crate::Error::shape("softmax", "input must have rank >= 1"))?;
        let mut out = x.data().to_vec();
        for row in out.chunks_mut(c.max(1)) {
            let max = row.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
            let mut sum = 0.0f64;
            for v in row.iter_mut() {
                *v = (*v - max).exp();
                sum += *v as f64;
            }
            row.iter_mut().for_each(|v| *v = (*v as f64 / sum) as f32);
        }
        Tensor::new(x.shape(), out)
    }

    fn activation(&self, x: &Tensor, act: Activation) -> Result<Tensor> {
        Ok(Tensor::from_fn(x.shape(), |i| activate(x.data()[i], act)))
    }

    fn binary(&self, a: &Tensor, b: &Tensor, op: BinaryOp) -> Result<Tensor> {
        let out = ops::broadcast_shapes("binary", a.shape(), b.shape())?;
        let (sa, sb) = (ops::broadcast_strides(a.shape(), &out), ops::broadcast_strides(b.shape(), &out));
        Ok(Tensor::from_fn(&out, |i| {
            let (mut rem, mut ia, mut ib) = (i, 0, 0);
            for d in (0..out.len()).rev() {
                let c = rem % out[d];
                rem /= out[d];
                ia += c * sa[d];
                ib += c * sb[d];
            }
            let (x, y) = (a.data()[ia], b.data()[ib]);
            match op {
                BinaryOp::Add => x + y,
                BinaryOp::Mul => x * y,
            }
        }))
    }

    fn global_avg_pool(&self, x: &Tensor) -> Result<Tensor> {
        if x.rank() != 4 {
            return Err(crate::Error::shape("global_avg_pool", format!("input must be NCHW, got {:?}", x.shape())));
        }
        let hw = x.shape()[2] * x.shape()[3];
        let data = x.data().chunks(hw.max(1)).map(|p| (p.iter().map(|&v| v as f64).sum::<f64>() / hw as f64) as f32).collect();
        Tensor::new(&[x.shape()[0], x.shape()[1], 1, 1], data)
    }

    fn max_pool2d(&self, x: &Tensor, p: &MaxPool2d) -> Result<Tensor> {
        let out_shape = ops::max_pool2d_shape(x.shape(), p)?;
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

    fn resize(&self, x: &Tensor, size: (usize, usize), mode: ResizeMode) -> Result<Tensor> {
        let out_shape = ops::resize_shape(x.shape(), size)?;
        let (ih, iw) = (x.shape()[2], x.shape()[3]);
        let (oh, ow) = size;
        let (sy, sx) = (ih as f32 / oh as f32, iw as f32 / ow as f32);
        Ok(Tensor::from_fn(&out_shape, |i| {
            let (ox, oy, plane) = (i % ow, (i / ow) % oh, i / (oh * ow));
            let src = &x.data()[plane * ih * iw..][..ih * iw];
            match mode {
                ResizeMode::Nearest => {
                    let iy = ((oy as f32 * sy).floor() as usize).min(ih - 1);
                    let ix = ((ox as f32 * sx).floor() as usize).min(iw - 1);
                    src[iy * iw + ix]
                }
                ResizeMode::Bilinear => {
                    let (y0, y1, ly) = bilinear_taps(oy, sy, ih);
                    let (x0, x1, lx) = bilinear_taps(ox, sx, iw);
                    (1.0 - ly) * ((1.0 - lx) * src[y0 * iw + x0] + lx * src[y0 * iw + x1])
                        + ly * ((1.0 - lx) * src[y1 * iw + x0] + lx * src[y1 * iw + x1])
                }
            }
        }))
    }

    fn concat(&self, xs: &[&Tensor], dim: usize) -> Result<Tensor> {
        let shapes: Vec<&[usize]> = xs.iter().map(|t| t.shape()).collect();
        let out_shape = ops::concat_shape(&shapes, dim)?;
        let out_strides = contiguous_strides(&out_shape);
        let mut out = vec![0.0f32; out_shape.iter().product()];
        let mut start = 0;
        for t in xs {
            strided_copy(t.data(), 0, &t.strides(), &mut out, start * out_strides[dim], &out_strides, t.shape());
            start += t.shape()[dim];
        }
        Tensor::new(&out_shape, out)
    }

    fn permute(&self, x: &Tensor, dims: &[usize]) -> Result<Tensor> {
        let out_shape = ops::permute_shape(x.shape(), dims)?;
        let in_strides = x.strides();
        let src_strides: Vec<usize> = dims.iter().map(|&d| in_strides[d]).collect();
        let mut out = vec![0.0f32; x.len()];
        strided_copy(x.data(), 0, &src_strides, &mut out, 0, &contiguous_strides(&out_shape), &out_shape);
        Tensor::new(&out_shape, out)
    }

    fn reshape(&self, x: &Tensor, shape: &[usize]) -> Result<Tensor> {
        x.reshape(shape)
    }

    fn pad(&self, x: &Tensor, pads: &[(usize, usize)], value: f32) -> Result<Tensor> {
        let out_shape = ops::pad_shape(x.shape(), pads)?;
        let out_strides = contiguous_strides(&out_shape);
        let mut out = vec![value; out_shape.iter().product()];
        let offset: usize = pads.iter().zip(&out_strides).map(|((b, _), s)| b * s).sum();
        strided_copy(x.data(), 0, &x.strides(), &mut out, offset, &out_strides, x.shape());
        Tensor::new(&out_shape, out)
    }

    fn window_attention(&self, qkv: &Tensor, qkv_bias: &Tensor, rel_bias: &Tensor, p: &WindowAttention) -> Result<Tensor> {
        window_attention_ref(qkv, qkv_bias, rel_bias, p)
    }

    fn roi_align(&self, x: &Tensor, rois: &Tensor, p: &RoiAlign) -> Result<Tensor> {
        let out_shape = ops::roi_align_shape(x.shape(), rois.shape(), p)?;
        let [_, c, oh, ow] = out_shape;
        let (b, h, w) = (x.shape()[0], x.shape()[2], x.shape()[3]);
        let mut out = vec![0.0f32; out_shape.iter().product()];
        for (k, roi) in rois.data().chunks(5).enumerate() {
            let bi = roi[0] as usize;
            if roi[0] < 0.0 || bi >= b {
                return Err(crate::Error::shape("roi_align", format!("roi {k} names image {} of a batch of {b}", roi[0])));
            }
            let plane = |ch: usize| &x.data()[(bi * c + ch) * h * w..][..h * w];
            for ch in 0..c {
                let f = plane(ch);
                for py in 0..oh {
                    for px in 0..ow {
                        out[((k * c + ch) * oh + py) * ow + px] = roi_align_bin(f, h, w, roi, p, py, px);
                    }
                }
            }
        }
        Tensor::new(&out_shape, out)
    }

    fn mask_d(&self, frame: &Tensor, masks: &Tensor, boxes: &Tensor, crops: &Tensor, p: &MaskD) -> Result<Tensor> {
        crate::grasp::input::mask_d_reference(frame, masks, boxes, crops, p)
    }

    fn gather_rows(&self, x: &Tensor, rows: &Tensor) -> Result<Tensor> {
        let shape = ops::gather_rows_shape(x.shape(), rows.shape())?;
        let per: usize = x.shape()[1..].iter().product();
        let mut out = Vec::with_capacity(rows.len() * per);
        for &r in rows.data() {
            let r = r as usize;
            if r >= x.shape()[0] {
                return Err(crate::Error::shape("gather_rows", format!("row {r} of {:?}", x.shape())));
            }
            out.extend_from_slice(&x.data()[r * per..(r + 1) * per]);
        }
        Tensor::new(&shape, out)
    }

    fn slice(&self, x: &Tensor, s: SliceAxis) -> Result<Tensor> {
        let out_shape = ops::slice_shape(x.shape(), &s)?;
        let mut src_strides = x.strides();
        let offset = s.start * src_strides[s.dim];
        src_strides[s.dim] *= s.step;
        let mut out = vec![0.0f32; out_shape.iter().product()];
        strided_copy(x.data(), offset, &src_strides, &mut out, 0, &contiguous_strides(&out_shape), &out_shape);
        Tensor::new(&out_shape, out)
    }
}

/// The reference window attention (see [`Backend::window_attention`]): for each image, window
/// and head, gathers the window's tokens from the shifted, padded frame, computes
/// `softmax(q·kᵀ · d^-½ + bias + mask) · v` with an ordinary max-subtracted softmax, and writes
/// each real token's output back at its unshifted position.
fn window_attention_ref(qkv: &Tensor, qkv_bias: &Tensor, rel_bias: &Tensor, p: &WindowAttention) -> Result<Tensor> {
    let g = ops::window_attention_shape(qkv.shape(), qkv_bias.shape(), rel_bias.shape(), p)?;
    let (c, heads) = (g.channels, p.heads);
    let hd = c / heads;
    let (wh, ww) = p.window;
    let n = wh * ww;
    let scale = (hd as f32).powf(-0.5);
    let mut out = vec![0.0f32; g.batch * g.h * g.w * c];
    // Frame position of window token t of window (wy, wx): None for padding.
    let token = |wy: usize, wx: usize, t: usize| -> (Option<(usize, usize)>, usize, usize) {
        let (ys, xs) = (wy * wh + t / ww, wx * ww + t % ww);
        let (y, x) = ((ys + g.shift.0) % g.pad_h, (xs + g.shift.1) % g.pad_w);
        ((y < g.h && x < g.w).then_some((y, x)), ys, xs)
    };
    for b in 0..g.batch {
        for wy in 0..g.pad_h / wh {
            for wx in 0..g.pad_w / ww {
                for h in 0..heads {
                    let vec_of = |t: usize, part: usize| -> Vec<f32> {
                        let off = part * c + h * hd;
                        match token(wy, wx, t).0 {
                            Some((y, x)) => qkv.data()[((b * g.h + y) * g.w + x) * 3 * c + off..][..hd].to_vec(),
                            None => qkv_bias.data()[off..off + hd].to_vec(),
                        }
                    };
                    let ks: Vec<Vec<f32>> = (0..n).map(|t| vec_of(t, 1)).collect();
                    let vs: Vec<Vec<f32>> = (0..n).map(|t| vec_of(t, 2)).collect();
                    for i in 0..n {
                        let (pos, yi, xi) = token(wy, wx, i);
                        let Some((y, x)) = pos else { continue };
                        let q: Vec<f32> = vec_of(i, 0).iter().map(|v| v * scale).collect();
                        let mut s: Vec<f32> = (0..n)
                            .map(|j| {
                                let dot: f32 = q.iter().zip(&ks[j]).map(|(a, b)| a * b).sum();
                                let (_, yj, xj) = token(wy, wx, j);
                                let mask = if g.masked() && g.region(p.window, yi, xi) != g.region(p.window, yj, xj) { -100.0 } else { 0.0 };
                                dot + rel_bias.data()[(h * n + i) * n + j] + mask
                            })
                            .collect();
                        let m = s.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
                        let mut sum = 0.0f32;
                        s.iter_mut().for_each(|v| {
                            *v = (*v - m).exp();
                            sum += *v;
                        });
                        let o = &mut out[((b * g.h + y) * g.w + x) * c + h * hd..][..hd];
                        for (j, v) in vs.iter().enumerate() {
                            let a = s[j] / sum;
                            o.iter_mut().zip(v).for_each(|(o, v)| *o += a * v);
                        }
                    }
                }
            }
        }
    }
    Tensor::new(&[g.batch, g.h, g.w, c], out)
}

/// torchvision's `bilinear_interpolate` of roi_align: 0 outside [-1, size], clamped inside.
fn roi_bilinear(f: &[f32], h: usize, w: usize, mut y: f32, mut x: f32) -> f32 {
    if y < -1.0 || y > h as f32 || x < -1.0 || x > w as f32 {
        return 0.0;
    }
    y = y.max(0.0);
    x = x.max(0.0);
    let (mut y0, mut x0) = (y as usize, x as usize);
    let (y1, x1);
    if y0 >= h - 1 {
        y0 = h - 1;
        y1 = h - 1;
        y = y0 as f32;
    } else {
        y1 = y0 + 1;
    }
    if x0 >= w - 1 {
        x0 = w - 1;
        x1 = w - 1;
        x = x0 as f32;
    } else {
        x1 = x0 + 1;
    }
    let (ly, lx) = (y - y0 as f32, x - x0 as f32);
    let (hy, hx) = (1.0 - ly, 1.0 - lx);
    hy * hx * f[y0 * w + x0] + hy * lx * f[y0 * w + x1] + ly * hx * f[y1 * w + x0] + ly * lx * f[y1 * w + x1]
}

/// One output bin of torchvision's `roi_align` forward.
fn roi_align_bin(f: &[f32], h: usize, w: usize, roi: &[f32], p: &RoiAlign, py: usize, px: usize) -> f32 {
    let offset = if p.aligned { 0.5 } else { 0.0 };
    let (x1, y1) = (roi[1] * p.spatial_scale - offset, roi[2] * p.spatial_scale - offset);
    let (x2, y2) = (roi[3] * p.spatial_scale - offset, roi[4] * p.spatial_scale - offset);
    let (mut rw, mut rh) = (x2 - x1, y2 - y1);
    if !p.aligned {
        rw = rw.max(1.0);
        rh = rh.max(1.0);
    }
    let (bh, bw) = (rh / p.output.0 as f32, rw / p.output.1 as f32);
    let gh = if p.sampling_ratio > 0 { p.sampling_ratio } else { (rh / p.output.0 as f32).ceil() as usize };
    let gw = if p.sampling_ratio > 0 { p.sampling_ratio } else { (rw / p.output.1 as f32).ceil() as usize };
    let count = (gh * gw).max(1) as f32;
    let mut sum = 0.0f32;
    for iy in 0..gh {
        let y = y1 + py as f32 * bh + (iy as f32 + 0.5) * bh / gh as f32;
        for ix in 0..gw {
            let x = x1 + px as f32 * bw + (ix as f32 + 0.5) * bw / gw as f32;
            sum += roi_bilinear(f, h, w, y, x);
        }
    }
    sum / count
}

/// Geometry of a convolution computed by [`conv_gemm`].
struct Geometry {
    stride: (usize, usize),
    padding: (usize, usize),
    dilation: (usize, usize),
    groups: usize,
    transposed: bool,
}

/// The input row (or column) that kernel tap `k` reads for output index `o`, if any: a regular
/// convolution reads `o * s + k * d - p`; a transposed one the input whose stride-spaced
/// footprint covers `o`, `(o + p - k * d) / s` when that divides exactly.
fn tap(o: usize, k: usize, s: usize, p: usize, d: usize, n: usize, transposed: bool) -> Option<usize> {
    let i = if transposed {
        let t = (o + p) as isize - (k * d) as isize;
        if t < 0 || t as usize % s != 0 {
            return None;
        }
        t as usize / s
    } else {
        let t = (o * s + k * d) as isize - p as isize;
        if t < 0 {
            return None;
        }
        t as usize
    };
    (i < n).then_some(i)
}

/// Convolution (or transposed convolution) as a GEMM per (image, group): the input is unrolled
/// column-block by column-block into `[K, cols]` (K = cin_g * kh * kw) and multiplied by the
/// `[cout_g, K]` weight rows with a blocked, multithreaded SGEMM (`matrixmultiply`). Epilogue:
/// bias, residual, activation.
#[allow(clippy::too_many_arguments)]
fn conv_gemm(x: &Tensor, wm: &[f32], k: (usize, usize), bias: Option<&Tensor>, residual: Option<&Tensor>, out_shape: [usize; 4], g: &Geometry, act: Activation) -> Tensor {
    use rayon::prelude::*;
    let [n, cout, oh, ow] = out_shape;
    let (cin, ih, iw) = (x.shape()[1], x.shape()[2], x.shape()[3]);
    let (cin_g, cout_g) = (cin / g.groups, cout / g.groups);
    let kdim = cin_g * k.0 * k.1;
    let npix = oh * ow;
    // Column blocks of about 1 MiB of unrolled input, so that they stay in cache.
    let block = (262_144 / kdim.max(1)).clamp(64, npix.max(64));
    let mut out = vec![0.0f32; n * cout * npix];
    let mut cols = vec![0.0f32; kdim * block];
    for b in 0..n {
        for grp in 0..g.groups {
            let xin = &x.data()[(b * cin + grp * cin_g) * ih * iw..][..cin_g * ih * iw];
            let planes = &mut out[(b * cout + grp * cout_g) * npix..][..cout_g * npix];
            for n0 in (0..npix).step_by(block) {
                let width = block.min(npix - n0);
                cols.par_chunks_mut(block).enumerate().for_each(|(kk, row)| {
                    let (ci, ky, kx) = (kk / (k.0 * k.1), (kk / k.1) % k.0, kk % k.1);
                    for (j, v) in row[..width].iter_mut().enumerate() {
                        let (oy, ox) = ((n0 + j) / ow, (n0 + j) % ow);
                        *v = match (tap(oy, ky, g.stride.0, g.padding.0, g.dilation.0, ih, g.transposed), tap(ox, kx, g.stride.1, g.padding.1, g.dilation.1, iw, g.transposed)) {
                            (Some(iy), Some(ix)) => xin[(ci * ih + iy) * iw + ix],
                            _ => 0.0,
                        };
                    }
                });
                let (w_rows, c) = (&wm[grp * cout_g * kdim..][..cout_g * kdim], &mut planes[n0..]);
                // SAFETY: the operands are in bounds: A is cout_g x kdim (row stride kdim), B is
                // kdim x width (row stride block) and C is cout_g x width inside the planes
                // (row stride npix), starting at column n0.
                unsafe {
                    matrixmultiply::sgemm(cout_g, kdim, width, 1.0, w_rows.as_ptr(), kdim as isize, 1, cols.as_ptr(), block as isize, 1, 0.0, c.as_mut_ptr(), npix as isize, 1);
                }
            }
        }
    }
    out.par_chunks_mut(npix.max(1)).enumerate().for_each(|(plane, vals)| {
        let co = plane % cout;
        let bv = bias.map_or(0.0, |t| t.data()[co]);
        let res = residual.map(|r| &r.data()[plane * npix..(plane + 1) * npix]);
        for (j, v) in vals.iter_mut().enumerate() {
            *v = activate(*v + bv + res.map_or(0.0, |r| r[j]), act);
        }
    });
    Tensor::new(&out_shape, out).expect("output sized from its shape")
}

/// PyTorch's bilinear source taps for output index `o` (align_corners=False):
/// the two input indices and the weight of the second.
pub fn bilinear_taps(o: usize, scale: f32, input: usize) -> (usize, usize, f32) {
    let src = ((o as f32 + 0.5) * scale - 0.5).max(0.0);
    let i0 = (src as usize).min(input - 1);
    let i1 = if i0 < input - 1 { i0 + 1 } else { i0 };
    (i0, i1, src - i0 as f32)
}
