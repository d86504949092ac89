"""Height sources: a DEM raster with a declared vertical datum, or a constant height.

Every height source answers ``heights(lon, lat)`` with WGS84 **ellipsoidal** heights in metres
(EPSG:4979) at WGS84 longitudes/latitudes in degrees, NaN where it does not know the height.

Vertical datum
    A DEM stores either ellipsoidal heights (``datum="ellipsoid"``) or orthometric heights above a
    geoid: ``"egm96"`` (EPSG:5773; e.g. SRTM) or ``"egm2008"`` (EPSG:3855; e.g. Copernicus GLO-30).
    The user declares it; the file's own vertical CRS, when present, is only checked against the
    declaration (a mismatch gives an :class:`~egsm.core.errors.EgsmWarning`). Geoid heights are
    converted once, when the DEM is opened: ``h = H + N`` with ``N`` the geoid undulation
    (:func:`geoid_undulation`) computed by PROJ from its grids (``egm96_15.gtx`` of the Debian
    package ``proj-data``, or ``us_nga_egm96_15.tif``; ``us_nga_egm08_25.tif`` for EGM2008, which
    Debian does not package). A missing grid raises :class:`~egsm.core.errors.DEMError`: heights are
    never silently left un-converted (PROJ itself would fall back to a "ballpark" no-op). ``N`` is
    evaluated at the DEM nodes and interpolated with the heights; against PROJ at the query point
    this differs by less than (pixel size) x (slope change of PROJ's bilinear geoid across a grid
    line) / 4, about 0.2 mm measured for a 111 m DEM; it scales with the pixel size.

Interpolation
    Bilinear on the DEM's own grid, values at pixel centres (GDAL's pixel-is-area geotransform;
    GDAL already turns pixel-is-point GeoTIFFs into that convention). A point inside the raster
    footprint but in its outer half-pixel rim takes the value extrapolated as constant from the
    nearest centres; outside the footprint the height is NaN, and so it is when any grid node
    with a non-zero bilinear weight is nodata (or masked). The DEM may use any horizontal CRS:
    queries are transformed into it with pyproj; geographic DEMs are wrapped in longitude
    (antimeridian).

Memory
    The DEM is read once into memory as float64 (8 bytes per cell): by default at most
    :data:`DEFAULT_MAX_CELLS` cells (100 M cells, 800 MB, e.g. a 10000 x 10000 window); crop larger
    DEMs to the scene first (``gdal_translate -projwin`` / ``gdalwarp -te``). A geoid datum costs
    one PROJ evaluation per valid cell at opening (about 3 M cells/s).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import threading
import warnings
from collections.abc import Iterator
from typing import Protocol, runtime_checkable

import numpy as np
import pyproj
from osgeo import gdal, gdal_array, osr
from pyproj.transformer import TransformerGroup

from .errors import DEMError, EgsmWarning
from .fileio import atomic_output
from .geodesy import transformer

__all__ = [
    "DATUMS",
    "DEFAULT_MAX_CELLS",
    "ConstantHeight",
    "DemHeightSource",
    "HeightSource",
    "geoid_undulation",
    "write_dem_geotiff",
]

_log = logging.getLogger(__name__)

#: Vertical datums a DEM may declare.
DATUMS = ("ellipsoid", "egm96", "egm2008")

#: Accepted spellings of the datums (lower case) -> canonical name.
_DATUM_ALIASES = {
    "ellipsoid": "ellipsoid",
    "ellipsoidal": "ellipsoid",
    "wgs84": "ellipsoid",
    "egm96": "egm96",
    "egm2008": "egm2008",
    "egm08": "egm2008",
}

#: Geoid models: EPSG code of the vertical CRS, human name, PROJ grid file names.
_GEOIDS: dict[str, tuple[int, str, tuple[str, ...]]] = {
    "egm96": (5773, "EGM96", ("us_nga_egm96_15.tif", "egm96_15.gtx")),
    "egm2008": (3855, "EGM2008", ("us_nga_egm08_25.tif", "egm08_25.gtx")),
}

#: Sanity window for the undulation at lon 0, lat 0 (Gulf of Guinea): EGM96 gives +17.16 m,
#: EGM2008 +17.2 m. A PROJ "ballpark" (no grid) operation returns 0 there.
_N_AT_ORIGIN_RANGE = (15.0, 19.5)

#: Default limit on the number of DEM cells read into memory (float64: 800 MB).
DEFAULT_MAX_CELLS = 100_000_000

#: Vertical units GDAL may report (lower case) -> metres per unit.
_UNIT_TO_M = {
    "": 1.0,
    "m": 1.0,
    "metre": 1.0,
    "meter": 1.0,
    "metres": 1.0,
    "meters": 1.0,
    "ft": 0.3048,
    "foot": 0.3048,
    "feet": 0.3048,
    "us-ft": 1200.0 / 3937.0,
    "us survey foot": 1200.0 / 3937.0,
}

#: Bilinear weights below this are ignored next to nodata (a point on a node or an edge).
_W_EPS = 1e-9

#: WGS84 2D geographic (lon, lat order through :func:`egsm.core.geodesy.transformer`).
_WGS84 = "EPSG:4326"


@runtime_checkable
class HeightSource(Protocol):
    """What the sensor models need from a height source (a DEM or a constant)."""

    def heights(self, lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
        """WGS84 ellipsoidal heights (m) at WGS84 lon/lat (deg); NaN where unknown."""
        ...

    def bounds_lonlat(self) -> tuple[float, float, float, float]:
        """(min_lon, min_lat, max_lon, max_lat) in degrees."""
        ...

    def covers(self, lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
        """Boolean mask: True where :meth:`heights` is finite."""
        ...

    def height_range(self) -> tuple[float, float]:
        """(min, max) ellipsoidal height, metres."""
        ...

    def mean_height(self) -> float:
        """Mean ellipsoidal height, metres."""
        ...


# --------------------------------------------------------------------------------------------
# GDAL helpers
# --------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _gdal_quiet() -> Iterator[None]:
    """Silence GDAL's stderr messages (keep them for our errors); never touches UseExceptions."""
    gdal.PushErrorHandler("CPLQuietErrorHandler")
    gdal.ErrorReset()
    try:
        yield
    finally:
        gdal.PopErrorHandler()


