//! Host-side detection arithmetic, exactly as torchvision computes it in f32: anchors, box
//! coding, clipping, small-box removal, NMS (plain and batched), FPN level mapping, and pasting
//! masks into the image.

/// A box `[x1, y1, x2, y2]`.
pub type Box4 = [f32; 4];

/// torchvision `BoxCoder.decode_single` with `weights` (wx, wy, ww, wh) and the default clip
/// of `ln(1000 / 16)` on the size deltas.
pub fn decode(delta: &[f32], anchor: &Box4, weights: (f32, f32, f32, f32)) -> Box4 {
    let clip = (1000.0f64 / 16.0).ln() as f32;
    let w = anchor[2] - anchor[0];
    let h = anchor[3] - anchor[1];
    let cx = anchor[0] + 0.5 * w;
    let cy = anchor[1] + 0.5 * h;
    let dx = delta[0] / weights.0;
    let dy = delta[1] / weights.1;
    let dw = (delta[2] / weights.2).min(clip);
    let dh = (delta[3] / weights.3).min(clip);
    let pcx = dx * w + cx;
    let pcy = dy * h + cy;
    let pw = dw.exp() * w;
    let ph = dh.exp() * h;
    let (hw, hh) = (0.5 * pw, 0.5 * ph);
    [pcx - hw, pcy - hh, pcx + hw, pcy + hh]
}

/// `clip_boxes_to_image` for an image of `h` rows and `w` columns.
pub fn clip(b: &Box4, h: f32, w: f32) -> Box4 {
    [b[0].clamp(0.0, w), b[1].clamp(0.0, h), b[2].clamp(0.0, w), b[3].clamp(0.0, h)]
}

/// `remove_small_boxes`: whether both sides are at least `min_size`.
pub fn big_enough(b: &Box4, min_size: f32) -> bool {
    b[2] - b[0] >= min_size && b[3] - b[1] >= min_size
}

/// Box area (torchvision: no +1).
pub fn area(b: &Box4) -> f32 {
    (b[2] - b[0]) * (b[3] - b[1])
}

/// Intersection over union of two boxes.
pub fn iou(a: &Box4, b: &Box4) -> f32 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = w * h;
    inter / (area(a) + area(b) - inter)
}

/// torchvision `nms`: indices kept, by descending score (stable for ties); a box is suppressed
/// by a kept one when their IoU exceeds `thresh`.
pub fn nms(boxes: &[Box4], scores: &[f32], thresh: f32) -> Vec<usize> {
    let mut order: Vec<usize> = (0..boxes.len()).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    let mut suppressed = vec![false; boxes.len()];
    let mut keep = Vec::new();
    for (n, &i) in order.iter().enumerate() {
        if suppressed[i] {
            continue;
        }
        keep.push(i);
        for &j in &order[n + 1..] {
            if !suppressed[j] && iou(&boxes[i], &boxes[j]) > thresh {
                suppressed[j] = true;
            }
        }
    }
    keep
}

/// torchvision `batched_nms`: NMS within each `groups` value, result by descending score. Like
/// torchvision it offsets boxes per group (the coordinate trick) for up to 1000 boxes and runs
/// per-group NMS above that, so that float rounding matches.
pub fn batched_nms(boxes: &[Box4], scores: &[f32], groups: &[usize], thresh: f32) -> Vec<usize> {
    if boxes.is_empty() {
        return Vec::new();
    }
    if boxes.len() * 4 > 4000 {
        let mut keep_mask = vec![false; boxes.len()];
        let max_group = groups.iter().cloned().max().unwrap_or(0);
        for g in 0..=max_group {
            let idx: Vec<usize> = (0..boxes.len()).filter(|&i| groups[i] == g).collect();
            let sub_b: Vec<Box4> = idx.iter().map(|&i| boxes[i]).collect();
            let sub_s: Vec<f32> = idx.iter().map(|&i| scores[i]).collect();
            for k in nms(&sub_b, &sub_s, thresh) {
                keep_mask[idx[k]] = true;
            }
        }
        let mut keep: Vec<usize> = (0..boxes.len()).filter(|&i| keep_mask[i]).collect();
        keep.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
        return keep;
    }
    let max = boxes.iter().flat_map(|b| b.iter().cloned()).fold(f32::NEG_INFINITY, f32::max);
    let shifted: Vec<Box4> = boxes
        .iter()
        .zip(groups)
        .map(|(b, &g)| {
            let o = g as f32 * (max + 1.0);
            [b[0] + o, b[1] + o, b[2] + o, b[3] + o]
        })
        .collect();
    nms(&shifted, scores, thresh)
}

