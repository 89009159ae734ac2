#!/usr/bin/env python3
"""Synthetic cluttered-scene generator on pybullet (headless: TinyRenderer, or EGL for --style real).

Objects from ../shared/ycb (collision mesh as the visual where the visual mesh is missing),
pybullet_data's random_urdfs and primitive shapes are dropped into piles of 1 to 20 objects on a
table or in a tray and rendered from a top-down RGB-D camera (640 x 480, fx = fy = 615 as a
RealSense D435, height and tilt randomised), with randomised colours, backgrounds (plain,
textured, or a wrinkled cloth-like sheet), lighting, and RealSense-like depth noise and holes.
Each scene folder gets rgb.png, depth.png (uint16 mm, 0 = hole), mask.png (uint16 instance ids,
0 = background), camera.json and grasps.json (one antipodal grasp rectangle per visible object,
from its mask: tools/ref/grasp_targets.py), the same rectangles in the Cornell format
(grasps_cpos.txt: four "x y" corner lines each; with --check-grasps, rectangles the simulated
gripper failed with go to grasps_cneg.txt), and the dataset gets annotations.json in COCO format
(uncompressed RLE masks). `--check-grasps` executes every label with the simulated parallel-jaw
gripper (tools/scenes/sim_gripper.py: approach, close, lift 15 cm, hold 1 s) and records the outcome as
"sim_success" in grasps.json. `--grasp-labels DIR` adds each object's executed grasp labels
(tools/scenes/grasp_labels.py's cache, DIR/SPLIT/<model>.json): its model's successful grasps from
the nearest stable pose, moved through the object's pose (tools/scenes/grasp_poses.py), less those
whose open fingers or palm would touch a neighbour or the table and those whose centre is hidden,
as image rectangles in grasps.json ("executed": a list, or null where the model has no labels or
the object rests tilted > 20 degrees from every labelled pose) and in grasps_executed_cpos.txt;
`--labelled-only` draws only the random_urdfs that have labels.

The `test` split holds out objects (random_urdfs 900-999, three YCB models) and table colours.

`--style real` (the default style `top` is the above) renders scenes like a RealSense D435 on a
person or robot looking at a table (tools/scenes/real_world.py): an oblique camera (elevation 30-90
degrees, 0.4-1.5 m from the pile, roll up to 10 degrees, fx = fy in 600-630 px, principal point
near the centre; camera.json has the values), a finite table on legs with a photographic top
(mostly wood grain) standing on a textured floor, sometimes walls, chairs, a second table, boxes
and cables around it, and 1-15 objects on the table top, sparse or in a heap; only those are
labelled (tools/scenes/real_objects.py: textured YCB models, random_urdfs and primitives in colours,
photographs or printed-packaging patterns; tools/scenes/real_textures.py: the committed textures,
tools/scenes/assets/SOURCES.md, with a fifth held out for the test split's tables). It renders with
pybullet's EGL plugin and ER_BULLET_HARDWARE_OPENGL (OpenGL through Mesa's llvmpipe on a CPU, one
thread: shadow map, specular highlights, random light direction), then adds D435-like depth
errors and colour-camera effects (tools/scenes/real_sensor.py). --min/--max-objects, --tray-prob,
--cloth-prob, --table-colours, --check-grasps and --grasp-labels belong to the top style;
`--touch-prob` (arrangements pushed together, a small object laid in a bowl, mug or plate),
`--thin-prob` (pens, markers, books and phones lying flat) and `--stack-prob` (objects set down on
others, stacks two and three high) to the real style, off by default so
that earlier seeds give the same scenes.

Scene folders appear complete or not at all, and annotations.json is rewritten every 20 scenes,
so the folder of a run still going is usable. provenance.json records the command, the tools'
commit and the package versions (tools/provenance.py): the same seed gives the same scenes only
with the same generator and packages.

Usage: .venv/bin/python -m tools.scenes.gen_scenes --out data/train --count 200 --split train --seed 0
       [--check-grasps] [--tray-prob 0.3] [--cloth-prob 0.3] [--grasp-labels data/grasp_labels]
       .venv/bin/python -m tools.scenes.gen_scenes --style real --out data/real_train --count 400 --split train --seed 7000
       [--touch-prob 0.5] [--thin-prob 0.15] [--stack-prob 0.5]
"""
import argparse
import json
import math
import os
import pkgutil
import re
import shutil
import sys
import tempfile
import time

