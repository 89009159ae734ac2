//! Seeded mutation fuzzing of everything ssgd parses (issue 19), on stable Rust: safetensors
//! headers and data, PNG / JPEG / TIFF / `.npy` images and depth maps, `camera.json`, the
//! extrinsic, COCO annotations, Cornell / Jacquard rectangles, GraspNet label images, real-frame
//! labels and generated-scene labels.
//!
//! Each target starts from valid files and applies 1 to 4 random edits per case (bit flips,
//! boundary bytes and words, truncation, deleted or repeated runs, numbers in text replaced by
//! extreme ones, stray punctuation), with half of the edits aimed at the header. Every case must
//! return (`Ok` or `Err`), never panic; the peak resident memory of the whole run stays under
//! 2 GiB (image sides are checked against `ssgd::frame::MAX_SIDE` before decoding, `.npy` and RLE
//! sizes against the data present).
//!
//! - `cargo test --release --test fuzz`: `SSGD_FUZZ_CASES` cases per target (500 by default, a
//!   few seconds), plus the regression cases: inputs that once crashed or allocated without bound.
//! - `cargo test --release --test fuzz -- --ignored`: the long run, 20,000 cases per target
//!   unless `SSGD_FUZZ_CASES` says otherwise (`SSGD_FUZZ_SEED` changes the stream).
//!
//! A panicking case is written to `target/fuzz-crashes/` and named in the failure, to become a
//! regression case below once fixed.

use ssgd::backend::cpu::CpuBackend;
use ssgd::camera::{Extrinsic, Intrinsics};
use ssgd::eval::datasets::{self, SegImages};
use ssgd::io::image::{read_depth, read_frame, read_ids, read_mask, read_rgb};
use ssgd::models::GraspNetwork;
use ssgd::weights::Weights;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::Instant;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

fn fixture(name: &str) -> Vec<u8> {
    std::fs::read(fixtures().join(name)).unwrap()
}

/// SplitMix64: the same seed gives the same cases on every machine.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const NUMBERS: [&str; 12] = [
    "0",
    "-1",
    "1e308",
    "-1e308",
    "NaN",
    "18446744073709551616",
    "4294967296",
    "-0",
    "1e-310",
    "99999999",
    "2147483648",
    "0.5",
];
const PUNCTUATION: &[u8] = b"{}[],:\"\n;. -";
const BYTES: [u8; 6] = [0, 1, 0x7f, 0x80, 0xfe, 0xff];
const WORDS: [u32; 6] = [0, 1, 0x7fff_ffff, 0xffff_ffff, 0x0001_0000, 0x1000_0000];

/// One to four random edits of `seed`; half of the positions fall in its first `focus` bytes.
fn mutate(rng: &mut Rng, seed: &[u8], focus: usize) -> Vec<u8> {
    let mut v = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        let len = v.len().max(1);
        let at = if rng.below(2) == 0 { rng.below(focus.min(len)) } else { rng.below(len) };
        let last = v.len().saturating_sub(1);
        match rng.below(8) {
            0 if !v.is_empty() => v[at.min(last)] ^= 1 << rng.below(8),
            1 if !v.is_empty() => v[at.min(last)] = BYTES[rng.below(BYTES.len())],
            2 if v.len() >= 4 => {
                let at = at.min(v.len() - 4);
                v[at..at + 4].copy_from_slice(&WORDS[rng.below(WORDS.len())].to_le_bytes());
            }
            3 => v.truncate(at),
            4 => {
                let end = (at + 1 + rng.below(64)).min(v.len());
                v.drain(at.min(end)..end);
            }
            5 => {
                let end = (at + 1 + rng.below(64)).min(v.len());
                let run = v[at.min(end)..end].to_vec();
                let to = rng.below(v.len() + 1);
                v.splice(to..to, run);
            }
            6 => {
                // A number in text: the run of digits at or after `at` becomes an extreme one.
                let Some(start) = (at..v.len()).find(|&i| v[i].is_ascii_digit()) else { continue };
                let end = (start..v.len()).find(|&i| !v[i].is_ascii_digit() && v[i] != b'.').unwrap_or(v.len());
                v.splice(start..end, NUMBERS[rng.below(NUMBERS.len())].bytes());
            }
            _ => {
                let to = at.min(v.len());
                v.insert(to, PUNCTUATION[rng.below(PUNCTUATION.len())]);
            }
        }
    }
    v
}

