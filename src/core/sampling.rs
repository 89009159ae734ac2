//! The sampling rules shared by the kernels and the host code: torchvision's bilinear taps of
//! `interpolate(align_corners=False)` and its pasting of a mask into the image
//! (`paste_masks_in_image`), the square crop windows of the grasp stage, and the 4-neighbourhood
//! of a pixel in a row-major grid.

use super::Box4;

/// The 4-neighbours (left, right, up, down) of pixel `i` of a row-major `width` x `height` grid,
/// `None` past the grid's edge.
pub fn four_neighbours(i: usize, width: usize, height: usize) -> [Option<usize>; 4] {
    let (x, y) = (i % width, i / width);
    [
        (x > 0).then(|| i - 1),
        (x + 1 < width).then(|| i + 1),
        (y > 0).then(|| i - width),
        (y + 1 < height).then(|| i + width),
    ]
}

/// PyTorch's bilinear source taps for output index `o` (align_corners=False):
/// the two input indices and the weight of the second.
pub fn bilinear_taps(o: usize, scale: f32, input: usize) -> (usize, usize, f32) {
    let src = ((o as f32 + 0.5) * scale - 0.5).max(0.0);
    let i0 = (src as usize).min(input - 1);
    let i1 = if i0 < input - 1 { i0 + 1 } else { i0 };
    (i0, i1, src - i0 as f32)
}

/// One mask pasted into the image as torchvision's `paste_masks_in_image` does it: the `m x m`
/// map padded by one, its box expanded to match and truncated to integers, bilinear-resized to
/// the box. [`PastedMask::at`] evaluates one image pixel without building the image.
pub struct PastedMask {
    padded: Vec<f32>,
    pm: usize,
    bx: [i64; 4],
    scale: (f32, f32),
    size: (usize, usize),
}

impl PastedMask {
    /// The paste of `mask` (`m x m`) at box `b` (image pixels) into an `h x w` image.
    pub fn new(mask: &[f32], m: usize, b: &Box4, h: usize, w: usize) -> Self {
        let pm = m + 2;
        let mut padded = vec![0.0f32; pm * pm];
        for y in 0..m {
            padded[(y + 1) * pm + 1..(y + 1) * pm + 1 + m].copy_from_slice(&mask[y * m..(y + 1) * m]);
        }
        let bx = expanded_box(b, m);
        let bw = (bx[2] - bx[0] + 1).max(1) as usize;
        let bh = (bx[3] - bx[1] + 1).max(1) as usize;
        PastedMask { padded, pm, bx, scale: (pm as f32 / bh as f32, pm as f32 / bw as f32), size: (h, w) }
    }

    /// The image columns and rows of the box that lie inside the image.
    fn extent(&self) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let (h, w) = (self.size.0 as i64, self.size.1 as i64);
        let span =
            |lo: i64, hi: i64, n: i64| lo.clamp(0, n) as usize..(hi + 1).clamp(0, n).max(lo.clamp(0, n)) as usize;
        (span(self.bx[0], self.bx[2], w), span(self.bx[1], self.bx[3], h))
    }

    /// The bilinear taps of image column `x` (inside the box).
    fn x_taps(&self, x: usize) -> (usize, usize, f32) {
        bilinear_taps((x as i64 - self.bx[0]) as usize, self.scale.1, self.pm)
    }

    /// The bilinear taps of image row `y` (inside the box).
    fn y_taps(&self, y: usize) -> (usize, usize, f32) {
        bilinear_taps((y as i64 - self.bx[1]) as usize, self.scale.0, self.pm)
    }

    /// The padded map sampled at row taps `(ya, yb, ly)` and column taps `(xa, xb, lx)`.
    #[inline]
    fn sample(&self, (ya, yb, ly): (usize, usize, f32), (xa, xb, lx): (usize, usize, f32)) -> f32 {
        let (p, pm) = (&self.padded, self.pm);
        (1.0 - ly) * ((1.0 - lx) * p[ya * pm + xa] + lx * p[ya * pm + xb])
            + ly * ((1.0 - lx) * p[yb * pm + xa] + lx * p[yb * pm + xb])
    }

    /// The pasted probability at image pixel (x, y) (0 outside the box or the image).
    pub fn at(&self, x: usize, y: usize) -> f32 {
        let (xs, ys) = self.extent();
        if !xs.contains(&x) || !ys.contains(&y) {
            return 0.0;
        }
        self.sample(self.y_taps(y), self.x_taps(x))
    }

    /// Writes the paste into `out` (`h x w`, row-major) inside the box, leaving the rest as it is;
    /// the column taps are computed once per column.
    pub fn paste_into(&self, out: &mut [f32]) {
        let (xs, ys) = self.extent();
        let w = self.size.1;
        let taps: Vec<_> = xs.clone().map(|x| self.x_taps(x)).collect();
        for y in ys {
            let ty = self.y_taps(y);
            for (o, &tx) in out[y * w + xs.start..y * w + xs.end].iter_mut().zip(&taps) {
                *o = self.sample(ty, tx);
            }
        }
    }
}

/// torchvision's `expand_boxes` by (m + 2) / m then `.to(int64)` (truncation toward zero).
pub fn expanded_box(b: &Box4, m: usize) -> [i64; 4] {
    let scale = (m + 2) as f32 / m as f32;
    let (wh, hh) = ((b[2] - b[0]) * 0.5 * scale, (b[3] - b[1]) * 0.5 * scale);
    let (xc, yc) = ((b[2] + b[0]) * 0.5, (b[3] + b[1]) * 0.5);
    [(xc - wh) as i64, (yc - hh) as i64, (xc + wh) as i64, (yc + hh) as i64]
}

