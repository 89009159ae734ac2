#!/usr/bin/env python3
"""Detect grasps on RGB-D files (by default the shipped example pile) and save an overlay.

    python examples/python/detect_files.py [--rgb R --depth D --camera cam.json] [--overlay out.png]
"""

import argparse
import os

import ssgd

HERE = os.path.dirname(os.path.abspath(__file__))
EXAMPLE = os.path.join(HERE, "..", "scene_pile")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rgb", default=os.path.join(EXAMPLE, "rgb.png"), help="RGB image (PNG or JPEG)")
    p.add_argument("--depth", default=os.path.join(EXAMPLE, "depth.png"), help="depth: 16-bit PNG (mm), float TIFF or .npy (m)")
    p.add_argument("--camera", default=os.path.join(EXAMPLE, "camera.json"), help="intrinsics JSON")
    p.add_argument("--extrinsic", help="T_robot_camera JSON (default: identity)")
    p.add_argument("--backend", default="auto", choices=["auto", "gpu", "cpu"])
    p.add_argument("--overlay", default="overlay.png", help="where the overlay PNG goes")
    a = p.parse_args()

    rgb, depth = ssgd.read_frame(a.rgb, a.depth)  # uint8 H x W x 3, float32 metres
    K = ssgd.read_camera(a.camera)
    T = ssgd.read_extrinsic(a.extrinsic) if a.extrinsic else None
    detector = ssgd.Detector(backend=a.backend)
    result = detector.detect(rgb, depth, K, T_robot_camera=T)
    print(f"{len(result.grasps)} grasps on {detector.adapter} ({result.timings_ms['total']:.0f} ms), highest first:")
    for g in result.grasps:
        x, y, z = g.robot_pose.position
        print(
            f"  object {g.object:2d}  robot xyz ({x:+.3f}, {y:+.3f}, {z:+.3f}) m  quaternion xyzw "
            f"{', '.join(f'{v:+.3f}' for v in g.robot_pose.quaternion_xyzw)}  open {g.width_open_m * 1000:.0f} mm  "
            f"close {g.width_close_m * 1000:.0f} mm  quality {g.quality:.2f}"
        )
    result.save_overlay(a.overlay)
    print(f"overlay: {a.overlay}")


if __name__ == "__main__":
    main()
