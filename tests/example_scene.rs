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
