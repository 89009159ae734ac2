#!/usr/bin/env python3
"""Checks executed grasp labels where they are used: in generated clutter. For each of --count
top-style piles (the generator's drop_pile on the --split models, random_urdfs narrowed to the
labelled ones), every visible object with placed labels (gen_scenes.executed_labeller: its model's
labels through its pose, collision-filtered, centre on its visible mask) gets one of them, drawn
at random, executed with the simulated gripper from the pile's state, and then its mask's
minor-axis (PCA) label executed the same way; prints how many of each held.

Usage: .venv/bin/python -m tools.scenes.check_placed_labels [--count 15] [--seed 300] [--labels data/grasp_labels]
"""
import argparse
import os

import numpy as np
import pybullet as p

from tools import paths
from tools.scenes import gen_scenes as gs
from tools.scenes.sim_gripper import Gripper, execute


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--count", type=int, default=15, help="piles")
    ap.add_argument("--seed", type=int, default=300)
    ap.add_argument("--split", choices=["train", "test"], default="train")
    ap.add_argument("--labels", default=os.path.join(paths.DATA, "grasp_labels"), help="the label cache root")
    args = ap.parse_args()
    root = os.path.join(args.labels, args.split)
    if not os.path.isdir(root):
        ap.error(f"no labels under {root} (run tools/scenes/grasp_labels.py)")
    p.connect(p.DIRECT)
    gs.URDF_POOL[args.split] = [i for i in gs.URDF_POOL[args.split] if os.path.exists(os.path.join(root, f"urdf-{i:03d}.json"))] or gs.URDF_POOL[args.split]
    rng = np.random.default_rng(args.seed)
    pick = np.random.default_rng(args.seed + 1)
    camera = {"fx": gs.F, "fy": gs.F, "cx": (gs.W - 1) / 2, "cy": (gs.H - 1) / 2}
    placed = pca = n = 0
    for i in range(args.count):
        gs.reset_world()
        gs.table(rng, args.split, 0.0, "all")
        bodies = gs.drop_pile(rng, args.split, int(rng.integers(3, 13)), (0.13, 0.1))
        _, depth, seg, view = gs.render(rng)
        labeller = gs.executed_labeller(view, camera, root)
        grip = Gripper()
        state = p.saveState()
        for b in bodies:
            m = seg == b
            if m.sum() < 150:
                continue
            rects = labeller(b, m)
            if not rects:
                continue
            tried = []
            for cx, cy, ang, wo in (rects[int(pick.integers(len(rects)))][:4], gs.grasp_rectangle(m)[:4]):
                pose = gs.world_grasp(view, depth, m, cx, cy, ang, wo)
                pose["w_close"] = 0.0
                tried.append(execute(grip, bodies, pose) == b)
                p.restoreState(state)
            placed, pca, n = placed + tried[0], pca + tried[1], n + 1
        print(f"pile {i + 1}/{args.count}: placed labels {placed} / {n} held, PCA labels {pca} / {n}", flush=True)
    print(f"placed executed labels held {placed} / {n}; the PCA labels of the same objects {pca} / {n}")
    p.disconnect()


if __name__ == "__main__":
    main()