/// torchvision `paste_masks_in_image` for one `m x m` mask probability map and its box (image
/// pixels): the image-sized probabilities.
pub fn paste_mask(mask: &[f32], m: usize, b: &Box4, h: usize, w: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; h * w];
    PastedMask::new(mask, m, b, h, w).paste_into(&mut out);
    out
}

/// The least side, in frame pixels, of a grasp crop resampled to `size` pixels for a network
/// trained at focal lengths `trained` (None: `size`) on a camera of focal length `fx`: the
/// crop's pixels then have the trained focal length (`size` itself when `fx` is in the range).
pub fn crop_side(size: usize, trained: Option<[f64; 2]>, fx: f64) -> usize {
    match trained {
        Some([lo, hi]) if fx > 0.0 => ((size as f64) * fx / fx.clamp(lo, hi)).round().max(1.0) as usize,
        _ => size,
    }
}

/// A square window of the frame resampled to `size x size`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Crop {
    /// Left column of the window in the frame.
    pub x0: f32,
    /// Top row of the window in the frame.
    pub y0: f32,
    /// Frame pixels per crop pixel (`min_side / size` of [`Crop::around`] unless the object is
    /// larger).
    pub scale: f32,
    /// Crop side, pixels.
    pub size: usize,
}

impl Crop {
    /// The crop of side `size` over a window of `min_side` frame pixels centred on `bbox`
    /// (`[x0, y0, x1, y1]` inclusive), enlarged to the box's longer side when that exceeds
    /// `min_side`, and shifted to stay inside the frame where the frame is large enough.
    pub fn around(bbox: [usize; 4], frame_w: usize, frame_h: usize, size: usize, min_side: usize) -> Self {
        let (bw, bh) = (bbox[2] + 1 - bbox[0], bbox[3] + 1 - bbox[1]);
        let side = min_side.max(bw).max(bh);
        let place = |lo: usize, hi: usize, extent: usize| -> f32 {
            let centre = (lo + hi + 1) as f32 / 2.0;
            let start = (centre - side as f32 / 2.0).round();
            if side <= extent {
                start.clamp(0.0, (extent - side) as f32)
            } else {
                (extent as f32 - side as f32) / 2.0
            }
        };
        Crop {
            x0: place(bbox[0], bbox[2], frame_w),
            y0: place(bbox[1], bbox[3], frame_h),
            scale: side as f32 / size as f32,
            size,
        }
    }

    /// The frame position (x, y) of crop pixel (u, v), pixel centres aligned.
    pub fn to_frame(&self, u: f32, v: f32) -> (f32, f32) {
        (self.x0 + (u + 0.5) * self.scale - 0.5, self.y0 + (v + 0.5) * self.scale - 0.5)
    }

    /// A frame-sized map (`frame_w x frame_h`, row-major) seen through the crop: each of the
    /// `size x size` crop pixels takes the value of the frame pixel nearest to it (clamped into
    /// the frame).
    pub fn sample_nearest(&self, map: &[bool], frame_w: usize, frame_h: usize) -> Vec<bool> {
        (0..self.size * self.size)
            .map(|i| {
                let (x, y) = self.to_frame((i % self.size) as f32, (i / self.size) as f32);
                map[nearest_index(y, frame_h) * frame_w + nearest_index(x, frame_w)]
            })
            .collect()
    }
}

/// The index of the pixel nearest to coordinate `p` along an axis of `n > 0` pixels: `p` rounded,
/// clamped into `0..n` (0 for NaN).
pub fn nearest_index(p: f32, n: usize) -> usize {
    (p.round().max(0.0) as usize).min(n - 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A crop of a frame-sized map takes each crop pixel's nearest frame pixel: at scale 1 the
    /// window itself, at scale 2 every other pixel, and past the frame's edge the edge pixel.
    #[test]
    fn a_crop_samples_its_nearest_frame_pixels() {
        let (w, h) = (8, 6);
        let map: Vec<bool> = (0..w * h).map(|i| (i % w) >= 5 || (i / w) == 0).collect();
        let one = Crop { x0: 4.0, y0: 0.0, scale: 1.0, size: 2 };
        assert_eq!(one.sample_nearest(&map, w, h), vec![true, true, false, true]);
        let two = Crop { x0: 0.0, y0: 0.0, scale: 2.0, size: 3 };
        // Crop pixel (u, v) -> frame (2u + 0.5, 2v + 0.5), rounded up: columns and rows 1, 3, 5
        // (row 0, all true, is never sampled).
        assert_eq!(two.sample_nearest(&map, w, h), vec![false, false, true, false, false, true, false, false, true]);
        let past = Crop { x0: 6.0, y0: 4.0, scale: 1.0, size: 3 };
        assert_eq!(past.sample_nearest(&map, w, h), vec![true; 9], "clamped to the last column and row");
    }

    /// The row-by-row paste equals the per-pixel sampler everywhere, for boxes inside, across
    /// the edges of and outside the image.
    #[test]
    fn paste_equals_the_per_pixel_sampler() {
        let m = 5;
        let mask: Vec<f32> = (0..m * m).map(|i| (i as f32 * 0.37).sin().abs()).collect();
        let (h, w) = (17, 23);
        for b in [
            [3.0, 2.0, 12.5, 9.0],
            [-4.0, -3.0, 6.0, 5.0],
            [15.0, 10.0, 30.0, 25.0],
            [30.0, 30.0, 40.0, 40.0],
            [2.0, 2.0, 2.5, 2.5],
        ] {
            let pasted = paste_mask(&mask, m, &b, h, w);
            let p = PastedMask::new(&mask, m, &b, h, w);
            for y in 0..h {
                for x in 0..w {
                    assert_eq!(pasted[y * w + x].to_bits(), p.at(x, y).to_bits(), "box {b:?} at ({x}, {y})");
                }
            }
        }
    }
}
