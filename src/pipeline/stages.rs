//! The cascade's stages, in the order [`Detector`]'s `cascade` runs them, each with its named
//! output: [`Segmented`], [`OnTable`] (after the workspace prior, and the workspace box),
//! [`GraspMaps`] (the batched Mask-D + grasp pass) and [`RobotGrasps`].

use super::{Detector, RobotGrasp, StageLog};
use crate::backend::Backend;
use crate::camera::Intrinsics;
use crate::core::error::{Error, Result};
use crate::core::sampling::{nearest_index, Crop};
use crate::core::shapes::{MaskD, MaskSource, SliceAxis};
use crate::frame::{has_depth, RgbdFrame};
use crate::grasp::decode::object_grasp;
use crate::grasp::input::batched_maps;
use crate::grasp::opening;
use crate::grasp::pose::{centred_along_view, point_below_top, step_on_plane, Approach, Pose};
use crate::grasp::ImageGrasp;
use crate::models::segmentation::Detection;
use crate::workspace::{Dropped, Relief, SupportPlane, SurfaceFit, Verdict, WorkspaceBox};
use crate::Tensor;
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use std::time::Instant;

/// How far from the grasp point, along the table, the object's top over it is looked for
/// (metres): about a fingertip's width.
const TOP_RADIUS_M: f64 = 0.015;

/// The most a pixel along the grasp line may measure on an object, as a multiple of its
/// fronto-parallel size, and the least as a fraction: 1 / sin 20°, a camera 20 degrees above the
/// table (depth noise at a chord's ends measures no further).
const MAX_FORESHORTENING: f64 = 2.9;

/// How far inside each end of a chord its depth is read, pixels (an edge pixel's depth may be
/// the table's behind it).
const END_INSET_PX: f32 = 1.5;

/// The shortest chord, pixels between its inset ends, whose ends measure the object's scale.
const MIN_SCALE_CHORD_PX: f32 = 4.0;

/// The grid step, pixels, on which a detection's points are checked against the workspace box.
const BOX_STEP: usize = 2;

/// Side of the box masks uploaded for the depth's objects, as the segmentation's mask head's.
const DEPTH_MASK_SIDE: usize = 28;

/// Detections with their masks on the device: row i of `masks` is detection i's (None when there
/// is no detection).
pub(super) struct Objects<T> {
    /// The detections (original image coordinates, full-frame mask probabilities).
    pub dets: Vec<Detection>,
    /// Their device masks.
    pub masks: Option<T>,
}

impl<T> Objects<T> {
    fn new(dets: Vec<Detection>, masks: Option<T>) -> Self {
        Objects { dets, masks }
    }
}

/// The masks of the unsure detections (scored from the confirming score up to the threshold),
/// which stand for no object but confirm depth objects.
pub(super) type UnsureMasks = Vec<Vec<bool>>;

/// What the segmentation stage gives.
pub(super) struct Segmented<T> {
    /// Every detection down to the score the segmentation ran to (the sure ones first).
    pub detections: Objects<T>,
    /// The segmentation's input before padding, (width, height).
    pub resized: (usize, usize),
}

/// The objects on the support surface: what the workspace prior (and the workspace box) leaves.
pub(super) struct OnTable<T> {
    /// The objects, the depth's last.
    pub objects: Objects<T>,
    /// How many of `objects` are raised patches of the depth that no detection covered.
    pub depth_objects: usize,
    /// The detections dropped, by reason.
    pub dropped: Dropped,
    /// The support plane, where one was found.
    pub support: Option<SupportPlane>,
    /// How well it explains the frame.
    pub fit: SurfaceFit,
}

/// The depth's height over the support plane, where the plane explains the frame (a plane that
/// explains it badly judges no pixel's height: no depth objects, no raised grasp centres, no
/// parts of one object).
pub(super) fn relief<'a>(
    support: &'a Option<SupportPlane>,
    fit: SurfaceFit,
    frame: &'a RgbdFrame,
    intr: &'a Intrinsics,
) -> Option<Relief<'a>> {
    support
        .as_ref()
        .filter(|_| fit == SurfaceFit::Fits)
        .map(|plane| Relief::new(&frame.depth, frame.width, intr, plane))
}

