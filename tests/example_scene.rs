//! The README's first command on the shipped example scene with the shipped default weights:
//! `ssgd detect` must give one grasp per visible object of `examples/scene_pile`, each on its
//! object, checked against the generator's instance mask (`mask.png`: ids of the rendered
//! objects, which the engine does not read), nearest to the camera first (no extrinsic given);
//! `ssgd eval detect examples` must score the scene the same way.
//!
//! "Visible" is `ssgd eval detect`'s default: at least 800 pixels of the object in view (0.26 % of
//! the image; the generator labels objects from 150). A sliver of an object under the pile has
//! nothing a parallel-jaw gripper can close on, and a detector is not expected to find it.

use serde_json::Value;
use ssgd::eval::metrics::SceneGrasps;
use std::path::{Path, PathBuf};
use std::process::Command;

const MIN_VISIBLE_PX: usize = 800;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn example(name: &str) -> PathBuf {
    root().join("examples/scene_pile").join(name)
}

fn ssgd(args: &[&str]) -> Value {
    let o = Command::new(env!("CARGO_BIN_EXE_ssgd"))
        .current_dir(root())
        .args(args)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .unwrap();
    assert!(o.status.success(), "ssgd {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn the_example_pile_gets_one_grasp_per_visible_object_each_on_its_object() {
    let s = |p: PathBuf| p.to_str().unwrap().to_string();
    let (rgb, depth, camera) = (s(example("rgb.png")), s(example("depth.png")), s(example("camera.json")));
    let result = ssgd(&["detect", "--backend", "cpu", "--rgb", &rgb, "--depth", &depth, "--camera", &camera]);
    let (w, h) =
        (result["image"]["width"].as_u64().unwrap() as usize, result["image"]["height"].as_u64().unwrap() as usize);
    let ids = ssgd::io::image::read_ids(&example("mask.png"), w, h).unwrap();
    let grasps = result["grasps"].as_array().unwrap();
    let centres: Vec<(f32, f32)> = grasps
        .iter()
        .map(|g| (g["pixel"]["x"].as_f64().unwrap() as f32, g["pixel"]["y"].as_f64().unwrap() as f32))
        .collect();
    let tally = SceneGrasps::new(&ids, w, &centres);
    for ((g, &(x, y)), on) in grasps.iter().zip(&centres).zip(&tally.on) {
        println!(
            "grasp at ({x}, {y}) score {:.3} quality {:.3}: on object {on}",
            g["score"].as_f64().unwrap(),
            g["quality"].as_f64().unwrap()
        );
    }
    for k in 1..tally.area.len() {
        println!("object {k}: {} px in view, {} grasp(s)", tally.area[k], tally.hits[k]);
    }
    assert_eq!(tally.off_object(), 0, "grasps off every object (on the table)");
    assert_eq!(tally.duplicates(), 0, "two grasps on one object");
    for k in tally.visible(MIN_VISIBLE_PX) {
        assert_eq!(tally.hits[k], 1, "object {k} ({} px in view) has no grasp", tally.area[k]);
    }
    assert!(tally.one_per_object(MIN_VISIBLE_PX));
    // No extrinsic: the robot frame is the camera frame, so highest first is nearest first.
    let z: Vec<f64> = grasps.iter().map(|g| g["camera_xyz_m"][2].as_f64().unwrap()).collect();
    assert!(z.windows(2).all(|p| p[0] <= p[1]), "not nearest first: {z:?}");

    let eval = ssgd(&["eval", "detect", "examples", "--backend", "cpu", "--min-visible", &MIN_VISIBLE_PX.to_string()]);
    println!("eval detect examples: {}", eval["per_scene"]);
    assert_eq!(eval["scenes"], 1);
    assert_eq!(eval["one_per_object_scenes"], 1);
    assert_eq!(eval["grasps"].as_u64().unwrap() as usize, grasps.len());
    assert_eq!(eval["visible_objects"].as_u64().unwrap() as usize, tally.visible(MIN_VISIBLE_PX).len());
}

/// How many of the example's visible objects a detect result grasps, and its grasps off every
/// object and second grasps, on the instance ids `ids` of its `w`-wide frame.
fn tally(result: &Value, ids: &[u32], w: usize) -> (usize, usize, usize) {
    let centres: Vec<(f32, f32)> = result["grasps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| (g["pixel"]["x"].as_f64().unwrap() as f32, g["pixel"]["y"].as_f64().unwrap() as f32))
        .collect();
    let t = SceneGrasps::new(ids, w, &centres);
    (t.visible_grasped(MIN_VISIBLE_PX), t.off_object(), t.duplicates())
}

/// The example seen by a 1280 x 720 camera of the same focal length (the frame padded with its
/// edge pixels: more table around the pile; with `--no-depth-objects`, as the depth noise
/// smeared over the padding makes raised streaks that no camera sees). By default (`--resize focal`) the segmentation sees
/// the objects at the size it was trained at, as in the 640 x 480 frame, and every visible object
/// gets one grasp; torchvision's sizes alone (`--resize size`) would shrink the frame to 320 x 180
/// and the objects to half their size. `segment --camera` sees it at the same scale, and
/// `bench --stage segment --camera` times it there.
#[test]
fn a_wider_frame_of_the_same_camera_is_seen_at_the_trained_scale() {
    let (px, py, w, h) = (320u32, 120u32, 1280u32, 720u32);
    let rgb = image::open(example("rgb.png")).unwrap().to_rgb8();
    let depth = image::open(example("depth.png")).unwrap().to_luma16();
    let at = |x: u32, y: u32| (x.saturating_sub(px).min(639), y.saturating_sub(py).min(479));
    let wide_rgb = image::RgbImage::from_fn(w, h, |x, y| *rgb.get_pixel(at(x, y).0, at(x, y).1));
    let wide_depth =
        image::ImageBuffer::<image::Luma<u16>, _>::from_fn(w, h, |x, y| *depth.get_pixel(at(x, y).0, at(x, y).1));
    let dir = std::env::temp_dir().join(format!("ssgd-wide-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    wide_rgb.save(dir.join("rgb.png")).unwrap();
    wide_depth.save(dir.join("depth.png")).unwrap();
    let camera = r#"{"fx": 615.0, "fy": 615.0, "cx": 639.5, "cy": 359.5, "width": 1280, "height": 720}"#;
    std::fs::write(dir.join("camera.json"), camera).unwrap();
    let ids0 = ssgd::io::image::read_ids(&example("mask.png"), 640, 480).unwrap();
    let ids: Vec<u32> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let inside = (px..px + 640).contains(&x) && (py..py + 480).contains(&y);
            if inside {
                ids0[((y - py) * 640 + x - px) as usize]
            } else {
                0
            }
        })
        .collect();
    let s = |n: &str| dir.join(n).to_str().unwrap().to_string();
    let detect = |extra: &[&str]| {
        let mut a = vec!["detect", "--backend", "cpu", "--no-depth-objects"];
        let (r, d, c) = (s("rgb.png"), s("depth.png"), s("camera.json"));
        a.extend(["--rgb", &r, "--depth", &d, "--camera", &c]);
        a.extend(extra);
        ssgd(&a)
    };
    let visible = SceneGrasps::new(&ids, w as usize, &[]).visible(MIN_VISIBLE_PX).len();
    let (by_focal, by_size) = (detect(&[]), detect(&["--resize", "size"]));
    let seen = |r: &Value| {
        let s = &r["scaling"];
        (
            s["segmentation_input"]["width"].as_u64(),
            s["segmentation_input"]["height"].as_u64(),
            s["grasp_crop_min_px"].as_u64(),
        )
    };
    assert_eq!(seen(&by_focal), (Some(624), Some(351), Some(224)), "fx 615 brought to the range's 300: 0.488");
    assert_eq!(seen(&by_size), (Some(320), Some(180), Some(224)), "the sizes alone: a quarter");
    let focal = tally(&by_focal, &ids, w as usize);
    let sizes = tally(&by_size, &ids, w as usize);
    println!("{visible} visible objects; grasped, off, second: focal {focal:?}, sizes {sizes:?}");
    assert_eq!(focal, (visible, 0, 0), "--resize focal: one grasp on every visible object");
    // `segment` takes the camera too, and sees the frame at the scale `detect` does.
    let (r, d, c) = (s("rgb.png"), s("depth.png"), s("camera.json"));
    let seg = ssgd(&["segment", "--backend", "cpu", "--rgb", &r, "--depth", &d, "--camera", &c]);
    let input = &seg["scaling"]["segmentation_input"];
    assert_eq!((input["width"].as_u64(), input["height"].as_u64()), (Some(624), Some(351)));
    // `bench --stage segment` times the frame at that scale with the camera, at a quarter without.
    let bench = |extra: &[&str]| {
        let mut a = vec!["bench", "--stage", "segment", "--backend", "cpu", "--size", "1280x720", "--iters", "1"];
        a.extend(["--warmup", "0"]);
        a.extend(extra);
        let input = ssgd(&a)["segmentation_input"].clone();
        (input["width"].as_u64(), input["height"].as_u64())
    };
    assert_eq!(bench(&["--camera", &c]), (Some(624), Some(351)));
    assert_eq!(bench(&[]), (Some(320), Some(180)));
    let small = dir.join("camera_640.json");
    std::fs::write(&small, camera.replace("1280", "640").replace("720", "480")).unwrap();
    let wrong = Command::new(env!("CARGO_BIN_EXE_ssgd"))
        .args(["segment", "--backend", "cpu", "--rgb", &r, "--camera", small.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&wrong.stderr);
    assert!(!wrong.status.success() && err.contains("intrinsics are for 640 x 480"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `--threads` sizes the CPU pool (`bench` reports its size), and on `detect` leaves the grasps
/// as they are.
#[test]
fn threads_size_the_cpu_pool() {
    for n in [1, 2] {
        let n_s = n.to_string();
        let b = ssgd(&[
            "bench",
            "--stage",
            "segment",
            "--backend",
            "cpu",
            "--iters",
            "1",
            "--warmup",
            "0",
            "--threads",
            &n_s,
        ]);
        assert_eq!(b["threads"], n, "bench --threads {n}");
    }
    let (r, d) = (example("rgb.png"), example("depth.png"));
    let (r, d) = (r.to_str().unwrap(), d.to_str().unwrap());
    let det = |extra: &[&str]| {
        let mut a = vec!["detect", "--backend", "cpu", "--rgb", r, "--depth", d];
        a.extend(extra);
        ssgd(&a)["grasps"].clone()
    };
    assert_eq!(det(&["--threads", "1"]), det(&[]), "one thread gives the grasps of all");
}

/// The grasps of a detect result, timings left out.
fn grasps_of(out: &std::process::Output) -> Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice::<Value>(&out.stdout).unwrap()["grasps"].clone()
}

/// The README's first command needs no weights file: run from another directory, or as a copy
/// of the binary elsewhere (as after `cargo install`), it uses the weights built into it and
/// gives the grasps it gives in the repository; `SSGD_WEIGHTS_DIR` overrides them, and one that
/// lacks the files is a clear error.
#[test]
fn the_first_command_runs_from_anywhere_on_the_built_in_weights() {
    let s = |p: PathBuf| p.to_str().unwrap().to_string();
    let args = ["detect", "--backend", "cpu", "--rgb", &s(example("rgb.png")), "--depth", &s(example("depth.png"))];
    let run = |exe: &Path, dir: &Path, weights_dir: Option<&Path>| {
        let mut c = Command::new(exe);
        c.current_dir(dir).args(args).env("XDG_RUNTIME_DIR", std::env::temp_dir()).env_remove("SSGD_WEIGHTS_DIR");
        if let Some(w) = weights_dir {
            c.env("SSGD_WEIGHTS_DIR", w);
        }
        c.output().unwrap()
    };
    let exe = Path::new(env!("CARGO_BIN_EXE_ssgd"));
    let elsewhere = std::env::temp_dir().join(format!("ssgd-elsewhere-{}", std::process::id()));
    std::fs::create_dir_all(&elsewhere).unwrap();
    let in_repo = grasps_of(&run(exe, root(), None));
    assert!(in_repo.as_array().is_some_and(|g| !g.is_empty()));
    assert_eq!(grasps_of(&run(exe, &elsewhere, None)), in_repo, "run from another directory");
    let copy = elsewhere.join("ssgd");
    std::fs::copy(exe, &copy).unwrap();
    assert_eq!(grasps_of(&run(&copy, &elsewhere, None)), in_repo, "a copy of the binary elsewhere");
    assert_eq!(grasps_of(&run(&copy, &elsewhere, Some(&root().join("weights")))), in_repo, "SSGD_WEIGHTS_DIR=weights");
    let missing = run(&copy, &elsewhere, Some(&elsewhere));
    let err = String::from_utf8_lossy(&missing.stderr);
    assert!(
        !missing.status.success() && err.contains("SSGD_WEIGHTS_DIR") && err.contains("ssgd_seg.safetensors"),
        "{err}"
    );
    std::fs::remove_dir_all(&elsewhere).unwrap();
}
