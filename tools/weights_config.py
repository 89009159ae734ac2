"""The `ssgd.config` metadata of a weights file (safetensors): what ssgd reads beside the tensors
(the model's configuration, `score_thresh`, `focal_px`, `input`), read and rewritten in one place.
"""
import json
import os

from safetensors import safe_open
from safetensors.torch import load_file, save_file

CONFIG_KEY = "ssgd.config"


def read_config(path, required=False):
    """The `ssgd.config` of weights file `path` as a dict: {} when it has none, unless `required`
    (then a ValueError naming the file)."""
    with safe_open(path, "pt") as f:
        text = (f.metadata() or {}).get(CONFIG_KEY)
    if text is None:
        if required:
            raise ValueError(f"{path}: no {CONFIG_KEY} metadata (not weights written by tools/train)")
        return {}
    return json.loads(text)


def update_config(path, changes):
    """Rewrites weights file `path` with `changes` merged into its `ssgd.config`, the tensors and
    the other metadata as they were. The new file replaces the old one whole (written beside it,
    then renamed), so that an interrupted run leaves the old file, not a part of the new one."""
    with safe_open(path, "pt") as f:
        meta = dict(f.metadata() or {})
    cfg = json.loads(meta.get(CONFIG_KEY, "{}"))
    cfg.update(changes)
    meta[CONFIG_KEY] = json.dumps(cfg)
    tensors = load_file(path)
    tmp = path + ".tmp"
    save_file(tensors, tmp, metadata=meta)
    os.replace(tmp, path)
    return cfg
