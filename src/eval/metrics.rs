//! Evaluation metrics: the grasp rectangle metric (GR-ConvNet's `GraspRectangle.iou`: angle
//! within 30 degrees and rasterised-polygon IoU above 0.25, in f64 as there), mask AP50 / mean IoU
//! for instance segmentation, and where a cascade's grasps land on a scene's objects.

use crate::core::sampling::nearest_index;
use crate::grasp::rectangle::{GraspPolygon, Rect};

/// GR-ConvNet's `Grasp.max_iou`: the best IoU of `pred` against the ground truth (0 for those
/// more than 30 degrees off).
pub fn max_iou(pred: &Rect, truth: &[GraspPolygon]) -> f64 {
    let p = GraspPolygon::from(pred);
    truth.iter().map(|t| p.iou(t, std::f64::consts::PI / 6.0)).fold(0.0, f64::max)
}

/// The rectangle metric (GR-ConvNet's `calculate_iou_match` for one grasp): correct when some
/// ground-truth rectangle is within 30 degrees and its IoU is above 0.25.
pub fn grasp_correct(pred: &Rect, truth: &[GraspPolygon]) -> bool {
    max_iou(pred, truth) > 0.25
}

/// Accumulates mask AP at IoU 0.5 and the mean best IoU of ground-truth objects.
#[derive(Default)]
pub struct MaskMetrics {
    records: Vec<(f32, bool)>,
    ground_truth: usize,
    best_ious: Vec<f32>,
}

fn iou_masks(a: &[bool], b: &[bool]) -> f32 {
    let (mut i, mut u) = (0usize, 0usize);
    for (x, y) in a.iter().zip(b) {
        i += (*x && *y) as usize;
        u += (*x || *y) as usize;
    }
    if u == 0 {
        0.0
    } else {
        i as f32 / u as f32
    }
}

impl MaskMetrics {
    /// Adds one image: predictions (score, mask) by descending score, and ground-truth masks.
    pub fn add(&mut self, preds: &[(f32, Vec<bool>)], truth: &[Vec<bool>]) {
        self.ground_truth += truth.len();
        let mut matched = vec![false; truth.len()];
        for (score, m) in preds {
            let best = truth.iter().enumerate().map(|(j, t)| (j, iou_masks(m, t))).max_by(|a, b| a.1.total_cmp(&b.1));
            let ok = match best {
                Some((j, iou)) if iou >= 0.5 && !matched[j] => {
                    matched[j] = true;
                    true
                }
                _ => false,
            };
            self.records.push((*score, ok));
        }
        for t in truth {
            self.best_ious.push(preds.iter().map(|(_, m)| iou_masks(m, t)).fold(0.0, f32::max));
        }
    }

    /// Mask AP at IoU 0.5 (all-point interpolation over the score-ranked predictions).
    pub fn ap50(&self) -> f32 {
        let mut r = self.records.clone();
        r.sort_by(|a, b| b.0.total_cmp(&a.0));
        let (mut tp, mut fp) = (0usize, 0usize);
        let mut points = Vec::new();
        for (_, ok) in &r {
            if *ok {
                tp += 1
            } else {
                fp += 1
            }
            points.push((tp as f32 / self.ground_truth.max(1) as f32, tp as f32 / (tp + fp) as f32));
        }
        let mut ap = 0.0;
        let mut prev_recall = 0.0;
        for i in 0..points.len() {
            let best_prec = points[i..].iter().map(|p| p.1).fold(0.0, f32::max);
            ap += (points[i].0 - prev_recall) * best_prec;
            prev_recall = points[i].0;
        }
        ap
    }

    /// Mean over ground-truth objects of the best IoU with any prediction.
    pub fn mean_iou(&self) -> f32 {
        if self.best_ious.is_empty() {
            0.0
        } else {
            self.best_ious.iter().sum::<f32>() / self.best_ious.len() as f32
        }
    }

    /// Ground-truth objects seen.
    pub fn objects(&self) -> usize {
        self.ground_truth
    }
}

/// Where a cascade's grasps land on one scene's ground-truth objects (an instance-id image,
/// 0 = background): the end-to-end check that every visible object gets one grasp, on it.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneGrasps {
    /// Pixels in view of each object id (index 0: the background).
    pub area: Vec<usize>,
    /// The object id under each grasp centre, in the order given (0: on no object).
    pub on: Vec<u32>,
    /// Grasps whose centre lies on each object id (index 0: on no object), the tally of `on`.
    pub hits: Vec<usize>,
}

