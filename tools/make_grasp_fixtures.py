#!/usr/bin/env python3
"""Writes the grasp-stage fixtures under tests/fixtures/:

- grasp_net.safetensors: a seeded random SS-GD grasp net (C = 8, non-trivial batch norms), a
  random Mask-D batch `input` (N = 3, 4 x 64 x 64) and PyTorch's `out.pos/cos/sin/width`; the
  net's config in metadata.
- grconvnet_small.safetensors: a seeded random grconvnet3 (channel_size 8) with an RGB-D input
  normalised by GR-ConvNet's rule and its four outputs (no fetched weights involved).
- postprocess.safetensors: synthetic raw maps, the published GR-ConvNet decoding of them (skimage
  gaussian smoothing, sigma 2/2/1, mode nearest, truncate 4) and its peaks
  (peak_local_max(min_distance=20, threshold_abs=0.2)), plus preprocessing cases for
  `grconvnet_input` and `mask_d_input`.

Usage: .venv/bin/python tools/make_grasp_fixtures.py   (needs torch, safetensors, scipy, scikit-image)
"""
import json
import os
import sys

import numpy as np
import torch
from safetensors.torch import save_file
from skimage.feature import peak_local_max
from skimage.filters import gaussian

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from grasp_models import (GenerativeResnet, SSGDGraspNet, grconvnet_input,  # noqa: E402
                          mask_d_input, randomise_batch_norms, state_dict_for_export)

OUT = "tests/fixtures"


def grasp_net_fixture():
    g = torch.Generator().manual_seed(7)
    torch.manual_seed(7)
    net = SSGDGraspNet(channels=8).eval()
    randomise_batch_norms(net, g)
    x = torch.rand(3, 4, 64, 64, generator=g) * 2 - 1
    with torch.no_grad():
        pos, cos, sin, width = net(x)
    t = state_dict_for_export(net)
    t.update({"input": x, "out.pos": pos, "out.cos": cos, "out.sin": sin, "out.width": width})
    meta = {"ssgd.arch": "ssgd_grasp", "ssgd.config": json.dumps({"channels": 8, "blocks": 5, "se": True, "reduction": 16})}
    save_file({k: v.contiguous() for k, v in t.items()}, f"{OUT}/grasp_net.safetensors", metadata=meta)


def synthetic_crop(g, size=64):
    """One synthetic object crop: background, an ellipse or rectangle raised above the table;
    returns (Mask-D input 4 x S x S, quality, cos, sin, width/150 targets)."""
    from grasp_targets import grasp_maps
    yy, xx = np.mgrid[0:size, 0:size]
    cx, cy = size / 2 + g.uniform(-6, 6), size / 2 + g.uniform(-6, 6)
    a, b = g.uniform(6, 22), g.uniform(4, 12)
    t = g.uniform(0, np.pi)
    u = (xx - cx) * np.cos(t) + (yy - cy) * np.sin(t)
    v = -(xx - cx) * np.sin(t) + (yy - cy) * np.cos(t)
    mask = ((u / a) ** 2 + (v / b) ** 2 <= 1) if g.random() < 0.5 else ((np.abs(u) <= a) & (np.abs(v) <= b))
    rgb = np.ones((size, size, 3)) * g.uniform(60, 200, 3) + g.normal(0, 8, (size, size, 3))
    rgb[mask] = g.uniform(0, 255, 3)
    depth = 0.6 - mask * g.uniform(0.02, 0.08) + g.normal(0, 0.001, (size, size))
    x = mask_d_input(rgb.clip(0, 255).astype(np.float32), depth.astype(np.float32), mask.astype(np.float32))[0]
    q, ang, wid = grasp_maps(mask)
    return x, q, np.cos(2 * ang), np.sin(2 * ang), wid / 150.0


def trained_grasp_fixture(steps=300):
    """An SS-GD grasp net (C = 8) trained briefly on synthetic crops, so that its quality maps
    have clear peaks (for end-to-end tests whose grasps must not be ties)."""
    torch.manual_seed(21)
    g = np.random.default_rng(21)
    net = SSGDGraspNet(channels=8)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    for step in range(steps):
        batch = [synthetic_crop(g) for _ in range(8)]
        x = torch.stack([b[0] for b in batch])
        targets = [torch.tensor(np.stack([b[i] for b in batch]), dtype=torch.float32)[:, None] for i in range(1, 5)]
        outs = net(x)
        loss = sum(torch.nn.functional.smooth_l1_loss(o, t) for o, t in zip(outs, targets))
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % 100 == 0 or step == steps - 1:
            print(f"grasp net step {step} loss {loss.item():.4f}")
    net.eval()
    meta = {"ssgd.arch": "ssgd_grasp", "ssgd.config": json.dumps({"channels": 8, "blocks": 5, "se": True, "reduction": 16}),
            "ssgd.training": f"{steps} Adam steps on synthetic ellipse/rectangle crops (tools/make_grasp_fixtures.py)"}
    save_file(state_dict_for_export(net), f"{OUT}/grasp_net_trained.safetensors", metadata=meta)


