"""RPC00B file I/O: read an RPC from any supported source, in GDAL's ``RPC`` metadata-domain form.

Reading
    :func:`read_rpc_source` / :func:`read_rpc_sources` return :class:`RPCSource` objects whose
    ``metadata`` is exactly what ``gdal.Open(x).GetMetadata('RPC')`` holds (keys ``LINE_OFF`` ...
    ``SAMP_DEN_COEFF``, optional ``ERR_BIAS``, ``ERR_RAND``, ``MIN_LONG``, ``MIN_LAT``,
    ``MAX_LONG``, ``MAX_LAT``), every number re-formatted losslessly (``repr``), offsets in GDAL's
    convention (0-based pixel centres; see :mod:`egsm.core.conventions`).

    GDAL reads whatever it can: rasters (GeoTIFF RPC tags, NITF RPC00B, VRT, any raster with an
    RPC sidecar GDAL recognises) and -- through a dummy raster in a temporary folder, see
    :mod:`egsm.core.rpc.formats_gdal` -- standalone ``_RPC.TXT``/GeoEye ``_rpc.txt``, ``.RPB``,
    DigitalGlobe/Maxar ``.XML``, Kompsat/EROS/SkySat ``.rpc`` and ALOS ``RPC-*.txt`` files.
    Parsed by hand (GDAL cannot read them alone): DIMAP v1/v2/v3 RPC XML and DIMAP product files
    (:mod:`.formats_dimap`), OSSIM ``.geom``, CNES Euclidium, rpcm/Sat-NeRF and VisSat JSON,
    orthority YAML, EnMAP per-band metadata (:mod:`.formats_misc`).

Formats (``RPCSource.fmt``)
    ``geotiff``, ``nitf``, ``vrt`` (or another GDAL driver name in lower case), ``rpc_txt``,
    ``kompsat_rpc``, ``rpb``, ``dg_xml``, ``alos``, ``dimap_v1``, ``dimap_v2``, ``dimap_v3``,
    ``geom``, ``euclidium``, ``json_rpcm``, ``json_vissat``, ``json_gdal``, ``orthority_yaml``,
    ``enmap``.

Writing
    :func:`write_rpc_txt` (GDAL ``_RPC.TXT``), :func:`write_rpb` (``.RPB``),
    :func:`write_raster_with_rpc` (GeoTIFF with RPC tags or VRT with the RPC domain). All atomic
    (temporary name in the destination folder, then ``os.replace``).

    What each target keeps (GDAL 3.6): ``_RPC.TXT``/``.RPB`` keep the 14 terms + ERR_BIAS/ERR_RAND
    exactly (text); a VRT keeps every key exactly; a GeoTIFF RPC tag stores doubles exactly but
    GDAL reads tags back with 15 significant digits (``%.15g``), writes ERR_BIAS/ERR_RAND = -1
    when unknown and has no slot for MIN/MAX_LONG/LAT.

Validation
    :func:`validate_rpc_metadata` raises :class:`~egsm.core.errors.RPCFormatError` naming the file
    and the field (missing key, non-numeric, NaN/inf, zero scale, wrong coefficient count,
    denominator vanishing at the model centre).
"""

from __future__ import annotations

import logging
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import InputError, RPCFormatError
from ..fileio import TEMP_MARKER, atomic_output, atomic_write_text
from . import formats_dimap, formats_gdal, formats_misc
from .formats_common import (
    COEFF_KEYS,
    OPTIONAL_KEYS,
    REQUIRED_KEYS,
    SCALAR_KEYS,
    SCALE_KEYS,
    RawModel,
    fmt_coefficients,
    fmt_number,
    local,
    parse_coefficients,
    parse_number,
    parse_xml_file,
)

__all__ = [
    "RPCSource", "read_rpc_source", "read_rpc_sources", "write_rpc_txt", "write_rpb",
    "write_raster_with_rpc", "validate_rpc_metadata", "UNSUPPORTED", "SUPPORTED_FORMATS",
]

