//! Direct (implicit-GEMM) convolutions for ungrouped convolutions and strided transposed
//! convolutions on x86-64 with AVX-512 or AVX2 + FMA, chosen at run time: no im2col buffer and no
//! packing of the unrolled input. The input is copied once into a zero-padded buffer (for stride
//! `s`, split into its `s x s` phase planes), so that every tap of every output pixel is an
//! in-bounds unaligned vector load at a fixed offset; a register tile ([`Isa::conv_tile`]) holds
//! `CO` output channels times `PV` vectors of consecutive output pixels of one row (rows end in a partial, masked
//! vector) and walks the taps, each a vector load of the input per pixel vector and a broadcast
//! weight per output channel. A strided transposed convolution is `s x s` such convolutions, one
//! per output phase, each with the kernel taps of its phase, writing every `s`-th output pixel (no
//! multiplication by inserted zeros). Weights are packed per call into blocks of `CO` output
//! channels, tap-major (`[Cout / CO][taps][CO]`, zero-padded). Tiles are spread over rayon's
//! threads. Each output is one FMA chain over its taps in (channel, row, column) order.

use super::epilogue::{Epilogue, SharedOut};
use super::isa::{self, ConvTile, Isa};
use rayon::prelude::*;

/// An ungrouped convolution's geometry.
pub struct Geometry {
    /// Images in the batch.
    pub n: usize,
    /// Input channels, rows and columns.
    pub cin: usize,
    pub ih: usize,
    pub iw: usize,
    /// Output channels, rows and columns.
    pub cout: usize,
    pub oh: usize,
    pub ow: usize,
    /// Kernel rows and columns.
    pub kh: usize,
    pub kw: usize,
    /// Stride (rows, columns).
    pub stride: (usize, usize),
    /// Zero padding (rows, columns) before the input (for a transposed convolution: removed from
    /// the full output's start).
    pub padding: (usize, usize),
    /// Kernel dilation (rows, columns); 1 for transposed convolutions.
    pub dilation: (usize, usize),
}

/// The input copied into zero-padded phase planes: image `b`, channel `ci`, phase `(py, px)`,
/// element `(r, c)` is padded input `(s_y r + py, s_x c + px)`, i.e. input
/// `(s_y r + py - lead_y, s_x c + px - lead_x)`.
struct Source {
    data: Vec<f32>,
    /// Floats per plane row, per plane, per image.
    row: usize,
    plane: usize,
    image: usize,
    /// Phases per axis (the stride).
    phases: (usize, usize),
}

impl Source {
    /// Planes of `rows x row` for `x` (`[n, cin, ih, iw]`) with `lead` zero rows/columns first.
    fn new(x: &[f32], g: &Geometry, phases: (usize, usize), lead: (usize, usize), rows: usize, row: usize) -> Self {
        let (sy, sx) = phases;
        let plane = rows * row;
        let image = g.cin * sy * sx * plane;
        let mut data = vec![0.0f32; g.n * image];
        // One task per (image, channel): its sy * sx planes.
        data.par_chunks_mut((sy * sx * plane).max(1)).enumerate().for_each(|(p, dst)| {
            let src = &x[p * g.ih * g.iw..][..g.ih * g.iw];
            for py in 0..sy {
                for px in 0..sx {
                    let dst = &mut dst[(py * sx + px) * plane..][..plane];
                    // Plane column c holds input column sx c + px - lead_x: columns c0.. (input
                    // ix0..) are inside, `count` of them.
                    let c0 = lead.1.saturating_sub(px).div_ceil(sx);
                    let ix0 = sx * c0 + px - lead.1;
                    if c0 >= row || ix0 >= g.iw {
                        continue;
                    }
                    let count = (row - c0).min((g.iw - ix0).div_ceil(sx));
                    for r in 0..rows {
                        let Some(iy) = (sy * r + py).checked_sub(lead.0).filter(|&iy| iy < g.ih) else { continue };
                        let src = &src[iy * g.iw + ix0..(iy + 1) * g.iw];
                        let d = &mut dst[r * row + c0..][..count];
                        if sx == 1 {
                            d.copy_from_slice(&src[..count]);
                        } else {
                            d.iter_mut().zip(src.iter().step_by(sx)).for_each(|(d, s)| *d = *s);
                        }
                    }
                }
            }
        });
        Source { data, row, plane, image, phases }
    }

