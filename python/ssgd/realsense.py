"""From pyrealsense2 frames to what :meth:`ssgd.Detector.detect` takes.

pyrealsense2 itself is needed only to stream (``examples/python/realsense_live.py``); these
functions take any objects with its frames' interface, so that they can be tested without a
camera.
"""

from __future__ import annotations

from typing import Any, Tuple

import numpy as np

from . import Intrinsics


def intrinsics_of(frame: Any) -> Intrinsics:
    """The intrinsics of a colour frame's stream (``rs.video_stream_profile.get_intrinsics()``)."""
    i = frame.get_profile().as_video_stream_profile().get_intrinsics()
    return Intrinsics(float(i.fx), float(i.fy), float(i.ppx), float(i.ppy))


def frame_arrays(color_frame: Any, depth_frame: Any) -> Tuple[np.ndarray, np.ndarray, Intrinsics]:
    """``(rgb, depth, K)`` of an aligned colour / depth frame pair (depth aligned to colour with
    ``rs.align(rs.stream.color)``): rgb uint8 H x W x 3 in RGB order (the colour stream as
    ``rs.format.rgb8``, or ``bgr8`` reordered), depth uint16 H x W in the device's depth units
    (pass its ``depth_scale`` to :meth:`ssgd.Detector.detect`), and the colour intrinsics."""
    rgb = np.asanyarray(color_frame.get_data())
    depth = np.asanyarray(depth_frame.get_data())
    fmt = str(color_frame.get_profile().format())
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"the colour frame is {rgb.dtype} {rgb.shape}: stream it as rs.format.rgb8 or bgr8")
    if fmt.endswith("bgr8"):
        rgb = rgb[:, :, ::-1]
    if depth.shape != rgb.shape[:2]:
        raise ValueError(
            f"depth {depth.shape} and colour {rgb.shape[:2]} differ: align the depth to colour (rs.align(rs.stream.color))"
        )
    return np.ascontiguousarray(rgb), np.ascontiguousarray(depth.astype(np.uint16, copy=False)), intrinsics_of(color_frame)
