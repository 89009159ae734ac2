#!/bin/bash
# One short fine-tune of the shipped segmentation on a GPU, prepared for a GPU machine that gets
# a copy of the working tree and .devicedata/ (at most 64 MiB together), where nothing can be
# fetched, in a run of under 10 minutes.
#
#   bash tools/train/device_seg.sh pack           # where data/ is: training scenes at the network's input size into .devicedata/
#   OUT=DIR bash tools/train/device_seg.sh train  # on the GPU machine: the fine-tune; the export and its log into $OUT
#
# `pack` needs the training folders of docs/experiments.md (2026-12-22):
#   data/real_train_h, data/real_train_i    the realistic group;
#   data/train2_0, data/train2_1, data/train2_2    the top-down group;
#   data/test    the split for the end-of-run torch metric.
# It writes them with tools/train/shrink_scenes.py (about 60 KB a scene), then checks with
# tools/device_fits.sh that the tree and the pack together stay under 64 MiB.
#
# `train` runs tools/train/train_seg.py on CUDA from weights/ssgd_seg.safetensors. It uses the
# recipe of the CPU fine-tunes (--depth --hflip --jitter --balance; --cache: the pack is read
# once), at batch $BATCH (default 8)
# and lr $LR (default 5e-5), for $MINUTES minutes (default 6). It writes into $OUT, the script's
# output folder:
#   $OUT/ssgd_seg_gpu.safetensors    under 16 MB, small enough to copy back;
#   $OUT/train.log.
# The checkpoint, with its optimiser, stays in the GPU machine's /tmp. To continue elsewhere, pass
# `--init` with the export. Measure the export where the evaluation splits are, as
# docs/experiments.md measures every candidate. The threshold comes from
# `tools.train.set_score_thresh`, then come the cascades and the real frames.
set -euo pipefail
cd "$(dirname "$0")/../.."

PACK=.devicedata

case "${1:-}" in
pack)
    PY=${PY:-.venv/bin/python}
    if [ -e "$PACK" ] && [ -n "$(ls -A "$PACK")" ]; then
        echo "device_seg: $PACK is not empty; remove it first (rm -rf $PACK)" >&2
        exit 1
    fi
    "$PY" -m tools.train.shrink_scenes --scenes data/real_train_h data/real_train_i --count "${REAL:-180}" --seed 1 --out "$PACK/real"
    "$PY" -m tools.train.shrink_scenes --scenes data/train2_0 data/train2_1 data/train2_2 --count "${TOP:-120}" --seed 2 --out "$PACK/top"
    "$PY" -m tools.train.shrink_scenes --scenes data/test --count 10 --seed 3 --out "$PACK/test"
    bash tools/device_fits.sh "$PACK" || { echo "device_seg: pack fewer scenes (REAL=N TOP=N)" >&2; exit 1; }
    ;;
train)
    : "${OUT:?device_seg train: OUT is unset (set it to the folder for the export and its log)}"
    PY=${PY:-python3}
    DEVICE=${DEVICE:-cuda}
    if [ "$DEVICE" = cuda ] && ! "$PY" -c 'import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)'; then
        echo "device_seg: torch sees no CUDA device here" >&2
        exit 1
    fi
    for d in real top test; do
        [ -d "$PACK/$d" ] || { echo "device_seg: $PACK/$d is missing: run 'bash tools/train/device_seg.sh pack' where data/ is and copy $PACK here" >&2; exit 1; }
    done
    nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null || true
    PYTHONUNBUFFERED=1 "$PY" -m tools.train.train_seg --train "$PACK/real" "$PACK/top" --balance --test "$PACK/test" \
        --out "$OUT/ssgd_seg_gpu.safetensors" --init weights/ssgd_seg.safetensors --checkpoint /tmp/seg_gpu_ckpt.pt \
        --minutes "${MINUTES:-6}" --batch "${BATCH:-8}" --lr "${LR:-5e-5}" --device "$DEVICE" --threads 8 \
        --hflip --jitter --depth --cache --seed "${SEED:-80}" 2>&1 | tee "$OUT/train.log"
    ;;
*)
    echo "usage: bash tools/train/device_seg.sh pack | train" >&2
    exit 2
    ;;
esac
