//! The workspace prior: the support surface (table top) fitted from the depth, and the test that
//! keeps a detection only when it is an object standing on it.
//!
//! The plane is found by RANSAC on the back-projected points of a pixel grid. Of the two largest
//! planes, a second one parallel to the first and at least 0.25 m nearer the camera wins (a table
//! top seen above the floor, not the tops of boxes in a pile); with a hand-eye transform, only planes facing the robot's +z are candidates. The
//! support region is the convex hull, in the image, of the largest connected patch of plane
//! points. A detection is dropped when fewer than half of its mask pixels with depth rise above
//! the plane (wood grain, shadows, printed patterns on the table, the floor below it), when the
//! foot of the object (its points dropped onto the plane) lies outside the support region
//! (chairs and people past the table's edge), or, with a user workspace mask (GraspNet's
//! `workspace_mask.png`), when fewer than half of its pixels lie inside that mask.

use crate::camera::{Extrinsic, Intrinsics};
use crate::core::sampling::four_neighbours;
use crate::core::seeded::Uniform;
use crate::frame::has_depth;
use nalgebra::{Matrix3, Point3, Vector3};

/// Settings of the workspace prior (on by default).
#[derive(Clone, Debug, PartialEq)]
pub struct WorkspacePrior {
    /// Whether detections are filtered at all.
    pub enabled: bool,
    /// RANSAC inlier distance to the plane, metres (a RealSense at 0.5 - 1.5 m: 5 - 10 mm).
    pub plane_tolerance_m: f64,
    /// Height above the plane from which a pixel belongs to an object, metres.
    pub min_height_m: f64,
    /// Fraction of a detection's mask pixels with depth that must rise above `min_height_m`.
    pub min_above_fraction: f64,
    /// Margin around the support region within which an object's foot still counts, pixels.
    pub region_margin_px: f64,
    /// A user workspace mask (`width * height`, true = workspace); None: the fitted region only.
    pub mask: Option<Vec<bool>>,
    /// Add the raised patches of the depth that no detection covers as objects.
    pub depth_objects: bool,
    /// Smallest such patch, pixels at 640 x 480 (scaled with the frame's area).
    pub min_object_px: f64,
    /// Put each grasp's centre on a pixel of its object that rises above the support (the table
    /// seen through a ring or a handle, or a mask's spill onto the table, holds nothing); an
    /// object with no such pixel in its mask keeps its whole mask.
    pub raised_grasp_centres: bool,
}

impl Default for WorkspacePrior {
    fn default() -> Self {
        WorkspacePrior {
            enabled: true,
            plane_tolerance_m: 0.008,
            min_height_m: 0.012,
            min_above_fraction: 0.5,
            region_margin_px: 12.0,
            mask: None,
            depth_objects: true,
            min_object_px: 400.0,
            raised_grasp_centres: true,
        }
    }
}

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
/// Neighbouring pixels belong to one raised patch when their depths differ by less (metres).
const DEPTH_STEP_M: f32 = 0.015;
/// A raised patch is already detected when the detections' masks cover this fraction of it.
const COVERED: f64 = 0.3;
/// A detection lying this much within a raised patch's box is a fragment of that patch's object.
const FRAGMENT_INSIDE: f64 = 0.8;
/// Largest share of its edge pixels along which an uncovered part of a detected object's core may
/// touch the detections and still be another object (chosen on the validation splits: of 0.15
/// and 0.3, 0.15 grasped the most objects net of second grasps).
const CONTACT_SHARE: f64 = 0.15;
/// Height above the support plane of an object's core (metres): objects touching at their
/// bases are apart above it.
const CORE_HEIGHT_M: f64 = 0.03;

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

