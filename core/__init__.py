"""egsm core: equivalent geometric sensor models for satellite images (no QGIS imports).

Public API (the facade; names are stable):

- :class:`RPCModel` — read/validate/write RPC00B, ``project`` / ``localize`` (GDAL pixel
  convention).
- :class:`DemHeightSource`, :class:`ConstantHeight` — height sources with a declared vertical datum.
- :func:`rpc_footprints` — image footprints and RPC summaries.
- :func:`simulate_block`, :func:`load_truth`, :class:`SimulatedBlock` — rigorous push-broom
  simulator (known truth; the demo data and the test oracle).
- :func:`fit_rpc`, :func:`fit_rpc_to_model` — RPC00B fitting (Tao & Hu 2001).
- :class:`EgsmModel`, :func:`recover_egsm`, :func:`load_sensor_model` — the equivalent
  push-broom sensor model recovered from an RPC (seed Section IV).
- :func:`adjust_block` — EGSM self-calibration / RFM affine block adjustment (seed Section V).
- :func:`regenerate_rpc`, :class:`CorrectionGrid` — refined RPCs and correction grids.
- :func:`orthorectify` — orthorectification through GDAL warp.
- :func:`extract_tie_points` — RPC-guided pyramid matching.
- :class:`HtmlReport` — self-contained HTML reports.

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
    module = _LAZY.get(name)
    if module is not None:
        import importlib

        return getattr(importlib.import_module(module, __name__), name)
    raise AttributeError(name)


#: Facade names implemented in submodules imported on first use.
_LAZY = {
    "EgsmModel": ".egsm", "from_pushbroom": ".egsm", "load_sensor_model": ".egsm",
    "recover_egsm": ".egsm.recover", "adjust_block": ".adjustment",
    "regenerate_rpc": ".regen", "CorrectionGrid": ".regen", "orthorectify": ".ortho",
    "extract_tie_points": ".matching", "TiePointResult": ".matching", "MatchOptions": ".matching",
    "HtmlReport": ".report",
}
