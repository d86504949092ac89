"""Block adjustment timing: paper scale, scipy.optimize.least_squares on the same problem, and
growth up to 1,000 images.

1. Paper scale: the simulator's ZY-3-like block, 36 images (12 strips x 3 cameras), 40,000 tie
   points, 20 GCPs, noise 0.3 px; EGSM with attitude order 6 (fixed), no pass-shared jitter,
   variance components off (the paper's configuration); and the RFM affine baseline.
   Reported: wall time of ``adjust_block`` (initial intersections, solve, check points),
   Gauss-Newton iterations, seconds per iteration, sigma0, peak RSS.
2. ``scipy.optimize.least_squares`` on the *same* problem (the EgsmProblem of (1) at the same
   start: the same weighted residuals, pseudo-observations, coupling constraints and control
   priors; unknowns the parameters and all ground points), ``method="trf"``,
   ``tr_solver="lsmr"``, the analytic sparse Jacobian (its sparsity is the ``jac_sparsity`` of
   the problem; finite differences over it would need one residual evaluation per colour, far
   slower), capped at ``max_nfev``: time, evaluations, final cost against ours.
3. Growth: a cheap synthetic generator (no vendor RPC fits): one ZY-3-like pass, the three
   cameras' true models chained along the orbit (images overlapping by 20 %), a smooth analytic
   terrain, 300 tie points per nadir image observed in every image that sees them, one GCP per
   3 images, the terrain as DEM control of the tie heights (nadir-nadir overlaps have no
   base); initial models = EGSMs of the true models with 1-2 arcsec / 3 m biases and the
   nominal (undeformed) CCD. EGSM attitude order 2, sparse reduced system from 3,000 parameters
   on. Time and peak RSS of ``adjust_block`` for 36 ... 1,002 images.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time
from dataclasses import replace
from typing import Any

import numpy as np

from egsm.core.adjustment import Block, BlockImage, adjust_block
from egsm.core.errors import ConvergenceError


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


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


def _cheap_block(n_images: int, ties_per_nadir: int = 300, seed: int = 3) -> Block:
    from egsm.core.egsm.model import from_pushbroom
    from egsm.core.simulate import build_scenario
    from egsm.core.simulate.attitude import ARCSEC, AttitudeProfile

    rng = np.random.default_rng(seed)
    sc = build_scenario("zy3", seed, n_strips=1, nadir_lines=2048, fb_lines=1280)
    cams = {im.image_id.split("_")[1]: im.true_model for im in sc.images}
    per = max(1, n_images // 3)

    def h_of(lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
        return 400.0 + 150.0 * np.sin(np.radians(lon) * 900.0) * np.cos(np.radians(lat) * 700.0)

    class _Terrain:
        """The analytic terrain as a height source (DEM control of the tie heights)."""

        def heights(self, lon: Any, lat: Any) -> np.ndarray:
            return h_of(np.asarray(lon, float), np.asarray(lat, float))

    truths: dict[str, Any] = {}
    inits: dict[str, Any] = {}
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
            inits[iid] = from_pushbroom(nom, orbit_order=3, attitude_order=3)
            images.append(BlockImage(iid, m.camera.name, None, None, inits[iid], m.width,
                                     m.height))
    # tie points from the nadir images, observed in every image that sees them
    nad = [i for i in truths if i.startswith("NAD")]
    pts_lon, pts_lat, pts_h = [], [], []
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
    lon, lat, h = (np.concatenate(v) for v in (pts_lon, pts_lat, pts_h))
    n = lon.size
    ob_p, ob_i, ob_s, ob_l = [], [], [], []
    for key in ("FWD", "NAD", "BWD"):
        ids = [i for i in truths if i.startswith(key)]
        m0 = truths[ids[0]]
        _, l0 = m0.project(lon, lat, h)  # line in the first image of the chain
        step = 0.8 * m0.height
        guess = np.where(np.isfinite(l0), np.floor(l0 / step), -10).astype(int)
        for d in (-1, 0, 1):
            kk = guess + d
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
    for label, model, kw in (
            ("egsm per-image (paper), attitude order 6", "egsm",
             {"attitude_order": 6, "pass_shared": False, "variance_components": False}),
            ("egsm default (pass-shared jitter, searched)", "egsm",
             {"variance_components": False}),
            ("rfm-affine", "rfm-affine", {"variance_components": False})):
        res, dt = _adjust(sim, model, max_iter=15, **kw)
        rows.append((label, res, dt))
    out += [f"Paper scale: simulated ZY-3-like block, {len(sim.image_ids)} images, 40,000 tie "
            f"points, {sim.n_observations:,} observations (simulation {t_sim:.0f} s, not "
            "counted). Time = the whole `adjust_block` call.", "",
            "| model | time (s) | iterations | s / iteration | sigma0 (px) | check XY / Z RMSE "
            "(m) | vs truth (px) | rejected | converged | peak RSS (MB) |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for label, res, dt in rows:
        s = res.summary()
        out.append(f"| {label} | {dt:.1f} | {res.iterations} | "
                   f"{res.timings.get('solve', dt) / max(res.iterations, 1):.2f} | "
                   f"{res.sigma0:.4f} | {res.check_stats['XY']['rmse']:.2f} / "
                   f"{res.check_stats['Z']['rmse']:.2f} | {_truth_rms(sim, res.models):.3f} | "
                   f"{s['n_rejected']} | {res.converged} | {_rss_mb():.0f} |")
    out += ["", "vs truth: RMS over all observations of model(true ground) - noise-free true "
            "image coordinates. The per-image model fits the noise (its sigma0) but, "
            "without DEM control and with few GCPs over the 12 scenes, its attitude polynomials "
            "trade a smooth block deformation (the datum defect of per-image polynomials: "
            "fore/aft pitch of one ground point at different times); the pass-shared model "
            "gives the cameras of a pass one attitude perturbation in time, which removes it. "
            "Its time is dominated by the jitter-frequency search (`jitter_search`: "
            f"{rows[1][1].timings.get('jitter_search', float('nan')):.0f} s); with given "
            "frequencies it is one solve."]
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
    out += ["Growth (cheap synthetic chains, EGSM attitude order 2, 300 ties per nadir "
            "image, DEM height control):", "", "| images | observations | parameters | time "
            "(s) | iterations | sigma0 (px) | peak RSS (MB) |", "|---|---|---|---|---|---|---|"]
    for n_img in (36, 120, 360, 1002):
        # a fresh process per size: peak RSS of that adjustment alone
        r = json.loads(subprocess.run([sys.executable, __file__, "--growth", str(n_img)],
                                      capture_output=True, text=True, check=True
                                      ).stdout.strip().splitlines()[-1])
        out.append(f"| {r['images']} | {r['obs']:,} | ~{r['npar']:,} | {r['time']:.1f} | "
                   f"{r['it']} | {r['sigma0']:.3f} | {r['rss']:.0f} (block {r['rss0']:.0f}) |")
    out.append("")
    return "\n".join(out)


def _growth_case(n_img: int) -> dict[str, Any]:
    blk = _cheap_block(n_img)
    rss0 = _rss_mb()
    res, dt = _adjust(blk, "egsm", attitude_order=2, pass_shared=False,
                      variance_components=False, max_iter=10, dem=True)
    npar = sum(3 * (o["position_order"] + 1) + 3 * (o["attitude_order"] + 1)
               for o in res.orders.values())
    return {"images": len(blk.images), "obs": blk.n_observations, "npar": npar, "time": dt,
            "it": res.iterations, "sigma0": res.sigma0, "rss": _rss_mb(), "rss0": rss0}


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--growth":
        print(json.dumps(_growth_case(int(sys.argv[2]))))
    else:
        print(run())
