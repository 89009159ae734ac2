//! CPU RoIAlign (torchvision's `roi_align` forward): regions in parallel; each bin's bilinear
//! sample taps (four indices and weights per sample, the same for every channel) are computed
//! once per region and reused across its channels, with torchvision's arithmetic.

use crate::core::error::Result;
use crate::core::shapes::RoiAlign;
use crate::Tensor;
use rayon::prelude::*;

/// One bilinear sample: the four feature indices and their weights.
#[derive(Clone, Copy)]
struct Tap {
    idx: [usize; 4],
    w: [f32; 4],
}

/// One axis of torchvision's `bilinear_interpolate`: the two indices and the coordinate, clamped
/// at 0 and snapped to the last index beyond it.
fn axis(v: f32, n: usize) -> (usize, usize, f32) {
    let v = v.max(0.0);
    let i0 = v as usize;
    if i0 >= n - 1 {
        (n - 1, n - 1, (n - 1) as f32)
    } else {
        (i0, i0 + 1, v)
    }
}

/// torchvision's `bilinear_interpolate` taps at (y, x): none outside [-1, size], clamped inside.
fn tap(h: usize, w: usize, y: f32, x: f32) -> Option<Tap> {
    if y < -1.0 || y > h as f32 || x < -1.0 || x > w as f32 {
        return None;
    }
    let ((y0, y1, y), (x0, x1, x)) = (axis(y, h), axis(x, w));
    let (ly, lx) = (y - y0 as f32, x - x0 as f32);
    let (hy, hx) = (1.0 - ly, 1.0 - lx);
    Some(Tap { idx: [y0 * w + x0, y0 * w + x1, y1 * w + x0, y1 * w + x1], w: [hy * hx, hy * lx, ly * hx, ly * lx] })
}

/// The taps of every output bin of region `roi` and the samples per bin.
fn region_taps(h: usize, w: usize, roi: &[f32], p: &RoiAlign) -> (Vec<Vec<Tap>>, f32) {
    let offset = if p.aligned { 0.5 } else { 0.0 };
    let (x1, y1) = (roi[1] * p.spatial_scale - offset, roi[2] * p.spatial_scale - offset);
    let (x2, y2) = (roi[3] * p.spatial_scale - offset, roi[4] * p.spatial_scale - offset);
    let (mut rw, mut rh) = (x2 - x1, y2 - y1);
    if !p.aligned {
        rw = rw.max(1.0);
        rh = rh.max(1.0);
    }
    let (bh, bw) = (rh / p.output.0 as f32, rw / p.output.1 as f32);
    let gh = if p.sampling_ratio > 0 { p.sampling_ratio } else { (rh / p.output.0 as f32).ceil() as usize };
    let gw = if p.sampling_ratio > 0 { p.sampling_ratio } else { (rw / p.output.1 as f32).ceil() as usize };
    let mut bins = Vec::with_capacity(p.output.0 * p.output.1);
    for py in 0..p.output.0 {
        for px in 0..p.output.1 {
            let mut taps = Vec::with_capacity(gh * gw);
            for iy in 0..gh {
                let y = y1 + py as f32 * bh + (iy as f32 + 0.5) * bh / gh as f32;
                for ix in 0..gw {
                    let x = x1 + px as f32 * bw + (ix as f32 + 0.5) * bw / gw as f32;
                    taps.extend(tap(h, w, y, x));
                }
            }
            bins.push(taps);
        }
    }
    (bins, (gh * gw).max(1) as f32)
}

/// See [`crate::backend::Backend::roi_align`]; `out_shape` checked by the front end.
pub fn roi_align(x: &Tensor, rois: &Tensor, p: &RoiAlign, out_shape: [usize; 4]) -> Result<Tensor> {
    let [_, c, oh, ow] = out_shape;
    let (b, h, w) = (x.shape()[0], x.shape()[2], x.shape()[3]);
    for (k, roi) in rois.data().chunks(5).enumerate() {
        if roi[0] < 0.0 || roi[0] as usize >= b {
            return Err(crate::Error::shape("roi_align", format!("roi {k} names image {} of a batch of {b}", roi[0])));
        }
    }
    let mut out = vec![0.0f32; out_shape.iter().product()];
    out.par_chunks_mut((c * oh * ow).max(1)).zip(rois.data().par_chunks(5)).for_each(|(dst, roi)| {
        let (bins, count) = region_taps(h, w, roi, p);
        let bi = roi[0] as usize;
        for (ch, plane_out) in dst.chunks_mut(oh * ow).enumerate() {
            let f = &x.data()[(bi * c + ch) * h * w..][..h * w];
            for (o, taps) in plane_out.iter_mut().zip(&bins) {
                let mut sum = 0.0f32;
                for t in taps {
                    sum += t.w[0] * f[t.idx[0]] + t.w[1] * f[t.idx[1]] + t.w[2] * f[t.idx[2]] + t.w[3] * f[t.idx[3]];
                }
                *o = sum / count;
            }
        }
    });
    Tensor::new(&out_shape, out)
}
