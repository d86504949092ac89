#!/usr/bin/env bash
# Desktop check of the egsm plugin: starts real QGIS desktop under Xvfb with a private, throw-away
# profile in which egsm is installed (symlink to this checkout) and enabled, and runs
# scripts/desktop_check.py in it (see that file for what is checked). QGIS quits by itself.
#
# Usage: bash scripts/desktop_check.sh [RESULT_DIR] [RPC_IMAGE]
#   RESULT_DIR  where desktop_check.json and desktop_canvas.png go (default build/test-artifacts/desktop)
#   RPC_IMAGE   image with RPC metadata (default ../shared/data/rpc/alos_avnir2/.../IMG-md_alos.tif)
# Env: EGSM_DESKTOP_TIMEOUT (s, default 75; QGIS is killed 10 s after it), EGSM_DESKTOP_PROFILE
#      (profiles folder to use instead of a temporary one; it is not deleted).
# Exit code: that of QGIS (0 = the script ran to the end; read the JSON for the checks),
#            2 = xvfb-run/qgis missing, 124 = killed by the outer timeout.
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
RESULT_DIR="${1:-$REPO/build/test-artifacts/desktop}"
RPC_IMAGE="${2:-$REPO/../shared/data/rpc/alos_avnir2/gdal_autotest/IMG-md_alos.tif}"
TIMEOUT="${EGSM_DESKTOP_TIMEOUT:-75}"

for tool in xvfb-run qgis; do
    if ! command -v "$tool" >/dev/null 2>&1; then
        echo "ERROR: $tool not found (Debian packages xvfb, qgis)" >&2
        exit 2
    fi
done
if [[ ! -f "$RPC_IMAGE" ]]; then
    echo "ERROR: RPC image not found: $RPC_IMAGE" >&2
    exit 2
fi
mkdir -p "$RESULT_DIR"
RESULT_DIR="$(cd "$RESULT_DIR" && pwd -P)"

# --- private profile with the plugin enabled ------------------------------------------------------
if [[ -n "${EGSM_DESKTOP_PROFILE:-}" ]]; then
    PROFILES="$EGSM_DESKTOP_PROFILE"
    mkdir -p "$PROFILES"
else
    PROFILES="$(mktemp -d "${TMPDIR:-/tmp}/egsm-desktop-XXXXXX")"
    trap 'rm -rf "$PROFILES"' EXIT
fi
PROFILE="$PROFILES/profiles/default"
mkdir -p "$PROFILE/python/plugins" "$PROFILE/QGIS"
ln -sfn "$REPO" "$PROFILE/python/plugins/egsm"
# Keys that keep a first start quiet: the welcome/migration dialog (migration/firstRunVersionFlag),
# the version check (qgis/checkVersion), the news feed fetch (core/NewsFeed/...); the plugin
# enabled ([PythonPlugins] egsm=true).
cat > "$PROFILE/QGIS/QGIS3.ini" <<'EOF'
[PythonPlugins]
egsm=true
processing=true

[migration]
firstRunVersionFlag=32216
settings=false

[qgis]
checkVersion=false

[core]
NewsFeed\httpsfeedqgisorg\disabled=true
EOF

runtime="$PROFILES/xdg-runtime"
mkdir -p -m 700 "$runtime"

# the plugin must come from the profile only; Xvfb instead of any headless platform
env -u QGIS_PLUGINPATH -u QGIS_CUSTOM_CONFIG_PATH -u QT_QPA_PLATFORM -u DISPLAY \
    XDG_RUNTIME_DIR="$runtime" \
    EGSM_DESKTOP_INPUT="$RPC_IMAGE" \
    EGSM_DESKTOP_RESULT="$RESULT_DIR/desktop_check.json" \
    EGSM_DESKTOP_PNG="$RESULT_DIR/desktop_canvas.png" \
    EGSM_DESKTOP_OUTDIR="$PROFILES/outputs" \
    EGSM_DESKTOP_STYLE="$REPO/resources/styles/footprint.qml" \
    EGSM_DESKTOP_TIMEOUT="$TIMEOUT" \
    timeout -k 5 "$((${TIMEOUT%.*} + 10))" \
    xvfb-run -a -s "-screen 0 1280x1024x24 -nolisten tcp" \
    qgis --nologo --noversioncheck --profiles-path "$PROFILES" \
    --code "$REPO/scripts/desktop_check.py" </dev/null
