//! Detections of one object twice: the segmentation's NMS works on boxes, so a mask of part of
//! an object (a box inside the object's box) survives beside the mask of the whole. The cascade
//! keeps one grasp per object by dropping a detection when most of the smaller of its mask and a
//! kept higher-scored mask lies inside the other.

use rayon::prelude::*;

/// A thresholded mask's pixel count and tight bounds `[x0, x1) x [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Extent {
    area: usize,
    x0: usize,
    x1: usize,
    y0: usize,
    y1: usize,
}

impl Extent {
    fn of(prob: &[f32], width: usize, t: f32) -> Self {
        let mut e = Extent { area: 0, x0: usize::MAX, x1: 0, y0: usize::MAX, y1: 0 };
        for (r, row) in prob.chunks(width.max(1)).enumerate() {
            let mut in_row = row.iter().enumerate().filter(|(_, &p)| p > t).map(|(c, _)| c);
            if let Some(first) = in_row.next() {
                let (count, last) = in_row.fold((1, first), |(n, _), c| (n + 1, c));
                e.area += count;
                e.x0 = e.x0.min(first);
                e.x1 = e.x1.max(last + 1);
                e.y0 = e.y0.min(r);
                e.y1 = r + 1;
            }
        }
        e
    }
}

/// Pixels above `t` in both masks (counted over the overlap of their bounds only).
fn intersection(a: &[f32], b: &[f32], ea: &Extent, eb: &Extent, width: usize, t: f32) -> usize {
    let (x0, x1, y0, y1) = (ea.x0.max(eb.x0), ea.x1.min(eb.x1), ea.y0.max(eb.y0), ea.y1.min(eb.y1));
    if x0 >= x1 || y0 >= y1 {
        return 0;
    }
    (y0..y1).map(|r| (x0..x1).filter(|&c| a[r * width + c] > t && b[r * width + c] > t).count()).sum()
}

/// Which of `masks` (probabilities, `width`-wide row-major images, by descending score) repeat a
/// kept earlier one: more than `max_overlap` of the smaller of the two masks (pixels above `t`)
/// lies inside the other. Empty masks repeat nothing. With `max_overlap` below 2/3 every pair of
/// mask IoU above 0.5 counts (there the intersection is above 2/3 of the smaller mask).
pub fn repeated(masks: &[&[f32]], width: usize, t: f32, max_overlap: f32) -> Vec<bool> {
    let extents: Vec<Extent> = masks.par_iter().map(|m| Extent::of(m, width, t)).collect();
    let mut kept: Vec<usize> = Vec::new();
    let mut out = vec![false; masks.len()];
    for (i, e) in extents.iter().enumerate() {
        let dup = e.area > 0
            && kept.iter().any(|&j| {
                let smaller = e.area.min(extents[j].area);
                intersection(masks[i], masks[j], e, &extents[j], width, t) as f32 > max_overlap * smaller as f32
            });
        out[i] = dup;
        if !dup && e.area > 0 {
            kept.push(i);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `w x h` mask of probability 0.9 on `[x0, x1) x [y0, y1)`, 0.1 elsewhere.
    fn rect(w: usize, h: usize, x0: usize, x1: usize, y0: usize, y1: usize) -> Vec<f32> {
        (0..w * h).map(|i| if (x0..x1).contains(&(i % w)) && (y0..y1).contains(&(i / w)) { 0.9 } else { 0.1 }).collect()
    }

    #[test]
    fn extent_counts_and_bounds_the_pixels_above_the_threshold() {
        let m = rect(7, 5, 2, 5, 1, 4);
        assert_eq!(Extent::of(&m, 7, 0.5), Extent { area: 9, x0: 2, x1: 5, y0: 1, y1: 4 });
        assert_eq!(Extent::of(&m, 7, 0.95).area, 0);
    }

    #[test]
    fn a_part_inside_a_whole_repeats_it_and_neighbours_do_not() {
        let (w, h) = (20, 12);
        let whole = rect(w, h, 2, 12, 2, 10); // 80 px
        let part = rect(w, h, 2, 6, 2, 10); // 32 px inside the whole: IoU 0.4, all of the smaller inside
        let neighbour = rect(w, h, 10, 18, 2, 10); // 64 px, 16 inside the whole (25 % of the smaller)
        let empty = rect(w, h, 0, 0, 0, 0);
        let masks: Vec<&[f32]> = vec![&whole, &part, &neighbour, &empty, &whole];
        assert_eq!(repeated(&masks, w, 0.5, 0.6), vec![false, true, false, false, true]);
        // A part scored above the whole keeps the part and drops the whole.
        assert_eq!(repeated(&[&part, &whole], w, 0.5, 0.6), vec![false, true]);
        // Dropped masks are not compared with: only kept ones.
        let right_half = rect(w, h, 7, 12, 2, 10);
        assert_eq!(repeated(&[&part, &whole, &right_half], w, 0.5, 0.6), vec![false, true, false]);
        // The overlap must exceed the fraction: 25 % of the neighbour is not enough at 0.25.
        assert_eq!(repeated(&[&whole, &neighbour], w, 0.5, 0.25), vec![false, false]);
        assert_eq!(repeated(&[&whole, &neighbour], w, 0.5, 0.24), vec![false, true]);
    }
}
