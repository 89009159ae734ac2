"""ssgd: SS-GD robot grasp detection on any GPU (wgpu) or the CPU, from numpy arrays.

One grasp per object of an RGB-D frame, highest object first, each with its full gripper pose in
the camera and the robot frame. No PyTorch, no CUDA: the engine is the ``ssgd`` Rust crate, and
the shipped models are built into it.

>>> import numpy as np, ssgd
>>> det = ssgd.Detector()                                  # shipped weights, best backend
>>> result = det.detect(rgb, depth, K)                     # uint8 HxWx3, uint16 mm HxW, 3x3
>>> for g in result.grasps:
...     print(g.object, g.robot_pose.position, g.width_open_m)

Frames and units (every field):

- camera frame: OpenCV's optical frame (x right, y down, z forward), metres;
- robot frame: the camera frame carried by ``T_robot_camera`` (identity by default);
- gripper pose: origin at the fingertip centre, z the approach direction (against the support
  plane's normal with ``approach="table"``, the default; the camera's optical axis with
  ``"camera"`` or where no plane is found: the result's ``approach``), y the closing axis (the
  line between the fingers), x = y × z; quaternions are unit
  ``(x, y, z, w)`` with ``w >= 0``;
- angles in radians, widths in metres (``*_m``) or pixels (``*_px``).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _ssgd

__all__ = [
    "Detector",
    "Options",
    "default_options",
    "Detections",
    "Grasp",
    "Pose",
    "Intrinsics",
    "segment",
    "grasp",
    "StageResult",
    "adapters",
    "read_frame",
    "read_camera",
    "read_extrinsic",
    "weights_origin",
    "matrix_from_translation_quaternion",
    "translation_quaternion_from_matrix",
    "__version__",
]

__version__: str = _ssgd.__version__


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of the colour camera, pixels (RealSense: ``rs.intrinsics``'s
    ``fx``, ``fy``, ``ppx``, ``ppy``)."""

    fx: float
    fy: float
    cx: float
    cy: float

    def matrix(self) -> np.ndarray:
        """The 3 x 3 camera matrix ``K``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_matrix(cls, K: Any) -> "Intrinsics":
        """The intrinsics of a 3 x 3 camera matrix."""
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3):
            raise ValueError(f"K has shape {K.shape}, expected 3 x 3")
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))


@dataclass(frozen=True, eq=False)  # numpy fields: compare them with np.allclose, not ==
class Pose:
    """A gripper pose in a named frame: position (metres) and unit quaternion ``(x, y, z, w)``."""

    frame_id: str
    position: np.ndarray
    quaternion_xyzw: np.ndarray

    def matrix(self) -> np.ndarray:
        """The pose as a 4 x 4 homogeneous matrix (gripper frame to ``frame_id``)."""
        return np.array(matrix_from_translation_quaternion(self.position, self.quaternion_xyzw))


@dataclass(frozen=True, eq=False)  # numpy fields: compare to_dict() entries or use np.allclose
class Grasp:
    """One object's grasp (every field of the CLI's JSON). ``object`` indexes the objects of the
    frame; its pixels are ``object + 1`` in :attr:`Detections.labels`."""

    object: int
    source: str
    """``"segmentation"``, or ``"depth"`` for a raised patch of the depth no detection covered."""
    score: float
    bbox: np.ndarray
    """``[x1, y1, x2, y2]``, pixels."""
    mask_area: int
    pixel: np.ndarray
    """The grasp centre ``[x, y]``, pixels."""
    angle_rad: float
    """The gripper's rotation in the image (GR-ConvNet's convention, counter-clockwise, rows down)."""
    width_open_px: float
    width_close_px: float
    quality: float
    camera_xyz_m: np.ndarray
    robot_xyz_m: np.ndarray
    robot_yaw_rad: float
    """The closing axis's angle about the robot's z axis, in (-pi/2, pi/2]."""
    width_open_m: float
    width_close_m: float
    """The closing width, lambda x the opening width (0.4 by default)."""
    camera_pose: Pose
    robot_pose: Pose
    approach_offset_m: float
    pre_grasp_camera_xyz_m: np.ndarray
    """The pre-grasp position: ``approach_offset_m`` back along the approach axis."""
    pre_grasp_robot_xyz_m: np.ndarray

    @classmethod
    def _from_arrays(cls, a: Dict[str, Any], i: int, frames: Tuple[str, str, float]) -> "Grasp":
        """Row ``i`` of :attr:`Detections.arrays`."""
        camera_frame, robot_frame, offset = frames
        return cls(
            object=int(a["object"][i]),
            source=a["source"][i],
            score=float(a["score"][i]),
            bbox=a["bbox"][i].copy(),
            mask_area=int(a["mask_area"][i]),
            pixel=a["pixel"][i].copy(),
            angle_rad=float(a["angle_rad"][i]),
            width_open_px=float(a["width_open_px"][i]),
            width_close_px=float(a["width_close_px"][i]),
            quality=float(a["quality"][i]),
            camera_xyz_m=a["camera_xyz_m"][i].copy(),
            robot_xyz_m=a["robot_xyz_m"][i].copy(),
            robot_yaw_rad=float(a["robot_yaw_rad"][i]),
            width_open_m=float(a["width_open_m"][i]),
            width_close_m=float(a["width_close_m"][i]),
            camera_pose=Pose(camera_frame, a["camera_position_m"][i].copy(), a["camera_quaternion_xyzw"][i].copy()),
            robot_pose=Pose(robot_frame, a["robot_position_m"][i].copy(), a["robot_quaternion_xyzw"][i].copy()),
            approach_offset_m=offset,
            pre_grasp_camera_xyz_m=a["pre_grasp_camera_xyz_m"][i].copy(),
            pre_grasp_robot_xyz_m=a["pre_grasp_robot_xyz_m"][i].copy(),
        )


class Detections:
    """What :meth:`Detector.detect` returns: the grasps (highest object first) as numpy arrays
    and as :class:`Grasp` objects, the objects' boxes, the instance label image, and the whole
    result as the CLI's JSON (:meth:`to_dict`, made only when asked for).

    The arrays cross from the engine as they are computed: f64 for the poses' metres and radians,
    f32 for the image grasp (pixels, angle, quality) and the scores; ``to_dict()``'s JSON writes
    the f32 values in their shortest decimal form."""

    grasps: List[Grasp]
    arrays: Dict[str, Any]
    """Every field of the JSON's grasps as an array of N rows (N = the number of grasps):
    ``object`` (N,), ``source`` (a list), ``score``, ``bbox`` (N, 4), ``mask_area``, ``pixel``
    (N, 2), ``angle_rad``, ``width_open_px``, ``width_close_px``, ``quality``, ``camera_xyz_m``
    (N, 3), ``robot_xyz_m`` (N, 3), ``robot_yaw_rad``, ``width_open_m``, ``width_close_m``,
    ``camera_position_m`` / ``robot_position_m`` (N, 3), ``camera_quaternion_xyzw`` /
    ``robot_quaternion_xyzw`` (N, 4), ``pre_grasp_camera_xyz_m`` / ``pre_grasp_robot_xyz_m`` (N, 3)."""
    boxes: np.ndarray
    """(K, 4) f32: every object's box ``[x1, y1, x2, y2]``, pixels (K objects: the detections kept
    and the depth's objects; :attr:`Grasp.object` indexes them)."""
    scores: np.ndarray
    """(K,) f32: every object's segmentation score (0 for a depth object)."""
    labels: np.ndarray
    """H x W uint16: 0 background, ``k + 1`` the pixels of object ``k``."""
    timings_ms: Dict[str, float]

    def __init__(self, native: Any):
        self._native = native
        self.arrays = native.grasp_arrays()
        frames = native.pose_frames
        self.grasps = [Grasp._from_arrays(self.arrays, i, frames) for i in range(len(self.arrays["object"]))]
        self.boxes, self.scores = native.objects()
        self.labels = native.labels
        self.timings_ms = dict(native.timings_ms)

    @property
    def positions(self) -> np.ndarray:
        """(N, 3): each grasp's position in the robot frame, metres (the fingertip centre)."""
        return self.arrays["robot_position_m"]

    @property
    def quaternions(self) -> np.ndarray:
        """(N, 4): each grasp's orientation in the robot frame, unit ``(x, y, z, w)``, ``w >= 0``."""
        return self.arrays["robot_quaternion_xyzw"]

    @property
    def widths(self) -> np.ndarray:
        """(N,): each grasp's opening width, metres (the closing width: ``arrays["width_close_m"]``)."""
        return self.arrays["width_open_m"]

    @property
    def qualities(self) -> np.ndarray:
        """(N,) f32: each grasp's predicted quality."""
        return self.arrays["quality"]

    def to_dict(self) -> Dict[str, Any]:
        """The result as ``ssgd detect`` writes it (made on each call)."""
        return json.loads(self._native.json)

    def overlay(self) -> np.ndarray:
        """``ssgd detect --overlay``'s picture as an H x W x 3 uint8 RGB array (to show live)."""
        return self._native.overlay()

    def save_overlay(self, path: str) -> None:
        """Writes ``ssgd detect --overlay``'s picture (masks, each grasp's box, closing line and
        rank) as a PNG, whole or not at all."""
        self._native.save_overlay(str(path))

    def __len__(self) -> int:
        return len(self.grasps)

    def __repr__(self) -> str:
        return f"Detections({len(self.grasps)} grasps, {len(self.boxes)} objects)"


