//! CPU convolutions on SGEMM (`matrixmultiply`'s single-threaded kernels; all parallelism is
//! rayon's, one pool): pointwise convolutions multiply the input planes directly (column blocks
//! in parallel), other convolutions unroll the input in blocks of output rows (im2col, one
//! contiguous or strided copy per kernel tap and row; each block unrolled and multiplied by one
//! thread, in its cache), stride-1 transposed convolutions run as the equivalent convolution with
//! the flipped kernel, and strided transposed convolutions multiply first and scatter-add the
//! products into the output (col2im), so that no multiply-by-inserted-zero is done. Bias,
//! residual and activation are one epilogue pass. Where the CPU has AVX-512 or AVX2, ungrouped
//! convolutions (any kernel, pointwise included, and any stride) and strided transposed
//! convolutions run on the direct kernels of [`super::direct_conv`] instead, with the epilogue
//! applied in registers.

use super::direct_conv;
use super::epilogue::{Epilogue, SharedOut};
use crate::core::shapes::{Conv2d, ConvTranspose2d};
use crate::Tensor;
use rayon::prelude::*;

/// Floats of unrolled input per im2col block (1 MiB: well inside one core's L2).
const BLOCK_FLOATS: usize = 1 << 18;

/// Columns per task of a parallel GEMM split by columns.
const MIN_COLUMNS: usize = 256;

/// `C[m x n] = A · B` split into column blocks over rayon's threads (A `m x k` under strides
/// `(rsa, csa)`, B row-major `k x n` with row stride `ldb`, C row-major with row stride `ldc`).
///
/// # Safety
/// As [`gemm`], for the whole `m x n` product.
#[allow(clippy::too_many_arguments)]
unsafe fn gemm_by_columns(
    m: usize,
    k: usize,
    n: usize,
    a: *const f32,
    rsa: isize,
    csa: isize,
    b: *const f32,
    ldb: usize,
    c: *mut f32,
    ldc: usize,
) {
    let tasks = rayon::current_num_threads().min(n / MIN_COLUMNS).max(1);
    let step = n.div_ceil(tasks);
    let (a, b, out) = (a as usize, b as usize, SharedOut(c));
    (0..n.div_ceil(step.max(1))).into_par_iter().for_each(|t| {
        let j0 = t * step;
        // SAFETY: task t reads columns j0.. of B and writes the disjoint columns j0.. of C.
        unsafe {
            gemm(
                m,
                k,
                step.min(n - j0),
                a as *const f32,
                rsa,
                csa,
                (b as *const f32).add(j0),
                ldb as isize,
                1,
                out.at(j0),
                ldc,
            )
        };
    });
}

/// `C[m x n] = A · B` (row-major C with row stride `ldc`) with A and B given by pointer and
/// (row, column) strides.
///
/// # Safety
/// `a` must hold `m x k` elements under strides `(rsa, csa)`, `b` `k x n` under `(rsb, csb)` and
/// `c` `m x n` under `(ldc, 1)`.
#[allow(clippy::too_many_arguments)]
unsafe fn gemm(
    m: usize,
    k: usize,
    n: usize,
    a: *const f32,
    rsa: isize,
    csa: isize,
    b: *const f32,
    rsb: isize,
    csb: isize,
    c: *mut f32,
    ldc: usize,
) {
    matrixmultiply::sgemm(m, k, n, 1.0, a, rsa, csa, b, rsb, csb, 0.0, c, ldc as isize, 1);
}

/// The output range `[lo, hi)` whose input index `o * s + off` falls inside `[0, n)`.
fn valid_range(off: isize, s: usize, n: usize, outputs: usize) -> (usize, usize) {
    let s = s as isize;
    let lo = if off < 0 { (-off + s - 1) / s } else { 0 };
    let hi = ((n as isize - off + s - 1) / s).max(0);
    let (lo, hi) = ((lo as usize).min(outputs), (hi as usize).min(outputs));
    (lo, hi.max(lo))
}

/// One plane's convolution geometry (single image, single group).
struct Plane<'a> {
    x: &'a [f32],
    ih: usize,
    iw: usize,
    oh: usize,
    ow: usize,
    k: (usize, usize),
    stride: (usize, usize),
    padding: (isize, isize),
    dilation: (usize, usize),
}

