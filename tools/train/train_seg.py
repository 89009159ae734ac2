#!/usr/bin/env python3
"""Trains the reference segmentation model (tools/ref/seg_reference.py) on generated scenes
(tools/scenes/gen_scenes.py) with Adam (lr 1e-3) and torchvision's Mask R-CNN losses (binary cross
entropy on masks), resumable, printing progress and the test metrics (mask AP50 and mean IoU of
matched objects) at the end, and saves safetensors with the model's config in metadata.

Configurations: `small` (Swin embed 32, depths 2-2-2-2, FPN 64, images resized to 240 x 320;
trains on this 2-core CPU in well under an hour) and `swin_t` (the full model of docs/DESIGN.md, for a GPU).

Usage: .venv/bin/python -m tools.train.train_seg --train data/train --test data/test --out weights/ssgd_seg.safetensors
       [--config small|swin_t] [--minutes 25] [--resume ckpt.pt | --init W.safetensors] [--device cpu|cuda]
       [--flip | --hflip] [--jitter] [--zoom Z] [--balance] [--depth] [--freeze-backbone] [--cache]

`--init` starts from exported weights (a fresh optimiser; the export carries their declared score
threshold until `tools.train.set_score_thresh` chooses one); the training folders are listed again
at every checkpoint, so scenes a generator writes meanwhile join the training. `--train
data/real_a,data/real_b data/top --balance` draws the two groups (comma-joined folders) equally
often, whatever their sizes. `--depth` trains the RGB-D model (`"input": "rgbd"` in its
`ssgd.config`: the hole-filled depth, `seg_reference.depth_channel`, as a fourth channel); with
`--init` from RGB weights its depth kernel starts at zero. `--freeze-backbone` leaves the Swin body
as it starts and trains the rest (FPN, RPN, box and mask heads).
"""
import argparse
import json
import os
import sys
import time

import numpy as np
import torch
from PIL import Image
from safetensors.torch import save_file

from tools.ref.seg_reference import build, depth_channel, export, fill_depth_holes, widen_patch_embedding
from tools.train.focal import focal_px
from tools.weights_config import read_config

CONFIGS = {
    "small": dict(embed_dim=32, depths=(2, 2, 2, 2), heads=(1, 2, 4, 8), window=7, fpn_channels=64, representation=256,
                  mask_layers=(64, 64), min_size=240, max_size=320),
    "swin_t": dict(embed_dim=96, depths=(2, 2, 6, 2), heads=(3, 6, 12, 24), window=7, fpn_channels=256, representation=1024,
                   mask_layers=(256, 256), min_size=480, max_size=640),
}