impl SceneGrasps {
    /// Tallies the grasp centres `(x, y)` (pixels, rounded to the nearest, clamped to the image)
    /// on the `width`-wide id image `ids`.
    pub fn new(ids: &[u32], width: usize, centres: &[(f32, f32)]) -> Self {
        let n = ids.iter().copied().max().unwrap_or(0) as usize + 1;
        let mut area = vec![0usize; n];
        for &id in ids {
            area[id as usize] += 1;
        }
        let on: Vec<u32> = centres.iter().map(|&(x, y)| Self::object_at(ids, width, x, y)).collect();
        let mut hits = vec![0usize; n];
        for &k in &on {
            hits[k as usize] += 1;
        }
        SceneGrasps { area, on, hits }
    }

    /// The object id under pixel (x, y) (rounded, clamped to the image; 0 = background).
    pub fn object_at(ids: &[u32], width: usize, x: f32, y: f32) -> u32 {
        let height = ids.len() / width.max(1);
        if height == 0 {
            return 0;
        }
        let (c, r) = (nearest_index(x, width), nearest_index(y, height));
        ids[r * width + c]
    }

    /// Object ids with at least `min_px` pixels in view.
    pub fn visible(&self, min_px: usize) -> Vec<usize> {
        (1..self.area.len()).filter(|&k| self.area[k] > 0 && self.area[k] >= min_px).collect()
    }

    /// Objects with at least `min_px` pixels in view and a grasp on them.
    pub fn visible_grasped(&self, min_px: usize) -> usize {
        self.visible(min_px).iter().filter(|&&k| self.hits[k] > 0).count()
    }

    /// Grasps beyond the first on the same object.
    pub fn duplicates(&self) -> usize {
        self.hits.iter().skip(1).map(|&h| h.saturating_sub(1)).sum()
    }

    /// Grasps on no object.
    pub fn off_object(&self) -> usize {
        self.hits.first().copied().unwrap_or(0)
    }

    /// Every object with at least `min_px` pixels in view has a grasp, no object has two and no
    /// grasp is off every object.
    pub fn one_per_object(&self, min_px: usize) -> bool {
        self.off_object() == 0 && self.duplicates() == 0 && self.visible(min_px).iter().all(|&k| self.hits[k] == 1)
    }
}

/// Cascade metrics over scenes (see [`SceneGrasps`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CascadeMetrics {
    /// Scenes seen.
    pub scenes: usize,
    /// Scenes where [`SceneGrasps::one_per_object`] holds.
    pub one_per_object_scenes: usize,
    /// Objects with at least the minimum pixels in view.
    pub visible_objects: usize,
    /// Those with at least one grasp on them.
    pub visible_grasped: usize,
    /// Grasps.
    pub grasps: usize,
    /// Grasps on no object.
    pub off_object: usize,
    /// Grasps beyond the first on an object.
    pub duplicates: usize,
}

impl CascadeMetrics {
    /// Adds one scene.
    pub fn add(&mut self, s: &SceneGrasps, min_px: usize) {
        self.scenes += 1;
        self.one_per_object_scenes += s.one_per_object(min_px) as usize;
        self.visible_objects += s.visible(min_px).len();
        self.visible_grasped += s.visible_grasped(min_px);
        self.grasps += s.on.len();
        self.off_object += s.off_object();
        self.duplicates += s.duplicates();
    }

    /// Visible objects with a grasp, of all visible objects.
    pub fn recall(&self) -> f64 {
        self.visible_grasped as f64 / self.visible_objects.max(1) as f64
    }

    /// Grasps on an object, of all grasps.
    pub fn on_object(&self) -> f64 {
        (self.grasps - self.off_object) as f64 / self.grasps.max(1) as f64
    }
}

/// How far out a circle label holds a grasp, in radii: a grasp on a rim or a handle lies at
/// about the labelled radius, and a little past it for a handle.
pub const CIRCLE_MARGIN: f64 = 1.25;

/// An object labelled by hand on a real frame: a centre pixel and a radius (`objects.json` of
/// `../shared/real_frames`). A grasp whose centre lies within [`CIRCLE_MARGIN`] radii is on the
/// object.
#[derive(Clone, Debug, PartialEq)]
pub struct LabelledObject {
    /// Centre column.
    pub u: f64,
    /// Centre row.
    pub v: f64,
    /// Radius, pixels.
    pub r: f64,
    /// What it is.
    pub name: String,
}

impl LabelledObject {
    /// Whether the point (x, y) lies within [`CIRCLE_MARGIN`] of the object's radius.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        (x - self.u).hypot(y - self.v) <= CIRCLE_MARGIN * self.r
    }
}

