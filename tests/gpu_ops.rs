//! Every backend op on the GPU against the CPU reference, over many shapes: odd sizes, strides,
//! padding, dilation, groups, batches and sizes that are not multiples of the 64x64 tiles.
//!
//! Tolerance: 1e-4 of the output's largest magnitude. Both sides compute in f32; the GPU sums
//! in another order (tiles of 16, fma) than the CPU loops, which for the longest reductions here
//! (K = 2304) leaves errors of a few 1e-6 relative, well inside the bound, while any indexing
//! mistake produces errors of order 1.

mod common;

use common::{assert_close, gpu, random, scaled, ErrorTable};
use ssgd::backend::cpu::CpuBackend;
use ssgd::backend::gpu::GpuBackend;
use ssgd::backend::Backend;
use ssgd::core::shapes::{Activation, BinaryOp, Conv2d, ConvTranspose2d, MaxPool2d, ResizeMode, SliceAxis};
use ssgd::Tensor;

const TOL: f32 = 1e-4;

fn up(g: &GpuBackend, t: &Tensor) -> <GpuBackend as Backend>::Tensor {
    g.upload(t).expect("upload")
}

fn down(g: &GpuBackend, t: &<GpuBackend as Backend>::Tensor) -> Tensor {
    g.download(&[t]).expect("download").remove(0)
}

#[test]
fn conv2d_matches_cpu() {
    let Some(g) = gpu("conv2d") else { return };
    let cpu = CpuBackend;
    let mut table = ErrorTable::default();
    // (n, cin, h, w, cout, (kh, kw), stride, padding, dilation, groups, bias, residual, act)
    type Case = (
        usize,
        usize,
        usize,
        usize,
        usize,
        (usize, usize),
        (usize, usize),
        (usize, usize),
        (usize, usize),
        usize,
        bool,
        bool,
        Activation,
    );
    let cases: Vec<Case> = vec![
        (1, 3, 17, 19, 8, (3, 3), (1, 1), (1, 1), (1, 1), 1, true, false, Activation::None),
        (2, 4, 13, 11, 6, (3, 3), (2, 2), (1, 1), (1, 1), 2, true, false, Activation::Relu),
        (1, 8, 20, 20, 8, (3, 3), (1, 1), (2, 2), (2, 2), 8, false, false, Activation::None),
        (3, 5, 9, 14, 70, (1, 1), (1, 1), (0, 0), (1, 1), 1, true, false, Activation::Sigmoid),
        (1, 4, 30, 31, 16, (9, 9), (1, 1), (4, 4), (1, 1), 1, true, false, Activation::Relu),
        (2, 16, 15, 15, 32, (4, 4), (2, 2), (1, 1), (1, 1), 1, true, false, Activation::Relu),
        (1, 3, 7, 9, 5, (2, 3), (1, 2), (0, 1), (1, 1), 1, false, false, Activation::Gelu),
        (2, 12, 10, 10, 12, (3, 3), (1, 1), (1, 1), (1, 1), 1, true, true, Activation::Relu),
        (1, 64, 16, 16, 65, (3, 3), (1, 1), (1, 1), (1, 1), 1, true, false, Activation::None),
        (1, 256, 9, 7, 129, (3, 3), (1, 1), (1, 1), (1, 1), 1, true, true, Activation::None),
        (1, 6, 5, 5, 9, (5, 5), (3, 3), (2, 2), (1, 1), 3, true, false, Activation::None),
    ];
    for (i, &(n, cin, h, w, cout, k, stride, padding, dilation, groups, bias, residual, act)) in
        cases.iter().enumerate()
    {
        let p = Conv2d { stride, padding, dilation, groups, activation: act };
        let x = random(&[n, cin, h, w], 10 + i as u64);
        let wt = scaled(&random(&[cout, cin / groups, k.0, k.1], 20 + i as u64), 0.3);
        let b = random(&[cout], 30 + i as u64);
        let out_shape = ssgd::core::shapes::conv2d_shape(x.shape(), wt.shape(), None, &p).unwrap();
        let r = random(&out_shape, 40 + i as u64);
        let expect = cpu.conv2d(&x, &wt, bias.then_some(&b), residual.then_some(&r), &p).unwrap();
        let (gx, gw, gb, gr) = (up(&g, &x), up(&g, &wt), up(&g, &b), up(&g, &r));
        let got = down(&g, &g.conv2d(&gx, &gw, bias.then_some(&gb), residual.then_some(&gr), &p).unwrap());
        table.record("conv2d", assert_close(&format!("conv2d case {i}"), &got, &expect, TOL));
    }
    table.print("GPU vs CPU");
}

