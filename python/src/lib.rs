//! `ssgd._ssgd`: the native half of the Python package. The cascade of the `ssgd` crate on numpy
//! arrays, its options set on the library's `DetectorOptions` (defaults and checks, with the
//! CLI's messages, from the library), and its JSON; `python/ssgd/__init__.py`
//! wraps it in documented classes (`ssgd.Detector`, `ssgd.Grasp`, ...). Inference runs with the
//! GIL released.

use numpy::{IntoPyArray, PyArray2, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use ssgd::backend::choice::{backend_labels, AnyBackend, BackendChoice};
use ssgd::backend::cpu::CpuBackend;
use ssgd::backend::gpu::GpuBackend;
use ssgd::camera::{Extrinsic, Intrinsics};
use ssgd::frame::RgbdFrame;
use ssgd::grasp::pose::Approach;
use ssgd::models::segmentation::{SegConfig, SegmentationModel};
use ssgd::pipeline::{Detections, DetectorOptions};
use ssgd::weights::{Shipped, Weights};
use ssgd::workspace::WorkspaceBox;
use std::path::PathBuf;
use std::sync::{Mutex, TryLockError};

/// ssgd's error as the Python exception a caller expects: `RuntimeError` for the GPU and for
/// non-finite network outputs, `OSError` for files, `ValueError` for everything the caller gave.
fn py_err(e: ssgd::Error) -> PyErr {
    let msg = e.to_string();
    match e {
        ssgd::Error::Gpu(_) | ssgd::Error::NonFinite { .. } => PyRuntimeError::new_err(msg),
        ssgd::Error::Io { .. } => PyOSError::new_err(msg),
        _ => PyValueError::new_err(msg),
    }
}

/// The cascade on the backend that was chosen.
#[allow(clippy::large_enum_variant)] // one per Python detector: the size does not matter
enum Engine {
    Cpu(ssgd::pipeline::Detector<CpuBackend>),
    Gpu(ssgd::pipeline::Detector<GpuBackend>),
}

impl Engine {
    fn detect(&mut self, frame: &RgbdFrame, camera: Intrinsics, extrinsic: Extrinsic) -> ssgd::Result<Detections> {
        match self {
            Engine::Cpu(d) => {
                d.set_camera(Some(camera));
                d.set_extrinsic(extrinsic);
                d.detect(frame)
            }
            Engine::Gpu(d) => {
                d.set_camera(Some(camera));
                d.set_extrinsic(extrinsic);
                d.detect(frame)
            }
        }
    }

    fn options(&self) -> &DetectorOptions {
        match self {
            Engine::Cpu(d) => d.options(),
            Engine::Gpu(d) => d.options(),
        }
    }
}

/// The native detector (see `ssgd.Detector` for the documented interface).
#[pyclass(module = "ssgd._ssgd")]
struct Detector {
    engine: Mutex<Engine>,
    backend: &'static str,
    adapter: String,
    /// The detector's own CPU threads (`threads=`), else rayon's global pool.
    pool: Option<rayon::ThreadPool>,
}

/// Runs `f` on `pool`'s threads, or on the global pool where there is none.
fn on_pool<R: Send>(pool: Option<&rayon::ThreadPool>, f: impl FnOnce() -> R + Send) -> R {
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}

fn backend_choice(name: &str) -> PyResult<BackendChoice> {
    match name {
        "auto" => Ok(BackendChoice::Auto),
        "gpu" => Ok(BackendChoice::Gpu),
        "cpu" => Ok(BackendChoice::Cpu),
        other => Err(PyValueError::new_err(format!("backend {other:?}: expected \"auto\", \"gpu\" or \"cpu\""))),
    }
}

/// The intrinsics of a 3 x 3 camera matrix for `width x height` images.
fn intrinsics(k: &PyReadonlyArray2<f64>, width: usize, height: usize) -> PyResult<Intrinsics> {
    if k.shape() != [3, 3] {
        return Err(PyValueError::new_err(format!("K has shape {:?}, expected 3 x 3", k.shape())));
    }
    let k = k.as_array();
    let c = Intrinsics { fx: k[[0, 0]], fy: k[[1, 1]], cx: k[[0, 2]], cy: k[[1, 2]], width, height };
    if ![c.fx, c.fy, c.cx, c.cy].iter().all(|v| v.is_finite()) || c.fx <= 0.0 || c.fy <= 0.0 {
        return Err(PyValueError::new_err(format!(
            "K: fx, fy, cx, cy must be finite and fx, fy positive; got fx {}, fy {}, cx {}, cy {}",
            c.fx, c.fy, c.cx, c.cy
        )));
    }
    Ok(c)
}

fn extrinsic(t: Option<PyReadonlyArray2<f64>>) -> PyResult<Extrinsic> {
    let Some(t) = t else { return Ok(Extrinsic::default()) };
    if t.shape() != [4, 4] {
        return Err(PyValueError::new_err(format!("T_robot_camera has shape {:?}, expected 4 x 4", t.shape())));
    }
    let t = t.as_array();
    Extrinsic::from_rows(&std::array::from_fn(|i| std::array::from_fn(|j| t[[i, j]]))).map_err(py_err)
}

/// Whether `resize` (`"focal"` or `"size"`) resizes frames by the sizes alone.
fn by_size(resize: &str) -> PyResult<bool> {
    match resize {
        "focal" => Ok(false),
        "size" => Ok(true),
        other => Err(PyValueError::new_err(format!("resize {other:?}: expected \"focal\" or \"size\""))),
    }
}

/// One of `ssgd.Options`' fields (`key`, given as `v`) set on `o`; an unknown key is a
/// TypeError, a value of the wrong type or form a ValueError (the ranges are checked by
/// `DetectorOptions::validate`, with the CLI's messages).
fn set_option(o: &mut DetectorOptions, key: &str, v: &Bound<'_, PyAny>) -> PyResult<()> {
    match key {
        "score_thresh" => o.seg.box_score_thresh = v.extract()?,
        "nms_thresh" => o.seg.box_nms_thresh = v.extract()?,
        "mask_thresh" => o.seg.mask_thresh = v.extract()?,
        "detections" => o.seg.detections_per_img = v.extract()?,
        "min_size" => o.seg.min_size = v.extract()?,
        "max_size" => o.seg.max_size = v.extract()?,
        "resize" => {
            if by_size(&v.extract::<String>()?)? {
                // The sizes alone: the weights' focal lengths set aside, as the CLI's --resize size.
                (o.seg.focal_px, o.crop_focal_px) = (None, None);
            }
        }
        "crop_size" => o.crop_size = v.extract()?,
        "lambda_" => o.lambda = v.extract()?,
        "duplicate_overlap" => o.duplicate_overlap = v.extract()?,
        "workspace_prior" => o.workspace.enabled = v.extract()?,
        "depth_objects" => o.workspace.depth_objects = v.extract()?,
        "raised_grasp_centres" => o.workspace.raised_grasp_centres = v.extract()?,
        "merge_parts" => o.workspace.merge_parts = v.extract()?,
        "plane_tolerance" => o.workspace.plane_tolerance_m = v.extract()?,
        "min_height" => o.workspace.min_height_m = v.extract()?,
        "confirm_score" => o.workspace.confirm_score = v.extract()?,
        "workspace_box" => {
            let b: Vec<f64> = v.extract()?;
            let [x0, x1, y0, y1, z0, z1] = b[..] else {
                return Err(PyValueError::new_err(format!(
                    "workspace_box: {} numbers, expected six: (xmin, xmax, ymin, ymax, zmin, zmax) metres",
                    b.len()
                )));
            };
            o.workspace_box = Some(WorkspaceBox::new([x0, y0, z0], [x1, y1, z1]).map_err(py_err)?);
        }
        "approach_offset" => o.pose.approach_offset_m = v.extract()?,
        "max_width" => o.pose.max_width_m = Some(v.extract()?),
        "fit_opening" => o.pose.fit_opening = v.extract()?,
        "finger_reach" => o.pose.finger_reach_m = v.extract()?,
        "camera_frame_id" => o.pose.camera_frame_id = v.extract()?,
        "robot_frame_id" => o.pose.robot_frame_id = v.extract()?,
        "approach" => {
            let name = v.extract::<String>()?;
            o.pose.approach = Approach::from_name(&name)
                .ok_or_else(|| PyValueError::new_err(format!("approach {name:?}: expected \"table\" or \"camera\"")))?
        }
        other => return Err(PyTypeError::new_err(format!("unknown option {other:?}"))),
    }
    Ok(())
}

/// The library's defaults of `ssgd.Options`' fields, as JSON (`DetectorOptions::default()`; the
/// score threshold, the sizes and the focal lengths come from the weights: null here).
#[pyfunction]
fn default_options_json() -> String {
    let o = DetectorOptions::default();
    serde_json::json!({
        "score_thresh": null,
        "nms_thresh": o.seg.box_nms_thresh,
        "mask_thresh": o.seg.mask_thresh,
        "detections": o.seg.detections_per_img,
        "resize": "focal",
        "min_size": null,
        "max_size": null,
        "crop_size": o.crop_size,
        "lambda_": o.lambda,
        "duplicate_overlap": o.duplicate_overlap,
        "workspace_prior": o.workspace.enabled,
        "depth_objects": o.workspace.depth_objects,
        "raised_grasp_centres": o.workspace.raised_grasp_centres,
        "merge_parts": o.workspace.merge_parts,
        "plane_tolerance": o.workspace.plane_tolerance_m,
        "min_height": o.workspace.min_height_m,
        "confirm_score": o.workspace.confirm_score,
        "workspace_box": null,
        "approach_offset": o.pose.approach_offset_m,
        "max_width": o.pose.max_width_m,
        "fit_opening": o.pose.fit_opening,
        "finger_reach": o.pose.finger_reach_m,
        "camera_frame_id": o.pose.camera_frame_id,
        "robot_frame_id": o.pose.robot_frame_id,
        "approach": "table",
    })
    .to_string()
}

#[pymethods]
impl Detector {
    #[new]
    #[pyo3(signature = (seg_weights=None, grasp_weights=None, backend="auto", threads=None, options=None))]
    fn new(
        py: Python<'_>,
        seg_weights: Option<PathBuf>,
        grasp_weights: Option<PathBuf>,
        backend: &str,
        threads: Option<usize>,
        options: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let choice = backend_choice(backend)?;
        let pool = match threads {
            Some(0) => return Err(PyValueError::new_err("threads must be at least 1 (None: all cores)")),
            Some(n) => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .map_err(|e| PyRuntimeError::new_err(format!("threads={n}: {e}")))?,
            ),
            None => None,
        };
        let seg = Weights::open_or_shipped(seg_weights.as_deref(), Shipped::Segmentation).map_err(py_err)?;
        let grasp = Weights::open_or_shipped(grasp_weights.as_deref(), Shipped::Grasp).map_err(py_err)?;
        let mut opts = DetectorOptions::declared_by(&seg, &grasp).map_err(py_err)?;
        for (k, v) in options.into_iter().flat_map(|d| d.iter()) {
            set_option(&mut opts, &k.extract::<String>()?, &v)?;
        }
        let (engine, backend, adapter) = py
            .allow_threads(|| {
                on_pool(pool.as_ref(), || {
                    let engine = match AnyBackend::select(choice)? {
                        AnyBackend::Cpu(b) => Engine::Cpu(ssgd::pipeline::Detector::new(b, &seg, &grasp, opts)?),
                        AnyBackend::Gpu(b) => Engine::Gpu(ssgd::pipeline::Detector::new(*b, &seg, &grasp, opts)?),
                    };
                    let (backend, adapter) = match &engine {
                        Engine::Cpu(d) => backend_labels(d.backend()),
                        Engine::Gpu(d) => backend_labels(d.backend()),
                    };
                    Ok((engine, backend, adapter))
                })
            })
            .map_err(py_err)?;
        Ok(Detector { engine: Mutex::new(engine), backend, adapter, pool })
    }

    /// "cpu" or "gpu".
    #[getter]
    fn backend(&self) -> &'static str {
        self.backend
    }

    /// The adapter's name ("cpu" on the CPU).
    #[getter]
    fn adapter(&self) -> &str {
        &self.adapter
    }

    /// Runs the cascade; returns the result (the CLI's JSON, the H x W uint16 label image).
    /// Exactly one of `depth_u16` (units of `depth_scale` metres) and `depth_f32` (metres) is given.
    #[pyo3(signature = (rgb, k, depth_u16=None, depth_f32=None, t_robot_camera=None, depth_scale=0.001))]
    #[allow(clippy::too_many_arguments)]
    fn detect<'py>(
        &self,
        py: Python<'py>,
        rgb: PyReadonlyArray3<'py, u8>,
        k: PyReadonlyArray2<'py, f64>,
        depth_u16: Option<PyReadonlyArray2<'py, u16>>,
        depth_f32: Option<PyReadonlyArray2<'py, f32>>,
        t_robot_camera: Option<PyReadonlyArray2<'py, f64>>,
        depth_scale: f64,
    ) -> PyResult<NativeDetections> {
        let frame = frame_from_arrays(&rgb, depth_u16.as_ref(), depth_f32.as_ref(), depth_scale)?;
        let (w, h) = (frame.width, frame.height);
        let camera = intrinsics(&k, w, h)?;
        let extrinsic = extrinsic(t_robot_camera)?;
        let mut guard = match self.engine.try_lock() {
            Ok(g) => g,
            Err(TryLockError::WouldBlock) => {
                return Err(PyRuntimeError::new_err(
                    "this Detector is running on another thread: a Detector is used from one thread at a time (make one per thread)",
                ))
            }
            Err(TryLockError::Poisoned(_)) => return Err(PyRuntimeError::new_err("this Detector failed in another thread")),
        };
        let engine: &mut Engine = &mut guard;
        let (backend, adapter) = (self.backend, self.adapter.as_str());
        let (labels, mask_thresh, d) = py
            .allow_threads(|| {
                on_pool(self.pool.as_ref(), || {
                    let d = engine.detect(&frame, camera, extrinsic)?;
                    let opts = engine.options();
                    let labels = ssgd::output::label_image(&d.objects, w, h, opts.seg.mask_thresh);
                    Ok((labels, opts.seg.mask_thresh, d))
                })
            })
            .map_err(py_err)?;
        let labels = labels.into_pyarray(py).reshape([h, w])?.unbind();
        let pose = engine.options().pose.clone();
        Ok(NativeDetections { labels, frame, detections: d, mask_thresh, pose, backend, adapter: adapter.to_string() })
    }
}

