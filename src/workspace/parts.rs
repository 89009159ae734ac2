//! Touching masks that are parts of one object: masks that meet along a stretch of their edge at
//! one height above the support and in one colour (a box's faces reported as two detections, the
//! rest of an object that came back as a depth object), so that the object gets one grasp.

use super::plane::Relief;
use crate::core::sampling::four_neighbours;
use std::collections::HashMap;

/// Least share of the smaller mask's edge pixels that must touch the other mask (below it, masks
/// meet at a few pixels of spill onto the table, not along a side).
const MIN_CONTACT_SHARE: f64 = 0.02;
/// Largest difference of the two sides' median heights above the support next to the contact
/// (metres): two objects side by side seldom stand the same height where they meet.
const MAX_HEIGHT_STEP_M: f64 = 0.005;
/// Largest distance of the two sides' mean colours next to the contact (RGB, 0-255).
const MAX_COLOUR_STEP: f64 = 8.0;
/// Depth of the bands on either side of the contact that heights and colours are taken from
/// (pixels, 4-connected steps).
const BAND_PX: usize = 6;

/// What is measured where two masks meet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// Share of the smaller mask's edge pixels that touch the other mask.
    pub share: f64,
    /// Difference of the two bands' median heights above the support, metres (NaN without depth).
    pub height_step_m: f64,
    /// Distance of the two bands' mean colours (RGB, 0-255).
    pub colour_step: f64,
}

impl Contact {
    /// Whether the two masks are parts of one object.
    pub fn one_object(&self) -> bool {
        self.share >= MIN_CONTACT_SHARE && self.height_step_m < MAX_HEIGHT_STEP_M && self.colour_step < MAX_COLOUR_STEP
    }
}

/// For each mask (in priority order: each pixel goes to the first mask holding it), the first
/// mask of the object it is a part of: itself, or an earlier mask that it meets, directly or
/// through others, as parts of one object ([`Contact::one_object`]). `rgb` is the frame's
/// interleaved colour, `relief` its heights above the support.
pub fn first_part_of(masks: &[Vec<bool>], rgb: &[u8], relief: &Relief) -> Vec<usize> {
    let w = relief.width;
    let n = relief.heights.len();
    let h = n / w.max(1);
    let mut label = vec![usize::MAX; n];
    for (k, m) in masks.iter().enumerate() {
        for (l, _) in label.iter_mut().zip(m).filter(|(l, &v)| v && **l == usize::MAX) {
            *l = k;
        }
    }
    let mut parent: Vec<usize> = (0..masks.len()).collect();
    for ((a, b), c) in contacts(&label, masks.len(), rgb, relief, w, h) {
        if c.one_object() {
            let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
            parent[ra.max(rb)] = ra.min(rb);
        }
    }
    (0..masks.len()).map(|k| root(&mut parent, k)).collect()
}

/// The root of `k` in a union-find forest whose roots are each set's smallest member.
fn root(parent: &mut [usize], mut k: usize) -> usize {
    while parent[k] != k {
        parent[k] = parent[parent[k]];
        k = parent[k];
    }
    k
}

/// Every pair `(a, b)`, `a < b`, of labels that touch, with what is measured at their contact.
fn contacts(
    label: &[usize],
    count: usize,
    rgb: &[u8],
    relief: &Relief,
    w: usize,
    h: usize,
) -> Vec<((usize, usize), Contact)> {
    let none = usize::MAX;
    let mut edge = vec![0usize; count];
    // Per pair, the contact pixels on each side.
    let mut touch: HashMap<(usize, usize), (Vec<usize>, Vec<usize>)> = HashMap::new();
    for i in 0..label.len() {
        let a = label[i];
        if a == none {
            continue;
        }
        let around = four_neighbours(i, w, h);
        edge[a] += around.iter().any(|j| j.is_none_or(|j| label[j] != a)) as usize;
        let mut seen = Vec::new();
        for b in around.iter().flatten().map(|&j| label[j]).filter(|&b| b != none && b != a) {
            if !seen.contains(&b) {
                seen.push(b);
                let e = touch.entry((a.min(b), a.max(b))).or_default();
                if a < b { &mut e.0 } else { &mut e.1 }.push(i);
            }
        }
    }
    let mut pairs: Vec<_> = touch
        .into_iter()
        .map(|((a, b), (on_a, on_b))| {
            let share = if edge[a] <= edge[b] {
                on_a.len() as f64 / edge[a].max(1) as f64
            } else {
                on_b.len() as f64 / edge[b].max(1) as f64
            };
            let (band_a, band_b) = (band(label, a, &on_a, w, h), band(label, b, &on_b, w, h));
            let height_step_m =
                (median_height(&band_a, &relief.heights) - median_height(&band_b, &relief.heights)).abs();
            let (ca, cb) = (mean_colour(&band_a, rgb), mean_colour(&band_b, rgb));
            let colour_step = ca.iter().zip(&cb).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
            ((a, b), Contact { share, height_step_m, colour_step })
        })
        .collect();
    pairs.sort_by_key(|p| p.0);
    pairs
}

