"""Smooth analytic synthetic terrain (the simulator's ground truth) and its GeoTIFF DEM.

The terrain is an analytic function of WGS84 longitude/latitude (degrees) giving **ellipsoidal**
heights (metres): a base height plus Gaussian hills/valleys and a few long-wavelength sinusoids,
defined in a local metric frame about ``(lon0, lat0)``: ``x`` east and ``y`` north in metres,
``x = (lon - lon0) * pi/180 * N(lat0) cos(lat0)``, ``y = (lat - lat0) * pi/180 * M(lat0)``
(``N``, ``M``: WGS84 prime-vertical and meridian radii). It implements the height-source protocol
of :mod:`egsm.core.dem` (``heights``, ``covers``, ``bounds_lonlat``, ``height_range``,
``mean_height``), so every sensor model accepts it as ``h``.

The DEM written by :func:`write_terrain_dem` samples the terrain at its pixel centres (GDAL
pixel-is-area geotransform, EPSG:4326 lon/lat grid); bilinear interpolation of it differs from the
analytic terrain by millimetres to centimetres at the default spacings. With ``datum="egm96"``
the stored values are orthometric ``H = h - N`` (EGM96 undulation ``N`` from PROJ) and the file
carries the compound CRS EPSG:4326+5773, to exercise the vertical-datum handling.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..conventions import WGS84_A, WGS84_E2
from ..dem import geoid_undulation, write_dem_geotiff


def _radii(lat0: float) -> tuple[float, float]:
    """(metres per degree east, metres per degree north) at latitude ``lat0`` (deg)."""
    s2 = math.sin(math.radians(lat0)) ** 2
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s2)
    m = WGS84_A * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2) ** 1.5
    return math.radians(1.0) * n * math.cos(math.radians(lat0)), math.radians(1.0) * m


@dataclass(frozen=True)
class Terrain:
    """Analytic terrain ``h(lon, lat)`` (see the module docstring).

    Attributes:
        lon0, lat0: centre of the local frame, degrees.
        base: base ellipsoidal height, m.
        hills: ``(x, y, amplitude, sigma)`` rows (m): ``amplitude * exp(-r^2 / (2 sigma^2))``.
        waves: ``(amplitude, kx, ky, phase)`` rows (m, rad/m, rad/m, rad):
            ``amplitude * sin(kx x + ky y + phase)``.
        bounds: (min_lon, min_lat, max_lon, max_lat) of the area of interest (degrees; the
            function itself is defined everywhere).
    """

    lon0: float
    lat0: float
    base: float
    hills: tuple[tuple[float, float, float, float], ...] = ()
    waves: tuple[tuple[float, float, float, float], ...] = ()
    bounds: tuple[float, float, float, float] = (-180.0, -90.0, 180.0, 90.0)
    _k: tuple[float, float] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_k", _radii(self.lat0))

    def local_xy(self, lon: Any, lat: Any) -> tuple[np.ndarray, np.ndarray]:
        """Local east/north metres of lon/lat degrees."""
        kx, ky = self._k
        return ((np.asarray(lon, float) - self.lon0) * kx,
                (np.asarray(lat, float) - self.lat0) * ky)

    def lonlat(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of :meth:`local_xy`."""
        kx, ky = self._k
        return self.lon0 + np.asarray(x, float) / kx, self.lat0 + np.asarray(y, float) / ky

    def heights_xy(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Heights (m) at local metric coordinates."""
        return self._eval(x, y, False)[0]

    def gradient_xy(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(dh/dx, dh/dy), m/m, at local metric coordinates (analytic)."""
        _, gx, gy = self._eval(x, y, True)
        return gx, gy  # type: ignore[return-value]

    def height_and_gradient_xy(
        self, x: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(h, dh/dx, dh/dy) at local metric coordinates in one pass."""
        return self._eval(x, y, True)  # type: ignore[return-value]

    def _eval(self, x: np.ndarray, y: np.ndarray, grad: bool):
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        shape = np.broadcast(x, y).shape
        h = np.full(shape, float(self.base))
        gx = np.zeros(shape) if grad else None
        gy = np.zeros(shape) if grad else None
        dx = np.empty(shape)
        dy = np.empty(shape)
        e = np.empty(shape)
        for hx, hy, amp, sig in self.hills:
            np.subtract(x, hx, out=dx)
            np.subtract(y, hy, out=dy)
            np.multiply(dx, dx, out=e)
            e += dy * dy
            e *= -0.5 / (sig * sig)
            np.exp(e, out=e)
            e *= amp
            h += e
            if grad:
                e *= -1.0 / (sig * sig)
                dx *= e
                dy *= e
                gx += dx
                gy += dy
        for amp, kx, ky, ph in self.waves:
            np.multiply(x, kx, out=e)
            e += ky * y
            e += ph
            h += amp * np.sin(e)
            if grad:
                np.cos(e, out=e)
                e *= amp
                gx += kx * e
                gy += ky * e
        return h, gx, gy

    # -- height-source protocol -------------------------------------------------------------------
    def heights(self, lon: Any, lat: Any) -> np.ndarray:
        """WGS84 ellipsoidal heights (m) at lon/lat (deg); NaN for NaN input."""
        return self.heights_xy(*self.local_xy(lon, lat))

    def covers(self, lon: Any, lat: Any) -> np.ndarray:
        """True where the input is finite (the analytic terrain is defined everywhere)."""
        return np.isfinite(np.asarray(lon, float)) & np.isfinite(np.asarray(lat, float))

    def bounds_lonlat(self) -> tuple[float, float, float, float]:
        """Area of interest (min_lon, min_lat, max_lon, max_lat), degrees."""
        return self.bounds

    def _sample_grid(self, n: int = 129) -> np.ndarray:
        lo0, la0, lo1, la1 = self.bounds
        lon, lat = np.meshgrid(np.linspace(lo0, lo1, n), np.linspace(la0, la1, n))
        return self.heights(lon, lat)

    def height_range(self) -> tuple[float, float]:
        """(min, max) height over the area of interest (sampled on a 129 x 129 grid), m."""
        h = self._sample_grid()
        return float(h.min()), float(h.max())

    def mean_height(self) -> float:
        """Mean height over the area of interest, m."""
        return float(self._sample_grid(65).mean())

    # -- construction -----------------------------------------------------------------------------
    @classmethod
    def random(
        cls,
        lon0: float,
        lat0: float,
        extent: float,
        relief: float,
        rng: np.random.Generator,
        *,
        base: float = 300.0,
        n_hills: int = 14,
        n_waves: int = 4,
        bounds: tuple[float, float, float, float] | None = None,
    ) -> Terrain:
        """A random smooth terrain over a square of side ``extent`` m (relief ~``relief`` m).

        Hills have widths (sigma) between extent/12 and extent/4, amplitudes between -0.3 and
        +0.8 relief (mostly hills, some valleys); waves have wavelengths between extent/3 and
        1.5 extent and amplitudes up to 0.12 relief.
        """
        half = 0.5 * extent
        hills = []
        for _ in range(n_hills):
            x, y = rng.uniform(-half * 1.2, half * 1.2, 2)
            amp = relief * rng.uniform(-0.3, 0.8)
            sig = extent * rng.uniform(1 / 12, 1 / 4)
            hills.append((float(x), float(y), float(amp), float(sig)))
        waves = []
        for _ in range(n_waves):
            lam = extent * rng.uniform(1 / 3, 1.5)
            az = rng.uniform(0, 2 * math.pi)
            k = 2 * math.pi / lam
            waves.append((float(relief * rng.uniform(0.03, 0.12)), float(k * math.cos(az)),
                          float(k * math.sin(az)), float(rng.uniform(0, 2 * math.pi))))
        if bounds is None:
            kx, ky = _radii(lat0)
            bounds = (lon0 - half / kx, lat0 - half / ky, lon0 + half / kx, lat0 + half / ky)
        return cls(float(lon0), float(lat0), float(base), tuple(hills), tuple(waves),
                   tuple(float(b) for b in bounds))  # type: ignore[arg-type]

    def with_bounds(self, bounds: tuple[float, float, float, float]) -> Terrain:
        """A copy with another area of interest."""
        return Terrain(self.lon0, self.lat0, self.base, self.hills, self.waves,
                       tuple(float(b) for b in bounds))  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able parameters."""
        return {
            "type": "analytic",
            "formula": (
                "h = base + sum amp*exp(-((x-hx)^2+(y-hy)^2)/(2 sigma^2)) + sum amp*sin(kx x + "
                "ky y + phase); x = (lon-lon0)*pi/180*N(lat0)*cos(lat0), y = (lat-lat0)*pi/180*"
                "M(lat0), metres, ellipsoidal heights"
            ),
            "lon0": self.lon0, "lat0": self.lat0, "base": self.base,
            "hills_x_y_amp_sigma": [list(h) for h in self.hills],
            "waves_amp_kx_ky_phase": [list(w) for w in self.waves],
            "bounds": list(self.bounds),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Terrain:
        """Inverse of :meth:`to_dict`."""
        return cls(
            float(d["lon0"]), float(d["lat0"]), float(d["base"]),
            tuple(tuple(float(v) for v in h) for h in d["hills_x_y_amp_sigma"]),  # type: ignore
            tuple(tuple(float(v) for v in w) for w in d["waves_amp_kx_ky_phase"]),  # type: ignore
            tuple(float(b) for b in d["bounds"]),  # type: ignore[arg-type]
        )


def dem_grid(
    bounds: tuple[float, float, float, float], spacing_deg: float
) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float, float, float, float]]:
    """Pixel-centre lon/lat grids (rows north -> south) and the GDAL geotransform of a DEM.

    The grid covers ``bounds`` (min_lon, min_lat, max_lon, max_lat) degrees with square
    ``spacing_deg`` pixels (the extent is rounded up to whole pixels).
    """
    lo0, la0, lo1, la1 = bounds
    nx = max(2, int(math.ceil((lo1 - lo0) / spacing_deg)))
    ny = max(2, int(math.ceil((la1 - la0) / spacing_deg)))
    gt = (lo0, spacing_deg, 0.0, la1, 0.0, -spacing_deg)
    lon = lo0 + (np.arange(nx) + 0.5) * spacing_deg
    lat = la1 - (np.arange(ny) + 0.5) * spacing_deg
    lon2, lat2 = np.meshgrid(lon, lat)
    return lon2, lat2, gt


def write_terrain_dem(
    terrain: Terrain,
    path: str | os.PathLike[str],
    bounds: tuple[float, float, float, float],
    spacing_deg: float,
    *,
    datum: str = "ellipsoid",
) -> str:
    """Write the terrain as a Float32 GeoTIFF DEM (EPSG:4326 grid), atomically.

    ``datum="ellipsoid"``: WGS84 ellipsoidal heights (CRS EPSG:4326); ``"egm96"``: orthometric
    heights ``h - N`` with CRS EPSG:4326+5773. Returns the path.
    """
    lon, lat, gt = dem_grid(bounds, spacing_deg)
    h = terrain.heights(lon, lat)
    if datum == "ellipsoid":
        crs: int | str = 4326
    elif datum == "egm96":
        h = h - geoid_undulation(lon, lat, "egm96")
        crs = "EPSG:4326+5773"
    else:
        raise ValueError(f"datum {datum!r}: use 'ellipsoid' or 'egm96'")
    return write_dem_geotiff(path, h.astype(np.float32), gt, crs)
