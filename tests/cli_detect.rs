//! `ssgd detect` and the library API end to end on the committed small scene
//! (`tests/fixtures/scene_small`, the trained fixture models): the same grasps from both
//! backends, robot coordinates equal to a hand-computed transform, highest first; every kind of
//! bad input rejected with a one-line error, a non-zero exit and no output file; 200 detections
//! in one process without growth of the GPU buffer pool; a caller's wgpu device.

mod common;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

fn scene(name: &str) -> String {
    fixtures().join("scene_small").join(name).to_str().unwrap().to_string()
}

fn model(name: &str) -> String {
    fixtures().join(name).to_str().unwrap().to_string()
}

fn tmp() -> PathBuf {
    let d = std::env::temp_dir().join(format!("ssgd-cli-detect-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The arguments of a detect run on the scene, with `extra` appended.
fn args(extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = [
        "detect",
        "--rgb",
        &scene("rgb.png"),
        "--depth",
        &scene("depth.png"),
        "--camera",
        &scene("camera.json"),
        "--extrinsic",
        &scene("extrinsic.json"),
        "--seg-weights",
        &model("seg_small.safetensors"),
        "--grasp-weights",
        &model("grasp_net_trained.safetensors"),
        "--min-size",
        "128",
        "--max-size",
        "160",
        "--score-thresh",
        "0.3",
        "--crop-size",
        "64",
        "--no-workspace-prior",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    a.extend(extra.iter().map(|s| s.to_string()));
    a
}

fn ssgd(args: &[String]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_ssgd")).args(args).env("XDG_RUNTIME_DIR", std::env::temp_dir()).output().unwrap()
}

fn detect(backend: &str) -> Value {
    detect_with(backend, &[])
}

/// `detect` on `backend` with `extra` arguments, its JSON.
fn detect_with(backend: &str, extra: &[&str]) -> Value {
    // Named by the arguments, so that tests running at once do not share files.
    let tag: String = extra.join("_").chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).collect();
    let out = tmp().join(format!("detect-{backend}-{tag}.json"));
    let mut a = vec!["--backend", backend, "--json", out.to_str().unwrap()];
    let overlay = tmp().join(format!("detect-{backend}-{tag}.png"));
    a.extend(["--overlay", overlay.to_str().unwrap()]);
    a.extend(extra);
    let mut all = args(&a);
    if !extra.is_empty() {
        // With extra arguments the workspace prior stays on.
        all.retain(|s| s != "--no-workspace-prior");
    }
    let o = ssgd(&all);
    assert!(o.status.success(), "detect --backend {backend}: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&std::fs::read(out).unwrap()).unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

/// The rotation matrix (rows) of a JSON quaternion `[x, y, z, w]`.
fn rotation(q: &Value) -> [[f64; 3]; 3] {
    let (x, y, z, w) = (f(&q[0]), f(&q[1]), f(&q[2]), f(&q[3]));
    assert!((x * x + y * y + z * z + w * w - 1.0).abs() < 1e-12 && w >= 0.0, "a unit quaternion, w >= 0: {q}");
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

#[test]
fn max_width_drops_the_grasps_the_gripper_cannot_open() {
    // The network's openings, none narrowed to the limit: every wider one is dropped.
    let all = detect_with("cpu", &["--approach-offset", "0.05", "--opening-as-predicted"]);
    let widths: Vec<f64> = all["grasps"].as_array().unwrap().iter().map(|g| f(&g["width_open_m"])).collect();
    assert!(widths.len() >= 2, "{all}");
    // Half the widest: at least that one is dropped.
    let limit = widths.iter().cloned().fold(f64::MIN, f64::max) / 2.0;
    assert!(limit > 0.0, "{widths:?}");
    let wider = widths.iter().filter(|&&w| w > limit).count();
    let max_width = format!("--max-width={limit}");
    let limited = detect_with("cpu", &["--approach-offset", "0.05", "--opening-as-predicted", &max_width]);
    let kept = limited["grasps"].as_array().unwrap();
    assert_eq!(kept.len(), widths.len() - wider, "{limited}");
    assert!(kept.iter().all(|g| f(&g["width_open_m"]) <= limit));
    assert_eq!(limited["dropped_over_max_width"], wider);
    assert_eq!(f(&limited["max_width_m"]), limit);
    assert_eq!(f(&kept[0]["pre_grasp"]["approach_offset_m"]), 0.05);

    // With the opening fitted, a wider grasp is either narrowed to the limit (its centre and angle
    // kept) or dropped; none is kept wider.
    let fitted = detect_with("cpu", &["--approach-offset", "0.05"]);
    let limited = detect_with("cpu", &["--approach-offset", "0.05", &max_width]);
    let (before, after) = (fitted["grasps"].as_array().unwrap(), limited["grasps"].as_array().unwrap());
    assert_eq!(after.len() + limited["dropped_over_max_width"].as_u64().unwrap() as usize, before.len());
    let mut narrowed = 0;
    for g in after {
        let w = f(&g["width_open_m"]);
        assert!(w <= limit, "{w} > {limit}");
        let same = before
            .iter()
            .find(|b| b["pixel"] == g["pixel"] && b["angle_rad"] == g["angle_rad"])
            .expect("a grasp moved");
        if f(&same["width_open_m"]) > limit {
            assert!(w > limit * 0.999, "narrowed to {w}, not to the limit {limit}");
            narrowed += 1;
        }
    }
    println!("--max-width {limit}: {narrowed} narrowed to it, {} dropped", limited["dropped_over_max_width"]);
}

#[test]
fn the_opening_fit_only_narrows_and_moves_nothing() {
    let fitted = detect_with("cpu", &["--approach-offset", "0.1"]);
    let predicted = detect_with("cpu", &["--approach-offset", "0.1", "--opening-as-predicted"]);
    assert_eq!((&fitted["fit_opening"], &predicted["fit_opening"]), (&Value::Bool(true), &Value::Bool(false)));
    let (a, b) = (fitted["grasps"].as_array().unwrap(), predicted["grasps"].as_array().unwrap());
    assert!(!a.is_empty() && a.len() == b.len(), "{fitted}\n{predicted}");
    let mut narrowed = 0;
    for (g, p) in a.iter().zip(b) {
        assert_eq!(
            (&g["object"], &g["robot_xyz_m"], &g["robot_yaw_rad"]),
            (&p["object"], &p["robot_xyz_m"], &p["robot_yaw_rad"])
        );
        assert!(f(&g["width_open_m"]) <= f(&p["width_open_m"]) + 1e-12, "{g}\n{p}");
        assert!((f(&g["width_close_m"]) - 0.4 * f(&g["width_open_m"])).abs() < 1e-9);
        narrowed += (f(&g["width_open_m"]) < f(&p["width_open_m"])) as usize;
    }
    println!("{narrowed} of {} openings narrowed", a.len());
    // Fingers that reach deeper measure at least as much of the object: no opening narrows more.
    let deeper = detect_with("cpu", &["--approach-offset", "0.1", "--finger-reach", "0.2"]);
    for (g, d) in a.iter().zip(deeper["grasps"].as_array().unwrap()) {
        assert_eq!(&g["object"], &d["object"]);
        assert!(f(&d["width_open_m"]) >= f(&g["width_open_m"]) - 1e-12, "{g}\n{d}");
    }
}

#[test]
fn grasps_are_equal_on_both_backends_and_in_the_robot_frame() {
    let cpu = detect("cpu");
    let gs = cpu["grasps"].as_array().unwrap();
    assert!(gs.len() >= 3, "expected several grasps: {cpu}");
    assert_eq!(cpu["depth_holes_filled"], 1);
    // Highest first.
    for pair in gs.windows(2) {
        assert!(f(&pair[0]["robot_xyz_m"][2]) >= f(&pair[1]["robot_xyz_m"][2]), "not ordered highest first");
    }
    let cam: Value = serde_json::from_str(&std::fs::read_to_string(scene("camera.json")).unwrap()).unwrap();
    for g in gs {
        // Hand computation: deprojection, then x_r = -y_c + 0.40, y_r = -x_c + 0.10, z_r = 0.90 - z_c.
        let (u, v, c) = (f(&g["pixel"]["x"]), f(&g["pixel"]["y"]), &g["camera_xyz_m"]);
        let z = f(&c[2]);
        assert!((f(&c[0]) - (u - f(&cam["cx"])) * z / f(&cam["fx"])).abs() < 1e-9);
        assert!((f(&c[1]) - (v - f(&cam["cy"])) * z / f(&cam["fy"])).abs() < 1e-9);
        let r = &g["robot_xyz_m"];
        assert!(
            (f(&r[0]) - (0.40 - f(&c[1]))).abs() < 1e-9
                && (f(&r[1]) - (0.10 - f(&c[0]))).abs() < 1e-9
                && (f(&r[2]) - (0.90 - z)).abs() < 1e-9,
            "{g}"
        );
        assert!((f(&g["width_close_m"]) - 0.4 * f(&g["width_open_m"])).abs() < 1e-9);
        // The full poses: the camera's approach is its optical axis, the robot's straight down
        // (this camera looks down), and the robot's closing axis lies at robot_yaw_rad.
        let (pc, pr) = (&g["pose"]["camera"], &g["pose"]["robot"]);
        assert_eq!(pc["position_m"], g["camera_xyz_m"]);
        assert_eq!(pr["frame_id"], "base_link");
        for k in 0..3 {
            assert!((f(&pr["position_m"][k]) - f(&r[k])).abs() < 1e-12);
        }
        let (rc, rr) = (rotation(&pc["quaternion_xyzw"]), rotation(&pr["quaternion_xyzw"]));
        assert!((rc[2][2] - 1.0).abs() < 1e-9 && (rr[2][2] + 1.0).abs() < 1e-9, "approach axes: {g}");
        // The robot pose is the camera pose carried by T_robot_camera, so its closing axis may
        // point either way along the line at robot_yaw_rad (a parallel gripper is symmetric).
        let yaw = f(&g["robot_yaw_rad"]);
        assert!((rr[0][1] * yaw.sin() - rr[1][1] * yaw.cos()).abs() < 1e-9, "closing axis: {g}");
        // The pre-grasp point: 0.1 m back along the approach, i.e. 0.1 m above in the robot frame.
        assert!((f(&g["pre_grasp"]["robot_xyz_m"][2]) - (f(&r[2]) + 0.1)).abs() < 1e-9);
        let bbox = &g["bbox"];
        assert!(
            u >= f(&bbox[0]) - 1.0 && u <= f(&bbox[2]) + 1.0 && v >= f(&bbox[1]) - 1.0 && v <= f(&bbox[3]) + 1.0,
            "grasp off its object: {g}"
        );
    }
    if common::gpu("ssgd detect CLI").is_none() {
        return;
    }
    let gpu = detect("gpu");
    let gg = gpu["grasps"].as_array().unwrap();
    assert_eq!(gs.len(), gg.len(), "grasp count");
    for (c, g) in gs.iter().zip(gg) {
        assert_eq!(c["object"], g["object"]);
        for k in ["x", "y"] {
            assert!((f(&c["pixel"][k]) - f(&g["pixel"][k])).abs() <= 1.0, "pixel {k}: {c} vs {g}");
        }
        assert!((f(&c["angle_rad"]) - f(&g["angle_rad"])).abs() <= 1f64.to_radians(), "angle");
        assert!((f(&c["quality"]) - f(&g["quality"])).abs() <= 1e-3, "quality");
    }
}

/// Runs a failing detect (the scene's arguments with `flag value` replaced or added) and checks
/// the one-line message and that no output file appeared.
fn fails(extra: &[&str], expect: &str) {
    let out = tmp().join("must-not-exist.json");
    let ov = tmp().join("must-not-exist.png");
    let mut a = args(&[]);
    for pair in extra.chunks(2) {
        match a.iter().position(|x| x == pair[0]) {
            Some(i) => a[i + 1] = pair[1].to_string(),
            None => a.extend([pair[0].to_string(), pair[1].to_string()]),
        }
    }
    a.extend([
        "--backend".into(),
        "cpu".into(),
        "--json".into(),
        out.to_str().unwrap().into(),
        "--overlay".into(),
        ov.to_str().unwrap().into(),
    ]);
    let o = ssgd(&a);
    let err = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert!(!o.status.success(), "expected a failure for {extra:?}");
    assert_eq!(lines.len(), 1, "one error line for {extra:?}: {err}");
    assert!(lines[0].contains(expect), "{:?} should mention {expect:?}", lines[0]);
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists() && !ov.exists(), "an output file was written for {extra:?}");
}

#[test]
fn bad_input_is_a_clear_error() {
    let d = tmp();
    let p = |n: &str| d.join(n).to_str().unwrap().to_string();
    let (w, h) = (152u32, 120u32);
    image::GrayImage::from_pixel(w, h, image::Luma([90])).save(p("depth8.png")).unwrap();
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(w + 8, h, image::Luma([600]))
        .save(p("depth_wide.png"))
        .unwrap();
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(w, h, image::Luma([0]))
        .save(p("depth_zero.png"))
        .unwrap();
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(w, h, image::Luma([1]))
        .save(p("depth_metres_as_mm.png"))
        .unwrap();
    ssgd::io::npy::write_npy(Path::new(&p("depth_nan.npy")), &ssgd::Tensor::full(&[h as usize, w as usize], f32::NAN))
        .unwrap();
    let seg = std::fs::read(model("seg_small.safetensors")).unwrap();
    std::fs::write(p("truncated.safetensors"), &seg[..seg.len() / 3]).unwrap();
    std::fs::write(p("camera_bad.json"), r#"{"fx": 146.0, "fy": "wide"}"#).unwrap();
    std::fs::write(
        p("camera_other.json"),
        r#"{"fx": 146.0, "fy": 146.0, "cx": 10, "cy": 10, "width": 640, "height": 480}"#,
    )
    .unwrap();
    std::fs::write(p("extrinsic_scaled.json"), r#"{"T_robot_camera": [[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}"#)
        .unwrap();
    // A segmentation file with one tensor of the wrong shape.
    let w = ssgd::weights::Weights::open(model("seg_small.safetensors")).unwrap();
    let tensors: Vec<(String, ssgd::Tensor)> = w
        .names()
        .into_iter()
        .map(|n| {
            let t = w.get(&n).unwrap();
            let t = if n == "roi_heads.box_head.fc7.weight" {
                ssgd::Tensor::zeros(&[t.shape()[0], t.shape()[1] + 1])
            } else {
                t
            };
            (n, t)
        })
        .collect();
    ssgd::weights::save(Path::new(&p("wrong_shape.safetensors")), &tensors, None).unwrap();

    fails(&["--rgb", &p("missing.png")], "missing.png");
    fails(&["--depth", &p("missing_depth.png")], "missing_depth.png");
    fails(&["--depth", &p("depth_wide.png")], "160 x 120");
    fails(&["--depth", &p("depth8.png")], "16-bit");
    fails(&["--depth", &p("depth_zero.png")], "no valid pixel");
    fails(&["--depth", &p("depth_nan.npy")], "no valid pixel");
    fails(&["--depth", &p("depth_metres_as_mm.png")], "metres read as millimetres");
    fails(&["--depth-scale", "0"], "0 is not a positive number");
    fails(&["--detections", "0"], "--detections");
    fails(&["--seg-weights", &p("truncated.safetensors")], "truncated.safetensors");
    fails(&["--seg-weights", &scene("rgb.png")], "not a valid safetensors file");
    fails(
        &["--seg-weights", &model("grasp_net_trained.safetensors")],
        "missing tensor backbone.body.features.0.0.weight",
    );
    fails(&["--grasp-weights", &model("seg_small.safetensors")], "neither an SS-GD grasp net nor a GR-ConvNet");
    fails(&["--seg-weights", &p("wrong_shape.safetensors")], "roi_heads.box_head.fc7");
    fails(&["--camera", &p("camera_bad.json")], "camera_bad.json");
    fails(&["--camera", &p("camera_other.json")], "camera intrinsics are for 640 x 480");
    fails(&["--extrinsic", &p("extrinsic_scaled.json")], "not a rigid transform");
    fails(&["--camera", &p("absent.json")], "absent.json");
    fails(&["--finger-reach", "0"], "--finger-reach");
    fails(&["--threads", "0"], "--threads");
    fails(&["--resize", "metric"], "--resize");
    let bad_focal = tmp().join("focal_reversed.safetensors");
    with_config(&model("seg_small.safetensors"), &bad_focal, |c| c["focal_px"] = serde_json::json!([315.0, 300.0]));
    fails(&["--seg-weights", bad_focal.to_str().unwrap()], "focal_px is [315.0,300.0], expected [lo, hi]");
}

/// Writes `to`: the safetensors file `from` with its `ssgd.config` metadata edited by `edit`.
fn with_config(from: &str, to: &Path, edit: impl FnOnce(&mut Value)) {
    let bytes = std::fs::read(from).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let mut config: Value = serde_json::from_str(header["__metadata__"]["ssgd.config"].as_str().unwrap()).unwrap();
    edit(&mut config);
    header["__metadata__"]["ssgd.config"] = Value::String(config.to_string());
    let text = header.to_string();
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend(text.as_bytes());
    out.extend(&bytes[8 + n..]);
    std::fs::write(to, out).unwrap();
}

#[test]
fn gpu_requested_without_an_adapter_is_an_error() {
    let out = tmp().join("no-gpu.json");
    let a = args(&["--backend", "gpu", "--json", out.to_str().unwrap()]);
    let o = Command::new(env!("CARGO_BIN_EXE_ssgd")).args(&a).env("SSGD_ADAPTER", "no-such-adapter").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--backend gpu") && err.contains("no-such-adapter"), "{err}");
    assert!(!out.exists());
}

#[test]
fn oversized_image_is_an_error_on_the_gpu() {
    if common::gpu("oversized image").is_none() {
        return;
    }
    let d = tmp();
    let (w, h) = (4200u32, 4200u32);
    image::RgbImage::from_pixel(w, h, image::Rgb([100, 120, 140])).save(d.join("huge.png")).unwrap();
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(w, h, image::Luma([600]))
        .save(d.join("huge_depth.png"))
        .unwrap();
    let out = d.join("huge.json");
    let a: Vec<String> = [
        "detect",
        "--rgb",
        d.join("huge.png").to_str().unwrap(),
        "--depth",
        d.join("huge_depth.png").to_str().unwrap(),
        "--seg-weights",
        &model("seg_small.safetensors"),
        "--grasp-weights",
        &model("grasp_net_trained.safetensors"),
        "--backend",
        "gpu",
        "--json",
        out.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let o = ssgd(&a);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("storage binding limit"), "{err}");
    assert!(!err.contains("panicked"));
    assert!(!out.exists());
}

#[test]
fn auto_backend_takes_a_hardware_gpu_or_the_cpu_with_a_notice() {
    let out = tmp().join("auto.json");
    let o = ssgd(&args(&["--json", out.to_str().unwrap()]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    let software_only =
        ssgd::backend::gpu::GpuBackend::new().map_or(true, |g| g.context().info.device_type == wgpu::DeviceType::Cpu);
    println!("auto chose {} ({}); stderr: {}", v["backend"], v["adapter"], err.trim());
    if software_only {
        assert_eq!(v["backend"], "cpu", "no hardware GPU: auto must run on the CPU");
        assert!(err.contains("notice:"), "the fallback must say so: {err}");
    } else {
        assert_eq!(v["backend"], "gpu", "a hardware GPU is there: auto must use it");
    }
}

#[test]
fn the_workspace_prior_runs_the_same_on_both_backends() {
    // The fixture's small random-like segmenter reports flat detections on the table: the prior
    // drops them (the plane is the scene's table, 0.6 m from the camera) on either backend.
    let cpu = detect_with("cpu", &["--plane-tolerance", "0.008"]);
    let ws = &cpu["workspace"];
    assert!(ws["dropped_flat"].as_u64().unwrap() >= 1, "{ws}");
    assert!((f(&ws["support_plane"]["camera_height_m"]) - 0.6).abs() < 0.01, "{ws}");
    let off = detect("cpu");
    assert!(
        cpu["grasps"].as_array().unwrap().len() < off["grasps"].as_array().unwrap().len(),
        "the prior drops grasps"
    );
    // With the segmentation run down to 0.1, its 18 detections from 0.1 to the 0.3 threshold are
    // set apart as unsure: they confirm no depth object here, and no object or grasp changes.
    let unsure = ["--plane-tolerance", "0.008", "--confirm-score", "0.1"];
    let cpu_unsure = detect_with("cpu", &unsure);
    assert_eq!(cpu_unsure["objects_detected"], cpu["objects_detected"]);
    assert_eq!(cpu_unsure["workspace"], cpu["workspace"]);
    same_grasps(&cpu, &cpu_unsure);
    if common::gpu("ssgd detect CLI, workspace prior").is_none() {
        return;
    }
    for (c, args) in [(&cpu, &unsure[..2]), (&cpu_unsure, &unsure[..])] {
        let gpu = detect_with("gpu", args);
        assert_eq!(c["workspace"], gpu["workspace"]);
        assert_eq!(c["objects_detected"], gpu["objects_detected"]);
        same_grasps(c, &gpu);
    }
}

#[test]
fn the_workspace_box_drops_the_same_on_both_backends() {
    // A box holding the half of the scene past the median grasp's robot x (the prior on: with
    // extra arguments it stays on).
    let all = detect_with("cpu", &["--plane-tolerance", "0.008"]);
    let mut xs: Vec<f64> = all["grasps"].as_array().unwrap().iter().map(|g| f(&g["robot_xyz_m"][0])).collect();
    xs.sort_by(f64::total_cmp);
    assert!(xs.len() >= 2, "{} grasps to split", xs.len());
    let cut = 0.5 * (xs[xs.len() / 2 - 1] + xs[xs.len() / 2]);
    let bx = format!("{cut},10,-10,10,-10,10");
    let args = ["--plane-tolerance", "0.008", "--workspace-box", bx.as_str()];
    let cpu = detect_with("cpu", &args);
    let kept = cpu["grasps"].as_array().unwrap();
    assert!(!kept.is_empty() && kept.len() < xs.len(), "{} of {} grasps kept", kept.len(), xs.len());
    assert!(kept.iter().all(|g| f(&g["robot_xyz_m"][0]) >= cut), "every grasp inside the box");
    let out = &cpu["workspace"]["dropped_outside_box"];
    assert!(out["detections"].as_u64().unwrap() + out["grasps"].as_u64().unwrap() >= 1, "{out}");
    if common::gpu("ssgd detect CLI, workspace box").is_none() {
        return;
    }
    let gpu = detect_with("gpu", &args);
    assert_eq!(cpu["workspace"], gpu["workspace"]);
    same_grasps(&cpu, &gpu);
}

/// The two results hold the same objects' grasps, their centres within a pixel.
fn same_grasps(a: &Value, b: &Value) {
    let (ga, gb) = (a["grasps"].as_array().unwrap(), b["grasps"].as_array().unwrap());
    assert_eq!(ga.len(), gb.len());
    for (c, g) in ga.iter().zip(gb) {
        assert_eq!(c["object"], g["object"]);
        assert!(
            (f(&c["pixel"]["x"]) - f(&g["pixel"]["x"])).abs() <= 1.0
                && (f(&c["pixel"]["y"]) - f(&g["pixel"]["y"])).abs() <= 1.0,
            "{c} vs {g}"
        );
    }
}

/// Mesa's "XDG_RUNTIME_DIR is invalid or not set" lines (its device-select layer, on a machine
/// without a login session) do not reach a user of the CLI.
#[test]
fn no_mesa_session_noise_without_xdg_runtime_dir() {
    let o = Command::new(env!("CARGO_BIN_EXE_ssgd")).arg("info").env_remove("XDG_RUNTIME_DIR").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("XDG_RUNTIME_DIR"), "stderr: {err}");
    println!("ssgd info without XDG_RUNTIME_DIR: {} bytes of stderr", err.len());
}

/// A copy of fixture weights `name` with every value NaN (a broken conversion, a diverged run).
fn poisoned(name: &str) -> String {
    let w = ssgd::weights::Weights::open(model(name)).unwrap();
    let tensors: Vec<(String, ssgd::Tensor)> = w
        .names()
        .into_iter()
        .map(|n| {
            let t = w.get(&n).unwrap();
            let nan = ssgd::Tensor::new(t.shape(), vec![f32::NAN; t.len()]).unwrap();
            (n, nan)
        })
        .collect();
    let meta =
        ["ssgd.arch", "ssgd.config"].iter().filter_map(|k| w.meta(k).map(|v| (k.to_string(), v.to_string()))).collect();
    let path = tmp().join(format!("nan-{name}"));
    ssgd::weights::save(&path, &tensors, Some(meta)).unwrap();
    path.to_str().unwrap().to_string()
}

/// Non-finite network outputs end the call with an error naming the stage and the tensor, and no
/// output: never a grasp whose angle or quality is `null`.
#[test]
fn nan_weights_are_an_error_naming_the_stage() {
    fails(&["--grasp-weights", &poisoned("grasp_net_trained.safetensors")], "grasp network: ");
    fails(&["--seg-weights", &poisoned("seg_small.safetensors")], "segmentation: ");
}

/// RGB-D segmentation weights (`"input": "rgbd"`): `detect` feeds them the frame's depth;
/// `segment` needs `--depth` for them and says so, writing nothing, when it is missing.
#[test]
fn rgbd_segmentation_weights_read_the_depth() {
    let rgbd = model("seg_small_rgbd.safetensors");
    let out = tmp().join("detect-rgbd.json");
    let mut a = args(&["--backend", "cpu", "--json", out.to_str().unwrap()]);
    let i = a.iter().position(|x| x == "--seg-weights").unwrap();
    a[i + 1] = rgbd.clone();
    let o = ssgd(&a);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert!(v["grasps"].as_array().is_some_and(|g| !g.is_empty()), "{v}");
    let out = tmp().join("segment-rgbd.json");
    let seg = |depth: bool| {
        let mut a: Vec<String> = ["segment", "--rgb", &scene("rgb.png"), "--seg-weights", &rgbd, "--backend", "cpu"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        a.extend(["--min-size", "128", "--max-size", "160", "--json", out.to_str().unwrap()].map(String::from));
        if depth {
            a.extend(["--depth".to_string(), scene("depth.png")]);
        }
        ssgd(&a)
    };
    let o = seg(false);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("read RGB-D") && !out.exists(), "{err}");
    let o = seg(true);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert!(v["objects"].as_array().is_some_and(|d| !d.is_empty()), "{v}");
}
