#!/usr/bin/env bash
# The catalogue of bad inputs (issue 19): runs `ssgd detect` on the example scene with one bad
# input at a time and prints, as a Markdown table, each input, the exit status, the first line of
# stderr, and whether an output file was left behind (it never may be).
#
#   bash tools/bad_inputs.sh [path/to/ssgd]      # default: target/release/ssgd
set -uo pipefail
cd "$(dirname "$0")/.."
SSGD=${1:-target/release/ssgd}
EX=examples/scene_pile
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
PY=${PYTHON:-python3}

# The bad files, made with Python's standard library only (zlib for PNGs).
"$PY" - "$T" "$EX" <<'EOF'
import json, struct, sys, zlib, shutil
t, ex = sys.argv[1], sys.argv[2]
def png(path, w, h, bit_depth, colour, rows):
    raw = b"".join(b"\0" + r for r in rows)
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    ihdr = struct.pack(">IIBBBBB", w, h, bit_depth, colour, 0, 0, 0)
    open(path, "wb").write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
png(f"{t}/depth8.png", 640, 480, 8, 0, [b"\x5a" * 640] * 480)
png(f"{t}/depth_small.png", 320, 240, 16, 0, [b"\x02\x58" * 320] * 240)
png(f"{t}/depth_zero.png", 640, 480, 16, 0, [b"\0\0" * 640] * 480)
png(f"{t}/depth_metres_as_mm.png", 640, 480, 16, 0, [b"\0\x01" * 640] * 480)
# A PNG whose header claims 100000 x 100000 pixels (and holds one row).
png(f"{t}/huge.png", 100000, 100000, 8, 2, [b"\0" * 30])
open(f"{t}/not_an_image.png", "w").write("hello")
open(f"{t}/empty.png", "wb").close()
seg = open(f"{ex}/../../weights/ssgd_seg.safetensors", "rb").read()
open(f"{t}/truncated.safetensors", "wb").write(seg[: len(seg) // 3])
open(f"{t}/header_only.safetensors", "wb").write(struct.pack("<Q", 1 << 40))
json.dump({"fx": 615.0, "fy": "wide"}, open(f"{t}/camera_bad.json", "w"))
json.dump({"fx": -615.0, "fy": 615.0, "cx": 320, "cy": 240, "width": 640, "height": 480}, open(f"{t}/camera_negative.json", "w"))
json.dump({"fx": 615.0, "fy": 615.0, "cx": 320, "cy": 240, "width": 1280, "height": 720}, open(f"{t}/camera_other_size.json", "w"))
json.dump({"T_robot_camera": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, open(f"{t}/extrinsic_scaled.json", "w"))
json.dump({"T_robot_camera": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, open(f"{t}/extrinsic_3x3.json", "w"))
open(f"{t}/extrinsic_nan.json", "w").write('{"T_robot_camera": [[NaN,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}')
npy_header = "{'descr': '<f4', 'fortran_order': False, 'shape': (480, 640), }"
npy_header += " " * ((64 - (10 + len(npy_header) + 1) % 64) % 64) + "\n"
open(f"{t}/depth_nan.npy", "wb").write(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(npy_header)) + npy_header.encode() + struct.pack("<f", float("nan")) * (480 * 640))
open(f"{t}/depth_short.npy", "wb").write(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(npy_header)) + npy_header.encode() + b"\0" * 100)
shutil.copy(f"{ex}/rgb.png", f"{t}/rgb.png")
EOF

row() {  # description, then arguments: those of the defaults below replace them, others are added
    local what=$1; shift
    declare -A a=([--rgb]="$EX/rgb.png" [--depth]="$EX/depth.png" [--camera]="$EX/camera.json" [--backend]=cpu [--json]="$T/out.json")
    local extra=() shown="$*"
    while [ $# -gt 0 ]; do
        if [[ -v a[$1] ]]; then a[$1]=$2; shift 2; else extra+=("$1"); shift; fi
    done
    local out=${a[--json]} args=()
    for k in "${!a[@]}"; do args+=("$k" "${a[$k]}"); done
    rm -f "$out"
    local err
    err=$("$SSGD" detect "${args[@]}" "${extra[@]}" 2>&1 >/dev/null)
    local rc=$?
    local left=no
    [ -e "$out" ] && left=YES
    printf '| %s | `%s` | %s | %s | %s |\n' "$what" "${shown//$T\//}" "$rc" "$(printf '%s' "$err" | head -1 | sed "s|$T/||g; s/|/\\|/g")" "$left"
}

echo "| bad input | arguments | exit | message (first line of stderr) | output written |"
echo "| --- | --- | --- | --- | --- |"
row "missing RGB file" --rgb "$T/missing.png"
row "missing depth file" --depth "$T/missing_depth.png"
row "RGB that is not an image" --rgb "$T/not_an_image.png"
row "empty RGB file" --rgb "$T/empty.png"
row "PNG header claiming 100000 x 100000" --rgb "$T/huge.png"
row "8-bit depth PNG" --depth "$T/depth8.png"
row "depth of another size" --depth "$T/depth_small.png"
row "depth all zero" --depth "$T/depth_zero.png"
row "depth all NaN (.npy)" --depth "$T/depth_nan.npy"
row ".npy with fewer values than its shape" --depth "$T/depth_short.npy"
row "depth in metres read as millimetres" --depth "$T/depth_metres_as_mm.png"
row "depth scale zero" --depth-scale 0
row "depth scale negative" --depth-scale=-1
row "truncated safetensors" --seg-weights "$T/truncated.safetensors"
row "safetensors header length 2^40" --seg-weights "$T/header_only.safetensors"
row "an image as weights" --seg-weights "$T/rgb.png"
row "grasp weights given as segmentation" --seg-weights weights/ssgd_grasp.safetensors
row "segmentation weights given as grasp" --grasp-weights weights/ssgd_seg.safetensors
row "camera file with a string fx" --camera "$T/camera_bad.json"
row "camera with negative focal length" --camera "$T/camera_negative.json"
row "camera for another image size" --camera "$T/camera_other_size.json"
row "missing camera file" --camera "$T/absent.json"
row "extrinsic with a scale" --extrinsic "$T/extrinsic_scaled.json"
row "extrinsic 3 x 3" --extrinsic "$T/extrinsic_3x3.json"
row "extrinsic with NaN (not JSON)" --extrinsic "$T/extrinsic_nan.json"
row "crop size not a multiple of 8" --crop-size 100
row "lambda above 1" --lambda 1.5
row "score threshold above 1" --score-thresh 1.5
row "no detections allowed" --detections 0
row "output folder that does not exist" --json "$T/no/such/dir/out.json"
row "unknown backend" --backend tpu
row "GPU requested, no such adapter" --backend gpu
