"""Least-squares fitting of RPC00B models (Tao & Hu 2001), terrain-independent or from points.

What is solved
    For the line (and separately the sample) the normalised image coordinate ``L`` is modelled as
    ``L = Num(x, y, z) / Den(x, y, z)`` with the 20 cubic RPC00B terms (:func:`rpc_terms`, term
    order of GDAL/RPC00B) of the normalised ground coordinates ``x`` (longitude), ``y``
    (latitude), ``z`` (ellipsoidal height) and ``Den``'s constant term fixed to 1 (39 unknowns per
    coordinate). The equation is linearised as ``Num - L * (Den - 1) = L`` (i.e.
    ``L*Den - Num = 0``) and solved by weighted linear least squares with weights ``1 / Den^2``
    from the previous iteration (Tao & Hu 2001, "A comprehensive study of the rational function
    model for photogrammetric processing", PE&RS 67(12)), which makes the weighted linear residual
    equal to the true image residual at convergence. Tikhonov (ridge) regularisation ``lambda * I``
    is added to the normal matrix against the ill-conditioning of the cubic terms over narrow
    fields of view; ``lambda`` is ``regularization`` times the mean diagonal of the normal matrix
    (dimensionless, relative).

Normalisation (as vendors do)
    Offsets are the centre of the data range and scales its half range, for longitude, latitude and
    height (the height scale is at least 1 m). Image offsets are GDAL *raw* RPC values (0-based
    pixel centres: raw = GDAL pixel - 0.5, :mod:`egsm.core.conventions`); when the raster size is
    given the image box is the raster, ``SAMP_OFF = width/2 - 0.5``, ``SAMP_SCALE = width/2`` (same
    for lines), otherwise the centre / half range of the observed image coordinates.

Terrain-independent fitting (:func:`fit_rpc_to_model`)
    A physical sensor model (anything with ``localize(sample, line, h) -> (lon, lat)`` and
    ``project(lon, lat, h) -> (sample, line)`` in GDAL pixels / WGS84 degrees / ellipsoidal metres)
    is sampled on a regular 3-D grid of virtual control points: an ``nx x ny`` image grid (edges
    included) localized on ``nz`` height planes spanning ``height_range``. The fitted RPC is checked
    on an independent grid offset by half a cell in every direction (image and height), denser than
    the fit grid; RMS and max errors (model minus RPC, pixels) are in the :class:`FitReport`.

All coordinates are GDAL pixel coordinates (sample = x = column, line = y = row, (0, 0) =
top-left corner of the top-left pixel), WGS84 longitude/latitude in degrees and ellipsoidal
heights in metres.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np

from ..conventions import RPC_PIXEL_SHIFT
from ..errors import InputError
from ..feedback import Feedback, ensure_feedback
from .model import RPCModel, rpc_terms

__all__ = ["FitReport", "fit_rpc", "fit_rpc_to_model", "rpc_grid_points"]

_log = logging.getLogger(__name__)


class SensorLike(Protocol):
    """A sensor model with the egsm project/localize interface (GDAL px, degrees, metres)."""

    def project(self, lon: Any, lat: Any, h: Any) -> tuple[np.ndarray, np.ndarray]: ...

    def localize(self, sample: Any, line: Any, h: Any) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class FitReport:
    """Statistics of an RPC fit; image errors in pixels (fitted RPC minus the data / model).

    ``rms_*``/``max_*``: on the fit points; ``check_*``: on the independent check grid (only from
    :func:`fit_rpc_to_model`, else ``None``). ``rms`` / ``check_rms`` are the 2-D RMS
    ``sqrt(mean(dl^2 + ds^2))``. ``condition_line``/``condition_sample``: 2-norm condition number of
    the final weighted normal matrix before regularisation (a measure of the ill-conditioning the
    regularisation acts against). ``iterations``: reweighting iterations done.
    """

    n_points: int
    rms_line: float
    rms_sample: float
    max_line: float
    max_sample: float
    rms: float
    iterations: int
    regularization: float
    condition_line: float
    condition_sample: float
    n_check: int = 0
    check_rms_line: float | None = None
    check_rms_sample: float | None = None
    check_max_line: float | None = None
    check_max_sample: float | None = None
    check_rms: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict of all fields."""
        return asdict(self)

    def summary(self) -> str:
        """One human-readable line."""
        txt = (
            f"RPC fit on {self.n_points} points: RMS line {self.rms_line:.2e} px, sample "
            f"{self.rms_sample:.2e} px (max {self.max_line:.2e} / {self.max_sample:.2e})"
        )
        if self.check_rms is not None:
            txt += (
                f"; check grid ({self.n_check} points): RMS line {self.check_rms_line:.2e} px, "
                f"sample {self.check_rms_sample:.2e} px, max {self.check_max_line:.2e} / "
                f"{self.check_max_sample:.2e} px"
            )
        return txt