/// A detection result: its grasps as arrays, its label image, its JSON on demand, and what
/// drawing its overlay takes.
#[pyclass(module = "ssgd._ssgd")]
struct NativeDetections {
    labels: Py<PyArray2<u16>>,
    frame: RgbdFrame,
    detections: Detections,
    mask_thresh: f32,
    pose: ssgd::pipeline::PoseOptions,
    backend: &'static str,
    adapter: String,
}

/// `rows` of `N` values each as an (len, N) array (N = 1: a flat array).
fn rows<'py, T: numpy::Element, const N: usize>(py: Python<'py>, rows: Vec<[T; N]>) -> PyResult<Bound<'py, PyAny>> {
    let n = rows.len();
    let flat: Vec<T> = rows.into_iter().flatten().collect();
    Ok(if N == 1 { flat.into_pyarray(py).into_any() } else { flat.into_pyarray(py).reshape([n, N])?.into_any() })
}

#[pymethods]
impl NativeDetections {
    /// The result as the CLI's JSON text (made on each call).
    #[getter]
    fn json(&self) -> String {
        let (w, h) = (self.frame.width, self.frame.height);
        ssgd::output::detections_json(&self.detections, &self.pose, self.backend, &self.adapter, w, h).to_string()
    }

    /// The grasps, highest first, as arrays of N rows (each field of the JSON's grasps: f64 for
    /// metres and radians of the poses, f32 for the image grasp and the scores, as computed).
    fn grasp_arrays<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (d, g) = (&self.detections, &self.detections.grasps);
        let out = PyDict::new(py);
        out.set_item("object", rows(py, g.iter().map(|g| [g.object as i64]).collect())?)?;
        out.set_item("source", g.iter().map(|g| d.source_of(g.object)).collect::<Vec<_>>())?;
        out.set_item("score", rows(py, g.iter().map(|g| [g.score]).collect())?)?;
        out.set_item("bbox", rows(py, g.iter().map(|g| g.bbox).collect())?)?;
        out.set_item("mask_area", rows(py, g.iter().map(|g| [g.mask_area as i64]).collect())?)?;
        out.set_item("pixel", rows(py, g.iter().map(|g| [g.image.x, g.image.y]).collect())?)?;
        out.set_item("angle_rad", rows(py, g.iter().map(|g| [g.image.angle]).collect())?)?;
        out.set_item("width_open_px", rows(py, g.iter().map(|g| [g.image.width_open]).collect())?)?;
        out.set_item("width_close_px", rows(py, g.iter().map(|g| [g.image.width_close]).collect())?)?;
        out.set_item("quality", rows(py, g.iter().map(|g| [g.image.quality]).collect())?)?;
        out.set_item("camera_xyz_m", rows(py, g.iter().map(|g| g.camera_xyz_m).collect())?)?;
        out.set_item("robot_xyz_m", rows(py, g.iter().map(|g| g.robot_xyz_m).collect())?)?;
        out.set_item("robot_yaw_rad", rows(py, g.iter().map(|g| [g.robot_yaw_rad]).collect())?)?;
        out.set_item("width_open_m", rows(py, g.iter().map(|g| [g.width_open_m]).collect())?)?;
        out.set_item("width_close_m", rows(py, g.iter().map(|g| [g.width_close_m]).collect())?)?;
        out.set_item("camera_position_m", rows(py, g.iter().map(|g| g.camera_pose.position_m).collect())?)?;
        out.set_item("camera_quaternion_xyzw", rows(py, g.iter().map(|g| g.camera_pose.quaternion_xyzw).collect())?)?;
        out.set_item("robot_position_m", rows(py, g.iter().map(|g| g.robot_pose.position_m).collect())?)?;
        out.set_item("robot_quaternion_xyzw", rows(py, g.iter().map(|g| g.robot_pose.quaternion_xyzw).collect())?)?;
        out.set_item("pre_grasp_camera_xyz_m", rows(py, g.iter().map(|g| g.pre_grasp_camera_xyz_m).collect())?)?;
        out.set_item("pre_grasp_robot_xyz_m", rows(py, g.iter().map(|g| g.pre_grasp_robot_xyz_m).collect())?)?;
        Ok(out)
    }

    /// The objects (detections kept and depth objects): boxes (K, 4) f32 `[x1, y1, x2, y2]`
    /// pixels and scores (K,) f32 (0 for a depth object).
    fn objects<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let o = &self.detections.objects;
        Ok((rows(py, o.iter().map(|d| d.bbox).collect())?, rows(py, o.iter().map(|d| [d.score]).collect())?))
    }

    /// Milliseconds per stage, in the order they ran.
    #[getter]
    fn timings_ms(&self) -> Vec<(String, f64)> {
        self.detections.timings_ms.clone()
    }

    /// The poses' frame names and the pre-grasp standoff (metres).
    #[getter]
    fn pose_frames(&self) -> (String, String, f64) {
        (self.pose.camera_frame_id.clone(), self.pose.robot_frame_id.clone(), self.pose.approach_offset_m)
    }

    /// The H x W uint16 instance image.
    #[getter]
    fn labels(&self, py: Python<'_>) -> Py<PyArray2<u16>> {
        self.labels.clone_ref(py)
    }

    /// The overlay (`ssgd detect --overlay`'s picture) as an H x W x 3 uint8 RGB array.
    fn overlay<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray3<u8>>> {
        let img = py.allow_threads(|| ssgd::overlay::detections(&self.frame, &self.detections, self.mask_thresh));
        let (w, h) = (img.width() as usize, img.height() as usize);
        img.into_raw().into_pyarray(py).reshape([h, w, 3])
    }

    /// Writes the overlay PNG (`ssgd detect --overlay`'s) to `path`, whole or not at all.
    fn save_overlay(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.allow_threads(|| {
            ssgd::io::image::write_png(
                &path,
                &ssgd::overlay::detections(&self.frame, &self.detections, self.mask_thresh),
            )
        })
        .map_err(py_err)
    }
}

