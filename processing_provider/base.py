"""Shared base class of the egsm Processing algorithms and the QGIS <-> core adapters.

Algorithms contain no maths: they read parameters, call one core function through
:meth:`EgsmAlgorithm.run_core` with a :meth:`EgsmAlgorithm.core_feedback` adapter, and build the
result dict. Core errors (:class:`egsm.core.errors.EgsmError`) become ``QgsProcessingException``,
which ``qgis_process`` reports as a clean ``ERROR:`` line with exit code 1 (no traceback).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from qgis.core import QgsProcessingAlgorithm, QgsProcessingException, QgsProcessingFeedback
from qgis.PyQt.QtCore import QCoreApplication
from qgis.PyQt.QtGui import QIcon

from ..core.errors import Cancelled, EgsmError
from ..core.feedback import Feedback
from ..egsm_plugin import HOMEPAGE, ICON_PATH

T = TypeVar("T")


class QgsFeedbackAdapter(Feedback):
    """An :class:`egsm.core.feedback.Feedback` forwarding to a ``QgsProcessingFeedback``.

    Progress is in percent (0..100) on both sides. ``feedback`` may be ``None`` (silent).
    """

    def __init__(self, feedback: QgsProcessingFeedback | None) -> None:
        self.qgs_feedback = feedback

    def set_progress(self, percent: float) -> None:
        if self.qgs_feedback is not None:
            self.qgs_feedback.setProgress(float(percent))

    def is_cancelled(self) -> bool:
        return self.qgs_feedback is not None and self.qgs_feedback.isCanceled()

    def info(self, message: str) -> None:
        if self.qgs_feedback is not None:
            self.qgs_feedback.pushInfo(message)
        else:
            super().info(message)

    def warning(self, message: str) -> None:
        if self.qgs_feedback is not None:
            self.qgs_feedback.pushWarning(message)
        else:
            super().warning(message)


class EgsmAlgorithm(QgsProcessingAlgorithm):
    """Base of every egsm algorithm.

    Subclasses set the class attributes ``_name`` (lowercase id, never translated, API forever),
    ``_display_name``, ``_group``/``_group_id`` (optional) and ``_short_help`` and implement
    ``initAlgorithm``/``processAlgorithm``.
    """

    _name = ""
    _display_name = ""
    _group = ""
    _group_id = ""
    _short_help = ""
    _tags: tuple[str, ...] = ()

    # identity -----------------------------------------------------------------------------
    def tr(self, text: str) -> str:
        """Translate ``text`` in the context of the concrete algorithm class."""
        return QCoreApplication.translate(type(self).__name__, text)

    def createInstance(self):  # noqa: N802 (QGIS API name)
        return type(self)()

    def name(self) -> str:
        return self._name

    def displayName(self) -> str:  # noqa: N802
        return self.tr(self._display_name)

    def group(self) -> str:
        return self.tr(self._group) if self._group else ""

    def groupId(self) -> str:  # noqa: N802
        return self._group_id

    def tags(self) -> list[str]:
        return [self.tr(t) for t in self._tags]

    def shortHelpString(self) -> str:  # noqa: N802
        return self.tr(self._short_help)

    def helpUrl(self) -> str:  # noqa: N802
        """The README section of the algorithm: heading ``### egsm:<name>`` (GitHub anchor)."""
        return f"{HOMEPAGE}#egsm{self.name()}"

    def icon(self) -> QIcon:
        return QIcon(str(ICON_PATH))

    def svgIconPath(self) -> str:  # noqa: N802
        return str(ICON_PATH)

    # core adapters --------------------------------------------------------------------------
    @staticmethod
    def core_feedback(feedback: QgsProcessingFeedback | None) -> Feedback:
        """Wrap a ``QgsProcessingFeedback`` as a core :class:`~egsm.core.feedback.Feedback`."""
        return QgsFeedbackAdapter(feedback)

    @staticmethod
    def run_core(fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        """Call a core function, mapping core errors to ``QgsProcessingException``."""
        try:
            return fn(*args, **kwargs)
        except Cancelled as exc:
            raise QgsProcessingException("Cancelled") from exc
        except EgsmError as exc:
            raise QgsProcessingException(str(exc)) from exc
