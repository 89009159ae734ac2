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

/// The benchmark's test of what the gripper can hold (`holdable`): the narrowest width seen from
/// above of boxes and cylinders in known poses, against hand-worked values.
#[test]
#[ignore = "needs .venv with pybullet; run by hand as above"]
fn shapes_are_measured_from_above() {
    let check = r#"
import math, pybullet as p
from tools.bench.clutter_bench import holdable, top_down_width
p.connect(p.DIRECT)
def body(kind, orn, **dims):
    col = p.createCollisionShape(kind, **dims)
    return p.createMultiBody(baseMass=0.1, baseCollisionShapeIndex=col, baseOrientation=p.getQuaternionFromEuler(orn))
flat = body(p.GEOM_BOX, [0, 0, 0.5], halfExtents=[0.045, 0.048, 0.015])   # 90 x 96 x 30 mm, lying flat, turned
edge = body(p.GEOM_BOX, [math.pi / 2, 0, 0], halfExtents=[0.045, 0.048, 0.015])   # on its long edge: 30 wide
lying = body(p.GEOM_CYLINDER, [math.pi / 2, 0, 0.3], radius=0.025, height=0.12)   # 50 mm across, lying
standing = body(p.GEOM_CYLINDER, [0, 0, 0], radius=0.04, height=0.05)   # 80 mm across, standing
widths = [top_down_width(b) for b in (flat, edge, lying, standing)]
for w, want in zip(widths, (0.090, 0.030, 0.050, 0.080)):
    assert abs(w - want) < 0.0015, (widths, want)
assert [holdable(b) for b in (flat, edge, lying, standing)] == [False, True, True, False]
print("widths from above (mm):", [round(1000 * w, 1) for w in widths])
"#;
    assert!(python(check), "top_down_width / holdable disagree with the hand-worked widths");
}

/// The benchmark photographs a pile at rest (`settle`): a ball sent rolling over the table is
/// still when `settle` returns, where the fixed half second the benchmark used to wait leaves it
/// moving.
#[test]
#[ignore = "needs .venv with pybullet; run by hand as above"]
fn the_pile_is_at_rest_when_photographed() {
    let check = r#"
import numpy as np, pybullet as p
from tools.bench.clutter_bench import REST_M_S, settle
from tools.scenes.sim_gripper import HZ
p.connect(p.DIRECT)
p.setGravity(0, 0, -9.81)
p.setTimeStep(1.0 / HZ)
table = p.createMultiBody(0, p.createCollisionShape(p.GEOM_PLANE))
p.changeDynamics(table, -1, lateralFriction=0.8)
def rolling_ball():
    b = p.createMultiBody(0.1, p.createCollisionShape(p.GEOM_SPHERE, radius=0.03), basePosition=[0, 0, 0.03])
    p.changeDynamics(b, -1, rollingFriction=0.001, lateralFriction=1.0)
    p.resetBaseVelocity(b, [0.4, 0, 0], [0, 0.4 / 0.03, 0])
    return b
early = rolling_ball()
for _ in range(HZ // 2):
    p.stepSimulation()
speed = np.linalg.norm(p.getBaseVelocity(early)[0])
assert speed > REST_M_S, f"after a fixed 0.5 s the ball rolls at {speed} m/s"
p.removeBody(early)
ball = rolling_ball()
moving = settle([ball])
speed = np.linalg.norm(p.getBaseVelocity(ball)[0])
assert not moving and speed <= REST_M_S, (moving, speed)
print(f"at rest after settle: {speed:.4f} m/s")
"#;
    assert!(python(check), "settle returned while the ball was still rolling");
}

/// Runs a script with the tools' Python environment from the repository root; whether it passed.
fn python(script: &str) -> bool {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    Command::new(root.join(".venv/bin/python")).current_dir(root).args(["-c", script]).status().unwrap().success()
}

/// The benchmark's failure causes (`failure_cause`) on hand-made trial logs: an opening asked past
/// the stroke is made at the stroke, so it is `too_wide` only where the fingers landed on the
/// object or never closed; otherwise the causes of any grasp.
#[test]
#[ignore = "needs .venv with pybullet; run by hand as above"]
fn failure_causes_follow_the_pads() {
    let check = r#"
from tools.bench.clutter_bench import failure_cause
T = 7
def cause(w_open, gap, stopped=0.004, closed_on=(T,), target=T):
    return failure_cause({"w_open": w_open, "w_close": 0.4 * w_open}, target,
                         {"closed_on": list(closed_on), "stopped_above_m": stopped, "gap_m": gap})
assert cause(0.10, 0.060) == "slipped"          # past the stroke, squeezed at 60 mm: it slipped
assert cause(0.10, 0.085) == "too_wide"         # past the stroke, the pads never closed
assert cause(0.10, 0.060, stopped=0.02) == "too_wide"   # past the stroke, landed on the object
assert cause(0.06, 0.060, stopped=0.02) == "landed_on"  # within the stroke, landed on it
assert cause(0.06, 0.025) == "not_squeezed"     # closed to w_close (24 mm) on nothing firm
assert cause(0.06, 0.040) == "slipped"
assert cause(0.06, 0.040, closed_on=()) == "missed_target"
assert cause(0.06, 0.040, target=None) == "off_object"
print("failure causes as stated")
"#;
    assert!(python(check), "failure_cause disagrees with the hand-worked trials");
}
