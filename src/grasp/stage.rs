//! The grasp stage: per-object Mask-D (or RGB-D) crops of the caller's masks, built on the
//! backend and batched through the grasp network in one pass, decoded into one grasp per object
//! in frame coordinates; or, with no masks, the whole image with GR-ConvNet's peak detection.

use super::decode::{decode, object_grasp, peak_local_max, DecodeParams, Map};
use super::input::{batched_maps, forward_and_read};
use super::{ImageGrasp, DEFAULT_LAMBDA};
use crate::backend::cpu::mask_d::network_input;
use crate::backend::Backend;
use crate::core::error::{Error, Result};
use crate::core::sampling::Crop;
use crate::core::shapes::{MaskD, MaskSource};
use crate::frame::{Mask, RgbdFrame};
use crate::models::GraspNetwork;
use crate::Tensor;
use std::time::Instant;

/// The grasp of one object.
#[derive(Clone, Debug)]
pub struct ObjectGrasp {
    /// Index of the object's mask in the input list.
    pub object: usize,
    /// The grasp, frame coordinates.
    pub grasp: ImageGrasp,
    /// The mask's box `[x0, y0, x1, y1]` (inclusive), frame pixels.
    pub bbox: [usize; 4],
    /// The mask's pixel count.
    pub mask_area: usize,
}

/// What one run produced: grasps, and the tensors `--dump-dir` writes.
pub struct GraspRun {
    /// One grasp per object (or the peaks of the whole image), in input order.
    pub grasps: Vec<ObjectGrasp>,
    /// The network input `[N, 4, S, S]`.
    pub input: Tensor,
    /// The raw maps pos, cos, sin, width, each `[N, 1, S, S]`.
    pub maps: Vec<Tensor>,
    /// Smoothed quality, angle and width (px), each `[N, 1, S, S]`.
    pub decoded: Vec<Tensor>,
    /// Milliseconds: `preprocess`, `network` (upload, forward, readback), `decode`.
    pub timings_ms: Vec<(&'static str, f64)>,
}

/// The grasp network with its crop size, closing-width ratio and decoding parameters.
pub struct GraspStage<B: Backend> {
    /// The network.
    pub net: GraspNetwork<B>,
    /// Crop side, pixels (a multiple of 8).
    pub crop_size: usize,
    /// Closing width / opening width.
    pub lambda: f32,
    /// Smoothing and peak parameters.
    pub decode: DecodeParams,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn stack(maps: &[Map]) -> Result<Tensor> {
    let (h, w) = (maps.first().map_or(0, |m| m.h), maps.first().map_or(0, |m| m.w));
    Tensor::new(&[maps.len(), 1, h, w], maps.iter().flat_map(|m| m.data.iter().cloned()).collect())
}

impl<B: Backend> GraspStage<B> {
    /// A stage with the default 224-pixel crop, λ = 0.4 and the published decoding.
    pub fn new(net: GraspNetwork<B>) -> Self {
        GraspStage { net, crop_size: 224, lambda: DEFAULT_LAMBDA, decode: DecodeParams::default() }
    }

    /// One grasp per mask, all objects through the network as one batch: the masks uploaded as
    /// frame masks and each object's input built on the backend ([`Backend::mask_d`]), as the
    /// cascade builds it from the segmentation's masks. Masks with no set pixel are skipped; an
    /// object whose crop samples none of its mask's pixels is decoded over its whole crop. The
    /// frame's depth must have no holes.
    pub fn per_object(&self, b: &B, frame: &RgbdFrame, masks: &[Mask]) -> Result<GraspRun> {
        super::check_lambda(self.lambda)?;
        if self.crop_size == 0 || !self.crop_size.is_multiple_of(self.net.size_multiple()) {
            return Err(Error::Input(format!(
                "crop size {} must be a positive multiple of {}",
                self.crop_size,
                self.net.size_multiple()
            )));
        }
        let t0 = Instant::now();
        let (s, w, h) = (self.crop_size, frame.width, frame.height);
        let mut items = Vec::new();
        for (i, m) in masks.iter().enumerate() {
            if (m.width, m.height) != (w, h) {
                return Err(Error::Input(format!("mask {i} is {} x {}, the frame {w} x {h}", m.width, m.height)));
            }
            if let Some(bbox) = m.bbox() {
                items.push((i, bbox, m.area(), Crop::around(bbox, w, h, s, s)));
            }
        }
        if items.is_empty() {
            let none = Tensor::zeros(&[0, 1, s, s]);
            return Ok(GraspRun {
                grasps: Vec::new(),
                input: Tensor::zeros(&[0, 4, s, s]),
                maps: vec![none.clone(); 4],
                decoded: vec![none; 3],
                timings_ms: vec![("preprocess", ms(t0)), ("network", 0.0), ("decode", 0.0)],
            });
        }
        let k = items.len();
        let frame_masks = Tensor::new(
            &[k, h, w],
            items.iter().flat_map(|&(i, ..)| masks[i].data.iter().map(|&v| v as u8 as f32)).collect(),
        )?;
        let boxes = Tensor::new(&[k, 4], items.iter().flat_map(|(_, bb, ..)| bb.map(|v| v as f32)).collect())?;
        let crops: Vec<Crop> = items.iter().map(|&(.., crop)| crop).collect();
        let p = MaskD { size: s, layout: self.net.input_layout(), mask_thresh: 0.5, source: MaskSource::Frame };
        let up = b.upload(&frame_masks)?;
        let pre = ms(t0);
        let t1 = Instant::now();
        let mut host = batched_maps(b, &self.net, frame, &frame.depth, &up, &boxes, &crops, &p, true)?;
        let net = ms(t1);
        let t2 = Instant::now();
        let input = host.pop().expect("the input was read back");
        let crop_masks = host.pop().expect("the crop masks were read back");
        let (grasps, decoded) = self.decode_objects(&host, &crop_masks, items)?;
        Ok(GraspRun {
            grasps,
            input,
            maps: host,
            decoded,
            timings_ms: vec![("preprocess", pre), ("network", net), ("decode", ms(t2))],
        })
    }

