//! GR-ConvNet's published decoding of raw grasp maps, reproduced exactly: quality, angle
//! `atan2(sin, cos) / 2`, width `× 150` px, each smoothed as skimage's `gaussian` (scipy
//! `gaussian_filter`: mode 'nearest', truncate 4, one f32-rounded pass per axis), and
//! `peak_local_max(min_distance, threshold_abs)` peak picking.

use crate::models::WIDTH_SCALE_PX;

/// Smoothing and peak parameters of the published pipeline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DecodeParams {
    /// Gaussian sigma on quality.
    pub sigma_q: f64,
    /// Gaussian sigma on angle.
    pub sigma_angle: f64,
    /// Gaussian sigma on width.
    pub sigma_width: f64,
    /// `peak_local_max` min_distance (also the excluded border).
    pub min_distance: usize,
    /// `peak_local_max` threshold_abs.
    pub threshold_abs: f32,
}

impl Default for DecodeParams {
    fn default() -> Self {
        DecodeParams { sigma_q: 2.0, sigma_angle: 2.0, sigma_width: 1.0, min_distance: 20, threshold_abs: 0.2 }
    }
}

/// A single-channel `h x w` map, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Map {
    /// Rows.
    pub h: usize,
    /// Columns.
    pub w: usize,
    /// `h * w` values.
    pub data: Vec<f32>,
}

impl Map {
    /// The value at (row, col).
    pub fn at(&self, r: usize, c: usize) -> f32 {
        self.data[r * self.w + c]
    }
}

/// The decoded maps of one image: smoothed quality, angle (rad) and opening width (px).
#[derive(Clone, Debug)]
pub struct Decoded {
    /// Smoothed quality.
    pub q: Map,
    /// Smoothed angle, radians in about [-π/2, π/2].
    pub angle: Map,
    /// Smoothed opening width, pixels.
    pub width: Map,
}

/// scipy's `_gaussian_kernel1d(sigma, 0, int(truncate * sigma + 0.5))` with truncate 4.
fn gaussian_kernel(sigma: f64) -> Vec<f64> {
    let radius = (4.0 * sigma + 0.5) as i64;
    let k: Vec<f64> = (-radius..=radius).map(|x| (-0.5 / (sigma * sigma) * (x * x) as f64).exp()).collect();
    let sum: f64 = k.iter().sum();
    k.into_iter().map(|v| v / sum).collect()
}

/// One correlate1d pass along rows (`axis0`) or columns, mode 'nearest', accumulated in f64 and
/// stored as f32 (scipy's behaviour for float32 arrays). Each output sums its taps in kernel
/// order; the sums run a whole row of outputs at a time (the edge clamp per source row, or on a
/// row padded with its edge values), so that they vectorise.
fn pass(src: &[f32], h: usize, w: usize, k: &[f64], axis0: bool) -> Vec<f32> {
    let r = (k.len() / 2) as isize;
    let mut out = Vec::with_capacity(h * w);
    let mut acc = vec![0.0f64; w];
    let mut padded = vec![0.0f64; w + 2 * r as usize];
    for y in 0..h {
        acc.iter_mut().for_each(|a| *a = 0.0);
        if axis0 {
            for (j, &kv) in k.iter().enumerate() {
                let sy = (y as isize + j as isize - r).clamp(0, h as isize - 1) as usize;
                for (a, &v) in acc.iter_mut().zip(&src[sy * w..(sy + 1) * w]) {
                    *a += kv * v as f64;
                }
            }
        } else {
            let row = &src[y * w..(y + 1) * w];
            for (i, p) in padded.iter_mut().enumerate() {
                *p = row[(i as isize - r).clamp(0, w as isize - 1) as usize] as f64;
            }
            for (j, &kv) in k.iter().enumerate() {
                for (a, &v) in acc.iter_mut().zip(&padded[j..j + w]) {
                    *a += kv * v;
                }
            }
        }
        out.extend(acc.iter().map(|&a| a as f32));
    }
    out
}

/// skimage `gaussian(img, sigma, preserve_range=True)` on a float32 map.
pub fn gaussian(m: &Map, sigma: f64) -> Map {
    let k = gaussian_kernel(sigma);
    let rows = pass(&m.data, m.h, m.w, &k, true);
    Map { h: m.h, w: m.w, data: pass(&rows, m.h, m.w, &k, false) }
}

