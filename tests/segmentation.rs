//! The segmentation model against torchvision's Mask R-CNN (eval) on both backends, with the
//! trained shrunken fixture of `tools/make_seg_fixture.py`: FPN maps within 1e-4 relative; the
//! same proposals (box IoU > 0.999 after matching); the same detections (count equal, box IoU >
//! 0.99, score within 1e-3); pasted masks agreeing on > 99.5 % of pixels; an empty image gives
//! no detections and no error.

mod common;

use common::{gpu, rel_err};
use ssgd::backend::cpu::CpuBackend;
use ssgd::backend::Backend;
use ssgd::models::segmentation::{SegConfig, SegmentationModel};
use ssgd::segmentation::boxes::iou;
use ssgd::weights::Weights;
use ssgd::Tensor;

fn fixture() -> Weights {
    Weights::open(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/seg_small.safetensors")).unwrap()
}

fn config(w: &Weights) -> SegConfig {
    let c: serde_json::Value = serde_json::from_str(w.meta("ssgd.config").unwrap()).unwrap();
    SegConfig {
        min_size: c["min_size"].as_u64().unwrap() as usize,
        max_size: c["max_size"].as_u64().unwrap() as usize,
        ..SegConfig::default()
    }
}

fn boxes(t: &Tensor) -> Vec<[f32; 4]> {
    t.data().chunks(4).map(|c| [c[0], c[1], c[2], c[3]]).collect()
}

fn check<B: Backend>(b: &B, label: &str) {
    let w = fixture();
    let model = SegmentationModel::load(b, &w, config(&w)).unwrap();
    let image = w.get("input.image").unwrap();
    let (h, wd) = (image.shape()[1], image.shape()[2]);
    let out = model.forward(b, &image.reshape(&[1, 3, h, wd]).unwrap(), true).unwrap();
    for (i, name) in ["0", "1", "2", "3", "pool"].iter().enumerate() {
        let e = w.get(&format!("out.fpn.{name}")).unwrap();
        let err = rel_err(&out.fpn[i], &e);
        println!("{label} fpn.{name} {:?}: max rel err {err:.2e}", e.shape());
        assert!(err <= 1e-4, "{label} fpn.{name}: {err:.3e}");
    }
    let (ours, theirs) = (boxes(&out.proposals), boxes(&w.get("out.proposals").unwrap()));
    assert_eq!(ours.len(), theirs.len(), "{label}: proposal count");
    let worst = theirs.iter().map(|t| ours.iter().map(|o| iou(o, t)).fold(0.0, f32::max)).fold(1.0, f32::min);
    println!("{label}: {} proposals, worst best-match IoU {worst:.6}", ours.len());
    assert!(worst > 0.999, "{label}: a torchvision proposal has no match above IoU 0.999 ({worst})");
    let (tb, ts) = (boxes(&w.get("out.boxes").unwrap()), w.get("out.scores").unwrap());
    assert_eq!(out.detections.len(), tb.len(), "{label}: detection count");
    let tm = w.get("out.masks").unwrap();
    let (mut worst_iou, mut worst_score, mut worst_mask) = (1.0f32, 0.0f32, 1.0f32);
    for (i, (d, t)) in out.detections.iter().zip(&tb).enumerate() {
        worst_iou = worst_iou.min(iou(&d.bbox, t));
        worst_score = worst_score.max((d.score - ts.data()[i]).abs());
        let theirs = &tm.data()[i * h * wd..(i + 1) * h * wd];
        let agree = d.mask_prob.iter().zip(theirs).filter(|(a, b)| (**a > 0.5) == (**b > 0.5)).count();
        worst_mask = worst_mask.min(agree as f32 / (h * wd) as f32);
    }
    println!("{label}: {} detections, worst box IoU {worst_iou:.5}, worst score diff {worst_score:.2e}, worst mask agreement {:.4} %", tb.len(), worst_mask * 100.0);
    assert!(worst_iou > 0.99 && worst_score <= 1e-3 && worst_mask > 0.995, "{label}: detections differ");
    let empty = w.get("input.empty").unwrap();
    assert_eq!(w.get("out.empty_scores").unwrap().len(), 0, "fixture: torchvision finds nothing on the empty image");
    let none = model.forward(b, &empty.reshape(&[1, 3, h, wd]).unwrap(), false).unwrap();
    assert!(none.detections.is_empty(), "{label}: the empty image gave {} detections", none.detections.len());
}

#[test]
fn cpu_segmentation_matches_torchvision() {
    check(&CpuBackend, "CPU");
}

#[test]
fn gpu_segmentation_matches_torchvision() {
    let Some(g) = gpu("segmentation vs torchvision") else { return };
    check(&g, "GPU");
}