/// torchvision `AnchorGenerator` cell anchors for one size and the aspect ratios.
pub fn cell_anchors(size: f32, ratios: &[f32]) -> Vec<Box4> {
    ratios
        .iter()
        .map(|&r| {
            let hr = r.sqrt();
            let wr = 1.0 / hr;
            let (ws, hs) = (wr * size, hr * size);
            [(-ws / 2.0).round(), (-hs / 2.0).round(), (ws / 2.0).round(), (hs / 2.0).round()]
        })
        .collect()
}

/// All anchors of one level, location-major (row, column) then cell anchor, as torchvision
/// orders them; `stride` = padded image size // feature size per axis.
pub fn grid_anchors(cells: &[Box4], grid: (usize, usize), stride: (usize, usize)) -> Vec<Box4> {
    let mut out = Vec::with_capacity(grid.0 * grid.1 * cells.len());
    for y in 0..grid.0 {
        for x in 0..grid.1 {
            let (sx, sy) = ((x * stride.1) as f32, (y * stride.0) as f32);
            for c in cells {
                out.push([c[0] + sx, c[1] + sy, c[2] + sx, c[3] + sy]);
            }
        }
    }
    out
}

/// torchvision `LevelMapper` (canonical scale 224, level 4, eps 1e-6): the FPN level index
/// (0 for `k_min`) of a box.
pub fn roi_level(b: &Box4, k_min: i32, k_max: i32) -> usize {
    let s = area(b).sqrt();
    let lvl = (4.0 + (s / 224.0).log2() + 1e-6).floor() as i32;
    (lvl.clamp(k_min, k_max) - k_min) as usize
}

/// One mask pasted into the image as torchvision's `paste_masks_in_image` does it: the `m x m`
/// map padded by one, its box expanded to match and truncated to integers, bilinear-resized to
/// the box. [`PastedMask::at`] evaluates one image pixel without building the image.
pub struct PastedMask {
    padded: Vec<f32>,
    pm: usize,
    bx: [i64; 4],
    scale: (f32, f32),
    size: (usize, usize),
}

impl PastedMask {
    /// The paste of `mask` (`m x m`) at box `b` (image pixels) into an `h x w` image.
    pub fn new(mask: &[f32], m: usize, b: &Box4, h: usize, w: usize) -> Self {
        let pm = m + 2;
        let mut padded = vec![0.0f32; pm * pm];
        for y in 0..m {
            padded[(y + 1) * pm + 1..(y + 1) * pm + 1 + m].copy_from_slice(&mask[y * m..(y + 1) * m]);
        }
        let bx = expanded_box(b, m);
        let bw = (bx[2] - bx[0] + 1).max(1) as usize;
        let bh = (bx[3] - bx[1] + 1).max(1) as usize;
        PastedMask { padded, pm, bx, scale: (pm as f32 / bh as f32, pm as f32 / bw as f32), size: (h, w) }
    }

