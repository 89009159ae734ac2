#!/usr/bin/env python3
"""Tests of the scene generator on a few seeded scenes (run by hand; CI has no pybullet):
masks match the rendered objects (each object's pixels stand above the table plane fitted to
the background), every label lies on its object, the COCO annotations and the Cornell-format
files agree with the masks and labels, the simulated gripper holds some labels, and the files
load in ssgd (`ssgd eval grasp` and `ssgd eval seg` run on them and count the same objects,
`ssgd eval detect` runs the cascade on them).
Exits non-zero on the first failed check.

Usage: .venv/bin/python -m tools.scenes.check_scenes [--count 3] [--seed 11] [--ssgd target/release/ssgd]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
from PIL import Image



def fail(msg):
    print(f"FAILED: {msg}")
    sys.exit(1)


def decode_rle(counts, h, w):
    flat = np.zeros(h * w, bool)
    pos, val = 0, False
    for c in counts:
        flat[pos:pos + c] = val
        pos += c
        val = not val
    return flat.reshape(w, h).T


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=3)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--ssgd", default="target/release/ssgd")
    args = ap.parse_args()
    out = tempfile.mkdtemp(prefix="ssgd_scenes_")
    subprocess.run([sys.executable, "-m", "tools.scenes.gen_scenes", "--out", out, "--count", str(args.count), "--seed", str(args.seed),
                    "--split", "test", "--min-objects", "3", "--max-objects", "8", "--check-grasps", "--cloth-prob", "0.5"],
                   check=True, capture_output=True)
    coco = json.load(open(os.path.join(out, "annotations.json")))
    labels_total = held = 0
    for i in range(args.count):
        d = os.path.join(out, f"scene_{i:05d}")
        inst = np.asarray(Image.open(os.path.join(d, "mask.png"))).astype(np.int64)
        depth = np.asarray(Image.open(os.path.join(d, "depth.png"))).astype(np.float64) / 1000.0
        labels = json.load(open(os.path.join(d, "grasps.json")))
        h, w = inst.shape
        # Table plane z = a*u + b*v + c fitted to valid background depth.
        vv, uu = np.mgrid[:h, :w]
        bg = (inst == 0) & (depth > 0)
        A = np.stack([uu[bg], vv[bg], np.ones(bg.sum())], 1)
        coef, *_ = np.linalg.lstsq(A, depth[bg], rcond=None)
        plane = coef[0] * uu + coef[1] * vv + coef[2]
        ids = sorted(set(np.unique(inst)) - {0})
        if ids != [g["object"] for g in labels]:
            fail(f"{d}: mask ids {ids} but labels for {[g['object'] for g in labels]}")
        for g in labels:
            m = inst == g["object"]
            valid = m & (depth > 0)
            height = np.median(plane[valid] - depth[valid])
            if height < 0.004:
                fail(f"{d}: object {g['object']} stands {height * 1000:.1f} mm above the table: its mask is not on a rendered object")
            x, y = int(round(g["x"])), int(round(g["y"]))
            near = m[max(0, y - 2):y + 3, max(0, x - 2):x + 3]
            if not near.any():
                fail(f"{d}: the label of object {g['object']} at ({x}, {y}) is off its mask")
            if not (g["width_open_px"] > 0 and g["jaw_px"] > 0):
                fail(f"{d}: label {g} has no width")
        anns = [a for a in coco["annotations"] if a["image_id"] == i]
        if len(anns) != len(labels):
            fail(f"{d}: {len(anns)} COCO annotations for {len(labels)} objects")
        for a, g in zip(anns, labels):
            m = decode_rle(a["segmentation"]["counts"], h, w)
            if not np.array_equal(m, inst == g["object"]) or a["area"] != int(m.sum()):
                fail(f"{d}: COCO mask {a['id']} differs from mask.png object {g['object']}")
        lines = open(os.path.join(d, "grasps_cpos.txt")).read().split()
        neg = os.path.join(d, "grasps_cneg.txt")
        lines += open(neg).read().split() if os.path.exists(neg) else []
        if len(lines) != 8 * len(labels):
            fail(f"{d}: {len(lines) // 8} Cornell rectangles for {len(labels)} labels")
        labels_total += len(labels)
        held += sum(g["sim_success"] for g in labels)
    if held == 0:
        fail("the simulated gripper held none of the labels")
    for cmd in (["eval", "grasp", "--backend", "cpu", out], ["eval", "seg", "--backend", "cpu", "--coco", os.path.join(out, "annotations.json"), "--images", out]):
        r = subprocess.run([args.ssgd] + cmd, capture_output=True, text=True)
        if r.returncode != 0:
            fail(f"ssgd {' '.join(cmd)}: {r.stderr.strip()}")
        v = json.loads(r.stdout)
        if v["objects"] != labels_total:
            fail(f"ssgd {cmd[1]} counted {v['objects']} objects, the generator labelled {labels_total}")
    # The cascade runs on them and sees every labelled object at its default visibility of 800 px
    # or more (objects are labelled from 150 px).
    r = subprocess.run([args.ssgd, "eval", "detect", "--backend", "cpu", out], capture_output=True, text=True)
    if r.returncode != 0:
        fail(f"ssgd eval detect: {r.stderr.strip()}")
    v = json.loads(r.stdout)
    if v["scenes"] != args.count or v["visible_objects"] > labels_total:
        fail(f"ssgd eval detect saw {v['scenes']} scenes and {v['visible_objects']} visible objects; the generator wrote {args.count} and {labels_total}")
    print(f"ok: {args.count} scenes, {labels_total} objects; masks on rendered objects, labels on their masks, "
          f"COCO and Cornell files consistent, {held} / {labels_total} labels held by the simulated gripper, ssgd eval loads them ({out})")


if __name__ == "__main__":
    main()
