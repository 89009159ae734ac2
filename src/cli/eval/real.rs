//! `ssgd eval real`: the full cascade on real camera frames (the `../shared/real_frames` layout),
//! one or more folders, each frame labelled with circles, an instance-id image or a foreground
//! mask: how many objects get a grasp, how many grasps land on no object, how many are second
//! grasps, per frame, per folder and in total.

use super::detect::frame_size;
use crate::camera::Intrinsics;
use crate::cli::args::{Cascade, CascadeArgs, JsonArgs};
use crate::cli::{emit_json, progress};
use crate::core::error::{Error, Result};
use crate::eval::datasets::{real_frames, RealFrame, RealTruth};
use crate::eval::metrics::{CircleMatch, LabelMatch, LabelledObject};
use crate::io::image;
use crate::overlay;
use ::image::RgbImage;
use serde_json::json;
use std::path::{Path, PathBuf};

/// Arguments of `ssgd eval real`.
#[derive(clap::Args)]
pub struct RealEvalArgs {
    /// Frames folders, one or more: `frameN-rgb.png`, `frameN-depth.png` (16-bit, millimetres),
    /// `camera.json` (optional; default intrinsics otherwise; `frameN-camera.json` overrides it
    /// for one frame) and each frame's labels: `frameN-labels.png` (uint16 instance ids, 0 = no
    /// object), else `frameN-fgmask.png` (binary foreground: strays only, no recall), else its
    /// entry in `objects.json` (`{"frameN": [[u, v, r, name], ...]}`: each object's centre pixel
    /// and radius; a grasp within 1.25 r is on it).
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// Models, thresholds, the workspace prior and the backend (default: the shipped models and
    /// their thresholds).
    #[command(flatten)]
    pub cascade: CascadeArgs,
    /// An object of a label image counts towards recall when at least this many of its pixels
    /// are in view at 640 x 480, scaled by the frame's area (900 px at 1280 x 720... of the
    /// frame: 1,200 px); smaller ones are slivers behind other objects.
    #[arg(long, default_value_t = 400)]
    pub min_visible: usize,
    /// Write each frame's overlay here as `frameN.png` (in a subfolder per frames folder when
    /// there are several): masks, grasps by rank, each labelled object's circle or outline
    /// (green: grasped, red: missed; white: a foreground mask's outline) and a white cross on each
    /// stray grasp.
    #[arg(long)]
    pub overlay_dir: Option<PathBuf>,
    /// Where the JSON goes.
    #[command(flatten)]
    pub out: JsonArgs,
}

/// One frame's score against its labels.
struct FrameScore {
    /// Objects that count towards recall (None: a foreground mask, which cannot tell).
    objects: Option<usize>,
    grasped: usize,
    grasps: usize,
    strays: usize,
    /// Second grasps (None: a foreground mask, which cannot tell).
    seconds: Option<usize>,
    missed: Vec<String>,
}

/// Sums of frame scores: a folder's or all folders'.
#[derive(Default)]
struct Tally {
    frames: usize,
    objects: usize,
    grasped: usize,
    grasps: usize,
    strays: usize,
    seconds: usize,
    /// Grasps of the frames whose labels tell second grasps.
    grasps_told: usize,
}

impl Tally {
    fn add(&mut self, s: &FrameScore) {
        self.frames += 1;
        self.objects += s.objects.unwrap_or(0);
        self.grasped += s.grasped;
        self.grasps += s.grasps;
        self.strays += s.strays;
        if let Some(k) = s.seconds {
            self.seconds += k;
            self.grasps_told += s.grasps;
        }
    }

    fn sum(&mut self, o: &Tally) {
        self.frames += o.frames;
        self.objects += o.objects;
        self.grasped += o.grasped;
        self.grasps += o.grasps;
        self.strays += o.strays;
        self.seconds += o.seconds;
        self.grasps_told += o.grasps_told;
    }

    fn rates(&self) -> (f64, f64, f64) {
        let rate = |n: usize, of: usize| n as f64 / of.max(1) as f64;
        (rate(self.grasped, self.objects), rate(self.strays, self.grasps), rate(self.seconds, self.grasps_told))
    }

