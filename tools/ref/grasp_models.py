"""PyTorch reference modules of the grasp stage: the SS-GD grasp network (source of truth for its
state_dict names) and GR-ConvNet's grconvnet3 (`GenerativeResnet`, the official key layout), plus
the input preprocessing both use. The Rust models in src/models/ mirror these exactly.
"""
import torch
import torch.nn as nn
import torch.nn.functional as F


class ResidualBlock(nn.Module):
    """GR-ConvNet's residual block: conv-bn-relu, conv-bn, identity add (no final ReLU)."""

    def __init__(self, in_channels, out_channels, kernel_size=3):
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, out_channels, kernel_size, padding=1)
        self.bn1 = nn.BatchNorm2d(in_channels)
        self.conv2 = nn.Conv2d(in_channels, out_channels, kernel_size, padding=1)
        self.bn2 = nn.BatchNorm2d(in_channels)

    def forward(self, x_in):
        x = F.relu(self.bn1(self.conv1(x_in)))
        x = self.bn2(self.conv2(x))
        return x + x_in


class GenerativeResnet(nn.Module):
    """grconvnet3 as published (inference/models/grconvnet3.py), same attribute names and keys."""

    def __init__(self, input_channels=4, output_channels=1, channel_size=32, dropout=False, prob=0.0):
        super().__init__()
        c = channel_size
        self.conv1 = nn.Conv2d(input_channels, c, kernel_size=9, stride=1, padding=4)
        self.bn1 = nn.BatchNorm2d(c)
        self.conv2 = nn.Conv2d(c, c * 2, kernel_size=4, stride=2, padding=1)
        self.bn2 = nn.BatchNorm2d(c * 2)
        self.conv3 = nn.Conv2d(c * 2, c * 4, kernel_size=4, stride=2, padding=1)
        self.bn3 = nn.BatchNorm2d(c * 4)
        self.res1 = ResidualBlock(c * 4, c * 4)
        self.res2 = ResidualBlock(c * 4, c * 4)
        self.res3 = ResidualBlock(c * 4, c * 4)
        self.res4 = ResidualBlock(c * 4, c * 4)
        self.res5 = ResidualBlock(c * 4, c * 4)
        self.conv4 = nn.ConvTranspose2d(c * 4, c * 2, kernel_size=4, stride=2, padding=1, output_padding=1)
        self.bn4 = nn.BatchNorm2d(c * 2)
        self.conv5 = nn.ConvTranspose2d(c * 2, c, kernel_size=4, stride=2, padding=2, output_padding=1)
        self.bn5 = nn.BatchNorm2d(c)
        self.conv6 = nn.ConvTranspose2d(c, c, kernel_size=9, stride=1, padding=4)
        self.pos_output = nn.Conv2d(c, output_channels, kernel_size=2)
        self.cos_output = nn.Conv2d(c, output_channels, kernel_size=2)
        self.sin_output = nn.Conv2d(c, output_channels, kernel_size=2)
        self.width_output = nn.Conv2d(c, output_channels, kernel_size=2)
        self.dropout = dropout
        self.dropout_pos = nn.Dropout(p=prob)
        self.dropout_cos = nn.Dropout(p=prob)
        self.dropout_sin = nn.Dropout(p=prob)
        self.dropout_wid = nn.Dropout(p=prob)

    def forward(self, x_in):
        x = F.relu(self.bn1(self.conv1(x_in)))
        x = F.relu(self.bn2(self.conv2(x)))
        x = F.relu(self.bn3(self.conv3(x)))
        x = self.res5(self.res4(self.res3(self.res2(self.res1(x)))))
        x = F.relu(self.bn4(self.conv4(x)))
        x = F.relu(self.bn5(self.conv5(x)))
        x = self.conv6(x)
        if self.dropout:
            return (self.pos_output(self.dropout_pos(x)), self.cos_output(self.dropout_cos(x)),
                    self.sin_output(self.dropout_sin(x)), self.width_output(self.dropout_wid(x)))
        return self.pos_output(x), self.cos_output(x), self.sin_output(x), self.width_output(x)