/// The segmentation alone on an RGB image (with its depth for RGB-D weights: `depth_u16` in units
/// of `depth_scale` metres or `depth_f32` in metres): `ssgd segment`'s JSON and the H x W uint16
/// label image. `k`, the 3 x 3 camera matrix (default: the example camera scaled to the image),
/// sets the scale the image is seen at with `resize="focal"`, as in `Detector`.
#[pyfunction]
#[pyo3(signature = (rgb, seg_weights=None, backend="auto", score_thresh=None, nms_thresh=None, mask_thresh=None,
    detections=None, min_size=None, max_size=None, depth_u16=None, depth_f32=None, depth_scale=0.001, k=None,
    resize="focal"))]
#[allow(clippy::too_many_arguments)]
fn segment<'py>(
    py: Python<'py>,
    rgb: PyReadonlyArray3<'py, u8>,
    seg_weights: Option<PathBuf>,
    backend: &str,
    score_thresh: Option<f32>,
    nms_thresh: Option<f32>,
    mask_thresh: Option<f32>,
    detections: Option<usize>,
    min_size: Option<usize>,
    max_size: Option<usize>,
    depth_u16: Option<PyReadonlyArray2<'py, u16>>,
    depth_f32: Option<PyReadonlyArray2<'py, f32>>,
    depth_scale: f64,
    k: Option<PyReadonlyArray2<'py, f64>>,
    resize: &str,
) -> PyResult<(String, Bound<'py, PyArray2<u16>>)> {
    let choice = backend_choice(backend)?;
    let (w, h, pixels) = rgb_pixels(&rgb)?;
    ssgd::frame::check_side(w, h, "rgb").map_err(py_err)?;
    let depth = if depth_u16.is_some() || depth_f32.is_some() {
        let mut d = depth_from_arrays(depth_u16.as_ref(), depth_f32.as_ref(), depth_scale, w, h)?;
        ssgd::frame::fill_depth_holes(&mut d, w, h).map_err(py_err)?;
        Some(d)
    } else {
        None
    };
    let fx = match &k {
        Some(k) => intrinsics(k, w, h)?.fx,
        None => Intrinsics::default_for(w, h).fx,
    };
    let by_size = by_size(resize)?;
    let (json, labels) = py
        .allow_threads(|| -> ssgd::Result<(String, Vec<u16>)> {
            let weights = Weights::open_or_shipped(seg_weights.as_deref(), Shipped::Segmentation)?;
            // The weights' declared sizes, threshold and focal lengths, with what was given.
            let d = SegConfig::declared_by(&weights)?;
            let config = SegConfig {
                box_score_thresh: score_thresh.unwrap_or(d.box_score_thresh),
                box_nms_thresh: nms_thresh.unwrap_or(d.box_nms_thresh),
                mask_thresh: mask_thresh.unwrap_or(d.mask_thresh),
                detections_per_img: detections.unwrap_or(d.detections_per_img),
                min_size: min_size.unwrap_or(d.min_size),
                max_size: max_size.unwrap_or(d.max_size),
                focal_px: d.focal_px.filter(|_| !by_size),
                ..d
            };
            let mask_thresh = config.mask_thresh;
            let any = AnyBackend::select(choice)?;
            ssgd::with_backend!(&any, b => {
                let model = SegmentationModel::load(b, &weights, config)?;
                let image = model.image(w, h, &pixels, depth.as_deref())?;
                let out = model.forward_keeping_masks(b, &image, Some(fx), false)?.0;
                let (backend, adapter) = backend_labels(b);
                let json = ssgd::output::segmentation_json(&out, mask_thresh, backend, &adapter, w, h).to_string();
                Ok((json, ssgd::output::label_image(&out.detections, w, h, mask_thresh)))
            })
        })
        .map_err(py_err)?;
    Ok((json, labels.into_pyarray(py).reshape([h, w])?))
}

