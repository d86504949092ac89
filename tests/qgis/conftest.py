"""pytest-qgis fixtures for the egsm provider (pytest-qgis 2.1.0 does not register it itself)."""

from __future__ import annotations

from pathlib import Path

import pytest

#: ../shared beside the checkout (read-only test data); tests skip when it is absent.
SHARED = Path(__file__).resolve().parents[2].parent / "shared"
RPC_DATA = SHARED / "data" / "rpc"


@pytest.fixture(scope="session")
def provider(qgis_processing):
    """The egsm provider, registered once for the session and removed at the end."""
    from qgis.core import QgsApplication

    from egsm.processing_provider.provider import EgsmProvider

    registry = QgsApplication.processingRegistry()
    stale = registry.providerById(EgsmProvider.PROVIDER_ID)
    if stale is not None:
        registry.removeProvider(stale)
    prov = EgsmProvider()
    assert registry.addProvider(prov), "could not register the egsm provider"
    yield prov
    registry.removeProvider(prov)


@pytest.fixture(scope="session")
def processing(provider):
    """QGIS's ``processing`` module (importable only once ``qgis_processing`` set sys.path)."""
    import processing as processing_module

    return processing_module


@pytest.fixture(scope="session")
def rpc_data() -> Path:
    """Folder of real RPC files (``../shared/data/rpc``); skips when it is not there."""
    if not RPC_DATA.is_dir():
        pytest.skip(f"shared RPC test data not found at {RPC_DATA}")
    return RPC_DATA
