"""QGIS-side glue of egsm: plugin class, layer post-processors and small path helpers.

Only :mod:`egsm.egsm_plugin.plugin`, :mod:`egsm.egsm_plugin.postprocessors` and
:mod:`egsm.egsm_plugin.project` import ``qgis``;
this module itself is importable without QGIS (it only reads ``metadata.txt``).
"""

from __future__ import annotations

import configparser
from functools import lru_cache
from pathlib import Path

#: The plugin folder (the repository root, installed as ``egsm/``).
PLUGIN_DIR = Path(__file__).resolve().parent.parent
RESOURCES_DIR = PLUGIN_DIR / "resources"
ICON_PATH = RESOURCES_DIR / "icons" / "egsm.svg"
STYLES_DIR = RESOURCES_DIR / "styles"
HOMEPAGE = "https://github.com/egsm-project/egsm"


@lru_cache(maxsize=1)
def plugin_metadata() -> dict[str, str]:
    """The ``[general]`` section of ``metadata.txt`` as a dict (empty if unreadable)."""
    parser = configparser.ConfigParser(interpolation=None)
    parser.read(PLUGIN_DIR / "metadata.txt", encoding="utf-8")
    return dict(parser["general"]) if parser.has_section("general") else {}


def plugin_version() -> str:
    """The plugin version from ``metadata.txt`` (``'unknown'`` if it cannot be read)."""
    return plugin_metadata().get("version", "unknown")


def style_path(name: str) -> Path:
    """Path of a QML style shipped in ``resources/styles`` (``name`` without ``.qml``)."""
    return STYLES_DIR / f"{name}.qml"
