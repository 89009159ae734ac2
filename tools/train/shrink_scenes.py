#!/usr/bin/env python3
"""Writes training scenes at the size the segmentation sees them, small enough to travel with the
working tree to a GPU machine (tools/device_fits.sh: at most 64 MiB together).

Each scene is resized as torchvision's Mask R-CNN transform resizes it for a configuration of
`tools/train/train_seg.py` (bilinear, the scale min(min_size / shorter side, max_size / longer
side); the instance image nearest-neighbour, as the transform resizes target masks). Its depth is
hole-filled first, as `train_seg.load_scene` fills it, and written in millimetres. The RGB is
written as JPEG (`rgb.jpg`, quality 92, colour not subsampled), and `camera.json` is scaled to
the new size.

`train_seg` reads such scenes as it reads full-size ones. The transform then leaves them at
scale 1, so the network sees what it would see from the full-size scene, except for:
- JPEG's loss: on six test scenes, a mean of about 1 / 255 and up to about 40 / 255 at sharp
  edges;
- the rounding of depth to the millimetre;
- objects under 150 pixels at the small size (600 at 640 x 480, for `small`), which
  `load_scene` drops.

About 57 KB a scene for `small` at 640 x 480, against 450 KB at full size.

Usage: .venv/bin/python -m tools.train.shrink_scenes --scenes data/real_train_h data/real_train_i --count 200 \
           --out .devicedata/real [--config small] [--seed 0]
"""
import argparse
import json
import os
import shutil
import sys

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image

from tools.ref.seg_reference import fill_depth_holes
from tools.train.train_seg import CONFIGS, scenes

JPEG_QUALITY = 92


def shrink(src, dst, min_size, max_size):
    """Writes scene folder `src` resized for the configuration's sizes into `dst`."""
    rgb = torch.tensor(np.asarray(Image.open(os.path.join(src, "rgb.png")).convert("RGB")), dtype=torch.float32).permute(2, 0, 1)
    mm = np.asarray(Image.open(os.path.join(src, "depth.png"))).astype(np.float32)
    depth = torch.as_tensor(np.asarray(fill_depth_holes(mm / 1000), np.float32))[None] * 1000
    ids = torch.tensor(np.asarray(Image.open(os.path.join(src, "mask.png"))).astype(np.float32))
    h, w = ids.shape
    scale = min(min_size / min(h, w), max_size / max(h, w))
    image = F.interpolate(torch.cat([rgb, depth])[None], scale_factor=scale, mode="bilinear", recompute_scale_factor=True,
                          align_corners=False)[0]
    ids = F.interpolate(ids[None, None], scale_factor=scale, recompute_scale_factor=True)[0, 0]
    os.makedirs(dst)
    rgb8 = image[:3].round().clamp(0, 255).byte().permute(1, 2, 0).numpy()
    Image.fromarray(rgb8).save(os.path.join(dst, "rgb.jpg"), "JPEG", quality=JPEG_QUALITY, subsampling=0)
    Image.fromarray(image[3].round().clamp(0, 65535).numpy().astype(np.uint16)).save(os.path.join(dst, "depth.png"))
    Image.fromarray(ids.numpy().astype(np.uint8)).save(os.path.join(dst, "mask.png"))
    cam = json.load(open(os.path.join(src, "camera.json")))
    sy, sx = image.shape[1] / h, image.shape[2] / w
    cam.update(fx=cam["fx"] * sx, fy=cam["fy"] * sy, cx=(cam["cx"] + 0.5) * sx - 0.5, cy=(cam["cy"] + 0.5) * sy - 0.5,
               width=image.shape[2], height=image.shape[1])
    json.dump(cam, open(os.path.join(dst, "camera.json"), "w"))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", required=True, help="scene folders to draw from (gen_scenes output)")
    ap.add_argument("--count", type=int, required=True, help="how many scenes to draw, without repeats")
    ap.add_argument("--out", required=True, help="a new folder (refused if it holds anything)")
    ap.add_argument("--config", default="small", choices=sorted(CONFIGS))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    found = [d for root in args.scenes for d in scenes(root)]
    if len(found) < args.count:
        sys.exit(f"shrink_scenes: {len(found)} scenes in {' '.join(args.scenes)}, fewer than --count {args.count}")
    if os.path.exists(args.out) and os.listdir(args.out):
        sys.exit(f"shrink_scenes: {args.out} is not empty; name a new folder")
    chosen = sorted(np.random.default_rng(args.seed).choice(len(found), args.count, replace=False))
    cfg = CONFIGS[args.config]
    os.makedirs(args.out, exist_ok=True)
    sources = []
    for n, i in enumerate(chosen):
        name = f"scene_{n:05d}"
        tmp = os.path.join(args.out, f".{name}.tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        shrink(found[i], tmp, cfg["min_size"], cfg["max_size"])
        os.replace(tmp, os.path.join(args.out, name))
        sources.append(found[i])
        if (n + 1) % 50 == 0 or n + 1 == len(chosen):
            print(f"shrink_scenes: {n + 1} / {len(chosen)}", flush=True)
    json.dump({"config": args.config, "seed": args.seed, "sources": sources}, open(os.path.join(args.out, "provenance.json"), "w"), indent=1)


if __name__ == "__main__":
    main()
