"""The Python package: the same result as the CLI, frames and units of the poses, the extrinsic's
two forms, errors as Python exceptions, the GIL released, flat memory, the RealSense conversion,
and the example script."""

import dataclasses
import json
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import ssgd
from ssgd.realsense import frame_arrays

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
EX = os.path.join(ROOT, "examples", "scene_pile")
SSGD_BIN = os.environ.get("SSGD_BIN", os.path.join(ROOT, "target", "release", "ssgd"))


@pytest.fixture(scope="module")
def frame():
    rgb, depth = ssgd.read_frame(os.path.join(EX, "rgb.png"), os.path.join(EX, "depth.png"))
    return rgb, depth, ssgd.read_camera(os.path.join(EX, "camera.json"))


@pytest.fixture(scope="module")
def detector():
    return ssgd.Detector(backend="cpu")


def strip_timings(d):
    d = dict(d)
    d.pop("timings_ms")
    return d


def test_the_result_is_the_clis(tmp_path, frame, detector):
    assert os.path.isfile(SSGD_BIN), f"build the CLI first (cargo build --release): {SSGD_BIN}"
    out = tmp_path / "cli.json"
    subprocess.run(
        [SSGD_BIN, "detect", "--rgb", os.path.join(EX, "rgb.png"), "--depth", os.path.join(EX, "depth.png"),
         "--camera", os.path.join(EX, "camera.json"), "--backend", "cpu", "--json", str(out)],
        check=True, capture_output=True,
    )
    cli = json.loads(out.read_text())
    rgb, depth, K = frame
    py = detector.detect(rgb, depth, K).to_dict()
    assert strip_timings(py) == strip_timings(cli)
    # uint16 millimetres with the depth scale give the same metres as the CLI's PNG reading.
    mm = np.round(depth * 1000).astype(np.uint16)
    assert strip_timings(detector.detect(rgb, mm, K.matrix(), depth_scale=0.001).to_dict()) == strip_timings(cli)
    assert len(cli["grasps"]) == 10


def test_grasps_labels_and_overlay(tmp_path, frame, detector):
    rgb, depth, K = frame
    r = detector.detect(rgb, depth, K)
    assert r.labels.shape == depth.shape and r.labels.dtype == np.uint16
    for g in r.grasps:
        x, y = np.round(g.pixel).astype(int)
        assert isinstance(g.camera_xyz_m, np.ndarray) and g.camera_xyz_m.shape == (3,)
        assert r.labels[y, x] in (0, g.object + 1) or g.source == "depth"
        # lambda is applied to the pixel width in f32: equal to f32 precision.
        assert abs(g.width_close_m - 0.4 * g.width_open_m) <= 1e-6 * g.width_open_m
    heights = [g.camera_xyz_m[2] for g in r.grasps]
    assert heights == sorted(heights), "highest object (nearest the camera) first"
    overlay = r.overlay()
    assert overlay.shape == rgb.shape and overlay.dtype == np.uint8 and (overlay != rgb).any()
    r.save_overlay(str(tmp_path / "o.png"))
    assert (tmp_path / "o.png").stat().st_size > 1000


def test_the_arrays_are_the_jsons(frame, detector):
    rgb, depth, K = frame
    r = detector.detect(rgb, depth, K)
    d = r.to_dict()
    n = len(d["grasps"])
    assert r.positions.shape == (n, 3) and r.quaternions.shape == (n, 4) and r.widths.shape == (n,)
    assert r.boxes.shape == (d["objects_detected"], 4) and r.scores.shape == (d["objects_detected"],)
    # f64 fields round-trip the JSON exactly; f32 ones to the f32's shortest decimal form.
    exact = lambda key: np.array([g[key] for g in d["grasps"]])  # noqa: E731
    assert np.array_equal(r.arrays["robot_xyz_m"], exact("robot_xyz_m"))
    assert np.array_equal(r.positions, np.array([g["pose"]["robot"]["position_m"] for g in d["grasps"]]))
    assert np.array_equal(r.quaternions, np.array([g["pose"]["robot"]["quaternion_xyzw"] for g in d["grasps"]]))
    assert np.array_equal(r.widths, exact("width_open_m"))
    assert r.qualities.dtype == np.float32
    assert np.array_equal(r.qualities, exact("quality").astype(np.float32))
    assert np.array_equal(r.arrays["pixel"], np.array([[g["pixel"]["x"], g["pixel"]["y"]] for g in d["grasps"]], np.float32))
    assert [g.object for g in r.grasps] == [g["object"] for g in d["grasps"]]
    assert [g.source for g in r.grasps] == [g["source"] for g in d["grasps"]]
    assert set(r.timings_ms) == set(d["timings_ms"]) and list(r.timings_ms)[-1] == "total", "in the order the stages ran"


