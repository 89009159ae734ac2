//! SGEMM for the CPU backend's matmuls, register-tiled on x86-64 with AVX-512 or AVX2 + FMA (on
//! `matrixmultiply` elsewhere):
//! `C = A · B (+ bias per column, activation)`, A with contiguous rows, B either under any strides
//! or packed once by [`pack_rhs`] (linear weights are, at load). B is read in panels of `NR`
//! columns (one to three vectors, whichever wastes least of the last panel): a packed B holds each
//! panel's `k` rows contiguously, so a panel streams through the cache in order; a strided B's full
//! panels are read in place where its rows are contiguous, other panels are copied per call into
//! zero-padded `[k][NR]` panels. A is not packed: a register tile of `MR` rows times `NR` columns
//! broadcasts A's elements straight from its rows and loads B's panel as vectors, so there is no
//! per-call copy of the large operand (the tokens of a linear layer); the rows past the last full
//! tile run as tiles of 4, 2 and 1 rows (no work on rows that do not exist), and the per-column bias
//! and activation are applied to the tile before it is stored. The threads split B's panels when B
//! is the larger operand (each panel is then read from memory once and reused over all rows) and
//! A's rows otherwise. Each output is one FMA chain over `k` in order.

use super::activation::activate_in_place;
use super::epilogue::SharedOut;
use super::isa::{self, Isa};
use crate::core::shapes::Activation;
use rayon::prelude::*;