/// What the batched grasp pass read back, and each object's crop window.
pub(super) struct GraspMaps {
    /// pos, cos, sin and width `[N, 1, S, S]`, the crop masks, and with kept tensors the input.
    pub host: Vec<Tensor>,
    /// Each object's crop of the frame.
    pub crops: Vec<Crop>,
}

/// The robot grasps, highest first, and those dropped.
pub(super) struct RobotGrasps {
    /// One per object.
    pub grasps: Vec<RobotGrasp>,
    /// Dropped for opening wider than the gripper.
    pub over_max_width: usize,
    /// Dropped for lying outside the workspace box.
    pub outside_box: usize,
    /// The approach the poses were given for.
    pub approach: Approach,
}

impl RobotGrasps {
    /// No grasp, the poses' approach being `approach`.
    pub fn none(approach: Approach) -> Self {
        RobotGrasps { grasps: Vec::new(), over_max_width: 0, outside_box: 0, approach }
    }
}

/// An angle folded into (-π/2, π/2] (a closing axis's two directions are one grasp).
fn fold_half_turn(yaw: f64) -> f64 {
    if yaw > std::f64::consts::FRAC_PI_2 {
        yaw - std::f64::consts::PI
    } else if yaw <= -std::f64::consts::FRAC_PI_2 {
        yaw + std::f64::consts::PI
    } else {
        yaw
    }
}

/// Median of the valid depth values in the 5 x 5 window at (x, y) of the raw map, or None.
fn robust_depth(raw: &[f32], w: usize, h: usize, x: usize, y: usize) -> Option<f32> {
    let mut v: Vec<f32> = Vec::new();
    for yy in y.saturating_sub(2)..(y + 3).min(h) {
        for xx in x.saturating_sub(2)..(x + 3).min(w) {
            let d = raw[yy * w + xx];
            if has_depth(d) {
                v.push(d);
            }
        }
    }
    v.sort_by(f32::total_cmp);
    v.get(v.len() / 2).copied()
}

/// The pixels of detection `d`'s box, on every `step`-th row and column.
fn box_pixels(d: &Detection, w: usize, h: usize, step: usize) -> impl Iterator<Item = (usize, usize)> {
    let [x1, y1, x2, y2] = d.bbox;
    let xs = (x1.max(0.0) as usize..(x2.ceil() as usize).min(w)).step_by(step);
    let ys = (y1.max(0.0) as usize..(y2.ceil() as usize).min(h)).step_by(step);
    ys.flat_map(move |y| xs.clone().map(move |x| (x, y)))
}

/// The rows `keep` of the device masks `masks` (None when `keep` is empty).
fn rows_of<B: Backend>(b: &B, masks: &B::Tensor, keep: &[usize]) -> Result<Option<B::Tensor>> {
    if keep.is_empty() {
        return Ok(None);
    }
    let index = b.upload(&Tensor::new(&[keep.len()], keep.iter().map(|&i| i as f32).collect())?)?;
    Ok(Some(b.gather_rows(masks, &index)?))
}

