"""Hand-parsed RPC formats GDAL cannot read: OSSIM/OTB ``.geom``, CNES Euclidium, JSON dicts
(rpcm/s2p/Sat-NeRF, VisSat), orthority YAML, EnMAP L1B ``METADATA.XML`` (one RPC per band).

Pixel conventions (each checked in ``tests/core/test_rpc_io*.py`` against GDAL's reading of
another file of the same image, where the data has one):

- ``.geom`` (``ossimRpcModel``/``ossimPleiadesModel``, ``polynomial_format: B``): GDAL's
  convention (0-based pixel centres; e.g. the Nice Pleiades ``.geom`` LINE_OFF = DIMAP's - 1).
  ``polynomial_format: A`` coefficients are reordered to RPC00B.
- Euclidium (``LocalisateurFR_Inverse``/``_Directe``): image coordinates have their origin at the
  top-left *corner* (first pixel centre = 0.5, 0.5, like GDAL pixel coordinates), so
  SAMP_OFF = XOUT_OFFSET - 0.5. Monomials are listed explicitly (DEGRE_X/Y/Z) and mapped to
  RPC00B by exponent. A direct (image->ground) file is read together with its ``_inv``/``_dir``
  sibling; alone it cannot give a ground->image RPC.
- rpcm/s2p/Sat-NeRF JSON (``row_offset``...), VisSat JSON (``rowOff``...), orthority YAML
  (``line_off``...): written from GDAL/DigitalGlobe values, RPC00B order, GDAL offsets.
- EnMAP (``ROW_OFF``/``COL_OFF``/``ROW_NUM_01``...): passed unchanged (as rpcm and EnPT do); the
  file states no pixel convention and there is no GDAL reading to compare with.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from ..errors import InputError, RPCFormatError
from .formats_common import (
    RPC00A_EXPONENTS,
    RPC00B_EXPONENTS,
    RawModel,
    find_first,
    local,
    parse_number,
    positive_int,
    reorder_terms,
)

# ---------------------------------------------------------------------- OSSIM keyword list


def looks_like_geom(text: str) -> bool:
    return re.search(r"(?m)^\s*(?:[\w.]*\.)?line_num_coeff_0?0\s*:", text) is not None


def read_geom(path: Path, text: str, origin: str) -> RawModel:
    """OSSIM/OTB keyword list (``key:  value`` lines) with an RPC model."""
    kwl: dict[str, str] = {}
    for line in text.splitlines():
        if ":" not in line:
            continue
        k, v = line.split(":", 1)
        kwl[k.strip()] = v.strip()
    prefix = ""
    for k in kwl:
        m = re.match(r"^(.*?)line_num_coeff_0?0$", k)
        if m:
            prefix = m.group(1)
            break

    def get(name: str) -> str:
        for cand in (prefix + name, name):
            if cand in kwl and kwl[cand] != "":
                return kwl[cand]
        raise RPCFormatError(f"{origin}: missing keyword {prefix + name}.")

    fmt_letter = kwl.get(prefix + "polynomial_format", "B").strip().upper() or "B"
    if fmt_letter not in ("A", "B"):
        raise RPCFormatError(f"{origin}: unknown polynomial_format {fmt_letter!r} (A or B).")
    md: dict[str, Any] = {}
    for key in ("line_off", "samp_off", "lat_off", "long_off", "height_off",
                "line_scale", "samp_scale", "lat_scale", "long_scale", "height_scale"):
        md[key.upper()] = get(key)
    for axis in ("line", "samp"):
        for nd in ("num", "den"):
            key = f"{axis.upper()}_{nd.upper()}_COEFF"
            vals = []
            for j in range(20):
                name = f"{axis}_{nd}_coeff_{j:02d}"
                try:
                    raw = get(name)
                except RPCFormatError:
                    raw = get(f"{axis}_{nd}_coeff_{j}")
                vals.append(parse_number(raw, origin, key))
            if fmt_letter == "A":
                vals = reorder_terms(vals, RPC00A_EXPONENTS, origin, key)
            md[key] = vals
    width = positive_int(kwl.get(prefix + "number_samples"))
    height = positive_int(kwl.get(prefix + "number_lines"))
    size = kwl.get(prefix + "support_data.image_size") or kwl.get("support_data.image_size")
    if (width is None or height is None) and size:
        parts = size.split()
        if len(parts) == 2:
            width, height = positive_int(parts[0]), positive_int(parts[1])
    sensor = (kwl.get(prefix + "sensor") or kwl.get("support_data.sensorID") or "").replace(" ", "")
    extras: dict[str, Any] = {"ossim_type": kwl.get(prefix + "type"),
                              "polynomial_format": fmt_letter}
    for src, dst in (("support_data.image_date", "acquisition_time"), ("image_id", "image_id")):
        v = kwl.get(prefix + src) or kwl.get(src)
        if v:
            extras[dst] = v
    return RawModel(metadata=md, fmt="geom", width=width, height=height,
                    sensor=sensor or None, extras=extras)


# ---------------------------------------------------------------------- CNES Euclidium


def looks_like_euclidium(text: str) -> bool:
    return text.lstrip().startswith(">>") and "COEFF POLYNOME" in text


def _parse_euclidium(path: Path, origin: str) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="latin-1")
    except OSError as exc:
        raise InputError(f"{origin}: cannot read ({exc}).") from exc
    norm: dict[str, tuple[float, float]] = {}
    monomials: list[tuple[int, int, int]] = []
    coeffs: dict[str, list[float]] = {}
    info: dict[str, str] = {}
    current = None
    in_monomials = False
    for raw in text.replace("\r", "").split("\n"):
        line = raw.strip()
        if not line.startswith(">>"):
            continue
        line = line[2:].strip()
        if not line:
            continue
        m = re.match(r"^([XYZ](?:IN|OUT))_OFFSET\s*,\s*\1_SCALE\s*:\s*(\S+)\s+(\S+)", line)
        if m:
            norm[m.group(1)] = (parse_number(m.group(2), origin, m.group(1) + "_OFFSET"),
                                parse_number(m.group(3), origin, m.group(1) + "_SCALE"))
            continue
        if line.startswith("COEFF POLYNOME"):
            current = line.split()[-1]
            coeffs[current] = []
            in_monomials = False
            continue
        if line.startswith("DEGRE MONOMES"):
            in_monomials, current = True, None
            continue
        parts = line.split()
        if in_monomials and len(parts) == 3 and all(p.isdigit() for p in parts):
            monomials.append((int(parts[0]), int(parts[1]), int(parts[2])))
            continue
        if current is not None and len(parts) == 1:
            coeffs[current].append(parse_number(parts[0], origin, f"COEFF POLYNOME {current}"))
            continue
        if len(parts) >= 2 and parts[0].isupper() and not line.startswith("Validite"):
            info.setdefault(parts[0], " ".join(parts[1:]))
        m = re.match(r"^Validite ZIN_MIN ZIN_MAX\s*:\s*(\S+)\s+(\S+)", line)
        if m:
            info["ZIN_RANGE"] = f"{m.group(1)} {m.group(2)}"
    kind = info.get("TYPE_OBJET", "")
    for k in ("XIN", "YIN", "ZIN", "XOUT", "YOUT"):
        if k not in norm:
            raise RPCFormatError(f"{origin}: Euclidium file without {k}_OFFSET, {k}_SCALE.")
    for k in ("PXOUT", "QXOUT", "PYOUT", "QYOUT"):
        if k not in coeffs:
            raise RPCFormatError(f"{origin}: Euclidium file without COEFF POLYNOME {k}.")
    return {"norm": norm, "monomials": monomials, "coeffs": coeffs, "info": info, "kind": kind}


def _euclidium_sibling(path: Path, want: str) -> Path | None:
    """The ``_inv``/``_dir`` partner of an Euclidium file (``want`` = 'inv' or 'dir')."""
    other = "dir" if want == "inv" else "inv"
    name = path.name
    pat = re.compile(rf"(?i)([_\-.]|^rpc_?){other}(?=[_\-.])")
    cands = []
    for m in pat.finditer(name):
        cands.append(name[: m.start()] + m.group(1) + want + name[m.end():])
    for c in cands:
        p = path.with_name(c)
        if p.is_file() and p != path:
            return p
    return None


def read_euclidium(path: Path, origin: str) -> RawModel:
    """CNES Euclidium ``LocalisateurFR_Inverse`` (+ its ``_Directe`` sibling) -> RawModel."""
    parsed = _parse_euclidium(path, origin)
    is_inverse = "INVERSE" in parsed["kind"].upper() or parsed["info"].get("SENS_MODELE") == "1"
    extras: dict[str, Any] = {"euclidium_type": parsed["kind"]}
    if is_inverse:
        inv, inv_path, direct = parsed, path, None
        sib = _euclidium_sibling(path, "dir")
        if sib is not None:
            try:
                direct = _parse_euclidium(sib, str(sib))
                extras["direct_model_file"] = str(sib)
            except (RPCFormatError, InputError):
                direct = None
    else:
        sib = _euclidium_sibling(path, "inv")
        if sib is None:
            raise RPCFormatError(
                f"{origin}: Euclidium direct (image->ground) model only; the ground->image RPC is "
                f"in its '_inv' sibling, which is not beside it."
            )
        inv, inv_path, direct = _parse_euclidium(sib, str(sib)), sib, parsed
        extras["inverse_model_file"] = str(sib)
    o = str(inv_path)
    mon = inv["monomials"]
    if len(mon) != 20:
        raise RPCFormatError(f"{o}: Euclidium DEGRE MONOMES lists {len(mon)} terms, expected 20.")
    n = inv["norm"]
    md: dict[str, Any] = {
        # Euclidium image coordinates: corner origin (first pixel centre 0.5) -> minus 0.5
        "SAMP_OFF": n["XOUT"][0] - 0.5, "SAMP_SCALE": n["XOUT"][1],
        "LINE_OFF": n["YOUT"][0] - 0.5, "LINE_SCALE": n["YOUT"][1],
        "LONG_OFF": n["XIN"][0], "LONG_SCALE": n["XIN"][1],
        "LAT_OFF": n["YIN"][0], "LAT_SCALE": n["YIN"][1],
        "HEIGHT_OFF": n["ZIN"][0], "HEIGHT_SCALE": n["ZIN"][1],
    }
    for src, dst in (("PXOUT", "SAMP_NUM_COEFF"), ("QXOUT", "SAMP_DEN_COEFF"),
                     ("PYOUT", "LINE_NUM_COEFF"), ("QYOUT", "LINE_DEN_COEFF")):
        md[dst] = reorder_terms(inv["coeffs"][src], mon, o, f"COEFF POLYNOME {src}")
    info = inv["info"]
    extras["ground_frame"] = info.get("REP_TERRAIN")
    if "ZIN_RANGE" in info:
        extras["height_range"] = [float(v) for v in info["ZIN_RANGE"].split()]
    for k in ("MAX_ERR_X", "MAX_ERR_Y", "MOY_ERR_X", "MOY_ERR_Y"):
        if k in info:
            try:
                extras.setdefault("fit_error_px", {})[k] = float(info[k].split()[0])
            except ValueError:
                pass
    if direct is not None and len(direct["monomials"]) == 20:
        dn, dm = direct["norm"], direct["monomials"]
        try:
            extras["direct_model"] = {
                "LON_NUM_COEFF": reorder_terms(direct["coeffs"]["PXOUT"], dm, o, "PXOUT"),
                "LON_DEN_COEFF": reorder_terms(direct["coeffs"]["QXOUT"], dm, o, "QXOUT"),
                "LAT_NUM_COEFF": reorder_terms(direct["coeffs"]["PYOUT"], dm, o, "PYOUT"),
                "LAT_DEN_COEFF": reorder_terms(direct["coeffs"]["QYOUT"], dm, o, "QYOUT"),
                # normalisation of the direct model (image in 0-based pixel centres)
                "SAMP_OFF": dn["XIN"][0] - 0.5, "SAMP_SCALE": dn["XIN"][1],
                "LINE_OFF": dn["YIN"][0] - 0.5, "LINE_SCALE": dn["YIN"][1],
                "HEIGHT_OFF": dn["ZIN"][0], "HEIGHT_SCALE": dn["ZIN"][1],
                "LONG_OFF": dn["XOUT"][0], "LONG_SCALE": dn["XOUT"][1],
                "LAT_OFF": dn["YOUT"][0], "LAT_SCALE": dn["YOUT"][1],
            }
        except RPCFormatError:
            pass
    return RawModel(metadata=md, fmt="euclidium", extras=extras)


# ---------------------------------------------------------------------- JSON

_RPCM_KEYS = {
    "LINE_OFF": "row_offset", "SAMP_OFF": "col_offset", "LAT_OFF": "lat_offset",
    "LONG_OFF": "lon_offset", "HEIGHT_OFF": "alt_offset", "LINE_SCALE": "row_scale",
    "SAMP_SCALE": "col_scale", "LAT_SCALE": "lat_scale", "LONG_SCALE": "lon_scale",
    "HEIGHT_SCALE": "alt_scale", "LINE_NUM_COEFF": "row_num", "LINE_DEN_COEFF": "row_den",
    "SAMP_NUM_COEFF": "col_num", "SAMP_DEN_COEFF": "col_den",
}
_VISSAT_KEYS = {
    "LINE_OFF": "rowOff", "SAMP_OFF": "colOff", "LAT_OFF": "latOff", "LONG_OFF": "lonOff",
    "HEIGHT_OFF": "altOff", "LINE_SCALE": "rowScale", "SAMP_SCALE": "colScale",
    "LAT_SCALE": "latScale", "LONG_SCALE": "lonScale", "HEIGHT_SCALE": "altScale",
    "LINE_NUM_COEFF": "rowNum", "LINE_DEN_COEFF": "rowDen", "SAMP_NUM_COEFF": "colNum",
    "SAMP_DEN_COEFF": "colDen",
}


def _map_keys(rpc: dict, table: dict[str, str], origin: str) -> dict[str, Any]:
    md: dict[str, Any] = {}
    for gdal_key, key in table.items():
        if key not in rpc:
            raise RPCFormatError(f"{origin}: RPC field {key} ({gdal_key}) is missing.")
        md[gdal_key] = rpc[key]
    return md


def _json_kind(rpc: Any) -> str | None:
    if not isinstance(rpc, dict):
        return None
    if "row_offset" in rpc or "row_num" in rpc:
        return "json_rpcm"
    if "rowOff" in rpc or "rowNum" in rpc:
        return "json_vissat"
    if any(k.upper() == "LINE_NUM_COEFF" for k in rpc):
        return "json_gdal"
    return None


def _json_model(meta: dict, origin: str, entry: str | None) -> RawModel:
    rpc = meta["rpc"] if isinstance(meta.get("rpc"), dict) else meta
    kind = _json_kind(rpc)
    if kind == "json_rpcm":
        md = _map_keys(rpc, _RPCM_KEYS, origin)
    elif kind == "json_vissat":
        md = _map_keys(rpc, _VISSAT_KEYS, origin)
    elif kind == "json_gdal":
        md = {k.upper(): v for k, v in rpc.items()}
    else:
        raise RPCFormatError(f"{origin}: JSON without an RPC dictionary.")
    for k in ("ERR_BIAS", "ERR_RAND"):
        for cand in (k, k.lower()):
            if cand in rpc:
                md[k] = rpc[cand]
    width = positive_int(meta.get("width"))
    height = positive_int(meta.get("height"))
    extras: dict[str, Any] = {}
    for src, dst in (("acquisition_date", "acquisition_time"), ("capTime", "acquisition_time"),
                     ("img", "image"), ("min_alt", "min_alt"), ("max_alt", "max_alt"),
                     ("sun_elevation", "sun_elevation"), ("sun_azimuth", "sun_azimuth"),
                     ("sunElev", "sun_elevation"), ("sunAzim", "sun_azimuth"),
                     ("satElev", "sat_elevation"), ("satAzim", "sat_azimuth")):
        if src in meta and dst not in extras:
            extras[dst] = meta[src]
    if isinstance(meta.get("keypoints"), dict):
        kp = meta["keypoints"].get("2d_coordinates")
        if isinstance(kp, list):
            extras["keypoints"] = len(kp)
    inverse = {k: rpc[k] for k in ("lat_num", "lat_den", "lon_num", "lon_den") if k in rpc}
    if inverse:
        extras["rpcm_inverse_terms"] = sorted(inverse)
    sensor = meta.get("sensor_id") or meta.get("sensor") or rpc.get("sensor_id")
    if sensor is None and entry:
        m = re.search(r"(WV0[1-4]|GE01|QB02|IK02)", entry)
        sensor = m.group(1) if m else None
    return RawModel(metadata=md, fmt=kind, width=width, height=height,
                    sensor=str(sensor) if sensor else None, extras=extras, entry=entry)


def read_json(path: Path, origin: str) -> list[RawModel]:
    """rpcm/Sat-NeRF or VisSat JSON (one model) or a VisSat ``metas.json`` (one per image)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RPCFormatError(f"{origin}: not a readable JSON file ({exc}).") from exc
    if not isinstance(data, dict):
        raise RPCFormatError(f"{origin}: JSON without an RPC dictionary (top level is a list).")
    if _json_kind(data.get("rpc")) or _json_kind(data):
        return [_json_model(data, origin, None)]
    entries = {k: v for k, v in data.items()
               if isinstance(v, dict) and _json_kind(v.get("rpc", v))}
    if entries:
        return [_json_model(v, f"{origin} [{k}]", k) for k, v in entries.items()]
    raise RPCFormatError(
        f"{origin}: JSON without an RPC (expected an 'rpc' dictionary with rpcm keys "
        f"row_offset..., VisSat keys rowOff..., or GDAL keys LINE_OFF...)."
    )


