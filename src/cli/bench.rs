//! `ssgd bench`: per-stage latency (median, p90, min over iterations after warm-up),
//! throughput, FLOPs and GFLOP/s, memory (host RSS, GPU buffers) and, on adapters with
//! `TIMESTAMP_QUERY`, GPU time per kernel, on either backend.

use super::args::{BackendArgs, CameraArgs, JsonArgs, SegOptions};
use super::emit_json;
use super::grasp::ModelChoice;
use crate::backend::choice::{backend_labels, AnyBackend};
use crate::backend::counting::FlopCounter;
use crate::backend::cpu::CpuBackend;
use crate::backend::gpu::GpuBackend;
use crate::backend::Backend;
use crate::core::error::{Error, Result};
use crate::models::segmentation::SegmentationModel;
use crate::models::swin::{self, SwinBackbone};
use crate::models::{grasp_net, GraspArch, GraspNetwork};
use crate::pipeline::{Detector, DetectorOptions};
use crate::weights::{Shipped, Weights};
use crate::{with_backend, Tensor};
use clap::ValueEnum;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

/// Which stage to time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Stage {
    /// The grasp network on a batch of `--objects` crops (upload, forward, one readback).
    Grasp,
    /// The Swin backbone on one `--size` image (upload, forward, readback of the four stages).
    Swin,
    /// The whole segmentation (transform, backbone, FPN, RPN, heads, pasting) of one `--size` image.
    Segment,
    /// The full cascade (`ssgd detect`: depth fill, segmentation, Mask-D, one batched grasp pass,
    /// decoding) on a real RGB-D frame (`--rgb`/`--depth`, default the shipped example scene);
    /// the objects are the ones the segmentation finds.
    All,
}

/// Arguments of `ssgd bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// Where to run.
    #[command(flatten)]
    pub backend: BackendArgs,
    /// The stage to time.
    #[arg(long, value_enum, default_value_t = Stage::Grasp)]
    pub stage: Stage,
    /// Grasp network weights; default: the SS-GD net, C = 32, seeded random weights (for
    /// `all`: the shipped grasp net).
    #[arg(long)]
    pub grasp_weights: Option<PathBuf>,
    /// Architecture the weights must hold.
    #[arg(long, value_enum)]
    pub model: Option<ModelChoice>,
    /// Objects in the grasp batch (`all` takes the objects the segmentation finds).
    #[arg(long, default_value_t = 1)]
    pub objects: usize,
    /// Grasp crop side, pixels.
    #[arg(long, default_value_t = 224)]
    pub crop: usize,
    /// Image size WIDTHxHEIGHT for the image stages (swin).
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    pub size: (usize, usize),
    /// Segmentation weights: for `swin`, the backbone under `backbone.body.` (default: seeded
    /// random `swin_t`); for `segment` and `all`, the model (default: the shipped model).
    #[arg(long)]
    pub seg_weights: Option<PathBuf>,
    /// Timed iterations.
    #[arg(long, default_value_t = 10)]
    pub iters: usize,
    /// Untimed warm-up iterations.
    #[arg(long, default_value_t = 2)]
    pub warmup: usize,
    /// RGB image for `--stage all`.
    #[arg(long, default_value = "examples/scene_pile/rgb.png")]
    pub rgb: PathBuf,
    /// Depth (16-bit PNG in mm, float TIFF or .npy in m) for `--stage all`.
    #[arg(long, default_value = "examples/scene_pile/depth.png")]
    pub depth: PathBuf,
    /// The camera of `--rgb` / `--depth` for `--stage all`, and of the `--size` image for
    /// `--stage segment` (whose frame is then scaled to the focal length the weights were
    /// trained at, as `ssgd segment --camera` scales it).
    #[command(flatten)]
    pub camera: CameraArgs,
    /// Where the JSON goes.
    #[command(flatten)]
    pub out: JsonArgs,
}