def load_scene(d, depth=False):
    """A scene's image (3 x H x W in [0, 1], with `depth` a fourth channel: its hole-filled depth
    normalised as ssgd does) and its targets. The RGB is `rgb.png`, or `rgb.jpg` in the scenes
    `tools.train.shrink_scenes` writes."""
    name = "rgb.png" if os.path.exists(os.path.join(d, "rgb.png")) else "rgb.jpg"
    rgb = torch.tensor(np.asarray(Image.open(os.path.join(d, name)).convert("RGB")), dtype=torch.float32).permute(2, 0, 1) / 255
    if depth:
        mm = np.asarray(Image.open(os.path.join(d, "depth.png"))).astype(np.float32)
        rgb = torch.cat([rgb, depth_channel(fill_depth_holes(mm / 1000))], 0)
    inst = np.asarray(Image.open(os.path.join(d, "mask.png")))
    masks, boxes = [], []
    for k in range(1, int(inst.max()) + 1):
        m = inst == k
        if m.sum() < 150:
            continue
        ys, xs = np.nonzero(m)
        boxes.append([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
        masks.append(m)
    t = {"boxes": torch.tensor(np.array(boxes, np.float32).reshape(-1, 4)), "labels": torch.ones(len(boxes), dtype=torch.int64),
         "masks": torch.tensor(np.array(masks, np.uint8).reshape(-1, *inst.shape))}
    return rgb, t


def flipped(img, t, rng, vertical=True):
    """Random horizontal and (with `vertical`) vertical flips: a camera looking straight down on
    the table makes both plausible; an oblique view stays upright. Boxes and masks follow."""
    h, w = img.shape[1:]
    t = dict(t)
    if rng.random() < 0.5:
        img, t["masks"] = img.flip(2), t["masks"].flip(2)
        b = t["boxes"].clone()
        b[:, 0], b[:, 2] = w - t["boxes"][:, 2], w - t["boxes"][:, 0]
        t["boxes"] = b
    if vertical and rng.random() < 0.5:
        img, t["masks"] = img.flip(1), t["masks"].flip(1)
        b = t["boxes"].clone()
        b[:, 1], b[:, 3] = h - t["boxes"][:, 3], h - t["boxes"][:, 1]
        t["boxes"] = b
    return img, t


def zoomed(img, t, rng, max_zoom):
    """Half of the time, a random window of 1 / z of the scene's width and height (z uniform in
    1 to `max_zoom`), which the model's transform enlarges back to its input size: objects seen
    up to `max_zoom` times larger than at the focal lengths the weights declare. Masks and boxes
    follow (objects left with under 100 pixels in the window are dropped); a depth channel (the
    fourth) is centred again on the window, as ssgd centres it on the frame it sees. A window with
    no object left gives the scene as it was."""
    if max_zoom <= 1 or rng.random() < 0.5:
        return img, t
    h, w = img.shape[1:]
    z = float(rng.uniform(1, max_zoom))
    ch, cw = max(1, round(h / z)), max(1, round(w / z))
    y0, x0 = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
    masks = t["masks"][:, y0:y0 + ch, x0:x0 + cw]
    keep = masks.flatten(1).sum(1) >= 100
    if not keep.any():
        return img, t
    masks = masks[keep]
    boxes = []
    for m in masks:
        ys, xs = torch.nonzero(m, as_tuple=True)
        boxes.append([xs.min().item(), ys.min().item(), xs.max().item() + 1, ys.max().item() + 1])
    img = img[:, y0:y0 + ch, x0:x0 + cw].clone()
    if img.shape[0] == 4:
        img[3] = (img[3] - img[3].mean()).clamp(-1, 1)
    t = {"boxes": torch.tensor(boxes, dtype=torch.float32), "labels": t["labels"][keep], "masks": masks}
    return img, t


def jittered(img, rng):
    """Random brightness, contrast and saturation (factors 0.75-1.25, 0.75-1.25, 0.7-1.3), as a
    camera's exposure and white balance vary. A depth channel (the fourth) is left as it is."""
    img, extra = img[:3], img[3:]
    grey = img.mean(0, keepdim=True)
    img = grey + (img - grey) * float(rng.uniform(0.7, 1.3))
    img = img.mean() + (img - img.mean()) * float(rng.uniform(0.75, 1.25))
    return torch.cat([(img * float(rng.uniform(0.75, 1.25))).clamp(0, 1), extra], 0)


def scenes(root):
    """The scene folders of `root` (none while a generator has not made it yet)."""
    if not os.path.isdir(root):
        return []
    return sorted(os.path.join(root, d) for d in os.listdir(root) if d.startswith("scene_"))


def evaluate(model, root, device, depth=False):
    """Mask AP at IoU 0.5 (all-point interpolation) and the mean IoU of best-matched objects."""
    model.eval()
    records, n_gt, ious = [], 0, []
    with torch.no_grad():
        for d in scenes(root):
            img, t = load_scene(d, depth)
            out = model([img.to(device)])[0]
            gt = t["masks"].bool()
            n_gt += len(gt)
            pred = (out["masks"][:, 0] > 0.5).cpu()
            matched = set()
            for m, s in zip(pred, out["scores"].cpu()):
                if len(gt) == 0:
                    records.append((s.item(), 0))
                    continue
                inter = (gt & m).flatten(1).sum(1).float()
                union = (gt | m).flatten(1).sum(1).float()
                iou = inter / union.clamp(min=1)
                j = int(iou.argmax())
                ok = iou[j] >= 0.5 and j not in matched
                if ok:
                    matched.add(j)
                records.append((s.item(), int(ok)))
            for g in gt:
                if len(pred):
                    ious.append(((g & pred).flatten(1).sum(1).float() / (g | pred).flatten(1).sum(1).float().clamp(min=1)).max().item())
                else:
                    ious.append(0.0)
    records.sort(key=lambda r: -r[0])
    tp = np.cumsum([r[1] for r in records])
    fp = np.cumsum([1 - r[1] for r in records])
    rec = tp / max(n_gt, 1)
    prec = tp / np.maximum(tp + fp, 1)
    ap = 0.0
    for i in range(len(records)):
        ap += (rec[i] - (rec[i - 1] if i else 0)) * prec[i:].max()
    model.train()
    return {"mask_ap50": float(ap), "mean_iou": float(np.mean(ious)) if ious else 0.0, "objects": n_gt}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train", required=True, nargs="+",
                    help="one or more training groups: a scene folder, or several joined by commas")
    ap.add_argument("--balance", action="store_true",
                    help="draw each training group equally often (else every scene equally often)")
    ap.add_argument("--test", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--config", default="small", choices=sorted(CONFIGS))
    ap.add_argument("--minutes", type=float, default=25)
    ap.add_argument("--batch", type=int, default=2)
    ap.add_argument("--resume")
    ap.add_argument("--checkpoint", default="data/seg_ckpt.pt")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (the paper's 1e-3; lower it for a final fine-tuning run)")
    ap.add_argument("--flip", action="store_true", help="random horizontal / vertical flips of the training scenes")
    ap.add_argument("--hflip", action="store_true", help="random horizontal flips only (oblique views stay upright)")
    ap.add_argument("--init", help="start from these exported weights (safetensors) with a fresh optimiser")
    ap.add_argument("--jitter", action="store_true", help="random brightness / contrast / saturation of the training scenes")
    ap.add_argument("--depth", action="store_true", help="train the RGB-D model (depth as a fourth input channel)")
    ap.add_argument("--zoom", type=float, default=1.0, metavar="Z",
                    help="half of the scenes seen through a random window enlarged 1 to Z times (objects larger than at "
                         "the declared focal lengths, as on a camera of a longer focal length or nearer the table); 1: off")
    ap.add_argument("--cache", action="store_true",
                    help="keep each training scene in memory once read (about 2 MB a scene at 240 x 320: for the small "
                         "packs of tools/train/shrink_scenes.py, as on a GPU machine, where reading would hold the GPU up)")
    ap.add_argument("--freeze-backbone", action="store_true",
                    help="train the FPN, RPN and heads only, the Swin body as it starts (its features kept; steps about 10 %% faster on this CPU)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    cfg = dict(CONFIGS[args.config], input="rgbd" if args.depth else "rgb")
    model = build(**cfg).to(args.device)
    if args.freeze_backbone:
        model.backbone.body.requires_grad_(False)
    trained = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.Adam(trained, lr=args.lr)
    step, rng = 0, np.random.default_rng(args.seed)
    if args.resume and os.path.exists(args.resume):
        ck = torch.load(args.resume, map_location=args.device)
        model.load_state_dict(ck["model"])
        try:
            opt.load_state_dict(ck["opt"])
        except ValueError as e:
            sys.exit(f"{args.resume}: its optimiser state does not fit this run (a --freeze-backbone checkpoint "
                     f"resumes with --freeze-backbone, another without it): {e}")
        for group in opt.param_groups:
            group["lr"] = args.lr
        step = ck["step"]
        print(f"resumed at step {step}")
    elif args.init:
        from safetensors.torch import load_file
        state = load_file(args.init)
        missing, unexpected = model.load_state_dict(widen_patch_embedding(state) if args.depth else state, strict=False)
        if unexpected or any(not k.endswith("relative_position_index") for k in missing):
            sys.exit(f"{args.init} does not fit the {args.config} configuration: missing {missing}, unexpected {unexpected}")
        print(f"initialised from {args.init}")

    def listed():
        groups = [[d for root in group.split(",") for d in scenes(root)] for group in args.train]
        print("training scenes: " + ", ".join(f"{group} {len(found)}" for group, found in zip(args.train, groups)), flush=True)
        groups = [found for found in groups if found]
        if not groups:
            sys.exit("no training scenes in " + " ".join(args.train))
        return groups if args.balance else [[d for found in groups for d in found]]

    def drawn(groups):
        """A batch of scene folders (unbalanced: the draw of the runs before --balance existed)."""
        if len(groups) == 1:
            return [groups[0][i] for i in rng.integers(0, len(groups[0]), args.batch)]
        return [found[rng.integers(0, len(found))] for found in (groups[g] for g in rng.integers(0, len(groups), args.batch))]

    cache = {}

    def loaded(d):
        """Scene `d` as `load_scene` reads it, from memory with --cache."""
        if not args.cache:
            return load_scene(d, args.depth)
        if d not in cache:
            cache[d] = load_scene(d, args.depth)
        return cache[d]

    train = listed()
    model.train()
    t0 = time.time()
    while time.time() - t0 < args.minutes * 60:
        batch = [loaded(d) for d in drawn(train)]
        batch = [(img, t) for img, t in batch if len(t["boxes"])]
        if args.flip or args.hflip:
            batch = [flipped(img, t, rng, vertical=args.flip) for img, t in batch]
        if args.jitter:
            batch = [(jittered(img, rng), t) for img, t in batch]
        if args.zoom > 1:
            batch = [zoomed(img, t, rng, args.zoom) for img, t in batch]
        if not batch:
            continue
        losses = model([b[0].to(args.device) for b in batch], [{k: v.to(args.device) for k, v in b[1].items()} for b in batch])
        loss = sum(losses.values())
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(trained, 5.0)
        opt.step()
        step += 1
        if step % 20 == 0:
            print(f"step {step} {time.time() - t0:.0f}s loss {loss.item():.3f} " + " ".join(f"{k}={v.item():.3f}" for k, v in losses.items()), flush=True)
        if step % 200 == 0:
            torch.save({"model": model.state_dict(), "opt": opt.state_dict(), "step": step}, args.checkpoint)
            train = listed()
    torch.save({"model": model.state_dict(), "opt": opt.state_dict(), "step": step}, args.checkpoint)
    metrics = evaluate(model, args.test, args.device, args.depth)
    print(f"test metrics after {step} steps ({(time.time() - t0) / 60:.1f} min): {metrics}")
    resized = lambda width, height: min(cfg["min_size"] / min(width, height), cfg["max_size"] / max(width, height))  # noqa: E731
    declared = dict(cfg, focal_px=focal_px([d for group in train for d in group], resized))
    if args.init:
        # The threshold the weights it started from declare, until set_score_thresh chooses one.
        init_cfg = read_config(args.init)
        if "score_thresh" in init_cfg:
            declared["score_thresh"] = init_cfg["score_thresh"]
    meta = {"ssgd.arch": "ssgd_seg", "ssgd.config": json.dumps({k: list(v) if isinstance(v, tuple) else v for k, v in declared.items()}),
            "ssgd.training": json.dumps({"steps": step, "batch": args.batch, "optimizer": f"Adam lr {args.lr:g}", "flip": args.flip, "hflip": args.hflip, "init": args.init, "jitter": args.jitter, "zoom": args.zoom, "balance": args.balance, "depth": args.depth,
                                         "freeze_backbone": args.freeze_backbone, "cache": args.cache, "resumed_from": args.resume, "train": args.train,
                                         "minutes": round((time.time() - t0) / 60, 1), "test_metrics_torch": metrics})}
    model.cpu()
    save_file(export(model), args.out, metadata=meta)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