def _rgb_array(rgb: Any) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be uint8 H x W x 3, got {rgb.dtype} {rgb.shape}")
    return np.ascontiguousarray(rgb)


def _depth_kwargs(depth: Any) -> Dict[str, Any]:
    depth = np.asarray(depth)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[:, :, 0]
    if depth.ndim != 2:
        raise ValueError(f"depth must be H x W, got shape {depth.shape}")
    if depth.dtype == np.uint16:
        return {"depth_u16": np.ascontiguousarray(depth)}
    if depth.dtype == np.float32:
        return {"depth_f32": np.ascontiguousarray(depth)}
    raise ValueError(f"depth must be uint16 (units of depth_scale metres) or float32 (metres), got {depth.dtype}")


def _camera_matrix(K: Union[Intrinsics, Any]) -> np.ndarray:
    if isinstance(K, Intrinsics):
        return K.matrix()
    m = np.asarray(K, dtype=np.float64)
    if m.shape != (3, 3):
        raise ValueError(f"K has shape {m.shape}, expected a 3 x 3 matrix or an ssgd.Intrinsics")
    return np.ascontiguousarray(m)


def _extrinsic(T: Any) -> Optional[np.ndarray]:
    if T is None:
        return None
    if isinstance(T, (tuple, list)) and len(T) == 2 and np.asarray(T[0]).shape == (3,):
        translation, quaternion = T
        return np.array(matrix_from_translation_quaternion(translation, quaternion))
    m = np.asarray(T, dtype=np.float64)
    if m.shape != (4, 4):
        raise ValueError(
            f"T_robot_camera has shape {m.shape}: expected a 4 x 4 matrix or (translation [x, y, z], quaternion [x, y, z, w])"
        )
    return np.ascontiguousarray(m)