impl Plane<'_> {
    /// Unrolls output rows `r0 .. r0 + rows` into `cols` (`[cin_g * kh * kw, rows * ow]`).
    fn im2col(&self, r0: usize, rows: usize, cols: &mut [f32]) {
        let width = rows * self.ow;
        let (kh, kw) = self.k;
        cols.chunks_mut(width).enumerate().for_each(|(kk, dst)| {
            let (ci, ky, kx) = (kk / (kh * kw), (kk / kw) % kh, kk % kw);
            let plane = &self.x[ci * self.ih * self.iw..][..self.ih * self.iw];
            let off = (kx * self.dilation.1) as isize - self.padding.1;
            let (lo, hi) = valid_range(off, self.stride.1, self.iw, self.ow);
            for (r, d) in dst.chunks_mut(self.ow).enumerate() {
                let iy = ((r0 + r) * self.stride.0 + ky * self.dilation.0) as isize - self.padding.0;
                if iy < 0 || iy as usize >= self.ih || lo == hi {
                    d.fill(0.0);
                    continue;
                }
                let src = &plane[iy as usize * self.iw..][..self.iw];
                d[..lo].fill(0.0);
                d[hi..].fill(0.0);
                let start = (lo * self.stride.1) as isize + off;
                if self.stride.1 == 1 {
                    d[lo..hi].copy_from_slice(&src[start as usize..][..hi - lo]);
                } else {
                    for (j, v) in d[lo..hi].iter_mut().enumerate() {
                        *v = src[start as usize + j * self.stride.1];
                    }
                }
            }
        });
    }

    /// `out[cout_g, oh * ow] = wm[cout_g, K] · im2col(x)`, blocks of output rows in parallel.
    fn convolve(&self, cin_g: usize, wm: &[f32], cout_g: usize, out: &mut [f32]) {
        let (kh, kw) = self.k;
        let kdim = cin_g * kh * kw;
        let npix = self.oh * self.ow;
        let pointwise = kh == 1 && kw == 1 && self.stride == (1, 1) && self.padding == (0, 0);
        if pointwise {
            // SAFETY: wm is cout_g x cin_g, x is cin_g x npix, out is cout_g x npix.
            unsafe {
                gemm_by_columns(
                    cout_g,
                    kdim,
                    npix,
                    wm.as_ptr(),
                    kdim as isize,
                    1,
                    self.x.as_ptr(),
                    npix,
                    out.as_mut_ptr(),
                    npix,
                )
            };
            return;
        }
        // Blocks that fit a core's cache, and at least one per thread where the image allows.
        let rows =
            (BLOCK_FLOATS / (kdim * self.ow).max(1)).clamp(1, self.oh.div_ceil(rayon::current_num_threads()).max(1));
        let dst = SharedOut::new(out);
        (0..self.oh.div_ceil(rows)).into_par_iter().for_each_init(Vec::new, |cols: &mut Vec<f32>, blk| {
            let r0 = blk * rows;
            let width = rows.min(self.oh - r0) * self.ow;
            cols.resize(kdim * width, 0.0);
            self.im2col(r0, width / self.ow, cols);
            // SAFETY: wm is cout_g x kdim, cols holds kdim x width, and this task alone writes
            // the output block cout_g x width (row stride npix) at column r0 * ow.
            unsafe {
                gemm(
                    cout_g,
                    kdim,
                    width,
                    wm.as_ptr(),
                    kdim as isize,
                    1,
                    cols.as_ptr(),
                    width as isize,
                    1,
                    dst.at(r0 * self.ow),
                    npix,
                )
            };
        });
    }
}

/// Convolution of `[N, Cin, H, W]` by weights `[Cout, Cin/g, kh, kw]`.
pub fn conv2d(
    x: &Tensor,
    w: &Tensor,
    bias: Option<&Tensor>,
    residual: Option<&Tensor>,
    p: &Conv2d,
    out_shape: [usize; 4],
) -> Tensor {
    let k = (w.shape()[2], w.shape()[3]);
    let padding = (p.padding.0 as isize, p.padding.1 as isize);
    let epi = Epilogue { bias: bias.map(Tensor::data), residual: residual.map(Tensor::data), act: p.activation };
    convolution(x, w.data(), k, p.stride, padding, p.dilation, p.groups, out_shape, &epi)
}

