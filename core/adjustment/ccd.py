"""CCD segment joints from the residual distribution along the CCD line (seed Section V-B).

A recovered EGSM has one CCD segment (an RPC cannot hold segment steps), so
``ccd_segments="auto"`` looks for the joints in the residuals of a first adjustment with one
quadratic segment per sensor: at a joint of a butted CCD the along-track (dx) and along-CCD
(dy) positions of the detectors jump, the residuals of both image coordinates step there.

Test statistic at a candidate joint ``s_j`` (every ``step_px`` along the CCD): straight lines
fitted to the residuals (sample and line component) in ``[s_j - window, s_j)`` and
``[s_j, s_j + window)``; the difference of the two fits at ``s_j`` divided by its standard
error (from the scatter about the fits) gives ``z_s``, ``z_l``; ``chi2 = z_s^2 + z_l^2`` (2 dof).
Joints are taken greedily by decreasing ``chi2`` above ``threshold`` (default 25: noise alone
exceeds it with probability exp(-12.5) ~ 4e-6 per candidate; the adjustment uses 20, exp(-10)
~ 5e-5, i.e. ~0.5 % per round over ~100 candidates, since a false joint only costs a few
parameters while a missed one leaves its step in the models), at least ``min_segment_px``
apart, then refined to the best position within +-``step_px`` on a 1 px grid. The adjustment
(:func:`egsm.core.adjustment.adjust_block`) takes one joint per sensor and round, re-adjusts
with it (the new segment's own quadratic absorbs the smooth shapes a single quadratic leaves,
which a local straight-line test can mistake for steps) and looks again, up to
``max_joints`` rounds. Once a joint is found, the other joints of the equal-chip layouts
through it are tested at their a-priori positions (:func:`complete_layout`, chi2 > 9).
"""

from __future__ import annotations

import numpy as np


def _line_fit_end(x: np.ndarray, y: np.ndarray, x0: float) -> tuple[float, float]:
    """Value at ``x0`` of the straight line fitted to (x, y) and its standard error."""
    n = x.size
    if n < 8:
        return np.nan, np.inf
    xm = x.mean()
    dx = x - xm
    sxx = float(dx @ dx)
    if sxx <= 0:
        return np.nan, np.inf
    b = float(dx @ (y - y.mean())) / sxx
    a = float(y.mean())
    v = y - (a + b * dx)
    s2 = float(v @ v) / max(n - 2, 1)
    val = a + b * (x0 - xm)
    se = np.sqrt(s2 * (1.0 / n + (x0 - xm) ** 2 / sxx))
    return val, se


def step_statistic(s: np.ndarray, res: np.ndarray, s_j: float, window: float) -> float:
    """chi2 (2 dof) of a step of the residuals ``res`` (n, 2) px at sample ``s_j``."""
    chi = 0.0
    left = (s >= s_j - window) & (s < s_j)
    right = (s >= s_j) & (s < s_j + window)
    for k in range(2):
        vl, el = _line_fit_end(s[left], res[left, k], s_j)
        vr, er = _line_fit_end(s[right], res[right, k], s_j)
        if not (np.isfinite(vl) and np.isfinite(vr)):
            return 0.0
        chi += (vl - vr) ** 2 / (el ** 2 + er ** 2)
    return float(chi)


