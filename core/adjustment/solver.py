"""Gauss-Newton / Levenberg-Marquardt on the reduced normal equations (seed eq. (10)).

Unknowns: the *model parameters* ``z`` (scaled so that their pseudo-observation is ``z ~ N(0,
1)`` in units of the a priori sigma; layout owned by a :class:`Problem`) and the ground points
``X`` (ECEF metres; updates in each point's local east/north/up frame). Observations: image
coordinates (px, weight ``sigma_ref^2 / sigma_obs^2`` so that the a posteriori sigma0 is in
pixels), point priors (control points: published coordinates with their sigmas; optional DEM
heights for tie points) and the problem's pseudo-observations / linear constraints.

Elimination (the paper's "reduced normal system"): with ``N_xx`` the 3x3 normal block of each
point, ``S = N_zz - N_zx N_xx^-1 N_xz`` is accumulated **per image pair** from dense blocks:
every observation o of point p carries its local Jacobian ``J_o`` (2 x n_loc over its image's
parameters) and ``Jx_o`` (2 x 3); with ``Z_o = J_o^T W Jx_o L_p`` (``L_p L_p^T = N_xx,p^-1``)
the reduction of images (i, j) is ``sum_p Z_i,p Z_j,p^T``: one BLAS product per overlapping
image pair. ``S`` is dense up to :data:`DENSE_MAX` parameters, else scipy.sparse (SuperLU).
Points are back-substituted (multi-image forward intersection with the updated models).

Robust reweighting: once the solution has settled, observations whose residual norm exceeds
``reject_k`` robust sigmas (MAD of the residual norms) are rejected (weight 0) and may come
back later; the set is iterated to a fixed point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import ConvergenceError
from ..feedback import ensure_feedback
from ..geodesy import ecef_to_geodetic

#: Largest parameter count solved with a dense Cholesky factorisation.
DENSE_MAX = 4000


@dataclass
class ImageLin:
    """Linearisation of the observations of one image.

    ``obs``: observation row indices (n,); ``r``: residuals predicted - observed (n, 2) px
    (sample, line); ``J``: d r / d z_local (n, 2, n_loc); ``Jx``: d r / d X ECEF (n, 2, 3);
    ``gidx``: global parameter index of each local column (n_loc,).
    """

    obs: np.ndarray
    r: np.ndarray
    J: np.ndarray
    Jx: np.ndarray
    gidx: np.ndarray


class Problem(Protocol):
    """What the solver needs from a model (RFM affine, EGSM self-calibration)."""

    n_par: int
    prior_w: np.ndarray  # (n_par,) weights of the pseudo-observations z = 0

    def linearize(self, z: np.ndarray, X: np.ndarray) -> list[ImageLin]: ...

    def constraints(self) -> list[tuple[np.ndarray, np.ndarray, float]]:
        """Linear pseudo-observations ``sum(coef * z[idx]) ~ 0`` with weight (idx, coef, w)."""
        ...


@dataclass
class PointPriors:
    """A priori ground coordinates: ECEF target (n, 3) and ENU weights (n, 3) (0 = free)."""

    target: np.ndarray
    weight: np.ndarray


@dataclass
class SolveResult:
    """Solver output (see :func:`solve`)."""

    z: np.ndarray
    X: np.ndarray
    rejected: np.ndarray
    residuals: np.ndarray  # (n_obs, 2) px, predicted - observed
    sigma0: float
    redundancy: float
    iterations: int
    converged: bool
    reason: str
    point_cov: np.ndarray  # (n_pts, 3, 3) ENU m^2 (sigma0^2 N_xx^-1)
    point_active: np.ndarray
    history: list[dict[str, float]] = field(default_factory=list)
    lins: list[ImageLin] = field(default_factory=list)


def enu_frames(X: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rows east, north, up (ECEF components) at ECEF points X (n, 3)."""
    lon, lat, _ = ecef_to_geodetic(X[:, 0], X[:, 1], X[:, 2])
    lam, phi = np.radians(lon), np.radians(lat)
    sl, cl, sf, cf = np.sin(lam), np.cos(lam), np.sin(phi), np.cos(phi)
    e = np.stack([-sl, cl, np.zeros_like(sl)], axis=1)
    n = np.stack([-sf * cl, -sf * sl, cf], axis=1)
    u = np.stack([cf * cl, cf * sl, sf], axis=1)
    return np.stack([e, n, u], axis=1)