#[test]
fn conv_transpose2d_matches_cpu() {
    let Some(g) = gpu("conv_transpose2d") else { return };
    let cpu = CpuBackend;
    let mut table = ErrorTable::default();
    // (n, cin, h, w, cout, (kh, kw), stride, padding, output_padding, dilation, groups, bias, act)
    type Case =
        (usize, usize, usize, usize, usize, (usize, usize), usize, usize, usize, usize, usize, bool, Activation);
    let cases: Vec<Case> = vec![
        (1, 8, 7, 9, 4, (4, 4), 2, 1, 0, 1, 1, true, Activation::Relu),
        (2, 6, 5, 5, 6, (3, 3), 2, 1, 1, 1, 2, true, Activation::None),
        (1, 3, 4, 6, 5, (2, 2), 2, 0, 0, 1, 1, false, Activation::None),
        (1, 4, 6, 6, 3, (9, 9), 1, 4, 0, 1, 1, true, Activation::Sigmoid),
        (3, 5, 5, 4, 7, (3, 3), 1, 2, 0, 2, 1, true, Activation::None),
        (1, 16, 28, 28, 8, (4, 4), 2, 1, 0, 1, 1, true, Activation::Relu),
    ];
    for (i, &(n, cin, h, w, cout, k, s, pad, op, dil, groups, bias, act)) in cases.iter().enumerate() {
        let p = ConvTranspose2d {
            stride: (s, s),
            padding: (pad, pad),
            output_padding: (op, op),
            dilation: (dil, dil),
            groups,
            activation: act,
        };
        let x = random(&[n, cin, h, w], 100 + i as u64);
        let wt = scaled(&random(&[cin, cout / groups, k.0, k.1], 110 + i as u64), 0.3);
        let b = random(&[cout], 120 + i as u64);
        let expect = cpu.conv_transpose2d(&x, &wt, bias.then_some(&b), &p).unwrap();
        let got = down(&g, &g.conv_transpose2d(&up(&g, &x), &up(&g, &wt), bias.then_some(&up(&g, &b)), &p).unwrap());
        table.record("conv_transpose2d", assert_close(&format!("conv_transpose2d case {i}"), &got, &expect, TOL));
    }
    table.print("GPU vs CPU");
}

#[test]
fn matmul_matches_cpu() {
    let Some(g) = gpu("matmul") else { return };
    let cpu = CpuBackend;
    let mut table = ErrorTable::default();
    // (a shape, b shape, transpose_b, bias, act)
    type Case = (Vec<usize>, Vec<usize>, bool, bool, Activation);
    let cases: Vec<Case> = vec![
        (vec![1, 1], vec![1, 1], false, false, Activation::None),
        (vec![65, 33], vec![33, 70], false, true, Activation::None),
        (vec![2, 3, 17, 64], vec![2, 3, 64, 19], false, false, Activation::None),
        (vec![2, 1, 5, 8], vec![3, 8, 6], false, false, Activation::Relu),
        (vec![4, 7, 96], vec![96, 130], false, true, Activation::Gelu),
        (vec![3, 50, 96], vec![288, 96], true, true, Activation::None),
        (vec![128, 256], vec![256, 96], false, false, Activation::None),
        (vec![6, 49, 32], vec![6, 49, 32], true, false, Activation::None),
        (vec![1, 2304], vec![10, 2304], true, true, Activation::Sigmoid),
    ];
    for (i, (a, b, tb, bias, act)) in cases.iter().enumerate() {
        let x = random(a, 200 + i as u64);
        let y = random(b, 210 + i as u64);
        let n = if *tb { b[b.len() - 2] } else { b[b.len() - 1] };
        let bs = random(&[n], 220 + i as u64);
        let expect = cpu.matmul(&x, &y, bias.then_some(&bs), *tb, *act).unwrap();
        let got = down(&g, &g.matmul(&up(&g, &x), &up(&g, &y), bias.then_some(&up(&g, &bs)), *tb, *act).unwrap());
        table.record("matmul", assert_close(&format!("matmul case {i}"), &got, &expect, TOL));
    }
    let x = random(&[5, 3, 40], 230);
    let w = random(&[24, 40], 231);
    let expect = cpu.linear(&x, &cpu.upload_linear_weight(&w).unwrap(), None, Activation::None).unwrap();
    let got = down(&g, &g.linear(&up(&g, &x), &g.upload_linear_weight(&w).unwrap(), None, Activation::None).unwrap());
    table.record("linear", assert_close("linear", &got, &expect, TOL));
    table.print("GPU vs CPU");
}

