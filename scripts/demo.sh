#!/usr/bin/env bash
# THE main job command (README): set-up, then the whole pipeline headless through qgis_process on
# the built-in demo blocks, generated on the fly (nothing large is committed):
#   1. egsm:simulateblock    ZY-3-like three-line camera block (2 strips x 3 cameras, jitter + CCD
#                            deformation) and a rendered agile stereo pair (pixels + truth ortho)
#   2. egsm:rpcfootprint     footprints + RPC summaries
#   3. egsm:recoversensormodel  EGSM of every image from its vendor RPC alone (Table III)
#   4. egsm:blockadjustment  RFM affine baseline and EGSM self-calibration (Tables I/IV, Figs 2-3,
#                            9-10)
#   5. egsm:regeneraterpc    refined RPCs + correction grids
#   6. egsm:extracttiepoints tie points of the rendered pair (when the matcher is installed)
#   7. egsm:orthorectify     orthos of the pair with vendor RPC / refined RPC / refined RPC + grid
#   8. egsm:buildproject     a QGIS project with every result layer, styled
# then writes report.html (all tables and figures) and prints the key figures.
# Output folder: $EGSM_DEMO_DIR or <repo>/build/demo.
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
cd "$REPO"
bash "$REPO/scripts/setup.sh"

PY="$REPO/.venv/bin/python"
QP="$REPO/scripts/qgis_process.sh"
OUT="${EGSM_DEMO_DIR:-$REPO/build/demo}"
mkdir -p "$OUT"
# every stage writes into a fresh folder of its own (outputs are never mixed with old runs)
rm -rf "$OUT/block" "$OUT/pair" "$OUT/recovery" "$OUT/adjust_rfm" "$OUT/adjust_egsm" \
    "$OUT/regen" "$OUT/pair_adjust" "$OUT/pair_regen" "$OUT/pair_ties" "$OUT/pair_block" \
    "$OUT/results"
mkdir -p "$OUT/results"

step() { echo; echo "demo: $*"; }
run() { "$QP" run "$@" | grep -vE '^\s*$' | sed 's/^/    /'; }

images_of() {  # image paths of a block folder, one per line
    "$PY" - "$1" <<'PYEOF'
import csv, os, sys
folder = sys.argv[1]
with open(os.path.join(folder, "images.csv"), newline="") as fh:
    for row in csv.DictReader(fh):
        p = row["path"]
        print(p if os.path.isabs(p) else os.path.join(folder, p))
PYEOF
}

step "1/8 egsm:simulateblock: ZY-3-like block -> $OUT/block, rendered pair -> $OUT/pair"
run egsm:simulateblock -- SCENARIO=0 SEED=1 NOISE_PX=0.3 OUTLIER_FRACTION=0.01 \
    OUTPUT_FOLDER="$OUT/block"
run egsm:simulateblock -- SCENARIO=3 SEED=1 NOISE_PX=0.1 OUTLIER_FRACTION=0 \
    OUTPUT_FOLDER="$OUT/pair"

mapfile -t BLOCK_IMAGES < <(images_of "$OUT/block")
mapfile -t PAIR_IMAGES < <(images_of "$OUT/pair")
inputs=(); for p in "${BLOCK_IMAGES[@]}" "${PAIR_IMAGES[@]}"; do inputs+=("INPUT=$p"); done

step "2/8 egsm:rpcfootprint on ${#inputs[@]} images -> $OUT/results/footprints.gpkg"
run egsm:rpcfootprint -- "${inputs[@]}" OUTPUT="$OUT/results/footprints.gpkg"

step "3/8 egsm:recoversensormodel on the ${#BLOCK_IMAGES[@]} block images -> $OUT/recovery"
inputs=(); for p in "${BLOCK_IMAGES[@]}"; do inputs+=("INPUT=$p"); done
run egsm:recoversensormodel -- "${inputs[@]}" OUTPUT_FOLDER="$OUT/recovery" \
    REPORT="$OUT/recovery/report.html"

step "4/8 egsm:blockadjustment: RFM affine -> $OUT/adjust_rfm, EGSM self-calibration -> $OUT/adjust_egsm"
run egsm:blockadjustment -- BLOCK="$OUT/block" MODEL=1 USE_DEM=true \
    OUTPUT_FOLDER="$OUT/adjust_rfm" REPORT="$OUT/adjust_rfm/report.html"
# the ZY-3 cameras' CCD layouts (3 CCDs nadir, 4 forward/backward) as a user knows them
run egsm:blockadjustment -- BLOCK="$OUT/block" MODELS_FOLDER="$OUT/recovery" MODEL=0 \
    USE_DEM=true CCD_SEGMENTS="ZY3-NAD:3;ZY3-FWD:4;ZY3-BWD:4" \
    OUTPUT_FOLDER="$OUT/adjust_egsm" REPORT="$OUT/adjust_egsm/report.html"