def rotation(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def test_pose_frames_and_units(frame, detector):
    rgb, depth, K = frame
    # A camera looking down from 0.9 m, rotated about the vertical: given as (translation, quaternion).
    a = 0.7
    q = [np.sin(np.pi / 2) * np.cos(a), np.sin(np.pi / 2) * np.sin(a), 0.0, np.cos(np.pi / 2)]
    q = list(np.array(q) / np.linalg.norm(q))
    T = np.array(ssgd.matrix_from_translation_quaternion([0.4, -0.1, 0.9], q))
    r_tq = detector.detect(rgb, depth, K, T_robot_camera=([0.4, -0.1, 0.9], q))
    r_m = detector.detect(rgb, depth, K, T_robot_camera=T)
    assert strip_timings(r_tq.to_dict()) == strip_timings(r_m.to_dict())
    r_cam = ssgd.Detector(backend="cpu", approach="camera").detect(rgb, depth, K, T_robot_camera=T)
    up = np.array(r_m.to_dict()["workspace"]["support_plane"]["normal"])
    assert r_m.to_dict()["approach"] == {"requested": "table", "used": "table"}
    assert r_cam.to_dict()["approach"] == {"requested": "camera", "used": "camera"}
    for g, approach in [(g, "table") for g in r_m.grasps] + [(g, "camera") for g in r_cam.grasps]:
        Rc = rotation(g.camera_pose.quaternion_xyzw)
        assert np.allclose(Rc.T @ Rc, np.eye(3), atol=1e-9) and g.camera_pose.quaternion_xyzw[3] >= 0
        if approach == "camera":
            assert np.allclose(Rc[:, 2], [0, 0, 1], atol=1e-9), "z is the approach: the optical axis"
        else:
            assert np.allclose(Rc[:, 2], -up, atol=1e-9), "z is the approach: against the table's normal"
            assert abs(Rc[:, 1] @ up) < 1e-9, "the fingers' line parallel to the table"
        # y, the closing axis, projects onto the image grasp line (cos θ, -sin θ).
        p = g.camera_pose.position
        ends = [p, p + 0.01 * Rc[:, 1]]
        uv = [np.array([K.fx * e[0] / e[2] + K.cx, K.fy * e[1] / e[2] + K.cy]) for e in ends]
        d = (uv[1] - uv[0]) / np.linalg.norm(uv[1] - uv[0])
        assert np.allclose(d, [np.cos(g.angle_rad), -np.sin(g.angle_rad)], atol=1e-6)
        assert np.allclose(p, g.camera_xyz_m)
        if approach == "camera":
            assert np.allclose(g.pixel, uv[0], atol=0.51), "the grasp pixel's surface point"
        # The robot pose is T_robot_camera times the camera pose.
        Mc, Mr = g.camera_pose.matrix(), g.robot_pose.matrix()
        assert np.allclose(T @ Mc, Mr, atol=1e-9)
        assert g.camera_pose.frame_id == "camera_color_optical_frame" and g.robot_pose.frame_id == "base_link"
        assert np.allclose(g.pre_grasp_camera_xyz_m, p - 0.1 * Rc[:, 2])


def test_extrinsic_round_trip():
    t, q = [0.3, -0.2, 1.1], [0.1, -0.7, 0.2, 0.677]
    q = list(np.array(q) / np.linalg.norm(q))
    M = ssgd.matrix_from_translation_quaternion(t, q)
    t2, q2 = ssgd.translation_quaternion_from_matrix(M)
    assert np.allclose(t, t2) and np.allclose(q, q2, atol=1e-12)
    with pytest.raises(ValueError, match="length"):
        ssgd.matrix_from_translation_quaternion(t, [0, 0, 0, 3])


def test_bad_input_is_a_python_exception(frame, detector):
    rgb, depth, K = frame
    cases = [
        ((rgb.astype(np.float32), depth, K), "uint8"),
        ((rgb[:, :, :2], depth, K), "H x W x 3"),
        ((rgb, depth[:100], K), "depth has shape"),
        ((rgb, depth.astype(np.float64), K), "float32"),
        ((rgb, depth, np.eye(2)), "3 x 3"),
        ((rgb, depth, np.full((3, 3), np.nan)), "finite"),
        ((rgb, np.ones_like(depth, dtype=np.uint16), K), "metres read as millimetres"),
        ((rgb, depth * 1000, K), "millimetres given as metres"),
        ((rgb, np.zeros_like(depth), K), "no valid pixel"),
    ]
    for args, message in cases:
        with pytest.raises(ValueError, match=message):
            detector.detect(*args)
    with pytest.raises(ValueError, match="not a rigid transform"):
        detector.detect(rgb, depth, K, T_robot_camera=np.diag([2.0, 1, 1, 1]))
    with pytest.raises(ValueError, match="backend"):
        ssgd.Detector(backend="tpu")
    with pytest.raises(ValueError, match="--lambda"):
        ssgd.Detector(backend="cpu", lambda_=1.5)
    with pytest.raises(ValueError, match="--finger-reach"):
        ssgd.Detector(backend="cpu", finger_reach=0.0)
    with pytest.raises(TypeError, match="no_such_option"):
        ssgd.Detector(backend="cpu", no_such_option=1)
    with pytest.raises(ValueError, match="--confirm-score"):
        ssgd.Detector(backend="cpu", confirm_score=1.5).detect(rgb, depth, K)
    with pytest.raises(ValueError, match="not found"):
        ssgd.Detector(seg_weights="/no/such/file.safetensors", backend="cpu")


def test_a_workspace_box_in_the_robot_frame_drops_what_lies_outside(frame):
    rgb, depth, K = frame
    # The camera 0.7 m above the robot's origin looking down (pi about x): robot x = image x.
    T = np.array([[1.0, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 0.7], [0, 0, 0, 1]])
    everything = ssgd.Detector(backend="cpu").detect(rgb, depth, K, T_robot_camera=T)
    right = ssgd.Detector(backend="cpu", workspace_box=(0.035, 1, -1, 1, -0.1, 0.5)).detect(rgb, depth, K, T_robot_camera=T)
    assert 0 < len(right.grasps) < len(everything.grasps)
    assert all(g.robot_xyz_m[0] >= 0.035 for g in right.grasps)
    assert right.to_dict()["workspace"]["dropped_outside_box"]["detections"] > 0
    nothing = ssgd.Detector(backend="cpu", workspace_box=(5, 6, 5, 6, 5, 6)).detect(rgb, depth, K, T_robot_camera=T)
    assert len(nothing.grasps) == 0
    with pytest.raises(ValueError, match="robot frame"):
        ssgd.Detector(backend="cpu", workspace_box=(0, 1, 0, 1, 0, 1)).detect(rgb, depth, K)
    with pytest.raises(ValueError, match="xmin 1 is above xmax 0"):
        ssgd.Detector(backend="cpu", workspace_box=(1, 0, 0, 1, 0, 1))
    with pytest.raises(ValueError, match="expected six"):
        ssgd.Detector(backend="cpu", workspace_box=(0, 1, 0, 1))


def test_frames_of_other_cameras_are_scaled_to_the_trained_focal_length(frame, detector):
    rgb, depth, K = frame
    # The example's camera is one the weights were trained at: both rules give the same result.
    by_size = ssgd.Detector(backend="cpu", resize="size")
    assert strip_timings(by_size.detect(rgb, depth, K).to_dict()) == strip_timings(detector.detect(rgb, depth, K).to_dict())
    # The same camera at 1280 x 720 (the frame padded with its edge pixels): the sizes alone would
    # shrink it to 320 x 180; by default it is seen at the trained scale (tests/example_scene.rs
    # checks each grasp against the objects' masks).
    pad = ((120, 120), (320, 320))
    wide_rgb, wide_depth = np.pad(rgb, pad + ((0, 0),), mode="edge"), np.pad(depth, pad, mode="edge")
    wide_K = K.matrix().copy()
    wide_K[0, 2] += 320
    wide_K[1, 2] += 120
    focal = ssgd.Detector(backend="cpu", depth_objects=False).detect(wide_rgb, wide_depth, wide_K)
    sizes = ssgd.Detector(backend="cpu", depth_objects=False, resize="size").detect(wide_rgb, wide_depth, wide_K)
    assert len(focal.grasps) == 10 and len(sizes.grasps) < 10, (len(focal.grasps), len(sizes.grasps))
    with pytest.raises(ValueError, match="resize"):
        ssgd.Detector(backend="cpu", resize="metric")
    # segment() takes the camera too, and sees the wide frame at the scale detect() does.
    seg = ssgd.segment(wide_rgb, backend="cpu", depth=wide_depth, K=wide_K)
    cli = focal.to_dict()["scaling"]["segmentation_input"]
    assert seg.to_dict()["scaling"]["segmentation_input"] == cli == {"width": 624, "height": 351}, cli
    seg = ssgd.segment(wide_rgb, backend="cpu", depth=wide_depth, K=wide_K, resize="size")
    assert seg.to_dict()["scaling"]["segmentation_input"] == {"width": 320, "height": 180}


def small(frame):
    rgb, depth, K = frame
    return np.ascontiguousarray(rgb[160:320, 240:400]), np.ascontiguousarray(depth[160:320, 240:400]), \
        ssgd.Intrinsics(K.fx, K.fy, K.cx - 240, K.cy - 160)


def test_options_are_the_librarys(frame, detector):
    # Every Options field has a library default, and nothing else does.
    defaults = ssgd.default_options()
    assert set(defaults) == {f.name for f in dataclasses.fields(ssgd.Options)}
    assert defaults["confirm_score"] is not None and defaults["score_thresh"] is None
    # An Options, keyword arguments and the defaults given explicitly agree.
    rgb, depth, K = frame
    by_options = ssgd.Detector(backend="cpu", options=ssgd.Options(approach="camera")).detect(rgb, depth, K)
    by_keyword = ssgd.Detector(backend="cpu", approach="camera").detect(rgb, depth, K)
    assert strip_timings(by_options.to_dict()) == strip_timings(by_keyword.to_dict())
    given = {k: v for k, v in defaults.items() if v is not None}
    explicit = ssgd.Detector(backend="cpu", **given).detect(rgb, depth, K)
    assert strip_timings(explicit.to_dict()) == strip_timings(detector.detect(rgb, depth, K).to_dict())


def test_the_native_stub_matches_the_module():
    # Every function and the Detector of _ssgd.pyi have the native module's parameters, in order.
    import ast
    import inspect

    stub = ast.parse(open(os.path.join(ROOT, "python", "ssgd", "_ssgd.pyi")).read())
    checked = 0

    def params(node, skip):
        return [a.arg for a in node.args.args + node.args.kwonlyargs][skip:]

    for node in stub.body:
        if isinstance(node, ast.FunctionDef):
            native = getattr(ssgd._ssgd, node.name)
            assert params(node, 0) == list(inspect.signature(native).parameters), node.name
            checked += 1
        elif isinstance(node, ast.ClassDef):
            cls = getattr(ssgd._ssgd, node.name)
            for m in (n for n in node.body if isinstance(n, ast.FunctionDef)):
                if m.name == "__init__":
                    assert params(m, 1) == list(inspect.signature(cls).parameters), node.name
                else:
                    assert hasattr(cls, m.name), f"{node.name}.{m.name}"
                checked += 1
    assert checked >= 10


def test_threads_give_the_same_grasps(frame, detector):
    rgb, depth, K = frame
    one = ssgd.Detector(backend="cpu", threads=1)
    assert one.detect(rgb, depth, K).to_dict()["grasps"] == detector.detect(rgb, depth, K).to_dict()["grasps"]
    with pytest.raises(ValueError, match="threads"):
        ssgd.Detector(backend="cpu", threads=0)


def test_the_gil_is_released_during_detect(frame, detector):
    rgb, depth, K = frame
    ticks, stop = [0], threading.Event()

    def count():
        while not stop.is_set():
            ticks[0] += 1
            time.sleep(0.001)

    t = threading.Thread(target=count)
    t.start()
    start = time.perf_counter()
    detector.detect(rgb, depth, K)
    elapsed = time.perf_counter() - start
    during = ticks[0]
    stop.set()
    t.join()
    # A thread that sleeps 1 ms per tick reaches at least a fifth of elapsed / 1 ms while the GIL
    # is free; held for the whole call, it would not tick at all.
    assert during > 0.2 * elapsed / 0.001, f"{during} ticks in {elapsed:.2f} s"


def test_one_thread_at_a_time(frame, detector):
    rgb, depth, K = frame
    errors, stop = [], threading.Event()

    def busy():
        # Detections back to back until the main thread has been refused once: the detector is
        # almost always running, whatever the machine's speed.
        while not stop.is_set():
            try:
                detector.detect(rgb, depth, K)
            except RuntimeError:
                pass  # the main thread held it: go on

    t = threading.Thread(target=busy)
    t.start()
    deadline = time.time() + 120
    try:
        while not errors and time.time() < deadline:
            try:
                detector.detect(*small(frame))
            except RuntimeError as e:
                errors.append(str(e))
    finally:
        stop.set()
        t.join()
    assert errors and "one thread at a time" in errors[0]
    # Once the other thread is done, the detector serves this one.
    assert detector.detect(*small(frame)).to_dict()["grasps"] is not None


def rss_mib():
    with open("/proc/self/status") as f:
        return next(int(l.split()[1]) for l in f if l.startswith("VmRSS:")) / 1024


def test_memory_is_flat_over_100_calls(frame):
    det = ssgd.Detector(backend="cpu", min_size=128, max_size=160, crop_size=64)
    args = small(frame)
    first = det.detect(*args).to_dict()
    for i in range(100):
        r = det.detect(*args)
        if i == 9:
            warm = rss_mib()
    grown = rss_mib() - warm
    assert strip_timings(r.to_dict()) == strip_timings(first)
    assert grown < 16, f"resident memory grew {grown:.1f} MiB over 90 calls"


class FakeIntrinsics:
    fx, fy, ppx, ppy = 615.0, 614.0, 319.5, 239.5


class FakeProfile:
    def __init__(self, fmt):
        self.fmt = fmt

    def as_video_stream_profile(self):
        return self

    def get_intrinsics(self):
        return FakeIntrinsics()

    def format(self):
        return self.fmt


class FakeFrame:
    """What pyrealsense2's frames offer: get_data() (a buffer) and get_profile()."""

    def __init__(self, data, fmt):
        self.data, self.profile = data, FakeProfile(fmt)

    def get_data(self):
        return memoryview(self.data)

    def get_profile(self):
        return self.profile


def test_realsense_frames_convert(frame, detector):
    rgb, depth, _ = frame
    mm = np.round(depth * 1000).astype(np.uint16)
    bgr = np.ascontiguousarray(rgb[:, :, ::-1])
    got_rgb, got_depth, K = frame_arrays(FakeFrame(bgr, "format.bgr8"), FakeFrame(mm, "format.z16"))
    assert (got_rgb == rgb).all() and (got_depth == mm).all() and got_depth.dtype == np.uint16
    assert K == ssgd.Intrinsics(615.0, 614.0, 319.5, 239.5)
    assert len(detector.detect(got_rgb, got_depth, K, depth_scale=0.001).grasps) > 0
    with pytest.raises(ValueError, match="align the depth"):
        frame_arrays(FakeFrame(rgb, "format.rgb8"), FakeFrame(mm[:100], "format.z16"))


def cli_json(tmp_path, *args):
    out = tmp_path / "cli.json"
    subprocess.run([SSGD_BIN, *args, "--backend", "cpu", "--json", str(out)], check=True, capture_output=True)
    return json.loads(out.read_text())


def test_the_stages_alone_are_the_clis(tmp_path, frame):
    rgb, depth, _ = frame
    # The depth too: the shipped segmentation reads RGB-D. It reports 9 of the example's 10
    # objects above its threshold (the cascade finds the tenth as a depth object).
    seg = ssgd.segment(rgb, backend="cpu", depth=depth)
    cli = cli_json(tmp_path, "segment", "--rgb", os.path.join(EX, "rgb.png"), "--depth", os.path.join(EX, "depth.png"))
    assert strip_timings(seg.to_dict()) == strip_timings(cli) and len(seg.objects) >= 9
    assert seg.labels.shape == depth.shape and seg.labels.max() == len(seg.objects)
    # One grasp per mask: the first two objects' masks from the label image, each grasp on its mask.
    masks = [seg.labels == k + 1 for k in range(2)]
    g = ssgd.grasp(rgb, depth, masks, backend="cpu")
    assert len(g.grasps) == 2
    for k, gr in enumerate(g.grasps):
        x, y = round(gr["pixel"]["x"]), round(gr["pixel"]["y"])
        assert gr["object"] == k and masks[k][y, x]
    whole = ssgd.grasp(rgb, depth, backend="cpu", max_grasps=3)
    cli = cli_json(tmp_path, "grasp", "--rgb", os.path.join(EX, "rgb.png"), "--depth", os.path.join(EX, "depth.png"),
                   "--max-grasps", "3")
    assert strip_timings(whole.to_dict()) == strip_timings(cli) and len(whole.grasps) == 3
    with pytest.raises(ValueError, match="mask 0 has shape"):
        ssgd.grasp(rgb, depth, [masks[0][:10]], backend="cpu")


def test_rgbd_segmentation_takes_the_depth(tmp_path):
    fx = os.path.join(ROOT, "tests", "fixtures")
    rgb, depth = ssgd.read_frame(os.path.join(fx, "scene_small", "rgb.png"), os.path.join(fx, "scene_small", "depth.png"))
    weights = os.path.join(fx, "seg_small_rgbd.safetensors")
    with pytest.raises(ValueError, match="read RGB-D"):
        ssgd.segment(rgb, weights, backend="cpu", min_size=128, max_size=160)
    seg = ssgd.segment(rgb, weights, backend="cpu", min_size=128, max_size=160, depth=depth)
    cli = cli_json(tmp_path, "segment", "--rgb", os.path.join(fx, "scene_small", "rgb.png"), "--depth",
                   os.path.join(fx, "scene_small", "depth.png"), "--seg-weights", weights, "--min-size", "128",
                   "--max-size", "160")
    assert strip_timings(seg.to_dict()) == strip_timings(cli) and len(seg.objects) >= 1


def test_the_rerun_example_deprojects_into_the_robot_frame(frame):
    import importlib.util

    spec = importlib.util.spec_from_file_location("rerun_view", os.path.join(ROOT, "examples", "python", "rerun_view.py"))
    view = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(view)  # rerun itself is imported only in main()
    _, depth, K = frame
    T = np.array(ssgd.matrix_from_translation_quaternion([0.4, 0.1, 0.9], [1.0, 0.0, 0.0, 0.0]))
    points, (u, v) = view.point_cloud(depth, K, T, step=4)
    # Back through T and K, every point lands on its pixel at its depth.
    cam = (np.c_[points, np.ones(len(points))] @ np.linalg.inv(T).T)[:, :3]
    assert np.allclose(cam[:, 2], depth[v, u], atol=1e-6)
    assert np.allclose(K.fx * cam[:, 0] / cam[:, 2] + K.cx, u, atol=1e-3)
    assert np.allclose(K.fy * cam[:, 1] / cam[:, 2] + K.cy, v, atol=1e-3)


def test_info():
    adapters = ssgd.adapters()
    print("adapters:", [a["name"] for a in adapters])
    # The same list as the CLI's `ssgd info --json`, each adapter with its limits.
    r = subprocess.run([SSGD_BIN, "info", "--json"], check=True, capture_output=True, text=True)
    assert adapters == json.loads(r.stdout)["adapters"]
    for a in adapters:
        assert {"name", "backend", "device_type", "driver", "max_buffer_size", "timestamp_query"} <= set(a)
        assert isinstance(a["name"], str) and a["name"] and a["max_buffer_size"] > 0
    if os.environ.get("SSGD_REQUIRE_GPU") == "1":
        assert adapters, "SSGD_REQUIRE_GPU=1 but no adapter"
    origin = dict(ssgd.weights_origin())
    assert set(origin) == {"ssgd_seg.safetensors", "ssgd_grasp.safetensors"}


def test_the_example_script_runs(tmp_path):
    out = tmp_path / "overlay.png"
    r = subprocess.run([sys.executable, os.path.join(ROOT, "examples", "python", "detect_files.py"), "--backend", "cpu",
                        "--overlay", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "10 grasps" in r.stdout and out.stat().st_size > 1000