/// Grasps matched one-to-one to hand-labelled objects: the largest matching in which each grasp
/// takes at most one object whose circle ([`LabelledObject::contains`]) holds its centre and each object at most one grasp
/// (augmenting paths, so that a grasp inside two overlapping circles never costs the other
/// object its match).
#[derive(Clone, Debug, PartialEq)]
pub struct CircleMatch {
    /// The object each grasp was matched to, in the order given (None: unmatched).
    pub grasp_object: Vec<Option<usize>>,
    /// The grasp each object was matched to (None: the object was missed).
    pub object_grasp: Vec<Option<usize>>,
    /// Grasps whose centre lies within no object's circle.
    pub strays: usize,
    /// Grasps within some object's circle left unmatched: second grasps on an object.
    pub seconds: usize,
}

impl CircleMatch {
    /// Matches the grasp centres `(x, y)` to `objects`.
    pub fn new(objects: &[LabelledObject], centres: &[(f64, f64)]) -> Self {
        let edges: Vec<Vec<usize>> =
            centres.iter().map(|&(x, y)| (0..objects.len()).filter(|&j| objects[j].contains(x, y)).collect()).collect();
        let mut object_grasp: Vec<Option<usize>> = vec![None; objects.len()];
        fn augment(g: usize, edges: &[Vec<usize>], seen: &mut [bool], object_grasp: &mut [Option<usize>]) -> bool {
            for &j in &edges[g] {
                if !seen[j] {
                    seen[j] = true;
                    if object_grasp[j].is_none_or(|other| augment(other, edges, seen, object_grasp)) {
                        object_grasp[j] = Some(g);
                        return true;
                    }
                }
            }
            false
        }
        for g in 0..centres.len() {
            augment(g, &edges, &mut vec![false; objects.len()], &mut object_grasp);
        }
        let mut grasp_object = vec![None; centres.len()];
        for (j, g) in object_grasp.iter().enumerate() {
            if let Some(g) = g {
                grasp_object[*g] = Some(j);
            }
        }
        let strays = edges.iter().filter(|e| e.is_empty()).count();
        let seconds = centres.len() - strays - grasp_object.iter().flatten().count();
        CircleMatch { grasp_object, object_grasp, strays, seconds }
    }

    /// Objects with a grasp.
    pub fn grasped(&self) -> usize {
        self.object_grasp.iter().flatten().count()
    }
}

/// How far from a grasp's centre pixel, on a label image's background, the object under it is
/// looked for: a grasp across a thin object or on its outline lands a pixel or two beside it.
pub const LABEL_SEARCH_PX: i64 = 4;

/// Grasps scored on a real frame's label image (instance ids, or a foreground mask as ids 0 / 1):
/// each grasp is on the object under its centre pixel or, where that pixel is background, on the
/// most common object within [`LABEL_SEARCH_PX`]; the first grasp on an object grasps it, the
/// others are second grasps; an object counts towards recall when it has at least `min_px`
/// pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct LabelMatch {
    /// The object id each grasp is on, in the order given (0: on no object).
    pub grasp_object: Vec<u32>,
    /// The ids of the objects that count (at least `min_px` pixels), ascending.
    pub objects: Vec<u32>,
    /// Whether each of [`Self::objects`] has a grasp.
    pub object_grasped: Vec<bool>,
    /// Grasps on no object.
    pub strays: usize,
    /// Grasps on an object an earlier grasp is on.
    pub seconds: usize,
}

impl LabelMatch {
    /// Scores the grasp centres `(x, y)` on the `width`-wide id image `ids`.
    pub fn new(ids: &[u32], width: usize, centres: &[(f64, f64)], min_px: usize) -> Self {
        let n = ids.iter().copied().max().unwrap_or(0) as usize + 1;
        let mut area = vec![0usize; n];
        for &id in ids {
            area[id as usize] += 1;
        }
        let grasp_object: Vec<u32> = centres.iter().map(|&(x, y)| Self::object_near(ids, width, x, y)).collect();
        let mut hits = vec![0usize; n];
        for &k in &grasp_object {
            hits[k as usize] += 1;
        }
        let objects: Vec<u32> = (1..n).filter(|&k| area[k] > 0 && area[k] >= min_px).map(|k| k as u32).collect();
        let object_grasped = objects.iter().map(|&k| hits[k as usize] > 0).collect();
        let seconds = hits.iter().skip(1).map(|&h| h.saturating_sub(1)).sum();
        LabelMatch { grasp_object, objects, object_grasped, strays: hits[0], seconds }
    }

