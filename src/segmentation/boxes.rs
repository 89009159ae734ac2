//! Box arithmetic exactly as torchvision computes it in f32: anchors, box coding, clipping,
//! small-box removal, NMS (plain and batched) and FPN level mapping.

use crate::core::Box4;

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nms_keeps_the_best_of_overlapping_boxes() {
        let boxes = [[0.0, 0.0, 10.0, 10.0], [1.0, 1.0, 11.0, 11.0], [20.0, 20.0, 30.0, 30.0]];
        assert_eq!(nms(&boxes, &[0.5, 0.9, 0.7], 0.5), vec![1, 2]);
        assert_eq!(batched_nms(&boxes, &[0.5, 0.9, 0.7], &[0, 1, 0], 0.5), vec![1, 2, 0]);
    }

    #[test]
    fn anchors_follow_torchvision() {
        // torchvision AnchorGenerator((32,), (0.5, 1.0, 2.0)).cell_anchors
        assert_eq!(
            cell_anchors(32.0, &[0.5, 1.0, 2.0]),
            vec![[-23.0, -11.0, 23.0, 11.0], [-16.0, -16.0, 16.0, 16.0], [-11.0, -23.0, 11.0, 23.0]]
        );
        let g = grid_anchors(&cell_anchors(32.0, &[1.0]), (2, 2), (4, 4));
        assert_eq!(g[3], [-12.0, -12.0, 20.0, 20.0]);
    }
}
