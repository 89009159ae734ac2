//! Soak tests (issue 19): many frames of varied size and content through one `Detector`, with
//! resident memory (and on the GPU the buffer pool) sampled. Memory must be flat after warm-up,
//! no frame may fail, and the reference frame must give the same grasps at the start and the end.
//!
//! - `cargo test --release --test soak`: 1,000 frames on the CPU (`SSGD_SOAK_FRAMES` changes it).
//! - `cargo test --release --test soak -- --ignored`: 100 frames on the GPU (lavapipe here); the
//!   pool may only grow while new shapes come (the first of two passes over the same 50 frames).
//!
//! The detector is the small fixture cascade at a reduced internal resolution (segmentation input
//! at most 96 pixels, 32-pixel grasp crops), so that 1,000 frames take about a minute; what is
//! measured, growth over frames, does not depend on the resolution.

mod common;

use common::{fingerprint, fixtures, scene_small};
use ssgd::backend::Backend;
use ssgd::frame::RgbdFrame;
use ssgd::models::segmentation::SegConfig;
use ssgd::pipeline::{Detector, DetectorOptions};
use ssgd::weights::Weights;

fn detector<B: Backend>(backend: B) -> Detector<B> {
    let seg = Weights::open(fixtures().join("seg_small.safetensors")).unwrap();
    let grasp = Weights::open(fixtures().join("grasp_net_trained.safetensors")).unwrap();
    let opts = DetectorOptions {
        seg: SegConfig {
            min_size: 72,
            max_size: 96,
            rpn_pre_nms_top_n: 200,
            rpn_post_nms_top_n: 100,
            detections_per_img: 4,
            box_score_thresh: 0.1,
            ..SegConfig::default()
        },
        crop_size: 32,
        ..DetectorOptions::default()
    };
    Detector::new(backend, &seg, &grasp, opts).unwrap()
}

/// A deterministic stream of values in [0, 1).
fn unit(k: u64) -> f32 {
    let mut z = k.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(0x632B_E59B_D9B4_E019);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
}

const SIZES: [(usize, usize); 6] = [(152, 120), (96, 72), (200, 150), (64, 48), (120, 160), (47, 33)];

/// Frame `i` of the soak: the scene resampled to one of six sizes (landscape, portrait, odd),
/// noise, a flat table, boxes on a tilted plane, or the scene with depth holes, in turn.
fn varied(base: &RgbdFrame, i: u64) -> RgbdFrame {
    let (w, h) = SIZES[(i % SIZES.len() as u64) as usize];
    let (bw, bh) = (base.width, base.height);
    let mut rgb = vec![0u8; w * h * 3];
    let mut depth = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let (sx, sy) = (x * bw / w, y * bh / h);
            let (p, s) = (y * w + x, sy * bw + sx);
            let r = unit(i * 1_000_003 + p as u64);
            let (c, d) = match i % 5 {
                0 => ([base.rgb[3 * s], base.rgb[3 * s + 1], base.rgb[3 * s + 2]], base.depth[s]),
                1 => ([(r * 255.0) as u8, (unit(p as u64 + i) * 255.0) as u8, 128], 0.5 + 0.3 * r),
                2 => ([150, 140, 120], 0.7),
                3 => {
                    let on_box = (x / 12 + y / 12) % 3 == 0;
                    let plane = 0.6 + 0.001 * y as f32;
                    if on_box {
                        ([200, 40 + (i % 200) as u8, 40], plane - 0.05)
                    } else {
                        ([90, 90, 95], plane)
                    }
                }
                _ => {
                    let hole = (x / 8 + y / 5) % 4 == 0 || r < 0.1;
                    (
                        [base.rgb[3 * s], base.rgb[3 * s + 1], base.rgb[3 * s + 2]],
                        if hole { 0.0 } else { base.depth[s] },
                    )
                }
            };
            rgb[3 * p..3 * p + 3].copy_from_slice(&c);
            depth[p] = d;
        }
    }
    RgbdFrame::new(w, h, rgb, depth).unwrap()
}

/// The resident memory of this process (Linux `VmRSS`), MiB.
fn rss_mib() -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kb: f64 = s
        .lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN);
    kb / 1024.0
}

/// Runs `frames` frames, two passes over the same `frames / 2` varied frames (so that the second
/// pass meets no shape the first did not); returns (frame, resident MiB, pool bytes) at frames 1,
/// 20, 100, every 250th, the end of the first pass and the last.
fn soak<B: Backend>(det: &Detector<B>, frames: u64, pool: impl Fn(&B) -> u64) -> Vec<(u64, f64, u64)> {
    let base = scene_small();
    let reference = fingerprint(&det.detect(&base).unwrap());
    assert!(!reference.is_empty(), "the reference frame has grasps to compare");
    let mut samples = Vec::new();
    let (mut grasps, t0) = (0usize, std::time::Instant::now());
    let pass = (frames / 2).max(1);
    for i in 1..=frames {
        let f = varied(&base, (i - 1) % pass + 1);
        let d = det.detect(&f).unwrap_or_else(|e| panic!("frame {i} ({} x {}): {e}", f.width, f.height));
        grasps += d.grasps.len();
        if [1, 20, 100, pass, frames].contains(&i) || i % 250 == 0 {
            let s = (i, rss_mib(), pool(det.backend()));
            println!("frame {i}: resident {:.1} MiB, pool {} bytes, {:.1} s", s.1, s.2, t0.elapsed().as_secs_f64());
            samples.push(s);
        }
    }
    println!("{frames} frames, {grasps} grasps, {:.1} s", t0.elapsed().as_secs_f64());
    assert_eq!(
        fingerprint(&det.detect(&base).unwrap()),
        reference,
        "the reference frame's grasps changed over the soak"
    );
    samples
}

/// Allowed growth of resident memory after warm-up (frame 100 to the end): the allocator may keep
/// a few freed blocks of the largest frame's size (200 x 150 here) in its arenas, well under
/// this; a per-frame leak of even 16 KiB would pass it by frame 1,000.
const GROWTH_MIB: f64 = 16.0;

#[test]
fn a_thousand_cpu_frames_hold_memory_flat() {
    let frames = std::env::var("SSGD_SOAK_FRAMES").ok().and_then(|v| v.parse().ok()).unwrap_or(1000);
    let det = detector(ssgd::backend::cpu::CpuBackend::new());
    let s = soak(&det, frames, |_| 0);
    let warm = s.iter().find(|x| x.0 == 100.min(frames)).unwrap().1;
    let growth = s.iter().filter(|x| x.0 >= 100).map(|x| x.1 - warm).fold(0.0, f64::max);
    assert!(growth < GROWTH_MIB, "resident memory grew {growth:.1} MiB after warm-up: {s:?}");
}

#[test]
#[ignore = "100 frames on the GPU (minutes on lavapipe): cargo test --release --test soak -- --ignored"]
fn a_hundred_gpu_frames_hold_memory_flat() {
    let Some(g) = common::gpu("GPU soak") else { return };
    let det = detector(g);
    let s = soak(&det, 100, |b| b.pool_bytes());
    // The second pass of 50 frames repeats the first: the pool holds what the first needed.
    let (first_pass, last) = (s.iter().find(|x| x.0 == 50).copied().unwrap(), *s.last().unwrap());
    assert_eq!(last.2, first_pass.2, "the GPU pool grew over a pass that repeats the first: {s:?}");
    assert!(last.1 - first_pass.1 < GROWTH_MIB, "resident memory grew over the second pass: {s:?}");
}
