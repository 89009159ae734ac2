#!/usr/bin/env python3
"""PyTorch side of `ssgd bench`: the same stage, model, weights and input size in eval mode under
torch.inference_mode(), printing the same JSON fields (latency median/p90/min after warm-up,
throughput, peak RSS).

`--stage all` is the cascade of `ssgd detect` on an RGB-D frame: depth holes filled, the
segmentation model, per-object 224 Mask-D crops batched through the grasp net, and the published
decoding (skimage Gaussian filters, best quality inside each mask).

Usage: .venv/bin/python -m tools.bench.bench_torch --stage grasp|swin|segment|all [--grasp-weights W | --seg-weights W]
       [--model ssgd|grconvnet] [--objects N] [--crop 224] [--size 640x480] [--iters 10] [--warmup 2]
       [--threads 2] [--device cpu|cuda] [--rgb R --depth D (all)]
       [--save-weights W]   (write the seeded random weights it made, for ssgd to load)
"""
import argparse
import json
import resource
import time

import torch
from safetensors.torch import load_file, save_file

from tools.ref.grasp_models import GenerativeResnet, SSGDGraspNet, randomise_batch_norms, state_dict_for_export
from tools.ref.swin_reference import export as export_swin
from tools.ref.swin_reference import swin_t_body


def grasp_model(args):
    if args.grasp_weights:
        sd = load_file(args.grasp_weights)
        if args.model == "grconvnet" or "conv1.weight" in sd:
            net = GenerativeResnet(channel_size=sd["conv1.weight"].shape[0])
        else:
            c = sd["encoder.0.0.weight"].shape[0]
            blocks = len({k.split(".")[1] for k in sd if k.startswith("bottleneck.")})
            net = SSGDGraspNet(channels=c, blocks=blocks, use_se="bottleneck.0.se.fc1.weight" in sd)
        net.load_state_dict(sd, strict=False)
    else:
        torch.manual_seed(0)
        net = SSGDGraspNet(channels=32)
        randomise_batch_norms(net, torch.Generator().manual_seed(0))
    if args.save_weights:
        save_file(state_dict_for_export(net), args.save_weights)
    return net.eval()


def swin_model(args):
    torch.manual_seed(0)
    body = swin_t_body()
    if args.seg_weights:
        sd = load_file(args.seg_weights)
        body.load_state_dict({k[len("backbone.body."):]: v for k, v in sd.items() if k.startswith("backbone.body.")}, strict=False)
    if args.save_weights:
        save_file(export_swin(body), args.save_weights)
    return body.eval()


def segment_model(args):
    """The segmentation model the weights' `ssgd.config` describes; its score threshold is
    torchvision's evaluation one (0.05, as `ssgd bench --stage segment`) except for `all`,
    which uses the declared one (as `ssgd detect`)."""
    from tools.ref.seg_reference import build_from_config, export as export_seg
    from tools.weights_config import read_config
    torch.manual_seed(0)
    cfg = {"min_size": 480, "max_size": 640}
    if args.seg_weights:
        cfg = read_config(args.seg_weights) or cfg
    declared = cfg.pop("score_thresh", 0.05)
    score_thresh = declared if args.stage == "all" else 0.05
    model = build_from_config(cfg, box_score_thresh=score_thresh)
    model.channels = 4 if cfg.get("input") == "rgbd" else 3
    if args.seg_weights:
        model.load_state_dict(load_file(args.seg_weights), strict=False)
    if args.save_weights:
        meta = {"ssgd.arch": "ssgd_seg", "ssgd.config": json.dumps({"min_size": 480, "max_size": 640})}
        save_file(export_seg(model), args.save_weights, metadata=meta)
    return model.eval()