def _finite_sorted(s: np.ndarray, res: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(s, float)
    res = np.asarray(res, float)
    ok = np.all(np.isfinite(res), axis=1) & np.isfinite(s)
    order = np.argsort(s[ok])
    return s[ok][order], res[ok][order]


def _window(width: float, window: float | None) -> float:
    """Half-width of the line fits (default: width / 24, at least 64 px)."""
    return float(window or max(64.0, width / 24.0))


def _best_near(s: np.ndarray, res: np.ndarray, centre: float, half: float,
               window: float) -> tuple[float, float]:
    """Position and chi2 of the largest step statistic on a 1 px grid within +-``half``."""
    fine = np.arange(centre - half, centre + half + 0.5, 1.0)
    chi = np.array([step_statistic(s, res, c, window) for c in fine])
    k = int(np.argmax(chi))
    return float(fine[k]), float(chi[k])


def detect_joints(s: np.ndarray, res: np.ndarray, width: float, *, window: float | None = None,
                  step_px: float | None = None, threshold: float = 25.0,
                  min_segment_px: float | None = None, max_joints: int = 12
                  ) -> tuple[list[float], list[tuple[float, float]]]:
    """Joints (sample px, sorted) of one sensor's CCD from its residuals (module docstring).

    Args:
        s: (n,) sample coordinates (px) of the used observations of all images of the sensor.
        res: (n, 2) their residuals (sample, line) px.
        width: CCD width (px).
        window: half-width of the fits (default: width / 24, at least 64 px).
        step_px: candidate spacing (default window / 4).
        threshold: chi2 (2 dof) for a joint.
        min_segment_px: shortest segment (default 2 * window).

    Returns:
        (joints, [(position, chi2), ...] of the accepted joints).
    """
    s, res = _finite_sorted(s, res)
    window = _window(width, window)
    step_px = float(step_px or window / 4.0)
    min_seg = float(min_segment_px or 2.0 * window)
    cand = np.arange(min_seg, width - min_seg + 1e-9, step_px)
    chi = np.array([step_statistic(s, res, c, window) for c in cand])
    joints: list[tuple[float, float]] = []
    taken = np.zeros(cand.size, bool)
    for k in np.argsort(chi)[::-1]:
        if chi[k] < threshold or len(joints) >= max_joints:
            break
        if taken[k]:
            continue
        if any(abs(cand[k] - j) < min_seg for j, _ in joints):
            continue
        joints.append(_best_near(s, res, float(cand[k]), step_px, window))
        taken |= np.abs(cand - cand[k]) < min_seg
    return sorted(j for j, _ in joints), sorted(joints)


def equal_layouts(joints: list[float], width: float, *, max_segments: int = 16,
                  tol_px: float = 8.0) -> list[list[float]]:
    """Every layout of ``n`` equal segments (2 <= n <= ``max_segments``, ascending) whose
    interior joints ``k * width / n`` contain each detected joint within ``tol_px``.

    Push-broom focal planes are butted from identical CCD chips, so once a joint is found the
    other joints of an equal layout are candidates known in advance; they are tested at those
    positions (one test each, so a lower threshold than the free search's):
    :func:`complete_layout`."""
    out = []
    if not joints:
        return out
    j = np.asarray(joints, float)
    for n in range(2, max_segments + 1):
        seg = width / n
        k = np.round(j / seg)
        if np.all((k >= 1) & (k <= n - 1)) and np.all(np.abs(j - k * seg) <= tol_px):
            out.append([float(seg * i) for i in range(1, n)])
    return out


def confirm_joints(s: np.ndarray, res: np.ndarray, positions: list[float], width: float, *,
                   threshold: float = 9.0, window: float | None = None,
                   search_px: float = 4.0) -> list[tuple[float, float]]:
    """Joints among a-priori ``positions`` whose step statistic (best within ``+-search_px``,
    1 px grid) exceeds ``threshold`` (chi2, 2 dof; 9: p ~ 0.011 per position)."""
    s, res = _finite_sorted(s, res)
    window = _window(width, window)
    found = [_best_near(s, res, float(p), search_px, window) for p in positions]
    return [(j, c) for j, c in found if c > threshold]


def complete_layout(s: np.ndarray, res: np.ndarray, joints: list[float], width: float, *,
                    tol_px: float = 8.0) -> tuple[int, list[tuple[float, float]]]:
    """The other joints of the equal-chip layout through ``joints``: of the layouts of
    :func:`equal_layouts`, the one with the most joints confirmed at its a-priori positions
    (:func:`confirm_joints`; the fewest segments on a tie). Returns (its number of segments,
    [(position, chi2), ...] of the confirmed new joints); (0, []) when none is confirmed."""
    best: tuple[int, list[tuple[float, float]]] = (0, [])
    for lay in equal_layouts(joints, width, tol_px=tol_px):
        rest = [p for p in lay if all(abs(p - o) > tol_px for o in joints)]
        conf = confirm_joints(s, res, rest, width)
        if len(conf) > len(best[1]):
            best = (len(lay) + 1, conf)
    return best
