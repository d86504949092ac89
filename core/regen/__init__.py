"""RPC regeneration and correction grids (seed paper Section V-E).

- :func:`regenerate_rpc` -> :class:`RegenerationResult`: refined RPC00B (Tao & Hu 2001 fit) and,
  when the RPC cannot hold the model (jitter, CCD steps), a :class:`CorrectionGrid`.
- :class:`CorrectionGrid`, :func:`build_correction_grid`: the image-space grid
  (true = RPC(ground) + grid(RPC(ground)); GeoTIFF, no CRS).
- :func:`correct_image_points`, :func:`project_with_grid`, :func:`resample_through_grid`,
  :func:`write_image_with_rpc`: using them with tools that only speak RFM.
"""

from .apply import (
    correct_image_points,
    project_with_grid,
    resample_through_grid,
    write_image_with_rpc,
)
from .grid import CorrectionGrid, build_correction_grid
from .regenerate import RegenerationResult, regenerate_rpc

__all__ = [
    "CorrectionGrid", "RegenerationResult", "build_correction_grid", "correct_image_points",
    "project_with_grid", "regenerate_rpc", "resample_through_grid", "write_image_with_rpc",
]