def _gdal_msg() -> str:
    msg = gdal.GetLastErrorMsg()
    return f": {msg}" if msg else ""


# --------------------------------------------------------------------------------------------
# Geoid undulation
# --------------------------------------------------------------------------------------------

_local = threading.local()


def _canonical_datum(datum: str, what: str) -> str:
    key = str(datum).strip().lower()
    if key not in _DATUM_ALIASES:
        raise DEMError(
            f"{what}: unknown vertical datum {datum!r}; use one of {', '.join(DATUMS)} "
            "(the height reference of the DEM values: WGS84 ellipsoid or a geoid model)"
        )
    return _DATUM_ALIASES[key]


def _missing_grid_message(model: str, group: TransformerGroup | None) -> str:
    code, name, files = _GEOIDS[model]
    urls = []
    if group is not None:
        for op in group.unavailable_operations:
            for g in op.grids:
                if g.url and g.url not in urls:
                    urls.append(g.url)
    dirs = [pyproj.datadir.get_data_dir(), pyproj.datadir.get_user_data_dir()]
    where = " or ".join(d for d in dirs if d)
    msg = (
        f"the {name} geoid grid is not available to PROJ (looked for {' / '.join(files)} in "
        f"{where}; EPSG:4326+{code} -> EPSG:4979 would otherwise be a silent no-op). "
    )
    if model == "egm96":
        msg += (
            "Fix: install the Debian package proj-data (apt-get install proj-data), which ships "
            "egm96_15.gtx in /usr/share/proj"
        )
    else:
        msg += (
            "Debian does not package the EGM2008 grid. Fix: put us_nga_egm08_25.tif in "
            f"{pyproj.datadir.get_user_data_dir()} (e.g. `projsync --file us_nga_egm08_25.tif "
            "--user-writable-directory`, package proj-bin), or enable PROJ's network access "
            "(PROJ_NETWORK=ON)"
        )
    if urls:
        msg += f"; the grid is published at {', '.join(urls)}"
    return msg


