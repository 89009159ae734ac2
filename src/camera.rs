//! Camera intrinsics, the hand-eye transform `T_robot_camera`, and deprojection (nalgebra).

use crate::core::error::{Error, Result};
use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Pinhole intrinsics of the colour camera (pixels), for images of `width x height`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x.
    pub fx: f64,
    /// Focal length along y.
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
    /// Image width the intrinsics belong to.
    pub width: usize,
    /// Image height the intrinsics belong to.
    pub height: usize,
}

impl Intrinsics {
    /// An error unless these intrinsics are for `width x height` images.
    pub fn check_size(&self, width: usize, height: usize) -> Result<()> {
        if (self.width, self.height) == (width, height) {
            Ok(())
        } else {
            Err(Error::Input(format!(
                "camera intrinsics are for {} x {}, the image is {width} x {height}",
                self.width, self.height
            )))
        }
    }

    /// The camera of the shipped example scenes (a RealSense-D435-like 640 x 480 colour camera,
    /// 69.4 x 42.5 degree field of view: fx = fy = 615), scaled to `width x height`.
    pub fn default_for(width: usize, height: usize) -> Self {
        let s = width as f64 / 640.0;
        Intrinsics {
            fx: 615.0 * s,
            fy: 615.0 * s,
            cx: (width as f64 - 1.0) / 2.0,
            cy: (height as f64 - 1.0) / 2.0,
            width,
            height,
        }
    }

    /// Reads `{"fx","fy","cx","cy","width","height"}` and checks it.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::Input(format!("cannot read camera file {}: {e}", path.display())))?;
        let c: Intrinsics =
            serde_json::from_str(&text).map_err(|e| Error::Input(format!("camera file {}: {e}", path.display())))?;
        c.validate().map_err(|e| Error::Input(format!("camera file {}: {e}", path.display())))?;
        Ok(c)
    }

    /// An error unless fx, fy, cx and cy are finite, fx and fy positive, and the size positive.
    pub fn validate(&self) -> Result<()> {
        let finite = [self.fx, self.fy, self.cx, self.cy].iter().all(|v| v.is_finite());
        if !finite || self.fx <= 0.0 || self.fy <= 0.0 || self.width == 0 || self.height == 0 {
            return Err(Error::Input(
                "fx and fy must be positive and finite, cx and cy finite, width and height positive".into(),
            ));
        }
        Ok(())
    }

    /// The camera-frame point (x right, y down, z forward, metres) of pixel (u, v) at depth z.
    pub fn deproject(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        Point3::new((u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z)
    }
}

/// The rigid transform from camera to robot base coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Extrinsic(pub Isometry3<f64>);

impl Default for Extrinsic {
    fn default() -> Self {
        Extrinsic(Isometry3::identity())
    }
}

impl Extrinsic {
    /// True for the identity transform (the default: robot frame = camera frame).
    pub fn is_identity(&self) -> bool {
        self.0 == Isometry3::identity()
    }