/// The connected patches of the `n` cells that `member` holds, each as its cells, found by
/// flood fill from the lowest unvisited cell; `links(i)` gives the cells joined to cell `i`.
fn components<L: IntoIterator<Item = usize>>(
    n: usize,
    member: impl Fn(usize) -> bool,
    links: impl Fn(usize) -> L,
) -> Vec<Vec<usize>> {
    let mut seen = vec![false; n];
    let mut out = Vec::new();
    for start in 0..n {
        if !member(start) || seen[start] {
            continue;
        }
        seen[start] = true;
        let (mut patch, mut stack) = (Vec::new(), vec![start]);
        while let Some(i) = stack.pop() {
            patch.push(i);
            for j in links(i) {
                if member(j) && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        out.push(patch);
    }
    out
}

/// Indices of the largest 8-connected patch of `on` in a `w x h` grid (the first of equals).
fn largest_component(on: &[bool], w: usize, h: usize) -> Vec<usize> {
    let eight = |i: usize| {
        let (x, y) = ((i % w) as isize, (i / w) as isize);
        [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)]
            .into_iter()
            .map(move |(dx, dy)| (x + dx, y + dy))
            .filter(|&(nx, ny)| nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h)
            .map(|(nx, ny)| ny as usize * w + nx as usize)
    };
    components(on.len(), |i| on[i], eight)
        .into_iter()
        .fold(Vec::new(), |best, p| if p.len() > best.len() { p } else { best })
}

/// How many of the pixels `px` have their centres inside the box `[x1, y1, x2, y2]` (pixel edges).
fn inside_box(px: &[usize], b: &[f32; 4], width: usize) -> usize {
    px.iter()
        .filter(|&&i| {
            let (x, y) = ((i % width) as f32 + 0.5, (i / width) as f32 + 0.5);
            (b[0]..b[2]).contains(&x) && (b[1]..b[3]).contains(&y)
        })
        .count()
}

/// The box `[x1, y1, x2, y2]` of the pixels `px` of a `width`-wide image in pixel edges, as the
/// segmentation's boxes (the last row and column end one further), None when there are none.
fn bounds(px: &[usize], width: usize) -> Option<[f32; 4]> {
    let (xs, ys) = (px.iter().map(|&i| i % width), px.iter().map(|&i| i / width));
    let [x1, y1, x2, y2] = [xs.clone().min()?, ys.clone().min()?, xs.max()?, ys.max()?];
    Some([x1 as f32, y1 as f32, (x2 + 1) as f32, (y2 + 1) as f32])
}

/// The convex hull of `pts` (Andrew's monotone chain), counter-clockwise in a y-down image.
fn convex_hull(mut pts: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> =
            if pass == 0 { Box::new(pts.iter()) } else { Box::new(pts.iter().rev()) };
        for &p in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) >= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Why the workspace prior dropped a detection.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// An object on the support surface: kept.
    Object,
    /// Too few of its pixels rise above the support plane (texture, shadow, the floor).
    Flat,
    /// Its foot lies outside the support region (furniture, people past the table).
    OffSupport,
    /// Mostly outside the user's workspace mask.
    OutsideMask,
}

