//! The Swin backbone against torchvision on both backends: a small random Swin (embed 16,
//! depths [2, 2, 2, 2], window 7) on a batch of two 100 x 140 images (padding to whole windows,
//! shifted windows, the shift switched off where the window covers the map), every
//! `features.i` output and the four normed stage outputs.
//!
//! Tolerance: 1e-4 of each output's largest magnitude (f32 on both sides; the GPU's online
//! softmax and tiled matmuls sum in other orders; measured errors are around 1e-6).

mod common;

use common::{gpu, rel_err, ErrorTable};
use ssgd::backend::cpu::CpuBackend;
use ssgd::backend::Backend;
use ssgd::models::swin::SwinBackbone;
use ssgd::weights::Weights;

const TOL: f32 = 1e-4;

fn check<B: Backend>(b: &B, label: &str) {
    let w = Weights::open(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/swin_small.safetensors")).unwrap();
    let net = SwinBackbone::load(b, &w, "backbone.body.").unwrap();
    assert_eq!(net.config().depths, vec![2, 2, 2, 2]);
    assert_eq!(net.config().heads, vec![2, 2, 4, 4]);
    assert_eq!(net.config().window, 7);
    let x = b.upload(&w.get("input").unwrap()).unwrap();
    let out = net.forward(b, &x).unwrap();
    let all: Vec<&B::Tensor> = out.features.iter().chain(&out.stages).collect();
    let got = b.download(&all).unwrap();
    let mut table = ErrorTable::default();
    for (i, g) in got.iter().enumerate() {
        let name = if i < 8 { format!("out.features.{i}") } else { format!("out.stage.{}", i - 8) };
        let e = w.get(&name).unwrap();
        assert_eq!(g.shape(), e.shape(), "{label} {name}");
        let err = rel_err(g, &e);
        assert!(err <= TOL, "{label} {name}: relative error {err:.3e} above {TOL:.0e}");
        table.record(&name, err);
    }
    table.print(&format!("{label} Swin vs torchvision (max rel err)"));
}

#[test]
fn cpu_swin_matches_torchvision() {
    check(&CpuBackend, "CPU");
}

#[test]
fn gpu_swin_matches_torchvision() {
    let Some(g) = gpu("swin vs torchvision") else { return };
    check(&g, "GPU");
}