    fn json(&self) -> serde_json::Value {
        let (recall, stray_rate, second_rate) = self.rates();
        json!({
            "frames": self.frames, "objects": self.objects, "grasped": self.grasped, "recall": recall,
            "grasps": self.grasps, "strays": self.strays, "stray_rate": stray_rate,
            "second_grasps": self.seconds, "second_rate": second_rate,
        })
    }

    fn row(&self, name: &str) -> String {
        let (recall, stray_rate, second_rate) = self.rates();
        let pc = |v: f64, told: bool, what: &str| {
            if told {
                format!("{:.1} % {what}", 100.0 * v)
            } else {
                format!("- {what}")
            }
        };
        let dash = |v: usize, told: bool| if told { v.to_string() } else { "-".to_string() };
        let (objects_told, seconds_told) = (self.objects > 0, self.grasps_told > 0 || self.grasps == 0);
        format!(
            "{name:<12} {:>7} {:>7} {:>6} {:>6} {:>7}  ({}, {}, {})",
            dash(self.objects, objects_told),
            dash(self.grasped, objects_told),
            self.grasps,
            self.strays,
            dash(self.seconds, seconds_told),
            pc(recall, objects_told, "grasped"),
            pc(stray_rate, true, "stray"),
            pc(second_rate, seconds_told, "second")
        )
    }
}

/// The header of the table's columns.
const HEADER: &str = "frame        objects grasped grasps strays seconds  missed";

/// `px` pixels at 640 x 480 as pixels of a `width x height` frame (the same share of it).
fn visible_px_at(px: usize, width: usize, height: usize) -> usize {
    (px as f64 * (width * height) as f64 / (640.0 * 480.0)).round() as usize
}

/// A frame's labels, read.
enum Labels<'a> {
    /// Hand-labelled circles.
    Circles(&'a [LabelledObject]),
    /// Instance ids, 0 = no object.
    Instances(Vec<u32>),
    /// Foreground as ids 0 / 1.
    Foreground(Vec<u32>),
}

impl<'a> Labels<'a> {
    /// Reads the labels of frame `f`, a `width x height` frame.
    fn read(f: &'a RealFrame, width: usize, height: usize) -> Result<Self> {
        Ok(match &f.truth {
            RealTruth::Circles(objects) => Labels::Circles(objects),
            RealTruth::Instances(p) => Labels::Instances(image::read_ids(p, width, height)?),
            RealTruth::Foreground(p) => {
                Labels::Foreground(image::read_mask(p, width, height)?.data.iter().map(|&m| m as u32).collect())
            }
        })
    }
}

