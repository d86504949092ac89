"""Statistics of an adjustment: check-point tables (seed Tables I/IV), residual binning.

Check-point differences are ``estimated - published`` in a local east/north/up frame (m):
``X`` = east, ``Y`` = north, ``XY`` = planimetric (``sqrt(dX^2 + dY^2)``; its "mean" is the mean
length and its "std" the standard deviation of the lengths), ``Z`` = ellipsoidal height.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def check_table(d_enu: np.ndarray) -> dict[str, dict[str, float]]:
    """Mean / std / RMSE (m) of X, Y, XY, Z of check-point differences (n, 3) ENU m."""
    d = np.asarray(d_enu, float).reshape(-1, 3)
    d = d[np.all(np.isfinite(d), axis=1)]
    out: dict[str, dict[str, float]] = {}
    if d.shape[0] == 0:
        nan = {"mean": math.nan, "std": math.nan, "rmse": math.nan, "max": math.nan, "n": 0}
        return {k: dict(nan) for k in ("X", "Y", "XY", "Z")}
    cols = {"X": d[:, 0], "Y": d[:, 1], "XY": np.hypot(d[:, 0], d[:, 1]), "Z": d[:, 2]}
    for k, v in cols.items():
        rmse = float(np.sqrt(np.mean(v ** 2))) if k != "XY" else float(
            np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2)))
        out[k] = {"mean": float(np.mean(v)), "std": float(np.std(v, ddof=1)) if v.size > 1
                  else 0.0, "rmse": rmse, "max": float(np.max(np.abs(v))), "n": int(v.size)}
    return out


def binned_means(
    coord: np.ndarray, resid: np.ndarray, lo: float, hi: float, n_bins: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bin centres, mean residual and count per bin of ``coord`` over ``[lo, hi]``."""
    edges = np.linspace(lo, hi, n_bins + 1)
    idx = np.clip(np.searchsorted(edges, coord, side="right") - 1, 0, n_bins - 1)
    ok = np.isfinite(resid)
    cnt = np.bincount(idx[ok], minlength=n_bins)
    s = np.bincount(idx[ok], weights=resid[ok], minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = s / cnt
    return 0.5 * (edges[:-1] + edges[1:]), mean, cnt


def image_residual_stats(
    image_ids: list[str], obs_image: np.ndarray, res: np.ndarray, used: np.ndarray
) -> dict[str, dict[str, Any]]:
    """Per image: number of used / rejected observations, RMS of sample / line residuals (px),
    median residual norm."""
    out = {}
    for iid in image_ids:
        m = obs_image == iid
        u = m & used
        r = res[u]
        out[iid] = {
            "n_obs": int(u.sum()),
            "n_rejected": int((m & ~used).sum()),
            "rms_sample_px": float(np.sqrt(np.mean(r[:, 0] ** 2))) if r.size else math.nan,
            "rms_line_px": float(np.sqrt(np.mean(r[:, 1] ** 2))) if r.size else math.nan,
            "median_norm_px": float(np.median(np.hypot(r[:, 0], r[:, 1]))) if r.size
            else math.nan,
        }
    return out


def axis_systematic_index(
    line: np.ndarray, sample: np.ndarray, res: np.ndarray, height: float, width: float,
    sigma: float, n_bins: int = 12,
) -> tuple[float, float, float]:
    """Systematic error left along the flight line, per attitude axis (roll, pitch, yaw).

    Chi-square per degree of freedom of bin means along the line (1 = only noise) of: the
    sample residual (a roll deflection moves the image across the track), the line residual
    (pitch: along the track) and the line residual weighted by the normalised CCD position
    ``q = (2 s - width) / width`` (yaw turns the scan line about its centre, so its image
    effect grows with ``q``; the weighted mean of ``q r`` is normalised by ``mean(q^2)``).
    These drive the per-axis adaptive attitude orders (seed Section V-D: orders raised while
    the residuals show systematic error)."""
    r = np.asarray(res, float).reshape(-1, 2)
    s2 = max(float(sigma), 1e-12) ** 2
    q = (2.0 * np.asarray(sample, float) - width) / max(width, 1.0)

    def index(v: np.ndarray, var: np.ndarray) -> float:  # var: per-bin variance / sigma^2
        _, mean, cnt = binned_means(line, v, 0.0, height, n_bins)
        ok = (cnt > 3) & (var > 1e-6)
        return float(np.sum(cnt[ok] * mean[ok] ** 2 / var[ok])) / s2 / max(int(ok.sum()), 1)

    ones = np.ones(n_bins)
    _, q2, _ = binned_means(line, q * q, 0.0, height, n_bins)  # var(q r) = sigma^2 mean(q^2)
    return index(r[:, 0], ones), index(r[:, 1], ones), index(q * r[:, 1], q2)
