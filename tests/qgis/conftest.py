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


def run_in_task(alg_id: str, params: dict, timeout_s: float = 120.0) -> dict:
    """Run ``alg_id`` the way the toolbox dialog does: QgsProcessingAlgRunnerTask on a worker
    thread of the task manager, pumping the event loop until ``executed`` fires.

    Returns ``{"ok": bool, "results": dict}`` (empty when the task did not finish in time).
    """
    import time

    from qgis.core import (
        QgsApplication,
        QgsProcessingAlgRunnerTask,
        QgsProcessingContext,
        QgsProcessingFeedback,
    )
    from qgis.PyQt.QtCore import QCoreApplication

    alg = QgsApplication.processingRegistry().createAlgorithmById(alg_id)
    # context and feedback must outlive the task (qgis/QGIS#38583)
    context, feedback = QgsProcessingContext(), QgsProcessingFeedback()
    task = QgsProcessingAlgRunnerTask(alg, params, context, feedback)
    done: dict = {}
    task.executed.connect(lambda ok, res: done.update(ok=ok, results=res))
    QgsApplication.taskManager().addTask(task)
    deadline = time.monotonic() + timeout_s
    while "ok" not in done and time.monotonic() < deadline:
        QCoreApplication.processEvents()
        time.sleep(0.01)
    return done


@pytest.fixture(scope="session")
def task_runner():
    """:func:`run_in_task`, for tests (conftest modules are not importable by name)."""
    return run_in_task


@pytest.fixture(scope="session")
def rpc_data() -> Path:
    """Folder of real RPC files (``../shared/data/rpc``); skips when it is not there."""
    if not RPC_DATA.is_dir():
        pytest.skip(f"shared RPC test data not found at {RPC_DATA}")
    return RPC_DATA