/// The pixels of label `k` within [`BAND_PX`] steps of `seed` (through pixels of `k`).
fn band(label: &[usize], k: usize, seed: &[usize], w: usize, h: usize) -> Vec<usize> {
    let mut steps: HashMap<usize, usize> = seed.iter().map(|&i| (i, 0)).collect();
    let mut queue: std::collections::VecDeque<usize> = seed.iter().copied().collect();
    let mut out = Vec::new();
    while let Some(i) = queue.pop_front() {
        out.push(i);
        let s = steps[&i];
        if s == BAND_PX {
            continue;
        }
        for j in four_neighbours(i, w, h).into_iter().flatten() {
            if label[j] == k && !steps.contains_key(&j) {
                steps.insert(j, s + 1);
                queue.push_back(j);
            }
        }
    }
    out
}

/// The median of the pixels' heights with depth (NaN when none has).
fn median_height(px: &[usize], heights: &[f64]) -> f64 {
    let mut v: Vec<f64> = px.iter().map(|&i| heights[i]).filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// The pixels' mean colour.
fn mean_colour(px: &[usize], rgb: &[u8]) -> [f64; 3] {
    let mut s = [0f64; 3];
    for &i in px {
        for (c, v) in s.iter_mut().zip(&rgb[i * 3..i * 3 + 3]) {
            *c += *v as f64;
        }
    }
    s.map(|x| x / px.len().max(1) as f64)
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{plane_of, raise, rect_mask, scene};
    use super::*;

    /// `scene`'s table with two 5 cm boxes side by side (columns 60..80 and 80..100, rows 40..60),
    /// the second `step` metres taller, and a frame coloured `left` over columns up to 80 and
    /// `right` past them.
    fn side_by_side(
        step: f32,
        left: [u8; 3],
        right: [u8; 3],
    ) -> (Vec<f32>, Vec<u8>, crate::camera::Intrinsics, usize, usize) {
        let (mut d, intr, w, h) = scene();
        raise(&mut d, w, 60..80, 40..60, 0.95);
        raise(&mut d, w, 80..100, 40..60, 0.95 - step);
        let rgb = (0..w * h).flat_map(|i| if i % w < 80 { left } else { right }).collect();
        (d, rgb, intr, w, h)
    }

    fn first_parts(
        step: f32,
        left: [u8; 3],
        right: [u8; 3],
        masks: &[(std::ops::Range<usize>, std::ops::Range<usize>)],
    ) -> Vec<usize> {
        let (d, rgb, intr, w, h) = side_by_side(step, left, right);
        let plane = plane_of(&d, w, h, &intr);
        let relief = Relief::new(&d, w, &intr, &plane);
        let masks: Vec<Vec<bool>> = masks.iter().map(|(xs, ys)| rect_mask(w, h, xs.clone(), ys.clone())).collect();
        first_part_of(&masks, &rgb, &relief)
    }

    #[test]
    fn halves_of_one_height_and_colour_are_one_object() {
        let grey = [120, 120, 120];
        assert_eq!(first_parts(0.0, grey, grey, &[(60..80, 40..60), (80..100, 40..60)]), vec![0, 0]);
        // A colour step under the threshold (6 of 8) still joins them.
        assert_eq!(first_parts(0.0, grey, [126, 120, 120], &[(60..80, 40..60), (80..100, 40..60)]), vec![0, 0]);
    }

    #[test]
    fn a_colour_or_height_step_where_they_meet_makes_two_objects() {
        let grey = [120, 120, 120];
        let masks = [(60..80, 40..60), (80..100, 40..60)];
        assert_eq!(first_parts(0.0, grey, [120, 130, 120], &masks), vec![0, 1], "a 10 colour step");
        assert_eq!(first_parts(0.02, grey, grey, &masks), vec![0, 1], "a 2 cm height step");
        assert_eq!(first_parts(0.004, grey, grey, &masks), vec![0, 0], "4 mm is one surface");
    }

    #[test]
    fn masks_meeting_at_a_corner_stay_apart() {
        let grey = [120, 120, 120];
        // The second mask touches the first along 1 of its rows: 1 of its 76 edge pixels.
        let masks = [(60..80, 40..60), (80..100, 59..79)];
        assert_eq!(first_parts(0.0, grey, grey, &masks), vec![0, 1]);
    }

    #[test]
    fn parts_join_through_a_chain_to_the_first() {
        let grey = [120, 120, 120];
        // Three strips across the two boxes; the last touches the first only through the middle.
        let masks = [(60..74, 40..60), (74..87, 40..60), (87..100, 40..60)];
        assert_eq!(first_parts(0.0, grey, grey, &masks), vec![0, 0, 0]);
        // Each pixel goes to the first mask holding it: a mask inside another has no pixels left.
        assert_eq!(first_parts(0.0, grey, grey, &[(60..100, 40..60), (70..80, 45..50)]), vec![0, 1]);
    }
}