/// `post_process_output`: raw pos/cos/sin/width maps to smoothed quality, angle and width (px).
pub fn decode(pos: &Map, cos: &Map, sin: &Map, width: &Map, p: &DecodeParams) -> Decoded {
    let angle =
        Map { h: pos.h, w: pos.w, data: sin.data.iter().zip(&cos.data).map(|(s, c)| s.atan2(*c) / 2.0).collect() };
    let wpx = Map { h: pos.h, w: pos.w, data: width.data.iter().map(|v| v * WIDTH_SCALE_PX).collect() };
    Decoded {
        q: gaussian(pos, p.sigma_q),
        angle: gaussian(&angle, p.sigma_angle),
        width: gaussian(&wpx, p.sigma_width),
    }
}

/// Separable max filter over a `(2r+1)²` square (mode 'nearest' is the same as ignoring
/// out-of-range pixels for a maximum).
fn max_filter(m: &Map, r: usize) -> Vec<f32> {
    let (h, w) = (m.h, m.w);
    let mut rows = vec![0.0f32; h * w];
    for y in 0..h {
        for x in 0..w {
            let (lo, hi) = (x.saturating_sub(r), (x + r).min(w - 1));
            rows[y * w + x] = m.data[y * w + lo..=y * w + hi].iter().cloned().fold(f32::NEG_INFINITY, f32::max);
        }
    }
    let mut out = vec![0.0f32; h * w];
    for y in 0..h {
        let (lo, hi) = (y.saturating_sub(r), (y + r).min(h - 1));
        for x in 0..w {
            out[y * w + x] = (lo..=hi).map(|yy| rows[yy * w + x]).fold(f32::NEG_INFINITY, f32::max);
        }
    }
    out
}

/// skimage `peak_local_max(q, min_distance, threshold_abs, num_peaks)` with its defaults
/// (border of min_distance excluded, Chebyshev spacing): (row, col) peaks, highest first.
pub fn peak_local_max(q: &Map, min_distance: usize, threshold_abs: f32, num_peaks: usize) -> Vec<(usize, usize)> {
    if q.h == 0 || q.w == 0 {
        return Vec::new();
    }
    let maxed = max_filter(q, min_distance);
    let mut cand: Vec<(usize, usize)> = Vec::new();
    for y in min_distance..q.h.saturating_sub(min_distance) {
        for x in min_distance..q.w.saturating_sub(min_distance) {
            let v = q.at(y, x);
            if v == maxed[y * q.w + x] && v > threshold_abs {
                cand.push((y, x));
            }
        }
    }
    // Highest first; a stable sort keeps row-major order among ties, as NumPy's stable argsort.
    cand.sort_by(|a, b| q.at(b.0, b.1).total_cmp(&q.at(a.0, a.1)));
    let mut kept: Vec<(usize, usize)> = Vec::new();
    for c in cand {
        let far = kept.iter().all(|k| (k.0.abs_diff(c.0)).max(k.1.abs_diff(c.1)) >= min_distance);
        if far {
            kept.push(c);
            if kept.len() == num_peaks {
                break;
            }
        }
    }
    kept
}

/// The pixel of highest smoothed quality among those where `mask` is set (first in row-major
/// order on ties), or None when the mask is empty.
pub fn best_in_mask(q: &Map, mask: &[bool]) -> Option<(usize, usize)> {
    let mut best: Option<(usize, f32)> = None;
    for (i, (&v, &m)) in q.data.iter().zip(mask).enumerate() {
        if m && best.is_none_or(|(_, b)| v > b) {
            best = Some((i, v));
        }
    }
    best.map(|(i, _)| (i / q.w, i % q.w))
}

/// Object `i` of a batch: its four raw maps (`[K, 1, s, s]` tensors: pos, cos, sin, width)
/// decoded, and its grasp, the best quality inside `crop_mask` taken to frame pixels through its
/// crop (None when the mask is empty).
pub fn object_grasp(
    maps: [&crate::core::tensor::Tensor; 4],
    i: usize,
    crop: &crate::core::sampling::Crop,
    crop_mask: &[bool],
    params: &DecodeParams,
    lambda: f32,
) -> (Decoded, Option<super::ImageGrasp>) {
    let s = crop.size;
    let plane =
        |t: &crate::core::tensor::Tensor| Map { h: s, w: s, data: t.data()[i * s * s..(i + 1) * s * s].to_vec() };
    let d = decode(&plane(maps[0]), &plane(maps[1]), &plane(maps[2]), &plane(maps[3]), params);
    let grasp = best_in_mask(&d.q, crop_mask).map(|(r, c)| {
        let (x, y) = crop.to_frame(c as f32, r as f32);
        super::ImageGrasp::new(y, x, d.angle.at(r, c), d.width.at(r, c) * crop.scale, d.q.at(r, c), lambda)
    });
    (d, grasp)
}
