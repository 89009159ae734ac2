#!/usr/bin/env python3
"""Grasp labels by execution (Jacquard / ACRONYM style) for the objects of tools/scenes/gen_scenes.py.

For every object model of a split: drop it --drops times from random orientations onto a plane
(pybullet DIRECT connection), let it settle and cluster the resting orientations into stable poses
(the world "up" direction in the body frame, same pose within --pose-tol degrees, modulo the
symmetries of boxes, cylinders and spheres); for each stable pose, ray-cast an orthographic
top-down height map of the object alone (its collision geometry, --res metres per cell), sample
--candidates top-down candidates (centre inside the silhouette, yaw uniform in [0, pi)), fit each
to the geometry (recentred on the closing line's obstructed interval, i.e. the parts taller than
the fingertips under the 22 mm-wide fingers, gaps narrower than a finger bridged; opening (between
the pads) = that extent + 2 x --margin; skipped when wider than the 85 mm stroke; approach
height from the median height within 6 mm of the centre, as gen_scenes.world_grasp takes the
depth), and execute each one with tools/scenes/sim_gripper.py's execute() on the object reset to the
stable pose, perturbed by a position error (uniform in a --pos-noise disc), a yaw error (uniform
within +-(--yaw-noise) degrees) and a shake before the hold is judged (one 2.5 Hz sine period of
--shake metres along the closing axis, across it and vertically, ~0.5 g peak at 2 cm: the gripper's
contacts() is where execute() judges the hold, and the shake runs there). A candidate succeeds when
execute() says held and the object moved at most --max-slip metres and --max-slip-deg degrees
relative to the fingers from the start of the lift to the end of the shake (the slip test rejects
objects that pivot or slide between the fingers). Successes and failures are stored per model and
stable pose, with their slip. Sampling stops at --candidates fitted candidates a pose or after
40 x that many tries (objects wider than the stroke in most directions get fewer).

Models (in this order; --models N takes the first N, --only picks by key, comma-separated
fnmatch patterns):
  ycb-shared-<name>    ../shared/ycb, loaded as gen_scenes.load_ycb does (the `top` style; also
                       real_objects when data/assets/ycb is missing): V-HACD collision, 0.1 kg
  ycb-prepared-<name>  data/assets/ycb (tools/scenes/prepare_ycb.py; the `real` style): its model.urdf
  box-AxBxC, cyl-dD-lL, sphere-dD   a catalogue of primitive sizes in mm (box: full sizes, largest
                       first; both styles draw primitives of random size: primitive_model() maps
                       one onto its nearest catalogue entry and the per-axis scale, which
                       world_grasps() applies)
  urdf-NNN             pybullet_data random_urdfs (0-899 train, 900-999 test) at scale 1 (the
                       scenes scale them by 0.8-1.3: pass that as world_grasps(scale=...))
The test split holds out the YCB models of gen_scenes.HELD_OUT_YCB and real_objects.HELD_OUT_EXTRA.

Output: <--out>/<split>/<model key>.json, written atomically (temporary file, then rename); a
model whose file exists with this generator's LABEL_VERSION is skipped unless --force (files of
an older version are relabelled: version 2 measures openings between the pads, not the finger
centres). Fields: model, kind, split, symmetry, drops,
settled, found (every stable pose found: up, frequency, drops; --min-freq / --max-poses may label
fewer), candidates, successes, too_wide (sampled candidates skipped as wider than the stroke),
seconds, settings, fields = ["x", "y", "z", "yaw", "width", "jaw", "extent", "slip_m",
"slip_deg"], and poses: one per
stable pose with quat (the settled orientation the labels were made in: the pose's canonical
frame, yaw 0), up (the world up direction in the body frame), base_z, frequency (share of the
settled drops), drops, candidates, successes, too_wide, seconds, grasps (the successes) and
failed (the failures), rows of `fields`: centre x, y, z in metres relative to the base position
(z: the surface height at the centre, the `xyz` execute() takes), yaw of the opening axis in
radians relative to the object's yaw, in [-pi/2, pi/2), width = opening w_open in metres (between
the pads, as execute() and gen_scenes.world_grasp use it), jaw = finger width (0.022 m),
extent = the object's width between the fingers (width - 2 margins), slip_m,
slip_deg = the slip measured in the trial (an object left on the table shows ~0.144 m, the lift).

Library use (tools/scenes/grasp_poses.py): load_labels(path); world_grasps(labels, pos, quat, scale) -> the world-frame grasps
of the nearest stable pose (execute() pose dicts plus jaw), the pose index and its tilt in degrees;
project_grasp(grasp, view, fx, fy, cx, cy) -> the image rectangle (gen_scenes / grasp_targets conventions);
GraspFilter / collision_filter(grasps, obstacles) -> the grasps whose open fingers and palm at the
grasp height (and optionally along the approach) clear the other bodies and the table
(getClosestPoints with temporary static gripper-shaped bodies, no physics step).

Usage: .venv/bin/python -m tools.scenes.grasp_labels --split train [--models N] [--only 'ycb-shared-*,urdf-00?']
       [--drops 8] [--candidates 200] [--out data/grasp_labels] [--force] [--seed 0]

Measured (pybullet 3.2.7, one process under nice 19 on a 2-core machine busy with three other
jobs; user CPU time was ~97 % of the wall time): 8 drops take 0.1-0.35 s a model; one executed
candidate 0.22-0.37 s (0.18-0.25 s without the shake), sampling and fitting included. With
--drops 8 --candidates 15 --max-poses 2 on the train split:
  model                     poses found  labelled  candidates  held        s/candidate
  ycb-shared-banana         1            1         15           9 (60 %)   0.37
  ycb-shared-mustardbottle  3            2         30           6 (20 %)   0.26
  cyl-d50-l80               2            2         30          24 (80 %)   0.22
  urdf-017                  5            2         30          25 (83 %)   0.32
(without the noise, the shake and the slip test: cyl-d50-l80 25/30, urdf-017 30/30). So at the
defaults (200 candidates a pose) a model takes about a minute a stable pose: 2-5 minutes, and
the whole train list (~1040 models, 900 of them random_urdfs) some 50-80 hours on one core;
--max-poses 3, --min-freq 0.1 or fewer --candidates cut that down.
"""
import argparse
import fnmatch
import json
import math
import os
import time
import zlib