    /// Each object's grasp from its maps `host` (pos, cos, sin, width) over its crop mask (the
    /// whole crop where that holds no pixel), and the smoothed quality, angle and width maps.
    fn decode_objects(
        &self,
        host: &[Tensor],
        crop_masks: &Tensor,
        items: Vec<(usize, [usize; 4], usize, Crop)>,
    ) -> Result<(Vec<ObjectGrasp>, Vec<Tensor>)> {
        let s = self.crop_size;
        let mut grasps = Vec::new();
        let (mut qs, mut angs, mut wids) = (Vec::new(), Vec::new(), Vec::new());
        for (n, (object, bbox, area, crop)) in items.into_iter().enumerate() {
            let mut cm: Vec<bool> = crop_masks.data()[n * s * s..(n + 1) * s * s].iter().map(|&v| v > 0.5).collect();
            if !cm.iter().any(|&v| v) {
                cm.iter_mut().for_each(|v| *v = true);
            }
            let (d, g) =
                object_grasp([&host[0], &host[1], &host[2], &host[3]], n, &crop, &cm, &self.decode, self.lambda);
            if let Some(g) = g {
                grasps.push(ObjectGrasp { object, grasp: g, bbox, mask_area: area });
            }
            qs.push(d.q);
            angs.push(d.angle);
            wids.push(d.width);
        }
        Ok((grasps, vec![stack(&qs)?, stack(&angs)?, stack(&wids)?]))
    }

    /// The whole frame through the network at once, grasps from GR-ConvNet's peak detection
    /// (at most `max_grasps`, highest first). The input is zero-padded at the bottom and right
    /// to the network's size multiple and the maps cropped back.
    pub fn whole_image(&self, b: &B, frame: &RgbdFrame, max_grasps: usize) -> Result<GraspRun> {
        super::check_lambda(self.lambda)?;
        let t0 = Instant::now();
        let (w, h) = (frame.width, frame.height);
        let rgb: Vec<f32> = frame.rgb.iter().map(|&v| v as f32).collect();
        let all = vec![true; w * h];
        let x = network_input(self.net.input_layout(), &rgb, &frame.depth, &all, h, w);
        let k = self.net.size_multiple();
        let (ph, pw) = (h.div_ceil(k) * k, w.div_ceil(k) * k);
        let pre = ms(t0);
        let t1 = Instant::now();
        let input = b.pad(&b.upload(&x)?, &[(0, 0), (0, 0), (0, ph - h), (0, pw - w)], 0.0)?;
        let mut padded = forward_and_read(b, &self.net, &input, &[&input])?;
        let input = padded.pop().expect("the input was read back");
        let net = ms(t1);
        let t2 = Instant::now();
        let crop =
            |t: &Tensor| Map { h, w, data: (0..h).flat_map(|r| t.data()[r * pw..r * pw + w].to_vec()).collect() };
        let d = decode(&crop(&padded[0]), &crop(&padded[1]), &crop(&padded[2]), &crop(&padded[3]), &self.decode);
        let peaks = peak_local_max(&d.q, self.decode.min_distance, self.decode.threshold_abs, max_grasps);
        let grasps = peaks
            .into_iter()
            .map(|(r, c)| ObjectGrasp {
                object: 0,
                grasp: ImageGrasp::new(
                    r as f32,
                    c as f32,
                    d.angle.at(r, c),
                    d.width.at(r, c),
                    d.q.at(r, c),
                    self.lambda,
                ),
                bbox: [0, 0, w - 1, h - 1],
                mask_area: w * h,
            })
            .collect();
        let maps = padded.iter().map(|t| Tensor::new(&[1, 1, h, w], crop(t).data)).collect::<Result<Vec<_>>>()?;
        let decoded = vec![stack(&[d.q])?, stack(&[d.angle])?, stack(&[d.width])?];
        Ok(GraspRun {
            grasps,
            input,
            maps,
            decoded,
            timings_ms: vec![("preprocess", pre), ("network", net), ("decode", ms(t2))],
        })
    }
}
