"""The reference segmentation model of docs/DESIGN.md: torchvision MaskRCNN on the Swin body + FPN,
class-agnostic (2 classes), two mask convs. `build(...)` makes the full-size model (swin_t,
256 FPN channels, torchvision's defaults) or a shrunken one for fixtures; `input="rgbd"` makes
the RGB-D variant (a fourth input channel, `depth_channel`, into the Swin patch embedding)."""
from collections import deque

import numpy as np
import torch
import torch.nn as nn
from torchvision.models.detection import MaskRCNN
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
from torchvision.models.detection.mask_rcnn import MaskRCNNHeads, MaskRCNNPredictor
from torchvision.ops import FeaturePyramidNetwork
from torchvision.ops.feature_pyramid_network import LastLevelMaxPool

from tools.ref.swin_reference import SwinBody


class SwinFPN(nn.Module):
    """`backbone.body` (Swin features + norms, NCHW stages) and `backbone.fpn`."""

    def __init__(self, body, out_channels):
        super().__init__()
        self.body = body
        c = body.norms[0].normalized_shape[0]
        self.fpn = FeaturePyramidNetwork([c, 2 * c, 4 * c, 8 * c], out_channels, extra_blocks=LastLevelMaxPool())
        self.out_channels = out_channels

    def forward(self, x):
        _, stages = self.body(x)
        return self.fpn({str(i): s for i, s in enumerate(stages)})


MEAN, STD = [0.485, 0.456, 0.406], [0.229, 0.224, 0.225]


def build(embed_dim=96, depths=(2, 2, 6, 2), heads=(3, 6, 12, 24), window=7, fpn_channels=256, representation=1024,
          mask_layers=(256, 256), input="rgb", **kwargs):
    if input not in ("rgb", "rgbd"):
        raise ValueError(f"input must be rgb or rgbd, not {input}")
    body = SwinBody(embed_dim, depths, heads, window)
    if input == "rgbd":
        body.features[0][0] = nn.Conv2d(4, embed_dim, kernel_size=4, stride=4)
        # The depth channel comes normalised (depth_channel): the transform leaves it as it is.
        kwargs = dict(image_mean=MEAN + [0.0], image_std=STD + [1.0], **kwargs)
    backbone = SwinFPN(body, fpn_channels)
    box_head = TwoMLPHead(fpn_channels * 7 * 7, representation)
    return MaskRCNN(backbone, num_classes=None, box_head=box_head, box_predictor=FastRCNNPredictor(representation, 2),
                    mask_head=MaskRCNNHeads(fpn_channels, list(mask_layers), 1),
                    mask_predictor=MaskRCNNPredictor(mask_layers[-1], mask_layers[-1], 2), **kwargs)


# `ssgd.config` keys that ssgd reads and the model's constructor does not.
DECLARED_ONLY = ("score_thresh", "focal_px")


def build_from_config(cfg, **overrides):
    """`build` from a weights file's `ssgd.config` (lists as tuples; its declared-only keys left out)."""
    args = {k: tuple(v) if isinstance(v, list) else v for k, v in cfg.items() if k not in DECLARED_ONLY}
    return build(**args, **overrides)


def export(model):
    return {k: v.detach().float().contiguous() for k, v in model.state_dict().items()
            if not k.endswith("relative_position_index") and not k.endswith("num_batches_tracked")}


def fill_depth_holes(depth):
    """ssgd's `frame::fill_depth_holes`: holes (0, NaN, inf) take the mean of their known
    4-neighbours, breadth-first from the valid pixels, in the same order (row-major seeds)."""
    d = np.array(depth, np.float64).reshape(depth.shape)
    h, w = d.shape
    flat = d.ravel()
    known = np.isfinite(flat) & (flat > 0)
    if not known.any():
        raise ValueError("the depth map has no valid pixel")
    kb = known.reshape(h, w)
    near = np.zeros_like(kb)
    near[:, 1:] |= kb[:, :-1]
    near[:, :-1] |= kb[:, 1:]
    near[1:] |= kb[:-1]
    near[:-1] |= kb[1:]
    seeds = np.flatnonzero(~known & near.ravel())
    queued = np.zeros(h * w, bool)
    queued[seeds] = True
    queue = deque(seeds.tolist())
    out = np.where(known, flat, 0.0).astype(np.float32)
    while queue:
        i = queue.popleft()
        x, y = i % w, i // w
        s, n = 0.0, 0
        for j, ok in ((i - 1, x > 0), (i + 1, x + 1 < w), (i - w, y > 0), (i + w, y + 1 < h)):
            if not ok:
                continue
            if known[j]:
                s += float(out[j])
                n += 1
            elif not queued[j]:
                queued[j] = True
                queue.append(j)
        out[i] = np.float32(s / n)
        known[i] = True
    return out.reshape(h, w)


def depth_channel(depth_filled):
    """The segmentation's depth input: clip(d - mean(d), -1, 1) in metres over the whole (hole-
    filled) frame, the grasp network's normalisation; (H, W) -> (1, H, W) float32 tensor."""
    d = torch.as_tensor(np.asarray(depth_filled, np.float32))
    return torch.clamp(d - d.double().mean().float(), -1.0, 1.0)[None]


def widen_patch_embedding(state, key="backbone.body.features.0.0.weight"):
    """RGB weights into the RGB-D model: the patch embedding's depth kernel starts at zero, so
    the RGB-D model starts as the RGB one."""
    w = state[key]
    if w.shape[1] == 3:
        state = dict(state)
        state[key] = torch.cat([w, torch.zeros_like(w[:, :1])], 1)
    return state
