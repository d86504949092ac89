"""Multi-image forward intersection: the ground point of each tie point from its image rays.

One implementation for the whole core (matching tracks, the block adjustment's start values and
point recovery, the real-block evaluation): seed Section V ("the object coordinates of the tie
points are calculated by a multi-image forward intersection algorithm", the elimination of
``X_2`` from the normal equations, and Section III.C, the stereo-model intersection).

Unknowns are ECEF points ``X`` (EPSG:4978, metres). Each observation ``o`` of point ``p(o)``
contributes the linearised image equation ``r_o + J_o dX_p ~ 0`` with ``r_o`` = predicted minus
measured (sample, line) in GDAL pixels and ``J_o = d(s, l)/dX`` (2 x 3, px/m); the points are
independent, so every Gauss-Newton step solves one 3 x 3 system per point::

    (sum_o w_o J_o^T J_o + 1e-9 tr(.) I) dX_p = -sum_o w_o J_o^T r_o

(the small trace-relative damping keeps one-ray or degenerate points finite; it does not move the
converged least-squares point, where the right-hand side vanishes).

- :func:`intersect_points`: that kernel, fed by any linearisation callback (the adjustment's
  analytic model Jacobians, or :func:`project_lin_models`).
- :func:`triangulate`: the kernel on any models with ``project(lon, lat, h) -> (sample, line)``
  (RPCs, EGSMs, adjusted models), Jacobians by central differences along the local East, North,
  Up axes (:func:`project_lin_models`); start points from a localization at a height, or given.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp

from .errors import InputError
from .geodesy import ecef_to_geodetic, enu_frame, geodetic_to_ecef

__all__ = ["intersect_points", "project_lin_models", "project_models", "triangulate"]

#: Models by image key: a mapping (image id -> model) or a sequence indexed by image number.
Models = Mapping[Any, Any] | Sequence[Any]

#: ``project_lin(X (n_pts, 3)) -> (r (n_obs, 2) px, J (n_obs, 2, 3) px/m)``.
ProjectLin = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def inv3(A: np.ndarray) -> np.ndarray:
    """Closed-form inverse of a stack of 3x3 matrices (n, 3, 3) (adjugate / determinant)."""
    a, b, c = A[:, 0, 0], A[:, 0, 1], A[:, 0, 2]
    d, e, f = A[:, 1, 0], A[:, 1, 1], A[:, 1, 2]
    g, h, i = A[:, 2, 0], A[:, 2, 1], A[:, 2, 2]
    co = np.empty_like(A)
    co[:, 0, 0] = e * i - f * h
    co[:, 0, 1] = c * h - b * i
    co[:, 0, 2] = b * f - c * e
    co[:, 1, 0] = f * g - d * i
    co[:, 1, 1] = a * i - c * g
    co[:, 1, 2] = c * d - a * f
    co[:, 2, 0] = d * h - e * g
    co[:, 2, 1] = b * g - a * h
    co[:, 2, 2] = a * e - b * d
    det = a * co[:, 0, 0] + b * co[:, 1, 0] + c * co[:, 2, 0]
    return co / det[:, None, None]


def _ata2(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A^T B`` for stacks (n, 2, k) x (n, 2, m) -> (n, k, m)."""
    return A[:, 0, :, None] * B[:, 0, None, :] + A[:, 1, :, None] * B[:, 1, None, :]


def _point_sum(obs_point: np.ndarray, n_pts: int) -> Callable[[np.ndarray], np.ndarray]:
    """``f(v)[p] = sum_{o: point(o) = p} v[o]`` for per-observation rows (one sparse product)."""
    n = obs_point.size
    M = sp.csr_matrix((np.ones(n), (obs_point, np.arange(n))), shape=(n_pts, n))

    def f(v: np.ndarray) -> np.ndarray:
        shp = v.shape[1:]
        return np.asarray(M @ v.reshape(v.shape[0], -1)).reshape((n_pts,) + shp)

    return f


