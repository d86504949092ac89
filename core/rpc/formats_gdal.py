"""Reading RPCs through GDAL: rasters (GeoTIFF tags, NITF RPC00B, VRT, any raster with an RPC
sidecar GDAL finds) and standalone sidecars GDAL only reads next to an image.

The dummy-raster trick (GDAL 3.6 metadata readers, naming rules established by experiment and
by reading ``gcore/mdreader/*.cpp``): a 1x1 GeoTIFF is created in a private temporary directory
under the name GDAL's reader expects, the sidecar is symlinked (copied if the platform has no
symlinks) beside it under the matching name, and GDAL's ``RPC`` metadata domain of the dummy is
read. The directory is removed afterwards; the input is never modified.

=============  ==========================  ==============================  =====================
kind           dummy raster                sidecar name                    GDAL reader
=============  ==========================  ==============================  =====================
rpc_txt        ``egsmrpc.tif``             ``egsmrpc_rpc.txt``             GeoEye/_RPC.TXT
kompsat_rpc    ``egsmrpc.tif``             ``egsmrpc.rpc``                 Kompsat / EROS
rpb            ``egsmrpc.tif``             ``egsmrpc.RPB`` (+ ``.IMD``)    DigitalGlobe
dg_xml         ``egsmrpc.tif``             ``egsmrpc.XML``                 DigitalGlobe
alos           ``IMG-egsmrpc.tif``         ``RPC-egsmrpc.txt`` (+ HDR)     ALOS
=============  ==========================  ==============================  =====================

The ALOS reader needs ``summary.txt`` or an ``HDR*`` file besides the ``RPC*`` file; the real
``summary.txt`` is linked when it sits beside the input, else an empty ``HDR-egsmrpc.txt`` is made.
DIMAP RPC XML is parsed by hand (:mod:`.formats_dimap`); GDAL's Pleiades reader would need an
``IMG_<x>_R<i>C<j>`` image beside ``RPC_<x>.XML`` (the tests use that to compare with GDAL).

GDAL's error state is never changed globally: errors are captured with a pushed handler and
return values are checked (``RuntimeError`` is also caught in case the caller enabled GDAL
exceptions).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..errors import InputError, RPCFormatError
from .formats_common import ALL_KEYS, RawModel, positive_int

_STEM = "egsmrpc"

#: kind -> (dummy raster name, sidecar link name)
SIDECAR_LAYOUT: dict[str, tuple[str, str]] = {
    "rpc_txt": (f"{_STEM}.tif", f"{_STEM}_rpc.txt"),
    "kompsat_rpc": (f"{_STEM}.tif", f"{_STEM}.rpc"),
    "rpb": (f"{_STEM}.tif", f"{_STEM}.RPB"),
    "dg_xml": (f"{_STEM}.tif", f"{_STEM}.XML"),
    "alos": (f"IMG-{_STEM}.tif", f"RPC-{_STEM}.txt"),
}

_DRIVER_FMT = {"GTiff": "geotiff", "NITF": "nitf", "VRT": "vrt", "DIMAP": "dimap"}


def _gdal():
    from osgeo import gdal

    return gdal


@contextlib.contextmanager
def gdal_errors() -> Iterator[list[str]]:
    """Capture GDAL error messages (list of strings) without touching the global error mode."""
    gdal = _gdal()
    messages: list[str] = []

    def handler(err_class, err_num, msg):  # noqa: ARG001 - GDAL signature
        if err_class >= gdal.CE_Warning:
            messages.append(str(msg).strip())

    gdal.PushErrorHandler(handler)
    try:
        yield messages
    finally:
        gdal.PopErrorHandler()


def open_raster(path: str) -> tuple[Any | None, list[str]]:
    """``gdal.OpenEx(path, raster, read-only)`` -> (dataset or None, GDAL messages)."""
    gdal = _gdal()
    with gdal_errors() as msgs:
        try:
            ds = gdal.OpenEx(path, gdal.OF_RASTER | gdal.OF_READONLY)
        except RuntimeError as exc:  # caller enabled gdal.UseExceptions()
            msgs.append(str(exc))
            ds = None
    return ds, msgs


def _rpc_domain(obj) -> dict[str, str]:
    md = obj.GetMetadata("RPC") or {}
    return {k.upper(): v for k, v in md.items() if k.upper() in ALL_KEYS}


def _imagery(ds) -> tuple[str | None, dict[str, Any]]:
    """(sensor, extras) from GDAL's IMAGERY domain (filled by its metadata readers)."""
    extras: dict[str, Any] = {}
    imagery = ds.GetMetadata("IMAGERY") or {}
    sensor = imagery.get("SATELLITEID") or None
    if imagery.get("ACQUISITIONDATETIME"):
        extras["acquisition_time"] = imagery["ACQUISITIONDATETIME"]
    if imagery.get("CLOUDCOVER"):
        extras["cloud_cover"] = imagery["CLOUDCOVER"]
    return sensor, extras