def inv3(A: np.ndarray) -> np.ndarray:
    """Closed-form inverse of a stack of 3x3 matrices (n, 3, 3)."""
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


def inv2(A: np.ndarray) -> np.ndarray:
    """Closed-form inverse of a stack of 2x2 matrices (n, 2, 2)."""
    det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
    out = np.empty_like(A)
    out[:, 0, 0] = A[:, 1, 1]
    out[:, 1, 1] = A[:, 0, 0]
    out[:, 0, 1] = -A[:, 0, 1]
    out[:, 1, 0] = -A[:, 1, 0]
    return out / det[:, None, None]


def _pairs(pt: np.ndarray, n_pts: int) -> tuple[np.ndarray, np.ndarray]:
    """All ordered pairs (o1, o2) of active observations of the same point."""
    order = np.argsort(pt, kind="stable")
    cnt = np.bincount(pt, minlength=n_pts)
    start = np.concatenate([[0], np.cumsum(cnt)[:-1]])
    c_o = cnt[pt[order]]
    o1 = np.repeat(order, c_o)
    base = np.repeat(start[pt[order]], c_o)
    blk = np.repeat(np.cumsum(c_o) - c_o, c_o)
    o2 = order[base + (np.arange(o1.size) - blk)]
    return o1, o2


class _Accum:
    """Dense or sparse accumulation of the reduced normal matrix."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.dense = n <= DENSE_MAX
        if self.dense:
            self.S = np.zeros((n, n))
        else:
            self.rows: list[np.ndarray] = []
            self.cols: list[np.ndarray] = []
            self.vals: list[np.ndarray] = []

    def add(self, gi: np.ndarray, gj: np.ndarray, B: np.ndarray) -> None:
        if self.dense:
            self.S[np.ix_(gi, gj)] += B
        else:
            r, c = np.meshgrid(gi, gj, indexing="ij")
            self.rows.append(r.ravel())
            self.cols.append(c.ravel())
            self.vals.append(B.ravel())

    def add_diag(self, d: np.ndarray) -> None:
        idx = np.arange(self.n)
        if self.dense:
            self.S[idx, idx] += d
        else:
            self.rows.append(idx)
            self.cols.append(idx)
            self.vals.append(d)

    def matrix(self) -> Any:
        if self.dense:
            return self.S
        return sp.csc_matrix((np.concatenate(self.vals), (np.concatenate(self.rows),
                                                          np.concatenate(self.cols))),
                             shape=(self.n, self.n))


def _solve_sym(S: Any, b: np.ndarray, damping: float) -> np.ndarray:
    if isinstance(S, np.ndarray):
        A = S.copy()
        d = np.diag(A).copy()
        A[np.diag_indices_from(A)] += damping * d + 1e-12 * max(float(d.max()), 1.0)
        try:
            return sla.cho_solve(sla.cho_factor(A, lower=False, check_finite=False), b,
                                 check_finite=False)
        except np.linalg.LinAlgError:
            return sla.lstsq(A, b)[0]
    d = S.diagonal()
    A = S + sp.diags(damping * d + 1e-12 * max(float(d.max()), 1.0))
    return spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A").solve(b)


def solve(
    problem: Problem,
    X0: np.ndarray,
    obs_point: np.ndarray,
    obs_w: np.ndarray,
    priors: PointPriors,
    *,
    dem: Any = None,
    dem_weight: float = 0.0,
    tie_mask: np.ndarray | None = None,
    robust: bool = True,
    reject_k: float = 4.3,
    max_iter: int = 30,
    tol: float = 2e-5,
    z0: np.ndarray | None = None,
    rejected0: np.ndarray | None = None,
    feedback: Any = None,
    raise_on_failure: bool = True,
) -> SolveResult:
    """Adjust ``problem`` parameters and ground points (see module docstring).

    Args:
        problem: the model (parameter layout, linearisation, pseudo-observations).
        X0: (n_pts, 3) initial ECEF points (forward intersections).
        obs_point: (n_obs,) point index of each observation row.
        obs_w: (n_obs,) weights ``sigma_ref^2 / sigma_obs^2``.
        priors: control-point priors (ECEF target, ENU weights).
        dem, dem_weight: height source constraining the tie points' heights (``tie_mask``).
        robust: reject gross errors (module docstring); reject_k: threshold in robust sigmas.
        max_iter: Gauss-Newton iterations; tol: convergence on the scaled parameter step and
            the point step (m / 1000).
    """
    fb = ensure_feedback(feedback)
    n_pts = X0.shape[0]
    n_obs = obs_point.size
    X = X0.copy()
    z = np.zeros(problem.n_par) if z0 is None else z0.copy()
    rejected = np.zeros(n_obs, bool) if rejected0 is None else rejected0.copy()
    hist: list[dict[str, float]] = []
    cons = problem.constraints()
    lam = 0.0
    converged = False
    reason = f"no convergence in {max_iter} iterations"
    settled = 0
    prev_cost = math.inf
    it = 0
    lins: list[ImageLin] = []
    res = np.full((n_obs, 2), np.nan)
    for it in range(1, max_iter + 1):
        fb.check_cancel()
        lins = problem.linearize(z, X)
        for li in lins:
            res[li.obs] = li.r
        finite = np.all(np.isfinite(res), axis=1)
        # robust rejection once the solution has settled
        if robust and settled >= 1:
            w_ok = ~rejected & finite
            nrm = np.hypot(res[:, 0], res[:, 1]) * np.sqrt(obs_w)
            s_rob = float(np.median(nrm[w_ok])) / math.sqrt(2.0 * math.log(2.0)) if np.any(
                w_ok) else 1.0
            new_rej = nrm > reject_k * max(s_rob, 1e-9)
            if not np.array_equal(new_rej, rejected):
                rejected = new_rej
                settled = 0
        active = ~rejected & finite & (obs_w > 0)
        # points with fewer than two active rays (and no prior) cannot be intersected
        cnt = np.bincount(obs_point[active], minlength=n_pts)
        has_prior = np.any(priors.weight > 0, axis=1)
        pt_ok = (cnt >= 2) | (has_prior & (cnt >= 1))
        active &= pt_ok[obs_point]
        w = np.where(active, obs_w, 0.0)
        cost = float(np.sum(w[active] * np.sum(res[active] ** 2, axis=1)))
        cost += float(np.sum(problem.prior_w * z * z))
        for idx, coef, cw in cons:
            cost += cw * float(coef @ z[idx]) ** 2
        E = enu_frames(X)
        dE = np.einsum("nij,nj->ni", E, X - priors.target)
        cost += float(np.sum(priors.weight * dE * dE))
        dem_res = None
        if dem is not None and dem_weight > 0 and tie_mask is not None:
            lon, lat, h = ecef_to_geodetic(X[:, 0], X[:, 1], X[:, 2])
            hd = np.asarray(dem.heights(np.asarray(lon), np.asarray(lat)), float)
            dem_res = np.where(tie_mask & np.isfinite(hd), np.asarray(h) - hd, 0.0)
            cost += dem_weight * float(np.sum(dem_res ** 2))
        hist.append({"iteration": it, "cost": cost, "rejected": int(rejected.sum()),
                     "damping": lam})
        # -- normal equations ------------------------------------------------------------------
        acc = _Accum(problem.n_par)
        bp = -problem.prior_w * z
        acc.add_diag(problem.prior_w.astype(float))
        for idx, coef, cw in cons:
            acc.add(idx, idx, cw * np.outer(coef, coef))
            bp[idx] -= cw * coef * float(coef @ z[idx])
        Nxx = np.zeros((n_pts, 3, 3))
        bx = np.zeros((n_pts, 3))
        for li in lins:
            sw = w[li.obs]
            r = np.where(np.isfinite(li.r), li.r, 0.0)
            Jw = li.J * sw[:, None, None]
            Jxw = li.Jx * sw[:, None, None]
            n_loc = li.J.shape[2]
            Jf = li.J.reshape(-1, n_loc)
            acc.add(li.gidx, li.gidx, Jf.T @ Jw.reshape(-1, n_loc))
            np.add.at(bp, li.gidx, -np.einsum("nka,nk->a", Jw, r))
            pidx = obs_point[li.obs]
            nx = Jxw.transpose(0, 2, 1) @ li.Jx
            np.add.at(Nxx, pidx, nx)
            np.add.at(bx, pidx, -np.einsum("nki,nk->ni", Jxw, r))
        # point priors (ENU) and DEM heights
        Wp = np.einsum("nki,nk,nkj->nij", E, priors.weight, E)
        Nxx += Wp
        bx -= np.einsum("nij,nj->ni", Wp, X - priors.target)
        if dem_res is not None:
            up = E[:, 2, :]
            wd = dem_weight * tie_mask.astype(float)
            Nxx += wd[:, None, None] * np.einsum("ni,nj->nij", up, up)
            bx -= (wd * dem_res)[:, None] * up
        # regularise points without enough rays (kept in place)
        weak = ~pt_ok & ~has_prior
        Nxx[weak] += np.eye(3) * 1e6
        tr = np.trace(Nxx, axis1=1, axis2=2)
        Nxx += (1e-12 * np.maximum(tr, 1e-30))[:, None, None] * np.eye(3)
        Ninv = inv3(Nxx)
        if not np.all(np.isfinite(Ninv)):
            raise ConvergenceError("block adjustment: singular point normal matrix; check for "
                                   "points with nearly parallel rays.")
        # Y_o = J_o^T W Jx_o (n, n_loc, 3); reduction of (a, b) = sum Y_a N^-1 Y_b^T
        Zs: list[np.ndarray] = []
        Ys: list[np.ndarray] = []
        img_of = np.full(n_obs, -1)
        pos_of = np.full(n_obs, -1)
        u_pt = np.einsum("nij,nj->ni", Ninv, bx)
        for k, li in enumerate(lins):
            Y = (li.J * w[li.obs][:, None, None]).transpose(0, 2, 1) @ li.Jx
            pidx = obs_point[li.obs]
            Zs.append(Y @ Ninv[pidx])
            Ys.append(Y)
            img_of[li.obs] = k
            pos_of[li.obs] = np.arange(li.obs.size)
            np.add.at(bp, li.gidx, -np.einsum("nab,nb->a", Y, u_pt[pidx]))
        act = np.flatnonzero(active & (img_of >= 0))
        o1, o2 = _pairs(obs_point[act], n_pts)
        o1, o2 = act[o1], act[o2]
        i1, i2 = img_of[o1], img_of[o2]
        keep = i1 <= i2
        o1, o2, i1, i2 = o1[keep], o2[keep], i1[keep], i2[keep]
        key = i1 * len(lins) + i2
        srt = np.argsort(key, kind="stable")
        key, o1, o2 = key[srt], o1[srt], o2[srt]
        bounds = np.flatnonzero(np.diff(key)) + 1
        for g1, g2 in zip(np.r_[0, bounds], np.r_[bounds, key.size], strict=True):
            if g2 <= g1:
                continue
            a, b = divmod(int(key[g1]), len(lins))
            Za = Zs[a][pos_of[o1[g1:g2]]]
            Zb = Ys[b][pos_of[o2[g1:g2]]]
            na, nb = Za.shape[1], Zb.shape[1]
            B = Za.transpose(1, 0, 2).reshape(na, -1) @ Zb.transpose(1, 0, 2).reshape(nb, -1).T
            acc.add(lins[a].gidx, lins[b].gidx, -B)
            if a != b:
                acc.add(lins[b].gidx, lins[a].gidx, -B.T)
        S = acc.matrix()
        if not np.isfinite(cost):
            raise ConvergenceError("block adjustment: non-finite residuals (a point projects "
                                   "outside an image model's domain).")
        if cost > prev_cost * (1 + 1e-9) and it > 1 and settled >= 0:
            lam = max(lam * 10.0, 1e-4)
        else:
            lam = lam / 10.0 if lam > 1e-8 else 0.0
        prev_cost = cost
        dz = _solve_sym(S, bp, lam)
        # back substitution: dX = N_xx^-1 (b_x - N_xz dz)
        rhs_x = bx.copy()
        for li in lins:
            pidx = obs_point[li.obs]
            sw = w[li.obs]
            Jdz = np.einsum("nka,a->nk", li.J, dz[li.gidx])
            np.add.at(rhs_x, pidx, -np.einsum("nki,nk->ni", li.Jx * sw[:, None, None], Jdz))
        dX = np.einsum("nij,nj->ni", Ninv, rhs_x)
        dX[weak] = 0.0
        z = z + dz
        X = X + dX
        step_z = float(np.max(np.abs(dz))) if dz.size else 0.0
        step_x = float(np.max(np.abs(dX))) if dX.size else 0.0
        hist[-1].update(step_z=step_z, step_x_m=step_x)
        fb.set_progress(min(95.0, 100.0 * it / max_iter))
        if step_z < max(tol, 1e-12) and step_x < 1e-3:
            settled += 1
            if not robust or settled >= 2:
                converged = True
                reason = f"converged in {it} iterations"
                break
        else:
            settled = max(settled, 0)
    # final state: residuals at the solution
    lins = problem.linearize(z, X)
    for li in lins:
        res[li.obs] = li.r
    active = ~rejected & np.all(np.isfinite(res), axis=1) & (obs_w > 0)
    cnt = np.bincount(obs_point[active], minlength=n_pts)
    has_prior = np.any(priors.weight > 0, axis=1)
    pt_ok = (cnt >= 2) | (has_prior & (cnt >= 1))
    active &= pt_ok[obs_point]
    w = np.where(active, obs_w, 0.0)
    vtpv = float(np.sum(w * np.sum(np.where(np.isfinite(res), res, 0.0) ** 2, axis=1)))
    n_rows = 2 * int(active.sum())
    n_unk = 3 * int(pt_ok.sum()) + problem.n_par
    n_prior = int(np.count_nonzero(problem.prior_w)) + len(cons) + int(
        np.count_nonzero(priors.weight[pt_ok]))
    vtpv += float(np.sum(problem.prior_w * z * z))
    for idx, coef, cw in cons:
        vtpv += cw * float(coef @ z[idx]) ** 2
    E = enu_frames(X)
    dE = np.einsum("nij,nj->ni", E, X - priors.target)
    vtpv += float(np.sum((priors.weight * dE * dE)[pt_ok]))
    red = max(n_rows + n_prior - n_unk, 1)
    sigma0 = math.sqrt(vtpv / red)
    Nxx = np.zeros((n_pts, 3, 3))
    for li in lins:
        pidx = obs_point[li.obs]
        sw = w[li.obs]
        np.add.at(Nxx, pidx, np.einsum("nki,nk,nkj->nij", li.Jx, np.repeat(sw[:, None], 2, 1),
                                       li.Jx))
    Nxx += np.einsum("nki,nk,nkj->nij", E, priors.weight, E)
    Nxx[~pt_ok] += np.eye(3)
    cov_ecef = inv3(Nxx + 1e-12 * np.eye(3)) * sigma0 ** 2
    cov = np.einsum("nij,njk,nlk->nil", E, cov_ecef, E)
    out = SolveResult(z, X, ~active, res.copy(), sigma0, float(red), it, converged, reason,
                      cov, pt_ok, hist, lins)
    if not converged and raise_on_failure:
        raise ConvergenceError(f"block adjustment did not converge: {reason} (last steps: "
                               f"parameters {hist[-1].get('step_z', float('nan')):.2e} sigma, "
                               f"points {hist[-1].get('step_x_m', float('nan')):.2e} m).", out)
    return out


def intersect_points(
    project_lin: Any, X0: np.ndarray, obs_point: np.ndarray, n_iter: int = 8
) -> np.ndarray:
    """Multi-image forward intersection: Gauss-Newton on the points only.

    ``project_lin(X) -> (r (n_obs, 2) px, Jx (n_obs, 2, 3))`` for all observation rows.
    """
    X = X0.copy()
    n = X.shape[0]
    for _ in range(n_iter):
        r, Jx = project_lin(X)
        ok = np.all(np.isfinite(r), axis=1)
        r = np.where(ok[:, None], r, 0.0)
        Jx = np.where(ok[:, None, None], Jx, 0.0)
        N = np.zeros((n, 3, 3))
        b = np.zeros((n, 3))
        np.add.at(N, obs_point, np.einsum("nki,nkj->nij", Jx, Jx))
        np.add.at(b, obs_point, -np.einsum("nki,nk->ni", Jx, r))
        tr = np.trace(N, axis1=1, axis2=2)
        N += (1e-9 * np.maximum(tr, 1e-12))[:, None, None] * np.eye(3)
        dX = np.einsum("nij,nj->ni", inv3(N), b)
        X = X + dX
        if float(np.max(np.abs(dX), initial=0.0)) < 1e-4:
            break
    return X
