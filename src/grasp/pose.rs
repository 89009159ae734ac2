//! Full 6-DoF grasp poses: the gripper frame of a planar grasp, in the camera and robot frames.
//!
//! The gripper convention:
//! - origin at the fingertip centre, the grasp point on the object (the deprojected grasp pixel);
//! - z the approach direction: the camera's optical axis, along which a grasp detected in the
//!   image plane is executed (for a top-down camera, straight down onto the table);
//! - y the closing axis, the line between the fingers: the image grasp angle carried through the
//!   intrinsics, `(cos θ / fx, -sin θ / fy, 0)` normalised, pointing to the image's right half
//!   (`θ` in (-π/2, π/2], so that of the two equivalent finger orders one is always given);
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

impl Pose {
    /// The pose of a grasp at camera-frame `point` whose image angle is `angle` (radians, the
    /// image grasp's convention), seen through `intr`.
    pub fn in_camera(point: &Point3<f64>, angle: f64, intr: &Intrinsics) -> Self {
        let y = Vector3::new(angle.cos() / intr.fx, -angle.sin() / intr.fy, 0.0).normalize();
        let z = Vector3::z();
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

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3};

    fn camera() -> Intrinsics {
        Intrinsics { fx: 600.0, fy: 450.0, cx: 320.0, cy: 240.0, width: 640, height: 480 }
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
}
