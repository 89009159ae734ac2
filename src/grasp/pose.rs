//! Full 6-DoF grasp poses: the gripper frame of a planar grasp, in the camera and robot frames.
//!
//! The gripper convention, for each [`Approach`]:
//! - origin at the fingertip centre, the grasp point on the object;
//! - z the approach direction:
//!   - [`Approach::Table`] (the default): against the support surface's normal, straight down
//!     onto the table whatever the camera's slant; the grasp point lies on the normal through the
//!     surface seen at the grasp pixel, [`PoseOptions::finger_reach_m`](crate::pipeline::PoseOptions)
//!     below the object's top there (no lower than half its height: [`point_below_top`]);
//!   - [`Approach::Camera`]: the camera's optical axis, along which a grasp detected in the image
//!     plane is executed (for a top-down camera the same as the table's); the grasp point is the
//!     deprojected grasp pixel;
//! - y the closing axis, the line between the fingers: the image grasp line carried onto the
//!   plane through the grasp point that is parallel to the table (table approach: the fingers'
//!   line parallel to the table) or to the image (camera approach: `(cos θ / fx, -sin θ / fy, 0)`
//!   normalised), pointing to the image's right half (`θ` in (-π/2, π/2], so that of the two
//!   equivalent finger orders one is always given);
//! - x = y × z, so that (x, y, z) is right-handed.
//!
//! The camera frame is OpenCV's optical frame (x right, y down, z forward); positions are metres,
//! quaternions unit `(x, y, z, w)` with `w >= 0`. The robot pose is the camera pose carried by
//! `T_robot_camera`.

use crate::camera::{Extrinsic, Intrinsics};
use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use serde::Serialize;

/// A gripper pose: position (metres) and orientation (unit quaternion, x y z w, w >= 0).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Pose {
    /// The fingertip centre, metres.
    pub position_m: [f64; 3],
    /// The gripper's orientation, `(x, y, z, w)`.
    pub quaternion_xyzw: [f64; 4],
}

/// The camera-frame step from `point` that one pixel along the image grasp line (image angle
/// `angle`) makes on the plane through `point` normal to `up`: the ray of the pixel a pixel on
/// from `point`'s met with that plane. None where that ray grazes the plane.
pub fn step_on_plane(point: &Point3<f64>, angle: f64, intr: &Intrinsics, up: &Vector3<f64>) -> Option<Vector3<f64>> {
    let n = up.normalize();
    let (u, v) = (intr.fx * point.x / point.z + intr.cx, intr.fy * point.y / point.z + intr.cy);
    let ray = Vector3::new((u + angle.cos() - intr.cx) / intr.fx, (v - angle.sin() - intr.cy) / intr.fy, 1.0);
    let denom = ray.dot(&n);
    (denom.abs() > 1e-6 * ray.norm()).then(|| ray * (point.coords.dot(&n) / denom) - point.coords)
}

impl Pose {
    /// The pose of a grasp at camera-frame `point` whose image angle is `angle` (radians, the
    /// image grasp's convention), seen through `intr`.
    pub fn in_camera(point: &Point3<f64>, angle: f64, intr: &Intrinsics) -> Self {
        let y = Vector3::new(angle.cos() / intr.fx, -angle.sin() / intr.fy, 0.0).normalize();
        let z = Vector3::z();
        let x = y.cross(&z);
        Self::from_parts(point, &Matrix3::from_columns(&[x, y, z]))
    }

    /// The pose of a grasp at camera-frame `point` whose image angle is `angle`, seen through
    /// `intr`, approached against `up` (the support surface's unit normal towards the camera): z
    /// = -up, y the image grasp line carried onto the plane through `point` normal to `up`
    /// (where the viewing rays graze that plane, the image direction projected onto it).
    pub fn on_table(point: &Point3<f64>, angle: f64, intr: &Intrinsics, up: &Vector3<f64>) -> Self {
        let z = -up.normalize();
        let along = step_on_plane(point, angle, intr, up)
            .unwrap_or_else(|| Vector3::new(angle.cos() / intr.fx, -angle.sin() / intr.fy, 0.0));
        let y = (along - z * along.dot(&z)).normalize();
        let x = y.cross(&z);
        Self::from_parts(point, &Matrix3::from_columns(&[x, y, z]))
    }

