//! The support plane: RANSAC on the back-projected points of a pixel grid, the table above the
//! floor preferred to the floor and to the wall an upright camera faces, its support region, and
//! each pixel's height above it ([`Relief`]).

use super::regions::{convex_hull, largest_component};
use crate::camera::{Extrinsic, Intrinsics};
use crate::core::seeded::Uniform;
use crate::frame::has_depth;
use nalgebra::{Matrix3, Point3, Vector3};

/// Grid step of the plane fit, pixels.
const STRIDE: usize = 4;
/// RANSAC hypotheses per plane.
const ITERATIONS: usize = 300;
/// A second plane must hold this fraction of the grid points with depth to become the support.
const MIN_SECOND_FRACTION: f64 = 0.08;
/// A parallel plane nearer the camera is a table above the floor only when it is this much
/// nearer (metres): tables stand 0.45 - 0.8 m tall, the tops of objects in a pile lie closer.
const MIN_LEVEL_GAP_M: f64 = 0.25;
/// Planes within this angle are parallel (degrees).
const PARALLEL_DEG: f64 = 12.0;
/// With a hand-eye transform, a support plane's normal lies within this angle of robot +z.
const UPRIGHT_DEG: f64 = 30.0;
/// Without one, a plane whose normal (towards the camera) points down the image (+y) by more than
/// this angle is the wall an upright camera faces, seen from above; it is the support only when
/// no other plane holds `MIN_SECOND_FRACTION` of the points (a camera upside down).
const FACING_DOWN_DEG: f64 = 10.0;

/// A frame's depth seen against its support plane, each pixel's height above it computed once:
/// what the depth objects and the cascade's grasp centres both read.
pub struct Relief<'a> {
    /// The raw depth, metres (`width * height`; holes kept).
    pub depth: &'a [f32],
    /// Frame width, pixels.
    pub width: usize,
    /// The camera.
    pub intr: &'a Intrinsics,
    /// The support plane.
    pub plane: &'a SupportPlane,
    /// Per pixel, its height above the plane, metres; NaN at holes ([`SupportPlane::heights`]).
    pub heights: Vec<f64>,
}

impl<'a> Relief<'a> {
    /// The heights of `depth` (metres, `width` wide, seen by `intr`) above `plane`.
    pub fn new(depth: &'a [f32], width: usize, intr: &'a Intrinsics, plane: &'a SupportPlane) -> Self {
        Relief { depth, width, intr, plane, heights: plane.heights(depth, width, intr) }
    }

    /// Per pixel: whether it rises more than `min_height` metres above the plane; holes (a dark
    /// or shiny surface) count as raised.
    pub fn raised(&self, min_height: f64) -> Vec<bool> {
        self.heights.iter().map(|&h| h.is_nan() || h > min_height).collect()
    }
}

/// A plane `normal · p + offset = 0` in camera coordinates, the normal towards the camera (so
/// `height(p) > 0` on the camera's side), and the support region in the image.
#[derive(Clone, Debug, PartialEq)]
pub struct SupportPlane {
    /// Unit normal, pointing to the camera's side.
    pub normal: Vector3<f64>,
    /// Offset: the camera's height above the plane.
    pub offset: f64,
    /// Convex hull of the largest connected patch of plane points, image (x, y), counter-clockwise.
    pub hull: Vec<[f64; 2]>,
    /// Grid points with depth, and of those on the plane (for reports).
    pub points: (usize, usize),
}

