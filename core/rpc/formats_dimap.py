"""Airbus/CNES DIMAP RPC readers (parsed by hand; GDAL reads these only next to an image).

DIMAP v2 (Pleiades 1A/1B ``PHR_SENSOR``, SPOT 6/7 ``S6_SENSOR``/``S7_SENSOR``)
    ``RPC_*.XML``: ``Global_RFM/Inverse_Model`` holds the ground->image RPC00B coefficients
    (``SAMP_*``/``LINE_*``), ``Direct_Model`` the image->ground ones (where ``SAMP_*`` means lon and
    ``LINE_*`` lat, variables (col, row, h)), ``RFM_Validity`` the offsets/scales. Image offsets
    are **1-based** (first pixel centre = 1,1): GDAL subtracts 1 from LINE_OFF and SAMP_OFF.
DIMAP v3 (Pleiades Neo ``PNEO_SENSOR``)
    ``GroundtoImage_Values`` / ``ImagetoGround_Values`` (``LON_*``/``LAT_*``), **0-based**.
    GDAL >= 3.7 uses the profile rule above (PHR/S6/S7 -> 1, PNEO -> 0; Airbus confirmed the PNEO
    convention, OSGeo/gdal#5716). GDAL 3.6 instead subtracts ``ImagetoGround_Validity_Domain/
    FIRST_COL`` from *both* offsets, which equals the rule when FIRST_COL is 0 but is off by
    FIRST_COL pixels otherwise (e.g. the asp_plot PNEO file, FIRST_COL=-4900); egsm follows the
    profile rule.
DIMAP v1 (``PHR_Dimap_Document``, CNES internal system products)
    ``Rational_Sensor_Model/Global_RFM``: ``Inverse_Model/F_COL``/``F_ROW`` (40 values:
    20 numerator + 20 denominator, RPC00B order), ``Direct_Model/F_LON``/``F_LAT``,
    ``RFM_Validity/{Lon,Lat,Alt,Col,Row}/{A=scale,B=offset}``; 1-based like v2.
DIMAP product files (``DIM_*.XML``)
    The RPC is read from the ``RPC Model`` component (or GDAL's ``RPC_<name>.XML`` sibling rule);
    the raster size (NCOLS/NROWS), mission and imaging time come from the product file.

The DIMAP ``ERR_BIAS_ROW``/``ERR_BIAS_COL`` (per axis) are not GDAL's ``ERR_BIAS`` (horizontal
metres) and GDAL does not report them: they go to ``extras``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from ..errors import RPCFormatError
from .formats_common import (
    RawModel,
    child,
    child_text,
    find_first,
    local,
    parse_number,
    parse_xml_file,
    positive_int,
    require_text,
)

_PROFILE_SENSOR = {
    "PHR_SENSOR": "PHR",
    "S6_SENSOR": "SPOT6",
    "S7_SENSOR": "SPOT7",
    "PNEO_SENSOR": "PNEO",
}
_COEFF = ("LINE_NUM_COEFF", "LINE_DEN_COEFF", "SAMP_NUM_COEFF", "SAMP_DEN_COEFF")


def is_dimap_root(root) -> bool:
    return local(root.tag) in ("Dimap_Document", "PHR_Dimap_Document", "PHR_DIMAP_Document")


def first_pixel_index(profile: str) -> float:
    """Image coordinate of the first pixel centre in a DIMAP RPC (GDAL >= 3.7's rule)."""
    return 0.0 if profile.strip().upper() == "PNEO_SENSOR" else 1.0


def _sensor_from_name(name: str, profile: str) -> str | None:
    m = re.match(r"(?i)^(?:RPC|DIM)_([A-Z]+[0-9][A-Z0-9]*)_", name)
    if m:
        return m.group(1).upper()
    return _PROFILE_SENSOR.get(profile.strip().upper())


def _coeffs(el, prefix: str, origin: str, where: str) -> list[str]:
    return [require_text(el, f"{prefix}_{j}", origin, where) for j in range(1, 21)]


def _validity_numbers(el) -> dict[str, float]:
    out: dict[str, float] = {}
    if el is None:
        return out
    for c in el:
        if c.text is None:
            continue
        try:
            out[local(c.tag)] = float(c.text.strip())
        except ValueError:
            continue
    return out


def read_dimap_rpc(path: Path, root, origin: str) -> RawModel:
    """DIMAP v2/v3 ``RPC_*.XML`` -> RawModel (GDAL RPC domain, 0-based offsets)."""
    ident = child(root, "Metadata_Identification")
    profile = child_text(ident, "METADATA_PROFILE", "") or ""
    fmt_el = child(ident, "METADATA_FORMAT")
    version = fmt_el.get("version") if fmt_el is not None else None
    grfm = find_first(root, "Global_RFM")
    if grfm is None:
        grfm = find_first(root, "Rational_Function_Model")
    if grfm is None:
        raise RPCFormatError(f"{origin}: DIMAP file without Global_RFM (no RPC model).")
    validity = child(grfm, "RFM_Validity")
    if validity is None:
        raise RPCFormatError(f"{origin}: missing XML element Global_RFM/RFM_Validity.")
    inverse = child(grfm, "Inverse_Model")
    v3 = inverse is None
    if v3:
        inverse = child(grfm, "GroundtoImage_Values")
    if inverse is None:
        raise RPCFormatError(
            f"{origin}: no ground->image model (Global_RFM/Inverse_Model or GroundtoImage_Values)."
        )
    inv_where = "Global_RFM/" + local(inverse.tag)
    first = first_pixel_index(profile)
    md: dict[str, Any] = {}
    for key in ("LAT_OFF", "LONG_OFF", "HEIGHT_OFF", "LINE_SCALE", "SAMP_SCALE",
                "LAT_SCALE", "LONG_SCALE", "HEIGHT_SCALE"):
        md[key] = require_text(validity, key, origin, "Global_RFM/RFM_Validity")
    raw_off = {}
    for key in ("LINE_OFF", "SAMP_OFF"):
        raw = require_text(validity, key, origin, "Global_RFM/RFM_Validity")
        raw_off[key] = parse_number(raw, origin, key)
        md[key] = raw_off[key] - first
    for key in _COEFF:
        md[key] = _coeffs(inverse, key, origin, inv_where)

    extras: dict[str, Any] = {
        "dimap_version": version,
        "dimap_profile": profile,
        "original_first_pixel": first,
        "original_offsets": raw_off,
    }
    direct = child(grfm, "ImagetoGround_Values" if v3 else "Direct_Model")
    if direct is not None:
        names = (("LON_NUM_COEFF", "LON_DEN_COEFF", "LAT_NUM_COEFF", "LAT_DEN_COEFF") if v3 else
                 ("SAMP_NUM_COEFF", "SAMP_DEN_COEFF", "LINE_NUM_COEFF", "LINE_DEN_COEFF"))
        try:
            values = [[parse_number(t, origin, n) for t in _coeffs(direct, n, origin, "direct")]
                      for n in names]
        except RPCFormatError:
            values = None
        if values is not None:
            extras["direct_model"] = dict(
                zip(("LON_NUM_COEFF", "LON_DEN_COEFF", "LAT_NUM_COEFF", "LAT_DEN_COEFF"),
                    values, strict=True)
            )
    for el, keys in ((inverse, ("ERR_BIAS_ROW", "ERR_BIAS_COL")),
                     (direct, ("ERR_BIAS_X", "ERR_BIAS_Y", "ERR_BIAS_LON", "ERR_BIAS_LAT"))):
        for k in keys:
            t = child_text(el, k) if el is not None else None
            if t:
                try:
                    extras.setdefault("dimap_err_bias", {})[k] = float(t)
                except ValueError:
                    pass
    # validity domains (image one in the file's own convention)
    img_dom = child(validity, "ImagetoGround_Validity_Domain") if v3 else child(
        validity, "Direct_Model_Validity_Domain")
    gnd_dom = child(validity, "GroundtoImage_Validity_Domain") if v3 else child(
        validity, "Inverse_Model_Validity_Domain")
    img_v, gnd_v = _validity_numbers(img_dom), _validity_numbers(gnd_dom)
    if img_v:
        extras["image_validity"] = img_v
    if gnd_v:
        extras["ground_validity"] = gnd_v
    # No raster size: the validity domains are not the image (e.g. FIRST_COL=-1341 in some
    # Pleiades files); a standalone RPC's image domain is its normalisation box.
    return RawModel(
        metadata=md, fmt="dimap_v3" if v3 else "dimap_v2",
        sensor=_sensor_from_name(path.name, profile), extras=extras,
    )


def read_dimap_v1(path: Path, root, origin: str) -> RawModel:
    """CNES DIMAP v1 (``PHR_Dimap_Document``) F_COL/F_ROW arrays -> RawModel."""
    grfm = find_first(root, "Global_RFM")
    if grfm is None:
        raise RPCFormatError(f"{origin}: DIMAP v1 document without Global_RFM (no RPC).")
    inverse = child(grfm, "Inverse_Model")
    validity = child(grfm, "RFM_Validity")
    if inverse is None or validity is None:
        raise RPCFormatError(f"{origin}: missing Global_RFM/Inverse_Model or RFM_Validity.")

    def array(el, name: str) -> list[float]:
        text = require_text(el, name, origin, f"Global_RFM/{local(el.tag)}")
        vals = [parse_number(t, origin, name) for t in text.split()]
        if len(vals) != 40:
            raise RPCFormatError(
                f"{origin}: {name} has {len(vals)} values, expected 40 (20 numerator + 20 "
                f"denominator)."
            )
        return vals

    def ab(name: str) -> tuple[float, float]:
        el = child(validity, name)
        if el is None:
            raise RPCFormatError(f"{origin}: missing XML element RFM_Validity/{name}.")
        a = parse_number(require_text(el, "A", origin, f"RFM_Validity/{name}"), origin, name)
        b = parse_number(require_text(el, "B", origin, f"RFM_Validity/{name}"), origin, name)
        return a, b  # (scale, offset)

    f_col, f_row = array(inverse, "F_COL"), array(inverse, "F_ROW")
    (lon_s, lon_o), (lat_s, lat_o), (alt_s, alt_o) = ab("Lon"), ab("Lat"), ab("Alt")
    (col_s, col_o), (row_s, row_o) = ab("Col"), ab("Row")
    img_v = _validity_numbers(child(validity, "Direct_Model_Validity_Domain"))
    first = img_v.get("FIRST_COL", 1.0)
    if img_v.get("FIRST_ROW", first) != first or first not in (0.0, 1.0):
        raise RPCFormatError(
            f"{origin}: unexpected Direct_Model_Validity_Domain FIRST_ROW/FIRST_COL {img_v}."
        )
    md: dict[str, Any] = {
        "LINE_OFF": row_o - first, "SAMP_OFF": col_o - first,
        "LAT_OFF": lat_o, "LONG_OFF": lon_o, "HEIGHT_OFF": alt_o,
        "LINE_SCALE": row_s, "SAMP_SCALE": col_s,
        "LAT_SCALE": lat_s, "LONG_SCALE": lon_s, "HEIGHT_SCALE": alt_s,
        "LINE_NUM_COEFF": f_row[:20], "LINE_DEN_COEFF": f_row[20:],
        "SAMP_NUM_COEFF": f_col[:20], "SAMP_DEN_COEFF": f_col[20:],
    }
    extras: dict[str, Any] = {
        "dimap_version": "1",
        "original_first_pixel": first,
        "original_offsets": {"LINE_OFF": row_o, "SAMP_OFF": col_o},
        "image_validity": img_v,
    }
    direct = child(grfm, "Direct_Model")
    if direct is not None:
        try:
            f_lon, f_lat = array(direct, "F_LON"), array(direct, "F_LAT")
            extras["direct_model"] = {
                "LON_NUM_COEFF": f_lon[:20], "LON_DEN_COEFF": f_lon[20:],
                "LAT_NUM_COEFF": f_lat[:20], "LAT_DEN_COEFF": f_lat[20:],
            }
        except RPCFormatError:
            pass
    dims = find_first(root, "Raster_Dimensions")
    width = positive_int(child_text(dims, "NCOLS")) if dims is not None else None
    height = positive_int(child_text(dims, "NROWS")) if dims is not None else None
    name = child_text(find_first(root, "Dataset_Identification"), "DATASET_NAME") or ""
    m = re.match(r"^DS_([A-Z]+[0-9][A-Z0-9]*)_(\d{8})(\d{6})?", name)
    sensor = m.group(1) if m else None
    if m:
        extras["dataset_name"] = name
    for tag in ("Ephemeris", "Attitudes", "Satellite_Attitudes", "Points"):
        if find_first(root, tag) is not None:
            extras.setdefault("physical_model_sections", []).append(tag)
    return RawModel(metadata=md, fmt="dimap_v1", width=width, height=height, sensor=sensor,
                    extras=extras)


def _rpc_component_hrefs(root) -> list[str]:
    out = []
    for el in root.iter():
        if local(el.tag) != "Component":
            continue
        title = (child_text(el, "COMPONENT_TITLE") or "").upper()
        path_el = child(el, "COMPONENT_PATH")
        if "RPC" in title and path_el is not None and path_el.get("href"):
            href = path_el.get("href")
            if href not in out:
                out.append(href)
    return out


def read_dimap_product(path: Path, root, origin: str) -> RawModel:
    """A DIMAP v2/v3 product file (``DIM_*.XML``): its RPC component + size/mission/time."""
    hrefs = _rpc_component_hrefs(root)
    candidates = [path.parent / h for h in hrefs]
    if path.name.upper().startswith("DIM_"):
        stem = path.name[4:]
        stem = stem[: stem.rfind(".")] if "." in stem else stem
        candidates += [path.parent / f"RPC_{stem}.XML", path.parent / f"RPC_{stem}.xml"]
    rpc_path = next((c for c in candidates if c.is_file()), None)
    if rpc_path is None:
        wanted = ", ".join(hrefs) if hrefs else "no RPC component is listed"
        raise RPCFormatError(
            f"{origin}: DIMAP product metadata without its RPC file ({wanted}); put the RPC_*.XML "
            f"beside it or give the RPC file itself."
        )
    rpc_root = parse_xml_file(rpc_path, str(rpc_path))
    if find_first(rpc_root, "Global_RFM") is None:
        raise RPCFormatError(f"{origin}: referenced RPC file {rpc_path} holds no Global_RFM.")
    raw = read_dimap_rpc(rpc_path, rpc_root, str(rpc_path))
    dims = find_first(root, "Raster_Dimensions")
    w = positive_int(child_text(dims, "NCOLS")) if dims is not None else None
    h = positive_int(child_text(dims, "NROWS")) if dims is not None else None
    if w is not None and h is not None:
        raw.width, raw.height = w, h
    strip = find_first(root, "Strip_Source")
    mission, index = child_text(strip, "MISSION"), child_text(strip, "MISSION_INDEX")
    if mission:
        raw.sensor = f"{mission}{index or ''}".replace(" ", "")
    date, time = child_text(strip, "IMAGING_DATE"), child_text(strip, "IMAGING_TIME")
    if date:
        raw.extras["acquisition_time"] = f"{date}T{time}" if time else date
    raw.extras["rpc_file"] = str(rpc_path)
    raw.extras["dimap_product_file"] = str(path)
    return raw


def dimap_kind(root) -> str:
    """'rpc' (v2/v3 RPC file), 'v1' (PHR DIMAP v1 with RFM), 'product' (DIM_*), or 'other'."""
    tag = local(root.tag)
    grfm = find_first(root, "Global_RFM")
    if tag in ("PHR_Dimap_Document", "PHR_DIMAP_Document"):
        return "v1" if grfm is not None else "other"
    if grfm is not None and child(grfm, "RFM_Validity") is not None:
        return "rpc"
    if _rpc_component_hrefs(root):
        return "product"
    return "other"