@dataclass
class Options:
    """The cascade's options, the CLI's under Python names. Each field left None takes the
    library's default (:func:`default_options` lists them; the score threshold and the sizes
    default to what the weights declare); the library checks the ranges, with the CLI's messages.

    Segmentation: ``score_thresh``, ``nms_thresh``, ``mask_thresh``, ``detections``, ``resize``
    (``"focal"``: frames are scaled so that the camera's focal length, from the ``K`` given to
    :meth:`Detector.detect`, is the one the weights were trained at; ``"size"``: by ``min_size`` /
    ``max_size`` alone), ``min_size`` / ``max_size``. Grasps: ``crop_size``, ``lambda_``
    (closing / opening width), ``duplicate_overlap``. The support-plane prior:
    ``workspace_prior``, ``depth_objects``, ``raised_grasp_centres`` (grasp centres on the
    object's raised pixels, not on the table seen through a ring), ``merge_parts`` (touching masks
    of one height and colour, parts of one object, get one grasp; the CLI's
    ``--grasp-every-part`` is ``merge_parts=False``), ``plane_tolerance`` and ``min_height``
    (metres), ``confirm_score`` (detections from this score up to ``score_thresh`` only confirm
    depth objects). ``workspace_box``: ``(xmin, xmax, ymin, ymax, zmin, zmax)`` metres in the
    robot frame of the ``T_robot_camera`` given to :meth:`Detector.detect`, which it then needs:
    detections mostly outside it and grasps outside it are dropped. Poses: ``approach_offset``
    (pre-grasp standoff, metres), ``max_width`` (the gripper's largest opening, metres: a wider
    opening is narrowed to it where the object fits within it, else the grasp is dropped),
    ``fit_opening`` (narrow an opening whose closing width would not reach the object; False:
    the network's opening, the CLI's ``--opening-as-predicted``), ``finger_reach`` (metres past
    the grasp point's surface that the fingertips close), ``camera_frame_id`` /
    ``robot_frame_id``, ``approach`` (``"table"``: against the support plane's normal, the
    fingers' line parallel to the table; the camera's axis where no plane is found; ``"camera"``:
    along the camera's optical axis).
    """

    score_thresh: Optional[float] = None
    nms_thresh: Optional[float] = None
    mask_thresh: Optional[float] = None
    detections: Optional[int] = None
    resize: Optional[str] = None
    min_size: Optional[int] = None
    max_size: Optional[int] = None
    crop_size: Optional[int] = None
    lambda_: Optional[float] = None
    duplicate_overlap: Optional[float] = None
    workspace_prior: Optional[bool] = None
    depth_objects: Optional[bool] = None
    raised_grasp_centres: Optional[bool] = None
    merge_parts: Optional[bool] = None
    plane_tolerance: Optional[float] = None
    min_height: Optional[float] = None
    confirm_score: Optional[float] = None
    workspace_box: Optional[Sequence[float]] = None
    approach_offset: Optional[float] = None
    max_width: Optional[float] = None
    fit_opening: Optional[bool] = None
    finger_reach: Optional[float] = None
    camera_frame_id: Optional[str] = None
    robot_frame_id: Optional[str] = None
    approach: Optional[str] = None

    def given(self) -> Dict[str, Any]:
        """The fields that are set (not None), as the native detector takes them."""
        out = {k: v for k, v in dataclasses.asdict(self).items() if v is not None}
        if "workspace_box" in out:
            out["workspace_box"] = [float(v) for v in out["workspace_box"]]
        return out