    /// Offset of channel `ci`'s padded element `(y, x)` relative to a pixel's base `(0, 0)`.
    fn tap(&self, ci: usize, y: usize, x: usize) -> usize {
        let (sy, sx) = self.phases;
        ((ci * sy + y % sy) * sx + x % sx) * self.plane + (y / sy) * self.row + x / sx
    }
}

/// One output-row segment: up to `lanes` pixels of one output row of one image, `step` apart.
#[derive(Clone, Copy)]
struct Segment {
    /// Offset of the first pixel's base in the source (tap offsets are added).
    input: usize,
    /// Offset of the first pixel in the output (channel 0).
    output: usize,
    /// Valid pixels.
    len: usize,
    /// Output floats between consecutive pixels.
    step: usize,
}

/// One convolution the tiles run: taps, packed weights, and the output segments.
struct Job {
    taps: Vec<usize>,
    /// `[blocks][taps][co]`.
    packed: Vec<f32>,
    segments: Vec<Segment>,
}

impl Job {
    /// Packs `weight(o, t)` for the `taps.len()` taps of every output channel.
    fn new(
        taps: Vec<usize>,
        segments: Vec<Segment>,
        cout: usize,
        co: usize,
        weight: impl Fn(usize, usize) -> f32,
    ) -> Self {
        let k = taps.len();
        let mut packed = vec![0.0f32; cout.div_ceil(co) * k * co];
        for o in 0..cout {
            for t in 0..k {
                packed[((o / co) * k + t) * co + o % co] = weight(o, t);
            }
        }
        Job { taps, packed, segments }
    }
}

/// The convolution of `x` (`[n, cin, ih, iw]`) by `w` (`[cout, cin, kh, kw]`) followed by `epi`,
/// as `[n, cout, oh, ow]`; `None` when no supported instruction set is present.
pub fn conv(x: &[f32], w: &[f32], g: &Geometry, epi: &Epilogue) -> Option<Vec<f32>> {
    Some(conv_on(isa::best()?, x, w, g, epi))
}

/// [`conv`] on `isa`, which the CPU must support.
fn conv_on(isa: Isa, x: &[f32], w: &[f32], g: &Geometry, epi: &Epilogue) -> Vec<f32> {
    let (lanes, tile) = (isa.lanes(), isa.conv_tile(g.cout));
    let (sy, sx) = g.stride;
    let (dy, dx) = g.dilation;
    // Output (oy, ox) tap (ky, kx) is padded input (sy oy + dy ky, sx ox + dx kx).
    let rows = g.oh + (g.kh - 1) * dy / sy + 1;
    let row = g.ow.div_ceil(lanes) * lanes + (g.kw - 1) * dx / sx + 1;
    let src = Source::new(x, g, g.stride, g.padding, rows, row);
    let mut taps = Vec::with_capacity(g.cin * g.kh * g.kw);
    for ci in 0..g.cin {
        for ky in 0..g.kh {
            for kx in 0..g.kw {
                taps.push(src.tap(ci, dy * ky, dx * kx));
            }
        }
    }
    let mut segments = Vec::with_capacity(g.n * g.oh * g.ow.div_ceil(lanes));
    for b in 0..g.n {
        for oy in 0..g.oh {
            for ox in (0..g.ow).step_by(lanes) {
                segments.push(Segment {
                    input: b * src.image + oy * row + ox,
                    output: (b * g.cout * g.oh + oy) * g.ow + ox,
                    len: lanes.min(g.ow - ox),
                    step: 1,
                });
            }
        }
    }
    let k = taps.len();
    let job = Job::new(taps, segments, g.cout, tile.channels, |o, t| w[o * k + t]);
    run(isa, tile, &src, &[job], g, epi)
}

/// The transposed convolution (dilation 1) of `x` (`[n, cin, ih, iw]`) by `w`
/// (`[cin, cout, kh, kw]`) followed by `epi`, as `[n, cout, oh, ow]`, one convolution per output
/// phase; `None` when no supported instruction set is present.
pub fn conv_transpose(x: &[f32], w: &[f32], g: &Geometry, epi: &Epilogue) -> Option<Vec<f32>> {
    Some(conv_transpose_on(isa::best()?, x, w, g, epi))
}

