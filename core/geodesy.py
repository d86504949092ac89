"""WGS84 geodesy helpers: geodetic <-> ECEF, local ENU frames, UTM zone choice, pyproj transformers.

Frames and units (see :mod:`egsm.core.conventions`):

- geodetic ``(lon, lat, h)``: WGS84 longitude and latitude in **degrees**, ellipsoidal height in
  **metres** (EPSG:4979);
- ECEF ``(x, y, z)``: WGS84 Earth-centred Earth-fixed Cartesian coordinates, **metres**
  (EPSG:4978);
- ENU: local East-North-Up Cartesian frame tangent to the ellipsoid at a geodetic point.

All functions are numpy-vectorized and broadcast their arguments (output shape = broadcast shape);
NaN in gives NaN out. The conversions are closed-form (no iteration, no per-point Python loop) and
accurate to the nanometre from the Earth's centre region up to and beyond orbit heights (tested from
-100 m to 900 km against pyproj and an mpmath 50-digit reference).

Every pyproj ``Transformer`` of the project is built by :func:`transformer` (``always_xy=True``, so
coordinates are always in (x=lon/easting, y=lat/northing) order whatever the CRS's axis order).
"""

from __future__ import annotations

import threading

import numpy as np
import pyproj

from .conventions import WGS84_A, WGS84_B, WGS84_E2

__all__ = [
    "CRSLike",
    "ecef_to_geodetic",
    "enu_frame",
    "geodetic_to_ecef",
    "transformer",
    "utm_epsg_for",
]

#: Anything :func:`transformer` accepts as a CRS: an EPSG code, a user string ("EPSG:32633",
#: a WKT, a PROJ string) or a ``pyproj.CRS``.
CRSLike = int | str | pyproj.CRS

#: Second eccentricity squared of WGS84, e'^2 = (a^2 - b^2) / b^2.
_EP2 = (WGS84_A**2 - WGS84_B**2) / WGS84_B**2
#: First eccentricity to the fourth power, e^4.
_E4 = WGS84_E2 * WGS84_E2


def _as_float_arrays(*args: object) -> tuple[np.ndarray, ...]:
    """Convert the arguments to float64 arrays broadcast to a common shape."""
    arrays = [np.asarray(a, dtype=np.float64) for a in args]
    return tuple(np.broadcast_arrays(*arrays))


def geodetic_to_ecef(
    lon: np.ndarray | float, lat: np.ndarray | float, h: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """WGS84 geodetic -> ECEF.

    Args:
        lon: longitude, degrees (any range).
        lat: geodetic latitude, degrees, in [-90, 90].
        h: ellipsoidal height, metres.

    Returns:
        ``(x, y, z)`` ECEF (EPSG:4978) in metres, float64 arrays of the broadcast shape.
    """
    lon, lat, h = _as_float_arrays(lon, lat, h)
    lam = np.radians(lon)
    phi = np.radians(lat)
    sin_phi = np.sin(phi)
    cos_phi = np.cos(phi)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sin_phi * sin_phi)  # prime vertical radius, m
    r = (n + h) * cos_phi
    x = r * np.cos(lam)
    y = r * np.sin(lam)
    z = (n * (1.0 - WGS84_E2) + h) * sin_phi
    return np.asarray(x), np.asarray(y), np.asarray(z)