import numpy as np
import pybullet as p
import pybullet_data
from PIL import Image

from tools import paths, provenance
from tools.ref.grasp_targets import grasp_rectangle, rect_corners
from tools.scenes.sim_gripper import Gripper, execute
from tools.scenes import grasp_poses
from tools.scenes import real_meshes
from tools.scenes import real_objects
from tools.scenes import real_sensor
from tools.scenes import real_textures
from tools.scenes import real_world

YCB = os.path.join(paths.SHARED, "ycb")
W, H, F = 640, 480, 615.0
HELD_OUT_YCB = {"YcbPear", "YcbScissors", "YcbPowerDrill"}


def ycb_models(split):
    if not os.path.isdir(YCB):
        return []
    names = sorted(d for d in os.listdir(YCB) if os.path.isdir(os.path.join(YCB, d)))
    return [n for n in names if (n in HELD_OUT_YCB) == (split == "test")]


# The labelled model each body of the current top-style scene was made from, for its executed grasp
# labels (--grasp-labels): body id -> (label cache key, per-axis scale, body_rot), as
# grasp_poses.world_grasps takes them. scene() clears it with the simulation.
SOURCES = {}


def ycb_body(d, pos, orn, visual=-1):
    """A 0.1 kg body of the YCB model in folder `d`: its V-HACD collision mesh, its centre of mass
    where the model's URDF puts it (its `<inertial><origin xyz>`; the mesh origin of some models,
    such as the chips can's, lies at one end), optionally a visual shape."""
    urdf = open(os.path.join(d, "model.urdf")).read()
    inertial = re.search(r"<inertial>.*?<origin[^>]*xyz=\"([^\"]+)\"", urdf, re.S)
    com = [float(v) for v in inertial.group(1).split()] if inertial else [0.0, 0.0, 0.0]
    col = p.createCollisionShape(p.GEOM_MESH, fileName=os.path.join(d, "collision_vhacd.obj"))
    return p.createMultiBody(baseMass=0.1, baseCollisionShapeIndex=col, baseVisualShapeIndex=visual, basePosition=pos,
                             baseOrientation=orn, baseInertialFramePosition=com)


def load_ycb(name, pos, orn, rng):
    d = os.path.join(YCB, name)
    urdf = open(os.path.join(d, "model.urdf")).read()
    visual = [l.split('filename="')[1].split('"')[0] for l in urdf.splitlines() if "<mesh" in l][0]
    vis_path = os.path.join(d, visual)
    if not os.path.exists(vis_path):
        vis_path = os.path.join(d, "collision_vhacd.obj")
    vis = p.createVisualShape(p.GEOM_MESH, fileName=vis_path, rgbaColor=list(rng.uniform(0.1, 1.0, 3)) + [1])
    body = ycb_body(d, pos, orn, vis)
    SOURCES[body] = (f"ycb-shared-{real_objects.key(name)}", 1.0, None)
    return body


def load_primitive(pos, orn, rng):
    kind = rng.integers(0, 3)
    colour = list(rng.uniform(0.05, 1.0, 3)) + [1]
    if kind == 0:
        half = list(rng.uniform(0.012, 0.05, 3))
        col, vis = p.createCollisionShape(p.GEOM_BOX, halfExtents=half), p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=colour)
        shape, dims = "box", half
    elif kind == 1:
        r, l = rng.uniform(0.015, 0.04), rng.uniform(0.03, 0.12)
        col, vis = p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=l), p.createVisualShape(p.GEOM_CYLINDER, radius=r, length=l, rgbaColor=colour)
        shape, dims = "cylinder", [r, l]
    else:
        r = rng.uniform(0.015, 0.04)
        col, vis = p.createCollisionShape(p.GEOM_SPHERE, radius=r), p.createVisualShape(p.GEOM_SPHERE, radius=r, rgbaColor=colour)
        shape, dims = "sphere", [r]
    body = p.createMultiBody(baseMass=0.1, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis, basePosition=pos, baseOrientation=orn)
    key, body_rot, scale = grasp_poses.primitive_model(shape, dims)
    SOURCES[body] = (key, scale, body_rot)
    return body


