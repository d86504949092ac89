#!/usr/bin/env bash
# Headless qgis_process for egsm: runs /usr/bin/qgis_process.bin "$@" with the plugin visible and
# enabled in a private profile.
#
# Debian's /usr/bin/qgis_process wrapper is broken on 3.22 (it passes QGIS_OPTS=--noversioncheck
# from /etc/default/qgis, which qgis_process rejects). This wrapper reproduces the rest of it
# (the GRASS library path, sourcing /etc/default/qgis) and adds:
#   QT_QPA_PLATFORM=offscreen, QGIS_PLUGINPATH=<repo>/.venv/plugins,
#   QGIS_CUSTOM_CONFIG_PATH (default <repo>/.venv/qgis-profile; an existing value is honoured),
#   XDG_RUNTIME_DIR (a private 0700 directory), and `plugins enable egsm` once per profile.
# Example: scripts/qgis_process.sh run egsm:rpcfootprint -- INPUT=a.tif OUTPUT=fp.gpkg
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
QGIS_PROCESS_BIN="${QGIS_PROCESS_BIN:-/usr/bin/qgis_process.bin}"

if [[ ! -e "$REPO/.venv/plugins/egsm/metadata.txt" ]]; then
    echo "ERROR: $REPO/.venv/plugins/egsm is missing; run: bash scripts/setup.sh" >&2
    exit 2
fi

# --- what Debian's /usr/bin/qgis_process does, minus passing --noversioncheck -------------------
if dpkg -s qgis-plugin-grass >/dev/null 2>&1; then
    if [[ -z "${LD_LIBRARY_PATH:-}" ]]; then
        LD_LIBRARY_PATH=/usr/lib/grass82/lib
    else
        LD_LIBRARY_PATH="$LD_LIBRARY_PATH:/usr/lib/grass82/lib"
    fi
    export LD_LIBRARY_PATH
fi
QGIS_OPTS=""
if [[ -r /etc/default/qgis ]]; then
    # shellcheck disable=SC1091
    . /etc/default/qgis
fi
# QGIS_OPTS holds options for the desktop qgis; keep any other word, drop --noversioncheck.
opts=()
for word in ${QGIS_OPTS:-}; do
    [[ "$word" == "--noversioncheck" ]] || opts+=("$word")
done

# --- headless, hermetic environment -----------------------------------------------------------
export QT_QPA_PLATFORM=offscreen
export QGIS_PLUGINPATH="$REPO/.venv/plugins"
export QGIS_CUSTOM_CONFIG_PATH="${QGIS_CUSTOM_CONFIG_PATH:-$REPO/.venv/qgis-profile}"
mkdir -p "$QGIS_CUSTOM_CONFIG_PATH"

runtime="${TMPDIR:-/tmp}/egsm-xdg-runtime-$(id -u)"
if [[ ! -d "$runtime" ]]; then
    mkdir -m 700 "$runtime"
elif [[ ! -O "$runtime" ]]; then
    runtime="$(mktemp -d "${TMPDIR:-/tmp}/egsm-xdg-runtime-XXXXXX")"
fi
chmod 700 "$runtime"
export XDG_RUNTIME_DIR="$runtime"

# --- enable the plugin once per profile (cheap check of the profile's QGIS3.ini) -------------
ini="$QGIS_CUSTOM_CONFIG_PATH/profiles/default/QGIS/QGIS3.ini"
if ! { [[ -f "$ini" ]] && sed -n '/^\[PythonPlugins\]/,/^\[/p' "$ini" | grep -qx 'egsm=true'; }
then
    if ! out="$("$QGIS_PROCESS_BIN" "${opts[@]}" plugins enable egsm 2>&1)"; then
        printf 'ERROR: qgis_process plugins enable egsm failed:\n%s\n' "$out" >&2
        exit 2
    fi
fi

exec "$QGIS_PROCESS_BIN" "${opts[@]}" "$@"