/// One case: writes the bytes where the parser reads them, runs it, and says whether it accepted them.
type Run = Box<dyn Fn(&[u8]) -> bool>;

/// A parser under test: its valid seed files, the length of their header region, and a call that
/// writes one case's bytes where the parser reads them and runs it.
struct Target {
    name: &'static str,
    seeds: Vec<Vec<u8>>,
    focus: usize,
    run: Run,
}

fn png(img: image::DynamicImage) -> Vec<u8> {
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png).unwrap();
    out
}

fn jpeg(img: image::DynamicImage) -> Vec<u8> {
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Jpeg).unwrap();
    out
}

fn tiny_rgb() -> image::DynamicImage {
    image::DynamicImage::ImageRgb8(image::RgbImage::from_fn(8, 6, |x, y| image::Rgb([x as u8 * 30, y as u8 * 40, 90])))
}

fn tiny_depth() -> image::DynamicImage {
    image::DynamicImage::ImageLuma16(image::ImageBuffer::from_fn(8, 6, |x, y| {
        image::Luma([500 + x as u16 * 7 + y as u16])
    }))
}

fn tiff_f32(w: u32, h: u32) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    let mut enc = tiff::encoder::TiffEncoder::new(&mut out).unwrap();
    let data: Vec<f32> = (0..w * h).map(|i| 0.5 + i as f32 * 1e-3).collect();
    enc.write_image::<tiff::encoder::colortype::Gray32Float>(w, h, &data).unwrap();
    out.into_inner()
}

/// A version-1 `.npy` header for `descr` and `shape` (a Python tuple), without data.
fn npy_header(descr: &str, shape: &str) -> Vec<u8> {
    let mut h = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    [b"\x93NUMPY\x01\x00".as_slice(), &(h.len() as u16).to_le_bytes(), h.as_bytes()].concat()
}

/// The CRC-32 of a PNG chunk (type and data), so that an edited header stays a valid chunk.
fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xffff_ffffu32;
    for &b in bytes {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 { 0xedb8_8320 ^ (c >> 1) } else { c >> 1 };
        }
    }
    !c
}

fn write(path: &Path, bytes: &[u8]) {
    std::fs::write(path, bytes).unwrap();
}