import numpy as np
import pybullet as p
import pybullet_data

from tools import paths
from tools.scenes import gen_scenes
from tools.scenes import real_objects
from tools.scenes.grasp_poses import JAW, load_labels, mat, primitive_catalogue, sym_group, up_distance, wrap_half
from tools.scenes.sim_gripper import FINGER_HALF, FINGER_T, HZ, STROKE, Gripper, execute

URDFS = os.path.join(pybullet_data.getDataPath(), "random_urdfs")
LABEL_VERSION = 2
FIELDS = ["x", "y", "z", "yaw", "width", "jaw", "extent", "slip_m", "slip_deg"]
MARGIN = 0.005   # default clearance between each finger and the object when open, metres


# ---------------------------------------------------------------- models

def list_models(split, ycb="all"):
    """The models of `split`: YCB (shared and/or prepared), the primitive catalogue, random_urdfs."""
    held = {real_objects.key(n) for n in gen_scenes.HELD_OUT_YCB} | real_objects.HELD_OUT_EXTRA
    models = []
    for kind, root in (("ycb-shared", real_objects.SHARED), ("ycb-prepared", real_objects.PREPARED)):
        if ycb not in ("all", kind.split("-")[1]) or not os.path.isdir(root):
            continue
        for n in sorted(os.listdir(root)):
            if os.path.isdir(os.path.join(root, n)) and (real_objects.key(n) in held) == (split == "test"):
                models.append({"key": f"{kind}-{real_objects.key(n)}", "kind": kind, "path": os.path.join(root, n)})
    models += primitive_catalogue()
    for i in (range(900, 1000) if split == "test" else range(0, 900)):
        models.append({"key": f"urdf-{i:03d}", "kind": "urdf", "path": os.path.join(URDFS, f"{i:03d}", f"{i:03d}.urdf")})
    return models


