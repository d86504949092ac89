"""A small progress / cancel / log protocol mirroring QgsProcessingFeedback without importing qgis.

Core functions accept ``feedback: Feedback | None``; ``None`` means a silent no-op feedback.
The plugin passes an adapter that forwards to ``QgsProcessingFeedback``.
"""

from __future__ import annotations

import logging

from .errors import Cancelled

_log = logging.getLogger("egsm")


class Feedback:
    """No-op base feedback. Subclass and override what you need.

    - ``set_progress(percent)``: 0..100
    - ``is_cancelled()``: polled between steps; core code raises :class:`Cancelled`
    - ``info(msg)`` / ``warning(msg)``: user messages (also sent to the ``egsm`` logger)
    """

    def set_progress(self, percent: float) -> None:  # noqa: D102
        pass

    def is_cancelled(self) -> bool:  # noqa: D102
        return False

    def info(self, message: str) -> None:  # noqa: D102
        _log.info(message)

    def warning(self, message: str) -> None:  # noqa: D102
        _log.warning(message)

    # helpers -------------------------------------------------------------
    def check_cancel(self) -> None:
        """Raise :class:`Cancelled` if the user asked to stop."""
        if self.is_cancelled():
            raise Cancelled("Cancelled by the user.")

    def scaled(self, start: float, stop: float) -> Feedback:
        """A child feedback mapping its 0..100 progress onto ``start..stop`` of this one."""
        return _ScaledFeedback(self, start, stop)


class _ScaledFeedback(Feedback):
    def __init__(self, parent: Feedback, start: float, stop: float) -> None:
        self._parent, self._start, self._stop = parent, start, stop

    def set_progress(self, percent: float) -> None:
        self._parent.set_progress(self._start + (self._stop - self._start) * percent / 100.0)

    def is_cancelled(self) -> bool:
        return self._parent.is_cancelled()

    def info(self, message: str) -> None:
        self._parent.info(message)

    def warning(self, message: str) -> None:
        self._parent.warning(message)


def ensure_feedback(feedback: Feedback | None) -> Feedback:
    """Return ``feedback`` or a silent :class:`Feedback`."""
    return feedback if feedback is not None else Feedback()
