//! The objects in the depth that the segmentation did not report: raised patches above the
//! support plane that no kept detection covers, and the parts of a detected object's core that
//! another object touching it holds.

use super::plane::Relief;
use super::regions::{bounds, components, inside_box};
use super::{Verdict, WorkspacePrior};
use crate::core::sampling::four_neighbours;

/// Neighbouring pixels belong to one raised patch when their depths differ by less (metres).
const DEPTH_STEP_M: f32 = 0.015;
/// A raised patch is already detected when the detections' masks cover this fraction of it.
const COVERED: f64 = 0.3;
/// A detection lying this much within a raised patch's box is a fragment of that patch's object.
const FRAGMENT_INSIDE: f64 = 0.8;
/// Largest share of its edge pixels along which an uncovered part of a detected object's core may
/// touch the detections and still be another object (chosen on the validation splits: of 0.15,
/// 0.2, 0.25 and 0.3, 0.15 grasped the most objects net of second grasps; `docs/experiments.md`).
const CONTACT_SHARE: f64 = 0.15;
/// Height above the support plane of an object's core (metres): objects touching at their
/// bases are apart above it.
const CORE_HEIGHT_M: f64 = 0.03;

/// An object the segmentation did not report, found in the depth: a connected patch of pixels
/// raised above the support plane, with its foot on the support region.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthObject {
    /// Its pixels (`width * height`, true = object).
    pub mask: Vec<bool>,
    /// Its box `[x1, y1, x2, y2]` (pixel edges, as the segmentation's boxes).
    pub bbox: [f32; 4],
    /// Pixels.
    pub area: usize,
}

impl DepthObject {
    /// Its mask resampled to `m x m` over its box (the area of each cell covered, in [0, 1]):
    /// the form of the segmentation's mask probabilities, so that it pastes back at its box.
    pub fn box_mask(&self, width: usize, m: usize) -> Vec<f32> {
        let [x1, y1, x2, y2] = self.bbox;
        let (cw, ch) = ((x2 - x1) / m as f32, (y2 - y1) / m as f32);
        let mut out = vec![0f32; m * m];
        for (i, v) in out.iter_mut().enumerate() {
            let (cx0, cy0) = (x1 + (i % m) as f32 * cw, y1 + (i / m) as f32 * ch);
            let (xs, ys) = (
                cx0.floor() as usize..((cx0 + cw).ceil() as usize).max(cx0.floor() as usize + 1),
                cy0.floor() as usize..((cy0 + ch).ceil() as usize).max(cy0.floor() as usize + 1),
            );
            let (mut on, mut all) = (0usize, 0usize);
            for y in ys {
                for x in xs.clone() {
                    let k = y * width + x;
                    if x < width && k < self.mask.len() {
                        all += 1;
                        on += self.mask[k] as usize;
                    }
                }
            }
            *v = on as f32 / all.max(1) as f32;
        }
        out
    }
}