def _half_range(vmin: float, vmax: float, floor: float) -> tuple[float, float]:
    off = 0.5 * (vmin + vmax)
    scale = max(0.5 * (vmax - vmin), floor)
    return off, scale


def _solve_coordinate(
    terms: np.ndarray,
    target: np.ndarray,
    weights: np.ndarray | None,
    regularization: float,
    iterations: int,
    tol: float,
) -> tuple[np.ndarray, np.ndarray, int, float]:
    """Tao & Hu iteration for one image coordinate.

    ``terms``: (20, n) RPC terms of the normalised ground points; ``target``: (n,) normalised image
    coordinate; ``weights``: optional (n,) observation weights. Returns (num[20], den[20],
    iterations, condition number).
    """
    n = target.size
    # design matrix of the linearised equation  Num - L * (Den - 1) = L
    a = np.empty((n, 39))
    a[:, :20] = terms.T
    a[:, 20:] = -(target[None, :] * terms[1:]).T
    base_w = np.ones(n) if weights is None else np.asarray(weights, float)
    den = np.ones(n)
    x = np.zeros(39)
    it = 0
    cond = float("nan")
    for it in range(1, max(1, iterations) + 1):  # noqa: B007 - reported
        w = base_w / (den * den)
        aw = a * w[:, None]
        nmat = aw.T @ a
        rhs = aw.T @ target
        lam = regularization * float(np.trace(nmat)) / nmat.shape[0]
        if it == 1 or not np.isfinite(cond):
            cond = float(np.linalg.cond(nmat))
        x_new = np.linalg.solve(nmat + lam * np.eye(39), rhs)
        den_coef = np.concatenate([[1.0], x_new[20:]])
        den_new = den_coef @ terms
        if not np.all(np.isfinite(den_new)) or np.any(np.abs(den_new) < 1e-6):
            # a denominator crossing zero inside the data: keep the previous iterate
            _log.warning("RPC fit: denominator vanishes inside the data; stopped reweighting.")
            if it == 1:
                x = x_new
            break
        change = float(np.max(np.abs(x_new - x)))
        x, den = x_new, den_new
        if it > 1 and change < tol:
            break
    cond = float(np.linalg.cond((a * (base_w / (den * den))[:, None]).T @ a))
    num = x[:20].copy()
    den_coef = np.concatenate([[1.0], x[20:]])
    return num, den_coef, it, cond


