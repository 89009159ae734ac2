//! Grasp and segmentation dataset layouts read by `ssgd eval`: `tools/scenes/gen_scenes.py` scenes,
//! the Cornell grasp dataset, the Jacquard dataset, COCO annotations, GraspNet-1Billion's scenes
//! and real frames with hand-labelled objects. Rectangles are read exactly as GR-ConvNet's
//! `GraspRectangles.load_from_cornell_file` / `load_from_jacquard_file` read them.

use crate::core::error::{Error, Result};
use crate::eval::metrics::LabelledObject;
use crate::grasp::rectangle::{GraspPolygon, Rect};
use crate::io::image::{read_ids, read_rgb};
use std::path::{Path, PathBuf};

/// One grasp-dataset sample: its files.
#[derive(Clone, Debug, PartialEq)]
pub struct GraspSample {
    /// The sample's name (file prefix).
    pub name: String,
    /// RGB image.
    pub rgb: PathBuf,
    /// Float depth TIFF (metres).
    pub depth: PathBuf,
    /// Ground-truth rectangles.
    pub rects: PathBuf,
}

/// All files under `root` (recursively), sorted.
fn walk(root: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).map_err(|e| Error::io(&dir, e))? {
            let p = e.map_err(|e| Error::io(&dir, e))?.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// The samples whose rectangle file name ends in `suffix`, with the RGB and depth files named
/// by replacing it; an error names the first missing file.
fn samples(root: &Path, suffix: &str, rgb: &str, depth: &str, layout: &str) -> Result<Vec<GraspSample>> {
    let mut out = Vec::new();
    for p in walk(root)? {
        let Some(name) = p.file_name().and_then(|n| n.to_str()) else { continue };
        let Some(prefix) = name.strip_suffix(suffix) else { continue };
        let s = GraspSample {
            name: prefix.to_string(),
            rgb: p.with_file_name(format!("{prefix}{rgb}")),
            depth: p.with_file_name(format!("{prefix}{depth}")),
            rects: p.clone(),
        };
        for f in [&s.rgb, &s.depth] {
            if !f.is_file() {
                return Err(Error::Input(format!("{layout} sample {}: missing {}", p.display(), f.display())));
            }
        }
        out.push(s);
    }
    if out.is_empty() {
        return Err(Error::Input(format!("{} holds no {layout} samples (no *{suffix} files)", root.display())));
    }
    Ok(out)
}

/// Cornell samples under `root`: `pcdNNNNcpos.txt` with `pcdNNNNr.png` and `pcdNNNNd.tiff`
/// (the float depth GR-ConvNet's `generate_cornell_depth.py` writes).
pub fn cornell_samples(root: &Path) -> Result<Vec<GraspSample>> {
    samples(root, "cpos.txt", "r.png", "d.tiff", "Cornell")
}

/// Jacquard samples under `root`: `*_grasps.txt` with `*_RGB.png` and `*_perfect_depth.tiff`.
pub fn jacquard_samples(root: &Path) -> Result<Vec<GraspSample>> {
    samples(root, "_grasps.txt", "_RGB.png", "_perfect_depth.tiff", "Jacquard")
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| Error::io(path, e))
}

/// Python's `int(round(float(s)))` (ties to even); None where Python raises ValueError.
fn cornell_number(s: &str) -> Option<f64> {
    let v: f64 = s.parse().ok()?;
    v.is_finite().then(|| v.round_ties_even())
}

/// A Cornell `cpos.txt`: four `x y` lines per rectangle, each coordinate rounded to an integer;
/// a rectangle with any unreadable or NaN value is skipped (as GR-ConvNet does).
pub fn read_cornell_rects(path: &Path) -> Result<Vec<GraspPolygon>> {
    let text = read_text(path)?;
    let lines: Vec<&str> = text.lines().collect();
    let point = |l: &str| -> Option<[f64; 2]> {
        let mut it = l.split_whitespace();
        let (x, y) = (it.next()?, it.next()?);
        if it.next().is_some() {
            return None;
        }
        Some([cornell_number(x)?, cornell_number(y)?])
    };
    Ok(lines
        .chunks(4)
        .filter_map(|c| {
            if c.len() < 4 {
                return None;
            }
            Some(GraspPolygon { points: [point(c[0])?, point(c[1])?, point(c[2])?, point(c[3])?] })
        })
        .collect())
}

