"""The reference segmentation model of DESIGN.md: torchvision MaskRCNN on the Swin body + FPN,
class-agnostic (2 classes), two mask convs. `build(...)` makes the full-size model (swin_t,
256 FPN channels, torchvision's defaults) or a shrunken one for fixtures."""
import torch.nn as nn
from torchvision.models.detection import MaskRCNN
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
from torchvision.models.detection.mask_rcnn import MaskRCNNHeads, MaskRCNNPredictor
from torchvision.ops import FeaturePyramidNetwork
from torchvision.ops.feature_pyramid_network import LastLevelMaxPool

from swin_reference import SwinBody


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


def build(embed_dim=96, depths=(2, 2, 6, 2), heads=(3, 6, 12, 24), window=7, fpn_channels=256, representation=1024,
          mask_layers=(256, 256), **kwargs):
    backbone = SwinFPN(SwinBody(embed_dim, depths, heads, window), fpn_channels)
    box_head = TwoMLPHead(fpn_channels * 7 * 7, representation)
    return MaskRCNN(backbone, num_classes=None, box_head=box_head, box_predictor=FastRCNNPredictor(representation, 2),
                    mask_head=MaskRCNNHeads(fpn_channels, list(mask_layers), 1),
                    mask_predictor=MaskRCNNPredictor(mask_layers[-1], mask_layers[-1], 2), **kwargs)


def export(model):
    return {k: v.detach().float().contiguous() for k, v in model.state_dict().items()
            if not k.endswith("relative_position_index") and not k.endswith("num_batches_tracked")}