def default_options() -> Dict[str, Any]:
    """The library's default of every :class:`Options` field (None where the weights declare
    it: the score threshold and the sizes)."""
    return json.loads(_ssgd.default_options_json())


class Detector:
    """The SS-GD cascade, loaded once and reused across frames.

    ``seg_weights`` / ``grasp_weights``: safetensors files, or None for the shipped models (built
    into the package). ``backend``: ``"auto"`` (a hardware GPU, else the CPU), ``"gpu"`` (any
    adapter, a software one included) or ``"cpu"``. ``options``: an :class:`Options`; keyword
    arguments are its fields and override it (``Detector(backend="cpu", approach="camera")``).
    ``threads``: CPU threads of this Detector's own pool (None: all cores, the CLI's default;
    ``RAYON_NUM_THREADS`` sizes that), for a robot stack that keeps cores for its other work.

    A Detector is used from one thread at a time (a second thread calling :meth:`detect` while
    one runs gets a RuntimeError; make one Detector per thread). The GIL is released while it
    runs, so other Python threads go on.
    """

    def __init__(
        self,
        seg_weights: Optional[str] = None,
        grasp_weights: Optional[str] = None,
        backend: str = "auto",
        *,
        options: Optional[Options] = None,
        threads: Optional[int] = None,
        **fields: Any,
    ):
        # An unknown field is a TypeError here, as for any keyword argument.
        opts = dataclasses.replace(options or Options(), **fields)
        self.options = opts
        self._native = _ssgd.Detector(
            None if seg_weights is None else str(seg_weights),
            None if grasp_weights is None else str(grasp_weights),
            backend,
            threads=threads,
            options=opts.given(),
        )

    @property
    def backend(self) -> str:
        """``"cpu"`` or ``"gpu"``."""
        return self._native.backend

    @property
    def adapter(self) -> str:
        """The GPU adapter's name, or ``"cpu"``."""
        return self._native.adapter

    def detect(
        self,
        rgb: np.ndarray,
        depth: np.ndarray,
        K: Union[Intrinsics, Any],
        T_robot_camera: Any = None,
        depth_scale: float = 0.001,
    ) -> Detections:
        """One grasp per object of an RGB-D frame.

        ``rgb``: uint8 H x W x 3 (RGB order). ``depth``: registered to the colour image, H x W,
        either uint16 in units of ``depth_scale`` metres (0.001: millimetres, as a RealSense gives
        it) or float32 metres; 0 or NaN is a hole. ``K``: the 3 x 3 camera matrix or an
        :class:`Intrinsics`. ``T_robot_camera``: the camera's pose in the robot frame, a 4 x 4
        matrix or ``(translation, quaternion_xyzw)``; None: the robot frame is the camera frame.

        Raises ValueError for bad arrays, shapes, dtypes, intrinsics, an implausible depth (median
        outside 0.1 - 5 m: the likely unit mistake is named) or a non-rigid transform, and
        RuntimeError for GPU errors.
        """
        rgb = _rgb_array(rgb)
        kwargs = _depth_kwargs(depth)
        native = self._native.detect(
            rgb,
            _camera_matrix(K),
            t_robot_camera=_extrinsic(T_robot_camera),
            depth_scale=float(depth_scale),
            **kwargs,
        )
        return Detections(native)

    def __repr__(self) -> str:
        return f"ssgd.Detector(backend={self.backend!r}, adapter={self.adapter!r})"