/// What only one backend can report: GPU timestamps per pass and GPU buffer memory.
trait DeviceStats {
    /// Starts timing every GPU pass; false where that is not possible.
    fn start_pass_timing(&self) -> bool {
        false
    }
    /// (kernel, ms) of the passes timed since the start, and stops timing.
    fn take_pass_times(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
    /// Bytes of GPU buffers allocated.
    fn device_bytes(&self) -> Option<u64> {
        None
    }
}

impl DeviceStats for CpuBackend {}

impl DeviceStats for GpuBackend {
    fn start_pass_timing(&self) -> bool {
        self.set_profiling(true)
    }
    fn take_pass_times(&self) -> Vec<(&'static str, f64)> {
        let v = self.take_profile();
        self.set_profiling(false);
        v
    }
    fn device_bytes(&self) -> Option<u64> {
        Some(self.pool_bytes())
    }
}

/// GPU time per kernel over one more iteration of `f`, where the adapter has timestamps.
fn pass_times<B: DeviceStats>(b: &B, f: &mut impl FnMut() -> Result<()>) -> Result<serde_json::Value> {
    if !b.start_pass_timing() {
        return Ok(json!({ "supported": false }));
    }
    f()?;
    let passes = b.take_pass_times();
    let mut per: Vec<(&str, usize, f64)> = Vec::new();
    for (k, ms) in &passes {
        match per.iter_mut().find(|e| e.0 == *k) {
            Some(e) => {
                e.1 += 1;
                e.2 += ms;
            }
            None => per.push((k, 1, *ms)),
        }
    }
    per.sort_by(|a, b| b.2.total_cmp(&a.2));
    let total: f64 = passes.iter().map(|p| p.1).sum();
    Ok(json!({ "supported": true, "passes": passes.len(), "total_ms": total,
               "kernels": per.iter().map(|(k, n, ms)| json!({ "kernel": k, "passes": n, "ms": ms })).collect::<Vec<_>>() }))
}

/// The common fields of every stage's report.
#[allow(clippy::too_many_arguments)]
fn report<B: Backend + DeviceStats>(
    b: &B,
    a: &BenchArgs,
    stage: &str,
    (median, p90, min): (f64, f64, f64),
    flops: u64,
    gpu: serde_json::Value,
    items: (&str, f64),
    extra: serde_json::Value,
) -> serde_json::Value {
    let (backend, adapter) = backend_labels(b);
    let mut v = json!({
        "stage": stage,
        "backend": backend,
        "adapter": adapter,
        "threads": rayon::current_num_threads(),
        "iters": a.iters,
        "warmup": a.warmup,
        "latency_ms": { "median": median, "p90": p90, "min": min },
        format!("throughput_{}_per_s", items.0): items.1 / (median / 1e3),
        "flops": flops,
        "gflop_per_s": flops as f64 / (median / 1e3) / 1e9,
        "peak_rss_mib": peak_rss_mib(),
        "gpu_buffers_mib": b.device_bytes().map(|x| x as f64 / (1 << 20) as f64),
        "gpu_timestamps": gpu,
    });
    if let (Some(o), Some(e)) = (v.as_object_mut(), extra.as_object()) {
        o.extend(e.clone());
    }
    v
}

/// Parses `WIDTHxHEIGHT` (or one number for a square).
pub fn parse_size(s: &str) -> std::result::Result<(usize, usize), String> {
    let parse =
        |v: &str| v.trim().parse::<usize>().map_err(|_| format!("bad size {s:?}: expected WIDTHxHEIGHT, e.g. 640x480"));
    let (w, h) = match s.split_once(['x', 'X']) {
        Some((w, h)) => (parse(w)?, parse(h)?),
        None => (parse(s)?, parse(s)?),
    };
    if w == 0 || h == 0 {
        return Err(format!("bad size {s:?}: both sides must be positive"));
    }
    Ok((w, h))
}

/// Times `iters` runs of `f` after `warmup` untimed ones, printing progress; returns the
/// (median, p90, min) in milliseconds.
fn time_iterations(
    label: &str,
    warmup: usize,
    iters: usize,
    f: &mut impl FnMut() -> Result<()>,
) -> Result<(f64, f64, f64)> {
    let mut times = Vec::with_capacity(iters);
    for i in 0..warmup + iters {
        let t = Instant::now();
        f()?;
        let ms = t.elapsed().as_secs_f64() * 1e3;
        if i >= warmup {
            times.push(ms);
        }
        eprintln!(
            "bench {label}: iteration {}/{} {:.1} ms{}",
            i + 1,
            warmup + iters,
            ms,
            if i < warmup { " (warm-up)" } else { "" }
        );
    }
    Ok(summarise(&mut times))
}

/// Peak resident set of this process, MiB (Linux; None elsewhere).
pub fn peak_rss_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    Some(line.split_whitespace().nth(1)?.parse::<f64>().ok()? / 1024.0)
}