/// Scores `centres` on a `w x h` frame's `labels` and, when `img` is given, draws the labels
/// and a cross on each stray grasp.
fn score(
    labels: &Labels,
    (w, h): (usize, usize),
    centres: &[(f64, f64)],
    min_visible: usize,
    mut img: Option<&mut RgbImage>,
) -> FrameScore {
    let (green, red, white) = ([40, 230, 40], [255, 30, 30], [255, 255, 255]);
    let (s, strays): (FrameScore, Vec<bool>) = match labels {
        Labels::Circles(objects) => {
            let m = CircleMatch::new(objects, centres);
            if let Some(img) = img.as_deref_mut() {
                for (o, g) in objects.iter().zip(&m.object_grasp) {
                    overlay::circle(img, o.u as f32, o.v as f32, o.r as f32, if g.is_some() { green } else { red });
                }
            }
            let missed =
                objects.iter().zip(&m.object_grasp).filter(|(_, g)| g.is_none()).map(|(o, _)| o.name.clone()).collect();
            let strays = centres.iter().map(|&(x, y)| !objects.iter().any(|o| o.contains(x, y))).collect();
            let s = FrameScore {
                objects: Some(objects.len()),
                grasped: m.grasped(),
                grasps: centres.len(),
                strays: m.strays,
                seconds: Some(m.seconds),
                missed,
            };
            (s, strays)
        }
        Labels::Instances(ids) | Labels::Foreground(ids) => {
            let instances = matches!(labels, Labels::Instances(_));
            let min_px = if instances { visible_px_at(min_visible, w, h) } else { usize::MAX };
            let m = LabelMatch::new(ids, w, centres, min_px);
            if let Some(img) = img.as_deref_mut() {
                if instances {
                    for (&k, &g) in m.objects.iter().zip(&m.object_grasped) {
                        let mask: Vec<bool> = ids.iter().map(|&v| v == k).collect();
                        overlay::outline(img, &mask, if g { green } else { red });
                    }
                } else {
                    overlay::outline(img, &ids.iter().map(|&v| v != 0).collect::<Vec<_>>(), white);
                }
            }
            let missed = m
                .objects
                .iter()
                .zip(&m.object_grasped)
                .filter(|(_, &g)| !g)
                .map(|(k, _)| format!("object {k}"))
                .collect();
            let s = FrameScore {
                objects: instances.then_some(m.objects.len()),
                grasped: m.grasped(),
                grasps: centres.len(),
                strays: m.strays,
                seconds: instances.then_some(m.seconds),
                missed,
            };
            (s, m.grasp_object.iter().map(|&k| k == 0).collect())
        }
    };
    if let Some(img) = img {
        for (&(x, y), _) in centres.iter().zip(&strays).filter(|(_, &s)| s) {
            let (x, y) = (x as f32, y as f32);
            overlay::line(img, [x - 7.0, y - 7.0], [x + 7.0, y + 7.0], white, 3);
            overlay::line(img, [x - 7.0, y + 7.0], [x + 7.0, y - 7.0], white, 3);
        }
    }
    s
}

/// The intrinsics of frame `f`: its own, else its folder's, else the default for its size.
fn intrinsics_of(f: &RealFrame, folder: Option<&Intrinsics>, width: usize, height: usize) -> Result<Intrinsics> {
    let (intr, from) = match &f.camera {
        Some(p) => (Intrinsics::load(p)?, p.display().to_string()),
        None => match folder {
            Some(c) => (*c, "camera.json".to_string()),
            None => return Ok(Intrinsics::default_for(width, height)),
        },
    };
    if (intr.width, intr.height) != (width, height) {
        return Err(Error::Input(format!(
            "{from}: intrinsics for {} x {}, frame {} is {width} x {height}",
            intr.width, intr.height, f.name
        )));
    }
    Ok(intr)
}

/// One frames folder: its frames and its camera.
struct Folder {
    path: PathBuf,
    name: String,
    frames: Vec<RealFrame>,
    camera: Option<Intrinsics>,
}

impl Folder {
    fn open(path: &Path) -> Result<Self> {
        let frames = real_frames(path)?;
        let camera_path = path.join("camera.json");
        let camera = camera_path.is_file().then(|| Intrinsics::load(&camera_path)).transpose()?;
        let name = path
            .canonicalize()
            .ok()
            .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .unwrap_or_else(|| path.display().to_string());
        Ok(Folder { path: path.to_path_buf(), name, frames, camera })
    }
}