#: Short format names :func:`read_rpc_source` can return (besides other GDAL driver names).
SUPPORTED_FORMATS = (
    "geotiff", "nitf", "vrt", "rpc_txt", "kompsat_rpc", "rpb", "dg_xml", "alos", "dimap_v1",
    "dimap_v2", "dimap_v3", "geom", "euclidium", "json_rpcm", "json_vissat", "json_gdal",
    "orthority_yaml", "enmap",
)

#: Files of the test-data set (``shared/data/rpc``) that look RPC-related but give no RPC00B, with
#: the reason (keys: ``fnmatch`` patterns relative to that folder). The reader raises
#: :class:`RPCFormatError` with an equivalent message. Every file VERIFY.tsv lists as carrying an
#: RPC is readable; these are companions.
UNSUPPORTED: dict[str, str] = {
    "pleiades_neo/asp_plot_pair_20211107/DIM_PNEO3_202111071029456_PAN_trimmed.XML":
        "DIMAP product file whose RPC_*.XML component is not included in the data set",
    "spot6/cosicorr3d/SPOT6.XML":
        "DIMAP S6 product file whose RPC_SPOT6_*.XML component is not included in the data set",
    "spot2/cosicorr3d/SP2_METADATA.DIM":
        "SPOT-2 DIMAP v1 scene metadata: physical model only, no RPC (its RPC is SP2_RPC.txt)",
    "worldview3/asp_plot_stereo_pair_20220417/*.json":
        "USGS CSM linescan model states (ISD), not RPCs",
}

_log = logging.getLogger(__name__)
_MAX_SNIFF_BYTES = 64 * 1024 * 1024
_CSM_RE = re.compile(r"^\s*(USGS_ASTRO_\w+|[A-Z_]+_SENSOR_MODEL)\s*\n\s*\{")


@dataclass(frozen=True)
class RPCSource:
    """One RPC model as read from a file, in GDAL's RPC metadata-domain form.

    ``metadata``: GDAL ``RPC`` domain (values are lossless number strings; offsets 0-based pixel
    centres). ``path``: the file read. ``fmt``: short format name (module doc).
    ``width``/``height``: raster size when the raster or the metadata states it, else None (the
    image domain is then the RPC normalisation box). ``sensor``: e.g. ``"PHR1A"``, ``"WV03"``
    when the file says it. ``extras``: anything else useful (``entry``, acquisition time,
    ``direct_model`` coefficients, original offsets, validity domains, GDAL reader used...).
    """

    metadata: dict[str, str]
    path: str
    fmt: str
    width: int | None
    height: int | None
    sensor: str | None
    extras: dict[str, object] = field(default_factory=dict)


# ====================================================================== validation


def _upper(md: Mapping[str, Any]) -> dict[str, Any]:
    return {str(k).strip().upper(): v for k, v in md.items()}


def _is_blank(v: Any) -> bool:
    return v is None or (isinstance(v, str) and v.strip() == "")


def _check_scalar(value: float, origin: str, key: str) -> None:
    if math.isnan(value):
        raise RPCFormatError(f"{origin}: RPC field {key} is NaN.")
    if math.isinf(value):
        raise RPCFormatError(f"{origin}: RPC field {key} is infinite ({value}).")


