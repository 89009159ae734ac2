#!/usr/bin/env python3
"""Simulated clutter-clearing grasp benchmark on pybullet, following SS-GD's protocol.

Light stacking: 10 scenes of 10 objects; heavy stacking: 5 scenes of 19 objects dropped into a
tighter pile. Objects and table colours come from the generator's held-out test split
(tools/scenes/gen_scenes.py: random_urdfs 900-999, held-out YCB models, bluish tables), so nothing here
was seen in training. Each round waits until the pile is at rest (every body under 5 mm/s and 0.1 rad/s, at most 5 s: a robot's
camera photographs a pile at rest, since 2026-12-21; before, a fixed 0.5 s), renders it from the fixed RGB-D camera (640 x 480,
fx = fy = 615, RealSense-like depth noise; straight down from 0.7 m, or --camera-elevation degrees
above the table at --camera-distance from the pile, through its T_robot_camera), asks the method
for a grasp, and executes it with a simulated parallel-jaw gripper (Robotiq 2F-85-like: 85 mm
stroke, force-limited fingers): ssgd's full robot-frame pose (position and orientation: in along
its approach, sim_gripper.execute_pose; `--vertical-trial`: the trial of before 2026-12-24, from
above at the point and yaw, 2 cm under its surface, with --approach camera), GR-ConvNet's point and
yaw from above; open to w_open, close no further than w_close, lift 15 cm, hold 1 s.
A grasp succeeds when an object is still between the fingers after the hold; it is removed. A
scene ends when it is cleared or after 3 consecutive failures (or 2 x objects + 5 rounds).
Objects that came to rest outside the workspace, and shapes no top-down grasp can hold where they
lie (a box or cylinder whose every width seen from above is past the stroke less the labels' 2 x 5
mm clearance: the paper's piles are of objects its gripper can hold), leave the world after the
drop; `--keep-unholdable` keeps the latter, as the benchmark did before 2026-12-21. The bodies the
simulator has not brought to rest by the first image (meshes that push each other apart for ever)
are counted in the results (`restless`).

Methods (all through the ssgd CLI, CPU backend); each executes the first grasp of its ranking
that the gripper can open (`first_that_fits`):
  ssgd        `ssgd detect` (segmentation + SS-GD on every object), highest object first
  ssgd_no_se  the same with the SS-GD net trained without SE blocks (--no-se weights)
  ssgd_rgbd   the same with the SS-GD net trained on RGB-D instead of Mask-D (--rgbd weights)
  grconvnet   `ssgd grasp` with the official GR-ConvNet checkpoint on the whole image, its 10
              best peaks by quality

Reports the grasp success rate SR = SG / (SG + FG) over executed grasps, with its 95 % Wilson interval, (rounds where the method
proposed no grasp are counted apart, `no_grasp`, and as failures in `sr_all_rounds`; they count
towards the 3 consecutive failures) and the percentage of objects cleared, per scene and in total, and the mean time per grasp decision (the ssgd run's own inference time, and
the wall time of the call), and each failure's cause: `no_grasp`; `off_object` (the camera sees no object
at the grasp point); `missed_target` (the closed fingers touch nothing of the object at the grasp
point); `too_wide` (an object wider than the stroke across the grasp: asked to open past the
stroke, the fingers landed on it or never closed on it; an opening asked past the stroke is made
at the stroke and is no cause by itself); `landed_on` (on the way down the fingers landed on
something and stopped over 1 cm high: an opening too narrow); `not_squeezed` (they touched the
object but closed to w_close without squeezing it: a closing width too wide for it); `slipped`
(they squeezed it, it did not stay). Each round's log (`results.json`) gives the openings, the
pads' gap once closed, and `com_mm`: the target's centre of mass from the grasp point in the
gripper's frame (along the closing axis, across it, along the approach).
Seeded: the same seed gives the same scenes for every method. The scene does not change after a
failed grasp that left the object where it was, and every method is deterministic on it, so a
failure repeats until the scene ends; `--skip-failed` runs a robot that moves on instead, and
`--min-quality Q` one that takes grasps of predicted quality below Q only when nothing else is left.

Usage: .venv/bin/python -m tools.bench.clutter_bench --methods ssgd grconvnet [--light 10] [--heavy 5]
       [--camera-elevation 45] [--camera-distance 0.7] [--approach table|camera] [--vertical-trial]
       [--out data/clutter] [--ssgd target/release/ssgd] [--grasp-weights W] [--seg-weights W]
       [--no-se-weights W] [--rgbd-weights W]
       [--skip-failed] [--min-quality Q] [--max-width M] [--keep-unholdable] [--gui]
"""
import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pybullet as p
from PIL import Image

