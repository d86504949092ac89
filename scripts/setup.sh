#!/usr/bin/env bash
# Idempotent development / CI set-up for egsm on Debian 12.
#   - installs the missing Debian packages (needs root or sudo; a second run does no apt work)
#   - creates .venv (/usr/bin/python3 -m venv --system-site-packages) with the pinned dev tools
#   - links the checkout as .venv/plugins/egsm and puts .venv/plugins on the venv's sys.path,
#     so `import egsm` works in the venv and QGIS_PLUGINPATH=.venv/plugins finds the plugin.
# Works from any checkout path. Usage: bash scripts/setup.sh
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
VENV="$REPO/.venv"
APT_PACKAGES=(qgis python3-qgis qgis-providers gdal-bin python3-gdal python3-numpy python3-scipy
              python3-pyproj python3-matplotlib python3-venv xvfb proj-data proj-bin
              python3-numba python3-defusedxml)

say() { printf 'setup: %s\n' "$*"; }

# 1. Debian packages ----------------------------------------------------------------------------
missing=()
for pkg in "${APT_PACKAGES[@]}"; do
    status="$(dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null || true)"
    [[ "$status" == "install ok installed" ]] || missing+=("$pkg")
done
if ((${#missing[@]})); then
    say "installing apt packages: ${missing[*]}"
    if [[ $(id -u) -eq 0 ]]; then
        SUDO=()
    elif command -v sudo >/dev/null 2>&1; then
        SUDO=(sudo)
    else
        say "ERROR: missing packages (${missing[*]}); run this script as root or install sudo" >&2
        exit 1
    fi
    "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update -q
    "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
        "${missing[@]}"
else
    say "apt packages: all present"
fi

# 2. venv ---------------------------------------------------------------------------------------
if [[ -x "$VENV/bin/python" ]] && grep -qi '^include-system-site-packages *= *true' \
        "$VENV/pyvenv.cfg" 2>/dev/null; then
    say "venv: $VENV exists"
else
    if [[ -e "$VENV" ]]; then
        say "venv: $VENV is broken or lacks system site packages, recreating"
        rm -rf "$VENV"
    fi
    say "venv: creating $VENV"
    /usr/bin/python3 -m venv --system-site-packages "$VENV"
fi
PY="$VENV/bin/python"

# 3. pinned dev tools (skipped when requirements-dev.txt is unchanged since the last install) ----
REQ="$REPO/requirements-dev.txt"
STAMP="$VENV/.requirements-dev.sha256"
req_hash="$(sha256sum "$REQ" | cut -d' ' -f1)"
if [[ -f "$STAMP" && "$(cat "$STAMP")" == "$req_hash" && -x "$VENV/bin/pytest" \
        && -x "$VENV/bin/ruff" ]]; then
    say "dev tools: up to date ($(grep -E "^[a-zA-Z]" "$REQ" | paste -sd" "))"
else
    say "dev tools: pip install -r requirements-dev.txt"
    "$PY" -m pip install --quiet --disable-pip-version-check -r "$REQ"
    printf '%s\n' "$req_hash" > "$STAMP"
fi

# 4. plugin link + .pth -------------------------------------------------------------------------
PLUGINS="$VENV/plugins"
mkdir -p "$PLUGINS"
if [[ -L "$PLUGINS/egsm" && "$(readlink "$PLUGINS/egsm")" == "$REPO" ]]; then
    say "plugin link: $PLUGINS/egsm -> $REPO"
else
    rm -rf "$PLUGINS/egsm"
    ln -s "$REPO" "$PLUGINS/egsm"
    say "plugin link: created $PLUGINS/egsm -> $REPO"
fi
SITE="$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
PTH="$SITE/egsm-plugins.pth"
if [[ -f "$PTH" && "$(cat "$PTH")" == "$PLUGINS" ]]; then
    say "sys.path: $PTH ok"
else
    printf '%s\n' "$PLUGINS" > "$PTH"
    say "sys.path: wrote $PTH"
fi

# 5. smoke check --------------------------------------------------------------------------------
if egsm_file="$("$PY" -c 'import egsm, os; print(os.path.realpath(egsm.__file__))' 2>&1)" \
        && [[ "$egsm_file" == "$REPO/__init__.py" ]]; then
    say "ok: import egsm -> $REPO"
else
    say "ERROR: 'import egsm' in $PY does not resolve to $REPO: $egsm_file" >&2
    exit 1
fi