/// [`conv_transpose`] on `isa`, which the CPU must support.
fn conv_transpose_on(isa: Isa, x: &[f32], w: &[f32], g: &Geometry, epi: &Epilogue) -> Vec<f32> {
    let (lanes, tile) = (isa.lanes(), isa.conv_tile(g.cout));
    let (sy, sx) = g.stride;
    let (py, px) = g.padding;
    // Output o = s q + φ - p takes kernel taps φ + s m (m < ceil((k - φ) / s)) from input q - m.
    let (my, mx) = (g.kh.div_ceil(sy), g.kw.div_ceil(sx));
    // Output o's q is (o + p) / s; the padded input has my - 1 (mx - 1) leading zero rows
    // (columns), so that input q - m is padded q + (M - 1 - m).
    let qh = (g.oh - 1 + py) / sy + 1;
    // Room for a whole vector of q past the last output's.
    let qw = (g.ow - 1 + px) / sx + 1 + lanes;
    let src = Source::new(x, g, (1, 1), (my - 1, mx - 1), qh + my, qw + mx);
    let (row, plane) = (src.row, src.plane);
    let mut jobs = Vec::with_capacity(sy * sx);
    for fy in 0..sy {
        for fx in 0..sx {
            let (ny, nx) = ((g.kh - fy.min(g.kh)).div_ceil(sy), (g.kw - fx.min(g.kw)).div_ceil(sx));
            let mut taps = Vec::with_capacity(g.cin * ny * nx);
            let mut kernel = Vec::with_capacity(g.cin * ny * nx);
            for ci in 0..g.cin {
                for a in 0..ny {
                    for b in 0..nx {
                        taps.push(ci * plane + (my - 1 - a) * row + (mx - 1 - b));
                        kernel.push((ci, fy + sy * a, fx + sx * b));
                    }
                }
            }
            // This phase's outputs: o = s q + φ - p inside [0, O), q from ceil((p - φ) / s).
            let q0 = |p: usize, f: usize, s: usize| p.saturating_sub(f).div_ceil(s);
            let (qy0, qx0) = (q0(py, fy, sy), q0(px, fx, sx));
            let mut segments = Vec::new();
            for b in 0..g.n {
                for qy in qy0.. {
                    let Some(oy) = (sy * qy + fy).checked_sub(py).filter(|&o| o < g.oh) else { break };
                    let mut qx = qx0;
                    while let Some(ox) = (sx * qx + fx).checked_sub(px).filter(|&o| o < g.ow) {
                        let len = lanes.min((g.ow - ox).div_ceil(sx));
                        segments.push(Segment {
                            input: b * src.image + qy * row + qx,
                            output: (b * g.cout * g.oh + oy) * g.ow + ox,
                            len,
                            step: sx,
                        });
                        qx += len;
                    }
                }
            }
            let (cout, khw) = (g.cout, g.kh * g.kw);
            jobs.push(Job::new(taps, segments, g.cout, tile.channels, |o, t| {
                let (ci, ky, kx) = kernel[t];
                w[(ci * cout + o) * khw + ky * g.kw + kx]
            }));
        }
    }
    run(isa, tile, &src, &jobs, g, epi)
}