def intersect_points(
    project_lin: ProjectLin,
    X0: np.ndarray,
    obs_point: np.ndarray,
    n_iter: int = 8,
    tol: float = 1e-4,
    weights: np.ndarray | None = None,
) -> np.ndarray:
    """Multi-image forward intersection: Gauss-Newton on the points only (module docstring).

    Args:
        project_lin: ``project_lin(X) -> (r (n_obs, 2) px, J (n_obs, 2, 3) px/m)`` for all
            observation rows at the points ``X`` (n_pts, 3); ``r`` = predicted - measured.
            Rows with a non-finite ``r`` or ``J`` are left out of that iteration.
        X0: (n_pts, 3) start points (ECEF m, or any Cartesian frame ``J`` refers to).
        obs_point: (n_obs,) point index 0..n_pts-1 of each observation row.
        n_iter: at most this many Gauss-Newton steps.
        tol: stop after the step whose largest point-coordinate change is below ``tol`` (m).
        weights: (n_obs,) observation weights (1/px^2 scale; default 1; 0 drops a row).

    Returns:
        (n_pts, 3) points after the last step (a new array; ``X0`` is not modified).
    """
    X = np.array(X0, float, copy=True)
    n = X.shape[0]
    obs_point = np.asarray(obs_point, np.int64)
    if weights is not None:
        weights = np.asarray(weights, float)
        if weights.shape != obs_point.shape:
            raise ValueError(f"intersect_points: weights has shape {weights.shape}, expected "
                             f"{obs_point.shape} (one per observation).")
    psum = _point_sum(obs_point, n)
    for _ in range(n_iter):
        r, Jx = project_lin(X)
        ok = np.all(np.isfinite(r), axis=1) & np.all(np.isfinite(Jx), axis=(1, 2))
        if weights is not None:
            ok &= np.isfinite(weights)
        r = np.where(ok[:, None], r, 0.0)
        Jx = np.where(ok[:, None, None], Jx, 0.0)
        Jw = Jx if weights is None else Jx * np.where(ok, weights, 0.0)[:, None, None]
        N = psum(_ata2(Jw, Jx))
        b = -psum(np.einsum("nki,nk->ni", Jw, r))
        tr = np.trace(N, axis1=1, axis2=2)
        N += (1e-9 * np.maximum(tr, 1e-12))[:, None, None] * np.eye(3)
        dX = np.einsum("nij,nj->ni", inv3(N), b)
        X = X + dX
        if float(np.max(np.abs(dX), initial=0.0)) < tol:
            break
    return X


def _key(k: Any) -> Any:
    """An image key as a plain Python value (``np.str_`` -> ``str``, ``np.int64`` -> ``int``)."""
    return k.item() if isinstance(k, np.generic) else k


def _model(models: Models, key: Any) -> Any:
    """The model of image ``key`` (InputError naming it when the models do not hold it)."""
    k = _key(key)
    try:
        return models[k]
    except (KeyError, IndexError, TypeError) as exc:
        raise InputError(f"triangulate: no model for image {k!r} (observations name an image "
                         "the models do not hold).") from exc


def project_models(models: Models, obs_image: np.ndarray, Xo: np.ndarray) -> np.ndarray:
    """(n, 2) GDAL pixel projection (sample, line) of the ECEF points ``Xo`` (n, 3), one per
    observation, each by the model of its image ``obs_image`` (n,)."""
    obs_image = np.asarray(obs_image)
    pr = np.full((Xo.shape[0], 2), np.nan)
    lon, lat, h = ecef_to_geodetic(Xo[:, 0], Xo[:, 1], Xo[:, 2])
    for iid in np.unique(obs_image):
        rows = np.flatnonzero(obs_image == iid)
        s, l_ = _model(models, iid).project(lon[rows], lat[rows], h[rows])
        pr[rows, 0] = np.asarray(s, float).reshape(rows.size)
        pr[rows, 1] = np.asarray(l_, float).reshape(rows.size)
    return pr


#: Central-difference offsets of :func:`project_lin_models`: (ENU axis, sign) of each of the six.
_OFFSETS = ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0), (2, -1.0))