/// The convolution driver: the direct kernel where it applies, else per (image, group) GEMMs.
#[allow(clippy::too_many_arguments)]
fn convolution(
    x: &Tensor,
    wm: &[f32],
    k: (usize, usize),
    stride: (usize, usize),
    padding: (isize, isize),
    dilation: (usize, usize),
    groups: usize,
    out_shape: [usize; 4],
    epi: &Epilogue,
) -> Tensor {
    let [n, cout, oh, ow] = out_shape;
    let (cin, ih, iw) = (x.shape()[1], x.shape()[2], x.shape()[3]);
    let (cin_g, cout_g) = (cin / groups, cout / groups);
    let kdim = cin_g * k.0 * k.1;
    if groups == 1 && padding.0 >= 0 && padding.1 >= 0 {
        let g = direct_conv::Geometry {
            n,
            cin,
            ih,
            iw,
            cout,
            oh,
            ow,
            kh: k.0,
            kw: k.1,
            stride,
            padding: (padding.0 as usize, padding.1 as usize),
            dilation,
        };
        if let Some(out) = direct_conv::conv(x.data(), wm, &g, epi) {
            return Tensor::new(&out_shape, out).expect("output sized from its shape");
        }
    }
    let mut out = vec![0.0f32; n * cout * oh * ow];
    for b in 0..n {
        for grp in 0..groups {
            let plane = Plane {
                x: &x.data()[(b * cin + grp * cin_g) * ih * iw..][..cin_g * ih * iw],
                ih,
                iw,
                oh,
                ow,
                k,
                stride,
                padding,
                dilation,
            };
            let dst = &mut out[(b * cout + grp * cout_g) * oh * ow..][..cout_g * oh * ow];
            plane.convolve(cin_g, &wm[grp * cout_g * kdim..][..cout_g * kdim], cout_g, dst);
        }
    }
    epi.apply(&mut out, oh * ow, cout);
    Tensor::new(&out_shape, out).expect("output sized from its shape")
}

/// Transposed convolution of `[N, Cin, H, W]` by weights `[Cin, Cout/g, kh, kw]`.
pub fn conv_transpose2d(
    x: &Tensor,
    w: &Tensor,
    bias: Option<&Tensor>,
    p: &ConvTranspose2d,
    out_shape: [usize; 4],
) -> Tensor {
    let (cin, cout_g, kh, kw) = (w.shape()[0], w.shape()[1], w.shape()[2], w.shape()[3]);
    let cin_g = cin / p.groups;
    let epi = Epilogue { bias: bias.map(Tensor::data), residual: None, act: p.activation };
    let full = ((kh - 1) * p.dilation.0, (kw - 1) * p.dilation.1);
    if p.stride == (1, 1) && full.0 >= p.padding.0 && full.1 >= p.padding.1 {
        // out[o] = Σ x[o + p - k d] w[k] = Σ x[o + k' d - (d (K-1) - p)] w[K-1-k']: a
        // convolution with the kernel flipped, in/out channels swapped and padding d (K-1) - p.
        let mut wm = vec![0.0f32; w.len()];
        for ci in 0..cin {
            let (grp, cg) = (ci / cin_g, ci % cin_g);
            for co in 0..cout_g {
                let src = &w.data()[(ci * cout_g + co) * kh * kw..][..kh * kw];
                let dst = &mut wm[((grp * cout_g + co) * cin_g + cg) * kh * kw..][..kh * kw];
                for (d, s) in dst.iter_mut().zip(src.iter().rev()) {
                    *d = *s;
                }
            }
        }
        let padding = ((full.0 - p.padding.0) as isize, (full.1 - p.padding.1) as isize);
        return convolution(x, &wm, (kh, kw), (1, 1), padding, p.dilation, p.groups, out_shape, &epi);
    }
    if p.groups == 1 && p.dilation == (1, 1) {
        let [n, cout, oh, ow] = out_shape;
        let g = direct_conv::Geometry {
            n,
            cin,
            ih: x.shape()[2],
            iw: x.shape()[3],
            cout,
            oh,
            ow,
            kh,
            kw,
            stride: p.stride,
            padding: p.padding,
            dilation: (1, 1),
        };
        if let Some(out) = direct_conv::conv_transpose(x.data(), w.data(), &g, &epi) {
            return Tensor::new(&out_shape, out).expect("output sized from its shape");
        }
    }
    col2im(x, w, p, out_shape, &epi)
}

