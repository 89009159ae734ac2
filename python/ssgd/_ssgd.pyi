"""Type stubs of the native module (the documented interface is ``ssgd``'s own classes)."""

from typing import Any, Dict, List, Optional, Tuple

import numpy as np

__version__: str

class Detector:
    def __init__(
        self,
        seg_weights: Optional[str] = None,
        grasp_weights: Optional[str] = None,
        backend: str = "auto",
        threads: Optional[int] = None,
        options: Optional[Dict[str, Any]] = None,
    ) -> None: ...
    @property
    def backend(self) -> str: ...
    @property
    def adapter(self) -> str: ...
    def detect(
        self,
        rgb: np.ndarray,
        k: np.ndarray,
        depth_u16: Optional[np.ndarray] = None,
        depth_f32: Optional[np.ndarray] = None,
        t_robot_camera: Optional[np.ndarray] = None,
        depth_scale: float = 0.001,
    ) -> NativeDetections: ...

class NativeDetections:
    @property
    def json(self) -> str: ...
    def grasp_arrays(self) -> Dict[str, Any]: ...
    def objects(self) -> Tuple[np.ndarray, np.ndarray]: ...
    @property
    def timings_ms(self) -> List[Tuple[str, float]]: ...
    @property
    def pose_frames(self) -> Tuple[str, str, float]: ...
    @property
    def labels(self) -> np.ndarray: ...
    def overlay(self) -> np.ndarray: ...
    def save_overlay(self, path: str) -> None: ...

def read_frame(rgb: str, depth: str, depth_scale: float = 0.001) -> Tuple[np.ndarray, np.ndarray]: ...
def read_camera(path: str) -> Tuple[float, float, float, float, int, int]: ...
def read_extrinsic(path: str) -> List[List[float]]: ...

def adapters_json() -> str: ...
def matrix_from_translation_quaternion(translation: List[float], quaternion_xyzw: List[float]) -> List[List[float]]: ...
def translation_quaternion_from_matrix(matrix: List[List[float]]) -> Tuple[List[float], List[float]]: ...
def weights_origin() -> List[Tuple[str, str]]: ...
def default_options_json() -> str: ...
def segment(
    rgb: np.ndarray,
    seg_weights: Optional[str] = None,
    backend: str = "auto",
    score_thresh: Optional[float] = None,
    nms_thresh: Optional[float] = None,
    mask_thresh: Optional[float] = None,
    detections: Optional[int] = None,
    min_size: Optional[int] = None,
    max_size: Optional[int] = None,
    depth_u16: Optional[np.ndarray] = None,
    depth_f32: Optional[np.ndarray] = None,
    depth_scale: float = 0.001,
    k: Optional[np.ndarray] = None,
    resize: str = "focal",
) -> Tuple[str, np.ndarray]: ...
def grasp(
    rgb: np.ndarray,
    masks: List[np.ndarray],
    depth_u16: Optional[np.ndarray] = None,
    depth_f32: Optional[np.ndarray] = None,
    depth_scale: float = 0.001,
    grasp_weights: Optional[str] = None,
    backend: str = "auto",
    crop_size: Optional[int] = None,
    lambda_: Optional[float] = None,
    max_grasps: int = 1,
) -> str: ...
