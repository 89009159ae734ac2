//! `ssgd eval real` on hand-made frames folders: the example pile as `frame1`, labelled with a
//! circle around each object of its instance mask plus one circle on bare table, with the
//! instance mask itself as `frame1-labels.png`, or with its foreground as `frame1-fgmask.png`, so
//! that the counts are known: every object but the bare-table one grasped, nothing stray. Bad
//! folders are clear errors. On the real folders of `../shared` it runs and prints its table
//! (`SSGD_REQUIRE_SHARED=1`, as CI sets it, makes their absence a failure).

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
    assert_eq!(v["folders"][0]["per_frame"][0]["missed"], json!(["nothing: bare table"]));
    assert!(table.contains("total") && table.contains("nothing: bare table"), "the table names the missed object");
    assert!(overlays.join("frame1.png").is_file(), "the overlay is written");
}

/// The example's instance mask as a uint16 `frameN-labels.png` in `d`, and the number of its
/// objects with at least 400 pixels (the default `--min-visible` at 640 x 480).
fn write_labels(d: &Path, name: &str) -> usize {
    let ids = ssgd::io::image::read_ids(&root().join("examples/scene_pile/mask.png"), 640, 480).unwrap();
    let px: Vec<u16> = ids.iter().map(|&v| v as u16).collect();
    image::ImageBuffer::<image::Luma<u16>, _>::from_raw(640, 480, px).unwrap().save(d.join(name)).unwrap();
    let n = *ids.iter().max().unwrap();
    (1..=n).filter(|&k| ids.iter().filter(|&&v| v == k).count() >= 400).count()
}

#[test]
fn the_example_with_its_instance_mask_and_foreground_scores_as_expected() {
    let (ids, fg) = (folder("ids"), folder("fg"));
    let counted = write_labels(&ids, "frame1-labels.png");
    let mask = ssgd::io::image::read_ids(&root().join("examples/scene_pile/mask.png"), 640, 480).unwrap();
    let px: Vec<u8> = mask.iter().map(|&v| if v > 0 { 255 } else { 0 }).collect();
    image::GrayImage::from_raw(640, 480, px).unwrap().save(fg.join("frame1-fgmask.png")).unwrap();
    let overlays = ids.join("overlays");
    let o = ssgd(&[
        "eval",
        "real",
        ids.to_str().unwrap(),
        fg.to_str().unwrap(),
        "--backend",
        "cpu",
        "--overlay-dir",
        overlays.to_str().unwrap(),
    ]);
    let table = String::from_utf8_lossy(&o.stderr);
    println!("{table}");
    assert!(o.status.success(), "{table}");
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    let (by_ids, by_fg) = (&v["folders"][0], &v["folders"][1]);
    assert_eq!(by_ids["objects"].as_u64().unwrap() as usize, counted, "the objects of 400 px or more count");
    assert_eq!(by_ids["grasped"], by_ids["objects"], "every object of the example is grasped");
    assert_eq!((by_ids["strays"].as_u64(), by_ids["second_grasps"].as_u64()), (Some(0), Some(0)));
    // A foreground mask tells strays only: no objects, no second grasps; the same grasps.
    assert_eq!((by_fg["objects"].as_u64(), by_fg["strays"].as_u64()), (Some(0), Some(0)));
    assert_eq!(by_fg["per_frame"][0]["objects"], Value::Null);
    assert_eq!(by_fg["grasps"], by_ids["grasps"]);
    assert_eq!(v["frames"], 2, "the total holds both folders");
    assert_eq!(v["grasps"].as_u64(), Some(2 * by_ids["grasps"].as_u64().unwrap()));
    assert_eq!(v["objects"], by_ids["objects"], "recall counts only the frames that can tell it");
    let names = [ids.file_name().unwrap(), fg.file_name().unwrap()];
    for n in names {
        assert!(overlays.join(n).join("frame1.png").is_file(), "one overlay subfolder per frames folder");
    }
    // With --min-visible past every object's area, no object counts and the grasps on them are
    // still on objects, not strays.
    let o = ssgd(&["eval", "real", ids.to_str().unwrap(), "--backend", "cpu", "--min-visible", "1000000"]);
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((v["objects"].as_u64(), v["strays"].as_u64()), (Some(0), Some(0)));
}

