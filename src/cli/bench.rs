//! `ssgd bench`: per-stage latency (median, p90, min over iterations after warm-up),
//! throughput and memory, on either backend.

use super::grasp::ModelChoice;
use super::{backend_labels, emit_json, AnyBackend, BackendChoice};
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::models::segmentation::SegmentationModel;
use crate::models::swin::{self, SwinBackbone};
use crate::models::{grasp_net, GraspArch, GraspNetwork};
use crate::weights::Weights;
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
}

/// Arguments of `ssgd bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// Where to run.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// The stage to time.
    #[arg(long, value_enum, default_value_t = Stage::Grasp)]
    pub stage: Stage,
    /// Grasp network weights; default: the SS-GD net, C = 32, seeded random weights.
    #[arg(long)]
    pub grasp_weights: Option<PathBuf>,
    /// Architecture the weights must hold.
    #[arg(long, value_enum)]
    pub model: Option<ModelChoice>,
    /// Objects in the grasp batch.
    #[arg(long, default_value_t = 1)]
    pub objects: usize,
    /// Grasp crop side, pixels.
    #[arg(long, default_value_t = 224)]
    pub crop: usize,
    /// Image size WIDTHxHEIGHT for the image stages (swin).
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    pub size: (usize, usize),
    /// Segmentation weights: for `swin`, the backbone under `backbone.body.` (default: seeded
    /// random `swin_t`); for `segment`, the model (default: weights/ssgd_seg.safetensors).
    #[arg(long)]
    pub seg_weights: Option<PathBuf>,
    /// Timed iterations.
    #[arg(long, default_value_t = 10)]
    pub iters: usize,
    /// Untimed warm-up iterations.
    #[arg(long, default_value_t = 2)]
    pub warmup: usize,
    /// Write the JSON result here instead of stdout.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Parses `WIDTHxHEIGHT` (or one number for a square).
