"""Area-based matching: coarse-to-fine normalised cross-correlation, then least-squares matching.

Geometry (all vectorised over points)
    A point of the **reference** image at GDAL coordinates ``p`` is looked for in the **target**
    image around a predicted position ``t`` with a local affine ``A`` (2 x 2, target px per
    reference px: ``A[:, 0]`` is the target displacement for one reference sample, ``A[:, 1]``
    for one reference line) that comes from the sensor models (:mod:`.extract`). Windows are
    sampled in the target on the reference-aligned grid ``t + A (u, v)``, ``u, v`` integer
    offsets, so rotation, scale and shear between the views are removed before correlating.

Coarse to fine
    At pyramid level ``k`` (factor ``f = 2^k``, :mod:`.features`) the template is the reference
    level image around ``p / f`` and the search area the target level image around ``t / f``
    (same ``A``: both images scale by ``f``). The coarsest level searches +-``search_px / f``
    (plus one) level pixels, the finer ones +-2 level pixels around the position brought down
    from the level above. The normalised cross-correlation (NCC) surface (FFT,
    :func:`scipy.signal.fftconvolve`, or direct sums for small searches) has its peak refined by a
    parabola per axis. A peak less than :data:`FLAT_NCC` above the NCC at the predicted position
    is inconclusive (smooth or one-directional texture at that scale: a shifted ramp correlates
    as well as the true position) and keeps the prediction; otherwise a peak on the border of
    the search area (the match lies outside it) or below the level threshold drops the point.
    With several candidate positions per point (heights along the epipolar curve) the coarsest
    level keeps the best peak over all of them.

Least-squares matching (Gruen 1985, affine + radiometric)
    At full resolution the target window ``G`` is related to the template ``T`` by
    ``T(x) = r0 + r1 G(t + A (x + d0 + D x))`` with 8 unknowns per point (``d0`` 2, ``D`` 4,
    ``r0``, ``r1``), solved by Gauss-Newton; each iteration updates ``t <- t + A d0`` and
    ``A <- A (I + D)``. Grey values between pixels are cubic B-spline interpolated
    (:func:`scipy.ndimage.spline_filter` once per image, then ``map_coordinates``); gradients are
    central differences of the resampled window (they only steer the iteration; the solution is
    fixed by the residuals). The result: the sub-pixel target position of the window centre, its
    standard deviation from ``sigma0^2 (J^T J)^-1``, and the correlation coefficient of ``T`` and
    the resampled ``G`` at the solution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, signal

from ._kernels import kernels

#: Search radius (level px) on the pyramid levels below the coarsest one.
FINE_SEARCH = 2

#: A pyramid-level NCC peak must exceed the NCC at the predicted position by this much to move
#: the point; otherwise the surface is taken as inconclusive and the prediction is kept.
FLAT_NCC = 0.02

#: Points per batch in the NCC / LSM kernels (bounds temporary memory).
_BATCH = 2048


def spline_coefficients(image: np.ndarray) -> np.ndarray:
    """Cubic B-spline coefficients of ``image`` (float32) for :func:`sample_affine` ``order=3``."""
    return ndimage.spline_filter(np.asarray(image, np.float32), order=3, output=np.float32,
                                 mode="mirror")


def sample_affine(
    image: np.ndarray,
    s: np.ndarray,
    l: np.ndarray,  # noqa: E741 - GDAL line
    a: np.ndarray,
    offsets: np.ndarray,
    order: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Grey values on the grids ``(s, l) + a (u, v)``, ``u, v`` in ``offsets``.

    Args:
        image: 2-D array (grey values for ``order`` 0/1; spline coefficients from
            :func:`spline_coefficients` for ``order`` 3).
        s, l: (N,) grid centres, GDAL pixel coordinates of ``image``.
        a: (N, 2, 2) affine per point (rows: sample, line; columns: u, v).
        offsets: 1-D offsets (px of the grid) along both grid axes.
        order: interpolation order (1 bilinear, 3 cubic B-spline).

    Returns:
        (values (N, m, m) float32 with rows along ``v`` and columns along ``u``, inside (N,)
        True where every grid node lies inside the image).
    """
    n = s.size
    m = offsets.size
    k = kernels()
    if k is not None:
        out = np.empty((n, m, m), np.float32)
        inside = np.empty(n, np.bool_)
        k.sample_grid(image, np.ascontiguousarray(s, float), np.ascontiguousarray(l, float),
                      np.ascontiguousarray(a, float), np.ascontiguousarray(offsets, float),
                      int(order), out, inside)
        return out, inside
    uu, vv = np.meshgrid(offsets, offsets)
    ss = s[:, None, None] + a[:, 0, 0, None, None] * uu + a[:, 0, 1, None, None] * vv
    ll = l[:, None, None] + a[:, 1, 0, None, None] * uu + a[:, 1, 1, None, None] * vv
    rows = ll - 0.5
    cols = ss - 0.5
    h, w = image.shape
    inside = ((rows >= 0.0) & (rows <= h - 1.0) & (cols >= 0.0) & (cols <= w - 1.0)).reshape(
        n, -1).all(axis=1)
    vals = ndimage.map_coordinates(image, [rows.ravel(), cols.ravel()], order=order,
                                   mode="mirror", prefilter=False, output=np.float32)
    return vals.reshape(n, m, m), inside


