//! Runs the SS-GD cascade through the library API on the shipped example pile, on a GPU when
//! one is found and on the CPU otherwise, and prints one grasp per object, highest first.
//!
//! `cargo run --release --example detect [-- RGB DEPTH_MM_PNG]`

use ssgd::backend::cpu::CpuBackend;
use ssgd::backend::gpu::GpuBackend;
use ssgd::backend::Backend;
use ssgd::camera::Intrinsics;
use ssgd::frame::RgbdFrame;
use ssgd::pipeline::{Detector, DetectorOptions};
use ssgd::weights::Weights;
use std::path::Path;

fn run<B: Backend>(backend: B, frame: &RgbdFrame, camera: Intrinsics) -> ssgd::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let seg = Weights::open(root.join("weights/ssgd_seg.safetensors"))?;
    let grasp = Weights::open(root.join("weights/ssgd_grasp.safetensors"))?;
    // The weights say at which sizes, score threshold and focal lengths they were trained.
    let opts = DetectorOptions { camera: Some(camera), ..DetectorOptions::declared_by(&seg, &grasp)? };
    let name = backend.name();
    let detector = Detector::new(backend, &seg, &grasp, opts)?;
    let d = detector.detect(frame)?;
    println!("{} objects on {name}; {} grasps, highest first:", d.objects.len(), d.grasps.len());
    for g in &d.grasps {
        println!(
            "  object {:2}  robot xyz [{:.3}, {:.3}, {:.3}] m  yaw {:+.2} rad  open {:.3} m  close {:.3} m  quality {:.2}",
            g.object, g.robot_xyz_m[0], g.robot_xyz_m[1], g.robot_xyz_m[2], g.robot_yaw_rad, g.width_open_m, g.width_close_m, g.image.quality
        );
    }
    Ok(())
}

fn main() -> ssgd::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scene_pile");
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (rgb_path, depth_path) = match args.as_slice() {
        [r, d] => (Path::new(r).to_path_buf(), Path::new(d).to_path_buf()),
        _ => (root.join("rgb.png"), root.join("depth.png")),
    };
    let (w, h, rgb) = ssgd::io::image::read_rgb(&rgb_path)?;
    let (_, _, depth) = ssgd::io::image::read_depth(&depth_path, 0.001)?;
    let frame = RgbdFrame::new(w, h, rgb, depth)?;
    let camera = Intrinsics::load(&root.join("camera.json")).unwrap_or_else(|_| Intrinsics::default_for(w, h));
    match GpuBackend::new() {
        Ok(g) => run(g, &frame, camera),
        Err(e) => {
            eprintln!("notice: no usable GPU ({e}); running on the CPU backend");
            run(CpuBackend, &frame, camera)
        }
    }
}
