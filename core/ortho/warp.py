"""Orthorectification (RPC + correction grid + DEM) with ONE resampling through GDAL warp.

How the geometry reaches GDAL
    The output -> image map is closed-form: output pixel -> (x, y) in the output CRS -> WGS84
    (lon, lat) (pyproj) -> ellipsoidal height from the DEM (:class:`egsm.core.dem.DemHeightSource`,
    bilinear, vertical datum converted) -> RPC forward -> + correction grid (true = RPC + grid(RPC))
    -> image (sample, line). No iteration, so nothing to converge. The map is evaluated on a node
    lattice of the output (every ``map_step`` output pixels) and handed to ``gdal.Warp`` as a
    **destination geolocation array** (GEOLOCATION metadata domain on an in-memory tile,
    ``DST_METHOD=GEOLOC_ARRAY`` with ``SRC_METHOD=NO_GEOTRANSFORM``): GDAL's dst->src transform
    is then the *forward* geolocation transform, a bilinear interpolation of the nodes, exact at
    the nodes, so GDAL's geolocation inversion (the backmap, whose accuracy is limited) is never
    used. GDAL then resamples the image once (``resampling``) and the tile is written into the
    output GeoTIFF. ``GEOREFERENCING_CONVENTION=TOP_LEFT_CORNER``: node ``(i, j)`` of a tile is at
    output pixel position ``(j * step, i * step)`` in GDAL's corner convention (verified: an
    affine map is reproduced to 1e-12 px).

    ``map_step`` (default automatic) is the largest of 32, 16, 8, 4, 2, 1 output pixels for which
    the bilinear interpolation of the nodes reproduces the exact map within ``map_tolerance_px``
    (max over probe windows of 129 x 129 output pixels spread over the footprint, where the map
    is evaluated at every pixel).

Resampling kernel
    GDAL widens its kernels when a warp chunk shrinks the image (anti-aliasing). For outputs at
    about the image GSD (ratio < 1.1) the kernel is kept at its nominal size (warp options
    ``XSCALE=1``, ``YSCALE=1``): plain bilinear/cubic of the image. Coarser outputs keep GDAL's
    anti-aliasing.

Outputs
    GeoTIFF (tiled, DEFLATE), the image's bands and data type, ``nodata`` outside the footprint
    (and where the DEM has no height); written to a temporary name and renamed at the end, so a
    cancel or an error leaves nothing.
"""

from __future__ import annotations

import logging
import math
import os
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyproj

from ..errors import Cancelled, DEMError, EgsmError, InputError
from ..feedback import Feedback, ensure_feedback
from ..fileio import atomic_output

__all__ = ["OrthoResult", "OutputGrid", "orthorectify", "warp_by_inverse_map"]

_log = logging.getLogger(__name__)

#: GDAL resampling names accepted by :func:`orthorectify`.
RESAMPLING = ("near", "bilinear", "cubic", "cubicspline", "lanczos")
#: Candidate node spacings (output px) of the inverse map, coarsest first.
MAP_STEPS = (32, 16, 8, 4, 2, 1)
#: Output tile size (output px; a multiple of every map step).
TILE = 1024
#: Probe window size (output px) for the map step choice.
_PROBE = 129

