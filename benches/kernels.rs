//! Kernel benchmarks: matmul, Swin's linear layers (packed weights, GELU epilogue), conv2d,
//! conv_transpose2d (the grasp decoder's strided layers and its 9x9 output layer) and the fused
//! window attention (Swin stages 1 and 3) on the CPU and GPU backends,
//! reported as GFLOP/s (criterion's element throughput is set to the op's floating-point
//! operation count); and the whole SS-GD grasp network end to end.
//!
//! Run: `cargo bench --bench kernels` (set `SSGD_BENCH_QUICK=1` for a short run).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use ssgd::backend::cpu::CpuBackend;
use ssgd::backend::gpu::GpuBackend;
use ssgd::backend::Backend;
use ssgd::core::shapes::{Activation, Conv2d, ConvTranspose2d, WindowAttention};
use ssgd::models::{grasp_net, GraspNetwork};
use ssgd::weights::{self, Weights};
use ssgd::Tensor;
use std::time::Duration;

fn input(shape: &[usize]) -> Tensor {
    Tensor::from_fn(shape, |i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5)
}

/// One matmul (or conv) per iteration; the GPU iteration includes its submit and readback.
fn bench_backend<B: Backend>(c: &mut Criterion, b: &B, label: &str) {
    let mut g = c.benchmark_group(format!("matmul/{label}"));
    for n in [128usize, 256, 512] {
        let (x, y) = (b.upload(&input(&[n, n])).unwrap(), b.upload(&input(&[n, n])).unwrap());
        g.throughput(Throughput::Elements((2 * n * n * n) as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |bench, _| {
            bench.iter(|| {
                let z = b.matmul(&x, &y, None, false, Activation::None).unwrap();
                b.download(&[&z]).unwrap()
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group(format!("linear/{label}"));
    // Swin-T's MLP at 224 x 224: fc1 of stages 1 and 3, fc2 of stage 4 (tokens x in -> out).
    for (m, k, n) in [(3136usize, 96usize, 384usize), (196, 384, 1536), (49, 3072, 768)] {
        let x = b.upload(&input(&[m, k])).unwrap();
        let w = b.upload_linear_weight(&input(&[n, k])).unwrap();
        let bias = b.upload(&input(&[n])).unwrap();
        g.throughput(Throughput::Elements((2 * m * k * n) as u64));
        g.bench_with_input(BenchmarkId::from_parameter(format!("{m}x{k}->{n}_gelu")), &n, |bench, _| {
            bench.iter(|| {
                let z = b.linear(&x, &w, Some(&bias), Activation::Gelu).unwrap();
                b.download(&[&z]).unwrap()
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group(format!("conv2d/{label}"));
    // (cin, cout, size, kernel): a grasp-net 3x3 block and the 9x9 stem.
    for (cin, cout, hw, k) in [(32usize, 32usize, 56usize, 3usize), (64, 64, 28, 3), (4, 32, 112, 9)] {
        let x = b.upload(&input(&[1, cin, hw, hw])).unwrap();
        let w = b.upload(&input(&[cout, cin, k, k])).unwrap();
        let p = Conv2d::new(1, k / 2);
        g.throughput(Throughput::Elements((2 * cin * cout * hw * hw * k * k) as u64));
        g.bench_with_input(BenchmarkId::from_parameter(format!("{cin}x{hw}x{hw}->{cout}_k{k}")), &k, |bench, _| {
            bench.iter(|| {
                let z = b.conv2d(&x, &w, None, None, &p).unwrap();
                b.download(&[&z]).unwrap()
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group(format!("conv_transpose2d/{label}"));
    // (cin, cout, input size, kernel, stride, padding): decoder.2 and decoder.3 at C = 16.
    for (cin, cout, hw, k, s, pad) in [(32usize, 16usize, 112usize, 4usize, 2usize, 1usize), (16, 16, 224, 9, 1, 4)] {
        let x = b.upload(&input(&[1, cin, hw, hw])).unwrap();
        let w = b.upload(&input(&[cin, cout, k, k])).unwrap();
        let p = ConvTranspose2d::new(s, pad, 0);
        g.throughput(Throughput::Elements((2 * cin * cout * hw * hw * k * k) as u64));
        g.bench_with_input(
            BenchmarkId::from_parameter(format!("{cin}x{hw}x{hw}->{cout}_k{k}_s{s}")),
            &k,
            |bench, _| {
                bench.iter(|| {
                    let z = b.conv_transpose2d(&x, &w, None, &p).unwrap();
                    b.download(&[&z]).unwrap()
                })
            },
        );
    }
    g.finish();
    let mut g = c.benchmark_group(format!("window_attention/{label}"));
    // Swin-T stages 1 and 3 at 224: 56 x 56 tokens, C = 96, 3 heads and 14 x 14, C = 384, 12
    // heads; window 7, shifted (the masked windows).
    for (hw, ch, heads) in [(56usize, 96usize, 3usize), (14, 384, 12)] {
        let qkv = b.upload(&input(&[1, hw, hw, 3 * ch])).unwrap();
        let bias = b.upload(&input(&[3 * ch])).unwrap();
        let rel = b.upload(&input(&[heads, 49, 49])).unwrap();
        let p = WindowAttention { heads, window: (7, 7), shift: (3, 3) };
        g.throughput(Throughput::Elements((2 * 2 * (hw / 7) * (hw / 7) * 49 * 49 * ch) as u64));
        g.bench_function(format!("{hw}x{hw}_c{ch}_h{heads}_shifted"), |bench| {
            bench.iter(|| {
                let z = b.window_attention(&qkv, &bias, &rel, &p).unwrap();
                b.download(&[&z]).unwrap()
            })
        });
    }
    g.finish();
}

/// The SS-GD grasp network (C = 16, the shipped size, seeded random weights) on one 224 crop.
fn end_to_end<B: Backend>(c: &mut Criterion, b: &B, label: &str) {
    let w = Weights::from_bytes(
        weights::to_bytes(&grasp_net::random_weights(16, 5, 0), None).unwrap(),
        "seeded random SS-GD",
    )
    .unwrap();
    let net = GraspNetwork::load(b, &w, None).unwrap();
    let x = input(&[1, 4, 224, 224]);
    let mut g = c.benchmark_group(format!("grasp_net/{label}"));
    g.bench_function("c16_224", |bench| {
        bench.iter(|| {
            let maps = net.forward(b, &b.upload(&x).unwrap()).unwrap();
            b.download(&maps.as_array()).unwrap()
        })
    });
    g.finish();
}

fn kernels(c: &mut Criterion) {
    bench_backend(c, &CpuBackend, "cpu");
    end_to_end(c, &CpuBackend, "cpu");
    match GpuBackend::new() {
        Ok(g) => {
            println!("GPU adapter: {}", g.name());
            bench_backend(c, &g, "gpu");
            end_to_end(c, &g, "gpu");
        }
        Err(e) => println!("SKIPPED GPU benches: {e}"),
    }
}

fn config() -> Criterion {
    let quick = std::env::var_os("SSGD_BENCH_QUICK").is_some();
    Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(if quick { 200 } else { 1000 }))
        .measurement_time(Duration::from_secs(if quick { 1 } else { 4 }))
}

criterion_group! { name = benches; config = config(); targets = kernels }
criterion_main!(benches);
