//! Memory-mapped safetensors weights, looked up by PyTorch state_dict key, widened to f32, and
//! the shipped models ([`Shipped`]: built into the binary, or from `SSGD_WEIGHTS_DIR`).

use crate::core::error::{Error, Result};
use crate::core::tensor::Tensor;
use safetensors::tensor::{Dtype, Metadata};
use safetensors::SafeTensors;
use std::collections::HashMap;
use std::path::Path;

enum Storage {
    Mapped(memmap2::Mmap),
    Owned(Vec<u8>),
    Static(&'static [u8]),
}

impl Storage {
    fn bytes(&self) -> &[u8] {
        match self {
            Storage::Mapped(m) => m,
            Storage::Owned(v) => v,
            Storage::Static(s) => s,
        }
    }
}

/// The models ssgd ships in `weights/`, the defaults of every command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shipped {
    /// The segmentation (`ssgd_seg.safetensors`).
    Segmentation,
    /// The SS-GD grasp network (`ssgd_grasp.safetensors`).
    Grasp,
}

impl Shipped {
    /// The file's name, in `weights/` and in `SSGD_WEIGHTS_DIR`.
    pub fn file_name(self) -> &'static str {
        match self {
            Shipped::Segmentation => "ssgd_seg.safetensors",
            Shipped::Grasp => "ssgd_grasp.safetensors",
        }
    }

    /// The copy built into the binary (cargo feature `builtin-weights`, on by default).
    pub fn builtin(self) -> Option<&'static [u8]> {
        #[cfg(feature = "builtin-weights")]
        {
            Some(match self {
                Shipped::Segmentation => include_bytes!("../weights/ssgd_seg.safetensors").as_slice(),
                Shipped::Grasp => include_bytes!("../weights/ssgd_grasp.safetensors").as_slice(),
            })
        }
        #[cfg(not(feature = "builtin-weights"))]
        {
            None
        }
    }

    /// The weights: `$SSGD_WEIGHTS_DIR/<file name>` when that variable is set, else the built-in
    /// copy; an error naming both ways when neither is there.
    pub fn open(self) -> Result<Weights> {
        if let Some(dir) = std::env::var_os("SSGD_WEIGHTS_DIR") {
            let path = Path::new(&dir).join(self.file_name());
            return Weights::open(&path).map_err(|e| Error::Input(format!("SSGD_WEIGHTS_DIR: {e}")));
        }
        match self.builtin() {
            Some(bytes) => Weights::parse(Storage::Static(bytes), format!("built-in {}", self.file_name())),
            None => Err(Error::Input(format!(
                "ssgd was built without its weights (feature builtin-weights): give the {} file or set SSGD_WEIGHTS_DIR",
                self.file_name()
            ))),
        }
    }

    /// Where [`Shipped::open`] takes the weights from, in words.
    pub fn origin(self) -> String {
        match (std::env::var_os("SSGD_WEIGHTS_DIR"), self.builtin()) {
            (Some(dir), _) => Path::new(&dir).join(self.file_name()).display().to_string(),
            (None, Some(bytes)) => format!("built into the binary ({} bytes)", bytes.len()),
            (None, None) => "none (built without the builtin-weights feature)".into(),
        }
    }
}

/// A safetensors file (mapped, not read) or buffer: tensors by name plus `__metadata__`.
pub struct Weights {
    storage: Storage,
    header_len: usize,
    metadata: Metadata,
    source: String,
}

impl Weights {
    /// The file at `path`, or where there is none the shipped model `shipped` ([`Shipped::open`]).
    pub fn open_or_shipped(path: Option<&Path>, shipped: Shipped) -> Result<Self> {
        match path {
            Some(p) => Weights::open(p),
            None => shipped.open(),
        }
    }

