//! `ssgd eval real` on a hand-made frames folder: the example pile as `frame1`, labelled with a
//! circle around each object of its instance mask plus one circle on bare table, so that the
//! counts are known: every object but the bare-table one grasped, nothing stray. Bad folders
//! are clear errors. On `../shared/real_frames` (when present) it runs and prints its table.

use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn ssgd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ssgd"))
        .current_dir(root())
        .args(args)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .unwrap()
}

fn folder(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ssgd_eval_real_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let ex = root().join("examples/scene_pile");
    std::fs::copy(ex.join("rgb.png"), d.join("frame1-rgb.png")).unwrap();
    std::fs::copy(ex.join("depth.png"), d.join("frame1-depth.png")).unwrap();
    std::fs::copy(ex.join("camera.json"), d.join("camera.json")).unwrap();
    d
}

/// A circle per object of the example's instance mask (centroid, radius from its area), with at
/// least 800 pixels in view, and one on bare table (the top-left corner, which no object reaches).
fn labels() -> (Value, usize) {
    let (w, h) = (640, 480);
    let ids = ssgd::io::image::read_ids(&root().join("examples/scene_pile/mask.png"), w, h).unwrap();
    let n = *ids.iter().max().unwrap() as usize;
    let mut objects = Vec::new();
    for k in 1..=n as u32 {
        let px: Vec<(f64, f64)> =
            ids.iter().enumerate().filter(|(_, &v)| v == k).map(|(i, _)| ((i % w) as f64, (i / w) as f64)).collect();
        if px.len() >= 800 {
            let (u, v) = px.iter().fold((0.0, 0.0), |s, p| (s.0 + p.0 / px.len() as f64, s.1 + p.1 / px.len() as f64));
            objects.push(json!([u, v, (px.len() as f64 / std::f64::consts::PI).sqrt() * 1.2, format!("object {k}")]));
        }
    }
    assert!(ids[..30].iter().all(|&v| v == 0), "the corner label must be on bare table");
    let real = objects.len();
    objects.push(json!([12.0, 12.0, 10.0, "nothing: bare table"]));
    (json!({ "_about": "hand-made", "frame1": objects }), real)
}

#[test]
fn the_example_as_a_labelled_frame_scores_as_expected() {
    let d = folder("ok");
    let (objects, real) = labels();
    std::fs::write(d.join("objects.json"), objects.to_string()).unwrap();
    let overlays = d.join("overlays");
    let o =
        ssgd(&["eval", "real", d.to_str().unwrap(), "--backend", "cpu", "--overlay-dir", overlays.to_str().unwrap()]);
    let table = String::from_utf8_lossy(&o.stderr);
    println!("{table}");
    assert!(o.status.success(), "{table}");
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["frames"], 1);
    assert_eq!(v["objects"].as_u64().unwrap() as usize, real + 1);
    assert_eq!(v["grasped"].as_u64().unwrap() as usize, real, "every object of the example but the bare-table label");
    assert_eq!((v["strays"].as_u64(), v["second_grasps"].as_u64()), (Some(0), Some(0)));
    assert_eq!(v["per_frame"][0]["missed"], json!(["nothing: bare table"]));
    assert!(table.contains("total") && table.contains("nothing: bare table"), "the table names the missed object");
    assert!(overlays.join("frame1.png").is_file(), "the overlay is written");
}

#[test]
fn a_bad_frames_folder_is_a_clear_error() {
    let d = folder("bad");
    let fails = |expect: &str| {
        let o = ssgd(&["eval", "real", d.to_str().unwrap(), "--backend", "cpu"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(expect), "expected {expect:?} in: {err}");
        assert!(!err.contains("panicked"), "{err}");
    };
    fails("objects.json");
    std::fs::write(d.join("objects.json"), r#"{"frame1": [[10, 10, -3, "negative radius"]]}"#).unwrap();
    fails("object 0 is not [u, v, r > 0, name]");
    std::fs::write(d.join("objects.json"), r#"{"frame1": [], "frame2": []}"#).unwrap();
    fails("frame2: labelled, but there is no such -rgb.png frame");
    std::fs::write(d.join("objects.json"), r#"{"frame1": []}"#).unwrap();
    std::fs::remove_file(d.join("frame1-depth.png")).unwrap();
    fails("no depth");
}

#[test]
fn the_shared_real_frames_run() {
    let dir = root().join("../shared/real_frames");
    if !dir.join("objects.json").is_file() {
        eprintln!("SKIP: {} is absent; the real-frame check did not run", dir.display());
        return;
    }
    let o = ssgd(&["eval", "real", dir.to_str().unwrap(), "--backend", "cpu"]);
    println!("{}", String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success());
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((v["frames"].as_u64(), v["objects"].as_u64()), (Some(4), Some(28)));
    // Issue 16's target, which the default cascade reached on 2026-12-24 (26 of 28, 3 of 33
    // astray): at least 90 % of the objects grasped, at most 10 % of the grasps on no object.
    let (grasped, strays, grasps) =
        (v["grasped"].as_u64().unwrap(), v["strays"].as_u64().unwrap(), v["grasps"].as_u64().unwrap());
    assert!(grasped * 10 >= 28 * 9 && strays * 10 <= grasps, "{grasped} of 28 grasped, {strays} of {grasps} astray");
}
