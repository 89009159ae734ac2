#!/usr/bin/env python3
"""Runs `ssgd bench` and tools/bench/bench_torch.py on the same stages, weights, inputs and thread
count in one go and prints the ssgd/PyTorch latency ratio per configuration (below 1: ssgd is
faster).

Stages and their configurations:
  grasp    the SS-GD net (seeded random, C = 32, saved by bench_torch for both) on --objects crops
  swin     seeded random swin_t on each of --sizes
  segment  the segmentation model (seeded random swin_t Mask R-CNN at 480/640) on --sizes
  all      the cascade on the example scene with the shipped weights (weights/)

Usage: .venv/bin/python -m tools.bench.bench_compare [--stages grasp swin segment all] [--backend cpu|gpu]
       [--objects 1 10] [--sizes 224x224 640x480] [--iters 5] [--warmup 1] [--threads 2]
       [--torch-device cpu|cuda] [--ssgd target/release/ssgd] [--json out.json]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile



def run(cmd):
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def configs(stage, args):
    if stage == "grasp":
        return [["--objects", str(n), "--crop", str(args.crop)] for n in args.objects]
    if stage == "all":
        return [[]]
    return [["--size", s] for s in (args.sizes if stage == "swin" else args.segment_sizes)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stages", nargs="+", default=["grasp", "swin", "segment", "all"], choices=["grasp", "swin", "segment", "all"])
    ap.add_argument("--backend", default="cpu")
    ap.add_argument("--sizes", nargs="+", default=["224x224", "640x480"], help="swin input sizes")
    ap.add_argument("--segment-sizes", nargs="+", default=["640x480"], help="segment input sizes")
    ap.add_argument("--objects", type=int, nargs="+", default=[1, 10])
    ap.add_argument("--crop", type=int, default=224)
    ap.add_argument("--iters", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--torch-device", default="cpu")
    ap.add_argument("--ssgd", default="target/release/ssgd")
    ap.add_argument("--json", help="also write the rows here")
    args = ap.parse_args()
    tmp = tempfile.mkdtemp()
    common = ["--iters", str(args.iters), "--warmup", str(args.warmup)]
    rows = []
    for stage in args.stages:
        weights = os.path.join(tmp, f"{stage}.safetensors")
        wflag = {"grasp": "--grasp-weights", "swin": "--seg-weights", "segment": "--seg-weights"}.get(stage)
        for i, cfg in enumerate(configs(stage, args)):
            torch_cmd = [sys.executable, "-m", "tools.bench.bench_torch", "--stage", stage, "--threads", str(args.threads),
                         "--device", args.torch_device] + common + cfg
            ssgd_cmd = [args.ssgd, "bench", "--stage", stage, "--backend", args.backend, "--threads", str(args.threads)] + common + cfg
            if wflag:
                torch_cmd += [wflag, weights] if i > 0 else ["--save-weights", weights]
                ssgd_cmd += [wflag, weights]
            t = run(torch_cmd)
            s = run(ssgd_cmd)
            rows.append({"stage": stage, "config": " ".join(cfg) or "example scene", "ssgd": s, "torch": t})
            print(f"{stage} {' '.join(cfg)}: ssgd {s['latency_ms']['median']:.1f} ms, torch {t['latency_ms']['median']:.1f} ms", file=sys.stderr, flush=True)
    print(f"{'stage':<8}{'config':<26}{'ssgd ' + args.backend + ' ms':>14}{'GFLOP/s':>9}  {'torch ' + args.torch_device + ' ms':>14}  ratio ssgd/torch")
    for r in rows:
        a, b = r["ssgd"]["latency_ms"]["median"], r["torch"]["latency_ms"]["median"]
        print(f"{r['stage']:<8}{r['config']:<26}{a:>14.1f}{r['ssgd']['gflop_per_s']:>9.1f}  {b:>14.1f}  {a / b:.2f}")
    print(f"ssgd adapter: {rows[0]['ssgd']['adapter']} ({rows[0]['ssgd']['threads']} threads); torch {rows[0]['torch']['torch']} on {rows[0]['torch']['adapter']}")
    if args.json:
        json.dump(rows, open(args.json, "w"), indent=1)


if __name__ == "__main__":
    main()