def validate_rpc_metadata(
    md: Mapping[str, Any],
    origin: str,
    *,
    width: int | None = None,
    height: int | None = None,
) -> None:
    """Check a GDAL RPC-domain dict; raise :class:`RPCFormatError` naming ``origin`` and the field.

    Checks: every required key present and numeric (GDAL-style strings with units accepted),
    finite; scales non-zero; each coefficient key holds exactly 20 finite numbers; denominators
    not vanishing at the model centre (constant term 0); optional keys numeric and finite when
    present; ``width``/``height`` (if given) positive integers.
    """
    m = _upper(md)
    missing = [k for k in REQUIRED_KEYS if k not in m or _is_blank(m[k])]
    if missing:
        raise RPCFormatError(
            f"{origin}: RPC field{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
            f"missing (a complete RPC00B model needs {', '.join(REQUIRED_KEYS)})."
        )
    values: dict[str, float] = {}
    for k in SCALAR_KEYS:
        values[k] = parse_number(m[k], origin, k)
        _check_scalar(values[k], origin, k)
    for k in SCALE_KEYS:
        if values[k] == 0.0:
            raise RPCFormatError(
                f"{origin}: RPC field {k} is 0 (the normalisation divides by it)."
            )
    for k in COEFF_KEYS:
        coeffs = parse_coefficients(m[k], origin, k)
        if len(coeffs) != 20:
            raise RPCFormatError(
                f"{origin}: RPC field {k} has {len(coeffs)} coefficients, expected 20."
            )
        for i, c in enumerate(coeffs, 1):
            if not math.isfinite(c):
                raise RPCFormatError(f"{origin}: RPC field {k} term {i} is {c} (not finite).")
        if k.endswith("DEN_COEFF"):
            if not any(coeffs):
                raise RPCFormatError(f"{origin}: RPC field {k} is all zeros (denominator).")
            if coeffs[0] == 0.0:
                raise RPCFormatError(
                    f"{origin}: RPC field {k} has constant term 0: the denominator vanishes at "
                    f"the model centre."
                )
    for k in OPTIONAL_KEYS:
        if k in m and not _is_blank(m[k]):
            _check_scalar(parse_number(m[k], origin, k), origin, k)
    for name, v in (("width", width), ("height", height)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v <= 0):
            raise RPCFormatError(f"{origin}: raster {name} {v!r} must be a positive integer.")


def _domain_warnings(md: Mapping[str, str], width: int | None, height: int | None) -> list[str]:
    """Warnings when the raster lies outside the RPC image box ``OFF +- SCALE`` (GDAL accepts
    such files, e.g. crops that kept a local RPC fitted in full-scene coordinates)."""
    out = []
    for size, off, scale, axis in ((width, "SAMP_OFF", "SAMP_SCALE", "samples"),
                                   (height, "LINE_OFF", "LINE_SCALE", "lines")):
        if size is None:
            continue
        o, s = float(md[off]), abs(float(md[scale]))
        if o + s < -0.5 or o - s > size - 0.5:
            out.append(
                f"the raster's {size} {axis} lie outside the RPC image box {off} +- {scale} = "
                f"[{o - s:.6g}, {o + s:.6g}]"
            )
    return out


def _normalise(md: Mapping[str, Any], origin: str) -> dict[str, str]:
    """GDAL-domain dict with lossless number strings (known keys only, GDAL key order)."""
    m = _upper(md)
    out: dict[str, str] = {}
    for k in SCALAR_KEYS:
        if k in m and not _is_blank(m[k]):
            out[k] = fmt_number(parse_number(m[k], origin, k))
    for k in COEFF_KEYS:
        if k in m and not _is_blank(m[k]):
            out[k] = fmt_coefficients(parse_coefficients(m[k], origin, k))
    for k in OPTIONAL_KEYS:
        if k in m and not _is_blank(m[k]):
            out[k] = fmt_number(parse_number(m[k], origin, k))
    return out


# ====================================================================== reading


def _head(path: Path, n: int = 8192) -> bytes:
    try:
        with open(path, "rb") as f:
            return f.read(n)
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc}).") from exc


