//! Grasps: the image grasp `G_i = (x, y, θ, w_open, w_close, Q)` of SS-GD, GR-ConvNet's grasp
//! rectangle, the decoding of network maps into grasps, and the network inputs.
//!
//! The grasp types, from the network's maps to the robot:
//! 1. [`decode::decode`] turns the four maps of one crop into smoothed quality, angle and width
//!    maps; the best quality inside the object's mask is the grasp's pixel.
//! 2. [`ImageGrasp`]: that grasp in frame pixels (`G_i`: centre, angle, opening and closing
//!    widths, jaw, quality).
//! 3. [`stage::ObjectGrasp`]: an `ImageGrasp` with the object it belongs to (index, box, mask
//!    area), what the grasp stage returns.
//! 4. [`crate::pipeline::RobotGrasp`]: an `ImageGrasp` deprojected through the intrinsics and the
//!    hand-eye transform (`G_r`: position in camera and robot frames, yaw, widths in metres),
//!    what the cascade returns, with the full gripper pose of [`pose::Pose`] in both frames.
//!
//! The cascade narrows an opening too wide to squeeze its object ([`opening::fit`], on the
//! object's mask) before the deprojection.
//!
//! Beside them, for evaluation: [`rectangle::Rect`] is GR-ConvNet's `Grasp` (centre, angle,
//! length, width; `From<&ImageGrasp>`), and [`rectangle::GraspPolygon`] its four corners with the
//! rectangle metric's angle and IoU.

pub mod decode;
pub mod input;
pub mod opening;
pub mod pose;
pub mod rectangle;
pub mod stage;

use serde::Serialize;

/// Closing width as a fraction of the opening width (the paper's λ).
pub const DEFAULT_LAMBDA: f32 = 0.4;

/// An error, with the CLI's message, unless the closing-width ratio λ is in (0, 1].
pub fn check_lambda(lambda: f32) -> crate::Result<()> {
    if lambda > 0.0 && lambda <= 1.0 {
        Ok(())
    } else {
        Err(crate::Error::Input(format!("--lambda {lambda} must be in (0, 1]")))
    }
}

/// One grasp in image coordinates.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ImageGrasp {
    /// Column of the grasp centre, pixels.
    pub x: f32,
    /// Row of the grasp centre, pixels.
    pub y: f32,
    /// Gripper rotation in the image, radians (GR-ConvNet's convention: counter-clockwise with
    /// the image row axis pointing down, i.e. the angle of `atan2(sin 2θ, cos 2θ) / 2`).
    pub angle: f32,
    /// Opening width (the rectangle's length), pixels.
    pub width_open: f32,
    /// Closing width `λ · width_open`, pixels.
    pub width_close: f32,
    /// Jaw size (the rectangle's width; GR-ConvNet uses half the opening width), pixels.
    pub jaw: f32,
    /// Smoothed grasp quality at the centre.
    pub quality: f32,
}

impl ImageGrasp {
    /// A grasp at (row, col) with the published convention `jaw = length / 2`.
    pub fn new(row: f32, col: f32, angle: f32, width_open: f32, quality: f32, lambda: f32) -> Self {
        ImageGrasp {
            x: col,
            y: row,
            angle,
            width_open,
            width_close: lambda * width_open,
            jaw: width_open / 2.0,
            quality,
        }
    }

    /// The grasp rectangle's four corners as (x, y), exactly as GR-ConvNet's `Grasp.as_gr`
    /// (computed in f64, as there).
    pub fn rectangle(&self) -> [[f32; 2]; 4] {
        let p = rectangle::GraspPolygon::from_f64(
            self.x as f64,
            self.y as f64,
            self.angle as f64,
            self.width_open as f64,
            self.jaw as f64,
        );
        p.points.map(|c| [c[0] as f32, c[1] as f32])
    }

    /// The closing-width segment across the rectangle's centre, as two (x, y) points.
    pub fn closing_line(&self) -> [[f32; 2]; 2] {
        let (xo, yo) = (self.angle.cos(), self.angle.sin());
        let l = self.width_close / 2.0;
        [[self.x - l * xo, self.y + l * yo], [self.x + l * xo, self.y - l * yo]]
    }
}
