#!/bin/bash
# Whether a copy of the working tree and the paths given for a GPU machine stays under 64 MiB:
# tracked files, untracked files git does not ignore, and each PATH given, together.
# Prints the sum and exits 1 when it is over.
#
#   bash tools/device_fits.sh .devicedata
set -euo pipefail
cd "$(dirname "$0")/.."

LIMIT=$((64 * 1024 * 1024))
tracked=$(git ls-files -z | xargs -0 du -cb | tail -1 | cut -f1)
untracked=$(git ls-files -z --others --exclude-standard | xargs -0 -r du -cb | tail -1 | cut -f1)
carried=0
[ $# -gt 0 ] && carried=$(du -scb "$@" | tail -1 | cut -f1)
total=$((tracked + ${untracked:-0} + carried))
echo "device_fits: tracked $tracked + untracked ${untracked:-0} + carried ($*) $carried = $total bytes of $LIMIT"
if [ "$total" -ge "$LIMIT" ]; then
    echo "device_fits: over 64 MiB" >&2
    exit 1
fi
