//! Evaluation metrics: the grasp rectangle metric (GR-ConvNet's: angle within 30 degrees and
//! rasterised-polygon IoU above 0.25) and mask AP50 / mean IoU for instance segmentation.

/// A grasp rectangle: centre (x, y), angle (GR-ConvNet's convention), length (opening width)
/// and width (jaw size), pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    /// Centre column.
    pub x: f32,
    /// Centre row.
    pub y: f32,
    /// Angle, radians.
    pub angle: f32,
    /// Opening width.
    pub length: f32,
    /// Jaw size.
    pub width: f32,
}

impl Rect {
    /// The four corners (x, y), as GR-ConvNet's `Grasp.as_gr`.
    pub fn corners(&self) -> [[f32; 2]; 4] {
        crate::grasp::ImageGrasp { x: self.x, y: self.y, angle: self.angle, width_open: self.length, width_close: 0.0, jaw: self.width, quality: 0.0 }.rectangle()
    }
}

/// Pixels (row, col) whose centres lie inside a convex polygon, as skimage's `draw.polygon`.
fn raster(poly: &[[f32; 2]; 4]) -> Vec<(i32, i32)> {
    let (mut x0, mut x1, mut y0, mut y1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    for p in poly {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    let inside = |x: f32, y: f32| {
        let mut sign = 0i32;
        for i in 0..4 {
            let (a, b) = (poly[i], poly[(i + 1) % 4]);
            let c = (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0]);
            let s = if c > 0.0 { 1 } else if c < 0.0 { -1 } else { 0 };
            if s != 0 {
                if sign != 0 && s != sign {
                    return false;
                }
                sign = s;
            }
        }
        true
    };
    let mut out = Vec::new();
    for r in y0.floor() as i32..=y1.ceil() as i32 {
        for c in x0.floor() as i32..=x1.ceil() as i32 {
            if inside(c as f32, r as f32) {
                out.push((r, c));
            }
        }
    }
    out
}

/// IoU of two rectangles' rasterised polygons.
pub fn rect_iou(a: &Rect, b: &Rect) -> f32 {
    let pa: std::collections::HashSet<(i32, i32)> = raster(&a.corners()).into_iter().collect();
    let pb: std::collections::HashSet<(i32, i32)> = raster(&b.corners()).into_iter().collect();
    let inter = pa.intersection(&pb).count();
    let union = pa.len() + pb.len() - inter;
    if union == 0 { 0.0 } else { inter as f32 / union as f32 }
}

/// Angle difference of two grasps, wrapped to [0, π/2] (a parallel gripper is symmetric).
pub fn angle_diff(a: f32, b: f32) -> f32 {
    let pi = std::f32::consts::PI;
    ((a - b + pi / 2.0).rem_euclid(pi) - pi / 2.0).abs()
}

/// The rectangle metric: correct when some ground truth is within 30 degrees and above 0.25 IoU.
pub fn grasp_correct(pred: &Rect, truth: &[Rect]) -> bool {
    truth.iter().any(|t| angle_diff(pred.angle, t.angle) < std::f32::consts::PI / 6.0 && rect_iou(pred, t) > 0.25)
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
    if u == 0 { 0.0 } else { i as f32 / u as f32 }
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
            if *ok { tp += 1 } else { fp += 1 }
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
        if self.best_ious.is_empty() { 0.0 } else { self.best_ious.iter().sum::<f32>() / self.best_ious.len() as f32 }
    }

    /// Ground-truth objects seen.
    pub fn objects(&self) -> usize {
        self.ground_truth
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rectangle_metric_by_hand() {
        let t = Rect { x: 50.0, y: 50.0, angle: 0.0, length: 40.0, width: 20.0 };
        assert!(grasp_correct(&t, &[t]));
        assert!((rect_iou(&t, &t) - 1.0).abs() < 1e-6);
        let rot = |deg: f32| Rect { angle: deg.to_radians(), ..t };
        assert!(angle_diff(rot(29.0).angle, 0.0) < std::f32::consts::PI / 6.0);
        assert!(!grasp_correct(&rot(31.0), &[t]), "31 degrees off is wrong");
        assert!((angle_diff(rot(179.0).angle, 0.0) - 1f32.to_radians()).abs() < 1e-5, "angles wrap at pi");
        // Shifted along the length: IoU = (40 - d) / (40 + d); 0.25 at d = 24.
        let shifted = |d: f32| Rect { x: 50.0 + d, ..t };
        assert!(rect_iou(&shifted(22.0), &t) > 0.25 && rect_iou(&shifted(26.0), &t) < 0.25);
    }

    #[test]
    fn ap_of_perfect_and_missing_predictions() {
        let a = vec![true, true, false, false];
        let b = vec![false, false, true, true];
        let mut m = MaskMetrics::default();
        m.add(&[(0.9, a.clone())], &[a.clone(), b.clone()]);
        assert!((m.ap50() - 0.5).abs() < 1e-6 && (m.mean_iou() - 0.5).abs() < 1e-6);
    }
}
