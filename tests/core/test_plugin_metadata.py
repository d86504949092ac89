"""metadata.txt has what QGIS, qgis_process and the plugins.qgis.org validator require."""

from __future__ import annotations

import configparser
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

#: PLUGIN_REQUIRED_METADATA of the official repository validator (qgis/QGIS-Django).
REQUIRED = ("name", "description", "version", "qgisMinimumVersion", "author", "email", "about",
            "tracker", "repository")


def read_metadata(text: str) -> dict[str, str]:
    parser = configparser.ConfigParser(interpolation=None)
    parser.optionxform = str  # keep key case
    parser.read_string(text)
    assert parser.has_section("general")
    return dict(parser["general"])


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(part) for part in text.split("."))


def check_metadata(meta: dict[str, str], plugin_dir: Path | None = None) -> None:
    """Shared with the packaging test: the rules a metadata.txt must satisfy."""
    for key in REQUIRED:
        assert meta.get(key, "").strip(), f"metadata.txt: missing or empty '{key}'"
    assert meta["name"] == "egsm"
    assert re.fullmatch(r"\d+\.\d+\.\d+", meta["version"])
    assert meta["hasProcessingProvider"] == "yes"
    assert meta["qgisMinimumVersion"] == "3.22"
    assert _version(meta["qgisMinimumVersion"]) <= _version(meta["qgisMaximumVersion"])
    assert "/" not in meta["author"]
    assert re.fullmatch(r"[^@\s]+@[^@\s]+\.[a-z]+", meta["email"])
    for key in ("tracker", "repository", "homepage"):
        assert meta[key].startswith("https://github.com/egsm-project/egsm"), key
    about = meta["about"]
    assert "<" not in about, "about must be plain text"
    for dep in ("numpy", "scipy", "GDAL", "pyproj", "matplotlib"):
        assert dep in about, f"about does not state the dependency {dep}"
    assert meta["category"] == "Raster"
    if plugin_dir is not None:
        assert (plugin_dir / meta["icon"]).is_file(), meta["icon"]


def test_metadata_txt():
    meta = read_metadata((REPO / "metadata.txt").read_text(encoding="utf-8"))
    check_metadata(meta, REPO)


def test_plugin_version_helper_matches_metadata():
    from egsm.egsm_plugin import plugin_version

    meta = read_metadata((REPO / "metadata.txt").read_text(encoding="utf-8"))
    assert plugin_version() == meta["version"]


def test_license_is_gpl2():
    text = (REPO / "LICENSE").read_text(encoding="utf-8")
    assert "GNU GENERAL PUBLIC LICENSE" in text and "Version 2, June 1991" in text