from tools import paths
from tools.scenes import gen_scenes, grasp_labels
from tools.scenes.sim_gripper import HZ, STROKE, Gripper, execute, execute_pose, pose_axes

W, H, F = gen_scenes.W, gen_scenes.H, gen_scenes.F
CAM_HEIGHT = 0.70
NEAR, FAR = 0.05, 3.0
GRCONVNET = os.path.join(paths.SHARED, "grconvnet", "grconvnet3-cornell-rgbd-ch16.safetensors")


class Camera:
    """The fixed RGB-D camera: `distance` metres from the pile's centre (the world origin on the
    table), `elevation` degrees above the table (90: straight down, as the benchmark had it
    before 2026-12-24), on the side of -y, looking at the origin; image up is away from the
    robot's -y side. `T` is T_robot_camera (OpenCV optical axes: x right, y down, z forward)."""

    def __init__(self, elevation=90.0, distance=CAM_HEIGHT):
        e = math.radians(elevation)
        forward = np.array([0.0, math.cos(e), -math.sin(e)])
        up = np.array([0.0, math.sin(e), math.cos(e)])
        self.eye = -forward * distance
        x = np.cross(-up, forward)
        self.T = np.eye(4)
        self.T[:3, :3] = np.column_stack([x, -up, forward])
        self.T[:3, 3] = self.eye
        self.view = p.computeViewMatrix(self.eye.tolist(), [0, 0, 0], up.tolist())
        self.proj = p.computeProjectionMatrixFOV(math.degrees(2 * math.atan(H / 2 / F)), W / H, NEAR, FAR)

    def files(self, out):
        """camera.json and extrinsic.json of this camera."""
        json.dump({"fx": F, "fy": F, "cx": (W - 1) / 2, "cy": (H - 1) / 2, "width": W, "height": H}, open(os.path.join(out, "camera.json"), "w"))
        json.dump({"T_robot_camera": self.T.tolist()}, open(os.path.join(out, "extrinsic.json"), "w"))

    def deproject(self, u, v, z):
        """Camera pixel (u, v) at depth z to the world frame."""
        xc, yc = (u - (W - 1) / 2) * z / F, (v - (H - 1) / 2) * z / F
        return self.T[:3, :3] @ np.array([xc, yc, z]) + self.T[:3, 3]

    def direction(self, d):
        """A camera-frame direction in the world frame."""
        return self.T[:3, :3] @ np.asarray(d, np.float64)


def render(rng, out, cam):
    _, _, rgba, zbuf, _ = p.getCameraImage(W, H, cam.view, cam.proj, renderer=p.ER_TINY_RENDERER, lightDirection=[0.4, 0.3, 2.0], shadow=1)
    rgb = np.asarray(rgba, np.uint8).reshape(H, W, 4)[..., :3]
    zbuf = np.asarray(zbuf, np.float64).reshape(H, W)
    depth = FAR * NEAR / (FAR - (FAR - NEAR) * zbuf)
    noisy = gen_scenes.realsense_noise(depth, rng)
    Image.fromarray(rgb).save(os.path.join(out, "rgb.png"))
    Image.fromarray(np.clip(np.round(noisy * 1000), 0, 65535).astype(np.uint16)).save(os.path.join(out, "depth.png"))
    return depth


def build_scene(seed, n, spread, keep_unholdable=False):
    rng = np.random.default_rng(seed)
    gen_scenes.reset_world()
    p.setTimeStep(1.0 / HZ)
    plane = gen_scenes.table(rng, "test")
    p.changeDynamics(plane, -1, lateralFriction=0.8)
    bodies = gen_scenes.drop_pile(rng, "test", n, (spread, spread * 0.8), top=0.3, ycb_prob=0.3, steps_each=40, steps_after=300,
                                  prepare=lambda b: p.changeDynamics(b, -1, lateralFriction=1.0, rollingFriction=0.001, spinningFriction=0.001))
    # The pile is photographed at rest, as a robot's camera sees it: a drill still sliding off
    # another object when the image is taken is elsewhere when the gripper arrives.
    moving = settle(bodies)
    # Objects that came to rest outside the workspace leave the world: in view they would be
    # grasped first (the pile's highest) and count as failures, since they are not in the pile.
    # So do shapes that no top-down grasp of the gripper can hold where they came to rest (a box
    # lying with every width seen from above past the stroke): the paper's piles are of objects
    # its gripper can hold, and every method fails on these alike.
    unholdable = [b for b in bodies if in_workspace(b) and not (keep_unholdable or holdable(b))]
    leaving = [b for b in bodies if not in_workspace(b)] + unholdable
    for b in leaving:
        p.removeBody(b)
    kept = [b for b in bodies if b not in leaving]
    if leaving:
        moving = settle(kept)
    return kept, rng, len(unholdable), len([b for b in moving if b in kept])


