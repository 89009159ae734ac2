#!/usr/bin/env python3
"""PyTorch side of `ssgd bench`: the same stage, model, weights and input size in eval mode under
torch.inference_mode(), printing the same JSON fields (latency median/p90/min after warm-up,
throughput, peak RSS).

Usage: .venv/bin/python tools/bench_torch.py --stage grasp|swin [--grasp-weights W | --seg-weights W]
       [--model ssgd|grconvnet] [--objects N] [--crop 224] [--size 640x480] [--iters 10] [--warmup 2]
       [--threads 2] [--device cpu|cuda]
       [--save-weights W]   (write the seeded random weights it made, for ssgd to load)
"""
import argparse
import json
import os
import resource
import sys
import time

import torch
from safetensors.torch import load_file, save_file

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from grasp_models import GenerativeResnet, SSGDGraspNet, randomise_batch_norms, state_dict_for_export  # noqa: E402
from swin_reference import export as export_swin  # noqa: E402
from swin_reference import swin_t_body  # noqa: E402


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
    from seg_reference import build, export as export_seg
    torch.manual_seed(0)
    model = build(min_size=480, max_size=640)
    if args.seg_weights:
        model.load_state_dict(load_file(args.seg_weights), strict=False)
    if args.save_weights:
        meta = {"ssgd.arch": "ssgd_seg", "ssgd.config": json.dumps({"min_size": 480, "max_size": 640})}
        save_file(export_seg(model), args.save_weights, metadata=meta)
    return model.eval()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stage", default="grasp", choices=["grasp", "swin", "segment"])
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
    if args.stage == "grasp":
        net = grasp_model(args).to(args.device)
        shape = (args.objects, 4, args.crop, args.crop)
    elif args.stage == "swin":
        net = swin_model(args).to(args.device)
        w, h = (int(v) for v in args.size.lower().split("x"))
        shape = (1, 3, h, w)
    else:
        net = segment_model(args).to(args.device)
        w, h = (int(v) for v in args.size.lower().split("x"))
        shape = (1, 3, h, w)
    idx = torch.arange(shape[0] * shape[1] * shape[2] * shape[3], dtype=torch.int64)
    x_host = (((idx * 7919) % 2000).float() / 1000.0 - 1.0).reshape(shape)
    if args.stage == "segment":
        x_host = (((idx * 7919) % 1000).float() / 1000.0).reshape(shape)
    times = []
    with torch.inference_mode():
        for i in range(args.warmup + args.iters):
            t = time.perf_counter()
            x = x_host.to(args.device)
            if args.stage == "grasp":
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
        "model": {"swin": "swin_t", "segment": "maskrcnn_swin_t_fpn"}.get(args.stage, "grconvnet" if isinstance(net, GenerativeResnet) else "ssgd"),
        "objects": shape[0], "input_shape": list(shape), "iters": args.iters, "warmup": args.warmup,
        "latency_ms": {"median": at(0.5), "p90": at(0.9), "min": times[0]},
        "throughput_objects_per_s": args.objects / (at(0.5) / 1e3),
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }, indent=2))


if __name__ == "__main__":
    main()
