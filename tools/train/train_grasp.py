#!/usr/bin/env python3
"""Trains the SS-GD grasp network (tools/ref/grasp_models.py) on per-object Mask-D crops of
generated scenes (tools/scenes/gen_scenes.py): Adam (lr 1e-3 unless --lr), smooth L1 on the quality, cos 2θ,
sin 2θ and width maps (targets, tools/ref/grasp_targets.py: `--targets mask` from each object's
mask, the minor-axis formula; `--targets executed` from all of its executed grasp labels, scenes
written with gen_scenes --grasp-labels, objects without labels left out); resumable; prints
progress and the test metric (the rectangle metric: angle within 30 degrees and IoU above 0.25
against the object's mask rectangle and, where the test scenes carry executed labels, against any
of them) and saves safetensors with the config in metadata.
`--no-se` trains the ablation without SE blocks, `--rgbd` the ablation fed RGB-D (no mask).

Usage: .venv/bin/python -m tools.train.train_grasp --train data/train --test data/test --out weights/ssgd_grasp.safetensors
       [--channels 16] [--minutes 15] [--steps N] [--resume ckpt.pt | --init W.safetensors] [--lr 1e-3] [--device cpu|cuda] [--targets executed]
       .venv/bin/python -m tools.train.train_grasp --test data/test --evaluate weights/ssgd_grasp.safetensors
"""
import argparse
import json
import os
import sys
import time

import numpy as np
import torch
from PIL import Image
from safetensors.torch import load_file, save_file

from tools.ref.grasp_models import SSGDGraspNet, mask_d_input, state_dict_for_export
from tools.ref.grasp_targets import grasp_maps, grasp_rectangle, rect_corners, rectangles_maps
from tools.train.focal import focal_px
from tools.weights_config import read_config

S = 224


def crops_of(d, rgbd=False, targets="mask"):
    """(input 4 x S x S, targets 4 x S x S, crop mask, executed rectangles in crop pixels or None)
    for every object whose box fits the crop; with targets="executed" only the objects that carry
    executed labels (an empty list is an object no labelled grasp holds: quality 0 everywhere)."""
    rgb = np.asarray(Image.open(os.path.join(d, "rgb.png")).convert("RGB"), np.float32)
    depth = np.asarray(Image.open(os.path.join(d, "depth.png")), np.float32) / 1000.0
    inst = np.asarray(Image.open(os.path.join(d, "mask.png")))
    labels = {g["object"]: g for g in json.load(open(os.path.join(d, "grasps.json")))}
    h, w = inst.shape
    valid = depth > 0
    if valid.any():
        depth = np.where(valid, depth, np.median(depth[valid]))
    out = []
    for k in range(1, int(inst.max()) + 1):
        m = inst == k
        if m.sum() < 150:
            continue
        executed = labels.get(k, {}).get("executed")
        if targets == "executed" and executed is None:
            continue
        ys, xs = np.nonzero(m)
        if xs.max() - xs.min() + 1 > S or ys.max() - ys.min() + 1 > S:
            continue
        x0 = int(np.clip(round((xs.min() + xs.max() + 1) / 2 - S / 2), 0, w - S))
        y0 = int(np.clip(round((ys.min() + ys.max() + 1) / 2 - S / 2), 0, h - S))
        cm = m[y0:y0 + S, x0:x0 + S]
        x = mask_d_input(rgb[y0:y0 + S, x0:x0 + S], depth[y0:y0 + S, x0:x0 + S], np.ones_like(cm, np.float32) if rgbd else cm.astype(np.float32))[0]
        rects = None if executed is None else [(rx - x0, ry - y0, a, length, jaw) for rx, ry, a, length, jaw in executed]
        q, ang, wid = rectangles_maps(rects, cm.shape) if targets == "executed" else grasp_maps(cm)
        t = torch.tensor(np.stack([q, np.cos(2 * ang), np.sin(2 * ang), wid / 150.0]), dtype=torch.float32)
        out.append((x, t, cm, rects))
    return out


def scenes(root):
    return sorted(os.path.join(root, d) for d in os.listdir(root) if d.startswith("scene_"))


def rect_iou(a, b, size=S):
    from skimage.draw import polygon
    ma, mb = np.zeros((size, size), bool), np.zeros((size, size), bool)
    ma[polygon(a[:, 1], a[:, 0], (size, size))] = True
    mb[polygon(b[:, 1], b[:, 0], (size, size))] = True
    return (ma & mb).sum() / max((ma | mb).sum(), 1)


def rect_match(pred, target):
    """The rectangle metric: angle within 30 degrees and IoU above 0.25."""
    dang = abs((pred[2] - target[2] + np.pi / 2) % np.pi - np.pi / 2)
    return dang < np.pi / 6 and rect_iou(rect_corners(*pred), rect_corners(*target)) > 0.25


def evaluate(net, root, rgbd):
    """Fraction of test objects whose decoded grasp (best smoothed quality in the mask) matches
    the mask's target rectangle (rectangle_accuracy) and, over the objects with executed labels,
    any executed label (rectangle_accuracy_executed; objects with an empty label list count as
    misses: no labelled grasp holds them; rectangle_accuracy_graspable: over the objects with at
    least one executed label)."""
    from skimage.filters import gaussian
    net.eval()
    ok = n = ok_e = n_e = n_g = 0
    with torch.no_grad():
        for d in scenes(root):
            for x, _, cm, rects in crops_of(d, rgbd):
                pos, cos, sin, wid = (o[0, 0].numpy() for o in net(x[None]))
                q = gaussian(pos, 2.0, preserve_range=True)
                ang = gaussian(np.arctan2(sin, cos) / 2, 2.0, preserve_range=True)
                wpx = gaussian(wid * 150.0, 1.0, preserve_range=True)
                qm = np.where(cm, q, -np.inf)
                r, c = np.unravel_index(np.argmax(qm), qm.shape)
                pred = (c, r, ang[r, c], wpx[r, c], wpx[r, c] / 2)
                ok += int(rect_match(pred, grasp_rectangle(cm)))
                n += 1
                if rects is not None:
                    ok_e += int(any(rect_match(pred, t) for t in rects))
                    n_e += 1
                    n_g += bool(rects)
    net.train()
    metrics = {"rectangle_accuracy": ok / max(n, 1), "objects": n}
    if n_e:
        metrics.update({"rectangle_accuracy_executed": ok_e / n_e, "objects_executed": n_e,
                        "rectangle_accuracy_graspable": ok_e / max(n_g, 1), "objects_graspable": n_g})
    return metrics


