"""The reference Swin backbone of the segmentation model (docs/DESIGN.md): torchvision Swin `features`
whose outputs after modules 1, 3, 5, 7 (NHWC) go through LayerNorms `norms.{0..3}` and are
permuted to NCHW. Keys: `features.*`, `norms.*` (prefixed `backbone.body.` in the full model)."""
import torch
import torch.nn as nn
from torchvision.models.swin_transformer import SwinTransformer


class SwinBody(nn.Module):
    def __init__(self, embed_dim=96, depths=(2, 2, 6, 2), num_heads=(3, 6, 12, 24), window_size=7):
        super().__init__()
        swin = SwinTransformer(patch_size=[4, 4], embed_dim=embed_dim, depths=list(depths), num_heads=list(num_heads),
                               window_size=[window_size, window_size], stochastic_depth_prob=0.0)
        self.features = swin.features
        self.norms = nn.ModuleList([nn.LayerNorm(embed_dim * 2 ** i) for i in range(4)])

    def forward(self, x):
        """Returns (outputs of every features module, NHWC; the four normed stages, NCHW)."""
        feats, stages = [], []
        for i, m in enumerate(self.features):
            x = m(x)
            feats.append(x)
            if i % 2 == 1:
                stages.append(self.norms[i // 2](x).permute(0, 3, 1, 2))
        return feats, stages


def swin_t_body():
    return SwinBody(96, (2, 2, 6, 2), (3, 6, 12, 24), 7)


def randomise(model, generator):
    """Non-trivial LayerNorm affines and relative position tables, so that parity tests see them."""
    for m in model.modules():
        if isinstance(m, nn.LayerNorm):
            m.weight.data = torch.rand(m.weight.shape, generator=generator) + 0.5
            m.bias.data = torch.rand(m.bias.shape, generator=generator) * 0.2 - 0.1
    for name, p in model.named_parameters():
        if name.endswith("relative_position_bias_table"):
            p.data = torch.randn(p.shape, generator=generator) * 0.5


def export(model, prefix="backbone.body."):
    return {prefix + k: v.detach().float().contiguous() for k, v in model.state_dict().items()
            if not k.endswith("relative_position_index")}