    /// The image columns and rows of the box that lie inside the image.
    fn extent(&self) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let (h, w) = (self.size.0 as i64, self.size.1 as i64);
        let span = |lo: i64, hi: i64, n: i64| lo.clamp(0, n) as usize..(hi + 1).clamp(0, n).max(lo.clamp(0, n)) as usize;
        (span(self.bx[0], self.bx[2], w), span(self.bx[1], self.bx[3], h))
    }

    /// The bilinear taps of image column `x` (inside the box).
    fn x_taps(&self, x: usize) -> (usize, usize, f32) {
        crate::backend::cpu::bilinear_taps((x as i64 - self.bx[0]) as usize, self.scale.1, self.pm)
    }

    /// The bilinear taps of image row `y` (inside the box).
    fn y_taps(&self, y: usize) -> (usize, usize, f32) {
        crate::backend::cpu::bilinear_taps((y as i64 - self.bx[1]) as usize, self.scale.0, self.pm)
    }

    /// The padded map sampled at row taps `(ya, yb, ly)` and column taps `(xa, xb, lx)`.
    #[inline]
    fn sample(&self, (ya, yb, ly): (usize, usize, f32), (xa, xb, lx): (usize, usize, f32)) -> f32 {
        let (p, pm) = (&self.padded, self.pm);
        (1.0 - ly) * ((1.0 - lx) * p[ya * pm + xa] + lx * p[ya * pm + xb]) + ly * ((1.0 - lx) * p[yb * pm + xa] + lx * p[yb * pm + xb])
    }

    /// The pasted probability at image pixel (x, y) (0 outside the box or the image).
    pub fn at(&self, x: usize, y: usize) -> f32 {
        let (xs, ys) = self.extent();
        if !xs.contains(&x) || !ys.contains(&y) {
            return 0.0;
        }
        self.sample(self.y_taps(y), self.x_taps(x))
    }

    /// Writes the paste into `out` (`h x w`, row-major) inside the box, leaving the rest as it is;
    /// the column taps are computed once per column.
    pub fn paste_into(&self, out: &mut [f32]) {
        let (xs, ys) = self.extent();
        let w = self.size.1;
        let taps: Vec<_> = xs.clone().map(|x| self.x_taps(x)).collect();
        for y in ys {
            let ty = self.y_taps(y);
            for (o, &tx) in out[y * w + xs.start..y * w + xs.end].iter_mut().zip(&taps) {
                *o = self.sample(ty, tx);
            }
        }
    }
}

/// torchvision's `expand_boxes` by (m + 2) / m then `.to(int64)` (truncation toward zero).
pub fn expanded_box(b: &Box4, m: usize) -> [i64; 4] {
    let scale = (m + 2) as f32 / m as f32;
    let (wh, hh) = ((b[2] - b[0]) * 0.5 * scale, (b[3] - b[1]) * 0.5 * scale);
    let (xc, yc) = ((b[2] + b[0]) * 0.5, (b[3] + b[1]) * 0.5);
    [(xc - wh) as i64, (yc - hh) as i64, (xc + wh) as i64, (yc + hh) as i64]
}

/// torchvision `paste_masks_in_image` for one `m x m` mask probability map and its box (image
/// pixels): the image-sized probabilities.
pub fn paste_mask(mask: &[f32], m: usize, b: &Box4, h: usize, w: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; h * w];
    PastedMask::new(mask, m, b, h, w).paste_into(&mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The row-by-row paste equals the per-pixel sampler everywhere, for boxes inside, across
    /// the edges of and outside the image.
    #[test]
    fn paste_equals_the_per_pixel_sampler() {
        let m = 5;
        let mask: Vec<f32> = (0..m * m).map(|i| (i as f32 * 0.37).sin().abs()).collect();
        let (h, w) = (17, 23);
        for b in [[3.0, 2.0, 12.5, 9.0], [-4.0, -3.0, 6.0, 5.0], [15.0, 10.0, 30.0, 25.0], [30.0, 30.0, 40.0, 40.0], [2.0, 2.0, 2.5, 2.5]] {
            let pasted = paste_mask(&mask, m, &b, h, w);
            let p = PastedMask::new(&mask, m, &b, h, w);
            for y in 0..h {
                for x in 0..w {
                    assert_eq!(pasted[y * w + x].to_bits(), p.at(x, y).to_bits(), "box {b:?} at ({x}, {y})");
                }
            }
        }
    }

    #[test]
    fn nms_keeps_the_best_of_overlapping_boxes() {
        let boxes = [[0.0, 0.0, 10.0, 10.0], [1.0, 1.0, 11.0, 11.0], [20.0, 20.0, 30.0, 30.0]];
        assert_eq!(nms(&boxes, &[0.5, 0.9, 0.7], 0.5), vec![1, 2]);
        assert_eq!(batched_nms(&boxes, &[0.5, 0.9, 0.7], &[0, 1, 0], 0.5), vec![1, 2, 0]);
    }

    #[test]
    fn anchors_follow_torchvision() {
        // torchvision AnchorGenerator((32,), (0.5, 1.0, 2.0)).cell_anchors
        assert_eq!(cell_anchors(32.0, &[0.5, 1.0, 2.0]), vec![[-23.0, -11.0, 23.0, 11.0], [-16.0, -16.0, 16.0, 16.0], [-11.0, -23.0, 11.0, 23.0]]);
        let g = grid_anchors(&cell_anchors(32.0, &[1.0]), (2, 2), (4, 4));
        assert_eq!(g[3], [-12.0, -12.0, 20.0, 20.0]);
    }
}