# The random_urdfs a scene may draw, per split (--labelled-only narrows them to the labelled ones).
URDF_POOL = {"train": list(range(0, 900)), "test": list(range(900, 1000))}


def load_random_urdf(split, pos, orn, rng):
    pool = URDF_POOL[split]
    i = pool[int(rng.integers(0, len(pool)))]
    path = os.path.join(pybullet_data.getDataPath(), "random_urdfs", f"{i:03d}", f"{i:03d}.urdf")
    scale = float(rng.uniform(0.8, 1.3))
    body = p.loadURDF(path, pos, orn, globalScaling=scale)
    p.changeVisualShape(body, -1, rgbaColor=list(rng.uniform(0.05, 1.0, 3)) + [1])
    SOURCES[body] = (f"urdf-{i:03d}", scale, None)
    return body


def cloth_texture(rng, base):
    """A wrinkled-cloth texture: random folds (sums of oriented sinusoids) shading the colour,
    plus fine weave noise; written to a temporary PNG for pybullet."""
    n = 256
    yy, xx = np.mgrid[:n, :n] / n
    shade = np.zeros((n, n))
    for _ in range(6):
        a, f, ph = rng.uniform(0, np.pi), rng.uniform(2, 9), rng.uniform(0, 2 * np.pi)
        shade += rng.uniform(0.3, 1.0) * np.sin(2 * np.pi * f * (np.cos(a) * xx + np.sin(a) * yy) + ph)
    shade = 0.75 + 0.25 * shade / np.abs(shade).max() + rng.normal(0, 0.03, (n, n))
    img = np.clip(np.asarray(base)[None, None, :] * shade[..., None] * 255, 0, 255).astype(np.uint8)
    path = os.path.join(tempfile.gettempdir(), f"ssgd_cloth_{os.getpid()}.png")
    Image.fromarray(img).save(path)
    return path


def cloth_sheet(rng, base):
    """A cloth-like sheet lying on the table: a heightfield with smooth wrinkles up to ~6 mm."""
    rows = cols = 64
    yy, xx = np.mgrid[:rows, :cols] / rows
    h = np.zeros((rows, cols))
    for _ in range(5):
        a, f, ph = rng.uniform(0, np.pi), rng.uniform(1.5, 6), rng.uniform(0, 2 * np.pi)
        h += np.sin(2 * np.pi * f * (np.cos(a) * xx + np.sin(a) * yy) + ph)
    h = (h - h.min()) / max(np.ptp(h), 1e-6) * 0.006
    shape = p.createCollisionShape(p.GEOM_HEIGHTFIELD, meshScale=[0.9 / rows, 0.9 / cols, 1.0], heightfieldData=h.reshape(-1).tolist(),
                                   numHeightfieldRows=rows, numHeightfieldColumns=cols)
    sheet = p.createMultiBody(0, shape, -1, [0, 0, 0.003])
    tex = p.loadTexture(cloth_texture(rng, base))
    p.changeVisualShape(sheet, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1])
    return sheet


# Held-out table colours of the test split: a bluish box of RGB.
TEST_TABLE = (np.array([0.0, 0.2, 0.5]), np.array([0.3, 0.5, 0.9]))


def table_colour(rng, split, colours):
    """The table colour: from the held-out box for the test split; for training, `warm` (the
    first training set's reds, browns and yellows) or `all` (the whole RGB cube but the held-out
    box)."""
    if split == "test":
        return rng.uniform(*TEST_TABLE)
    if colours == "warm":
        return rng.uniform([0.3, 0.2, 0.05], [0.95, 0.9, 0.5])
    while True:
        c = rng.uniform(0.03, 0.97, 3)
        if not np.all((c >= TEST_TABLE[0]) & (c <= TEST_TABLE[1])):
            return c


