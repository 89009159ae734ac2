#!/usr/bin/env python3
"""Show a detection in Rerun: the colour frame with the instance masks, the depth as a point cloud,
and each grasp as a 3-D gripper box (with its approach arrow from the pre-grasp point), all in the
robot frame. Opens a Rerun viewer when a display is there, else saves a .rrd file to open later
(``rerun ssgd.rrd``).

    pip install rerun-sdk                        # besides the ssgd wheel
    python examples/python/rerun_view.py [--rgb R --depth D --camera cam.json --extrinsic T.json] [--save ssgd.rrd]
"""

import argparse
import os

import numpy as np

import ssgd

EXAMPLE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scene_pile")
FINGER_M = 0.04  # finger length drawn along the approach axis
JAW_M = 0.01  # finger thickness drawn across the closing axis


def point_cloud(depth: np.ndarray, K: ssgd.Intrinsics, T: np.ndarray, step: int = 2):
    """The depth's valid pixels (every `step`-th row and column) as robot-frame points."""
    v, u = np.mgrid[0 : depth.shape[0] : step, 0 : depth.shape[1] : step]
    z = depth[v, u]
    ok = np.isfinite(z) & (z > 0)
    u, v, z = u[ok], v[ok], z[ok]
    cam = np.stack([(u - K.cx) * z / K.fx, (v - K.cy) * z / K.fy, z, np.ones_like(z)], axis=1)
    return (cam @ T.T)[:, :3], (u, v)


def main() -> None:
    import rerun as rr  # imported here so that --help works without rerun-sdk

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rgb", default=os.path.join(EXAMPLE, "rgb.png"))
    p.add_argument("--depth", default=os.path.join(EXAMPLE, "depth.png"))
    p.add_argument("--camera", default=os.path.join(EXAMPLE, "camera.json"))
    p.add_argument("--extrinsic", help="T_robot_camera JSON (default: identity)")
    p.add_argument("--backend", default="auto", choices=["auto", "gpu", "cpu"])
    p.add_argument("--save", help="write this .rrd instead of opening a viewer (the default without a display: ssgd.rrd)")
    a = p.parse_args()

    rgb, depth = ssgd.read_frame(a.rgb, a.depth)
    K = ssgd.read_camera(a.camera)
    T = ssgd.read_extrinsic(a.extrinsic) if a.extrinsic else np.eye(4)
    result = ssgd.Detector(backend=a.backend).detect(rgb, depth, K, T_robot_camera=T)

    display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    save = a.save or (None if display else "ssgd.rrd")
    rr.init("ssgd", spawn=save is None)
    if save:
        rr.save(save)

    # The camera in the robot frame, with its image, masks and intrinsics.
    t, q = ssgd.translation_quaternion_from_matrix(T)
    rr.log("robot/camera", rr.Transform3D(translation=t, quaternion=rr.Quaternion(xyzw=q)))
    rr.log("robot/camera/image", rr.Pinhole(image_from_camera=K.matrix(), resolution=[rgb.shape[1], rgb.shape[0]]))
    rr.log("robot/camera/image/rgb", rr.Image(rgb))
    rr.log("robot/camera/image/objects", rr.SegmentationImage(result.labels))

    points, (u, v) = point_cloud(depth, K, T)
    rr.log("robot/points", rr.Points3D(points, colors=rgb[v, u], radii=0.001))

    # Each grasp: a box per finger, opened to the grasp's width, and the approach arrow.
    centres, halves, quats, labels = [], [], [], []
    for rank, g in enumerate(result.grasps):
        R = g.robot_pose.matrix()[:3, :3]
        for side in (-1.0, 1.0):
            centres.append(g.robot_pose.position + R @ [0.0, side * (g.width_open_m / 2 + JAW_M / 2), -FINGER_M / 2])
            halves.append([JAW_M / 2, JAW_M / 2, FINGER_M / 2])
            quats.append(rr.Quaternion(xyzw=g.robot_pose.quaternion_xyzw))
            labels.append(f"#{rank} object {g.object}")
    rr.log("robot/grasps", rr.Boxes3D(centers=centres, half_sizes=halves, quaternions=quats, labels=labels))
    starts = [g.pre_grasp_robot_xyz_m for g in result.grasps]
    vectors = [g.robot_pose.position - g.pre_grasp_robot_xyz_m for g in result.grasps]
    rr.log("robot/approach", rr.Arrows3D(origins=starts, vectors=vectors))
    print(f"{len(result.grasps)} grasps logged" + (f" to {save} (open it with: rerun {save})" if save else " to the viewer"))


if __name__ == "__main__":
    main()
