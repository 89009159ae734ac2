//! The workspace as a box in the robot frame (GPD's `workspace` parameter): where the arm may
//! grasp. Detections whose points lie mostly outside it, and grasps whose position lies outside
//! it, are dropped: no grasp on the robot itself or past the table's edge.

use crate::camera::{Extrinsic, Intrinsics};
use crate::core::error::{Error, Result};
use crate::frame::has_depth;
use nalgebra::Point3;

/// A detection is outside the box when fewer than this share of its mask's points with depth lie
/// inside it.
pub const MIN_INSIDE_SHARE: f64 = 0.5;

/// An axis-aligned box in the robot frame, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorkspaceBox {
    /// Its lower corner (x, y, z).
    pub min: [f64; 3],
    /// Its upper corner (x, y, z).
    pub max: [f64; 3],
}

impl WorkspaceBox {
    /// The box from `min` to `max`: an error when a bound is not finite or a minimum exceeds its
    /// maximum.
    pub fn new(min: [f64; 3], max: [f64; 3]) -> Result<Self> {
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            let (lo, hi) = (min[k], max[k]);
            if !(lo.is_finite() && hi.is_finite()) {
                return Err(Error::Input(format!("--workspace-box: {axis} bounds {lo}, {hi} must be finite metres")));
            }
            if lo > hi {
                return Err(Error::Input(format!("--workspace-box: {axis}min {lo} is above {axis}max {hi}")));
            }
        }
        Ok(WorkspaceBox { min, max })
    }

    /// Parses `xmin,xmax,ymin,ymax,zmin,zmax` (metres).
    pub fn parse(s: &str) -> Result<Self> {
        let v: Vec<f64> =
            s.split(',').map(|t| t.trim().parse::<f64>()).collect::<std::result::Result<_, _>>().map_err(|_| {
                Error::Input(format!(
                    "--workspace-box {s:?}: expected six numbers xmin,xmax,ymin,ymax,zmin,zmax (metres)"
                ))
            })?;
        if v.len() != 6 {
            return Err(Error::Input(format!(
                "--workspace-box {s:?}: {} numbers, expected six: xmin,xmax,ymin,ymax,zmin,zmax (metres)",
                v.len()
            )));
        }
        Self::new([v[0], v[2], v[4]], [v[1], v[3], v[5]])
    }

    /// Whether robot-frame point `p` lies inside (bounds included).
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        (0..3).all(|k| (self.min[k]..=self.max[k]).contains(&p[k]))
    }

    /// The share of the pixels `pixels` ((x, y) of `depth`, `width` wide, metres, holes kept)
    /// with depth whose points, seen by `intr` and carried to the robot frame by `extrinsic`, lie
    /// inside; None when none of them has depth.
    pub fn share_inside(
        &self,
        pixels: impl IntoIterator<Item = (usize, usize)>,
        depth: &[f32],
        width: usize,
        intr: &Intrinsics,
        extrinsic: &Extrinsic,
    ) -> Option<f64> {
        let (mut valid, mut inside) = (0usize, 0usize);
        for (x, y) in pixels {
            let d = depth[y * width + x];
            if has_depth(d) {
                valid += 1;
                let p = extrinsic.point(&intr.deproject(x as f64, y as f64, d as f64));
                inside += self.contains(&p) as usize;
            }
        }
        (valid > 0).then(|| inside as f64 / valid as f64)
    }

    /// Whether a detection whose mask holds the pixels `pixels` lies mostly outside: fewer than
    /// [`MIN_INSIDE_SHARE`] of its points with depth inside ([`Self::share_inside`]). A mask
    /// without depth has no point to judge by and is kept (its grasp's position is still
    /// checked).
    pub fn excludes(
        &self,
        pixels: impl IntoIterator<Item = (usize, usize)>,
        depth: &[f32],
        width: usize,
        intr: &Intrinsics,
        extrinsic: &Extrinsic,
    ) -> bool {
        self.share_inside(pixels, depth, width, intr, extrinsic).is_some_and(|s| s < MIN_INSIDE_SHARE)
    }

    /// Its 12 edges, as pairs of robot-frame corners.
    pub fn edges(&self) -> Vec<(Point3<f64>, Point3<f64>)> {
        let corner = |k: usize| {
            Point3::new(
                if k & 1 == 0 { self.min[0] } else { self.max[0] },
                if k & 2 == 0 { self.min[1] } else { self.max[1] },
                if k & 4 == 0 { self.min[2] } else { self.max[2] },
            )
        };
        let mut out = Vec::with_capacity(12);
        for a in 0..8usize {
            for bit in [1usize, 2, 4] {
                if a & bit == 0 {
                    out.push((corner(a), corner(a | bit)));
                }
            }
        }
        out
    }

    /// Its edges projected into the image of camera `intr` posed by `extrinsic` (camera to
    /// robot), each clipped to the part in front of the camera (at least 1 cm), as pixel pairs.
    pub fn image_edges(&self, intr: &Intrinsics, extrinsic: &Extrinsic) -> Vec<([f64; 2], [f64; 2])> {
        const NEAR_M: f64 = 0.01;
        let to_camera = extrinsic.0.inverse();
        let project = |p: &Point3<f64>| [intr.fx * p.x / p.z + intr.cx, intr.fy * p.y / p.z + intr.cy];
        self.edges()
            .iter()
            .filter_map(|(a, b)| {
                let (mut a, mut b) = (to_camera * a, to_camera * b);
                if a.z < NEAR_M && b.z < NEAR_M {
                    return None;
                }
                if a.z < NEAR_M {
                    std::mem::swap(&mut a, &mut b);
                }
                if b.z < NEAR_M {
                    let t = (a.z - NEAR_M) / (a.z - b.z);
                    b = a + (b - a) * t;
                }
                Some((project(&a), project(&b)))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

    #[test]
    fn bad_boxes_are_errors_that_say_what_is_wrong() {
        let err = |s: &str| WorkspaceBox::parse(s).unwrap_err().to_string();
        assert!(err("0,1,0,1,0").contains("5 numbers, expected six"));
        assert!(err("0,1,0,x,0,1").contains("expected six numbers"));
        assert!(err("0,1,0.5,0.2,0,1").contains("ymin 0.5 is above ymax 0.2"));
        assert!(err("0,1,0,1,0,inf").contains("z bounds 0, inf must be finite"));
        let b = WorkspaceBox::parse(" -0.2, 0.3 ,0,1,0,0").unwrap();
        assert_eq!((b.min, b.max), ([-0.2, 0.0, 0.0], [0.3, 1.0, 0.0]), "a flat box is a box");
    }

    #[test]
    fn points_of_a_mask_carried_to_the_robot_frame_are_counted_inside() {
        // A camera 1 m above the robot's origin looking straight down (camera z = robot -z,
        // camera x = robot x, camera y = robot -y), and a 4 x 2 frame whose left half sees the
        // table 1 m away (robot z 0) and right half a box top 0.8 m away (robot z 0.2).
        let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let t = Extrinsic(Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.0), rot));
        let intr = Intrinsics { fx: 2.0, fy: 2.0, cx: 1.5, cy: 0.5, width: 4, height: 2 };
        let depth = [1.0f32, 1.0, 0.8, 0.8, 1.0, 0.0, 0.8, 0.8];
        let above_table = WorkspaceBox::new([-1.0, -1.0, 0.1], [1.0, 1.0, 0.5]).unwrap();
        let px = |idx: &[usize]| idx.iter().map(|&i| (i % 4, i / 4)).collect::<Vec<_>>();
        let all = px(&[0, 1, 2, 3, 4, 5, 6, 7]);
        assert_eq!(
            above_table.share_inside(all, &depth, 4, &intr, &t),
            Some(4.0 / 7.0),
            "the hole at pixel 5 is no point"
        );
        assert!(above_table.excludes(px(&[0, 1, 4, 5]), &depth, 4, &intr, &t), "the table lies under the box");
        assert!(!above_table.excludes(px(&[2, 3, 6, 7]), &depth, 4, &intr, &t), "the box top lies in it");
        assert_eq!(above_table.share_inside(px(&[5]), &depth, 4, &intr, &t), None);
        assert!(!above_table.excludes(px(&[5]), &depth, 4, &intr, &t), "no depth: kept");
        // The box's edges project into the image: its corner (1, 1, 0.5) seen 0.5 m away at
        // camera (1, -1) lies at pixel (1.5 + 2 * 2, 0.5 - 2 * 2).
        let edges = above_table.image_edges(&intr, &t);
        assert_eq!(edges.len(), 12);
        assert!(edges
            .iter()
            .any(|(a, b)| [a, b].iter().any(|p| (p[0] - 5.5).abs() < 1e-9 && (p[1] + 3.5).abs() < 1e-9)));
        // A box reaching behind the camera is clipped at 1 cm in front of it.
        let tall = WorkspaceBox::new([-0.1, -0.1, 0.0], [0.1, 0.1, 2.0]).unwrap();
        let clipped = tall.image_edges(&intr, &t);
        assert_eq!(clipped.len(), 8, "the 4 edges of the top face lie behind the camera");
        assert!(clipped.iter().all(|(a, b)| [a, b].iter().all(|p| p[0].is_finite() && p[1].is_finite())));
    }
}
