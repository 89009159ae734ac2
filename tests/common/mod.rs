//! Helpers shared by the integration tests: seeded random tensors, the GPU backend (or a loud
//! skip), and closeness checks that report the error they measured.
#![allow(dead_code)]

use ssgd::backend::gpu::GpuBackend;
use ssgd::core::tensor::max_abs_diff;
use ssgd::frame::RgbdFrame;
use ssgd::pipeline::Detections;
use ssgd::Tensor;
use std::path::Path;

/// A tensor of `shape` with values uniform in [-1, 1), from a SplitMix64 stream seeded by `seed`.
pub fn random(shape: &[usize], seed: u64) -> Tensor {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(1);
    Tensor::from_fn(shape, |_| {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    })
}

/// `t` with every element multiplied by `k`.
pub fn scaled(t: &Tensor, k: f32) -> Tensor {
    Tensor::from_fn(t.shape(), |i| t.data()[i] * k)
}

/// The GPU backend, printing the adapter it runs on. Without an adapter it prints a loud
/// SKIPPED line and returns None, unless `SSGD_REQUIRE_GPU=1` (set by `.ci/run`), where a
/// missing adapter fails the test.
pub fn gpu(test: &str) -> Option<GpuBackend> {
    use ssgd::backend::Backend;
    match GpuBackend::new() {
        Ok(g) => {
            println!("[{test}] GPU adapter: {}", g.name());
            Some(g)
        }
        Err(e) => {
            if std::env::var("SSGD_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("[{test}] SSGD_REQUIRE_GPU=1 but no GPU adapter: {e}");
            }
            println!("[{test}] SKIPPED: no GPU adapter ({e}); GPU results NOT checked");
            None
        }
    }
}

/// Largest absolute error of `actual` against `expected`, relative to `expected`'s largest
/// magnitude (floored at 1e-6), as used in every parity assertion.
pub fn rel_err(actual: &Tensor, expected: &Tensor) -> f32 {
    let (diff, range) = max_abs_diff(actual, expected).expect("same shapes");
    diff / range.max(1e-6)
}

/// Asserts that `actual` is within `tol` of `expected` (relative to its range) and returns the error.
pub fn assert_close(what: &str, actual: &Tensor, expected: &Tensor, tol: f32) -> f32 {
    assert_eq!(actual.shape(), expected.shape(), "{what}: shapes differ");
    let e = rel_err(actual, expected);
    assert!(e <= tol, "{what}: relative error {e:.3e} above {tol:.0e}");
    e
}

/// Accumulates the worst error per op and prints a table at the end of a test.
#[derive(Default)]
pub struct ErrorTable {
    rows: Vec<(String, f32, usize)>,
}

impl ErrorTable {
    /// Records error `e` of one case of `op`.
    pub fn record(&mut self, op: &str, e: f32) {
        match self.rows.iter_mut().find(|r| r.0 == op) {
            Some(r) => {
                r.1 = r.1.max(e);
                r.2 += 1;
            }
            None => self.rows.push((op.to_string(), e, 1)),
        }
    }

    /// Prints `title` and one line per op: cases and largest relative error.
    pub fn print(&self, title: &str) {
        println!("{title}");
        for (op, e, n) in &self.rows {
            println!("  {op:<18} {n:>3} cases  max rel err {e:.2e}");
        }
    }
}

/// The committed test fixtures (`tests/fixtures`).
pub fn fixtures() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures"))
}

/// The small example scene (152 x 120, `tests/fixtures/scene_small`), depth holes kept.
pub fn scene_small() -> RgbdFrame {
    let dir = fixtures().join("scene_small");
    ssgd::io::image::read_frame(&dir.join("rgb.png"), &dir.join("depth.png"), 0.001).unwrap()
}

/// Every number of every grasp of a detection, bit for bit, for exact comparisons.
pub fn fingerprint(d: &Detections) -> Vec<u64> {
    d.grasps
        .iter()
        .flat_map(|g| {
            let mut v = vec![g.object as u64, g.score.to_bits() as u64, g.mask_area as u64];
            v.extend(g.bbox.iter().map(|b| b.to_bits() as u64));
            v.extend(g.camera_xyz_m.iter().chain(&g.robot_xyz_m).map(|c| c.to_bits()));
            v.extend([g.robot_yaw_rad, g.width_open_m, g.width_close_m].map(f64::to_bits));
            v
        })
        .collect()
}
