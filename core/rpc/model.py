"""The rational polynomial camera model (RPC00B), vectorized.

Conventions (see :mod:`egsm.core.conventions`):

- ``project(lon, lat, h) -> (sample, line)`` and ``localize(sample, line, h) -> (lon, lat)`` use
  GDAL pixel coordinates, (0, 0) = top-left corner of the top-left pixel. The raw polynomial value
  (0-based pixel centre, as in GDAL's ``RPC`` metadata domain) is shifted by +0.5, exactly as
  GDAL's RPC transformer does.
- Ground: WGS84 longitude/latitude in degrees, **ellipsoidal** height in metres. ``h`` may be a
  number, an array broadcastable with the other coordinates, or a height source (an object with
  ``heights(lon, lat) -> ndarray``, e.g. :class:`egsm.core.dem.DemHeightSource`): ``project`` then
  takes the height at the ground point and ``localize`` intersects the line of sight with the
  surface.
- Term order of the 20 cubic terms is RPC00B's (as GDAL's ``RPCComputeTerms``), with
  ``L`` = normalised longitude, ``P`` = normalised latitude, ``H`` = normalised height:
  ``1 L P H LP LH PH L² P² H² PLH L³ LP² LH² L²P P³ PH² L²H P²H H³``.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..conventions import RPC_PIXEL_SHIFT
from ..errors import ConvergenceError, EgsmWarning, InputError, RPCFormatError
from ._kernels import kernels

#: GDAL RPC metadata keys of the ten normalisation parameters, in a fixed order.
OFFSET_SCALE_KEYS = (
    "LINE_OFF", "SAMP_OFF", "LAT_OFF", "LONG_OFF", "HEIGHT_OFF",
    "LINE_SCALE", "SAMP_SCALE", "LAT_SCALE", "LONG_SCALE", "HEIGHT_SCALE",
)
COEFF_KEYS = ("LINE_NUM_COEFF", "LINE_DEN_COEFF", "SAMP_NUM_COEFF", "SAMP_DEN_COEFF")
OPTIONAL_KEYS = ("ERR_BIAS", "ERR_RAND", "MIN_LONG", "MIN_LAT", "MAX_LONG", "MAX_LAT")

#: Points per chunk in the vectorized kernels (bounds temporary memory to ~100 MB).
_CHUNK = 1 << 18


@runtime_checkable
class HeightSource(Protocol):
    """Anything giving WGS84 ellipsoidal heights (m) at WGS84 lon/lat (deg); NaN where unknown."""

    def heights(self, lon: np.ndarray, lat: np.ndarray) -> np.ndarray: ...


def rpc_terms(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The 20 RPC00B terms of normalised (lon, lat, h) = (x, y, z); shape ``(20,) + x.shape``."""
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    one = np.ones_like(x)
    return np.stack([
        one, x, y, z, xy, xz, yz, xx, yy, zz,
        xy * z, xx * x, x * yy, x * zz, xx * y, yy * y, y * zz, xx * z, yy * z, zz * z,
    ])