impl<B: Backend> Detector<B> {
    /// The segmentation of the frame (its colour and the filled depth `depth`), its timings and,
    /// with kept tensors, its input, proposals and FPN levels in `log`.
    pub(super) fn segment(
        &self,
        frame: &RgbdFrame,
        depth: &[f32],
        intr: &Intrinsics,
        log: &mut StageLog,
    ) -> Result<Segmented<B::Tensor>> {
        let t = Instant::now();
        let image = self.seg.image(frame.width, frame.height, &frame.rgb, Some(depth))?;
        let (seg, masks) =
            self.seg.forward_keeping_masks(&self.backend, &image, Some(intr.fx), self.opts.keep_tensors)?;
        log.time("segmentation", t);
        for (k, v) in &seg.timings_ms {
            log.timings.push((format!("segmentation.{k}"), *v));
        }
        if self.opts.keep_tensors {
            log.tensors.push(("transform.input".to_string(), seg.input.clone()));
            log.tensors.push(("rpn.proposals".to_string(), seg.proposals.clone()));
            for (i, f) in seg.fpn.iter().enumerate() {
                log.tensors.push((format!("backbone.fpn.{}", ["0", "1", "2", "3", "pool"][i]), f.clone()));
            }
        }
        Ok(Segmented { detections: Objects::new(seg.detections, masks), resized: seg.resized })
    }

    /// The workspace prior's first part: the unsure detections set apart (their masks returned),
    /// the support plane fitted and the detections judged against it.
    pub(super) fn workspace_prior(
        &self,
        found: Objects<B::Tensor>,
        frame: &RgbdFrame,
        intr: &Intrinsics,
    ) -> Result<(OnTable<B::Tensor>, UnsureMasks)> {
        let (sure, unsure) = self.set_apart_unsure(found)?;
        Ok((self.workspace_filter(sure, &frame.depth, intr, frame.width, frame.height)?, unsure))
    }

    /// The detections above the score threshold (the segmentation's own test) with their device
    /// masks, and the masks of those under it: the unsure detections that the segmentation ran
    /// down to [`crate::workspace::WorkspacePrior::confirm_score`] for, which only confirm depth
    /// objects. The detections come by descending score, so the sure ones are the first rows.
    fn set_apart_unsure(&self, found: Objects<B::Tensor>) -> Result<(Objects<B::Tensor>, UnsureMasks)> {
        let Objects { mut dets, masks } = found;
        let sure = dets.iter().take_while(|d| d.score > self.opts.seg.box_score_thresh).count();
        if sure == dets.len() {
            return Ok((Objects::new(dets, masks), Vec::new()));
        }
        let thresh = self.opts.seg.mask_thresh;
        let unsure = dets.split_off(sure).iter().map(|d| d.mask_prob.iter().map(|&p| p > thresh).collect()).collect();
        let masks = match masks {
            Some(m) if sure > 0 => Some(self.backend.slice(&m, SliceAxis { dim: 0, start: 0, end: sure, step: 1 })?),
            _ => None,
        };
        Ok((Objects::new(dets, masks), unsure))
    }

    /// The detections the support plane keeps (all of them with the prior off or a poor fit),
    /// the dropped counts, the plane and how well it fits ([`SurfaceFit`]); no relief or depth
    /// object yet.
    fn workspace_filter(
        &self,
        found: Objects<B::Tensor>,
        raw: &[f32],
        intr: &Intrinsics,
        w: usize,
        h: usize,
    ) -> Result<OnTable<B::Tensor>> {
        let prior = &self.opts.workspace;
        let on_table = |objects, dropped, support, fit| OnTable { objects, depth_objects: 0, dropped, support, fit };
        let Objects { dets, masks } = found;
        let masks = match masks {
            Some(m) if prior.enabled => m,
            other => return Ok(on_table(Objects::new(dets, other), Dropped::default(), None, SurfaceFit::Off)),
        };
        if let Some(m) = &prior.mask {
            if m.len() != w * h {
                return Err(Error::Input(format!("the workspace mask has {} pixels, the frame {w} x {h}", m.len())));
            }
        }
        let support = SupportPlane::fit(raw, w, h, intr, prior.plane_tolerance_m, &self.opts.extrinsic);
        let thresh = self.opts.seg.mask_thresh;
        let mut verdicts: Vec<Verdict> = dets
            .par_iter()
            .map(|d| {
                let m: Vec<bool> = d.mask_prob.iter().map(|&p| p > thresh).collect();
                prior.judge(&m, raw, w, intr, support.as_ref())
            })
            .collect();
        let fit = if support.is_some() { SurfaceFit::judge(&verdicts) } else { SurfaceFit::NoPlane };
        if fit == SurfaceFit::Poor {
            // The plane's verdicts are set aside; the user's mask still applies.
            verdicts.iter_mut().filter(|v| **v != Verdict::OutsideMask).for_each(|v| *v = Verdict::Object);
        }
        let dropped = Dropped::of(&verdicts);
        let keep: Vec<usize> = (0..dets.len()).filter(|&i| verdicts[i] == Verdict::Object).collect();
        if keep.len() == dets.len() {
            return Ok(on_table(Objects::new(dets, Some(masks)), dropped, support, fit));
        }
        let kept_masks = rows_of(&self.backend, &masks, &keep)?;
        let kept: Vec<Detection> =
            dets.into_iter().zip(&verdicts).filter(|(_, v)| **v == Verdict::Object).map(|(d, _)| d).collect();
        Ok(on_table(Objects::new(kept, kept_masks), dropped, support, fit))
    }

