#!/usr/bin/env python3
"""A side-by-side preview of generated scenes: one row per scene with rgb.png, depth.png
(0.3-2 m as light to dark, holes red) and mask.png over a dimmed rgb (one colour per
instance), at half size.

Usage: .venv/bin/python -m tools.scenes.preview_scenes data/real_test --count 3 --out data/preview.png
"""
import argparse
import os

import numpy as np
from PIL import Image


def depth_view(depth_mm):
    z = np.clip((depth_mm.astype(np.float32) / 1000 - 0.3) / 1.7, 0, 1)
    out = np.stack([1 - z] * 3, -1) * 230 + 25
    out[depth_mm == 0] = [200, 0, 0]
    return out.astype(np.uint8)


def mask_view(rgb, inst):
    palette = np.random.default_rng(0).integers(60, 256, (int(inst.max()) + 1, 3))
    out = rgb.astype(np.float32) * 0.35
    on = inst > 0
    out[on] = 0.3 * rgb[on] + 0.7 * palette[inst[on]]
    return out.astype(np.uint8)


def row(folder):
    rgb = np.asarray(Image.open(os.path.join(folder, "rgb.png")).convert("RGB"))
    depth = np.asarray(Image.open(os.path.join(folder, "depth.png")))
    inst = np.asarray(Image.open(os.path.join(folder, "mask.png")))
    img = Image.fromarray(np.concatenate([rgb, depth_view(depth), mask_view(rgb, inst)], 1))
    return img.resize((img.width // 2, img.height // 2), Image.BILINEAR)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root")
    ap.add_argument("--count", type=int, default=3)
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    folders = sorted(d for d in os.listdir(args.root) if d.startswith("scene_"))[args.first:args.first + args.count]
    rows = [row(os.path.join(args.root, d)) for d in folders]
    sheet = Image.new("RGB", (rows[0].width, sum(r.height for r in rows)))
    for i, r in enumerate(rows):
        sheet.paste(r, (0, i * r.height))
    sheet.save(args.out)


if __name__ == "__main__":
    main()
