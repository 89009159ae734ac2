#!/usr/bin/env bash
# Writes again the git-ignored data folders that the figures of weights/README.md are measured on,
# with the commands given there (data/ does not outlive a machine). Each folder that already holds
# an annotations.json is left alone; each new one gets provenance.json (tools/provenance.py).
#
#   bash tools/scenes/make_data.sh [eval] [labels] [grasp-train]    # default: eval labels
#
#   eval         the test split and the five validation splits (data/test, data/val, data/real_val,
#                data/val2, data/real_val2, data/real_val3), about 6 minutes on one core
#   labels       the executed grasp labels, unpacked from tools/scenes/assets/grasp_labels.tar.gz
#                into data/grasp_labels (seconds; tools/scenes/grasp_labels.py makes them anew)
#   grasp-train  the scenes with executed labels (data/train_exec_a, data/train_exec_b,
#                data/test_exec; needs the labels), about 10 minutes
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PYTHON:-.venv/bin/python}
GEN="$PY -m tools.scenes.gen_scenes"
parts=("$@")
[ ${#parts[@]} -eq 0 ] && parts=(eval labels)

make_split() {  # make_split OUT ARGS...: one generator run, skipped when OUT is complete
    local out=$1
    shift
    if [ -f "$out/annotations.json" ]; then
        echo "make_data: $out exists, left alone"
        return
    fi
    echo "make_data: $out"
    $GEN --out "$out" "$@" 2>/dev/null | tail -n 1
}

for part in "${parts[@]}"; do
    case $part in
    eval)
        make_split data/test --split test --seed 1000 --count 40
        make_split data/val --split test --seed 2000 --count 24
        make_split data/val2 --split test --seed 2100 --count 40
        make_split data/real_val --style real --split test --seed 7200 --count 24
        make_split data/real_val2 --style real --split test --seed 7210 --count 60
        make_split data/real_val3 --style real --split test --seed 7220 --count 60 --touch-prob 0.5 --thin-prob 0.15
        ;;
    labels)
        mkdir -p data
        tar xzf tools/scenes/assets/grasp_labels.tar.gz -C data
        echo "make_data: data/grasp_labels ($(ls data/grasp_labels/train | wc -l) train, $(ls data/grasp_labels/test | wc -l) test models)"
        ;;
    grasp-train)
        L=(--grasp-labels data/grasp_labels --labelled-only --cloth-prob 0.25 --tray-prob 0.2)
        make_split data/train_exec_a --split train --seed 8000 --count 150 "${L[@]}"
        make_split data/train_exec_b --split train --seed 8001 --count 150 "${L[@]}"
        make_split data/test_exec --split test --seed 8100 --count 40 "${L[@]}"
        ;;
    *)
        echo "make_data: unknown part '$part' (eval, labels, grasp-train)" >&2
        exit 2
        ;;
    esac
done
