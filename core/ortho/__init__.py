"""Orthorectification through GDAL warp (one resampling) and ortho accuracy measurement.

- :func:`orthorectify` -> :class:`OrthoResult`: image + (refined) RPC + optional correction grid +
  DEM -> GeoTIFF in a chosen CRS / resolution.
- :func:`measure_misregistration` -> :class:`Misregistration`: local shifts by correlation.
"""

from .measure import Misregistration, measure_misregistration
from .warp import OrthoResult, OutputGrid, orthorectify

__all__ = [
    "Misregistration", "OrthoResult", "OutputGrid", "measure_misregistration", "orthorectify",
]
