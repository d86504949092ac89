"""Layer post-processors: style and rename output layers once they are loaded into the project.

``QgsProcessingLayerPostProcessorInterface.postProcessLayer`` always runs in the main thread,
after the algorithm (or the whole model) finished, and only for layers loaded on completion
(toolbox dialog, ``processing.runAndLoadResults``); never under ``qgis_process``.

sip keeps no Python reference to a post-processor handed to ``LayerDetails.setPostProcessor``,
so an instance that is not referenced from Python is garbage-collected and silently skipped
(the "sip bug" QuickOSM works around; qgis/QGIS#47533). :meth:`StylePostProcessor.create` keeps
the instances alive in a class-level list.
"""

from __future__ import annotations

from qgis.core import QgsProcessingLayerPostProcessorInterface

from . import style_path


class StylePostProcessor(QgsProcessingLayerPostProcessorInterface):
    """Load ``resources/styles/<style>.qml`` into the layer and optionally rename it."""

    #: Live references (see module docstring); bounded so that it cannot grow without limit.
    _instances: list[StylePostProcessor] = []
    _MAX_INSTANCES = 64

    def __init__(self, style: str, name: str | None = None) -> None:
        super().__init__()
        self.style = style
        self.name = name

    @classmethod
    def create(cls, style: str, name: str | None = None) -> StylePostProcessor:
        """Create a post-processor and keep a Python reference to it."""
        instance = cls(style, name)
        cls._instances.append(instance)
        del cls._instances[: -cls._MAX_INSTANCES]
        return instance

    def postProcessLayer(self, layer, context, feedback) -> None:  # noqa: N802 (QGIS API)
        """Apply the QML style and the display name (main thread)."""
        if layer is None or not layer.isValid():
            return
        qml = style_path(self.style)
        if qml.is_file():
            message, ok = layer.loadNamedStyle(str(qml))
            if not ok and feedback is not None:
                feedback.pushWarning(f"Could not apply style {qml}: {message}")
        elif feedback is not None:
            feedback.pushWarning(f"Style file not found: {qml}")
        if self.name:
            layer.setName(self.name)
        layer.triggerRepaint()
