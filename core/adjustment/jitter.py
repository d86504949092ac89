"""Pass-shared platform jitter (the issue's "beyond the paper" model).

The images of one pass see one platform jitter as a function of time. When their EGSMs share
a line-time axis (``t0``, ``dt`` seconds since one epoch, same ``pass_id``), the adjustment can
hold one set of sinusoids per pass: body-frame small rotations ``w(t) = sum_j c_j sin(2 pi f_j
t) + d_j cos(2 pi f_j t)`` (roll/pitch/yaw axes of each image's sensor frame, ``R_s -> R_s (I +
[w]x)``), mapped to each image's EGSM angle increments by the local 3x3 derivative ``M`` of
:func:`.selfcal.body_to_angles`, written into the adjusted models as
:class:`~egsm.core.egsm.model.PeriodicTerm` (exact to first order). The per-image attitude
polynomials stay low order (2).

Frequencies: given, or found from the residual spectrum of a per-image adjustment (a Lomb-
Scargle periodogram of the residual angles ``res / f`` on the pass time axis; roll from the
sample residuals, pitch from the line residuals), refined by the adjustment cost on a fine
grid around each peak (side lobes of the gapped time series are close: the best peak must win
on the cost, its margin is reported).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .selfcal import JitterSpec
from .solver import solve

#: Frequency search range (Hz) and the most frequencies per pass.
F_MIN, F_MAX, MAX_TERMS = 0.05, 5.0, 3


def pass_groups(models: dict[str, Any]) -> dict[str, list[str]]:
    """pass id -> image ids for passes with >= 2 images that all have a line time."""
    out: dict[str, list[str]] = {}
    for iid, m in models.items():
        if getattr(m, "has_time", False) and m.pass_id:
            out.setdefault(m.pass_id, []).append(iid)
    return {k: v for k, v in out.items() if len(v) >= 2}


def _periodogram(t: np.ndarray, y: np.ndarray, freqs: np.ndarray) -> np.ndarray:
    from scipy.signal import lombscargle

    ok = np.isfinite(y)
    t, y = t[ok], y[ok] - np.mean(y[ok])
    if t.size < 10:
        return np.zeros(freqs.size)
    return lombscargle(t, y, 2 * math.pi * freqs, precenter=False, normalize=True)


def find_frequencies(prob: Any, sres: Any, obs_point: np.ndarray, groups: dict[str, list[str]],
                     blk: Any, models: dict[str, Any]) -> dict[str, Any]:
    """Frequencies per pass from the residual spectrum, refined by the adjustment cost."""
    msgs: list[str] = []
    out: dict[str, Any] = {}
    used = ~sres.rejected
    for g, ids in groups.items():
        ts, ys = [], []
        for iid in ids:
            m = (blk.obs_image == iid) & used
            mod = models[iid]
            ts.append(mod.line_time(blk.obs_line[m]))
            ys.append(sres.residuals[m] / mod.camera.focal_length)
        t = np.concatenate(ts)
        y = np.concatenate(ys)
        span = float(np.ptp(t))
        df = 1.0 / (8.0 * max(span, 1.0))
        freqs = np.arange(F_MIN, F_MAX, df)
        power = _periodogram(t, y[:, 0], freqs) + _periodogram(t, y[:, 1], freqs)
        k = int(np.argmax(power))
        # local maxima ranked
        lm = np.flatnonzero((power[1:-1] > power[:-2]) & (power[1:-1] >= power[2:])) + 1
        lm = lm[np.argsort(power[lm])[::-1]][:4]
        out[g] = [float(freqs[k])]
        msgs.append(f"pass {g}: residual spectrum peaks at "
                    + ", ".join(f"{freqs[i]:.4f} Hz ({power[i]:.2f})" for i in lm))
    out["_messages"] = msgs
    return out


def refine_by_cost(build: Any, X: np.ndarray, obs_point: np.ndarray, obs_w: np.ndarray,
                   priors: Any, g: str, base: dict[str, list[float]], candidates: np.ndarray,
                   **kw: Any) -> tuple[float, list[tuple[float, float]]]:
    """Adjustment cost (sigma0) of each candidate frequency added to pass ``g``; the best one."""
    scores = []
    for f in candidates:
        fr = {k: list(v) for k, v in base.items()}
        fr.setdefault(g, []).append(float(f))
        p = build(JitterSpec(fr))
        p.set_reference_points(X)
        r = solve(p, X, obs_point, obs_w, priors, robust=False, max_iter=6,
                  raise_on_failure=False, **kw)
        scores.append((float(f), r.sigma0))
    best = min(scores, key=lambda s: s[1])
    return best[0], scores


def describe(prob: Any, z: np.ndarray) -> dict[str, Any]:
    """The adjusted pass-shared jitter: per pass and frequency, body-axis amplitudes (rad) and
    phases (rad) of ``A sin(2 pi f t + phase)``."""
    out: dict[str, Any] = {}
    na = len(prob.jitter.axes)
    for g, freqs in prob.jitter.frequencies.items():
        k0 = prob.off_jit[g]
        c = (z[k0:k0 + len(freqs) * 2 * na] * prob.sj).reshape(len(freqs), 2, na)
        terms = []
        for j, f in enumerate(freqs):
            for k, ax in enumerate(prob.jitter.axes):
                a, b = float(c[j, 0, k]), float(c[j, 1, k])
                terms.append({"frequency_hz": float(f), "axis": ("roll", "pitch", "yaw")[ax],
                              "amplitude_rad": math.hypot(a, b),
                              "phase_rad": math.atan2(b, a), "sin_rad": a, "cos_rad": b})
        out[g] = terms
    return out
