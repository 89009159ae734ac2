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
//!
//! Its parts: `plane` fits the support plane and measures each pixel's height above it,
//! `depth_objects` finds the raised patches that no detection covers, `parts` finds touching masks
//! that are parts of one object, and `regions` holds the connected-patch and box helpers.

mod depth_objects;
mod parts;
mod plane;
mod regions;
mod robot_box;

pub use depth_objects::DepthObject;
pub use parts::{first_part_of, Contact};
pub use plane::{Relief, SupportPlane};
pub use robot_box::{WorkspaceBox, MIN_INSIDE_SHARE};

use crate::camera::Intrinsics;
use crate::core::error::{Error, Result};
use crate::frame::has_depth;
use nalgebra::Vector3;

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
    /// Give touching masks that are parts of one object (one height and one colour where they
    /// meet: [`Contact::one_object`]) one grasp, that of the first of them left with one (in
    /// object order: by score, depth objects last).
    pub merge_parts: bool,
    /// Detections scored from this up to the segmentation's score threshold stand for no object
    /// by themselves, but confirm a depth object: the uncovered part of a detected object's core
    /// that touches the detections along too long a stretch to count as another object by its
    /// shape alone is one when such a detection and the part each cover half of the other. At or
    /// above the score threshold: none (the segmentation then runs at its own threshold).
    pub confirm_score: f32,
}

impl WorkspacePrior {
    /// Fails, with the CLI's message, on a plane tolerance or object height outside (0, 1)
    /// metres, a confirming score or pixel share outside [0, 1], or a negative margin or area.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Input(m));
        for (name, v) in [("--plane-tolerance", self.plane_tolerance_m), ("--min-height", self.min_height_m)] {
            if !(v.is_finite() && v > 0.0 && v < 1.0) {
                return bad(format!("{name} {v} must be in (0, 1) metres"));
            }
        }
        if !(0.0..=1.0).contains(&self.confirm_score) {
            return bad(format!("--confirm-score {} must be in [0, 1]", self.confirm_score));
        }
        if !(0.0..=1.0).contains(&self.min_above_fraction) {
            return bad(format!("the share of pixels above the plane {} must be in [0, 1]", self.min_above_fraction));
        }
        for (name, v) in [("support region margin", self.region_margin_px), ("least depth object", self.min_object_px)]
        {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("the {name} {v} must be a number of pixels at or above 0"));
            }
        }
        Ok(())
    }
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
            merge_parts: true,
            confirm_score: 0.7,
        }
    }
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

/// Detections the workspace prior dropped, by reason ([`Verdict`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Dropped {
    /// Too few pixels above the support plane ([`Verdict::Flat`]).
    pub flat: usize,
    /// The foot outside the support region ([`Verdict::OffSupport`]).
    pub off_support: usize,
    /// Mostly outside the user's workspace mask ([`Verdict::OutsideMask`]).
    pub outside_mask: usize,
    /// Mostly outside the user's workspace box in the robot frame ([`WorkspaceBox::excludes`]).
    pub outside_box: usize,
}

impl Dropped {
    /// The counts of `verdicts`.
    pub fn of(verdicts: &[Verdict]) -> Self {
        let count = |v: Verdict| verdicts.iter().filter(|&&x| x == v).count();
        Dropped {
            flat: count(Verdict::Flat),
            off_support: count(Verdict::OffSupport),
            outside_mask: count(Verdict::OutsideMask),
            outside_box: 0,
        }
    }
}

/// How well the support surface explains a frame: whether its verdicts are used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SurfaceFit {
    /// The prior is off (or there was nothing to judge).
    Off,
    /// The depth holds no plane: only the user's workspace mask applies.
    NoPlane,
    /// The plane explains the frame: its verdicts apply and it adds depth objects.
    Fits,
    /// The plane explains the frame badly ([`SurfaceFit::judge`]): its verdicts are set aside
    /// (the detections kept, but for the user mask's), and it adds no depth objects.
    Poor,
}

/// Detections off the support region from which a plane may explain a frame badly.
const POOR_FIT_MIN_OFF: usize = 2;

impl SurfaceFit {
    /// The fit of a plane whose verdicts on the frame's detections are `verdicts`: poor when at
    /// least half of the detections it judges (those inside the user's mask), and at least
    /// `POOR_FIT_MIN_OFF` (2), lie off its support region: a plane fitted to another surface than
    /// the one the objects stand on, or a support region that the objects cover and split.
    pub fn judge(verdicts: &[Verdict]) -> Self {
        let judged = verdicts.iter().filter(|&&v| v != Verdict::OutsideMask).count();
        let off = verdicts.iter().filter(|&&v| v == Verdict::OffSupport).count();
        if off >= POOR_FIT_MIN_OFF && 2 * off >= judged {
            SurfaceFit::Poor
        } else {
            SurfaceFit::Fits
        }
    }