def fit_rpc(
    lon: np.ndarray,
    lat: np.ndarray,
    h: np.ndarray,
    sample: np.ndarray,
    line: np.ndarray,
    *,
    regularization: float = 1e-12,
    iterations: int = 10,
    width: int | None = None,
    height: int | None = None,
    weights: np.ndarray | None = None,
    normalization: Mapping[str, float] | None = None,
    tol: float = 1e-12,
    sensor: str | None = None,
    source: str | None = None,
) -> tuple[RPCModel, FitReport]:
    """Fit an RPC00B model to ground/image correspondences (Tao & Hu 2001, see module doc).

    Args:
        lon, lat: WGS84 degrees; h: ellipsoidal metres (1-D, same length n >= 39; a 3-D spread of
            heights is needed for the height terms, a single plane leaves them to the
            regularisation).
        sample, line: GDAL pixel coordinates of the points.
        regularization: Tikhonov weight relative to the mean diagonal of the normal matrix.
        iterations: maximum number of ``1/Den^2`` reweighting iterations (>= 1).
        width, height: raster size in pixels; sets the image normalisation to the raster (vendor
            style) and the returned model's size.
        weights: optional per-point weights (e.g. 1/sigma^2).
        normalization: optional overrides of the ten GDAL normalisation keys (``LINE_OFF``,
            ``SAMP_OFF`` raw pixel-centre values, ``LAT_OFF``, ``LONG_OFF``, ``HEIGHT_OFF`` and the
            ``*_SCALE`` keys).
        tol: stop reweighting when no coefficient changes by more than this.
        sensor, source: carried into the returned :class:`RPCModel`.

    Returns:
        ``(model, report)``: the fitted :class:`RPCModel` (GDAL metadata convention) and its
        :class:`FitReport` (residuals on the fit points, pixels).

    Raises:
        InputError: fewer than 39 finite points, mismatched shapes, bad arguments.
    """
    arrs = [np.asarray(v, float).ravel() for v in (lon, lat, h, sample, line)]
    if len({a.size for a in arrs}) != 1:
        raise InputError("fit_rpc: lon, lat, h, sample and line must have the same length.")
    ok = np.all([np.isfinite(a) for a in arrs], axis=0)
    w_all = None if weights is None else np.asarray(weights, float).ravel()
    if w_all is not None:
        if w_all.size != arrs[0].size:
            raise InputError("fit_rpc: weights must have one value per point.")
        ok &= np.isfinite(w_all) & (w_all > 0)
    lon_, lat_, h_, s_, l_ = (a[ok] for a in arrs)
    w = None if w_all is None else w_all[ok]
    if lon_.size < 39:
        raise InputError(f"fit_rpc: {lon_.size} finite points, at least 39 are needed.")
    if iterations < 1:
        raise InputError("fit_rpc: iterations must be >= 1.")
    if not (regularization >= 0.0):
        raise InputError("fit_rpc: regularization must be >= 0.")

    norm: dict[str, float] = {}
    norm["LONG_OFF"], norm["LONG_SCALE"] = _half_range(lon_.min(), lon_.max(), 1e-9)
    norm["LAT_OFF"], norm["LAT_SCALE"] = _half_range(lat_.min(), lat_.max(), 1e-9)
    norm["HEIGHT_OFF"], norm["HEIGHT_SCALE"] = _half_range(h_.min(), h_.max(), 1.0)
    raw_s, raw_l = s_ - RPC_PIXEL_SHIFT, l_ - RPC_PIXEL_SHIFT
    if width is not None:
        norm["SAMP_OFF"], norm["SAMP_SCALE"] = width / 2.0 - RPC_PIXEL_SHIFT, width / 2.0
    else:
        norm["SAMP_OFF"], norm["SAMP_SCALE"] = _half_range(raw_s.min(), raw_s.max(), 0.5)
    if height is not None:
        norm["LINE_OFF"], norm["LINE_SCALE"] = height / 2.0 - RPC_PIXEL_SHIFT, height / 2.0
    else:
        norm["LINE_OFF"], norm["LINE_SCALE"] = _half_range(raw_l.min(), raw_l.max(), 0.5)
    if normalization:
        for k, v in normalization.items():
            if k not in norm:
                raise InputError(f"fit_rpc: unknown normalization key {k!r}.")
            norm[k] = float(v)

    x = (lon_ - norm["LONG_OFF"]) / norm["LONG_SCALE"]
    y = (lat_ - norm["LAT_OFF"]) / norm["LAT_SCALE"]
    z = (h_ - norm["HEIGHT_OFF"]) / norm["HEIGHT_SCALE"]
    ln = (raw_l - norm["LINE_OFF"]) / norm["LINE_SCALE"]
    sn = (raw_s - norm["SAMP_OFF"]) / norm["SAMP_SCALE"]
    terms = rpc_terms(x, y, z)
    line_num, line_den, it_l, cond_l = _solve_coordinate(
        terms, ln, w, regularization, iterations, tol
    )
    samp_num, samp_den, it_s, cond_s = _solve_coordinate(
        terms, sn, w, regularization, iterations, tol
    )
    md: dict[str, Any] = {k: repr(v) for k, v in norm.items()}
    md["LINE_NUM_COEFF"] = line_num
    md["LINE_DEN_COEFF"] = line_den
    md["SAMP_NUM_COEFF"] = samp_num
    md["SAMP_DEN_COEFF"] = samp_den
    model = RPCModel.from_gdal_metadata(
        md, width=width, height=height, sensor=sensor, source=source, fmt="fitted"
    )
    ps, pl = model.project(lon_, lat_, h_)
    dl, ds = pl - l_, ps - s_
    report = FitReport(
        n_points=int(lon_.size),
        rms_line=float(np.sqrt(np.mean(dl * dl))),
        rms_sample=float(np.sqrt(np.mean(ds * ds))),
        max_line=float(np.max(np.abs(dl))),
        max_sample=float(np.max(np.abs(ds))),
        rms=float(np.sqrt(np.mean(dl * dl + ds * ds))),
        iterations=max(it_l, it_s),
        regularization=float(regularization),
        condition_line=cond_l,
        condition_sample=cond_s,
    )
    return model, report