/// A Jacquard `_grasps.txt`: `x;y;theta;w;h` per line (degrees, the angle flipped as GR-ConvNet
/// flips it), every coordinate multiplied by `scale`. An unreadable line is an error naming it.
pub fn read_jacquard_rects(path: &Path, scale: f64) -> Result<Vec<GraspPolygon>> {
    let text = read_text(path)?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let v: Vec<f64> =
            line.split(';').map(|s| s.trim().parse::<f64>()).collect::<std::result::Result<_, _>>().map_err(|_| {
                Error::Input(format!("{} line {}: expected x;y;theta;w;h, got {line:?}", path.display(), i + 1))
            })?;
        let [x, y, theta, w, h] = v[..] else {
            return Err(Error::Input(format!(
                "{} line {}: expected 5 values x;y;theta;w;h, got {}",
                path.display(),
                i + 1,
                v.len()
            )));
        };
        let mut p = GraspPolygon::from_f64(x, y, -theta.to_radians(), w, h);
        p.points.iter_mut().for_each(|q| q.iter_mut().for_each(|c| *c *= scale));
        out.push(p);
    }
    Ok(out)
}

/// GR-ConvNet's Cornell evaluation crop: the `size` square whose top-left corner is the
/// rectangles' mean point (truncated to integers) minus `size / 2`, kept inside the image;
/// returns (left, top).
pub fn cornell_crop(rects: &[GraspPolygon], width: usize, height: usize, size: usize) -> (usize, usize) {
    let n = (rects.len() * 4).max(1) as f64;
    let (sx, sy) = rects.iter().flat_map(|r| r.points).fold((0.0, 0.0), |(a, b), p| (a + p[0], b + p[1]));
    let (cx, cy) = ((sx / n) as i64, (sy / n) as i64);
    let place = |c: i64, extent: usize| (c - (size / 2) as i64).min(extent as i64 - size as i64).max(0) as usize;
    (place(cx, width), place(cy, height))
}

/// One GraspNet-1Billion image: RGB, depth (16-bit PNG, millimetres) and instance labels.
#[derive(Clone, Debug, PartialEq)]
pub struct SegSample {
    /// RGB image.
    pub rgb: PathBuf,
    /// Instance-id PNG (0 = background).
    pub label: PathBuf,
}

/// GraspNet-1Billion images under `scenes`: `scene_*/CAMERA/rgb/NNNN.png` with
/// `scene_*/CAMERA/label/NNNN.png` (or a single scene's `CAMERA` folder, or a folder holding
/// `rgb/` and `label/` directly).
pub fn graspnet_samples(scenes: &Path, camera: &str) -> Result<Vec<SegSample>> {
    let mut dirs = Vec::new();
    for cand in [scenes.to_path_buf(), scenes.join(camera)] {
        if cand.join("rgb").is_dir() {
            dirs.push(cand);
        }
    }
    if dirs.is_empty() {
        let mut subs: Vec<PathBuf> = std::fs::read_dir(scenes)
            .map_err(|e| Error::io(scenes, e))?
            .filter_map(|e| e.ok().map(|e| e.path().join(camera)))
            .filter(|p| p.join("rgb").is_dir())
            .collect();
        subs.sort();
        dirs = subs;
    }
    let mut out = Vec::new();
    for d in dirs {
        let mut rgbs: Vec<PathBuf> = std::fs::read_dir(d.join("rgb"))
            .map_err(|e| Error::io(d.join("rgb"), e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "png"))
            .collect();
        rgbs.sort();
        for rgb in rgbs {
            let label = d.join("label").join(rgb.file_name().expect("a file"));
            if !label.is_file() {
                return Err(Error::Input(format!("GraspNet image {}: missing {}", rgb.display(), label.display())));
            }
            out.push(SegSample { rgb, label });
        }
    }
    if out.is_empty() {
        return Err(Error::Input(format!(
            "{} holds no GraspNet images (scene_*/{camera}/rgb/*.png with label/)",
            scenes.display()
        )));
    }
    Ok(out)
}

