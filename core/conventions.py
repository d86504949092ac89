"""The one place where egsm's conventions live.

Pixels
    GDAL convention: image coordinates are ``(sample, line)`` = ``(x, y)`` = (column, row), x to the
    right, y down, ``(0, 0)`` = top-left **corner** of the top-left pixel, the first pixel centre is
    ``(0.5, 0.5)``. Everything egsm returns or accepts as image coordinates uses this convention.

Raw RPC offsets
    The RPC00B polynomials (and GDAL's ``RPC`` metadata domain, ``LINE_OFF``/``SAMP_OFF``) refer to
    0-based pixel *centres*: the raw polynomial value ``r`` corresponds to GDAL pixel ``r + 0.5``
    (verified: GDAL 3.6's RPC transformer maps the ground offset point of an RPC with SAMP_OFF=200,
    LINE_OFF=100 to (200.5, 100.5)). 1-based formats (DIMAP v2) are shifted by -1 in their reader.
    :data:`RPC_PIXEL_SHIFT` and the two functions below own that half pixel.

Ground
    ``(lon, lat, h)``: WGS84 degrees and **ellipsoidal** metres (EPSG:4979). Geoid heights are
    converted once, where a DEM or a GCP enters (see :mod:`egsm.core.dem`).
    ECEF is EPSG:4978, metres.
"""

from __future__ import annotations

import numpy as np

#: Added to a raw RPC line/sample value (pixel-centre, 0-based) to get a GDAL pixel coordinate.
RPC_PIXEL_SHIFT = 0.5

#: WGS84 ellipsoid
WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_B = WGS84_A * (1.0 - WGS84_F)
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
#: Earth rotation rate (IERS / WGS84), rad/s: ECEF = Rz(-OMEGA_EARTH t) ECI.
OMEGA_EARTH = 7.2921150e-5
#: WGS84 gravitational constant GM, m^3/s^2.
GM_EARTH = 3.986004418e14
#: Second zonal harmonic of the Earth's gravity field (EGM2008 / WGS84, unnormalised).
J2_EARTH = 1.08262668e-3

#: EPSG codes
EPSG_GEODETIC_3D = 4979
EPSG_ECEF = 4978
EPSG_GEODETIC_2D = 4326


def rpc_to_pixel(raw: np.ndarray | float) -> np.ndarray:
    """Raw RPC image coordinate (0-based pixel centre) -> GDAL pixel coordinate (corner origin)."""
    return np.asarray(raw, dtype=float) + RPC_PIXEL_SHIFT


def pixel_to_rpc(pixel: np.ndarray | float) -> np.ndarray:
    """GDAL pixel coordinate (corner origin) -> raw RPC image coordinate (0-based pixel centre)."""
    return np.asarray(pixel, dtype=float) - RPC_PIXEL_SHIFT
