//! The grasp networks against PyTorch on both backends:
//! - the SS-GD grasp net (random weights, non-trivial batch norms, N = 3 Mask-D batch);
//! - a small random grconvnet3, and the official trained GR-ConvNet checkpoint from
//!   `../shared/grconvnet/` on its golden input (skipped with a message when absent);
//! - a batch of N equals N single runs.
//!
//! Tolerance: 1e-4 of each output map's largest magnitude. The networks chain 20+ convolutions
//! in f32 with batch norms folded into the weights (PyTorch applies them separately), so
//! rounding differs slightly per layer; measured errors are around 1e-6.

mod common;

use common::{gpu, rel_err, ErrorTable};
use ssgd::backend::cpu::CpuBackend;
use ssgd::backend::Backend;
use ssgd::models::{GraspArch, GraspNetwork};
use ssgd::weights::Weights;
use ssgd::Tensor;
use std::path::Path;

const TOL: f32 = 1e-4;

fn fixture(name: &str) -> Weights {
    Weights::open(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)).expect("fixture")
}

/// Runs the network in `w` on `input` and returns the four maps.
fn run<B: Backend>(b: &B, w: &Weights, input: &Tensor) -> Vec<Tensor> {
    let net = GraspNetwork::load(b, w, None).expect("load");
    let x = b.upload(input).unwrap();
    let maps = net.forward(b, &x).expect("forward");
    b.download(&maps.as_array()).unwrap()
}

fn compare(label: &str, got: &[Tensor], expect: &[Tensor], table: &mut ErrorTable) {
    for ((name, g), e) in ["pos", "cos", "sin", "width"].iter().zip(got).zip(expect) {
        assert_eq!(g.shape(), e.shape(), "{label} {name}");
        let err = rel_err(g, e);
        assert!(err <= TOL, "{label} {name}: relative error {err:.3e} above {TOL:.0e}");
        table.record(&format!("{label} {name}"), err);
    }
}

fn expected(w: &Weights, prefix: &str) -> Vec<Tensor> {
    ["pos", "cos", "sin", "width"].iter().map(|k| w.get(&format!("{prefix}{k}")).unwrap()).collect()
}

fn check_fixtures<B: Backend>(b: &B, backend: &str) {
    let mut table = ErrorTable::default();
    let w = fixture("grasp_net.safetensors");
    assert_eq!(GraspArch::of(&w).unwrap(), GraspArch::Ssgd);
    compare(&format!("{backend} ssgd"), &run(b, &w, &w.get("input").unwrap()), &expected(&w, "out."), &mut table);
    let w = fixture("grconvnet_small.safetensors");
    compare(&format!("{backend} grconvnet"), &run(b, &w, &w.get("input").unwrap()), &expected(&w, "out."), &mut table);
    table.print("grasp networks vs PyTorch (max rel err)");
}

#[test]
fn cpu_grasp_nets_match_pytorch() {
    check_fixtures(&CpuBackend, "CPU");
}

#[test]
fn gpu_grasp_nets_match_pytorch() {
    let Some(g) = gpu("grasp nets vs PyTorch") else { return };
    check_fixtures(&g, "GPU");
}

fn shared_grconvnet() -> Option<(Weights, Tensor, Vec<Tensor>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/grconvnet");
    if !dir.join("grconvnet3-cornell-rgbd-ch16.safetensors").exists() {
        assert!(std::env::var("SSGD_REQUIRE_SHARED").as_deref() != Ok("1"), "{} is absent", dir.display());
        println!("SKIPPED: ../shared/grconvnet is absent; the official GR-ConvNet parity was NOT checked");
        return None;
    }
    let w = Weights::open(dir.join("grconvnet3-cornell-rgbd-ch16.safetensors")).unwrap();
    let x = ssgd::io::npy::read_npy(&dir.join("golden_input.npy")).unwrap();
    let outs = ["pos", "cos", "sin", "width"]
        .iter()
        .map(|k| ssgd::io::npy::read_npy(&dir.join(format!("golden_{k}.npy"))).unwrap())
        .collect();
    Some((w, x, outs))
}

#[test]
fn official_grconvnet_matches_pytorch_on_both_backends() {
    let Some((w, x, expect)) = shared_grconvnet() else { return };
    let mut table = ErrorTable::default();
    compare("CPU official", &run(&CpuBackend, &w, &x), &expect, &mut table);
    if let Some(g) = gpu("official GR-ConvNet") {
        compare("GPU official", &run(&g, &w, &x), &expect, &mut table);
    }
    table.print("official GR-ConvNet (cornell, ch16) vs PyTorch golden outputs (max rel err)");
}

#[test]
fn batch_equals_single_runs() {
    let w = fixture("grasp_net.safetensors");
    let input = w.get("input").unwrap();
    let check = |label: &str, batched: Vec<Tensor>, singles: Vec<Vec<Tensor>>| {
        for (m, whole) in batched.iter().enumerate() {
            let plane = whole.len() / 3;
            for (i, single) in singles.iter().enumerate() {
                let part = Tensor::new(single[m].shape(), whole.data()[i * plane..(i + 1) * plane].to_vec()).unwrap();
                let err = rel_err(&part, &single[m]);
                assert!(err <= 1e-6, "{label}: map {m} of item {i}: batched differs from single by {err:.2e}");
            }
        }
    };
    let item =
        |i: usize| Tensor::new(&[1, 4, 64, 64], input.data()[i * 4 * 64 * 64..(i + 1) * 4 * 64 * 64].to_vec()).unwrap();
    check("CPU", run(&CpuBackend, &w, &input), (0..3).map(|i| run(&CpuBackend, &w, &item(i))).collect());
    if let Some(g) = gpu("batch = singles") {
        check("GPU", run(&g, &w, &input), (0..3).map(|i| run(&g, &w, &item(i))).collect());
    }
}