    /// The object id under pixel (x, y) (rounded, clamped to the image) or, where that is 0, the
    /// most common non-zero id within [`LABEL_SEARCH_PX`] (a disc; the smaller id on a tie).
    pub fn object_near(ids: &[u32], width: usize, x: f64, y: f64) -> u32 {
        let at = SceneGrasps::object_at(ids, width, x as f32, y as f32);
        let height = ids.len() / width.max(1);
        if at != 0 || height == 0 {
            return at;
        }
        let (c, r) =
            ((x.round().max(0.0) as i64).min(width as i64 - 1), (y.round().max(0.0) as i64).min(height as i64 - 1));
        let mut count: Vec<(u32, usize)> = Vec::new();
        let s = LABEL_SEARCH_PX;
        for dy in -s..=s {
            for dx in -s..=s {
                let (cc, rr) = (c + dx, r + dy);
                if dx * dx + dy * dy > s * s || cc < 0 || rr < 0 || cc >= width as i64 || rr >= height as i64 {
                    continue;
                }
                let id = ids[rr as usize * width + cc as usize];
                if id != 0 {
                    match count.iter_mut().find(|(k, _)| *k == id) {
                        Some(e) => e.1 += 1,
                        None => count.push((id, 1)),
                    }
                }
            }
        }
        count.sort_by_key(|&(k, n)| (std::cmp::Reverse(n), k));
        count.first().map_or(0, |&(k, _)| k)
    }

