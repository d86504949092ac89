"""Image footprints and RPC summaries (the ``egsm:rpcfootprint`` algorithm's core).

A footprint is the image boundary (``points_per_edge`` points per edge, GDAL pixel convention, the
outer edges of the border pixels) localized at a constant ellipsoidal height or on a DEM, as a
closed lon/lat ring (WGS84 degrees). Viewing geometry comes from the RPC's line of sight at the
image centre: the ground points of the centre pixel at the bottom and top of the RPC height range
give the direction to the satellite.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import ConvergenceError, InputError
from .feedback import Feedback, ensure_feedback
from .geodesy import enu_frame, geodetic_to_ecef
from .rpc.model import RPCModel


@dataclass(frozen=True)
class Footprint:
    """Footprint and summary of one RPC image.

    ``gsd_m``: ground sampling distance at the image centre (square root of the ground area of one
    pixel on the ellipsoid at the reference height, metres). ``incidence_deg``: angle between the
    line of sight and the local vertical at the image centre (0 = looking straight down).
    ``azimuth_deg``: azimuth from the ground towards the satellite, clockwise from north.
    """

    source: str
    image_id: str
    sensor: str
    fmt: str
    width: int
    height: int
    size_known: bool
    gsd_m: float
    h_min: float
    h_max: float
    ref_height: float
    incidence_deg: float
    azimuth_deg: float
    lon: np.ndarray = field(repr=False)
    lat: np.ndarray = field(repr=False)

    @property
    def wkt(self) -> str:
        """WKT ``POLYGON`` (lon lat order) of the closed ring."""
        ring = ", ".join(f"{x:.9f} {y:.9f}" for x, y in zip(self.lon, self.lat, strict=True))
        return f"POLYGON (({ring}))"


def image_id_from_path(path: str) -> str:
    """Image id used in outputs: the file name without extension and RPC suffixes."""
    name = os.path.basename(os.fspath(path))
    stem = name
    for suffix in (".xml", ".XML", ".txt", ".TXT", ".rpb", ".RPB", ".tif", ".TIF", ".tiff",
                   ".ntf", ".NTF", ".vrt", ".json", ".geom", ".rpc", ".RPC"):
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
            break
    for suffix in ("_RPC", "_rpc"):
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
    return stem or name


def boundary_pixels(model: RPCModel, points_per_edge: int = 21) -> tuple[np.ndarray, np.ndarray]:
    """Closed ring of image-boundary coordinates (sample, line), clockwise from the top-left."""
    if points_per_edge < 2:
        raise InputError("points_per_edge must be at least 2.")
    s0, l0, s1, l1 = model.image_domain()
    t = np.linspace(0.0, 1.0, points_per_edge)[:-1]
    s = np.concatenate([s0 + (s1 - s0) * t, np.full(t.size, s1), s1 - (s1 - s0) * t,
                        np.full(t.size, s0), [s0]])
    line = np.concatenate([np.full(t.size, l0), l0 + (l1 - l0) * t, np.full(t.size, l1),
                           l1 - (l1 - l0) * t, [l0]])
    return s, line


def viewing_geometry(model: RPCModel, h_ref: float) -> tuple[float, float, float]:
    """(gsd_m, incidence_deg, azimuth_deg) at the image centre (see :class:`Footprint`)."""
    s0, l0, s1, l1 = model.image_domain()
    sc, lc = 0.5 * (s0 + s1), 0.5 * (l0 + l1)
    lo, hi = model.height_range
    span = max(hi - lo, 100.0)
    ss = np.array([sc, sc + 1.0, sc, sc, sc])
    ll = np.array([lc, lc, lc + 1.0, lc, lc])
    hh = np.array([h_ref, h_ref, h_ref, h_ref - 0.5 * span, h_ref + 0.5 * span])
    r = model.localize_full(ss, ll, hh)
    if not np.all(r.converged):
        raise ConvergenceError(
            f"{model.source}: RPC localization failed at the image centre; the RPC is unusable."
        )
    x, y, z = geodetic_to_ecef(r.lon, r.lat, hh)
    p = np.column_stack([x, y, z])
    enu = enu_frame(np.array([r.lon[0]]), np.array([r.lat[0]]))[0]
    d_s, d_l = enu @ (p[1] - p[0]), enu @ (p[2] - p[0])
    gsd = float(np.sqrt(abs(d_s[0] * d_l[1] - d_s[1] * d_l[0])))
    up = enu @ (p[4] - p[3])  # towards the satellite
    up /= np.linalg.norm(up)
    incidence = float(np.degrees(np.arccos(np.clip(up[2], -1.0, 1.0))))
    azimuth = float(np.degrees(np.arctan2(up[0], up[1])) % 360.0)
    return gsd, incidence, azimuth


def rpc_footprint(
    model: RPCModel,
    height: float | None = None,
    dem: object | None = None,
    points_per_edge: int = 21,
) -> Footprint:
    """Footprint of one model at ``height`` (default HEIGHT_OFF) or on ``dem`` (a height source)."""
    h_ref = model.height_off if height is None else float(height)
    s, line = boundary_pixels(model, points_per_edge)
    if dem is not None:
        r = model.localize_full(s, line, dem)
        if not np.all(r.converged):
            n_bad = int(np.count_nonzero(~r.converged))
            raise InputError(
                f"{model.source}: {n_bad} of {s.size} footprint points fall outside the DEM or do "
                "not converge on it; use a DEM that covers the whole scene (or no DEM)."
            )
        h_ref = float(np.nanmean(r.h))
    else:
        r = model.localize_full(s, line, np.full(s.shape, h_ref))
        if not np.all(r.converged):
            raise ConvergenceError(
                f"{model.source}: RPC localization of the image boundary did not converge at "
                f"height {h_ref:.1f} m."
            )
    gsd, inc, az = viewing_geometry(model, h_ref)
    w, h = model.raster_size()
    lo, hi = model.height_range
    src = model.source or ""
    return Footprint(
        source=src, image_id=image_id_from_path(src) if src else "image", sensor=model.sensor or "",
        fmt=model.fmt or "", width=w, height=h, size_known=model.width is not None, gsd_m=gsd,
        h_min=lo, h_max=hi, ref_height=h_ref, incidence_deg=inc, azimuth_deg=az,
        lon=r.lon, lat=r.lat,
    )


def rpc_footprints(
    sources: Sequence[str],
    height: float | None = None,
    dem: str | None = None,
    dem_datum: str = "ellipsoid",
    points_per_edge: int = 21,
    feedback: Feedback | None = None,
) -> list[Footprint]:
    """Footprints of many rasters / RPC files (see :func:`rpc_footprint`).

    ``dem``: path of a DEM raster whose vertical datum is ``dem_datum`` ("ellipsoid", "egm96",
    "egm2008"). Raises :class:`InputError` naming the file on unreadable input.
    """
    fb = ensure_feedback(feedback)
    if not sources:
        raise InputError("No input images or RPC files were given.")
    surface = None
    if dem:
        from .dem import DemHeightSource

        surface = DemHeightSource(dem, dem_datum)
    out = []
    for i, src in enumerate(sources):
        fb.check_cancel()
        model = RPCModel.read(src)
        out.append(rpc_footprint(model, height=height, dem=surface,
                                 points_per_edge=points_per_edge))
        fb.set_progress(100.0 * (i + 1) / len(sources))
    return out
