//! The simulated clutter-clearing benchmark (`tools/bench/clutter_bench.py`) end to end on one small
//! scene, through the release binary. It needs the tools' Python environment with pybullet, so
//! it is not part of CI; run it by hand:
//! `cargo test --release --test clutter_bench -- --ignored --nocapture`.

use std::path::Path;
use std::process::Command;

#[test]
#[ignore = "needs .venv with pybullet (python3 -m venv .venv && .venv/bin/pip install -r tools/requirements.txt); run by hand"]
fn clutter_bench_clears_a_small_scene() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let python = root.join(".venv/bin/python");
    assert!(python.exists(), "{} is missing: create the tools' environment first", python.display());
    let out = std::env::temp_dir().join(format!("ssgd-clutter-{}", std::process::id()));
    let status = Command::new(&python)
        .current_dir(root)
        .args([
            "-m",
            "tools.bench.clutter_bench",
            "--methods",
            "ssgd",
            "grconvnet",
            "--light",
            "1",
            "--heavy",
            "0",
            "--light-objects",
            "4",
            "--ssgd",
        ])
        .arg(env!("CARGO_BIN_EXE_ssgd"))
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success(), "tools/bench/clutter_bench.py failed");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    for method in ["ssgd", "grconvnet"] {
        let t = &r[method]["light"]["total"];
        let attempts = t["successes"].as_u64().unwrap() + t["failures"].as_u64().unwrap();
        println!(
            "{method}: {} / {attempts} grasps held, {:.0} % cleared",
            t["successes"],
            100.0 * t["cleared"].as_f64().unwrap()
        );
        assert!(attempts >= 1, "{method} attempted no grasp");
        let causes: u64 = t["causes"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
        assert_eq!(causes, t["failures"].as_u64().unwrap(), "{method}: every failure has one cause");
        assert!(t["sr"].as_f64().unwrap() >= 0.0 && t["sr"].as_f64().unwrap() <= 1.0);
    }
    assert!(r["ssgd"]["light"]["total"]["successes"].as_u64().unwrap() >= 1, "SS-GD held no object of the pile");
    std::fs::remove_dir_all(&out).ok();
}