fn eval_on(detector: &dyn Cascade, a: &RealEvalArgs, folders: &[Folder]) -> Result<serde_json::Value> {
    let (backend, adapter) = detector.labels();
    let overlay_dirs: Vec<Option<PathBuf>> = folders
        .iter()
        .map(|fo| a.overlay_dir.as_ref().map(|d| if folders.len() > 1 { d.join(&fo.name) } else { d.clone() }))
        .collect();
    for dir in overlay_dirs.iter().flatten() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let (n_frames, mut done) = (folders.iter().map(|f| f.frames.len()).sum::<usize>(), 0);
    let (mut total, mut per_folder, mut table) = (Tally::default(), Vec::new(), Vec::new());
    for (fo, overlay_dir) in folders.iter().zip(&overlay_dirs) {
        let (mut tally, mut per_frame) = (Tally::default(), Vec::new());
        table.push(format!("{} ({})", fo.name, fo.path.display()));
        for f in &fo.frames {
            let frame = image::read_frame(&f.rgb, &f.depth, 0.001)?;
            let intr = intrinsics_of(f, fo.camera.as_ref(), frame.width, frame.height)?;
            let d = detector.detect_seen_by(&frame, &intr)?;
            let centres: Vec<(f64, f64)> = d.grasps.iter().map(|g| (g.image.x as f64, g.image.y as f64)).collect();
            let labels = Labels::read(f, frame.width, frame.height)?;
            let size = (frame.width, frame.height);
            let s = match overlay_dir {
                Some(dir) => {
                    let mut img = overlay::detections(&frame, &d, a.cascade.seg.mask_thresh);
                    let s = score(&labels, size, &centres, a.min_visible, Some(&mut img));
                    image::write_png(&dir.join(format!("{}.png", f.name)), &img)?;
                    s
                }
                None => score(&labels, size, &centres, a.min_visible, None),
            };
            let dash = |v: Option<usize>| v.map_or("-".to_string(), |v| v.to_string());
            table.push(format!(
                "{:<12} {:>7} {:>7} {:>6} {:>6} {:>7}  {}",
                f.name,
                dash(s.objects),
                dash(s.objects.map(|_| s.grasped)),
                s.grasps,
                s.strays,
                dash(s.seconds),
                s.missed.join(", ")
            ));
            per_frame.push(json!({
                "frame": f.name, "objects": s.objects, "grasped": s.objects.map(|_| s.grasped), "grasps": s.grasps,
                "strays": s.strays, "second_grasps": s.seconds, "missed": s.missed, "detections": d.objects.len(),
                "dropped_by_workspace": [d.dropped_by_workspace.flat, d.dropped_by_workspace.off_support, d.dropped_by_workspace.outside_mask],
                "surface": d.surface_fit.name(),
                "inlier_share": d.support.as_ref().map(|s| s.points.1 as f64 / s.points.0.max(1) as f64),
            }));
            tally.add(&s);
            done += 1;
            progress("eval real", done, n_frames);
        }
        table.push(tally.row("folder"));
        let mut v = tally.json();
        v["folder"] = json!(fo.name);
        v["path"] = json!(fo.path.display().to_string());
        v["per_frame"] = json!(per_frame);
        per_folder.push(v);
        total.sum(&tally);
    }
    eprintln!("{HEADER}");
    for line in &table {
        eprintln!("{line}");
    }
    eprintln!("{}", total.row("total"));
    let mut v = total.json();
    v["metric"] = json!("grasps matched to labelled objects one-to-one: a circle holds a grasp within 1.25 r, a label image the grasp whose centre pixel (or, on background, the most common id within 4 px) is the object's; objects of a label image count from min_visible_px; strays: on no object; second_grasps: on an object another grasp has; a foreground mask tells strays only");
    v["min_visible_px"] = json!(a.min_visible);
    v["backend"] = json!(backend);
    v["adapter"] = json!(adapter);
    v["folders"] = json!(per_folder);
    Ok(v)
}

/// Runs `ssgd eval real`.
pub fn run(a: &RealEvalArgs) -> Result<()> {
    let folders: Vec<Folder> = a.paths.iter().map(|p| Folder::open(p)).collect::<Result<_>>()?;
    if a.overlay_dir.is_some() {
        for (i, f) in folders.iter().enumerate() {
            if folders[..i].iter().any(|o| o.name == f.name) {
                return Err(Error::Input(format!(
                    "two frames folders are named {:?}: --overlay-dir writes each into a subfolder of its name",
                    f.name
                )));
            }
        }
    }
    let (w, h) = frame_size(&folders[0].frames[0].rgb)?;
    if let Some(mask) = &a.cascade.workspace.workspace {
        for f in folders.iter().flat_map(|fo| &fo.frames) {
            if frame_size(&f.rgb)? != (w, h) {
                return Err(Error::Input(format!(
                    "--workspace {}: one mask for frames of several sizes ({} is not {w} x {h})",
                    mask.display(),
                    f.rgb.display()
                )));
            }
        }
    }
    let v = a
        .cascade
        .with_detector(|seg, grasp| a.cascade.options(seg, grasp, w, h, None), |det| eval_on(det, a, &folders))?;
    emit_json(&v, a.out.json.as_deref())
}