/// The grasp stage alone: one grasp per mask (H x W bool arrays), or without masks GR-ConvNet's
/// peaks on the whole image; `ssgd grasp`'s JSON.
#[pyfunction]
#[pyo3(signature = (rgb, masks, depth_u16=None, depth_f32=None, depth_scale=0.001, grasp_weights=None,
    backend="auto", crop_size=None, lambda_=None, max_grasps=1))]
#[allow(clippy::too_many_arguments)]
fn grasp<'py>(
    py: Python<'py>,
    rgb: PyReadonlyArray3<'py, u8>,
    masks: Vec<PyReadonlyArray2<'py, bool>>,
    depth_u16: Option<PyReadonlyArray2<'py, u16>>,
    depth_f32: Option<PyReadonlyArray2<'py, f32>>,
    depth_scale: f64,
    grasp_weights: Option<PathBuf>,
    backend: &str,
    crop_size: Option<usize>,
    lambda_: Option<f32>,
    max_grasps: usize,
) -> PyResult<String> {
    let choice = backend_choice(backend)?;
    let mut frame = frame_from_arrays(&rgb, depth_u16.as_ref(), depth_f32.as_ref(), depth_scale)?;
    let (w, h) = (frame.width, frame.height);
    let masks: Vec<ssgd::frame::Mask> = masks
        .iter()
        .enumerate()
        .map(|(i, m)| {
            if m.shape() != [h, w] {
                return Err(PyValueError::new_err(format!("mask {i} has shape {:?}, the rgb is {h} x {w}", m.shape())));
            }
            ssgd::frame::Mask::new(w, h, m.as_array().iter().copied().collect()).map_err(py_err)
        })
        .collect::<PyResult<_>>()?;
    py.allow_threads(|| -> ssgd::Result<String> {
        frame.check_depth_units()?;
        let holes = frame.fill_depth_holes()?;
        let weights = Weights::open_or_shipped(grasp_weights.as_deref(), Shipped::Grasp)?;
        let any = AnyBackend::select(choice)?;
        ssgd::with_backend!(&any, b => {
            let net = ssgd::models::GraspNetwork::load(b, &weights, None)?;
            let arch = net.arch();
            let mut stage = ssgd::grasp::stage::GraspStage::new(net);
            stage.crop_size = crop_size.unwrap_or(stage.crop_size);
            stage.lambda = lambda_.unwrap_or(stage.lambda);
            let run = if masks.is_empty() { stage.whole_image(b, &frame, max_grasps)? } else { stage.per_object(b, &frame, &masks)? };
            let (backend, adapter) = backend_labels(b);
            Ok(ssgd::output::grasp_stage_json(&run, arch, holes, backend, &adapter, w, h).to_string())
        })
    })
    .map_err(py_err)
}

