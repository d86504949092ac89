"""egsm core: equivalent geometric sensor models for satellite images (no QGIS imports).

Public API (the facade; names are stable):

- :class:`RPCModel` — read/validate/write RPC00B, ``project`` / ``localize`` (GDAL pixel
  convention).
- :class:`DemHeightSource`, :class:`ConstantHeight` — height sources with a declared vertical datum.
- :func:`rpc_footprints` — image footprints and RPC summaries.

Conventions: :mod:`egsm.core.conventions`. Errors: :mod:`egsm.core.errors`.
"""

import logging

from .errors import Cancelled, ConvergenceError, DEMError, EgsmError, InputError, RPCFormatError
from .feedback import Feedback
from .rpc import RPCModel

logging.getLogger("egsm").addHandler(logging.NullHandler())

__all__ = [
    "RPCModel", "Feedback", "EgsmError", "InputError", "RPCFormatError", "DEMError",
    "ConvergenceError", "Cancelled",
]


def __getattr__(name: str):  # lazy facade entries (keep `import egsm.core` light)
    if name in ("DemHeightSource", "ConstantHeight"):
        from . import dem

        return getattr(dem, name)
    if name == "rpc_footprints":
        from .footprint import rpc_footprints

        return rpc_footprints
    raise AttributeError(name)
