#!/usr/bin/env python3
"""The GR-ConvNet check: converts the official checkpoint with the project's converter, checks it
equals the shared safetensors, then runs `ssgd grasp --model grconvnet --dump-dir` on an RGB-D
input and compares ssgd's input, raw maps and decoded top grasp with PyTorch's (reference
GenerativeResnet + GR-ConvNet's normalisation and published decoding).

Usage: .venv/bin/python -m tools.ref.check_grconvnet [--rgb R.png --depth D.png] [--backend cpu|gpu]
Defaults: the shared golden crop. Build first: cargo build --release.
"""
import argparse
import json
import os
import subprocess
import tempfile

import numpy as np
import torch
from PIL import Image
from safetensors.torch import load_file
from skimage.feature import peak_local_max
from skimage.filters import gaussian

from tools import paths
from tools.ref.convert_grconvnet import convert
from tools.ref.grasp_models import GenerativeResnet, grconvnet_input

SHARED = os.path.join(paths.SHARED, "grconvnet")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rgb", default=os.path.join(SHARED, "golden_rgb.png"))
    ap.add_argument("--depth", default=os.path.join(SHARED, "golden_depth_mm.png"), help="16-bit PNG, millimetres")
    ap.add_argument("--backend", default="cpu")
    ap.add_argument("--ssgd", default="target/release/ssgd")
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="ssgd-grconvnet-")
    ours = os.path.join(tmp, "grconvnet3.safetensors")
    sd = convert(os.path.join(SHARED, "cornell-rgbd-grconvnet3-drop1-ch16-epoch30.pt"), ours)
    ref = load_file(os.path.join(SHARED, "grconvnet3-cornell-rgbd-ch16.safetensors"))
    same = set(sd) == set(ref) and all(torch.equal(sd[k], ref[k]) for k in sd)
    print(f"converter output equals the shared safetensors: {same}")

    rgb = np.asarray(Image.open(args.rgb).convert("RGB"), dtype=np.float32)
    depth = np.asarray(Image.open(args.depth), dtype=np.float32) / 1000.0
    h, w = depth.shape
    net = GenerativeResnet(channel_size=16).eval()
    net.load_state_dict(ref, strict=False)
    x = grconvnet_input(rgb, depth)
    ph, pw = -(-h // 4) * 4, -(-w // 4) * 4
    xp = torch.nn.functional.pad(x, (0, pw - w, 0, ph - h))
    with torch.no_grad():
        maps = [m[..., :h, :w] for m in net(xp)]

    dump = os.path.join(tmp, "dump")
    out = subprocess.run([args.ssgd, "grasp", "--rgb", args.rgb, "--depth", args.depth, "--grasp-weights", ours,
                          "--model", "grconvnet", "--backend", args.backend, "--dump-dir", dump],
                         check=True, capture_output=True, text=True).stdout
    result = json.loads(out)
    print(f"ssgd ran on {result['backend']} ({result['adapter']}), network {result['timings_ms']['network']:.1f} ms")
    print(f"input: max |diff| {np.abs(np.load(os.path.join(dump, 'grasp.input.npy'))[..., :h, :w] - x.numpy()).max():.3g}")
    for name, m in zip(("pos", "cos", "sin", "width"), maps):
        d = np.abs(np.load(os.path.join(dump, f"grasp.{name}.npy")) - m.numpy()).max()
        print(f"{name}: max |diff| {d:.3g} (range {m.abs().max().item():.3g})")

    q = gaussian(maps[0].numpy().squeeze(), 2.0, preserve_range=True)
    ang = gaussian((torch.atan2(maps[2], maps[1]) / 2.0).numpy().squeeze(), 2.0, preserve_range=True)
    wid = gaussian(maps[3].numpy().squeeze() * 150.0, 1.0, preserve_range=True)
    peaks = peak_local_max(q, min_distance=20, threshold_abs=0.2, num_peaks=1)
    if len(peaks) == 0:
        print(f"PyTorch decoding finds no grasp; ssgd finds {len(result['grasps'])}")
        return
    r, c = peaks[0]
    g = result["grasps"][0] if result["grasps"] else None
    same_top = g is not None and (g["pixel"]["y"], g["pixel"]["x"]) == (r, c)
    print(f"PyTorch top grasp: row {r} col {c} angle {ang[r, c]:.6f} width {wid[r, c]:.4f} px quality {q[r, c]:.5f}")
    if g:
        print(f"ssgd    top grasp: row {g['pixel']['y']:.0f} col {g['pixel']['x']:.0f} angle {g['angle_rad']:.6f} "
              f"width {g['width_open_px']:.4f} px quality {g['quality']:.5f}")
    print(f"decoded top grasp identical: {same_top and abs(g['angle_rad'] - ang[r, c]) < 1e-5 and abs(g['width_open_px'] - wid[r, c]) < 1e-3}")


if __name__ == "__main__":
    main()