#[test]
fn norms_softmax_activations_match_cpu() {
    let Some(g) = gpu("norm/softmax/activation") else { return };
    let cpu = CpuBackend;
    let mut table = ErrorTable::default();
    for (i, shape) in [vec![5, 7], vec![3, 4, 96], vec![2, 300], vec![1, 1], vec![2, 1000]].iter().enumerate() {
        let c = *shape.last().unwrap();
        let x = scaled(&random(shape, 300 + i as u64), 3.0);
        let (gm, bt) = (random(&[c], 310 + i as u64), random(&[c], 320 + i as u64));
        let expect = cpu.layer_norm(&x, &gm, &bt, 1e-5).unwrap();
        let got = down(&g, &g.layer_norm(&up(&g, &x), &up(&g, &gm), &up(&g, &bt), 1e-5).unwrap());
        table.record("layer_norm", assert_close(&format!("layer_norm {shape:?}"), &got, &expect, TOL));
        let expect = cpu.softmax(&scaled(&x, 4.0)).unwrap();
        let got = down(&g, &g.softmax(&up(&g, &scaled(&x, 4.0))).unwrap());
        table.record("softmax", assert_close(&format!("softmax {shape:?}"), &got, &expect, TOL));
    }
    for (i, shape) in [vec![2, 5, 3, 4], vec![1, 7, 1, 1], vec![3, 2, 9]].iter().enumerate() {
        let x = random(shape, 330 + i as u64);
        let (s, t) = (random(&[shape[1]], 340), random(&[shape[1]], 341));
        let expect = cpu.batch_norm(&x, &s, &t).unwrap();
        let got = down(&g, &g.batch_norm(&up(&g, &x), &up(&g, &s), &up(&g, &t)).unwrap());
        table.record("batch_norm", assert_close(&format!("batch_norm {shape:?}"), &got, &expect, TOL));
    }
    for act in [Activation::Relu, Activation::Gelu, Activation::Sigmoid, Activation::None] {
        for (i, n) in [1usize, 7, 1000, 65_537].iter().enumerate() {
            let x = scaled(&random(&[*n], 350 + i as u64), 6.0);
            let expect = cpu.activation(&x, act).unwrap();
            let got = down(&g, &g.activation(&up(&g, &x), act).unwrap());
            table.record(
                &format!("{act:?}").to_lowercase(),
                assert_close(&format!("{act:?} n={n}"), &got, &expect, TOL),
            );
        }
    }
    table.print("GPU vs CPU");
}

#[test]
fn elementwise_pool_resize_match_cpu() {
    let Some(g) = gpu("binary/pool/resize") else { return };
    let cpu = CpuBackend;
    let mut table = ErrorTable::default();
    for (i, (a, b)) in [
        (vec![2, 3, 4], vec![3, 1]),
        (vec![5], vec![5]),
        (vec![2, 1, 4, 1], vec![3, 1, 5]),
        (vec![1], vec![2, 3, 3, 2, 2]),
        (vec![2, 8, 5, 5], vec![2, 8, 1, 1]),
    ]
    .iter()
    .enumerate()
    {
        for op in [BinaryOp::Add, BinaryOp::Mul] {
            let (x, y) = (random(a, 400 + i as u64), random(b, 410 + i as u64));
            let expect = cpu.binary(&x, &y, op).unwrap();
            let got = down(&g, &g.binary(&up(&g, &x), &up(&g, &y), op).unwrap());
            table.record(
                &format!("{op:?}").to_lowercase(),
                assert_close(&format!("{op:?} {a:?} {b:?}"), &got, &expect, TOL),
            );
        }
    }
    for (i, shape) in [vec![2, 3, 7, 9], vec![1, 64, 1, 1], vec![1, 2, 33, 65]].iter().enumerate() {
        let x = random(shape, 420 + i as u64);
        let expect = cpu.global_avg_pool(&x).unwrap();
        let got = down(&g, &g.global_avg_pool(&up(&g, &x)).unwrap());
        table.record("global_avg_pool", assert_close(&format!("global_avg_pool {shape:?}"), &got, &expect, TOL));
    }
    let pools = [
        MaxPool2d::new(3, 2, 1),
        MaxPool2d::new(2, 2, 0),
        MaxPool2d::new(1, 2, 0),
        MaxPool2d { ceil_mode: true, ..MaxPool2d::new(3, 2, 0) },
        MaxPool2d { dilation: (2, 2), ..MaxPool2d::new(3, 1, 1) },
    ];
    for (i, p) in pools.iter().enumerate() {
        let x = random(&[2, 3, 10, 11], 430 + i as u64);
        let expect = cpu.max_pool2d(&x, p).unwrap();
        let got = down(&g, &g.max_pool2d(&up(&g, &x), p).unwrap());
        table.record("max_pool2d", assert_close(&format!("max_pool2d {p:?}"), &got, &expect, TOL));
    }
    for (i, (shape, size)) in [
        (vec![1, 2, 5, 7], (10, 14)),
        (vec![1, 2, 5, 7], (11, 13)),
        (vec![2, 3, 9, 8], (3, 4)),
        (vec![2, 3, 7, 5], (7, 5)),
        (vec![1, 1, 1, 1], (4, 3)),
    ]
    .iter()
    .enumerate()
    {
        for mode in [ResizeMode::Nearest, ResizeMode::Bilinear] {
            let x = random(shape, 440 + i as u64);
            let expect = cpu.resize(&x, *size, mode).unwrap();
            let got = down(&g, &g.resize(&up(&g, &x), *size, mode).unwrap());
            table.record(
                &format!("resize {mode:?}").to_lowercase(),
                assert_close(&format!("{mode:?} {shape:?}->{size:?}"), &got, &expect, TOL),
            );
        }
    }
    table.print("GPU vs CPU");
}

