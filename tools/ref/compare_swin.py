#!/usr/bin/env python3
"""Full `swin_t` (seeded random weights) through `ssgd backbone --dump-dir` against torchvision at
224 x 224 and 480 x 640, printing the largest relative difference (max |diff| / max |torch|) of
every features module and normed stage.

Usage: .venv/bin/python -m tools.ref.compare_swin [--backend cpu gpu] [--sizes 224x224 640x480]
Build first: cargo build --release.
"""
import argparse
import json
import os
import subprocess
import tempfile

import numpy as np
import torch
from safetensors.torch import save_file

from tools.ref.swin_reference import export, randomise, swin_t_body


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", nargs="+", default=["cpu", "gpu"])
    ap.add_argument("--sizes", nargs="+", default=["224x224", "640x480"], help="WIDTHxHEIGHT")
    ap.add_argument("--ssgd", default="target/release/ssgd")
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="ssgd-swin-")
    torch.manual_seed(0)
    body = swin_t_body().eval()
    randomise(body, torch.Generator().manual_seed(0))
    weights = os.path.join(tmp, "swin_t.safetensors")
    save_file(export(body), weights)
    for size in args.sizes:
        w, h = (int(v) for v in size.lower().split("x"))
        x = torch.rand(1, 3, h, w, generator=torch.Generator().manual_seed(1)) * 4 - 2
        inp = os.path.join(tmp, f"input_{size}.npy")
        np.save(inp, x.numpy())
        with torch.no_grad():
            feats, stages = body(x)
        ref = {f"backbone.body.features.{i}": f for i, f in enumerate(feats)}
        ref.update({f"backbone.body.norms.{i}": s for i, s in enumerate(stages)})
        for backend in args.backend:
            dump = os.path.join(tmp, f"dump_{size}_{backend}")
            out = subprocess.run([args.ssgd, "backbone", "--input", inp, "--weights", weights, "--backend", backend, "--dump-dir", dump],
                                 capture_output=True, text=True)
            if out.returncode != 0:
                print(f"{size} {backend}: ssgd failed: {out.stderr.strip()}")
                continue
            info = json.loads(out.stdout)
            print(f"swin_t {w}x{h} on {backend} ({info['adapter']}): forward {info['forward_ms']:.1f} ms")
            for name, t in ref.items():
                got = np.load(os.path.join(dump, f"{name}.npy"))
                e = np.abs(got - t.numpy()).max() / max(np.abs(t.numpy()).max(), 1e-6)
                print(f"  {name:<28} {str(tuple(t.shape)):<20} max rel diff {e:.2e}")


if __name__ == "__main__":
    main()
