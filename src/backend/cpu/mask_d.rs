//! The Mask-D kernel on the CPU: each object's RGB-D crop resampled from the frame, its mask
//! pasted from the segmentation, and the channels normalised as the grasp networks take them
//! (SS-GD's Mask-D, its RGB-D ablation, GR-ConvNet's depth-then-RGB).

use crate::backend::kernels::MaskDDims;
use crate::core::error::Result;
use crate::core::sampling::{Crop, PastedMask};
use crate::core::shapes::{InputLayout, MaskD, MaskSource};
use crate::core::tensor::Tensor;
use rayon::prelude::*;

/// Mean of f32 values, accumulated in f64.
fn mean(v: impl Iterator<Item = f32>) -> f32 {
    let (s, n) = v.fold((0.0f64, 0usize), |(s, n), x| (s + x as f64, n + 1));
    if n == 0 {
        0.0
    } else {
        (s / n as f64) as f32
    }
}

/// Bilinear sample of channel `c` of an interleaved `w x h x ch` image at (x, y), clamped at
/// the borders.
fn sample(data: &[f32], w: usize, h: usize, ch: usize, c: usize, x: f32, y: f32) -> f32 {
    let x = x.clamp(0.0, (w - 1) as f32);
    let y = y.clamp(0.0, (h - 1) as f32);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let at = |xx: usize, yy: usize| data[(yy * w + xx) * ch + c];
    (1.0 - fy) * ((1.0 - fx) * at(x0, y0) + fx * at(x1, y0)) + fy * ((1.0 - fx) * at(x0, y1) + fx * at(x1, y1))
}

/// RGB (interleaved, 0-255) and depth (m) of a `w x h` frame resampled over `crop` (bilinear),
/// and the mask `mask_at(x, y)` at the nearest frame pixel.
pub fn sample_crop(
    rgb: &[f32],
    depth: &[f32],
    w: usize,
    h: usize,
    crop: &Crop,
    mask_at: impl Fn(usize, usize) -> bool,
) -> (Vec<f32>, Vec<f32>, Vec<bool>) {
    let s = crop.size;
    let mut out_rgb = vec![0.0f32; s * s * 3];
    let mut out_d = vec![0.0f32; s * s];
    let mut out_m = vec![false; s * s];
    for v in 0..s {
        for u in 0..s {
            let (x, y) = crop.to_frame(u as f32, v as f32);
            let i = v * s + u;
            for c in 0..3 {
                out_rgb[i * 3 + c] = sample(rgb, w, h, 3, c, x, y);
            }
            out_d[i] = sample(depth, w, h, 1, 0, x, y);
            let (xi, yi) = (
                (x + 0.5).floor().clamp(0.0, (w - 1) as f32) as usize,
                (y + 0.5).floor().clamp(0.0, (h - 1) as f32) as usize,
            );
            out_m[i] = mask_at(xi, yi);
        }
    }
    (out_rgb, out_d, out_m)
}

/// GR-ConvNet's input `[1, 4, h, w]`: channel 0 = clip(d - mean(d), -1, 1), channels 1-3 =
/// rgb/255 - mean(rgb/255) (one scalar mean over all three channels).
pub fn grconvnet_input(rgb: &[f32], depth: &[f32], h: usize, w: usize) -> Tensor {
    let dm = mean(depth.iter().cloned());
    let cm = mean(rgb.iter().map(|v| v / 255.0));
    let n = h * w;
    Tensor::from_fn(&[1, 4, h, w], |i| {
        let (c, p) = (i / n, i % n);
        if c == 0 {
            (depth[p] - dm).clamp(-1.0, 1.0)
        } else {
            rgb[p * 3 + c - 1] / 255.0 - cm
        }
    })
}

/// SS-GD's Mask-D input `[1, 4, h, w]`: channels 0-2 = (rgb/255 - mean(rgb/255)) · mask,
/// channel 3 = clip(d - mean(d), -1, 1); means over the whole crop.
pub fn mask_d_input(rgb: &[f32], depth: &[f32], mask: &[bool], h: usize, w: usize) -> Tensor {
    let dm = mean(depth.iter().cloned());
    let cm = mean(rgb.iter().map(|v| v / 255.0));
    let n = h * w;
    Tensor::from_fn(&[1, 4, h, w], |i| {
        let (c, p) = (i / n, i % n);
        if c == 3 {
            (depth[p] - dm).clamp(-1.0, 1.0)
        } else if mask[p] {
            rgb[p * 3 + c] / 255.0 - cm
        } else {
            0.0
        }
    })
}