REST_M_S = 0.005       # a body moving slower than this (m/s) ...
REST_RAD_S = 0.1       # ... and turning slower than this (rad/s) is at rest
SETTLE_MIN_S = 0.5     # the shortest wait (the benchmark's fixed wait before 2026-12-21)
SETTLE_MAX_S = 5.0     # the longest the pile is left to come to rest


def settle(bodies):
    """Steps the world for at least SETTLE_MIN_S seconds and then until every body is at rest,
    for at most SETTLE_MAX_S seconds; returns the bodies still moving then (none when at rest)."""
    steps, chunk = 0, HZ // 20
    while True:
        for _ in range(chunk):
            p.stepSimulation()
        steps += chunk
        moving = [b for b in bodies if any(np.linalg.norm(v) > lim for v, lim in zip(p.getBaseVelocity(b), (REST_M_S, REST_RAD_S)))]
        if steps >= SETTLE_MIN_S * HZ and not moving or steps >= SETTLE_MAX_S * HZ:
            return moving


def top_down_width(b):
    """The narrowest width of primitive body `b` seen from above, metres (the least extent of its
    outline over the horizontal directions, a parallel-jaw gripper's smallest opening onto it from
    above); None for a mesh model, whose executed labels hold it in a stable pose."""
    kind, dims = p.getCollisionShapeData(b, -1)[0][2:4]
    if kind == p.GEOM_SPHERE:
        return 2 * dims[0]
    if kind == p.GEOM_BOX:
        pts = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * np.array(dims) / 2
    elif kind == p.GEOM_CYLINDER:
        a = np.linspace(0, 2 * np.pi, 64, endpoint=False)
        rim = np.stack([dims[1] * np.cos(a), dims[1] * np.sin(a)], 1)
        pts = np.concatenate([np.column_stack([rim, np.full(64, z)]) for z in (-dims[0] / 2, dims[0] / 2)])
    else:
        return None
    rot = np.array(p.getMatrixFromQuaternion(p.getBasePositionAndOrientation(b)[1])).reshape(3, 3)
    xy = (pts @ rot.T)[:, :2]
    dirs = np.linspace(0, np.pi, 180, endpoint=False)
    extents = xy @ np.stack([np.cos(dirs), np.sin(dirs)])
    return float((extents.max(0) - extents.min(0)).min())


def holdable(b):
    """Whether some top-down grasp of the gripper could hold body `b` where it lies: its narrowest
    width from above leaves the label generator's clearance within the stroke (an object wider
    than that gets no candidate there either)."""
    w = top_down_width(b)
    return w is None or w <= STROKE - 2 * grasp_labels.MARGIN


def in_workspace(b):
    pos = p.getBasePositionAndOrientation(b)[0]
    return abs(pos[0]) < 0.3 and abs(pos[1]) < 0.24 and pos[2] > -0.05


def first_that_fits(grasps, width_m, deferred=lambda g: False):
    """The robot's choice from a ranked list (SS-GD: highest object first; GR-ConvNet: best
    quality first): the first grasp whose opening the gripper can make (the labels open 1.2 x
    the object, so up to 1.2 x the stroke), else the first; `deferred` grasps (near a failure
    with --skip-failed, below --min-quality) come into question only when every grasp is."""
    grasps = [g for g in grasps if not deferred(g)] or grasps
    return next((g for g in grasps if width_m(g) <= 1.2 * STROKE), grasps[0])


SKIP_RADIUS_M = 0.02


def near(xyz, points):
    """Whether world point `xyz` lies within SKIP_RADIUS_M (horizontally) of one of `points`."""
    return any(math.hypot(xyz[0] - q[0], xyz[1] - q[1]) < SKIP_RADIUS_M for q in points)


