//! SGEMM for the CPU backend's matmuls, register-tiled on x86-64 with AVX-512 or AVX2 + FMA (on
//! `matrixmultiply` elsewhere):
//! `C = A · B (+ bias per column, activation)`, A with contiguous rows, B under any strides. Where
//! B's rows are contiguous (linear weights are stored `[in, out]` for this) its full panels are
//! read in place; other panels are packed per call into panels of `NR` columns (one to three vectors, whichever wastes least) (`[panel][k][NR]`, zero-padded); A is not packed: a
//! register tile of `MR` rows times `NR` columns broadcasts A's elements straight from its rows
//! and loads B's panel as vectors, so there is no per-call copy of the large operand (the tokens
//! of a linear layer) and the per-column bias and activation are applied to the tile before it is
//! stored. Row blocks are spread over rayon's threads; each panel stays in cache while a task
//! walks its rows. Each output is one FMA chain over `k` in order.

use super::activate_in_place;
use super::conv::SharedOut;
use super::isa::{self, Isa};
use crate::ops::Activation;
use rayon::prelude::*;

/// One product: `c[i * ldc + j] = act(Σ_p a[i * lda + p] · b[p * rsb + j * csb] + bias[j])`.
pub struct Gemm<'a> {
    pub m: usize,
    pub k: usize,
    pub n: usize,
    pub a: &'a [f32],
    pub lda: usize,
    pub b: &'a [f32],
    pub rsb: usize,
    pub csb: usize,
    pub bias: Option<&'a [f32]>,
    pub act: Activation,
}

/// `cols` columns of B from `j0`: `k` rows of at least `PV * LANES` readable floats (zero-padded
/// past `cols` where packed), `stride` floats apart, at address `data` (B itself or the packed
/// copy; an address so that the list can be shared by the threads).
struct Panel {
    data: usize,
    stride: usize,
    j0: usize,
    cols: usize,
}

/// Column vectors per register tile (1 to 3) for `n` columns: three unless fewer vectors waste
/// less of the last panel (e.g. 2 for n = 32, 1 for n = 49 on 16 lanes).
fn panel_vectors(n: usize, lanes: usize) -> usize {
    (1..=3).rev().min_by_key(|&pv| n.div_ceil(pv * lanes) * pv * lanes - n).unwrap_or(3)
}

/// Computes `g` into `c` (row stride `ldc`), on rayon's threads when `parallel`: on the
/// register-tiled kernels where the CPU has AVX-512 or AVX2, else on `matrixmultiply`.
pub fn gemm(g: &Gemm, c: &mut [f32], ldc: usize, parallel: bool) {
    match isa::best() {
        Some(isa) => gemm_on(isa, g, c, ldc, parallel),
        None => portable(g, c, ldc, parallel),
    }
}

/// [`gemm`] on `matrixmultiply`'s SGEMM (row blocks of at least 64 rows in parallel), then the
/// bias and activation row by row.
fn portable(g: &Gemm, c: &mut [f32], ldc: usize, parallel: bool) {
    assert!(g.m == 0 || (c.len() >= (g.m - 1) * ldc + g.n && g.a.len() >= (g.m - 1) * g.lda + g.k), "gemm operands too small");
    if g.m == 0 || g.n == 0 {
        return;
    }
    let tasks = if parallel { rayon::current_num_threads().min(g.m / 64).max(1) } else { 1 };
    let rows = g.m.div_ceil(tasks);
    let out = SharedOut::new(c);
    let work = |t: usize| {
        let (i0, mr) = (t * rows, rows.min(g.m - t * rows));
        // SAFETY: a holds rows i0..i0 + mr of k floats, b holds k x n under (rsb, csb), and this
        // task alone writes rows i0..i0 + mr of c (n floats each, ldc apart; checked above).
        unsafe {
            matrixmultiply::sgemm(mr, g.k, g.n, 1.0, g.a.as_ptr().add(i0 * g.lda), g.lda as isize, 1, g.b.as_ptr(), g.rsb as isize, g.csb as isize, 0.0, out.at(i0 * ldc), ldc as isize, 1);
        }
        if g.bias.is_none() && g.act == Activation::None {
            return;
        }
        for i in i0..i0 + mr {
            // SAFETY: as above.
            let row = unsafe { std::slice::from_raw_parts_mut(out.at(i * ldc), g.n) };
            if let Some(b) = g.bias {
                row.iter_mut().zip(b).for_each(|(c, b)| *c += b);
            }
            activate_in_place(row, g.act);
        }
    };
    let blocks = g.m.div_ceil(rows);
    if blocks == 1 {
        work(0);
    } else {
        (0..blocks).into_par_iter().for_each(work);
    }
}