def _text(path: Path) -> str:
    data = path.read_bytes()
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def _read_xml(path: Path, origin: str, band: int | None) -> list[RawModel]:
    root = parse_xml_file(path, origin)
    tag = local(root.tag)
    if formats_dimap.is_dimap_root(root):
        kind = formats_dimap.dimap_kind(root)
        if kind == "rpc":
            return [formats_dimap.read_dimap_rpc(path, root, origin)]
        if kind == "v1":
            return [formats_dimap.read_dimap_v1(path, root, origin)]
        if kind == "product":
            return [formats_dimap.read_dimap_product(path, root, origin)]
        raise RPCFormatError(f"{origin}: DIMAP document without an RPC model.")
    if tag.lower() == "isd":
        raw = formats_gdal.read_sidecar(path, "dg_xml", origin)
        sections = [s for s in ("EPH", "ATT", "GEO", "IMD", "TIL") if root.find(s) is not None]
        raw.extras["dg_sections"] = sections
        return [raw]
    if formats_misc.is_enmap_root(root):
        return formats_misc.read_enmap(root, origin)
    raw = formats_gdal.read_raster(str(path), origin, band)  # VRT and other XML rasters
    if raw is not None:
        return [raw]
    raise RPCFormatError(
        f"{origin}: XML document <{tag}> is not a supported RPC format (DIMAP, DigitalGlobe "
        f"isd, EnMAP, GDAL VRT)."
    )


def _read_text(path: Path, text: str, origin: str, band: int | None) -> list[RawModel]:
    s = text.lstrip()
    if s.startswith("<"):
        return _read_xml(path, origin, band)
    if s.startswith(("{", "[")):
        return formats_misc.read_json(path, origin)
    if _CSM_RE.match(text):
        raise RPCFormatError(
            f"{origin}: a CSM sensor-model state ({text.split()[0]}), not an RPC."
        )
    if formats_misc.looks_like_euclidium(text):
        return [formats_misc.read_euclidium(path, origin)]
    if formats_misc.looks_like_geom(text):
        return [formats_misc.read_geom(path, text, origin)]
    if formats_misc.looks_like_orthority(text):
        return formats_misc.read_orthority_yaml(path, origin)
    if formats_gdal.looks_like_alos_rpc(path.name, text):
        return [formats_gdal.read_sidecar(path, "alos", origin)]
    if re.search(r"(?im)^\s*lineOffset\s*=", text):
        return [formats_gdal.read_sidecar(path, "rpb", origin)]
    if re.search(r"(?im)^\s*LINE_OFF\s*:", text):
        kind = "kompsat_rpc" if path.suffix.lower() == ".rpc" else "rpc_txt"
        return [formats_gdal.read_sidecar(path, kind, origin)]
    raw = formats_gdal.read_raster(str(path), origin, band)
    if raw is not None:
        return [raw]
    raise RPCFormatError(
        f"{origin}: not a supported RPC file (no RPC keywords found; supported: "
        f"{', '.join(SUPPORTED_FORMATS)})."
    )


def _read_raw(path: Path, origin: str, band: int | None) -> list[RawModel]:
    head = _head(path)
    is_text = b"\x00" not in head and path.stat().st_size <= _MAX_SNIFF_BYTES
    if is_text:
        try:
            text = _text(path)
        except OSError as exc:
            raise InputError(f"{origin}: cannot read ({exc}).") from exc
        return _read_text(path, text, origin, band)
    raw = formats_gdal.read_raster(str(path), origin, band)
    if raw is not None:
        return [raw]
    _ds, msgs = formats_gdal.open_raster(str(path))
    hint = f" GDAL said: {msgs[-1]}" if msgs else ""
    raise RPCFormatError(
        f"{origin}: not a raster GDAL can open, nor a supported RPC text/XML/JSON file.{hint}"
    )


