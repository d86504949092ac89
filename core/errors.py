"""Exceptions raised by the egsm core.

Everything a user can fix derives from :class:`EgsmError`; the QGIS layer maps it to
``QgsProcessingException`` (clean ``ERROR:`` line, exit code 1 under ``qgis_process``).
Messages name the offending input (file, field, argument) and, where possible, the fix.
"""

from __future__ import annotations


class EgsmError(Exception):
    """Base class of all user-facing egsm errors."""


class InputError(EgsmError):
    """Bad user input: missing file, wrong columns, values out of range."""


class RPCFormatError(InputError):
    """An RPC file or metadata block that cannot be read or is invalid (missing/NaN terms...)."""


class DEMError(InputError):
    """A DEM that cannot be used: unreadable, no CRS, does not cover the scene, bad datum."""


class ConvergenceError(EgsmError):
    """An iterative computation did not converge; ``partial`` may hold the partial result."""

    def __init__(self, message: str, partial: object | None = None) -> None:
        super().__init__(message)
        self.partial = partial


class Cancelled(EgsmError):
    """The user cancelled the operation (feedback.is_cancelled() returned True)."""


class EgsmWarning(UserWarning):
    """A degraded but usable result (weak conditioning, clipped domain...)."""