def table(rng, split, cloth_prob=0.0, colours="warm"):
    plane = p.loadURDF("plane.urdf")
    base = table_colour(rng, split, colours)
    p.changeVisualShape(plane, -1, rgbaColor=list(base) + [1])
    if cloth_prob > 0 and rng.random() < cloth_prob:
        cloth_sheet(rng, base)
    elif split == "train" and colours == "all" and rng.random() < 0.25:
        # A flat procedural texture (folds and weave noise) on the table itself.
        p.changeVisualShape(plane, -1, textureUniqueId=p.loadTexture(cloth_texture(rng, base)), rgbaColor=[1, 1, 1, 1])
    elif rng.random() < 0.4:
        tex = p.loadTexture(os.path.join(pybullet_data.getDataPath(), str(rng.choice(["checker_blue.png", "checker_grid.jpg"]))))
        p.changeVisualShape(plane, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1])
    return plane


def tray(rng):
    """pybullet_data's tray, scaled to 0.42 m, in a random colour; returns its inner half-extent."""
    body = p.loadURDF(os.path.join(pybullet_data.getDataPath(), "tray", "traybox.urdf"), [0, 0, 0], globalScaling=0.7)
    p.changeVisualShape(body, -1, rgbaColor=list(rng.uniform(0.2, 0.9, 3)) + [1])
    return 0.14


def render(rng):
    height = rng.uniform(0.55, 0.8)
    tilt = np.radians(rng.uniform(-5, 5, 2))
    eye = [height * math.tan(tilt[0]), height * math.tan(tilt[1]), height]
    view = p.computeViewMatrix(eye, [0, 0, 0], [0, 1, 0])
    near, far = 0.05, 3.0
    fov = math.degrees(2 * math.atan(H / 2 / F))
    proj = p.computeProjectionMatrixFOV(fov, W / H, near, far)
    light = list(rng.uniform([-1, -1, 1], [1, 1, 3]))
    _, _, rgba, zbuf, seg = p.getCameraImage(W, H, view, proj, renderer=p.ER_TINY_RENDERER, lightDirection=light,
                                             lightColor=list(rng.uniform(0.8, 1.0, 3)), shadow=1)
    rgb = np.asarray(rgba, np.uint8).reshape(H, W, 4)[..., :3]
    zbuf = np.asarray(zbuf, np.float64).reshape(H, W)
    depth = far * near / (far - (far - near) * zbuf)
    return rgb, depth, np.asarray(seg, np.int64).reshape(H, W), view


def realsense_noise(depth, rng):
    """Axial noise growing with depth, dropped pixels at depth edges and a few blobs."""
    d = depth + rng.normal(0, 1, depth.shape) * (0.001 + 0.0019 * (depth - 0.4) ** 2)
    gy, gx = np.gradient(depth)
    edges = np.hypot(gx, gy) > 0.01
    d[edges & (rng.random(depth.shape) < 0.5)] = 0
    for _ in range(rng.integers(0, 4)):
        cy, cx, r = rng.integers(0, H), rng.integers(0, W), rng.integers(2, 8)
        yy, xx = np.ogrid[:H, :W]
        d[(yy - cy) ** 2 + (xx - cx) ** 2 <= r * r] = 0
    return d


def drop_pile(rng, split, n, spread, top=0.35, ycb_prob=0.35, steps_each=60, steps_after=240, prepare=None):
    """Drops `n` objects one by one from up to `top` m over a `spread` (x, y half-extents) area:
    YCB models with probability `ycb_prob`, random_urdfs up to 0.7, primitives otherwise (models
    of `split`); `prepare(body)` runs on each before it falls. Returns the bodies."""
    ycb = ycb_models(split)
    bodies = []
    for _ in range(n):
        pos = [rng.uniform(-spread[0], spread[0]), rng.uniform(-spread[1], spread[1]), rng.uniform(0.05, top)]
        orn = p.getQuaternionFromEuler(list(rng.uniform(0, 2 * np.pi, 3)))
        r = rng.random()
        if r < ycb_prob and ycb:
            body = load_ycb(ycb[rng.integers(0, len(ycb))], pos, orn, rng)
        elif r < 0.7:
            body = load_random_urdf(split, pos, orn, rng)
        else:
            body = load_primitive(pos, orn, rng)
        if prepare:
            prepare(body)
        bodies.append(body)
        for _ in range(steps_each):
            p.stepSimulation()
    for _ in range(steps_after):
        p.stepSimulation()
    return bodies