/// An RGB image (H x W x 3 uint8) and a depth map (H x W float32 metres).
type FrameArrays<'py> = (Bound<'py, numpy::PyArray3<u8>>, Bound<'py, PyArray2<f32>>);

/// Reads an RGB image and a depth file as `ssgd detect` does: `(rgb uint8 H x W x 3, depth
/// float32 H x W metres)`; a PNG depth is multiplied by `depth_scale`.
#[pyfunction]
#[pyo3(signature = (rgb, depth, depth_scale=0.001))]
fn read_frame<'py>(py: Python<'py>, rgb: PathBuf, depth: PathBuf, depth_scale: f32) -> PyResult<FrameArrays<'py>> {
    let f = py.allow_threads(|| ssgd::io::image::read_frame(&rgb, &depth, depth_scale)).map_err(py_err)?;
    let (w, h) = (f.width, f.height);
    Ok((f.rgb.into_pyarray(py).reshape([h, w, 3])?, f.depth.into_pyarray(py).reshape([h, w])?))
}

/// Reads a `camera.json` (`{"fx","fy","cx","cy","width","height"}`): `(fx, fy, cx, cy, width, height)`.
#[pyfunction]
fn read_camera(path: PathBuf) -> PyResult<(f64, f64, f64, f64, usize, usize)> {
    let c = Intrinsics::load(&path).map_err(py_err)?;
    Ok((c.fx, c.fy, c.cx, c.cy, c.width, c.height))
}

