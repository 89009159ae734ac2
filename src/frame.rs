//! An RGB-D frame and object masks: the inputs of the grasp stage and of the cascade.

use crate::core::error::{Error, Result};
use crate::core::sampling::four_neighbours;

/// The largest image side ssgd accepts (pixels), in frames and in every image or depth file it
/// reads: checked before anything of that size is allocated, so that a corrupt or hostile header
/// cannot ask for gigabytes. 8192 covers every depth camera's colour stream (RealSense: 1920).
pub const MAX_SIDE: usize = 8192;

/// A colour image and a registered depth map of the same size.
#[derive(Clone, Debug)]
pub struct RgbdFrame {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// RGB, 8 bits per channel, row-major, interleaved (`height * width * 3`).
    pub rgb: Vec<u8>,
    /// Depth in metres, row-major (`height * width`); 0 or NaN marks a hole.
    pub depth: Vec<f32>,
}

impl RgbdFrame {
    /// A frame, checking that the buffers fit the size.
    pub fn new(width: usize, height: usize, rgb: Vec<u8>, depth: Vec<f32>) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(Error::Input("the image is empty".into()));
        }
        check_side(width, height, "the frame")?;
        if rgb.len() != width * height * 3 || depth.len() != width * height {
            return Err(Error::Input(format!(
                "RGB ({} values) and depth ({} values) do not fit a {width} x {height} frame",
                rgb.len(),
                depth.len()
            )));
        }
        Ok(RgbdFrame { width, height, rgb, depth })
    }

    /// Fills the depth's holes in place ([`fill_depth_holes`]); returns the number of pixels filled.
    pub fn fill_depth_holes(&mut self) -> Result<usize> {
        fill_depth_holes(&mut self.depth, self.width, self.height)
    }

    /// A copy of the depth with its holes filled ([`fill_depth_holes`]), and the number of pixels
    /// filled; the frame keeps its holes.
    pub fn filled_depth(&self) -> Result<(Vec<f32>, usize)> {
        let mut depth = self.depth.clone();
        let holes = fill_depth_holes(&mut depth, self.width, self.height)?;
        Ok((depth, holes))
    }

    /// Fails when the median valid depth lies outside [`PLAUSIBLE_DEPTH_M`], naming the likely
    /// cause: millimetres taken for metres (or a depth scale of 1), or metres taken for
    /// millimetres. The median is that of an even sample of at most 16,384 valid pixels.
    pub fn check_depth_units(&self) -> Result<()> {
        let step = (self.depth.len() / 16_384).max(1);
        let mut v: Vec<f32> = self.depth.iter().step_by(step).copied().filter(|&d| has_depth(d)).collect();
        if v.is_empty() {
            return Err(Error::Input("the depth has no valid pixel (all zero or NaN)".into()));
        }
        let mid = v.len() / 2;
        let median = *v.select_nth_unstable_by(mid, f32::total_cmp).1;
        let (lo, hi) = PLAUSIBLE_DEPTH_M;
        let cause = if median < lo {
            "metres read as millimetres? A depth PNG must hold units of --depth-scale metres (0.001: millimetres), a float depth (.npy, TIFF, numpy float32) metres"
        } else if median > hi {
            "millimetres given as metres? A float depth (.npy, TIFF, numpy float32) must be in metres; a millimetre PNG needs --depth-scale 0.001"
        } else {
            return Ok(());
        };
        Err(Error::Input(format!(
            "the depth's median is {median} m, implausible for a tabletop camera ({lo} to {hi} m): {cause}"
        )))
    }
}

/// The range, metres, in which the median depth of a tabletop RGB-D frame must lie
/// ([`RgbdFrame::check_depth_units`]): a depth camera's working range, 10 cm to 5 m.
pub const PLAUSIBLE_DEPTH_M: (f32, f32) = (0.1, 5.0);

/// Fails unless `width` and `height` are at most [`MAX_SIDE`]; `what` names the image.
pub fn check_side(width: usize, height: usize, what: &str) -> Result<()> {
    if width > MAX_SIDE || height > MAX_SIDE {
        return Err(Error::Input(format!(
            "{what} is {width} x {height} pixels, larger than ssgd reads ({MAX_SIDE} pixels a side at most)"
        )));
    }
    Ok(())
}

/// A binary object mask over a frame, with its bounding box.
#[derive(Clone, Debug, PartialEq)]
pub struct Mask {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `height * width` flags, row-major.
    pub data: Vec<bool>,
}

impl Mask {
    /// A mask, checking its size.
    pub fn new(width: usize, height: usize, data: Vec<bool>) -> Result<Self> {
        if data.len() != width * height {
            return Err(Error::Input(format!("mask of {} values does not fit {width} x {height}", data.len())));
        }
        Ok(Mask { width, height, data })
    }

    /// A mask covering the whole frame.
    pub fn full(width: usize, height: usize) -> Self {
        Mask { width, height, data: vec![true; width * height] }
    }

    /// Number of set pixels.
    pub fn area(&self) -> usize {
        self.data.iter().filter(|&&m| m).count()
    }

