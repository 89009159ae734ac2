"""The focal lengths a network was trained at: `ssgd.config` `focal_px`, which ssgd's default
`--resize focal` reads to scale frames from other cameras (a 1280 x 720 RealSense, a wide-angle
Kinect) so that objects keep the size in pixels the network learnt.

`focal_px(scenes, scale)` measures the range over training scenes (each scene's camera.json fx
times the resize `scale(width, height)` the network's input went through), widened to at least
TOLERANCE about its middle: a network trained at one focal length (the top-down scenes' 615 px)
is not rescaled for cameras within 2.5 % of it.

`python -m tools.train.focal --weights W [W ...] --focal LO HI` writes a range into existing
weights (their tensors unchanged).
"""
import argparse
import json
import os

from tools.weights_config import update_config

TOLERANCE = 0.025


def focal_px(scene_dirs, scale=lambda width, height: 1.0):
    """[lo, hi] of fx x scale over the scenes that have a camera.json, or None if none has."""
    seen = []
    for d in scene_dirs:
        path = os.path.join(d, "camera.json")
        if os.path.exists(path):
            c = json.load(open(path))
            seen.append(c["fx"] * scale(c["width"], c["height"]))
    if not seen:
        return None
    lo, hi = min(seen), max(seen)
    mid = (lo + hi) / 2
    return [round(min(lo, mid * (1 - TOLERANCE)), 2), round(max(hi, mid * (1 + TOLERANCE)), 2)]


def declare(path, focal):
    """Rewrites `path` with `focal` as its ssgd.config focal_px, the tensors as they were."""
    update_config(path, {"focal_px": focal})


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", nargs="+", required=True)
    ap.add_argument("--focal", nargs=2, type=float, required=True, metavar=("LO", "HI"),
                    help="focal lengths in pixels of the network's input")
    args = ap.parse_args()
    lo, hi = args.focal
    if not 0 < lo <= hi:
        ap.error(f"--focal {lo} {hi}: expected 0 < LO <= HI")
    for w in args.weights:
        declare(w, [lo, hi])
        print(f"{w}: focal_px [{lo}, {hi}]")


if __name__ == "__main__":
    main()