/// Reads an extrinsic file in any of its three forms: the 4 x 4 row-major matrix.
#[pyfunction]
fn read_extrinsic(path: PathBuf) -> PyResult<[[f64; 4]; 4]> {
    Ok(Extrinsic::load(&path).map_err(py_err)?.matrix())
}

/// The width, height and interleaved pixels of an H x W x 3 uint8 RGB array.
fn rgb_pixels(rgb: &PyReadonlyArray3<'_, u8>) -> PyResult<(usize, usize, Vec<u8>)> {
    let [h, w, c] = rgb.shape() else { unreachable!("a 3-d array") };
    if *c != 3 {
        return Err(PyValueError::new_err(format!("rgb has shape {:?}, expected H x W x 3", rgb.shape())));
    }
    let pixels = rgb.as_slice().map_or_else(|_| rgb.as_array().iter().copied().collect(), <[u8]>::to_vec);
    Ok((*w, *h, pixels))
}

/// A frame of an H x W x 3 uint8 RGB array and an H x W depth: uint16 in units of `depth_scale`
/// metres (scaled in f32, as `ssgd detect` scales a PNG) or float32 metres.
fn frame_from_arrays(
    rgb: &PyReadonlyArray3<'_, u8>,
    depth_u16: Option<&PyReadonlyArray2<'_, u16>>,
    depth_f32: Option<&PyReadonlyArray2<'_, f32>>,
    depth_scale: f64,
) -> PyResult<RgbdFrame> {
    let (w, h, pixels) = rgb_pixels(rgb)?;
    let depth = depth_from_arrays(depth_u16, depth_f32, depth_scale, w, h)?;
    RgbdFrame::new(w, h, pixels, depth).map_err(py_err)
}