    /// The workspace prior's second part: adds to `objects` the raised patches of `relief` that
    /// no detection covers (confirmed by the `unsure` masks where they touch), with box masks on
    /// the device; how many it added.
    pub(super) fn add_depth_objects(
        &self,
        objects: &mut Objects<B::Tensor>,
        relief: &Relief,
        unsure: &[Vec<bool>],
        w: usize,
        h: usize,
    ) -> Result<usize> {
        let b = &self.backend;
        let kept: Vec<(Vec<bool>, [f32; 4])> = objects
            .dets
            .iter()
            .map(|o| (o.mask_prob.iter().map(|&p| p > self.opts.seg.mask_thresh).collect(), o.bbox))
            .collect();
        let prior = &self.opts.workspace;
        let min_area = (prior.min_object_px * (w * h) as f64 / (640.0 * 480.0)).ceil() as usize;
        let found = prior.uncovered_objects(relief, &kept, min_area.max(1), unsure);
        if found.is_empty() {
            return Ok(0);
        }
        let m = DEPTH_MASK_SIDE;
        let host = Tensor::new(&[found.len(), m, m], found.iter().flat_map(|o| o.box_mask(w, m)).collect())?;
        let up = b.upload(&host)?;
        objects.masks = Some(match &objects.masks {
            Some(d) => b.concat(&[d, &up], 0)?,
            None => up,
        });
        let n = found.len();
        objects.dets.extend(found.into_iter().map(|o| Detection {
            bbox: o.bbox,
            score: 0.0,
            mask_prob: o.mask.iter().map(|&v| v as u8 as f32).collect(),
        }));
        Ok(n)
    }

    /// Drops from `objects` those with fewer than half of their points inside the workspace box
    /// (`depth_objects` of them, the last, being the depth's); how many it dropped, and the
    /// dropped detections, for the caller to free.
    pub(super) fn workspace_box(
        &self,
        bx: &WorkspaceBox,
        objects: &mut Objects<B::Tensor>,
        depth_objects: &mut usize,
        frame: &RgbdFrame,
        intr: &Intrinsics,
    ) -> Result<(usize, Vec<Detection>)> {
        let (w, h) = (frame.width, frame.height);
        let first_depth = objects.dets.len() - *depth_objects;
        let (thresh, extrinsic, raw) = (self.opts.seg.mask_thresh, &self.opts.extrinsic, &frame.depth);
        // The mask's pixels within its box, on a grid of every second row and column: a share to
        // well under a percent, at a quarter of the cost.
        let outside: Vec<bool> = objects
            .dets
            .par_iter()
            .map(|o| {
                let px = box_pixels(o, w, h, BOX_STEP).filter(|&(x, y)| o.mask_prob[y * w + x] > thresh);
                bx.excludes(px, raw, w, intr, extrinsic)
            })
            .collect();
        let dropped = outside.iter().filter(|&&o| o).count();
        *depth_objects -= outside[first_depth..].iter().filter(|&&o| o).count();
        let kept: Vec<usize> = (0..objects.dets.len()).filter(|&i| !outside[i]).collect();
        if kept.len() == objects.dets.len() {
            return Ok((0, Vec::new()));
        }
        objects.masks = match &objects.masks {
            Some(m) => rows_of(&self.backend, m, &kept)?,
            None => None,
        };
        let (kept, out): (Vec<_>, Vec<_>) =
            std::mem::take(&mut objects.dets).into_iter().zip(&outside).partition(|(_, &o)| !o);
        objects.dets = kept.into_iter().map(|(d, _)| d).collect();
        Ok((dropped, out.into_iter().map(|(d, _)| d).collect()))
    }

