//! The rectangle metric and the Cornell / Jacquard readers against GR-ConvNet's own evaluation
//! logic run in Python (`tools/fixtures/make_metric_fixtures.py`), and `ssgd eval grasp` end to end on the
//! tiny samples in each layout. IoUs are ratios of pixel counts computed in f64 as there, so
//! they must agree to rounding (1e-12), and every verdict must be the same.

use serde_json::Value;
use ssgd::eval::datasets;
use ssgd::eval::metrics::{grasp_correct, max_iou};
use ssgd::grasp::rectangle::{GraspPolygon, Rect};
use std::path::{Path, PathBuf};
use std::process::Command;

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/metric")
}

fn json(name: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(fixture_dir().join(name)).unwrap()).unwrap()
}

fn polygons(v: &Value) -> Vec<GraspPolygon> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let pts: Vec<[f64; 2]> =
                p.as_array().unwrap().iter().map(|q| [q[0].as_f64().unwrap(), q[1].as_f64().unwrap()]).collect();
            GraspPolygon { points: [pts[0], pts[1], pts[2], pts[3]] }
        })
        .collect()
}

fn assert_same_polygons(got: &[GraspPolygon], want: &[GraspPolygon], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: rectangle count");
    for (g, w) in got.iter().zip(want) {
        for (a, b) in g.points.iter().zip(&w.points) {
            assert!((a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9, "{what}: {g:?} vs {w:?}");
        }
    }
}

#[test]
fn rectangle_metric_matches_grconvnet() {
    let cases = json("cases.json");
    let (mut worst, mut n, mut correct) = (0.0f64, 0, 0);
    for c in cases.as_array().unwrap() {
        let p = &c["pred"];
        let f = |k: &str| p[k].as_f64().unwrap() as f32;
        let pred = Rect { x: f("x"), y: f("y"), angle: f("angle"), length: f("length"), width: f("width") };
        let truth = polygons(&c["truth"]);
        let m = max_iou(&pred, &truth);
        let want = c["max_iou"].as_f64().unwrap();
        worst = worst.max((m - want).abs());
        assert!((m - want).abs() < 1e-12, "{}: IoU {m} vs GR-ConvNet's {want}", c["name"]);
        assert_eq!(grasp_correct(&pred, &truth), c["correct"].as_bool().unwrap(), "{}", c["name"]);
        n += 1;
        correct += c["correct"].as_bool().unwrap() as usize;
    }
    println!("rectangle metric: {n} cases ({correct} correct), largest IoU difference from GR-ConvNet {worst:.1e}");
    assert!(n >= 150 && correct > 10 && correct < n - 10, "the cases must exercise both verdicts");
}

#[test]
fn cornell_and_jacquard_readers_match_grconvnet() {
    let r = json("readers.json");
    let cornell = datasets::cornell_samples(&fixture_dir().join("cornell")).unwrap();
    assert_eq!(cornell.len(), 1);
    assert_eq!(cornell[0].name, "pcd0100");
    let rects = datasets::read_cornell_rects(&cornell[0].rects).unwrap();
    assert_same_polygons(&rects, &polygons(&r["cornell"]), "Cornell (NaN and truncated rectangles skipped)");
    let (w, h) = (r["cornell_size"][0].as_u64().unwrap() as usize, r["cornell_size"][1].as_u64().unwrap() as usize);
    let crop = datasets::cornell_crop(&rects, w, h, 224);
    assert_eq!(
        [crop.0 as u64, crop.1 as u64],
        [r["cornell_crop"][0].as_u64().unwrap(), r["cornell_crop"][1].as_u64().unwrap()]
    );

    let jac = datasets::jacquard_samples(&fixture_dir().join("jacquard")).unwrap();
    assert_eq!(jac.len(), 1);
    for (scale, key) in [(224.0 / 1024.0, "jacquard_scale_224_1024"), (224.0 / 256.0, "jacquard_scale_224_256")] {
        let got = datasets::read_jacquard_rects(&jac[0].rects, scale).unwrap();
        assert_same_polygons(&got, &polygons(&r[key]), key);
    }
    let got = datasets::read_jacquard_rects(&jac[0].rects, 224.0 / 1024.0).unwrap();
    for (g, a) in got.iter().zip(r["jacquard_angles"].as_array().unwrap()) {
        assert!((g.angle() - a.as_f64().unwrap()).abs() < 1e-12, "Jacquard angle");
    }
    println!("readers: {} Cornell and {} Jacquard rectangles as GR-ConvNet reads them", rects.len(), got.len());
}

#[test]
fn readers_reject_bad_layouts_with_clear_errors() {
    let dir = std::env::temp_dir().join(format!("ssgd-metric-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let e = datasets::cornell_samples(&dir).unwrap_err().to_string();
    assert!(e.contains("no Cornell samples"), "{e}");
    std::fs::write(dir.join("pcd0001cpos.txt"), "1 2\n").unwrap();
    let e = datasets::cornell_samples(&dir).unwrap_err().to_string();
    assert!(e.contains("missing") && e.contains("pcd0001r.png"), "{e}");
    std::fs::write(dir.join("x_grasps.txt"), "1;2;3;4\n").unwrap();
    let e = datasets::read_jacquard_rects(&dir.join("x_grasps.txt"), 1.0).unwrap_err().to_string();
    assert!(e.contains("line 1") && e.contains("5 values"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

fn eval(layout: &str, weights: &str) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_ssgd"))
        .args(["eval", "grasp", "--backend", "cpu", "--dataset", layout, "--weights"])
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(weights))
        .arg(fixture_dir().join(layout))
        .output()
        .unwrap();
    assert!(out.status.success(), "ssgd eval grasp --dataset {layout}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn eval_grasp_runs_on_cornell_and_jacquard_layouts() {
    for (layout, weights, rects) in
        [("cornell", "grasp_net_trained.safetensors", 2), ("jacquard", "grconvnet_small.safetensors", 3)]
    {
        let v = eval(layout, weights);
        println!("eval {layout} with {weights}: {v}");
        assert_eq!(v["dataset"], layout);
        assert_eq!(v["samples"], 1);
        assert_eq!(v["per_sample"][0]["rectangles"], rects);
        let acc = v["accuracy"].as_f64().unwrap();
        assert!(acc == 0.0 || acc == 1.0, "one sample: accuracy {acc}");
    }
}

/// COCO uncompressed RLE of a row-major mask (column-major runs, starting with zeros).
fn rle(mask: &[bool], w: usize, h: usize) -> Vec<u64> {
    let mut counts = vec![0u64];
    let mut cur = false;
    for x in 0..w {
        for y in 0..h {
            if mask[y * w + x] != cur {
                cur = !cur;
                counts.push(0);
            }
            *counts.last_mut().unwrap() += 1;
        }
    }
    counts
}

#[test]
fn eval_seg_reads_graspnet_layout_like_coco() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let dir = std::env::temp_dir().join(format!("ssgd-graspnet-{}", std::process::id()));
    let cam = dir.join("scene_0000/realsense");
    std::fs::create_dir_all(cam.join("rgb")).unwrap();
    std::fs::create_dir_all(cam.join("label")).unwrap();
    std::fs::copy(root.join("scene_small/rgb.png"), cam.join("rgb/0000.png")).unwrap();
    let img = image::open(root.join("scene_small/rgb.png")).unwrap();
    let (w, h) = (img.width() as usize, img.height() as usize);
    let boxes = [(w / 5, h / 4, w / 2, h / 2, 3u8), (w / 2, h / 2, 4 * w / 5, 9 * h / 10, 7u8)];
    let label = image::GrayImage::from_fn(w as u32, h as u32, |x, y| {
        let (x, y) = (x as usize, y as usize);
        image::Luma([boxes.iter().find(|b| x >= b.0 && x < b.2 && y >= b.1 && y < b.3).map_or(0, |b| b.4)])
    });
    label.save(cam.join("label/0000.png")).unwrap();
    let anns: Vec<Value> = boxes
        .iter()
        .map(|b| {
            let m: Vec<bool> = (0..w * h).map(|i| label.as_raw()[i] == b.4).collect();
            serde_json::json!({ "image_id": 1, "segmentation": { "size": [h, w], "counts": rle(&m, w, h) } })
        })
        .collect();
    let coco = serde_json::json!({ "images": [{ "id": 1, "file_name": "rgb/0000.png", "width": w, "height": h }], "annotations": anns });
    std::fs::write(dir.join("ann.json"), coco.to_string()).unwrap();
    let run = |extra: &[&str]| -> Value {
        let out = Command::new(env!("CARGO_BIN_EXE_ssgd"))
            .args(["eval", "seg", "--backend", "cpu", "--seg-weights"])
            .arg(root.join("seg_small.safetensors"))
            .args(extra)
            .output()
            .unwrap();
        assert!(out.status.success(), "ssgd eval seg {extra:?}: {}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let g = run(&["--graspnet", dir.to_str().unwrap()]);
    let c = run(&["--coco", dir.join("ann.json").to_str().unwrap(), "--images", cam.to_str().unwrap()]);
    println!("graspnet layout: {g}\ncoco: {c}");
    assert_eq!((g["images"].clone(), g["objects"].clone()), (serde_json::json!(1), serde_json::json!(2)));
    assert_eq!(
        (&g["mask_ap50"], &g["mean_iou"]),
        (&c["mask_ap50"], &c["mean_iou"]),
        "the two layouts hold the same ground truth"
    );
    std::fs::remove_dir_all(&dir).ok();
}