MapFn = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class OutputGrid:
    """An output raster grid: CRS (WKT), GDAL geotransform (north-up), size in pixels."""

    crs_wkt: str
    geotransform: tuple[float, float, float, float, float, float]
    width: int
    height: int
    epsg: int | None = None

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) in CRS units."""
        g = self.geotransform
        return (g[0], g[3] + self.height * g[5], g[0] + self.width * g[1], g[3])

    @property
    def resolution(self) -> tuple[float, float]:
        """(x, y) pixel size in CRS units (positive)."""
        return (abs(self.geotransform[1]), abs(self.geotransform[5]))


@dataclass(frozen=True)
class OrthoResult:
    """Result of :func:`orthorectify` (and of :func:`warp_by_inverse_map`).

    ``map_step_px``: node spacing of the inverse map (output px); ``map_error_px``: its measured
    max interpolation error (image px) on the probe windows; ``valid_fraction``: share of output
    pixels with data; ``dem_coverage``: share of the image footprint the DEM covers.
    """

    path: str
    grid: OutputGrid
    grid_applied: bool
    map_step_px: int
    map_error_px: float
    valid_fraction: float
    resampling: str
    nodata: float | None
    dem: str | None = None
    dem_datum: str | None = None
    dem_coverage: float | None = None
    rpc_source: str | None = None
    correction_grid: str | None = None
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def crs_wkt(self) -> str:
        """CRS of the output (WKT)."""
        return self.grid.crs_wkt

    @property
    def geotransform(self) -> tuple[float, ...]:
        """GDAL geotransform of the output."""
        return self.grid.geotransform

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary."""
        return {
            "path": self.path, "epsg": self.grid.epsg, "geotransform": list(self.grid.geotransform),
            "width": self.grid.width, "height": self.grid.height,
            "grid_applied": self.grid_applied, "map_step_px": self.map_step_px,
            "map_error_px": self.map_error_px, "valid_fraction": self.valid_fraction,
            "resampling": self.resampling, "nodata": self.nodata, "dem": self.dem,
            "dem_datum": self.dem_datum, "dem_coverage": self.dem_coverage,
            "rpc_source": self.rpc_source, "correction_grid": self.correction_grid,
            "timings_s": dict(self.timings_s),
        }


