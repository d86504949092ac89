"""Image-space correction grids: what a regenerated RPC cannot hold (seed paper Section V-E).

Convention (one, everywhere)
    ``true (sample, line) = RPC(lon, lat, h) + grid(RPC(lon, lat, h))``: the grid is indexed by
    the plain RPC's image coordinate and holds the correction to add, in pixels. Image
    coordinates are GDAL's ((0, 0) = top-left corner of the top-left pixel).

GeoTIFF layout (``<image_id>_grid.tif``)
    No CRS. The geotransform maps grid cells to image ``(sample, line)``: grid cell ``(col, row)``
    covers ``sample = gt[0] + col * gt[1]``, ``line = gt[3] + row * gt[5]`` (``gt[1]``, ``gt[5]``
    > 0, no rotation), and its value is the correction at the cell **centre** (GDAL's
    pixel-is-area convention), so node ``(i, j)`` sits at image coordinate
    ``(gt[0] + (j + 0.5) gt[1], gt[3] + (i + 0.5) gt[5])``. Band 1 = sample correction (px),
    band 2 = line correction (px); with height layers, bands ``2k + 1`` / ``2k + 2`` belong to
    layer ``k`` at the ellipsoidal height in metadata ``EGSM_GRID_HEIGHTS`` (linear in h between
    layers, clamped outside). Values are bilinear between node centres and clamped (constant)
    beyond the outermost nodes. Metadata (default domain) ``EGSM_FORMAT=egsm-correction-grid``,
    ``EGSM_FORMAT_VERSION``, ``EGSM_GRID_CONVENTION`` (the text above), ``IMAGE_ID``,
    ``IMAGE_WIDTH``/``IMAGE_HEIGHT`` (px) and the spacing choice.

Grid spacing (:func:`build_correction_grid`)
    The residual ``r(s, l, h) = model.project(RPC^-1(s, l, h), h) - (s, l)`` is evaluated on a
    dense probe: ``n_probe`` lines sampled at every pixel (the CCD segment steps live along the
    samples) and ``n_probe`` columns sampled every ``line_probe_step`` lines (attitude jitter
    lives along the lines). For each axis the largest power-of-two spacing whose piecewise-linear
    interpolation from nodes at that spacing reproduces the probe within ``tolerance_px`` (2-D
    RMS over the probe) is chosen. This is a direct measure of what the bilinear grid loses, so
    it adapts to whatever the residual holds (the highest jitter frequency, CCD steps); the
    dominant period along the lines (FFT peak of the probe) is reported in ``info``. Height
    layers are added only when the probe residual at the lowest and highest height of the range
    differs by more than ``tolerance_px`` (maximum), with as many layers as make linear
    interpolation in height good to ``tolerance_px``.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..errors import InputError, RPCFormatError
from ..feedback import Feedback, ensure_feedback
from ..fileio import atomic_output

__all__ = [
    "GRID_CONVENTION",
    "GRID_FORMAT",
    "CorrectionGrid",
    "build_correction_grid",
    "rpc_residual",
]

_log = logging.getLogger(__name__)

#: Value of the ``EGSM_FORMAT`` metadata item of every correction grid.
GRID_FORMAT = "egsm-correction-grid"
#: Version of the GeoTIFF layout.
GRID_FORMAT_VERSION = 1
#: The convention, written into every grid file.
GRID_CONVENTION = (
    "true image (sample, line) = RPC(lon, lat, h) + grid(RPC(lon, lat, h)); GDAL pixel "
    "convention ((0,0) = top-left corner of the top-left pixel); geotransform maps grid cells to "
    "image (sample, line), node values at cell centres, bilinear between nodes, clamped beyond; "
    "band 1 = sample correction (px), band 2 = line correction (px); with height layers bands "
    "2k+1/2k+2 = layer k at EGSM_GRID_HEIGHTS[k] (ellipsoidal m), linear in height"
)


class SensorModelLike(Protocol):
    """project/localize in GDAL pixels, WGS84 degrees, ellipsoidal metres; width/height px."""

    width: int
    height: int

    def project(self, lon: Any, lat: Any, h: Any) -> tuple[np.ndarray, np.ndarray]: ...

    def localize(self, sample: Any, line: Any, h: Any) -> tuple[np.ndarray, np.ndarray]: ...


# ------------------------------------------------------------------------------------------------
# the grid
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class CorrectionGrid:
    """A correction grid in image space (see the module docstring for the convention).

    Attributes:
        ds, dl: sample / line corrections in pixels at the nodes, shape ``(n_lines, n_samples)``,
            or ``(n_layers, n_lines, n_samples)`` with height layers.
        geotransform: GDAL geotransform mapping grid cells to image (sample, line); nodes at the
            cell centres.
        heights: ellipsoidal heights (m) of the layers (``None`` for a single layer).
        width, height: size (px) of the image the grid belongs to (informative).
        image_id: the image's id (informative).
        info: how the grid was made (spacing choice, probe errors...), JSON-able.
    """

    ds: np.ndarray
    dl: np.ndarray
    geotransform: tuple[float, float, float, float, float, float]
    heights: tuple[float, ...] | None = None
    width: int | None = None
    height: int | None = None
    image_id: str | None = None
    info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        ds = np.asarray(self.ds, dtype=float)
        dl = np.asarray(self.dl, dtype=float)
        if ds.shape != dl.shape or ds.ndim not in (2, 3):
            raise InputError(
                f"CorrectionGrid: ds {ds.shape} and dl {dl.shape} must have the same 2-D "
                "(n_lines, n_samples) or 3-D (n_layers, n_lines, n_samples) shape."
            )
        if min(ds.shape[-2:]) < 1:
            raise InputError("CorrectionGrid: empty grid.")
        gt = tuple(float(v) for v in self.geotransform)
        if len(gt) != 6 or gt[2] != 0.0 or gt[4] != 0.0 or not (gt[1] > 0 and gt[5] > 0):
            raise InputError(
                f"CorrectionGrid: geotransform {self.geotransform} must be axis-aligned with "
                "positive cell sizes (grid rows follow increasing image lines)."
            )
        n_layers = 1 if ds.ndim == 2 else ds.shape[0]
        heights = None if self.heights is None else tuple(float(h) for h in self.heights)
        if n_layers > 1 and (heights is None or len(heights) != n_layers):
            raise InputError(f"CorrectionGrid: {n_layers} layers need {n_layers} heights.")
        if heights is not None and len(heights) > 1 and np.any(np.diff(heights) <= 0):
            raise InputError(f"CorrectionGrid: layer heights {heights} must increase.")
        if not (np.all(np.isfinite(ds)) and np.all(np.isfinite(dl))):
            raise InputError("CorrectionGrid: corrections must be finite.")
        object.__setattr__(self, "ds", ds)
        object.__setattr__(self, "dl", dl)
        object.__setattr__(self, "geotransform", gt)
        object.__setattr__(self, "heights", heights if n_layers > 1 else None)

    # -- construction --------------------------------------------------------------------------
    @classmethod
    def from_nodes(
        cls,
        sample0: float,
        sample_step: float,
        line0: float,
        line_step: float,
        ds: np.ndarray,
        dl: np.ndarray,
        **kwargs: Any,
    ) -> CorrectionGrid:
        """Grid whose node ``(i, j)`` is at image ``(sample0 + j sample_step, line0 + i
        line_step)`` px (the geotransform is derived: nodes at cell centres)."""
        gt = (sample0 - 0.5 * sample_step, sample_step, 0.0, line0 - 0.5 * line_step, 0.0,
              line_step)
        return cls(ds, dl, gt, **kwargs)

    # -- geometry --------------------------------------------------------------------------------
    @property
    def n_layers(self) -> int:
        """Number of height layers (1 = height independent)."""
        return 1 if self.ds.ndim == 2 else int(self.ds.shape[0])

    @property
    def shape(self) -> tuple[int, int]:
        """(n_lines, n_samples) of the node lattice."""
        return int(self.ds.shape[-2]), int(self.ds.shape[-1])

    @property
    def sample_nodes(self) -> np.ndarray:
        """Image sample coordinate (px) of the node columns."""
        g = self.geotransform
        return g[0] + (np.arange(self.shape[1]) + 0.5) * g[1]

    @property
    def line_nodes(self) -> np.ndarray:
        """Image line coordinate (px) of the node rows."""
        g = self.geotransform
        return g[3] + (np.arange(self.shape[0]) + 0.5) * g[5]

    @property
    def spacing(self) -> tuple[float, float]:
        """(sample, line) node spacing, px."""
        return self.geotransform[1], self.geotransform[5]

    def _layers(self) -> tuple[np.ndarray, np.ndarray]:
        if self.ds.ndim == 2:
            return self.ds[None], self.dl[None]
        return self.ds, self.dl

    # -- evaluation --------------------------------------------------------------------------
    def correction(self, sample: Any, line: Any, h: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """(d_sample, d_line) px at image (sample, line) px: bilinear, clamped at the edges.

        ``h`` (ellipsoidal m, broadcastable) selects between height layers (linear, clamped);
        ignored by single-layer grids; for a layered grid ``None`` means the middle of its
        height range. NaN in gives NaN out; output shape = broadcast shape of the inputs.
        """
        s, l_ = np.broadcast_arrays(np.asarray(sample, float), np.asarray(line, float))
        shape = s.shape
        s, l_ = s.ravel(), l_.ravel()
        g = self.geotransform
        ny, nx = self.shape
        u = (s - g[0]) / g[1] - 0.5
        v = (l_ - g[3]) / g[5] - 0.5
        bad = ~(np.isfinite(u) & np.isfinite(v))
        u = np.clip(np.where(bad, 0.0, u), 0.0, nx - 1.0)
        v = np.clip(np.where(bad, 0.0, v), 0.0, ny - 1.0)
        j0 = np.minimum(u.astype(np.intp), max(nx - 2, 0))
        i0 = np.minimum(v.astype(np.intp), max(ny - 2, 0))
        fu = u - j0 if nx > 1 else np.zeros_like(u)
        fv = v - i0 if ny > 1 else np.zeros_like(v)
        j1 = np.minimum(j0 + 1, nx - 1)
        i1 = np.minimum(i0 + 1, ny - 1)
        lds, ldl = self._layers()

        def bil(a: np.ndarray) -> np.ndarray:
            return ((a[i0, j0] * (1 - fu) + a[i0, j1] * fu) * (1 - fv)
                    + (a[i1, j0] * (1 - fu) + a[i1, j1] * fu) * fv)

        if self.n_layers == 1:
            out_s, out_l = bil(lds[0]), bil(ldl[0])
        else:
            hs = np.asarray(self.heights, float)
            hq = np.full(s.shape, 0.5 * (hs[0] + hs[-1])) if h is None else np.broadcast_to(
                np.asarray(h, float), shape).ravel()
            w = np.clip(np.interp(hq, hs, np.arange(hs.size)), 0, hs.size - 1)
            k0 = np.minimum(w.astype(np.intp), hs.size - 2)
            fk = w - k0
            vs = np.stack([bil(a) for a in lds])
            vl = np.stack([bil(a) for a in ldl])
            idx = np.arange(s.size)
            out_s = vs[k0, idx] * (1 - fk) + vs[k0 + 1, idx] * fk
            out_l = vl[k0, idx] * (1 - fk) + vl[k0 + 1, idx] * fk
            out_s = np.where(np.isfinite(hq), out_s, np.nan)
            out_l = np.where(np.isfinite(hq), out_l, np.nan)
        out_s[bad] = np.nan
        out_l[bad] = np.nan
        return out_s.reshape(shape), out_l.reshape(shape)

    def apply(self, sample: Any, line: Any, h: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """RPC image coordinate -> true image coordinate: ``(s, l) + grid(s, l)``."""
        s, l_ = np.broadcast_arrays(np.asarray(sample, float), np.asarray(line, float))
        ds, dl = self.correction(s, l_, h)
        return s + ds, l_ + dl

    def remove(
        self, sample: Any, line: Any, h: Any = None, *, tol_px: float = 1e-9, max_iter: int = 30
    ) -> tuple[np.ndarray, np.ndarray]:
        """True image coordinate -> RPC image coordinate ``r`` with ``r + grid(r) = (s, l)``.

        Fixed-point iteration ``r <- (s, l) - grid(r)``; it contracts because the grid's
        gradient is far below 1 (a correction of a few px varies over hundreds of px).
        Points not converged to ``tol_px`` after ``max_iter`` steps are NaN.
        """
        s, l_ = np.broadcast_arrays(np.asarray(sample, float), np.asarray(line, float))
        rs, rl = s.astype(float).copy(), l_.astype(float).copy()
        conv = np.zeros(s.shape, bool)
        for _ in range(max_iter):
            ds, dl = self.correction(rs, rl, h)
            ns, nl = s - ds, l_ - dl
            step = np.maximum(np.abs(ns - rs), np.abs(nl - rl))
            rs, rl = ns, nl
            conv = step <= tol_px
            if np.all(conv | ~np.isfinite(step)):
                break
        return np.where(conv, rs, np.nan), np.where(conv, rl, np.nan)

    def max_abs(self) -> float:
        """Largest absolute correction (either band, any layer), px."""
        return float(max(np.max(np.abs(self.ds)), np.max(np.abs(self.dl))))

    def rms(self) -> float:
        """2-D RMS of the node corrections, px."""
        return float(np.sqrt(np.mean(self.ds ** 2 + self.dl ** 2)))

    # -- files -------------------------------------------------------------------------------
    def metadata(self) -> dict[str, str]:
        """The GeoTIFF metadata items (default domain)."""
        md = {
            "EGSM_FORMAT": GRID_FORMAT,
            "EGSM_FORMAT_VERSION": str(GRID_FORMAT_VERSION),
            "EGSM_GRID_CONVENTION": GRID_CONVENTION,
            "EGSM_GRID_LAYERS": str(self.n_layers),
            "EGSM_GRID_UNITS": "pixel",
        }
        if self.heights is not None:
            md["EGSM_GRID_HEIGHTS"] = " ".join(repr(h) for h in self.heights)
        if self.image_id:
            md["IMAGE_ID"] = str(self.image_id)
        if self.width is not None:
            md["IMAGE_WIDTH"] = str(int(self.width))
        if self.height is not None:
            md["IMAGE_HEIGHT"] = str(int(self.height))
        for k, v in self.info.items():
            if isinstance(v, (str, int, float)) and not isinstance(v, bool):
                md[f"EGSM_INFO_{str(k).upper()}"] = repr(v) if isinstance(v, float) else str(v)
        return md

    def write(self, path: str | os.PathLike) -> str:
        """Write the grid GeoTIFF (Float64, no CRS; see module doc) atomically; returns the path."""
        from osgeo import gdal

        p = os.fspath(path)
        parent = os.path.dirname(os.path.abspath(p))
        if not os.path.isdir(parent):
            raise InputError(f"{p}: the folder {parent} does not exist.")
        lds, ldl = self._layers()
        ny, nx = self.shape
        with atomic_output(p) as tmp:
            drv = gdal.GetDriverByName("GTiff")
            ds = drv.Create(tmp, nx, ny, 2 * self.n_layers, gdal.GDT_Float64,
                            ["COMPRESS=DEFLATE", "PREDICTOR=3"])
            if ds is None:
                raise InputError(f"{p}: GDAL cannot create the grid ({gdal.GetLastErrorMsg()}).")
            ok = ds.SetGeoTransform(list(self.geotransform)) == 0
            ok &= ds.SetMetadata(self.metadata()) == 0
            for k in range(self.n_layers):
                for b, (arr, name) in enumerate(((lds[k], "sample"), (ldl[k], "line"))):
                    band = ds.GetRasterBand(2 * k + b + 1)
                    ok &= band.WriteArray(arr) == 0
                    desc = f"{name} correction (px)"
                    if self.heights is not None:
                        desc += f" at h = {self.heights[k]:.3f} m"
                        band.SetMetadataItem("EGSM_LAYER_HEIGHT", repr(self.heights[k]))
                    band.SetDescription(desc)
                    band.SetMetadataItem("EGSM_BAND", name)
                    band.SetUnitType("px")
            ds.FlushCache()
            ds = None
            if not ok:
                raise InputError(f"{p}: GDAL could not write the grid ({gdal.GetLastErrorMsg()}).")
        return p

    @classmethod
    def read(cls, path: str | os.PathLike) -> CorrectionGrid:
        """Read a grid written by :meth:`write`.

        Raises:
            InputError: the file does not exist; RPCFormatError: not an egsm correction grid
            (another raster, a CRS, wrong band count, rotated geotransform, non-finite values).
        """
        from osgeo import gdal

        p = os.fspath(path)
        if not os.path.exists(p):
            raise InputError(f"correction grid {p} does not exist.")
        use_exc = gdal.GetUseExceptions()
        gdal.DontUseExceptions()
        try:
            ds = gdal.Open(p, gdal.GA_ReadOnly)
            if ds is None:
                raise RPCFormatError(
                    f"correction grid {p}: GDAL cannot open it ({gdal.GetLastErrorMsg()}); give "
                    "the <image_id>_grid.tif written by egsm:regeneraterpc."
                )
            md = ds.GetMetadata() or {}
            if md.get("EGSM_FORMAT") != GRID_FORMAT:
                raise RPCFormatError(
                    f"{p} is not an egsm correction grid (no EGSM_FORMAT={GRID_FORMAT} "
                    "metadata); give the <image_id>_grid.tif written by egsm:regeneraterpc."
                )
            if ds.GetSpatialRef() is not None:
                raise RPCFormatError(
                    f"correction grid {p} has a CRS: a correction grid lives in image space "
                    "(sample, line) and has none; this is probably another raster."
                )
            n = ds.RasterCount
            if n < 2 or n % 2:
                raise RPCFormatError(
                    f"correction grid {p} has {n} band(s); expected 2 (sample, line corrections) "
                    "or 2 per height layer."
                )
            gt = ds.GetGeoTransform(can_return_null=True)
            if gt is None or gt[2] != 0 or gt[4] != 0 or not (gt[1] > 0 and gt[5] > 0):
                raise RPCFormatError(
                    f"correction grid {p}: geotransform {gt} must map cells to image (sample, "
                    "line) without rotation and with positive cell sizes."
                )
            arrs = []
            for b in range(1, n + 1):
                a = ds.GetRasterBand(b).ReadAsArray()
                if a is None:
                    raise RPCFormatError(f"correction grid {p}: cannot read band {b}.")
                arrs.append(np.asarray(a, float))
            heights = None
            if n > 2:
                try:
                    heights = tuple(float(v) for v in md["EGSM_GRID_HEIGHTS"].split())
                except (KeyError, ValueError) as exc:
                    raise RPCFormatError(
                        f"correction grid {p}: {n // 2} layers but no valid EGSM_GRID_HEIGHTS."
                    ) from exc
            for b, a in enumerate(arrs, 1):
                if not np.all(np.isfinite(a)):
                    raise RPCFormatError(f"correction grid {p}: band {b} holds non-finite values.")
            ds_ = np.stack(arrs[0::2]) if n > 2 else arrs[0]
            dl_ = np.stack(arrs[1::2]) if n > 2 else arrs[1]
            info = {k[len("EGSM_INFO_"):].lower(): v for k, v in md.items()
                    if k.startswith("EGSM_INFO_")}

            def _int(key: str) -> int | None:
                try:
                    return int(md[key])
                except (KeyError, ValueError):
                    return None

            try:
                return cls(ds_, dl_, tuple(gt), heights=heights, width=_int("IMAGE_WIDTH"),
                           height=_int("IMAGE_HEIGHT"), image_id=md.get("IMAGE_ID"), info=info)
            except InputError as exc:
                raise RPCFormatError(f"correction grid {p}: {exc}") from exc
        finally:
            if use_exc:
                gdal.UseExceptions()

    def __repr__(self) -> str:
        ny, nx = self.shape
        return (
            f"CorrectionGrid(image_id={self.image_id!r}, nodes={nx}x{ny}, layers={self.n_layers}, "
            f"spacing={self.spacing}, max_abs={self.max_abs():.3f} px)"
        )


# ------------------------------------------------------------------------------------------------
# building
# ------------------------------------------------------------------------------------------------
def rpc_residual(
    model: SensorModelLike, rpc: Any, sample: Any, line: Any, h: Any
) -> tuple[np.ndarray, np.ndarray]:
    """``model.project(RPC^-1(s, l, h), h) - (s, l)``: the correction at RPC coordinate (s, l).

    ``rpc``: an :class:`~egsm.core.rpc.model.RPCModel` (its own grid, if any, is ignored).
    NaN where the RPC inverse does not converge or the model cannot project.
    """
    plain = rpc.with_correction_grid(None) if getattr(rpc, "correction_grid", None) else rpc
    s, l_, hh = np.broadcast_arrays(np.asarray(sample, float), np.asarray(line, float),
                                    np.asarray(h, float))
    r = plain.localize_full(s, l_, hh)
    lon = np.where(r.converged, r.lon, np.nan)
    lat = np.where(r.converged, r.lat, np.nan)
    ts, tl = model.project(lon, lat, hh)
    return np.asarray(ts) - s, np.asarray(tl) - l_


def _interp_error(pos: np.ndarray, vals: np.ndarray, spacing: int) -> float:
    """Piecewise-linear interpolation error from nodes at multiples of ``spacing`` (px).

    ``pos``: probe positions (1-D, sorted; they include every multiple of ``spacing`` in their
    range and points between them); ``vals``: (n_profiles, n_pos, 2) residuals. Returns the
    **median over the profiles** of each profile's 2-D RMS error: one probe profile running along
    a CCD segment joint (a step in the other direction) does not decide the spacing.
    """
    on = np.isclose(pos / spacing, np.round(pos / spacing), rtol=0.0, atol=1e-9)
    nodes = np.flatnonzero(on)
    if nodes.size < 2 or pos[nodes[-1]] < pos[-1]:
        return math.inf
    per_profile = []
    for prof in vals:
        ok = np.all(np.isfinite(prof), axis=1)
        nn = nodes[ok[nodes]]
        if nn.size < 2:
            continue
        e2 = np.zeros(int(ok.sum()))
        for c in range(2):
            y = prof[:, c]
            e2 += (np.interp(pos[ok], pos[nn], y[nn]) - y[ok]) ** 2
        per_profile.append(float(np.sqrt(np.mean(e2))))
    return float(np.median(per_profile)) if per_profile else math.inf


def _choose_spacing(pos: np.ndarray, vals: np.ndarray, tol: float, lo: int,
                    hi: int) -> tuple[int, float]:
    """Largest power-of-two spacing in [lo, hi] with interpolation error <= tol."""
    best, best_err = lo, _interp_error(pos, vals, lo)
    k = 2 * lo
    while k <= hi:
        e = _interp_error(pos, vals, k)
        if e > tol:
            break
        best, best_err = k, e
        k *= 2
    return best, best_err


def _dominant_period(pos: np.ndarray, vals: np.ndarray) -> float | None:
    """Period (px) of the strongest non-constant Fourier component of the line probes."""
    y = np.nan_to_num(vals, nan=0.0)
    if y.shape[1] < 8:
        return None
    y = y - y.mean(axis=1, keepdims=True)
    # remove the linear trend: the FFT of a ramp would dominate
    t = np.arange(y.shape[1]) - 0.5 * (y.shape[1] - 1)
    slope = (y * t[None, :, None]).sum(axis=1, keepdims=True) / float((t * t).sum())
    y = y - slope * t[None, :, None]
    spec = (np.abs(np.fft.rfft(y, axis=1)) ** 2).sum(axis=(0, 2))
    spec[0] = 0.0
    k = int(np.argmax(spec))
    if k == 0 or spec[k] <= 0:
        return None
    return float((pos[-1] - pos[0]) * y.shape[1] / (y.shape[1] - 1) / k)


def build_correction_grid(
    model: SensorModelLike,
    rpc: Any,
    *,
    spacing: int | tuple[int, int] | None = None,
    height_range: tuple[float, float] | None = None,
    tolerance_px: float = 0.01,
    n_probe: int = 7,
    line_probe_step: int = 2,
    max_nodes: int = 4_000_000,
    image_id: str | None = None,
    feedback: Feedback | None = None,
) -> CorrectionGrid:
    """Correction grid ``model - RPC`` over the image, in RPC image space (module docstring).

    Args:
        model: the sensor model the RPC approximates (``project``/``localize``, ``width``,
            ``height``; GDAL px, degrees, ellipsoidal m).
        rpc: the (regenerated) :class:`~egsm.core.rpc.model.RPCModel`.
        spacing: node spacing in px, one number or (sample, line); default: chosen from the
            dense probe (module docstring).
        height_range: (h_min, h_max) ellipsoidal m; default the RPC's height range.
        tolerance_px: interpolation budget per axis (2-D RMS px) for the spacing choice, and the
            height dependence (max px) above which height layers are added.
        n_probe: number of probe lines / columns.
        line_probe_step: line step (px) of the column probes.
        max_nodes: node budget per layer (each node costs one model projection): an automatic
            spacing is coarsened to respect it, a given one that exceeds it is refused.
        image_id: stored in the grid.
        feedback: progress and cancel.

    Returns:
        The :class:`CorrectionGrid`; ``info`` holds the spacing choice, the probe errors, the
        height dependence and the dominant residual period along the lines.
    """
    fb = ensure_feedback(feedback)
    w = int(getattr(model, "width", 0) or 0)
    hgt = int(getattr(model, "height", 0) or 0)
    if w <= 0 or hgt <= 0:
        raise InputError("build_correction_grid: the model must have width and height (px).")
    if height_range is None:
        height_range = tuple(rpc.height_range)
    h0, h1 = (float(v) for v in height_range)
    if not (math.isfinite(h0) and math.isfinite(h1) and h1 >= h0):
        raise InputError(f"build_correction_grid: bad height_range {height_range!r}.")
    if not tolerance_px > 0:
        raise InputError("build_correction_grid: tolerance_px must be > 0.")
    h_mid = 0.5 * (h0 + h1)
    info: dict[str, Any] = {"tolerance_px": float(tolerance_px)}

    # -- dense probes (between-node points included: half-pixel / half-step positions) --------
    off = 0.1234  # probe profiles away from "round" fractions (CCD joints sit there)
    probe_l = (np.arange(n_probe) + 0.5 + off) / (n_probe + 1) * hgt
    probe_s = (np.arange(n_probe) + 0.5 + off) / (n_probe + 1) * w
    pos_s = np.arange(0, 2 * w + 1) * 0.5  # every half pixel along the samples
    lstep = max(1, int(line_probe_step))
    pos_l = np.arange(0, hgt + lstep, lstep) * 1.0

    fb.check_cancel()
    ss, ll = np.meshgrid(pos_s, probe_l)
    a_mid = np.stack(rpc_residual(model, rpc, ss, ll, h_mid), axis=-1)
    ss, ll = np.meshgrid(probe_s, pos_l)
    b_mid = np.stack(rpc_residual(model, rpc, ss.T, ll.T, h_mid), axis=-1)
    fb.set_progress(20)
    if spacing is None:
        sp_s, err_s = _choose_spacing(pos_s, a_mid, tolerance_px, 1, max(1, w // 2))
        sp_l, err_l = _choose_spacing(pos_l, b_mid, tolerance_px, 2 * lstep,
                                      max(2 * lstep, hgt // 2))
        info.update(spacing_source="dense probe", probe_error_sample_px=err_s,
                    probe_error_line_px=err_l)
        # keep the node count (and the model evaluations) bounded: coarsen the finer axis
        while (math.ceil(w / sp_s) + 1) * (math.ceil(hgt / sp_l) + 1) > max_nodes:
            if sp_s <= sp_l:
                sp_s *= 2
            else:
                sp_l *= 2
            info["spacing_capped_by_max_nodes"] = max_nodes
    else:
        sp = (spacing, spacing) if np.isscalar(spacing) else tuple(spacing)  # type: ignore[arg-type]
        sp_s, sp_l = int(sp[0]), int(sp[1])
        if sp_s < 1 or sp_l < 1:
            raise InputError(f"build_correction_grid: spacing {spacing!r} must be >= 1 px.")
        info["spacing_source"] = "given"
    period = _dominant_period(pos_l, b_mid)
    if period is not None:
        info["dominant_line_period_px"] = period
    info["probe_rms_px"] = float(np.sqrt(np.nanmean(np.concatenate(
        [(a_mid ** 2).sum(-1).ravel(), (b_mid ** 2).sum(-1).ravel()]))))

    # -- height dependence: a 17 x 17 image grid (edges included) at the lowest, middle and
    # highest height of the range ------------------------------------------------------------
    fb.check_cancel()
    heights: list[float] = [h_mid]
    if h1 > h0:
        gs_, gl_ = (a.ravel() for a in np.meshgrid(np.linspace(0, w, 17), np.linspace(0, hgt, 17)))
        r_lo, r_mid, r_hi = (np.stack(rpc_residual(model, rpc, gs_, gl_, hv))
                             for hv in (h0, h_mid, h1))
        dep = float(np.nanmax(np.abs(r_hi - r_lo)))
        lin = float(np.nanmax(np.abs(r_mid - 0.5 * (r_lo + r_hi))))
        info["height_dependence_px"] = dep
        info["height_nonlinearity_px"] = lin
        if dep > tolerance_px:
            n = 2
            # linear-in-h interpolation error falls with the square of the layer spacing
            while n < 9 and lin / (n - 1) ** 2 > tolerance_px:
                n += 1
            heights = [float(v) for v in np.linspace(h0, h1, n)]
    info["n_layers"] = len(heights)
    fb.set_progress(40)

    # -- nodes -------------------------------------------------------------------------------
    ns = int(math.ceil(w / sp_s)) + 1
    nl = int(math.ceil(hgt / sp_l)) + 1
    if ns * nl > max_nodes:
        raise InputError(
            f"build_correction_grid: {ns} x {nl} x {len(heights)} nodes exceed max_nodes "
            f"{max_nodes}; give a coarser spacing."
        )
    s_nodes = np.arange(ns) * float(sp_s)
    l_nodes = np.arange(nl) * float(sp_l)
    layers_s, layers_l = [], []
    for k, hv in enumerate(heights):
        fb.check_cancel()
        ss, ll = np.meshgrid(s_nodes, l_nodes)
        ds, dl = rpc_residual(model, rpc, ss, ll, hv)
        bad = ~(np.isfinite(ds) & np.isfinite(dl))
        if bad.any():
            if bad.mean() > 0.01:
                raise InputError(
                    f"build_correction_grid: the model cannot project {bad.sum()} of {bad.size} "
                    f"grid nodes at h = {hv:.1f} m; check the height range."
                )
            ds, dl = _fill_nan(ds), _fill_nan(dl)
        layers_s.append(ds)
        layers_l.append(dl)
        fb.set_progress(40 + 60 * (k + 1) / len(heights))
    info.update(spacing_sample_px=sp_s, spacing_line_px=sp_l)
    ds_a = layers_s[0] if len(heights) == 1 else np.stack(layers_s)
    dl_a = layers_l[0] if len(heights) == 1 else np.stack(layers_l)
    grid = CorrectionGrid.from_nodes(
        0.0, float(sp_s), 0.0, float(sp_l), ds_a, dl_a,
        heights=tuple(heights) if len(heights) > 1 else None, width=w, height=hgt,
        image_id=image_id or getattr(model, "image_id", None), info=info,
    )
    _log.debug("correction grid: %r, %s", grid, info)
    return grid


def _fill_nan(a: np.ndarray) -> np.ndarray:
    """Replace the (few) NaN nodes by the nearest valid node (scipy distance transform)."""
    from scipy import ndimage

    bad = ~np.isfinite(a)
    if not bad.any():
        return a
    idx = ndimage.distance_transform_edt(bad, return_distances=False, return_indices=True)
    return a[tuple(idx)]


def grid_from_any(grid: CorrectionGrid | str | os.PathLike | None) -> CorrectionGrid | None:
    """A :class:`CorrectionGrid` from a grid, a path (read) or ``None``."""
    if grid is None or isinstance(grid, CorrectionGrid):
        return grid
    if isinstance(grid, (str, os.PathLike)):
        return CorrectionGrid.read(grid)
    raise InputError(f"correction grid must be a CorrectionGrid or a path, not {type(grid)}.")
