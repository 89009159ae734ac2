//! An RGB-D frame and object masks: the inputs of the grasp stage and of the cascade.

use crate::error::{Error, Result};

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
        if rgb.len() != width * height * 3 || depth.len() != width * height {
            return Err(Error::Input(format!(
                "RGB ({} values) and depth ({} values) do not fit a {width} x {height} frame",
                rgb.len(),
                depth.len()
            )));
        }
        Ok(RgbdFrame { width, height, rgb, depth })
    }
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