/// Strided transposed convolution: per (image, group) `cols[cout_g * kh * kw, ih * iw] = Wᵀ · x`
/// (the weight read transposed in place), then each column scatter-added at its output tap.
fn col2im(x: &Tensor, w: &Tensor, p: &ConvTranspose2d, out_shape: [usize; 4], epi: &Epilogue) -> Tensor {
    let [n, cout, oh, ow] = out_shape;
    let (cin, ih, iw) = (x.shape()[1], x.shape()[2], x.shape()[3]);
    let (cout_g, kh, kw) = (w.shape()[1], w.shape()[2], w.shape()[3]);
    let cin_g = cin / p.groups;
    let (khw, ipix, opix) = (kh * kw, ih * iw, oh * ow);
    let mut out = vec![0.0f32; n * cout * opix];
    // Input rows per block, so that the products stay near BLOCK_FLOATS.
    let rows = (BLOCK_FLOATS / (cout_g * khw * iw).max(1)).clamp(1, ih.max(1));
    // Images in parallel (each with its own products buffer), and within each image column
    // blocks of the product and output channels of the scatter.
    out.par_chunks_mut((cout * opix).max(1)).enumerate().for_each_init(
        || vec![0.0f32; cout_g * khw * rows * iw],
        |cols, (b, image)| {
            for grp in 0..p.groups {
                let xin = &x.data()[(b * cin + grp * cin_g) * ipix..][..cin_g * ipix];
                let wg = &w.data()[grp * cin_g * cout_g * khw..][..cin_g * cout_g * khw];
                let planes = &mut image[grp * cout_g * opix..][..cout_g * opix];
                for r0 in (0..ih).step_by(rows) {
                    let nr = rows.min(ih - r0);
                    let width = nr * iw;
                    // SAFETY: wg is [cin_g, cout_g * khw], read as its transpose (cout_g * khw) x cin_g
                    // with strides (1, cout_g * khw); the x block is cin_g x width with row stride
                    // ipix from column r0 * iw; cols holds (cout_g * khw) x width.
                    unsafe {
                        gemm_by_columns(
                            cout_g * khw,
                            cin_g,
                            width,
                            wg.as_ptr(),
                            1,
                            (cout_g * khw) as isize,
                            xin[r0 * iw..].as_ptr(),
                            ipix,
                            cols.as_mut_ptr(),
                            width,
                        );
                    }
                    let cols = &cols[..cout_g * khw * width];
                    planes.par_chunks_mut(opix).enumerate().for_each(|(co, plane)| {
                        for ky in 0..kh {
                            for kx in 0..kw {
                                let src = &cols[(co * khw + ky * kw + kx) * width..][..width];
                                let offx = (kx * p.dilation.1) as isize - p.padding.1 as isize;
                                let (lo, hi) = valid_range(offx, p.stride.1, ow, iw);
                                for r in 0..nr {
                                    let oy =
                                        ((r0 + r) * p.stride.0 + ky * p.dilation.0) as isize - p.padding.0 as isize;
                                    if oy < 0 || oy as usize >= oh {
                                        continue;
                                    }
                                    let dst = &mut plane[oy as usize * ow..][..ow];
                                    let s = &src[r * iw..][..iw];
                                    for ix in lo..hi {
                                        dst[(ix as isize * p.stride.1 as isize + offx) as usize] += s[ix];
                                    }
                                }
                            }
                        }
                    });
                }
            }
        },
    );
    epi.apply(&mut out, opix, cout);
    Tensor::new(&out_shape, out).expect("output sized from its shape")
}
