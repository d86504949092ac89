"""egsm: Equivalent Geometric Sensor Model tools for QGIS (Processing provider ``egsm``).

This is the QGIS plugin entry point. Importing the package must stay cheap and free of side
effects: no ``qgis`` import here (``egsm.core`` is used without QGIS) and no use of ``iface``,
which is ``None`` under ``qgis_process``.
"""


def classFactory(iface):  # noqa: N802 (QGIS API name)
    """Return the plugin instance; QGIS calls this with the ``QgisInterface`` (or ``None``)."""
    from .egsm_plugin.plugin import EgsmPlugin

    return EgsmPlugin(iface)