class StageResult:
    """What :func:`segment` and :func:`grasp` return: the CLI command's JSON (:meth:`to_dict`),
    its ``objects`` or ``grasps`` list, and for :func:`segment` the label image."""

    def __init__(self, text: str, labels: Optional[np.ndarray] = None):
        self._text = text
        d = json.loads(text)
        self.objects: List[Dict[str, Any]] = d.get("objects", [])
        self.grasps: List[Dict[str, Any]] = d.get("grasps", [])
        self.labels = labels
        """H x W uint16 (``segment``): 0 background, ``k + 1`` the pixels of object ``k``."""

    def to_dict(self) -> Dict[str, Any]:
        """The result as the CLI command writes it."""
        return json.loads(self._text)


def segment(
    rgb: np.ndarray,
    seg_weights: Optional[str] = None,
    backend: str = "auto",
    *,
    score_thresh: Optional[float] = None,
    nms_thresh: Optional[float] = None,
    mask_thresh: Optional[float] = None,
    detections: Optional[int] = None,
    min_size: Optional[int] = None,
    max_size: Optional[int] = None,
    depth: Optional[np.ndarray] = None,
    depth_scale: float = 0.001,
    K: Optional[Union[Intrinsics, Any]] = None,
    resize: str = "focal",
) -> StageResult:
    """The segmentation alone (``ssgd segment``): every object's box, score and mask area, and
    the label image. RGB-D weights (``"input": "rgbd"``, the shipped ones among them) also need
    the ``depth`` (uint16 in units of ``depth_scale`` metres, or float32 metres); for RGB alone,
    pass ``weights/candidates/ssgd_seg_rgb.safetensors`` (``bash tools/archived_weights.sh``
    restores it). ``K``, the camera (3 x 3 matrix or
    :class:`Intrinsics`; default: the example camera scaled to the image), sets the scale the
    image is seen at with ``resize="focal"``, as in :class:`Detector` (``--camera``). The
    thresholds left None take the library's defaults (:func:`default_options`), the score
    threshold and sizes the weights'. Loads the model on each call: for frames in a loop, use a
    :class:`Detector`."""
    text, labels = _ssgd.segment(
        _rgb_array(rgb),
        None if seg_weights is None else str(seg_weights),
        backend,
        score_thresh=score_thresh,
        nms_thresh=nms_thresh,
        mask_thresh=mask_thresh,
        detections=detections,
        min_size=min_size,
        max_size=max_size,
        depth_scale=float(depth_scale),
        k=None if K is None else _camera_matrix(K),
        resize=resize,
        **({} if depth is None else _depth_kwargs(depth)),
    )
    return StageResult(text, labels)


