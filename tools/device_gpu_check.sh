#!/bin/bash
# The GPU path on a machine with a GPU: the adapter, the example pile's cascade on the GPU
# against the CPU, and `ssgd bench` of every stage on both backends. Prepared for a GPU machine
# that gets a copy of the working tree and .devicebin/ (at most 64 MiB together), with no Rust
# toolchain and nothing to fetch, and a Vulkan loader that may be missing.
#
#   bash tools/device_gpu_check.sh prepare       # where the Rust toolchain is: a stripped ssgd without built-in weights and the Vulkan loader in .devicebin/
#   OUT=DIR bash tools/device_gpu_check.sh run   # on the GPU machine: the results into $OUT
#
# `prepare` builds ssgd with `--no-default-features`, so that it reads the shipped weights from
# weights/ (SSGD_WEIGHTS_DIR), which travel with the tree. It strips the binary (about 10 MB),
# then builds the default binary again. It downloads Debian's libvulkan1 (`apt-get download`)
# and checks with tools/device_fits.sh that the tree and .devicebin stay under 64 MiB.
#
# `run` writes into $OUT, the script's output folder:
# - info.txt: `ssgd info`, the adapter;
# - detect_gpu.json, detect_cpu.json: the example pile's cascade on each backend;
# - compare.txt: the two sets of grasps side by side, and the largest differences;
# - bench_gpu.txt, bench_cpu.txt: `ssgd bench` of grasp (1 and 16 objects), swin, segment and
#   all, one JSON report after another;
# - log.txt: every command and its exit status.
# BACKENDS (default "gpu cpu") and ITERS (default 10) change what runs, for a try on another machine.
# A step that fails is logged, and the steps after it still run.
set -uo pipefail
cd "$(dirname "$0")/.."

BIN=.devicebin
EX=examples/scene_pile

case "${1:-}" in
prepare)
    set -e
    mkdir -p "$BIN"
    cargo build --release --no-default-features --bin ssgd
    cp target/release/ssgd "$BIN/ssgd"
    strip "$BIN/ssgd"
    cargo build --release --bin ssgd
    rm -f "$BIN"/libvulkan1_*.deb
    lists=$(mktemp -d)
    mkdir -p "$lists/partial"
    o="-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=$lists"
    apt-get $o update > /dev/null
    (cd "$BIN" && apt-get $o download libvulkan1 2>&1 | grep -v "unsandboxed" || true)
    rm -rf "$lists"
    ls "$BIN"/libvulkan1_*.deb > /dev/null
    bash tools/device_fits.sh "$BIN"
    ;;
run)
    : "${OUT:?device_gpu_check run: OUT is unset (set it to the folder for the results)}"
    [ -x "$BIN/ssgd" ] || { echo "device_gpu_check: $BIN/ssgd is missing: run 'bash tools/device_gpu_check.sh prepare' where the Rust toolchain is and copy $BIN here" >&2; exit 1; }
    if ! ldconfig -p | grep -q libvulkan.so.1; then
        for f in "$BIN"/libvulkan1_*.deb; do dpkg -x "$f" /; done
        ldconfig
    fi
    icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
    [ -f "$icd" ] && export VK_DRIVER_FILES="$icd"
    export SSGD_WEIGHTS_DIR=weights XDG_RUNTIME_DIR=/tmp
    BACKENDS=${BACKENDS:-gpu cpu}
    log="$OUT/log.txt"
    step() {  # step OUTFILE CMD...: runs CMD with stdout into OUTFILE (appended), logs its status
        local out=$1
        shift
        local t0=$SECONDS
        "$@" >> "$out" 2>> "$log"
        echo "rc=$? $((SECONDS - t0))s: $*" >> "$log"
    }
    nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader >> "$log" 2>&1
    step "$OUT/info.txt" "$BIN/ssgd" info
    frame=(--rgb "$EX/rgb.png" --depth "$EX/depth.png" --camera "$EX/camera.json")
    for backend in $BACKENDS; do
        step "$OUT/detect_$backend.json" "$BIN/ssgd" detect "${frame[@]}" --backend "$backend"
    done
    [ -s "$OUT/detect_gpu.json" ] && [ -s "$OUT/detect_cpu.json" ] &&
        step "$OUT/compare.txt" python3 - "$OUT/detect_gpu.json" "$OUT/detect_cpu.json" <<'EOF'
import json, sys
g, c = (json.load(open(p)) for p in sys.argv[1:3])
print("adapter:", g.get("adapter"), "| grasps: gpu", len(g["grasps"]), "cpu", len(c["grasps"]))
worst = {"pixel": 0.0, "quality": 0.0, "width_open_m": 0.0, "angle_rad": 0.0}
for a, b in zip(g["grasps"], c["grasps"]):
    d = max(abs(a["pixel"]["x"] - b["pixel"]["x"]), abs(a["pixel"]["y"] - b["pixel"]["y"]))
    worst["pixel"] = max(worst["pixel"], d)
    for k in ("quality", "width_open_m", "angle_rad"):
        worst[k] = max(worst[k], abs(a[k] - b[k]))
    print(f"gpu ({a['pixel']['x']:.1f}, {a['pixel']['y']:.1f}) q {a['quality']:.6f} | cpu ({b['pixel']['x']:.1f}, {b['pixel']['y']:.1f}) q {b['quality']:.6f}")
print("largest differences:", worst)
print("timings_ms gpu:", g.get("timings_ms"))
print("timings_ms cpu:", c.get("timings_ms"))
EOF
    for backend in $BACKENDS; do
        out="$OUT/bench_$backend.txt"
        step "$out" "$BIN/ssgd" bench --backend "$backend" --stage grasp --objects 1 --iters "${ITERS:-10}"
        step "$out" "$BIN/ssgd" bench --backend "$backend" --stage grasp --objects 16 --iters "${ITERS:-10}"
        step "$out" "$BIN/ssgd" bench --backend "$backend" --stage swin --iters "${ITERS:-10}"
        step "$out" "$BIN/ssgd" bench --backend "$backend" --stage segment --iters "${ITERS:-10}"
        step "$out" "$BIN/ssgd" bench --backend "$backend" --stage all --iters "${ITERS:-10}"
    done
    cat "$log"
    ;;
*)
    echo "usage: bash tools/device_gpu_check.sh prepare | run" >&2
    exit 2
    ;;
esac