impl SupportPlane {
    /// Signed height of camera-frame point `p` above the plane, metres.
    pub fn height(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) + self.offset
    }

    /// Per pixel of a depth map (metres, `width` wide): its height above the plane, metres; NaN
    /// at holes (0 / NaN / infinite depth).
    pub fn heights(&self, depth: &[f32], width: usize, intr: &Intrinsics) -> Vec<f64> {
        depth
            .iter()
            .enumerate()
            .map(|(i, &d)| {
                if has_depth(d) {
                    self.height(&intr.deproject((i % width) as f64, (i / width) as f64, d as f64))
                } else {
                    f64::NAN
                }
            })
            .collect()
    }

    /// Whether image point (x, y) lies inside the support region or within `margin` pixels of it.
    pub fn in_region(&self, x: f64, y: f64, margin: f64) -> bool {
        let n = self.hull.len();
        n >= 3
            && (0..n).all(|i| {
                let (a, b) = (self.hull[i], self.hull[(i + 1) % n]);
                let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
                let len = ex.hypot(ey);
                // Counter-clockwise on screen (y down): the inside lies to the right of each
                // edge in x-right / y-down terms, at this signed distance.
                len == 0.0 || (ey * (x - a[0]) - ex * (y - a[1])) / len >= -margin
            })
    }

    /// Fits the support plane of a depth map (metres, 0 / NaN = hole; `width * height`), or None
    /// when the depth holds no plane. With a non-identity `extrinsic`, only planes whose normal
    /// lies within 30 degrees of robot +z are considered; without one, a plane whose normal points
    /// down the image by more than 10 degrees (a wall facing the camera) gives way to the largest
    /// other plane that holds 8 % of the points. The support is that plane, or a parallel one at
    /// least 0.25 m nearer the camera that holds 8 % of them (a table above the floor).
    pub fn fit(
        depth: &[f32],
        width: usize,
        height: usize,
        intr: &Intrinsics,
        tolerance: f64,
        extrinsic: &Extrinsic,
    ) -> Option<SupportPlane> {
        let (gw, gh) = (width.div_ceil(STRIDE), height.div_ceil(STRIDE));
        let mut grid: Vec<Option<Point3<f64>>> = vec![None; gw * gh];
        for gy in 0..gh {
            for gx in 0..gw {
                let (x, y) = (gx * STRIDE, gy * STRIDE);
                let d = depth[y * width + x];
                if has_depth(d) {
                    grid[gy * gw + gx] = Some(intr.deproject(x as f64, y as f64, d as f64));
                }
            }
        }
        let points: Vec<(usize, Point3<f64>)> =
            grid.iter().enumerate().filter_map(|(i, p)| p.map(|p| (i, p))).collect();
        if points.len() < 100 {
            return None;
        }
        let up = (!extrinsic.is_identity()).then(|| extrinsic.0.inverse().rotation * Vector3::z());
        let upright = |n: &Vector3<f64>| up.is_none_or(|u| n.dot(&u) >= UPRIGHT_DEG.to_radians().cos());
        let mut first = ransac(&points, tolerance, 1, None, &upright)?;
        let facing_down = |n: &Vector3<f64>| n.y > FACING_DOWN_DEG.to_radians().sin();
        if up.is_none() && facing_down(&first.normal) {
            // The wall an upright camera faces: the largest plane whose normal does not point
            // down the image is the first instead, where one holds 8 % of the points (a camera
            // upside down keeps its table).
            let other = ransac(&points, tolerance, 3, None, &|n: &Vector3<f64>| !facing_down(n));
            if let Some(o) =
                other.filter(|o| o.inliers(&points, tolerance) as f64 >= MIN_SECOND_FRACTION * points.len() as f64)
            {
                first = o;
            }
        }
        let rest: Vec<(usize, Point3<f64>)> =
            points.iter().filter(|(_, p)| first.distance(p) > tolerance).copied().collect();
        let mut support = first;
        // A table above the floor: the best plane parallel to the first (walls and the sides of
        // furniture, which may hold more points, are not candidates).
        let parallel = |n: &Vector3<f64>| upright(n) && n.dot(&first.normal).abs() >= PARALLEL_DEG.to_radians().cos();
        if let Some(second) = ransac(&rest, tolerance, 2, Some(first.normal), &parallel) {
            if second.inliers(&rest, tolerance) as f64 >= MIN_SECOND_FRACTION * points.len() as f64
                && second.offset < first.offset - MIN_LEVEL_GAP_M
            {
                support = second;
            }
        }
        let on: Vec<bool> = grid.iter().map(|p| p.is_some_and(|p| support.distance(&p) <= tolerance)).collect();
        let patch = largest_component(&on, gw, gh);
        let corners: Vec<[f64; 2]> =
            patch.iter().map(|&i| [((i % gw) * STRIDE) as f64, ((i / gw) * STRIDE) as f64]).collect();
        Some(SupportPlane {
            normal: support.normal,
            offset: support.offset,
            hull: convex_hull(corners),
            points: (points.len(), on.iter().filter(|&&v| v).count()),
        })
    }
}

