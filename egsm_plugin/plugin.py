"""The QGIS plugin class: registers the ``egsm`` Processing provider.

``qgis_process`` calls only ``classFactory(None)`` and :meth:`EgsmPlugin.initProcessing`; desktop
QGIS calls only :meth:`EgsmPlugin.initGui`, which therefore calls ``initProcessing`` itself.
Nothing here touches ``iface`` (it is ``None`` headless).
"""

from __future__ import annotations

from qgis.core import Qgis, QgsApplication, QgsMessageLog


class EgsmPlugin:
    """Plugin object returned by ``classFactory``."""

    def __init__(self, iface) -> None:
        self.iface = iface  # may be None (qgis_process); never used at construction time
        self.provider = None

    def initProcessing(self) -> None:  # noqa: N802 (QGIS API name)
        """Create and register the Processing provider (once)."""
        if self.provider is not None:
            return
        from ..processing_provider.provider import EgsmProvider

        registry = QgsApplication.processingRegistry()
        existing = registry.providerById(EgsmProvider.PROVIDER_ID)
        if existing is not None:  # e.g. a test fixture or an earlier load already added one
            QgsMessageLog.logMessage(
                "egsm Processing provider already registered; not adding a second one.",
                "EGSM",
                Qgis.Warning,
            )
            return
        provider = EgsmProvider()
        if registry.addProvider(provider):
            self.provider = provider
        else:
            QgsMessageLog.logMessage("Could not register the egsm provider.", "EGSM", Qgis.Critical)

    def initGui(self) -> None:  # noqa: N802 (QGIS API name)
        """Desktop start-up: the provider is the whole UI for now."""
        self.initProcessing()

    def unload(self) -> None:
        """Remove what :meth:`initProcessing` registered."""
        if self.provider is not None:
            QgsApplication.processingRegistry().removeProvider(self.provider)
            self.provider = None