def _geoid_transformer(model: str) -> pyproj.Transformer:
    """Validated PROJ transformer (lon, lat, H above geoid) -> (lon, lat, h ellipsoidal), cached."""
    cache: dict[str, pyproj.Transformer] | None = getattr(_local, "geoid", None)
    if cache is None:
        cache = {}
        _local.geoid = cache
    tr = cache.get(model)
    if tr is not None:
        return tr
    code, name, _files = _GEOIDS[model]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "Best transformation is not available": handled below
            group = TransformerGroup(f"EPSG:4326+{code}", "EPSG:4979", always_xy=True)
    except pyproj.exceptions.ProjError as exc:  # CRSError derives from ProjError
        raise DEMError(
            f"PROJ cannot build the {name} height transformation ({exc}); its database (proj.db) "
            f"may be missing from {pyproj.datadir.get_data_dir()!r}: install the Debian package "
            "proj-data (it ships proj.db and egm96_15.gtx)"
        ) from exc
    usable = [t for t in group.transformers if "ballpark" not in t.description.lower()]
    if not group.best_available or not usable:
        raise DEMError(_missing_grid_message(model, group))
    tr = usable[0]
    n0 = tr.transform(0.0, 0.0, 0.0)[2]
    lo, hi = _N_AT_ORIGIN_RANGE
    if not (math.isfinite(n0) and lo <= n0 <= hi):
        raise DEMError(
            f"{_missing_grid_message(model, group)} (PROJ's {name} undulation at lon 0, lat 0 is "
            f"{n0!r} m, expected about +17 m)"
        )
    cache[model] = tr
    return tr


def geoid_undulation(
    lon: np.ndarray | float, lat: np.ndarray | float, model: str
) -> np.ndarray:
    """Geoid undulation ``N`` (metres) of a geoid model at WGS84 points.

    ``h_ellipsoid = H_geoid + N``; e.g. EGM96 gives N = +17.16 m at lon 0, lat 0.

    Args:
        lon: WGS84 longitude, degrees.
        lat: WGS84 latitude, degrees.
        model: ``"egm96"`` or ``"egm2008"``.

    Returns:
        float64 array of the broadcast shape (NaN for NaN input).

    Raises:
        DEMError: unknown model, or its PROJ grid is not installed (the message says which package).
    """
    key = _canonical_datum(model, "geoid_undulation(model)")
    if key == "ellipsoid":
        raise DEMError("geoid_undulation(model): 'ellipsoid' is no geoid; use egm96 or egm2008")
    lon_a, lat_a = np.broadcast_arrays(
        np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)
    )
    tr = _geoid_transformer(key)
    flat_lon = np.ascontiguousarray(lon_a).ravel()
    flat_lat = np.ascontiguousarray(lat_a).ravel()
    _, _, n = tr.transform(flat_lon, flat_lat, np.zeros_like(flat_lon), errcheck=False)
    n = np.asarray(n, dtype=np.float64)
    n[~np.isfinite(n)] = np.nan
    return n.reshape(lon_a.shape)


# --------------------------------------------------------------------------------------------
# Height sources
# --------------------------------------------------------------------------------------------


def _is_wgs84_geographic(crs: pyproj.CRS) -> bool:
    try:
        return bool(crs.equals(pyproj.CRS.from_epsg(4326), ignore_axis_order=True))
    except pyproj.exceptions.CRSError:  # pragma: no cover - defensive
        return False


