"""``adjust_block``: the block adjustment facade (EGSM self-calibration or RFM affine).

See :mod:`.selfcal` (the EGSM model, eqs. (6)-(10)), :mod:`.rfm_affine` (the baseline),
:mod:`.solver` (reduced normal equations) and :mod:`.jitter` (pass-shared jitter).

Roles of the points: *control* points (by default every ``points.csv`` point with role
``control``; or the ids given in ``control``) enter with their published coordinates and sigmas
(defaults 2 m planimetric, 1 m height); every other point of ``points.csv`` is a *check* point:
its observations are left out of the adjustment, it is forward-intersected with the adjusted
models and compared with its published coordinates (Tables I / IV). All other observed points
are tie points (ground coordinates unknown, eliminated from the normal equations).
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConvergenceError, InputError
from ..feedback import Feedback, ensure_feedback
from ..fileio import atomic_write_text
from ..geodesy import ecef_to_geodetic, geodetic_to_ecef
from ..intersection import intersect_points
from . import stats as st
from .block import Block, as_block
from .selfcal import DEFAULT_SIGMAS, EgsmProblem, FixedParameters, JitterSpec
from .solver import PointPriors, enu_frames, solve

MODELS = ("egsm", "rfm-affine")


@dataclass
class Residuals:
    """Per observation: ids, residuals ``predicted - observed`` (px), rejected flag, role."""

    point_id: np.ndarray
    image_id: np.ndarray
    sample: np.ndarray
    line: np.ndarray
    sample_res: np.ndarray
    line_res: np.ndarray
    rejected: np.ndarray
    role: np.ndarray

    def __len__(self) -> int:
        return int(self.point_id.size)


@dataclass
class PointTable:
    """Adjusted ground points: id, role, lon/lat deg, h m, ENU sigmas m, number of rays, and
    (control/check) the published coordinates and the differences (E, N, U m)."""

    point_id: np.ndarray
    role: np.ndarray
    lon: np.ndarray
    lat: np.ndarray
    h: np.ndarray
    sigma_e: np.ndarray
    sigma_n: np.ndarray
    sigma_u: np.ndarray
    n_rays: np.ndarray
    d_enu: np.ndarray

    def __len__(self) -> int:
        return int(self.point_id.size)

    def __getitem__(self, pid: str) -> dict[str, Any]:
        k = self._index()[pid]
        return {"point_id": pid, "role": str(self.role[k]), "lon": float(self.lon[k]),
                "lat": float(self.lat[k]), "h": float(self.h[k]),
                "sigma_enu_m": (float(self.sigma_e[k]), float(self.sigma_n[k]),
                                float(self.sigma_u[k])), "n_rays": int(self.n_rays[k])}

    def __contains__(self, pid: object) -> bool:
        return pid in self._index()

    def _index(self) -> dict[str, int]:
        if not hasattr(self, "_idx"):
            self._idx = {str(p): i for i, p in enumerate(self.point_id)}
        return self._idx


@dataclass
class AdjustmentResult:
    """Output of :func:`adjust_block` (see its docstring)."""

    model: str
    models: dict[str, Any]
    points: PointTable
    residuals: Residuals
    sigma0: float
    check_stats: dict[str, dict[str, float]]
    control_stats: dict[str, dict[str, float]]
    image_stats: dict[str, dict[str, Any]]
    orders: dict[str, dict[str, int]]
    iterations: int
    converged: bool
    reason: str
    redundancy: float = math.nan
    sensors: dict[str, str] = field(default_factory=dict)
    image_sizes: dict[str, tuple[int, int]] = field(default_factory=dict)
    initial_models: dict[str, Any] = field(default_factory=dict)
    jitter: dict[str, Any] = field(default_factory=dict)
    drops: dict[str, int] = field(default_factory=dict)
    messages: list[str] = field(default_factory=list)
    history: list[dict[str, float]] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    options: dict[str, Any] = field(default_factory=dict)
    variance_components: dict[str, dict[str, float]] = field(default_factory=dict)
    jitter_scan: list[dict[str, float]] = field(default_factory=list)
    #: per jitter (frequency, axis) term: the cost of dropping it (sigma0^2) and whether it was
    #: kept (:func:`.jitter.select_axes`)
    jitter_axes: list[dict[str, Any]] = field(default_factory=list)
    ccd_nodes: dict[str, list[float]] = field(default_factory=dict)
    #: control points failing the (Bonferroni) misfit test: id -> statistic / threshold (> 1);
    #: reported only (control observations are never rejected by the tie-point rule)
    suspicious_control: dict[str, float] = field(default_factory=dict)
    other: AdjustmentResult | None = None

    def summary(self) -> dict[str, Any]:
        """Key figures (JSON-able)."""
        used = ~self.residuals.rejected & (self.residuals.role != "check")
        nrm = np.hypot(self.residuals.sample_res[used], self.residuals.line_res[used])
        return {"model": self.model, "sigma0_px": self.sigma0, "converged": self.converged,
                "iterations": self.iterations, "reason": self.reason,
                "n_observations": len(self.residuals),
                "n_rejected": int(np.sum(self.residuals.rejected
                                         & (self.residuals.role != "check"))),
                "median_residual_px": float(np.median(nrm)) if nrm.size else math.nan,
                "check": self.check_stats, "orders": self.orders, "drops": self.drops,
                "timings_s": self.timings}

    def write(self, out_dir: str | os.PathLike[str], *, report: bool = True,
              layers: bool = True, other: AdjustmentResult | None = None) -> dict[str, str]:
        """Write models, ``residuals.csv``, ``points.csv``, GeoPackage layers, report.

        Layers (``layers=True``): ``adjustment.gpkg`` (all points and observations) and the
        project-contract layers ``points.gpkg``, ``tie_points.gpkg``, ``residuals.gpkg``
        (:mod:`.layers`; keys ``points_gpkg``, ``tie_points_gpkg``, ``residuals_gpkg``).

        ``other``: a second result (e.g. the RFM affine baseline; default :attr:`other`, set
        by ``adjust_block(..., compare=True)``) shown side by side in ``report.html``; its
        models and tables go to ``out_dir/<other.model>/``."""
        from .report import write_outputs

        other = self.other if other is None else other
        files = write_outputs(self, os.fspath(out_dir), report=report, layers=layers,
                              other=other)
        if other is not None:
            sub = write_outputs(other, os.path.join(os.fspath(out_dir), other.model),
                                report=False, layers=layers)
            files.update({f"{other.model}:{k}": v for k, v in sub.items()})
        return files


# ------------------------------------------------------------------------------------------------
def _height_source(dem: Any, blk: Block) -> Any:
    if dem is None or dem is False:
        return None
    if dem is True or dem == "block":
        if blk.dem is None:
            raise InputError("adjust_block: dem=True but the block has no dem.tif.")
        dem = blk.dem
    if hasattr(dem, "heights"):
        return dem
    from ..dem import DemHeightSource

    return DemHeightSource(os.fspath(dem), "ellipsoid")


def egsm_models(blk: Block, feedback: Feedback | None = None) -> dict[str, Any]:
    """Image id -> EGSM of every image of ``blk``: its own model, or recovered from its RPC
    (:func:`egsm.core.egsm.recover.recover_egsm`). Raises InputError for an image with
    neither."""
    fb = ensure_feedback(feedback)
    out = {}
    for im in blk.images:
        if im.model is not None and hasattr(im.model, "attitude_correction"):
            out[im.image_id] = im.model
            continue
        if im.rpc is None:
            raise InputError(f"image {im.image_id}: no RPC and no EGSM model; give its RPC "
                             "or an <image_id>_egsm.json model in the block folder.")
        from ..egsm.recover import recover_egsm

        fb.check_cancel()
        out[im.image_id] = recover_egsm(im.rpc, image_id=im.image_id)
    return out


def _localize_initial(models: dict[str, Any], obs_image: np.ndarray, obs_s: np.ndarray,
                      obs_l: np.ndarray, first: np.ndarray, h0: float) -> np.ndarray:
    n = first.size
    X = np.full((n, 3), np.nan)
    for iid, m in models.items():
        sel = obs_image[first] == iid
        if not np.any(sel):
            continue
        o = first[sel]
        if hasattr(m, "localize_full") and hasattr(m, "camera"):
            lon, lat, hh, _ = m.localize_full(obs_s[o], obs_l[o], np.full(o.size, h0))
        else:
            rpc = getattr(m, "rpc", m)
            lon, lat = rpc.localize(obs_s[o], obs_l[o], np.full(o.size, h0))
            hh = np.full(o.size, h0)
        x, y, z = geodetic_to_ecef(lon, lat, hh)
        X[sel] = np.stack([np.ravel(x), np.ravel(y), np.ravel(z)], axis=1)
    return X


def adjust_block(
    block: Any,
    model: str = "egsm",
    *,
    control: list[str] | None = None,
    affine: str = "full",
    orbit_order: int | None = None,
    attitude_order: int | tuple[int, int, int] | dict[str, Any] | None = None,
    ccd_segments: int | list[float] | dict[str, Any] | str = "auto",
    pass_shared: bool | str = "auto",
    jitter_frequencies: dict[str, list[float]] | list[float] | None = None,
    sigmas: dict[str, float] | None = None,
    dem: Any = None,
    robust: bool | str = True,
    max_iter: int = 30,
    max_attitude_order: int = 12,
    feedback: Feedback | None = None,
    variance_components: bool | None = None,
    compare: bool = False,
) -> AdjustmentResult:
    """Adjust a block with the EGSM self-calibration or the RFM affine model.

    Args:
        block: block folder (exchange format), :class:`~.block.Block` or SimulatedBlock.
        model: "egsm" (seed Section V) or "rfm-affine" (Grodecki & Dial).
        control: ids of the points used as GCPs (the other ``points.csv`` points are check
            points); default: every point with role "control".
        affine: "full" (6 parameters per image) or "shift" (2) for "rfm-affine".
        orbit_order: Chebyshev order of the position offsets (default 1).
        attitude_order: order of the attitude deflections: an int, a (roll, pitch, yaw) tuple
            or a per-image dict of either (fixed), or None (adaptive, seed Section V-D: start at
            2, each axis raised by 2 while the image's residuals along the line show systematic
            error on that axis (:func:`.stats.axis_systematic_index`: sample residuals ->
            roll, line residuals -> pitch, CCD-position-weighted line residuals -> yaw), up to
            ``max_attitude_order``; with the pass-shared jitter model per-image constant
            offsets, orbit and attitude order 0, raised by 1). Raising only the axes that ask
            for it keeps the free smooth block deformation of per-image polynomials (which
            only GCPs pin down) to the axes that carry jitter. ``result.orders`` gives the
            largest order (``attitude_order``) and the per-axis orders
            (``attitude_orders_rpy``).
        ccd_segments: CCD segments of each sensor's additional parameters: "auto" (the EGSM
            camera's segments; a single-segment camera, e.g. recovered from RPCs, gets its
            joints detected from the residuals of a first adjustment, :mod:`.ccd`), a count
            (equal segments), interior node positions (px), or a dict sensor -> count/nodes;
            0 or "none" = no additional parameters.
        pass_shared: pass-shared jitter (:mod:`.jitter`): True, False or "auto" (on when the
            images of a pass share a line-time axis; frequencies given or searched by the
            adjustment cost, :func:`.jitter.search_frequencies`).
        jitter_frequencies: Hz, a list (every pass) or a dict pass id -> list; None = search.
        sigmas: overrides of :data:`.selfcal.DEFAULT_SIGMAS` (position_m 20, attitude_deg 0.01,
            ap_px 1, coupling_m 2, gcp_xy_m 2, gcp_h_m 1, dem_m 5, jitter_rad 2e-5,
            affine_shift_px 100, affine_linear_px 10). ``points.csv`` sigmas win for GCPs.
        dem: height source / DEM path (WGS84 ellipsoidal) constraining tie-point heights (the
            block's ``dem.tif`` with ``dem=True``), or None.
        robust: reject gross observation errors (reported in ``residuals.rejected``): True /
            "reject" (data snooping, :mod:`.solver`), "huber" (the same, and the kept
            observations beyond ``HUBER_K`` = 2 robust sigmas down-weighted: for matched tie
            points, whose errors have heavier tails than a Gaussian), or False.
        max_iter: Gauss-Newton iterations per solve.
        feedback: progress / cancel.
        variance_components: estimate a variance component per image (weights ``p_i =
            sigma_0^2 / sigma_i^2``, seed Section V-D; :mod:`.solver`); None = on for blocks
            of two or more images.
        compare: also adjust the block with the other model (EGSM <-> RFM affine, same
            options) and attach it as ``result.other`` (side-by-side report, Figs. 2, 3, 9, 10).

    Returns:
        :class:`AdjustmentResult`.

    Raises:
        InputError: bad block or options; ConvergenceError (``.partial`` = the result so far)
        when the adjustment does not converge.
    """
    fb = ensure_feedback(feedback)
    t_start = time.perf_counter()
    if model not in MODELS:
        raise InputError(f"adjust_block: model {model!r}; choose one of {MODELS}.")
    _robust_kw(robust)  # validates
    if affine not in ("full", "shift"):
        raise InputError(f"adjust_block: affine {affine!r}; choose full or shift.")
    sig = {**DEFAULT_SIGMAS, **(sigmas or {})}
    unknown = sorted(set(sigmas or {}) - set(DEFAULT_SIGMAS))
    if unknown:
        raise InputError(f"adjust_block: unknown sigma(s) {unknown}; known: "
                         f"{sorted(DEFAULT_SIGMAS)}.")
    blk = as_block(block).validated()
    for m in blk.messages:
        fb.info(m)
    # -- points and roles ----------------------------------------------------------------------
    gc_ids = list(blk.pt_id)
    if control is None:
        ctrl = set(blk.pt_id[blk.pt_role == "control"].tolist())
    else:
        ctrl = {str(c) for c in control}
        missing = sorted(ctrl - set(gc_ids))
        if missing:
            raise InputError(f"adjust_block: control point(s) {missing[:8]} not in the "
                             "block's points.csv.")
    pids, obs_point = np.unique(blk.obs_point, return_inverse=True)
    n_pts = pids.size
    gc_row = {p: k for k, p in enumerate(gc_ids)}
    role = np.array(["tie"] * n_pts, dtype=object)
    pub = np.full((n_pts, 3), np.nan)
    psig = np.full((n_pts, 2), np.nan)
    for k, p in enumerate(pids):
        j = gc_row.get(str(p))
        if j is None:
            continue
        role[k] = "control" if str(p) in ctrl else "check"
        pub[k] = (blk.pt_lon[j], blk.pt_lat[j], blk.pt_h[j])
        psig[k] = (blk.pt_sigma_xy[j], blk.pt_sigma_h[j])
    obs_role = role[obs_point]
    sigma_ref = float(np.median(blk.obs_sigma))
    obs_w = (sigma_ref / blk.obs_sigma) ** 2
    obs_w = np.where(obs_role == "check", 0.0, obs_w)
    # priors of the control points
    is_c = role == "control"
    tgt = np.zeros((n_pts, 3))
    pw = np.zeros((n_pts, 3))
    if np.any(is_c):
        x, y, z = geodetic_to_ecef(pub[is_c, 0], pub[is_c, 1], pub[is_c, 2])
        tgt[is_c] = np.stack([np.ravel(x), np.ravel(y), np.ravel(z)], axis=1)
        sxy = np.where(np.isfinite(psig[is_c, 0]), psig[is_c, 0], sig["gcp_xy_m"])
        sh = np.where(np.isfinite(psig[is_c, 1]), psig[is_c, 1], sig["gcp_h_m"])
        pw[is_c, 0] = pw[is_c, 1] = (sigma_ref / sxy) ** 2
        pw[is_c, 2] = (sigma_ref / sh) ** 2
    priors = PointPriors(tgt, pw)
    hsrc = _height_source(dem, blk)
    # mean height for the first intersections
    if np.any(np.isfinite(pub[:, 2])):
        h0 = float(np.nanmean(pub[:, 2]))
    elif hsrc is not None and hasattr(hsrc, "mean_height"):
        h0 = float(hsrc.mean_height())
    else:
        h0 = float(np.mean([getattr(im.rpc, "height_off", 0.0) or 0.0 for im in blk.images]))
    _, first = np.unique(obs_point, return_index=True)
    sensors = {im.image_id: im.sensor for im in blk.images}
    sizes = {im.image_id: tuple(int(v) for v in im.size()) for im in blk.images}
    opts = {"model": model, "affine": affine, "robust": robust, "pass_shared": pass_shared,
            "ccd_segments": ccd_segments, "sigmas": sig, "sigma_ref_px": sigma_ref,
            "dem": None if hsrc is None else str(getattr(hsrc, "path", type(hsrc).__name__))}
    timings: dict[str, float] = {}
    fb.set_progress(2)
    opts["variance_components"] = variance_components
    sub_fb = fb.scaled(0, 50) if compare else fb
    if model == "rfm-affine":
        res = _run_rfm(blk, affine, sig, obs_point, obs_w, priors, hsrc, role, first, h0,
                       sigma_ref, robust, max_iter, sub_fb, timings, vce=variance_components)
    else:
        res = _run_egsm(blk, sig, obs_point, obs_w, priors, hsrc, role, first, h0, sigma_ref,
                        robust, max_iter, sub_fb, timings, sensors=sensors,
                        orbit_order=orbit_order, attitude_order=attitude_order,
                        ccd_segments=ccd_segments, pass_shared=pass_shared,
                        jitter_frequencies=jitter_frequencies,
                        max_attitude_order=max_attitude_order, vce=variance_components)
    sres, models, init_models, orders, problem, extra = res
    # -- check points: forward intersection with the adjusted models ---------------------------
    X = sres.X.copy()
    is_k = role == "check"
    if np.any(is_k):
        rows_k = np.flatnonzero(is_k[obs_point])
        X, rk = _intersect_rows(problem, sres.z, X, obs_point, rows_k)
        sres.residuals[rows_k] = rk
    lon, lat, h = ecef_to_geodetic(X[:, 0], X[:, 1], X[:, 2])
    lon, lat, h = np.asarray(lon), np.asarray(lat), np.asarray(h)
    d_enu = np.full((n_pts, 3), np.nan)
    has_pub = np.isfinite(pub[:, 0])
    if np.any(has_pub):
        xp, yp, zp = geodetic_to_ecef(pub[has_pub, 0], pub[has_pub, 1], pub[has_pub, 2])
        Xp = np.stack([np.ravel(xp), np.ravel(yp), np.ravel(zp)], axis=1)
        d_enu[has_pub] = np.einsum("nij,nj->ni", enu_frames(Xp), X[has_pub] - Xp)
    rays = np.bincount(obs_point, minlength=n_pts)
    cov = sres.point_cov
    points = PointTable(pids.astype(str), role.astype(str), lon, lat, h,
                        np.sqrt(np.abs(cov[:, 0, 0])), np.sqrt(np.abs(cov[:, 1, 1])),
                        np.sqrt(np.abs(cov[:, 2, 2])), rays, d_enu)
    rejected = sres.rejected & (obs_role != "check")
    residuals = Residuals(blk.obs_point, blk.obs_image, blk.obs_sample, blk.obs_line,
                          sres.residuals[:, 0], sres.residuals[:, 1], rejected,
                          obs_role.astype(str))
    used = ~rejected & (obs_role != "check")
    suspicious = {str(pids[k]): v for k, v in sorted(getattr(sres, "suspicious", {}).items(),
                                                       key=lambda kv: -kv[1])}
    if suspicious:
        worst = next(iter(suspicious))
        extra.setdefault("messages", []).append(
            "suspicious control point(s) (misfit / test threshold, kept in the adjustment): "
            + ", ".join(f"{p} {v:.1f}" for p, v in list(suspicious.items())[:20])
            + f"; check {worst} first (its coordinates and image measurements): a wrong "
            "control point also raises the misfit of its neighbours")
    timings["total"] = time.perf_counter() - t_start
    out = AdjustmentResult(
        model=model, models=models, points=points, residuals=residuals, sigma0=sres.sigma0,
        check_stats=st.check_table(d_enu[is_k]), control_stats=st.check_table(d_enu[is_c]),
        image_stats=st.image_residual_stats(blk.image_ids, blk.obs_image, sres.residuals, used),
        orders=orders, iterations=sres.iterations, converged=sres.converged,
        reason=sres.reason, redundancy=sres.redundancy, sensors=sensors, image_sizes=sizes,
        initial_models=init_models, jitter=extra.get("jitter", {}), drops=dict(blk.drops),
        messages=list(blk.messages) + extra.get("messages", []), history=sres.history,
        timings=timings, options=opts,
        variance_components=extra.get("variance_components", {}),
        jitter_scan=extra.get("jitter_scan", []), jitter_axes=extra.get("jitter_axes", []),
        ccd_nodes=extra.get("ccd_nodes", {}),
        suspicious_control=suspicious)
    if compare:
        other_model = "rfm-affine" if model == "egsm" else "egsm"
        try:
            out.other = adjust_block(
                blk, other_model, control=control, affine=affine, orbit_order=orbit_order,
                attitude_order=attitude_order, ccd_segments=ccd_segments,
                pass_shared=pass_shared, jitter_frequencies=jitter_frequencies, sigmas=sigmas,
                dem=dem, robust=robust, max_iter=max_iter,
                max_attitude_order=max_attitude_order, feedback=fb.scaled(50, 100),
                variance_components=variance_components)
        except ConvergenceError as exc:
            out.other = exc.partial
            out.messages.append(f"comparison model {other_model}: {exc}")
    fb.set_progress(100)
    if not sres.converged:
        raise ConvergenceError(f"block adjustment ({model}) did not converge: {sres.reason}.",
                               out)
    return out


def _intersect_rows(problem: Any, z: np.ndarray, X: np.ndarray, obs_point: np.ndarray,
                    rows: np.ndarray, n_iter: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Forward-intersect the points of observation ``rows`` with the models at ``z``; returns
    the updated points (all, ECEF m) and the residuals (px) of those rows."""
    sub = problem.subset(rows)
    pts, loc = np.unique(obs_point[rows], return_inverse=True)
    pos = np.full(obs_point.size, -1)
    pos[rows] = np.arange(rows.size)

    def plin(Xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Xf = X.copy()
        Xf[pts] = Xs
        r = np.zeros((rows.size, 2))
        Jx = np.zeros((rows.size, 2, 3))
        for li in sub.linearize(z, Xf, False):
            r[pos[li.obs]], Jx[pos[li.obs]] = li.r, li.Jx
        return r, Jx

    Xs = intersect_points(plin, X[pts], loc, n_iter=n_iter)
    X = X.copy()
    X[pts] = Xs
    r, _ = plin(Xs)
    return X, r


def _initial_points(lin_fn: Any, models: dict[str, Any], blk: Block, obs_point: np.ndarray,
                    first: np.ndarray, h0: float, obs_w: np.ndarray) -> np.ndarray:
    X0 = _localize_initial(models, blk.obs_image, blk.obs_sample, blk.obs_line, first, h0)
    bad = ~np.all(np.isfinite(X0), axis=1)
    if np.any(bad):
        raise InputError(f"{int(bad.sum())} point(s) could not be located from their first "
                         "observation (outside every model's domain).")

    def plin(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = np.zeros((obs_point.size, 2))
        Jx = np.zeros((obs_point.size, 2, 3))
        for li in lin_fn(X):
            r[li.obs], Jx[li.obs] = li.r, li.Jx
        return r, Jx

    # a first intersection only (the adjustment refines the points): 1 cm is plenty
    return intersect_points(plin, X0, obs_point, tol=1e-2)


def _run_rfm(blk, affine, sig, obs_point, obs_w, priors, hsrc, role, first, h0, sigma_ref,
             robust, max_iter, fb, timings, vce=None):
    from .rfm_affine import RfmAffineProblem, RpcAffineModel

    rpcs = {}
    sizes = {}
    for im in blk.images:
        if im.rpc is None:
            raise InputError(f"image {im.image_id}: the RFM affine model needs its RPC.")
        w, h = im.size()
        if w is None or h is None:
            w, h = im.rpc.raster_size()
        rpcs[im.image_id] = im.rpc
        sizes[im.image_id] = (int(w), int(h))
    prob = RfmAffineProblem(rpcs, sizes, blk.obs_image, obs_point, affine=affine, sigmas=sig)
    prob.bind_obs(blk.obs_sample, blk.obs_line)
    prob.set_weights(sigma_ref)
    t = time.perf_counter()
    init = {iid: RpcAffineModel(iid, rpcs[iid], (0.0,) * 6, *sizes[iid]) for iid in rpcs}
    z0 = np.zeros(prob.n_par)
    X0 = _initial_points(lambda X: prob.linearize(z0, X, False), init, blk, obs_point, first, h0,
                         obs_w)
    timings["initial_points"] = time.perf_counter() - t
    t = time.perf_counter()
    dem_w = (sigma_ref / sig["dem_m"]) ** 2 if hsrc is not None else 0.0
    ids = list(rpcs)
    if vce is None:
        vce = len(ids) >= 2
    idx = {iid: k for k, iid in enumerate(ids)}
    vg = np.array([idx.get(i, -1) for i in blk.obs_image]) if vce else None
    sres = solve(prob, X0, obs_point, obs_w, priors, dem=hsrc, dem_weight=dem_w,
                 tie_mask=role == "tie", **_robust_kw(robust), max_iter=max_iter,
                 feedback=fb.scaled(
                     5, 95), raise_on_failure=False, vce_groups=vg,
                 vce_local_params=np.full(len(ids), float(prob.n_loc)) if vce else None)
    timings["solve"] = time.perf_counter() - t
    orders = {iid: {"affine_parameters": prob.n_loc} for iid in rpcs}
    return sres, prob.models(sres.z), init, orders, prob, {
        "variance_components": _vce_table(sres, ids)}


def _nodes_for(ccd: Any, sname: str, cam: Any) -> list[float] | None:
    spec = ccd.get(sname, "auto") if isinstance(ccd, dict) else ccd
    if spec == "auto" or spec is None:
        return None
    if spec in ("none", 0):
        return []
    if isinstance(spec, int):
        if spec < 1:
            raise InputError(f"ccd_segments for {sname}: {spec} must be >= 1.")
        return [cam.width * k / spec for k in range(1, spec)]
    nodes = sorted(float(v) for v in spec)
    if any(not (0 < v < cam.width) for v in nodes):
        raise InputError(f"ccd_segments for {sname}: nodes must lie inside (0, {cam.width}).")
    return nodes


def _run_egsm(blk, sig, obs_point, obs_w, priors, hsrc, role, first, h0, sigma_ref, robust,
              max_iter, fb, timings, *, sensors, orbit_order, attitude_order, ccd_segments,
              pass_shared, jitter_frequencies, max_attitude_order, vce=None):
    from . import ccd as ccdmod
    from . import jitter as jt

    t = time.perf_counter()
    models = egsm_models(blk)
    timings["models"] = time.perf_counter() - t
    ids = list(models)
    messages: list[str] = []
    # -- pass-shared jitter: which passes, which frequencies ------------------------------------
    if pass_shared in (True, "auto"):
        models, msgs = jt.assign_pass_times(models)
        messages.extend(msgs)
    groups = jt.pass_groups(models)
    if pass_shared is True and not groups:
        raise InputError("pass_shared=True needs images of one pass sharing a line-time axis "
                         "(EGSM t0/dt and pass_id); none found.")
    use_jit = pass_shared in (True, "auto") and bool(groups)
    given: JitterSpec | None = None
    if use_jit and jitter_frequencies is not None:
        fr = jitter_frequencies if isinstance(jitter_frequencies, dict) else {
            g: list(jitter_frequencies) for g in groups}
        given = JitterSpec({g: [float(f) for f in fr.get(g, [])] for g in groups if fr.get(g)})
        use_jit = bool(given.frequencies)
    # -- orders: the paper's per-image model (position 1, attitude 2 raised by 2) or, with the
    # pass-shared jitter, constant per-image offsets (raised by 1 while residuals ask for it)
    step = 1 if use_jit else 2
    po = {i: int((0 if use_jit else 1) if orbit_order is None else orbit_order) for i in ids}
    adaptive = attitude_order is None
    # per image and axis (roll, pitch, yaw): the problem carries the largest order, the
    # coefficients above an axis's own order are held at zero (see build)
    ax: dict[str, list[int]] = {}
    for i in ids:
        spec = attitude_order.get(i, 2) if isinstance(attitude_order, dict) else (
            (0 if use_jit else 2) if attitude_order is None else attitude_order)
        if isinstance(spec, (int, np.integer)):
            ax[i] = [int(spec)] * 3
        elif len(spec) == 3 and all(int(v) >= 0 for v in spec):
            ax[i] = [int(v) for v in spec]
        else:
            raise InputError(f"attitude_order for {i}: {spec!r}; give an order >= 0 or "
                             "(roll, pitch, yaw) orders.")
    # -- CCD segments ---------------------------------------------------------------------------
    ccd_nodes: dict[str, list[float]] = {}
    ap_off: set[str] = set()
    detect: list[str] = []
    for sname in sorted(set(sensors.values())):
        cam = next(models[i].camera for i in ids if sensors[i] == sname)
        spec = ccd_segments.get(sname, "auto") if isinstance(ccd_segments, dict) else \
            ccd_segments
        nodes = _nodes_for(ccd_segments, sname, cam)
        if nodes is not None:
            ccd_nodes[sname] = nodes
            if spec in ("none", 0):
                ap_off.add(sname)
        elif spec in ("auto", None) and len(cam.segments) == 1:
            detect.append(sname)
    dem_w = (sigma_ref / sig["dem_m"]) ** 2 if hsrc is not None else 0.0
    img_index = {iid: k for k, iid in enumerate(ids)}
    obs_img_idx = np.array([img_index.get(i, -1) for i in blk.obs_image])
    if vce is None:
        vce = len(ids) >= 2
    tie = role == "tie"

    # problems of one layout (orders, CCD nodes) differ only in the jitter block: made once,
    # then copied with another jitter spec (EgsmProblem.with_jitter; the search builds many)
    templates: dict[Any, EgsmProblem] = {}

    def build(jspec: JitterSpec | None) -> EgsmProblem:
        att = {i: max(ax[i]) for i in ids}
        key = (tuple(po[i] for i in ids), tuple(att[i] for i in ids),
               tuple((k, tuple(v)) for k, v in sorted(ccd_nodes.items())))
        if key not in templates:
            t0 = EgsmProblem(models, blk.obs_image, blk.obs_sample, blk.obs_line, sensors,
                             pos_order=po, att_order=att, ccd_nodes=ccd_nodes, sigmas=sig)
            t0.bind(obs_point)
            t0.set_weights(sigma_ref)
            templates.clear()  # (an earlier layout is not needed again)
            templates[key] = t0
        p = templates[key].with_jitter(jspec)
        # parameters held at zero (FixedParameters): attitude coefficients above an axis's own
        # order (per-axis orders), the additional parameters of sensors without them
        free = np.ones(p.n_par, bool)
        for iid in ids:
            im = p.imgs[iid]
            for a in range(3):
                for k in range(ax[iid][a] + 1, im.att_order + 1):
                    free[im.off_att + 3 * k + a] = False
        for sname in ap_off:
            k0 = p.off_ap[sname]
            free[k0:k0 + len(p.cameras[sname].segments) * 2 * (p.ap_order + 1)] = False
        # pass-shared jitter terms on axes their frequency does not act on (jt.select_axes)
        for g, terms in p.jitter.dropped.items():
            for j, a in terms:
                for sc in (0, 1):
                    free[p.off_jit[g] + p.jitter.term_index(j, sc, a)] = False
        p.free = free  # type: ignore[attr-defined]
        return p

    n_it = [0]

    def run(p: EgsmProblem, X_: np.ndarray, prev: tuple[EgsmProblem, Any] | None = None,
            iters: int = max_iter, use_vce: bool = False, fbk: Any = None,
            **kw: Any) -> Any:
        p.set_reference_points(X_)
        z0 = rej0 = None
        if prev is not None:
            z0 = p.transfer(prev[1].z, prev[0])
            rej0 = prev[1].rejected & np.all(np.isfinite(prev[1].residuals), axis=1)
        vg = obs_img_idx if use_vce else None
        t_s = time.perf_counter()
        fp = FixedParameters(p, p.free)
        own = p.own_parameters(p.free) if use_vce else None
        r = solve(fp, X_, obs_point, obs_w, priors, dem=hsrc, dem_weight=dem_w, tie_mask=tie,
                  max_iter=iters, z0=None if z0 is None else fp.reduce(z0), rejected0=rej0,
                  feedback=fbk, raise_on_failure=False, vce_groups=vg, vce_local_params=own,
                  **{**_robust_kw(robust), **kw})
        r.z = fp.expand(r.z)
        n_it[0] += r.iterations
        timings["solve"] = timings.get("solve", 0.0) + time.perf_counter() - t_s
        return r

    t = time.perf_counter()
    prob = build(given)
    z0 = np.zeros(prob.n_par)
    X = _initial_points(lambda X_: prob.linearize(z0, X_, False), models, blk, obs_point, first,
                        h0, obs_w)
    timings["initial_points"] = time.perf_counter() - t
    t = time.perf_counter()
    searching = use_jit and given is None
    first_is_final = not (detect or searching or adaptive)
    # (with adaptive orders alone the first solve only gives the residual pattern of the
    # first order round: a few iterations, like the later rounds)
    sres = run(prob, X, use_vce=bool(vce) and first_is_final, fbk=fb.scaled(5, 40),
               iters=min(6, max_iter) if adaptive and not (searching or detect) else max_iter)
    # -- jitter frequencies by the adjustment cost ----------------------------------------------
    t = time.perf_counter()
    jspec = given
    jit_table: list[dict[str, float]] = []
    axis_table: list[dict[str, Any]] = []
    if use_jit and given is None:
        state = {"prob": prob, "sres": sres}
        span = max(float(np.ptp(np.concatenate([models[i].line_time(
            np.array([0.0, models[i].height])) for i in grp]))) for grp in groups.values())

        def spec_of(freqs: list[float]) -> JitterSpec:
            return JitterSpec({g: list(freqs) for g in groups})

        def current() -> list[float]:  # the frequencies of the current solution
            return list(state["prob"].jitter.frequencies.get(next(iter(groups)), []))

        def cost_of(freqs: list[float]) -> float:
            fb.check_cancel()
            p = build(spec_of(freqs))
            r = run(p, state["sres"].X, (state["prob"], state["sres"]), iters=1, robust=False,
                    predict_only=True)
            return float(r.cost)

        def spectrum_of(freqs: list[float], grid: np.ndarray) -> np.ndarray:
            if freqs and current() != list(freqs):
                p = build(spec_of(freqs))
                r = run(p, state["sres"].X, (state["prob"], state["sres"]))
                state.update(prob=p, sres=r)
            return jt.residual_spectrum(state["sres"], blk, models, groups, grid)

        # fringe spacing: 1 / (largest time between image centres of a pass)
        gaps = [float(np.ptp([models[i].line_time(np.array([0.5 * models[i].height]))[0]
                              for i in grp])) for grp in groups.values()]
        fringe = 1.0 / max(max(gaps), 1e-3)
        freqs, msgs, jit_table = jt.search_frequencies(
            cost_of, spectrum_of, span, float(sres.cost), float(sres.sigma0), fringe_hz=fringe)
        messages.extend(msgs)
        if freqs:
            jspec = spec_of(freqs)
            if current() == freqs:
                prob, sres = state["prob"], state["sres"]
        else:
            use_jit = False
            messages.append("pass-shared jitter: no significant frequency found")
    # -- the axes each frequency acts on -------------------------------------------------------
    if use_jit and jspec is not None:
        fb.check_cancel()
        if prob.jitter.frequencies != jspec.frequencies or prob.jitter.dropped:
            p = build(jspec)
            sres = run(p, sres.X, (prob, sres))
            prob = p
        base_prob, base_res = prob, sres

        def cost_spec(spec: JitterSpec) -> float:
            fb.check_cancel()
            r = run(build(spec), base_res.X, (base_prob, base_res), iters=1, robust=False,
                    predict_only=True)
            return float(r.cost)

        jspec, msgs, axis_table = jt.select_axes(cost_spec, jspec, float(sres.sigma0))
        messages.extend(msgs)
        if jspec.dropped and any(jspec.dropped.values()):
            first_is_final = False  # re-solved with the kept terms below
    timings["jitter_search"] = time.perf_counter() - t
    # -- adaptive orders and the final (variance-component) solve --------------------------------
    t = time.perf_counter()
    rounds = 6 if adaptive else 1
    for rnd in range(rounds):
        fb.check_cancel()
        # an order round only needs the residual pattern: a few warm-started iterations;
        # the round that raises nothing is then solved to convergence (below)
        short = adaptive and rnd < rounds - 1
        if not first_is_final:
            p = build(jspec if use_jit else None)
            sres = run(p, sres.X, (prob, sres), use_vce=bool(vce),
                       iters=min(4, max_iter) if short else max_iter,
                       fbk=fb.scaled(40 + 55 * rnd / rounds, 40 + 55 * (rnd + 1) / rounds))
            prob = p
        first_is_final = False
        if not adaptive or rnd == rounds - 1:  # no raise without a solve with the new orders
            break
        raised = []
        used = ~sres.rejected
        for iid in ids:
            m = (blk.obs_image == iid) & used
            idx = st.axis_systematic_index(
                blk.obs_line[m], blk.obs_sample[m], sres.residuals[m],
                float(models[iid].height), float(models[iid].width), sres.sigma0)
            up = [a for a in range(3) if idx[a] > 1.5 and ax[iid][a] < max_attitude_order]
            for a in up:
                ax[iid][a] = min(ax[iid][a] + step, max_attitude_order)
            if up:
                raised.append(f"{iid}->{'/'.join(map(str, ax[iid]))} (chi2/dof "
                              + "/".join(f"{v:.1f}" for v in idx) + ")")
        if not raised:
            if not sres.converged:
                sres = run(prob, sres.X, (prob, sres), use_vce=bool(vce))
            break
        messages.append("attitude orders (roll/pitch/yaw) raised: " + ", ".join(raised))
    timings["orders"] = time.perf_counter() - t
    # -- CCD joints from the residuals (single-segment cameras, e.g. recovered from RPCs) ------
    t = time.perf_counter()
    pending = list(detect)
    for _round in range(8):
        if not pending:
            break
        fb.check_cancel()
        used = ~sres.rejected
        added = []
        for sname in list(pending):
            cam = prob.cameras[sname]
            m = used & np.isin(blk.obs_image, [i for i in ids if sensors[i] == sname])
            _, stats = ccdmod.detect_joints(blk.obs_sample[m], sres.residuals[m],
                                            float(cam.width), threshold=20.0)
            old = ccd_nodes.get(sname, [])
            new = [(j, c) for j, c in stats if all(abs(j - o) > 1.0 for o in old)]
            if not new:
                pending.remove(sname)
                continue
            j, c = max(new, key=lambda jc: jc[1])
            nodes = sorted(old + [j])
            added.append(f"{sname} {j:.0f} px (chi2 {c:.0f})")
            n_chips, conf = ccdmod.complete_layout(blk.obs_sample[m], sres.residuals[m], nodes,
                                                   float(cam.width))
            added.extend(f"{sname} {jc[0]:.0f} px (equal {n_chips}-chip layout, chi2 "
                         f"{jc[1]:.0f})" for jc in conf)
            ccd_nodes[sname] = sorted(nodes + [jc[0] for jc in conf])
        if not added:
            break
        messages.append("CCD joint(s) detected from the residuals: " + ", ".join(added))
        p2 = build(jspec if use_jit else None)
        sres = run(p2, sres.X, (prob, sres), use_vce=bool(vce))
        prob = p2
    for sname in detect:
        if sname not in ccd_nodes:
            messages.append(f"CCD segments of {sname}: no joint found in the residuals")
    timings["ccd_detection"] = time.perf_counter() - t
    sres.iterations = n_it[0]
    orders = {i: {"position_order": po[i], "attitude_order": max(ax[i]),
                  "attitude_orders_rpy": list(ax[i]),
                  "ccd_segments": len(prob.cameras[sensors[i]].segments)} for i in ids}
    extra: dict[str, Any] = {"messages": messages}
    if use_jit and jspec is not None:
        extra["jitter"] = jt.describe(prob, sres.z)
    extra["jitter_scan"] = jit_table
    extra["jitter_axes"] = axis_table
    extra["variance_components"] = _vce_table(sres, ids)
    extra["ccd_nodes"] = {s: list(v) for s, v in ccd_nodes.items()}
    return sres, prob.adjusted_models(sres.z), models, orders, prob, extra


#: Huber threshold (robust sigmas) of ``robust="huber"``.
HUBER_K = 2.0


def _robust_kw(robust: bool | str) -> dict[str, Any]:
    """Solver options of the ``robust`` choice of :func:`adjust_block`."""
    if robust in (True, "reject"):
        return {"robust": True, "huber_k": None}
    if robust == "huber":
        return {"robust": True, "huber_k": HUBER_K}
    if robust in (False, "none"):
        return {"robust": False, "huber_k": None}
    raise InputError(f"adjust_block: robust {robust!r}; choose True/'reject', 'huber' or False.")


def _vce_table(sres: Any, ids: list[str]) -> dict[str, dict[str, float]]:
    """Per image: weight factor and a posteriori sigma (px) of the variance components."""
    if sres.weight_factors is None:
        return {}
    return {iid: {"weight_factor": float(sres.weight_factors[k]),
                  "sigma_px": float(sres.group_sigma[k]) if sres.group_sigma is not None
                  else math.nan} for k, iid in enumerate(ids)}


def residuals_csv(res: AdjustmentResult) -> str:
    """``residuals.csv`` text: point_id,image_id,role,sample,line,res_sample_px,res_line_px,
    rejected."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["point_id", "image_id", "role", "sample", "line", "res_sample_px",
                "res_line_px", "rejected"])
    r = res.residuals
    for row in zip(r.point_id, r.image_id, r.role, np.round(r.sample, 4), np.round(r.line, 4),
                   np.round(r.sample_res, 5), np.round(r.line_res, 5),
                   r.rejected.astype(int), strict=True):
        w.writerow(row)
    return buf.getvalue()


def points_csv(res: AdjustmentResult) -> str:
    """``points.csv`` text of the adjusted points (ids, role, lon, lat, h, ENU sigmas, n_rays,
    differences to the published coordinates for control/check points)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["point_id", "role", "lon", "lat", "height", "sigma_e_m", "sigma_n_m",
                "sigma_u_m", "n_rays", "d_e_m", "d_n_m", "d_u_m"])
    p = res.points

    def f(v: float, k: int) -> str:
        return "" if not math.isfinite(v) else f"{v:.{k}f}"

    for k in range(len(p)):
        w.writerow([p.point_id[k], p.role[k], f(p.lon[k], 10), f(p.lat[k], 10), f(p.h[k], 4),
                    f(p.sigma_e[k], 4), f(p.sigma_n[k], 4), f(p.sigma_u[k], 4), p.n_rays[k],
                    f(p.d_enu[k, 0], 4), f(p.d_enu[k, 1], 4), f(p.d_enu[k, 2], 4)])
    return buf.getvalue()


def write_text(path: str, text: str) -> str:
    """Atomic text write; returns the path."""
    atomic_write_text(path, text)
    return path