def ecef_to_geodetic(
    x: np.ndarray | float, y: np.ndarray | float, z: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ECEF -> WGS84 geodetic, closed form (Vermeille 2004, J. Geodesy 78:94-95).

    Exact (no iteration) for every point outside the evolute of the ellipsoid, i.e. for everything
    farther than ~43 km from the Earth's centre; the accuracy is a few nanometres in height and
    ~1e-14 degrees in latitude from -100 m to 1000 km height (and beyond), poles included.

    Args:
        x, y, z: ECEF (EPSG:4978) coordinates, metres.

    Returns:
        ``(lon, lat, h)``: longitude in (-180, 180] degrees (0 on the polar axis), geodetic latitude
        in degrees, ellipsoidal height in metres; float64 arrays of the broadcast shape.
    """
    x, y, z = _as_float_arrays(x, y, z)
    a2 = WGS84_A * WGS84_A
    rho2 = x * x + y * y
    rho = np.sqrt(rho2)
    p = rho2 / a2
    q = (1.0 - WGS84_E2) * z * z / a2
    r = (p + q - _E4) / 6.0
    s = _E4 * p * q / (4.0 * r * r * r)
    t = np.cbrt(1.0 + s + np.sqrt(s * (2.0 + s)))
    u = r * (1.0 + t + 1.0 / t)
    v = np.sqrt(u * u + _E4 * q)
    w = WGS84_E2 * (u + v - q) / (2.0 * v)
    k = np.sqrt(u + v + w * w) - w
    d = k * rho / (k + WGS84_E2)
    dz = np.hypot(d, z)
    lat = np.degrees(2.0 * np.arctan2(z, d + dz))
    h = (k + WGS84_E2 - 1.0) / k * dz
    lon = np.degrees(np.arctan2(y, x))
    lon = np.where(lon <= -180.0, 180.0, lon)  # the antimeridian is +180: range (-180, 180]
    return lon, np.asarray(lat), np.asarray(h)


def enu_frame(lon: np.ndarray | float, lat: np.ndarray | float) -> np.ndarray:
    """Rotation matrices ECEF -> local East-North-Up at geodetic points.

    ``R = enu_frame(lon, lat)`` has shape ``(n, 3, 3)`` (``n`` = number of points after broadcasting
    and flattening); its rows are the unit vectors East, North, Up expressed in ECEF, so
    ``d_enu = R @ d_ecef`` and ``d_ecef = R.transpose(0, 2, 1) @ d_enu`` for a difference vector.

    Args:
        lon: longitude, degrees.
        lat: geodetic latitude, degrees.

    Returns:
        ``R_ecef_to_enu``, float64 array of shape ``(n, 3, 3)``.
    """
    lon, lat = _as_float_arrays(lon, lat)
    lam = np.radians(lon.ravel())
    phi = np.radians(lat.ravel())
    sl, cl = np.sin(lam), np.cos(lam)
    sp, cp = np.sin(phi), np.cos(phi)
    r = np.empty((lam.size, 3, 3), dtype=np.float64)
    r[:, 0, 0] = -sl
    r[:, 0, 1] = cl
    r[:, 0, 2] = 0.0
    r[:, 1, 0] = -sp * cl
    r[:, 1, 1] = -sp * sl
    r[:, 1, 2] = cp
    r[:, 2, 0] = cp * cl
    r[:, 2, 1] = cp * sl
    r[:, 2, 2] = sp
    return r


def utm_epsg_for(lon: float, lat: float) -> int:
    """EPSG code of the WGS84 UTM (or UPS) projection to use at a point.

    Standard 6-degree zones with the Norway (32V) and Svalbard (31X-37X) exceptions; UTM is used in
    the latitude band [-80, 84] degrees, outside it the Universal Polar Stereographic CRSs
    (EPSG:32661 north, EPSG:32761 south).

    Args:
        lon: longitude, degrees (any range; wrapped into [-180, 180)).
        lat: geodetic latitude, degrees.

    Returns:
        EPSG code: 326zz (north) / 327zz (south) with zone zz in 1..60, or 32661 / 32761.

    Raises:
        ValueError: non-finite input or ``|lat| > 90``.
    """
    lon = float(lon)
    lat = float(lat)
    if not (np.isfinite(lon) and np.isfinite(lat)) or abs(lat) > 90.0:
        raise ValueError(f"utm_epsg_for: invalid point lon={lon!r}, lat={lat!r} (degrees)")
    if lat > 84.0:
        return 32661
    if lat < -80.0:
        return 32761
    lon = (lon + 180.0) % 360.0 - 180.0
    zone = int((lon + 180.0) // 6.0) + 1
    zone = min(max(zone, 1), 60)
    if 56.0 <= lat < 64.0 and 3.0 <= lon < 12.0:
        zone = 32  # band V, south-western Norway
    elif 72.0 <= lat <= 84.0 and 0.0 <= lon < 42.0:
        # band X, Svalbard: zones 31, 33, 35, 37 (32, 34, 36 unused)
        if lon < 9.0:
            zone = 31
        elif lon < 21.0:
            zone = 33
        elif lon < 33.0:
            zone = 35
        else:
            zone = 37
    return (32600 if lat >= 0.0 else 32700) + zone


_local = threading.local()


def _crs_key(crs: CRSLike) -> str:
    """A hashable, canonical cache key for a CRS-like value."""
    if isinstance(crs, (int, np.integer)):
        return f"EPSG:{int(crs)}"
    if isinstance(crs, pyproj.CRS):
        return crs.to_wkt()
    return str(crs)


def transformer(src: CRSLike, dst: CRSLike) -> pyproj.Transformer:
    """A cached ``pyproj.Transformer`` from ``src`` to ``dst`` with ``always_xy=True``.

    Coordinates passed to and returned by it are in (x, y[, z]) = (lon or easting, lat or northing,
    height) order, degrees for geographic CRSs, the CRS's unit otherwise (metres for UTM/ECEF).
    The cache is per thread (pyproj transformers must not be shared between threads, and QGIS runs
    processing algorithms in worker threads).

    Args:
        src, dst: EPSG code (int), any string pyproj understands ("EPSG:4979", WKT, PROJ string)
            or a ``pyproj.CRS``.

    Raises:
        pyproj.exceptions.CRSError / ProjError: unknown CRS or no transformation.
    """
    cache: dict[tuple[str, str], pyproj.Transformer] | None = getattr(_local, "cache", None)
    if cache is None:
        cache = {}
        _local.cache = cache
    key = (_crs_key(src), _crs_key(dst))
    tr = cache.get(key)
    if tr is None:
        src_crs = src if isinstance(src, pyproj.CRS) else pyproj.CRS.from_user_input(key[0])
        dst_crs = dst if isinstance(dst, pyproj.CRS) else pyproj.CRS.from_user_input(key[1])
        tr = pyproj.Transformer.from_crs(src_crs, dst_crs, always_xy=True)
        cache[key] = tr
    return tr
