//! The segmentation module of SS-GD: the reference model of docs/DESIGN.md (torchvision `MaskRCNN`
//! on the Swin body + FPN, class-agnostic, eval mode) loading its state_dict verbatim.
//!
//! Convolutions, RoIAlign and the heads run on the backend; anchor decoding, top-k, NMS and
//! mask pasting run on the host. A forward pass reads back three times: the RPN outputs, the box
//! head outputs and the mask logits (each after the GPU work that needs them).

use super::swin::SwinBackbone;
use crate::backend::Backend;
use crate::core::error::{Error, Result};
use crate::core::sampling::paste_mask;
use crate::core::shapes::{Activation, Conv2d, ConvTranspose2d, MaxPool2d, ResizeMode, RoiAlign, SliceAxis};
use crate::core::Box4;
use crate::nn::{Conv, Deconv, Linear};
use crate::segmentation::boxes;
use crate::weights::Weights;
use crate::Tensor;

/// Thresholds and sizes, torchvision's defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct SegConfig {
    /// `GeneralizedRCNNTransform` min_size.
    pub min_size: usize,
    /// `GeneralizedRCNNTransform` max_size.
    pub max_size: usize,
    /// RPN pre-NMS top-k per level (test).
    pub rpn_pre_nms_top_n: usize,
    /// RPN post-NMS top-k (test).
    pub rpn_post_nms_top_n: usize,
    /// RPN NMS IoU.
    pub rpn_nms_thresh: f32,
    /// Detection score threshold.
    pub box_score_thresh: f32,
    /// Detection NMS IoU.
    pub box_nms_thresh: f32,
    /// Detections per image.
    pub detections_per_img: usize,
    /// Mask probability threshold for the binary masks.
    pub mask_thresh: f32,
    /// The focal lengths the weights were trained at, in pixels of their resized input
    /// (`ssgd.config` `focal_px`: [lo, hi]). Given a frame's focal length, the resize of
    /// [`SegConfig::resize_scale`] brings it into this range. None: the sizes alone.
    pub focal_px: Option<[f64; 2]>,
}

impl Default for SegConfig {
    fn default() -> Self {
        SegConfig {
            min_size: 800,
            max_size: 1333,
            rpn_pre_nms_top_n: 1000,
            rpn_post_nms_top_n: 1000,
            rpn_nms_thresh: 0.7,
            box_score_thresh: 0.05,
            box_nms_thresh: 0.5,
            detections_per_img: 100,
            mask_thresh: 0.5,
            focal_px: None,
        }
    }
}

impl SegConfig {
    /// Fails, with the CLI's message, on a zero size or detection count, a threshold outside
    /// [0, 1] or focal lengths that are not positive and low to high.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Input(m));
        if self.min_size == 0 || self.max_size == 0 {
            return bad("--min-size and --max-size must be positive".into());
        }
        if self.detections_per_img == 0 {
            return bad("--detections 0: at least 1 detection per image".into());
        }
        if self.rpn_pre_nms_top_n == 0 || self.rpn_post_nms_top_n == 0 {
            return bad("the region proposals kept before and after their NMS must be at least 1".into());
        }
        for (name, v) in [
            ("--score-thresh", self.box_score_thresh),
            ("--nms-thresh", self.box_nms_thresh),
            ("--mask-thresh", self.mask_thresh),
            ("the proposals' NMS threshold", self.rpn_nms_thresh),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(format!("{name} {v} must be in [0, 1]"));
            }
        }
        if let Some([lo, hi]) = self.focal_px {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
                return bad(format!(
                    "the segmentation's focal lengths [{lo}, {hi}] must be positive pixels, low to high"
                ));
            }
        }
        Ok(())
    }

    /// torchvision's defaults with what the weights' `ssgd.config` declares: the sizes they were
    /// trained at (`min_size`, `max_size`), their detection score threshold (`score_thresh`) and
    /// focal lengths (`focal_px`, [`Weights::focal_px`]).
    pub fn declared_by(weights: &Weights) -> Result<Self> {
        let c = weights.config();
        let size = |k: &str| c.as_ref().and_then(|c| c[k].as_u64()).map(|v| v as usize);
        let d = SegConfig::default();
        Ok(SegConfig {
            min_size: size("min_size").unwrap_or(d.min_size),
            max_size: size("max_size").unwrap_or(d.max_size),
            box_score_thresh: c
                .as_ref()
                .and_then(|c| c["score_thresh"].as_f64())
                .map_or(d.box_score_thresh, |v| v as f32),
            focal_px: weights.focal_px()?,
            ..d
        })
    }

    /// The resize factor of an `h x w` frame: torchvision's (the shorter side to `min_size`
    /// unless the longer would pass `max_size`), then, when the camera's focal length `fx` is
    /// known and the weights declare `focal_px`, the factor that brings `fx` times it into that
    /// range, so that objects keep the size in pixels the weights were trained on whatever the
    /// camera's resolution and field of view (a 1280 x 720 frame is not shrunk as a 640 x 480
    /// one would be to fit `max_size`). A frame already in the range keeps torchvision's factor.
    pub fn resize_scale(&self, h: usize, w: usize, fx: Option<f64>) -> f64 {
        let sizes = (self.min_size as f64 / h.min(w) as f64).min(self.max_size as f64 / h.max(w) as f64);
        match (self.focal_px, fx) {
            (Some([lo, hi]), Some(fx)) if fx > 0.0 => (fx * sizes).clamp(lo, hi) / fx,
            _ => sizes,
        }
    }
}

