"""Shared helpers of the RPC file readers (:mod:`egsm.core.rpc.io` and ``formats_*``).

Everything here is internal. A reader returns :class:`RawModel` objects: the RPC in GDAL's ``RPC``
metadata-domain form (values may still be numbers, lists or GDAL strings with units), which
:mod:`egsm.core.rpc.io` normalises (lossless ``repr`` strings) and validates.

RPC00B term order (GDAL, NITF STDI-0002 RPC00B), ``L`` = normalised longitude, ``P`` = latitude,
``H`` = height::

    1, L, P, H, LP, LH, PH, L², P², H², PLH, L³, LP², LH², L²P, P³, PH², L²H, P²H, H³
"""

from __future__ import annotations

import logging
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..errors import RPCFormatError

_log = logging.getLogger(__name__)

#: Scalar keys of GDAL's RPC metadata domain, in GDAL's order.
SCALAR_KEYS = (
    "LINE_OFF", "SAMP_OFF", "LAT_OFF", "LONG_OFF", "HEIGHT_OFF",
    "LINE_SCALE", "SAMP_SCALE", "LAT_SCALE", "LONG_SCALE", "HEIGHT_SCALE",
)
#: The four 20-term coefficient keys.
COEFF_KEYS = ("LINE_NUM_COEFF", "LINE_DEN_COEFF", "SAMP_NUM_COEFF", "SAMP_DEN_COEFF")
#: Optional scalar keys GDAL may return (NITF RPC00B, RPB, _RPC.TXT).
OPTIONAL_KEYS = ("ERR_BIAS", "ERR_RAND", "MIN_LONG", "MIN_LAT", "MAX_LONG", "MAX_LAT")
REQUIRED_KEYS = SCALAR_KEYS + COEFF_KEYS
ALL_KEYS = REQUIRED_KEYS + OPTIONAL_KEYS
SCALE_KEYS = ("LINE_SCALE", "SAMP_SCALE", "LAT_SCALE", "LONG_SCALE", "HEIGHT_SCALE")

#: Exponents (L, P, H) of the 20 RPC00B terms, in GDAL's order.
RPC00B_EXPONENTS: tuple[tuple[int, int, int], ...] = (
    (0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, 0, 1), (0, 1, 1),
    (2, 0, 0), (0, 2, 0), (0, 0, 2), (1, 1, 1), (3, 0, 0), (1, 2, 0), (1, 0, 2),
    (2, 1, 0), (0, 3, 0), (0, 1, 2), (2, 0, 1), (0, 2, 1), (0, 0, 3),
)
#: Exponents (L, P, H) of the 20 RPC00A terms (NITF RPC00A order, OSSIM ``polynomial_format: A``).
RPC00A_EXPONENTS: tuple[tuple[int, int, int], ...] = (
    (0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, 0, 1), (0, 1, 1),
    (1, 1, 1), (2, 0, 0), (0, 2, 0), (0, 0, 2), (3, 0, 0), (2, 1, 0), (2, 0, 1),
    (1, 2, 0), (0, 3, 0), (0, 2, 1), (1, 0, 2), (0, 1, 2), (0, 0, 3),
)

_LEADING_NUMBER = re.compile(r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)")


@dataclass
class RawModel:
    """One RPC as a reader found it (before normalisation/validation).

    ``metadata`` maps GDAL RPC-domain keys to numbers, 20-number sequences or GDAL strings (which
    may carry units, e.g. ``"1937.50 pixels"``; GDAL's ``CPLAtof`` ignores them and so do we).
    Offsets are already in GDAL's convention (0-based pixel centres). ``entry`` names the model
    inside a multi-model container (``None`` for single-model files).
    """

    metadata: dict[str, Any]
    fmt: str
    width: int | None = None
    height: int | None = None
    sensor: str | None = None
    extras: dict[str, Any] = field(default_factory=dict)
    entry: str | None = None


# ---------------------------------------------------------------------- numbers
def parse_number(value: Any, origin: str, key: str) -> float:
    """A float from a number or a GDAL-style string (leading number, trailing units ignored).

    Raises :class:`RPCFormatError` naming ``origin`` and ``key`` when there is no number.
    Non-finite values are returned (the validator reports them with a precise message).
    """
    if isinstance(value, bool):
        raise RPCFormatError(f"{origin}: RPC field {key} is not a number ({value!r}).")
    if isinstance(value, (int, float)):
        return float(value)
    text = str(value).strip()
    if not text:
        raise RPCFormatError(f"{origin}: RPC field {key} is empty.")
    first = text.split()[0]
    try:
        return float(first)
    except ValueError:
        pass
    m = _LEADING_NUMBER.match(text)
    if m is None:
        raise RPCFormatError(f"{origin}: RPC field {key} is not a number ({text[:60]!r}).")
    return float(m.group(1))