def _finish(raw: RawModel, path: Path) -> RPCSource:
    origin = str(path) if raw.entry is None else f"{path} [{raw.entry}]"
    md = _normalise(raw.metadata, origin)
    validate_rpc_metadata(md, origin, width=raw.width, height=raw.height)
    extras = dict(raw.extras)
    warnings = _domain_warnings(md, raw.width, raw.height)
    if warnings:
        extras["warnings"] = warnings
        for w in warnings:
            _log.warning("%s: %s", origin, w)
    if raw.entry is not None:
        extras["entry"] = raw.entry
    sensor = raw.sensor.strip() if isinstance(raw.sensor, str) and raw.sensor.strip() else None
    return RPCSource(metadata=md, path=str(path), fmt=raw.fmt, width=raw.width,
                     height=raw.height, sensor=sensor, extras=extras)


def _check_path(path: str | os.PathLike) -> Path:
    try:
        p = Path(os.fspath(path))
    except TypeError as exc:
        raise InputError(f"{path!r} is not a file path.") from exc
    if not p.exists():
        raise InputError(f"{p}: file not found.")
    if p.is_dir():
        raise InputError(f"{p}: is a folder; give the RPC file or the image file.")
    return p


def read_rpc_sources(path: str | os.PathLike) -> list[RPCSource]:
    """Every RPC model in ``path`` (one for most files; one per image/band for VisSat
    ``metas.json``, orthority YAML, EnMAP metadata, multi-image rasters). Each has
    ``extras['entry']`` (its name) when the file holds several.

    Raises :class:`InputError` (missing file) or :class:`RPCFormatError` (no/invalid RPC).
    """
    p = _check_path(path)
    entries = None
    if b"\x00" in _head(p):
        entries = formats_gdal.raster_entries(str(p))
    if entries:
        out = []
        for name in entries:
            raw = formats_gdal.read_raster(name, f"{p} [{name}]")
            if raw is not None:
                raw.entry = name
                out.append(_finish(raw, p))
        if not out:
            raise RPCFormatError(f"{p}: none of its {len(entries)} images carries an RPC.")
        return out
    return [_finish(raw, p) for raw in _read_raw(p, str(p), None)]


def read_rpc_source(
    path: str | os.PathLike,
    *,
    band: int | None = None,
    entry: str | None = None,
) -> RPCSource:
    """Read one RPC model from a raster or a standalone RPC file.

    ``band``: 1-based band (a raster band's own RPC domain if it has one; for EnMAP the band's
    RPC). ``entry``: the model's name in a multi-model container (see :func:`read_rpc_sources`).
    Ambiguous containers without ``entry``/``band`` raise :class:`InputError` listing the entries.
    """
    p = _check_path(path)
    if entry is None and band is not None:
        if b"\x00" not in _head(p):
            sources = read_rpc_sources(p)
            if len(sources) > 1:
                wanted = {f"band_{band}", str(band)}
                hit = [s for s in sources if str(s.extras.get("entry")) in wanted
                       or s.extras.get("band") == band]
                if not hit:
                    raise InputError(f"{p}: no band {band} (entries: {_list(sources)}).")
                return hit[0]
            if band != 1:
                raise InputError(f"{p}: holds a single RPC; band {band} does not exist.")
            return sources[0]
        raws = _read_raw(p, str(p), band)
        return _finish(raws[0], p)
    sources = read_rpc_sources(p)
    if entry is not None:
        hit = [s for s in sources if s.extras.get("entry") == entry]
        if not hit:
            raise InputError(f"{p}: no entry {entry!r} (entries: {_list(sources)}).")
        return hit[0]
    if len(sources) > 1:
        raise InputError(
            f"{p}: holds {len(sources)} RPC models; choose one with entry= (entries: "
            f"{_list(sources)})."
        )
    return sources[0]


def _list(sources: list[RPCSource], limit: int = 12) -> str:
    names = [str(s.extras.get("entry")) for s in sources]
    more = f", ... ({len(names)} in all)" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


# ====================================================================== writing


