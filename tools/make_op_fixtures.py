#!/usr/bin/env python3
"""Writes tests/fixtures/ops.safetensors: inputs, weights and PyTorch's outputs for every backend op.

Each case `NAME` stores tensors `NAME.x`, optional `NAME.y` / `NAME.w` / `NAME.b` / `NAME.r`, and
`NAME.out`; the metadata entry `ssgd.cases` is a JSON list of {name, op, params}. The Rust test
`tests/torch_ops.rs` replays every case on the CPU and GPU backends.

Usage: .venv/bin/python tools/make_op_fixtures.py [--out tests/fixtures/ops.safetensors]
"""
import argparse
import json

import torch
import torch.nn.functional as F
from safetensors.torch import save_file

torch.manual_seed(1234)
tensors = {}
cases = []


def rnd(*shape, scale=1.0):
    return (torch.rand(*shape) * 2 - 1) * scale


def add(name, op, params, out, **ins):
    for k, v in ins.items():
        if v is not None:
            tensors[f"{name}.{k}"] = v.detach().clone().contiguous()
    tensors[f"{name}.out"] = out.detach().clone().contiguous()
    cases.append({"name": name, "op": op, "params": params})


def conv_cases():
    specs = [
        # n, cin, h, w, cout, k, stride, pad, dil, groups, bias, act
        (1, 3, 17, 19, 8, (3, 3), (1, 1), (1, 1), (1, 1), 1, True, "none"),
        (2, 4, 13, 11, 6, (3, 3), (2, 2), (1, 1), (1, 1), 2, True, "relu"),
        (1, 8, 20, 20, 8, (3, 3), (1, 1), (2, 2), (2, 2), 8, False, "none"),
        (1, 4, 30, 31, 16, (9, 9), (1, 1), (4, 4), (1, 1), 1, True, "relu"),
        (2, 16, 15, 15, 32, (4, 4), (2, 2), (1, 1), (1, 1), 1, True, "none"),
        (1, 3, 7, 9, 5, (2, 3), (1, 2), (0, 1), (1, 1), 1, False, "none"),
        (1, 64, 16, 16, 65, (3, 3), (1, 1), (1, 1), (1, 1), 1, True, "none"),
        (2, 16, 9, 10, 24, (1, 1), (1, 1), (0, 0), (1, 1), 1, True, "relu"),
        (1, 8, 9, 10, 6, (1, 1), (2, 2), (0, 0), (1, 1), 2, True, "none"),
    ]
    for i, (n, cin, h, w, cout, k, s, p, d, g, bias, act) in enumerate(specs):
        x = rnd(n, cin, h, w)
        wt = rnd(cout, cin // g, *k, scale=0.3)
        b = rnd(cout) if bias else None
        y = F.conv2d(x, wt, b, stride=s, padding=p, dilation=d, groups=g)
        if act == "relu":
            y = F.relu(y)
        add(f"conv2d_{i}", "conv2d", {"stride": s, "padding": p, "dilation": d, "groups": g, "act": act}, y, x=x, w=wt, b=b)


def conv_transpose_cases():
    specs = [
        # n, cin, h, w, cout, k, stride, pad, out_pad, dil, groups, bias
        (1, 8, 7, 9, 4, 4, 2, 1, 0, 1, 1, True),
        (2, 6, 5, 5, 6, 3, 2, 1, 1, 1, 2, True),
        (1, 3, 4, 6, 5, 2, 2, 0, 0, 1, 1, False),
        (1, 4, 6, 6, 3, 9, 1, 4, 0, 1, 1, True),
        (3, 5, 5, 4, 7, 3, 1, 2, 0, 2, 1, True),
        (1, 4, 5, 6, 6, 3, 3, 2, 1, 2, 2, True),
        (1, 4, 6, 6, 3, 3, 1, 3, 0, 1, 1, True),
    ]
    for i, (n, cin, h, w, cout, k, s, p, op, d, g, bias) in enumerate(specs):
        x = rnd(n, cin, h, w)
        wt = rnd(cin, cout // g, k, k, scale=0.3)
        b = rnd(cout) if bias else None
        y = F.conv_transpose2d(x, wt, b, stride=s, padding=p, output_padding=op, groups=g, dilation=d)
        add(f"conv_transpose2d_{i}", "conv_transpose2d",
            {"stride": [s, s], "padding": [p, p], "output_padding": [op, op], "dilation": [d, d], "groups": g}, y, x=x, w=wt, b=b)


def bn_fold_cases():
    for i, (cin, cout) in enumerate([(3, 8), (16, 5)]):
        conv = torch.nn.Conv2d(cin, cout, 3, padding=1, bias=(i == 0))
        bn = torch.nn.BatchNorm2d(cout)
        bn.weight.data = rnd(cout) + 1.5
        bn.bias.data = rnd(cout)
        bn.running_mean = rnd(cout)
        bn.running_var = torch.rand(cout) + 0.2
        bn.eval()
        x = rnd(2, cin, 9, 10)
        with torch.no_grad():
            y = bn(conv(x))
        add(f"conv_bn_{i}", "conv_bn", {}, y, x=x, w=conv.weight.data,
            b=conv.bias.data if conv.bias is not None else None,
            bn_weight=bn.weight.data, bn_bias=bn.bias.data, bn_mean=bn.running_mean, bn_var=bn.running_var)
        # A standalone batch norm (no conv before it): the per-channel affine op.
        xin = rnd(2, cout, 4, 5)
        with torch.no_grad():
            z = bn(xin)
        add(f"batch_norm_{i}", "batch_norm", {}, z, x=xin,
            bn_weight=bn.weight.data, bn_bias=bn.bias.data, bn_mean=bn.running_mean, bn_var=bn.running_var)


def dense_cases():
    for i, (a, b, tb, bias) in enumerate([
        ((65, 33), (33, 70), False, False),
        ((2, 3, 17, 64), (2, 3, 64, 19), False, False),
        ((2, 1, 5, 8), (3, 8, 6), False, False),
        ((4, 7, 96), (130, 96), True, True),
    ]):
        x, y = rnd(*a), rnd(*b)
        bb = rnd(b[-2] if tb else b[-1]) if bias else None
        out = F.linear(x, y, bb) if tb else torch.matmul(x, y)
        add(f"matmul_{i}", "matmul", {"transpose_b": tb}, out, x=x, y=y, b=bb)
    for i, shape in enumerate([(5, 7), (3, 4, 96), (2, 300)]):
        x = rnd(*shape, scale=3.0)
        g, b = rnd(shape[-1]), rnd(shape[-1])
        add(f"layer_norm_{i}", "layer_norm", {"eps": 1e-5}, F.layer_norm(x, (shape[-1],), g, b, 1e-5), x=x, w=g, b=b)
        add(f"softmax_{i}", "softmax", {}, F.softmax(x * 4, dim=-1), x=x * 4)
    x = rnd(1000, scale=6.0)
    add("relu", "activation", {"act": "relu"}, F.relu(x), x=x)
    add("gelu", "activation", {"act": "gelu"}, F.gelu(x), x=x)
    add("sigmoid", "activation", {"act": "sigmoid"}, torch.sigmoid(x), x=x)
    for i, (a, b) in enumerate([((2, 3, 4), (3, 1)), ((2, 1, 4, 1), (3, 1, 5)), ((2, 8, 5, 5), (2, 8, 1, 1))]):
        x, y = rnd(*a), rnd(*b)
        add(f"add_{i}", "add", {}, x + y, x=x, y=y)
        add(f"mul_{i}", "mul", {}, x * y, x=x, y=y)


def spatial_cases():
    for i, shape in enumerate([(2, 3, 7, 9), (1, 2, 33, 65)]):
        x = rnd(*shape)
        add(f"global_avg_pool_{i}", "global_avg_pool", {}, F.adaptive_avg_pool2d(x, 1), x=x)
    for i, (k, s, p, d, ceil) in enumerate([(3, 2, 1, 1, False), (2, 2, 0, 1, False), (1, 2, 0, 1, False), (3, 2, 0, 1, True), (3, 1, 1, 2, False)]):
        x = rnd(2, 3, 10, 11)
        add(f"max_pool2d_{i}", "max_pool2d", {"kernel": k, "stride": s, "padding": p, "dilation": d, "ceil_mode": ceil},
            F.max_pool2d(x, k, s, p, d, ceil_mode=ceil), x=x)
    for i, (shape, size) in enumerate([((1, 2, 5, 7), (10, 14)), ((1, 2, 5, 7), (11, 13)), ((2, 3, 9, 8), (3, 4)), ((1, 1, 1, 1), (4, 3))]):
        x = rnd(*shape)
        add(f"nearest_{i}", "resize", {"size": size, "mode": "nearest"}, F.interpolate(x, size=size, mode="nearest"), x=x)
        add(f"bilinear_{i}", "resize", {"size": size, "mode": "bilinear"},
            F.interpolate(x, size=size, mode="bilinear", align_corners=False), x=x)


def layout_cases():
    a, b = rnd(2, 3, 4, 5), rnd(2, 2, 4, 5)
    add("concat_0", "concat", {"dim": 1}, torch.cat([a, b], 1), x=a, y=b)
    x = rnd(2, 3, 4, 5)
    add("permute_0", "permute", {"dims": [0, 2, 3, 1]}, x.permute(0, 2, 3, 1), x=x)
    x = rnd(2, 3, 4)
    add("pad_0", "pad", {"pads": [[0, 0], [1, 2], [3, 0]], "value": -1.5}, F.pad(x, (3, 0, 1, 2), value=-1.5), x=x)
    x = rnd(4, 9, 6)
    add("slice_0", "slice", {"dim": 1, "start": 1, "end": 8, "step": 2}, x[:, 1:8:2], x=x)


def roi_cases():
    from torchvision.ops import roi_align
    x = rnd(2, 3, 17, 23)
    rois = torch.tensor([[0, 1.5, 2.0, 14.7, 10.2], [1, -3.0, 4.0, 30.0, 20.0], [0, 5.0, 5.0, 5.2, 5.1], [1, 10.0, 0.0, 22.9, 16.9]])
    for i, (size, scale, ratio, aligned) in enumerate([((7, 7), 1.0, 2, False), ((5, 4), 0.5, 2, False), ((3, 3), 1.0, 0, False), ((4, 4), 0.75, 2, True)]):
        y = roi_align(x, rois, size, spatial_scale=scale, sampling_ratio=ratio, aligned=aligned)
        add(f"roi_align_{i}", "roi_align", {"output": list(size), "spatial_scale": scale, "sampling_ratio": ratio, "aligned": aligned}, y, x=x, y=rois)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="tests/fixtures/ops.safetensors")
    args = ap.parse_args()
    conv_cases()
    conv_transpose_cases()
    bn_fold_cases()
    dense_cases()
    spatial_cases()
    layout_cases()
    roi_cases()
    meta = {"ssgd.cases": json.dumps(cases), "ssgd.torch": torch.__version__}
    save_file({k: v.float() for k, v in tensors.items()}, args.out, metadata=meta)
    print(f"wrote {len(cases)} cases, {len(tensors)} tensors to {args.out}")


if __name__ == "__main__":
    main()
