//! Kernel benchmarks: matmul and conv2d on the CPU and GPU backends, reported as GFLOP/s
//! (criterion's element throughput is set to the op's floating-point operation count).
//!
//! Run: `cargo bench --bench kernels` (set `SSGD_BENCH_QUICK=1` for a short run).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use ssgd::backend::cpu::CpuBackend;
use ssgd::backend::gpu::GpuBackend;
use ssgd::backend::Backend;
use ssgd::ops::{Activation, Conv2d};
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
}

fn kernels(c: &mut Criterion) {
    bench_backend(c, &CpuBackend, "cpu");
    match GpuBackend::new() {
        Ok(g) => {
            println!("GPU adapter: {}", g.name());
            bench_backend(c, &g, "gpu");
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
