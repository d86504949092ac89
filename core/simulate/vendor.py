"""The "vendor" RPC of a simulated image: a terrain-independent RPC00B fit to the nominal model.

Vendors compute the RPC delivered with a level-1 image from their own physical model, i.e. from the
*measured* orbit and attitude: here the nominal model (smooth attitude, no jitter, no CCD
deformation, small position/attitude biases), sampled on a 3-D grid of virtual control points over
the image and the height range of the scene, then fitted by
:func:`egsm.core.rpc.fit.fit_rpc_to_model` (Tao & Hu 2001 least squares). The fit error against
the nominal model is reported on an independent, denser grid offset by half a cell (typically
1e-7..1e-6 px here).
"""

from __future__ import annotations

from ..feedback import Feedback
from ..rpc.fit import FitReport, fit_rpc_to_model
from ..rpc.model import RPCModel
from .sensor import PushbroomModel


def vendor_rpc(
    nominal: PushbroomModel,
    height_range: tuple[float, float],
    *,
    grid: tuple[int, int, int] = (21, 21, 7),
    regularization: float = 1e-12,
    sensor: str | None = None,
    feedback: Feedback | None = None,
) -> tuple[RPCModel, FitReport]:
    """RPC00B of ``nominal`` over its whole raster and ``height_range`` (ellipsoidal m).

    Returns the model (raster size set) and the fit report (``check_*`` = RPC vs nominal, px).
    """
    return fit_rpc_to_model(
        nominal,
        (0.0, 0.0, float(nominal.width), float(nominal.height)),
        height_range,
        grid,
        regularization=regularization,
        width=nominal.width,
        height=nominal.height,
        sensor=sensor or nominal.sensor,
        source=f"simulated vendor RPC of {nominal.image_id}",
        feedback=feedback,
    )