    /// Maps `path` and parses its header ("weights file ... not found" when there is no such file).
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        if !path.is_file() {
            return Err(Error::Input(format!("weights file {} not found", path.display())));
        }
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        // SAFETY: the file is opened read-only and not modified by ssgd while mapped; a file
        // truncated by another process is outside what any mmap reader can guard against.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| Error::io(path, e))?;
        Self::parse(Storage::Mapped(map), path.display().to_string())
    }

    /// Parses a safetensors buffer held in memory (e.g. weights embedded in an application).
    pub fn from_bytes(bytes: Vec<u8>, source: &str) -> Result<Self> {
        Self::parse(Storage::Owned(bytes), source.to_string())
    }

    fn parse(storage: Storage, source: String) -> Result<Self> {
        let (header_len, metadata) = SafeTensors::read_metadata(storage.bytes())
            .map_err(|e| Error::Weights(format!("{source} is not a valid safetensors file: {e}")))?;
        let w = Weights { storage, header_len, metadata, source };
        // Validate every tensor's byte range now, so that later lookups cannot fail on layout.
        for (name, info) in w.metadata.tensors() {
            let (start, end) = info.data_offsets;
            if 8 + w.header_len + end > w.storage.bytes().len() || start > end {
                return Err(Error::Weights(format!("{}: tensor {name} lies outside the file (truncated?)", w.source)));
            }
        }
        Ok(w)
    }

    /// Where the weights came from (a path or the caller's label).
    pub fn source(&self) -> &str {
        &self.source
    }

    /// Tensor names, sorted.
    pub fn names(&self) -> Vec<String> {
        let mut v: Vec<String> = self.metadata.tensors().keys().cloned().collect();
        v.sort();
        v
    }

    /// Whether a tensor named `name` exists.
    pub fn contains(&self, name: &str) -> bool {
        self.metadata.info(name).is_some()
    }

    /// The shape of tensor `name`, if present.
    pub fn shape_of(&self, name: &str) -> Option<Vec<usize>> {
        self.metadata.info(name).map(|i| i.shape.clone())
    }

    /// A `__metadata__` entry.
    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata.metadata().as_ref().and_then(|m: &HashMap<String, String>| m.get(key)).map(String::as_str)
    }

    /// The training configuration in the `ssgd.config` metadata (JSON), if any and readable.
    pub fn config(&self) -> Option<serde_json::Value> {
        self.meta("ssgd.config").and_then(|c| serde_json::from_str(c).ok())
    }

    /// The focal lengths the model was trained at, in pixels of its input (`ssgd.config`
    /// `focal_px`: `[lo, hi]`, 0 < lo <= hi), if declared.
    pub fn focal_px(&self) -> Result<Option<[f64; 2]>> {
        let Some(v) = self.config().map(|c| c["focal_px"].clone()).filter(|v| !v.is_null()) else {
            return Ok(None);
        };
        match v.as_array().map(|a| a.iter().map(serde_json::Value::as_f64).collect::<Option<Vec<f64>>>()) {
            Some(Some(r)) if r.len() == 2 && r[0] > 0.0 && r[0] <= r[1] && r[1].is_finite() => Ok(Some([r[0], r[1]])),
            _ => Err(Error::Weights(format!(
                "{}: ssgd.config focal_px is {v}, expected [lo, hi] pixels with 0 < lo <= hi",
                self.source
            ))),
        }
    }

    /// Tensor `name` as f32 (f16 and bf16 widened).
    pub fn get(&self, name: &str) -> Result<Tensor> {
        let info = self
            .metadata
            .info(name)
            .ok_or_else(|| Error::Weights(format!("{}: missing tensor {name}", self.source)))?;
        let (start, end) = info.data_offsets;
        let raw = &self.storage.bytes()[8 + self.header_len + start..8 + self.header_len + end];
        let n: usize = info.shape.iter().product();
        let data: Vec<f32> = match info.dtype {
            Dtype::F32 => bytemuck::pod_collect_to_vec(raw),
            Dtype::F16 => raw.chunks_exact(2).map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32()).collect(),
            Dtype::BF16 => raw.chunks_exact(2).map(|b| half::bf16::from_le_bytes([b[0], b[1]]).to_f32()).collect(),
            Dtype::F64 => {
                raw.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().expect("8-byte chunk")) as f32).collect()
            }
            other => {
                return Err(Error::Weights(format!("{}: tensor {name} has unsupported dtype {other:?}", self.source)))
            }
        };
        if data.len() != n {
            return Err(Error::Weights(format!(
                "{}: tensor {name} holds {} values for shape {:?}",
                self.source,
                data.len(),
                info.shape
            )));
        }
        Tensor::new(&info.shape, data)
    }

    /// Fails unless tensor `name` exists with shape `expected` (the error names both shapes).
    pub fn expect_shape(&self, name: &str, expected: &[usize]) -> Result<()> {
        match self.shape_of(name) {
            None => Err(Error::Weights(format!("{}: missing tensor {name}", self.source))),
            Some(s) if s != expected => {
                Err(Error::Weights(format!("{}: tensor {name} has shape {s:?}, expected {expected:?}", self.source)))
            }
            Some(_) => Ok(()),
        }
    }

    /// Tensor `name`, which must have shape `expected`.
    pub fn get_shaped(&self, name: &str, expected: &[usize]) -> Result<Tensor> {
        let t = self.get(name)?;
        if t.shape() != expected {
            return Err(Error::Weights(format!(
                "{}: tensor {name} has shape {:?}, expected {expected:?}",
                self.source,
                t.shape()
            )));
        }
        Ok(t)
    }
}

/// `tensors` serialised as f32 safetensors with optional `__metadata__`.
pub fn to_bytes(tensors: &[(String, Tensor)], metadata: Option<HashMap<String, String>>) -> Result<Vec<u8>> {
    let views: Vec<(String, safetensors::tensor::TensorView)> = tensors
        .iter()
        .map(|(n, t)| {
            safetensors::tensor::TensorView::new(Dtype::F32, t.shape().to_vec(), bytemuck::cast_slice(t.data()))
                .map(|v| (n.clone(), v))
                .map_err(|e| Error::Weights(format!("{n}: {e}")))
        })
        .collect::<Result<_>>()?;
    safetensors::serialize(views, metadata).map_err(|e| Error::Weights(e.to_string()))
}

/// Writes `tensors` as an f32 safetensors file at `path` (through a temporary file renamed when
/// complete), with optional `__metadata__`.
pub fn save(path: &Path, tensors: &[(String, Tensor)], metadata: Option<HashMap<String, String>>) -> Result<()> {
    crate::io::files::write_atomic(path, &to_bytes(tensors, metadata)?)
}
