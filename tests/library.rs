//! The library API: a `Send` detector reusable across frames without growth of GPU memory (100
//! detections in one process), and a detector on the caller's own wgpu device and queue.

mod common;

use common::{fixtures, scene_small};
use ssgd::backend::gpu::GpuBackend;
use ssgd::backend::Backend;
use ssgd::camera::Intrinsics;
use ssgd::models::segmentation::SegConfig;
use ssgd::pipeline::{Detector, DetectorOptions};
use ssgd::weights::Weights;

fn options() -> DetectorOptions {
    DetectorOptions {
        seg: SegConfig { min_size: 128, max_size: 160, box_score_thresh: 0.3, ..SegConfig::default() },
        crop_size: 64,
        camera: Some(Intrinsics { fx: 146.0, fy: 146.0, cx: 75.5, cy: 59.5, width: 152, height: 120 }),
        ..DetectorOptions::default()
    }
}

fn weights() -> (Weights, Weights) {
    (
        Weights::open(fixtures().join("seg_small.safetensors")).unwrap(),
        Weights::open(fixtures().join("grasp_net_trained.safetensors")).unwrap(),
    )
}

#[test]
fn detector_is_send() {
    fn assert_send<T: Send>() {}
    assert_send::<Detector<GpuBackend>>();
    assert_send::<Detector<ssgd::backend::cpu::CpuBackend>>();
}

/// 100 detections on the small scene, at a reduced internal resolution (segmentation input 80
/// pixels wide, 32-pixel grasp crops, at most 3 objects) so that the run stays short on a
/// software GPU; what is checked, the pool's size over repeated frames, does not depend on it.
#[test]
fn repeated_detection_does_not_grow_gpu_memory() {
    let Some(g) = common::gpu("100 detections") else { return };
    let (seg, grasp) = weights();
    let mut opts = options();
    opts.seg = SegConfig {
        min_size: 64,
        max_size: 80,
        rpn_pre_nms_top_n: 200,
        rpn_post_nms_top_n: 100,
        detections_per_img: 3,
        box_score_thresh: 0.1,
        ..SegConfig::default()
    };
    opts.crop_size = 32;
    let detector = Detector::new(g, &seg, &grasp, opts).unwrap();
    let f = scene_small();
    let first = detector.detect(&f).unwrap();
    assert!(!first.grasps.is_empty());
    let after_first = detector.backend().pool_bytes();
    let mut sizes = Vec::new();
    for i in 1..100 {
        let t = std::time::Instant::now();
        let d = detector.detect(&f).unwrap();
        if i % 20 == 1 {
            println!("detection {i}: {:.0} ms", t.elapsed().as_secs_f64() * 1e3);
        }
        assert_eq!(d.grasps.len(), first.grasps.len());
        sizes.push(detector.backend().pool_bytes());
    }
    println!("GPU pool after the first detection: {after_first} bytes; after 100: {} bytes", sizes.last().unwrap());
    assert!(
        sizes.iter().all(|&s| s == after_first),
        "the pool grew after the first detection: {after_first} then {sizes:?}"
    );
}

#[test]
fn detector_on_the_callers_device() {
    if common::gpu("caller's device").is_none() {
        return;
    }
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter =
        pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())).expect("an adapter");
    let (device, queue) =
        pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor::default())).expect("a device");
    let (seg, grasp) = weights();
    let on_callers = Detector::with_device(device, queue, adapter.get_info(), &seg, &grasp, options()).unwrap();
    println!("caller's device: {}", on_callers.backend().name());
    let ours = Detector::new(ssgd::backend::cpu::CpuBackend, &seg, &grasp, options()).unwrap();
    let (a, b) = (on_callers.detect(&scene_small()).unwrap(), ours.detect(&scene_small()).unwrap());
    assert_eq!(a.grasps.len(), b.grasps.len());
    for (x, y) in a.grasps.iter().zip(&b.grasps) {
        assert_eq!(x.object, y.object);
        assert!((x.image.x - y.image.x).abs() <= 1.0 && (x.image.y - y.image.y).abs() <= 1.0);
    }
}