/// Every target, with its files in a folder of its own under `root`.
fn targets(root: &Path) -> Vec<Target> {
    let dir = |name: &str| {
        let d = root.join(name);
        std::fs::create_dir_all(&d).unwrap();
        d
    };
    let mut t = Vec::new();

    let d = dir("weights");
    t.push(Target {
        name: "safetensors (grasp net)",
        seeds: vec![fixture("grasp_net_trained.safetensors"), fixture("grconvnet_small.safetensors")],
        focus: 4096,
        run: Box::new(move |b| {
            let path = d.join("w.safetensors");
            write(&path, b);
            let Ok(w) = Weights::open(&path) else { return false };
            for n in w.names() {
                let _ = w.get(&n);
            }
            let _ = w.config();
            GraspNetwork::load(&CpuBackend::new(), &w, None).is_ok()
        }),
    });

    let d = dir("rgb");
    let seeds = vec![png(tiny_rgb()), jpeg(tiny_rgb()), fixture("scene_small/rgb.png")];
    t.push(Target {
        name: "RGB image (PNG, JPEG)",
        seeds,
        focus: 64,
        run: Box::new(move |b| {
            let path = d.join("rgb.png");
            write(&path, b);
            let ok = read_rgb(&path).is_ok();
            let _ = read_mask(&path, 8, 6);
            ok
        }),
    });

    let d = dir("depth");
    write(&d.join("rgb.png"), &png(tiny_rgb()));
    let npy = ssgd::io::npy::npy_bytes(&ssgd::Tensor::from_fn(&[6, 8], |i| 0.4 + i as f32 * 0.01));
    let seeds = vec![png(tiny_depth()), fixture("scene_small/depth.png"), tiff_f32(8, 6), npy.clone()];
    let kinds = ["png", "png", "tiff", "npy"];
    t.push(Target {
        name: "depth (16-bit PNG, float TIFF, .npy) and the RGB-D frame",
        seeds,
        focus: 128,
        run: Box::new(move |b| {
            // The seed's kind is not known here: every extension is tried.
            let mut ok = false;
            for ext in kinds {
                let path = d.join(format!("depth.{ext}"));
                write(&path, b);
                ok |= read_depth(&path, 0.001).is_ok();
                let _ = read_frame(&d.join("rgb.png"), &path, 0.001);
            }
            ok
        }),
    });

    t.push(Target {
        name: ".npy arrays",
        seeds: vec![npy, [npy_header("<u2", "(2, 3)"), vec![1, 0, 2, 0, 3, 0, 4, 0, 5, 0, 6, 0]].concat()],
        focus: 128,
        run: Box::new(|b| ssgd::io::npy::parse_npy(b).is_ok()),
    });

    let d = dir("camera");
    t.push(Target {
        name: "camera.json",
        seeds: vec![fixture("scene_small/camera.json")],
        focus: 256,
        run: Box::new(move |b| {
            let path = d.join("camera.json");
            write(&path, b);
            Intrinsics::load(&path).is_ok()
        }),
    });

    let d = dir("extrinsic");
    t.push(Target {
        name: "extrinsic (matrix, translation + quaternion, TF)",
        seeds: vec![
            fixture("scene_small/extrinsic.json"),
            br#"{"T_robot_camera": [[0, -1, 0, 0.4], [-1, 0, 0, 0.1], [0, 0, -1, 0.9], [0, 0, 0, 1]]}"#.to_vec(),
            br#"{"translation": [0.4, 0.1, 0.9], "quaternion_xyzw": [0.7071068, -0.7071068, 0, 0]}"#.to_vec(),
            br#"{"translation": {"x": 0.4, "y": 0.1, "z": 0.9}, "rotation": {"x": 0.7071068, "y": -0.7071068, "z": 0, "w": 0}}"#.to_vec(),
        ],
        focus: 256,
        run: Box::new(move |b| {
            let path = d.join("extrinsic.json");
            write(&path, b);
            Extrinsic::load(&path).is_ok()
        }),
    });

    let d = dir("coco");
    write(&d.join("a.png"), &png(tiny_rgb()));
    let coco = br#"{"images": [{"id": 1, "file_name": "a.png", "width": 8, "height": 6}],
 "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "segmentation": {"size": [6, 8], "counts": [10, 6, 0, 6, 26]}},
                 {"id": 2, "image_id": 1, "category_id": 1, "segmentation": {"size": [6, 8], "counts": [0, 48]}}]}"#;
    t.push(Target {
        name: "COCO annotations (uncompressed RLE)",
        seeds: vec![coco.to_vec()],
        focus: 400,
        run: Box::new(move |b| {
            let path = d.join("annotations.json");
            write(&path, b);
            let Ok(images) = SegImages::coco(&path, &d) else { return false };
            (0..images.len()).all(|i| images.get(i).is_ok())
        }),
    });

    let d = dir("cornell");
    t.push(Target {
        name: "Cornell cpos.txt",
        seeds: vec![fixture("metric/cornell/01/pcd0100cpos.txt")],
        focus: 256,
        run: Box::new(move |b| {
            let path = d.join("pcd0100cpos.txt");
            write(&path, b);
            match datasets::read_cornell_rects(&path) {
                Ok(r) => {
                    let _ = datasets::cornell_crop(&r, 640, 480, 224);
                    true
                }
                Err(_) => false,
            }
        }),
    });

    let d = dir("jacquard");
    t.push(Target {
        name: "Jacquard _grasps.txt",
        seeds: vec![fixture("metric/jacquard/0_test_grasps.txt")],
        focus: 256,
        run: Box::new(move |b| {
            let path = d.join("0_grasps.txt");
            write(&path, b);
            datasets::read_jacquard_rects(&path, 0.5).is_ok()
        }),
    });

    let d = dir("graspnet");
    let cam = d.join("scene_0000/realsense");
    for sub in ["rgb", "label"] {
        std::fs::create_dir_all(cam.join(sub)).unwrap();
    }
    write(&cam.join("rgb/0000.png"), &png(tiny_rgb()));
    let label =
        image::DynamicImage::ImageLuma8(image::GrayImage::from_fn(8, 6, |x, y| image::Luma([(x / 3 + y / 3) as u8])));
    let root = d.clone();
    t.push(Target {
        name: "GraspNet label image",
        seeds: vec![png(label)],
        focus: 64,
        run: Box::new(move |b| {
            write(&cam.join("label/0000.png"), b);
            let ok = read_ids(&cam.join("label/0000.png"), 8, 6).is_ok();
            if let Ok(s) = datasets::graspnet_samples(&root, "realsense") {
                let _ = SegImages::GraspNet(s).get(0);
            }
            ok
        }),
    });

    let d = dir("real");
    write(&d.join("frame1-rgb.png"), &png(tiny_rgb()));
    write(&d.join("frame1-depth.png"), &png(tiny_depth()));
    t.push(Target {
        name: "real-frame objects.json",
        seeds: vec![
            br#"{"_comment": "u, v, radius px, name", "frame1": [[3.5, 2, 2.5, "mug"], [6, 4, 1.5, "can"]]}"#.to_vec()
        ],
        focus: 256,
        run: Box::new(move |b| {
            write(&d.join("objects.json"), b);
            datasets::real_frames(&d).is_ok()
        }),
    });

    let d = dir("scene");
    t.push(Target {
        name: "generated scene grasps.json",
        seeds: vec![br#"[{"object": 1, "x": 30.5, "y": 40, "angle_rad": 0.3, "width_open_px": 25, "jaw_px": 8},
{"object": 2, "x": 70, "y": 12.25, "angle_rad": -1.2, "width_open_px": 40, "jaw_px": 10}]"#
            .to_vec()],
        focus: 256,
        run: Box::new(move |b| {
            write(&d.join("grasps.json"), b);
            datasets::read_scene_labels(&d).is_ok()
        }),
    });
    t
}