    fn from_parts(point: &Point3<f64>, axes: &Matrix3<f64>) -> Self {
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*axes));
        let c = q.coords;
        let s = if c.w < 0.0 { -1.0 } else { 1.0 };
        Pose { position_m: [point.x, point.y, point.z], quaternion_xyzw: [s * c.x, s * c.y, s * c.z, s * c.w] }
    }

    /// The rotation of the gripper frame.
    pub fn rotation(&self) -> UnitQuaternion<f64> {
        let [x, y, z, w] = self.quaternion_xyzw;
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
    }

    /// The gripper's axes as columns: x, y (closing), z (approach).
    pub fn axes(&self) -> Matrix3<f64> {
        self.rotation().to_rotation_matrix().into_inner()
    }

    /// The same gripper pose in the robot frame.
    pub fn transformed(&self, t: &Extrinsic) -> Self {
        let [px, py, pz] = self.position_m;
        let p = t.point(&Point3::new(px, py, pz));
        let axes = t.0.rotation.to_rotation_matrix().into_inner() * self.axes();
        Self::from_parts(&p, &axes)
    }

    /// The point `distance` metres back along the approach axis (the pre-grasp position).
    pub fn backed_off(&self, distance: f64) -> [f64; 3] {
        let z = self.axes().column(2).into_owned();
        let [px, py, pz] = self.position_m;
        [px - distance * z.x, py - distance * z.y, pz - distance * z.z]
    }
}

/// Along which direction a grasp is executed ([`Pose`]'s convention).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Approach {
    /// Against the support surface's normal (the camera's axis where no plane was found).
    #[default]
    Table,
    /// Along the camera's optical axis.
    Camera,
}

impl Approach {
    /// Its name in the CLI and the JSON.
    pub fn name(self) -> &'static str {
        match self {
            Approach::Table => "table",
            Approach::Camera => "camera",
        }
    }

    /// The approach named `name` (as [`Self::name`] gives it), or None.
    pub fn from_name(name: &str) -> Option<Self> {
        [Approach::Table, Approach::Camera].into_iter().find(|a| a.name() == name)
    }
}

/// The grasp point of a table approach: on the support's normal through `surface` (the point seen
/// at the grasp pixel, or its middle along the view: [`centred_along_view`]; camera frame),
/// `reach` metres below the object's top there: the median height of `surface` and of the
/// object's `points` whose feet lie within `radius` metres of its foot (the highest of them took
/// the fingers no deeper than the reach below a rim or a crest, where they slipped), and no lower
/// than half that height. The plane is `up · p + offset = 0`, `up` its unit normal towards the
/// camera.
pub fn point_below_top(
    surface: &Point3<f64>,
    points: impl IntoIterator<Item = Point3<f64>>,
    up: &Vector3<f64>,
    offset: f64,
    reach: f64,
    radius: f64,
) -> Point3<f64> {
    let height = |p: &Point3<f64>| up.dot(&p.coords) + offset;
    let foot = surface - up * height(surface);
    let mut heights: Vec<f64> = points
        .into_iter()
        .filter(|p| {
            let d = p - up * height(p) - foot;
            d.norm_squared() <= radius * radius
        })
        .map(|p| height(&p))
        .chain([height(surface)])
        .collect();
    heights.sort_by(f64::total_cmp);
    let top = heights[heights.len() / 2];
    foot + up * (top - reach).max(0.5 * top)
}

/// Least number of an object's points between the fingers that place its middle
/// ([`centred_along_view`]).
pub const MIN_CENTRING_POINTS: usize = 8;

/// Least share of the viewing ray that lies along the table for the view to count as oblique
/// ([`centred_along_view`]): about 15 degrees off the normal.
pub const MIN_OBLIQUE_SHARE: f64 = 0.25;