    /// Mask-D on the backend from the device masks `masks` of `objects`, then one batched pass of
    /// the grasp network; the maps read back, checked finite.
    pub(super) fn batched_grasp(
        &self,
        objects: &[Detection],
        masks: &B::Tensor,
        frame: &RgbdFrame,
        depth: &[f32],
        min_side: usize,
    ) -> Result<GraspMaps> {
        let (b, (w, h)) = (&self.backend, (frame.width, frame.height));
        let s = self.opts.crop_size;
        let crops: Vec<Crop> = objects
            .iter()
            .map(|d| {
                let bb = [
                    d.bbox[0].max(0.0) as usize,
                    d.bbox[1].max(0.0) as usize,
                    (d.bbox[2].ceil() as usize).clamp(1, w) - 1,
                    (d.bbox[3].ceil() as usize).clamp(1, h) - 1,
                ];
                let bb = [bb[0].min(bb[2]), bb[1].min(bb[3]), bb[2], bb[3]];
                Crop::around(bb, w, h, s, min_side)
            })
            .collect();
        let boxes = Tensor::new(&[objects.len(), 4], objects.iter().flat_map(|d| d.bbox).collect())?;
        let p = MaskD {
            size: s,
            layout: self.grasp.input_layout(),
            mask_thresh: self.opts.seg.mask_thresh,
            source: MaskSource::Pasted,
        };
        let host = batched_maps(b, &self.grasp, frame, depth, masks, &boxes, &crops, &p, self.opts.keep_tensors)?;
        Ok(GraspMaps { host, crops })
    }

    /// Each object's image grasp from its maps (None for a repeated object or an empty crop),
    /// decoded in parallel, its centre on a raised pixel where the relief says which.
    fn image_grasps(
        &self,
        objects: usize,
        relief: Option<&Relief>,
        maps: &GraspMaps,
        repeated: &[bool],
        w: usize,
        h: usize,
    ) -> Vec<Option<ImageGrasp>> {
        let (s, host) = (self.opts.crop_size, &maps.host);
        let (params, lambda, prior) = (&self.opts.decode, self.opts.lambda, &self.opts.workspace);
        let raised = relief.filter(|_| prior.raised_grasp_centres).map(|r| r.raised(prior.min_height_m));
        (0..objects)
            .into_par_iter()
            .map(|i| {
                let crop = &maps.crops[i];
                let mut cm: Vec<bool> = host[4].data()[i * s * s..(i + 1) * s * s].iter().map(|&v| v > 0.5).collect();
                if repeated[i] || !cm.iter().any(|&v| v) {
                    return None;
                }
                if let Some(raised) = &raised {
                    let on_raised: Vec<bool> =
                        crop.sample_nearest(raised, w, h).iter().zip(&cm).map(|(&r, &m)| r && m).collect();
                    if on_raised.iter().any(|&v| v) {
                        cm = on_raised;
                    }
                }
                object_grasp([&host[0], &host[1], &host[2], &host[3]], i, crop, &cm, params, lambda).1
            })
            .collect()
    }

