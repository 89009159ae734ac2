#!/usr/bin/env python3
"""Writes tests/fixtures/metric/: the rectangle metric and the Cornell / Jacquard readers as
GR-ConvNet's evaluation computes them (its `utils/dataset_processing/grasp.py` logic, ported
line for line below, with skimage's `draw.polygon`), for the Rust tests to match exactly.

  cases.json      predicted grasps against ground-truth rectangles: max IoU and the verdict
  readers.json    the rectangles GR-ConvNet reads from the files below, and the Cornell crop
  cornell/        a tiny Cornell-layout sample (pcd0100r.png, pcd0100d.tiff, pcd0100cpos.txt)
  jacquard/       a tiny Jacquard-layout sample (0_test_RGB.png, 0_test_perfect_depth.tiff,
                  0_test_grasps.txt)

Usage: .venv/bin/python tools/make_metric_fixtures.py [--out tests/fixtures/metric]
"""
import argparse
import json
import os

import numpy as np
from PIL import Image
from skimage.draw import polygon


# ---- GR-ConvNet's grasp.py (the parts its evaluation uses) ----
def _gr_text_to_no(l, offset=(0, 0)):
    x, y = l.split()
    return [int(round(float(y))) - offset[0], int(round(float(x))) - offset[1]]


class GraspRectangle:
    def __init__(self, points):
        self.points = points  # (row, col)

    @property
    def angle(self):
        dx = self.points[1, 1] - self.points[0, 1]
        dy = self.points[1, 0] - self.points[0, 0]
        return (np.arctan2(-dy, dx) + np.pi / 2) % np.pi - np.pi / 2

    def polygon_coords(self, shape=None):
        return polygon(self.points[:, 0], self.points[:, 1], shape)

    def iou(self, gr, angle_threshold=np.pi / 6):
        if abs((self.angle - gr.angle + np.pi / 2) % np.pi - np.pi / 2) > angle_threshold:
            return 0
        rr1, cc1 = self.polygon_coords()
        rr2, cc2 = polygon(gr.points[:, 0], gr.points[:, 1])
        try:
            r_max = max(rr1.max(), rr2.max()) + 1
            c_max = max(cc1.max(), cc2.max()) + 1
        except ValueError:
            return 0
        canvas = np.zeros((r_max, c_max))
        canvas[rr1, cc1] += 1
        canvas[rr2, cc2] += 1
        union = np.sum(canvas > 0)
        if union == 0:
            return 0
        intersection = np.sum(canvas == 2)
        return intersection / union


class Grasp:
    def __init__(self, center, angle, length=60, width=30):
        self.center = center
        self.angle = angle
        self.length = length
        self.width = width

    @property
    def as_gr(self):
        xo = np.cos(self.angle)
        yo = np.sin(self.angle)
        y1 = self.center[0] + self.length / 2 * yo
        x1 = self.center[1] - self.length / 2 * xo
        y2 = self.center[0] - self.length / 2 * yo
        x2 = self.center[1] + self.length / 2 * xo
        return GraspRectangle(np.array([
            [y1 - self.width / 2 * xo, x1 - self.width / 2 * yo],
            [y2 - self.width / 2 * xo, x2 - self.width / 2 * yo],
            [y2 + self.width / 2 * xo, x2 + self.width / 2 * yo],
            [y1 + self.width / 2 * xo, x1 + self.width / 2 * yo],
        ]).astype(np.float64))

    def max_iou(self, grs):
        self_gr = self.as_gr
        max_iou = 0
        for gr in grs:
            max_iou = max(max_iou, self_gr.iou(gr))
        return max_iou


def load_from_cornell_file(fname):
    grs = []
    with open(fname) as f:
        while True:
            p0 = f.readline()
            if not p0:
                break
            p1, p2, p3 = f.readline(), f.readline(), f.readline()
            try:
                gr = np.array([_gr_text_to_no(p0), _gr_text_to_no(p1), _gr_text_to_no(p2), _gr_text_to_no(p3)])
                grs.append(GraspRectangle(gr))
            except ValueError:
                continue
    return grs


def load_from_jacquard_file(fname, scale=1.0):
    grs = []
    with open(fname) as f:
        for l in f:
            x, y, theta, w, h = [float(v) for v in l[:-1].split(';')]
            grs.append(Grasp(np.array([y, x]), -theta / 180.0 * np.pi, w, h).as_gr)
    for g in grs:
        g.points = g.points * scale
    return grs


