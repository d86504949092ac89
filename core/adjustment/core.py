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
from . import stats as st
from .block import Block, read_block
from .selfcal import DEFAULT_SIGMAS, EgsmProblem, JitterSpec
from .solver import PointPriors, enu_frames, intersect_points, solve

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
              layers: bool = True) -> dict[str, str]:
        """Write models, ``residuals.csv``, ``points.csv`` (+ GeoPackage layers), report."""
        from .report import write_outputs

        return write_outputs(self, os.fspath(out_dir), report=report, layers=layers)


# ------------------------------------------------------------------------------------------------
def _as_block(block: Any) -> Block:
    if isinstance(block, Block):
        return block
    if isinstance(block, (str, os.PathLike)):
        return read_block(block)
    if hasattr(block, "nominal_model") and hasattr(block, "observations"):
        return Block.from_simulated(block)
    raise InputError(f"adjust_block: block must be a folder, a Block or a SimulatedBlock, got "
                     f"{type(block).__name__}.")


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


def _egsm_models(blk: Block) -> dict[str, Any]:
    out = {}
    for im in blk.images:
        if im.model is not None and hasattr(im.model, "attitude_correction"):
            out[im.image_id] = im.model
            continue
        if im.rpc is None:
            raise InputError(f"image {im.image_id}: no RPC and no EGSM model.")
        try:
            from ..egsm.recover import recover_egsm  # type: ignore[import-not-found]
        except ImportError as exc:
            raise InputError(
                f"image {im.image_id}: the EGSM must be recovered from its RPC, but "
                "egsm.core.egsm.recover is not available in this version; give "
                "<image_id>_egsm.json models in the block folder.") from exc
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
    attitude_order: int | dict[str, int] | None = None,
    ccd_segments: int | list[float] | dict[str, Any] | str = "auto",
    pass_shared: bool | str = "auto",
    jitter_frequencies: dict[str, list[float]] | list[float] | None = None,
    sigmas: dict[str, float] | None = None,
    dem: Any = None,
    robust: bool = True,
    max_iter: int = 30,
    max_attitude_order: int = 12,
    feedback: Feedback | None = None,
) -> AdjustmentResult:
    """Adjust a block with the EGSM self-calibration or the RFM affine model.

    Args:
        block: block folder (exchange format), :class:`~.block.Block` or SimulatedBlock.
        model: "egsm" (seed Section V) or "rfm-affine" (Grodecki & Dial).
        control: ids of the points used as GCPs (the other ``points.csv`` points are check
            points); default: every point with role "control".
        affine: "full" (6 parameters per image) or "shift" (2) for "rfm-affine".
        orbit_order: Chebyshev order of the position offsets (default 1).
        attitude_order: order of the attitude deflections: an int or per-image dict (fixed), or
            None (adaptive: start at 2, raised by 2 per image while its residuals along the
            line show systematic error, up to ``max_attitude_order``; with the pass-shared
            jitter model the per-image order stays at 2).
        ccd_segments: CCD segments of each sensor's additional parameters: "auto" (the EGSM
            camera's segments), a count (equal segments), interior node positions (px), or a
            dict sensor -> count/nodes; 0 or "none" = no additional parameters.
        pass_shared: pass-shared jitter (:mod:`.jitter`): True, False or "auto" (on when the
            images of a pass share a line-time axis and frequencies are given or found).
        jitter_frequencies: Hz, a list (every pass) or a dict pass id -> list; None = search.
        sigmas: overrides of :data:`.selfcal.DEFAULT_SIGMAS` (position_m 20, attitude_deg 0.01,
            ap_px 1, coupling_m 2, gcp_xy_m 2, gcp_h_m 1, dem_m 5, jitter_rad 2e-5,
            affine_shift_px 100, affine_linear_px 10). ``points.csv`` sigmas win for GCPs.
        dem: height source / DEM path (WGS84 ellipsoidal) constraining tie-point heights (the
            block's ``dem.tif`` with ``dem=True``), or None.
        robust: reject gross observation errors (reported in ``residuals.rejected``).
        max_iter: Gauss-Newton iterations per solve.
        feedback: progress / cancel.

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
    if affine not in ("full", "shift"):
        raise InputError(f"adjust_block: affine {affine!r}; choose full or shift.")
    sig = {**DEFAULT_SIGMAS, **(sigmas or {})}
    unknown = sorted(set(sigmas or {}) - set(DEFAULT_SIGMAS))
    if unknown:
        raise InputError(f"adjust_block: unknown sigma(s) {unknown}; known: "
                         f"{sorted(DEFAULT_SIGMAS)}.")
    blk = _as_block(block).validated()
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
    if model == "rfm-affine":
        res = _run_rfm(blk, affine, sig, obs_point, obs_w, priors, hsrc, role, first, h0,
                       sigma_ref, robust, max_iter, fb, timings)
    else:
        res = _run_egsm(blk, sig, obs_point, obs_w, priors, hsrc, role, first, h0, sigma_ref,
                        robust, max_iter, fb, timings, sensors=sensors, orbit_order=orbit_order,
                        attitude_order=attitude_order, ccd_segments=ccd_segments,
                        pass_shared=pass_shared, jitter_frequencies=jitter_frequencies,
                        max_attitude_order=max_attitude_order)
    sres, models, init_models, orders, problem_lin, extra = res
    # -- check points: forward intersection with the adjusted models ---------------------------
    X = sres.X.copy()
    is_k = role == "check"
    if np.any(is_k):
        rows_k = is_k[obs_point]

        def plin(Xc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            r = np.zeros((obs_point.size, 2))
            Jx = np.zeros((obs_point.size, 2, 3))
            for li in problem_lin(sres.z, Xc):
                r[li.obs], Jx[li.obs] = li.r, li.Jx
            r[~rows_k] = 0.0
            Jx[~rows_k] = 0.0
            return r, Jx

        X = intersect_points(plin, X, obs_point)
        rk = np.zeros((obs_point.size, 2))
        for li in problem_lin(sres.z, X):
            rk[li.obs] = li.r
        sres.residuals[rows_k] = rk[rows_k]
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
    timings["total"] = time.perf_counter() - t_start
    out = AdjustmentResult(
        model=model, models=models, points=points, residuals=residuals, sigma0=sres.sigma0,
        check_stats=st.check_table(d_enu[is_k]), control_stats=st.check_table(d_enu[is_c]),
        image_stats=st.image_residual_stats(blk.image_ids, blk.obs_image, sres.residuals, used),
        orders=orders, iterations=sres.iterations, converged=sres.converged,
        reason=sres.reason, redundancy=sres.redundancy, sensors=sensors, image_sizes=sizes,
        initial_models=init_models, jitter=extra.get("jitter", {}), drops=dict(blk.drops),
        messages=list(blk.messages) + extra.get("messages", []), history=sres.history,
        timings=timings, options=opts)
    fb.set_progress(100)
    if not sres.converged:
        raise ConvergenceError(f"block adjustment ({model}) did not converge: {sres.reason}.",
                               out)
    return out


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

    return intersect_points(plin, X0, obs_point)


def _run_rfm(blk, affine, sig, obs_point, obs_w, priors, hsrc, role, first, h0, sigma_ref,
             robust, max_iter, fb, timings):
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
    X0 = _initial_points(lambda X: prob.linearize(z0, X), init, blk, obs_point, first, h0,
                         obs_w)
    timings["initial_points"] = time.perf_counter() - t
    t = time.perf_counter()
    dem_w = (sigma_ref / sig["dem_m"]) ** 2 if hsrc is not None else 0.0
    sres = solve(prob, X0, obs_point, obs_w, priors, dem=hsrc, dem_weight=dem_w,
                 tie_mask=role == "tie", robust=robust, max_iter=max_iter, feedback=fb.scaled(
                     5, 95), raise_on_failure=False)
    timings["solve"] = time.perf_counter() - t
    orders = {iid: {"affine_parameters": prob.n_loc} for iid in rpcs}
    return sres, prob.models(sres.z), init, orders, prob.linearize, {}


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
              pass_shared, jitter_frequencies, max_attitude_order):
    from . import jitter as jt

    t = time.perf_counter()
    models = _egsm_models(blk)
    timings["models"] = time.perf_counter() - t
    ids = list(models)
    ccd_nodes: dict[str, list[float]] = {}
    ap_off: set[str] = set()
    for sname in sorted(set(sensors.values())):
        cam = next(models[i].camera for i in ids if sensors[i] == sname)
        nodes = _nodes_for(ccd_segments, sname, cam)
        if nodes is not None:
            ccd_nodes[sname] = nodes
            spec = ccd_segments.get(sname) if isinstance(ccd_segments, dict) else ccd_segments
            if spec in ("none", 0):
                ap_off.add(sname)
    po = {i: int(1 if orbit_order is None else orbit_order) for i in ids}
    adaptive = attitude_order is None
    if isinstance(attitude_order, dict):
        ao = {i: int(attitude_order.get(i, 2)) for i in ids}
    else:
        ao = {i: int(2 if attitude_order is None else attitude_order) for i in ids}
    dem_w = (sigma_ref / sig["dem_m"]) ** 2 if hsrc is not None else 0.0
    messages: list[str] = []

    def build(ao_: dict[str, int], jspec: JitterSpec | None) -> EgsmProblem:
        p = EgsmProblem(models, blk.obs_image, blk.obs_sample, blk.obs_line, sensors,
                        pos_order=po, att_order=ao_, ccd_nodes=ccd_nodes, sigmas=sig,
                        jitter=jspec)
        p.bind(obs_point)
        p.set_weights(sigma_ref)
        if ap_off:
            for sname in ap_off:  # no AP: pin them with a very strong prior
                k0 = p.off_ap[sname]
                n_ap = len(p.cameras[sname].segments) * 2 * (p.ap_order + 1)
                p.prior_w[k0:k0 + n_ap] = 1e12
        return p

    # pass-shared jitter: which passes, which frequencies
    jspec = None
    use_jit = False
    groups = jt.pass_groups(models)
    if pass_shared in (True, "auto") and groups:
        if jitter_frequencies is not None:
            fr = jitter_frequencies if isinstance(jitter_frequencies, dict) else {
                g: list(jitter_frequencies) for g in groups}
            jspec = JitterSpec({g: [float(f) for f in fr.get(g, [])] for g in groups
                                if fr.get(g)})
            use_jit = bool(jspec.frequencies)
        else:
            use_jit = True  # frequencies searched below
    elif pass_shared is True and not groups:
        raise InputError("pass_shared=True needs images of one pass sharing a line-time axis "
                         "(EGSM t0/dt and pass_id); none found.")
    t = time.perf_counter()
    prob = build(ao, None)
    z0 = np.zeros(prob.n_par)
    X = _initial_points(lambda X_: prob.linearize(z0, X_), models, blk, obs_point, first, h0,
                        obs_w)
    timings["initial_points"] = time.perf_counter() - t
    t = time.perf_counter()
    sres = None
    total_it = 0
    if use_jit and jspec is None:
        prob.set_reference_points(X)
        sres = solve(prob, X, obs_point, obs_w, priors, dem=hsrc, dem_weight=dem_w,
                     tie_mask=role == "tie", robust=robust, max_iter=max_iter,
                     raise_on_failure=False)
        total_it += sres.iterations
        X = sres.X
        found = jt.find_frequencies(prob, sres, obs_point, groups, blk, models)
        messages.extend(found.pop("_messages", []))
        jspec = JitterSpec({g: f for g, f in found.items() if f})
        use_jit = bool(jspec.frequencies)
        if not use_jit:
            messages.append("pass-shared jitter: no significant frequency found")
    if use_jit:
        adaptive = False
    rounds = 6 if adaptive else 1
    for rnd in range(rounds):
        fb.check_cancel()
        prob = build(ao, jspec if use_jit else None)
        prob.set_reference_points(X)
        sres = solve(prob, X, obs_point, obs_w, priors, dem=hsrc, dem_weight=dem_w,
                     tie_mask=role == "tie", robust=robust, max_iter=max_iter,
                     feedback=fb.scaled(5 + 85 * rnd / rounds, 5 + 85 * (rnd + 1) / rounds),
                     raise_on_failure=False)
        total_it += sres.iterations
        X = sres.X
        if not adaptive:
            break
        raised = []
        used = ~sres.rejected
        for iid in ids:
            m = (blk.obs_image == iid) & used
            idx = st.systematic_index(blk.obs_line[m], sres.residuals[m], 0.0,
                                      float(models[iid].height), sres.sigma0)
            if idx > 1.5 and ao[iid] < max_attitude_order:
                ao[iid] = min(ao[iid] + 2, max_attitude_order)
                raised.append(f"{iid}->{ao[iid]} (chi2/dof {idx:.1f})")
        if not raised:
            break
        messages.append(f"attitude orders raised: {', '.join(raised)}")
    timings["solve"] = time.perf_counter() - t
    assert sres is not None
    sres.iterations = total_it
    orders = {i: {"position_order": po[i], "attitude_order": ao[i],
                  "ccd_segments": len(prob.cameras[sensors[i]].segments)} for i in ids}
    extra: dict[str, Any] = {"messages": messages}
    if use_jit and jspec is not None:
        extra["jitter"] = jt.describe(prob, sres.z)
    return sres, prob.adjusted_models(sres.z), models, orders, prob.linearize, extra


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