/// The `[1, 4, h, w]` input of `layout` for one crop.
pub fn network_input(layout: InputLayout, rgb: &[f32], depth: &[f32], mask: &[bool], h: usize, w: usize) -> Tensor {
    match layout {
        InputLayout::MaskD => mask_d_input(rgb, depth, mask, h, w),
        InputLayout::RgbD => mask_d_input(rgb, depth, &vec![true; h * w], h, w),
        InputLayout::DepthRgb => grconvnet_input(rgb, depth, h, w),
    }
}

/// [`crate::backend::Backend::mask_d`] on the CPU (the reference of `shaders/mask_d.wgsl`): for
/// each object, its mask pasted at its box (torchvision's paste, thresholded) or read from its
/// frame mask, the frame's RGB-D resampled over its crop (bilinear; the mask at the nearest
/// pixel) and normalised as the network expects. Output
/// `[K, 5, S, S]`: the four input channels, then the crop mask (0 or 1).
pub fn mask_d(
    frame: &Tensor,
    masks: &Tensor,
    boxes: &Tensor,
    crops: &Tensor,
    p: &MaskD,
    (k, h, w, m): MaskDDims,
) -> Result<Tensor> {
    let s = p.size;
    let n = h * w;
    let rgb: Vec<f32> = (0..n * 3).map(|i| frame.data()[(i % 3) * n + i / 3]).collect();
    let depth = &frame.data()[3 * n..4 * n];
    // Objects in parallel.
    let per_object: Vec<Vec<f32>> = (0..k)
        .into_par_iter()
        .map(|o| {
            let c = &crops.data()[o * 3..o * 3 + 3];
            let crop = Crop { x0: c[0], y0: c[1], scale: c[2], size: s };
            let (crgb, cd, cm) = match p.source {
                MaskSource::Pasted => {
                    let b = &boxes.data()[o * 4..o * 4 + 4];
                    let mask = &masks.data()[o * m * m..(o + 1) * m * m];
                    let pasted = PastedMask::new(mask, m, &[b[0], b[1], b[2], b[3]], h, w);
                    sample_crop(&rgb, depth, w, h, &crop, |x, y| pasted.at(x, y) > p.mask_thresh)
                }
                MaskSource::Frame => {
                    let mask = &masks.data()[o * n..(o + 1) * n];
                    sample_crop(&rgb, depth, w, h, &crop, |x, y| mask[y * w + x] > p.mask_thresh)
                }
            };
            let input = network_input(p.layout, &crgb, &cd, &cm, s, s);
            let mut one = input.data().to_vec();
            one.extend(cm.iter().map(|&v| v as u8 as f32));
            one
        })
        .collect();
    let out = per_object.concat();
    Tensor::new(&[k, 5, s, s], out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::cpu::CpuBackend;
    use crate::backend::Backend;

    /// A frame mask is read at the pixel: at scale 1 the crop mask is the frame mask's window,
    /// and the RGB channels are zero exactly off it.
    #[test]
    fn frame_masks_are_read_at_the_pixel() {
        let (h, w, s) = (20, 30, 8);
        let frame = Tensor::from_fn(&[1, 4, h, w], |i| if i < 3 * h * w { (i % 200) as f32 + 10.0 } else { 0.6 });
        let masks = Tensor::from_fn(&[1, h, w], |i| ((i % w) % 3 == 0) as u8 as f32);
        let boxes = Tensor::new(&[1, 4], vec![0.0; 4]).unwrap();
        let crops = Tensor::new(&[1, 3], vec![5.0, 4.0, 1.0]).unwrap();
        let p = MaskD { size: s, layout: InputLayout::MaskD, mask_thresh: 0.5, source: MaskSource::Frame };
        let out = CpuBackend.mask_d(&frame, &masks, &boxes, &crops, &p).unwrap();
        let (ss, d) = (s * s, out.data());
        for (i, &mk) in d[4 * ss..5 * ss].iter().enumerate() {
            let (u, v) = (i % s, i / s);
            assert_eq!(mk, masks.data()[(v + 4) * w + u + 5], "crop pixel ({u}, {v})");
            assert_eq!(d[i] != 0.0, mk == 1.0, "red channel at ({u}, {v})");
        }
    }
}
