//! The segmentation's host-side post-processing: box arithmetic and NMS as torchvision computes
//! them, and the suppression of masks that repeat a kept one.

pub mod boxes;
pub mod repeated_masks;
