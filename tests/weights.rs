//! Safetensors loading: f32/f16/bf16 widening, lookups by key, and the errors for a missing
//! tensor, a wrong shape, a truncated file and a file that is not safetensors.

use safetensors::tensor::{Dtype, TensorView};
use ssgd::weights::{save, Weights};
use ssgd::Tensor;
use std::collections::HashMap;

fn tmp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("ssgd-weights-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn f32_round_trip_with_metadata() {
    let path = tmp("a.safetensors");
    let t = Tensor::from_fn(&[2, 3], |i| i as f32 - 2.5);
    let meta = HashMap::from([("ssgd.arch".to_string(), "test".to_string())]);
    save(&path, &[("layer.weight".into(), t.clone())], Some(meta)).unwrap();
    let w = Weights::open(&path).unwrap();
    assert_eq!(w.get("layer.weight").unwrap(), t);
    assert_eq!(w.meta("ssgd.arch"), Some("test"));
    assert_eq!(w.names(), vec!["layer.weight".to_string()]);
    let e = w.get("layer.bias").unwrap_err().to_string();
    assert!(e.contains("missing tensor layer.bias"), "{e}");
    let e = w.get_shaped("layer.weight", &[3, 2]).unwrap_err().to_string();
    assert!(e.contains("layer.weight") && e.contains("[2, 3]") && e.contains("expected [3, 2]"), "{e}");
}

#[test]
fn half_precision_is_widened() {
    let vals = [0.5f32, -1.25, 3.0, 65504.0];
    let f16: Vec<u8> = vals.iter().flat_map(|v| half::f16::from_f32(*v).to_le_bytes()).collect();
    let bf16: Vec<u8> = vals.iter().flat_map(|v| half::bf16::from_f32(*v).to_le_bytes()).collect();
    let bytes = safetensors::serialize(
        vec![
            ("h".to_string(), TensorView::new(Dtype::F16, vec![4], &f16).unwrap()),
            ("b".to_string(), TensorView::new(Dtype::BF16, vec![2, 2], &bf16).unwrap()),
        ],
        None,
    )
    .unwrap();
    let w = Weights::from_bytes(bytes, "memory").unwrap();
    assert_eq!(w.get("h").unwrap().data(), &vals);
    let b = w.get("b").unwrap();
    assert_eq!(b.shape(), &[2, 2]);
    assert_eq!(&b.data()[..3], &vals[..3]);
    assert!((b.data()[3] - 65504.0).abs() < 300.0, "bf16 keeps 8 bits of mantissa");
}

#[test]
fn truncated_and_foreign_files_are_errors() {
    let path = tmp("full.safetensors");
    save(&path, &[("w".into(), Tensor::zeros(&[1000]))], None).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let cut = tmp("cut.safetensors");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = Weights::open(&cut).err().unwrap().to_string();
    assert!(e.contains("cut.safetensors"), "{e}");
    let junk = tmp("junk.safetensors");
    std::fs::write(&junk, b"definitely not safetensors").unwrap();
    let e = Weights::open(&junk).err().unwrap().to_string();
    assert!(e.contains("not a valid safetensors file"), "{e}");
    let e = Weights::open(tmp("absent.safetensors")).err().unwrap().to_string();
    assert!(e.contains("absent.safetensors"), "{e}");
}