def grasp(
    rgb: np.ndarray,
    depth: np.ndarray,
    masks: Optional[Sequence[np.ndarray]] = None,
    grasp_weights: Optional[str] = None,
    backend: str = "auto",
    *,
    depth_scale: float = 0.001,
    crop_size: Optional[int] = None,
    lambda_: Optional[float] = None,
    max_grasps: int = 1,
) -> StageResult:
    """The grasp stage alone (``ssgd grasp``): one grasp per mask (H x W, non-zero = object), in
    pixels; without masks, GR-ConvNet's peaks on the whole image (``max_grasps`` of them).
    ``crop_size`` and ``lambda_`` left None take the library's defaults."""
    ms = [np.ascontiguousarray(np.asarray(m) != 0) for m in (masks or [])]
    text = _ssgd.grasp(
        _rgb_array(rgb),
        ms,
        depth_scale=float(depth_scale),
        grasp_weights=None if grasp_weights is None else str(grasp_weights),
        backend=backend,
        crop_size=crop_size,
        lambda_=lambda_,
        max_grasps=max_grasps,
        **_depth_kwargs(depth),
    )
    return StageResult(text)


def read_frame(rgb: str, depth: str, depth_scale: float = 0.001) -> Tuple[np.ndarray, np.ndarray]:
    """Reads an RGB image (PNG, JPEG) and a depth file (16-bit PNG in units of ``depth_scale``
    metres, float32 TIFF or ``.npy`` in metres) as ``ssgd detect`` does: ``(rgb uint8 H x W x 3,
    depth float32 H x W metres)``, holes left as 0."""
    return _ssgd.read_frame(str(rgb), str(depth), float(depth_scale))


def read_camera(path: str) -> Intrinsics:
    """Reads a ``camera.json`` (``{"fx", "fy", "cx", "cy", "width", "height"}``)."""
    fx, fy, cx, cy, _w, _h = _ssgd.read_camera(str(path))
    return Intrinsics(fx, fy, cx, cy)


def read_extrinsic(path: str) -> np.ndarray:
    """Reads an extrinsic file (``{"T_robot_camera": 4x4}``, translation + ``quaternion_xyzw``, or
    TF's translation + rotation): the 4 x 4 matrix ``T_robot_camera``."""
    return np.array(_ssgd.read_extrinsic(str(path)))


def adapters() -> List[Dict[str, Any]]:
    """The GPU adapters wgpu finds, best first (what ``ssgd info`` lists)."""
    return json.loads(_ssgd.adapters_json())


def weights_origin() -> List[Tuple[str, str]]:
    """Where each shipped model comes from: built into the package, or ``$SSGD_WEIGHTS_DIR``."""
    return [tuple(x) for x in _ssgd.weights_origin()]


def matrix_from_translation_quaternion(translation: Sequence[float], quaternion_xyzw: Sequence[float]) -> List[List[float]]:
    """The 4 x 4 matrix of a translation (metres) and a unit quaternion ``(x, y, z, w)``."""
    return _ssgd.matrix_from_translation_quaternion([float(v) for v in translation], [float(v) for v in quaternion_xyzw])


def translation_quaternion_from_matrix(matrix: Any) -> Tuple[List[float], List[float]]:
    """The translation and unit quaternion ``(x, y, z, w)``, ``w >= 0``, of a rigid 4 x 4 matrix."""
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape != (4, 4):
        raise ValueError(f"matrix has shape {m.shape}, expected 4 x 4")
    return _ssgd.translation_quaternion_from_matrix(m.tolist())
