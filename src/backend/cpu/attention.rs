//! CPU shifted-window attention: (window, head) pairs in parallel, each `q·kᵀ` and `p·v` on
//! SGEMM (single-threaded inside a pair).

use super::activation::exp_f32;
use super::epilogue::SharedOut;
use super::gemm::{gemm, Gemm, Rhs};
use super::isa;
use crate::core::error::Result;
use crate::core::shapes::{Activation, WindowAttention, WindowGeometry};
use crate::Tensor;
use rayon::prelude::*;

/// See [`crate::backend::Backend::window_attention`]: for each image, window and head, gathers
/// the window's tokens from the shifted, padded frame (padding tokens take the qkv bias, the
/// projection of a zero token), computes `softmax(q·kᵀ · d^-½ + bias + mask) · v` with a
/// max-subtracted softmax, and writes each real token's output back at its unshifted position.
pub fn window_attention(
    qkv: &Tensor,
    qkv_bias: &Tensor,
    rel_bias: &Tensor,
    p: &WindowAttention,
    g: &WindowGeometry,
) -> Result<Tensor> {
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
    // One task per (image, window, head): a single window (stage 4 of a 224 input) still
    // spreads over the threads.
    let blocks: Vec<Vec<f32>> = (0..g.batch * nwy * nwx * heads)
        .into_par_iter()
        .map(|task| {
            let (wi, h) = (task / heads, task % heads);
            let (b, wy, wx) = (wi / (nwy * nwx), (wi / nwx) % nwy, wi % nwx);
            // q (scaled) and v as [n][hd], k transposed as [hd][np] (zero past n), so that both
            // products read B's rows in place in whole panels.
            let mut q = vec![0.0f32; n * hd];
            let mut kt = vec![0.0f32; hd * np];
            let mut v = vec![0.0f32; n * hd];
            let mut region = vec![0u32; n];
            for t in 0..n {
                let (pos, ys, xs) = token(wy, wx, t);
                let src = match pos {
                    Some((y, x)) => &qkv.data()[((b * g.h + y) * g.w + x) * 3 * c..][..3 * c],
                    None => qkv_bias.data(),
                };
                let part = |i: usize| &src[i * c + h * hd..][..hd];
                q[t * hd..][..hd].iter_mut().zip(part(0)).for_each(|(d, s)| *d = s * scale);
                for (d, &s) in part(1).iter().enumerate() {
                    kt[d * np + t] = s;
                }
                v[t * hd..][..hd].copy_from_slice(part(2));
                if g.masked() {
                    region[t] = g.region(p.window, ys, xs) as u32;
                }
            }
            // s = q kᵀ: n x np (the columns past n are not used), then s (n x n, row stride np)
            // times v into the head's output block (n x hd).
            let mut s = vec![0.0f32; n * np];
            gemm(
                &Gemm {
                    m: n,
                    k: hd,
                    n: np,
                    a: &q,
                    lda: hd,
                    b: Rhs::Strided { b: &kt, rs: np, cs: 1 },
                    bias: None,
                    act: Activation::None,
                },
                &mut s,
                np,
                false,
            );
            softmax_rows(&mut s, np, n, &rel_bias.data()[h * n * n..][..n * n], &region);
            let mut out = vec![0.0f32; n * hd];
            gemm(
                &Gemm {
                    m: n,
                    k: n,
                    n: hd,
                    a: &s,
                    lda: np,
                    b: Rhs::Strided { b: &v, rs: hd, cs: 1 },
                    bias: None,
                    act: Activation::None,
                },
                &mut out,
                hd,
                false,
            );
            out
        })
        .collect();
    // Written back in parallel: the windows tile the shifted frame, so each (image, position,
    // head) slot of the output is written by exactly one task, and every slot is written.
    let len = g.batch * g.h * g.w * c;
    let mut out: Vec<f32> = Vec::with_capacity(len);
    let dst = SharedOut::from_ptr(out.as_mut_ptr());
    blocks.par_iter().enumerate().for_each(|(task, block)| {
        let (wi, h) = (task / heads, task % heads);
        let (b, wy, wx) = (wi / (nwy * nwx), (wi / nwx) % nwy, wi % nwx);
        for t in 0..n {
            if let (Some((y, x)), _, _) = token(wy, wx, t) {
                // SAFETY: the slot lies inside the allocation and no other task writes it.
                unsafe {
                    std::ptr::copy_nonoverlapping(
                        block[t * hd..].as_ptr(),
                        dst.at(((b * g.h + y) * g.w + x) * c + h * hd),
                        hd,
                    )
                };
            }
        }
    });
    // SAFETY: every slot was written (see above).
    unsafe { out.set_len(len) };
    Tensor::new(&[g.batch, g.h, g.w, c], out)
}

isa::per_isa! {
    /// Each row `i` of the `n x n` scores `s` (row stride `np`): adds the relative position bias
    /// and the shift mask (-100 between tokens of different regions), then the max-subtracted
    /// softmax (weights below e^-80 of the largest flushed to 0); compiled for the widest
    /// instruction set the CPU has, so that its loops vectorise.
    fn softmax_rows(s: &mut [f32], np: usize, n: usize, bias: &[f32], region: &[u32]) => softmax_each
}

/// [`softmax_rows`], inlined into its caller: every step a separate loop that vectorises, the
/// max and the sum as sixteen interleaved partial reductions.
#[inline(always)]
fn softmax_each(s: &mut [f32], np: usize, n: usize, bias: &[f32], region: &[u32]) {
    /// `op` folded over `row` as 16 interleaved partial results from `init`, then combined.
    #[inline(always)]
    fn reduce(row: &[f32], init: f32, op: impl Fn(f32, f32) -> f32) -> f32 {
        let mut acc = [init; 16];
        let mut chunks = row.chunks_exact(16);
        for ch in &mut chunks {
            for (a, &v) in acc.iter_mut().zip(ch) {
                *a = op(*a, v);
            }
        }
        let tail = chunks.remainder().iter().fold(init, |a, &v| op(a, v));
        acc.iter().fold(tail, |a, &v| op(a, v))
    }
    for (i, row) in s.chunks_mut(np).enumerate() {
        let row = &mut row[..n];
        let ri = region[i];
        for ((v, &b), &rj) in row.iter_mut().zip(&bias[i * n..][..n]).zip(region) {
            *v += b + if ri != rj { -100.0 } else { 0.0 };
        }
        let m = reduce(row, f32::NEG_INFINITY, f32::max);
        // Weights below e^-80 of the largest (masked tokens: e^-100) become 0: they change no
        // output by more than 2e-35 of it, and the probabilities would otherwise fall below f32's
        // normal range, whose subnormal arithmetic is several times slower on x86.
        row.iter_mut().for_each(|v| {
            let d = *v - m;
            *v = if d < -80.0 { 0.0 } else { exp_f32(d) };
        });
        let inv = 1.0 / reduce(row, 0.0, |a, v| a + v);
        row.iter_mut().for_each(|v| *v *= inv);
    }
}
