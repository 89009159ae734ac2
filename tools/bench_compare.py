#!/usr/bin/env python3
"""Runs `ssgd bench` and tools/bench_torch.py on the same stage, weights and input in one go and
prints the ssgd/PyTorch latency ratio per configuration.

Usage: .venv/bin/python tools/bench_compare.py [--stage grasp|swin|segment] [--backend cpu|gpu] [--objects 1 10]
       [--sizes 224x224 640x480] [--iters 5] [--warmup 1] [--threads 2] [--ssgd target/release/ssgd]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))


def run(cmd, env=None):
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env).stdout
    return json.loads(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stage", default="grasp", choices=["grasp", "swin", "segment"])
    ap.add_argument("--backend", default="cpu")
    ap.add_argument("--sizes", nargs="+", default=["224x224", "640x480"], help="swin input sizes")
    ap.add_argument("--objects", type=int, nargs="+", default=[1, 10])
    ap.add_argument("--crop", type=int, default=224)
    ap.add_argument("--iters", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--grasp-weights")
    ap.add_argument("--torch-device", default="cpu")
    ap.add_argument("--ssgd", default="target/release/ssgd")
    args = ap.parse_args()
    weights = args.grasp_weights or os.path.join(tempfile.mkdtemp(), f"{args.stage}.safetensors")
    common = ["--iters", str(args.iters), "--warmup", str(args.warmup)]
    env = dict(os.environ, RAYON_NUM_THREADS=str(args.threads), MATMUL_NUM_THREADS=str(args.threads))
    torch_base = [sys.executable, os.path.join(HERE, "bench_torch.py"), "--stage", args.stage, "--threads", str(args.threads),
                  "--device", args.torch_device] + common
    ssgd_base = [args.ssgd, "bench", "--stage", args.stage, "--backend", args.backend] + common
    rows = []
    configs = [["--objects", str(n), "--crop", str(args.crop)] for n in args.objects] if args.stage == "grasp" \
        else [["--size", s] for s in args.sizes]
    wflag = "--grasp-weights" if args.stage == "grasp" else "--seg-weights"
    for i, cfg in enumerate(configs):
        have = args.grasp_weights or i > 0
        t = run(torch_base + cfg + ([wflag, weights] if have else ["--save-weights", weights]))
        s = run(ssgd_base + cfg + [wflag, weights], env)
        rows.append((" ".join(cfg), s, t))
    print(f"{'stage':<7}{'config':<22}{'ssgd ' + args.backend + ' ms':>16}  {'torch ' + args.torch_device + ' ms':>16}  ratio ssgd/torch")
    for cfg, s, t in rows:
        a, b = s["latency_ms"]["median"], t["latency_ms"]["median"]
        print(f"{args.stage:<7}{cfg:<22}{a:>16.1f}  {b:>16.1f}  {a / b:.2f}")
    print(f"ssgd adapter: {rows[0][1]['adapter']}; torch {rows[0][2]['torch']} on {rows[0][2]['adapter']}")


if __name__ == "__main__":
    main()