def symmetry(model):
    return {"box": "box", "cylinder": "cylinder", "sphere": "sphere"}.get(model["kind"], "none")


def load_model(model, pos=(0, 0, 0.3), orn=(0, 0, 0, 1)):
    """A body with the collision geometry and dynamics the scene generator gives the model."""
    kind = model["kind"]
    if kind == "ycb-shared":
        return gen_scenes.ycb_body(model["path"], pos, orn)
    if kind == "ycb-prepared":
        return p.loadURDF(os.path.join(model["path"], "model.urdf"), pos, orn, flags=p.URDF_IGNORE_VISUAL_SHAPES)
    if kind == "urdf":
        return p.loadURDF(model["path"], pos, orn, flags=p.URDF_IGNORE_VISUAL_SHAPES)
    d = model["dims"]
    if kind == "box":
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=d)
    elif kind == "cylinder":
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=d[0], height=d[1])
    else:
        col = p.createCollisionShape(p.GEOM_SPHERE, radius=d[0])
    return p.createMultiBody(baseMass=0.1, baseCollisionShapeIndex=col, basePosition=pos, baseOrientation=orn)


# ---------------------------------------------------------------- stable poses

def new_world():
    p.resetSimulation()
    p.setAdditionalSearchPath(pybullet_data.getDataPath())
    p.setGravity(0, 0, -9.81)
    return p.loadURDF("plane.urdf")


def settle(body, max_s=4.0):
    """Steps until the body is still (3 checks 50 ms apart); returns whether it came to rest."""
    quiet = 0
    for i in range(int(max_s * HZ)):
        p.stepSimulation()
        if i % 12 == 11 and i > 60:
            v, w = p.getBaseVelocity(body)
            quiet = quiet + 1 if np.linalg.norm(v) < 0.004 and np.linalg.norm(w) < 0.04 else 0
            if quiet >= 3:
                return True
    return False


def stable_poses(model, drops, rng, tol):
    """[(pos, quat, frequency, count)] of the clusters of resting orientations, most frequent
    first, and the number of drops that settled."""
    sym = symmetry(model)
    if sym == "sphere":
        return [((0, 0, model["dims"][0]), (0, 0, 0, 1), 1.0, drops)], drops
    new_world()
    body = load_model(model)
    lo, hi = p.getAABB(body)
    radius = 0.5 * float(np.linalg.norm(np.subtract(hi, lo)))
    info = p.getDynamicsInfo(body, -1)
    natural = {"linearDamping": 0.04, "angularDamping": 0.04, "rollingFriction": info[6], "spinningFriction": info[7]}
    rests, settled = [], 0
    for _ in range(drops):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        p.resetBasePositionAndOrientation(body, [0, 0, radius + 0.03], list(q))
        p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0])
        # The model's own dynamics for the fall and the tumble, then heavy damping and some
        # rolling friction to end the rolling (Bullet's cylinders on a plane roll on, even speed
        # up, for ever).
        p.changeDynamics(body, -1, **natural)
        ok = settle(body, 2.0)
        if not ok:
            p.changeDynamics(body, -1, linearDamping=0.9, angularDamping=0.9, rollingFriction=0.002, spinningFriction=0.002)
            ok = settle(body, 3.0)
        pos, orn = p.getBasePositionAndOrientation(body)
        settled += ok
        rests.append((pos, orn, ok))
    use = [r for r in rests if r[2]] or rests
    group = sym_group(sym)
    ups = [mat(r[1])[2, :] for r in use]
    clusters = []
    for i, u in enumerate(ups):
        for c in clusters:
            if up_distance(u, ups[c[0]], group)[0] < tol:
                c.append(i)
                break
        else:
            clusters.append([i])
    out = []
    for c in sorted(clusters, key=len, reverse=True):
        medoid = min(c, key=lambda i: sum(up_distance(ups[i], ups[j], group)[0] for j in c))
        out.append((use[medoid][0], use[medoid][1], len(c) / len(use), len(c)))
    return out, settled