def _imd_size(ds) -> tuple[int | None, int | None]:
    """(width, height) from GDAL's IMD domain (DigitalGlobe NUMCOLUMNS/NUMROWS), if present."""
    imd = ds.GetMetadata("IMD") or {}
    width = height = None
    for k, v in imd.items():
        key = k.rsplit(".", 1)[-1].lower()
        if key == "numcolumns" and width is None:
            width = positive_int(str(v).strip().strip('";'))
        elif key == "numrows" and height is None:
            height = positive_int(str(v).strip().strip('";'))
    return width, height


def _nitf_sensor(ds) -> str | None:
    md = ds.GetMetadata() or {}
    for key in ("NITF_PIAIMC_SENSNAME", "NITF_ISORCE"):
        v = (md.get(key) or "").strip()
        if v:
            return v
    return None


def raster_entries(path: str) -> list[str] | None:
    """Subdataset names when ``path`` is a container raster without bands of its own, else None."""
    ds, _ = open_raster(path)
    if ds is None:
        return None
    if ds.RasterCount == 0:
        subs = ds.GetSubDatasets() or []
        if subs:
            return [name for name, _desc in subs]
    return None


def read_raster(path: str, origin: str, band: int | None = None) -> RawModel | None:
    """The RPC GDAL reports for raster ``path`` (dataset level, or ``band``'s if it has one).

    Returns None when GDAL cannot open ``path`` as a raster; raises :class:`RPCFormatError` when it
    is a raster without RPC.
    """
    ds, msgs = open_raster(path)
    if ds is None:
        return None
    with gdal_errors() as more:
        try:
            return _raster_model(ds, origin, band, msgs + more)
        finally:
            ds = None  # noqa: F841 - close the dataset


def _raster_model(ds, origin: str, band: int | None, msgs: list[str]) -> RawModel:
    drv = ds.GetDriver().ShortName
    fmt = _DRIVER_FMT.get(drv, drv.lower())
    if ds.RasterCount == 0 and ds.GetSubDatasets():
        raise InputError(
            f"{origin}: a container of {len(ds.GetSubDatasets())} images; give one subdataset "
            f"name as the entry (read_rpc_sources lists them)."
        )
    md = _rpc_domain(ds)
    extras: dict[str, Any] = {"gdal_driver": drv}
    if band is not None:
        if not 1 <= band <= ds.RasterCount:
            raise InputError(
                f"{origin}: band {band} does not exist (the raster has {ds.RasterCount})."
            )
        band_md = _rpc_domain(ds.GetRasterBand(band))
        if band_md:
            md = band_md
            extras["rpc_level"] = f"band {band}"
        extras["band"] = band
    elif not md and ds.RasterCount >= 1:
        band_md = _rpc_domain(ds.GetRasterBand(1))
        if band_md:
            md = band_md
            extras["rpc_level"] = "band 1"
    if not md:
        hint = f" GDAL said: {msgs[-1]}" if msgs else ""
        raise RPCFormatError(
            f"{origin}: this {drv} raster carries no RPC (no RPC metadata domain, no RPC "
            f"sidecar GDAL recognises). If its RPC is in a separate file, give that file.{hint}"
        )
    sensor, imagery_extras = _imagery(ds)
    extras.update(imagery_extras)
    if sensor is None and drv == "NITF":
        sensor = _nitf_sensor(ds)
    files = [str(f) for f in (ds.GetFileList() or [])]
    if len(files) > 1:
        extras["gdal_files"] = files
    md = _fix_gdal36_pneo(md, files, extras)
    return RawModel(
        metadata=dict(md), fmt=fmt, width=int(ds.RasterXSize), height=int(ds.RasterYSize),
        sensor=sensor, extras=extras,
    )