#[test]
fn layout_ops_match_cpu() {
    let Some(g) = gpu("layout") else { return };
    let cpu = CpuBackend;
    let mut table = ErrorTable::default();
    let parts = [random(&[2, 3, 4, 5], 500), random(&[2, 1, 4, 5], 501), random(&[2, 2, 4, 5], 502)];
    let expect = cpu.concat(&[&parts[0], &parts[1], &parts[2]], 1).unwrap();
    let gp: Vec<_> = parts.iter().map(|t| up(&g, t)).collect();
    let got = down(&g, &g.concat(&[&gp[0], &gp[1], &gp[2]], 1).unwrap());
    table.record("concat", assert_close("concat dim 1", &got, &expect, 0.0));
    let (a, b) = (random(&[3, 4, 2], 503), random(&[3, 4, 7], 504));
    let expect = cpu.concat(&[&a, &b], 2).unwrap();
    let got = down(&g, &g.concat(&[&up(&g, &a), &up(&g, &b)], 2).unwrap());
    table.record("concat", assert_close("concat dim 2", &got, &expect, 0.0));
    for dims in [vec![0, 2, 3, 1], vec![3, 1, 0, 2], vec![0, 1, 2, 3]] {
        let x = random(&[2, 3, 4, 5], 505);
        let expect = cpu.permute(&x, &dims).unwrap();
        let got = down(&g, &g.permute(&up(&g, &x), &dims).unwrap());
        table.record("permute", assert_close(&format!("permute {dims:?}"), &got, &expect, 0.0));
    }
    let x = random(&[2, 3, 7, 2, 5, 4], 506);
    let dims = [0, 1, 3, 2, 4, 5];
    let expect = cpu.permute(&x, &dims).unwrap();
    let got = down(&g, &g.permute(&up(&g, &x), &dims).unwrap());
    table.record("permute", assert_close("permute 6-D", &got, &expect, 0.0));
    let x = random(&[2, 3, 4], 507);
    let pads = [(0, 0), (1, 2), (3, 0)];
    let expect = cpu.pad(&x, &pads, -1.5).unwrap();
    let got = down(&g, &g.pad(&up(&g, &x), &pads, -1.5).unwrap());
    table.record("pad", assert_close("pad", &got, &expect, 0.0));
    let x = random(&[4, 9, 6], 508);
    for s in [
        SliceAxis { dim: 1, start: 1, end: 8, step: 2 },
        SliceAxis { dim: 2, start: 0, end: 6, step: 3 },
        SliceAxis { dim: 0, start: 3, end: 99, step: 1 },
    ] {
        let expect = cpu.slice(&x, s).unwrap();
        let got = down(&g, &g.slice(&up(&g, &x), s).unwrap());
        table.record("slice", assert_close(&format!("slice {s:?}"), &got, &expect, 0.0));
    }
    let r = g.reshape(&up(&g, &x), &[36, 6]).unwrap();
    assert_eq!(down(&g, &r).data(), x.data());
    assert!(g.reshape(&up(&g, &x), &[5, 5]).is_err());
    table.print("GPU vs CPU");
}

