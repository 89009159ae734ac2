//! Every op against PyTorch: `tests/fixtures/ops.safetensors` (made by
//! `tools/fixtures/make_op_fixtures.py`) holds inputs, weights and PyTorch's outputs; each case is
//! replayed on the CPU backend and, where an adapter exists, on the GPU backend.
//!
//! Tolerance: 1e-4 of the output's largest magnitude (f32 on both sides, different summation
//! orders; measured errors are around 1e-7 to 1e-6).

mod common;

use common::{gpu, rel_err, ErrorTable};
use serde_json::Value;
use ssgd::backend::cpu::CpuBackend;
use ssgd::backend::Backend;
use ssgd::core::shapes::{Activation, Conv2d, ConvTranspose2d, MaxPool2d, ResizeMode, RoiAlign, SliceAxis};
use ssgd::nn::{fold_batch_norm, BatchNorm};
use ssgd::weights::Weights;
use ssgd::Tensor;

const TOL: f32 = 1e-4;

fn fixture() -> Weights {
    Weights::open(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/ops.safetensors")).expect("ops fixture")
}

fn pair(v: &Value) -> (usize, usize) {
    match v {
        Value::Array(a) => (a[0].as_u64().unwrap() as usize, a[1].as_u64().unwrap() as usize),
        n => (n.as_u64().unwrap() as usize, n.as_u64().unwrap() as usize),
    }
}

fn act(v: &Value) -> Activation {
    match v.as_str().unwrap_or("none") {
        "relu" => Activation::Relu,
        "gelu" => Activation::Gelu,
        "sigmoid" => Activation::Sigmoid,
        _ => Activation::None,
    }
}

/// Runs one fixture case on backend `b`, returning ssgd's output.
fn run_case<B: Backend>(b: &B, w: &Weights, name: &str, op: &str, p: &Value) -> Tensor {
    let get = |k: &str| w.get(&format!("{name}.{k}")).ok();
    let up = |k: &str| get(k).map(|t| b.upload(&t).unwrap());
    let x = up("x").expect("every case has x");
    let bn = || BatchNorm {
        weight: get("bn_weight").unwrap(),
        bias: get("bn_bias").unwrap(),
        mean: get("bn_mean").unwrap(),
        var: get("bn_var").unwrap(),
        eps: 1e-5,
    };
    let out = match op {
        "conv2d" => {
            let c = Conv2d {
                stride: pair(&p["stride"]),
                padding: pair(&p["padding"]),
                dilation: pair(&p["dilation"]),
                groups: p["groups"].as_u64().unwrap() as usize,
                activation: act(&p["act"]),
            };
            b.conv2d(&x, &up("w").unwrap(), up("b").as_ref(), None, &c)
        }
        "conv_transpose2d" => {
            let c = ConvTranspose2d {
                stride: pair(&p["stride"]),
                padding: pair(&p["padding"]),
                output_padding: pair(&p["output_padding"]),
                dilation: pair(&p["dilation"]),
                groups: p["groups"].as_u64().unwrap() as usize,
                activation: Activation::None,
            };
            b.conv_transpose2d(&x, &up("w").unwrap(), up("b").as_ref(), &c)
        }
        "conv_bn" => {
            let (fw, fb) = fold_batch_norm(&get("w").unwrap(), get("b").as_ref(), &bn()).unwrap();
            b.conv2d(&x, &b.upload(&fw).unwrap(), Some(&b.upload(&fb).unwrap()), None, &Conv2d::new(1, 1))
        }
        "batch_norm" => {
            let (s, t) = bn().scale_shift();
            b.batch_norm(&x, &b.upload(&s).unwrap(), &b.upload(&t).unwrap())
        }
        "matmul" => {
            b.matmul(&x, &up("y").unwrap(), up("b").as_ref(), p["transpose_b"].as_bool().unwrap(), Activation::None)
        }
        "layer_norm" => b.layer_norm(&x, &up("w").unwrap(), &up("b").unwrap(), p["eps"].as_f64().unwrap() as f32),
        "softmax" => b.softmax(&x),
        "activation" => b.activation(&x, act(&p["act"])),
        "add" => b.add(&x, &up("y").unwrap()),
        "mul" => b.mul(&x, &up("y").unwrap()),
        "global_avg_pool" => b.global_avg_pool(&x),
        "max_pool2d" => {
            let m = MaxPool2d {
                kernel: pair(&p["kernel"]),
                stride: pair(&p["stride"]),
                padding: pair(&p["padding"]),
                dilation: pair(&p["dilation"]),
                ceil_mode: p["ceil_mode"].as_bool().unwrap(),
            };
            b.max_pool2d(&x, &m)
        }
        "resize" => {
            let mode = if p["mode"] == "nearest" { ResizeMode::Nearest } else { ResizeMode::Bilinear };
            b.resize(&x, pair(&p["size"]), mode)
        }
        "concat" => b.concat(&[&x, &up("y").unwrap()], p["dim"].as_u64().unwrap() as usize),
        "permute" => {
            let dims: Vec<usize> = p["dims"].as_array().unwrap().iter().map(|d| d.as_u64().unwrap() as usize).collect();
            b.permute(&x, &dims)
        }
        "pad" => {
            let pads: Vec<(usize, usize)> = p["pads"].as_array().unwrap().iter().map(pair).collect();
            b.pad(&x, &pads, p["value"].as_f64().unwrap() as f32)
        }
        "slice" => {
            let g = |k: &str| p[k].as_u64().unwrap() as usize;
            b.slice(&x, SliceAxis { dim: g("dim"), start: g("start"), end: g("end"), step: g("step") })
        }
        "roi_align" => {
            let r = RoiAlign {
                output: pair(&p["output"]),
                spatial_scale: p["spatial_scale"].as_f64().unwrap() as f32,
                sampling_ratio: p["sampling_ratio"].as_u64().unwrap() as usize,
                aligned: p["aligned"].as_bool().unwrap(),
            };
            b.roi_align(&x, &up("y").unwrap(), &r)
        }
        other => panic!("fixture has unknown op {other}"),
    }
    .unwrap_or_else(|e| panic!("{name}: {e}"));
    b.download(&[&out]).unwrap().remove(0)
}

fn check_all<B: Backend>(b: &B, label: &str) {
    let w = fixture();
    let cases: Vec<Value> = serde_json::from_str(w.meta("ssgd.cases").expect("case list")).unwrap();
    assert!(cases.len() >= 58, "fixture holds {} cases", cases.len());
    let mut table = ErrorTable::default();
    for c in &cases {
        let (name, op) = (c["name"].as_str().unwrap(), c["op"].as_str().unwrap());
        let got = run_case(b, &w, name, op, &c["params"]);
        let expect = w.get(&format!("{name}.out")).unwrap();
        assert_eq!(got.shape(), expect.shape(), "{label} {name}: shape");
        let e = rel_err(&got, &expect);
        assert!(e <= TOL, "{label} {name}: relative error {e:.3e} above {TOL:.0e}");
        table.record(op, e);
    }
    table.print(&format!("{label} vs PyTorch {}", w.meta("ssgd.torch").unwrap_or("?")));
}

#[test]
fn cpu_ops_match_pytorch() {
    check_all(&CpuBackend, "CPU");
}

#[test]
fn gpu_ops_match_pytorch() {
    let Some(g) = gpu("ops vs PyTorch") else { return };
    check_all(&g, "GPU");
}