/// A plane hypothesis: unit normal towards the camera and offset.
#[derive(Clone, Copy, Debug)]
struct Plane {
    normal: Vector3<f64>,
    offset: f64,
}

impl Plane {
    fn distance(&self, p: &Point3<f64>) -> f64 {
        (self.normal.dot(&p.coords) + self.offset).abs()
    }

    /// How many of `points` lie within `tolerance` of the plane.
    fn inliers(&self, points: &[(usize, Point3<f64>)], tolerance: f64) -> usize {
        points.iter().filter(|(_, p)| self.distance(p) <= tolerance).count()
    }

    /// The plane through three points, or None when they are (nearly) collinear.
    fn through(a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>) -> Option<Plane> {
        let n = (b - a).cross(&(c - a));
        let len = n.norm();
        (len > 1e-9).then(|| Plane::facing_camera(n / len, a))
    }

    /// The plane of unit normal `n` through `p`, the normal turned to the camera's side.
    fn facing_camera(n: Vector3<f64>, p: &Point3<f64>) -> Plane {
        let offset = -n.dot(&p.coords);
        if offset < 0.0 {
            Plane { normal: -n, offset: -offset }
        } else {
            Plane { normal: n, offset }
        }
    }

    /// The least-squares plane of `pts` (the smallest principal axis through their centroid).
    fn least_squares(pts: &[Point3<f64>]) -> Option<Plane> {
        let c = pts.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / pts.len() as f64;
        let cov = pts.iter().fold(Matrix3::zeros(), |s, p| s + (p.coords - c) * (p.coords - c).transpose());
        let eig = cov.symmetric_eigen();
        let k = eig.eigenvalues.imin();
        let n = eig.eigenvectors.column(k).into_owned();
        n.iter().all(|v| v.is_finite()).then(|| Plane::facing_camera(n.normalize(), &Point3::from(c)))
    }
}

