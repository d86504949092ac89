"""`make package` (scripts/package.sh) builds a zip that passes the plugin repository's rules."""

from __future__ import annotations

import configparser
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
REQUIRED = ("name", "description", "version", "qgisMinimumVersion", "author", "email", "about",
            "tracker", "repository")


def _has_commit() -> bool:
    if shutil.which("git") is None:
        return False
    proc = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--verify", "-q", "HEAD"],
                          capture_output=True)
    return proc.returncode == 0


@pytest.fixture(scope="module")
def plugin_zip(tmp_path_factory) -> Path:
    if not _has_commit():
        pytest.skip("the repository has no commit yet: git archive packs committed files only")
    out = tmp_path_factory.mktemp("dist")
    proc = subprocess.run(["bash", str(REPO / "scripts" / "package.sh"), str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    zips = list(out.glob("egsm-*.zip"))
    assert len(zips) == 1, zips
    return zips[0]


def test_zip_layout(plugin_zip):
    assert plugin_zip.stat().st_size < 25 * 1024 * 1024
    with zipfile.ZipFile(plugin_zip) as zf:
        assert zf.testzip() is None
        names = zf.namelist()
    assert {n.split("/", 1)[0] for n in names} == {"egsm"}
    for required in ("egsm/__init__.py", "egsm/metadata.txt", "egsm/LICENSE"):
        assert required in names
    for name in names:
        parts = name.split("/")
        assert not name.startswith("/") and ".." not in parts, name
        assert not name.endswith((".pyc", ".pyo")), name
        assert not {"__pycache__", ".git", "__MACOSX", ".venv"} & set(parts), name
    excluded = ("tests", "bench", "scripts", ".ci", "docs", "Makefile", "pyproject.toml",
                "requirements-dev.txt")
    for name in names:
        assert name.split("/")[1] not in excluded, name


def test_zip_metadata(plugin_zip):
    with zipfile.ZipFile(plugin_zip) as zf:
        text = zf.read("egsm/metadata.txt").decode("utf-8")
        names = set(zf.namelist())
    parser = configparser.ConfigParser(interpolation=None)
    parser.optionxform = str
    parser.read_string(text)
    meta = dict(parser["general"])
    for key in REQUIRED:
        assert meta.get(key, "").strip(), key
    assert meta["hasProcessingProvider"] == "yes"
    assert plugin_zip.name == f"egsm-{meta['version']}.zip"
    assert f"egsm/{meta['icon']}" in names
    assert "egsm/core/__init__.py" in names and "egsm/processing_provider/provider.py" in names
