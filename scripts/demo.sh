#!/usr/bin/env bash
# THE main job command (README): set-up, build the demo input, run the pipeline headless through
# qgis_process. For now: footprints of the demo RPC images (egsm:rpcfootprint).
# Output folder: $EGSM_DEMO_DIR or <repo>/build/demo.
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
cd "$REPO"
bash "$REPO/scripts/setup.sh"

PY="$REPO/.venv/bin/python"
OUT="${EGSM_DEMO_DIR:-$REPO/build/demo}"
mkdir -p "$OUT"

if [[ ! -f "$REPO/core/demo_rpc.py" ]]; then
    echo "demo: TODO(lead): egsm.core.demo_rpc does not exist yet; wire the demo input here" \
         "(later: egsm:simulateblock). Nothing to run."
    exit 0
fi

echo "demo: building the demo input in $OUT"
"$PY" -m egsm.core.demo_rpc "$OUT/input"

inputs=()
while IFS= read -r -d '' f; do
    inputs+=("INPUT=$f")
done < <(find "$OUT/input" -maxdepth 2 -type f \( -iname '*.tif' -o -iname '*_rpc.txt' \
             -o -iname '*.rpb' \) -print0 | sort -z)
if ((${#inputs[@]} == 0)); then
    echo "demo: ERROR: egsm.core.demo_rpc wrote no .tif/_RPC.TXT/.RPB into $OUT/input" >&2
    exit 1
fi

echo "demo: egsm:rpcfootprint on ${#inputs[@]} input(s)"
rm -f "$OUT/footprints.gpkg"
"$REPO/scripts/qgis_process.sh" run egsm:rpcfootprint -- "${inputs[@]}" \
    OUTPUT="$OUT/footprints.gpkg"
echo "demo: results in $OUT (footprints: $OUT/footprints.gpkg)"