    /// Its name in the JSON (`workspace.verdict`).
    pub fn name(self) -> &'static str {
        match self {
            SurfaceFit::Off => "off",
            SurfaceFit::NoPlane => "no_plane",
            SurfaceFit::Fits => "fits",
            SurfaceFit::Poor => "poor_fit",
        }
    }
}

impl WorkspacePrior {
    /// The score the segmentation must run down to for unsure detections that confirm depth
    /// objects, given its own score threshold: None when nothing would be confirmed (the prior or
    /// the depth objects off, or `confirm_score` not under the threshold).
    pub fn confirming_under(&self, score_thresh: f32) -> Option<f32> {
        (self.enabled && self.depth_objects && self.confirm_score < score_thresh).then_some(self.confirm_score)
    }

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

/// Scenes the parts' tests share.
#[cfg(test)]
mod fixtures {
    use super::SupportPlane;
    use crate::camera::{Extrinsic, Intrinsics};

    /// The support plane of depth `d` (`w x h`, seen by `intr`) as the tests fit it: 8 mm
    /// tolerance, the camera frame as the robot frame.
    pub(crate) fn plane_of(d: &[f32], w: usize, h: usize, intr: &Intrinsics) -> SupportPlane {
        SupportPlane::fit(d, w, h, intr, 0.008, &Extrinsic::default()).expect("a plane")
    }

    /// A 160 x 120 camera looking straight down at a table 1 m away that covers the middle
    /// (columns 40..120), a floor 1.7 m away around it, and a 5 cm tall box on the table.
    pub(crate) fn scene() -> (Vec<f32>, Intrinsics, usize, usize) {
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
    pub(crate) fn raise(d: &mut [f32], w: usize, xs: std::ops::Range<usize>, ys: std::ops::Range<usize>, z: f32) {
        for y in ys {
            d[y * w + xs.start..y * w + xs.end].fill(z);
        }
    }

    pub(crate) fn rect_mask(w: usize, h: usize, xs: std::ops::Range<usize>, ys: std::ops::Range<usize>) -> Vec<bool> {
        (0..w * h).map(|i| xs.contains(&(i % w)) && ys.contains(&(i / w))).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::fixtures::{plane_of, raise, rect_mask, scene};
    use super::*;

    #[test]
    fn unsure_detections_are_asked_for_only_where_they_can_confirm() {
        let p = WorkspacePrior::default();
        assert_eq!(p.confirming_under(0.9), Some(0.7));
        assert_eq!(p.confirming_under(0.7), None, "not under the threshold");
        assert_eq!(WorkspacePrior { depth_objects: false, ..p.clone() }.confirming_under(0.9), None);
        assert_eq!(WorkspacePrior { enabled: false, ..p }.confirming_under(0.9), None);
    }

    #[test]
    fn the_table_above_the_floor_is_the_support() {
        let (d, intr, w, h) = scene();
        // The floor holds more points than the table: the nearer parallel plane still wins.
        let plane = plane_of(&d, w, h, &intr);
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
        let plane = plane_of(&d, w, h, &intr);
        let prior = WorkspacePrior::default();
        assert_eq!(prior.judge(&rect_mask(w, h, 5..25, 30..60), &d, w, &intr, Some(&plane)), Verdict::OffSupport);
    }

    #[test]
    fn a_plane_with_most_detections_off_its_region_fits_poorly() {
        use Verdict::{Flat, Object, OffSupport, OutsideMask};
        let fit = SurfaceFit::judge;
        assert_eq!(fit(&[]), SurfaceFit::Fits, "nothing to judge");
        assert_eq!(
            fit(&[Object, Flat, Flat, Object]),
            SurfaceFit::Fits,
            "flat detections: texture on the table it explains"
        );
        assert_eq!(fit(&[OffSupport]), SurfaceFit::Fits, "one chair past the table");
        assert_eq!(fit(&[Object, Object, OffSupport, Object, OffSupport]), SurfaceFit::Fits, "2 of 5 off");
        assert_eq!(fit(&[Object, OffSupport, OffSupport, Object]), SurfaceFit::Poor, "half off");
        assert_eq!(fit(&[OffSupport; 5]), SurfaceFit::Poor, "every detection off: the frame the prior emptied");
        assert_eq!(fit(&[Flat, Flat, Flat, OffSupport, OffSupport, OffSupport]), SurfaceFit::Poor);
        // The user's mask is the user's word: detections outside it are not the plane's to judge.
        assert_eq!(fit(&[OutsideMask, OutsideMask, OutsideMask, OffSupport, OffSupport, Object]), SurfaceFit::Poor);
        assert_eq!(fit(&[OutsideMask, OutsideMask, Object, Object, Object, OffSupport]), SurfaceFit::Fits);
        assert_eq!(
            Dropped::of(&[Flat, OutsideMask, OffSupport, Flat, Object]),
            Dropped { flat: 2, off_support: 1, outside_mask: 1, outside_box: 0 }
        );
    }
}