/// What a real frame is labelled with.
#[derive(Clone, Debug, PartialEq)]
pub enum RealTruth {
    /// Hand-labelled circles (`objects.json`): recall, strays and second grasps.
    Circles(Vec<LabelledObject>),
    /// An instance-id image (`frameN-labels.png`, uint16, 0 = no object): recall, strays and
    /// second grasps.
    Instances(PathBuf),
    /// A binary foreground mask (`frameN-fgmask.png`, non-zero = some object): strays only.
    Foreground(PathBuf),
}

/// One frame of a directory in the `../shared/real_frames` layout.
#[derive(Clone, Debug, PartialEq)]
pub struct RealFrame {
    /// Its name (`frameN`), the key of its objects in `objects.json`.
    pub name: String,
    /// Colour image (`frameN-rgb.png`).
    pub rgb: PathBuf,
    /// Aligned 16-bit depth in millimetres (`frameN-depth.png`).
    pub depth: PathBuf,
    /// Its own intrinsics (`frameN-camera.json`), which override the folder's `camera.json`.
    pub camera: Option<PathBuf>,
    /// What it is labelled with.
    pub truth: RealTruth,
}

/// The frames of `dir` (`frameN-rgb.png` beside `frameN-depth.png`), in name order, each
/// labelled by `frameN-labels.png` (instance ids), else `frameN-fgmask.png` (foreground), else
/// its entry in `objects.json` (`{"frameN": [[u, v, r, name], ...]}`; keys starting with `_` are
/// comments). An error names a frame without depth or labels, a malformed label, or a label
/// without a frame.
pub fn real_frames(dir: &Path) -> Result<Vec<RealFrame>> {
    let labels_path = dir.join("objects.json");
    let labels: serde_json::Map<String, serde_json::Value> = if labels_path.is_file() {
        let text = std::fs::read_to_string(&labels_path).map_err(|e| Error::io(&labels_path, e))?;
        serde_json::from_str(&text).map_err(|e| Error::Input(format!("{}: {e}", labels_path.display())))?
    } else {
        serde_json::Map::new()
    };
    let bad = |key: &str, what: &str| Error::Input(format!("{}: {key}: {what}", labels_path.display()));
    let mut frames = Vec::new();
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .map(|e| e.map(|e| e.path()).map_err(|e| Error::io(dir, e)))
        .collect::<Result<_>>()?;
    entries.sort();
    for rgb in entries {
        let Some(name) = rgb.file_name().and_then(|n| n.to_str()).and_then(|n| n.strip_suffix("-rgb.png")) else {
            continue;
        };
        let depth = dir.join(format!("{name}-depth.png"));
        if !depth.is_file() {
            return Err(Error::Input(format!("{}: no depth {} beside it", rgb.display(), depth.display())));
        }
        let (ids, fg) = (dir.join(format!("{name}-labels.png")), dir.join(format!("{name}-fgmask.png")));
        let truth = if ids.is_file() {
            RealTruth::Instances(ids)
        } else if fg.is_file() {
            RealTruth::Foreground(fg)
        } else {
            let Some(list) = labels.get(name) else {
                return Err(Error::Input(format!(
                    "{}: no labels for this frame (an entry in {}, {} or {})",
                    rgb.display(),
                    labels_path.display(),
                    ids.display(),
                    fg.display()
                )));
            };
            let list = list.as_array().ok_or_else(|| bad(name, "not a list of objects"))?;
            let mut objects = Vec::new();
            for (k, o) in list.iter().enumerate() {
                let f = |i: usize| o.get(i).and_then(|v| v.as_f64()).filter(|v| v.is_finite());
                match (f(0), f(1), f(2), o.get(3).and_then(|v| v.as_str()), o.as_array().map(|a| a.len())) {
                    (Some(u), Some(v), Some(r), Some(n), Some(4)) if r > 0.0 => {
                        objects.push(LabelledObject { u, v, r, name: n.to_string() })
                    }
                    _ => return Err(bad(name, &format!("object {k} is not [u, v, r > 0, name]"))),
                }
            }
            RealTruth::Circles(objects)
        };
        let camera = dir.join(format!("{name}-camera.json"));
        let camera = camera.is_file().then_some(camera);
        frames.push(RealFrame { name: name.to_string(), rgb, depth, camera, truth });
    }
    if let Some(k) = labels.keys().find(|k| !k.starts_with('_') && !frames.iter().any(|f| &f.name == *k)) {
        return Err(bad(k, "labelled, but there is no such -rgb.png frame"));
    }
    if frames.is_empty() {
        return Err(Error::Input(format!("{} holds no frameN-rgb.png frames", dir.display())));
    }
    Ok(frames)
}

