//! `ssgd backbone`: the Swin backbone alone on a `.npy` image tensor, every stage dumped (a
//! parity tool: `tools/ref/compare_swin.py` compares the dumps with torchvision).

use super::args::BackendArgs;
use super::emit_json;
use crate::backend::choice::backend_labels;
use crate::backend::Backend;
use crate::core::error::{Error, Result};
use crate::models::swin::SwinBackbone;
use crate::weights::Weights;
use crate::with_backend;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `ssgd backbone`.
#[derive(clap::Args)]
pub struct BackboneArgs {
    /// Input `[B, 3, H, W]` float32 `.npy` (already normalised).
    #[arg(long)]
    pub input: PathBuf,
    /// Weights holding `{prefix}features.*` (and optionally `{prefix}norms.*`).
    #[arg(long)]
    pub weights: PathBuf,
    /// Key prefix of the backbone in the weights.
    #[arg(long, default_value = "backbone.body.")]
    pub prefix: String,
    /// Where to run.
    #[command(flatten)]
    pub backend: BackendArgs,
    /// Folder for `{prefix}features.{i}.npy` (NHWC) and `{prefix}norms.{i}.npy` (NCHW).
    #[arg(long)]
    pub dump_dir: PathBuf,
}

fn run_on<B: Backend>(b: &B, a: &BackboneArgs, w: &Weights, x: &crate::Tensor) -> Result<serde_json::Value> {
    let net = SwinBackbone::load(b, w, &a.prefix)?;
    let t = Instant::now();
    let out = net.forward(b, &b.upload(x)?)?;
    let all: Vec<&B::Tensor> = out.features.iter().chain(&out.stages).collect();
    let host = b.download(&all)?;
    let ms = t.elapsed().as_secs_f64() * 1e3;
    std::fs::create_dir_all(&a.dump_dir).map_err(|e| Error::io(&a.dump_dir, e))?;
    for (i, t) in host.iter().enumerate() {
        let name = if i < out.features.len() {
            format!("{}features.{i}", a.prefix)
        } else {
            format!("{}norms.{}", a.prefix, i - out.features.len())
        };
        crate::io::npy::write_npy(&a.dump_dir.join(format!("{name}.npy")), t)?;
    }
    let (backend, adapter) = backend_labels(b);
    Ok(
        json!({ "backend": backend, "adapter": adapter, "config": net.config(), "input_shape": x.shape(), "forward_ms": ms }),
    )
}

/// Runs `ssgd backbone`.
pub fn run(a: &BackboneArgs) -> Result<()> {
    let x = crate::io::npy::read_npy(&a.input)?;
    let w = Weights::open(&a.weights)?;
    let any = a.backend.select()?;
    let v = with_backend!(&any, b => run_on(b, a, &w, &x)?);
    emit_json(&v, None)
}