def _prepare(path: str | os.PathLike, metadata: Mapping[str, Any]) -> tuple[Path, dict[str, str]]:
    p = Path(os.fspath(path))
    if p.is_dir():
        raise InputError(f"{p}: is a folder, not a file name to write.")
    if not p.parent.is_dir():
        raise InputError(f"{p}: the folder {p.parent} does not exist.")
    origin = f"RPC to write to {p}"
    md = _normalise(metadata, origin)
    validate_rpc_metadata(md, origin)
    return p, md


def write_rpc_txt(path: str | os.PathLike, metadata: Mapping[str, Any]) -> None:
    """Write GDAL's ``_RPC.TXT`` format (``KEY: value`` lines, coefficients ``*_COEFF_1..20``).

    GDAL reads it beside a raster ``<name>.tif`` when named ``<name>_RPC.TXT``/``_rpc.txt``.
    MIN/MAX_LONG/LAT have no field in this format (GDAL ignores them) and are not written.
    """
    p, md = _prepare(path, metadata)
    lines = [f"{k}: {md[k]}" for k in ("ERR_BIAS", "ERR_RAND") if k in md]
    lines += [f"{k}: {md[k]}" for k in SCALAR_KEYS]
    for k in COEFF_KEYS:
        lines += [f"{k}_{i}: {c}" for i, c in enumerate(md[k].split(), 1)]
    atomic_write_text(p, "\n".join(lines) + "\n", encoding="ascii")


_RPB_NAMES = {
    "ERR_BIAS": "errBias", "ERR_RAND": "errRand", "LINE_OFF": "lineOffset",
    "SAMP_OFF": "sampOffset", "LAT_OFF": "latOffset", "LONG_OFF": "longOffset",
    "HEIGHT_OFF": "heightOffset", "LINE_SCALE": "lineScale", "SAMP_SCALE": "sampScale",
    "LAT_SCALE": "latScale", "LONG_SCALE": "longScale", "HEIGHT_SCALE": "heightScale",
    "LINE_NUM_COEFF": "lineNumCoef", "LINE_DEN_COEFF": "lineDenCoef",
    "SAMP_NUM_COEFF": "sampNumCoef", "SAMP_DEN_COEFF": "sampDenCoef",
}


def write_rpb(path: str | os.PathLike, metadata: Mapping[str, Any]) -> None:
    """Write a DigitalGlobe/GDAL ``.RPB`` file (``BEGIN_GROUP = IMAGE`` keyword list).

    GDAL reads it beside a raster ``<name>.tif`` when named ``<name>.RPB``. ``errBias`` and
    ``errRand`` are written only when known; MIN/MAX_LONG/LAT have no field and are not written.
    """
    p, md = _prepare(path, metadata)
    lines = ['satId = "UNKNOWN";', 'bandId = "P";', 'SpecId = "RPC00B";', "BEGIN_GROUP = IMAGE"]
    for key in ("ERR_BIAS", "ERR_RAND") + SCALAR_KEYS:
        if key in md:
            lines.append(f"\t{_RPB_NAMES[key]} = {md[key]};")
    for key in COEFF_KEYS:
        vals = md[key].split()
        lines.append(f"\t{_RPB_NAMES[key]} = (")
        lines += [f"\t\t\t{v}," for v in vals[:-1]]
        lines.append(f"\t\t\t{vals[-1]});")
    lines += ["END_GROUP = IMAGE", "END;"]
    atomic_write_text(p, "\n".join(lines) + "\n", encoding="ascii")