def load_exported(path):
    """The SS-GD grasp net of an exported safetensors file, built from its ssgd.config, and that config."""
    config = read_config(path, required=True)
    net = SSGDGraspNet(channels=config["channels"], blocks=config["blocks"], use_se=config["se"], reduction=config["reduction"])
    loaded = net.load_state_dict(load_file(path), strict=False)
    if loaded.unexpected_keys or not all(k.endswith("num_batches_tracked") for k in loaded.missing_keys):
        sys.exit(f"{path}: not an SS-GD grasp net of its ssgd.config ({loaded})")
    return net, config


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train", nargs="+", help="one or more scene folders")
    ap.add_argument("--test", required=True)
    ap.add_argument("--out")
    ap.add_argument("--evaluate", metavar="WEIGHTS", help="only print the test metrics of these grasp weights (an exported safetensors)")
    ap.add_argument("--channels", type=int, default=16)
    ap.add_argument("--minutes", type=float, default=15)
    ap.add_argument("--steps", type=int, help="stop at this step count (counted from the start or the resumed step) "
                    "even before --minutes: a budget that does not depend on the machine's load")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--no-se", action="store_true")
    ap.add_argument("--rgbd", action="store_true")
    ap.add_argument("--targets", choices=["mask", "executed"], default="mask",
                    help="training maps from each mask's minor-axis rectangle, or from all executed grasp labels")
    ap.add_argument("--resume", help="continue from this checkpoint (model, optimiser, step)")
    ap.add_argument("--init", metavar="WEIGHTS", help="start from these exported grasp weights (safetensors) with a fresh optimiser")
    ap.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate")
    ap.add_argument("--checkpoint", default="data/grasp_ckpt.pt")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    if args.evaluate:
        net, config = load_exported(args.evaluate)
        print(f"{args.evaluate} on {args.test}: {evaluate(net, args.test, config.get('input') == 'rgbd')}")
        return
    if not args.train or not args.out:
        ap.error("--train and --out are needed to train (or --evaluate WEIGHTS)")
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    if args.init:
        net, config = load_exported(args.init)
        if (config["channels"], config["se"], config.get("input") == "rgbd") != (args.channels, not args.no_se, args.rgbd):
            sys.exit(f"{args.init}: its ssgd.config {config} differs from --channels / --no-se / --rgbd")
        print(f"initialised from {args.init}")
    else:
        net = SSGDGraspNet(channels=args.channels, use_se=not args.no_se)
    net = net.to(args.device)
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    step = 0
    if args.resume and os.path.exists(args.resume):
        ck = torch.load(args.resume, map_location=args.device)
        net.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        step = ck["step"]
        print(f"resumed at step {step}")
    train = [d for root in args.train for d in scenes(root)]
    print(f"{len(train)} training scenes")
    pool = []
    t0 = time.time()
    while time.time() - t0 < args.minutes * 60 and (args.steps is None or step < args.steps):
        while len(pool) < 4 * args.batch:
            pool.extend(crops_of(train[rng.integers(0, len(train))], args.rgbd, args.targets))
        idx = rng.permutation(len(pool))[: args.batch]
        batch = [pool[i] for i in idx]
        pool = [pool[i] for i in range(len(pool)) if i not in set(idx)]
        x = torch.stack([b[0] for b in batch]).to(args.device)
        t = torch.stack([b[1] for b in batch]).to(args.device)
        outs = net(x)
        loss = sum(torch.nn.functional.smooth_l1_loss(o[:, 0], t[:, i]) for i, o in enumerate(outs))
        opt.zero_grad()
        loss.backward()
        opt.step()
        step += 1
        if step % 20 == 0:
            print(f"step {step} {time.time() - t0:.0f}s loss {loss.item():.4f}", flush=True)
        if step % 200 == 0:
            torch.save({"model": net.state_dict(), "opt": opt.state_dict(), "step": step}, args.checkpoint)
    torch.save({"model": net.state_dict(), "opt": opt.state_dict(), "step": step}, args.checkpoint)
    metrics = evaluate(net.cpu(), args.test, args.rgbd)
    print(f"test metrics after {step} steps ({(time.time() - t0) / 60:.1f} min): {metrics}")
    meta = {"ssgd.arch": "ssgd_grasp",
            "ssgd.config": json.dumps({"channels": args.channels, "blocks": 5, "se": not args.no_se, "reduction": 16, "input": "rgbd" if args.rgbd else "mask_d",
                                       "focal_px": focal_px(train)}),
            "ssgd.training": json.dumps({"steps": step, "batch": args.batch, "optimizer": f"Adam lr {args.lr:g}", "init": args.init, "loss": "smooth L1", "targets": args.targets,
                                         "minutes": round((time.time() - t0) / 60, 1), "test_metrics_torch": metrics})}
    save_file(state_dict_for_export(net), args.out, metadata=meta)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
