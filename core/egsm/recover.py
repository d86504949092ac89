"""EGSM recovery from RPCs alone (seed Section IV-B), step by step, then one joint refinement.

Steps (frames: ECEF EPSG:4978 metres; pixels in GDAL's convention; see :mod:`.model`):

1. **Lines of sight** (IV-B-1). A grid of reference lines (Chebyshev nodes over the RPC's line
   validity domain, its normalisation box ``LINE_OFF +- LINE_SCALE``) times samples (evenly over
   ``SAMP_OFF +- SAMP_SCALE``) is localized by the RPC at the heights ``HEIGHT_OFF - HEIGHT_SCALE``,
   ``HEIGHT_OFF`` and ``HEIGHT_OFF + HEIGHT_SCALE``. The validity domain, not the raster, is
   sampled: a crop that keeps the full scene's polynomial is then recovered over the full scene
   (the crop alone is far too narrow to observe ``f``).
2. **Projection centre of each reference line** (IV-B-3): least-squares intersection of the
   line's rays (:func:`.rays.intersect_lines`). Its depth along the mean ray is ill-conditioned
   (eigenvalue ratio ~1e4..1e8, reported) and trades off with ``f``; step 6 resolves both.
3. **Focal length and principal point** (IV-B-2, eq. (4)), from the **chords** centre -> ground
   (mid height) of each line rather than from the local lines of sight (whose direction comes
   from two points only ``2 HEIGHT_SCALE`` apart): the in-plane angle of chord ``i`` of line ``l``
   is modelled as ``theta_il = atan((s_i - y0) / f) + c_l``, which is eq. (4) for every pair of
   the line at once (``tan(theta_a - theta_c)`` is eq. (4)); ``f``, ``y0`` and the ``c_l`` are
   solved by Gauss-Newton over all lines. ``y0`` is observable only through the curvature of
   ``atan`` (the ``(s - y0)^2 / f^2`` term): a weak prior (``y0`` = centre of the sampled domain,
   sigma = the domain width, against 1e-4 px data) keeps it finite when the field of view is tiny.
4. **Orbit** (IV-B-4): Chebyshev polynomial of order ``orbit_order`` of the centres over the
   normalised line ``u``.
5. **Orbital frame** (IV-B-5): from the **linear** part of the orbit (see :mod:`.model`).
6. **Sensor rotation** (IV-B-6): initial value per reference line by vector calculation (the
   rotation mapping the chords onto the camera-frame rays ``(0, s - y0, -f)``, a Wahba/Kabsch
   solve; with a straight CCD this is the paper's z = principal ray, x = scan-plane normal),
   roll/pitch/yaw of ``R R_o^T`` fitted by Chebyshev polynomials of order ``attitude_order``.
   The paper's unit quaternion with Chebyshev angular rates is replaced by Chebyshev angles
   (the reasons are in :mod:`.model`: same rotations, far from gimbal lock, linear in the
   coefficients).
7. **Joint refinement** (the paper's least-squares of eq. (5), extended to all parameters):
   Gauss-Newton on ``f``, ``y0``, the orbit and attitude coefficients and (optionally) a
   quadratic CCD bending ``dx = a2 q^2`` (curved scan lines), minimising the image-plane
   residuals of eq. (1) of every grid point at its own line: ``x = -f p_x / p_z`` (-> line px
   through the along-track image rate) and ``y = -f p_y / p_z - (s - y0)`` (sample px), with
   ``p = R_s R_o (X - Xs(l))``. The steps above give a start within the convergence basin;
   the joint solve removes the trade-offs of the separate steps (depth/f, centre/attitude).
   ``x0 = 0`` (absorbed by the pitch); ``dy`` is not estimated (a quadratic ``dy`` is
   degenerate with ``y0``, a linear one with ``f``).

8. **Per-detector line delay** (optional, ``line_delay="auto"``): when the rays of a scan line
   do not meet (diagnostics: LOS miss > 1 m), the refinement is repeated with the detectors of
   image line ``l`` seen from the pose of line ``l + delta(s)``, ``delta`` a polynomial of
   order ``line_delay_order`` (4) in the normalised sample without constant term (a constant
   is a time shift: the orbit absorbs it); kept when significant (> 3 sigma) and the grid RMS
   drops by 20 %. Physical causes: CCD segments / detectors integrating at different instants,
   and RPCs refined by an image-space affine correction (``line += a1 sample``, Grodecki & Dial
   bias compensation: the WHU-TLC ZY-3 RPCs, ~6 lines over the domain), which make the image
   rows slanted scan lines. On SPOT-2 (COSI-Corr RPC of the physical model with its look-angle
   table) a quartic delay is found. See :class:`~.model.EgsmModel` (``line_delay``).

Crop rasters far smaller than the RPC's validity domain (< half of it) get their own grid
nodes and weights (equal total weight to the rest of the domain), so the model is fitted where
the image is while the whole domain still determines ``f``.

The result is an :class:`~egsm.core.egsm.model.EgsmModel` with ``meta["recovery"]``
(diagnostics, class, conditioning, f/y0 reliability, fit statistics on the reference grid, the
line delay attempt (``line_delay``: tried, kept, delay and sigma, grid RMS with and without),
the time source (``time_source``: the RPC's extras or the vendor metadata, see
:mod:`.vendor_meta`) and timings).
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import numpy as np
from numpy.polynomial import chebyshev as C

from ..errors import InputError
from ..feedback import Feedback, ensure_feedback
from ..fileio import jsonable
from ..sensor.camera import Camera, CCDSegment
from ..sensor.frames import angles_from_matrix, orbital_frame, rotation_matrix
from .diagnostics import analyse_rpc
from .model import EgsmModel
from .rays import RayGrid, sampling_domain

_log = logging.getLogger(__name__)

#: Assumed accuracy of the RPC (px) when weighting the y0 prior; see step 3.
_DATA_SIGMA_PX = 1e-4
#: LOS miss (m) above which the automatic line delay is tried (the diagnostics' limit).
_DELAY_MISS_M = 1.0


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# ------------------------------------------------------------------------------------------------
# step 3: f, y0 from the chords
# ------------------------------------------------------------------------------------------------
def _interior_from_chords(
    grid: RayGrid, centres: np.ndarray, y0_prior: float, y0_sigma: float
) -> dict[str, float]:
    """f, y0 (px) from the in-plane angles of the chords centre -> ground (eq. (4), all pairs)."""
    valid = grid.valid
    g = _unit(grid.xyz[:, :, 1, :] - centres[:, None, :])
    g = np.where(valid[..., None], g, 0.0)
    _, _, vt = np.linalg.svd(g)
    normal = vt[:, 2, :]
    e1 = _unit(np.sum(g, axis=1))
    e2 = _unit(np.cross(normal, e1))
    theta = np.arctan2(np.einsum("lsi,li->ls", g, e2), np.einsum("lsi,li->ls", g, e1))
    s = grid.samples
    # orientation: theta increasing with the sample
    flip = np.sign(np.nanmedian(np.where(valid[:, 1:] & valid[:, :-1], np.diff(theta, axis=1),
                                         np.nan), axis=1))
    theta = theta * flip[:, None]
    n_l = theta.shape[0]
    w = valid.astype(float)
    # start: linear fit theta ~ c_l + s / f
    sm = np.sum(w * s, axis=1) / np.sum(w, axis=1)
    tm = np.sum(w * theta, axis=1) / np.sum(w, axis=1)
    slope = np.sum(w * (s - sm[:, None]) * (theta - tm[:, None])) / np.sum(
        w * (s - sm[:, None]) ** 2)
    f = 1.0 / slope
    y0 = y0_prior
    ii = np.flatnonzero(valid.ravel())
    li = np.repeat(np.arange(n_l), s.size)[ii]
    sv = np.tile(s, n_l)[ii]
    tv = theta.ravel()[ii]
    cnt = np.bincount(li, minlength=n_l).astype(float)
    cnt[cnt == 0] = 1.0

    def line_mean(v: np.ndarray) -> np.ndarray:
        return np.bincount(li, weights=v, minlength=n_l) / cnt

    # prior on y0 in angle units: data sigma ~ _DATA_SIGMA_PX / f rad
    wp = (_DATA_SIGMA_PX / f) / y0_sigma
    sigma_f = sigma_y0 = math.nan
    # Gauss-Newton by variable projection: the per-line offsets c_l are linear, eliminated
    # exactly (c_l = line mean of theta - atan), leaving the line-centred Jacobian in f, y0
    for _ in range(20):
        d = sv - y0
        den = f * f + d * d
        a = np.arctan(d / f)
        c = line_mean(tv - a)
        r = a + c[li] - tv
        jf = -d / den
        jy = -f / den
        jac = np.empty((ii.size + 1, 2))
        jac[:-1, 0] = jf - line_mean(jf)[li]
        jac[:-1, 1] = jy - line_mean(jy)[li]
        jac[-1] = (0.0, wp)
        res = np.concatenate([r, [wp * (y0 - y0_prior)]])
        norm = np.linalg.norm(jac, axis=0)
        norm[norm == 0] = 1.0
        step = np.linalg.lstsq(jac / norm, -res, rcond=1e-13)[0] / norm
        f += step[0]
        y0 += step[1]
        if abs(step[0]) < 1e-9 * abs(f) and abs(step[1]) < 1e-7:
            break
    dof = max(ii.size - (2 + n_l), 1)
    s0 = math.sqrt(float(np.sum(r * r)) / dof)
    try:
        cov = np.linalg.pinv((jac / norm).T @ (jac / norm)) / np.outer(norm, norm) * s0 * s0
        sigma_f, sigma_y0 = math.sqrt(max(cov[0, 0], 0)), math.sqrt(max(cov[1, 1], 0))
    except np.linalg.LinAlgError:  # pragma: no cover
        pass
    return {"f": float(f), "y0": float(y0), "sigma_f": sigma_f, "sigma_y0": sigma_y0,
            "angle_rms_rad": s0}


# ------------------------------------------------------------------------------------------------
# step 6: initial rotation by vector calculation (Kabsch per line)
# ------------------------------------------------------------------------------------------------
def _initial_rotations(grid: RayGrid, centres: np.ndarray, f: float, y0: float) -> np.ndarray:
    """R (n_l, 3, 3) ECEF -> camera best mapping each line's chords onto (0, s - y0, -f)."""
    g = _unit(grid.xyz[:, :, 1, :] - centres[:, None, :])
    g = np.where(grid.valid[..., None], g, 0.0)
    s = grid.samples
    u = _unit(np.stack([np.zeros_like(s), s - y0, np.full_like(s, -f)], axis=1))
    h = np.einsum("lsi,sj->lij", g, u)  # sum g u^T
    uu, _, vt = np.linalg.svd(h)
    det = np.linalg.det(np.einsum("lji,lkj->lik", vt, uu))  # det(V U^T)
    dmat = np.zeros((g.shape[0], 3, 3))
    dmat[:, 0, 0] = 1.0
    dmat[:, 1, 1] = 1.0
    dmat[:, 2, 2] = np.sign(det)
    # R = V D U^T maps g -> u
    return np.einsum("lji,ljk,lmk->lim", vt, dmat, uu)