def cornell_center_crop(grs, width, height, output_size=224):
    center = np.vstack([g.points for g in grs]).mean(axis=0).astype(int)
    left = max(0, min(center[1] - output_size // 2, width - output_size))
    top = max(0, min(center[0] - output_size // 2, height - output_size))
    return int(left), int(top)
# ---- end of GR-ConvNet's logic ----


def write_sample(d, prefix, size, colours, depths, box, names, lines):
    """One sample: an RGB PNG and a float depth TIFF of `size` (w, h) with a box (rows, cols)
    in the foreground colour and depth, and its rectangle file; returns the rectangle file."""
    os.makedirs(d, exist_ok=True)
    (w, h), (r0, r1, c0, c1) = size, box
    rgb = np.full((h, w, 3), colours[0], np.uint8)
    rgb[r0:r1, c0:c1] = colours[1]
    Image.fromarray(rgb).save(os.path.join(d, prefix + names[0]))
    depth = np.full((h, w), depths[0], np.float32)
    depth[r0:r1, c0:c1] = depths[1]
    Image.fromarray(depth, mode="F").save(os.path.join(d, prefix + names[1]))
    path = os.path.join(d, prefix + names[2])
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return path


def f32(v):
    return float(np.float32(v))


def xy(gr):
    """(x, y) corners, the Rust GraspPolygon's order."""
    return [[float(p[1]), float(p[0])] for p in gr.points]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="tests/fixtures/metric")
    args = ap.parse_args()
    rng = np.random.default_rng(7)
    os.makedirs(args.out, exist_ok=True)

    cases = []

    def case(name, pred, truth):
        g = Grasp(np.array([pred["y"], pred["x"]]), pred["angle"], pred["length"], pred["width"])
        m = g.max_iou(truth)
        cases.append({"name": name, "pred": pred, "truth": [xy(t) for t in truth], "max_iou": float(m), "correct": bool(m > 0.25)})

    base = {"x": 50.0, "y": 50.0, "angle": 0.0, "length": 40.0, "width": 20.0}
    t0 = Grasp(np.array([50.0, 50.0]), 0.0, 40.0, 20.0).as_gr
    case("identical", base, [t0])
    for deg in (29.0, 31.0, 179.0, -29.0, -31.0):
        case(f"rotated_{deg:g}", dict(base, angle=f32(np.deg2rad(deg))), [t0])
    for d in (22.0, 24.0, 25.0, 26.0):
        case(f"shifted_{d:g}", dict(base, x=50.0 + d), [t0])
    for i in range(150):
        # Cornell-like integer rectangles and predictions near them (f32 values, as ssgd holds them).
        cx, cy = rng.uniform(20, 200, 2)
        gts = []
        for _ in range(rng.integers(1, 4)):
            a = rng.uniform(-np.pi / 2, np.pi / 2)
            g = Grasp(np.array([cy + rng.normal(0, 4), cx + rng.normal(0, 4)]), a, rng.uniform(15, 70), rng.uniform(8, 35)).as_gr
            g.points = np.round(g.points)
            gts.append(g)
        pred = {"x": f32(cx + rng.normal(0, 8)), "y": f32(cy + rng.normal(0, 8)), "angle": f32(rng.uniform(-np.pi, np.pi)),
                "length": f32(rng.uniform(10, 80)), "width": f32(rng.uniform(5, 40))}
        case(f"random_{i}", pred, gts)
    with open(os.path.join(args.out, "cases.json"), "w") as f:
        json.dump(cases, f)

    # Cornell layout: 256 x 240 (Cornell frames are 640 x 480; the reader takes any size).
    w, h = 256, 240
    lines = ["120.5 101.5", "170.3 99.7", "171.0 121.4", "121.2 122.9",  # a rectangle (ties to even)
             "140 95", "NaN 96", "141 160", "139 158",                    # NaN: skipped
             "100 110", "180 111", "181.49 130.51", "99.5 129.5",
             "10 10", "20 20"]                                              # truncated: skipped
    cpath = write_sample(os.path.join(args.out, "cornell", "01"), "pcd0100", (w, h), (200, (180, 40, 40)), (0.70, 0.65),
                         (100, 160, 90, 190), ("r.png", "d.tiff", "cpos.txt"), lines)
    cgrs = load_from_cornell_file(cpath)
    crop = cornell_center_crop(cgrs, w, h)

    jw = 256
    jlines = ["125.0;130.0;0.0;60.0;20.0", "124.5;128.25;45.5;55.0;18.0", "126;131;-80;40;15"]
    jpath = write_sample(os.path.join(args.out, "jacquard"), "0_test", (jw, jw), (90, (30, 160, 60)), (1.5, 1.42),
                         (80, 180, 100, 150), ("_RGB.png", "_perfect_depth.tiff", "_grasps.txt"), jlines)
    jgrs = load_from_jacquard_file(jpath, scale=224 / 1024.0)
    jgrs_224 = load_from_jacquard_file(jpath, scale=224 / jw)
    with open(os.path.join(args.out, "readers.json"), "w") as f:
        json.dump({"cornell": [xy(g) for g in cgrs], "cornell_crop": list(crop), "cornell_size": [w, h],
                   "jacquard_scale_224_1024": [xy(g) for g in jgrs], "jacquard_scale_224_256": [xy(g) for g in jgrs_224],
                   "jacquard_angles": [float(g.angle) for g in jgrs]}, f)
    print(f"wrote {len(cases)} metric cases, {len(cgrs)} Cornell and {len(jgrs)} Jacquard rectangles to {args.out}")


if __name__ == "__main__":
    main()