/// A chain of ops records into one encoder and comes back in one readback.
#[test]
fn forward_pass_records_once_and_reads_back_once() {
    let Some(g) = gpu("one encoder") else { return };
    let cpu = CpuBackend;
    let x = random(&[2, 3, 12, 12], 600);
    let w = random(&[8, 3, 3, 3], 601);
    let gx = up(&g, &x);
    let gw = up(&g, &w);
    let y1 = g.conv2d(&gx, &gw, None, None, &Conv2d::new(1, 1).with_activation(Activation::Relu)).unwrap();
    let y2 = g.global_avg_pool(&y1).unwrap();
    let y3 = g.activation(&y2, Activation::Sigmoid).unwrap();
    let y4 = g.mul(&y1, &y3).unwrap();
    assert_eq!(g.pending_dispatches(), 4, "four ops recorded, nothing submitted yet");
    let out = g.download(&[&y2, &y4]).unwrap();
    assert_eq!(g.pending_dispatches(), 0);
    let c1 = cpu.conv2d(&x, &w, None, None, &Conv2d::new(1, 1).with_activation(Activation::Relu)).unwrap();
    let c2 = cpu.global_avg_pool(&c1).unwrap();
    let c4 = cpu.mul(&c1, &cpu.activation(&c2, Activation::Sigmoid).unwrap()).unwrap();
    assert_close("chained avg pool", &out[0], &c2, TOL);
    assert_close("chained SE-style rescale", &out[1], &c4, TOL);
}

/// More than 65535 workgroups in one dimension are split over two.
#[test]
fn large_dispatch_is_split() {
    let Some(g) = gpu("dispatch split") else { return };
    let n = 65_536 * 256 + 3;
    let x = Tensor::from_fn(&[n], |i| (i % 1000) as f32 - 500.0);
    let got = down(&g, &g.activation(&up(&g, &x), Activation::Relu).unwrap());
    assert!(got.data().iter().zip(x.data()).all(|(a, b)| *a == b.max(0.0)), "relu over {n} elements");
}

/// Tensors over the adapter's storage-binding limit are refused with a clear error.
#[test]
fn oversized_tensor_is_an_error_not_a_panic() {
    let Some(g) = gpu("binding limit") else { return };
    let limit = g.context().max_binding_bytes();
    let n = (limit / 4 + 1024) as usize;
    let x = Tensor::zeros(&[n]);
    let err = match g.upload(&x) {
        Ok(_) => panic!("upload of {n} floats should exceed the {limit}-byte binding limit"),
        Err(e) => e.to_string(),
    };
    assert!(err.contains("storage binding limit"), "{err}");
}

/// Shape errors are values, identical on both backends.
#[test]
fn shape_errors_are_reported() {
    let Some(g) = gpu("shape errors") else { return };
    let cpu = CpuBackend;
    let x = random(&[1, 4, 5, 5], 700);
    let w = random(&[2, 3, 3, 3], 701);
    let ce = cpu.conv2d(&x, &w, None, None, &Conv2d::new(1, 1)).unwrap_err().to_string();
    let ge = g.conv2d(&up(&g, &x), &up(&g, &w), None, None, &Conv2d::new(1, 1)).err().unwrap().to_string();
    assert_eq!(ce, ge);
    assert!(ce.contains("input channels"), "{ce}");
}

/// The fused window-attention kernel against the CPU reference: windows 7 and 12, shifted and
/// not, maps padded to whole windows, a map smaller than the window (shift switched off).
#[test]
fn window_attention_matches_cpu() {
    use ssgd::core::shapes::WindowAttention;
    let Some(g) = gpu("window attention") else { return };
    let cpu = CpuBackend;
    let mut table = ErrorTable::default();
    // (batch, h, w, channels, heads, window, shift)
    let cases = [
        (1, 14, 14, 64, 2, 7, 0),
        (2, 17, 23, 96, 3, 7, 3),
        (1, 25, 35, 32, 2, 7, 3),
        (1, 24, 24, 64, 2, 12, 6),
        (2, 30, 19, 64, 4, 12, 6),
        (1, 30, 19, 64, 2, 12, 0),
        (1, 4, 5, 32, 2, 7, 3),
    ];
    for (i, &(b, h, w, c, heads, ws, shift)) in cases.iter().enumerate() {
        let p = WindowAttention { heads, window: (ws, ws), shift: (shift, shift) };
        let qkv = scaled(&random(&[b, h, w, 3 * c], 800 + i as u64), 2.0);
        let bias = random(&[3 * c], 810 + i as u64);
        let rel = random(&[heads, ws * ws, ws * ws], 820 + i as u64);
        let expect = cpu.window_attention(&qkv, &bias, &rel, &p).unwrap();
        let got = down(&g, &g.window_attention(&up(&g, &qkv), &up(&g, &bias), &up(&g, &rel), &p).unwrap());
        table.record(
            &format!("window_attention ws{ws}"),
            assert_close(&format!("window attention case {i}"), &got, &expect, TOL),
        );
    }
    table.print("GPU vs CPU");
}