impl WorkspacePrior {
    /// The objects in the relief's depth (raw: holes kept) that no kept detection
    /// covers. Pixels more than `min_height_m` above the plane are raised; neighbours belong
    /// together when their depths differ by under `DEPTH_STEP_M`. Each connected patch of pixels
    /// more than `CORE_HEIGHT_M` up is an object's core (objects touching at their bases split
    /// there); a core of which the detections cover `COVERED` or more is a detected object and
    /// is left alone, but for its uncovered parts of `min_area` or more that lie mostly outside
    /// every detection's box and touch the detections along at most
    /// `CONTACT_SHARE` of their edge (another object touching the detected one), or that one of
    /// the `unsure` masks (detections under the score threshold, which stand for no object by
    /// themselves) confirms, each covering half of the other: those are cores of their own. The
    /// other cores grow over the raised pixels the detections do not cover (breadth first, all at
    /// once), and raised patches that no core reaches (flat objects) are
    /// objects of their own unless covered likewise. Objects of `min_area` pixels up to a quarter
    /// of the frame that the prior would keep ([`WorkspacePrior::judge`]) are returned, but for
    /// the rest of a detected object whose mask covers it only in part (a detection lying 80 %
    /// within the patch's box while half of the patch lies within the detection's box).
    pub fn uncovered_objects(
        &self,
        relief: &Relief,
        detections: &[(Vec<bool>, [f32; 4])],
        min_area: usize,
        unsure: &[Vec<bool>],
    ) -> Vec<DepthObject> {
        let (depth, width, intr, plane, up) = (relief.depth, relief.width, relief.intr, relief.plane, &relief.heights);
        let n = depth.len();
        let height = n / width.max(1);
        let raised: Vec<bool> = up.iter().map(|&h| h > self.min_height_m).collect();
        let mut covered = vec![false; n];
        for (m, _) in detections {
            covered.iter_mut().zip(m).for_each(|(c, &v)| *c |= v);
        }
        let neighbours = |i: usize| four_neighbours(i, width, height);
        let joined = |i: usize, j: usize| (depth[j] - depth[i]).abs() < DEPTH_STEP_M;
        // Connected patches of `member` pixels, neighbours joined by depth.
        let patches = |member: &dyn Fn(usize) -> bool| {
            components(n, member, |i| neighbours(i).into_iter().flatten().filter(move |&j| joined(i, j)))
        };
        let is_covered = |p: &[usize]| p.iter().filter(|&&i| covered[i]).count() as f64 >= COVERED * p.len() as f64;
        // Each detection's pixels and their box. A patch is the rest of a
        // detected object, which that object's mask reaches only in part, when the detection
        // lies almost wholly within the patch's box and the patch half within the detection's.
        let fragments: Vec<(Vec<usize>, [f32; 4])> = detections
            .iter()
            .filter_map(|(m, _)| {
                let px: Vec<usize> = m.iter().enumerate().filter(|(_, &v)| v).map(|(i, _)| i).collect();
                let b = bounds(&px, width)?;
                Some((px, b))
            })
            .collect();
        let rest_of_a_detection = |p: &[usize]| {
            let pb = bounds(p, width).unwrap_or([0.0; 4]);
            fragments.iter().any(|(px, b)| {
                inside_box(px, &pb, width) as f64 >= FRAGMENT_INSIDE * px.len() as f64
                    && inside_box(p, b, width) * 2 >= p.len()
            })
        };
        // Label 0: free; usize::MAX: taken by a detected object's core.
        let mut label = vec![0usize; n];
        let mut queue = std::collections::VecDeque::new();
        let mut regions: Vec<Vec<usize>> = Vec::new();
        for core in patches(&|i| up[i] > CORE_HEIGHT_M) {
            let id = if is_covered(&core) { usize::MAX } else { regions.len() + 1 };
            for &i in &core {
                label[i] = id;
            }
            if id != usize::MAX {
                queue.extend(core.iter().copied().filter(|&i| !covered[i]));
                regions.push(core.into_iter().filter(|&i| !covered[i]).collect());
            }
        }
        // Another object touching a detected one shares its core: a part of a detected core that
        // no detection covers is a core of its own when it has `min_area` pixels, lies mostly
        // outside every detection's box and touches the detections along a short stretch of its
        // edge (a drill against a mug), not along a long one (the rest of an object that its
        // mask covers in part), unless an unsure detection and the part each cover half of the
        // other (two weak signals agreeing: a drill's battery along a bowl).
        let unsure_px: Vec<usize> = unsure.iter().map(|u| u.iter().filter(|&&v| v).count()).collect();
        for part in patches(&|i| label[i] == usize::MAX && !covered[i]) {
            if part.len() < min_area || detections.iter().any(|(_, b)| inside_box(&part, b, width) * 2 >= part.len()) {
                continue;
            }
            let in_part: std::collections::HashSet<usize> = part.iter().copied().collect();
            let (mut edge, mut contact) = (0usize, 0usize);
            for &i in &part {
                let around = neighbours(i);
                edge += around.iter().any(|j| j.is_none_or(|j| !in_part.contains(&j))) as usize;
                contact += around.iter().flatten().any(|&j| covered[j]) as usize;
            }
            let confirmed = || {
                unsure.iter().zip(&unsure_px).any(|(u, &px)| {
                    let both = part.iter().filter(|&&i| u[i]).count();
                    both * 2 >= part.len() && both * 2 >= px
                })
            };
            if contact as f64 <= CONTACT_SHARE * edge as f64 || confirmed() {
                for &i in &part {
                    label[i] = regions.len() + 1;
                }
                queue.extend(part.iter().copied());
                regions.push(part);
            }
        }
        while let Some(i) = queue.pop_front() {
            for j in neighbours(i).into_iter().flatten() {
                if raised[j] && label[j] == 0 && !covered[j] && joined(i, j) {
                    label[j] = label[i];
                    regions[label[i] - 1].push(j);
                    queue.push_back(j);
                }
            }
        }
        regions.extend(
            patches(&|i| raised[i] && label[i] == 0)
                .into_iter()
                .filter(|p| !is_covered(p))
                .map(|p| p.into_iter().filter(|&i| !covered[i]).collect()),
        );
        regions
            .into_iter()
            .filter(|p| p.len() >= min_area && p.len() <= n / 4 && !rest_of_a_detection(p))
            .filter_map(|patch| {
                let mut mask = vec![false; n];
                patch.iter().for_each(|&i| mask[i] = true);
                let bbox = bounds(&patch, width)?;
                (self.judge(&mask, depth, width, intr, Some(plane)) == Verdict::Object).then_some(DepthObject {
                    area: patch.len(),
                    mask,
                    bbox,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{plane_of, raise, rect_mask, scene};
    use super::*;

    #[test]
    fn raised_patches_no_detection_covers_become_objects() {
        // Beside the 5 cm box of `scene`, a 6 cm box at columns 95..110, rows 20..35.
        let (mut d, intr, w, h) = scene();
        raise(&mut d, w, 95..110, 20..35, 0.94);
        let plane = plane_of(&d, w, h, &intr);
        let prior = WorkspacePrior::default();
        let first = rect_mask(w, h, 70..90, 50..70);
        let found = prior.uncovered_objects(
            &Relief::new(&d, w, &intr, &plane),
            &[(first.clone(), [70.0, 50.0, 90.0, 70.0])],
            50,
            &[],
        );
        assert_eq!(found.len(), 1, "the second box only");
        assert_eq!((found[0].bbox, found[0].area), ([95.0, 20.0, 110.0, 35.0], 225));
        assert!(
            found[0].box_mask(w, 28).iter().all(|&v| (v - 1.0).abs() < 1e-6),
            "a box-filling mask is 1 in every cell"
        );
        assert_eq!(
            prior.uncovered_objects(&Relief::new(&d, w, &intr, &plane), &[], 50, &[]).len(),
            2,
            "nothing detected: both boxes"
        );
        // A detection over a third of the second box's pixels makes it a detected object.
        let part = rect_mask(w, h, 95..100, 20..35);
        assert!(prior
            .uncovered_objects(
                &Relief::new(&d, w, &intr, &plane),
                &[(first.clone(), [70.0, 50.0, 90.0, 70.0]), (part, [95.0, 20.0, 100.0, 35.0])],
                50,
                &[]
            )
            .is_empty());
        // A sparse detection (two 3 x 3 corners of the second box, 8 % of it) whose box spans the
        // box: the rest of a detected object, not a new one.
        let corners: Vec<bool> = (0..w * h)
            .map(|i| {
                ((95..98).contains(&(i % w)) && (20..23).contains(&(i / w)))
                    || ((107..110).contains(&(i % w)) && (32..35).contains(&(i / w)))
            })
            .collect();
        assert!(
            prior
                .uncovered_objects(
                    &Relief::new(&d, w, &intr, &plane),
                    &[(first.clone(), [70.0, 50.0, 90.0, 70.0]), (corners, [95.0, 20.0, 110.0, 35.0])],
                    50,
                    &[]
                )
                .is_empty(),
            "a fragment's object"
        );
        assert!(
            prior
                .uncovered_objects(&Relief::new(&d, w, &intr, &plane), &[(first, [70.0, 50.0, 90.0, 70.0])], 300, &[])
                .is_empty(),
            "under the smallest area"
        );
    }

    #[test]
    fn an_object_touching_a_detected_one_is_found_in_their_shared_core() {
        // A second 5 cm box at columns 90..110, rows 64..84: it touches the first (70..90, 50..70)
        // along rows 64..70 only, so the two form one core, of which the first's detection
        // covers most.
        let (mut d, intr, w, h) = scene();
        raise(&mut d, w, 90..110, 64..84, 0.95);
        let plane = plane_of(&d, w, h, &intr);
        let prior = WorkspacePrior::default();
        let first = rect_mask(w, h, 70..90, 50..70);
        let found = prior.uncovered_objects(
            &Relief::new(&d, w, &intr, &plane),
            &[(first.clone(), [70.0, 50.0, 90.0, 70.0])],
            50,
            &[],
        );
        assert_eq!(found.len(), 1, "the touching box");
        assert_eq!((found[0].bbox, found[0].area), ([90.0, 64.0, 110.0, 84.0], 400));
        // The same pixels are the rest of the detection when its box holds them ...
        let wide = [(first, [70.0, 50.0, 110.0, 84.0])];
        assert!(prior.uncovered_objects(&Relief::new(&d, w, &intr, &plane), &wide, 50, &[]).is_empty());
        // ... or when they touch its mask along a long edge: a mask over the first box's left
        // half leaves its right half (10 x 20, touching along 20 of its 56 edge pixels).
        let (d1, ..) = scene();
        let half = rect_mask(w, h, 70..80, 50..70);
        assert!(
            prior
                .uncovered_objects(&Relief::new(&d1, w, &intr, &plane), &[(half, [70.0, 50.0, 80.0, 70.0])], 50, &[])
                .is_empty(),
            "the rest of a partly covered object"
        );
        // An unsure detection over that half confirms it as another object, but only where the
        // two cover half of each other: not a mask reaching far past it.
        let relief = Relief::new(&d1, w, &intr, &plane);
        let detected = [(rect_mask(w, h, 70..80, 50..70), [70.0, 50.0, 80.0, 70.0])];
        let found = prior.uncovered_objects(&relief, &detected, 50, &[rect_mask(w, h, 80..90, 52..70)]);
        assert_eq!(found.iter().map(|o| o.area).collect::<Vec<_>>(), vec![200], "the confirmed half");
        assert!(
            prior.uncovered_objects(&relief, &detected, 50, &[rect_mask(w, h, 80..110, 30..90)]).is_empty(),
            "an unsure mask 9 times the part"
        );
    }
}