# ------------------------------------------------------------------------------------------------
# step 7: joint refinement
# ------------------------------------------------------------------------------------------------
class _Problem:
    """Observations of the joint refinement and the residual / Jacobian of eq. (1).

    Parameters ``x = [f, y0, a2, d_1..d_nd, orbit, attitude]``; ``d_k`` (lines) are the
    per-detector line delay ``delta = sum_k d_k q^k`` (``q`` = normalised sample of the sampled
    domain): observation ``(l, s)`` is seen from the pose of line ``l + delta(s)``.
    """

    def __init__(self, grid: RayGrid, lc: float, lh: float, s_mid: float, s_half: float,
                 n_o: int, n_a: int, n_d: int = 0) -> None:
        n_l, n_s, n_h = grid.xyz.shape[:3]
        mask = np.broadcast_to(grid.valid[:, :, None], (n_l, n_s, n_h)).ravel()
        li = np.broadcast_to(np.arange(n_l)[:, None, None], (n_l, n_s, n_h)).ravel()[mask]
        sv = np.broadcast_to(grid.samples[None, :, None], (n_l, n_s, n_h)).ravel()[mask]
        self.li, self.s = li, sv
        self.xyz = grid.xyz.reshape(-1, 3)[mask]
        self.u = (grid.lines - lc) / lh
        self.lc, self.lh = lc, lh
        self.q = (sv - s_mid) / s_half
        self.n_o, self.n_a, self.n_d = n_o, n_a, n_d
        self.qpow = np.stack([self.q ** (k + 1) for k in range(n_d)], axis=1) if n_d else \
            np.zeros((sv.size, 0))
        self.rate = 1.0
        self._all = np.arange(sv.size)
        #: observation weights (both coordinates), 1 unless :meth:`weight_raster` is used
        self.w = np.ones(sv.size)

    def weight_raster(self, grid: RayGrid, width: float, height: float) -> None:
        """Weight the observations on the raster so that they count as much as the rest of
        the validity domain (a crop keeping the full scene's polynomial: the model must fit
        where the image is, and the whole domain still determines f)."""
        lines = grid.lines[self.li]
        inside = (self.s >= 0) & (self.s <= width) & (lines >= 0) & (lines <= height)
        n_in = int(np.count_nonzero(inside))
        if 0 < n_in < inside.size:
            self.w = np.where(inside, math.sqrt((inside.size - n_in) / n_in), 1.0)

    @property
    def n_par(self) -> int:
        return 3 + self.n_d + 3 * (self.n_o + 1) + 3 * (self.n_a + 1)

    def unpack(self, x: np.ndarray):
        n_o, n_a, n_d = self.n_o, self.n_a, self.n_d
        f, y0, a2 = x[0], x[1], x[2]
        d = x[3:3 + n_d]
        k = 3 + n_d
        orbit = x[k:k + 3 * (n_o + 1)].reshape(n_o + 1, 3)
        k += 3 * (n_o + 1)
        att = x[k:k + 3 * (n_a + 1)].reshape(n_a + 1, 3)
        return f, y0, a2, d, orbit, att

    @staticmethod
    def pack(f, y0, a2, d, orbit, att) -> np.ndarray:
        return np.concatenate([[f, y0, a2], np.ravel(d), np.ravel(orbit), np.ravel(att)])

    def obs_u(self, d: np.ndarray, line_shift: Any = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(u of the poses, index of each observation's pose): one pose per reference line
        without a delay, one per observation with it."""
        if self.n_d == 0 and np.ndim(line_shift) == 0:
            return self.u + float(line_shift) / self.lh, self.li
        delta = np.zeros_like(self.q)
        for dk in np.asarray(d, float)[::-1]:  # Horner: sum_k d_k q^k, k >= 1
            delta = (delta + dk) * self.q
        return self.u[self.li] + (delta + line_shift) / self.lh, self._all

    def pose(self, orbit: np.ndarray, att: np.ndarray, u: np.ndarray):
        c = C.chebval(u, orbit).T
        c1 = orbit[1] if orbit.shape[0] > 1 else np.zeros(3)
        ro = orbital_frame(orbit[0][None, :] + u[:, None] * c1[None, :],
                           np.broadcast_to(c1, (u.size, 3)))
        ang = C.chebval(u, att).T
        return c, ro, ang

    def image_xy(self, x: np.ndarray, line_shift: Any = 0.0):
        """Image-plane (x, y) px of every observation seen from its own (acquisition) line
        (+ shift, lines: a scalar or one per observation)."""
        f, y0, a2, d, orbit, att = self.unpack(x)
        u, idx = self.obs_u(d, line_shift)
        c, ro, ang = self.pose(orbit, att, u)
        rs = rotation_matrix(ang[:, 0], ang[:, 1], ang[:, 2])
        r = rs @ ro
        p = np.einsum("nij,nj->ni", r[idx], self.xyz - c[idx])
        return -f * p[:, 0] / p[:, 2], -f * p[:, 1] / p[:, 2]

    def residuals(self, x: np.ndarray, use_a2: bool) -> np.ndarray:
        f, y0, a2, _, _, _ = self.unpack(x)
        xi, yi = self.image_xy(x)
        dx = a2 * self.q * self.q if use_a2 else 0.0
        return np.concatenate([self.w * (xi - dx) / self.rate, self.w * (yi - (self.s - y0))])

    def jacobian(self, x: np.ndarray, use_a2: bool) -> tuple[np.ndarray, np.ndarray]:
        """(residuals, Jacobian): analytic in f, y0, a2, the centres and the angles; the orbital
        frame's dependence on the orbit's linear part by forward differences, the line delay's
        by central differences along the line."""
        f, y0, a2, d, orbit, att = self.unpack(x)
        uu, idx = self.obs_u(d)
        c, ro, ang = self.pose(orbit, att, uu)
        rs = rotation_matrix(ang[:, 0], ang[:, 1], ang[:, 2])
        h = 1e-6
        drs = []
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            a_p, a_m = ang + e, ang - e
            drs.append((rotation_matrix(a_p[:, 0], a_p[:, 1], a_p[:, 2])
                        - rotation_matrix(a_m[:, 0], a_m[:, 1], a_m[:, 2])) / (2 * h))
        v = self.xyz - c[idx]
        qo = np.einsum("nij,nj->ni", ro[idx], v)
        p = np.einsum("nij,nj->ni", rs[idx], qo)
        px, py, pz = p[:, 0], p[:, 1], p[:, 2]
        xi, yi = -f * px / pz, -f * py / pz
        n = p.shape[0]
        dxdp = np.stack([-f / pz, np.zeros(n), f * px / pz ** 2], axis=1)
        dydp = np.stack([np.zeros(n), -f / pz, f * py / pz ** 2], axis=1)
        r_full = rs @ ro
        dpdc = -r_full[idx]  # (n, 3, 3): dp / dC
        dxdc = np.einsum("ni,nij->nj", dxdp, dpdc)
        dydc = np.einsum("ni,nij->nj", dydp, dpdc)
        dpda = np.stack([np.einsum("nij,nj->ni", dd[idx], qo) for dd in drs], axis=2)
        # R_o depends on orbit[0] and orbit[1] (the linear part): derivative by differences
        dpdo = np.zeros((n, 3, 2, 3))
        if self.n_o >= 1:
            c0, c1 = orbit[0], orbit[1]
            for k in range(2):
                for j in range(3):
                    hk = 1e-3 * max(1.0, float(np.linalg.norm(orbit[k])) * 1e-6)
                    cp0, cp1 = c0.copy(), c1.copy()
                    (cp0 if k == 0 else cp1)[j] += hk
                    ro_p = orbital_frame(cp0[None, :] + uu[:, None] * cp1[None, :],
                                         np.broadcast_to(cp1, (uu.size, 3)))
                    dro = (ro_p - ro) / hk
                    m = np.matmul(rs, dro)  # per pose
                    dpdo[:, :, k, j] = np.einsum("nij,nj->ni", m[idx], v)
        dxda = np.einsum("ni,nij->nj", dxdp, dpda)
        dyda = np.einsum("ni,nij->nj", dydp, dpda)
        to = C.chebvander(uu, self.n_o)[idx]  # (n, n_o + 1)
        ta = C.chebvander(uu, self.n_a)[idx]
        jx = np.zeros((n, self.n_par))
        jy = np.zeros((n, self.n_par))
        jx[:, 0] = xi / f
        jy[:, 0] = yi / f
        jy[:, 1] = 1.0
        if use_a2:
            jx[:, 2] = -self.q * self.q
        k = 3
        if self.n_d:
            eps = 0.05  # lines
            xp, yp = self.image_xy(x, np.full(n, eps))
            xm, ym = self.image_xy(x, np.full(n, -eps))
            gx, gy = (xp - xm) / (2 * eps), (yp - ym) / (2 * eps)
            jx[:, k:k + self.n_d] = gx[:, None] * self.qpow
            jy[:, k:k + self.n_d] = gy[:, None] * self.qpow
            k += self.n_d
        jx[:, k:k + 3 * (self.n_o + 1)] = (to[:, :, None] * dxdc[:, None, :]).reshape(n, -1)
        jy[:, k:k + 3 * (self.n_o + 1)] = (to[:, :, None] * dydc[:, None, :]).reshape(n, -1)
        jx[:, k:k + 6] += np.einsum("ni,nikj->nkj", dxdp, dpdo).reshape(n, 6)
        jy[:, k:k + 6] += np.einsum("ni,nikj->nkj", dydp, dpdo).reshape(n, 6)
        k += 3 * (self.n_o + 1)
        jx[:, k:] = (ta[:, :, None] * dxda[:, None, :]).reshape(n, -1)
        jy[:, k:] = (ta[:, :, None] * dyda[:, None, :]).reshape(n, -1)
        dx = a2 * self.q * self.q if use_a2 else 0.0
        w = self.w
        res = np.concatenate([w * (xi - dx) / self.rate, w * (yi - (self.s - y0))])
        return res, np.vstack([w[:, None] * jx / self.rate, w[:, None] * jy])


def _refine(prob: _Problem, x: np.ndarray, use_a2: bool, y0_prior: float, y0_sigma: float,
            max_iter: int, fb: Feedback) -> tuple[np.ndarray, dict[str, Any]]:
    """Gauss-Newton with column scaling and an SVD solve; returns (x, statistics)."""
    n_p = x.size
    free = np.ones(n_p, bool)
    free[2] = use_a2
    wp = _DATA_SIGMA_PX / y0_sigma
    it = 0
    info: dict[str, Any] = {}
    prev_cost = math.inf
    for it in range(1, max_iter + 1):
        fb.check_cancel()
        res, jac = prob.jacobian(x, use_a2)
        prior_row = np.zeros(n_p)
        prior_row[1] = wp
        res = np.concatenate([res, [wp * (x[1] - y0_prior)]])
        jac = np.vstack([jac, prior_row])[:, free]
        cost = float(res @ res)
        norm = np.linalg.norm(jac, axis=0)
        norm[norm == 0] = 1.0
        js = jac / norm
        # normal equations of the column-scaled Jacobian, solved by eigen-decomposition
        # (condition <= ~1e7 here, so ~1e14 for N: still exact enough for Gauss-Newton steps,
        # whose residuals are evaluated exactly; 10x faster than an SVD of the tall matrix)
        ev, vec = np.linalg.eigh(js.T @ js)
        keep = ev > ev[-1] * 1e-26
        step_s = -(vec[:, keep] @ ((vec[:, keep].T @ (js.T @ res)) / ev[keep]))
        step = np.zeros(n_p)
        step[free] = step_s / norm
        if cost > prev_cost * (1 + 1e-9) and it > 2:
            step *= 0.5
        x = x + step
        # converged: the step changes no residual by more than 1e-5 px (100x below the
        # accuracy targets), or the cost no longer decreases
        stalled = it >= 2 and abs(prev_cost - cost) <= 1e-6 * cost
        prev_cost = cost
        change = float(np.max(np.abs(js @ step_s)))
        if change < 1e-5 or stalled:
            break
    # statistics: residuals at the final parameters, covariance from the last Jacobian (one
    # step of < 1e-5 px away: the same to many digits)
    res = prob.residuals(x, use_a2)
    res_all = np.concatenate([res, [wp * (x[1] - y0_prior)]])
    dof = max(res.size - int(np.count_nonzero(free)), 1)
    s0 = math.sqrt(float(res_all @ res_all) / dof)
    keep = ev > ev[-1] * 1e-26
    cov_s = (vec[:, keep] / ev[keep]) @ vec[:, keep].T
    sv = np.sqrt(np.maximum(ev[::-1], ev[-1] * 1e-26))
    sig = np.full(n_p, math.nan)
    sig[free] = np.sqrt(np.maximum(np.diag(cov_s), 0.0)) / norm * s0
    info.update(iterations=it, sigma0_px=s0, condition=float(sv[0] / sv[-1]),
                sigma_f_px=float(sig[0]), sigma_y0_px=float(sig[1]),
                sigma_a2_px=float(sig[2]) if use_a2 else math.nan,
                sigma_delay_lines=[float(v) for v in sig[3:3 + prob.n_d]],
                n_obs=int(res.size), n_par=int(np.count_nonzero(free)))
    n = res.size // 2
    res = res / np.concatenate([prob.w, prob.w])
    info["grid_rms_line_px"] = float(np.sqrt(np.mean(res[:n] ** 2)))
    info["grid_rms_sample_px"] = float(np.sqrt(np.mean(res[n:] ** 2)))
    info["grid_max_line_px"] = float(np.max(np.abs(res[:n])))
    info["grid_max_sample_px"] = float(np.max(np.abs(res[n:])))
    return x, info


def _auto_attitude_order(angles: np.ndarray, u: np.ndarray, f: float, agile: bool) -> int:
    """Smallest order (2..7) whose Chebyshev fit of the initial angles reaches the noise floor."""
    floor = None
    rms = {}
    for n in range(2, 8):
        coef = C.chebfit(u, angles, n)
        rms[n] = float(np.sqrt(np.mean((C.chebval(u, coef).T - angles) ** 2))) * f
    floor = rms[7]
    order = 7
    for n in range(2, 8):
        if rms[n] <= max(1.5 * floor, 2e-3):
            order = n
            break
    return max(order, 4 if agile else 3)


def _vendor_time(rpc) -> tuple[float, float, str, str]:
    """(t0, dt, epoch_utc, source): the RPC's extras (``t0``/``dt``/``epoch_utc``), else the
    line time of its vendor metadata (Maxar XML, SPOT DIMAP; :mod:`.vendor_meta`)."""
    ex = getattr(rpc, "extras", {}) or {}
    def num(*keys):
        for k in keys:
            if k in ex:
                try:
                    return float(ex[k])
                except (TypeError, ValueError):
                    pass
        return math.nan
    t0 = num("t0", "t0_s", "first_line_time_s")
    dt = num("dt", "dt_s", "line_period_s")
    epoch = str(ex.get("epoch_utc", ex.get("acquisition_time", "")) or "")
    if math.isfinite(t0) and math.isfinite(dt):
        return t0, dt, epoch, "rpc extras"
    from .vendor_meta import vendor_time

    vt0, vdt, vepoch, src = vendor_time(rpc)
    if math.isfinite(vt0) and math.isfinite(vdt):
        return vt0, vdt, vepoch, f"vendor metadata {src}"
    return t0, dt, epoch, ""


def recover_egsm(
    rpc_model,
    *,
    orbit_order: int = 4,
    attitude_order: int | None = None,
    ccd_distortion: bool | str = "auto",
    feedback: Feedback | None = None,
    n_lines: int = 31,
    n_samples: int = 31,
    max_iter: int = 12,
    image_id: str | None = None,
    allow_inconsistent: bool = True,
    max_residual_px: float = 1.0,
    line_delay: bool | str = "auto",
    line_delay_order: int = 4,
) -> EgsmModel:
    """Recover the equivalent push-broom sensor model of an RPC (seed Section IV-B).

    Args:
        rpc_model: an :class:`~egsm.core.rpc.model.RPCModel` (level-1 push-broom image).
        orbit_order: Chebyshev order of the orbit (the paper: 3..4).
        attitude_order: Chebyshev order of roll/pitch/yaw; ``None`` = automatic (the noise
            floor of the initial per-line attitude, at least 3, at least 4 for agile scanning,
            i.e. a platform pitching during the scan).
        ccd_distortion: estimate a quadratic bending of the CCD line along track (curved scan
            lines): ``True``, ``False`` or ``"auto"`` (kept when significant: > 3 sigma and
            > 1e-3 px).
        feedback: progress / cancel.
        n_lines, n_samples: reference grid of the recovery (lines at Chebyshev nodes).
        max_iter: Gauss-Newton iterations of the joint refinement.
        image_id: identifier of the model (default: the RPC source's file stem).
        allow_inconsistent: recover RPCs the diagnostics classify as "inconsistent" (the model is
            then only as good as the RPC; ``meta["recovery"]["class"]`` says so); ``False``
            raises :class:`InputError` for them.
        max_residual_px: refuse (InputError) when the refined EGSM misses the RPC by more than
            this on the reference grid (px): such an RPC is no push-broom model.
        line_delay: estimate a per-detector line delay ``delta(s)`` (polynomial of order
            ``line_delay_order`` without constant; :class:`~.model.EgsmModel`): ``True``,
            ``False`` or ``"auto"`` (tried when the rays of a scan line do not meet, LOS miss >
            1 m, and kept when significant and it cuts the grid RMS by 20 %).
        line_delay_order: order of ``delta(s)`` (1 linear, 2 quadratic, ...; default 4).

    Returns:
        The :class:`~egsm.core.egsm.model.EgsmModel`; ``meta["recovery"]`` holds the diagnostics,
        class, conditioning, f/y0 reliability, reference-grid fit statistics and timings.

    Raises:
        InputError: frame sensors (SkySat/PlanetScope frames), map-projected products, RPCs the
            localization cannot invert; Cancelled.
    """
    fb = ensure_feedback(feedback)
    t_start = time.perf_counter()
    name = rpc_model.source or "RPC"
    if orbit_order < 1 or orbit_order > 9:
        raise InputError(f"orbit_order {orbit_order}: must be within 1..9.")
    if attitude_order is not None and not (0 <= attitude_order <= 12):
        raise InputError(f"attitude_order {attitude_order}: must be within 0..12 (or None).")
    if ccd_distortion not in (True, False, "auto"):
        raise InputError(f"ccd_distortion {ccd_distortion!r}: use True, False or 'auto'.")
    if line_delay not in (True, False, "auto"):
        raise InputError(f"line_delay {line_delay!r}: use True, False or 'auto'.")
    if not 0 <= int(line_delay_order) <= 4:
        raise InputError(f"line_delay_order {line_delay_order}: must be within 0..4.")
    n_lines = max(int(n_lines), orbit_order + 3, (attitude_order or 0) + 3, 9)
    n_samples = max(int(n_samples), 7)

    try:
        return _recover(rpc_model, orbit_order, attitude_order, ccd_distortion, fb, n_lines,
                        n_samples, max_iter, image_id, allow_inconsistent, max_residual_px,
                        t_start, line_delay, int(line_delay_order))
    except np.linalg.LinAlgError as exc:
        raise InputError(f"{name}: the RPC's lines of sight are numerically degenerate ({exc}); "
                         "it does not describe a push-broom camera an EGSM can be recovered "
                         "from.") from exc


def _recover(rpc_model, orbit_order, attitude_order, ccd_distortion, fb, n_lines, n_samples,
             max_iter, image_id, allow_inconsistent, max_residual_px, t_start, line_delay,
             line_delay_order) -> EgsmModel:
    import os

    timings: dict[str, float] = {}
    name = rpc_model.source or "RPC"
    diag, grid, centres = analyse_rpc(rpc_model, n_lines=n_lines, n_samples=n_samples)
    timings["rays_s"] = time.perf_counter() - t_start
    fb.set_progress(30)
    fb.check_cancel()
    if diag.classification == "frame":
        raise InputError(
            f"{name}: this RPC describes a frame camera (all scan lines share one projection "
            f"centre: centre travel / ground travel = {diag.centre_travel_ratio:.3f}), e.g. a "
            "SkySat/PlanetScope frame; an EGSM is a push-broom model. Use the RPC directly (or a "
            "frame model).")
    if diag.classification == "map-projected":
        raise InputError(
            f"{name}: this RPC belongs to a map-projected product (orthogonal ground axes, equal "
            f"GSDs, lines of sight of a row that do not meet: {diag.los_miss_max_m:.1f} m); an "
            "EGSM needs a level-1 (sensor geometry) image.")
    if diag.classification == "inconsistent" and not allow_inconsistent:
        raise InputError(f"{name}: the RPC is not a consistent push-broom model "
                         f"({'; '.join(diag.notes)}).")
    if diag.classification == "inconsistent":
        fb.warning(f"{name}: RPC classified as inconsistent ({'; '.join(diag.notes)}); the EGSM "
                   "is only as good as the RPC.")

    s0, l0, s1, l1, _, _ = sampling_domain(rpc_model)
    lc, lh = 0.5 * (l0 + l1), 0.5 * (l1 - l0)
    s_mid, s_half = 0.5 * (s0 + s1), 0.5 * (s1 - s0)
    width, height = rpc_model.raster_size()

    # step 3: f, y0 from the chords
    t = time.perf_counter()
    io0 = _interior_from_chords(grid, centres, s_mid, 2.0 * s_half)
    f0, y00 = io0["f"], io0["y0"]
    # step 4: orbit
    u = (grid.lines - lc) / lh
    orbit0 = C.chebfit(u, centres, orbit_order)
    # steps 5-6: orbital frame and initial attitude
    rot = _initial_rotations(grid, centres, f0, y00)
    proto = EgsmModel("x", Camera("x", f0, width), int(height), lc, lh, orbit0, np.zeros((1, 3)))
    ro = proto.orbital_rotation(grid.lines)
    rs = rot @ np.transpose(ro, (0, 2, 1))
    ang = np.unwrap(np.stack(angles_from_matrix(rs), axis=1), axis=0)
    pitch_span = float(np.ptp(ang[:, 1]))
    agile = pitch_span * f0 > 50.0 * (grid.lines[-1] - grid.lines[0]) / max(width, 1) or \
        diag.centre_travel_ratio > 1.5
    n_a = attitude_order if attitude_order is not None else _auto_attitude_order(
        ang, u, f0, agile)
    att0 = C.chebfit(u, ang, n_a)
    timings["initial_s"] = time.perf_counter() - t
    fb.set_progress(45)

    # step 7: joint refinement
    t = time.perf_counter()
    prob = _Problem(grid, lc, lh, s_mid, s_half, orbit_order, n_a)
    small_raster = bool(width < 0.5 * (s1 - s0) or height < 0.5 * (l1 - l0))
    if small_raster:
        prob.weight_raster(grid, float(width), float(height))
    x = _Problem.pack(f0, y00, 0.0, [], orbit0, att0)
    xi_a, _ = prob.image_xy(x)
    xi_b, _ = prob.image_xy(x, line_shift=1.0)
    rate = float(np.median(np.abs(xi_b - xi_a)))
    prob.rate = rate if math.isfinite(rate) and rate > 0 else 1.0
    use_a2 = ccd_distortion is not False
    x, info = _refine(prob, x, use_a2, s_mid, 2.0 * s_half, max_iter, fb.scaled(45, 90))
    a2_kept = use_a2
    if ccd_distortion == "auto":
        a2, sa2 = float(x[2]), info["sigma_a2_px"]
        if not (abs(a2) > 1e-3 and abs(a2) > 3.0 * (sa2 if math.isfinite(sa2) else 0.0)):
            x[2] = 0.0
            x, info = _refine(prob, x, False, s_mid, 2.0 * s_half, min(max_iter, 4),
                              fb.scaled(90, 95))
            a2_kept = False
    # optional per-detector line delay (rows whose rays do not meet; see EgsmModel)
    delay_info: dict[str, Any] = {"tried": False}
    want_delay = line_delay is True or (line_delay == "auto"
                                        and diag.los_miss_max_m > _DELAY_MISS_M)
    if want_delay and line_delay_order > 0:
        prob_d = _Problem(grid, lc, lh, s_mid, s_half, orbit_order, n_a, n_d=line_delay_order)
        prob_d.rate = prob.rate
        prob_d.w = prob.w
        f_, y0_, a2_, _, orbit_, att_ = prob.unpack(x)
        xd = _Problem.pack(f_, y0_, a2_, np.zeros(line_delay_order), orbit_, att_)
        xd, info_d = _refine(prob_d, xd, a2_kept, s_mid, 2.0 * s_half, max_iter,
                             fb.scaled(95, 98))
        worst0 = max(info["grid_max_line_px"], info["grid_max_sample_px"])
        worst1 = max(info_d["grid_max_line_px"], info_d["grid_max_sample_px"])
        rms0 = math.hypot(info["grid_rms_line_px"], info["grid_rms_sample_px"])
        rms1 = math.hypot(info_d["grid_rms_line_px"], info_d["grid_rms_sample_px"])
        d_est = prob_d.unpack(xd)[3]
        sd = np.asarray(info_d["sigma_delay_lines"], float)
        significant = bool(np.any(np.abs(d_est) > np.maximum(3.0 * np.nan_to_num(sd), 1e-3)))
        keep = line_delay is True or (significant and math.isfinite(rms1) and rms1 < 0.8 * rms0
                                      and worst1 <= worst0)
        delay_info = {"tried": True, "kept": bool(keep), "delay_lines": d_est.tolist(),
                      "sigma_lines": sd.tolist(), "grid_rms_px_without": rms0,
                      "grid_rms_px_with": rms1}
        if keep:
            prob, x, info = prob_d, xd, info_d
    timings["refine_s"] = time.perf_counter() - t
    f, y0, a2, d_fit, orbit, att = prob.unpack(x)
    worst = max(info["grid_max_line_px"], info["grid_max_sample_px"])
    if not math.isfinite(worst) or worst > max_residual_px:
        raise InputError(
            f"{name}: no push-broom EGSM reproduces this RPC (worst residual on the reference "
            f"grid {worst:.3g} px > {max_residual_px} px; diagnostics: "
            f"{'; '.join(diag.notes) or diag.classification}); it is not a level-1 push-broom "
            "RPC.")
    if not (math.isfinite(f) and f > 0 and np.all(np.isfinite(orbit)) and np.all(np.isfinite(att))):
        raise InputError(f"{name}: the EGSM refinement diverged (f = {f}); the RPC is not a "
                         "usable push-broom model.")

    # the CCD bending over the sampled domain, re-expressed on the camera's segment [0, width)
    m_i, h_i = 0.5 * width, 0.5 * width
    dlt = m_i - s_mid
    a2 = float(a2) if a2_kept else 0.0
    dxc = (a2 * dlt * dlt / s_half ** 2, 2 * a2 * h_i * dlt / s_half ** 2,
           a2 * h_i * h_i / s_half ** 2)
    # the line delay over the sampled domain, re-expressed in the camera's q = (s - w/2) / (w/2)
    delay_coef: tuple[float, ...] = ()
    if prob.n_d:
        P = np.polynomial.Polynomial
        delay_coef = tuple(float(v) for v in
                           P(np.concatenate([[0.0], d_fit]))(P([dlt / s_half, h_i / s_half])).coef)
    sensor = rpc_model.sensor or "RPC-EGSM"
    camera = Camera(str(sensor), float(f), int(width), 0.0, float(y0),
                    segments=(CCDSegment(0.0, float(width), dx=dxc),))
    t0, dt, epoch, time_source = _vendor_time(rpc_model)
    if image_id is None:
        image_id = os.path.splitext(os.path.basename(rpc_model.source or "image"))[0]
    crop_note = None
    if diag.crop_refit:
        crop_note = ("the RPC was refitted over a crop (narrow validity domain): f and y0 are "
                     "meaningless (only the model as a whole is equivalent)")
    fov = 2.0 * s_half / f
    rel_sf = info["sigma_f_px"] / f
    recovery = {
        "method": "egsm.recover_egsm (seed IV-B, chords eq. (4), joint Gauss-Newton)",
        "class": diag.classification,
        "diagnostics": diag.to_dict(),
        "orbit_order": orbit_order,
        "attitude_order": n_a,
        "attitude_order_auto": attitude_order is None,
        "agile": bool(agile),
        "ccd_distortion": bool(a2_kept),
        "ccd_bending_px": a2,
        "line_delay": jsonable(dict(delay_info, model_coefficients_lines=list(delay_coef))),
        "line_domain_px": [l0, l1],
        "sample_domain_px": [s0, s1],
        "grid": [int(grid.lines.size), int(grid.samples.size), int(grid.heights.size)],
        "field_of_view_rad": fov,
        "initial": {"f_px": f0, "y0_px": y00, "sigma_f_px": io0["sigma_f"],
                    "sigma_y0_px": io0["sigma_y0"],
                    "intersection_eig_ratio_median": diag.intersection_eig_ratio},
        "conditioning": info["condition"],
        "f_reliable": bool(rel_sf < 1e-4 and not diag.crop_refit),
        "y0_reliable": bool(info["sigma_y0_px"] < 1.0 and not diag.crop_refit),
        "sigma_f_rel": rel_sf,
        "notes": list(diag.notes) + ([crop_note] if crop_note else []),
        "fit": info,
        "along_track_rate_px_per_line": prob.rate,
        "time_source": time_source,
        "timings_s": timings,
    }
    timings["total_s"] = time.perf_counter() - t_start
    model = EgsmModel(
        image_id=str(image_id), camera=camera, height=int(height), line_center=lc,
        line_half=lh, orbit=orbit, attitude=att, t0=t0, dt=dt, epoch_utc=epoch,
        meta={"source_rpc": rpc_model.source, "recovery": jsonable(recovery)},
        line_delay=delay_coef,
    )
    fb.set_progress(100)
    return model


def recover_files(
    sources: list[str],
    out_dir: str,
    *,
    report_path: str | None = None,
    feedback: Feedback | None = None,
    evaluate: bool = True,
    **options: Any,
) -> dict[str, Any]:
    """Batch recovery: one EGSM JSON per input (``<image_id>_egsm.json`` in ``out_dir``).

    ``sources``: RPC files or images with RPCs (anything :meth:`RPCModel.read` reads).
    Inputs the recovery refuses (frame sensors, map-projected products, unreadable RPCs) are
    listed in the report and the result, the others still processed; :class:`InputError` when
    none could be recovered. ``options`` go to :func:`recover_egsm`. With ``evaluate`` the Table
    III statistics are computed (and reported). ``report_path``: HTML report (optional).

    Returns a dict: ``models`` (written JSON paths), ``results`` (:class:`.report.RecoveryResult`
    per input), ``rmse_line_max``/``rmse_sample_max``/``rmse_line_median``/
    ``rmse_sample_median`` (px, NaN without evaluation), ``n_models``, ``report``.
    """
    import os

    from ..errors import Cancelled, EgsmError
    from ..rpc.model import RPCModel
    from .report import RecoveryResult, evaluate_result, write_recovery_report

    fb = ensure_feedback(feedback)
    if not sources:
        raise InputError("no input RPC file or image given.")
    os.makedirs(out_dir, exist_ok=True)
    results: list[RecoveryResult] = []
    used: set[str] = set()
    n = len(sources)
    for k, src in enumerate(sources):
        fb.check_cancel()
        base = os.path.splitext(os.path.basename(src))[0] or f"image{k + 1}"
        image_id = base
        i = 2
        while image_id in used:
            image_id = f"{base}_{i}"
            i += 1
        used.add(image_id)
        sub = fb.scaled(100.0 * k / n, 100.0 * (k + 1) / n)
        try:
            rpc = RPCModel.read(src)
        except EgsmError as exc:
            results.append(RecoveryResult(image_id, None, error=str(exc)))
            fb.warning(f"{src}: {exc}")
            continue
        try:
            model = recover_egsm(rpc, feedback=sub.scaled(0, 70), image_id=image_id, **options)
        except Cancelled:
            raise
        except EgsmError as exc:
            results.append(RecoveryResult(image_id, rpc, error=str(exc)))
            fb.warning(str(exc))
            continue
        res = (evaluate_result(image_id, rpc, model) if evaluate
               else RecoveryResult(image_id, rpc, model))
        out = os.path.join(out_dir, f"{image_id}_egsm.json")
        if res.stats is not None:
            model.meta["recovery"]["table3"] = jsonable(res.stats.to_dict())
        model.write_json(out)
        res.output = out
        results.append(res)
        if res.stats is not None:
            fb.info(f"{image_id}: f = {model.focal_length:.1f} px, RMSE line/sample "
                    f"{res.stats.rmse_line:.4f}/{res.stats.rmse_sample:.4f} px, max "
                    f"{res.stats.max_abs:.4f} px -> {out}")
        sub.set_progress(100)
    good = [r for r in results if r.model is not None]
    if not good:
        raise InputError("no EGSM could be recovered: " + "; ".join(
            f"{r.image_id}: {r.error}" for r in results))
    rl = np.array([r.stats.rmse_line for r in good if r.stats is not None])
    rs = np.array([r.stats.rmse_sample for r in good if r.stats is not None])

    def agg(a: np.ndarray, fn) -> float:
        return float(fn(a)) if a.size else math.nan

    if report_path:
        write_recovery_report(results, report_path)
    return {
        "models": [r.output for r in good], "results": results, "n_models": len(good),
        "rmse_line_max": agg(rl, np.max), "rmse_sample_max": agg(rs, np.max),
        "rmse_line_median": agg(rl, np.median), "rmse_sample_median": agg(rs, np.median),
        "report": report_path,
    }
