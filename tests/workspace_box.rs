//! `--workspace-box` on the shipped example with the shipped weights: the camera posed 0.7 m
//! above the robot's origin looking straight down, so that robot x is the image's x. A box over
//! the right part of the table keeps exactly the objects whose points' centre lies in it (the
//! generator's instance mask says which: objects 2, 3, 4, 7 and 9 lie right of x = 0.035 m, the
//! others wholly left of it); a box that holds nothing gives no grasp and says why; bad boxes are
//! one-line errors with no output file.

use serde_json::Value;
use ssgd::eval::metrics::SceneGrasps;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn example(name: &str) -> String {
    root().join("examples/scene_pile").join(name).to_str().unwrap().to_string()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ssgd-workspace-box-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// The camera 0.7 m above the robot's origin, looking down (rotated by pi about x).
fn extrinsic() -> String {
    let p = tmp("extrinsic.json");
    std::fs::write(&p, r#"{"translation": [0.0, 0.0, 0.7], "quaternion_xyzw": [1.0, 0.0, 0.0, 0.0]}"#).unwrap();
    p.to_str().unwrap().to_string()
}

fn detect(extra: &[&str]) -> Output {
    let (rgb, depth, camera) = (example("rgb.png"), example("depth.png"), example("camera.json"));
    let mut args = vec!["detect", "--backend", "cpu", "--rgb", &rgb, "--depth", &depth, "--camera", &camera];
    args.extend(extra);
    Command::new(env!("CARGO_BIN_EXE_ssgd")).args(&args).env("XDG_RUNTIME_DIR", std::env::temp_dir()).output().unwrap()
}

fn json(o: &Output) -> Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// The instance id under each grasp's centre.
fn objects_grasped(v: &Value) -> Vec<u32> {
    let ids = ssgd::io::image::read_ids(Path::new(&example("mask.png")), 640, 480).unwrap();
    let mut on: Vec<u32> = v["grasps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| {
            SceneGrasps::object_at(
                &ids,
                640,
                g["pixel"]["x"].as_f64().unwrap() as f32,
                g["pixel"]["y"].as_f64().unwrap() as f32,
            )
        })
        .collect();
    on.sort();
    on
}

#[test]
fn a_box_over_part_of_the_table_keeps_exactly_the_objects_in_it() {
    let ext = extrinsic();
    let all = json(&detect(&["--extrinsic", &ext]));
    assert_eq!(objects_grasped(&all), (1..=10).collect::<Vec<u32>>(), "without a box: every object");
    assert_eq!(all["workspace"]["dropped_outside_box"], serde_json::json!({"detections": 0, "grasps": 0}));
    let overlay = tmp("box.png");
    let right = json(&detect(&[
        "--extrinsic",
        &ext,
        "--workspace-box",
        "0.035,1,-1,1,-0.1,0.5",
        "--overlay",
        overlay.to_str().unwrap(),
    ]));
    assert_eq!(objects_grasped(&right), vec![2, 3, 4, 7, 9]);
    for g in right["grasps"].as_array().unwrap() {
        assert!(g["robot_xyz_m"][0].as_f64().unwrap() >= 0.035, "every grasp lies in the box");
    }
    assert_eq!(right["workspace"]["dropped_outside_box"]["detections"], 5, "the five objects left of it");
    assert!(overlay.is_file());
    // The same box given with its minimum above the box holds less: z from 0.2 is above every
    // object (the tallest stands 0.1 m above the table).
    let empty = detect(&["--extrinsic", &ext, "--workspace-box", "-1,1,-1,1,0.2,0.5"]);
    let err = String::from_utf8_lossy(&empty.stderr).to_string();
    let v = json(&empty);
    assert_eq!(v["grasps"].as_array().unwrap().len(), 0);
    let n = v["workspace"]["dropped_outside_box"]["detections"].as_u64().unwrap();
    assert!(n >= 10, "every detection dropped, {n}");
    assert!(err.contains("no grasp: --workspace-box dropped"), "it says why: {err}");
}

#[test]
fn bad_boxes_are_one_line_errors_and_write_nothing() {
    let ext = extrinsic();
    let out = tmp("never.json");
    for (extra, expect) in [
        (vec!["--extrinsic", ext.as_str(), "--workspace-box", "0,1,0,1,0"], "5 numbers, expected six"),
        (vec!["--extrinsic", ext.as_str(), "--workspace-box", "0,1,1,0,0,1"], "ymin 1 is above ymax 0"),
        (vec!["--extrinsic", ext.as_str(), "--workspace-box", "0,1,a,1,0,1"], "expected six numbers"),
        (vec!["--workspace-box", "0,1,0,1,0,1"], "--workspace-box is a box in the robot frame"),
    ] {
        let mut args = extra.clone();
        args.extend(["--json", out.to_str().unwrap()]);
        let o = detect(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(expect), "{extra:?}: expected {expect:?} in {err}");
        assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
        assert!(!out.exists(), "no output file");
    }
}
