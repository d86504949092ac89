#!/usr/bin/env bash
# THE test command (README, .ci/run): set-up, lint, core tests without QGIS, QGIS + CLI tests.
# Exits non-zero if anything fails. Extra arguments are passed to both pytest runs.
set -uo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
cd "$REPO" || exit 1

bash "$REPO/scripts/setup.sh" || { echo "test: setup failed" >&2; exit 1; }

PY="$REPO/.venv/bin/python"
failed=()

# Qt wants a private (0700) XDG_RUNTIME_DIR; provide one when the caller has none.
if [[ -z "${XDG_RUNTIME_DIR:-}" ]]; then
    XDG_RUNTIME_DIR="${TMPDIR:-/tmp}/egsm-xdg-runtime-$(id -u)"
    [[ -d "$XDG_RUNTIME_DIR" ]] || mkdir -m 700 "$XDG_RUNTIME_DIR"
    [[ -O "$XDG_RUNTIME_DIR" ]] || XDG_RUNTIME_DIR="$(mktemp -d)"
    chmod 700 "$XDG_RUNTIME_DIR"
    export XDG_RUNTIME_DIR
fi

echo "test: ruff check ."
if "$REPO/.venv/bin/ruff" check .; then :; else failed+=("ruff"); fi

echo "test: pytest -p no:pytest_qgis tests/core"
# The pytest-qgis ini key (qgis_qui_enabled) is unknown when the plugin is disabled: not an error.
"$PY" -m pytest -p no:pytest_qgis -W "ignore:Unknown config option:pytest.PytestConfigWarning" \
    tests/core "$@"
rc_core=$?

echo "test: QT_QPA_PLATFORM=offscreen pytest tests/qgis tests/cli"
QT_QPA_PLATFORM=offscreen "$PY" -m pytest tests/qgis tests/cli "$@"
rc_qgis=$?

# 5 = no tests collected: a failure only if both runs collected nothing.
if ((rc_core == 5 && rc_qgis == 5)); then
    failed+=("pytest (no tests collected)")
else
    ((rc_core == 0 || rc_core == 5)) || failed+=("pytest tests/core (exit $rc_core)")
    ((rc_qgis == 0 || rc_qgis == 5)) || failed+=("pytest tests/qgis tests/cli (exit $rc_qgis)")
fi

if ((${#failed[@]})); then
    printf 'test: FAILED: %s\n' "$(IFS=,; echo "${failed[*]}")" >&2
    exit 1
fi
echo "test: all OK"
