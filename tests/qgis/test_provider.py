"""Provider identity, plugin wiring and compliance of every algorithm of the egsm provider."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from qgis.core import (
    QgsApplication,
    QgsProcessingAlgorithm,
    QgsProcessingDestinationParameter,
)

from egsm.egsm_plugin import ICON_PATH, plugin_version


def test_provider_identity(provider):
    assert provider.id() == "egsm"
    assert provider.name() == "EGSM"
    assert plugin_version() in provider.longName()
    assert provider.versionInfo() == plugin_version()
    assert not provider.icon().pixmap(16, 16).isNull()
    assert provider.svgIconPath() == str(ICON_PATH) and ICON_PATH.is_file()
    assert QgsApplication.processingRegistry().providerById("egsm") is provider


def test_provider_has_algorithms(provider):
    ids = {alg.id() for alg in provider.algorithms()}
    assert "egsm:rpcfootprint" in ids


REPO = Path(__file__).resolve().parents[2]


def readme_anchors() -> set[str]:
    """GitHub heading anchors of README.md (lowercase, punctuation dropped, spaces -> '-')."""
    anchors = set()
    for line in (REPO / "README.md").read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            text = line.lstrip("#").strip().lower()
            anchors.add(re.sub(r"[^\w\- ]", "", text).replace(" ", "-"))
    return anchors


def _algorithms():
    from egsm.processing_provider.provider import ALGORITHMS

    return [cls() for cls in ALGORITHMS]


@pytest.mark.parametrize("alg", _algorithms(), ids=lambda a: a.name())
def test_algorithm_compliance(provider, alg):
    registered = QgsApplication.processingRegistry().algorithmById(f"egsm:{alg.name()}")
    assert registered is not None, f"egsm:{alg.name()} not registered"
    assert re.fullmatch(r"[a-z][a-z0-9]*", registered.name())
    assert registered.groupId() == "" or re.fullmatch(r"[a-z][a-z0-9]*", registered.groupId())
    assert registered.displayName().strip()
    assert len(registered.shortHelpString().strip()) > 40
    # helpUrl points to the algorithm's README section (### egsm:<name>)
    base, _, anchor = registered.helpUrl().partition("#")
    assert base == "https://github.com/egsm-project/egsm"
    assert anchor in readme_anchors(), f"README has no section for #{anchor}"
    assert not registered.icon().pixmap(16, 16).isNull()
    assert not registered.flags() & QgsProcessingAlgorithm.FlagHideFromModeler
    assert not registered.flags() & QgsProcessingAlgorithm.FlagNotAvailableInStandaloneTool

    fresh = registered.createInstance()
    assert type(fresh) is type(registered) and fresh is not registered

    params = registered.parameterDefinitions()
    assert params, "algorithm declares no parameters"
    for param in params:
        assert re.fullmatch(r"[A-Z][A-Z0-9_]*", param.name()), param.name()
        assert param.description().strip(), param.name()
    # every destination parameter has a matching output (model builder needs declared outputs)
    outputs = {out.name() for out in registered.outputDefinitions()}
    for param in params:
        if isinstance(param, QgsProcessingDestinationParameter):
            assert param.name() in outputs


def test_plugin_initgui_calls_initprocessing(qgis_iface, monkeypatch):
    from egsm import classFactory

    plugin = classFactory(qgis_iface)
    calls = []
    monkeypatch.setattr(plugin, "initProcessing", lambda: calls.append(1))
    plugin.initGui()
    assert calls == [1]


def test_plugin_does_not_register_twice(provider):
    """With the provider already registered (the fixture), the plugin adds no second one and its
    unload() leaves the existing provider alone."""
    from egsm import classFactory

    registry = QgsApplication.processingRegistry()
    before = len(registry.providers())
    plugin = classFactory(None)
    plugin.initProcessing()
    plugin.initProcessing()
    assert len(registry.providers()) == before
    assert registry.providerById("egsm") is provider
    plugin.unload()
    assert registry.providerById("egsm") is provider