def project_lin_models(models: Models, obs_image: np.ndarray, Xo: np.ndarray,
                       step_m: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Projection (n, 2) px of the ECEF points ``Xo`` (n, 3), one per observation, and
    ``d(s, l)/dX`` (n, 2, 3) px per ECEF metre, by central differences of ``step_m`` metres along
    the local East, North, Up axes at each point (rotated to ECEF). Six extra projections per
    observation, vectorised per image."""
    obs_image = np.asarray(obs_image)
    n = Xo.shape[0]
    pr = np.full((n, 2), np.nan)
    J = np.full((n, 2, 3), np.nan)
    lon_c, lat_c, h_c = ecef_to_geodetic(Xo[:, 0], Xo[:, 1], Xo[:, 2])
    E = enu_frame(lon_c, lat_c)  # (n, 3, 3) rows east, north, up in ECEF
    P = np.stack([Xo + sg * step_m * E[:, j, :] for j, sg in _OFFSETS])  # (6, n, 3)
    lon_o, lat_o, h_o = ecef_to_geodetic(P[..., 0], P[..., 1], P[..., 2])  # (6, n)
    for iid in np.unique(obs_image):
        rows = np.flatnonzero(obs_image == iid)
        m = rows.size
        s, l_ = _model(models, iid).project(
            np.concatenate([lon_c[rows], lon_o[:, rows].ravel()]),
            np.concatenate([lat_c[rows], lat_o[:, rows].ravel()]),
            np.concatenate([h_c[rows], h_o[:, rows].ravel()]))
        s = np.asarray(s, float).reshape(7, m)
        l_ = np.asarray(l_, float).reshape(7, m)
        pr[rows, 0], pr[rows, 1] = s[0], l_[0]
        # d(s, l)/dENU (m, 2, 3), then rotated: d/dX = d/dENU @ E
        d = np.stack([(s[1::2] - s[2::2]).T, (l_[1::2] - l_[2::2]).T], axis=1) / (2 * step_m)
        Ei = E[rows]
        J[rows] = (d[:, :, 0, None] * Ei[:, None, 0, :] + d[:, :, 1, None] * Ei[:, None, 1, :]
                   + d[:, :, 2, None] * Ei[:, None, 2, :])
    return pr, J


def _start_points(models: Models, init_models: Mapping[Any, Any] | None, obs_point: np.ndarray,
                  obs_image: np.ndarray, meas: np.ndarray, n_pts: int, h0: float) -> np.ndarray:
    """Each point's first observation localized at height ``h0`` (ECEF m; NaN if not located)."""
    X0 = np.full((n_pts, 3), np.nan)
    _, first = np.unique(obs_point, return_index=True)
    for iid in np.unique(obs_image[first]):
        o = first[obs_image[first] == iid]
        m = None if init_models is None else init_models.get(_key(iid))
        if m is None:
            m = _model(models, iid)
        loc = m if hasattr(m, "localize") else getattr(m, "rpc", None)
        if loc is None:
            raise InputError(f"triangulate: model of image {_key(iid)} cannot localize; give "
                             "X0 or init_models.")
        lon, lat = loc.localize(meas[o, 0], meas[o, 1], np.full(o.size, h0))
        x, y, z = geodetic_to_ecef(np.asarray(lon), np.asarray(lat), np.full(o.size, h0))
        X0[obs_point[o]] = np.stack([np.ravel(x), np.ravel(y), np.ravel(z)], axis=1)
    return X0


def triangulate(
    models: Models,
    obs_point: np.ndarray,
    obs_image: np.ndarray,
    sample: np.ndarray,
    line: np.ndarray,
    *,
    X0: np.ndarray | None = None,
    init_models: Mapping[Any, Any] | None = None,
    h0: float = 0.0,
    weights: np.ndarray | None = None,
    n_iter: int = 12,
    tol_m: float = 1e-4,
) -> tuple[np.ndarray, np.ndarray]:
    """Multi-image forward intersection (Gauss-Newton on each point's ECEF coordinates).

    Args:
        models: image key -> model with ``project(lon, lat, h) -> (sample, line)`` (GDAL px;
            lon/lat WGS84 degrees, h ellipsoidal m): a mapping by image id or a sequence by
            image number.
        obs_point: (n_obs,) integer point index 0..n_pts-1 of each observation.
        obs_image, sample, line: image key and measured GDAL pixel coordinates per observation.
        X0: (n_pts, 3) initial ECEF points (m); default: localization of each point's first
            observation at height ``h0`` (m) through ``init_models`` (an RPC-like ``localize(s,
            l, h) -> (lon, lat)``; default ``models`` if they have it, else ``model.rpc``).
        weights: (n_obs,) observation weights (default 1; 0 leaves an observation out).
        n_iter, tol_m: at most ``n_iter`` steps; stop when the largest point step is below
            ``tol_m`` (m).

    Returns:
        (X (n_pts, 3) ECEF m, residuals (n_obs, 2) predicted - observed px). Points with fewer
        than two observations keep their start (their residuals are still reported). With
        ``X0`` given, ``n_pts = len(X0)``, else ``max(obs_point) + 1``.
    """
    obs_point = np.asarray(obs_point, np.int64)
    obs_image = np.asarray(obs_image)
    meas = np.stack([np.asarray(sample, float), np.asarray(line, float)], axis=1)
    if X0 is None:
        n_pts = int(obs_point.max()) + 1 if obs_point.size else 0
        X0 = _start_points(models, init_models, obs_point, obs_image, meas, n_pts, h0)
    X = np.array(X0, float, copy=True)
    n_pts = X.shape[0]
    if weights is not None:
        weights = np.asarray(weights, float)
        if weights.shape != obs_point.shape:
            raise ValueError(f"triangulate: weights has shape {weights.shape}, expected "
                             f"{obs_point.shape} (one per observation).")
    rays = np.bincount(obs_point, minlength=n_pts)
    pts = np.flatnonzero(rays >= 2)
    if pts.size:
        rows = np.flatnonzero(rays[obs_point] >= 2)
        loc = np.searchsorted(pts, obs_point[rows])
        img, m_r = obs_image[rows], meas[rows]

        def plin(Xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            pr, J = project_lin_models(models, img, Xs[loc])
            return pr - m_r, J

        X[pts] = intersect_points(plin, X[pts], loc, n_iter=n_iter, tol=tol_m,
                                  weights=None if weights is None else weights[rows])
    return X, project_models(models, obs_image, X[obs_point]) - meas
