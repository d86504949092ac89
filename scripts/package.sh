#!/usr/bin/env bash
# Build <outdir>/egsm-<version>.zip (default outdir: <repo>/dist) for "Install from ZIP" and
# plugins.qgis.org: `git archive HEAD` (committed files only; exclusions in .gitattributes,
# export-ignore) under one top-level folder egsm/, plus LICENSE if it is not committed.
# Exit code 3 if the repository has no commit yet.
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
OUT="${1:-$REPO/dist}"
cd "$REPO"

if ! git rev-parse --verify -q HEAD >/dev/null; then
    echo "package: ERROR: the repository has no commit yet (git archive packs committed files)" >&2
    exit 3
fi
version="$(git show HEAD:metadata.txt | sed -n 's/^version *= *//p' | head -n1 | tr -d '[:space:]')"
[[ -n "$version" ]] || { echo "package: ERROR: no version= in committed metadata.txt" >&2; exit 1; }

mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd -P)"
zip_path="$OUT/egsm-$version.zip"
tmp="$(mktemp "$OUT/.egsm-$version.XXXXXX")"
trap 'rm -f "$tmp"' EXIT

git archive --worktree-attributes --format=zip --prefix=egsm/ -o "$tmp" HEAD

/usr/bin/python3 - "$tmp" "$REPO/LICENSE" <<'PY'
import sys
import zipfile

zip_path, license_path = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(zip_path, "a", compression=zipfile.ZIP_DEFLATED) as zf:
    names = set(zf.namelist())
    if "egsm/LICENSE" not in names:
        zf.write(license_path, "egsm/LICENSE")
    bad = [n for n in names if "__pycache__/" in n or n.endswith((".pyc", ".pyo")) or "/.git/" in n]
    if bad:
        sys.exit(f"package: ERROR: unwanted files in the archive: {bad[:5]}")
PY

mv -f "$tmp" "$zip_path"
trap - EXIT
echo "package: wrote $zip_path ($(du -h "$zip_path" | cut -f1))"
