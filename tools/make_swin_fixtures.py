#!/usr/bin/env python3
"""Writes tests/fixtures/swin_small.safetensors: a seeded random small Swin body (embed 16,
depths [2,2,2,2], heads [2,2,4,4], window 7) under `backbone.body.*`, a 2 x 3 x 100 x 140 input
(not a multiple of the window: padding, and the shift switched off in the last stage) and
torchvision's outputs: `out.features.{0..7}` (NHWC) and `out.stage.{0..3}` (normed, NCHW).

Usage: .venv/bin/python tools/make_swin_fixtures.py
"""
import os
import sys

import torch
from safetensors.torch import save_file

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from swin_reference import SwinBody, export, randomise  # noqa: E402


def main():
    torch.manual_seed(3)
    g = torch.Generator().manual_seed(3)
    body = SwinBody(16, (2, 2, 2, 2), (2, 2, 4, 4), 7).eval()
    randomise(body, g)
    x = torch.rand(2, 3, 100, 140, generator=g) * 4 - 2
    with torch.no_grad():
        feats, stages = body(x)
    t = export(body)
    t["input"] = x
    for i, f in enumerate(feats):
        t[f"out.features.{i}"] = f.contiguous()
    for i, s in enumerate(stages):
        t[f"out.stage.{i}"] = s.contiguous()
    save_file(t, "tests/fixtures/swin_small.safetensors", metadata={"ssgd.arch": "swin"})
    print("wrote tests/fixtures/swin_small.safetensors:", [tuple(f.shape) for f in feats])


if __name__ == "__main__":
    main()