/// The scene folders (with grasps.json) of a `tools/scenes/gen_scenes.py` dataset, sorted.
pub fn scene_dirs(root: &Path) -> Result<Vec<PathBuf>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root)
        .map_err(|e| Error::io(root, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("grasps.json").is_file())
        .collect();
    v.sort();
    if v.is_empty() {
        return Err(Error::Input(format!("{} holds no scene folders with grasps.json", root.display())));
    }
    Ok(v)
}

/// A generated scene's grasp labels (grasps.json): (object id in mask.png, rectangle).
pub fn read_scene_labels(dir: &Path) -> Result<Vec<(u32, Rect)>> {
    let path = dir.join("grasps.json");
    let truth: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?)
            .map_err(|e| Error::Input(format!("{}: {e}", path.display())))?;
    truth
        .iter()
        .map(|t| {
            let f = |k: &str| {
                t[k].as_f64()
                    .map(|v| v as f32)
                    .ok_or_else(|| Error::Input(format!("{}: a label without a numeric {k:?}", path.display())))
            };
            let id = t["object"]
                .as_u64()
                .ok_or_else(|| Error::Input(format!("{}: a label without an object id", path.display())))?;
            Ok((
                id as u32,
                Rect {
                    x: f("x")?,
                    y: f("y")?,
                    angle: f("angle_rad")?,
                    length: f("width_open_px")?,
                    width: f("jaw_px")?,
                },
            ))
        })
        .collect()
}

/// Decodes a COCO uncompressed RLE (column-major counts starting with zeros) to a row-major mask.
pub fn decode_rle(counts: &[u64], h: usize, w: usize) -> Result<Vec<bool>> {
    // The counts must cover the image exactly before anything is allocated for them.
    let total = counts.iter().try_fold(0u64, |a, &c| a.checked_add(c));
    if h.checked_mul(w).map(|n| n as u64) != total {
        let covers = total.map_or("more than 2^64".to_string(), |t| t.to_string());
        return Err(Error::Input(format!("RLE covers {covers} pixels, the image {h} x {w}")));
    }
    let mut col_major = Vec::with_capacity(h * w);
    for (i, &c) in counts.iter().enumerate() {
        col_major.extend(std::iter::repeat_n(i % 2 == 1, c as usize));
    }
    Ok((0..h * w).map(|i| col_major[(i % w) * h + i / w]).collect())
}

/// One image to segment: width, height, RGB and its ground-truth masks.
pub type SegImage = (usize, usize, Vec<u8>, Vec<Vec<bool>>);