/// Runs every job's tiles (of shape `tile`, which the jobs' weights were packed for) over
/// rayon's threads into a new `[n, cout, oh, ow]` output.
fn run(isa: Isa, tile: ConvTile, src: &Source, jobs: &[Job], g: &Geometry, epi: &Epilogue) -> Vec<f32> {
    let len = g.n * g.cout * g.oh * g.ow;
    let mut out: Vec<f32> = Vec::with_capacity(len);
    #[cfg(target_arch = "x86_64")]
    {
        let dst = SharedOut::from_ptr(out.as_mut_ptr());
        for job in jobs {
            let segs = &job.segments;
            // Enough tasks for rayon to balance, each a whole number of tiles.
            let tiles = segs.len().div_ceil(tile.vectors);
            let per_task = tiles.div_ceil(rayon::current_num_threads() * 8).max(1);
            segs.par_chunks(tile.vectors * per_task).for_each(|chunk| {
                let work = x86::Work { x: &src.data, job, cout: g.cout, npix: g.oh * g.ow, epi, out: dst };
                // SAFETY: `isa` was detected at run time; the segments' taps lie inside the
                // source (see `conv` and `conv_transpose`) and each (pixel, channel) output is
                // written by exactly one tile.
                unsafe {
                    match (isa, tile) {
                        (Isa::Avx512, isa::AVX512_CONV_TILE) => x86::tiles_avx512(&work, chunk),
                        (Isa::Avx2, isa::AVX2_CONV_TILE) => {
                            const T: ConvTile = isa::AVX2_CONV_TILE;
                            x86::tiles_avx2::<{ T.channels }, { T.vectors }>(&work, chunk)
                        }
                        (Isa::Avx2, isa::AVX2_NARROW_CONV_TILE) => {
                            const T: ConvTile = isa::AVX2_NARROW_CONV_TILE;
                            x86::tiles_avx2::<{ T.channels }, { T.vectors }>(&work, chunk)
                        }
                        _ => unreachable!("Isa::conv_tile gives no other tile"),
                    }
                }
            });
        }
        // SAFETY: the jobs' segments cover every output pixel once, and every tile writes all of
        // its channels below cout: all `len` floats are written.
        unsafe { out.set_len(len) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (isa, tile, src, jobs, epi);
    out
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Epilogue, Job, Segment, SharedOut};
    use crate::backend::cpu::isa;
    use crate::backend::cpu::simd::{Vector, Ymm, Zmm};

    /// What the tiles of one job read and write.
    pub struct Work<'a> {
        pub x: &'a [f32],
        pub job: &'a Job,
        pub cout: usize,
        pub npix: usize,
        pub epi: &'a Epilogue<'a>,
        pub out: SharedOut,
    }

    /// One register tile: `CO` output channels from `co0` times the (up to `PV`) segments `segs`,
    /// with the epilogue applied in registers before the store (the strided outputs of a
    /// transposed phase, and their residuals, are scattered and gathered lane by lane).
    ///
    /// # Safety
    /// `x` is the source (every tap of every segment in bounds), `w` the block's `taps * CO`
    /// packed weights; this call writes the block's channels below `work.cout` at the segments'
    /// pixels of `work.out`.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // register tile: one index over several fixed-size arrays
    unsafe fn tile<V: Vector, const CO: usize, const PV: usize>(
        work: &Work,
        w: *const f32,
        segs: &[Segment],
        co0: usize,
    ) {
        let (x, taps) = (work.x.as_ptr(), &work.job.taps);
        let mut acc = [[V::zero(); PV]; CO];
        let mut base = [0usize; PV];
        for (j, b) in base.iter_mut().enumerate() {
            // A missing segment repeats the first one; its sums are not stored.
            *b = segs[if j < segs.len() { j } else { 0 }].input;
        }
        let mut wp = w;
        for &t in taps.iter() {
            let mut v = [V::zero(); PV];
            for j in 0..PV {
                v[j] = V::load(x.add(base[j] + t));
            }
            for c in 0..CO {
                let wc = V::splat(wp.add(c));
                for j in 0..PV {
                    acc[c][j] = acc[c][j].fma(v[j], wc);
                }
            }
            wp = wp.add(CO);
        }
        let epi = work.epi;
        for c in 0..CO.min(work.cout - co0) {
            let co = co0 + c;
            let bias = epi.bias.map_or(0.0, |b| b[co]);
            for (j, s) in segs.iter().enumerate() {
                let at = s.output + co * work.npix;
                let p = work.out.at(at);
                let mut v = acc[c][j];
                if epi.bias.is_some() {
                    v = v.add(V::splat(&bias));
                }
                if let Some(r) = epi.residual {
                    v = v.add(V::load_strided(r.as_ptr().add(at), s.len, s.step));
                }
                v.activate(epi.act).store_strided(p, s.len, s.step);
            }
        }
    }

    /// Every channel block of the tiles of `segs`.
    ///
    /// # Safety
    /// The CPU supports `V`'s instructions; `segs` are segments of `work`'s job.
    #[inline(always)]
    unsafe fn tiles<V: Vector, const CO: usize, const PV: usize>(work: &Work, segs: &[Segment]) {
        let job = work.job;
        let k = job.taps.len();
        for tile_segs in segs.chunks(PV) {
            for co0 in (0..work.cout).step_by(CO) {
                tile::<V, CO, PV>(work, job.packed.as_ptr().add(co0 * k), tile_segs, co0);
            }
        }
    }

    /// [`tiles`] on 16-lane vectors, 8 channels per tile (24 accumulators).
    ///
    /// # Safety
    /// The CPU supports AVX-512F; `segs` are segments of `work`'s job.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn tiles_avx512(work: &Work, segs: &[Segment]) {
        tiles::<Zmm, { isa::AVX512_CONV_TILE.channels }, { isa::AVX512_CONV_TILE.vectors }>(work, segs)
    }

    /// [`tiles`] on 8-lane vectors, `CO` channels times `PV` vectors per tile (the AVX2 tiles of
    /// [`isa::Isa::conv_tile`]: 9 or 8 accumulators).
    ///
    /// # Safety
    /// The CPU supports AVX2 and FMA; `segs` are segments of `work`'s job, whose weights were
    /// packed in blocks of `CO` channels.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn tiles_avx2<const CO: usize, const PV: usize>(work: &Work, segs: &[Segment]) {
        tiles::<Ymm, CO, PV>(work, segs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::shapes::Activation;

    fn values(n: usize, seed: u64) -> Vec<f32> {
        crate::core::seeded::Uniform::new(seed).values(n, 1.0)
    }

    /// The convolution (or, `transposed`, the transposed convolution with the same geometry
    /// and `[cin, cout, kh, kw]` weights) summed in f64, then the epilogue.
    fn reference(x: &[f32], w: &[f32], g: &Geometry, transposed: bool, epi: &Epilogue) -> Vec<f64> {
        let mut out = vec![0.0f64; g.n * g.cout * g.oh * g.ow];
        for b in 0..g.n {
            for ci in 0..g.cin {
                for iy in 0..g.ih {
                    for ix in 0..g.iw {
                        let xv = x[((b * g.cin + ci) * g.ih + iy) * g.iw + ix] as f64;
                        for co in 0..g.cout {
                            for ky in 0..g.kh {
                                for kx in 0..g.kw {
                                    // Output pixel fed by input (iy, ix) through tap (ky, kx).
                                    let (oy, ox, wv) = if transposed {
                                        let oy = (iy * g.stride.0 + ky) as isize - g.padding.0 as isize;
                                        let ox = (ix * g.stride.1 + kx) as isize - g.padding.1 as isize;
                                        (oy, ox, w[((ci * g.cout + co) * g.kh + ky) * g.kw + kx])
                                    } else {
                                        let ny = iy as isize + g.padding.0 as isize - (ky * g.dilation.0) as isize;
                                        let nx = ix as isize + g.padding.1 as isize - (kx * g.dilation.1) as isize;
                                        if ny < 0
                                            || nx < 0
                                            || ny % g.stride.0 as isize != 0
                                            || nx % g.stride.1 as isize != 0
                                        {
                                            continue;
                                        }
                                        (
                                            ny / g.stride.0 as isize,
                                            nx / g.stride.1 as isize,
                                            w[((co * g.cin + ci) * g.kh + ky) * g.kw + kx],
                                        )
                                    };
                                    if oy < 0 || ox < 0 || oy as usize >= g.oh || ox as usize >= g.ow {
                                        continue;
                                    }
                                    out[((b * g.cout + co) * g.oh + oy as usize) * g.ow + ox as usize] +=
                                        xv * wv as f64;
                                }
                            }
                        }
                    }
                }
            }
        }
        let npix = g.oh * g.ow;
        for (i, v) in out.iter_mut().enumerate() {
            let pre = *v
                + epi.bias.map_or(0.0, |b| b[(i / npix) % g.cout] as f64)
                + epi.residual.map_or(0.0, |r| r[i] as f64);
            *v = crate::backend::cpu::activation::activate(pre as f32, epi.act) as f64;
        }
        out
    }

    #[allow(clippy::too_many_arguments)]
    fn geometry(
        n: usize,
        cin: usize,
        (ih, iw): (usize, usize),
        cout: usize,
        (kh, kw): (usize, usize),
        stride: (usize, usize),
        padding: (usize, usize),
        dilation: (usize, usize),
        transposed: bool,
    ) -> Geometry {
        let (oh, ow) = if transposed {
            ((ih - 1) * stride.0 + kh - 2 * padding.0, (iw - 1) * stride.1 + kw - 2 * padding.1)
        } else {
            (
                (ih + 2 * padding.0 - dilation.0 * (kh - 1) - 1) / stride.0 + 1,
                (iw + 2 * padding.1 - dilation.1 * (kw - 1) - 1) / stride.1 + 1,
            )
        };
        Geometry { n, cin, ih, iw, cout, oh, ow, kh, kw, stride, padding, dilation }
    }

    /// Every instruction set this CPU has, on convolutions and transposed convolutions of odd
    /// sizes (partial vectors, channel counts off the tile, on each AVX2 tile (8, 16 and 4 channels:
    /// the narrow tile), padding wider than the kernel, 1 x 1, strides and dilations per axis,
    /// kernels smaller than the stride) and every epilogue, against
    /// an f64 loop. Tolerance 2e-5 absolute on outputs of order 1 (sums of at most 200 f32
    /// products in one FMA chain).
    #[test]
    fn direct_kernels_match_a_plain_loop() {
        let isas = isa::supported();
        println!("direct convolution instruction sets on this CPU: {isas:?}");
        let convs = [
            geometry(2, 3, (13, 37), 11, (3, 5), (1, 1), (1, 2), (1, 1), false),
            geometry(1, 4, (20, 22), 9, (4, 4), (2, 2), (1, 1), (1, 1), false),
            geometry(1, 2, (15, 19), 5, (3, 3), (2, 3), (0, 1), (2, 1), false),
            geometry(1, 3, (6, 5), 8, (2, 2), (1, 1), (3, 3), (1, 1), false),
            geometry(3, 5, (9, 1), 17, (3, 1), (1, 1), (1, 0), (1, 1), false),
            geometry(2, 12, (7, 21), 10, (1, 1), (1, 1), (0, 0), (1, 1), false),
        ];
        let transposed = [
            geometry(2, 6, (7, 9), 5, (4, 4), (2, 2), (1, 1), (1, 1), true),
            geometry(1, 3, (5, 6), 9, (3, 3), (2, 2), (1, 1), (1, 1), true),
            geometry(1, 2, (4, 5), 3, (2, 2), (3, 3), (0, 0), (1, 1), true),
            geometry(1, 4, (6, 7), 10, (5, 3), (2, 3), (2, 0), (1, 1), true),
            geometry(1, 3, (5, 7), 16, (4, 4), (2, 2), (1, 1), (1, 1), true),
            geometry(2, 4, (6, 11), 4, (5, 5), (1, 1), (2, 2), (1, 1), true),
        ];
        let narrow =
            convs.iter().chain(&transposed).filter(|g| Isa::Avx2.conv_tile(g.cout) == isa::AVX2_NARROW_CONV_TILE);
        assert!(narrow.count() >= 3, "the cases cover AVX2's narrow tile");
        let cases = convs.iter().map(|g| (g, false)).chain(transposed.iter().map(|g| (g, true)));
        let mut checked = 0;
        for (case, (g, t)) in cases.enumerate() {
            let x = values(g.n * g.cin * g.ih * g.iw, case as u64);
            let w = values(g.cout * g.cin * g.kh * g.kw, 100 + case as u64);
            let bias = values(g.cout, 200 + case as u64);
            let residual = values(g.n * g.cout * g.oh * g.ow, 300 + case as u64);
            let epilogues = [
                Epilogue { bias: None, residual: None, act: Activation::None },
                Epilogue { bias: Some(&bias), residual: Some(&residual), act: Activation::Relu },
                Epilogue { bias: Some(&bias), residual: None, act: Activation::Gelu },
                Epilogue { bias: None, residual: Some(&residual), act: Activation::Sigmoid },
            ];
            for epi in &epilogues {
                let want = reference(&x, &w, g, t, epi);
                for &isa in &isas {
                    let got = if t { conv_transpose_on(isa, &x, &w, g, epi) } else { conv_on(isa, &x, &w, g, epi) };
                    assert_eq!(got.len(), want.len());
                    let worst = got.iter().zip(&want).map(|(a, b)| (*a as f64 - b).abs()).fold(0.0, f64::max);
                    assert!(
                        worst < 2e-5,
                        "case {case} ({isa:?}, transposed {t}, act {:?}): max error {worst}",
                        epi.act
                    );
                    checked += 1;
                }
            }
        }
        println!("{checked} direct convolutions checked");
    }
}