    /// One robot grasp per object, in the robot frame, highest first: the image grasps carried
    /// into poses, those over the gripper's width or outside the workspace box dropped, and one
    /// grasp kept per object of several parts.
    pub(super) fn robot_grasps(
        &self,
        table: &OnTable<B::Tensor>,
        relief: Option<&Relief>,
        maps: &GraspMaps,
        frame: &RgbdFrame,
        depth: &[f32],
        intr: &Intrinsics,
    ) -> RobotGrasps {
        let (w, h, thresh) = (frame.width, frame.height, self.opts.seg.mask_thresh);
        let objects = &table.objects.dets;
        let masks: Vec<&[f32]> = objects.iter().map(|o| o.mask_prob.as_slice()).collect();
        let repeated = crate::segmentation::repeated_masks::repeated(&masks, w, thresh, self.opts.duplicate_overlap);
        // Each object's first part, where touching masks of one height and colour are parts of
        // one object.
        let part_of = relief.filter(|_| self.opts.workspace.merge_parts).map(|relief| {
            let kept: Vec<Vec<bool>> =
                masks.iter().zip(&repeated).map(|(m, &r)| m.iter().map(|&p| !r && p > thresh).collect()).collect();
            crate::workspace::first_part_of(&kept, &frame.rgb, relief)
        });
        let image_grasps = self.image_grasps(objects.len(), relief, maps, &repeated, w, h);
        // The table's normal for the approach, where a plane was found.
        let on_table = table.support.as_ref().filter(|_| self.opts.pose.approach == Approach::Table);
        let approach = if on_table.is_some() { Approach::Table } else { Approach::Camera };
        let mut grasps: Vec<RobotGrasp> = image_grasps
            .into_iter()
            .enumerate()
            .filter_map(|(i, g)| g.map(|g| self.robot_grasp(i, &objects[i], g, intr, &frame.depth, depth, on_table)))
            .collect();
        let found = grasps.len();
        if let Some(max) = self.opts.pose.max_width_m {
            grasps.retain(|g| g.width_open_m <= max);
        }
        let over_max_width = found - grasps.len();
        let before_box = grasps.len();
        if let Some(bx) = &self.opts.workspace_box {
            grasps.retain(|g| bx.contains(&Point3::from(g.robot_xyz_m)));
        }
        let outside_box = before_box - grasps.len();
        if let Some(part_of) = &part_of {
            // One grasp per object of several parts: the first part's that is left (in object order).
            let mut taken = vec![false; objects.len()];
            grasps.retain(|g| !std::mem::replace(&mut taken[part_of[g.object]], true));
        }
        if self.opts.extrinsic.is_identity() {
            // No hand-eye transform: the robot frame is the camera frame, whose z points into the
            // scene, so the highest object is the nearest to the camera.
            grasps.sort_by(|a, b| a.camera_xyz_m[2].total_cmp(&b.camera_xyz_m[2]));
        } else {
            grasps.sort_by(|a, b| b.robot_xyz_m[2].total_cmp(&a.robot_xyz_m[2]));
        }
        RobotGrasps { grasps, over_max_width, outside_box, approach }
    }