step "5/8 egsm:regeneraterpc from the adjusted EGSMs -> $OUT/regen"
inputs=(); for p in "$OUT"/adjust_egsm/*_egsm.json; do inputs+=("INPUT=$p"); done
run egsm:regeneraterpc -- "${inputs[@]}" OUTPUT_FOLDER="$OUT/regen"

PAIR_BLOCK="$OUT/pair"
if "$QP" help egsm:extracttiepoints >/dev/null 2>&1; then
    step "6/8 egsm:extracttiepoints on the rendered pair -> $OUT/pair_ties"
    run egsm:extracttiepoints -- BLOCK="$OUT/pair" DEM="$OUT/pair/dem.tif" \
        OUTPUT_FOLDER="$OUT/pair_ties"
    # the block to adjust: extracted tie points + the pair's GCP/check observations and points
    PAIR_BLOCK="$OUT/pair_block"
    rm -rf "$PAIR_BLOCK"; mkdir -p "$PAIR_BLOCK"
    "$PY" - "$OUT/pair" "$OUT/pair_ties" "$PAIR_BLOCK" <<'PYEOF'
import csv, os, sys
src, ties, dst = sys.argv[1:]
rows = lambda p: list(csv.DictReader(open(p, newline="")))
pts = rows(os.path.join(src, "points.csv"))
ctrl = {r["point_id"] for r in pts if r["role"] in ("control", "check")}
obs = rows(os.path.join(ties, "observations.csv"))
obs += [r for r in rows(os.path.join(src, "observations.csv")) if r["point_id"] in ctrl]
for name, data in (("observations.csv", obs), ("points.csv", pts)):
    with open(os.path.join(dst, name), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(data[0]), extrasaction="ignore")
        w.writeheader(); w.writerows(data)
with open(os.path.join(dst, "images.csv"), "w", newline="") as fh:
    w = csv.writer(fh); w.writerow(["image_id", "path", "sensor"])
    for r in rows(os.path.join(src, "images.csv")):
        w.writerow([r["image_id"], os.path.abspath(os.path.join(src, r["path"])), r["sensor"]])
os.symlink(os.path.abspath(os.path.join(src, "dem.tif")), os.path.join(dst, "dem.tif"))
print(f"    pair block: {len(obs)} observations ({len(ctrl)} GCP/check points)")
PYEOF
else
    step "6/8 egsm:extracttiepoints not available: the pair uses the simulator's tie points"
fi
# two agile views: the frequency search cannot identify a pass-shared term (its best peak wins by
# < 0.1% of the cost, it warns), so the pair takes the paper's per-image model
run egsm:blockadjustment -- BLOCK="$PAIR_BLOCK" MODEL=0 USE_DEM=true PASS_SHARED=2 \
    OUTPUT_FOLDER="$OUT/pair_adjust" REPORT="$OUT/pair_adjust/report.html"
inputs=(); for p in "$OUT"/pair_adjust/*_egsm.json; do inputs+=("INPUT=$p"); done
run egsm:regeneraterpc -- "${inputs[@]}" OUTPUT_FOLDER="$OUT/pair_regen"

step "7/8 egsm:orthorectify the pair on the truth orthophoto's grid -> $OUT/results"
for img in "${PAIR_IMAGES[@]}"; do
    id="$(basename "${img%.*}")"
    common=(INPUT="$img" DEM="$OUT/pair/dem.tif" DEM_DATUM=0 ALIGN_TO="$OUT/pair/truth/orthophoto.tif")
    run egsm:orthorectify -- "${common[@]}" OUTPUT="$OUT/results/${id}_vendor_ortho.tif"
    run egsm:orthorectify -- "${common[@]}" RPC="$OUT/pair_regen/${id}_RPC.TXT" \
        OUTPUT="$OUT/results/${id}_refined_nogrid_ortho.tif"
    grid=(); [[ -f "$OUT/pair_regen/${id}_grid.tif" ]] && grid=(GRID="$OUT/pair_regen/${id}_grid.tif")
    run egsm:orthorectify -- "${common[@]}" RPC="$OUT/pair_regen/${id}_RPC.TXT" "${grid[@]}" \
        OUTPUT="$OUT/results/${id}_ortho.tif"
done

step "8/8 report, result layers and egsm:buildproject -> $OUT/results/egsm_demo.qgs"
"$PY" "$REPO/scripts/demo_report.py" "$OUT"
run egsm:buildproject -- INPUT="$OUT/results" OUTPUT="$OUT/results/egsm_demo.qgs"
echo
cat "$OUT/results/figures.txt"
echo "demo: report $OUT/results/report.html, QGIS project $OUT/results/egsm_demo.qgs"