impl WorkspacePrior {
    /// Judges one detection's mask (`width * height`, true = object) against the support plane
    /// (None: no plane was found, only the user mask applies) on the raw depth (holes kept).
    pub fn judge(
        &self,
        mask: &[bool],
        depth: &[f32],
        width: usize,
        intr: &Intrinsics,
        plane: Option<&SupportPlane>,
    ) -> Verdict {
        let area = mask.iter().filter(|&&m| m).count();
        if let Some(ws) = &self.mask {
            let inside = mask.iter().zip(ws).filter(|&(&m, &w)| m && w).count();
            if (inside as f64) < 0.5 * area as f64 {
                return Verdict::OutsideMask;
            }
        }
        let Some(plane) = plane else { return Verdict::Object };
        let (mut valid, mut above) = (0usize, Vec::new());
        for (i, _) in mask.iter().enumerate().filter(|(_, &m)| m) {
            let d = depth[i];
            if has_depth(d) {
                valid += 1;
                let p = intr.deproject((i % width) as f64, (i / width) as f64, d as f64);
                if plane.height(&p) > self.min_height_m {
                    above.push(p);
                }
            }
        }
        if valid == 0 {
            // No depth to judge by (a dark or shiny object the camera cannot see): kept.
            return Verdict::Object;
        }
        if (above.len() as f64) < self.min_above_fraction * valid as f64 {
            return Verdict::Flat;
        }
        // The foot: the mean of the raised points dropped onto the plane, back into the image.
        let mean = above.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / above.len() as f64;
        let foot = mean - plane.normal * (plane.normal.dot(&mean) + plane.offset);
        if foot.z <= 0.0 {
            return Verdict::OffSupport;
        }
        let (x, y) = (intr.fx * foot.x / foot.z + intr.cx, intr.fy * foot.y / foot.z + intr.cy);
        if plane.in_region(x, y, self.region_margin_px) {
            Verdict::Object
        } else {
            Verdict::OffSupport
        }
    }
}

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
    /// `CONTACT_SHARE` of their edge (another object touching the detected one), which are cores
    /// of their own. The other cores grow over the raised pixels the detections do not cover
    /// (breadth first, all at once), and raised patches that no core reaches (flat objects) are
    /// objects of their own unless covered likewise. Objects of `min_area` pixels up to a quarter
    /// of the frame that the prior would keep ([`WorkspacePrior::judge`]) are returned, but for
    /// the rest of a detected object whose mask covers it only in part (a detection lying 80 %
    /// within the patch's box while half of the patch lies within the detection's box).
    pub fn uncovered_objects(
        &self,
        relief: &Relief,
        detections: &[(Vec<bool>, [f32; 4])],
        min_area: usize,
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
        // mask covers in part).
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
            if contact as f64 <= CONTACT_SHARE * edge as f64 {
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
    use super::*;

    /// A 160 x 120 camera looking straight down at a table 1 m away that covers the middle
    /// (columns 40..120), a floor 1.7 m away around it, and a 5 cm tall box on the table.
    fn scene() -> (Vec<f32>, Intrinsics, usize, usize) {
        let (w, h) = (160, 120);
        let intr = Intrinsics { fx: 150.0, fy: 150.0, cx: 79.5, cy: 59.5, width: w, height: h };
        let mut d = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                d[y * w + x] = if (40..120).contains(&x) { 1.0 } else { 1.7 };
                if (70..90).contains(&x) && (50..70).contains(&y) {
                    d[y * w + x] = 0.95;
                }
            }
        }
        (d, intr, w, h)
    }

    /// Sets the depth of columns `xs`, rows `ys` to `z`.
    fn raise(d: &mut [f32], w: usize, xs: std::ops::Range<usize>, ys: std::ops::Range<usize>, z: f32) {
        for y in ys {
            d[y * w + xs.start..y * w + xs.end].fill(z);
        }
    }

    fn rect_mask(w: usize, h: usize, xs: std::ops::Range<usize>, ys: std::ops::Range<usize>) -> Vec<bool> {
        (0..w * h).map(|i| xs.contains(&(i % w)) && ys.contains(&(i / w))).collect()
    }

    /// Raised: the box on the table and the depth holes; not the table, nor the floor below it.
    #[test]
    fn raised_pixels_are_the_objects_and_the_holes() {
        let (mut d, intr, w, h) = scene();
        d[60 * w + 50] = 0.0;
        d[61 * w + 50] = f32::NAN;
        let plane = SupportPlane::fit(&d, w, h, &intr, 0.008, &Extrinsic::default()).expect("a plane");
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
        let plane = SupportPlane::fit(&d, w, h, &intr, 0.008, &Extrinsic::default()).expect("a plane");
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
        let plane = SupportPlane::fit(&d, w, h, &intr, 0.008, &Extrinsic::default()).expect("a plane");
        assert!((plane.offset - 1.4).abs() < 1e-3 && plane.normal.dot(&up) > 0.9999, "{plane:?}");
    }

    #[test]
    fn the_table_above_the_floor_is_the_support() {
        let (d, intr, w, h) = scene();
        // The floor holds more points than the table: the nearer parallel plane still wins.
        let plane = SupportPlane::fit(&d, w, h, &intr, 0.008, &Extrinsic::default()).expect("a plane");
        assert!((plane.offset - 1.0).abs() < 1e-6 && (plane.normal.z + 1.0).abs() < 1e-6, "{plane:?}");
        assert!(
            plane.in_region(80.0, 60.0, 0.0) && !plane.in_region(10.0, 60.0, 0.0) && !plane.in_region(150.0, 60.0, 0.0)
        );
        let prior = WorkspacePrior::default();
        let judge = |m: &[bool]| prior.judge(m, &d, w, &intr, Some(&plane));
        assert_eq!(judge(&rect_mask(w, h, 70..90, 50..70)), Verdict::Object, "the box");
        assert_eq!(judge(&rect_mask(w, h, 50..65, 20..40)), Verdict::Flat, "a patch of table texture");
        assert_eq!(judge(&rect_mask(w, h, 5..30, 20..40)), Verdict::Flat, "the floor lies below the table");
        // Half box, half table: 100 of 200 valid pixels raised is not less than half.
        assert_eq!(judge(&rect_mask(w, h, 70..90, 60..80)), Verdict::Object);
        assert_eq!(judge(&rect_mask(w, h, 70..90, 55..90)), Verdict::Flat, "75 of 300 raised");
        let no_depth = vec![0f32; w * h];
        assert_eq!(
            prior.judge(&rect_mask(w, h, 70..90, 50..70), &no_depth, w, &intr, Some(&plane)),
            Verdict::Object,
            "nothing to judge by"
        );
        let user = WorkspacePrior { mask: Some(rect_mask(w, h, 0..75, 0..h)), ..WorkspacePrior::default() };
        assert_eq!(
            user.judge(&rect_mask(w, h, 70..90, 50..70), &d, w, &intr, Some(&plane)),
            Verdict::OutsideMask,
            "a quarter inside the user's mask"
        );
    }

    #[test]
    fn an_object_past_the_table_edge_is_off_support() {
        // A chair back 1.2 m from the camera beside the table (above the floor, above the table
        // plane too): it rises above the table plane but stands outside the table.
        let (mut d, intr, w, h) = scene();
        raise(&mut d, w, 5..25, 30..60, 0.9);
        let plane = SupportPlane::fit(&d, w, h, &intr, 0.008, &Extrinsic::default()).unwrap();
        let prior = WorkspacePrior::default();
        assert_eq!(prior.judge(&rect_mask(w, h, 5..25, 30..60), &d, w, &intr, Some(&plane)), Verdict::OffSupport);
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

    #[test]
    fn raised_patches_no_detection_covers_become_objects() {
        // Beside the 5 cm box of `scene`, a 6 cm box at columns 95..110, rows 20..35.
        let (mut d, intr, w, h) = scene();
        raise(&mut d, w, 95..110, 20..35, 0.94);
        let plane = SupportPlane::fit(&d, w, h, &intr, 0.008, &Extrinsic::default()).unwrap();
        let prior = WorkspacePrior::default();
        let first = rect_mask(w, h, 70..90, 50..70);
        let found = prior.uncovered_objects(
            &Relief::new(&d, w, &intr, &plane),
            &[(first.clone(), [70.0, 50.0, 90.0, 70.0])],
            50,
        );
        assert_eq!(found.len(), 1, "the second box only");
        assert_eq!((found[0].bbox, found[0].area), ([95.0, 20.0, 110.0, 35.0], 225));
        assert!(
            found[0].box_mask(w, 28).iter().all(|&v| (v - 1.0).abs() < 1e-6),
            "a box-filling mask is 1 in every cell"
        );
        assert_eq!(
            prior.uncovered_objects(&Relief::new(&d, w, &intr, &plane), &[], 50).len(),
            2,
            "nothing detected: both boxes"
        );
        // A detection over a third of the second box's pixels makes it a detected object.
        let part = rect_mask(w, h, 95..100, 20..35);
        assert!(prior
            .uncovered_objects(
                &Relief::new(&d, w, &intr, &plane),
                &[(first.clone(), [70.0, 50.0, 90.0, 70.0]), (part, [95.0, 20.0, 100.0, 35.0])],
                50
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
                    50
                )
                .is_empty(),
            "a fragment's object"
        );
        assert!(
            prior
                .uncovered_objects(&Relief::new(&d, w, &intr, &plane), &[(first, [70.0, 50.0, 90.0, 70.0])], 300)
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
        let plane = SupportPlane::fit(&d, w, h, &intr, 0.008, &Extrinsic::default()).unwrap();
        let prior = WorkspacePrior::default();
        let first = rect_mask(w, h, 70..90, 50..70);
        let found = prior.uncovered_objects(
            &Relief::new(&d, w, &intr, &plane),
            &[(first.clone(), [70.0, 50.0, 90.0, 70.0])],
            50,
        );
        assert_eq!(found.len(), 1, "the touching box");
        assert_eq!((found[0].bbox, found[0].area), ([90.0, 64.0, 110.0, 84.0], 400));
        // The same pixels are the rest of the detection when its box holds them ...
        let wide = [(first, [70.0, 50.0, 110.0, 84.0])];
        assert!(prior.uncovered_objects(&Relief::new(&d, w, &intr, &plane), &wide, 50).is_empty());
        // ... or when they touch its mask along a long edge: a mask over the first box's left
        // half leaves its right half (10 x 20, touching along 20 of its 56 edge pixels).
        let (d1, ..) = scene();
        let half = rect_mask(w, h, 70..80, 50..70);
        assert!(
            prior
                .uncovered_objects(&Relief::new(&d1, w, &intr, &plane), &[(half, [70.0, 50.0, 80.0, 70.0])], 50)
                .is_empty(),
            "the rest of a partly covered object"
        );
    }
}