def rpc_grid_points(
    image_domain: tuple[float, float, float, float],
    height_range: tuple[float, float],
    grid: tuple[int, int, int],
    *,
    offset: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Regular 3-D grid (sample, line, h), flattened, over an image box and a height range.

    ``image_domain`` = (s_min, l_min, s_max, l_max) GDAL pixels, ``height_range`` = (h_min, h_max)
    metres, ``grid`` = (nx, ny, nz) nodes. ``offset=False``: nodes on the box edges (linspace);
    ``offset=True``: cell centres ``(k + 0.5) / n`` of the box (never on an edge-grid node when the
    counts differ from the fit grid's).
    """
    s0, l0, s1, l1 = (float(v) for v in image_domain)
    h0, h1 = (float(v) for v in height_range)
    nx, ny, nz = (int(v) for v in grid)
    if min(nx, ny) < 2 or nz < 1:
        raise InputError(f"grid {grid} too small: need nx, ny >= 2 and nz >= 1.")

    def axis(a: float, b: float, n: int) -> np.ndarray:
        if offset:
            return a + (np.arange(n) + 0.5) / n * (b - a)
        return np.linspace(a, b, n) if n > 1 else np.array([0.5 * (a + b)])

    ss, ll, hh = np.meshgrid(axis(s0, s1, nx), axis(l0, l1, ny), axis(h0, h1, nz), indexing="ij")
    return ss.ravel(), ll.ravel(), hh.ravel()


def fit_rpc_to_model(
    model: SensorLike,
    image_domain: tuple[float, float, float, float] | None = None,
    height_range: tuple[float, float] = (0.0, 1000.0),
    grid: tuple[int, int, int] = (21, 21, 7),
    *,
    check_grid: tuple[int, int, int] | None = None,
    regularization: float = 1e-12,
    iterations: int = 10,
    width: int | None = None,
    height: int | None = None,
    sensor: str | None = None,
    source: str | None = None,
    feedback: Feedback | None = None,
) -> tuple[RPCModel, FitReport]:
    """Terrain-independent RPC of a physical sensor model (vendor style), with an independent check.

    Args:
        model: object with ``localize(sample, line, h) -> (lon, lat)`` (GDAL pixels, metres ->
            degrees) and ``project(lon, lat, h) -> (sample, line)``.
        image_domain: (s_min, l_min, s_max, l_max) GDAL pixels; default ``(0, 0, width, height)``
            from the arguments or from ``model.width`` / ``model.height``.
        height_range: (h_min, h_max) ellipsoidal metres of the height planes (the RPC's validity).
        grid: (nx, ny, nz) fit-grid nodes (image edges included); at least 39 points in all.
        check_grid: independent check grid (cell centres, see :func:`rpc_grid_points`); default
            ``(2 nx + 1, 2 ny + 1, 2 nz + 1)``.
        regularization, iterations: see :func:`fit_rpc`.
        width, height: raster size (pixels) of the returned model; default from the model/domain.
        feedback: progress (0..100) and cancel.

    Returns:
        ``(rpc, report)``; the report's ``check_*`` fields give the RPC-vs-model error (pixels).
    """
    fb = ensure_feedback(feedback)
    if width is None:
        width = getattr(model, "width", None)
    if height is None:
        height = getattr(model, "height", None)
    if image_domain is None:
        if width is None or height is None:
            raise InputError("fit_rpc_to_model: give image_domain or a model with width/height.")
        image_domain = (0.0, 0.0, float(width), float(height))
    h0, h1 = (float(v) for v in height_range)
    if not (h1 >= h0) or not (math.isfinite(h0) and math.isfinite(h1)):
        raise InputError(f"fit_rpc_to_model: bad height_range {height_range!r}.")
    s, l_, hh = rpc_grid_points(image_domain, (h0, h1), grid)
    fb.check_cancel()
    lon, lat = model.localize(s, l_, hh)
    fb.set_progress(40)
    fb.check_cancel()
    rpc, rep = fit_rpc(
        lon, lat, hh, s, l_, regularization=regularization, iterations=iterations,
        width=width, height=height, sensor=sensor, source=source,
    )
    fb.set_progress(60)
    if check_grid is None:
        check_grid = (2 * grid[0] + 1, 2 * grid[1] + 1, 2 * grid[2] + 1)
    cs, cl, ch = rpc_grid_points(image_domain, (h0, h1), check_grid, offset=True)
    clon, clat = model.localize(cs, cl, ch)
    fb.check_cancel()
    ps, pl = rpc.project(clon, clat, ch)
    ok = np.isfinite(ps) & np.isfinite(pl)
    dl, ds = (pl - cl)[ok], (ps - cs)[ok]
    fb.set_progress(100)
    report = FitReport(
        **{
            **rep.to_dict(),
            "n_check": int(ok.sum()),
            "check_rms_line": float(np.sqrt(np.mean(dl * dl))),
            "check_rms_sample": float(np.sqrt(np.mean(ds * ds))),
            "check_max_line": float(np.max(np.abs(dl))),
            "check_max_sample": float(np.max(np.abs(ds))),
            "check_rms": float(np.sqrt(np.mean(dl * dl + ds * ds))),
        }
    )
    _log.debug(report.summary())
    return rpc, report