class Cascade:
    """ssgd detect's work in PyTorch (eval, inference mode): fill depth holes, segment, one
    Mask-D crop per detection (224, centred on the box, scaled down for large objects), one
    batched grasp pass, skimage-Gaussian decoding and the best quality inside each mask."""

    def __init__(self, args):
        import numpy as np
        from PIL import Image
        self.np = np
        self.seg = segment_model(args).to(args.device)
        self.grasp = grasp_model(args).to(args.device)
        self.device = args.device
        self.rgb = np.asarray(Image.open(args.rgb).convert("RGB"), np.float32)
        self.depth = np.asarray(Image.open(args.depth), np.float32) / 1000.0
        # RGB-D segmentation weights read ssgd's hole-filled depth; it is made once, here, outside
        # the timed call (a Python loop; ssgd's own timing includes its fill).
        self.depth_input = None
        if self.seg.channels == 4:
            from tools.ref.seg_reference import depth_channel, fill_depth_holes
            self.depth_input = depth_channel(fill_depth_holes(self.depth)).to(self.device)
        self.objects = 0

    def __call__(self):
        import torch.nn.functional as F
        from skimage.filters import gaussian
        np = self.np
        depth = self.depth.copy()
        holes = depth <= 0
        depth[holes] = np.median(depth[~holes]) if (~holes).any() else 0.0
        h, w = depth.shape
        img = torch.from_numpy(self.rgb).permute(2, 0, 1).to(self.device) / 255.0
        if self.depth_input is not None:
            img = torch.cat([img, self.depth_input])
        det = self.seg([img])[0]
        masks = (det["masks"][:, 0] > 0.5).cpu()
        frame = torch.cat([torch.from_numpy(self.rgb).permute(2, 0, 1), torch.from_numpy(depth)[None]], 0)
        crops, crop_masks = [], []
        for box, m in zip(det["boxes"].cpu().tolist(), masks):
            x0, y0, x1, y1 = box
            side = max(224, int(x1 - x0) + 1, int(y1 - y0) + 1)
            cx, cy = (x0 + x1 + 1) / 2, (y0 + y1 + 1) / 2
            left = int(min(max(round(cx - side / 2), 0), max(w - side, 0)))
            top = int(min(max(round(cy - side / 2), 0), max(h - side, 0)))
            win = torch.cat([frame, m[None].float()], 0)[:, top:top + side, left:left + side]
            if win.shape[1:] != (224, 224):
                win = F.interpolate(win[None], size=(224, 224), mode="bilinear", align_corners=False)[0]
            rgb = win[:3] / 255.0
            d = win[3]
            cm = win[4] > 0.5
            x = torch.cat([(rgb - rgb.mean()) * cm, torch.clamp(d - d.mean(), -1, 1)[None]], 0)
            crops.append(x)
            crop_masks.append(cm.numpy())
        self.objects = len(crops)
        if not crops:
            return []
        outs = [o.cpu().numpy() for o in self.grasp(torch.stack(crops).to(self.device))]
        grasps = []
        for i, cm in enumerate(crop_masks):
            q = gaussian(outs[0][i, 0].astype(np.float64), 2.0, preserve_range=True)
            ang = gaussian(np.arctan2(outs[2][i, 0], outs[1][i, 0]) / 2.0, 2.0, preserve_range=True)
            wid = gaussian(outs[3][i, 0] * 150.0, 1.0, preserve_range=True)
            r, c = np.unravel_index(np.argmax(np.where(cm, q, -np.inf)), q.shape)
            grasps.append((r, c, ang[r, c], wid[r, c]))
        return grasps


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stage", default="grasp", choices=["grasp", "swin", "segment", "all"])
    ap.add_argument("--rgb", default="examples/scene_pile/rgb.png")
    ap.add_argument("--depth", default="examples/scene_pile/depth.png")
    ap.add_argument("--grasp-weights")
    ap.add_argument("--seg-weights")
    ap.add_argument("--model", choices=["ssgd", "grconvnet"])
    ap.add_argument("--objects", type=int, default=1)
    ap.add_argument("--crop", type=int, default=224)
    ap.add_argument("--size", default="640x480", help="WIDTHxHEIGHT of the swin input")
    ap.add_argument("--iters", type=int, default=10)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--save-weights")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    if args.stage == "all":
        args.grasp_weights = args.grasp_weights or "weights/ssgd_grasp.safetensors"
        args.seg_weights = args.seg_weights or "weights/ssgd_seg.safetensors"
    if args.stage == "all":
        net = Cascade(args)
        shape = (1, 4) + net.depth.shape
    elif args.stage == "grasp":
        net = grasp_model(args).to(args.device)
        shape = (args.objects, 4, args.crop, args.crop)
    elif args.stage == "swin":
        net = swin_model(args).to(args.device)
        w, h = (int(v) for v in args.size.lower().split("x"))
        shape = (1, 3, h, w)
    else:
        net = segment_model(args).to(args.device)
        w, h = (int(v) for v in args.size.lower().split("x"))
        shape = (1, net.channels, h, w)
    idx = torch.arange(shape[0] * shape[1] * shape[2] * shape[3], dtype=torch.int64)
    x_host = (((idx * 7919) % 2000).float() / 1000.0 - 1.0).reshape(shape)
    if args.stage == "segment":
        x_host = (((idx * 7919) % 1000).float() / 1000.0).reshape(shape)
    times = []
    with torch.inference_mode():
        for i in range(args.warmup + args.iters):
            t = time.perf_counter()
            x = x_host.to(args.device)
            if args.stage == "all":
                outs = []
                net()
            elif args.stage == "grasp":
                outs = net(x)
            elif args.stage == "swin":
                outs = net(x)[1]
            else:
                outs = list(net([x[0]])[0].values())
            _ = [o.cpu() for o in outs]
            ms = (time.perf_counter() - t) * 1e3
            if i >= args.warmup:
                times.append(ms)
    times.sort()
    at = lambda q: times[round((len(times) - 1) * q)]  # noqa: E731
    print(json.dumps({
        "stage": args.stage, "backend": "torch-" + args.device, "adapter": torch.cuda.get_device_name() if args.device == "cuda" else f"cpu x{args.threads} threads",
        "torch": torch.__version__,
        "model": {"swin": "swin_t", "segment": "maskrcnn_swin_fpn", "all": "cascade"}.get(args.stage, "grconvnet" if isinstance(net, GenerativeResnet) else "ssgd"),
        "objects": net.objects if args.stage == "all" else shape[0], "input_shape": list(shape), "iters": args.iters, "warmup": args.warmup,
        "latency_ms": {"median": at(0.5), "p90": at(0.9), "min": times[0]},
        "throughput_objects_per_s": (net.objects if args.stage == "all" else args.objects) / (at(0.5) / 1e3),
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }, indent=2))


if __name__ == "__main__":
    main()