def deproject(view, u, v, z):
    """World point of pixel (u, v) at optical depth z for pybullet view matrix `view`."""
    cam = np.array([(u - (W - 1) / 2) * z / F, -(v - (H - 1) / 2) * z / F, -z, 1.0])
    world = np.linalg.inv(np.asarray(view).reshape(4, 4).T) @ cam
    return world[:3]


def world_grasp(view, depth, mask, cx, cy, ang, wo):
    """The image rectangle as a top-down gripper pose: position at the median depth of the mask
    around the centre, yaw of the opening axis, opening width in metres."""
    r = 6
    yy, xx = np.ogrid[:H, :W]
    near = mask & ((yy - cy) ** 2 + (xx - cx) ** 2 <= r * r)
    z = float(np.median(depth[near])) if near.any() else float(np.median(depth[mask]))
    c = deproject(view, cx, cy, z)
    tip = deproject(view, cx + np.cos(ang) * 10, cy - np.sin(ang) * 10, z) - c
    w_open = wo * z / F
    return {"xyz": list(c), "yaw": float(np.arctan2(tip[1], tip[0])), "w_open": w_open, "w_close": 0.4 * w_open}


def check_grasp(grip, state, pose, body, bodies):
    """Executes a label with the simulated gripper, then restores the scene to `state`."""
    got = execute(grip, bodies, pose)
    p.restoreState(state)
    return got == body


def grasp_checker(view, depth, bodies):
    """`check(body, mask, cx, cy, angle, width)` for write_scene: executes one label with a new
    simulated gripper from the scene's current state."""
    grip = Gripper()
    state = p.saveState()

    def check(body, m, cx, cy, ang, wo):
        return check_grasp(grip, state, world_grasp(view, depth, m, cx, cy, ang, wo), body, bodies)
    return check


# Labels are made in a stable pose on a flat table; an object tilted further than this from its
# nearest stable pose rests on something else, and its labels do not apply.
MAX_LABEL_TILT = 20.0


def executed_labeller(view, camera, label_root):
    """`executed(body, mask)` for write_scene: the image rectangles [x, y, angle, opening px, jaw px]
    of the body's executed grasp labels (tools/scenes/grasp_labels.py's cache under `label_root`)
    placed through its pose, less those whose open fingers or palm would touch another body or the
    table and those whose centre is not on the body's visible mask; None when its model has no
    labels or it lies tilted more than MAX_LABEL_TILT degrees from every labelled stable pose."""
    cache = {}
    intr = (camera["fx"], camera["fy"], camera["cx"], camera["cy"])

    def executed(body, mask):
        if body not in SOURCES:
            return None
        key, scale, body_rot = SOURCES[body]
        if key not in cache:
            path = os.path.join(label_root, key + ".json")
            cache[key] = grasp_poses.load_labels(path) if os.path.exists(path) else None
        if cache[key] is None:
            return None
        pos, orn = p.getBasePositionAndOrientation(body)
        grasps, _, tilt = grasp_poses.world_grasps(cache[key], pos, orn, scale, body_rot)
        if tilt is None or tilt > MAX_LABEL_TILT:
            return None
        others = [p.getBodyUniqueId(i) for i in range(p.getNumBodies()) if p.getBodyUniqueId(i) != body]
        rects = []
        for g in grasp_poses.collision_filter(grasps, others):
            r = grasp_poses.project_grasp(g, view, *intr)
            if r is None:
                continue
            u, v = int(round(r[0])), int(round(r[1]))
            if 0 <= u < W and 0 <= v < H and mask[v, u]:
                rects.append([round(x, 3) for x in r])
        return rects
    return executed


def rle(mask):
    """COCO uncompressed RLE (column-major run lengths, starting with zeros)."""
    flat = mask.T.reshape(-1).astype(np.uint8)
    counts, last, run = [], 0, 0
    for v in flat:
        if v != last:
            counts.append(run)
            run, last = 0, v
        run += 1
    counts.append(run)
    return {"counts": [int(c) for c in counts], "size": [int(mask.shape[0]), int(mask.shape[1])]}