    /// Objects that count and have a grasp.
    pub fn grasped(&self) -> usize {
        self.object_grasped.iter().filter(|&&g| g).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rectangle_metric_by_hand() {
        let t = Rect { x: 50.0, y: 50.0, angle: 0.0, length: 40.0, width: 20.0 };
        let truth = [GraspPolygon::from(&t)];
        assert!(grasp_correct(&t, &truth));
        assert!((max_iou(&t, &truth) - 1.0).abs() < 1e-12);
        let rot = |deg: f32| Rect { angle: deg.to_radians(), ..t };
        assert!(grasp_correct(&rot(29.0), &truth), "29 degrees off still overlaps enough");
        assert!(!grasp_correct(&rot(31.0), &truth), "31 degrees off is wrong");
        assert!(max_iou(&rot(180.0), &truth) > 0.9, "angles wrap at pi (f32 π moves a few boundary pixels)");
        // Shifted along the length: IoU = (41 - d) / (41 + d) on the rasterised 41 x 21 pixels
        // (skimage counts the boundary), 0.25 between d = 24 and 25.
        let shifted = |d: f32| Rect { x: 50.0 + d, ..t };
        assert!(max_iou(&shifted(24.0), &truth) > 0.25 && max_iou(&shifted(25.0), &truth) < 0.25);
    }

    #[test]
    fn ap_of_perfect_and_missing_predictions() {
        let a = vec![true, true, false, false];
        let b = vec![false, false, true, true];
        let mut m = MaskMetrics::default();
        m.add(&[(0.9, a.clone())], &[a.clone(), b.clone()]);
        assert!((m.ap50() - 0.5).abs() < 1e-6 && (m.mean_iou() - 0.5).abs() < 1e-6);
    }

    #[test]
    fn grasps_on_a_scene_by_hand() {
        // 4 x 3 ids: object 1 (4 px), object 2 (3 px), object 3 (1 px), background 4 px.
        let ids = [1, 1, 0, 2, 1, 1, 0, 2, 0, 3, 0, 2];
        // One grasp on 1, two on 2, one on the background, one past the edge (clamped onto 2).
        let s = SceneGrasps::new(&ids, 4, &[(0.4, 0.6), (3.0, 0.0), (2.2, 1.0), (9.0, 2.0)]);
        assert_eq!(s.area, vec![4, 4, 3, 1]);
        assert_eq!(s.hits, vec![1, 1, 2, 0]);
        assert_eq!(s.on, vec![1, 2, 0, 2]);
        assert_eq!(s.visible_grasped(2), 2);
        assert_eq!((s.off_object(), s.duplicates()), (1, 1));
        assert_eq!(s.visible(2), vec![1, 2]);
        assert!(!s.one_per_object(2));
        let clean = SceneGrasps::new(&ids, 4, &[(1.0, 1.0), (3.0, 2.0)]);
        assert!(clean.one_per_object(2), "object 3 is below 2 px and needs no grasp");
        assert!(!clean.one_per_object(1), "with 1 px visible, object 3 needs one");
        let mut m = CascadeMetrics::default();
        m.add(&s, 2);
        m.add(&clean, 2);
        assert_eq!(
            (
                m.scenes,
                m.one_per_object_scenes,
                m.visible_objects,
                m.visible_grasped,
                m.grasps,
                m.off_object,
                m.duplicates
            ),
            (2, 1, 4, 4, 6, 1, 1)
        );
        assert!((m.recall() - 1.0).abs() < 1e-12 && (m.on_object() - 5.0 / 6.0).abs() < 1e-12);
    }

    #[test]
    fn grasps_matched_to_labelled_circles_by_hand() {
        let o = |u: f64, v: f64, r: f64| LabelledObject { u, v, r, name: String::new() };
        // A can (radius 8) inside a bowl (radius 30), and a box far away.
        let objects = [o(105.0, 100.0, 8.0), o(100.0, 100.0, 30.0), o(300.0, 50.0, 20.0)];
        // Grasp 0 lies in both the can and the bowl and is tried on the can first; grasp 1 lies
        // in the can only: the matching must move grasp 0 to the bowl so that the can keeps
        // grasp 1. Grasp 2 is a second grasp on the bowl, grasp 3 lies on nothing, grasp 4 sits
        // exactly on the box's radius.
        let m =
            CircleMatch::new(&objects, &[(102.0, 100.0), (107.0, 101.0), (80.0, 100.0), (200.0, 200.0), (300.0, 70.0)]);
        assert_eq!(m.grasp_object, vec![Some(1), Some(0), None, None, Some(2)]);
        assert_eq!(m.object_grasp, vec![Some(1), Some(0), Some(4)]);
        assert_eq!((m.grasped(), m.strays, m.seconds), (3, 1, 1));
        let none = CircleMatch::new(&objects, &[]);
        assert_eq!((none.grasped(), none.strays, none.seconds), (0, 0, 0));
    }

    #[test]
    fn a_circle_holds_a_grasp_out_to_a_quarter_past_its_radius() {
        let o = LabelledObject { u: 50.0, v: 50.0, r: 20.0, name: String::new() };
        assert!(o.contains(50.0, 74.9) && o.contains(75.0, 50.0), "a rim or handle grasp at 1.25 r");
        assert!(!o.contains(75.1, 50.0) && !o.contains(68.0, 68.0), "past 1.25 r (68, 68 is 25.5 px out)");
    }

    #[test]
    fn grasps_on_a_label_image_by_hand() {
        // A 12 x 8 image: object 1 (3 x 3 = 9 px) at the top left, object 2 (4 x 4 = 16 px) at
        // the bottom right, object 3 a single pixel, under the 5-pixel minimum.
        let (w, h) = (12usize, 8usize);
        let mut ids = vec![0u32; w * h];
        for r in 0..3 {
            for c in 0..3 {
                ids[r * w + c] = 1;
            }
        }
        for r in 4..8 {
            for c in 8..12 {
                ids[r * w + c] = 2;
            }
        }
        ids[7 * w] = 3;
        // Grasp 0 on object 1; grasp 1 on background at (5, 5), object 2's pixel (8, 5) 3 px
        // away and object 1's nearest (2, 2) 4.2 px away; grasp 2 a second grasp on object 1;
        // grasp 3 on the small object 3; grasp 4 at (7, 0), 5 px from object 1 and 4.1 px from
        // object 2: on nothing.
        let centres = [(1.0, 1.0), (5.0, 5.0), (2.4, 2.4), (0.0, 7.0), (7.0, 0.0)];
        let m = LabelMatch::new(&ids, w, &centres, 5);
        assert_eq!(m.grasp_object, vec![1, 2, 1, 3, 0]);
        assert_eq!(m.objects, vec![1, 2], "object 3 is under the minimum and does not count");
        assert_eq!((m.grasped(), m.strays, m.seconds), (2, 1, 1));
        assert_eq!(LabelMatch::object_near(&ids, w, 4.0, 2.0), 1, "object 1's pixels 2 px to the left");
        assert_eq!(LabelMatch::object_near(&ids, w, 6.0, 0.0), 1, "(2, 0) exactly 4 px away is within reach");
        assert_eq!(LabelMatch::object_near(&ids, w, 7.0, 0.0), 0, "nothing within 4 px");
        // Two objects in reach: the one with more pixels in the disc.
        let mut two = vec![0u32; 9 * 3];
        (two[0], two[9], two[18], two[9 + 7]) = (5, 5, 5, 6);
        assert_eq!(LabelMatch::object_near(&two, 9, 3.0, 1.0), 5, "3 pixels of 5 within 4 px of (3, 1) against 1 of 6");
        let none = LabelMatch::new(&ids, w, &[], 5);
        assert_eq!((none.grasped(), none.strays, none.seconds), (0, 0, 0));
    }
}