def _box_sum(x: np.ndarray, w: int) -> np.ndarray:
    """Sums over all ``w x w`` windows of each (N, M, M) slice: (N, M - w + 1, M - w + 1)."""
    c = np.cumsum(np.cumsum(x, axis=1, dtype=np.float64), axis=2)
    c = np.pad(c, ((0, 0), (1, 0), (1, 0)))
    return c[:, w:, w:] - c[:, :-w, w:] - c[:, w:, :-w] + c[:, :-w, :-w]


def ncc_surface(template: np.ndarray, search: np.ndarray) -> np.ndarray:
    """NCC of each (N, w, w) template at every position of its (N, w + 2r, w + 2r) search area.

    Returns (N, 2r + 1, 2r + 1); element ``[n, r + dv, r + du]`` is the NCC at offset (du, dv).
    Flat windows (zero variance) give 0.
    """
    w = template.shape[1]
    k = kernels()
    m = search.shape[1] - w + 1
    if k is not None and m <= 7:  # small searches: direct sums (FFT wins above, measured)
        out = np.empty((template.shape[0], m, m))
        k.ncc_surface(np.ascontiguousarray(template, np.float64),
                      np.ascontiguousarray(search, np.float64), out)
        return out
    t = template.astype(np.float64)
    t = t - t.mean(axis=(1, 2), keepdims=True)
    tn = np.sqrt((t * t).sum(axis=(1, 2)))
    sch = search.astype(np.float64)
    num = signal.fftconvolve(sch, t[:, ::-1, ::-1], mode="valid", axes=(1, 2))
    s1 = _box_sum(sch, w)
    s2 = _box_sum(sch * sch, w)
    var = np.maximum(s2 - s1 * s1 / (w * w), 0.0)
    den = tn[:, None, None] * np.sqrt(var)
    with np.errstate(invalid="ignore", divide="ignore"):
        ncc = np.where(den > 1e-9 * (1.0 + tn[:, None, None] ** 2), num / den, 0.0)
    return ncc


