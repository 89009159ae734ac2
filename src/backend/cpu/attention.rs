//! CPU shifted-window attention: windows in parallel, per head `q·kᵀ` and `p·v` on SGEMM
//! (single-threaded inside a window).

use crate::error::Result;
use super::gemm::{gemm, Gemm};
use crate::ops::{self, Activation, WindowAttention};
use crate::Tensor;
use rayon::prelude::*;

/// See [`crate::backend::Backend::window_attention`]: for each image, window and head, gathers
/// the window's tokens from the shifted, padded frame (padding tokens take the qkv bias, the
/// projection of a zero token), computes `softmax(q·kᵀ · d^-½ + bias + mask) · v` with a
/// max-subtracted softmax, and writes each real token's output back at its unshifted position.
pub fn window_attention(qkv: &Tensor, qkv_bias: &Tensor, rel_bias: &Tensor, p: &WindowAttention) -> Result<Tensor> {
    let g = ops::window_attention_shape(qkv.shape(), qkv_bias.shape(), rel_bias.shape(), p)?;
    let (c, heads) = (g.channels, p.heads);
    let hd = c / heads;
    let (wh, ww) = p.window;
    let n = wh * ww;
    let scale = (hd as f32).powf(-0.5);
    let (nwy, nwx) = (g.pad_h / wh, g.pad_w / ww);
    // Frame position of window token t of window (wy, wx) (None for padding) and its position
    // (ys, xs) in the shifted frame.
    let token = |wy: usize, wx: usize, t: usize| -> (Option<(usize, usize)>, usize, usize) {
        let (ys, xs) = (wy * wh + t / ww, wx * ww + t % ww);
        let (y, x) = ((ys + g.shift.0) % g.pad_h, (xs + g.shift.1) % g.pad_w);
        ((y < g.h && x < g.w).then_some((y, x)), ys, xs)
    };
    let windows: Vec<Vec<f32>> = (0..g.batch * nwy * nwx)
        .into_par_iter()
        .map(|wi| {
            let (b, wy, wx) = (wi / (nwy * nwx), (wi / nwx) % nwy, wi % nwx);
            let tokens: Vec<_> = (0..n).map(|t| token(wy, wx, t)).collect();
            // q, k, v as [3][heads][n][hd].
            let mut qkv_w = vec![0.0f32; 3 * c * n];
            for (t, (pos, _, _)) in tokens.iter().enumerate() {
                let src = match pos {
                    Some((y, x)) => &qkv.data()[((b * g.h + y) * g.w + x) * 3 * c..][..3 * c],
                    None => qkv_bias.data(),
                };
                for part in 0..3 {
                    for h in 0..heads {
                        let dst = &mut qkv_w[((part * heads + h) * n + t) * hd..][..hd];
                        dst.copy_from_slice(&src[part * c + h * hd..][..hd]);
                        if part == 0 {
                            dst.iter_mut().for_each(|v| *v *= scale);
                        }
                    }
                }
            }
            let region: Vec<usize> = tokens.iter().map(|&(_, ys, xs)| if g.masked() { g.region(p.window, ys, xs) } else { 0 }).collect();
            let mut out = vec![0.0f32; n * c];
            let mut s = vec![0.0f32; n * n];
            for h in 0..heads {
                let (q, k, v) = (&qkv_w[h * n * hd..], &qkv_w[(heads + h) * n * hd..], &qkv_w[(2 * heads + h) * n * hd..]);
                // q is n x hd, k read transposed (hd x n with strides (1, hd)), s is n x n.
                gemm(&Gemm { m: n, k: hd, n, a: q, lda: hd, b: k, rsb: 1, csb: hd, bias: None, act: Activation::None }, &mut s, n, false);
                for (i, row) in s.chunks_mut(n).enumerate() {
                    let bias = &rel_bias.data()[(h * n + i) * n..][..n];
                    for (j, v) in row.iter_mut().enumerate() {
                        *v += bias[j] + if region[i] != region[j] { -100.0 } else { 0.0 };
                    }
                    let m = row.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
                    let mut sum = 0.0f32;
                    row.iter_mut().for_each(|v| {
                        *v = super::exp_f32(*v - m);
                        sum += *v;
                    });
                    row.iter_mut().for_each(|v| *v /= sum);
                }
                // s is n x n, v is n x hd, the output block is n x hd with row stride c.
                gemm(&Gemm { m: n, k: n, n: hd, a: &s, lda: n, b: v, rsb: hd, csb: 1, bias: None, act: Activation::None }, &mut out[h * hd..], c, false);
            }
            out
        })
        .collect();
    let mut out = vec![0.0f32; g.batch * g.h * g.w * c];
    for (wi, win) in windows.iter().enumerate() {
        let (b, wy, wx) = (wi / (nwy * nwx), (wi / nwx) % nwy, wi % nwx);
        for t in 0..n {
            if let (Some((y, x)), _, _) = token(wy, wx, t) {
                out[((b * g.h + y) * g.w + x) * c..][..c].copy_from_slice(&win[t * c..][..c]);
            }
        }
    }
    Tensor::new(&[g.batch, g.h, g.w, c], out)
}
