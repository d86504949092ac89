"""Block adjustment timing: paper scale, scipy.optimize.least_squares on the same problem, and
growth up to 1,000 images.

1. Paper scale: the simulator's ZY-3-like block, 36 images (12 strips x 3 cameras), 40,000 tie
   points, 20 GCPs, noise 0.3 px; EGSM with attitude order 6 (fixed), no pass-shared jitter,
   variance components off (the paper's configuration), run ``PAPER_REPEATS`` times (the
   machine is shared: the minimum and the load average are reported); the pass-shared default
   and the RFM affine baseline once. Reported: wall time of ``adjust_block`` (initial
   intersections, solve, check points), Gauss-Newton iterations, seconds per iteration, sigma0,
   and the memory of the call (peak RSS during it, reset before it, minus the RSS before it).
2. ``scipy.optimize.least_squares`` on the *same* problem (the EgsmProblem of (1) at the same
   start: the same weighted residuals, pseudo-observations, coupling constraints and control
   priors; unknowns the parameters and all ground points), ``method="trf"``,
   ``tr_solver="lsmr"``, the analytic sparse Jacobian (its sparsity is the ``jac_sparsity`` of
   the problem; finite differences over it would need one residual evaluation per colour, far
   slower), capped at ``max_nfev``: time, evaluations, final cost against ours.
3. Growth: a cheap synthetic generator (no vendor RPC fits): one ZY-3-like pass, the three
   cameras' true models chained along the orbit (images overlapping by 20 %), a smooth analytic
   terrain, 300 tie points per nadir image observed in every image that sees them (the image of
   each chain found from the elapsed time, then by projections through nearby images only), one
   GCP per 3 images, the terrain as DEM control of the tie heights (nadir-nadir overlaps have
   no base); initial models = EGSMs of the true models with 1-2 arcsec / 3 m biases and the
   nominal (undeformed) CCD. EGSM attitude order 2, sparse reduced system from 3,000
   parameters on. 36 ... 1,002 images, each in a fresh process that loads the block from a
   cache (``build/bench/``, keyed by a hash of the generator and the simulator / sensor / EGSM
   code, built once in another process): baseline RSS after loading, peak RSS of the
   adjustment (Linux ``clear_refs`` resets the peak after loading), their difference, time,
   iterations; tracemalloc peak of the call for the small sizes (a second run: tracing costs
   ~3x); growth exponents fitted on log-log.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from egsm.core.adjustment import Block, BlockImage, adjust_block
from egsm.core.errors import ConvergenceError


def _rss_mb() -> float:
    """Peak RSS (MB) of this process's address space since start or the last
    :func:`_reset_peak_rss` (VmHWM). Not ``ru_maxrss``: after fork + exec a child's
    ``ru_maxrss`` keeps the RSS its forked copy of the parent had (here the parent holding the
    paper-scale block: ~3 GB for every size), and ``clear_refs`` does not reset it."""
    hwm = _status_mb().get("VmHWM")
    return hwm if hwm is not None else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _adjust(blk: Any, model: str, **kw: Any) -> tuple[Any, float]:
    t = time.perf_counter()
    try:
        res = adjust_block(blk, model, **kw)
    except ConvergenceError as exc:
        res = exc.partial
    return res, time.perf_counter() - t


# ------------------------------------------------------------------------------------------------
# 2. scipy least_squares on the same problem
# ------------------------------------------------------------------------------------------------
def _lsq_same_problem(sim: Any, max_nfev: int) -> dict[str, Any]:
    """The paper-scale EGSM problem solved by scipy.optimize.least_squares (module doc)."""
    import scipy.sparse as sp
    from scipy.optimize import least_squares

    from egsm.core.adjustment import core as C
    from egsm.core.adjustment.selfcal import DEFAULT_SIGMAS, EgsmProblem
    from egsm.core.adjustment.solver import PointPriors, _gather, enu_frames, solve
    from egsm.core.geodesy import geodetic_to_ecef

    blk = Block.from_simulated(sim).validated()
    models = {im.image_id: im.model for im in blk.images}
    sensors = {im.image_id: im.sensor for im in blk.images}
    pids, obs_point = np.unique(blk.obs_point, return_inverse=True)
    n_pts, n_obs = pids.size, obs_point.size
    ctrl = set(blk.pt_id[blk.pt_role == "control"].tolist())
    gc = {p: k for k, p in enumerate(blk.pt_id)}
    tgt = np.zeros((n_pts, 3))
    pw = np.zeros((n_pts, 3))
    sref = float(np.median(blk.obs_sigma))
    for k, p in enumerate(pids):
        if p in ctrl:
            j = gc[p]
            x, y, z = geodetic_to_ecef(blk.pt_lon[j], blk.pt_lat[j], blk.pt_h[j])
            tgt[k] = (float(x), float(y), float(z))
            pw[k] = ((sref / blk.pt_sigma_xy[j]) ** 2,) * 2 + ((sref / blk.pt_sigma_h[j]) ** 2,)
    check = np.isin(pids, blk.pt_id[blk.pt_role == "check"])
    obs_w = np.where(check[obs_point], 0.0, (sref / blk.obs_sigma) ** 2)
    priors = PointPriors(tgt, pw)
    prob = EgsmProblem(models, blk.obs_image, blk.obs_sample, blk.obs_line, sensors,
                       pos_order={i: 1 for i in models}, att_order={i: 6 for i in models},
                       sigmas=DEFAULT_SIGMAS)
    prob.bind(obs_point)
    prob.set_weights(sref)
    _, first = np.unique(obs_point, return_index=True)
    z0 = np.zeros(prob.n_par)
    X0 = C._initial_points(lambda X_: prob.linearize(z0, X_, False), models, blk, obs_point,
                           first, float(np.nanmean(blk.pt_h)), obs_w)
    prob.set_reference_points(X0)
    cons = prob.constraints()
    Cm = sp.csr_matrix((np.concatenate([c for _, c, _ in cons]),
                        (np.concatenate([np.full(len(i), k) for k, (i, _, _) in enumerate(cons)]),
                         np.concatenate([i for i, _, _ in cons]))), shape=(len(cons), prob.n_par))
    swc = np.sqrt(np.array([w for _, _, w in cons]))
    sw = np.sqrt(obs_w)
    npar = prob.n_par
    E0 = enu_frames(X0)
    spw = np.sqrt(pw)

    def split(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return x[:npar], x[npar:].reshape(n_pts, 3)

    def fun(x: np.ndarray) -> np.ndarray:
        z, X = split(x)
        res, _, _, _ = _gather(prob.linearize(z, X, False), n_obs)
        return np.concatenate([(res * sw[:, None]).ravel(), np.sqrt(prob.prior_w) * z,
                               swc * (Cm @ z),
                               (spw * np.einsum("nij,nj->ni", E0, X - tgt)).ravel()])

    def jac(x: np.ndarray) -> Any:
        z, X = split(x)
        rows, cols, vals = [], [], []
        for li in prob.linearize(z, X):
            n, _, nl = li.J.shape
            r2 = (2 * li.obs[:, None] + np.arange(2)[None, :])  # (n, 2)
            rows.append(np.repeat(r2.ravel(), nl))
            cols.append(np.tile(li.gidx, 2 * n))
            vals.append((li.J * sw[li.obs][:, None, None]).ravel())
            rows.append(np.repeat(r2.ravel(), 3))
            cols.append((npar + 3 * obs_point[li.obs][:, None, None]
                         + np.arange(3)[None, None, :]).repeat(2, axis=1).ravel())
            vals.append((li.Jx * sw[li.obs][:, None, None]).ravel())
        r0 = 2 * n_obs
        rows.append(r0 + np.arange(npar))
        cols.append(np.arange(npar))
        vals.append(np.sqrt(prob.prior_w))
        cc = Cm.tocoo()
        rows.append(r0 + npar + cc.row)
        cols.append(cc.col)
        vals.append(swc[cc.row] * cc.data)
        r1 = r0 + npar + len(cons)
        pr = (spw[:, :, None] * E0).reshape(-1, 3)  # rows (point, enu) x ecef
        rows.append(np.repeat(r1 + np.arange(3 * n_pts), 3))
        cols.append((npar + 3 * np.repeat(np.arange(n_pts), 3)[:, None]
                     + np.arange(3)[None, :]).ravel())
        vals.append(pr.ravel())
        m = r1 + 3 * n_pts
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                     np.concatenate(cols))),
                             shape=(m, npar + 3 * n_pts))

    x0 = np.concatenate([z0, X0.ravel()])
    # ours on exactly this problem (no rejection: least_squares has none)
    t = time.perf_counter()
    ours = solve(prob, X0, obs_point, obs_w, priors, robust=False, max_iter=30,
                 raise_on_failure=False)
    t_ours = time.perf_counter() - t
    t = time.perf_counter()
    lsq = least_squares(fun, x0, jac=jac, method="trf", tr_solver="lsmr", x_scale="jac",
                        max_nfev=max_nfev, verbose=0)
    t_lsq = time.perf_counter() - t
    cost_lsq = 2.0 * float(lsq.cost)  # scipy's cost is 0.5 sum r^2
    return {"ours_time": t_ours, "ours_it": ours.iterations, "ours_cost": ours.cost,
            "lsq_time": t_lsq, "lsq_nfev": int(lsq.nfev), "lsq_njev": int(lsq.njev or 0),
            "lsq_cost": cost_lsq, "lsq_status": int(lsq.status),
            "n_unknowns": x0.size, "n_residuals": int(fun(x0).size)}


# ------------------------------------------------------------------------------------------------
# 3. cheap synthetic blocks for the growth curve
# ------------------------------------------------------------------------------------------------
def _truth_rms(sim, models):
    """RMS (px) of model(true ground) - noise-free true image coordinates (the simulator's)."""
    return sim.truth_rms(models)


def _terrain_height(lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
    """The growth blocks' smooth analytic terrain (m, ellipsoidal)."""
    return 400.0 + 150.0 * np.sin(np.radians(lon) * 900.0) * np.cos(np.radians(lat) * 700.0)


class _Terrain:
    """The analytic terrain as a height source (DEM control of the tie heights)."""

    def heights(self, lon: Any, lat: Any) -> np.ndarray:
        return _terrain_height(np.asarray(lon, float), np.asarray(lat, float))


def _cheap_block(n_images: int, ties_per_nadir: int = 300, seed: int = 3) -> Block:
    """One ZY-3-like pass of ``n_images`` (three chains of n/3 images, module doc (3))."""
    from egsm.core.egsm.model import from_pushbroom
    from egsm.core.simulate import build_scenario
    from egsm.core.simulate.attitude import ARCSEC, AttitudeProfile

    rng = np.random.default_rng(seed)
    sc = build_scenario("zy3", seed, n_strips=1, nadir_lines=2048, fb_lines=1280)
    cams = {im.image_id.split("_")[1]: im.true_model for im in sc.images}
    per = max(1, n_images // 3)
    h_of = _terrain_height
    truths: dict[str, Any] = {}
    images = []
    for key, m0 in cams.items():
        dur = m0.height * m0.dt
        for k in range(per):
            iid = f"{key}{k:04d}"
            m = replace(m0, image_id=iid, t0=m0.t0 + 0.8 * dur * k,
                        attitude=AttitudeProfile(t_ref=m0.t0 + 0.8 * dur * k))
            truths[iid] = m
            bias = tuple(rng.normal(0.0, 1.5, 3) * ARCSEC)
            nom = replace(m, camera=m.camera.nominal(),
                          attitude=AttitudeProfile(t_ref=m.attitude.t_ref, bias=bias),
                          position_bias=tuple(rng.normal(0.0, 3.0, 3)))
            images.append(BlockImage(iid, m.camera.name, None, None,
                                     from_pushbroom(nom, orbit_order=3, attitude_order=3),
                                     m.width, m.height))
    # tie points from the nadir images, observed in every image that sees them
    nad = [i for i in truths if i.startswith("NAD")]
    pts_lon, pts_lat, pts_h, pts_t = [], [], [], []
    for iid in nad:
        m = truths[iid]
        s = rng.uniform(5, m.width - 5, ties_per_nadir)
        l_ = rng.uniform(5, m.height - 5, ties_per_nadir)
        lon, lat = m.localize(s, l_, 400.0)
        for _ in range(3):
            lon, lat = m.localize(s, l_, h_of(lon, lat))
        pts_lon.append(lon)
        pts_lat.append(lat)
        pts_h.append(h_of(lon, lat))
        pts_t.append(m.line_time(l_))
    lon, lat, h, t_pt = (np.concatenate(v) for v in (pts_lon, pts_lat, pts_h, pts_t))
    n = lon.size
    t_nad0 = truths[nad[0]].t0
    ob_p, ob_i, ob_s, ob_l = [], [], [], []
    for key in ("FWD", "NAD", "BWD"):
        ids = [i for i in truths if i.startswith(key)]
        m0 = truths[ids[0]]
        step = 0.8 * m0.height
        # the image of the chain that sees each point: first guess from the elapsed time (the
        # chains' first images see the same ground), then moved by the line of a projection
        # through the guessed image (projections far outside an image's span are not valid)
        j = np.floor((t_pt - t_nad0) / (step * m0.dt)).astype(int)
        for _ in range(4):
            jc = np.clip(j, 0, len(ids) - 1)
            nj = jc.copy()
            for k in np.unique(jc):
                sel = np.flatnonzero(jc == k)
                _, l_ = truths[ids[k]].project(lon[sel], lat[sel], h[sel])
                ok = np.isfinite(l_)
                nj[sel[ok]] = k + np.floor(l_[ok] / step).astype(int)
            if np.array_equal(nj, j):
                break
            j = nj
        for d in (-1, 0, 1):
            kk = j + d
            for k in np.unique(kk[(kk >= 0) & (kk < len(ids))]):
                sel = np.flatnonzero(kk == k)
                m = truths[ids[k]]
                s, l_ = m.project(lon[sel], lat[sel], h[sel])
                ok = (s > 2) & (s < m.width - 2) & (l_ > 2) & (l_ < m.height - 2)
                ob_p.append(sel[ok])
                ob_i.append(np.full(int(ok.sum()), ids[k], dtype=object))
                ob_s.append(s[ok] + rng.normal(0, 0.3, int(ok.sum())))
                ob_l.append(l_[ok] + rng.normal(0, 0.3, int(ok.sum())))
    pid = np.concatenate(ob_p)
    names = np.array([f"T{k}" for k in range(n)], dtype=object)
    n_gcp = max(4, n_images // 3)
    g = rng.choice(n, n_gcp, replace=False)
    return Block(images, names[pid], np.concatenate(ob_i), np.concatenate(ob_s),
                 np.concatenate(ob_l), 0.3, names[g], lon[g], lat[g], h[g],
                 np.full(n_gcp, "control", dtype=object), 0.1, 0.1, dem=_Terrain())


def run() -> str:
    from egsm.core.simulate import simulate_block

    out = ["## Block adjustment (bench/bench_adjustment.py)", ""]
    t = time.perf_counter()
    sim = simulate_block("zy3", None, seed=7, n_tie=40000, n_strips=12, strip_offset=0.8)
    t_sim = time.perf_counter() - t
    rows = []
    for label, model, kw, reps in (
            ("egsm per-image (paper), attitude order 6", "egsm",
             {"attitude_order": 6, "pass_shared": False, "variance_components": False},
             PAPER_REPEATS),
            ("egsm per-image (paper), adaptive per-axis orders", "egsm",
             {"pass_shared": False, "variance_components": False}, 1),
            ("egsm default (pass-shared jitter, searched)", "egsm",
             {"variance_components": False}, 1),
            ("rfm-affine", "rfm-affine", {"variance_components": False}, 1)):
        times, loads, mems = [], [], []
        for _ in range(reps):
            loads.append(os.getloadavg()[0])
            base = _status_mb()["VmRSS"]
            reset = _reset_peak_rss()
            res, dt = _adjust(sim, model, max_iter=15, **kw)
            times.append(dt)
            mems.append(_rss_mb() - base if reset else float("nan"))
        rows.append((label, res, times, loads, max(mems)))
    # a known platform: the frequencies the default found, given (one solve, no search)
    freqs = {g: sorted({t["frequency_hz"] for t in ts}) for g, ts in rows[2][1].jitter.items()}
    load = os.getloadavg()[0]
    base = _status_mb()["VmRSS"]
    reset = _reset_peak_rss()
    res, dt = _adjust(sim, "egsm", max_iter=15, variance_components=False,
                      jitter_frequencies=freqs)
    rows.insert(3, ("egsm pass-shared, the searched frequencies given", res, [dt], [load],
                    _rss_mb() - base if reset else float("nan")))
    out += [f"Paper scale: simulated ZY-3-like block, {len(sim.image_ids)} images, 40,000 tie "
            f"points, {sim.n_observations:,} observations (simulation {t_sim:.0f} s, not "
            "counted). Time = the whole `adjust_block` call; the paper's model is run "
            f"{PAPER_REPEATS} times (min, then every run) with the 1-minute load average of "
            "this 2-core machine (shared with other jobs) at the start of each run. Memory = "
            "the peak RSS during the call minus the RSS before it (peak reset before each "
            "call).", "",
            "| model | time (s) | load | iterations | s / iteration | sigma0 (px) | check XY / "
            "Z RMSE (m) | vs truth (px) | rejected | converged | memory (MB) |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for label, res, times, loads, mem in rows:
        s = res.summary()
        tt = f"{min(times):.1f}" + (f" ({', '.join(f'{v:.1f}' for v in times)})"
                                    if len(times) > 1 else "")
        ll = ", ".join(f"{v:.1f}" for v in loads)
        out.append(f"| {label} | {tt} | {ll} | {res.iterations} | "
                   f"{res.timings.get('solve', min(times)) / max(res.iterations, 1):.2f} | "
                   f"{res.sigma0:.4f} | {res.check_stats['XY']['rmse']:.2f} / "
                   f"{res.check_stats['Z']['rmse']:.2f} | {_truth_rms(sim, res.models):.3f} | "
                   f"{s['n_rejected']} | {res.converged} | {mem:.0f} |")
    out += ["", "vs truth: RMS over all observations of model(true ground) - noise-free true "
            "image coordinates. The per-image model fits the noise (its sigma0) but, "
            "without DEM control and with few GCPs over the 12 scenes, free high orders on "
            "every attitude axis (order 6) trade a smooth block deformation (the datum defect "
            "of per-image polynomials: fore/aft pitch of one ground point at different times); "
            "the default adaptive orders raise only the axes whose residuals ask for it "
            "(here roll; the row's orders: "
            f"{sorted({tuple(o['attitude_orders_rpy']) for o in rows[1][1].orders.values()})}"
            "), which keeps that deformation small. The pass-shared model gives the cameras of "
            "a pass one attitude perturbation in time, which removes it. Its time is dominated "
            "by the jitter-frequency search (`jitter_search`: "
            f"{rows[2][1].timings.get('jitter_search', float('nan')):.0f} s; it found "
            + ", ".join(f"{a['frequency_hz']:.4f} Hz {a['axis']}" for a in rows[2][1].jitter_axes
                        if a["kept"])
            + "; simulated: 0.6 Hz roll 1 px, 0.2 Hz pitch 0.3 px); with the frequencies given "
            "(next row) it is one solve and the axis selection."]
    out.append("")
    lq = _lsq_same_problem(sim, max_nfev=6)
    out += ["Same EGSM problem (no outlier rejection) with `scipy.optimize.least_squares` "
            f"(trf, lsmr, analytic sparse Jacobian; {lq['n_unknowns']:,} unknowns, "
            f"{lq['n_residuals']:,} residuals):", "",
            "| solver | time (s) | evaluations | final cost (sum of weighted squares) |",
            "|---|---|---|---|",
            f"| egsm reduced normal equations | {lq['ours_time']:.1f} | {lq['ours_it']} "
            f"iterations | {lq['ours_cost']:.1f} |",
            f"| scipy least_squares (max_nfev 6) | {lq['lsq_time']:.1f} | {lq['lsq_nfev']} "
            f"fun / {lq['lsq_njev']} jac (status {lq['lsq_status']}) | {lq['lsq_cost']:.1f} |",
            ""]
    out += _growth_section(_growth_rows(trace_max=GROWTH_TRACE_MAX))
    return "\n".join(out)


def _growth_section(rows: list[dict[str, Any]]) -> list[str]:
    """The growth table (markdown lines) from the per-size child results."""
    out = ["Growth (cheap synthetic chains: one pass, three cameras, 300 ties per nadir image, "
           "one GCP per 3 images, DEM height control; EGSM attitude order 2, dense reduced "
           "system up to 3,000 parameters, sparse SuperLU above). Each size runs in a fresh "
           "process that loads the cached block (`build/bench/growth_<n>_<code hash>.pkl`, "
           "built once in another process), takes its RSS (baseline), resets the peak RSS "
           "and adjusts: peak = the largest RSS during `adjust_block`, extra = peak - "
           f"baseline. tracemalloc (Python and numpy allocations of the call alone) slows "
           f"the call ~3x, so it is a second run, made up to {GROWTH_TRACE_MAX} images.", "",
           "| images (with ties) | observations | points | parameters | time (s) | solve (s) "
           "| iterations | sigma0 (px) | baseline RSS (MB) | peak RSS (MB) | extra (MB) | "
           "tracemalloc peak (MB) |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        tm = f"{r['trace_peak']:.0f}" if "trace_peak" in r else "-"
        out.append(f"| {r['images']} ({r['images_obs']}) | {r['obs']:,} | {r['points']:,} | "
                   f"~{r['npar']:,} | {r['time']:.1f} | {r['solve']:.1f} | {r['it']} | "
                   f"{r['sigma0']:.3f} | {r['base']:.0f} | {r['peak']:.0f} | "
                   f"{r['peak'] - r['base']:.0f} | {tm} |")
    n = [r["images"] for r in rows]
    a = _exponent(n, [r["time"] for r in rows])
    a_it = _exponent(n, [r["time"] / max(r["it"], 1) for r in rows])
    b = _exponent(n, [r["peak"] - r["base"] for r in rows])
    b_tot = _exponent(n, [r["peak"] for r in rows])
    out += ["", f"Growth exponents (least-squares slope of log-log over the {len(rows)} "
            f"sizes): time ~ n^{a:.2f} (per iteration n^{a_it:.2f}), extra memory ~ "
            f"n^{b:.2f} (peak RSS n^{b_tot:.2f}); observations and points grow ~ n^"
            f"{_exponent(n, [r['obs'] for r in rows]):.2f}. The chain ends have FWD/BWD images "
            "without ties (their views leave the nadir coverage): they keep their a priori "
            "parameters.", ""]
    return out


# ------------------------------------------------------------------------------------------------
# growth: one fresh process per size, the block cached under build/bench/
# ------------------------------------------------------------------------------------------------
PAPER_REPEATS = 3  # runs of the paper's per-image model (min reported: shared machine)
GROWTH_TRACE_MAX = 120  # largest growth size also run under tracemalloc (~3x slower)
GROWTH_SIZES = (36, 120, 360, 1002)  # three cameras: 1,002 = 3 x 334 (the "1,000 images" case)
CACHE = Path(__file__).resolve().parent.parent / "build" / "bench"
_GEN_VERSION = 2  # bump when _cheap_block changes its output


def _source_hash() -> str:
    """Hash of the code a cached growth block depends on (simulator, sensor and EGSM models,
    the generator itself): a change of any of them rebuilds the cache."""
    import hashlib
    import inspect

    import egsm.core as ec

    root = Path(ec.__file__).resolve().parent
    h = hashlib.sha256(f"{_GEN_VERSION}".encode())
    for sub in ("simulate", "sensor", "egsm"):
        for f in sorted((root / sub).glob("*.py")):
            h.update(f.read_bytes())
    for fn in (_cheap_block, _terrain_height):
        h.update(inspect.getsource(fn).encode())
    return h.hexdigest()[:12]


def _block_path(n_img: int) -> Path:
    return CACHE / f"growth_{n_img}_{_source_hash()}.pkl"


def _ensure_block(n_img: int) -> tuple[Path, float | None]:
    """The cached growth block of ``n_img`` images, built in a separate process when missing
    (so that the measuring process never holds the generator's memory). Returns (path,
    generation time in s or None when cached)."""
    path = _block_path(n_img)
    if path.exists():
        return path, None
    t = time.perf_counter()
    subprocess.run([sys.executable, __file__, "--build", str(n_img), str(path)], check=True,
                   capture_output=True, text=True)
    return path, time.perf_counter() - t


def _build_case(n_img: int, path: Path) -> None:
    """Child process: generate the block and write its pickle to ``path`` atomically."""
    import pickle

    path.parent.mkdir(parents=True, exist_ok=True)
    for old in path.parent.glob(f"growth_{n_img}_*.pkl"):  # stale versions
        old.unlink()
    blk = _cheap_block(n_img)
    blk.dem = None  # re-attached on loading (a class of this script: not pickled by name)
    tmp = path.with_suffix(".tmp")
    tmp.write_bytes(pickle.dumps(blk, protocol=pickle.HIGHEST_PROTOCOL))
    os.replace(tmp, path)


def _load_block(path: Path) -> Block:
    """A cached growth block (built by :func:`_ensure_block`) with its terrain DEM."""
    import pickle

    blk = pickle.loads(Path(path).read_bytes())
    blk.dem = _Terrain()
    return blk


def _status_mb() -> dict[str, float]:
    """Current and peak resident set size (MB) of this process (/proc/self/status)."""
    out = {}
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(("VmRSS:", "VmHWM:")):
                k, v = line.split(":", 1)
                out[k] = int(v.split()[0]) / 1024.0
    return out


def _reset_peak_rss() -> bool:
    """Reset the peak RSS (VmHWM) to the current RSS (Linux ``clear_refs`` 5)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


GROWTH_KW = {"attitude_order": 2, "pass_shared": False, "variance_components": False,
             "max_iter": 10, "dem": True}


def _growth_case(path: Path, trace: bool) -> dict[str, Any]:
    """Child process (fresh interpreter): load the cached block, record the baseline RSS, then
    adjust and record the peak RSS of the adjustment (peak reset after loading), and with
    ``trace`` a second, traced adjustment for the tracemalloc peak of the call alone."""
    import gc

    # the libraries the adjustment loads on first use, before the baseline (their code is
    # not the adjustment's memory)
    import scipy.linalg  # noqa: F401
    import scipy.sparse.linalg  # noqa: F401
    import scipy.stats  # noqa: F401

    blk = _load_block(path)
    gc.collect()
    load_peak = _rss_mb()
    base = _status_mb()["VmRSS"]
    reset = _reset_peak_rss()
    res, dt = _adjust(blk, "egsm", **GROWTH_KW)
    peak = _rss_mb()
    npar = sum(3 * (o["position_order"] + 1) + 3 * (o["attitude_order"] + 1)
               for o in res.orders.values())
    n_with_obs = int(np.unique(blk.obs_image).size)
    out = {"images": len(blk.images), "images_obs": n_with_obs, "obs": blk.n_observations,
           "points": int(np.unique(blk.obs_point).size), "npar": npar, "time": dt,
           "it": res.iterations, "sigma0": res.sigma0, "converged": bool(res.converged),
           "base": base, "peak": peak if reset else float("nan"), "load_peak": load_peak,
           "solve": res.timings.get("solve", float("nan"))}
    del res
    gc.collect()
    if trace:
        import tracemalloc

        tracemalloc.start()
        t = time.perf_counter()
        _adjust(blk, "egsm", **GROWTH_KW)
        out["trace_time"] = time.perf_counter() - t
        out["trace_peak"] = tracemalloc.get_traced_memory()[1] / 2 ** 20
        tracemalloc.stop()
    return out


def _growth_rows(trace_max: int = 0) -> list[dict[str, Any]]:
    """One fresh child process per size (tracemalloc run for sizes up to ``trace_max``)."""
    rows = []
    for n_img in GROWTH_SIZES:
        path, t_gen = _ensure_block(n_img)
        cmd = [sys.executable, __file__, "--growth", str(path)] + (
            ["--trace"] if n_img <= trace_max else [])
        r = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True
                                      ).stdout.strip().splitlines()[-1])
        r["gen_time"] = t_gen
        rows.append(r)
    return rows


def _exponent(x: list[float], y: list[float]) -> float:
    """Least-squares slope of log y against log x (y ~ x^slope)."""
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    ok = np.isfinite(lx) & np.isfinite(ly)
    return float(np.polyfit(lx[ok], ly[ok], 1)[0]) if ok.sum() >= 2 else float("nan")


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "--growth":
        print(json.dumps(_growth_case(Path(sys.argv[2]), "--trace" in sys.argv[3:])))
    elif len(sys.argv) == 4 and sys.argv[1] == "--build":
        _build_case(int(sys.argv[2]), Path(sys.argv[3]))
    else:
        print(run())