def deferred(args, xyz, quality, failed):
    """Whether the robot leaves a grasp at world point `xyz` for last: near a point that failed
    (`failed` stays empty without --skip-failed) or of predicted quality below --min-quality."""
    return near(xyz, failed) or quality < args.min_quality


def grasp_weights(args, method):
    """The grasp weights file a method runs with (None: the shipped SS-GD net)."""
    return {"ssgd": args.grasp_weights, "ssgd_no_se": args.no_se_weights, "ssgd_rgbd": args.rgbd_weights,
            "grconvnet": args.grconvnet_weights}.get(method)


def ssgd_pose(args, method, out, failed):
    cmd = [args.ssgd, "detect", "--backend", "cpu", "--rgb", f"{out}/rgb.png", "--depth", f"{out}/depth.png",
           "--camera", f"{out}/camera.json", "--extrinsic", f"{out}/extrinsic.json", "--json", f"{out}/result.json",
           "--approach", "camera" if args.vertical_trial else args.approach]
    if args.seg_weights:
        cmd += ["--seg-weights", args.seg_weights]
    if args.max_width:
        cmd += ["--max-width", str(args.max_width)]
    weights = grasp_weights(args, method)
    if weights:
        cmd += ["--grasp-weights", weights]
    t = time.time()
    subprocess.run(cmd, check=True, capture_output=True)
    wall = time.time() - t
    r = json.load(open(f"{out}/result.json"))
    if not r["grasps"]:
        return None, r["timings_ms"]["total"], wall
    g = first_that_fits(r["grasps"], lambda g: g["width_open_m"],
                        lambda g: deferred(args, g["robot_xyz_m"], g["quality"], failed))
    return ({"xyz": g["robot_xyz_m"], "yaw": g["robot_yaw_rad"], "w_open": g["width_open_m"], "w_close": g["width_close_m"],
             "quality": g["quality"], "quaternion_xyzw": g["pose"]["robot"]["quaternion_xyzw"]}, r["timings_ms"]["total"], wall)


def grconvnet_pose(args, out, depth, failed, cam):
    cmd = [args.ssgd, "grasp", "--backend", "cpu", "--rgb", f"{out}/rgb.png", "--depth", f"{out}/depth.png",
           "--grasp-weights", grasp_weights(args, "grconvnet"), "--max-grasps", "10", "--json", f"{out}/result.json"]
    t = time.time()
    subprocess.run(cmd, check=True, capture_output=True)
    wall = time.time() - t
    r = json.load(open(f"{out}/result.json"))
    total = sum(r["timings_ms"].values())
    if not r["grasps"]:
        return None, total, wall
    d = np.asarray(Image.open(f"{out}/depth.png"), np.float64) / 1000.0

    def z_at_peak(g):
        z = d[int(g["pixel"]["y"]), int(g["pixel"]["x"])]
        return z if z > 0 else float(np.linalg.norm(cam.eye))
    g = first_that_fits(r["grasps"], lambda g: g["width_open_px"] * z_at_peak(g) / F,
                        lambda g: deferred(args, cam.deproject(g["pixel"]["x"], g["pixel"]["y"], z_at_peak(g)), g["quality"], failed))
    u, v = g["pixel"]["x"], g["pixel"]["y"]
    # The robot side of the baseline: median depth of the noisy map around the peak.
    win = d[max(0, int(v) - 2):int(v) + 3, max(0, int(u) - 2):int(u) + 3]
    win = win[win > 0]
    z = float(np.median(win)) if win.size else float(depth[int(v), int(u)])
    xyz = cam.deproject(u, v, z)
    a = g["angle_rad"]
    # The image opening axis (cos a, -sin a) carried into the world, its yaw about the vertical
    # (the baseline is executed straight down, at the point it sees).
    axis = cam.direction([math.cos(a), -math.sin(a), 0.0])
    yaw = math.atan2(axis[1], axis[0])
    yaw = (yaw + math.pi / 2) % math.pi - math.pi / 2
    m_per_px = z / F
    return ({"xyz": list(xyz), "yaw": yaw, "w_open": g["width_open_px"] * m_per_px, "w_close": g["width_close_px"] * m_per_px,
             "quality": g["quality"]}, total, wall)