# ---------------------------------------------------------------- candidates

class HeightMap:
    """Orthographic top-down height map of one body by ray casts (0 where the plane shows)."""

    def __init__(self, body, res, pad=0.05):
        lo, hi = p.getAABB(body)
        self.res, self.x0, self.y0 = res, lo[0] - pad, lo[1] - pad
        xs = np.arange(self.x0, hi[0] + pad, res)
        ys = np.arange(self.y0, hi[1] + pad, res)
        gx, gy = np.meshgrid(xs, ys)
        n = gx.size
        top = np.stack([gx.ravel(), gy.ravel(), np.full(n, hi[2] + 0.05)], 1)
        bot = top.copy()
        bot[:, 2] = -0.01
        h = np.zeros(n)
        hit = np.zeros(n, bool)
        for s in range(0, n, 16000):
            for k, r in enumerate(p.rayTestBatch(top[s:s + 16000].tolist(), bot[s:s + 16000].tolist(), numThreads=1)):
                if r[0] == body:
                    h[s + k], hit[s + k] = r[3][2], True
        self.h, self.obj = h.reshape(gx.shape), hit.reshape(gx.shape)

    def lookup(self, pts):
        """Heights and object flags at world (x, y) points (N x 2), nearest cell."""
        ix = np.round((pts[:, 0] - self.x0) / self.res).astype(int)
        iy = np.round((pts[:, 1] - self.y0) / self.res).astype(int)
        ok = (ix >= 0) & (iy >= 0) & (ix < self.h.shape[1]) & (iy < self.h.shape[0])
        h, o = np.zeros(len(pts)), np.zeros(len(pts), bool)
        h[ok], o[ok] = self.h[iy[ok], ix[ok]], self.obj[iy[ok], ix[ok]]
        return h, o

    def local_height(self, c, r=0.006):
        d = np.arange(-r, r + 1e-9, self.res)
        dx, dy = np.meshgrid(d, d)
        keep = dx ** 2 + dy ** 2 <= r * r
        h, o = self.lookup(np.stack([c[0] + dx[keep], c[1] + dy[keep]], 1))
        return float(np.median(h[o])) if o.any() else None


def fit_candidate(hm, c, yaw, margin):
    """Fits a top-down grasp on the closing line through `c` at `yaw`: returns (centre xy, z,
    width, extent) or None when the obstructed interval needs more than the stroke."""
    d = np.array([math.cos(yaw), math.sin(yaw)])
    n = np.array([-d[1], d[0]])
    step = hm.res / 2
    us = np.arange(-STROKE, STROKE + 1e-9, step)
    vs = np.arange(-FINGER_HALF[1], FINGER_HALF[1] + 1e-9, hm.res)
    gap = int(math.ceil((FINGER_T + margin + 0.001) / step))
    i0 = len(us) // 2
    c = np.asarray(c, float)
    z = hm.local_height(c)
    if z is None:
        return None
    for _ in range(3):
        pts = c[None, None, :] + us[:, None, None] * d + vs[None, :, None] * n
        h, o = hm.lookup(pts.reshape(-1, 2))
        z_tip = max(z - 0.02, 0.006)
        obst = ((h > z_tip + 0.002) & o).reshape(len(us), len(vs)).any(1)
        obst[i0] = True
        ends = []
        for sgn in (1, -1):
            last, j = i0, i0
            while 0 < j < len(us) - 1 and abs(j - last) <= gap:
                j += sgn
                if obst[j]:
                    last = j
            if abs(j - last) <= gap:
                return None          # still obstructed at the end of the stroke
            ends.append(us[last] + sgn * step / 2)
        u_r, u_l = ends
        extent = u_r - u_l
        width = extent + 2 * margin
        if width > STROKE:
            return None
        c = c + 0.5 * (u_l + u_r) * d
        z_new = hm.local_height(c)
        if z_new is None:
            z_new = float(h.reshape(len(us), len(vs))[obst].max())
        if abs(z_new - z) < 0.002:
            return c, z_new, width, extent
        z = z_new
    return c, z, width, extent