# ------------------------------------------------------------------------------------------------
# the engine: a warp through a destination geolocation array
# ------------------------------------------------------------------------------------------------
def _bilinear_nodes(nodes: np.ndarray, step: int, fy: np.ndarray, fx: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of ``nodes`` (ny, nx) at continuous node coords (pixel / step)."""
    ny, nx = nodes.shape
    x = fx / step
    y = fy / step
    j0 = np.clip(np.floor(x).astype(np.intp), 0, nx - 2)
    i0 = np.clip(np.floor(y).astype(np.intp), 0, ny - 2)
    u, v = x - j0, y - i0
    return ((nodes[i0, j0] * (1 - u) + nodes[i0, j0 + 1] * u) * (1 - v)
            + (nodes[i0 + 1, j0] * (1 - u) + nodes[i0 + 1, j0 + 1] * u) * v)


def choose_map_step(
    map_fn: MapFn,
    centres: list[tuple[float, float]],
    width: int,
    height: int,
    tolerance_px: float,
    steps: tuple[int, ...] = MAP_STEPS,
) -> tuple[int, float]:
    """Largest node step whose bilinear interpolation reproduces ``map_fn`` within tolerance.

    ``centres``: output pixel positions (col, row) around which 129 x 129 probe windows are
    evaluated at every pixel (windows aligned to the coarsest step). Returns (step, max error px);
    error NaN when no probe point had a valid map.
    """
    big = max(steps)
    errs = {k: 0.0 for k in steps}
    any_valid = False
    for cx, cy in centres:
        x0 = int(min(max(0, (int(cx) - _PROBE // 2) // big * big), max(0, width - 1)))
        y0 = int(min(max(0, (int(cy) - _PROBE // 2) // big * big), max(0, height - 1)))
        xs = x0 + np.arange(_PROBE, dtype=float)
        ys = y0 + np.arange(_PROBE, dtype=float)
        gx, gy = np.meshgrid(xs, ys)
        s, l_ = map_fn(gx, gy)
        if not np.isfinite(s).any():
            continue
        any_valid = True
        fx, fy = gx - x0, gy - y0
        for k in steps:
            sn, ln = s[::k, ::k], l_[::k, ::k]
            e = np.hypot(_bilinear_nodes(sn, k, fy, fx) - s, _bilinear_nodes(ln, k, fy, fx) - l_)
            e = e[np.isfinite(e)]
            if e.size:
                errs[k] = max(errs[k], float(e.max()))
    if not any_valid:
        return min(8, max(steps)), math.nan
    for k in steps:  # coarsest first
        if errs[k] <= tolerance_px:
            return k, errs[k]
    return steps[-1], errs[steps[-1]]


def _gdal_resampling(name: str) -> str:
    if name not in RESAMPLING:
        raise InputError(f"resampling {name!r} must be one of {', '.join(RESAMPLING)}.")
    return name


def warp_by_inverse_map(
    image_path: str | os.PathLike,
    out_path: str | os.PathLike,
    grid: OutputGrid | None,
    width: int,
    height: int,
    map_fn: MapFn,
    *,
    step: int | tuple[int, int],
    resampling: str = "bilinear",
    nodata: float | None = 0,
    kernel_scale_one: bool = True,
    rpc_metadata: dict[str, str] | None = None,
    feedback: Feedback | None = None,
    tile: int = TILE,
) -> float:
    """Resample ``image_path`` onto a ``width`` x ``height`` output through ``map_fn``.

    ``map_fn(col, row) -> (sample, line)``: output pixel position (GDAL corner convention) ->
    source image position (GDAL px; NaN = no data). ``grid``: output CRS/geotransform (``None``:
    an image-space output without georeferencing). ``rpc_metadata``: RPC tags for the output.
    One GDAL warp per tile through a destination geolocation array (module docstring). Writes
    ``out_path`` atomically. Returns the fraction of valid output pixels.
    """
    from osgeo import gdal

    fb = ensure_feedback(feedback)
    resampling = _gdal_resampling(resampling)
    src = gdal.OpenEx(os.fspath(image_path), gdal.OF_RASTER | gdal.OF_READONLY)
    if src is None:
        raise InputError(f"cannot open the image {image_path} ({gdal.GetLastErrorMsg()}).")
    nb = src.RasterCount
    if nb < 1:
        raise InputError(f"image {image_path} has no band.")
    dtype = src.GetRasterBand(1).DataType
    sw, sh = src.RasterXSize, src.RasterYSize
    out = os.fspath(out_path)
    parent = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(parent):
        raise InputError(f"{out}: the folder {parent} does not exist.")
    if os.path.exists(out) and os.path.samefile(out, os.fspath(image_path)):
        raise InputError(f"{out}: would overwrite the input image; choose another name.")
    sx, sy = (int(step), int(step)) if np.isscalar(step) else (int(step[0]), int(step[1]))
    if sx < 1 or sy < 1:
        raise InputError(f"map step {step!r} must be >= 1 px.")
    tile_x = max(sx, (int(tile) // sx) * sx)
    tile_y = max(sy, (int(tile) // sy) * sy)
    geoloc = f"/vsimem/egsm_geoloc_{uuid.uuid4().hex}.tif"
    n_valid = 0
    with atomic_output(out) as tmp:
        dst = None
        try:
            dst = gdal.GetDriverByName("GTiff").Create(
                tmp, int(width), int(height), nb, dtype,
                ["TILED=YES", "COMPRESS=DEFLATE", "BIGTIFF=IF_SAFER"])
            if dst is None:
                raise InputError(f"{out}: GDAL cannot create the output "
                                 f"({gdal.GetLastErrorMsg()}).")
            if grid is not None:
                dst.SetGeoTransform(list(grid.geotransform))
                dst.SetProjection(grid.crs_wkt)
            for b in range(1, nb + 1):
                band = dst.GetRasterBand(b)
                if nodata is not None:
                    band.SetNoDataValue(float(nodata))
                ci = src.GetRasterBand(b).GetColorInterpretation()
                band.SetColorInterpretation(ci)
            if rpc_metadata:
                dst.SetMetadata(rpc_metadata, "RPC")
            warp_opts = ["INIT_DEST=NO_DATA" if nodata is not None else "INIT_DEST=0"]
            if kernel_scale_one:
                warp_opts += ["XSCALE=1", "YSCALE=1"]
            tiles = [(x0, y0) for y0 in range(0, int(height), tile_y)
                     for x0 in range(0, int(width), tile_x)]
            fill = 0 if nodata is None else nodata
            for k, (x0, y0) in enumerate(tiles):
                fb.check_cancel()
                tw, th = min(tile_x, width - x0), min(tile_y, height - y0)
                nx, ny = int(math.ceil(tw / sx)) + 1, int(math.ceil(th / sy)) + 1
                gx, gy = np.meshgrid(x0 + np.arange(nx) * float(sx), y0 + np.arange(ny) * float(sy))
                s, l_ = map_fn(gx, gy)
                s = np.where(np.isfinite(s) & np.isfinite(l_), s, np.nan)
                l_ = np.where(np.isfinite(s), l_, np.nan)
                inside = (np.nanmax(s, initial=-np.inf) > -2
                          and np.nanmin(s, initial=np.inf) < sw + 2
                          and np.nanmax(l_, initial=-np.inf) > -2
                          and np.nanmin(l_, initial=np.inf) < sh + 2)
                arrs = None
                if inside:
                    arrs = _warp_tile(gdal, src, geoloc, s, l_, tw, th, nb, dtype, (sx, sy),
                                      resampling, nodata, warp_opts, fb, k, len(tiles))
                for b in range(1, nb + 1):
                    a = arrs[b - 1] if arrs is not None else np.full((th, tw), fill)
                    if b == 1:
                        n_valid += (int(np.count_nonzero(a != fill)) if nodata is not None
                                    else a.size)
                    if dst.GetRasterBand(b).WriteArray(a, x0, y0) != 0:
                        raise InputError(f"{out}: GDAL write failed ({gdal.GetLastErrorMsg()}).")
                fb.set_progress(100.0 * (k + 1) / len(tiles))
            dst.FlushCache()
        finally:
            dst = None  # closes the output before the rename (or the clean-up on error)
            gdal.Unlink(geoloc)
    return n_valid / float(max(1, int(width) * int(height)))


def _warp_tile(gdal, src, geoloc, s, l_, tw, th, nb, dtype, step, resampling, nodata, warp_opts,
               fb, k, n_tiles):
    ny, nx = s.shape
    gl = gdal.GetDriverByName("GTiff").Create(geoloc, nx, ny, 2, gdal.GDT_Float64)
    gl.GetRasterBand(1).WriteArray(s)
    gl.GetRasterBand(2).WriteArray(l_)
    gl = None
    mem = gdal.GetDriverByName("MEM").Create("", tw, th, nb, dtype)
    for b in range(1, nb + 1):
        if nodata is not None:
            mem.GetRasterBand(b).SetNoDataValue(float(nodata))
        mem.GetRasterBand(b).Fill(0 if nodata is None else float(nodata))
    mem.SetMetadata({
        "X_DATASET": geoloc, "X_BAND": "1", "Y_DATASET": geoloc, "Y_BAND": "2",
        "PIXEL_OFFSET": "0", "LINE_OFFSET": "0", "PIXEL_STEP": str(step[0]),
        "LINE_STEP": str(step[1]), "SRS": 'LOCAL_CS["egsm image pixels"]',
        "GEOREFERENCING_CONVENTION": "TOP_LEFT_CORNER",
    }, "GEOLOCATION")

    def cb(frac, _msg, _data):
        fb.set_progress(100.0 * (k + float(frac)) / n_tiles)
        return 0 if fb.is_cancelled() else 1

    opts = gdal.WarpOptions(
        resampleAlg=resampling, errorThreshold=0.0, warpOptions=warp_opts,
        transformerOptions=["SRC_METHOD=NO_GEOTRANSFORM", "DST_METHOD=GEOLOC_ARRAY"],
        dstNodata=nodata, callback=cb,
    )
    msgs: list[str] = []

    def handler(cls, _no, msg):  # tiles at the footprint edge: expected GDAL chatter
        if cls >= gdal.CE_Failure:
            msgs.append(str(msg))
        _log.debug("GDAL: %s", msg)

    gdal.PushErrorHandler(handler)
    try:
        res = gdal.Warp(mem, src, options=opts)
    finally:
        gdal.PopErrorHandler()
    if fb.is_cancelled():
        raise Cancelled("Cancelled by the user.")
    if res is None:
        raise EgsmError(f"GDAL warp failed: {'; '.join(msgs) or 'unknown error'}")
    arrs = [mem.GetRasterBand(b).ReadAsArray() for b in range(1, nb + 1)]
    mem = None
    return arrs


# ------------------------------------------------------------------------------------------------
# orthorectification
# ------------------------------------------------------------------------------------------------
def _crs(crs: Any) -> pyproj.CRS:
    try:
        return pyproj.CRS.from_user_input(crs)
    except pyproj.exceptions.CRSError as exc:
        raise InputError(f"unknown output CRS {crs!r}: {exc}") from exc


def _height_source(dem: Any, datum: str):
    from ..dem import ConstantHeight, DemHeightSource

    if dem is None:
        raise DEMError("orthorectify: a DEM is needed (a raster path, a height source or a "
                       "constant ellipsoidal height in metres).")
    if isinstance(dem, (int, float)):
        return ConstantHeight(float(dem)), None
    if isinstance(dem, (str, os.PathLike)):
        if not os.path.exists(os.fspath(dem)):
            raise DEMError(f"DEM {dem} does not exist.")
        return DemHeightSource(dem, datum), os.fspath(dem)
    if hasattr(dem, "heights"):
        return dem, getattr(dem, "path", None)
    raise DEMError(f"orthorectify: unusable DEM {dem!r}.")


def _load_rpc(image: str, rpc: Any):
    from ..rpc.model import RPCModel

    if rpc is None:
        model = RPCModel.read(image)
    elif isinstance(rpc, RPCModel):
        model = rpc
    else:
        model = RPCModel.read(rpc)
    if model.width is None or model.height is None:
        from osgeo import gdal

        ds = gdal.OpenEx(image, gdal.OF_RASTER | gdal.OF_READONLY)
        if ds is None:
            raise InputError(f"cannot open the image {image}.")
        model = model.with_size(ds.RasterXSize, ds.RasterYSize)
    return model


def _image_ground(rpc, h: float, n: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Ground (lon, lat) of an n x n image grid (edges included) at height h (RPC + grid)."""
    w, hh = rpc.raster_size()
    s, l_ = np.meshgrid(np.linspace(0, w, n), np.linspace(0, hh, n))
    r = rpc.localize_full(s.ravel(), l_.ravel(), np.full(s.size, h))
    return r.lon, r.lat


def _border(rpc, n: int = 33) -> tuple[np.ndarray, np.ndarray]:
    w, h = rpc.raster_size()
    t = np.linspace(0.0, 1.0, n)
    s = np.concatenate([t * w, np.full(n, w), (1 - t) * w, np.zeros(n)])
    l_ = np.concatenate([np.zeros(n), t * h, np.full(n, h), (1 - t) * h])
    return s, l_


def default_output_grid(
    rpc: Any,
    heights: Any,
    *,
    crs: Any = None,
    resolution: float | tuple[float, float] | None = None,
    bounds: tuple[float, float, float, float] | None = None,
) -> OutputGrid:
    """The ortho grid: CRS (default local UTM), resolution (default the GSD), bounds (default the
    image footprint over the DEM's height range, snapped outward to whole pixels)."""
    from ..geodesy import transformer, utm_epsg_for

    h_lo, h_hi = (float(v) for v in heights.height_range())
    h_mean = float(heights.mean_height())
    w, hh = rpc.raster_size()
    c = rpc.localize_full(np.array([w / 2, w / 2 + 1, w / 2]), np.array([hh / 2, hh / 2,
                                                                       hh / 2 + 1]),
                          np.full(3, h_mean))
    if not np.all(c.converged):
        raise InputError(f"{rpc.source}: cannot localize the image centre at {h_mean:.1f} m.")
    lon_c, lat_c = float(c.lon[0]), float(c.lat[0])
    out_crs = _crs(utm_epsg_for(lon_c, lat_c) if crs is None else crs)
    tr = transformer("EPSG:4326", out_crs)
    if resolution is None:
        if out_crs.is_geographic:
            # the GSD in metres (local UTM), then degrees along longitude / latitude
            lt = transformer("EPSG:4326", utm_epsg_for(lon_c, lat_c))
            ex, ny_ = (np.asarray(v) for v in lt.transform(c.lon, c.lat))
            area = abs((ex[1] - ex[0]) * (ny_[2] - ny_[0]) - (ex[2] - ex[0]) * (ny_[1] - ny_[0]))
            gsd = math.sqrt(area)
            geod = pyproj.Geod(ellps="WGS84")
            _, _, dlon_m = geod.inv(lon_c, lat_c, lon_c + 1e-3, lat_c)
            _, _, dlat_m = geod.inv(lon_c, lat_c, lon_c, lat_c + 1e-3)
            res = (gsd * 1e-3 / dlon_m, gsd * 1e-3 / dlat_m)
        else:
            x, y = (np.asarray(v) for v in tr.transform(c.lon, c.lat))
            area = abs((x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]))
            g = float(f"{math.sqrt(area):.3g}")
            res = (g, g)
    else:
        res = (float(resolution), float(resolution)) if np.isscalar(resolution) else tuple(
            float(v) for v in resolution)  # type: ignore[union-attr]
    if not (res[0] > 0 and res[1] > 0):
        raise InputError(f"resolution {resolution!r} must be positive.")
    if bounds is None:
        s, l_ = _border(rpc)
        xs, ys = [], []
        for hv in (h_lo, h_hi):
            r = rpc.localize_full(s, l_, np.full(s.size, hv))
            x, y = tr.transform(r.lon[r.converged], r.lat[r.converged])
            xs.append(np.asarray(x))
            ys.append(np.asarray(y))
        x, y = np.concatenate(xs), np.concatenate(ys)
        if x.size == 0:
            raise InputError(f"{rpc.source}: cannot localize the image border.")
        xmin = math.floor(x.min() / res[0]) * res[0]
        xmax = math.ceil(x.max() / res[0]) * res[0]
        ymin = math.floor(y.min() / res[1]) * res[1]
        ymax = math.ceil(y.max() / res[1]) * res[1]
    else:
        xmin, ymin, xmax, ymax = (float(v) for v in bounds)
        if not (xmax > xmin and ymax > ymin):
            raise InputError(f"bounds {bounds!r} must be (xmin, ymin, xmax, ymax).")
    nx = max(1, int(round((xmax - xmin) / res[0])))
    ny = max(1, int(round((ymax - ymin) / res[1])))
    if nx * ny > 2_000_000_000:
        raise InputError(f"output of {nx} x {ny} pixels is too large; check resolution/bounds.")
    return OutputGrid(out_crs.to_wkt(), (xmin, res[0], 0.0, ymax, 0.0, -res[1]), nx, ny,
                      out_crs.to_epsg())


