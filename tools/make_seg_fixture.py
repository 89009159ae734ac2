#!/usr/bin/env python3
"""Writes tests/fixtures/seg_small.safetensors: a shrunken reference segmentation model (Swin
embed 16, depths [1,1,1,1], FPN 32 channels, box representation 64, mask head [32, 32]) trained
for a few hundred steps on synthetic scenes of simple shapes (so that its detections are not
random ties), one held-out test image (`input.image`, 3 x 120 x 152 in [0, 1]) and torchvision's
eval outputs: FPN maps `out.fpn.{0,1,2,3,pool}`, `out.proposals`, `out.boxes`, `out.scores`,
`out.masks` (pasted probabilities), plus an image with nothing on it (`input.empty`).
The model's configuration is in the metadata.

`--rgbd` writes tests/fixtures/seg_small_rgbd.safetensors instead: the trained model above (read
from its fixture) as an RGB-D model (`"input": "rgbd"`) whose patch embedding's depth kernel is
seeded random (so the depth channel counts), on the test image quantised to 8 bits (`input.rgb`,
H x W x 3 in 0-255) with a depth map of a tilted table under raised objects and a few holes
(`input.depth`, metres, 0 = hole); `input.image` is the 4-channel input ssgd must build from
them (seg_reference.fill_depth_holes, depth_channel), and the outputs as above.

Usage: .venv/bin/python tools/make_seg_fixture.py [--steps 300] [--rgbd]
"""
import argparse
import json
import os
import sys

import torch
from safetensors.torch import save_file

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from seg_reference import build, depth_channel, export, fill_depth_holes, widen_patch_embedding  # noqa: E402

H, W = 120, 152
CONFIG = dict(embed_dim=16, depths=(1, 1, 1, 1), heads=(1, 2, 2, 4), window=7, fpn_channels=32, representation=64,
              mask_layers=(32, 32), min_size=128, max_size=160)


def scene(g):
    """A textured background with 1-4 filled rectangles and ellipses; returns image, boxes, masks."""
    img = torch.rand(3, 1, 1, generator=g) * 0.5 + 0.25 + torch.rand(3, H, W, generator=g) * 0.1
    n = int(torch.randint(1, 5, (1,), generator=g))
    boxes, masks = [], []
    yy, xx = torch.meshgrid(torch.arange(H), torch.arange(W), indexing="ij")
    for _ in range(n):
        w, h = (int(v) for v in torch.randint(18, 60, (2,), generator=g))
        x0, y0 = int(torch.randint(0, W - w, (1,), generator=g)), int(torch.randint(0, H - h, (1,), generator=g))
        if torch.rand(1, generator=g) < 0.5:
            m = (xx >= x0) & (xx < x0 + w) & (yy >= y0) & (yy < y0 + h)
        else:
            cx, cy = x0 + w / 2, y0 + h / 2
            m = ((xx - cx) / (w / 2)) ** 2 + ((yy - cy) / (h / 2)) ** 2 <= 1
        colour = torch.rand(3, 1, 1, generator=g)
        img = torch.where(m[None], colour.expand(3, H, W), img)
        for prev in masks:
            prev &= ~m
        masks.append(m)
    keep = [i for i, m in enumerate(masks) if m.sum() > 30]
    masks = [masks[i] for i in keep]
    for m in masks:
        ys, xs = torch.where(m)
        boxes.append([xs.min().item(), ys.min().item(), xs.max().item() + 1, ys.max().item() + 1])
    return img.clamp(0, 1), torch.tensor(boxes, dtype=torch.float32), torch.stack(masks).to(torch.uint8)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--out", default="tests/fixtures/seg_small.safetensors")
    ap.add_argument("--rgbd", action="store_true", help="the RGB-D fixture from the RGB one (see the docstring)")
    args = ap.parse_args()
    if args.rgbd:
        return rgbd_fixture(args.out.replace("seg_small.safetensors", "seg_small_rgbd.safetensors"))
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    model = build(**CONFIG)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    model.train()
    for step in range(args.steps):
        imgs, targets = [], []
        for _ in range(4):
            img, boxes, masks = scene(g)
            imgs.append(img)
            targets.append({"boxes": boxes, "labels": torch.ones(len(boxes), dtype=torch.int64), "masks": masks})
        losses = model(imgs, targets)
        loss = sum(losses.values())
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % 25 == 0 or step == args.steps - 1:
            print(f"step {step:4d} loss {loss.item():.3f} " + " ".join(f"{k}={v.item():.3f}" for k, v in losses.items()), flush=True)
    model.eval()
    test_img, test_boxes, _ = scene(torch.Generator().manual_seed(12345))
    empty = torch.full((3, H, W), 0.5)
    feats = {}
    model.backbone.fpn.register_forward_hook(lambda m, i, o: feats.update(o))
    proposals = {}
    model.rpn.register_forward_hook(lambda m, i, o: proposals.update(p=o[0][0]))
    with torch.no_grad():
        out = model([test_img])[0]
        fpn = {k: v.clone() for k, v in feats.items()}
        props = proposals["p"].clone()
        out_empty = model([empty])[0]
    t = export(model)
    t.update({"input.image": test_img, "input.empty": empty, "out.proposals": props, "out.boxes": out["boxes"],
              "out.scores": out["scores"], "out.masks": out["masks"][:, 0], "out.empty_scores": out_empty["scores"]})
    for k, v in fpn.items():
        t[f"out.fpn.{k}"] = v
    cfg = {k: list(v) if isinstance(v, tuple) else v for k, v in CONFIG.items()}
    save_file({k: v.contiguous() for k, v in t.items()}, args.out, metadata={"ssgd.arch": "ssgd_seg", "ssgd.config": json.dumps(cfg)})
    print(f"test image: {len(test_boxes)} objects; model: {len(out['boxes'])} detections, scores {out['scores'][:6].tolist()}, "
          f"{len(props)} proposals; empty image: {len(out_empty['scores'])} detections")


