"""Pass-shared platform jitter (the issue's "beyond the paper" model).

The images of one pass see one platform jitter as a function of time. When their EGSMs share
a line-time axis (``t0``, ``dt`` seconds since one epoch, same ``pass_id``), the adjustment can
hold one set of sinusoids per pass: body-frame small rotations ``w(t) = sum_j c_j sin(2 pi f_j
t) + d_j cos(2 pi f_j t)`` (roll/pitch/yaw axes of each image's sensor frame, ``R_s -> R_s (I +
[w]x)``), mapped to each image's EGSM angle increments by the local 3x3 derivative ``M`` of
:func:`.selfcal.body_to_angles`, written into the adjusted models as
:class:`~egsm.core.egsm.model.PeriodicTerm` (exact to first order). The per-image attitude
polynomials stay low order (2).

Frequencies: given, or searched (:func:`search_frequencies`): the residual spectrum of the
adjustment without the term (a Lomb-Scargle periodogram of the residual angles ``res / f`` on
the pass time axes) gives the envelope, the adjustment cost decides between its fringes (side
lobes of the gapped time series are only 0.5-2% worse in cost: every candidate is scored by a
Gauss-Newton step of the whole adjustment, the best is refined by a parabola, its margin over
the runner-up is reported). The frequencies are common to the passes of a block (one platform).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..conventions import GM_EARTH, J2_EARTH, OMEGA_EARTH, WGS84_A

#: Frequency search range (Hz) and the most frequencies per pass.
F_MIN, F_MAX, MAX_TERMS = 0.05, 5.0, 3
#: Below this relative cost margin a term is ambiguous: WIDE_CAND spectral maxima per peak,
#: each refined (:func:`search_frequencies`).
WIDE_MARGIN, WIDE_CAND = 5e-3, 10
#: Tail probability of the chi2 test a (frequency, axis) term must pass to stay
#: (:func:`select_axes`).
AXIS_ALPHA = 1e-3


#: WGS84 gravitational parameter (m^3/s^2): the Kepler rate of the common pass time axis.
GM = GM_EARTH


def assign_pass_times(
    models: dict[str, Any], *, max_plane_m: float = 2000.0, max_gap_m: float = 2.0e6
) -> tuple[dict[str, Any], list[str]]:
    """A common line-time axis for EGSMs recovered from RPCs alone (no vendor times).

    An RPC holds no time, but the EGSM holds each image's orbit. Images whose projection
    centres lie on one trajectory (within ``max_plane_m`` of the first image's orbital plane,
    moving the same way, within ``max_gap_m`` along track) are one pass: each gets
    ``t(l) = t0 + l dt`` = (inertial orbit angle of ``Xs(l)`` from the pass reference, seen
    from the Earth centre) / (Kepler mean motion at the reference radius), seconds, and a
    shared ``pass_id``. The recovered orbits are Earth-fixed: a point at time ``t`` (from the
    reference) is turned back by the Earth's rotation, ``Rz(OMEGA_EARTH t) Xs``, before its
    angle is taken, and ``t`` is solved by fixed-point iteration (``OMEGA_EARTH t`` is small);
    without that the scale is off by ~1 % on a sun-synchronous orbit (the Earth-fixed angular
    rate differs from the inertial one), and so would be given platform frequencies in Hz.
    Relative timing is what the pass-shared jitter needs (the issue: ~10 ms); the along-track
    accuracy of recovered orbits (metres) gives ~1 ms. The rate is the Kepler mean motion at
    the reference radius with the secular J2 rates of a circular orbit (~0.1 %); what is left
    of the absolute scale comes from eccentricity (radius changes along the pass).
    Models with a time axis (vendor metadata) are left as they are. Returns the models and
    messages.
    """
    from ..egsm.model import EgsmModel

    untimed = [i for i, m in models.items() if isinstance(m, EgsmModel) and not m.has_time]
    if len(untimed) < 2:
        return models, []
    out = dict(models)
    groups: list[list[str]] = []
    refs: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for iid in untimed:
        m = models[iid]
        lc = np.array([m.line_center])
        p, v = m.position(lc)[0], m.velocity(lc)[0]
        for g, (p0, n0, v0) in zip(groups, refs, strict=True):
            along = float(np.dot(p - p0, v0 / np.linalg.norm(v0)))
            if (abs(float(np.dot(p - p0, n0))) < max_plane_m and float(np.dot(v, v0)) > 0
                    and abs(along) < max_gap_m):
                g.append(iid)
                break
        else:
            n = np.cross(p, v)
            groups.append([iid])
            refs.append((p, n / np.linalg.norm(n), v))
    messages = []
    for k, (g, (p0, _n0, v0)) in enumerate(zip(groups, refs, strict=True)):
        if len(g) < 2:
            continue
        r0 = float(np.linalg.norm(p0))
        rate = math.sqrt(GM / r0 ** 3)  # rad/s
        # the inertial orbit plane at the reference: v_inertial = v_ecef + omega x p, with the
        # Earth-fixed speed s (the EGSM velocity is per line) from |v_inertial| = r0 * rate
        u = v0 / np.linalg.norm(v0)
        w = np.cross([0.0, 0.0, OMEGA_EARTH], p0)
        uw = float(u @ w)
        spd = -uw + math.sqrt(max(uw * uw - float(w @ w) + (r0 * rate) ** 2, 0.0))
        ni = np.cross(p0, spd * u + w)
        ni /= np.linalg.norm(ni)
        # secular J2 rate of the argument of latitude of a circular orbit (mean motion +
        # perigee drift; cos i = z of the inertial orbit normal)
        k2, c2 = J2_EARTH * (WGS84_A / r0) ** 2, float(ni[2]) ** 2
        rate *= 1.0 + 0.75 * k2 * (3.0 * c2 - 1.0) + 0.75 * k2 * (5.0 * c2 - 1.0)
        pid = f"pass{k + 1}"
        for iid in g:
            m = models[iid]
            lines = np.array([0.0, float(m.height)])
            t = _inertial_times(p0, m.position(lines), ni, rate)
            t0 = float(t[0])
            dt = float((t[1] - t[0]) / m.height)
            out[iid] = m.with_corrections(t0=t0, dt=dt, pass_id=m.pass_id or pid)
        messages.append(
            f"common time axis from the recovered orbits for pass {pid}: {', '.join(g)} "
            f"(line periods {', '.join(f'{out[i].dt * 1e3:.4f}' for i in g)} ms)")
    return out, messages


def _inertial_times(p0: np.ndarray, pts: np.ndarray, n_i: np.ndarray, rate: float,
                    n_iter: int = 6) -> np.ndarray:
    """Times (s, from the reference ``p0`` at t = 0) of Earth-fixed orbit points ``pts`` (n, 3)
    on a circular orbit of mean motion ``rate`` (rad/s) in the inertial plane of normal ``n_i``:
    ``t = angle(p0, Rz(OMEGA_EARTH t) pts) / rate``, fixed-point iteration."""
    t = np.zeros(pts.shape[0])
    for _ in range(n_iter):
        c, s = np.cos(OMEGA_EARTH * t), np.sin(OMEGA_EARTH * t)
        q = np.stack([c * pts[:, 0] - s * pts[:, 1], s * pts[:, 0] + c * pts[:, 1], pts[:, 2]],
                     axis=1)
        t = np.arctan2(np.cross(p0, q) @ n_i, q @ p0) / rate
    return t


def pass_groups(models: dict[str, Any]) -> dict[str, list[str]]:
    """pass id -> image ids for passes with >= 2 images that all have a line time."""
    out: dict[str, list[str]] = {}
    for iid, m in models.items():
        if getattr(m, "has_time", False) and m.pass_id:
            out.setdefault(m.pass_id, []).append(iid)
    return {k: v for k, v in out.items() if len(v) >= 2}


def _periodogram(t: np.ndarray, y: np.ndarray, freqs: np.ndarray) -> np.ndarray:
    """Normalised Lomb-Scargle power of ``y(t)`` at ``freqs`` (Hz), computed on bin means of
    width ``1 / (8 max(freqs))`` s (the cost is O(points x frequencies): tens of thousands of
    observations become a few hundred bins; the bin average attenuates the highest frequency
    by sinc(1/8) ~ 2.6 %, and the power only ranks candidate peaks for the cost search)."""
    from scipy.signal import lombscargle

    ok = np.isfinite(y) & np.isfinite(t)
    t, y = t[ok], y[ok]
    if t.size < 10:
        return np.zeros(freqs.size)
    w = 1.0 / (8.0 * float(np.max(freqs)))
    key = np.floor((t - t.min()) / w).astype(np.int64)
    uk, inv = np.unique(key, return_inverse=True)
    if uk.size < 10:
        return np.zeros(freqs.size)
    cnt = np.bincount(inv)
    tb = np.bincount(inv, weights=t) / cnt
    yb = np.bincount(inv, weights=y) / cnt
    return lombscargle(tb, yb - np.mean(yb), 2 * math.pi * freqs, precenter=False,
                       normalize=True)


def describe(prob: Any, z: np.ndarray) -> dict[str, Any]:
    """The adjusted pass-shared jitter: per pass and frequency, body-axis amplitudes (rad) and
    phases (rad) of ``A sin(2 pi f t + phase)``."""
    out: dict[str, Any] = {}
    na = len(prob.jitter.axes)
    for g, freqs in prob.jitter.frequencies.items():
        k0 = prob.off_jit[g]
        c = (z[k0:k0 + len(freqs) * 2 * na] * prob.sj).reshape(len(freqs), 2, na)
        terms = []
        dropped = prob.jitter.dropped.get(g, set())
        for j, f in enumerate(freqs):
            for k, ax in enumerate(prob.jitter.axes):
                if (j, ax) in dropped:
                    continue
                a, b = float(c[j, 0, k]), float(c[j, 1, k])
                terms.append({"frequency_hz": float(f), "axis": ("roll", "pitch", "yaw")[ax],
                              "amplitude_rad": math.hypot(a, b),
                              "phase_rad": math.atan2(b, a), "sin_rad": a, "cos_rad": b})
        out[g] = terms
    return out


def select_axes(cost_of: Any, spec: Any, sigma0: float, *, min_gain: float | None = None
                ) -> tuple[Any, list[str], list[dict[str, Any]]]:
    """The body axes each pass-shared jitter frequency acts on.

    A frequency enters with sine/cosine terms on roll, pitch and yaw; a real platform
    oscillation acts on one or two of them. The others cost the block little in fit but are not
    free of harm: a frequency whose period nearly divides the time between the views of a
    ground point (ZY-3: 29.45 s, 5.89 periods of 0.2 Hz) is seen only weakly by the tie points,
    and on an axis it does not act on its terms then follow the image noise of the GCPs (a
    smooth deformation of the pass that only they pin down). Each (frequency, axis) term is
    scored by the cost of the adjustment without it (``cost_of(spec)``: the predicted cost of
    one Gauss-Newton step from the current solution, like the frequency search); it is kept when
    dropping it raises the cost by at least ``min_gain`` sigma0^2. The same axes for every pass
    (one platform), each pass with its own sine/cosine coefficients: a term has 2 per pass, worth
    ~2 n_pass sigma0^2 on noise alone, so ``min_gain`` None is the chi2(2 n_pass) quantile of
    tail probability :data:`AXIS_ALPHA` (1e-3: 18.5 for 2 passes, 51.2 for 12). Every frequency
    keeps at least its strongest axis.

    Returns (spec with the dropped terms, messages, table rows {frequency_hz, axis, gain}).
    """
    from scipy.stats import chi2

    names = ("roll", "pitch", "yaw")
    if min_gain is None:
        min_gain = float(chi2.isf(AXIS_ALPHA, 2 * max(len(spec.frequencies), 1)))
    s2 = max(sigma0, 1e-12) ** 2
    c_full = cost_of(spec)
    n_f = max((len(f) for f in spec.frequencies.values()), default=0)
    ref = next(iter(spec.frequencies.values()), [])
    gains: dict[tuple[int, int], float] = {}
    for j in range(n_f):
        for a in spec.axes:
            gains[(j, a)] = (cost_of(spec.without({(j, a)})) - c_full) / s2
    drop = {k for k, g in gains.items() if g < min_gain}
    for j in range(n_f):  # a frequency keeps its strongest axis
        if all((j, a) in drop for a in spec.axes):
            drop.discard(max(((j, a) for a in spec.axes), key=lambda k: gains[k]))
    table = [{"frequency_hz": float(ref[j]) if j < len(ref) else math.nan,
              "axis": names[a], "gain": float(g), "kept": (j, a) not in drop}
             for (j, a), g in gains.items()]
    msgs = []
    for j in range(n_f):
        kept = [names[a] for a in spec.axes if (j, a) not in drop]
        f = f"{ref[j]:.4f} Hz" if j < len(ref) else f"term {j + 1}"
        msgs.append(f"pass-shared jitter {f} acts on {'/'.join(kept)} (cost of dropping: "
                    + ", ".join(f"{names[a]} {gains[(j, a)]:.0f}" for a in spec.axes)
                    + f" sigma0^2; kept from {min_gain:.0f})")
    return (spec.without(drop) if drop else spec), msgs, table


def residual_spectrum(sres: Any, blk: Any, models: dict[str, Any],
                      groups: dict[str, list[str]], freqs: np.ndarray) -> np.ndarray:
    """Lomb-Scargle power of the residual angles (sample and line residuals / f) on the pass
    time axes, summed over the passes and both components, at ``freqs`` (Hz)."""
    used = ~sres.rejected
    power = np.zeros(freqs.size)
    for ids in groups.values():
        ts, ys = [], []
        for iid in ids:
            m = (blk.obs_image == iid) & used
            mod = models[iid]
            ts.append(mod.line_time(blk.obs_line[m]))
            ys.append(sres.residuals[m] / mod.camera.focal_length)
        t = np.concatenate(ts)
        y = np.concatenate(ys)
        power += _periodogram(t, y[:, 0], freqs) + _periodogram(t, y[:, 1], freqs)
    return power


def _local_maxima(p: np.ndarray) -> np.ndarray:
    lm = np.flatnonzero((p[1:-1] > p[:-2]) & (p[1:-1] >= p[2:])) + 1
    return lm[np.argsort(p[lm])[::-1]]


def _peak_maxima(grid: np.ndarray, p: np.ndarray, lm: np.ndarray, n: int) -> list[float]:
    """Frequencies of the ``n`` strongest spectral local maxima (``lm``, strongest first)
    within +-0.15 Hz of each of the three strongest peaks."""
    out: list[float] = []
    for k in lm[:3]:
        near = lm[np.abs(grid[lm] - grid[k]) <= 0.15]
        out.extend(float(grid[i]) for i in near[np.argsort(p[near])[::-1]][:n])
    return out


def _refine(cost_of: Any, found: list[float], costs: dict[float, float], f0: float,
            h: float) -> None:
    """Parabola through ``f0 +- h`` (a quarter fringe) into ``costs``: the spectrum's local
    maxima can sit a few mHz off the cost's, and a cost fringe is only ~1 / (pass span) wide."""
    c0 = costs[f0]
    cm, cp = cost_of(found + [f0 - h]), cost_of(found + [f0 + h])
    costs[f0 - h], costs[f0 + h] = cm, cp
    den = cm - 2.0 * c0 + cp
    if den > 0:
        shift = 0.5 * h * (cm - cp) / den
        if abs(shift) < h:
            costs[f0 + shift] = cost_of(found + [f0 + shift])