/// `surface` (the point an oblique camera sees at the grasp pixel, camera frame: on the object's
/// near side) moved along the table, in the viewing ray's direction projected onto the plane, to
/// the middle of the object's `points` that lie between the fingers (within `half_span` metres
/// of the grasp line along the unit closing axis `closing`) and at least `min_height` above the
/// plane (not the mask's spill onto the table); the 5th and 95th percentiles of their extent
/// along that direction bound the middle. Unchanged where the camera looks nearly along the
/// normal ([`MIN_OBLIQUE_SHARE`]) or fewer than [`MIN_CENTRING_POINTS`] points qualify. The plane is
/// `up · p + offset = 0`, `up` its unit normal towards the camera.
pub fn centred_along_view(
    surface: &Point3<f64>,
    points: &[Point3<f64>],
    up: &Vector3<f64>,
    offset: f64,
    closing: &Vector3<f64>,
    half_span: f64,
    min_height: f64,
) -> Point3<f64> {
    let ray = surface.coords.normalize();
    let along = ray - up * ray.dot(up);
    if along.norm() < MIN_OBLIQUE_SHARE {
        return *surface;
    }
    let view = along.normalize();
    let mut s: Vec<f64> = points
        .iter()
        .filter(|q| up.dot(&q.coords) + offset >= min_height && closing.dot(&(*q - surface)).abs() <= half_span)
        .map(|q| view.dot(&(q - surface)))
        .collect();
    if s.len() < MIN_CENTRING_POINTS {
        return *surface;
    }
    s.sort_by(f64::total_cmp);
    let at = |f: f64| s[((s.len() - 1) as f64 * f).round() as usize];
    surface + view * (0.5 * (at(0.05) + at(0.95)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3};

    fn camera() -> Intrinsics {
        Intrinsics { fx: 600.0, fy: 450.0, cx: 320.0, cy: 240.0, width: 640, height: 480 }
    }

    /// A pixel's step on a table tilted 45 degrees to the view: along the tilt it is √2 times
    /// the fronto-parallel step (and a touch more, the ray being one pixel off the axis), across
    /// it the same; a ray in the plane has none.
    #[test]
    fn a_pixel_on_a_slanted_table_measures_its_foreshortening() {
        let c = Intrinsics { fx: 500.0, fy: 500.0, cx: 320.0, cy: 240.0, width: 640, height: 480 };
        let p = Point3::new(0.0, 0.0, 1.0);
        // The plane y + z = 1, its normal towards the camera.
        let up = Vector3::new(0.0, -1.0, -1.0);
        let up_image = step_on_plane(&p, std::f64::consts::FRAC_PI_2, &c, &up).unwrap();
        assert!((up_image - Vector3::new(0.0, -1.0, 1.0) / 499.0).norm() < 1e-15, "{up_image:?}");
        let across = step_on_plane(&p, 0.0, &c, &up).unwrap();
        assert!((across - Vector3::new(1.0 / 500.0, 0.0, 0.0)).norm() < 1e-15, "{across:?}");
        assert_eq!(step_on_plane(&p, 0.0, &c, &Vector3::y()), None);
    }

    #[test]
    fn axes_follow_the_convention() {
        let c = camera();
        let p = Point3::new(0.1, -0.05, 0.7);
        for angle in [0.0, 0.3, -1.2, std::f64::consts::FRAC_PI_2] {
            let pose = Pose::in_camera(&p, angle, &c);
            let q = pose.quaternion_xyzw;
            assert!((q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-12 && q[3] >= 0.0);
            let a = pose.axes();
            let (x, y, z) = (a.column(0), a.column(1), a.column(2));
            // z is the optical axis, x y z right-handed and orthonormal.
            assert!((z - Vector3::z()).norm() < 1e-12);
            assert!((x.cross(&y) - z).norm() < 1e-12 && (x.norm() - 1.0).abs() < 1e-12);
            // y projects onto the image grasp line: two points along it land on pixels whose
            // direction is (cos θ, -sin θ).
            let project = |v: Vector3<f64>| (c.fx * v.x / v.z + c.cx, c.fy * v.y / v.z + c.cy);
            let (u0, v0) = project(p.coords);
            let (u1, v1) = project(p.coords + 0.01 * y);
            let (du, dv) = (u1 - u0, v1 - v0);
            let n = (du * du + dv * dv).sqrt();
            assert!((du / n - angle.cos()).abs() < 1e-9 && (dv / n + angle.sin()).abs() < 1e-9, "angle {angle}");
            // The pre-grasp point is back along the approach, towards the camera.
            let pre = pose.backed_off(0.1);
            assert!((pre[2] - 0.6).abs() < 1e-12 && (pre[0] - 0.1).abs() < 1e-12);
        }
    }

    #[test]
    fn the_robot_pose_is_the_camera_pose_carried_by_the_extrinsic() {
        let rot = UnitQuaternion::from_euler_angles(3.0, 0.2, -0.7);
        let t = Extrinsic(Isometry3::from_parts(Translation3::new(0.4, -0.1, 0.8), rot));
        let cam = Pose::in_camera(&Point3::new(0.02, 0.03, 0.65), 0.4, &camera());
        let robot = cam.transformed(&t);
        let expect = rot.to_rotation_matrix().into_inner() * cam.axes();
        assert!((robot.axes() - expect).abs().max() < 1e-12);
        let p = t.point(&Point3::new(0.02, 0.03, 0.65));
        assert!((Vector3::from(robot.position_m) - p.coords).norm() < 1e-12);
    }

    /// A camera tilted 45 degrees over a table: the table's up normal in camera coordinates.
    fn tilted_up() -> Vector3<f64> {
        // Camera looking down at 45 degrees: camera z forward-and-down; the table's up is -y
        // rotated by 45 degrees about x towards -z.
        let a = std::f64::consts::FRAC_PI_4;
        Vector3::new(0.0, -a.cos(), -a.sin())
    }

    #[test]
    fn a_table_approach_goes_against_the_normal_with_the_fingers_parallel_to_the_table() {
        let (c, up) = (camera(), tilted_up());
        let p = Point3::new(0.05, 0.02, 0.8);
        for angle in [0.0, 0.3, -1.2, std::f64::consts::FRAC_PI_2] {
            let pose = Pose::on_table(&p, angle, &c, &up);
            let a = pose.axes();
            let (x, y, z) = (a.column(0).into_owned(), a.column(1).into_owned(), a.column(2).into_owned());
            assert!((z + up).norm() < 1e-12, "z against the normal");
            assert!(y.dot(&up).abs() < 1e-12, "the closing axis parallel to the table");
            assert!((x.cross(&y) - z).norm() < 1e-12 && (y.norm() - 1.0).abs() < 1e-12);
            // The closing axis, seen by the camera, lies along the image grasp line.
            let project = |v: Vector3<f64>| (c.fx * v.x / v.z + c.cx, c.fy * v.y / v.z + c.cy);
            let (u0, v0) = project(p.coords);
            let (u1, v1) = project(p.coords + 0.01 * y);
            let n = (u1 - u0).hypot(v1 - v0);
            assert!(
                ((u1 - u0) / n - angle.cos()).abs() < 1e-9 && ((v1 - v0) / n + angle.sin()).abs() < 1e-9,
                "angle {angle}"
            );
            // The pre-grasp lies back along the normal, above the grasp.
            let pre = Vector3::from(pose.backed_off(0.1));
            assert!((pre - p.coords - 0.1 * up).norm() < 1e-12);
        }
        // A grasp along the image's x on a 45-degree view: the table's x is the camera's x, so
        // the closing axis is the camera's x exactly, and x = y × z is known.
        let pose = Pose::on_table(&Point3::new(0.0, 0.0, 0.8), 0.0, &c, &up);
        let a = pose.axes();
        assert!((a.column(1) - Vector3::x()).norm() < 1e-12);
        let s = std::f64::consts::FRAC_1_SQRT_2;
        assert!((a.column(0) - Vector3::new(0.0, -s, s)).norm() < 1e-12, "{}", a.column(0));
        // Straight down onto a table the camera faces: the camera approach's pose.
        let flat = Pose::on_table(&p, 0.3, &c, &-Vector3::z());
        let cam = Pose::in_camera(&p, 0.3, &c);
        assert!((flat.axes() - cam.axes()).abs().max() < 1e-12);
    }

    #[test]
    fn the_grasp_point_lies_the_finger_reach_below_the_top_on_the_normal() {
        // The table z = 1 in camera coordinates, seen straight down (up = -z, offset 1): a 6 cm
        // tall box whose top is at z = 0.94, and its side seen at z = 0.97 next to the top's edge.
        let up = -Vector3::z();
        let side = Point3::new(0.0, 0.0, 0.97);
        let top: Vec<Point3<f64>> = (0..5).map(|k| Point3::new(0.004 * k as f64, 0.0, 0.94)).collect();
        let far = Point3::new(0.2, 0.0, 0.85);
        let g = point_below_top(&side, top.iter().copied().chain([far]), &up, 1.0, 0.02, 0.015);
        assert!((g - Point3::new(0.0, 0.0, 0.96)).norm() < 1e-12, "2 cm below the 6 cm top, not the far 15 cm: {g}");
        // A crest (one point 2 cm above the top face) does not lift the grasp: the median does.
        let crest = Point3::new(0.008, 0.0, 0.92);
        let g = point_below_top(&side, top.iter().copied().chain([crest]), &up, 1.0, 0.02, 0.015);
        assert!((g - Point3::new(0.0, 0.0, 0.96)).norm() < 1e-12, "below the top face, not the crest: {g}");
        // A 2 cm tall object: half its height, not the table.
        let low = Point3::new(0.0, 0.0, 0.98);
        let g = point_below_top(&low, [low], &up, 1.0, 0.02, 0.015);
        assert!((g.z - 0.99).abs() < 1e-12);
    }

    #[test]
    fn an_oblique_views_grasp_point_moves_to_the_middle_of_the_object_along_the_view() {
        // A table 0.7 m below a camera looking 45 degrees down (camera frame: the table's normal
        // towards the camera is up); a box 60 mm deep along the view, 40 mm high, its near top
        // edge seen at the grasp pixel.
        let e = std::f64::consts::FRAC_PI_4;
        let up = Vector3::new(0.0, -e.cos(), -e.sin());
        let view = Vector3::new(0.0, e.sin(), -e.cos()); // along the table, in the plane of the view
        let centre = Point3::new(0.0, 0.0, 0.7);
        let offset = -up.dot(&centre.coords); // the table through `centre`
        let closing = Vector3::new(1.0, 0.0, 0.0);
        let mut points = Vec::new();
        for i in 0..=30 {
            for j in -10..=10 {
                // The top face, 40 mm up, from the near edge (-30 mm) to the far edge (+30 mm).
                let along = -0.03 + 0.002 * i as f64;
                points.push(centre + up * 0.04 + view * along + closing * (0.002 * j as f64));
            }
        }
        let near_edge = centre + up * 0.04 + view * -0.03;
        let p = centred_along_view(&near_edge, &points, &up, offset, &closing, 0.03, 0.012);
        let moved = p - near_edge;
        assert!((view.dot(&moved) - 0.03).abs() < 0.002, "to the middle along the view: {moved:?}");
        assert!(closing.dot(&moved).abs() < 1e-9 && up.dot(&moved).abs() < 1e-9, "along the view only");
        // Straight down, or with too few points, it stays.
        let top_down = Vector3::new(0.0, 0.0, -1.0);
        let o = -top_down.dot(&centre.coords);
        assert_eq!(centred_along_view(&near_edge, &points, &top_down, o, &closing, 0.03, 0.012), near_edge);
        assert_eq!(centred_along_view(&near_edge, &points[..5], &up, offset, &closing, 0.03, 0.012), near_edge);
    }
}
