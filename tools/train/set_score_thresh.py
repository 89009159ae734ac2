#!/usr/bin/env python3
"""Chooses the detection score threshold of a trained segmentation model and writes it into the
weights' `ssgd.config` metadata (`score_thresh`, the default of `ssgd detect` and `segment`).

The threshold maximises the F1 score of the detections on the given scenes (a detection is a true
positive when its mask has IoU >= 0.5 with a not yet matched ground-truth mask, greedily by
score): training scenes, or a validation set generated from the test split with another seed
(held-out objects, not the test scenes), so that the test set stays unseen.

With `--f1-tolerance T` it takes the highest threshold whose F1 is within T of the best instead
(more precision for a negligible loss of F1).

Usage: .venv/bin/python -m tools.train.set_score_thresh --weights weights/ssgd_seg.safetensors --scenes data/train [data/more ...] [--count 40] [--f1-tolerance 0.005]
"""
import argparse
import os
import sys

import numpy as np
import torch
from PIL import Image
from safetensors.torch import load_file

from tools.ref.seg_reference import build_from_config
from tools.train.train_seg import load_scene
from tools.weights_config import read_config, update_config


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", required=True)
    ap.add_argument("--scenes", required=True, nargs="+", help="one or more scene folders, pooled")
    ap.add_argument("--count", type=int, default=40, help="scenes taken from each folder")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--f1-tolerance", type=float, default=0.0,
                    help="take the highest threshold whose F1 is within this of the best (precision first: a spurious grasp costs a robot more than a missed object)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cfg = read_config(args.weights, required=True)
    model = build_from_config(cfg, box_score_thresh=0.05)
    model.load_state_dict(load_file(args.weights), strict=False)
    model.eval()
    dirs = [d for root in args.scenes for d in sorted(os.path.join(root, d) for d in os.listdir(root) if d.startswith("scene_"))[:args.count]]
    records, truth_total = [], 0
    with torch.inference_mode():
        for i, d in enumerate(dirs):
            rgb, _ = load_scene(d, depth=cfg.get("input") == "rgbd")
            inst = np.asarray(Image.open(os.path.join(d, "mask.png")))
            truth = [inst == k for k in range(1, int(inst.max()) + 1) if (inst == k).any()]
            truth_total += len(truth)
            out = model([rgb])[0]
            used = set()
            for s, m in sorted(zip(out["scores"].tolist(), (out["masks"][:, 0] > 0.5).numpy()), key=lambda t: -t[0]):
                ious = [((m & t).sum() / max((m | t).sum(), 1), j) for j, t in enumerate(truth) if j not in used]
                best = max(ious, default=(0.0, -1))
                hit = best[0] >= 0.5
                if hit:
                    used.add(best[1])
                records.append((s, hit))
            print(f"\rscene {i + 1}/{len(dirs)}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    scores = []
    for t in np.arange(0.05, 0.96, 0.05):
        tp = sum(1 for s, h in records if s >= t and h)
        fp = sum(1 for s, h in records if s >= t and not h)
        f1 = 2 * tp / max(2 * tp + fp + (truth_total - tp), 1)
        print(f"threshold {t:.2f}: precision {tp / max(tp + fp, 1):.3f} recall {tp / max(truth_total, 1):.3f} F1 {f1:.3f}")
        scores.append((f1, round(float(t), 2)))
    top = max(f1 for f1, _ in scores)
    # The highest threshold whose F1 is within the tolerance of the best (the F1 optimum itself
    # with the default 0).
    best = max(((f1, t) for f1, t in scores if f1 >= top - args.f1_tolerance - 1e-9), key=lambda ft: ft[1])
    update_config(args.weights, {"score_thresh": best[1]})
    print(f"score_thresh {best[1]} (F1 {best[0]:.3f} on {len(dirs)} scenes of {' '.join(args.scenes)}) written to {args.weights}")


if __name__ == "__main__":
    main()