def ortho_map(rpc: Any, heights: Any, grid: OutputGrid) -> MapFn:
    """Output pixel (col, row) -> image (sample, line) through the output CRS, the DEM and the
    RPC (+ its correction grid). NaN where the DEM has no height."""
    from ..geodesy import transformer

    g = grid.geotransform
    tr = transformer(grid.crs_wkt, "EPSG:4326")

    def fn(col: np.ndarray, row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = g[0] + col * g[1] + row * g[2]
        y = g[3] + col * g[4] + row * g[5]
        lon, lat = (np.asarray(v, float) for v in tr.transform(x, y))
        h = np.asarray(heights.heights(lon, lat), float)
        s, l_ = rpc.project(lon, lat, h)
        return np.asarray(s, float), np.asarray(l_, float)

    return fn


def orthorectify(
    image: str | os.PathLike,
    out_path: str | os.PathLike,
    *,
    rpc: Any = None,
    grid: Any = None,
    dem: Any,
    dem_datum: str = "ellipsoid",
    crs: Any = None,
    resolution: float | tuple[float, float] | None = None,
    bounds: tuple[float, float, float, float] | None = None,
    resampling: str = "bilinear",
    nodata: float | None = 0,
    map_step: int | None = None,
    map_tolerance_px: float = 0.01,
    correction_grid: Any = None,
    feedback: Feedback | None = None,
) -> OrthoResult:
    """Orthorectify ``image`` onto a map grid with one GDAL resampling (module docstring).

    Args:
        image: the level-1 raster (any GDAL format).
        out_path: output GeoTIFF.
        rpc: refined RPC (an :class:`~egsm.core.rpc.model.RPCModel` or a file GDAL/egsm reads);
            default the image's own RPC.
        grid: correction grid (path or :class:`~egsm.core.regen.grid.CorrectionGrid`); default
            the one attached to ``rpc``, if any.
        dem: DEM raster path (or a height source, or a constant ellipsoidal height in m).
        dem_datum: vertical datum of the DEM: ``"ellipsoid"``, ``"egm96"`` or ``"egm2008"``.
        crs: output CRS (EPSG code, "EPSG:...", WKT, pyproj CRS); default the local UTM zone.
        resolution: output pixel size in CRS units (one value or (x, y)); default the image GSD.
        bounds: (xmin, ymin, xmax, ymax) in the output CRS; default the footprint (whole pixels).
        resampling: "near", "bilinear", "cubic", "cubicspline" or "lanczos".
        nodata: output nodata value (outside the footprint / DEM).
        map_step: node spacing (output px) of the inverse map; default automatic.
        map_tolerance_px: max interpolation error (image px) allowed for the automatic step.
        correction_grid: alias of ``grid`` (the issue's facade name).
        feedback: progress (0..100) and cancel.

    Returns:
        :class:`OrthoResult`.

    Raises:
        DEMError: no DEM, unreadable, no CRS, does not cover the image; InputError: bad image,
        RPC, grid or arguments; Cancelled.
    """
    from ..regen.grid import grid_from_any

    fb = ensure_feedback(feedback)
    t0 = time.perf_counter()
    image = os.fspath(image)
    if not os.path.exists(image):
        raise InputError(f"image {image} does not exist.")
    _gdal_resampling(resampling)
    model = _load_rpc(image, rpc)
    if grid is None:
        grid = correction_grid
    cg = grid_from_any(grid)
    grid_name = os.fspath(grid) if isinstance(grid, (str, os.PathLike)) else None
    if cg is not None:
        w, h = model.raster_size()
        if cg.width is not None and cg.height is not None and (cg.width, cg.height) != (w, h):
            raise InputError(
                f"correction grid {grid_name or cg.image_id} belongs to a {cg.width} x "
                f"{cg.height} px image, not to {image} ({w} x {h} px)."
            )
        model = model.with_correction_grid(cg)
    heights, dem_name = _height_source(dem, dem_datum)
    timings = {"setup": time.perf_counter() - t0}

    # DEM coverage of the footprint
    lon, lat = _image_ground(model, float(heights.mean_height()), n=17)
    cover = np.isfinite(np.asarray(heights.heights(lon, lat), float)) & np.isfinite(lon)
    coverage = float(cover.mean()) if cover.size else 0.0
    if coverage == 0.0:
        b = getattr(heights, "bounds_lonlat", lambda: None)()
        raise DEMError(
            f"DEM {dem_name or heights} does not cover the image {image}: the image spans lon "
            f"{np.nanmin(lon):.4f}..{np.nanmax(lon):.4f}, lat {np.nanmin(lat):.4f}.."
            f"{np.nanmax(lat):.4f}" + (f"; the DEM covers lon {b[0]:.4f}..{b[2]:.4f}, lat "
                                       f"{b[1]:.4f}..{b[3]:.4f}" if b else "")
            + ". Give a DEM of the image's area."
        )
    if coverage < 1.0:
        fb.warning(f"DEM {dem_name}: covers {100 * coverage:.0f} % of the image footprint; the "
                   "rest of the ortho is nodata.")

    out_grid = default_output_grid(model, heights, crs=crs, resolution=resolution, bounds=bounds)
    fn = ortho_map(model, heights, out_grid)
    # probe windows around image points of the footprint
    from ..geodesy import transformer

    g = out_grid.geotransform
    plon, plat = _image_ground(model, float(heights.mean_height()), n=5)
    ok = np.isfinite(plon)
    px, py = (np.asarray(v) for v in transformer("EPSG:4326", out_grid.crs_wkt).transform(
        plon[ok], plat[ok]))
    cols, rows = (px - g[0]) / g[1], (py - g[3]) / g[5]
    sel = [(float(c), float(r)) for c, r in zip(cols, rows, strict=True)]
    sel = sel[::3] or sel
    if map_step is None:
        step, err = choose_map_step(fn, sel, out_grid.width, out_grid.height, map_tolerance_px)
    else:
        step = int(map_step)
        if step not in MAP_STEPS:
            raise InputError(f"map_step {map_step} must be one of {MAP_STEPS}.")
        _, err = choose_map_step(fn, sel, out_grid.width, out_grid.height, math.inf, (step,))
    timings["map_step"] = time.perf_counter() - t0 - timings["setup"]
    fb.info(f"ortho grid {out_grid.width} x {out_grid.height} px, resolution "
            f"{out_grid.resolution[0]:.6g} x {out_grid.resolution[1]:.6g}, EPSG:{out_grid.epsg}; "
            f"inverse map every {step} px (max interpolation error {err:.2e} px)")
    # GSD ratio: keep GDAL's anti-aliasing only for clearly coarser outputs
    gsd_ratio = _gsd_ratio(fn, sel)
    t1 = time.perf_counter()
    valid = warp_by_inverse_map(
        image, out_path, out_grid, out_grid.width, out_grid.height, fn, step=step,
        resampling=resampling, nodata=nodata, kernel_scale_one=gsd_ratio < 1.1,
        feedback=fb.scaled(5, 100),
    )
    timings["warp"] = time.perf_counter() - t1
    timings["total"] = time.perf_counter() - t0
    return OrthoResult(
        path=os.fspath(out_path), grid=out_grid, grid_applied=cg is not None, map_step_px=step,
        map_error_px=err, valid_fraction=valid, resampling=resampling, nodata=nodata,
        dem=dem_name, dem_datum=dem_datum if dem_name else None, dem_coverage=coverage,
        rpc_source=model.source, correction_grid=grid_name, timings_s=timings,
    )


def _gsd_ratio(fn: MapFn, centres: list[tuple[float, float]]) -> float:
    """Image pixels per output pixel (sqrt of the Jacobian determinant) at the probe centres."""
    best = 0.0
    for cx, cy in centres:
        x = np.array([cx, cx + 1.0, cx])
        y = np.array([cy, cy, cy + 1.0])
        s, l_ = fn(x, y)
        det = abs((s[1] - s[0]) * (l_[2] - l_[0]) - (s[2] - s[0]) * (l_[1] - l_[0]))
        if np.isfinite(det):
            best = max(best, math.sqrt(det))
    return best if best > 0 else 1.0