def sample_candidates(hm, k, rng, margin):
    """k fitted candidates (x, y, z, yaw, width, extent) in world coordinates, and how many
    sampled ones were skipped as too wide."""
    iy, ix = np.nonzero(hm.obj)
    out, skipped = [], 0
    if len(ix) == 0:
        return out, skipped
    for _ in range(40 * k):
        if len(out) >= k:
            break
        i = rng.integers(len(ix))
        c = np.array([hm.x0 + ix[i] * hm.res, hm.y0 + iy[i] * hm.res]) + rng.uniform(-hm.res / 2, hm.res / 2, 2)
        yaw = rng.uniform(0, math.pi)
        g = fit_candidate(hm, c, yaw, margin)
        if g is None:
            skipped += 1
            continue
        out.append((g[0][0], g[0][1], g[1], wrap_half(yaw), g[2], g[3]))
    return out, skipped


# ---------------------------------------------------------------- execution

class ShakeGripper(Gripper):
    """sim_gripper's Gripper, instrumented for execute(): when execute() starts the lift (its
    move() upwards) it records the object's pose relative to the fingers; where execute() judges the
    hold (its contacts() call, after the lift and the 1 s hold) it first shakes, one sine period of
    `amp` metres at 2.5 Hz along the closing axis, across it and vertically, back to the lifted
    pose, then measures the slip: how far (metres) and how much (degrees) the object moved relative
    to the fingers (the palm's orientation at the point midway between them) since the lift began."""

    amp = 0.0
    target = None

    def rel_pose(self):
        # The frame between the two fingers, not the palm: sim_gripper's fingers are not coupled,
        # so a held object drifts freely with both fingers along the closing axis.
        pq = p.getBasePositionAndOrientation(self.body)[1]
        pp = 0.5 * (np.asarray(p.getLinkState(self.body, 0)[4]) + np.asarray(p.getLinkState(self.body, 1)[4]))
        op, oq = p.getBasePositionAndOrientation(self.target)
        ip, iq = p.invertTransform(pp, pq)
        return p.multiplyTransforms(ip, iq, op, oq)

    def move(self, start, end, seconds):
        if self.target is not None and end[2] > start[2] + 0.1:
            self.grasped = self.rel_pose()
            self.slip = (math.inf, math.inf)
        super().move(start, end, seconds)

    def contacts(self):
        if self.amp > 0:
            centre = np.asarray(p.getConstraintInfo(self.cid)[7], float)
            r = mat(self.orn)
            steps = int(0.4 * HZ)
            for axis in (r[:, 0], r[:, 1], np.array([0, 0, 1.0])):
                for i in range(1, steps + 1):
                    q = centre + self.amp * math.sin(2 * math.pi * i / steps) * axis
                    p.changeConstraint(self.cid, list(q), self.orn, maxForce=2000)
                    p.stepSimulation()
            p.changeConstraint(self.cid, list(centre), self.orn, maxForce=2000)
        if self.target is not None:
            (p0, q0), (p1, q1) = self.grasped, self.rel_pose()
            dq = p.getDifferenceQuaternion(q0, q1)
            self.slip = (float(np.linalg.norm(np.subtract(p1, p0))), math.degrees(2 * math.acos(min(1.0, abs(dq[3])))))
        return super().contacts()


MAX_EXTENT_M = 1.0   # a settled body larger than this blew up in the simulation