fn fresh_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ssgd-fuzz-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The peak resident memory of this process so far (Linux `VmHWM`), in MiB.
fn peak_rss_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = s.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn cases(default: usize) -> usize {
    std::env::var("SSGD_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn fuzz(cases_per_target: usize, label: &str) {
    let seed: u64 = std::env::var("SSGD_FUZZ_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(19);
    let root = fresh_dir(label);
    let crashes_dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-crashes");
    let mut crashes = Vec::new();
    let start = Instant::now();
    for (k, target) in targets(&root).iter().enumerate() {
        for s in &target.seeds {
            assert!((target.run)(s), "{}: a seed file is not accepted, so its mutations test little", target.name);
        }
        let mut rng = Rng(seed ^ (k as u64) << 32);
        let (mut accepted, mut slowest) = (0usize, 0f64);
        let t0 = Instant::now();
        for case in 0..cases_per_target {
            let seed_file = &target.seeds[rng.below(target.seeds.len())];
            let bytes = mutate(&mut rng, seed_file, target.focus);
            let t = Instant::now();
            match catch_unwind(AssertUnwindSafe(|| (target.run)(&bytes))) {
                Ok(ok) => accepted += ok as usize,
                Err(_) => {
                    std::fs::create_dir_all(&crashes_dir).unwrap();
                    let file = crashes_dir.join(format!("target{k}-case{case}.bin"));
                    std::fs::write(&file, &bytes).unwrap();
                    crashes.push(format!("{} case {case}: {}", target.name, file.display()));
                }
            }
            slowest = slowest.max(t.elapsed().as_secs_f64());
        }
        println!(
            "{:<60} {cases_per_target} cases, {accepted} accepted, the rest errors; {:.2} s, slowest case {:.0} ms",
            target.name,
            t0.elapsed().as_secs_f64(),
            slowest * 1e3
        );
    }
    let peak = peak_rss_mib();
    println!(
        "{label}: {} targets, {:.1} s, peak resident memory {:.0} MiB",
        targets(&root).len(),
        start.elapsed().as_secs_f64(),
        peak.unwrap_or(f64::NAN)
    );
    let _ = std::fs::remove_dir_all(&root);
    assert!(crashes.is_empty(), "{} panicking cases:\n{}", crashes.len(), crashes.join("\n"));
    if let Some(p) = peak {
        assert!(p < 2048.0, "peak resident memory {p:.0} MiB: some input was allowed to allocate without bound");
    }
}

#[test]
fn mutated_inputs_are_errors_not_panics() {
    fuzz(cases(500), "ci");
}

#[test]
#[ignore = "the long fuzz run (20,000 cases per target, minutes): cargo test --release --test fuzz -- --ignored"]
fn long_fuzz_run() {
    fuzz(cases(20_000), "long");
}

/// Inputs that once panicked, hung or asked for unbounded memory: each is a clear error now.
#[test]
fn regression_cases_are_clear_errors() {
    let d = fresh_dir("regressions");
    let err = |r: ssgd::Result<()>| r.expect_err("must be an error").to_string();

    // A .npy whose shape overflows usize (was an overflow: a panic in debug, a wrong size in release).
    let huge = npy_header("<f4", "(4294967296, 4294967297)");
    assert!(ssgd::io::npy::parse_npy(&huge).unwrap_err().contains("overflows"));
    // A .npy that claims more values than it holds (was decoded in full before the check).
    let mut short = npy_header("<f4", "(100000, 100000)");
    short.extend_from_slice(&[0; 4]);
    let m = ssgd::io::npy::parse_npy(&short).unwrap_err();
    assert!(m.contains("truncated data: 1 of 10000000000"), "{m}");
    // RLE counts far beyond the image (was a 2^64-element allocation, an abort).
    let m = ssgd::eval::datasets::decode_rle(&[u64::MAX, 3], 6, 8).unwrap_err().to_string();
    assert!(m.contains("more than 2^64") && m.contains("6 x 8"), "{m}");
    let m = ssgd::eval::datasets::decode_rle(&[1 << 40], 6, 8).unwrap_err().to_string();
    assert!(m.contains("1099511627776 pixels"), "{m}");
    // A PNG header that declares 100,000 x 100,000 pixels (the limit is checked before decoding).
    let mut p = png(tiny_rgb());
    p[16..20].copy_from_slice(&100_000u32.to_be_bytes());
    p[20..24].copy_from_slice(&100_000u32.to_be_bytes());
    let crc = crc32(&p[12..29]);
    p[29..33].copy_from_slice(&crc.to_be_bytes());
    write(&d.join("huge.png"), &p);
    let m = err(read_rgb(&d.join("huge.png")).map(|_| ()));
    assert!(m.contains("100000 x 100000") && m.contains("8192"), "{m}");
    // A float TIFF of 9000 x 1 pixels: over the side limit, refused before its data is read.
    write(&d.join("wide.tiff"), &tiff_f32(9000, 1));
    let m = err(read_depth(&d.join("wide.tiff"), 0.001).map(|_| ()));
    assert!(m.contains("9000 x 1") && m.contains("8192"), "{m}");
    // A frame built in memory past the limit.
    let m = ssgd::frame::RgbdFrame::new(9000, 1, vec![0; 27_000], vec![1.0; 9000]).unwrap_err().to_string();
    assert!(m.contains("9000 x 1"), "{m}");
    let _ = std::fs::remove_dir_all(&d);
}