/// The right-hand operand B (`k x n`) of a [`Gemm`].
#[derive(Clone, Copy)]
pub enum Rhs<'a> {
    /// Element `(p, j)` at `b[p * rs + j * cs]`.
    Strided { b: &'a [f32], rs: usize, cs: usize },
    /// Packed by [`pack_rhs`] (on this process's instruction set: [`isa::best`]).
    Panels(&'a [f32]),
}

/// One product: `c[i * ldc + j] = act(Σ_p a[i * lda + p] · B(p, j) + bias[j])`.
pub struct Gemm<'a> {
    pub m: usize,
    pub k: usize,
    pub n: usize,
    pub a: &'a [f32],
    pub lda: usize,
    pub b: Rhs<'a>,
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

/// Columns per panel of B for `n` columns on `isa` (all of them on the portable path, whose
/// packed B is then plain row-major).
fn panel_width(isa: Option<Isa>, n: usize) -> usize {
    match isa {
        Some(isa) => panel_vectors(n, isa.lanes()) * isa.lanes(),
        None => n.max(1),
    }
}

/// Packs B (`k x n`, element `(p, j)` at `b[p * rs + j * cs]`) for [`Rhs::Panels`]: panel after
/// panel of [`panel_width`] columns (the last one narrower when they do not divide `n`), each
/// panel's `k` rows contiguous, so that panel `j0 / NR` starts at `k * j0`; `k * n` floats.
pub fn pack_rhs(b: &[f32], rs: usize, cs: usize, k: usize, n: usize) -> Vec<f32> {
    pack_rhs_for(isa::best(), b, rs, cs, k, n)
}

fn pack_rhs_for(isa: Option<Isa>, b: &[f32], rs: usize, cs: usize, k: usize, n: usize) -> Vec<f32> {
    let nr = panel_width(isa, n);
    let mut out = Vec::with_capacity(k * n);
    for j0 in (0..n).step_by(nr) {
        let cols = nr.min(n - j0);
        for p in 0..k {
            out.extend((j0..j0 + cols).map(|j| b[p * rs + j * cs]));
        }
    }
    out
}

/// Copies `k` rows of `cols` columns of a strided matrix (column 0 at `src[0]`) into `dst`'s
/// rows of `nr` floats (its padding stays zero).
fn copy_panel(dst: &mut [f32], nr: usize, src: &[f32], rs: usize, cs: usize, k: usize, cols: usize) {
    if cs == 1 {
        for (p, row) in dst.chunks_mut(nr).take(k).enumerate() {
            row[..cols].copy_from_slice(&src[p * rs..][..cols]);
        }
    } else {
        for jj in 0..cols {
            for p in 0..k {
                dst[p * nr + jj] = src[p * rs + jj * cs];
            }
        }
    }
}

/// Computes `g` into `c` (row stride `ldc`), on rayon's threads when `parallel`: on the
/// register-tiled kernels where the CPU has AVX-512 or AVX2, else on `matrixmultiply`.
pub fn gemm(g: &Gemm, c: &mut [f32], ldc: usize, parallel: bool) {
    match isa::best() {
        Some(isa) => gemm_on(isa, g, SharedOut::new(c), c.len(), ldc, parallel),
        None => portable(g, c, ldc, parallel),
    }
}

/// [`gemm`] into a new `m x n` matrix (on the register-tiled kernels, written once: never
/// zero-filled first).
pub fn gemm_new(g: &Gemm, parallel: bool) -> Vec<f32> {
    let len = g.m * g.n;
    match isa::best() {
        Some(isa) => {
            let mut c = Vec::with_capacity(len);
            gemm_on(isa, g, SharedOut::from_ptr(c.as_mut_ptr()), len, g.n, parallel);
            // SAFETY: the tiles of every row block and panel store all n columns of every row.
            unsafe { c.set_len(len) };
            c
        }
        None => {
            let mut c = vec![0.0; len];
            portable(g, &mut c, g.n, parallel);
            c
        }
    }
}

/// Checks that `c` (of `c_len` floats) and `a` hold the product's rows.
fn check(g: &Gemm, c_len: usize, ldc: usize) {
    assert!(
        g.m == 0 || (c_len >= (g.m - 1) * ldc + g.n && g.a.len() >= (g.m - 1) * g.lda + g.k),
        "gemm operands too small"
    );
    if let Rhs::Panels(b) = g.b {
        assert!(b.len() >= g.k * g.n, "packed gemm operand too small");
    }
}

/// [`gemm`] on `matrixmultiply`'s SGEMM (row blocks of at least 64 rows in parallel), then the
/// bias and activation row by row.
fn portable(g: &Gemm, c: &mut [f32], ldc: usize, parallel: bool) {
    check(g, c.len(), ldc);
    if g.m == 0 || g.n == 0 {
        return;
    }
    // A B packed for the portable path is row-major (one panel of all n columns).
    let (b, rsb, csb) = match g.b {
        Rhs::Strided { b, rs, cs } => (b, rs, cs),
        Rhs::Panels(b) => (b, g.n, 1),
    };
    let tasks = if parallel { rayon::current_num_threads().min(g.m / 64).max(1) } else { 1 };
    let rows = g.m.div_ceil(tasks);
    let out = SharedOut::new(c);
    let work = |t: usize| {
        let (i0, mr) = (t * rows, rows.min(g.m - t * rows));
        // SAFETY: a holds rows i0..i0 + mr of k floats, b holds k x n under (rsb, csb), and this
        // task alone writes rows i0..i0 + mr of c (n floats each, ldc apart; checked above).
        unsafe {
            matrixmultiply::sgemm(
                mr,
                g.k,
                g.n,
                1.0,
                g.a.as_ptr().add(i0 * g.lda),
                g.lda as isize,
                1,
                b.as_ptr(),
                rsb as isize,
                csb as isize,
                0.0,
                out.at(i0 * ldc),
                ldc as isize,
                1,
            );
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

/// [`gemm`] on `isa`, which the CPU must support (and a packed B was packed for), into `out`
/// (`c_len` floats).
fn gemm_on(isa: Isa, g: &Gemm, out: SharedOut, c_len: usize, ldc: usize, parallel: bool) {
    check(g, c_len, ldc);
    if g.m == 0 || g.n == 0 {
        return;
    }
    let (mr, lanes) = (isa.tile_rows(), isa.lanes());
    let pv = panel_vectors(g.n, lanes);
    let nr = pv * lanes;
    let panels = g.n.div_ceil(nr);
    // Where each panel is read from: in place (a packed B's full panels, a strided B's full
    // panels with contiguous rows), or from a zero-padded copy made here.
    let source = |pi: usize| -> (&[f32], usize, usize, bool) {
        let (j0, cols) = (pi * nr, nr.min(g.n - pi * nr));
        match g.b {
            Rhs::Panels(b) => (&b[g.k * j0..], cols, 1, cols == nr),
            Rhs::Strided { b, rs, cs } => (&b[j0 * cs..], rs, cs, cs == 1 && cols == nr),
        }
    };
    let copies = (0..panels).filter(|&pi| !source(pi).3).count();
    let mut packed = vec![0.0f32; copies * g.k * nr];
    let mut spans = Vec::with_capacity(panels);
    let mut next = 0;
    for pi in 0..panels {
        let (j0, cols) = (pi * nr, nr.min(g.n - pi * nr));
        let (src, rs, cs, in_place) = source(pi);
        if in_place {
            spans.push(Panel { data: src.as_ptr() as usize, stride: rs, j0, cols });
            continue;
        }
        let panel = &mut packed[next * g.k * nr..][..g.k * nr];
        next += 1;
        copy_panel(panel, nr, src, rs, cs, g.k, cols);
        spans.push(Panel { data: panel.as_ptr() as usize, stride: nr, j0, cols });
    }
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
    let threads = if parallel { rayon::current_num_threads() } else { 1 };
    let tasks = threads * 4;
    if threads == 1 {
        work(0..blocks, &spans);
    } else if spans.len() >= threads && (g.m < g.n || blocks < threads) {
        // B is the larger operand (a linear layer on few tokens): panels split over the tasks,
        // so that each panel is read from memory once and reused over all rows.
        let per_task = spans.len().div_ceil(tasks).max(1);
        spans.par_chunks(per_task).for_each(|panels| work(0..blocks, panels));
    } else {
        // Row blocks split over the tasks, each walking every panel.
        let per_task = blocks.div_ceil(tasks).max(1);
        (0..blocks.div_ceil(per_task))
            .into_par_iter()
            .for_each(|t| work(t * per_task..((t + 1) * per_task).min(blocks), &spans));
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Gemm, Panel, SharedOut};
    use crate::backend::cpu::isa;
    use crate::backend::cpu::simd::{Vector, Ymm, Zmm};

    /// Row blocks `rb` (of `MR` rows) times every panel, panel-major so that a panel stays in
    /// cache over the blocks; a last block of fewer rows runs as tiles of 4, 2 and 1 rows.
    ///
    /// # Safety
    /// The CPU supports `V`'s instructions; `panels` cover `g`'s B in panels of `PV * V::LANES`
    /// columns; rows `rb` of `out` (row stride `ldc`) are this call's alone.
    #[inline(always)]
    unsafe fn rows<V: Vector, const MR: usize, const PV: usize>(
        g: &Gemm,
        panels: &[Panel],
        rb: std::ops::Range<usize>,
        out: SharedOut,
        ldc: usize,
    ) {
        for panel in panels {
            for blk in rb.clone() {
                let i0 = blk * MR;
                let live = MR.min(g.m - i0);
                if live == MR {
                    tile::<V, MR, PV>(g, panel, i0, out, ldc);
                    continue;
                }
                let mut i = i0;
                if live & 4 != 0 {
                    tile::<V, 4, PV>(g, panel, i, out, ldc);
                    i += 4;
                }
                if live & 2 != 0 {
                    tile::<V, 2, PV>(g, panel, i, out, ldc);
                    i += 2;
                }
                if live & 1 != 0 {
                    tile::<V, 1, PV>(g, panel, i, out, ldc);
                }
            }
        }
    }

    /// Rows `i0..i0 + MR` (all below `m`) times one panel: `MR x PV` vector accumulators, one FMA
    /// chain each over `k`, then bias and activation in registers, and the store.
    ///
    /// # Safety
    /// As [`rows`].
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // register tile: one index over several fixed-size arrays
    unsafe fn tile<V: Vector, const MR: usize, const PV: usize>(
        g: &Gemm,
        panel: &Panel,
        i0: usize,
        out: SharedOut,
        ldc: usize,
    ) {
        let (j0, cols) = (panel.j0, panel.cols);
        let arow: [*const f32; MR] = std::array::from_fn(|r| g.a.as_ptr().add((i0 + r) * g.lda));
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
        for (r, acc_row) in acc.iter().enumerate() {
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
                v.activate(g.act).store(dst.add(c0), len);
            }
        }
    }

    /// [`rows`] with tiles of 8 rows times `pv` (1 to 3) 16-lane vectors (up to 24 accumulators).
    ///
    /// # Safety
    /// As [`rows`], on a CPU with AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn rows_avx512(
        pv: usize,
        g: &Gemm,
        panels: &[Panel],
        rb: std::ops::Range<usize>,
        out: SharedOut,
        ldc: usize,
    ) {
        match pv {
            1 => rows::<Zmm, { isa::AVX512_TILE_ROWS }, 1>(g, panels, rb, out, ldc),
            2 => rows::<Zmm, { isa::AVX512_TILE_ROWS }, 2>(g, panels, rb, out, ldc),
            _ => rows::<Zmm, { isa::AVX512_TILE_ROWS }, 3>(g, panels, rb, out, ldc),
        }
    }

    /// [`rows`] with tiles of [`isa::AVX2_TILE_ROWS`] rows times `pv` (1 to 3) 8-lane vectors (up to 9 accumulators).
    ///
    /// # Safety
    /// As [`rows`], on a CPU with AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn rows_avx2(
        pv: usize,
        g: &Gemm,
        panels: &[Panel],
        rb: std::ops::Range<usize>,
        out: SharedOut,
        ldc: usize,
    ) {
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
        crate::core::seeded::Uniform::new(seed).values(n, 1.0)
    }

    /// Every instruction set this CPU has and the portable path, on shapes off the tile (row and
    /// column tails: 13 = 8 + 4 + 1 rows, 49 columns; k = 1, one row), B plain, transposed and
    /// packed, with and without bias, every activation, serial and parallel (rows or panels split),
    /// against an f64 loop, within the f32 forward error bound of the sum (the activations add at
    /// most their own rounding: GELU and sigmoid are 1-Lipschitz); nothing is written past column
    /// n or row m.
    #[test]
    fn gemm_matches_a_plain_loop() {
        let isas = isa::supported();
        println!("gemm instruction sets on this CPU: {isas:?} (and the portable path)");
        let mut checked = 0;
        for (case, &(m, k, n)) in
            [(1, 1, 1), (7, 3, 5), (9, 17, 49), (13, 64, 200), (33, 96, 100), (64, 300, 48), (3, 5, 130), (49, 40, 49)]
                .iter()
                .enumerate()
        {
            let a = values(m * (k + 2), case as u64);
            let b = values(k * n, 50 + case as u64);
            let bias = values(n, 90 + case as u64);
            for layout in ["plain", "transposed", "packed"] {
                let (rsb, csb) = if layout == "transposed" { (1, k) } else { (n, 1) };
                for (act, with_bias) in [
                    (Activation::None, false),
                    (Activation::Relu, true),
                    (Activation::Gelu, true),
                    (Activation::Sigmoid, false),
                ] {
                    // The exact sum, and the f32 forward error bound of a k-term FMA chain
                    // (k u Σ|a b|, u = 2^-24) plus the bias add's rounding.
                    let (want, bound): (Vec<f64>, Vec<f64>) = (0..m * n)
                        .map(|idx| {
                            let (i, j) = (idx / n, idx % n);
                            let terms = (0..k).map(|p| a[i * (k + 2) + p] as f64 * b[p * rsb + j * csb] as f64);
                            let s: f64 = terms.clone().sum::<f64>() + if with_bias { bias[j] as f64 } else { 0.0 };
                            let mag: f64 = terms.map(f64::abs).sum::<f64>() + 1.0;
                            (
                                crate::backend::cpu::activation::activate(s as f32, act) as f64,
                                (k + 1) as f64 * mag * 2f64.powi(-24) + 1e-7,
                            )
                        })
                        .unzip();
                    for isa in isas.iter().copied().map(Some).chain([None]) {
                        let packed = pack_rhs_for(isa, &b, rsb, csb, k, n);
                        let rhs = if layout == "packed" {
                            Rhs::Panels(&packed)
                        } else {
                            Rhs::Strided { b: &b, rs: rsb, cs: csb }
                        };
                        let g = Gemm { m, k, n, a: &a, lda: k + 2, b: rhs, bias: with_bias.then_some(&bias[..]), act };
                        for parallel in [false, true] {
                            let ldc = n + 3;
                            let mut c = vec![f32::NAN; (m + 1) * ldc];
                            match isa {
                                Some(isa) => gemm_on(isa, &g, SharedOut::new(&mut c), c.len(), ldc, parallel),
                                None => portable(&g, &mut c, ldc, parallel),
                            }
                            for i in 0..m {
                                for j in 0..n {
                                    let err = (c[i * ldc + j] as f64 - want[i * n + j]).abs();
                                    assert!(
                                        err <= bound[i * n + j],
                                        "{m}x{k}x{n} {isa:?} {layout} {act:?}: ({i}, {j}) off by {err}"
                                    );
                                }
                                assert!(
                                    c[i * ldc + n..(i + 1) * ldc].iter().all(|v| v.is_nan()),
                                    "{m}x{k}x{n}: wrote past column n"
                                );
                            }
                            assert!(c[m * ldc..].iter().all(|v| v.is_nan()), "{m}x{k}x{n}: wrote past row m");
                            checked += 1;
                        }
                    }
                }
            }
        }
        println!("{checked} products checked");
    }
}