def run_recorded(model, img):
    """torchvision's eval outputs on `img` with the FPN maps and the RPN proposals."""
    feats, proposals = {}, {}
    hooks = [model.backbone.fpn.register_forward_hook(lambda m, i, o: feats.update(o)),
             model.rpn.register_forward_hook(lambda m, i, o: proposals.update(p=o[0][0]))]
    with torch.no_grad():
        out = model([img])[0]
    for h in hooks:
        h.remove()
    return out, {k: v.clone() for k, v in feats.items()}, proposals["p"].clone()


def rgbd_fixture(out_path):
    from safetensors.torch import load_file
    rgb_fixture = load_file(out_path.replace("seg_small_rgbd.safetensors", "seg_small.safetensors"))
    state = {k: v for k, v in rgb_fixture.items() if not k.startswith(("input.", "out."))}
    state = widen_patch_embedding(state)
    g = torch.Generator().manual_seed(7)
    key = "backbone.body.features.0.0.weight"
    state[key][:, 3:] = torch.randn(state[key][:, 3:].shape, generator=g) * 0.3
    model = build(**CONFIG, input="rgbd")
    missing, unexpected = model.load_state_dict(state, strict=False)
    assert not unexpected and all(k.endswith("relative_position_index") for k in missing), (missing, unexpected)
    model.eval()
    img, _, masks = scene(torch.Generator().manual_seed(12345))
    rgb = (img * 255).round().clamp(0, 255)
    yy = torch.arange(H, dtype=torch.float32)[:, None].expand(H, W)
    depth = 0.75 + 0.2 * yy / H - 0.05 * masks.any(0).float()
    depth[torch.rand(H, W, generator=g) < 0.01] = 0.0
    depth[10:14, 20:30] = 0.0
    image = torch.cat([rgb / 255, depth_channel(fill_depth_holes(depth.numpy()))], 0)
    empty = torch.cat([torch.full((3, H, W), 0.5), torch.zeros(1, H, W)], 0)
    out, fpn, props = run_recorded(model, image)
    out_empty = run_recorded(model, empty)[0]
    t = export(model)
    t.update({"input.rgb": rgb.permute(1, 2, 0).contiguous(), "input.depth": depth, "input.image": image, "input.empty": empty,
              "out.proposals": props, "out.boxes": out["boxes"], "out.scores": out["scores"], "out.masks": out["masks"][:, 0],
              "out.empty_scores": out_empty["scores"]})
    for k, v in fpn.items():
        t[f"out.fpn.{k}"] = v
    cfg = {k: list(v) if isinstance(v, tuple) else v for k, v in CONFIG.items()}
    cfg["input"] = "rgbd"
    save_file({k: v.contiguous() for k, v in t.items()}, out_path, metadata={"ssgd.arch": "ssgd_seg", "ssgd.config": json.dumps(cfg)})
    print(f"RGB-D fixture: {len(out['boxes'])} detections, scores {out['scores'][:6].tolist()}, {len(props)} proposals; "
          f"empty image: {len(out_empty['scores'])} detections; wrote {out_path}")


if __name__ == "__main__":
    main()