#[test]
fn a_frame_camera_overrides_the_folder_camera() {
    let d = folder("camera");
    write_labels(&d, "frame1-labels.png");
    std::fs::write(
        d.join("frame1-camera.json"),
        r#"{"fx": 600, "fy": 600, "cx": 320, "cy": 240, "width": 320, "height": 240}"#,
    )
    .unwrap();
    let o = ssgd(&["eval", "real", d.to_str().unwrap(), "--backend", "cpu"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("frame1-camera.json: intrinsics for 320 x 240"), "{err}");
    std::fs::write(
        d.join("frame1-camera.json"),
        r#"{"fx": 615, "fy": 615, "cx": 320, "cy": 240, "width": 640, "height": 480}"#,
    )
    .unwrap();
    std::fs::write(
        d.join("camera.json"),
        r#"{"fx": 600, "fy": 600, "cx": 320, "cy": 240, "width": 320, "height": 240}"#,
    )
    .unwrap();
    let o = ssgd(&["eval", "real", d.to_str().unwrap(), "--backend", "cpu"]);
    assert!(
        o.status.success(),
        "the frame's own camera is used, not the folder's: {}",
        String::from_utf8_lossy(&o.stderr)
    );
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
    fails("no labels for this frame");
    std::fs::write(d.join("objects.json"), r#"{"frame1": [[10, 10, -3, "negative radius"]]}"#).unwrap();
    fails("object 0 is not [u, v, r > 0, name]");
    std::fs::write(d.join("objects.json"), r#"{"frame1": [], "frame2": []}"#).unwrap();
    fails("frame2: labelled, but there is no such -rgb.png frame");
    std::fs::write(d.join("objects.json"), r#"{"frame1": []}"#).unwrap();
    std::fs::remove_file(d.join("frame1-depth.png")).unwrap();
    fails("no depth");
}

/// The `../shared` folder `name`, or None (with a message) where it is absent; with
/// `SSGD_REQUIRE_SHARED=1` an absent folder fails the test.
fn shared(name: &str) -> Option<PathBuf> {
    let dir = root().join("../shared").join(name);
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(std::env::var("SSGD_REQUIRE_SHARED").as_deref() != Ok("1"), "{} is absent", dir.display());
    eprintln!("SKIP: {} is absent; the real-frame check did not run", dir.display());
    None
}

#[test]
fn the_shared_real_frames_run() {
    let Some(dir) = shared("real_frames") else { return };
    let o = ssgd(&["eval", "real", dir.to_str().unwrap(), "--backend", "cpu"]);
    println!("{}", String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success());
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((v["frames"].as_u64(), v["objects"].as_u64()), (Some(4), Some(28)));
    // Issue 16's target, which the default cascade reached on 2026-12-24 (26 of 28, 3 of 33
    // astray; 2 of 33 with circles counted out to 1.25 r): at least 90 % of the objects grasped,
    // at most 10 % of the grasps on no object.
    let (grasped, strays, grasps) =
        (v["grasped"].as_u64().unwrap(), v["strays"].as_u64().unwrap(), v["grasps"].as_u64().unwrap());
    assert!(grasped * 10 >= 28 * 9 && strays * 10 <= grasps, "{grasped} of 28 grasped, {strays} of {grasps} astray");
}

#[test]
fn the_shared_real_frames_more_run() {
    let (Some(osd), Some(green)) =
        (shared("real_frames_more/osd_stacked"), shared("real_frames_more/green_table_topdown"))
    else {
        return;
    };
    let o = ssgd(&["eval", "real", osd.to_str().unwrap(), green.to_str().unwrap(), "--backend", "cpu"]);
    println!("{}", String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success());
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    // The labels as read: 84 objects of 400 px or more on the 10 stacked-desk frames, none
    // counted on the 5 foreground-mask frames.
    assert_eq!((v["folders"][0]["frames"].as_u64(), v["folders"][0]["objects"].as_u64()), (Some(10), Some(84)));
    assert_eq!((v["folders"][1]["frames"].as_u64(), v["folders"][1]["objects"].as_u64()), (Some(5), Some(0)));
    // Where the default cascade stood on 2026-12-24 (37 of 84 grasped; 18 of 41 astray on the
    // green table): a floor, so that a change that loses ground fails here.
    let (grasped, strays) = (v["folders"][0]["grasped"].as_u64().unwrap(), v["folders"][1]["strays"].as_u64().unwrap());
    let green_grasps = v["folders"][1]["grasps"].as_u64().unwrap();
    assert!(grasped >= 37, "{grasped} of 84 stacked-desk objects grasped");
    assert!(strays * 100 <= green_grasps * 44, "{strays} of {green_grasps} green-table grasps astray");
}
