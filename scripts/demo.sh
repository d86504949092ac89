#!/usr/bin/env bash
# THE main job command (README): set-up, then the pipeline headless through qgis_process on the
# built-in demo block, generated on the fly (nothing large is committed):
#   1. egsm:simulateblock  ZY-3-like three-line camera, two strips, jitter + CCD deformation
#   2. egsm:rpcfootprint   footprints + RPC summaries of the demo images
# Later stages (EGSM recovery, adjustment, regeneration, ortho) join as they land.
# Output folder: $EGSM_DEMO_DIR or <repo>/build/demo.
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
cd "$REPO"
bash "$REPO/scripts/setup.sh"

PY="$REPO/.venv/bin/python"
QP="$REPO/scripts/qgis_process.sh"
OUT="${EGSM_DEMO_DIR:-$REPO/build/demo}"
mkdir -p "$OUT"

echo "demo: 1/2 egsm:simulateblock (ZY-3-like block) -> $OUT/block"
rm -rf "$OUT/block"
"$QP" run egsm:simulateblock -- SCENARIO=0 SEED=1 NOISE_PX=0.3 OUTLIER_FRACTION=0 \
    OUTPUT_FOLDER="$OUT/block"

inputs=()
while IFS=, read -r image_id path sensor; do
    [[ "$image_id" == "image_id" ]] && continue
    [[ "$path" = /* ]] || path="$OUT/block/$path"
    inputs+=("INPUT=$path")
done < "$OUT/block/images.csv"

echo "demo: 2/2 egsm:rpcfootprint on ${#inputs[@]} images -> $OUT/footprints.gpkg"
rm -f "$OUT/footprints.gpkg"
"$QP" run egsm:rpcfootprint -- "${inputs[@]}" OUTPUT="$OUT/footprints.gpkg"

"$PY" - "$OUT" <<'PYEOF'
"""Print the key figures of the demo run."""
import sys
from pathlib import Path

from osgeo import ogr

from egsm.core.simulate import load_truth

out = Path(sys.argv[1])
block = load_truth(out / "block")
summ = block.summary()
print(f"demo: block {out / 'block'}: {len(summ['images'])} images, {summ['n_tie']} tie points, "
      f"{summ['n_control']} GCPs, {summ['n_check']} check points, "
      f"{summ['n_observations']} image observations")
for image_id, rep in sorted(block.fit_reports.items()):
    mx = max(rep.check_max_line or 0.0, rep.check_max_sample or 0.0)
    print(f"demo:   vendor RPC {image_id}: fit to the nominal model RMS {rep.check_rms:.1e} px, "
          f"max {mx:.1e} px (independent grid)")
ds = ogr.Open(str(out / "footprints.gpkg"))
layer = ds.GetLayer(0)
for f in layer:
    print(f"demo:   footprint {f.GetField('image_id')}: {f.GetField('width')}x{f.GetField('height')} px, "
          f"GSD {f.GetField('gsd_m'):.2f} m, incidence {f.GetField('incidence_deg'):.1f} deg")
print(f"demo: results in {out} (block: {out / 'block'}, footprints: {out / 'footprints.gpkg'})")
PYEOF