def _best_and_margin(costs: dict[float, float], half_fringe: float
                     ) -> tuple[float, float, float, float]:
    """(best frequency, its cost, the runner-up on another fringe (more than half a fringe
    away), the relative cost margin between them)."""
    ranked = sorted(costs.items(), key=lambda kv: kv[1])
    f_best, c_best = ranked[0]
    others = [kv for kv in ranked if abs(kv[0] - f_best) > half_fringe]
    f_next = others[0][0] if others else math.nan
    margin = (others[0][1] - c_best) / max(c_best, 1e-300) if others else math.inf
    return f_best, c_best, f_next, margin


def search_frequencies(cost_of: Any, spectrum_of: Any, span_s: float, cost0: float,
                       sigma0: float, *, f_min: float = F_MIN, f_max: float = F_MAX,
                       max_terms: int = MAX_TERMS, min_gain: float = 30.0,
                       f_low: float | None = None, fringe_hz: float | None = None
                       ) -> tuple[list[float], list[str], list[dict[str, float]]]:
    """Greedy search of the pass-shared jitter frequencies by the adjustment cost.

    Per term: the residual spectrum of the current model (``spectrum_of(found, freqs)``) gives
    the envelope; the cost (``cost_of(found + [f])``: the predicted cost after one Gauss-Newton
    step from the current solution) is evaluated at the spectrum's local maxima around its
    three strongest peaks (the fringes of the gapped time axis, ~1 / (time between the images)
    apart, differ by only 0.5-2% in cost) and on a grid of a third of a fringe (``fringe_hz``)
    below ``f_low`` (periods longer than an image), the best is refined by a parabola through
    its neighbours, and accepted when it lowers the cost by more than ``min_gain`` sigma0^2
    (the 6 sine/cosine coefficients of a term are worth ~6 sigma0^2 on noise alone). The
    margin of the best peak over the runner-up (relative cost difference) is reported. A term
    that would be accepted with a margin below :data:`WIDE_MARGIN` (a weak oscillation, e.g.
    the demo block's 0.3 px pitch at 0.2 Hz) is ambiguous: :data:`WIDE_CAND` maxima around each
    peak are scored and those within a tenth of that margin of the best are refined by their
    parabolas (a spectral maximum can sit a few mHz off the cost's fringe, which is only
    ~1 / (pass span) wide) before the best is taken.

    Returns (frequencies Hz, messages, scan table rows).
    """
    found: list[float] = []
    msgs: list[str] = []

    def fringe_hz_or(d: float) -> float:
        return 0.5 * fringe_hz if fringe_hz else 2.0 * d

    table: list[dict[str, float]] = []
    df = 1.0 / (8.0 * max(span_s, 1.0))
    grid = np.arange(f_min, f_max, df)
    cur = cost0
    s2 = max(sigma0, 1e-12) ** 2
    for _term in range(max_terms):
        p = spectrum_of(found, grid)
        lm = _local_maxima(p)
        if lm.size == 0:
            break
        # candidates: local maxima within +-0.15 Hz of the three strongest peaks, and a grid
        # of a third of a fringe below f_low (periods longer than an image: the per-image
        # offsets absorb most of such a term, its residual spectrum is no guide)
        cand = _peak_maxima(grid, p, lm, 5)
        if f_low is not None and fringe_hz is not None:
            cand.extend(np.arange(f_min, f_low, fringe_hz / 3.0).tolist())
        cand = sorted(c for c in set(cand) if all(abs(c - f) > fringe_hz_or(df) for f in found))
        costs = {f: cost_of(found + [f]) for f in cand}
        h = 2.0 * df

        first = min(costs, key=costs.get)
        _refine(cost_of, found, costs, first, h)
        f_best, c_best, f_next, margin = _best_and_margin(costs, fringe_hz_or(df))
        if margin < WIDE_MARGIN and (cur - c_best) / s2 >= min_gain:
            # an ambiguous term (a weak oscillation, fringes within 0.5 % of the cost): more
            # spectral maxima around the peaks, every one refined, before the best is taken
            more = _peak_maxima(grid, p, lm, WIDE_CAND)
            for f in sorted(set(more)):
                if f not in costs and all(abs(f - g) > fringe_hz_or(df) for g in found):
                    costs[f] = cost_of(found + [f])
            # (refined: the maxima within a tenth of the margin of the best, the others
            # cannot catch up by moving a few mHz; the first best is refined already)
            c_top = min(costs.values())
            maxima = (set(cand) | set(more)) - {first}
            for f in [f for f in sorted(costs) if f in maxima
                      and costs[f] <= c_top * (1.0 + 0.1 * WIDE_MARGIN)]:
                _refine(cost_of, found, costs, f, h)
            f_best, c_best, f_next, margin = _best_and_margin(costs, fringe_hz_or(df))
        ranked = sorted(costs.items(), key=lambda kv: kv[1])
        gain = (cur - c_best) / s2
        for f, c in ranked:
            table.append({"term": len(found) + 1, "frequency_hz": f, "cost": c})
        if gain < min_gain:
            msgs.append(f"pass-shared jitter: no further term (best {f_best:.4f} Hz would lower "
                        f"the cost by {gain:.1f} sigma0^2 only)")
            break
        found.append(float(f_best))
        msgs.append(f"pass-shared jitter term {len(found)}: {f_best:.4f} Hz, cost gain "
                    f"{gain:.0f} sigma0^2, margin over the next peak ({f_next:.4f} Hz) "
                    f"{100 * margin:.2f}% of the cost")
        if margin < 1e-3:
            msgs.append(f"warning: the best jitter peak {f_best:.4f} Hz wins by less than 0.1% "
                        "of the cost; give jitter_frequencies if the platform's are known")
        cur = c_best
    return found, msgs, table