    /// A transform from a 4 x 4 row-major matrix, which must be rigid: a rotation (orthonormal
    /// to 1e-4, determinant +1), a translation, and a last row of 0 0 0 1.
    pub fn from_matrix(m: &Matrix4<f64>) -> Result<Self> {
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into();
        let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
        let last = m.row(3);
        if !m.iter().all(|v| v.is_finite())
            || ortho > 1e-4
            || (r.determinant() - 1.0).abs() > 1e-4
            || (last - nalgebra::RowVector4::new(0.0, 0.0, 0.0, 1.0)).abs().max() > 1e-9
        {
            return Err(Error::Input(format!(
                "T_robot_camera is not a rigid transform (rotation error {ortho:.2e}, determinant {:.4}, last row [{}])",
                r.determinant(),
                last.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(", ")
            )));
        }
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        Ok(Extrinsic(Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), rot)))
    }

    /// A transform from a translation (metres) and a rotation quaternion `(x, y, z, w)`, as
    /// hand-eye calibration tools and TF write them; the quaternion must be of unit length (to
    /// 1e-3; it is normalised).
    pub fn from_translation_quaternion(t: [f64; 3], q_xyzw: [f64; 4]) -> Result<Self> {
        let norm = q_xyzw.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !t.iter().chain(&q_xyzw).all(|v| v.is_finite()) || (norm - 1.0).abs() > 1e-3 {
            return Err(Error::Input(format!(
                "the camera pose's quaternion {q_xyzw:?} (x, y, z, w) has length {norm:.4}, not 1 (or a value is not finite)"
            )));
        }
        let [x, y, z, w] = q_xyzw;
        let rot = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        Ok(Extrinsic(Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), rot)))
    }

    /// A transform from a 4 x 4 row-major matrix given as rows (see [`Extrinsic::from_matrix`]).
    pub fn from_rows(rows: &[[f64; 4]; 4]) -> Result<Self> {
        Self::from_matrix(&Matrix4::from_fn(|i, j| rows[i][j]))
    }

    /// The 4 x 4 row-major matrix.
    pub fn matrix(&self) -> [[f64; 4]; 4] {
        let m = self.0.to_homogeneous();
        std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
    }

    /// The translation (metres) and the rotation quaternion `(x, y, z, w)`, `w >= 0`.
    pub fn translation_quaternion(&self) -> ([f64; 3], [f64; 4]) {
        let t = self.0.translation.vector;
        let c = self.0.rotation.coords;
        let s = if c.w < 0.0 { -1.0 } else { 1.0 };
        ([t.x, t.y, t.z], [s * c.x, s * c.y, s * c.z, s * c.w])
    }

    /// Parses the extrinsic JSON, in one of three forms:
    /// `{"T_robot_camera": [[...4], ...4]}` (row-major), `{"translation": [x, y, z],
    /// "quaternion_xyzw": [x, y, z, w]}`, or TF's `{"translation": {"x", "y", "z"},
    /// "rotation": {"x", "y", "z", "w"}}` (ROS `geometry_msgs/Transform`).
    pub fn parse(text: &str) -> Result<Self> {
        let v: serde_json::Value = serde_json::from_str(text).map_err(|e| Error::Input(e.to_string()))?;
        let numbers = |v: &serde_json::Value, keys: &[&str]| -> Option<Vec<f64>> {
            match v {
                serde_json::Value::Array(a) => a.iter().map(|x| x.as_f64()).collect(),
                serde_json::Value::Object(o) => keys.iter().map(|k| o.get(*k).and_then(|x| x.as_f64())).collect(),
                _ => None,
            }
        };
        if let Some(t) = v.get("T_robot_camera") {
            let rows: Option<Vec<Vec<f64>>> =
                t.as_array().and_then(|r| r.iter().map(|row| numbers(row, &[])).collect());
            let rows = rows.filter(|r| r.len() == 4 && r.iter().all(|row| row.len() == 4));
            let rows = rows.ok_or_else(|| Error::Input("T_robot_camera must be 4 x 4 numbers".into()))?;
            return Self::from_matrix(&Matrix4::from_fn(|i, j| rows[i][j]));
        }
        let translation = v.get("translation").and_then(|t| numbers(t, &["x", "y", "z"])).filter(|t| t.len() == 3);
        let rotation = v
            .get("quaternion_xyzw")
            .or_else(|| v.get("rotation"))
            .and_then(|q| numbers(q, &["x", "y", "z", "w"]))
            .filter(|q| q.len() == 4);
        match (translation, rotation) {
            (Some(t), Some(q)) => Self::from_translation_quaternion([t[0], t[1], t[2]], [q[0], q[1], q[2], q[3]]),
            _ => Err(Error::Input(
                "expected {\"T_robot_camera\": 4 x 4}, {\"translation\": [x, y, z], \"quaternion_xyzw\": [x, y, z, w]} or TF's {\"translation\": {x, y, z}, \"rotation\": {x, y, z, w}}".into(),
            )),
        }
    }

    /// Reads and checks an extrinsic file (see [`Extrinsic::parse`] for its forms).
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::Input(format!("cannot read extrinsic file {}: {e}", path.display())))?;
        Self::parse(&text).map_err(|e| Error::Input(format!("extrinsic file {}: {}", path.display(), e)))
    }

    /// A camera-frame point in robot coordinates.
    pub fn point(&self, p: &Point3<f64>) -> Point3<f64> {
        self.0 * p
    }

    /// A camera-frame direction in robot coordinates.
    pub fn direction(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.0.rotation * v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rigid_transforms_only() {
        let mut m = Matrix4::identity();
        m[(0, 3)] = 0.5;
        assert!(Extrinsic::from_matrix(&m).is_ok());
        m[(0, 0)] = 2.0;
        assert!(Extrinsic::from_matrix(&m).unwrap_err().to_string().contains("not a rigid"));
        let mut m = Matrix4::identity();
        m[(3, 0)] = 1.0;
        assert!(Extrinsic::from_matrix(&m).is_err());
        let mut mirror = Matrix4::identity();
        mirror[(2, 2)] = -1.0;
        assert!(Extrinsic::from_matrix(&mirror).is_err(), "a reflection is not a rotation");
    }

    #[test]
    fn the_three_extrinsic_forms_agree_and_round_trip() {
        let m = r#"{"T_robot_camera": [[0, -1, 0, 0.4], [-1, 0, 0, 0.1], [0, 0, -1, 0.9], [0, 0, 0, 1]]}"#;
        let a = Extrinsic::parse(m).unwrap();
        let (t, q) = a.translation_quaternion();
        assert_eq!(t, [0.4, 0.1, 0.9]);
        let b = Extrinsic::parse(&format!(r#"{{"translation": {t:?}, "quaternion_xyzw": {q:?}}}"#)).unwrap();
        let tf = format!(
            r#"{{"translation": {{"x": {}, "y": {}, "z": {}}}, "rotation": {{"x": {}, "y": {}, "z": {}, "w": {}}}}}"#,
            t[0], t[1], t[2], q[0], q[1], q[2], q[3]
        );
        let c = Extrinsic::parse(&tf).unwrap();
        for e in [&b, &c] {
            let (x, y) = (a.matrix(), e.matrix());
            assert!((0..4).all(|i| (0..4).all(|j| (x[i][j] - y[i][j]).abs() < 1e-12)), "{x:?} vs {y:?}");
        }
        let e = Extrinsic::parse(r#"{"translation": [0, 0, 0], "quaternion_xyzw": [0, 0, 0, 2]}"#).unwrap_err();
        assert!(e.to_string().contains("length 2.0000"), "{e}");
        assert!(Extrinsic::parse(r#"{"translation": [0, 0]}"#).unwrap_err().to_string().contains("expected"));
        assert!(Extrinsic::parse(r#"{"T_robot_camera": [[1, 0, 0], [0, 1, 0]]}"#).is_err());
    }

    #[test]
    fn deprojection() {
        let c = Intrinsics { fx: 500.0, fy: 500.0, cx: 320.0, cy: 240.0, width: 640, height: 480 };
        let p = c.deproject(420.0, 140.0, 0.8);
        assert!((p.x - 0.16).abs() < 1e-12 && (p.y + 0.16).abs() < 1e-12 && p.z == 0.8);
    }
}
