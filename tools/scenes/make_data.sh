#!/usr/bin/env bash
# Writes again the git-ignored data folders that the figures of weights/README.md and
# docs/experiments.md are measured on, with the commands given there (data/ does not outlive a
# machine). Each folder that already holds all its scenes is left alone; an unfinished one is
# written again (the same seed, the same scenes), its generator's output in data/NAME.log; each
# new one gets provenance.json (tools/provenance.py).
#
#   bash tools/scenes/make_data.sh [eval] [cameras] [stack] [labels] [grasp-train] [grasp-train-c04]    # default: eval labels
#
#   eval         the test split and the five validation splits (data/test, data/val, data/real_val,
#                data/val2, data/real_val2, data/real_val3), about 6 minutes on one core
#   cameras      validation splits of other cameras (data/real_val_hd: a RealSense at 1280 x 720,
#                data/real_val_wide: a wide-angle 1280 x 720 camera, data/real_val_kinect: 640 x 480
#                with fx 520-580), about 6 minutes
#   stack        stacked real-style scenes (objects set down on others): the validation split
#                data/real_val_stack (40) and the training folders data/real_train_stack (300) and
#                data/train_top_all (150 top-down piles on tables of every colour), about 8 minutes
#   labels       the executed grasp labels, unpacked from tools/scenes/assets/grasp_labels.tar.gz
#                into data/grasp_labels (fingers closed fully) and from grasp_labels_c04.tar.gz into
#                data/grasp_labels_c04 (fingers closed to 0.4 x the opening, as the cascade's
#                closing width; more models); seconds; tools/scenes/grasp_labels.py makes them anew
#   grasp-train  the scenes with executed labels (data/train_exec_a, data/train_exec_b,
#                data/test_exec; needs the labels), about 10 minutes
#   grasp-train-c04  the same from the 0.4-closing labels (data/train_exec_c04_a, _b, _c,
#                data/test_exec_c04), about 14 minutes
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PYTHON:-.venv/bin/python}
GEN="$PY -m tools.scenes.gen_scenes"
parts=("$@")
[ ${#parts[@]} -eq 0 ] && parts=(eval labels)

make_split() {  # make_split OUT COUNT ARGS...: one generator run, skipped when OUT holds COUNT scenes
    local out=$1 count=$2
    shift 2
    # annotations.json alone does not mark a finished run: the generator rewrites it every 20 scenes.
    if [ -f "$out/annotations.json" ] && [ "$(find "$out" -maxdepth 1 -name 'scene_*' -type d | wc -l)" -eq "$count" ]; then
        echo "make_data: $out holds its $count scenes, left alone"
        return
    fi
    echo "make_data: $out ($count scenes, log in $out.log)"
    mkdir -p "$(dirname "$out")"
    if ! $GEN --out "$out" --count "$count" "$@" > "$out.log" 2>&1; then
        echo "make_data: the generator failed on $out; the end of $out.log:" >&2
        tail -n 5 "$out.log" >&2
        exit 1
    fi
    grep '^scene ' "$out.log" | tail -n 1
}

for part in "${parts[@]}"; do
    case $part in
    eval)
        make_split data/test 40 --split test --seed 1000
        make_split data/val 24 --split test --seed 2000
        make_split data/val2 40 --split test --seed 2100
        make_split data/real_val 24 --style real --split test --seed 7200
        make_split data/real_val2 60 --style real --split test --seed 7210
        make_split data/real_val3 60 --style real --split test --seed 7220 --touch-prob 0.5 --thin-prob 0.15
        ;;
    cameras)
        make_split data/real_val_hd 40 --style real --split test --seed 7600 --resolution 1280x720
        make_split data/real_val_wide 40 --style real --split test --seed 7700 --resolution 1280x720 --focal 600 640
        make_split data/real_val_kinect 40 --style real --split test --seed 7800 --focal 520 580
        ;;
    stack)
        S=(--style real --stack-prob 0.6 --touch-prob 0.3 --thin-prob 0.2)
        make_split data/real_val_stack 40 --split test --seed 7230 "${S[@]}"
        make_split data/real_train_stack 300 --split train --seed 7420 "${S[@]}"
        make_split data/train_top_all 150 --split train --seed 5010 --table-colours all
        ;;
    labels)
        mkdir -p data
        for cache in grasp_labels grasp_labels_c04; do
            tar xzf tools/scenes/assets/$cache.tar.gz -C data
            echo "make_data: data/$cache ($(ls data/$cache/train | wc -l) train, $(ls data/$cache/test | wc -l) test models)"
        done
        ;;
    grasp-train)
        L=(--grasp-labels data/grasp_labels --labelled-only --cloth-prob 0.25 --tray-prob 0.2)
        make_split data/train_exec_a 150 --split train --seed 8000 "${L[@]}"
        make_split data/train_exec_b 150 --split train --seed 8001 "${L[@]}"
        make_split data/test_exec 40 --split test --seed 8100 "${L[@]}"
        ;;
    grasp-train-c04)
        L=(--grasp-labels data/grasp_labels_c04 --labelled-only --cloth-prob 0.25 --tray-prob 0.2)
        make_split data/train_exec_c04_a 150 --split train --seed 8000 "${L[@]}"
        make_split data/train_exec_c04_b 150 --split train --seed 8001 "${L[@]}"
        make_split data/train_exec_c04_c 150 --split train --seed 8002 "${L[@]}"
        make_split data/test_exec_c04 40 --split test --seed 8100 "${L[@]}"
        ;;
    *)
        echo "make_data: unknown part '$part' (eval, cameras, stack, labels, grasp-train, grasp-train-c04)" >&2
        exit 2
        ;;
    esac
done