/// (median, p90, min) of `v`, milliseconds.
pub fn summarise(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.9), v[0])
}

fn time_grasp<B: Backend + DeviceStats>(b: &B, a: &BenchArgs, w: &Weights) -> Result<serde_json::Value> {
    let expected = a.model.map(|m| match m {
        ModelChoice::Ssgd => GraspArch::Ssgd,
        ModelChoice::Grconvnet => GraspArch::Grconvnet,
    });
    let net = GraspNetwork::load(b, w, expected)?;
    if a.crop == 0 || !a.crop.is_multiple_of(net.size_multiple()) {
        return Err(Error::Input(format!("--crop {} must be a positive multiple of {}", a.crop, net.size_multiple())));
    }
    let x = Tensor::from_fn(&[a.objects, 4, a.crop, a.crop], |i| ((i * 7919) % 2000) as f32 / 1000.0 - 1.0);
    let mut run = || {
        let maps = net.forward(b, &b.upload(&x)?)?;
        b.download(&maps.as_array()).map(|_| ())
    };
    let times = time_iterations("grasp", a.warmup, a.iters, &mut run)?;
    let gpu = pass_times(b, &mut run)?;
    let counter = FlopCounter::new(CpuBackend);
    GraspNetwork::load(&counter, w, expected)?.forward(&counter, &x)?;
    let extra = json!({ "model": net.arch(), "objects": a.objects, "input_shape": [a.objects, 4, a.crop, a.crop] });
    Ok(report(b, a, "grasp", times, counter.flops(), gpu, ("objects", a.objects as f64), extra))
}

fn time_swin<B: Backend + DeviceStats>(b: &B, a: &BenchArgs, w: &Weights, prefix: &str) -> Result<serde_json::Value> {
    let net = SwinBackbone::load(b, w, prefix)?;
    let (width, height) = a.size;
    let c = net.config().in_channels;
    let x = Tensor::from_fn(&[1, c, height, width], |i| ((i * 7919) % 2000) as f32 / 1000.0 - 1.0);
    let mut run = || {
        let out = net.forward(b, &b.upload(&x)?)?;
        b.download(&out.stages.iter().collect::<Vec<_>>()).map(|_| ())
    };
    let times = time_iterations("swin", a.warmup, a.iters, &mut run)?;
    let gpu = pass_times(b, &mut run)?;
    let counter = FlopCounter::new(CpuBackend);
    SwinBackbone::load(&counter, w, prefix)?.forward(&counter, &counter.upload(&x)?)?;
    let extra = json!({ "config": net.config(), "input_shape": [1, c, height, width] });
    Ok(report(b, a, "swin", times, counter.flops(), gpu, ("images", 1.0), extra))
}

fn time_segment<B: Backend + DeviceStats>(b: &B, a: &BenchArgs, w: &Weights) -> Result<serde_json::Value> {
    let opts = SegOptions::evaluation();
    let model = SegmentationModel::load(b, w, opts.config(w)?)?;
    let (width, height) = a.size;
    // With a camera, the frame is scaled to the focal length the weights were trained at, as
    // `ssgd segment --camera` and the cascade scale it.
    let fx = match a.camera.load()? {
        Some(intr) => {
            intr.check_size(width, height)?;
            Some(intr.fx)
        }
        None => None,
    };
    let c = model.input().channels();
    let image = Tensor::from_fn(&[1, c, height, width], |i| ((i * 7919) % 1000) as f32 / 1000.0);
    let mut detections = 0;
    let mut resized = (0, 0);
    let mut run = || {
        let out = model.forward_keeping_masks(b, &image, fx, false)?.0;
        (detections, resized) = (out.detections.len(), out.resized);
        Ok(())
    };
    let times = time_iterations("segment", a.warmup, a.iters, &mut run)?;
    let gpu = pass_times(b, &mut run)?;
    let counter = FlopCounter::new(CpuBackend);
    SegmentationModel::load(&counter, w, opts.config(w)?)?.forward_keeping_masks(&counter, &image, fx, false)?;
    let extra = json!({
        "input_shape": [1, c, height, width],
        "resize": { "min_size": model.config.min_size, "max_size": model.config.max_size, "camera_fx": fx },
        "segmentation_input": { "width": resized.0, "height": resized.1 },
        "detections": detections,
    });
    Ok(report(b, a, "segment", times, counter.flops(), gpu, ("images", 1.0), extra))
}