/// Mask-D inputs built on the GPU from mask probabilities equal the host reference: pasting,
/// crops at scale 1 and 2 and partly outside the frame, both normalisations.
#[test]
fn mask_d_matches_cpu() {
    use ssgd::core::shapes::{InputLayout, MaskD, MaskSource};
    let Some(g) = gpu("mask_d") else { return };
    let cpu = CpuBackend;
    let mut table = ErrorTable::default();
    let (h, w) = (50, 70);
    let rgb = Tensor::from_fn(&[3 * h * w], |i| ((i * 37) % 256) as f32);
    let depth = Tensor::from_fn(&[h * w], |i| 0.5 + ((i * 13) % 100) as f32 / 200.0);
    let frame = Tensor::new(&[1, 4, h, w], [rgb.data(), depth.data()].concat()).unwrap();
    let masks = Tensor::from_fn(&[3, 28, 28], |i| ((i * 7919) % 1000) as f32 / 1000.0);
    let boxes =
        Tensor::new(&[3, 4], vec![5.0, 4.0, 30.5, 40.2, 40.0, 10.0, 69.0, 49.0, -3.0, 20.0, 20.0, 60.0]).unwrap();
    let crops = Tensor::new(&[3, 3], vec![0.0, 0.0, 1.0, 30.0, 10.0, 1.0, -10.0, -5.0, 2.0]).unwrap();
    for layout in [InputLayout::MaskD, InputLayout::RgbD, InputLayout::DepthRgb] {
        let p = MaskD { size: 32, layout, mask_thresh: 0.5, source: MaskSource::Pasted };
        let expect = cpu.mask_d(&frame, &masks, &boxes, &crops, &p).unwrap();
        let got = down(&g, &g.mask_d(&up(&g, &frame), &up(&g, &masks), &up(&g, &boxes), &up(&g, &crops), &p).unwrap());
        let mask_of = |t: &Tensor| -> Vec<f32> {
            (0..3).flat_map(|k| t.data()[(k * 5 + 4) * 1024..(k * 5 + 5) * 1024].to_vec()).collect()
        };
        assert_eq!(mask_of(&got), mask_of(&expect), "crop masks");
        assert!(mask_of(&got).contains(&1.0) && mask_of(&got).contains(&0.0), "masks are not trivial");
        table.record("mask_d", assert_close(&format!("mask_d {layout:?}"), &got, &expect, TOL));
    }
    // Frame masks (a caller's, `ssgd grasp --mask`): read at the pixel, no paste.
    let frame_masks = Tensor::from_fn(&[3, h, w], |i| ((i / w + i % w + i / (h * w)) % 3 == 0) as u8 as f32);
    let p = MaskD { size: 32, layout: InputLayout::MaskD, mask_thresh: 0.5, source: MaskSource::Frame };
    let expect = cpu.mask_d(&frame, &frame_masks, &boxes, &crops, &p).unwrap();
    let got =
        down(&g, &g.mask_d(&up(&g, &frame), &up(&g, &frame_masks), &up(&g, &boxes), &up(&g, &crops), &p).unwrap());
    table.record("mask_d frame masks", assert_close("mask_d frame masks", &got, &expect, TOL));
    // At scale 1 from the origin the crop mask is the frame mask itself.
    let first: Vec<f32> = (0..32 * 32).map(|i| frame_masks.data()[(i / 32) * w + i % 32]).collect();
    assert_eq!(&got.data()[4 * 1024..5 * 1024], &first[..], "object 0's crop mask is its frame mask");
    let pasted_shape = cpu.mask_d(&frame, &masks, &boxes, &crops, &p).unwrap_err().to_string();
    assert!(pasted_shape.contains("frame masks must be [K, 50, 70]"), "{pasted_shape}");
    table.print("GPU vs CPU");
}