def write_raster_with_rpc(
    path: str | os.PathLike,
    metadata: Mapping[str, Any],
    *,
    width: int,
    height: int,
    source_raster: str | os.PathLike | None = None,
    fmt: str = "GTiff",
) -> None:
    """Write a raster carrying ``metadata`` as its RPC.

    ``fmt="GTiff"``: a GeoTIFF with the RPC tag -- a copy of ``source_raster``'s pixels, or
    (``source_raster=None``) a sparse 1-band Byte raster of ``width`` x ``height`` (tiny file).
    ``fmt="VRT"``: a VRT with the RPC metadata domain, referencing ``source_raster``'s pixels
    (not copied), or a size-only VRT. ``source_raster`` must have ``width`` x ``height`` pixels;
    its own RPC, if any, is replaced. Written atomically; the source is never modified.
    """
    from osgeo import gdal

    p, md = _prepare(path, metadata)
    drv_name = {"gtiff": "GTiff", "geotiff": "GTiff", "tif": "GTiff", "vrt": "VRT"}.get(
        str(fmt).lower())
    if drv_name is None:
        raise InputError(f"write_raster_with_rpc: fmt must be 'GTiff' or 'VRT', not {fmt!r}.")
    try:
        width, height = int(width), int(height)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{p}: width/height must be integers ({width!r}, {height!r}).") from exc
    if width <= 0 or height <= 0:
        raise InputError(f"{p}: width/height must be positive ({width}, {height}).")
    validate_rpc_metadata(md, f"RPC to write to {p}", width=width, height=height)
    src_path = None
    if source_raster is not None:
        src_path = Path(os.fspath(source_raster))
        if src_path.exists() and p.exists() and os.path.samefile(src_path, p):
            raise InputError(f"{p}: would overwrite its own source raster; choose another name.")
    # a PAM sidecar GDAL writes beside the temporary raster belongs to the output
    with atomic_output(p, sidecars=(".aux.xml",)) as tmp, formats_gdal.gdal_errors() as msgs:
        try:
            _write_raster(gdal, Path(tmp), md, width, height, src_path, drv_name, msgs)
        except RuntimeError as exc:  # caller enabled GDAL exceptions
            raise InputError(f"{p}: GDAL could not write the raster ({exc}).") from exc


def _write_raster(gdal, tmp: Path, md: dict[str, str], width: int, height: int,
                  src_path: Path | None, drv_name: str, msgs: list[str]) -> None:
    where = str(tmp).replace(TEMP_MARKER, "~")
    if src_path is None:
        drv = gdal.GetDriverByName(drv_name)
        opts = ["SPARSE_OK=TRUE", "TILED=YES"] if drv_name == "GTiff" else []
        ds = drv.Create(str(tmp), width, height, 1, gdal.GDT_Byte, options=opts)
        if ds is None:
            raise InputError(f"{where}: GDAL could not create the raster ({'; '.join(msgs)}).")
        if ds.SetMetadata(md, "RPC") != gdal.CE_None:
            raise InputError(f"{where}: GDAL refused the RPC metadata ({'; '.join(msgs)}).")
        ds = None
        return
    src = gdal.OpenEx(str(src_path), gdal.OF_RASTER | gdal.OF_READONLY)
    if src is None:
        raise InputError(f"{src_path}: GDAL cannot open the source raster ({'; '.join(msgs)}).")
    if (src.RasterXSize, src.RasterYSize) != (width, height):
        raise InputError(
            f"{src_path}: source raster is {src.RasterXSize} x {src.RasterYSize}, not the "
            f"requested {width} x {height}."
        )
    if drv_name == "VRT":
        ds = gdal.Translate(str(tmp), src, format="VRT")
        if ds is None:
            raise InputError(f"{where}: GDAL could not write the VRT ({'; '.join(msgs)}).")
        ds.SetMetadata(md, "RPC")
        ds = None
        return
    vrt = gdal.Translate("", src, format="VRT")
    if vrt is None:
        raise InputError(f"{src_path}: GDAL could not read the source ({'; '.join(msgs)}).")
    vrt.SetMetadata(md, "RPC")
    ds = gdal.GetDriverByName("GTiff").CreateCopy(
        str(tmp), vrt, options=["TILED=YES", "COMPRESS=DEFLATE", "BIGTIFF=IF_SAFER"])
    if ds is None:
        raise InputError(f"{where}: GDAL could not write the GeoTIFF ({'; '.join(msgs)}).")
    ds = None
    vrt = None


