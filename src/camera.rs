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
        let finite = [c.fx, c.fy, c.cx, c.cy].iter().all(|v| v.is_finite());
        if !finite || c.fx <= 0.0 || c.fy <= 0.0 || c.width == 0 || c.height == 0 {
            return Err(Error::Input(format!(
                "camera file {}: fx and fy must be positive and finite, width and height positive",
                path.display()
            )));
        }
        Ok(c)
    }

    /// The camera-frame point (x right, y down, z forward, metres) of pixel (u, v) at depth z.
    pub fn deproject(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        Point3::new((u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z)
    }
}

/// The rigid transform from camera to robot base coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Extrinsic(pub Isometry3<f64>);

#[derive(Deserialize)]
struct ExtrinsicFile {
    #[serde(rename = "T_robot_camera")]
    t: Vec<Vec<f64>>,
}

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

    /// Reads `{"T_robot_camera": [[...4], ...4]}` (row-major) and checks it.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::Input(format!("cannot read extrinsic file {}: {e}", path.display())))?;
        let f: ExtrinsicFile =
            serde_json::from_str(&text).map_err(|e| Error::Input(format!("extrinsic file {}: {e}", path.display())))?;
        if f.t.len() != 4 || f.t.iter().any(|r| r.len() != 4) {
            return Err(Error::Input(format!("extrinsic file {}: T_robot_camera must be 4 x 4", path.display())));
        }
        let m = Matrix4::from_fn(|i, j| f.t[i][j]);
        Self::from_matrix(&m).map_err(|e| Error::Input(format!("extrinsic file {}: {e}", path.display())))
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
    fn deprojection() {
        let c = Intrinsics { fx: 500.0, fy: 500.0, cx: 320.0, cy: 240.0, width: 640, height: 480 };
        let p = c.deproject(420.0, 140.0, 0.8);
        assert!((p.x - 0.16).abs() < 1e-12 && (p.y + 0.16).abs() < 1e-12 && p.z == 0.8);
    }
}