# ---------------------------------------------------------------------- orthority YAML


def looks_like_orthority(text: str) -> bool:
    return re.search(r"(?m)^\s+rpc:\s*$", text) is not None and "line_num_coeff" in text


def read_orthority_yaml(path: Path, origin: str) -> list[RawModel]:
    """orthority ``rpc_param.yaml``: ``{image: {im_size: [w, h], rpc: {line_off...}}}``."""
    try:
        import yaml  # python3-yaml (Debian); only needed for this format
    except ImportError as exc:  # pragma: no cover
        raise RPCFormatError(
            f"{origin}: reading orthority YAML needs PyYAML (apt-get install python3-yaml)."
        ) from exc
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise RPCFormatError(f"{origin}: not a readable YAML file ({exc}).") from exc
    if not isinstance(data, dict):
        raise RPCFormatError(f"{origin}: YAML without RPC entries.")
    out = []
    for name, meta in data.items():
        if not isinstance(meta, dict) or not isinstance(meta.get("rpc"), dict):
            continue
        rpc = meta["rpc"]
        md = {k.upper(): v for k, v in rpc.items()}
        size = meta.get("im_size")
        w = h = None
        if isinstance(size, (list, tuple)) and len(size) == 2:
            w, h = positive_int(size[0]), positive_int(size[1])
        out.append(RawModel(metadata=md, fmt="orthority_yaml", width=w, height=h,
                            entry=str(name), extras={"image": str(name)}))
    if not out:
        raise RPCFormatError(f"{origin}: YAML without RPC entries ('<image>: rpc: ...').")
    return out