/// What the segmentation reads, as its weights declare: RGB, or RGB with the frame's depth as a
/// fourth channel (`"input": "rgbd"` in `ssgd.config`, a patch embedding of 4 input channels).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SegInput {
    /// `[1, 3, H, W]`, RGB in [0, 1].
    Rgb,
    /// `[1, 4, H, W]`: RGB in [0, 1], then the hole-filled depth as [`crate::frame::depth_channel`]
    /// normalises it.
    Rgbd,
}

impl SegInput {
    /// Channels of the input image.
    pub fn channels(self) -> usize {
        match self {
            SegInput::Rgb => 3,
            SegInput::Rgbd => 4,
        }
    }
}

/// One detected object, in original image coordinates.
#[derive(Clone, Debug)]
pub struct Detection {
    /// `[x1, y1, x2, y2]`.
    pub bbox: Box4,
    /// Object score.
    pub score: f32,
    /// Mask probabilities, `height * width`, row-major.
    pub mask_prob: Vec<f32>,
}

/// Everything a segmentation pass produced (also what `--dump-dir` writes).
pub struct SegOutput {
    /// Detections, by descending score.
    pub detections: Vec<Detection>,
    /// RPN proposals (resized-image coordinates), `[P, 4]`.
    pub proposals: Tensor,
    /// FPN maps `0, 1, 2, 3, pool` (when asked for).
    pub fpn: Vec<Tensor>,
    /// The normalised, resized, padded network input.
    pub input: Tensor,
    /// The size the image was resized to before padding, (width, height).
    pub resized: (usize, usize),
    /// Milliseconds per part.
    pub timings_ms: Vec<(&'static str, f64)>,
}

struct Fpn<B: Backend> {
    inner: Vec<Conv<B>>,
    layer: Vec<Conv<B>>,
}

struct Rpn<B: Backend> {
    conv: Conv<B>,
    heads: Conv<B>,
    anchors: usize,
}

/// The model on backend `B`.
pub struct SegmentationModel<B: Backend> {
    backbone: SwinBackbone<B>,
    fpn: Fpn<B>,
    rpn: Rpn<B>,
    fc6: Linear<B>,
    fc7: Linear<B>,
    predictor: Linear<B>,
    mask_convs: Vec<Conv<B>>,
    mask_up: Deconv<B>,
    mask_logits: Conv<B>,
    /// Thresholds and sizes.
    pub config: SegConfig,
    input: SegInput,
}

const SIZES: [f32; 5] = [32.0, 64.0, 128.0, 256.0, 512.0];
const RATIOS: [f32; 3] = [0.5, 1.0, 2.0];
const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
const STD: [f32; 3] = [0.229, 0.224, 0.225];

fn ms(t: std::time::Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl<B: Backend> SegmentationModel<B> {
    /// Loads `backbone.body.*`, `backbone.fpn.*`, `rpn.*`, `roi_heads.*`; channel counts and the
    /// number of mask convs come from the weights.
    pub fn load(b: &B, w: &Weights, config: SegConfig) -> Result<Self> {
        config.validate()?;
        let backbone = SwinBackbone::load(b, w, "backbone.body.")?;
        Self::check_shapes(w, backbone.out_channels())?;
        let declared = w.config().and_then(|c| c["input"].as_str().map(str::to_string));
        let input = match (backbone.config().in_channels, declared.as_deref()) {
            (3, None | Some("rgb")) => SegInput::Rgb,
            (4, Some("rgbd")) => SegInput::Rgbd,
            (c, d) => {
                return Err(Error::Weights(format!(
                    "{}: the patch embedding takes {c} channels but ssgd.config declares input {}: \
                     RGB weights take 3 (input \"rgb\" or none), RGB-D weights 4 (input \"rgbd\")",
                    w.source(),
                    d.map_or("none".to_string(), |d| format!("{d:?}"))
                )))
            }
        };
        let c1 = Conv2d::new(1, 0);
        let c3 = Conv2d::new(1, 1);
        let fpn = Fpn {
            inner: (0..4)
                .map(|i| Conv::load(b, w, &format!("backbone.fpn.inner_blocks.{i}.0"), None, c1))
                .collect::<Result<_>>()?,
            layer: (0..4)
                .map(|i| Conv::load(b, w, &format!("backbone.fpn.layer_blocks.{i}.0"), None, c3))
                .collect::<Result<_>>()?,
        };
        let cls = w.get("rpn.head.cls_logits.weight")?;
        let anchors = cls.shape()[0];
        if anchors != RATIOS.len() {
            return Err(Error::Weights(format!(
                "rpn.head.cls_logits.weight has shape {:?}: {anchors} anchors per location, expected 3",
                cls.shape()
            )));
        }
        let (hw, hb) = stack_rows(w, &["rpn.head.cls_logits", "rpn.head.bbox_pred"])?;
        let rpn = Rpn {
            conv: Conv::load(b, w, "rpn.head.conv.0.0", None, c3.with_activation(Activation::Relu))?,
            heads: Conv::from_tensors(b, &hw, Some(&hb), c1)?,
            anchors,
        };
        let (pw, pb) = stack_rows(w, &["roi_heads.box_predictor.cls_score", "roi_heads.box_predictor.bbox_pred"])?;
        if pw.shape()[0] != 2 + 8 {
            return Err(Error::Weights(format!(
                "roi_heads.box_predictor: {} outputs, expected 2 classes + 8 box deltas (class-agnostic model)",
                pw.shape()[0]
            )));
        }
        let mut mask_convs = Vec::new();
        while w.contains(&format!("roi_heads.mask_head.{}.0.weight", mask_convs.len())) {
            mask_convs.push(Conv::load(
                b,
                w,
                &format!("roi_heads.mask_head.{}.0", mask_convs.len()),
                None,
                c3.with_activation(Activation::Relu),
            )?);
        }
        if mask_convs.is_empty() {
            return Err(Error::Weights(format!("{}: missing tensor roi_heads.mask_head.0.0.weight", w.source())));
        }
        Ok(SegmentationModel {
            backbone,
            fpn,
            rpn,
            fc6: Linear::load(b, w, "roi_heads.box_head.fc6", Activation::Relu)?,
            fc7: Linear::load(b, w, "roi_heads.box_head.fc7", Activation::Relu)?,
            predictor: Linear::from_tensors(b, &pw, Some(&pb), Activation::None)?,
            mask_convs,
            mask_up: Deconv::load(
                b,
                w,
                "roi_heads.mask_predictor.conv5_mask",
                None,
                ConvTranspose2d::new(2, 0, 0).with_activation(Activation::Relu),
            )?,
            mask_logits: Conv::load(b, w, "roi_heads.mask_predictor.mask_fcn_logits", None, c1)?,
            config,
            input,
        })
    }

    /// Checks that the FPN, RPN and RoI head tensors chain: every shape follows from the FPN
    /// width, the box representation size and the mask head widths.
    fn check_shapes(w: &Weights, stage_channels: [usize; 4]) -> Result<()> {
        let f = w.shape_of("backbone.fpn.inner_blocks.0.0.weight").ok_or_else(|| {
            Error::Weights(format!("{}: missing tensor backbone.fpn.inner_blocks.0.0.weight", w.source()))
        })?[0];
        for (i, c) in stage_channels.iter().enumerate() {
            w.expect_shape(&format!("backbone.fpn.inner_blocks.{i}.0.weight"), &[f, *c, 1, 1])?;
            w.expect_shape(&format!("backbone.fpn.layer_blocks.{i}.0.weight"), &[f, f, 3, 3])?;
        }
        w.expect_shape("rpn.head.conv.0.0.weight", &[f, f, 3, 3])?;
        w.expect_shape("rpn.head.cls_logits.weight", &[RATIOS.len(), f, 1, 1])?;
        w.expect_shape("rpn.head.bbox_pred.weight", &[4 * RATIOS.len(), f, 1, 1])?;
        let r = w
            .shape_of("roi_heads.box_head.fc6.weight")
            .ok_or_else(|| Error::Weights(format!("{}: missing tensor roi_heads.box_head.fc6.weight", w.source())))?[0];
        w.expect_shape("roi_heads.box_head.fc6.weight", &[r, f * 49])?;
        w.expect_shape("roi_heads.box_head.fc7.weight", &[r, r])?;
        w.expect_shape("roi_heads.box_predictor.cls_score.weight", &[2, r])?;
        w.expect_shape("roi_heads.box_predictor.bbox_pred.weight", &[8, r])?;
        let mut cin = f;
        let mut i = 0;
        while let Some(s) = w.shape_of(&format!("roi_heads.mask_head.{i}.0.weight")) {
            w.expect_shape(&format!("roi_heads.mask_head.{i}.0.weight"), &[s[0], cin, 3, 3])?;
            cin = s[0];
            i += 1;
        }
        let up = w.shape_of("roi_heads.mask_predictor.conv5_mask.weight").map_or(cin, |s| s[1]);
        w.expect_shape("roi_heads.mask_predictor.conv5_mask.weight", &[cin, up, 2, 2])?;
        w.expect_shape("roi_heads.mask_predictor.mask_fcn_logits.weight", &[2, up, 1, 1])
    }

    /// What the model reads.
    pub fn input(&self) -> SegInput {
        self.input
    }

    /// The model's input image from a frame's interleaved RGB and its hole-filled depth
    /// (metres; needed by RGB-D weights only).
    pub fn image(&self, width: usize, height: usize, rgb: &[u8], filled_depth: Option<&[f32]>) -> Result<Tensor> {
        match (self.input, filled_depth) {
            (SegInput::Rgb, _) => Ok(crate::frame::image_tensor(width, height, rgb)),
            (SegInput::Rgbd, Some(d)) => Ok(crate::frame::rgbd_image_tensor(width, height, rgb, d)),
            (SegInput::Rgbd, None) => Err(Error::Input(
                "these segmentation weights read RGB-D (input \"rgbd\" in their ssgd.config): give the depth too"
                    .into(),
            )),
        }
    }

    /// `GeneralizedRCNNTransform` on the backend: `[1, C, H, W]` (RGB in [0, 1], then a
    /// normalised depth channel that the transform leaves alone) to the normalised, resized
    /// ([`SegConfig::resize_scale`] for a camera of focal length `fx`), zero-padded batch;
    /// returns it with the resized (unpadded) size.
    fn transform(&self, b: &B, image: &Tensor, fx: Option<f64>) -> Result<(B::Tensor, (usize, usize))> {
        let (h, w) = (image.shape()[2], image.shape()[3]);
        let scale = self.config.resize_scale(h, w, fx);
        let (rh, rw) = (((h as f64) * scale).floor() as usize, ((w as f64) * scale).floor() as usize);
        if rh == 0 || rw == 0 {
            return Err(Error::Input(format!("image {w} x {h} is too small to resize (scale {scale})")));
        }
        let c = self.input.channels();
        let scale_t = Tensor::new(&[c], STD.iter().map(|s| 1.0 / s).chain([1.0]).take(c).collect())?;
        let shift_t = Tensor::new(&[c], MEAN.iter().zip(STD).map(|(m, s)| -m / s).chain([0.0]).take(c).collect())?;
        let x = b.batch_norm(&b.upload(image)?, &b.upload(&scale_t)?, &b.upload(&shift_t)?)?;
        let x = if (rh, rw) == (h, w) { x } else { b.resize(&x, (rh, rw), ResizeMode::Bilinear)? };
        let (ph, pw) = (rh.div_ceil(32) * 32, rw.div_ceil(32) * 32);
        Ok((b.pad(&x, &[(0, 0), (0, 0), (0, ph - rh), (0, pw - rw)], 0.0)?, (rh, rw)))
    }

    fn fpn_forward(&self, b: &B, stages: &[B::Tensor]) -> Result<Vec<B::Tensor>> {
        let mut last = self.fpn.inner[3].forward(b, &stages[3], None)?;
        let mut results = vec![self.fpn.layer[3].forward(b, &last, None)?];
        for i in (0..3).rev() {
            let lateral = self.fpn.inner[i].forward(b, &stages[i], None)?;
            let s = b.shape(&lateral).to_vec();
            let top_down = b.resize(&last, (s[2], s[3]), ResizeMode::Nearest)?;
            last = b.add(&lateral, &top_down)?;
            results.insert(0, self.fpn.layer[i].forward(b, &last, None)?);
        }
        let pool = b.max_pool2d(&results[3], &MaxPool2d::new(1, 2, 0))?;
        results.push(pool);
        Ok(results)
    }

    /// Runs the model on one `[1, C, H, W]` image ([`Self::image`]), resized by the sizes alone
    /// (no camera). `keep_fpn` also returns the FPN maps (read back with the RPN outputs).
    pub fn forward(&self, b: &B, image: &Tensor, keep_fpn: bool) -> Result<SegOutput> {
        Ok(self.forward_keeping_masks(b, image, None, keep_fpn)?.0)
    }

    /// [`Self::forward`] on a frame from a camera of focal length `fx` (pixels; None: unknown),
    /// also returning the `[K, 28, 28]` mask probabilities still resident on the backend (None
    /// without detections), for building grasp inputs there.
    pub fn forward_keeping_masks(
        &self,
        b: &B,
        image: &Tensor,
        fx: Option<f64>,
        keep_fpn: bool,
    ) -> Result<(SegOutput, Option<B::Tensor>)> {
        let s = image.shape();
        let c = self.input.channels();
        if s.len() != 4 || s[0] != 1 || s[1] != c {
            return Err(Error::shape("segmentation", format!("input must be [1, {c}, H, W], got {s:?}")));
        }
        let (oh, ow) = (s[2], s[3]);
        let t0 = std::time::Instant::now();
        let (x, (rh, rw)) = self.transform(b, image, fx)?;
        let padded = b.shape(&x).to_vec();
        let stages = self.backbone.forward(b, &x)?.stages;
        let feats = self.fpn_forward(b, &stages)?;
        // RPN head on every level; the heads conv gives [A objectness | 4A deltas] channels.
        let a = self.rpn.anchors;
        let heads: Vec<B::Tensor> = feats
            .iter()
            .map(|f| self.rpn.heads.forward(b, &self.rpn.conv.forward(b, f, None)?, None))
            .collect::<Result<_>>()?;
        let mut reads: Vec<&B::Tensor> = heads.iter().collect();
        if keep_fpn {
            reads.extend(feats.iter());
            reads.push(&x);
        }
        let host = b.download(&reads)?;
        for (i, t) in host[..heads.len()].iter().enumerate() {
            t.check_finite("segmentation", || {
                format!("the RPN head's output at FPN level {i} (objectness and box deltas)")
            })?;
        }
        let t_backbone = ms(t0);
        let t1 = std::time::Instant::now();
        let proposals = self.proposals(
            &host[..5],
            &feats.iter().map(|f| b.shape(f).to_vec()).collect::<Vec<_>>(),
            (padded[2], padded[3]),
            (rh, rw),
            a,
        );
        let t_rpn = ms(t1);
        let t2 = std::time::Instant::now();
        let (boxes, scores) = self.box_stage(b, &feats, &proposals, (rh, rw))?;
        let t_box = ms(t2);
        let t3 = std::time::Instant::now();
        let masks = self.mask_stage(b, &feats, &boxes)?;
        let (device_masks, host_masks) = match masks {
            Some((d, h)) => (Some(d), h),
            None => (None, Tensor::zeros(&[0, 28, 28])),
        };
        let (ry, rx) = (oh as f32 / rh as f32, ow as f32 / rw as f32);
        let detections = boxes
            .iter()
            .zip(&scores)
            .enumerate()
            .map(|(i, (bx, &score))| {
                let bbox = [bx[0] * rx, bx[1] * ry, bx[2] * rx, bx[3] * ry];
                let mask_prob = paste_mask(&host_masks.data()[i * 28 * 28..(i + 1) * 28 * 28], 28, &bbox, oh, ow);
                Detection { bbox, score, mask_prob }
            })
            .collect();
        let t_mask = ms(t3);
        let (fpn, input) =
            if keep_fpn { (host[5..10].to_vec(), host[10].clone()) } else { (Vec::new(), Tensor::zeros(&[0])) };
        let out = SegOutput {
            detections,
            proposals: Tensor::new(&[proposals.len(), 4], proposals.iter().flat_map(|p| p.iter().cloned()).collect())?,
            fpn,
            input,
            resized: (rw, rh),
            timings_ms: vec![
                ("backbone_fpn_rpn_head", t_backbone),
                ("proposals", t_rpn),
                ("box_head", t_box),
                ("mask_head_paste", t_mask),
            ],
        };
        Ok((out, device_masks))
    }

    /// RPN post-processing on the host: anchors, decode, per-level top-k, clip, small-box
    /// removal, per-level NMS, post-NMS top-k.
    fn proposals(
        &self,
        heads: &[Tensor],
        shapes: &[Vec<usize>],
        padded: (usize, usize),
        resized: (usize, usize),
        a: usize,
    ) -> Vec<Box4> {
        let (mut boxes, mut logits, mut levels) = (Vec::new(), Vec::new(), Vec::new());
        for (lvl, (t, s)) in heads.iter().zip(shapes).enumerate() {
            let (gh, gw) = (s[2], s[3]);
            let hw = gh * gw;
            let anchors = boxes::grid_anchors(
                &boxes::cell_anchors(SIZES[lvl], &RATIOS),
                (gh, gw),
                (padded.0 / gh, padded.1 / gw),
            );
            // Objectness [A, H, W] and deltas [A, 4, H, W] to (y, x, a) order.
            let obj = |i: usize| t.data()[(i % a) * hw + i / a];
            let delta = |i: usize, k: usize| t.data()[(a + (i % a) * 4 + k) * hw + i / a];
            let n = hw * a;
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&x, &y| obj(y).total_cmp(&obj(x)));
            order.truncate(self.config.rpn_pre_nms_top_n.min(n));
            for i in order {
                let d = [delta(i, 0), delta(i, 1), delta(i, 2), delta(i, 3)];
                boxes.push(boxes::decode(&d, &anchors[i], (1.0, 1.0, 1.0, 1.0)));
                logits.push(obj(i));
                levels.push(lvl);
            }
        }
        let (rh, rw) = (resized.0 as f32, resized.1 as f32);
        let (mut kb, mut ks, mut kl) = (Vec::new(), Vec::new(), Vec::new());
        for ((bx, &l), &lvl) in boxes.iter().zip(&logits).zip(&levels) {
            let c = boxes::clip(bx, rh, rw);
            let prob = 1.0 / (1.0 + (-l).exp());
            if boxes::big_enough(&c, 1e-3) && prob >= 0.0 {
                kb.push(c);
                ks.push(prob);
                kl.push(lvl);
            }
        }
        let keep = boxes::batched_nms(&kb, &ks, &kl, self.config.rpn_nms_thresh);
        keep.into_iter().take(self.config.rpn_post_nms_top_n).map(|i| kb[i]).collect()
    }

    /// MultiScaleRoIAlign over FPN levels 0-3 (torchvision's level mapper, aligned=False,
    /// sampling ratio 2); results in the order of `boxes`.
    fn pool(&self, b: &B, feats: &[B::Tensor], boxes: &[Box4], size: usize) -> Result<B::Tensor> {
        let levels: Vec<usize> = boxes.iter().map(|bx| boxes::roi_level(bx, 2, 5)).collect();
        let mut parts = Vec::new();
        let mut order = Vec::new();
        for (lvl, feat) in feats.iter().enumerate().take(4) {
            let idx: Vec<usize> = (0..boxes.len()).filter(|&i| levels[i] == lvl).collect();
            if idx.is_empty() {
                continue;
            }
            let rois = Tensor::new(
                &[idx.len(), 5],
                idx.iter().flat_map(|&i| [0.0, boxes[i][0], boxes[i][1], boxes[i][2], boxes[i][3]]).collect(),
            )?;
            let p = RoiAlign {
                output: (size, size),
                spatial_scale: 1.0 / (4 << lvl) as f32,
                sampling_ratio: 2,
                aligned: false,
            };
            parts.push(b.roi_align(feat, &b.upload(&rois)?, &p)?);
            order.extend(idx);
        }
        let refs: Vec<&B::Tensor> = parts.iter().collect();
        let grouped = b.concat(&refs, 0)?;
        if order.iter().enumerate().all(|(i, &o)| i == o) {
            return Ok(grouped);
        }
        // Back to the boxes' order in one gather.
        let mut inverse = vec![0.0f32; order.len()];
        for (pos, &i) in order.iter().enumerate() {
            inverse[i] = pos as f32;
        }
        b.gather_rows(&grouped, &b.upload(&Tensor::new(&[inverse.len()], inverse)?)?)
    }

    /// Box head, predictor and torchvision's `postprocess_detections` (resized coordinates).
    fn box_stage(
        &self,
        b: &B,
        feats: &[B::Tensor],
        proposals: &[Box4],
        resized: (usize, usize),
    ) -> Result<(Vec<Box4>, Vec<f32>)> {
        if proposals.is_empty() {
            return Ok((Vec::new(), Vec::new()));
        }
        let pooled = self.pool(b, feats, proposals, 7)?;
        let s = b.shape(&pooled).to_vec();
        let flat = b.reshape(&pooled, &[s[0], s[1] * s[2] * s[3]])?;
        let out = self.predictor.forward(b, &self.fc7.forward(b, &self.fc6.forward(b, &flat)?)?)?;
        let host = b.download(&[&out])?.remove(0);
        host.check_finite("segmentation", || "the box head's output (class logits and box deltas)".into())?;
        let (rh, rw) = (resized.0 as f32, resized.1 as f32);
        let (mut boxes, mut scores) = (Vec::new(), Vec::new());
        for (i, row) in host.data().chunks(10).enumerate() {
            let m = row[0].max(row[1]);
            let (e0, e1) = ((row[0] - m).exp(), (row[1] - m).exp());
            let score = e1 / (e0 + e1);
            let bx = boxes::clip(&boxes::decode(&row[6..10], &proposals[i], (10.0, 10.0, 5.0, 5.0)), rh, rw);
            if score > self.config.box_score_thresh && boxes::big_enough(&bx, 1e-2) {
                boxes.push(bx);
                scores.push(score);
            }
        }
        let keep = boxes::batched_nms(&boxes, &scores, &vec![1; boxes.len()], self.config.box_nms_thresh);
        let keep: Vec<usize> = keep.into_iter().take(self.config.detections_per_img).collect();
        Ok((keep.iter().map(|&i| boxes[i]).collect(), keep.iter().map(|&i| scores[i]).collect()))
    }

    /// Mask head and predictor: `[K, 28, 28]` object-class probabilities, on the backend and
    /// read back; None without boxes.
    fn mask_stage(&self, b: &B, feats: &[B::Tensor], boxes: &[Box4]) -> Result<Option<(B::Tensor, Tensor)>> {
        if boxes.is_empty() {
            return Ok(None);
        }
        let mut h = self.pool(b, feats, boxes, 14)?;
        for c in &self.mask_convs {
            h = c.forward(b, &h, None)?;
        }
        let logits = self.mask_logits.forward(b, &self.mask_up.forward(b, &h)?, None)?;
        let object = b.slice(&logits, SliceAxis { dim: 1, start: 1, end: 2, step: 1 })?;
        let k = b.shape(&object)[0];
        let prob = b.reshape(&b.activation(&object, Activation::Sigmoid)?, &[k, 28, 28])?;
        let host = b.download(&[&prob])?.remove(0);
        host.check_finite("segmentation", || "the mask head's probabilities".into())?;
        Ok(Some((prob, host)))
    }
}

/// Stacks the rows of several linear or 1x1-conv layers (`{p}.weight`, `{p}.bias`) into one.
fn stack_rows(w: &Weights, prefixes: &[&str]) -> Result<(Tensor, Tensor)> {
    let (mut ws, mut bs) = (Vec::new(), Vec::new());
    let mut tail: Option<Vec<usize>> = None;
    let mut rows = 0;
    for p in prefixes {
        let t = w.get(&format!("{p}.weight"))?;
        let tl = t.shape()[1..].to_vec();
        if tail.get_or_insert_with(|| tl.clone()) != &tl {
            return Err(Error::Weights(format!(
                "{p}.weight has shape {:?}, which does not stack with {prefixes:?}",
                t.shape()
            )));
        }
        bs.extend_from_slice(w.get_shaped(&format!("{p}.bias"), &[t.shape()[0]])?.data());
        rows += t.shape()[0];
        ws.extend_from_slice(t.data());
    }
    let mut shape = vec![rows];
    shape.extend(tail.unwrap_or_default());
    Ok((Tensor::new(&shape, ws)?, Tensor::new(&[rows], bs)?))
}
