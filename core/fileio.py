"""Atomic output files: write to a hidden temporary name in the target folder, then rename.

One convention for every writer of the core (RPC text files, rasters, block CSV/JSON): a crash or
a cancel never leaves a half-written output under the final name, and inputs are never touched.
"""

from __future__ import annotations

import contextlib
import math
import os
import uuid
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError

#: Marker in temporary names (also used to hide them in GDAL messages).
TEMP_MARKER = ".egsm-tmp-"


def temp_path(path: str | os.PathLike) -> Path:
    """A unique hidden temporary name beside ``path``, keeping its extension (GDAL drivers)."""
    p = Path(os.fspath(path))
    return p.with_name(f".{p.stem}{TEMP_MARKER}{uuid.uuid4().hex[:10]}{p.suffix}")


def atomic_write_text(path: str | os.PathLike, text: str, *, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically (``\\n`` line ends); InputError naming the file."""
    p = Path(os.fspath(path))
    tmp = temp_path(p)
    try:
        with open(tmp, "w", encoding=encoding, newline="\n") as fh:
            fh.write(text)
        os.replace(tmp, p)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise InputError(f"{p}: cannot write ({exc}).") from exc
        raise


def jsonable(v: Any) -> Any:
    """``v`` with numpy scalars/arrays made plain Python and non-finite floats made ``None``
    (strict JSON has no NaN); dict keys become strings. For every JSON summary egsm writes."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(float(v)) else None
    return v


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, *, sidecars: Sequence[str] = ()) -> Iterator[str]:
    """``with atomic_output(path) as tmp:`` write the file (any writer: GDAL, OGR, text) to
    ``tmp``; on success it replaces ``path``, on any exception ``tmp`` and its side files
    (GDAL's ``.aux.xml`` and ``sidecars``) are removed and the exception propagates (``path`` is
    never half-written).

    ``sidecars``: suffixes of side files the writer may put beside ``tmp`` (e.g. ``(".aux.xml",)``
    for GDAL's PAM metadata) that belong to the output: each one that exists is renamed beside
    ``path`` (``path + suffix``) after the main file. Close every dataset before the block ends.
    """
    final = os.fspath(path)
    tmp = str(temp_path(final))
    try:
        yield tmp
        os.replace(tmp, final)
        for suffix in sidecars:
            if os.path.exists(tmp + suffix):
                os.replace(tmp + suffix, final + suffix)
    except BaseException:
        for f in dict.fromkeys([tmp, tmp + ".aux.xml"] + [tmp + x for x in sidecars]):
            with contextlib.suppress(OSError):
                os.remove(f)
        raise


@contextlib.contextmanager
def atomic_gpkg(path: str | os.PathLike) -> Iterator[Any]:
    """``with atomic_gpkg(path) as ds:`` a new GeoPackage (OGR data source) written atomically:
    create layers in ``ds``; at the end of the block ``ds`` is closed (``Destroy``: do not use
    ``ds`` or its layers afterwards) *before* :func:`atomic_output` renames it (SQLite refuses to
    finish a moved database); on any exception nothing is left behind."""
    from osgeo import ogr

    with atomic_output(path) as tmp:
        drv = ogr.GetDriverByName("GPKG")
        if drv is None:
            raise InputError(f"GDAL has no GPKG driver; cannot write {os.fspath(path)}.")
        ds = drv.CreateDataSource(tmp)
        if ds is None:
            raise InputError(f"cannot create {os.fspath(path)}: check that the folder is "
                             "writable.")
        try:
            yield ds
        finally:
            # closed here whatever references the caller still holds (``ds = None`` would not)
            ds.Destroy()


def wgs84_lonlat_srs() -> Any:
    """EPSG:4326 as an OSR spatial reference in (lon, lat) axis order (GIS order)."""
    from osgeo import osr

    srs = osr.SpatialReference()
    srs.ImportFromEPSG(4326)
    srs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    return srs


@contextlib.contextmanager
def atomic_gpkg_layer(
    path: str | os.PathLike, name: str, geom_type: int, fields: list[tuple[str, int]]
) -> Iterator[Any]:
    """``with atomic_gpkg_layer(path, name, ogr.wkbPoint, [(field, ogr.OFTReal), ...]) as lyr:``
    one EPSG:4326 (lon, lat axis order) GeoPackage layer written atomically (:func:`atomic_gpkg`):
    ``lyr`` is the OGR layer inside a transaction; on success the transaction is committed and
    the GeoPackage closed before the rename, on any exception nothing is left behind."""
    from osgeo import ogr

    with atomic_gpkg(path) as ds:
        lyr = None
        try:
            lyr = ds.CreateLayer(name, wgs84_lonlat_srs(), geom_type)
            if lyr is None:
                raise InputError(f"cannot create the layer {name} in {os.fspath(path)}.")
            for field_name, field_type in fields:
                lyr.CreateField(ogr.FieldDefn(field_name, field_type))
            lyr.StartTransaction()
            yield lyr
            lyr.CommitTransaction()
        finally:
            lyr = None  # noqa: F841 - not used after the data source closes