def label_pose(model, pos, orn, args, rng):
    """Labels one stable pose: settles the model there, samples and executes candidates; None
    when the body does not settle into something measurable (its bounding box not finite or
    over MAX_EXTENT_M, or no ray from above hits it: the simulation blew up or lost it)."""
    t0 = time.time()
    new_world()
    body = load_model(model, (0, 0, pos[2] + 0.002), orn)
    settle(body, 2.0)
    pos_s, orn_s = p.getBasePositionAndOrientation(body)
    p.resetBasePositionAndOrientation(body, [0, 0, pos_s[2]], orn_s)
    p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0])
    p.performCollisionDetection()    # the broadphase learns the reset pose before the ray casts
    lo, hi = p.getAABB(body)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and max(np.subtract(hi, lo)) < MAX_EXTENT_M):
        return None
    hm = HeightMap(body, args.res)
    if not hm.obj.any():
        return None
    cands, skipped = sample_candidates(hm, args.candidates, rng, args.margin)
    grip = ShakeGripper()
    grip.amp, grip.target = args.shake, body
    state = p.saveState()
    good, bad = [], []
    for x, y, z, yaw, width, extent in cands:
        e = rng.uniform(0, 2 * math.pi)
        rad = args.pos_noise * math.sqrt(rng.uniform())
        pose = {"xyz": [x + rad * math.cos(e), y + rad * math.sin(e), z],
                "yaw": yaw + math.radians(rng.uniform(-args.yaw_noise, args.yaw_noise)),
                "w_open": width, "w_close": args.close_frac * width}
        grip.slip = (math.inf, math.inf)
        held = execute(grip, [body], pose) == body
        slip_m, slip_deg = grip.slip
        p.restoreState(state)
        ok = held and slip_m <= args.max_slip and slip_deg <= args.max_slip_deg
        row = [x, y, z - pos_s[2], yaw, width, JAW, extent, min(slip_m, 9.0), min(slip_deg, 999.0)]
        (good if ok else bad).append([round(float(v), 5) for v in row])
    p.removeState(state)
    up = mat(orn_s)[2, :]
    return {"quat": [round(float(v), 6) for v in orn_s], "up": [round(float(v), 5) for v in up], "base_z": round(float(pos_s[2]), 5),
            "candidates": len(cands), "successes": len(good), "too_wide": skipped, "seconds": round(time.time() - t0, 2),
            "grasps": good, "failed": bad}


def label_model(model, args):
    t0 = time.time()
    rng = np.random.default_rng([args.seed, zlib.crc32(model["key"].encode())])
    poses, settled = stable_poses(model, args.drops, rng, args.pose_tol)
    found = [{"up": [round(float(v), 5) for v in mat(q[1])[2, :]], "frequency": round(q[2], 4), "drops": q[3]} for q in poses]
    poses = [q for q in poses if q[2] >= args.min_freq]
    if args.max_poses:
        poses = poses[:args.max_poses]
    out, unsettled = [], 0
    for pos, orn, freq, count in poses:
        rec = label_pose(model, pos, orn, args, rng)
        if rec is None:
            unsettled += 1
            print(f"  {model['key']}: a stable pose (frequency {freq:.2f}) did not settle again; left unlabelled", flush=True)
            continue
        rec["frequency"], rec["drops"] = round(freq, 4), count
        out.append(rec)
    return {"version": LABEL_VERSION, "model": model["key"], "kind": model["kind"], "source": model.get("path") or model.get("dims"), "split": args.split,
            "symmetry": symmetry(model), "drops": args.drops, "settled": settled, "found": found, "unsettled": unsettled,
            "candidates": sum(r["candidates"] for r in out), "successes": sum(r["successes"] for r in out),
            "too_wide": sum(r["too_wide"] for r in out), "seconds": round(time.time() - t0, 2),
            "settings": {k: getattr(args, k) for k in ("candidates", "pose_tol", "res", "margin", "pos_noise", "yaw_noise", "shake",
                                                       "max_slip", "max_slip_deg", "close_frac", "seed")},
            "fields": FIELDS, "poses": out}


def write_atomic(obj, path):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = os.path.join(os.path.dirname(path), f".{os.path.basename(path)}.{os.getpid()}.tmp")
    with open(tmp, "w") as f:
        json.dump(obj, f, separators=(",", ":"))
    os.replace(tmp, path)


# ---------------------------------------------------------------- main