    /// Object `object`'s robot grasp from its image grasp `g`: the opening fitted to its mask,
    /// the grasp point and pose (against the table's normal where `table` is given, along the
    /// camera's axis otherwise), in the camera and the robot frame.
    #[allow(clippy::too_many_arguments)]
    fn robot_grasp(
        &self,
        object: usize,
        d: &Detection,
        g: ImageGrasp,
        intr: &Intrinsics,
        raw: &[f32],
        filled: &[f32],
        table: Option<&SupportPlane>,
    ) -> RobotGrasp {
        let (w, h) = (intr.width, intr.height);
        let (xi, yi) = (nearest_index(g.x, w), nearest_index(g.y, h));
        let z = robust_depth(raw, w, h, xi, yi).unwrap_or(filled[yi * w + xi]) as f64;
        let surface = intr.deproject(g.x as f64, g.y as f64, z);
        // The object's chord along the grasp line over the pixels within the fingers' reach: no
        // deeper than it below the grasp point along the approach (the camera's axis); a pixel
        // without depth counts as its mask says. The opening fit and the table's scale read it.
        let chord = (self.opts.pose.fit_opening || table.is_some())
            .then(|| {
                let reach = z + self.opts.pose.finger_reach_m;
                let within = |i: usize| !has_depth(raw[i]) || raw[i] as f64 <= reach;
                opening::chord(&d.mask_prob, self.opts.seg.mask_thresh, w, h, &g, within)
            })
            .flatten();
        let metres_per_px = self.metres_per_px(chord.as_ref(), &g, raw, z, intr, &surface, table);
        // The gripper's opening axis in the image is (cos θ, -sin θ) (rows grow downwards).
        let (ct, st) = ((g.angle as f64).cos(), (g.angle as f64).sin());
        let g = self.fitted_opening(g, chord.as_ref(), metres_per_px);
        let (pc, camera_pose) = match table {
            Some(plane) => self.on_table(d, &g, &surface, intr, raw, metres_per_px, plane),
            None => (surface, Pose::in_camera(&surface, g.angle as f64, intr)),
        };
        let pr = self.opts.extrinsic.point(&pc);
        let robot_pose = camera_pose.transformed(&self.opts.extrinsic);
        let yaw = if table.is_some() {
            // The closing axis as the pose has it, parallel to the table.
            let y = robot_pose.axes().column(1).into_owned();
            fold_half_turn(y.y.atan2(y.x))
        } else {
            let axis = self.opts.extrinsic.direction(&Vector3::new(ct, -st, 0.0));
            fold_half_turn(axis.y.atan2(axis.x))
        };
        let offset = self.opts.pose.approach_offset_m;
        RobotGrasp {
            object,
            score: d.score,
            bbox: d.bbox,
            mask_area: d.mask_prob.iter().filter(|&&p| p > self.opts.seg.mask_thresh).count(),
            camera_xyz_m: [pc.x, pc.y, pc.z],
            robot_xyz_m: [pr.x, pr.y, pr.z],
            robot_yaw_rad: yaw,
            width_open_m: g.width_open as f64 * metres_per_px,
            width_close_m: g.width_close as f64 * metres_per_px,
            pre_grasp_camera_xyz_m: camera_pose.backed_off(offset),
            pre_grasp_robot_xyz_m: robot_pose.backed_off(offset),
            camera_pose,
            robot_pose,
            image: g,
        }
    }

    /// Metres per pixel along `g`'s line at depth `z`: approached against the `table`, where the
    /// fingers close parallel to it, what a pixel measures on the object across its `chord`
    /// ([`Detector::scale_along_object`]; an object the camera sees at a slant is wider than the
    /// fronto-parallel scale says), within [`MAX_FORESHORTENING`] of z / f either way; else, or
    /// without such a chord, the fronto-parallel z / f.
    #[allow(clippy::too_many_arguments)]
    fn metres_per_px(
        &self,
        chord: Option<&opening::Chord>,
        g: &ImageGrasp,
        raw: &[f32],
        z: f64,
        intr: &Intrinsics,
        surface: &Point3<f64>,
        table: Option<&SupportPlane>,
    ) -> f64 {
        let (ct, st) = ((g.angle as f64).cos(), (g.angle as f64).sin());
        let fronto_parallel = z * ((ct / intr.fx).powi(2) + (st / intr.fy).powi(2)).sqrt();
        table
            .zip(chord)
            .and_then(|(plane, chord)| self.scale_along_object(chord, g, raw, intr, surface, plane))
            .map_or(fronto_parallel, |m| {
                m.clamp(fronto_parallel / MAX_FORESHORTENING, MAX_FORESHORTENING * fronto_parallel)
            })
    }

