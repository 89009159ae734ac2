#!/bin/bash
# Puts the candidate and ablation weights (weights/candidates/, weights/ablations/; 45 MB) back
# in the working tree from the commit that last held them, where the commands of weights/README.md
# and docs/experiments.md find them.
#
#   bash tools/archived_weights.sh
#
# They left the tree on 2026-12-22: with them, the tracked files came to 102 MB, past the 64 MiB
# that tools/device_fits.sh allows a working tree copied to a GPU machine. No test needs them. The
# folders are git-ignored, so restored files stay out of commits and of what device_fits.sh
# counts. Each file is written atomically and checked against its blob in that commit; files
# already in place are left alone. candidates/ssgd_seg_rgbd.safetensors is not restored: it was
# the same file as the shipped weights/ssgd_seg.safetensors. A shallow clone lacks the commit: `git fetch --unshallow` first.
set -euo pipefail
cd "$(dirname "$0")/.."

SRC=ebb6f46bfadabe72324aaa87bd79301dfe7871de
SKIP=weights/candidates/ssgd_seg_rgbd.safetensors

if ! git cat-file -e "$SRC^{commit}" 2>/dev/null; then
    echo "archived_weights: commit $SRC is not in this clone (a shallow clone?); run git fetch --unshallow and try again" >&2
    exit 1
fi
restored=0
kept=0
while read -r _mode _type blob path; do
    [ "$path" = "$SKIP" ] && continue
    if [ -f "$path" ] && [ "$(git hash-object "$path")" = "$blob" ]; then
        kept=$((kept + 1))
        continue
    fi
    mkdir -p "$(dirname "$path")"
    tmp="$path.tmp.$$"
    git cat-file blob "$blob" > "$tmp"
    if [ "$(git hash-object "$tmp")" != "$blob" ]; then
        rm -f "$tmp"
        echo "archived_weights: $path came out different from its blob $blob" >&2
        exit 1
    fi
    mv "$tmp" "$path"
    restored=$((restored + 1))
    echo "archived_weights: $path"
done < <(git ls-tree -r "$SRC" weights/candidates weights/ablations)
echo "archived_weights: $restored restored, $kept already in place"