def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="See the module docstring for the output format and timings.")
    ap.add_argument("--split", choices=["train", "test"], default="train", help="models of this split (test: the held-out ones)")
    ap.add_argument("--models", type=int, default=0, help="label only the first N models of the list (0: all)")
    ap.add_argument("--only", default="", help="comma-separated keys or fnmatch patterns, e.g. 'ycb-shared-banana,box-*,urdf-00?'")
    ap.add_argument("--list", action="store_true", help="print the model keys of the selection and exit")
    ap.add_argument("--ycb", choices=["all", "shared", "prepared"], default="all",
                    help="YCB sources: ../shared/ycb (the top style) and/or data/assets/ycb (the real style)")
    ap.add_argument("--drops", type=int, default=8, help="random drops per model to find its stable poses")
    ap.add_argument("--pose-tol", type=float, default=15.0, help="degrees within which two resting orientations are one pose")
    ap.add_argument("--min-freq", type=float, default=0.0, help="skip stable poses rarer than this share of the drops")
    ap.add_argument("--max-poses", type=int, default=0, help="label at most the N most frequent stable poses (0: all)")
    ap.add_argument("--candidates", type=int, default=200, help="executed candidates per stable pose")
    ap.add_argument("--res", type=float, default=0.0015, help="height-map cell in metres")
    ap.add_argument("--margin", type=float, default=MARGIN, help="clearance in metres between each finger and the object when open")
    ap.add_argument("--pos-noise", type=float, default=0.003, help="radius in metres of the random position error of each trial")
    ap.add_argument("--yaw-noise", type=float, default=5.0, help="random yaw error of each trial, +- degrees")
    ap.add_argument("--shake", type=float, default=0.02, help="shake amplitude in metres after the hold (0: no shake)")
    ap.add_argument("--max-slip", type=float, default=0.015,
                    help="a held grasp fails when the object moved more than this (metres) in the gripper from lift to the end of the shake")
    ap.add_argument("--max-slip-deg", type=float, default=15.0, help="... or turned more than this (degrees)")
    ap.add_argument("--close-frac", type=float, default=0.0, help="w_close = this x w_open (gen_scenes uses 0.4)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=os.path.join(paths.DATA, "grasp_labels"), help="cache root (files under OUT/SPLIT/)")
    ap.add_argument("--force", action="store_true", help="relabel models whose cache file exists")
    args = ap.parse_args()
    models = list_models(args.split, args.ycb)
    if args.only:
        pats = [s.strip() for s in args.only.split(",") if s.strip()]
        models = [m for m in models if any(fnmatch.fnmatchcase(m["key"], q) for q in pats)]
    if args.models:
        models = models[:args.models]
    if args.list:
        print("\n".join(m["key"] for m in models))
        return
    p.connect(p.DIRECT)
    root = os.path.join(args.out, args.split)
    tot_c = tot_s = 0
    t_all = time.time()
    for i, m in enumerate(models):
        path = os.path.join(root, m["key"] + ".json")
        head = f"[{i + 1}/{len(models)}] {m['key']}:"
        if os.path.exists(path) and not args.force and load_labels(path).get("version") == LABEL_VERSION:
            print(f"{head} cached ({path}), skipped", flush=True)
            continue
        rec = label_model(m, args)
        write_atomic(rec, path)
        c, s, sec = rec["candidates"], rec["successes"], rec["seconds"]
        tot_c, tot_s = tot_c + c, tot_s + s
        poses = ", ".join(f"{q['frequency']:.2f}:{q['successes']}/{q['candidates']}" for q in rec["poses"])
        print(f"{head} {len(rec['poses'])} stable poses (freq:held/tried {poses}), {c} candidates, {s} held "
              f"({s / max(c, 1):.0%}), {rec['too_wide']} too wide, {sec:.1f} s ({sec / max(c, 1):.2f} s/candidate)", flush=True)
    print(f"done: {tot_s}/{tot_c} held ({tot_s / max(tot_c, 1):.0%}) in {time.time() - t_all:.1f} s", flush=True)
    p.disconnect()


if __name__ == "__main__":
    main()
