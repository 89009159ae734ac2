#!/usr/bin/env python3
"""The Python side's cost per detect: wall time of Detector.detect against the Rust cascade's
own total (timings_ms["total"]), on the example pile.

    python examples/python/bench_overhead.py [--backend cpu] [--iters 10]
"""

import argparse
import os
import statistics
import time

import ssgd

EXAMPLE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scene_pile")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--backend", default="cpu", choices=["auto", "gpu", "cpu"])
    p.add_argument("--iters", type=int, default=10)
    p.add_argument("--warmup", type=int, default=2)
    a = p.parse_args()
    rgb, depth = ssgd.read_frame(os.path.join(EXAMPLE, "rgb.png"), os.path.join(EXAMPLE, "depth.png"))
    K = ssgd.read_camera(os.path.join(EXAMPLE, "camera.json"))
    det = ssgd.Detector(backend=a.backend)
    walls, rust = [], []
    for i in range(a.warmup + a.iters):
        t = time.perf_counter()
        r = det.detect(rgb, depth, K)
        wall = (time.perf_counter() - t) * 1e3
        if i >= a.warmup:
            walls.append(wall)
            rust.append(r.timings_ms["total"])
    over = [w - r for w, r in zip(walls, rust)]
    print(f"{det.adapter}: detect {statistics.median(walls):.1f} ms median, the Rust cascade {statistics.median(rust):.1f} ms; "
          f"Python side {statistics.median(over):.2f} ms median ({min(over):.2f} - {max(over):.2f}) over {a.iters} calls")


if __name__ == "__main__":
    main()