def reset_world():
    """An empty simulation (pybullet_data on the search path, gravity) and an empty SOURCES."""
    p.resetSimulation()
    SOURCES.clear()
    p.setAdditionalSearchPath(pybullet_data.getDataPath())
    p.setGravity(0, 0, -9.81)


def scene(idx, args, rng, coco):
    """One top-down scene (the `top` style)."""
    reset_world()
    table(rng, args.split, args.cloth_prob, args.table_colours)
    spread = (0.13, 0.1)
    if args.tray_prob > 0 and rng.random() < args.tray_prob:
        half = tray(rng)
        spread = (half - 0.03, half - 0.03)
    n = int(rng.integers(args.min_objects, args.max_objects + 1))
    bodies = drop_pile(rng, args.split, n, spread)
    rgb, depth, seg, view = render(rng)
    depth_noisy = realsense_noise(depth, rng)
    check = grasp_checker(view, depth, bodies) if args.check_grasps else None
    camera = {"fx": F, "fy": F, "cx": (W - 1) / 2, "cy": (H - 1) / 2, "width": W, "height": H}
    executed = executed_labeller(view, camera, os.path.join(args.grasp_labels, args.split)) if args.grasp_labels else None
    return write_scene(args.out, idx, rgb, depth_noisy, seg, bodies, camera, coco, check, executed)


def scene_real(idx, args, rng, coco, world):
    """One scene of the `real` style (tools/scenes/real_world.py, real_sensor.py)."""
    bodies, cam, light = real_world.build_scene(rng, *world, real_world.Variety(args.touch_prob, args.thin_prob, args.stack_prob), args.sensor)
    rgb, depth, seg = real_world.render(cam, light)
    empty = float((seg < 0).mean())
    if empty > 0.05:
        # Floor and walls fill every view: empty pixels mean the renderer dropped shapes.
        sys.exit(f"scene {idx}: {empty:.0%} of the image shows no body (the EGL renderer dropped shapes); not written")
    depth_noisy = real_sensor.realsense_depth(depth, rgb, cam.fx, rng)
    rgb = real_sensor.augment_rgb(rgb, rng)
    return write_scene(args.out, idx, rgb, depth_noisy, seg, bodies, cam.intrinsics(), coco)


def write_scene(root, idx, rgb, depth_noisy, seg, bodies, camera, coco, check=None, executed=None):
    """Labels the bodies with at least 150 visible pixels (instance ids in `bodies` order, grasp
    rectangles, COCO annotations; `check(body, mask, cx, cy, angle, width)` runs the simulated
    gripper; `executed(body, mask)` gives the executed grasp labels, stored per object as
    "executed" and, in the Cornell format, in grasps_executed_cpos.txt) and writes the scene
    folder, complete or not at all (it is renamed into place). Returns the number of labelled
    objects."""
    name = f"scene_{idx:05d}"
    out = os.path.join(root, f".tmp_{name}")
    os.makedirs(out, exist_ok=True)
    inst = np.zeros(seg.shape, np.uint16)
    grasps = []
    cpos, cneg, epos = [], [], []
    k = 0
    for body in bodies:
        m = seg == body
        if m.sum() < 150:
            continue
        k += 1
        inst[m] = k
        cx, cy, ang, wo, jaw = grasp_rectangle(m)
        ys, xs = np.nonzero(m)
        bbox = [int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)]
        label = {"object": k, "x": cx, "y": cy, "angle_rad": ang, "width_open_px": wo, "jaw_px": jaw}
        ok = True
        if check:
            ok = check(body, m, cx, cy, ang, wo)
            label["sim_success"] = ok
        if executed:
            label["executed"] = executed(body, m)
            for r in label["executed"] or []:
                epos.extend(f"{x:.2f} {y:.2f}" for x, y in rect_corners(*r))
        grasps.append(label)
        (cpos if ok else cneg).extend(f"{x:.2f} {y:.2f}" for x, y in rect_corners(cx, cy, ang, wo, jaw))
        coco["annotations"].append({"id": len(coco["annotations"]) + 1, "image_id": idx, "category_id": 1, "bbox": bbox,
                                    "area": int(m.sum()), "iscrowd": 0, "segmentation": rle(m)})
    coco["images"].append({"id": idx, "file_name": f"{name}/rgb.png", "width": seg.shape[1], "height": seg.shape[0]})
    Image.fromarray(rgb).save(os.path.join(out, "rgb.png"))
    Image.fromarray(np.clip(np.round(depth_noisy * 1000), 0, 65535).astype(np.uint16)).save(os.path.join(out, "depth.png"))
    Image.fromarray(inst).save(os.path.join(out, "mask.png"))
    json.dump(camera, open(os.path.join(out, "camera.json"), "w"))
    json.dump(grasps, open(os.path.join(out, "grasps.json"), "w"), indent=1)
    files = [("grasps_cpos.txt", cpos), ("grasps_cneg.txt", cneg)] + ([("grasps_executed_cpos.txt", epos)] if executed else [])
    for fname, lines in files:
        if lines or fname != "grasps_cneg.txt":
            open(os.path.join(out, fname), "w").write("".join(line + "\n" for line in lines))
    final = os.path.join(root, name)
    shutil.rmtree(final, ignore_errors=True)
    os.rename(out, final)
    return k


