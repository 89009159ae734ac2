//! `ssgd grasp` end to end on a small synthetic RGB-D scene with two object masks: one grasp
//! per object, on the object, the same on both backends; and bad input rejected with a one-line
//! error, a non-zero exit and no output file.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

const W: u32 = 128;
const H: u32 = 96;

/// A scene with two boxes on a table: rgb.png, depth.png (16-bit mm), m0.png, m1.png, plus an
/// 8-bit depth and a wrongly sized depth for the error cases.
fn scene() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ssgd-cli-grasp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let boxes = [(20u32, 30u32, 50u32, 70u32), (70, 20, 110, 50)];
    let inside = |b: &(u32, u32, u32, u32), x: u32, y: u32| x >= b.0 && x < b.2 && y >= b.1 && y < b.3;
    let rgb = image::RgbImage::from_fn(W, H, |x, y| {
        if inside(&boxes[0], x, y) {
            image::Rgb([200, 40, 40])
        } else if inside(&boxes[1], x, y) {
            image::Rgb([40, 60, 210])
        } else {
            image::Rgb([120 + (x % 7) as u8, 110, 100 + (y % 5) as u8])
        }
    });
    rgb.save(dir.join("rgb.png")).unwrap();
    let depth = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(W, H, |x, y| {
        let d = if boxes.iter().any(|b| inside(b, x, y)) { 560 } else { 600 };
        image::Luma([if x == 5 && y == 5 { 0 } else { d }])
    });
    depth.save(dir.join("depth.png")).unwrap();
    for (i, b) in boxes.iter().enumerate() {
        image::GrayImage::from_fn(W, H, |x, y| image::Luma([if inside(b, x, y) { 255 } else { 0 }]))
            .save(dir.join(format!("m{i}.png")))
            .unwrap();
    }
    image::GrayImage::from_pixel(W, H, image::Luma([60])).save(dir.join("depth8.png")).unwrap();
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(W + 2, H, image::Luma([600]))
        .save(dir.join("depth_big.png"))
        .unwrap();
    dir
}

fn weights() -> String {
    concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/grasp_net.safetensors").to_string()
}

fn ssgd(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_ssgd")).args(args).env("XDG_RUNTIME_DIR", std::env::temp_dir()).output().unwrap()
}

fn grasp(dir: &Path, backend: &str) -> serde_json::Value {
    let out = dir.join(format!("out-{backend}.json"));
    let o = ssgd(&[
        "grasp",
        "--rgb",
        dir.join("rgb.png").to_str().unwrap(),
        "--depth",
        dir.join("depth.png").to_str().unwrap(),
        "--grasp-weights",
        &weights(),
        "--mask",
        dir.join("m0.png").to_str().unwrap(),
        dir.join("m1.png").to_str().unwrap(),
        "--crop-size",
        "64",
        "--backend",
        backend,
        "--json",
        out.to_str().unwrap(),
        "--overlay",
        dir.join(format!("ov-{backend}.png")).to_str().unwrap(),
    ]);
    assert!(o.status.success(), "ssgd grasp --backend {backend} failed: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&std::fs::read(out).unwrap()).unwrap()
}

#[test]
fn one_grasp_per_object_on_both_backends() {
    let dir = scene();
    let cpu = grasp(&dir, "cpu");
    let boxes = [[20.0, 30.0, 49.0, 69.0], [70.0, 20.0, 109.0, 49.0]];
    let gs = cpu["grasps"].as_array().unwrap();
    assert_eq!(gs.len(), 2, "{cpu}");
    assert_eq!(cpu["depth_holes_filled"], 1);
    for (g, b) in gs.iter().zip(boxes) {
        let (x, y) = (g["pixel"]["x"].as_f64().unwrap(), g["pixel"]["y"].as_f64().unwrap());
        assert!(x >= b[0] && x <= b[2] && y >= b[1] && y <= b[3], "grasp ({x}, {y}) lies outside its object {b:?}");
        let (wo, wc) = (g["width_open_px"].as_f64().unwrap(), g["width_close_px"].as_f64().unwrap());
        assert!((wc - 0.4 * wo).abs() < 1e-4);
    }
    if common::gpu("ssgd grasp CLI").is_some() {
        let gpu = grasp(&dir, "gpu");
        assert_eq!(gpu["backend"], "gpu");
        for (c, g) in gs.iter().zip(gpu["grasps"].as_array().unwrap()) {
            for k in ["x", "y"] {
                assert!(
                    (c["pixel"][k].as_f64().unwrap() - g["pixel"][k].as_f64().unwrap()).abs() <= 1.0,
                    "pixel {k}: {c} vs {g}"
                );
            }
            assert!((c["angle_rad"].as_f64().unwrap() - g["angle_rad"].as_f64().unwrap()).abs() < 1f64.to_radians());
            assert!((c["quality"].as_f64().unwrap() - g["quality"].as_f64().unwrap()).abs() < 1e-3);
        }
    }
}

/// Runs a failing command and checks the one-line message and that `out` was not written.
fn fails(args: &[&str], out: &Path, expect: &str) {
    let o = ssgd(args);
    let err = String::from_utf8_lossy(&o.stderr);
    let line = err.lines().filter(|l| l.starts_with("error:")).collect::<Vec<_>>();
    assert!(!o.status.success(), "expected failure for {args:?}");
    assert_eq!(line.len(), 1, "one error line: {err}");
    assert!(line[0].contains(expect), "{:?} should mention {expect:?}", line[0]);
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists(), "{} must not be written", out.display());
}

#[test]
fn bad_input_is_a_clear_error() {
    let dir = scene();
    let p = |n: &str| dir.join(n).to_str().unwrap().to_string();
    let out = dir.join("never.json");
    let o = out.to_str().unwrap();
    let w = weights();
    let base = |rgb: &str, depth: &str, w: &str| {
        vec![
            "grasp".to_string(),
            "--rgb".into(),
            rgb.into(),
            "--depth".into(),
            depth.into(),
            "--grasp-weights".into(),
            w.into(),
            "--backend".into(),
            "cpu".into(),
            "--json".into(),
            o.into(),
        ]
    };
    let run =
        |args: Vec<String>, expect: &str| fails(&args.iter().map(String::as_str).collect::<Vec<_>>(), &out, expect);
    run(base(&p("missing.png"), &p("depth.png"), &w), "missing.png");
    run(base(&p("rgb.png"), &p("depth8.png"), &w), "16-bit");
    run(base(&p("rgb.png"), &p("depth_big.png"), &w), "130 x 96");
    run(base(&p("rgb.png"), &p("depth.png"), &p("rgb.png")), "not a valid safetensors file");
    run(base(&p("rgb.png"), &p("depth.png"), &p("nope.safetensors")), "nope.safetensors");
    let mut wrong = base(&p("rgb.png"), &p("depth.png"), &w);
    wrong.extend(["--model".into(), "grconvnet".into()]);
    run(wrong, "--model asks for Grconvnet");
    let mut bad_mask = base(&p("rgb.png"), &p("depth.png"), &w);
    bad_mask.extend(["--mask".into(), p("depth_big.png")]);
    run(bad_mask, "the image is 128 x 96");
    let ops = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/ops.safetensors");
    run(base(&p("rgb.png"), &p("depth.png"), ops), "neither an SS-GD grasp net nor a GR-ConvNet");
}
