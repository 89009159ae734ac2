//! The segmentation model against torchvision's Mask R-CNN (eval) on both backends, with the
//! trained shrunken fixture of `tools/fixtures/make_seg_fixture.py`: FPN maps within 1e-4 relative; the
//! same proposals (box IoU > 0.999 after matching); the same detections (count equal, box IoU >
//! 0.99, score within 1e-3); pasted masks agreeing on > 99.5 % of pixels; an empty image gives
//! no detections and no error. The same for the RGB-D variant (`--rgbd` fixture), whose
//! 4-channel input ssgd builds from the 8-bit RGB and the depth with holes
//! (`SegmentationModel::image`) within 1e-6 of the reference's (`depth_channel(fill_depth_holes)`:
//! the same operations in f32, the mean in f64).

mod common;

use common::{gpu, rel_err};
use ssgd::backend::cpu::CpuBackend;
use ssgd::backend::Backend;
use ssgd::models::segmentation::{SegConfig, SegmentationModel};
use ssgd::segmentation::boxes::iou;
use ssgd::weights::Weights;
use ssgd::Tensor;

fn fixture(name: &str) -> Weights {
    Weights::open(format!("{}/tests/fixtures/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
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

/// The RGB-D fixture's input as ssgd builds it from `input.rgb` and `input.depth`.
fn rgbd_image<B: Backend>(model: &SegmentationModel<B>, w: &Weights) -> Tensor {
    let (rgb, depth) = (w.get("input.rgb").unwrap(), w.get("input.depth").unwrap());
    let (h, wd) = (depth.shape()[0], depth.shape()[1]);
    let rgb: Vec<u8> = rgb.data().iter().map(|&v| v as u8).collect();
    let mut filled = depth.data().to_vec();
    ssgd::frame::fill_depth_holes(&mut filled, wd, h).unwrap();
    assert!(model.image(wd, h, &rgb, None).is_err(), "RGB-D weights without depth must be refused");
    model.image(wd, h, &rgb, Some(&filled)).unwrap()
}

fn check<B: Backend>(b: &B, label: &str, name: &str) {
    let w = fixture(name);
    let model = SegmentationModel::load(b, &w, config(&w)).unwrap();
    let image = w.get("input.image").unwrap();
    let (c, h, wd) = (image.shape()[0], image.shape()[1], image.shape()[2]);
    assert_eq!(model.input().channels(), c, "{label}: the input the weights declare");
    let image = image.reshape(&[1, c, h, wd]).unwrap();
    if c == 4 {
        let ours = rgbd_image(&model, &w);
        let err = ours.data().iter().zip(image.data()).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        println!("{label}: RGB-D input built from RGB and depth with holes: max abs err {err:.2e}");
        assert!(err <= 1e-6, "{label}: the RGB-D input differs from the reference's by {err}");
    }
    let out = model.forward(b, &image, true).unwrap();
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
    let none = model.forward(b, &empty.reshape(&[1, c, h, wd]).unwrap(), false).unwrap();
    assert!(none.detections.is_empty(), "{label}: the empty image gave {} detections", none.detections.len());
}

#[test]
fn cpu_segmentation_matches_torchvision() {
    check(&CpuBackend, "CPU", "seg_small.safetensors");
}

#[test]
fn gpu_segmentation_matches_torchvision() {
    let Some(g) = gpu("segmentation vs torchvision") else { return };
    check(&g, "GPU", "seg_small.safetensors");
}

#[test]
fn cpu_rgbd_segmentation_matches_torchvision() {
    check(&CpuBackend, "CPU RGB-D", "seg_small_rgbd.safetensors");
}

#[test]
fn gpu_rgbd_segmentation_matches_torchvision() {
    let Some(g) = gpu("RGB-D segmentation vs torchvision") else { return };
    check(&g, "GPU RGB-D", "seg_small_rgbd.safetensors");
}

#[test]
fn weights_must_declare_what_their_patch_embedding_reads() {
    // The RGB-D fixture's tensors under RGB metadata (and the other way round) are refused.
    let dir = std::env::temp_dir().join(format!("ssgd_seg_input_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, input) in [("seg_small_rgbd.safetensors", "rgb"), ("seg_small.safetensors", "rgbd")] {
        let w = fixture(name);
        let tensors: Vec<(String, Tensor)> = w.names().into_iter().map(|k| (k.clone(), w.get(&k).unwrap())).collect();
        let path = dir.join(format!("{input}_{name}"));
        let meta = format!("{{\"min_size\": 128, \"max_size\": 160, \"input\": \"{input}\"}}");
        let meta = std::collections::HashMap::from([("ssgd.config".to_string(), meta)]);
        ssgd::weights::save(&path, &tensors, Some(meta)).unwrap();
        let err = SegmentationModel::load(&CpuBackend, &Weights::open(&path).unwrap(), SegConfig::default()).err();
        let msg = err.map(|e| e.to_string()).unwrap_or_default();
        assert!(msg.contains("patch embedding takes"), "{name} declared {input}: {msg:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// `--resize focal`: a frame whose camera, resized by the sizes, falls in the weights' trained
/// focal lengths keeps torchvision's factor; others are brought to the nearest end of the range.
#[test]
fn frames_are_resized_to_the_focal_lengths_trained_at() {
    let c = SegConfig { min_size: 240, max_size: 320, focal_px: Some([300.0, 315.0]), ..SegConfig::default() };
    for fx in [None, Some(600.0), Some(613.0), Some(630.0)] {
        assert_eq!(c.resize_scale(480, 640, fx), 0.5, "640 x 480, fx {fx:?}: the sizes' factor");
    }
    // A 1280 x 720 RealSense (fx 924): the sizes shrink it 4 times, to a focal length of 231.
    let hd = c.resize_scale(720, 1280, Some(924.0));
    assert!((hd * 924.0 - 300.0).abs() < 1e-9, "brought up to 300 px: {hd}");
    // A wide-angle 1280 x 720 camera (fx 600) is resized as a 640 x 480 one of fx 600 would be.
    assert!((c.resize_scale(720, 1280, Some(600.0)) - 0.5).abs() < 1e-12);
    // A long lens at 640 x 480 (fx 1200: 600 after the sizes) is brought down to 315.
    assert!((c.resize_scale(480, 640, Some(1200.0)) * 1200.0 - 315.0).abs() < 1e-9);
    let sizes = SegConfig { focal_px: None, ..c };
    assert_eq!(sizes.resize_scale(720, 1280, Some(924.0)), 0.25, "--resize size: the sizes alone");
}
