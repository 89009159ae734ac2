#!/usr/bin/env python3
"""Live grasp detection on an Intel RealSense: colour + depth aligned to colour, intrinsics from
the stream, depth scale from the device; detects and draws at the camera's rate; q quits.

    pip install pyrealsense2 opencv-python      # besides the ssgd wheel
    python examples/python/realsense_live.py [--extrinsic T.json] [--backend gpu]

The frame conversion is ssgd.realsense.frame_arrays (tested without a camera).
"""

import argparse

import ssgd
from ssgd.realsense import frame_arrays


def main() -> None:
    import cv2  # imported here so that --help works without OpenCV
    import pyrealsense2 as rs

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--extrinsic", help="T_robot_camera JSON from your hand-eye calibration (default: identity)")
    p.add_argument("--backend", default="auto", choices=["auto", "gpu", "cpu"])
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--fps", type=int, default=30)
    a = p.parse_args()

    T = ssgd.read_extrinsic(a.extrinsic) if a.extrinsic else None
    detector = ssgd.Detector(backend=a.backend)
    pipeline = rs.pipeline()
    config = rs.config()
    config.enable_stream(rs.stream.color, a.width, a.height, rs.format.rgb8, a.fps)
    config.enable_stream(rs.stream.depth, a.width, a.height, rs.format.z16, a.fps)
    profile = pipeline.start(config)
    depth_scale = profile.get_device().first_depth_sensor().get_depth_scale()  # metres per unit
    align = rs.align(rs.stream.color)
    print(f"ssgd on {detector.adapter}; depth scale {depth_scale} m; q quits")
    try:
        while True:
            frames = align.process(pipeline.wait_for_frames())
            color, depth = frames.get_color_frame(), frames.get_depth_frame()
            if not color or not depth:
                continue
            rgb, depth_units, K = frame_arrays(color, depth)
            result = detector.detect(rgb, depth_units, K, T_robot_camera=T, depth_scale=depth_scale)
            if result.grasps:
                g = result.grasps[0]
                print(f"\r{len(result.grasps)} grasps, top at {g.robot_pose.position.round(3)} m, "
                      f"{result.timings_ms['total']:.0f} ms   ", end="")
            cv2.imshow("ssgd", cv2.cvtColor(result.overlay(), cv2.COLOR_RGB2BGR))
            if cv2.waitKey(1) & 0xFF == ord("q"):
                break
    finally:
        pipeline.stop()
        cv2.destroyAllWindows()


if __name__ == "__main__":
    main()