/// The depth of a `w` x `h` frame in metres, from a uint16 array (units of `depth_scale` metres)
/// or a float32 one (metres).
fn depth_from_arrays(
    depth_u16: Option<&PyReadonlyArray2<'_, u16>>,
    depth_f32: Option<&PyReadonlyArray2<'_, f32>>,
    depth_scale: f64,
    w: usize,
    h: usize,
) -> PyResult<Vec<f32>> {
    Ok(match (depth_u16, depth_f32) {
        (Some(d), None) => {
            if !(depth_scale.is_finite() && depth_scale > 0.0) {
                return Err(PyValueError::new_err(format!(
                    "depth_scale {depth_scale} must be a positive number of metres per unit"
                )));
            }
            check_depth_shape(d.shape(), h, w)?;
            let scale = depth_scale as f32;
            match d.as_slice() {
                Ok(v) => v.iter().map(|&v| v as f32 * scale).collect(),
                Err(_) => d.as_array().iter().map(|&v| v as f32 * scale).collect(),
            }
        }
        (None, Some(d)) => {
            check_depth_shape(d.shape(), h, w)?;
            d.as_slice().map_or_else(|_| d.as_array().iter().copied().collect(), <[f32]>::to_vec)
        }
        _ => return Err(PyValueError::new_err("give the depth as uint16 (with depth_scale) or as float32 metres")),
    })
}