    /// Metres per pixel along `g`'s line on its object: the distance along the closing axis
    /// (parallel to `plane`, through `surface`) between the object's points just inside the two
    /// ends of its `chord`, over their distance in pixels; None for a chord under
    /// [`MIN_SCALE_CHORD_PX`] or without depth at its ends.
    fn scale_along_object(
        &self,
        chord: &opening::Chord,
        g: &ImageGrasp,
        raw: &[f32],
        intr: &Intrinsics,
        surface: &Point3<f64>,
        plane: &SupportPlane,
    ) -> Option<f64> {
        let (w, h) = (intr.width, intr.height);
        let opening::Chord { ahead, behind } = *chord;
        let span = ahead + behind - 2.0 * END_INSET_PX;
        if span < MIN_SCALE_CHORD_PX {
            return None;
        }
        let (dx, dy) = (g.angle.cos(), -g.angle.sin());
        let point = |t: f32| {
            let (x, y) = (g.x + t * dx, g.y + t * dy);
            let depth = raw[nearest_index(y, h) * w + nearest_index(x, w)];
            has_depth(depth).then(|| intr.deproject(x as f64, y as f64, depth as f64))
        };
        let (a, b) = (point(ahead - END_INSET_PX)?, point(END_INSET_PX - behind)?);
        let closing = step_on_plane(surface, g.angle as f64, intr, &plane.normal)?.normalize();
        Some((a - b).dot(&closing).abs() / span as f64)
    }

    /// The grasp point and pose of a table approach against `plane`: from `surface` (seen at the
    /// grasp pixel) to the object's middle between the fingers along the view, then the finger
    /// reach below its top there ([`centred_along_view`], [`point_below_top`]); camera frame.
    #[allow(clippy::too_many_arguments)]
    fn on_table(
        &self,
        d: &Detection,
        g: &ImageGrasp,
        surface: &Point3<f64>,
        intr: &Intrinsics,
        raw: &[f32],
        metres_per_px: f64,
        plane: &SupportPlane,
    ) -> (Point3<f64>, Pose) {
        let (w, h) = (intr.width, intr.height);
        // The object's points within its box.
        let points: Vec<Point3<f64>> = box_pixels(d, w, h, 1)
            .filter(|&(x, y)| d.mask_prob[y * w + x] > self.opts.seg.mask_thresh && has_depth(raw[y * w + x]))
            .map(|(x, y)| intr.deproject(x as f64, y as f64, raw[y * w + x] as f64))
            .collect();
        let (up, offset, angle) = (&plane.normal, plane.offset, g.angle as f64);
        let closing = Pose::on_table(surface, angle, intr, up).axes().column(1).into_owned();
        let half_span = 0.5 * g.width_open as f64 * metres_per_px;
        let middle =
            centred_along_view(surface, &points, up, offset, &closing, half_span, self.opts.workspace.min_height_m);
        let pc = point_below_top(&middle, points, up, offset, self.opts.pose.finger_reach_m, TOP_RADIUS_M);
        (pc, Pose::on_table(&pc, angle, intr, up))
    }

    /// `g`'s opening narrowed, where its closing width would not reach the object across its
    /// `chord` (over the mask pixels within the fingers' reach), to one that does, and to the
    /// gripper's stroke where that fits ([`opening::fit`], [`opening::within_stroke`]), at
    /// `metres_per_px`; `g` unchanged with the fit off or no chord across the mask.
    fn fitted_opening(&self, g: ImageGrasp, chord: Option<&opening::Chord>, metres_per_px: f64) -> ImageGrasp {
        let pose = &self.opts.pose;
        let Some(chord) = chord.filter(|_| pose.fit_opening).map(opening::Chord::length_px) else {
            return g;
        };
        let clearance_px = (opening::MIN_CLEARANCE_M / metres_per_px) as f32;
        let fitted = opening::fit(&g, chord, clearance_px, self.opts.lambda);
        match pose.max_width_m {
            // A hair under the stroke, so that the round trip through pixels keeps it within.
            Some(max) => {
                let max_px = (max / metres_per_px) as f32 * (1.0 - 1e-5);
                opening::within_stroke(&fitted, chord, clearance_px, max_px, self.opts.lambda)
            }
            None => fitted,
        }
    }
}