def save_coco(coco, root):
    """Writes annotations.json (through a temporary file, so a reader never sees half of it)."""
    tmp = os.path.join(root, ".annotations.json.tmp")
    json.dump(coco, open(tmp, "w"))
    os.replace(tmp, os.path.join(root, "annotations.json"))


# pybullet's EGL renderer never frees a visual shape (removeBody leaves it in the renderer): after
# some 55 scenes it stops drawing new ones, and the scenes come out as a few floating objects
# before an empty background. A fresh connection every REAL_RECONNECT scenes starts it anew.
REAL_RECONNECT = 20


def real_connect():
    """A new pybullet connection with the EGL renderer, warmed up (see real_world.warm_up)."""
    if p.isConnected():
        p.disconnect()
    p.connect(p.DIRECT)
    p.loadPlugin(pkgutil.get_loader("eglRenderer").get_filename(), "_eglRendererPlugin")
    p.setGravity(0, 0, -9.81)
    real_world.warm_up()


def real_setup(args, rng):
    """The `real` style's EGL renderer (one llvmpipe thread on a CPU) and its texture, object and
    mesh sources."""
    os.environ.setdefault("LP_NUM_THREADS", "1")
    real_connect()
    meshes = real_meshes.MeshDir()
    textures = real_textures.Textures(args.split, rng, tempfile.mkdtemp(prefix="ssgd_textures_"))
    return textures, real_objects.Objects(args.split, HELD_OUT_YCB, textures, meshes), meshes


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--count", type=int, default=10)
    ap.add_argument("--split", choices=["train", "test"], default="train")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--min-objects", type=int, default=1)
    ap.add_argument("--max-objects", type=int, default=20)
    ap.add_argument("--tray-prob", type=float, default=0.0, help="probability of a tray under the pile")
    ap.add_argument("--cloth-prob", type=float, default=0.0, help="probability of a wrinkled cloth-like sheet as background")
    ap.add_argument("--table-colours", choices=["warm", "all"], default="all",
                    help="training table colours: all (the RGB cube but the test split's held-out blues) or warm (the first training set's)")
    ap.add_argument("--check-grasps", action="store_true", help="execute every label with the simulated gripper (top style)")
    ap.add_argument("--grasp-labels", default="", metavar="DIR",
                    help="add each object's executed grasp labels from this cache (tools/scenes/grasp_labels.py's --out, "
                         "e.g. data/grasp_labels; top style)")
    ap.add_argument("--labelled-only", action="store_true",
                    help="with --grasp-labels: draw only the random_urdfs that have labels (a training set whose every object "
                         "can carry executed labels; YCB models and primitives are drawn as before)")
    ap.add_argument("--style", choices=["top", "real"], default="top",
                    help="top: the top-down piles; real: oblique views of furnished rooms (see the docstring)")
    ap.add_argument("--touch-prob", type=float, default=0.0,
                    help="real style: share of arrangements whose objects touch, with a small object in an open container "
                         "where one is drawn")
    ap.add_argument("--thin-prob", type=float, default=0.0,
                    help="real style: share of objects that are thin (pens and markers lying down, books, phones)")
    ap.add_argument("--stack-prob", type=float, default=0.0,
                    help="real style: share of an arrangement's objects set down on top of one already there (stacks "
                         "two and three high: a box on a book, a bowl on a box)")
    ap.add_argument("--resolution", default="640x480", metavar="WxH",
                    help="real style: the camera's image size; its focal length scales with the height (a RealSense at "
                         "1280x720 has fx 900-945) unless --focal says otherwise")
    ap.add_argument("--focal", type=float, nargs=2, metavar=("LO", "HI"),
                    help="real style: draw fx = fy from [LO, HI] pixels (e.g. 600 640 for a wide-angle 1280x720 camera)")
    args = ap.parse_args()
    try:
        width, height = (int(v) for v in args.resolution.lower().split("x"))
        if width < 64 or height < 64:
            raise ValueError
    except ValueError:
        ap.error(f"--resolution {args.resolution!r}: expected WxH, both at least 64 (e.g. 1280x720)")
    if args.focal and not 0 < args.focal[0] <= args.focal[1]:
        ap.error(f"--focal {args.focal[0]} {args.focal[1]}: expected 0 < LO <= HI")
    if (args.resolution != "640x480" or args.focal) and args.style != "real":
        ap.error("--resolution and --focal are for --style real")
    args.sensor = real_world.Sensor.at(width, height, args.focal)
    for name in ("touch_prob", "thin_prob", "stack_prob"):
        v = getattr(args, name)
        if not 0.0 <= v <= 1.0:
            ap.error(f"--{name.replace('_', '-')} {v} must be in [0, 1]")
        if v and args.style != "real":
            ap.error(f"--{name.replace('_', '-')} is for --style real")
    if args.style == "real" and args.check_grasps:
        ap.error("--check-grasps needs the top-down camera of --style top")
    if args.style == "real" and args.grasp_labels:
        ap.error("--grasp-labels is written for --style top's objects (the real style's are not registered yet)")
    if args.grasp_labels and not os.path.isdir(os.path.join(args.grasp_labels, args.split)):
        ap.error(f"--grasp-labels: no {args.split} labels under {args.grasp_labels} (unpack the committed ones with "
                 f"`tar xzf tools/scenes/assets/grasp_labels.tar.gz -C data`, or run tools/scenes/grasp_labels.py)")
    if args.labelled_only:
        if not args.grasp_labels:
            ap.error("--labelled-only needs --grasp-labels")
        labelled = [i for i in URDF_POOL[args.split]
                    if os.path.exists(os.path.join(args.grasp_labels, args.split, f"urdf-{i:03d}.json"))]
        if not labelled:
            ap.error(f"--labelled-only: no labelled random_urdfs of the {args.split} split under {args.grasp_labels}")
        URDF_POOL[args.split] = labelled
        print(f"--labelled-only: {len(labelled)} labelled random_urdfs", flush=True)
    os.makedirs(args.out, exist_ok=True)
    provenance.write(args.out)
    rng = np.random.default_rng(args.seed)
    if args.style != "real":
        p.connect(p.DIRECT)
    world = real_setup(args, rng) if args.style == "real" else None
    coco = {"images": [], "annotations": [], "categories": [{"id": 1, "name": "object"}]}
    checked = held = 0
    for i in range(args.count):
        t0 = time.time()
        if world and i and i % REAL_RECONNECT == 0:
            real_connect()
        k = scene_real(i, args, rng, coco, world) if world else scene(i, args, rng, coco)
        line = f"scene {i + 1}/{args.count}: {k} visible objects"
        if args.check_grasps:
            labels = json.load(open(os.path.join(args.out, f"scene_{i:05d}", "grasps.json")))
            checked += len(labels)
            held += sum(g["sim_success"] for g in labels)
            line += f", {sum(g['sim_success'] for g in labels)} labels held in simulation"
        print(f"{line} ({time.time() - t0:.1f} s)", flush=True)
        if (i + 1) % 20 == 0:
            save_coco(coco, args.out)
    if args.check_grasps:
        print(f"simulated label check: {held} / {checked} grasps held ({100 * held / max(1, checked):.1f} %)")
    save_coco(coco, args.out)
    p.disconnect()


if __name__ == "__main__":
    main()