fn check_depth_shape(shape: &[usize], h: usize, w: usize) -> PyResult<()> {
    if shape != [h, w] {
        return Err(PyValueError::new_err(format!("depth has shape {shape:?}, the rgb is {h} x {w}: expected H x W")));
    }
    Ok(())
}

/// The GPU adapters wgpu finds, best first, as the JSON of `ssgd info`'s list.
#[pyfunction]
fn adapters_json(py: Python<'_>) -> PyResult<String> {
    let list = py.allow_threads(ssgd::backend::gpu::adapters);
    serde_json::to_string(&list).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// The 4 x 4 row-major matrix of a translation (metres) and a unit quaternion (x, y, z, w).
#[pyfunction]
fn matrix_from_translation_quaternion(translation: [f64; 3], quaternion_xyzw: [f64; 4]) -> PyResult<[[f64; 4]; 4]> {
    Ok(Extrinsic::from_translation_quaternion(translation, quaternion_xyzw).map_err(py_err)?.matrix())
}

/// The translation and unit quaternion (x, y, z, w, w >= 0) of a rigid 4 x 4 matrix.
#[pyfunction]
fn translation_quaternion_from_matrix(matrix: [[f64; 4]; 4]) -> PyResult<([f64; 3], [f64; 4])> {
    Ok(Extrinsic::from_rows(&matrix).map_err(py_err)?.translation_quaternion())
}

/// Where each shipped model is taken from (`ssgd info`'s weights lines).
#[pyfunction]
fn weights_origin() -> Vec<(String, String)> {
    [Shipped::Segmentation, Shipped::Grasp].iter().map(|s| (s.file_name().to_string(), s.origin())).collect()
}

#[pymodule]
fn _ssgd(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Detector>()?;
    m.add_class::<NativeDetections>()?;
    m.add_function(wrap_pyfunction!(read_frame, m)?)?;
    m.add_function(wrap_pyfunction!(segment, m)?)?;
    m.add_function(wrap_pyfunction!(grasp, m)?)?;
    m.add_function(wrap_pyfunction!(read_camera, m)?)?;
    m.add_function(wrap_pyfunction!(read_extrinsic, m)?)?;
    m.add_function(wrap_pyfunction!(adapters_json, m)?)?;
    m.add_function(wrap_pyfunction!(matrix_from_translation_quaternion, m)?)?;
    m.add_function(wrap_pyfunction!(translation_quaternion_from_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(weights_origin, m)?)?;
    m.add_function(wrap_pyfunction!(default_options_json, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
