//! Grasp rectangles: GR-ConvNet's `Grasp` (centre, angle, length = opening, width = jaw) and
//! `GraspRectangle` (four corners, its angle and rasterised IoU), in f64 as there.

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

impl From<&super::ImageGrasp> for Rect {
    /// The rectangle of an image grasp (opening width as length, jaw size as width).
    fn from(g: &super::ImageGrasp) -> Self {
        Rect { x: g.x, y: g.y, angle: g.angle, length: g.width_open, width: g.jaw }
    }
}

/// A grasp rectangle as its four corners (x = column, y = row), in f64 like GR-ConvNet's
/// `GraspRectangle` (whose points are (row, col)); the first edge runs along the opening.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GraspPolygon {
    /// Corners (x, y) in order.
    pub points: [[f64; 2]; 4],
}

impl GraspPolygon {
    /// GR-ConvNet's `Grasp(center=(y, x), angle, length, width).as_gr` in f64.
    pub fn from_f64(x: f64, y: f64, angle: f64, length: f64, width: f64) -> Self {
        let (xo, yo) = (angle.cos(), angle.sin());
        let (l, w) = (length / 2.0, width / 2.0);
        let (y1, x1) = (y + l * yo, x - l * xo);
        let (y2, x2) = (y - l * yo, x + l * xo);
        GraspPolygon {
            points: [
                [x1 - w * yo, y1 - w * xo],
                [x2 - w * yo, y2 - w * xo],
                [x2 + w * yo, y2 + w * xo],
                [x1 + w * yo, y1 + w * xo],
            ],
        }
    }

    /// The polygon moved by (dx, dy).
    pub fn offset(&self, dx: f64, dy: f64) -> Self {
        GraspPolygon { points: self.points.map(|p| [p[0] + dx, p[1] + dy]) }
    }
}

impl From<&Rect> for GraspPolygon {
    /// GR-ConvNet's `Grasp.as_gr`, in f64.
    fn from(r: &Rect) -> Self {
        GraspPolygon::from_f64(r.x as f64, r.y as f64, r.angle as f64, r.length as f64, r.width as f64)
    }
}

impl GraspPolygon {
    /// GR-ConvNet's `GraspRectangle.angle`: the first edge's direction, image y up, wrapped to
    /// [-π/2, π/2).
    pub fn angle(&self) -> f64 {
        let [p0, p1, ..] = self.points;
        let (dx, dy) = (p1[0] - p0[0], p1[1] - p0[1]);
        wrap_half_turn((-dy).atan2(dx))
    }

    /// Pixels (row, col) inside or on the polygon, as skimage's `draw.polygon` (without a
    /// shape): rows and columns from max(0, min) to ceil(max), each pixel centre kept unless
    /// O'Rourke's crossing test (skimage's `point_in_polygon`: vertices within 1e-12, edges where
    /// left and right crossing parities differ) puts it outside.
    fn raster(&self) -> Vec<(i64, i64)> {
        let (xs, ys) = (self.points.map(|p| p[0]), self.points.map(|p| p[1]));
        let lo = |v: &[f64; 4]| v.iter().cloned().fold(f64::INFINITY, f64::min).max(0.0) as i64;
        let hi = |v: &[f64; 4]| v.iter().cloned().fold(f64::NEG_INFINITY, f64::max).ceil() as i64;
        let covered = |x: f64, y: f64| {
            const EPS: f64 = 1e-12;
            let (mut right, mut left) = (0u32, 0u32);
            let (mut x1, mut y1) = (xs[3] - x, ys[3] - y);
            for i in 0..4 {
                let (x0, y0) = (xs[i] - x, ys[i] - y);
                if x0.abs() < EPS && y0.abs() < EPS {
                    return true;
                }
                if (y0 > 0.0) != (y1 > 0.0) && (x0 * y1 - x1 * y0) / (y1 - y0) > 0.0 {
                    right += 1;
                }
                if (y0 < 0.0) != (y1 < 0.0) && (x0 * y1 - x1 * y0) / (y1 - y0) < 0.0 {
                    left += 1;
                }
                (x1, y1) = (x0, y0);
            }
            right % 2 == 1 || left % 2 == 1
        };
        let mut out = Vec::new();
        for r in lo(&ys)..=hi(&ys) {
            for c in lo(&xs)..=hi(&xs) {
                if covered(c as f64, r as f64) {
                    out.push((r, c));
                }
            }
        }
        out
    }

    /// GR-ConvNet's `GraspRectangle.iou`: 0 when the angles differ by more than `max_angle`
    /// (wrapped to π), else the IoU of the two rasterised polygons.
    pub fn iou(&self, other: &GraspPolygon, max_angle: f64) -> f64 {
        if wrap_half_turn(self.angle() - other.angle()).abs() > max_angle {
            return 0.0;
        }
        let a: std::collections::HashSet<(i64, i64)> = self.raster().into_iter().collect();
        let b: std::collections::HashSet<(i64, i64)> = other.raster().into_iter().collect();
        let inter = a.intersection(&b).count();
        let union = a.len() + b.len() - inter;
        if union == 0 {
            0.0
        } else {
            inter as f64 / union as f64
        }
    }
}

/// `(a + π/2) mod π - π/2` with Python's modulo (the result in [-π/2, π/2)).
fn wrap_half_turn(a: f64) -> f64 {
    use std::f64::consts::PI;
    (a + PI / 2.0).rem_euclid(PI) - PI / 2.0
}
