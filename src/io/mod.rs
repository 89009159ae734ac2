//! Files in and out: atomic writes, `.npy` arrays, images (RGB, depth, masks, instance ids,
//! whole RGB-D frames).

pub mod files;
pub mod image;
pub mod npy;