    /// `[x_min, y_min, x_max, y_max]` (inclusive) of the set pixels, or None when empty.
    pub fn bbox(&self) -> Option<[usize; 4]> {
        let mut b: Option<[usize; 4]> = None;
        for (i, _) in self.data.iter().enumerate().filter(|(_, &m)| m) {
            let (x, y) = (i % self.width, i / self.width);
            b = Some(match b {
                None => [x, y, x, y],
                Some([x0, y0, x1, y1]) => [x0.min(x), y0.min(y), x1.max(x), y1.max(y)],
            });
        }
        b
    }
}

/// An interleaved 8-bit RGB image as a `[1, 3, H, W]` tensor in [0, 1].
pub fn image_tensor(width: usize, height: usize, rgb: &[u8]) -> crate::Tensor {
    let n = width * height;
    crate::Tensor::from_fn(&[1, 3, height, width], |i| rgb[(i % n) * 3 + i / n] as f32 / 255.0)
}

/// The segmentation's depth input (RGB-D weights): `clip(d - mean(d), -1, 1)` over the whole
/// hole-filled frame, metres, the grasp network's normalisation (`seg_reference.depth_channel`).
pub fn depth_channel(filled_depth: &[f32]) -> Vec<f32> {
    let mean = (filled_depth.iter().map(|&d| d as f64).sum::<f64>() / filled_depth.len().max(1) as f64) as f32;
    filled_depth.iter().map(|&d| (d - mean).clamp(-1.0, 1.0)).collect()
}

/// Interleaved 8-bit RGB and a hole-filled depth map as a `[1, 4, H, W]` tensor: RGB in [0, 1],
/// then [`depth_channel`].
pub fn rgbd_image_tensor(width: usize, height: usize, rgb: &[u8], filled_depth: &[f32]) -> crate::Tensor {
    let n = width * height;
    let d = depth_channel(filled_depth);
    crate::Tensor::from_fn(&[1, 4, height, width], |i| match i / n {
        3 => d[i % n],
        c => rgb[(i % n) * 3 + c] as f32 / 255.0,
    })
}

/// Whether a depth value (metres) is a measurement: finite and positive (0, NaN and infinity
/// are holes).
pub fn has_depth(d: f32) -> bool {
    d.is_finite() && d > 0.0
}

/// Fills depth holes (0, NaN or infinite) from their nearest valid neighbours, in breadth-first
/// order from the valid pixels (each hole takes the mean of its already-known 4-neighbours).
/// Returns the number of pixels filled; fails when the map has no valid depth at all.
pub fn fill_depth_holes(depth: &mut [f32], width: usize, height: usize) -> Result<usize> {
    let mut known: Vec<bool> = depth.iter().map(|&d| has_depth(d)).collect();
    if !known.iter().any(|&k| k) {
        return Err(Error::Input("the depth map has no valid pixel (all zero or NaN)".into()));
    }
    let neighbours = |i: usize| four_neighbours(i, width, height);
    let mut queue: std::collections::VecDeque<usize> =
        (0..depth.len()).filter(|&i| !known[i] && neighbours(i).iter().flatten().any(|&n| known[n])).collect();
    let mut queued: Vec<bool> = vec![false; depth.len()];
    queue.iter().for_each(|&i| queued[i] = true);
    let mut filled = 0;
    while let Some(i) = queue.pop_front() {
        let (mut sum, mut n) = (0.0f64, 0);
        for &j in neighbours(i).iter().flatten() {
            if known[j] {
                sum += depth[j] as f64;
                n += 1;
            } else if !queued[j] {
                queued[j] = true;
                queue.push_back(j);
            }
        }
        depth[i] = (sum / n as f64) as f32;
        known[i] = true;
        filled += 1;
    }
    Ok(filled)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn implausible_depth_units_are_named() {
        let frame = |d: f32| RgbdFrame::new(4, 3, vec![0; 36], vec![d; 12]).unwrap();
        assert!(frame(0.7).check_depth_units().is_ok());
        let e = frame(0.001).check_depth_units().unwrap_err().to_string();
        assert!(e.contains("0.001 m") && e.contains("metres read as millimetres"), "{e}");
        let e = frame(700.0).check_depth_units().unwrap_err().to_string();
        assert!(e.contains("700 m") && e.contains("millimetres given as metres"), "{e}");
        // Holes do not count: a frame mostly of holes with valid pixels at 0.9 m is plausible.
        let mut d = vec![0.0; 12];
        d[5] = 0.9;
        assert!(RgbdFrame::new(4, 3, vec![0; 36], d).unwrap().check_depth_units().is_ok());
    }

    #[test]
    fn holes_take_neighbour_depth() {
        let mut d = vec![1.0, 0.0, f32::NAN, 3.0, 1.0, 0.0];
        let n = fill_depth_holes(&mut d, 3, 2).unwrap();
        assert_eq!(n, 3);
        assert!(d.iter().all(|&v| has_depth(v)), "{d:?}");
        assert_eq!(d[1], 1.0);
        assert!(fill_depth_holes(&mut [0.0, f32::NAN], 2, 1).is_err());
    }

    #[test]
    fn bbox_and_area() {
        let m = Mask::new(4, 3, vec![false, false, false, false, false, true, true, false, false, true, false, false])
            .unwrap();
        assert_eq!(m.bbox(), Some([1, 1, 2, 2]));
        assert_eq!(m.area(), 3);
        assert_eq!(Mask::new(2, 2, vec![false; 4]).unwrap().bbox(), None);
    }
}
