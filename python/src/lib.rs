//! `ssgd._ssgd`: the native half of the Python package. The cascade of the `ssgd` crate on numpy
//! arrays, with the CLI's options, checks and messages, and its JSON; `python/ssgd/__init__.py`
//! wraps it in documented classes (`ssgd.Detector`, `ssgd.Grasp`, ...). Inference runs with the
//! GIL released.

use numpy::{IntoPyArray, PyArray2, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use ssgd::backend::choice::{backend_labels, AnyBackend, BackendChoice};
use ssgd::backend::cpu::CpuBackend;
use ssgd::backend::gpu::GpuBackend;
use ssgd::camera::{Extrinsic, Intrinsics};
use ssgd::cli::args::{BackendArgs, CascadeArgs, GraspOptions, Resize, SegOptions, SegWeightsArgs, WorkspaceArgs};
use ssgd::frame::RgbdFrame;
use ssgd::models::segmentation::SegmentationModel;
use ssgd::pipeline::{Detections, DetectorOptions, PoseOptions};
use ssgd::weights::Shipped;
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

fn resize_rule(name: &str) -> PyResult<Resize> {
    match name {
        "focal" => Ok(Resize::Focal),
        "size" => Ok(Resize::Size),
        other => Err(PyValueError::new_err(format!("resize {other:?}: expected \"focal\" or \"size\""))),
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

#[pymethods]
impl Detector {
    #[new]
    #[pyo3(signature = (seg_weights=None, grasp_weights=None, backend="auto", score_thresh=None, nms_thresh=0.5,
        mask_thresh=0.5, detections=100, resize="focal", min_size=None, max_size=None, crop_size=224, lambda_=0.4,
        duplicate_overlap=0.6, workspace_prior=true, depth_objects=true, raised_grasp_centres=true, merge_parts=true, plane_tolerance=0.008, min_height=0.012, confirm_score=0.7, workspace_box=None,
        approach_offset=0.1, max_width=None, fit_opening=true, finger_reach=0.02, camera_frame_id="camera_color_optical_frame".to_string(),
        robot_frame_id="base_link".to_string(), approach="table", threads=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        seg_weights: Option<PathBuf>,
        grasp_weights: Option<PathBuf>,
        backend: &str,
        score_thresh: Option<f32>,
        nms_thresh: f32,
        mask_thresh: f32,
        detections: usize,
        resize: &str,
        min_size: Option<usize>,
        max_size: Option<usize>,
        crop_size: usize,
        lambda_: f32,
        duplicate_overlap: f32,
        workspace_prior: bool,
        depth_objects: bool,
        raised_grasp_centres: bool,
        merge_parts: bool,
        plane_tolerance: f64,
        min_height: f64,
        confirm_score: f32,
        workspace_box: Option<Vec<f64>>,
        approach_offset: f64,
        max_width: Option<f64>,
        fit_opening: bool,
        finger_reach: f64,
        camera_frame_id: String,
        robot_frame_id: String,
        approach: &str,
        threads: Option<usize>,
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
        if !(duplicate_overlap > 0.0 && duplicate_overlap <= 1.0) {
            return Err(PyValueError::new_err(format!("duplicate_overlap {duplicate_overlap} must be in (0, 1]")));
        }
        if !(approach_offset.is_finite() && approach_offset >= 0.0) {
            return Err(PyValueError::new_err(format!("approach_offset {approach_offset} must be at or above 0 m")));
        }
        if !(finger_reach.is_finite() && finger_reach > 0.0) {
            return Err(PyValueError::new_err(format!(
                "finger_reach {finger_reach} must be a positive number of metres"
            )));
        }
        if let Some(m) = max_width.filter(|m| !(m.is_finite() && *m > 0.0)) {
            return Err(PyValueError::new_err(format!("max_width {m} must be a positive number of metres")));
        }
        // The CLI's argument groups, so that the checks and their messages are the CLI's.
        let cascade = CascadeArgs {
            seg_weights: SegWeightsArgs { seg_weights },
            seg: SegOptions {
                resize: resize_rule(resize)?,
                min_size,
                max_size,
                score_thresh,
                nms_thresh,
                detections,
                mask_thresh,
            },
            grasp: GraspOptions { grasp_weights, crop_size, lambda: lambda_ },
            workspace: WorkspaceArgs {
                no_workspace_prior: !workspace_prior,
                no_depth_objects: !depth_objects,
                grasp_anywhere_on_mask: !raised_grasp_centres,
                grasp_every_part: !merge_parts,
                workspace: None,
                plane_tolerance,
                min_height,
                confirm_score,
                // The CLI's text form, so that its checks and messages are the CLI's.
                workspace_box: workspace_box.map(|b| b.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",")),
            },
            backend: BackendArgs { backend: choice, threads: None },
        };
        let approach = match approach {
            "table" => ssgd::grasp::pose::Approach::Table,
            "camera" => ssgd::grasp::pose::Approach::Camera,
            other => {
                return Err(PyValueError::new_err(format!("approach {other:?}: expected \"table\" or \"camera\"")))
            }
        };
        let pose = PoseOptions {
            approach,
            approach_offset_m: approach_offset,
            max_width_m: max_width,
            fit_opening,
            finger_reach_m: finger_reach,
            camera_frame_id,
            robot_frame_id,
        };
        let (engine, backend, adapter) = py
            .allow_threads(|| {
                on_pool(pool.as_ref(), || {
                    let seg = cascade.seg_weights.open()?;
                    let grasp = cascade.grasp.open()?;
                    let opts =
                        DetectorOptions { duplicate_overlap, pose, ..cascade.options(&seg, &grasp, 0, 0, None)? };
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
        let (json, labels, mask_thresh, d) = py
            .allow_threads(|| {
                on_pool(self.pool.as_ref(), || {
                    let d = engine.detect(&frame, camera, extrinsic)?;
                    let opts = engine.options();
                    let json = ssgd::output::detections_json(&d, &opts.pose, backend, adapter, w, h).to_string();
                    let labels = ssgd::output::label_image(&d.objects, w, h, opts.seg.mask_thresh);
                    Ok((json, labels, opts.seg.mask_thresh, d))
                })
            })
            .map_err(py_err)?;
        let labels = labels.into_pyarray(py).reshape([h, w])?.unbind();
        Ok(NativeDetections { json, labels, frame, detections: d, mask_thresh })
    }
}

/// A detection result: its JSON, its label image, and what drawing its overlay takes.
#[pyclass(module = "ssgd._ssgd")]
struct NativeDetections {
    json: String,
    labels: Py<PyArray2<u16>>,
    frame: RgbdFrame,
    detections: Detections,
    mask_thresh: f32,
}

#[pymethods]
impl NativeDetections {
    /// The result as the CLI's JSON text.
    #[getter]
    fn json(&self) -> &str {
        &self.json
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
#[pyo3(signature = (rgb, seg_weights=None, backend="auto", score_thresh=None, nms_thresh=0.5, mask_thresh=0.5,
    detections=100, min_size=None, max_size=None, depth_u16=None, depth_f32=None, depth_scale=0.001, k=None,
    resize="focal"))]
#[allow(clippy::too_many_arguments)]
fn segment<'py>(
    py: Python<'py>,
    rgb: PyReadonlyArray3<'py, u8>,
    seg_weights: Option<PathBuf>,
    backend: &str,
    score_thresh: Option<f32>,
    nms_thresh: f32,
    mask_thresh: f32,
    detections: usize,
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
    let resize = resize_rule(resize)?;
    let seg = SegOptions { resize, min_size, max_size, score_thresh, nms_thresh, detections, mask_thresh };
    let weights = SegWeightsArgs { seg_weights };
    let (json, labels) = py
        .allow_threads(|| -> ssgd::Result<(String, Vec<u16>)> {
            let weights = weights.open()?;
            let config = seg.config(&weights)?;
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
    backend="auto", crop_size=224, lambda_=0.4, max_grasps=1))]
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
    crop_size: usize,
    lambda_: f32,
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
    let options = GraspOptions { grasp_weights, crop_size, lambda: lambda_ };
    py.allow_threads(|| -> ssgd::Result<String> {
        frame.check_depth_units()?;
        let holes = frame.fill_depth_holes()?;
        let weights = options.open()?;
        let any = AnyBackend::select(choice)?;
        ssgd::with_backend!(&any, b => {
            let net = ssgd::models::GraspNetwork::load(b, &weights, None)?;
            let arch = net.arch();
            let mut stage = ssgd::grasp::stage::GraspStage::new(net);
            stage.crop_size = crop_size;
            stage.lambda = lambda_;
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
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
