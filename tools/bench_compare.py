#!/usr/bin/env python3
"""Runs `ssgd bench` and tools/bench_torch.py on the same stage, weights and input in one go and
prints the ssgd/PyTorch latency ratio per configuration.

Usage: .venv/bin/python tools/bench_compare.py [--backend cpu|gpu] [--objects 1 10] [--iters 5]
       [--warmup 1] [--threads 2] [--grasp-weights W] [--ssgd target/release/ssgd]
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
    ap.add_argument("--backend", default="cpu")
    ap.add_argument("--objects", type=int, nargs="+", default=[1, 10])
    ap.add_argument("--size", type=int, default=224)
    ap.add_argument("--iters", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--grasp-weights")
    ap.add_argument("--torch-device", default="cpu")
    ap.add_argument("--ssgd", default="target/release/ssgd")
    args = ap.parse_args()
    weights = args.grasp_weights or os.path.join(tempfile.mkdtemp(), "grasp_c32.safetensors")
    common = ["--size", str(args.size), "--iters", str(args.iters), "--warmup", str(args.warmup)]
    env = dict(os.environ, RAYON_NUM_THREADS=str(args.threads))
    rows = []
    for n in args.objects:
        torch_cmd = [sys.executable, os.path.join(HERE, "bench_torch.py"), "--objects", str(n), "--threads", str(args.threads),
                     "--device", args.torch_device] + common
        torch_cmd += ["--grasp-weights", weights] if args.grasp_weights else ["--save-weights", weights]
        t = run(torch_cmd)
        s = run([args.ssgd, "bench", "--stage", "grasp", "--backend", args.backend, "--grasp-weights", weights, "--objects", str(n)] + common, env)
        rows.append((n, s, t))
    print(f"{'stage':<8}{'N':>4}  {'ssgd ' + args.backend + ' ms':>16}  {'torch ' + args.torch_device + ' ms':>16}  ratio ssgd/torch")
    for n, s, t in rows:
        a, b = s["latency_ms"]["median"], t["latency_ms"]["median"]
        print(f"{'grasp':<8}{n:>4}  {a:>16.1f}  {b:>16.1f}  {a / b:.2f}")
    print(f"ssgd adapter: {rows[0][1]['adapter']}; torch {rows[0][2]['torch']} on {rows[0][2]['adapter']}")


if __name__ == "__main__":
    main()