def rpc_terms_dxdy(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Derivatives of :func:`rpc_terms` with respect to normalised lon ``x`` and lat ``y``."""
    zero, one = np.zeros_like(x), np.ones_like(x)
    xx, yy, zz = x * x, y * y, z * z
    dx = np.stack([
        zero, one, zero, zero, y, z, zero, 2 * x, zero, zero,
        y * z, 3 * xx, yy, zz, 2 * x * y, zero, zero, 2 * x * z, zero, zero,
    ])
    dy = np.stack([
        zero, zero, one, zero, x, zero, z, zero, 2 * y, zero,
        x * z, zero, 2 * x * y, zero, xx, 3 * yy, zz, zero, 2 * y * z, zero,
    ])
    return dx, dy


def _as_float(md: Mapping[str, Any], key: str, origin: str) -> float:
    if key not in md:
        raise RPCFormatError(f"{origin}: RPC field {key} is missing.")
    try:
        value = float(str(md[key]).split()[0])
    except (ValueError, IndexError) as exc:
        raise RPCFormatError(f"{origin}: RPC field {key}={md[key]!r} is not a number.") from exc
    if not np.isfinite(value):
        raise RPCFormatError(f"{origin}: RPC field {key} is {value} (must be finite).")
    return value


def _as_coeffs(md: Mapping[str, Any], key: str, origin: str) -> np.ndarray:
    if key not in md:
        raise RPCFormatError(f"{origin}: RPC field {key} is missing.")
    raw = md[key]
    try:
        values = np.array(
            [float(v) for v in (raw.split() if isinstance(raw, str) else raw)], dtype=float
        )
    except ValueError as exc:
        raise RPCFormatError(f"{origin}: RPC field {key} holds a non-numeric term.") from exc
    if values.shape != (20,):
        raise RPCFormatError(f"{origin}: RPC field {key} has {values.size} terms, expected 20.")
    bad = ~np.isfinite(values)
    if bad.any():
        raise RPCFormatError(
            f"{origin}: RPC field {key} term {int(np.flatnonzero(bad)[0]) + 1} is not finite."
        )
    return values


@dataclass(frozen=True)
class LocalizeResult:
    """Full output of :meth:`RPCModel.localize_full` (arrays of the broadcast shape)."""

    lon: np.ndarray
    lat: np.ndarray
    h: np.ndarray
    converged: np.ndarray
    iterations: int


@dataclass(frozen=True, eq=False)
class RPCModel:
    """An RPC00B model (GDAL's metadata-domain convention for the parameters).

    Construct with :meth:`read` (any file GDAL or egsm understands) or :meth:`from_gdal_metadata`.
    Instances are immutable; :meth:`with_correction_grid` returns a new model.

    Attributes ``line_off``, ``samp_off`` are raw RPC offsets (0-based pixel centres); ``width`` and
    ``height`` the raster size in pixels when known (``None`` for a standalone RPC file, then the
    image domain is the RPC normalisation box).
    """

    line_off: float
    samp_off: float
    lat_off: float
    lon_off: float
    height_off: float
    line_scale: float
    samp_scale: float
    lat_scale: float
    lon_scale: float
    height_scale: float
    line_num: np.ndarray
    line_den: np.ndarray
    samp_num: np.ndarray
    samp_den: np.ndarray
    width: int | None = None
    height: int | None = None
    sensor: str | None = None
    source: str | None = None
    fmt: str | None = None
    extras: Mapping[str, Any] = field(default_factory=dict)
    optional: Mapping[str, float] = field(default_factory=dict)
    correction_grid: Any = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_gdal_metadata(
        cls,
        md: Mapping[str, Any],
        *,
        width: int | None = None,
        height: int | None = None,
        sensor: str | None = None,
        source: str | None = None,
        fmt: str | None = None,
        extras: Mapping[str, Any] | None = None,
    ) -> RPCModel:
        """Build from a GDAL ``RPC`` metadata-domain dict; validates every field.

        Raises :class:`RPCFormatError` naming ``source`` and the field for missing, non-numeric or
        non-finite terms, zero scales, wrong coefficient counts or a vanishing denominator.
        """
        origin = source or "RPC metadata"
        vals = {k: _as_float(md, k, origin) for k in OFFSET_SCALE_KEYS}
        for k in OFFSET_SCALE_KEYS[5:]:
            if vals[k] == 0.0:
                raise RPCFormatError(f"{origin}: RPC field {k} is zero (scales must be non-zero).")
        coeffs = {k: _as_coeffs(md, k, origin) for k in COEFF_KEYS}
        for k in ("LINE_DEN_COEFF", "SAMP_DEN_COEFF"):
            if not np.any(coeffs[k]):
                raise RPCFormatError(f"{origin}: RPC field {k} is all zeros (denominator).")
        optional = {}
        for k in OPTIONAL_KEYS:
            if k in md and str(md[k]).strip() != "":
                try:
                    optional[k] = float(str(md[k]).split()[0])
                except ValueError:
                    pass
        for name, v in (("width", width), ("height", height)):
            if v is not None and int(v) <= 0:
                raise RPCFormatError(f"{origin}: raster {name} {v} must be positive.")
        model = cls(
            line_off=vals["LINE_OFF"], samp_off=vals["SAMP_OFF"], lat_off=vals["LAT_OFF"],
            lon_off=vals["LONG_OFF"], height_off=vals["HEIGHT_OFF"],
            line_scale=vals["LINE_SCALE"], samp_scale=vals["SAMP_SCALE"],
            lat_scale=vals["LAT_SCALE"], lon_scale=vals["LONG_SCALE"],
            height_scale=vals["HEIGHT_SCALE"],
            line_num=coeffs["LINE_NUM_COEFF"], line_den=coeffs["LINE_DEN_COEFF"],
            samp_num=coeffs["SAMP_NUM_COEFF"], samp_den=coeffs["SAMP_DEN_COEFF"],
            width=None if width is None else int(width),
            height=None if height is None else int(height),
            sensor=sensor, source=source, fmt=fmt, extras=dict(extras or {}), optional=optional,
        )
        den = model._den_at_centre()
        if not np.all(np.isfinite(den)) or np.any(np.abs(den) < 1e-12):
            raise RPCFormatError(f"{origin}: RPC denominator vanishes at the model centre.")
        return model

    @classmethod
    def read(
        cls,
        path: str | os.PathLike,
        *,
        correction_grid: str | os.PathLike | None = None,
        entry: str | None = None,
    ) -> RPCModel:
        """Read an RPC model from a raster (GeoTIFF/NITF/VRT...) or a standalone RPC file.

        ``correction_grid``: optional egsm correction-grid GeoTIFF applied by project/localize.
        ``entry``: which model of a multi-model container (e.g. a VisSat JSON) to take.
        """
        from .io import read_rpc_source

        src = read_rpc_source(path, entry=entry)
        model = cls.from_gdal_metadata(
            src.metadata, width=src.width, height=src.height, sensor=src.sensor,
            source=str(src.path), fmt=src.fmt, extras=src.extras,
        )
        if correction_grid is not None:
            from ..regen.grid import CorrectionGrid  # issue 6

            model = model.with_correction_grid(CorrectionGrid.read(correction_grid))
        return model

    def with_correction_grid(self, grid: Any) -> RPCModel:
        """A copy whose project/localize apply ``grid`` (true = RPC + grid(RPC))."""
        return replace(self, correction_grid=grid)

    def with_size(self, width: int, height: int) -> RPCModel:
        """A copy with the raster size set (image domain = the raster)."""
        return replace(self, width=int(width), height=int(height))

    # ------------------------------------------------------------------ metadata / I/O
    def to_gdal_metadata(self) -> dict[str, str]:
        """The GDAL ``RPC`` metadata-domain dict (0-based pixel-centre offsets), lossless repr."""
        def num(v: float) -> str:
            return repr(float(v))

        md = {
            "LINE_OFF": num(self.line_off), "SAMP_OFF": num(self.samp_off),
            "LAT_OFF": num(self.lat_off), "LONG_OFF": num(self.lon_off),
            "HEIGHT_OFF": num(self.height_off),
            "LINE_SCALE": num(self.line_scale), "SAMP_SCALE": num(self.samp_scale),
            "LAT_SCALE": num(self.lat_scale), "LONG_SCALE": num(self.lon_scale),
            "HEIGHT_SCALE": num(self.height_scale),
        }
        for key, arr in zip(COEFF_KEYS, self.coefficients, strict=True):
            md[key] = " ".join(num(v) for v in arr)
        for key, v in self.optional.items():
            md[key] = num(v)
        return md

    def write(self, path: str | os.PathLike, *, source_raster: str | None = None) -> None:
        """Write the model as ``*_RPC.TXT``/``*.txt`` (GDAL text), ``*.RPB``, ``.tif`` or ``.vrt``.

        A ``.tif`` gets a size-only (or ``source_raster`` pixel) GeoTIFF with RPC tags; a ``.vrt``
        references ``source_raster``'s pixels. Writes atomically; never touches the source.
        """
        from . import io

        p = os.fspath(path)
        low = p.lower()
        md = self.to_gdal_metadata()
        if low.endswith(".rpb"):
            io.write_rpb(p, md)
        elif low.endswith(".txt"):
            io.write_rpc_txt(p, md)
        elif low.endswith((".tif", ".tiff", ".vrt")):
            w, h = self.raster_size()
            io.write_raster_with_rpc(
                p, md, width=w, height=h, source_raster=source_raster,
                fmt="VRT" if low.endswith(".vrt") else "GTiff",
            )
        else:
            raise InputError(
                f"Cannot write an RPC to {p!r}: use a name ending in _RPC.TXT, .RPB, .tif or .vrt."
            )

    # ------------------------------------------------------------------ domain
    @property
    def coefficients(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(line_num, line_den, samp_num, samp_den), each of 20 terms."""
        return self.line_num, self.line_den, self.samp_num, self.samp_den

    @cached_property
    def _coeff_matrix(self) -> np.ndarray:
        return np.vstack(self.coefficients)

    @property
    def height_range(self) -> tuple[float, float]:
        """(min, max) ellipsoidal height of the RPC validity box, metres."""
        return (self.height_off - abs(self.height_scale), self.height_off + abs(self.height_scale))

    def raster_size(self) -> tuple[int, int]:
        """(width, height) in pixels: the raster's, else the extent of the normalisation box."""
        if self.width is not None and self.height is not None:
            return self.width, self.height
        s0, l0, s1, l1 = self.image_domain()
        return max(1, int(round(s1))), max(1, int(round(l1)))

    def image_domain(self) -> tuple[float, float, float, float]:
        """(s_min, l_min, s_max, l_max) in GDAL pixel coordinates.

        The raster extent when the size is known, else the RPC normalisation box
        ``OFF +- SCALE`` (raw, pixel-centre) shifted to GDAL pixels.
        """
        if self.width is not None and self.height is not None:
            return 0.0, 0.0, float(self.width), float(self.height)
        return self.validity_box()[:4]

    def validity_box(self, margin: float = 1.0) -> tuple[float, float, float, float, float, float]:
        """RPC normalisation box times ``margin``: (s0, l0, s1, l1, h0, h1), GDAL px / metres."""
        ss, ls, hs = abs(self.samp_scale), abs(self.line_scale), abs(self.height_scale)
        sh = RPC_PIXEL_SHIFT
        return (
            self.samp_off - margin * ss + sh, self.line_off - margin * ls + sh,
            self.samp_off + margin * ss + sh, self.line_off + margin * ls + sh,
            self.height_off - margin * hs, self.height_off + margin * hs,
        )

    # ------------------------------------------------------------------ kernels
    def _normalise_ground(self, lon, lat, h):
        dlon = np.asarray(lon, dtype=float) - self.lon_off
        # GDAL wraps the longitude difference into [-180, 180) (antimeridian scenes)
        dlon = np.where(dlon > 180.0, dlon - 360.0, np.where(dlon < -180.0, dlon + 360.0, dlon))
        x = dlon / self.lon_scale
        y = (np.asarray(lat, dtype=float) - self.lat_off) / self.lat_scale
        z = (np.asarray(h, dtype=float) - self.height_off) / self.height_scale
        return x, y, z

    def _den_at_centre(self) -> np.ndarray:
        t = rpc_terms(np.zeros(1), np.zeros(1), np.zeros(1))
        return np.array([self.line_den @ t, self.samp_den @ t]).ravel()

    def _eval_normalised(self, x, y, z) -> tuple[np.ndarray, np.ndarray]:
        """Normalised (line, sample) from normalised ground; 1-D inputs."""
        out_l = np.empty_like(x)
        out_s = np.empty_like(x)
        c = self._coeff_matrix
        k = kernels()
        if k is not None:
            k.project(
                np.ascontiguousarray(x), np.ascontiguousarray(y), np.ascontiguousarray(z),
                c, out_l, out_s,
            )
            return out_l, out_s
        for i in range(0, x.size, _CHUNK):
            sl = slice(i, i + _CHUNK)
            v = c @ rpc_terms(x[sl], y[sl], z[sl])
            out_l[sl] = v[0] / v[1]
            out_s[sl] = v[2] / v[3]
        return out_l, out_s

    @cached_property
    def _norm(self) -> np.ndarray:
        return np.array([
            self.lon_off, self.lon_scale, self.lat_off, self.lat_scale, self.height_off,
            self.height_scale, self.line_off, self.line_scale, self.samp_off, self.samp_scale,
        ])

    def project_raw(self, lon, lat, h) -> tuple[np.ndarray, np.ndarray]:
        """Ground -> image *without* the correction grid (the plain RPC), GDAL pixels."""
        k = kernels()
        if k is not None:
            lon_b, lat_b, h_b = np.broadcast_arrays(
                np.asarray(lon, float), np.asarray(lat, float), np.asarray(h, float)
            )
            shape = lon_b.shape
            flat = [np.ascontiguousarray(a).ravel() for a in (lon_b, lat_b, h_b)]
            samp, line = np.empty(flat[0].size), np.empty(flat[0].size)
            k.project_ground(*flat, self._norm, self._coeff_matrix, RPC_PIXEL_SHIFT, samp, line)
            return samp.reshape(shape), line.reshape(shape)
        x, y, z = np.broadcast_arrays(*self._normalise_ground(lon, lat, h))
        shape = x.shape
        ln, sn = self._eval_normalised(x.ravel(), y.ravel(), z.ravel())
        line = ln * self.line_scale + self.line_off + RPC_PIXEL_SHIFT
        samp = sn * self.samp_scale + self.samp_off + RPC_PIXEL_SHIFT
        return samp.reshape(shape), line.reshape(shape)

    def project(self, lon, lat, h) -> tuple[np.ndarray, np.ndarray]:
        """Ground (lon, lat deg; h ellipsoidal m, or a height source) -> image (sample, line) px.

        NaN in gives NaN out. With a correction grid, returns RPC + grid(RPC).
        """
        if isinstance(h, HeightSource):
            lon_a, lat_a = np.broadcast_arrays(np.asarray(lon, float), np.asarray(lat, float))
            h = h.heights(lon_a, lat_a)
            lon, lat = lon_a, lat_a
        s, l_ = self.project_raw(lon, lat, h)
        if self.correction_grid is not None:
            ds, dl = self.correction_grid.correction(s, l_, np.broadcast_to(
                np.asarray(h, float), s.shape))
            s, l_ = s + ds, l_ + dl
        return s, l_

    def _remove_grid(
        self, s: np.ndarray, l_: np.ndarray, h: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Raw RPC image coordinate r with r + grid(r, h) = (s, l): fixed point (grid is smooth)."""
        rs, rl = s.copy(), l_.copy()
        for _ in range(8):
            ds, dl = self.correction_grid.correction(rs, rl, h)
            ns, nl = s - ds, l_ - dl
            if np.nanmax(np.abs(ns - rs), initial=0) < 1e-9 and np.nanmax(
                np.abs(nl - rl), initial=0
            ) < 1e-9:
                rs, rl = ns, nl
                break
            rs, rl = ns, nl
        return rs, rl

    def jacobian_normalised(self, x, y, z):
        """Normalised (L, S) and d(L, S)/d(x, y) at normalised ground (1-D arrays)."""
        c = self._coeff_matrix
        t = rpc_terms(x, y, z)
        tx, ty = rpc_terms_dxdy(x, y, z)
        v, vx, vy = c @ t, c @ tx, c @ ty
        ln, sn = v[0] / v[1], v[2] / v[3]
        dl_dx = (vx[0] - ln * vx[1]) / v[1]
        dl_dy = (vy[0] - ln * vy[1]) / v[1]
        ds_dx = (vx[2] - sn * vx[3]) / v[3]
        ds_dy = (vy[2] - sn * vy[3]) / v[3]
        return ln, sn, dl_dx, dl_dy, ds_dx, ds_dy

    @cached_property
    def _inverse_poly(self) -> np.ndarray:
        """First-guess inverse: normalised (x, y) as cubic RPC polynomials of (L, S, z).

        Fitted by least squares over the normalisation box (+-1.2) at build time; returned as a
        (4, 20) matrix laid out like the forward coefficients (rows: x num, 1, y num, 1), so the
        same kernel evaluates it. Typical first-guess error ~1e-6 (normalised): 2 Newton steps.
        """
        inv = self._fit_inverse_poly((-1.2, 1.2, -1.2, 1.2))
        # refit over the ground region the image box actually covers (frame RPCs such as
        # SkySat's have a 1-degree ground box around a few-km image)
        u = np.linspace(-1.1, 1.1, 7)
        lt, st, zt = (a.ravel() for a in np.meshgrid(u, u, np.linspace(-1, 1, 3), indexing="ij"))
        g0 = inv[[0, 2]] @ rpc_terms(lt, st, zt)
        x, y, ok, _ = self._newton(lt, st, zt, 1e-6 * abs(self.lon_scale), 30, start=(g0[0], g0[1]))
        if ok.sum() >= 20:
            x0, x1, y0, y1 = x[ok].min(), x[ok].max(), y[ok].min(), y[ok].max()
            mx, my = 0.1 * (x1 - x0), 0.1 * (y1 - y0)
            box = (max(x0 - mx, -1.2), min(x1 + mx, 1.2), max(y0 - my, -1.2), min(y1 + my, 1.2))
            if box[1] > box[0] and box[3] > box[2]:
                inv = self._fit_inverse_poly(box)
        return inv

    def _fit_inverse_poly(self, box: tuple[float, float, float, float]) -> np.ndarray:
        gx, gy = np.linspace(box[0], box[1], 11), np.linspace(box[2], box[3], 11)
        x, y, z = (a.ravel() for a in np.meshgrid(gx, gy, np.linspace(-1, 1, 5), indexing="ij"))
        ln, sn = self._eval_normalised(x, y, z)
        ok = np.isfinite(ln) & np.isfinite(sn)
        a = rpc_terms(ln[ok], sn[ok], z[ok]).T
        coef, *_ = np.linalg.lstsq(a, np.column_stack([x[ok], y[ok]]), rcond=None)
        inv = np.zeros((4, 20))
        inv[0], inv[2] = coef[:, 0], coef[:, 1]
        inv[1, 0] = inv[3, 0] = 1.0
        return inv

    def _localize_constant_h(self, ln_t, sn_t, z, tol, max_iter):
        """Newton on normalised coordinates; returns x, y, converged, iterations (1-D).

        Points where Newton from the inverse-polynomial guess fails (folded frame-camera RPCs with
        large denominator terms) are restarted from the nearest node of a coarse ground grid.
        """
        x, y, conv, it = self._newton(ln_t, sn_t, z, tol, max_iter)
        bad = np.flatnonzero(~conv & np.isfinite(ln_t) & np.isfinite(sn_t) & np.isfinite(z))
        if bad.size and bad.size <= 20000:
            g = np.linspace(-1.1, 1.1, 45)
            gx, gy = (a.ravel() for a in np.meshgrid(g, g))
            for i in range(0, bad.size, 200):
                b = bad[i:i + 200]
                zz = np.broadcast_to(z[b][:, None], (b.size, gx.size))
                gl, gs = self._eval_normalised(
                    np.tile(gx, b.size), np.tile(gy, b.size), np.ascontiguousarray(zz).ravel()
                )
                d2 = ((gl.reshape(b.size, -1) - ln_t[b][:, None]) ** 2
                      + (gs.reshape(b.size, -1) - sn_t[b][:, None]) ** 2)
                j = np.nanargmin(np.where(np.isfinite(d2), d2, np.inf), axis=1)
                xs, ys, cs, _ = self._newton(
                    ln_t[b], sn_t[b], z[b], tol, max_iter, start=(gx[j], gy[j])
                )
                x[b], y[b], conv[b] = xs, ys, cs
        return x, y, conv, it

    def _newton(self, ln_t, sn_t, z, tol, max_iter, start=None):
        """Damped, backtracking Newton from ``start`` (default: the inverse polynomial)."""
        inv = self._inverse_poly if start is None else None
        # tolerance in normalised units from degrees
        tol_x, tol_y = tol / abs(self.lon_scale), tol / abs(self.lat_scale)
        k = kernels() if start is None else None
        if k is not None:
            out_x, out_y = np.empty_like(ln_t), np.empty_like(ln_t)
            ok = np.zeros(ln_t.shape, dtype=np.bool_)
            k.localize(
                np.ascontiguousarray(ln_t), np.ascontiguousarray(sn_t), np.ascontiguousarray(z),
                self._coeff_matrix, inv, tol_x, tol_y, int(max_iter),
                out_x, out_y, ok,
            )
            return out_x, out_y, ok, max_iter
        if start is None:
            guess = inv[[0, 2]] @ rpc_terms(ln_t, sn_t, z)
            x, y = guess[0].copy(), guess[1].copy()
        else:
            x, y = np.array(start[0], dtype=float), np.array(start[1], dtype=float)
        active = np.isfinite(x) & np.isfinite(y)
        conv = np.zeros(x.shape, dtype=bool)
        it = 0
        for it in range(1, max_iter + 1):  # noqa: B007 - iterations reported
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            xa, ya, za = x[idx], y[idx], z[idx]
            ln, sn, a, b, c, d = self.jacobian_normalised(xa, ya, za)
            rl, rs = ln_t[idx] - ln, sn_t[idx] - sn
            det = a * d - b * c
            dx = (d * rl - b * rs) / det
            dy = (a * rs - c * rl) / det
            # damp absurd steps, then backtrack: never accept a step that increases the image
            # residual (same rule as the compiled kernel)
            step = np.maximum(np.abs(dx), np.abs(dy))
            damp = np.where(step > 0.5, 0.5 / np.where(step > 0, step, 1.0), 1.0)
            r0 = rl * rl + rs * rs
            # the full Newton step estimates the distance to the root: converged when tiny
            done = (np.abs(dx) <= tol_x) & (np.abs(dy) <= tol_y)
            damp[done] = 1.0
            todo = ~done
            for _ in range(30):
                tl, ts = self._eval_normalised(
                    xa[todo] + damp[todo] * dx[todo], ya[todo] + damp[todo] * dy[todo], za[todo]
                )
                worse = (ln_t[idx][todo] - tl) ** 2 + (sn_t[idx][todo] - ts) ** 2 > r0[todo]
                worse &= r0[todo] > 0
                if not worse.any():
                    break
                sub = np.flatnonzero(todo)[worse]
                damp[sub] *= 0.5
                todo[:] = False
                todo[sub] = True
            x[idx] = xa + damp * dx
            y[idx] = ya + damp * dy
            bad = ~np.isfinite(dx) | ~np.isfinite(dy)
            conv[idx[done]] = True
            active[idx[done | bad]] = False
        return x, y, conv, it

    def localize_full(
        self,
        sample,
        line,
        h,
        *,
        tol_deg: float = 1e-10,
        max_iter: int = 30,
        dem_tol_m: float = 1e-5,
    ) -> LocalizeResult:
        """Image (GDAL px) + height -> ground, with per-point convergence flags.

        ``h``: ellipsoidal height (number/array) or a :class:`HeightSource` (ray/surface
        intersection). Non-converged points are NaN with ``converged`` False. ``tol_deg`` is the
        final Newton step size in degrees (1e-10 deg ~ 11 um on the ground).
        """
        if isinstance(h, HeightSource):
            return self._localize_on_surface(sample, line, h, tol_deg, max_iter, dem_tol_m)
        s, l_, hh = np.broadcast_arrays(
            np.asarray(sample, float), np.asarray(line, float), np.asarray(h, float)
        )
        shape = s.shape
        s, l_, hh = s.ravel(), l_.ravel(), hh.ravel()
        if self.correction_grid is not None:
            s, l_ = self._remove_grid(s, l_, hh)
        ln_t = (l_ - RPC_PIXEL_SHIFT - self.line_off) / self.line_scale
        sn_t = (s - RPC_PIXEL_SHIFT - self.samp_off) / self.samp_scale
        z = (hh - self.height_off) / self.height_scale
        x = np.full(s.shape, np.nan)
        y = np.full(s.shape, np.nan)
        conv = np.zeros(s.shape, bool)
        iters = 0
        for i in range(0, s.size, _CHUNK):
            sl = slice(i, i + _CHUNK)
            xc, yc, cc, it = self._localize_constant_h(ln_t[sl], sn_t[sl], z[sl], tol_deg, max_iter)
            x[sl], y[sl], conv[sl] = xc, yc, cc
            iters = max(iters, it)
        lon = x * self.lon_scale + self.lon_off
        lat = y * self.lat_scale + self.lat_off
        lon = np.where(conv, lon, np.nan)
        lat = np.where(conv, lat, np.nan)
        return LocalizeResult(
            lon.reshape(shape), lat.reshape(shape), hh.reshape(shape), conv.reshape(shape), iters
        )

    def _localize_on_surface(self, sample, line, surface, tol_deg, max_iter, dem_tol_m):
        """Line of sight / surface intersection by a vectorized secant on the height.

        f(h) = surface(localize(s, l, h)) - h; start from the mean height of the RPC box, fall back
        to fixed-point steps where the secant slope degenerates.
        """
        s, l_ = np.broadcast_arrays(np.asarray(sample, float), np.asarray(line, float))
        shape = s.shape
        s, l_ = s.ravel(), l_.ravel()

        def f(hv):
            r = self.localize_full(s, l_, hv, tol_deg=tol_deg, max_iter=max_iter)
            return surface.heights(r.lon, r.lat) - hv, r

        h0 = np.full(s.shape, self.height_off)
        f0, r0 = f(h0)
        h1 = h0 + f0
        f1, r1 = f(h1)
        conv = np.abs(f1) <= dem_tol_m
        for _ in range(40):
            if np.all(conv | ~np.isfinite(f1)):
                break
            denom = f1 - f0
            slope_ok = np.abs(denom) > 1e-12
            h2 = np.where(slope_ok, h1 - f1 * (h1 - h0) / np.where(slope_ok, denom, 1.0), h1 + f1)
            h0, f0 = h1, f1
            h1 = np.where(conv, h1, h2)
            f1, r1 = f(h1)
            conv = np.abs(f1) <= dem_tol_m
        ok = conv & np.isfinite(r1.lon)
        lon = np.where(ok, r1.lon, np.nan)
        lat = np.where(ok, r1.lat, np.nan)
        hh = np.where(ok, h1, np.nan)
        return LocalizeResult(
            lon.reshape(shape), lat.reshape(shape), hh.reshape(shape), ok.reshape(shape), 0
        )

    def localize(self, sample, line, h, *, strict: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Image (sample, line; GDAL px) + height (m, or a height source) -> (lon, lat) degrees.

        Points that do not converge (or leave the DEM) come back as NaN and an
        :class:`EgsmWarning` says how many; with ``strict=True`` a :class:`ConvergenceError`
        is raised instead.
        """
        r = self.localize_full(sample, line, h)
        inputs_ok = np.isfinite(np.asarray(sample, float)) & np.isfinite(np.asarray(line, float))
        failed = int(np.count_nonzero(~r.converged & np.broadcast_to(inputs_ok, r.converged.shape)))
        if failed:
            msg = (
                f"RPC localization of {self.source or 'model'}: {failed} of {r.converged.size} "
                "points did not converge (returned as NaN)."
            )
            if strict:
                raise ConvergenceError(msg, partial=r)
            warnings.warn(msg, EgsmWarning, stacklevel=2)
        return r.lon, r.lat

    # ------------------------------------------------------------------ summaries
    def summary(self) -> dict[str, Any]:
        """Short human-readable description (used by reports and the footprint algorithm)."""
        w, h = self.raster_size()
        return {
            "source": self.source, "format": self.fmt, "sensor": self.sensor,
            "width": w, "height": h, "size_known": self.width is not None,
            "lon_off": self.lon_off, "lat_off": self.lat_off,
            "height_range": self.height_range,
        }

    def __repr__(self) -> str:
        w, h = self.raster_size()
        return (
            f"RPCModel(source={self.source!r}, sensor={self.sensor!r}, size={w}x{h}, "
            f"centre=({self.lon_off:.6f}, {self.lat_off:.6f}), h={self.height_range})"
        )
