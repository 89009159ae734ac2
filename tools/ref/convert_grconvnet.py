#!/usr/bin/env python3
"""Converts the official GR-ConvNet checkpoint (a legacy `torch.save` of the whole module) to
safetensors with the original state_dict keys, without the original code: stand-in classes are
registered under the pickled module paths, the pickle is loaded on the CPU, and its state_dict
saved (`num_batches_tracked` dropped, metadata `ssgd.arch = grconvnet3`).

Usage: .venv/bin/python -m tools.ref.convert_grconvnet CHECKPOINT.pt OUT.safetensors [--compare REF.safetensors]
"""
import argparse
import sys
import types

import torch
import torch.nn as nn
from safetensors.torch import load_file, save_file


def register_stand_ins():
    """Empty nn.Module subclasses under the class paths the pickle names; unpickling fills their
    __dict__ (submodules, parameters, buffers), which is all state_dict() needs."""
    class GraspModel(nn.Module):
        pass

    class GenerativeResnet(GraspModel):
        pass

    class ResidualBlock(nn.Module):
        pass

    paths = {
        "inference": {},
        "inference.models": {},
        "inference.models.grasp_model": {"GraspModel": GraspModel, "ResidualBlock": ResidualBlock},
        "inference.models.grconvnet3": {"GenerativeResnet": GenerativeResnet, "ResidualBlock": ResidualBlock},
    }
    for name, attrs in paths.items():
        mod = sys.modules.get(name) or types.ModuleType(name)
        for k, v in attrs.items():
            v.__module__ = name
            setattr(mod, k, v)
        sys.modules[name] = mod


def convert(src, dst):
    register_stand_ins()
    model = torch.load(src, map_location="cpu", weights_only=False)
    sd = {k: v.detach().float().contiguous() for k, v in model.state_dict().items() if not k.endswith("num_batches_tracked")}
    save_file(sd, dst, metadata={"ssgd.arch": "grconvnet3", "source": src.split("/")[-1]})
    return sd


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("out")
    ap.add_argument("--compare", help="a safetensors file the result must equal tensor for tensor")
    args = ap.parse_args()
    sd = convert(args.checkpoint, args.out)
    print(f"wrote {len(sd)} tensors to {args.out}")
    if args.compare:
        ref = load_file(args.compare)
        if set(ref) != set(sd):
            print(f"DIFFERENT keys: only ours {sorted(set(sd) - set(ref))}, only theirs {sorted(set(ref) - set(sd))}")
            sys.exit(1)
        worst = max((sd[k] - ref[k]).abs().max().item() for k in sd)
        print(f"keys identical ({len(sd)}); largest absolute difference {worst:.3g}")
        if worst != 0.0:
            sys.exit(1)


if __name__ == "__main__":
    main()