def grconvnet_fixture():
    g = torch.Generator().manual_seed(11)
    torch.manual_seed(11)
    net = GenerativeResnet(channel_size=8).eval()
    randomise_batch_norms(net, g)
    rng = np.random.default_rng(11)
    rgb = rng.integers(0, 256, (48, 56, 3)).astype(np.float32)
    depth = (0.6 + 0.1 * rng.random((48, 56))).astype(np.float32)
    x = grconvnet_input(rgb, depth)
    with torch.no_grad():
        pos, cos, sin, width = net(x)
    t = state_dict_for_export(net)
    t.update({"rgb": torch.tensor(rgb), "depth": torch.tensor(depth), "input": x,
              "out.pos": pos, "out.cos": cos, "out.sin": sin, "out.width": width})
    save_file({k: v.contiguous() for k, v in t.items()}, f"{OUT}/grconvnet_small.safetensors", metadata={"ssgd.arch": "grconvnet3"})


def published_decoding(pos, cos, sin, width):
    """GR-ConvNet's inference/post_process.py: post_process_output."""
    q = pos.squeeze()
    ang = (torch.atan2(torch.tensor(sin), torch.tensor(cos)) / 2.0).numpy().squeeze()
    w = width.squeeze() * 150.0
    return (gaussian(q, 2.0, preserve_range=True), gaussian(ang, 2.0, preserve_range=True),
            gaussian(w, 1.0, preserve_range=True))


def postprocess_fixture():
    rng = np.random.default_rng(5)
    t = {}
    cases = []
    for i, (h, w) in enumerate([(96, 128), (64, 64), (120, 90)]):
        yy, xx = np.mgrid[0:h, 0:w]
        pos = np.zeros((h, w))
        for _ in range(6):
            cy, cx, s, a = rng.uniform(15, h - 15), rng.uniform(15, w - 15), rng.uniform(3, 10), rng.uniform(0.3, 1.0)
            pos += a * np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * s * s))
        pos += rng.normal(0, 0.02, (h, w))
        ang = rng.uniform(-np.pi / 2, np.pi / 2, (h, w))
        cos, sin = np.cos(2 * ang) * rng.uniform(0.5, 1.5, (h, w)), np.sin(2 * ang) * rng.uniform(0.5, 1.5, (h, w))
        width = rng.uniform(0.05, 0.4, (h, w))
        raw = [a.astype(np.float32)[None, None] for a in (pos, cos, sin, width)]
        q, angle, wpx = published_decoding(*raw)
        peaks = peak_local_max(q, min_distance=20, threshold_abs=0.2, num_peaks=10)
        name = f"case{i}"
        for k, v in zip(("pos", "cos", "sin", "width"), raw):
            t[f"{name}.{k}"] = torch.tensor(v)
        t[f"{name}.q"] = torch.tensor(q.astype(np.float32))
        t[f"{name}.angle"] = torch.tensor(angle.astype(np.float32))
        t[f"{name}.width_px"] = torch.tensor(wpx.astype(np.float32))
        # Exact float64 decodings at the peaks, for the 1e-5 angle/width check.
        cases.append({"name": name, "peaks": peaks.tolist(),
                      "peak_angle": [float(angle[r, c]) for r, c in peaks],
                      "peak_width": [float(wpx[r, c]) for r, c in peaks],
                      "peak_q": [float(q[r, c]) for r, c in peaks]})
    # Preprocessing: GR-ConvNet normalisation and Mask-D.
    rgb = rng.integers(0, 256, (30, 40, 3)).astype(np.float32)
    depth = (0.5 + 0.8 * rng.random((30, 40))).astype(np.float32)
    mask = (rng.random((30, 40)) > 0.5).astype(np.float32)
    t["pre.rgb"], t["pre.depth"], t["pre.mask"] = torch.tensor(rgb), torch.tensor(depth), torch.tensor(mask)
    t["pre.grconvnet"] = grconvnet_input(rgb, depth)
    t["pre.mask_d"] = mask_d_input(rgb, depth, mask)
    save_file({k: v.contiguous().float() for k, v in t.items()}, f"{OUT}/postprocess.safetensors",
              metadata={"ssgd.cases": json.dumps(cases)})


def check_reference_against_golden():
    """Our GenerativeResnet with the shared converted weights reproduces the shared golden outputs."""
    from safetensors.torch import load_file
    import os
    ref = "../shared/grconvnet/grconvnet3-cornell-rgbd-ch16.safetensors"
    if not os.path.exists(ref):
        print("../shared/grconvnet absent: golden check skipped")
        return
    net = GenerativeResnet(channel_size=16).eval()
    missing = net.load_state_dict(load_file(ref), strict=False)
    assert all(k.endswith("num_batches_tracked") for k in missing.missing_keys), missing
    x = torch.tensor(np.load("../shared/grconvnet/golden_input.npy"))
    with torch.no_grad():
        outs = net(x)
    for name, o in zip(("pos", "cos", "sin", "width"), outs):
        gold = torch.tensor(np.load(f"../shared/grconvnet/golden_{name}.npy"))
        print(f"reference GenerativeResnet vs golden {name}: max abs diff {(o - gold).abs().max().item():.3g}")


if __name__ == "__main__":
    grasp_net_fixture()
    grconvnet_fixture()
    postprocess_fixture()
    trained_grasp_fixture()
    check_reference_against_golden()
    print("wrote tests/fixtures/{grasp_net,grconvnet_small,postprocess}.safetensors")