class DemHeightSource:
    """A DEM raster as a source of WGS84 ellipsoidal heights (bilinear, vertical datum converted).

    Args:
        path: any raster GDAL can open (GeoTIFF, VRT, ...), single band of heights.
        datum: vertical datum of the DEM values, declared by the user: ``"ellipsoid"`` (WGS84
            ellipsoidal heights), ``"egm96"`` or ``"egm2008"`` (orthometric heights).
        band: 1-based band index of the heights.
        max_cells: refuse DEMs with more cells than this (memory: 8 bytes per cell).

    Raises:
        DEMError: unreadable file, no CRS or georeferencing, unknown datum or unit, too large, no
            valid height, or a geoid grid not installed. Messages name the file and the fix.

    Attributes:
        path: the file name; ``datum``: canonical datum; ``crs``: horizontal ``pyproj.CRS``;
        ``width``, ``height``: raster size (pixels); ``geotransform``: GDAL geotransform of the
        DEM CRS (pixel-is-area).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        datum: str,
        *,
        band: int = 1,
        max_cells: int = DEFAULT_MAX_CELLS,
    ) -> None:
        self.path = os.fspath(path)
        self.datum = _canonical_datum(datum, f"DEM {self.path}")
        with _gdal_quiet():
            try:
                ds = gdal.Open(self.path, gdal.GA_ReadOnly)
            except RuntimeError as exc:  # if someone enabled GDAL exceptions
                raise DEMError(f"cannot open DEM {self.path}: {exc}") from exc
            if ds is None:
                raise DEMError(
                    f"cannot open DEM {self.path}{_gdal_msg()} (check the path and that GDAL "
                    "can read the format)"
                )
            self._read(ds, band, max_cells)
            ds = None

    # -- opening --------------------------------------------------------------------------------

    def _read(self, ds: gdal.Dataset, band_index: int, max_cells: int) -> None:
        path = self.path
        if not 1 <= band_index <= ds.RasterCount:
            raise DEMError(f"DEM {path}: band {band_index} does not exist ({ds.RasterCount} bands)")
        gt = ds.GetGeoTransform(can_return_null=True)
        if gt is None:
            raise DEMError(
                f"DEM {path} has no georeferencing (geotransform); georeference it, e.g. "
                f"`gdalwarp -t_srs EPSG:4326 {path} dem_georef.tif` if it has GCPs"
            )
        srs = ds.GetSpatialRef()
        if srs is None:
            raise DEMError(
                f"DEM {path} has no coordinate reference system (CRS); assign the right one, e.g. "
                f"`gdal_translate -a_srs EPSG:4326 {path} dem_with_crs.tif` (or the EPSG code of "
                "its UTM zone), then use the new file"
            )
        try:
            crs = pyproj.CRS.from_wkt(srs.ExportToWkt(["FORMAT=WKT2_2018"]))
        except pyproj.exceptions.CRSError as exc:
            raise DEMError(
                f"DEM {path}: PROJ cannot read its CRS ({exc}); reassign it with "
                f"`gdal_translate -a_srs EPSG:<code> {path} dem_fixed.tif`"
            ) from exc
        self._check_vertical(crs)
        if crs.is_compound:
            crs = crs.sub_crs_list[0]
        if len(crs.axis_info) > 2:
            crs = crs.to_2d()
        self.crs: pyproj.CRS = crs
        self._crs_wkt = crs.to_wkt()
        self.width: int = ds.RasterXSize
        self.height: int = ds.RasterYSize
        ncell = self.width * self.height
        if ncell > max_cells:
            raise DEMError(
                f"DEM {path} has {self.width} x {self.height} = {ncell} cells, more than the "
                f"{max_cells} read into memory; crop it to the scene first (e.g. `gdal_translate "
                f"-projwin ulx uly lrx lry {path} dem_crop.tif`) or pass a larger max_cells"
            )
        self.geotransform: tuple[float, ...] = tuple(float(v) for v in gt)
        inv = gdal.InvGeoTransform(gt)
        if inv is None:
            raise DEMError(f"DEM {path}: degenerate geotransform {gt} (zero pixel size)")
        self._inv_gt = tuple(float(v) for v in inv)

        band = ds.GetRasterBand(band_index)
        data = band.ReadAsArray(buf_type=gdal.GDT_Float64)
        if data is None:
            raise DEMError(f"cannot read the heights of DEM {path}{_gdal_msg()}")
        data = np.array(data, dtype=np.float64)  # own, writable copy
        mask_flags = band.GetMaskFlags()
        if not mask_flags & gdal.GMF_ALL_VALID:
            mask = band.GetMaskBand().ReadAsArray()
            if mask is None:
                raise DEMError(f"cannot read the nodata mask of DEM {path}{_gdal_msg()}")
            data[mask == 0] = np.nan
        nodata = band.GetNoDataValue()
        self.nodata: float | None = None if nodata is None else float(nodata)
        if self.nodata is not None and math.isfinite(self.nodata):
            data[data == self.nodata] = np.nan
        data[~np.isfinite(data)] = np.nan
        unit = (band.GetUnitType() or "").strip().lower()
        if unit not in _UNIT_TO_M:
            raise DEMError(
                f"DEM {path}: unknown vertical unit {band.GetUnitType()!r}; convert the heights "
                "to metres (e.g. gdal_calc.py) or clear the unit if they already are"
            )
        scale = band.GetScale()
        offset = band.GetOffset()
        scale = 1.0 if scale is None else float(scale)
        offset = 0.0 if offset is None else float(offset)
        factor = _UNIT_TO_M[unit]
        if scale != 1.0 or offset != 0.0 or factor != 1.0:
            data = (data * scale + offset) * factor
        valid = np.isfinite(data)
        if not valid.any():
            raise DEMError(f"DEM {path} contains no valid height (all nodata/masked)")

        self._identity = _is_wgs84_geographic(crs)
        self._geographic = bool(crs.is_geographic)
        xs, ys = self._corner_xy()
        self._x_min = float(min(xs))  # for the longitude wrap of geographic DEMs

        if self.datum != "ellipsoid":
            data = self._add_undulation(data, valid)
        self._valid_fraction = float(valid.mean())
        self._hmin = float(np.nanmin(data))
        self._hmax = float(np.nanmax(data))
        self._hmean = float(np.nanmean(data))
        # bilinear needs >= 2 nodes per axis: duplicate a single row/column (exact: weight 0)
        if data.shape[0] == 1:
            data = np.vstack([data, data])
        if data.shape[1] == 1:
            data = np.hstack([data, data])
        self._ny, self._nx = data.shape
        self._grid = np.ascontiguousarray(data).ravel()

    def _check_vertical(self, crs: pyproj.CRS) -> None:
        """Warn when the file's own vertical CRS contradicts the declared datum."""
        vert = None
        if crs.is_compound and len(crs.sub_crs_list) > 1:
            vert = crs.sub_crs_list[1]
        if vert is None:
            if crs.is_geographic and len(crs.axis_info) == 3 and self.datum != "ellipsoid":
                warnings.warn(
                    f"DEM {self.path}: its CRS {crs.name} is 3D geographic (ellipsoidal heights) "
                    f"but datum={self.datum!r} was given; the declared datum is used",
                    EgsmWarning,
                    stacklevel=4,
                )
            return
        code = vert.to_epsg()
        implied = {5773: "egm96", 3855: "egm2008"}.get(code or -1)
        if implied is not None and implied != self.datum:
            warnings.warn(
                f"DEM {self.path}: its CRS declares vertical datum {vert.name} (EPSG:{code}) but "
                f"datum={self.datum!r} was given; the declared datum is used",
                EgsmWarning,
                stacklevel=4,
            )

    def _corner_xy(self) -> tuple[list[float], list[float]]:
        """The four footprint corners in the DEM CRS."""
        g = self.geotransform
        xs, ys = [], []
        for c, r in ((0, 0), (self.width, 0), (0, self.height), (self.width, self.height)):
            xs.append(g[0] + c * g[1] + r * g[2])
            ys.append(g[3] + c * g[4] + r * g[5])
        return xs, ys

    def _add_undulation(self, data: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """Orthometric -> ellipsoidal heights at the grid nodes (pixel centres)."""
        g = self.geotransform
        rows, cols = np.nonzero(valid)
        out = data.copy()
        step = 2_000_000
        for i in range(0, rows.size, step):
            r = rows[i : i + step] + 0.5
            c = cols[i : i + step] + 0.5
            x = g[0] + c * g[1] + r * g[2]
            y = g[3] + c * g[4] + r * g[5]
            lon, lat = self._xy_to_lonlat(x, y)
            n = geoid_undulation(lon, lat, self.datum)
            bad = ~np.isfinite(n)
            if bad.any():
                raise DEMError(
                    f"DEM {self.path}: the {self.datum} undulation is undefined at "
                    f"{int(bad.sum())} grid nodes (e.g. lon {lon[bad][0]:.6f}, lat "
                    f"{lat[bad][0]:.6f}); check the DEM's CRS"
                )
            out[rows[i : i + step], cols[i : i + step]] += n
        return out

    # -- coordinates ----------------------------------------------------------------------------

    def _xy_to_lonlat(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._identity:
            return x, y
        lon, lat = transformer(self._crs_wkt, _WGS84).transform(x, y, errcheck=False)
        return np.asarray(lon), np.asarray(lat)

    def _lonlat_to_xy(self, lon: np.ndarray, lat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._identity:
            x, y = lon, lat
        else:
            x, y = transformer(_WGS84, self._crs_wkt).transform(lon, lat, errcheck=False)
            x = np.asarray(x, dtype=np.float64)
            y = np.asarray(y, dtype=np.float64)
        if self._geographic:  # wrap longitudes into [x_min, x_min + 360)
            x = self._x_min + np.mod(x - self._x_min, 360.0)
        return x, y

    def pixel_coords(
        self, lon: np.ndarray | float, lat: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """GDAL pixel coordinates ``(col, row)`` in the DEM of WGS84 points (corner origin)."""
        lon_a, lat_a = np.broadcast_arrays(
            np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)
        )
        x, y = self._lonlat_to_xy(lon_a.ravel(), lat_a.ravel())
        ig = self._inv_gt
        col = ig[0] + ig[1] * x + ig[2] * y
        row = ig[3] + ig[4] * x + ig[5] * y
        return col.reshape(lon_a.shape), row.reshape(lon_a.shape)

    # -- queries --------------------------------------------------------------------------------

    def heights(self, lon: np.ndarray | float, lat: np.ndarray | float) -> np.ndarray:
        """WGS84 ellipsoidal heights (m) at WGS84 ``lon``, ``lat`` (deg), bilinear; NaN outside.

        Output shape = broadcast shape of the inputs.
        """
        col, row = self.pixel_coords(lon, lat)
        shape = col.shape
        col = col.ravel()
        row = row.ravel()
        inside = (col >= 0.0) & (col <= self.width) & (row >= 0.0) & (row <= self.height)
        nx, ny = self._nx, self._ny
        # continuous node index (node i at pixel centre i + 0.5), clamped to the node hull
        c = np.where(inside, col, 0.5) - 0.5
        r = np.where(inside, row, 0.5) - 0.5
        np.clip(c, 0.0, self.width - 1.0, out=c)
        np.clip(r, 0.0, self.height - 1.0, out=r)
        c0 = np.minimum(c.astype(np.intp), nx - 2)
        r0 = np.minimum(r.astype(np.intp), ny - 2)
        fc = c - c0
        fr = r - r0
        idx = r0 * nx + c0
        g = self._grid
        v00 = g[idx]
        v01 = g[idx + 1]
        v10 = g[idx + nx]
        v11 = g[idx + nx + 1]
        gc = 1.0 - fc
        gr = 1.0 - fr
        out = (v00 * gc + v01 * fc) * gr + (v10 * gc + v11 * fc) * fr
        # a nodata node only matters where its weight is non-zero (> _W_EPS, so that points on
        # a node or an edge next to nodata keep their value): redo the few NaN results
        redo = np.flatnonzero(np.isnan(out) & inside)
        if redo.size:
            fc_, fr_, gc_, gr_ = fc[redo], fr[redo], gc[redo], gr[redo]
            acc = np.zeros(redo.size)
            wsum = np.zeros(redo.size)
            bad = np.zeros(redo.size, dtype=bool)
            for w, v in (
                (gc_ * gr_, v00[redo]),
                (fc_ * gr_, v01[redo]),
                (gc_ * fr_, v10[redo]),
                (fc_ * fr_, v11[redo]),
            ):
                use = w > _W_EPS
                nan = np.isnan(v)
                bad |= use & nan
                ok = use & ~nan
                acc += np.where(ok, w * np.where(nan, 0.0, v), 0.0)
                wsum += np.where(ok, w, 0.0)
            with np.errstate(invalid="ignore", divide="ignore"):
                out[redo] = np.where(bad, np.nan, acc / wsum)
        out[~inside] = np.nan
        return out.reshape(shape)

    def covers(self, lon: np.ndarray | float, lat: np.ndarray | float) -> np.ndarray:
        """Boolean mask, True where :meth:`heights` is finite (inside the DEM, not nodata)."""
        return np.isfinite(self.heights(lon, lat))

    def bounds_lonlat(self) -> tuple[float, float, float, float]:
        """``(min_lon, min_lat, max_lon, max_lat)`` (deg) of the raster footprint.

        ``min_lon <= max_lon`` always; for a DEM across the antimeridian ``max_lon`` exceeds 180.
        """
        xs, ys = self._corner_xy()
        if self._identity:
            return (min(xs), min(ys), max(xs), max(ys))
        tr = transformer(self._crs_wkt, _WGS84)
        left, bottom, right, top = tr.transform_bounds(
            min(xs), min(ys), max(xs), max(ys), densify_pts=51
        )
        if right < left:  # crosses the antimeridian
            right += 360.0
        return (float(left), float(bottom), float(right), float(top))

    def height_range(self) -> tuple[float, float]:
        """(min, max) WGS84 ellipsoidal height of the valid DEM nodes, metres."""
        return (self._hmin, self._hmax)

    def mean_height(self) -> float:
        """Mean WGS84 ellipsoidal height of the valid DEM nodes, metres."""
        return self._hmean

    @property
    def valid_fraction(self) -> float:
        """Fraction of DEM cells holding a valid height (0..1)."""
        return self._valid_fraction

    def __repr__(self) -> str:
        return (
            f"DemHeightSource({self.path!r}, datum={self.datum!r}, {self.width}x{self.height}, "
            f"h=[{self._hmin:.1f}, {self._hmax:.1f}] m)"
        )


class ConstantHeight:
    """A constant WGS84 ellipsoidal height everywhere (the "no DEM" height source).

    Args:
        h: ellipsoidal height, metres (finite).
    """

    datum = "ellipsoid"

    def __init__(self, h: float) -> None:
        h = float(h)
        if not math.isfinite(h):
            raise DEMError(f"ConstantHeight: height must be finite, got {h!r} m")
        self.h = h

    def heights(self, lon: np.ndarray | float, lat: np.ndarray | float) -> np.ndarray:
        """``h`` (m) broadcast to the shape of ``lon``, ``lat``; NaN where an input is NaN."""
        lon_a, lat_a = np.broadcast_arrays(
            np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)
        )
        out = np.full(lon_a.shape, self.h)
        out[~(np.isfinite(lon_a) & np.isfinite(lat_a))] = np.nan
        return out

    def covers(self, lon: np.ndarray | float, lat: np.ndarray | float) -> np.ndarray:
        """True wherever the inputs are finite."""
        return np.isfinite(self.heights(lon, lat))

    def bounds_lonlat(self) -> tuple[float, float, float, float]:
        """The whole world: (-180, -90, 180, 90)."""
        return (-180.0, -90.0, 180.0, 90.0)

    def height_range(self) -> tuple[float, float]:
        """(h, h), metres."""
        return (self.h, self.h)

    def mean_height(self) -> float:
        """h, metres."""
        return self.h

    def __repr__(self) -> str:
        return f"ConstantHeight({self.h!r})"


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def write_dem_geotiff(
    path: str | os.PathLike[str],
    array: np.ndarray,
    geotransform: tuple[float, float, float, float, float, float] | list[float],
    epsg: int | str | None,
    nodata: float | None = None,
) -> str:
    """Write a single-band DEM GeoTIFF atomically (temp file in the same folder, then rename).

    Args:
        path: output file name (.tif).
        array: 2-D heights (rows = lines), metres; its dtype is kept (float32/float64/int16...).
        geotransform: GDAL geotransform (pixel-is-area: origin = corner of the top-left pixel).
        epsg: CRS as an EPSG code, a string GDAL understands ("EPSG:32633+5773", WKT), or ``None``
            to write no CRS at all (for tests of the error path).
        nodata: nodata value, or ``None``.

    Returns:
        The path written.

    Raises:
        DEMError: bad array/CRS or GDAL failure (the temp file is removed).
    """
    path = os.fspath(path)
    arr = np.asarray(array)
    if arr.ndim != 2 or arr.size == 0:
        raise DEMError(
            f"write_dem_geotiff({path}): array must be 2-D and non-empty, got {arr.shape}"
        )
    try:
        gdal_type = gdal_array.NumericTypeCodeToGDALTypeCode(arr.dtype)
    except TypeError:
        gdal_type = None
    if gdal_type is None:
        raise DEMError(f"write_dem_geotiff({path}): unsupported dtype {arr.dtype}")
    wkt = None
    if epsg is not None:
        srs = osr.SpatialReference()
        err = srs.ImportFromEPSG(epsg) if isinstance(epsg, int) else srs.SetFromUserInput(epsg)
        if err != 0:
            raise DEMError(f"write_dem_geotiff({path}): unknown CRS {epsg!r}")
        wkt = srs.ExportToWkt()
    with atomic_output(path) as tmp, _gdal_quiet():
        drv = gdal.GetDriverByName("GTiff")
        ds = drv.Create(
            tmp, arr.shape[1], arr.shape[0], 1, gdal_type, ["COMPRESS=DEFLATE", "TILED=YES"]
        )
        if ds is None:
            raise DEMError(f"cannot create {path}{_gdal_msg()}")
        ok = ds.SetGeoTransform([float(v) for v in geotransform]) == 0
        if wkt is not None:
            ok &= ds.SetProjection(wkt) == 0
        band = ds.GetRasterBand(1)
        if nodata is not None:
            ok &= band.SetNoDataValue(float(nodata)) == 0
        ok &= band.WriteArray(arr) == 0
        ds.FlushCache()
        ds = None
        if not ok:
            raise DEMError(f"cannot write {path}{_gdal_msg()}")
    return path