def aimed_at(pose, bodies, cam):
    """The body the camera sees at the grasp point (a ray from the camera through it, 5 cm past):
    the object the grasp is meant for, or None when the point lies on the table."""
    eye = cam.eye
    point = np.asarray(pose["xyz"], np.float64)
    ray = point - eye
    hit = p.rayTest(eye.tolist(), (point + 0.05 * ray / max(np.linalg.norm(ray), 1e-9)).tolist())[0][0]
    return hit if hit in bodies else None


LANDED_M = 0.01     # the palm stopped this far above the grasp height: the fingers landed on something
SQUEEZE_M = 0.002   # pads within this of w_close once closed: they reached their target, squeezing nothing


def failure_cause(pose, target, log):
    """Why an executed grasp was not held: its centre off every object, fingers that closed on
    nothing of the target, an object wider than the stroke across the grasp (asked to open past
    the stroke, the fingers opened to it and then landed on the object or never closed on it),
    fingers that landed on top of something on the way down (an opening too narrow), fingers that
    touched the target but closed to w_close without squeezing it (a closing width too wide for
    it), or a squeezed target that slipped. An opening asked past the stroke is executed at the
    stroke (`sim_gripper`), so it is not by itself a cause: before 2026-12-25 every such failure
    counted as too_wide, most of them squeezed objects that slipped."""
    if target is None:
        return "off_object"
    if target not in log.get("closed_on", []):
        return "missed_target"
    landed = log.get("stopped_above_m", 0.0) > LANDED_M
    if pose["w_open"] > STROKE and (landed or log.get("gap_m", 0.0) >= STROKE - SQUEEZE_M):
        return "too_wide"
    if landed:
        return "landed_on"
    if log.get("gap_m", 1.0) <= max(min(pose["w_close"], pose["w_open"]), 0.0) + SQUEEZE_M:
        return "not_squeezed"
    return "slipped"


def com_offset_mm(pose, target):
    """Where the target's centre of mass lay from the grasp point before the trial, mm, in the
    gripper's frame: along the closing axis, across it (along the fingers' width) and along the
    approach. pybullet places a body's base frame at its centre of mass."""
    d = np.asarray(p.getBasePositionAndOrientation(target)[0]) - np.asarray(pose["xyz"], np.float64)
    closing, approach = pose_axes(pose)
    return [round(1000 * float(d @ a), 1) for a in (closing, np.cross(approach, closing), approach)]


def model_name(body):
    """The generator's key of a body's model (urdf-NNN, ycb-..., box-...)."""
    return gen_scenes.SOURCES.get(body, (str(body),))[0]


CAUSES = ("no_grasp", "off_object", "too_wide", "missed_target", "landed_on", "not_squeezed", "slipped")


def run_scene(args, method, kind, idx, n, spread, seed):
    out = os.path.join(args.out, method, f"{kind}_{idx:02d}")
    os.makedirs(out, exist_ok=True)
    cam = Camera(args.camera_elevation, args.camera_distance)
    cam.files(out)
    bodies, rng, unholdable, restless = build_scene(seed, n, spread, args.keep_unholdable)
    start = len(bodies)
    grip = Gripper()
    sg = fg = consecutive = 0
    causes = dict.fromkeys(CAUSES, 0)
    failed = []  # with --skip-failed: the points of the failures since the last success
    log_rounds = []
    times, walls = [], []
    rounds = 0
    while bodies and consecutive < 3 and rounds < 2 * start + 5:
        rounds += 1
        depth = render(rng, out, cam)
        if method == "grconvnet":
            pose, ms, wall = grconvnet_pose(args, out, depth, failed, cam)
        else:
            pose, ms, wall = ssgd_pose(args, method, out, failed)
        times.append(ms)
        walls.append(wall)
        target = aimed_at(pose, bodies, cam) if pose else None
        log = {"com_mm": com_offset_mm(pose, target)} if target is not None else {}
        # ssgd's poses are executed in full (6-DoF) unless --vertical-trial; GR-ConvNet's image
        # grasp, a point and a yaw, straight down.
        six_dof = method != "grconvnet" and not args.vertical_trial
        got = (execute_pose if six_dof else execute)(grip, bodies, pose, log) if pose else None
        if got is not None:
            sg += 1
            consecutive = 0
            failed.clear()
            p.removeBody(got)
            bodies.remove(got)
        else:
            fg += 1
            consecutive += 1
            if pose and args.skip_failed:
                failed.append(pose["xyz"])
        settle(bodies)
        for b in [b for b in bodies if not in_workspace(b)]:
            p.removeBody(b)
            bodies.remove(b)
        cause = None if got is not None else "no_grasp" if pose is None else failure_cause(pose, target, log)
        if cause:
            causes[cause] += 1
        outcome = f"failure: {cause}" if cause else "success"
        log_rounds.append({"outcome": cause or "success", "target": model_name(target) if target is not None else None,
                           "closed_on": [model_name(b) for b in log.get("closed_on", [])],
                           **({"w_open_mm": round(1000 * pose["w_open"], 1), "w_close_mm": round(1000 * pose["w_close"], 1),
                              "stopped_above_mm": round(1000 * log["stopped_above_m"], 1), "gap_mm": round(1000 * log["gap_m"], 1),
                              "quality": round(pose["quality"], 3)} if pose else {}),
                           **({"com_mm": log["com_mm"]} if "com_mm" in log else {})})
        print(f"  {method} {kind} {idx}: round {rounds} {outcome} ({len(bodies)} left)", file=sys.stderr, flush=True)
    return {"scene": f"{kind}_{idx:02d}", "objects": start, "unholdable_removed": unholdable, "restless": restless, "successes": sg, "failures": fg, "no_grasp": causes["no_grasp"], "cleared": sg,
            "causes": causes, "rounds": log_rounds, "left": len(bodies), "mean_ms": float(np.mean(times)) if times else None, "mean_wall_s": float(np.mean(walls)) if walls else None}


