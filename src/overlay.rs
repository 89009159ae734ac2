//! Drawing grasps on the RGB image: each grasp's pre-grasp rectangle (the open gripper's jaws),
//! its closing-width line, and a rank marker, in a colour per rank.

use crate::camera::{Extrinsic, Intrinsics};
use crate::frame::RgbdFrame;
use crate::grasp::ImageGrasp;
use crate::pipeline::Detections;
use crate::workspace::WorkspaceBox;
use image::{Rgb, RgbImage};

const PALETTE: [[u8; 3]; 8] = [
    [255, 40, 40],
    [40, 220, 40],
    [60, 120, 255],
    [255, 200, 0],
    [255, 0, 255],
    [0, 230, 230],
    [255, 128, 0],
    [160, 80, 255],
];

/// A colour per index, cycling.
pub fn colour(i: usize) -> [u8; 3] {
    PALETTE[i % PALETTE.len()]
}

/// Draws a `thickness`-pixel line from `a` to `b` (x, y).
pub fn line(img: &mut RgbImage, a: [f32; 2], b: [f32; 2], c: [u8; 3], thickness: i32) {
    let steps = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil() as i32).max(1);
    for s in 0..=steps {
        let t = s as f32 / steps as f32;
        let (x, y) = ((a[0] + t * (b[0] - a[0])).round() as i32, (a[1] + t * (b[1] - a[1])).round() as i32);
        for dy in -(thickness / 2)..=(thickness - 1) / 2 {
            for dx in -(thickness / 2)..=(thickness - 1) / 2 {
                let (px, py) = (x + dx, y + dy);
                if px >= 0 && py >= 0 && (px as u32) < img.width() && (py as u32) < img.height() {
                    img.put_pixel(px as u32, py as u32, Rgb(c));
                }
            }
        }
    }
}

/// Tints the pixels of `mask` with colour `c` at opacity `alpha`.
pub fn tint(img: &mut RgbImage, mask: &[bool], c: [u8; 3], alpha: f32) {
    for (p, &m) in img.pixels_mut().zip(mask) {
        if m {
            for (v, &ck) in p.0.iter_mut().zip(&c) {
                *v = ((1.0 - alpha) * *v as f32 + alpha * ck as f32) as u8;
            }
        }
    }
}

/// The frame's RGB as an image.
pub fn base(frame: &RgbdFrame) -> RgbImage {
    RgbImage::from_raw(frame.width as u32, frame.height as u32, frame.rgb.clone()).expect("frame buffer fits its size")
}

/// Draws `g` as rank `rank` (0 = first): the rectangle's jaw sides thick, the opening sides
/// thin, the closing-width line across the centre, and `rank + 1` dots beside the centre.
pub fn draw_grasp(img: &mut RgbImage, g: &ImageGrasp, rank: usize) {
    let c = colour(rank);
    let r = g.rectangle();
    line(img, r[0], r[1], c, 1);
    line(img, r[1], r[2], c, 3);
    line(img, r[2], r[3], c, 1);
    line(img, r[3], r[0], c, 3);
    let cl = g.closing_line();
    line(img, cl[0], cl[1], [255, 255, 255], 2);
    for k in 0..=rank.min(9) {
        let p = [g.x + 4.0 + 4.0 * k as f32, g.y - 6.0];
        line(img, p, p, c, 3);
    }
}

/// The frame with each detected object's mask tinted (masks at `mask_thresh`) and each grasp
/// drawn by rank: what `ssgd detect --overlay` writes.
pub fn detections(frame: &RgbdFrame, d: &Detections, mask_thresh: f32) -> RgbImage {
    let mut img = base(frame);
    for (i, o) in d.objects.iter().enumerate() {
        let m: Vec<bool> = o.mask_prob.iter().map(|&p| p > mask_thresh).collect();
        tint(&mut img, &m, colour(i), 0.35);
    }
    for (rank, g) in d.grasps.iter().enumerate() {
        draw_grasp(&mut img, &g.image, rank);
    }
    img
}

/// Draws a circle of radius `r` around (x, y), 2 pixels thick.
pub fn circle(img: &mut RgbImage, x: f32, y: f32, r: f32, c: [u8; 3]) {
    let steps = (r * 8.0).ceil().max(16.0) as usize;
    let at = |k: usize| {
        let t = k as f32 / steps as f32 * std::f32::consts::TAU;
        [x + r * t.cos(), y + r * t.sin()]
    };
    for k in 0..steps {
        line(img, at(k), at(k + 1), c, 2);
    }
}

/// Draws the outline of `mask` (the image's size, true = inside) in colour `c`, 2 pixels thick:
/// its pixels with a 4-neighbour outside it or on the image's edge, and the next pixel inward.
pub fn outline(img: &mut RgbImage, mask: &[bool], c: [u8; 3]) {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let inside =
        |x: i64, y: i64| x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h && mask[y as usize * w + x as usize];
    let edge = |x: i64, y: i64| {
        inside(x, y) && [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|&(dx, dy)| !inside(x + dx, y + dy))
    };
    let mut paint = vec![false; w * h];
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            if edge(x, y) {
                for (dx, dy) in [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)] {
                    if inside(x + dx, y + dy) {
                        paint[(y + dy) as usize * w + (x + dx) as usize] = true;
                    }
                }
            }
        }
    }
    for (p, _) in img.pixels_mut().zip(&paint).filter(|(_, &m)| m) {
        p.0 = c;
    }
}

/// Draws the edges of the robot-frame workspace box `b` as the camera `intr`, posed by
/// `extrinsic`, sees them (white, 2 pixels), so that a user can check the box against the scene.
pub fn workspace_box(img: &mut RgbImage, b: &WorkspaceBox, intr: &Intrinsics, extrinsic: &Extrinsic) {
    let (w, h) = (img.width() as f64, img.height() as f64);
    for (p, q) in b.image_edges(intr, extrinsic) {
        // Each edge clipped to the image (Liang-Barsky), so that one seen from nearby does not
        // take a million steps.
        let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
        let (mut t0, mut t1) = (0f64, 1f64);
        // Each bound as den * t <= num.
        for (num, den) in [(p[0] + 1.0, -dx), (w - p[0], dx), (p[1] + 1.0, -dy), (h - p[1], dy)] {
            if den == 0.0 {
                if num < 0.0 {
                    t1 = -1.0;
                }
            } else if den < 0.0 {
                t0 = t0.max(num / den);
            } else {
                t1 = t1.min(num / den);
            }
        }
        if t0 <= t1 {
            let at = |t: f64| [(p[0] + t * dx) as f32, (p[1] + t * dy) as f32];
            line(img, at(t0), at(t1), [255, 255, 255], 2);
        }
    }
}