def parse_coefficients(value: Any, origin: str, key: str) -> list[float]:
    """A list of floats from a sequence or a whitespace/comma separated string (count unchecked)."""
    if isinstance(value, str):
        tokens = [t for t in re.split(r"[\s,;()]+", value.strip()) if t]
    elif isinstance(value, Iterable):
        tokens = list(value)
    else:
        raise RPCFormatError(f"{origin}: RPC field {key} is not a list of coefficients.")
    out = []
    for i, t in enumerate(tokens):
        out.append(parse_number(t, origin, f"{key}[{i + 1}]"))
    return out


def fmt_number(v: float) -> str:
    """Lossless shortest string of a float (Python ``repr``: round-trips exactly)."""
    return repr(float(v))


def fmt_coefficients(values: Sequence[float]) -> str:
    """20 coefficients as GDAL stores them: space separated, lossless."""
    return " ".join(fmt_number(v) for v in values)


def is_finite(v: float) -> bool:
    return math.isfinite(v)


# ---------------------------------------------------------------------- term orders
def reorder_terms(
    coeffs: Sequence[float],
    exponents: Sequence[tuple[int, int, int]],
    origin: str,
    key: str,
) -> list[float]:
    """Coefficients given for monomials ``exponents`` (L, P, H) -> RPC00B (GDAL) order.

    Every RPC00B monomial must appear exactly once; anything else is an
    :class:`RPCFormatError` naming the field.
    """
    if len(coeffs) != len(exponents):
        raise RPCFormatError(
            f"{origin}: RPC field {key} has {len(coeffs)} coefficients for {len(exponents)} terms."
        )
    index = {e: i for i, e in enumerate(exponents)}
    if len(index) != len(exponents) or set(index) != set(RPC00B_EXPONENTS):
        raise RPCFormatError(
            f"{origin}: RPC field {key}: the monomials are not the 20 cubic RPC00B terms."
        )
    return [float(coeffs[index[e]]) for e in RPC00B_EXPONENTS]


# ---------------------------------------------------------------------- XML
def parse_xml_file(path: str | os.PathLike, origin: str):
    """Parse an XML file safely (``defusedxml`` when installed; it is in Debian as
    ``python3-defusedxml``), returning the root element.

    Without defusedxml the standard library parser is used (Python >= 3.7.1 expat does not expand
    external entities, but is not hardened against entity-expansion bombs) and a debug message
    is logged. Parse errors -> :class:`RPCFormatError`.
    """
    try:
        from defusedxml import ElementTree as ET  # noqa: N817
        from defusedxml.common import DefusedXmlException
    except ImportError:  # pragma: no cover - depends on the platform
        import xml.etree.ElementTree as ET  # noqa: N817

        _log.debug("defusedxml not installed; parsing %s with xml.etree", origin)

        class DefusedXmlException(Exception):  # type: ignore[no-redef]
            pass

    try:
        return ET.parse(os.fspath(path)).getroot()
    except DefusedXmlException as exc:
        raise RPCFormatError(f"{origin}: refusing unsafe XML ({exc}).") from exc
    except Exception as exc:  # ParseError, UnicodeDecodeError...
        raise RPCFormatError(f"{origin}: not a well-formed XML file ({exc}).") from exc


def local(tag: str) -> str:
    """Tag without its ``{namespace}``."""
    return tag.rsplit("}", 1)[-1]


def find_first(root, name: str):
    """First element named ``name`` (namespace-agnostic, any depth), or None."""
    for el in root.iter():
        if local(el.tag) == name:
            return el
    return None


def child(el, name: str):
    """Direct child named ``name`` (namespace-agnostic), or None."""
    if el is None:
        return None
    for c in el:
        if local(c.tag) == name:
            return c
    return None


def child_text(el, name: str, default: str | None = None) -> str | None:
    c = child(el, name)
    if c is None or c.text is None:
        return default
    return c.text.strip()


def require_text(el, name: str, origin: str, where: str) -> str:
    """Text of child ``name`` of ``el`` or an RPCFormatError naming the XML path."""
    t = child_text(el, name)
    if t is None or t == "":
        raise RPCFormatError(f"{origin}: missing XML element {where}/{name}.")
    return t


def first_present(mapping: Mapping[str, Any], *keys: str) -> Any:
    for k in keys:
        if k in mapping and mapping[k] is not None:
            return mapping[k]
    return None


def positive_int(value: Any) -> int | None:
    """``int(value)`` when it is a positive integer-valued number, else None."""
    try:
        f = float(str(value).split()[0]) if isinstance(value, str) else float(value)
    except (TypeError, ValueError, IndexError):
        return None
    if not math.isfinite(f) or f <= 0 or f != int(f):
        return None
    return int(f)