class ConvBnRelu(nn.Sequential):
    """conv (bias-free) + batch norm + ReLU; keys `{name}.0.weight`, `{name}.1.*`."""

    def __init__(self, cin, cout, k, stride, pad):
        super().__init__(nn.Conv2d(cin, cout, k, stride, pad, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class DeconvBnRelu(nn.Sequential):
    """transposed conv (bias-free) + batch norm + ReLU."""

    def __init__(self, cin, cout, k, stride, pad):
        super().__init__(nn.ConvTranspose2d(cin, cout, k, stride, pad, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class SqueezeExcitation(nn.Module):
    """Squeeze (global average pool) and excitation (fc, ReLU, fc, sigmoid) channel rescaling."""

    def __init__(self, channels, reduction=16):
        super().__init__()
        hidden = max(channels // reduction, 1)
        self.fc1 = nn.Linear(channels, hidden)
        self.fc2 = nn.Linear(hidden, channels)

    def forward(self, x):
        s = x.mean(dim=(2, 3))
        s = torch.sigmoid(self.fc2(F.relu(self.fc1(s))))
        return x * s[:, :, None, None]


class SEBottleneck(nn.Module):
    """1x1 reduce (/4), 3x3, 1x1 restore, SE (reduction 16), identity add, ReLU."""

    def __init__(self, channels, reduction=16, use_se=True):
        super().__init__()
        mid = channels // 4
        self.conv1 = nn.Conv2d(channels, mid, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(mid)
        self.conv2 = nn.Conv2d(mid, mid, 3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(mid)
        self.conv3 = nn.Conv2d(mid, channels, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(channels)
        self.se = SqueezeExcitation(channels, reduction) if use_se else None

    def forward(self, x):
        y = F.relu(self.bn1(self.conv1(x)))
        y = F.relu(self.bn2(self.conv2(y)))
        y = self.bn3(self.conv3(y))
        if self.se is not None:
            y = self.se(y)
        return F.relu(y + x)


class SSGDGraspNet(nn.Module):
    """The SS-GD grasp detection module.

    Input: Mask-D, N x 4 x H x W (masked RGB, 3 channels, then depth; see `mask_d_input`), H and W
    multiples of 8. Encoder: conv 9x9/1 (C), three conv 4x4/2 (2C, 4C, 8C), each BN + ReLU. Five
    SE-Bottleneck blocks on 8C. Decoder: three transposed conv 4x4/2 (4C, 2C, C) with BN + ReLU
    and a transposed conv 9x9/1 (C), back to H x W. Heads (1x1 convs): quality, angle (cos 2θ, sin
    2θ as two channels), width (fraction of 150 px, as GR-ConvNet).
    """

    def __init__(self, channels=32, blocks=5, use_se=True, reduction=16):
        super().__init__()
        c = channels
        self.encoder = nn.Sequential(
            ConvBnRelu(4, c, 9, 1, 4),
            ConvBnRelu(c, 2 * c, 4, 2, 1),
            ConvBnRelu(2 * c, 4 * c, 4, 2, 1),
            ConvBnRelu(4 * c, 8 * c, 4, 2, 1),
        )
        self.bottleneck = nn.Sequential(*[SEBottleneck(8 * c, reduction, use_se) for _ in range(blocks)])
        self.decoder = nn.Sequential(
            DeconvBnRelu(8 * c, 4 * c, 4, 2, 1),
            DeconvBnRelu(4 * c, 2 * c, 4, 2, 1),
            DeconvBnRelu(2 * c, c, 4, 2, 1),
            nn.ConvTranspose2d(c, c, 9, 1, 4),
        )
        self.quality_head = nn.Conv2d(c, 1, 1)
        self.angle_head = nn.Conv2d(c, 2, 1)
        self.width_head = nn.Conv2d(c, 1, 1)

    def forward(self, x):
        f = self.decoder(self.bottleneck(self.encoder(x)))
        a = self.angle_head(f)
        return self.quality_head(f), a[:, 0:1], a[:, 1:2], self.width_head(f)


def grconvnet_input(rgb, depth_m):
    """GR-ConvNet's normalisation: rgb (H, W, 3) uint8-valued, depth (H, W) metres ->
    1 x 4 x H x W, channel 0 = clip(d - mean(d), -1, 1), channels 1-3 = rgb/255 - mean(rgb/255)."""
    d = torch.as_tensor(depth_m, dtype=torch.float32)
    d = torch.clamp(d - d.mean(), -1.0, 1.0)
    c = torch.as_tensor(rgb, dtype=torch.float32) / 255.0
    c = (c - c.mean()).permute(2, 0, 1)
    return torch.cat([d[None], c], 0)[None]


def mask_d_input(rgb, depth_m, mask):
    """SS-GD's Mask-D input: 1 x 4 x H x W, channels 0-2 = (rgb/255 - mean(rgb/255)) * mask,
    channel 3 = clip(d - mean(d), -1, 1); means over the whole crop."""
    m = torch.as_tensor(mask, dtype=torch.float32)
    d = torch.as_tensor(depth_m, dtype=torch.float32)
    d = torch.clamp(d - d.mean(), -1.0, 1.0)
    c = torch.as_tensor(rgb, dtype=torch.float32) / 255.0
    c = ((c - c.mean()) * m[..., None]).permute(2, 0, 1)
    return torch.cat([c, d[None]], 0)[None]


def randomise_batch_norms(model, generator):
    """Gives every batch norm non-trivial statistics and affine parameters (for parity fixtures)."""
    for mod in model.modules():
        if isinstance(mod, nn.BatchNorm2d):
            n = mod.num_features
            mod.weight.data = torch.rand(n, generator=generator) + 0.5
            mod.bias.data = torch.rand(n, generator=generator) * 0.2 - 0.1
            mod.running_mean = torch.rand(n, generator=generator) * 0.2 - 0.1
            mod.running_var = torch.rand(n, generator=generator) + 0.5


def state_dict_for_export(model):
    """state_dict without `num_batches_tracked` (ssgd ignores it), contiguous f32."""
    return {k: v.detach().float().contiguous() for k, v in model.state_dict().items() if not k.endswith("num_batches_tracked")}