def ncc_peak(ncc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sub-pixel peak of NCC surfaces (N, M, M) centred on offset 0.

    Returns (du, dv, peak value, interior) with ``interior`` False where the integer peak lies
    on the border of the surface (the true peak may lie outside the searched area).
    """
    n, m, _ = ncc.shape
    r = (m - 1) // 2
    flat = ncc.reshape(n, -1)
    k = np.argmax(flat, axis=1)
    iv, iu = k // m, k % m
    peak = flat[np.arange(n), k]
    interior = (iu > 0) & (iu < m - 1) & (iv > 0) & (iv < m - 1)
    ivc, iuc = np.clip(iv, 1, m - 2), np.clip(iu, 1, m - 2)
    idx = np.arange(n)
    c0 = ncc[idx, ivc, iuc]

    def vertex(a, b):
        d = a - 2.0 * c0 + b
        with np.errstate(invalid="ignore", divide="ignore"):
            x = np.where(d < 0.0, 0.5 * (a - b) / d, 0.0)
        return np.clip(x, -0.5, 0.5)

    du = iuc + vertex(ncc[idx, ivc, iuc - 1], ncc[idx, ivc, iuc + 1]) - r
    dv = ivc + vertex(ncc[idx, ivc - 1, iuc], ncc[idx, ivc + 1, iuc]) - r
    return du, dv, peak, interior


@dataclass(frozen=True)
class MatchOutput:
    """Result of :func:`match_points` (arrays over the N input points).

    ``s``, ``l``: target GDAL coordinates; ``a``: (N, 2, 2) final local affine; ``correlation``:
    LSM correlation coefficient; ``sigma``: LSM standard deviation of the position (px, the
    larger semi-axis); ``ok``: passed every check; ``stage``: where a point was dropped
    (0 = kept, 1 = outside the target, 2 = NCC on a pyramid level, 3 = LSM diverged or moved
    too far, 4 = correlation below ``min_correlation``).
    """

    s: np.ndarray
    l: np.ndarray  # noqa: E741
    a: np.ndarray
    correlation: np.ndarray
    sigma: np.ndarray
    ok: np.ndarray
    stage: np.ndarray


def _centre_inside(image: np.ndarray, s: np.ndarray, l: np.ndarray) -> np.ndarray:  # noqa: E741
    h, w = image.shape
    return (s >= 0.5) & (s <= w - 0.5) & (l >= 0.5) & (l <= h - 0.5)


def _window_offsets(window: int) -> np.ndarray:
    h = window // 2
    return np.arange(-h, h + 1, dtype=float)


def lsm(
    template: np.ndarray,
    target_coeffs: np.ndarray,
    s: np.ndarray,
    l: np.ndarray,  # noqa: E741
    a: np.ndarray,
    *,
    max_iter: int = 12,
    tol_px: float = 1e-3,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Affine least-squares matching of (N, w, w) templates into the target (module docstring).

    Args:
        template: (N, w, w) reference windows (rows along the reference line).
        target_coeffs: cubic spline coefficients of the full-resolution target image.
        s, l: (N,) initial target positions (GDAL px); a: (N, 2, 2) initial affine.
        max_iter: Gauss-Newton iterations; tol_px: convergence when the position update is
            below this (target px).

    Returns:
        (s, l, a, correlation, sigma_px, converged).
    """
    n, w, _ = template.shape
    off = _window_offsets(w)
    off_ext = _window_offsets(w + 2)
    xx, yy = np.meshgrid(off, off)
    xx = xx.ravel()
    yy = yy.ravel()
    tpl = template.reshape(n, -1).astype(np.float64)
    s = s.astype(float).copy()
    l = l.astype(float).copy()  # noqa: E741
    a = a.astype(float).copy()
    g0, inside = sample_affine(target_coeffs, s, l, a, off, 3)
    g0 = g0.reshape(n, -1).astype(np.float64)
    sd_g = g0.std(axis=1)
    r1 = np.where(sd_g > 1e-9, tpl.std(axis=1) / np.maximum(sd_g, 1e-9), 1.0)
    r0 = tpl.mean(axis=1) - r1 * g0.mean(axis=1)
    active = inside.copy()
    conv = np.zeros(n, bool)
    eye = np.eye(2)
    npar = 8
    for _ in range(max_iter):
        idx = np.flatnonzero(active & ~conv)
        if idx.size == 0:
            break
        ge, ins = sample_affine(target_coeffs, s[idx], l[idx], a[idx], off_ext, 3)
        ge = ge.astype(np.float64)
        g = ge[:, 1:-1, 1:-1].reshape(idx.size, -1)
        gx = 0.5 * (ge[:, 1:-1, 2:] - ge[:, 1:-1, :-2]).reshape(idx.size, -1)
        gy = 0.5 * (ge[:, 2:, 1:-1] - ge[:, :-2, 1:-1]).reshape(idx.size, -1)
        rr1 = r1[idx, None]
        jac = np.stack([rr1 * gx, rr1 * gy, rr1 * gx * xx, rr1 * gx * yy, rr1 * gy * xx,
                        rr1 * gy * yy, np.ones_like(g), g], axis=2)  # (n, m, 8)
        v = tpl[idx] - r0[idx, None] - rr1 * g
        jt = jac.transpose(0, 2, 1)
        nmat = jt @ jac
        rhs = (jt @ v[..., None])[..., 0]
        # tiny Levenberg damping keeps flat windows from producing singular systems
        nmat += 1e-9 * np.trace(nmat, axis1=1, axis2=2)[:, None, None] * np.eye(npar)
        try:
            delta = np.linalg.solve(nmat, rhs[..., None])[..., 0]
        except np.linalg.LinAlgError:
            delta = np.zeros((idx.size, npar))
            for k in range(idx.size):  # pragma: no cover - singular systems are rare
                try:
                    delta[k] = np.linalg.solve(nmat[k], rhs[k])
                except np.linalg.LinAlgError:
                    delta[k] = np.nan
        ai = a[idx]
        dpos = np.einsum("nij,nj->ni", ai, delta[:, 0:2])
        s[idx] += dpos[:, 0]
        l[idx] += dpos[:, 1]
        dmat = delta[:, 2:6].reshape(-1, 2, 2)
        a[idx] = np.einsum("nij,njk->nik", ai, eye + dmat)
        r0[idx] += delta[:, 6]
        r1[idx] += delta[:, 7]
        bad = ~np.all(np.isfinite(delta), axis=1) | ~ins
        active[idx[bad]] = False
        step = np.hypot(dpos[:, 0], dpos[:, 1])
        conv[idx[(step < tol_px) & ~bad]] = True
    # final window, correlation and precision
    corr = np.full(n, np.nan)
    sigma = np.full(n, np.nan)
    idx = np.flatnonzero(active)
    for b0 in range(0, idx.size, _BATCH):
        ib = idx[b0:b0 + _BATCH]
        ge, ins = sample_affine(target_coeffs, s[ib], l[ib], a[ib], off_ext, 3)
        ge = ge.astype(np.float64)
        g = ge[:, 1:-1, 1:-1].reshape(ib.size, -1)
        gx = 0.5 * (ge[:, 1:-1, 2:] - ge[:, 1:-1, :-2]).reshape(ib.size, -1)
        gy = 0.5 * (ge[:, 2:, 1:-1] - ge[:, :-2, 1:-1]).reshape(ib.size, -1)
        t = tpl[ib]
        tc = t - t.mean(axis=1, keepdims=True)
        gc = g - g.mean(axis=1, keepdims=True)
        den = np.sqrt((tc * tc).sum(axis=1) * (gc * gc).sum(axis=1))
        corr[ib] = np.where(den > 0, (tc * gc).sum(axis=1) / np.where(den > 0, den, 1.0), 0.0)
        rr1 = r1[ib, None]
        jac = np.stack([rr1 * gx, rr1 * gy, rr1 * gx * xx, rr1 * gx * yy, rr1 * gy * xx,
                        rr1 * gy * yy, np.ones_like(g), g], axis=2)
        v = t - r0[ib, None] - rr1 * g
        dof = max(g.shape[1] - npar, 1)
        s0 = (v * v).sum(axis=1) / dof
        nmat = jac.transpose(0, 2, 1) @ jac
        nmat += 1e-9 * np.trace(nmat, axis1=1, axis2=2)[:, None, None] * np.eye(npar)
        try:
            cov = np.linalg.inv(nmat)[:, 0:2, 0:2] * s0[:, None, None]
        except np.linalg.LinAlgError:  # pragma: no cover
            cov = np.full((ib.size, 2, 2), np.nan)
        ca = np.einsum("nij,njk,nlk->nil", a[ib], cov, a[ib])  # target px^2
        tr = ca[:, 0, 0] + ca[:, 1, 1]
        det = ca[:, 0, 0] * ca[:, 1, 1] - ca[:, 0, 1] ** 2
        lam = 0.5 * tr + np.sqrt(np.maximum(0.25 * tr * tr - det, 0.0))
        sigma[ib] = np.sqrt(np.maximum(lam, 0.0))
        active[ib[~ins]] = False
    return s, l, a, corr, sigma, conv & active


def match_points(
    ref_pyramid: list[np.ndarray],
    ref_coeffs: np.ndarray,
    tgt_pyramid: list[np.ndarray],
    tgt_coeffs: np.ndarray,
    p_s: np.ndarray,
    p_l: np.ndarray,
    t_s: np.ndarray,
    t_l: np.ndarray,
    a: np.ndarray,
    *,
    window: int,
    search_px: float,
    levels: int,
    min_correlation: float,
    coarse_correlation: float,
    max_lsm_shift_px: float = 1.5,
) -> MatchOutput:
    """Coarse-to-fine NCC then LSM of reference points into the target (module docstring).

    Args:
        ref_pyramid, tgt_pyramid: :func:`.features.build_pyramid` of both images (>= levels+1).
        ref_coeffs, tgt_coeffs: :func:`spline_coefficients` of the full-resolution images.
        p_s, p_l: (N,) reference positions (GDAL px); any sub-pixel position is allowed.
        t_s, t_l: predicted target positions, (N,) or (N, K) for K candidate positions per point
            (e.g. along the epipolar curve for K heights): the coarsest level searches around
            each and keeps the best NCC peak.
        a: predicted local affine, (N, 2, 2) or (N, K, 2, 2) with the candidates.
        window: template size, px (odd), at every level and for LSM.
        search_px: search radius around each candidate at full resolution, px.
        levels: number of pyramid levels above full resolution to start from.
        min_correlation: final LSM correlation threshold; coarse_correlation: NCC threshold on
            the pyramid levels.
        max_lsm_shift_px: LSM may move the position at most this far from the NCC result.
    """
    n = p_s.size
    off = _window_offsets(window)
    eye = np.broadcast_to(np.eye(2), (n, 2, 2))
    cand_s = np.asarray(t_s, float).reshape(n, -1)
    cand_l = np.asarray(t_l, float).reshape(n, -1)
    cand_a = np.asarray(a, float).reshape(n, -1, 2, 2)
    s = cand_s[:, 0].copy()
    l = cand_l[:, 0].copy()  # noqa: E741
    a = cand_a[:, 0].copy()
    ok = (np.isfinite(cand_s) & np.isfinite(cand_l)).any(axis=1)
    stage = np.where(ok, 0, 1).astype(np.int8)
    top = min(levels, len(ref_pyramid) - 1, len(tgt_pyramid) - 1)
    for k in range(top, -1, -1):
        f = float(2**k)
        r = int(np.ceil(search_px / f)) + 1 if k == top else FINE_SEARCH
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            break
        soff = np.arange(-(window // 2) - r, window // 2 + r + 1, dtype=float)
        n_cand = cand_s.shape[1] if k == top else 1
        for b0 in range(0, idx.size, _BATCH):
            ib = idx[b0:b0 + _BATCH]
            tpl, in_r = sample_affine(ref_pyramid[k], p_s[ib] / f, p_l[ib] / f, eye[ib], off, 1)
            if k > 0:
                in_r = _centre_inside(ref_pyramid[k], p_s[ib] / f, p_l[ib] / f)
            best = np.full(ib.size, -np.inf)
            new_s, new_l = s[ib].copy(), l[ib].copy()
            new_a = a[ib].copy()
            seen = np.zeros(ib.size, bool)
            for c in range(n_cand):
                if k == top:
                    cs, cl, ca = cand_s[ib, c], cand_l[ib, c], cand_a[ib, c]
                else:
                    cs, cl, ca = s[ib], l[ib], a[ib]
                fin = np.isfinite(cs) & np.isfinite(cl) & np.all(np.isfinite(ca), axis=(1, 2))
                cs, cl = np.where(fin, cs, 0.0), np.where(fin, cl, 0.0)
                ca = np.where(fin[:, None, None], ca, np.eye(2))
                sch, in_t = sample_affine(tgt_pyramid[k], cs / f, cl / f, ca, soff, 1)
                if k > 0:
                    # coarse levels: windows may reach over the border (clamped); the centres
                    # must be inside. Full resolution: the whole window (LSM needs it).
                    in_t = _centre_inside(tgt_pyramid[k], cs / f, cl / f)
                surf = ncc_surface(tpl, sch)
                du, dv, peak, interior = ncc_peak(surf)
                # a peak on the border hardly above the predicted centre: an inconclusive
                # surface (weak or one-directional texture at this level), keep the prediction
                centre = surf[:, r, r]
                flat = ~interior & (peak - centre < FLAT_NCC)
                du, dv = np.where(flat, 0.0, du), np.where(flat, 0.0, dv)
                peak = np.where(flat, centre, peak)
                interior |= flat
                valid = fin & in_t
                seen |= valid
                better = valid & interior & (peak > best)
                if better.any():
                    d = np.einsum("nij,nj->ni", ca, np.column_stack([du, dv])) * f
                    new_s = np.where(better, cs + d[:, 0], new_s)
                    new_l = np.where(better, cl + d[:, 1], new_l)
                    new_a = np.where(better[:, None, None], ca, new_a)
                    best = np.where(better, peak, best)
            s[ib], l[ib], a[ib] = new_s, new_l, new_a
            good = in_r & (best >= coarse_correlation)
            bad = ib[~good]
            ok[bad] = False
            stage[bad] = np.where((in_r & seen)[~good], 2, 1)
    idx = np.flatnonzero(ok)
    corr = np.full(n, np.nan)
    sigma = np.full(n, np.nan)
    for b0 in range(0, idx.size, _BATCH):
        ib = idx[b0:b0 + _BATCH]
        tpl, _ = sample_affine(ref_coeffs, p_s[ib], p_l[ib], eye[ib], off, 3)
        s1, l1, a1, c1, sg1, cv = lsm(tpl, tgt_coeffs, s[ib], l[ib], a[ib])
        moved = np.hypot(s1 - s[ib], l1 - l[ib])
        # the affine may not degenerate: area change within a factor 2
        det0 = np.linalg.det(a[ib])
        det1 = np.linalg.det(a1)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = det1 / det0
        good = cv & (moved <= max_lsm_shift_px) & (ratio > 0.5) & (ratio < 2.0)
        s[ib], l[ib], a[ib] = s1, l1, a1
        corr[ib], sigma[ib] = c1, sg1
        ok[ib[~good]] = False
        stage[ib[~good]] = 3
        weak = good & ~(c1 >= min_correlation)
        ok[ib[weak]] = False
        stage[ib[weak]] = 4
    return MatchOutput(s, l, a, corr, sigma, ok, stage)