/// [`gemm`] on `isa`, which the CPU must support.
fn gemm_on(isa: Isa, g: &Gemm, c: &mut [f32], ldc: usize, parallel: bool) {
    assert!(g.m == 0 || (c.len() >= (g.m - 1) * ldc + g.n && g.a.len() >= (g.m - 1) * g.lda + g.k), "gemm operands too small");
    if g.m == 0 || g.n == 0 {
        return;
    }
    let (mr, lanes) = (isa.tile_rows(), isa.lanes());
    let pv = panel_vectors(g.n, lanes);
    let nr = pv * lanes;
    let panels = g.n.div_ceil(nr);
    // Full panels of a B with contiguous rows are read in place; others are packed.
    let in_place = |pi: usize| g.csb == 1 && (pi + 1) * nr <= g.n;
    let packed_panels = (0..panels).filter(|&pi| !in_place(pi)).count();
    let mut packed = vec![0.0f32; packed_panels * g.k * nr];
    let mut spans = Vec::with_capacity(panels);
    let mut next = 0;
    for pi in 0..panels {
        let j0 = pi * nr;
        let cols = nr.min(g.n - j0);
        if in_place(pi) {
            spans.push(Panel { data: g.b[j0..].as_ptr() as usize, stride: g.rsb, j0, cols });
            continue;
        }
        let panel = &mut packed[next * g.k * nr..][..g.k * nr];
        next += 1;
        // Read B along its contiguous axis.
        if g.csb == 1 {
            for (p, dst) in panel.chunks_mut(nr).enumerate() {
                dst[..cols].copy_from_slice(&g.b[p * g.rsb + j0..][..cols]);
            }
        } else {
            for jj in 0..cols {
                let col = j0 + jj;
                for p in 0..g.k {
                    panel[p * nr + jj] = g.b[p * g.rsb + col * g.csb];
                }
            }
        }
        spans.push(Panel { data: panel.as_ptr() as usize, stride: nr, j0, cols });
    }
    let out = SharedOut::new(c);
    let blocks = g.m.div_ceil(mr);
    let work = |rb: std::ops::Range<usize>, spans: &[Panel]| {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `isa` was detected at run time; every tile reads inside a and its panel (rows
        // below m, k rows of the panel) and writes its own rows rb and panel columns of c.
        unsafe {
            match isa {
                Isa::Avx512 => x86::rows_avx512(pv, g, spans, rb, out, ldc),
                Isa::Avx2 => x86::rows_avx2(pv, g, spans, rb, out, ldc),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = (rb, out, ldc, spans, pv);
    };
    let tasks = if parallel { rayon::current_num_threads() * 4 } else { 1 };
    if tasks == 1 {
        work(0..blocks, &spans);
    } else if blocks >= tasks {
        // Row blocks split over the tasks, each walking every panel.
        let per_task = blocks.div_ceil(tasks);
        (0..blocks.div_ceil(per_task)).into_par_iter().for_each(|t| work(t * per_task..((t + 1) * per_task).min(blocks), &spans));
    } else {
        // Few rows (a linear layer on few tokens): panels split over the tasks, so that each
        // reads its share of B once.
        let per_task = spans.len().div_ceil(tasks).max(1);
        spans.par_chunks(per_task).for_each(|panels| work(0..blocks, panels));
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Gemm, Panel, SharedOut};
    use crate::backend::cpu::activate_each;
    use crate::backend::cpu::isa;
    use crate::backend::cpu::simd::{Vector, Ymm, Zmm};
    use crate::ops::Activation;

    /// Row blocks `rb` (of `MR` rows) times every panel, panel-major so that a panel stays in
    /// cache over the blocks.
    ///
    /// # Safety
    /// The CPU supports `V`'s instructions; `panels` cover `g`'s B in panels of `PV * V::LANES`
    /// columns; rows `rb` of `out` (row stride `ldc`) are this call's alone.
    #[inline(always)]
    unsafe fn rows<V: Vector, const MR: usize, const PV: usize>(g: &Gemm, panels: &[Panel], rb: std::ops::Range<usize>, out: SharedOut, ldc: usize) {
        for panel in panels {
            let (j0, cols) = (panel.j0, panel.cols);
            for blk in rb.clone() {
                let i0 = blk * MR;
                let live = MR.min(g.m - i0);
                let mut arow = [g.a.as_ptr(); MR];
                for (r, p) in arow.iter_mut().enumerate() {
                    // Rows past m repeat the last one; their sums are not stored.
                    *p = g.a.as_ptr().add((i0 + r.min(live - 1)) * g.lda);
                }
                let mut acc = [[V::zero(); PV]; MR];
                let mut bp = panel.data as *const f32;
                for p in 0..g.k {
                    let mut bv = [V::zero(); PV];
                    for j in 0..PV {
                        bv[j] = V::load(bp.add(j * V::LANES));
                    }
                    for r in 0..MR {
                        let av = V::splat(arow[r].add(p));
                        for j in 0..PV {
                            acc[r][j] = acc[r][j].fma(av, bv[j]);
                        }
                    }
                    bp = bp.add(panel.stride);
                }
                for (r, acc_row) in acc.iter().enumerate().take(live) {
                    let dst = out.at((i0 + r) * ldc + j0);
                    for (j, v) in acc_row.iter().enumerate() {
                        let c0 = j * V::LANES;
                        if c0 >= cols {
                            break;
                        }
                        let len = V::LANES.min(cols - c0);
                        let v = match g.bias {
                            Some(b) => v.add(V::load_first(b.as_ptr().add(j0 + c0), len)),
                            None => *v,
                        };
                        v.store(dst.add(c0), len);
                    }
                    if g.act != Activation::None {
                        activate_each(std::slice::from_raw_parts_mut(dst, cols), g.act);
                    }
                }
            }
        }
    }

    /// [`rows`] with tiles of 8 rows times `pv` (1 to 3) 16-lane vectors (up to 24 accumulators).
    ///
    /// # Safety
    /// As [`rows`], on a CPU with AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn rows_avx512(pv: usize, g: &Gemm, panels: &[Panel], rb: std::ops::Range<usize>, out: SharedOut, ldc: usize) {
        match pv {
            1 => rows::<Zmm, { isa::AVX512_TILE_ROWS }, 1>(g, panels, rb, out, ldc),
            2 => rows::<Zmm, { isa::AVX512_TILE_ROWS }, 2>(g, panels, rb, out, ldc),
            _ => rows::<Zmm, { isa::AVX512_TILE_ROWS }, 3>(g, panels, rb, out, ldc),
        }
    }

    /// [`rows`] with tiles of 4 rows times `pv` (1 to 3) 8-lane vectors (up to 12 accumulators).
    ///
    /// # Safety
    /// As [`rows`], on a CPU with AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn rows_avx2(pv: usize, g: &Gemm, panels: &[Panel], rb: std::ops::Range<usize>, out: SharedOut, ldc: usize) {
        match pv {
            1 => rows::<Ymm, { isa::AVX2_TILE_ROWS }, 1>(g, panels, rb, out, ldc),
            2 => rows::<Ymm, { isa::AVX2_TILE_ROWS }, 2>(g, panels, rb, out, ldc),
            _ => rows::<Ymm, { isa::AVX2_TILE_ROWS }, 3>(g, panels, rb, out, ldc),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(n: usize, seed: u64) -> Vec<f32> {
        crate::seeded::Uniform::new(seed).values(n, 1.0)
    }

    /// Every instruction set this CPU has and the portable path, on shapes off the tile (row and column tails, k = 1,
    /// one row), B plain and transposed, with and without bias, every activation, serial and
    /// parallel, against an f64 loop, within the f32 forward error bound of the sum (the
    /// activations add at most their own rounding: GELU and sigmoid are 1-Lipschitz).
    #[test]
    fn gemm_matches_a_plain_loop() {
        let isas = isa::supported();
        println!("gemm instruction sets on this CPU: {isas:?} (and the portable path)");
        let mut checked = 0;
        for (case, &(m, k, n)) in [(1, 1, 1), (7, 3, 5), (9, 17, 49), (33, 96, 100), (64, 300, 48), (3, 5, 130)].iter().enumerate() {
            let a = values(m * (k + 2), case as u64);
            let b = values(k * n, 50 + case as u64);
            let bias = values(n, 90 + case as u64);
            for transposed in [false, true] {
                let (rsb, csb) = if transposed { (1, k) } else { (n, 1) };
                for (act, with_bias) in [(Activation::None, false), (Activation::Relu, true), (Activation::Gelu, true), (Activation::Sigmoid, false)] {
                    let g = Gemm { m, k, n, a: &a, lda: k + 2, b: &b, rsb, csb, bias: with_bias.then_some(&bias[..]), act };
                    // The exact sum, and the f32 forward error bound of a k-term FMA chain
                    // (k u Σ|a b|, u = 2^-24) plus the bias add's rounding.
                    let (want, bound): (Vec<f64>, Vec<f64>) = (0..m * n)
                        .map(|idx| {
                            let (i, j) = (idx / n, idx % n);
                            let terms = (0..k).map(|p| a[i * (k + 2) + p] as f64 * b[p * rsb + j * csb] as f64);
                            let s: f64 = terms.clone().sum::<f64>() + if with_bias { bias[j] as f64 } else { 0.0 };
                            let mag: f64 = terms.map(f64::abs).sum::<f64>() + 1.0;
                            (crate::backend::cpu::activate(s as f32, act) as f64, (k + 1) as f64 * mag * 2f64.powi(-24) + 1e-7)
                        })
                        .unzip();
                    for isa in isas.iter().map(Some).chain([None]) {
                        for parallel in [false, true] {
                            let ldc = n + 3;
                            let mut c = vec![f32::NAN; m * ldc];
                            match isa {
                                Some(&isa) => gemm_on(isa, &g, &mut c, ldc, parallel),
                                None => portable(&g, &mut c, ldc, parallel),
                            }
                            for i in 0..m {
                                for j in 0..n {
                                    let err = (c[i * ldc + j] as f64 - want[i * n + j]).abs();
                                    assert!(err <= bound[i * n + j], "{m}x{k}x{n} {isa:?} transposed {transposed} {act:?}: ({i}, {j}) off by {err}");
                                }
                                assert!(c[i * ldc + n..(i + 1) * ldc].iter().all(|v| v.is_nan()), "{m}x{k}x{n}: wrote past column n");
                            }
                            checked += 1;
                        }
                    }
                }
            }
        }
        println!("{checked} products checked");
    }
}
