//! GPU failure paths (issue 19): a `Detector` that refused a request still runs the next frame
//! correctly; two detectors on one caller's device, used from two threads, agree with one used
//! sequentially; a destroyed ("lost") device is an error, not a hang or a panic.
//!
//! The detectors run on a device the test creates with wgpu's default limits (128 MiB storage
//! bindings), as an application's renderer would, so that the refused frame is refused on any
//! adapter, lavapipe or a large GPU alike.

mod common;

use common::{fingerprint, fixtures, scene_small};
use ssgd::frame::RgbdFrame;
use ssgd::models::segmentation::SegConfig;
use ssgd::pipeline::{Detector, DetectorOptions};
use ssgd::weights::Weights;
use std::time::{Duration, Instant};

/// A device and queue of the first adapter, default limits, or None (with a loud skip) without one.
fn callers_device(test: &str) -> Option<(wgpu::Device, wgpu::Queue, wgpu::AdapterInfo)> {
    common::gpu(test)?;
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter =
        pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())).expect("an adapter");
    let (device, queue) =
        pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor::default())).expect("a device");
    Some((device, queue, adapter.get_info()))
}

fn detector(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    info: &wgpu::AdapterInfo,
) -> Detector<ssgd::backend::gpu::GpuBackend> {
    let seg = Weights::open(fixtures().join("seg_small.safetensors")).unwrap();
    let grasp = Weights::open(fixtures().join("grasp_net_trained.safetensors")).unwrap();
    let opts = DetectorOptions {
        seg: SegConfig { min_size: 96, max_size: 120, box_score_thresh: 0.3, ..SegConfig::default() },
        crop_size: 32,
        ..DetectorOptions::default()
    };
    Detector::with_device(device.clone(), queue.clone(), info.clone(), &seg, &grasp, opts).unwrap()
}

/// The scene mirrored left to right: a second frame with other grasps.
fn mirrored() -> RgbdFrame {
    let f = scene_small();
    let (w, h) = (f.width, f.height);
    let (mut rgb, mut depth) = (vec![0; w * h * 3], vec![0.0; w * h]);
    for y in 0..h {
        for x in 0..w {
            let (to, from) = (y * w + x, y * w + (w - 1 - x));
            rgb[3 * to..3 * to + 3].copy_from_slice(&f.rgb[3 * from..3 * from + 3]);
            depth[to] = f.depth[from];
        }
    }
    RgbdFrame::new(w, h, rgb, depth).unwrap()
}

#[test]
fn a_refused_frame_leaves_the_detector_working() {
    let Some((device, queue, info)) = callers_device("refused frame") else { return };
    let det = detector(&device, &queue, &info);
    let f = scene_small();
    let before = fingerprint(&det.detect(&f).unwrap());
    assert!(!before.is_empty());
    // 4200 x 4200 RGB as f32 is 212 MB, over the 128 MiB binding limit of the default device.
    let side = 4200;
    let huge = RgbdFrame::new(side, side, vec![120; side * side * 3], vec![0.7; side * side]).unwrap();
    for _ in 0..2 {
        let e = det.detect(&huge).map(|_| ()).expect_err("a frame over the binding limit must be refused").to_string();
        println!("refused: {e}");
        assert!(e.contains("storage binding limit"), "{e}");
        assert_eq!(fingerprint(&det.detect(&f).unwrap()), before, "the frame after a refused one differs");
    }
}

#[test]
fn two_detectors_on_one_device_from_two_threads_agree_with_one() {
    let Some((device, queue, info)) = callers_device("two detectors, two threads") else { return };
    let frames = [scene_small(), mirrored()];
    let one = detector(&device, &queue, &info);
    let sequential: Vec<Vec<u64>> = frames.iter().map(|f| fingerprint(&one.detect(f).unwrap())).collect();
    assert_ne!(sequential[0], sequential[1], "the two frames must give different grasps to tell them apart");
    let (a, b) = (detector(&device, &queue, &info), detector(&device, &queue, &info));
    let rounds = 2;
    let results: Vec<Vec<Vec<u64>>> = std::thread::scope(|s| {
        let threads: Vec<_> = [(&a, 0usize), (&b, 1)]
            .into_iter()
            .map(|(det, start)| {
                let frames = &frames;
                // Each thread alternates the frames, starting from a different one.
                s.spawn(move || {
                    (0..rounds).map(|r| fingerprint(&det.detect(&frames[(start + r) % 2]).unwrap())).collect()
                })
            })
            .collect();
        threads.into_iter().map(|t| t.join().unwrap()).collect()
    });
    for (t, got) in results.iter().enumerate() {
        for (r, g) in got.iter().enumerate() {
            assert_eq!(g, &sequential[(t + r) % 2], "thread {t}, round {r}: grasps differ from the sequential run");
        }
    }
}

#[test]
fn a_lost_device_is_an_error_not_a_hang() {
    let Some((device, queue, info)) = callers_device("lost device") else { return };
    let det = detector(&device, &queue, &info);
    assert!(det.detect(&scene_small()).is_ok());
    device.destroy();
    // The detection runs on a thread of its own, so that a hang fails the test instead of stalling it.
    let (tx, rx) = std::sync::mpsc::channel();
    let t0 = Instant::now();
    std::thread::spawn(move || {
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| det.detect(&scene_small()).map(|_| ())));
        let _ = tx.send(r.map_err(|_| "panicked"));
    });
    let outcome = rx.recv_timeout(Duration::from_secs(120)).expect("detection on a destroyed device hung for 120 s");
    let result = outcome.expect("detection on a destroyed device panicked");
    let e = result.expect_err("detection on a destroyed device must fail").to_string();
    println!("after destroy ({:.2} s): {e}", t0.elapsed().as_secs_f64());
    assert!(e.starts_with("gpu: ") && !e.contains('\n'), "a one-line GPU error: {e}");
}

/// A wgpu validation error goes to the context that was working on the thread (wgpu keeps one
/// error handler per device, so the second context's handler would otherwise take them all).
#[test]
fn errors_reach_the_context_that_caused_them() {
    use ssgd::backend::gpu::GpuContext;
    let Some((device, queue, info)) = callers_device("error routing") else { return };
    let a = GpuContext::from_device(device.clone(), queue.clone(), info.clone());
    let b = GpuContext::from_device(device.clone(), queue, info);
    // A mappable storage buffer is invalid without MAPPABLE_PRIMARY_BUFFERS: a validation error.
    let invalid = || {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("invalid on purpose"),
            size: 256,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        })
    };
    for (working, idle) in [(&a, &b), (&b, &a)] {
        working.activate();
        let _buffer = invalid();
        let e = working.take_error().expect_err("the working context reports the error");
        println!("routed: {e}");
        assert!(idle.take_error().is_ok(), "the idle context must not get the other's error");
    }
}
