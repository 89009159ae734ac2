//! The grasp networks' per-object inputs on the host: each object's crop of the frame (the
//! window of [`Crop::around`]) sampled as the Mask-D kernel samples it
//! ([`crate::backend::cpu::mask_d`], which also normalises the channels).

use crate::backend::cpu::mask_d::sample_crop;
use crate::core::sampling::Crop;
use crate::core::tensor::Tensor;
use crate::frame::{Mask, RgbdFrame};

/// The frame's RGB (0-255) and depth (m) resampled over `crop` (bilinear), and `mask` at the
/// nearest pixel.
pub fn crop_frame(frame: &RgbdFrame, mask: &Mask, crop: &Crop) -> (Vec<f32>, Vec<f32>, Vec<bool>) {
    let rgb: Vec<f32> = frame.rgb.iter().map(|&v| v as f32).collect();
    sample_crop(&rgb, &frame.depth, frame.width, frame.height, crop, |x, y| mask.data[y * frame.width + x])
}

/// The crops as a `[K, 3]` tensor of (x0, y0, scale).
pub fn crops_tensor(crops: &[Crop]) -> Tensor {
    Tensor::new(&[crops.len(), 3], crops.iter().flat_map(|c| [c.x0, c.y0, c.scale]).collect())
        .expect("three values per crop")
}