def wilson(k, n, z=1.96):
    """The 95 % Wilson score interval of a success rate k / n, as (low, high)."""
    if n == 0:
        return (0.0, 1.0)
    c = k / n
    mid = (c + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(c * (1 - c) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, mid - half), min(1.0, mid + half))


def summarise(rows):
    sg = sum(r["successes"] for r in rows)
    fg = sum(r["failures"] for r in rows)
    none = sum(r.get("no_grasp", 0) for r in rows)
    objs = sum(r["objects"] for r in rows)
    ms = [r["mean_ms"] for r in rows if r["mean_ms"] is not None]
    # SR over executed grasps; rounds where the method proposed nothing are not grasps (they
    # still count towards the 3 consecutive failures that end a scene).
    return {"sr": sg / max(1, sg + fg - none), "sr_95": wilson(sg, sg + fg - none), "sr_all_rounds": sg / max(1, sg + fg), "cleared": sum(r["cleared"] for r in rows) / max(1, objs),
            "successes": sg, "failures": fg, "no_grasp": none, "objects": objs,
            "causes": {c: sum(r.get("causes", {}).get(c, 0) for r in rows) for c in CAUSES},
            "mean_ms": float(np.mean(ms)) if ms else None}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+", default=["ssgd", "grconvnet", "ssgd_no_se", "ssgd_rgbd"])
    ap.add_argument("--light", type=int, default=10, help="light-stacking scenes (10 objects each)")
    ap.add_argument("--heavy", type=int, default=5, help="heavy-stacking scenes (19 objects each)")
    ap.add_argument("--light-objects", type=int, default=10)
    ap.add_argument("--heavy-objects", type=int, default=19)
    ap.add_argument("--seed", type=int, default=5000)
    ap.add_argument("--out", default="data/clutter")
    ap.add_argument("--ssgd", default="target/release/ssgd")
    ap.add_argument("--grasp-weights", help="grasp weights of the `ssgd` method (default: the shipped SS-GD net)")
    ap.add_argument("--seg-weights", help="segmentation weights of every ssgd method (default: the shipped model)")
    ap.add_argument("--no-se-weights", default="weights/ablations/ssgd_grasp_no_se.safetensors")
    ap.add_argument("--rgbd-weights", default="weights/ablations/ssgd_grasp_rgbd.safetensors")
    ap.add_argument("--grconvnet-weights", default=GRCONVNET)
    ap.add_argument("--skip-failed", action="store_true",
                    help="a robot that does not repeat a failure: after a failed grasp, grasps within "
                         f"{100 * SKIP_RADIUS_M:g} cm of a point that failed since the last success are taken only when nothing else is left (the paper's protocol repeats them: off by default)")
    ap.add_argument("--min-quality", type=float, default=0.0,
                    help="a robot that passes over weak grasps: grasps of predicted quality below this are taken only when "
                         "every grasp is (0: none passed over, the paper's protocol)")
    ap.add_argument("--max-width", type=float,
                    help="tell the ssgd methods the gripper's largest opening (`ssgd detect --max-width`; 0.085, the stroke): "
                         "wider openings are narrowed to it where the object fits, else dropped; default: not told")
    ap.add_argument("--keep-unholdable", action="store_true",
                    help="leave in the pile the shapes no top-down grasp can hold where they lie (every width from above past "
                         "the stroke less 2 x 5 mm), as the benchmark did before 2026-12-21; by default they leave the world "
                         "after the drop")
    ap.add_argument("--camera-elevation", type=float, default=90.0,
                    help="the camera's elevation above the table, degrees (90: straight down; 30, 45, 60: an eye-to-hand cell)")
    ap.add_argument("--camera-distance", type=float, default=CAM_HEIGHT, help="the camera's distance from the pile's centre, metres")
    ap.add_argument("--approach", choices=["table", "camera"], default="table",
                    help="the ssgd methods' --approach (default: ssgd's own default, table)")
    ap.add_argument("--vertical-trial", action="store_true",
                    help="the trial of before 2026-12-24 for the ssgd methods: --approach camera, executed straight down "
                         "at the grasp point and yaw, 2 cm under the point's surface; by default the full pose ssgd returns")
    ap.add_argument("--gui", action="store_true")
    args = ap.parse_args()
    for method in args.methods:
        weights = grasp_weights(args, method)
        if weights and not os.path.isfile(weights):
            hint = " (bash tools/archived_weights.sh restores it)" if weights.startswith("weights/") else ""
            ap.error(f"--methods {method} needs {weights}, which is not there{hint}")
    if not os.path.isfile(args.ssgd):
        ap.error(f"{args.ssgd} is not there (cargo build --release)")
    p.connect(p.GUI if args.gui else p.DIRECT)
    results = {}
    for method in args.methods:
        rows = {"light": [], "heavy": []}
        for kind, count, n, spread, base in (("light", args.light, args.light_objects, 0.12, 0), ("heavy", args.heavy, args.heavy_objects, 0.07, 100)):
            for i in range(count):
                rows[kind].append(run_scene(args, method, kind, i, n, spread, args.seed + base + i))
                r = rows[kind][-1]
                print(f"{method} {r['scene']}: {r['successes']} / {r['successes'] + r['failures']} grasps, {r['cleared']} / {r['objects']} cleared", flush=True)
        results[method] = {**{k: {"scenes": v, "total": summarise(v)} for k, v in rows.items()}, "skip_failed": args.skip_failed, "keep_unholdable": args.keep_unholdable,
                           "camera_elevation": args.camera_elevation, "camera_distance": args.camera_distance,
                           "approach": None if method == "grconvnet" else "camera" if args.vertical_trial else args.approach,
                           "trial": "vertical" if method == "grconvnet" or args.vertical_trial else "6dof",
                           "max_width": args.max_width,
                           "min_quality": args.min_quality}
        os.makedirs(args.out, exist_ok=True)
        json.dump(results, open(os.path.join(args.out, "results.json"), "w"), indent=1)
    print(f"\n{'method':<12}{'light SR (95 %)':>24}{'heavy SR (95 %)':>24}{'light clr':>11}{'heavy clr':>11}{'no grasp':>10}{'ms/decision':>13}")
    for m, r in results.items():
        l, h = r["light"]["total"], r["heavy"]["total"]
        ms = [x for x in (l["mean_ms"], h["mean_ms"]) if x is not None]
        fmt = lambda v: f"{100 * v:.1f} %"  # noqa: E731
        sr = lambda t: (f"{100 * t['sr']:.1f} ({100 * t['sr_95'][0]:.0f}-{100 * t['sr_95'][1]:.0f}) %"  # noqa: E731
                        if t["successes"] + t["failures"] > t["no_grasp"] else "-")
        print(f"{m:<12}{sr(l):>24}{sr(h):>24}{fmt(l['cleared']):>11}{fmt(h['cleared']):>11}"
              f"{l['no_grasp'] + h['no_grasp']:>10}{(np.mean(ms) if ms else float('nan')):>13.0f}")
    print(f"\nfailures by cause (light + heavy): {', '.join(CAUSES)}")
    for m, r in results.items():
        print(f"{m:<12}" + "".join(f"{r['light']['total']['causes'][c] + r['heavy']['total']['causes'][c]:>15}" for c in CAUSES))
    print(f"results: {os.path.join(args.out, 'results.json')}")


if __name__ == "__main__":
    main()
