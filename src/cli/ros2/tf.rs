//! A transform tree from `/tf_static` and `/tf`: the pose of one frame in another, through their
//! common ancestor.

use super::msgs::TransformStamped;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::collections::HashMap;

/// Longest chain of frames followed up to a root (a loop in bad data stops there).
const MAX_DEPTH: usize = 64;

/// Each frame's parent and its pose in that parent, the latest heard.
#[derive(Default)]
pub struct TfTree {
    parent_of: HashMap<String, (String, Isometry3<f64>)>,
}

/// The frame name without a leading slash (tf2 ignores it).
fn bare(name: &str) -> &str {
    name.trim_start_matches('/')
}

impl TfTree {
    /// Adds (or replaces) the transforms of one message; a transform with a quaternion of no
    /// length is skipped.
    pub fn insert(&mut self, transforms: &[TransformStamped]) {
        for t in transforms {
            let (tr, r) = (t.transform.translation, t.transform.rotation);
            let q = Quaternion::new(r.w, r.x, r.y, r.z);
            if !(q.norm() > 1e-9 && [tr.x, tr.y, tr.z].iter().all(|v| v.is_finite())) {
                continue;
            }
            let pose = Isometry3::from_parts(Translation3::new(tr.x, tr.y, tr.z), UnitQuaternion::from_quaternion(q));
            self.parent_of.insert(bare(&t.child_frame_id).to_string(), (bare(&t.header.frame_id).to_string(), pose));
        }
    }

    /// Every ancestor of `frame` (itself included) with `frame`'s pose in it.
    fn ancestors(&self, frame: &str) -> Vec<(String, Isometry3<f64>)> {
        let mut out = vec![(frame.to_string(), Isometry3::identity())];
        let mut at = frame.to_string();
        let mut pose = Isometry3::identity();
        for _ in 0..MAX_DEPTH {
            let Some((parent, t)) = self.parent_of.get(&at) else { break };
            pose = t * pose;
            at = parent.clone();
            out.push((at.clone(), pose));
        }
        out
    }

    /// The pose of frame `source` in frame `target` (`T_target_source`), or None when the two are
    /// not connected.
    pub fn lookup(&self, target: &str, source: &str) -> Option<Isometry3<f64>> {
        let (target, source) = (bare(target), bare(source));
        let up_source = self.ancestors(source);
        let up_target = self.ancestors(target);
        up_target.iter().find_map(|(frame, t_frame_target)| {
            up_source
                .iter()
                .find(|(f, _)| f == frame)
                .map(|(_, t_frame_source)| t_frame_target.inverse() * t_frame_source)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::msgs::{Header, Quaternion as Q, Transform, TransformStamped, Vector3};
    use super::*;

    fn t(parent: &str, child: &str, xyz: [f64; 3], q: [f64; 4]) -> TransformStamped {
        TransformStamped {
            header: Header { frame_id: parent.into(), ..Default::default() },
            child_frame_id: child.into(),
            transform: Transform {
                translation: Vector3 { x: xyz[0], y: xyz[1], z: xyz[2] },
                rotation: Q { x: q[0], y: q[1], z: q[2], w: q[3] },
            },
        }
    }

    #[test]
    fn poses_chain_through_the_common_ancestor() {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let mut tree = TfTree::default();
        // base_link -> camera_link (0.5 m up, turned 90 degrees about z) -> optical frame; and
        // base_link -> tool0 elsewhere.
        tree.insert(&[
            t("base_link", "camera_link", [0.0, 0.0, 0.5], [0.0, 0.0, s, s]),
            t("camera_link", "camera_color_optical_frame", [0.1, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
            t("/base_link", "tool0", [0.3, 0.0, 0.2], [0.0, 0.0, 0.0, 1.0]),
        ]);
        let p = tree.lookup("base_link", "camera_color_optical_frame").expect("connected");
        // The optical frame's origin: 0.1 m along camera_link's x, which is base_link's y.
        assert!((p.translation.vector - nalgebra::Vector3::new(0.0, 0.1, 0.5)).norm() < 1e-12);
        let back = tree.lookup("camera_color_optical_frame", "base_link").unwrap();
        assert!(((back * p).to_homogeneous() - nalgebra::Matrix4::identity()).abs().max() < 1e-12);
        // Between two branches: tool0 seen from the camera.
        let c = tree.lookup("tool0", "camera_color_optical_frame").unwrap();
        assert!((c.translation.vector - nalgebra::Vector3::new(-0.3, 0.1, 0.3)).norm() < 1e-12);
        assert!(tree.lookup("base_link", "map").is_none(), "an unknown frame");
        assert!(tree.lookup("base_link", "base_link").unwrap().to_homogeneous() == nalgebra::Matrix4::identity());
        // A zero quaternion is no transform.
        tree.insert(&[t("base_link", "bad", [0.0; 3], [0.0; 4])]);
        assert!(tree.lookup("base_link", "bad").is_none());
    }
}