def _fix_gdal36_pneo(md: dict[str, str], files: list[str], extras: dict[str, Any]) -> dict:
    """Undo GDAL < 3.7's Pleiades Neo offset error on a raster read with its ``RPC_*.XML``.

    GDAL 3.6's Pleiades reader subtracts ``ImagetoGround_Validity_Domain/FIRST_COL`` from LINE_OFF
    and SAMP_OFF; for PNEO the offsets are already 0-based (GDAL >= 3.7, OSGeo/gdal#5716), so
    when FIRST_COL != 0 GDAL 3.6 is off by FIRST_COL pixels. Its tile shift is kept.
    """
    gdal = _gdal()
    if int(gdal.VersionInfo("VERSION_NUM")) >= 3070000:
        return md
    rpc_xml = [f for f in files if re.match(r"(?i)^RPC_.*\.XML$", Path(f).name)]
    if not rpc_xml:
        return md
    from . import formats_dimap
    from .formats_common import parse_number, parse_xml_file

    try:
        root = parse_xml_file(rpc_xml[0], rpc_xml[0])
        raw = formats_dimap.read_dimap_rpc(Path(rpc_xml[0]), root, rpc_xml[0])
    except RPCFormatError:
        return md
    first_col = raw.extras.get("image_validity", {}).get("FIRST_COL")
    if raw.fmt != "dimap_v3" or not first_col:
        return md
    out = dict(md)
    for key in ("LINE_OFF", "SAMP_OFF"):
        out[key] = repr(parse_number(md[key], rpc_xml[0], key) + first_col)
    extras["gdal36_pneo_offset_fix"] = first_col
    return out


def _link(src: Path, dst: Path) -> None:
    try:
        os.symlink(src, dst)
    except (OSError, NotImplementedError):
        shutil.copyfile(src, dst)


def _companions(sidecar: Path, kind: str) -> dict[str, Path]:
    """Files GDAL's reader also uses, that sit beside the input (linked under the dummy names)."""
    out: dict[str, Path] = {}
    parent = sidecar.parent
    if kind == "rpb":
        for ext in (".IMD", ".imd"):
            cand = sidecar.with_suffix(ext)
            if cand.is_file():
                out[f"{_STEM}.IMD"] = cand
                break
    elif kind == "alos":
        for name in ("summary.txt", "SUMMARY.TXT"):
            cand = parent / name
            if cand.is_file():
                out["summary.txt"] = cand
                break
    return out


def read_sidecar(sidecar: str | os.PathLike, kind: str, origin: str) -> RawModel:
    """Read a standalone sidecar with GDAL through the dummy-raster trick (see module doc)."""
    gdal = _gdal()
    src = Path(sidecar).resolve()
    dummy_name, link_name = SIDECAR_LAYOUT[kind]
    try:
        tmp = Path(tempfile.mkdtemp(prefix="egsm_rpc_"))
    except OSError as exc:
        raise InputError(
            f"{origin}: cannot create a temporary folder for GDAL's {kind} reader ({exc}); "
            f"set TMPDIR to a writable folder."
        ) from exc
    ds = None
    try:
        with gdal_errors() as msgs:
            dummy = gdal.GetDriverByName("GTiff").Create(
                str(tmp / dummy_name), 1, 1, 1, gdal.GDT_Byte)
            if dummy is None:
                raise RPCFormatError(f"{origin}: GDAL could not create its dummy raster ({msgs}).")
            dummy = None
            _link(src, tmp / link_name)
            for name, path in _companions(src, kind).items():
                _link(path.resolve(), tmp / name)
            if kind == "alos" and not (tmp / "summary.txt").exists():
                (tmp / f"HDR-{_STEM}.txt").write_text("")
            try:
                ds = gdal.OpenEx(str(tmp / dummy_name), gdal.OF_RASTER | gdal.OF_READONLY)
                if ds is None:
                    raise RPCFormatError(
                        f"{origin}: GDAL could not open its dummy raster ({msgs}).")
                md = _rpc_domain(ds)
                sensor, extras = _imagery(ds)
                width, height = _imd_size(ds)
            except RuntimeError as exc:  # caller enabled GDAL exceptions
                raise RPCFormatError(f"{origin}: GDAL's {kind} reader failed ({exc}).") from exc
        if not md:
            hint = f" GDAL said: {msgs[-1]}" if msgs else ""
            hint = hint.replace(str(tmp / link_name), "the file")
            raise RPCFormatError(
                f"{origin}: GDAL's {kind} reader found no complete RPC in this file.{hint}"
            )
        extras["gdal_reader"] = kind
        return RawModel(metadata=dict(md), fmt=kind, width=width, height=height,
                        sensor=sensor, extras=extras)
    finally:
        ds = None
        shutil.rmtree(tmp, ignore_errors=True)


def looks_like_alos_rpc(name: str, head: str) -> bool:
    """ALOS ``RPC-*.txt``: one fixed-width line of digits/signs/exponents (no ``:`` or ``=``)."""
    if not re.match(r"(?i)^RPC.*\.txt$", name):
        return False
    first = head.lstrip().split("\n", 1)[0]
    return len(first) >= 1000 and re.fullmatch(r"[0-9+\-.E \r]+", first) is not None