/// The cascade's own per-step timings (`Detections::timings_ms`), median over the iterations.
fn median_steps(runs: &[Vec<(String, f64)>]) -> serde_json::Value {
    let Some(first) = runs.first() else { return json!({}) };
    let steps: serde_json::Map<String, serde_json::Value> = first
        .iter()
        .map(|(k, _)| {
            let mut v: Vec<f64> = runs.iter().filter_map(|r| r.iter().find(|(n, _)| n == k).map(|e| e.1)).collect();
            (k.clone(), json!(summarise(&mut v).0))
        })
        .collect();
    serde_json::Value::Object(steps)
}

fn time_all<B: Backend + DeviceStats>(
    b: B,
    a: &BenchArgs,
    seg: &Weights,
    grasp: &Weights,
) -> Result<serde_json::Value> {
    let frame = crate::io::image::read_frame(&a.rgb, &a.depth, 0.001)?;
    // `ssgd detect`'s defaults: the sizes, score threshold and focal lengths the weights declare.
    let camera = a.camera.load()?;
    let opts =
        || -> Result<DetectorOptions> { Ok(DetectorOptions { camera, ..DetectorOptions::declared_by(seg, grasp)? }) };
    let det = Detector::new(b, seg, grasp, opts()?)?;
    let mut steps = Vec::new();
    let (mut objects, mut grasps) = (0, 0);
    let mut run = || {
        let d = det.detect(&frame)?;
        (objects, grasps) = (d.objects.len(), d.grasps.len());
        steps.push(d.timings_ms);
        Ok(())
    };
    let times = time_iterations("all", a.warmup, a.iters, &mut run)?;
    let gpu = pass_times(det.backend(), &mut run)?;
    let timed: Vec<_> = steps[a.warmup..a.warmup + a.iters].to_vec();
    let counter = Detector::new(FlopCounter::new(CpuBackend), seg, grasp, opts()?)?;
    counter.detect(&frame)?;
    let extra = json!({ "input_shape": [1, 4, frame.height, frame.width], "frame": a.rgb, "objects_detected": objects, "grasps": grasps,
                        "grasp_model": det.grasp_arch(), "steps_median_ms": median_steps(&timed) });
    Ok(report(det.backend(), a, "all", times, counter.backend().flops(), gpu, ("frames", 1.0), extra))
}

/// Runs `ssgd bench`.
pub fn run(a: &BenchArgs) -> Result<()> {
    if a.iters == 0 || a.objects == 0 {
        return Err(Error::Input("--iters and --objects must be at least 1".into()));
    }
    let any = a.backend.select()?;
    let v = match a.stage {
        Stage::Grasp => {
            let weights = match &a.grasp_weights {
                Some(p) => Weights::open(p)?,
                None => Weights::from_bytes(
                    crate::weights::to_bytes(&grasp_net::random_weights(32, 5, 0), None)?,
                    "seeded random SS-GD weights (C = 32)",
                )?,
            };
            with_backend!(&any, b => time_grasp(b, a, &weights)?)
        }
        Stage::Swin => {
            let (weights, prefix) = match &a.seg_weights {
                Some(p) => (Weights::open(p)?, "backbone.body."),
                None => (
                    Weights::from_bytes(
                        crate::weights::to_bytes(
                            &swin::random_weights("", 96, &[2, 2, 6, 2], &[3, 6, 12, 24], 7, 0),
                            None,
                        )?,
                        "seeded random swin_t",
                    )?,
                    "",
                ),
            };
            with_backend!(&any, b => time_swin(b, a, &weights, prefix)?)
        }
        Stage::Segment => {
            let weights = Weights::open_or_shipped(a.seg_weights.as_deref(), Shipped::Segmentation)?;
            with_backend!(&any, b => time_segment(b, a, &weights)?)
        }
        Stage::All => {
            let seg = Weights::open_or_shipped(a.seg_weights.as_deref(), Shipped::Segmentation)?;
            let grasp = Weights::open_or_shipped(a.grasp_weights.as_deref(), Shipped::Grasp)?;
            match any {
                AnyBackend::Cpu(b) => time_all(b, a, &seg, &grasp)?,
                AnyBackend::Gpu(b) => time_all(*b, a, &seg, &grasp)?,
            }
        }
    };
    emit_json(&v, a.out.json.as_deref())
}
