"""egsm core: equivalent geometric sensor models for satellite images (no QGIS imports).

Public API (the facade; names are stable):

- :class:`RPCModel` — read/validate/write RPC00B, ``project`` / ``localize`` (GDAL pixel
  convention).
- :class:`DemHeightSource`, :class:`ConstantHeight` — height sources with a declared vertical datum.
- :func:`rpc_footprints` — image footprints and RPC summaries.
- :func:`simulate_block`, :func:`load_truth`, :class:`SimulatedBlock` — rigorous push-broom
  simulator (known truth; the demo data and the test oracle).
- :func:`fit_rpc`, :func:`fit_rpc_to_model` — RPC00B fitting (Tao & Hu 2001).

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
    if name in ("simulate_block", "load_truth", "SimulatedBlock"):
        from . import simulate

        return getattr(simulate, name)
    if name in ("fit_rpc", "fit_rpc_to_model"):
        from .rpc import fit

        return getattr(fit, name)
    raise AttributeError(name)