/// The images of a segmentation evaluation, each with its ground-truth masks (read when needed).
pub enum SegImages {
    /// COCO annotations (uncompressed RLE masks) and the folder their file names are relative to.
    Coco {
        /// The folder the file names are relative to.
        root: PathBuf,
        /// The `images` records.
        images: Vec<serde_json::Value>,
        /// The `annotations` records.
        anns: Vec<serde_json::Value>,
    },
    /// GraspNet-1Billion images with their instance labels.
    GraspNet(Vec<SegSample>),
}

impl SegImages {
    /// The images of COCO annotations `path`, file names relative to `root`.
    pub fn coco(path: &Path, root: &Path) -> Result<Self> {
        let coco: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?)
                .map_err(|e| Error::Input(format!("{}: {e}", path.display())))?;
        let images = coco["images"]
            .as_array()
            .cloned()
            .ok_or_else(|| Error::Input(format!("{}: no images list", path.display())))?;
        Ok(SegImages::Coco {
            root: root.to_path_buf(),
            images,
            anns: coco["annotations"].as_array().cloned().unwrap_or_default(),
        })
    }

    /// The number of images.
    #[allow(clippy::len_without_is_empty)]
    pub fn len(&self) -> usize {
        match self {
            SegImages::Coco { images, .. } => images.len(),
            SegImages::GraspNet(v) => v.len(),
        }
    }

    /// The depth file beside image `i` (for RGB-D weights): the RGB file's name with `rgb`
    /// replaced by `depth` (`scene_N/rgb.png` -> `scene_N/depth.png`, `frameN-rgb.png` ->
    /// `frameN-depth.png`), GraspNet's `CAMERA/depth/NNNN.png` for its `CAMERA/rgb/NNNN.png`.
    pub fn depth_path(&self, i: usize) -> Result<PathBuf> {
        let rgb = self.rgb_path(i);
        let name = rgb.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let depth = match self {
            SegImages::GraspNet(_) => rgb.parent().and_then(Path::parent).map(|c| c.join("depth").join(name)),
            SegImages::Coco { .. } => {
                name.contains("rgb").then(|| rgb.with_file_name(name.replacen("rgb", "depth", 1)))
            }
        };
        depth.ok_or_else(|| {
            Error::Input(format!("{}: no depth file name follows from it (RGB-D weights need one)", rgb.display()))
        })
    }

    /// The RGB file of image `i`.
    pub fn rgb_path(&self, i: usize) -> PathBuf {
        match self {
            SegImages::Coco { root, images, .. } => root.join(images[i]["file_name"].as_str().unwrap_or("")),
            SegImages::GraspNet(v) => v[i].rgb.clone(),
        }
    }

    /// Image `i`: width, height, RGB and ground-truth masks.
    pub fn get(&self, i: usize) -> Result<SegImage> {
        match self {
            SegImages::Coco { images, anns, .. } => {
                let img = &images[i];
                let (wd, h, rgb) = read_rgb(&self.rgb_path(i))?;
                let truth = anns
                    .iter()
                    .filter(|x| x["image_id"] == img["id"])
                    .map(|x| {
                        decode_rle(
                            &x["segmentation"]["counts"]
                                .as_array()
                                .map(|c| c.iter().filter_map(|v| v.as_u64()).collect::<Vec<_>>())
                                .unwrap_or_default(),
                            h,
                            wd,
                        )
                    })
                    .collect::<Result<_>>()?;
                Ok((wd, h, rgb, truth))
            }
            SegImages::GraspNet(v) => {
                let (wd, h, rgb) = read_rgb(&v[i].rgb)?;
                let ids = read_ids(&v[i].label, wd, h)?;
                let mut present: Vec<u32> = ids.iter().cloned().filter(|&k| k > 0).collect();
                present.sort_unstable();
                present.dedup();
                Ok((wd, h, rgb, present.iter().map(|&k| ids.iter().map(|&v| v == k).collect()).collect()))
            }
        }
    }
}