pub fn parse_size(s: &str) -> std::result::Result<(usize, usize), String> {
    let parse = |v: &str| v.trim().parse::<usize>().map_err(|_| format!("bad size {s:?}: expected WIDTHxHEIGHT, e.g. 640x480"));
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
fn time_iterations(label: &str, warmup: usize, iters: usize, mut f: impl FnMut() -> Result<()>) -> Result<(f64, f64, f64)> {
    let mut times = Vec::with_capacity(iters);
    for i in 0..warmup + iters {
        let t = Instant::now();
        f()?;
        let ms = t.elapsed().as_secs_f64() * 1e3;
        if i >= warmup {
            times.push(ms);
        }
        eprintln!("bench {label}: iteration {}/{} {:.1} ms{}", i + 1, warmup + iters, ms, if i < warmup { " (warm-up)" } else { "" });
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

fn time_grasp<B: Backend>(b: &B, a: &BenchArgs, w: &Weights) -> Result<serde_json::Value> {
    let expected = a.model.map(|m| match m {
        ModelChoice::Ssgd => GraspArch::Ssgd,
        ModelChoice::Grconvnet => GraspArch::Grconvnet,
    });
    let net = GraspNetwork::load(b, w, expected)?;
    if a.crop == 0 || a.crop % net.size_multiple() != 0 {
        return Err(Error::Input(format!("--crop {} must be a positive multiple of {}", a.crop, net.size_multiple())));
    }
    let x = Tensor::from_fn(&[a.objects, 4, a.crop, a.crop], |i| ((i * 7919) % 2000) as f32 / 1000.0 - 1.0);
    let (median, p90, min) = time_iterations("grasp", a.warmup, a.iters, || {
        let maps = net.forward(b, &b.upload(&x)?)?;
        b.download(&maps.as_array()).map(|_| ())
    })?;
    let (backend, adapter) = backend_labels(b);
    Ok(json!({
        "stage": "grasp",
        "backend": backend,
        "adapter": adapter,
        "model": net.arch(),
        "objects": a.objects,
        "input_shape": [a.objects, 4, a.crop, a.crop],
        "iters": a.iters,
        "warmup": a.warmup,
        "latency_ms": { "median": median, "p90": p90, "min": min },
        "throughput_objects_per_s": a.objects as f64 / (median / 1e3),
        "peak_rss_mib": peak_rss_mib(),
    }))
}

fn time_swin<B: Backend>(b: &B, a: &BenchArgs, w: &Weights, prefix: &str) -> Result<serde_json::Value> {
    let net = SwinBackbone::load(b, w, prefix)?;
    let (width, height) = a.size;
    let x = Tensor::from_fn(&[1, 3, height, width], |i| ((i * 7919) % 2000) as f32 / 1000.0 - 1.0);
    let (median, p90, min) = time_iterations("swin", a.warmup, a.iters, || {
        let out = net.forward(b, &b.upload(&x)?)?;
        b.download(&out.stages.iter().collect::<Vec<_>>()).map(|_| ())
    })?;
    let (backend, adapter) = backend_labels(b);
    Ok(json!({
        "stage": "swin",
        "backend": backend,
        "adapter": adapter,
        "config": net.config(),
        "input_shape": [1, 3, height, width],
        "iters": a.iters,
        "warmup": a.warmup,
        "latency_ms": { "median": median, "p90": p90, "min": min },
        "throughput_images_per_s": 1e3 / median,
        "peak_rss_mib": peak_rss_mib(),
    }))
}

fn time_segment<B: Backend>(b: &B, a: &BenchArgs, w: &Weights) -> Result<serde_json::Value> {
    let opts = super::segment::SegOptions::evaluation(PathBuf::new());
    let model = SegmentationModel::load(b, w, opts.config(w)?)?;
    let (width, height) = a.size;
    let image = Tensor::from_fn(&[1, 3, height, width], |i| ((i * 7919) % 1000) as f32 / 1000.0);
    let mut detections = 0;
    let (median, p90, min) = time_iterations("segment", a.warmup, a.iters, || {
        detections = model.forward(b, &image, false)?.detections.len();
        Ok(())
    })?;
    let (backend, adapter) = backend_labels(b);
    Ok(json!({
        "stage": "segment",
        "backend": backend,
        "adapter": adapter,
        "input_shape": [1, 3, height, width],
        "resize": { "min_size": model.config.min_size, "max_size": model.config.max_size },
        "detections": detections,
        "iters": a.iters,
        "warmup": a.warmup,
        "latency_ms": { "median": median, "p90": p90, "min": min },
        "throughput_images_per_s": 1e3 / median,
        "peak_rss_mib": peak_rss_mib(),
    }))
}

/// Runs `ssgd bench`.
pub fn run(a: &BenchArgs) -> Result<()> {
    if a.iters == 0 || a.objects == 0 {
        return Err(Error::Input("--iters and --objects must be at least 1".into()));
    }
    let any = AnyBackend::select(a.backend)?;
    let v = match a.stage {
        Stage::Grasp => {
            let weights = match &a.grasp_weights {
                Some(p) => Weights::open(crate::weights::existing(p)?)?,
                None => Weights::from_bytes(crate::weights::to_bytes(&grasp_net::random_weights(32, 5, 0), None)?, "seeded random SS-GD weights (C = 32)")?,
            };
            with_backend!(&any, b => time_grasp(b, a, &weights)?)
        }
        Stage::Swin => {
            let (weights, prefix) = match &a.seg_weights {
                Some(p) => (Weights::open(crate::weights::existing(p)?)?, "backbone.body."),
                None => (
                    Weights::from_bytes(crate::weights::to_bytes(&swin::random_weights("", 96, &[2, 2, 6, 2], &[3, 6, 12, 24], 7, 0), None)?, "seeded random swin_t")?,
                    "",
                ),
            };
            with_backend!(&any, b => time_swin(b, a, &weights, prefix)?)
        }
        Stage::Segment => {
            let path = a.seg_weights.clone().unwrap_or_else(|| PathBuf::from("weights/ssgd_seg.safetensors"));
            let weights = Weights::open(crate::weights::existing(&path)?)?;
            with_backend!(&any, b => time_segment(b, a, &weights)?)
        }
    };
    emit_json(&v, a.json.as_deref())
}
