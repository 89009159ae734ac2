//! CPU shifted-window attention: windows in parallel, per head `q·kᵀ` and `p·v` on SGEMM
//! (single-threaded inside a window).

use crate::error::Result;
use super::gemm::{gemm, Gemm, Rhs};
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
    // Window tokens rounded up to whole vectors of every instruction set (the columns of q kᵀ).
    let np = n.next_multiple_of(16);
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
            // Per head: q (scaled) and v as [n][hd], k transposed as [hd][np] (zero past n), so
            // that both products read B's rows in place in whole panels.
            let mut q = vec![0.0f32; heads * n * hd];
            let mut kt = vec![0.0f32; heads * hd * np];
            let mut v = vec![0.0f32; heads * n * hd];
            for (t, (pos, _, _)) in tokens.iter().enumerate() {
                let src = match pos {
                    Some((y, x)) => &qkv.data()[((b * g.h + y) * g.w + x) * 3 * c..][..3 * c],
                    None => qkv_bias.data(),
                };
                for h in 0..heads {
                    let part = |i: usize| &src[i * c + h * hd..][..hd];
                    q[(h * n + t) * hd..][..hd].iter_mut().zip(part(0)).for_each(|(d, s)| *d = s * scale);
                    for (d, &s) in part(1).iter().enumerate() {
                        kt[(h * hd + d) * np + t] = s;
                    }
                    v[(h * n + t) * hd..][..hd].copy_from_slice(part(2));
                }
            }
            let region: Vec<usize> = tokens.iter().map(|&(_, ys, xs)| if g.masked() { g.region(p.window, ys, xs) } else { 0 }).collect();
            let mut out = vec![0.0f32; n * c];
            let mut s = vec![0.0f32; n * np];
            for h in 0..heads {
                // s = q kᵀ: n x np (the columns past n are not used).
                let kb = Rhs::Strided { b: &kt[h * hd * np..][..hd * np], rs: np, cs: 1 };
                gemm(&Gemm { m: n, k: hd, n: np, a: &q[h * n * hd..], lda: hd, b: kb, bias: None, act: Activation::None }, &mut s, np, false);
                for (i, row) in s.chunks_mut(np).enumerate() {
                    let row = &mut row[..n];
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
                // s (n x n, row stride np) times v (n x hd), into the output block (row stride c).
                let vb = Rhs::Strided { b: &v[h * n * hd..][..n * hd], rs: hd, cs: 1 };
                gemm(&Gemm { m: n, k: n, n: hd, a: &s, lda: np, b: vb, bias: None, act: Activation::None }, &mut out[h * hd..], c, false);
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