# ---------------------------------------------------------------------- EnMAP


def is_enmap_root(root) -> bool:
    rpc = find_first(root, "RPC")
    return rpc is not None and any(local(c.tag) == "bandID" for c in rpc)


def read_enmap(root, origin: str) -> list[RawModel]:
    """EnMAP L1B ``METADATA.XML``: one RPC per band (``RPC/bandID[@number]``)."""
    rpc = find_first(root, "RPC")
    el = find_first(root, "widthOfScene")
    width = positive_int(el.text) if el is not None and el.text else None
    el = find_first(root, "heightOfScene")
    height = positive_int(el.text) if el is not None and el.text else None
    n_vnir = None
    el = find_first(root, "numberOfVNIRBands")
    if el is not None and el.text:
        n_vnir = positive_int(el.text)
    mapping = {"ROW_OFF": "LINE_OFF", "COL_OFF": "SAMP_OFF", "LAT_OFF": "LAT_OFF",
               "LONG_OFF": "LONG_OFF", "HEIGHT_OFF": "HEIGHT_OFF", "ROW_SCALE": "LINE_SCALE",
               "COL_SCALE": "SAMP_SCALE", "LAT_SCALE": "LAT_SCALE", "LONG_SCALE": "LONG_SCALE",
               "HEIGHT_SCALE": "HEIGHT_SCALE"}
    out = []
    for band_el in rpc:
        if local(band_el.tag) != "bandID":
            continue
        number = band_el.get("number")
        o = f"{origin} [band {number}]"
        values = {local(c.tag): (c.text or "").strip() for c in band_el}
        md: dict[str, Any] = {}
        for src, dst in mapping.items():
            if src not in values:
                raise RPCFormatError(f"{o}: RPC field {src} is missing.")
            md[dst] = values[src]
        for src, dst in (("ROW_NUM", "LINE_NUM_COEFF"), ("ROW_DEN", "LINE_DEN_COEFF"),
                         ("COL_NUM", "SAMP_NUM_COEFF"), ("COL_DEN", "SAMP_DEN_COEFF")):
            keys = [f"{src}_{j:02d}" for j in range(1, 21)]
            missing = [k for k in keys if k not in values]
            if missing:
                raise RPCFormatError(f"{o}: RPC field {missing[0]} is missing.")
            md[dst] = [values[k] for k in keys]
        extras: dict[str, Any] = {"band": int(number) if number and number.isdigit() else number}
        detector = None
        if n_vnir is not None and number and number.isdigit():
            detector = "VNIR" if int(number) <= n_vnir else "SWIR"
            extras["detector"] = detector
        out.append(RawModel(metadata=md, fmt="enmap", width=width, height=height,
                            sensor="EnMAP HSI" + (f" {detector}" if detector else ""),
                            extras=extras, entry=f"band_{number}"))
    if not out:
        raise RPCFormatError(f"{origin}: EnMAP metadata without RPC/bandID blocks.")
    return out


__all__ = [
    "RPC00B_EXPONENTS", "looks_like_geom", "read_geom", "looks_like_euclidium", "read_euclidium",
    "read_json", "looks_like_orthority", "read_orthority_yaml", "is_enmap_root", "read_enmap",
]