/// The plane with the most points within `tolerance` (deterministic hypotheses from `seed`:
/// through three points, or of normal `normal` through one), refined by least squares on its
/// inliers; only `upright` normals count.
fn ransac(
    points: &[(usize, Point3<f64>)],
    tolerance: f64,
    seed: u64,
    normal: Option<Vector3<f64>>,
    upright: &dyn Fn(&Vector3<f64>) -> bool,
) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let mut rng = Uniform::new(seed);
    let mut pick = || (((rng.next(1.0) + 1.0) / 2.0 * points.len() as f32) as usize).min(points.len() - 1);
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..ITERATIONS {
        let hypothesis = match normal {
            Some(n) => Some(Plane::facing_camera(n, &points[pick()].1)),
            None => {
                let (a, b, c) = (pick(), pick(), pick());
                Plane::through(&points[a].1, &points[b].1, &points[c].1)
            }
        };
        let Some(pl) = hypothesis else { continue };
        if !upright(&pl.normal) {
            continue;
        }
        let n = pl.inliers(points, tolerance);
        if best.is_none_or(|(m, _)| n > m) {
            best = Some((n, pl));
        }
    }
    let (_, mut plane) = best?;
    for _ in 0..2 {
        let inliers: Vec<Point3<f64>> =
            points.iter().filter(|(_, p)| plane.distance(p) <= tolerance).map(|(_, p)| *p).collect();
        match Plane::least_squares(&inliers) {
            Some(refined) if inliers.len() >= 3 && upright(&refined.normal) => plane = refined,
            _ => break,
        }
    }
    Some(plane)
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{plane_of, scene};
    use super::*;

    /// Raised: the box on the table and the depth holes; not the table, nor the floor below it.
    #[test]
    fn raised_pixels_are_the_objects_and_the_holes() {
        let (mut d, intr, w, h) = scene();
        d[60 * w + 50] = 0.0;
        d[61 * w + 50] = f32::NAN;
        let plane = plane_of(&d, w, h, &intr);
        let relief = Relief::new(&d, w, &intr, &plane);
        let raised = relief.raised(0.012);
        let expect = |x: usize, y: usize| {
            (70..90).contains(&x) && (50..70).contains(&y) || (x, y) == (50, 60) || (x, y) == (50, 61)
        };
        for y in 0..h {
            for x in 0..w {
                assert_eq!(raised[y * w + x], expect(x, y), "pixel ({x}, {y}), depth {}", d[y * w + x]);
            }
        }
        // The 5 cm box is raised at 4 cm, not at 6 cm.
        assert!(!relief.raised(0.06)[60 * w + 80] && relief.raised(0.04)[60 * w + 80]);
    }

    /// An upright 160 x 120 camera 1.4 m above the floor, pitched 40 degrees down, facing a wall
    /// 1.6 m ahead, with a table top 0.75 m tall before it: wall 8256 pixels, floor 7008, table
    /// 3936.
    #[test]
    fn the_table_is_the_support_not_the_wall_the_camera_faces() {
        let (w, h) = (160, 120);
        let intr = Intrinsics { fx: 120.0, fy: 120.0, cx: 79.5, cy: 59.5, width: w, height: h };
        let a = 40f64.to_radians();
        let up = Vector3::new(0.0, -a.cos(), -a.sin());
        let ahead = Vector3::new(0.0, -a.sin(), a.cos());
        let mut d = vec![0f32; w * h];
        let mut counts = [0usize; 3];
        for (i, v) in d.iter_mut().enumerate() {
            let r = Vector3::new(((i % w) as f64 - 79.5) / 120.0, ((i / w) as f64 - 59.5) / 120.0, 1.0);
            let mut hits = vec![(1.6 / r.dot(&ahead), 0)];
            if r.dot(&up) < 0.0 {
                hits.push((-1.4 / r.dot(&up), 1));
                let t = -0.65 / r.dot(&up);
                let p = r * t;
                if p.x.abs() < 0.35 && (0.5..1.1).contains(&p.dot(&ahead)) {
                    hits.push((t, 2));
                }
            }
            let (t, k) = hits.into_iter().filter(|(t, _)| *t > 0.0).min_by(|a, b| a.0.total_cmp(&b.0)).expect("a hit");
            *v = t as f32;
            counts[k] += 1;
        }
        assert_eq!(counts, [8256, 7008, 3936], "wall, floor, table pixels");
        let plane = plane_of(&d, w, h, &intr);
        assert!((plane.offset - 0.65).abs() < 1e-3 && plane.normal.dot(&up) > 0.9999, "{plane:?}");
        // The camera turned upside down over the floor alone: the floor is still the support.
        let up = Vector3::new(0.0, a.cos(), -a.sin());
        let d: Vec<f32> = (0..w * h)
            .map(|i| {
                let r = Vector3::new(((i % w) as f64 - 79.5) / 120.0, ((i / w) as f64 - 59.5) / 120.0, 1.0);
                if r.dot(&up) < 0.0 {
                    (-1.4 / r.dot(&up)) as f32
                } else {
                    0.0
                }
            })
            .collect();
        let plane = plane_of(&d, w, h, &intr);
        assert!((plane.offset - 1.4).abs() < 1e-3 && plane.normal.dot(&up) > 0.9999, "{plane:?}");
    }

    #[test]
    fn hull_of_a_square() {
        let pts = vec![[0.0, 0.0], [2.0, 0.0], [1.0, 1.0], [2.0, 2.0], [0.0, 2.0], [1.0, 0.0]];
        let hull = convex_hull(pts);
        assert_eq!(hull.len(), 4, "{hull:?}");
        let sp = SupportPlane { normal: Vector3::z(), offset: 1.0, hull, points: (0, 0) };
        assert!(
            sp.in_region(1.0, 1.0, 0.0)
                && sp.in_region(2.0, 1.0, 0.0)
                && !sp.in_region(2.5, 1.0, 0.0)
                && sp.in_region(2.5, 1.0, 0.6)
        );
    }
}
