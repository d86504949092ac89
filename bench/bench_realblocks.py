"""Block adjustment on REAL tie-point blocks: WorldView-3 (Sat-NeRF / DFC2019 JAX_068) and SkySat
(sat-bundleadjust AOIs), all tie points, from ``../shared/data/rpc`` (read-only).

Per block: the raw vendor RPCs (tie points triangulated with them; for JAX also the published
points projected by them), the published reference adjustment (JAX: ``rpcs_ba_v2`` RPCs with
their ``pts3d.npy``), the RFM affine adjustment (full and shift-only; robust and not) and, where
the RPCs are push-broom (WV3), the EGSM self-calibration (EGSM recovered from each crop RPC,
which keeps the full scene's polynomial). Figures: median / RMS / p90 of the tie-point
reprojection residual norm (px; "all" = every observation incl. the rejected ones, "inl" =
inliers), a posteriori sigma0 (px), rejected observations, time. Held-out: 10% of the tie
points left out of the adjustment, each left-out point (>= 3 views) triangulated from all but
one of its images and reprojected into that one, each image in turn, dropping (and counting)
the evaluations whose remaining rays converge by < 2 deg (consecutive frames of one SkySat
pass); seeds 0..4: the figures of seed 0 and the mean of the medians; the raw and the reference
RPCs evaluated on the same evaluations (the reference adjustment saw the points: optimistic).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from egsm.core.adjustment import adjust_block
from egsm.core.adjustment.realdata import (
    error_stats,
    held_out_evaluation,
    read_sat_bundleadjust_block,
    read_satnerf_block,
    read_satnerf_reference,
    tie_residuals,
)
from egsm.core.errors import ConvergenceError, InputError

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rpc"
JAX = DATA / "worldview3" / "dfc2019_jax068_satnerf"
SKY = DATA / "skysat" / "sat_bundleadjust"
SKY_AOIS = ("miami_university", "richards_bay", "san_luis_obispo_mountains")
SEEDS = (0, 1, 2, 3, 4)


def _adjust(blk, model: str, **kw):
    t = time.perf_counter()
    try:
        res = adjust_block(blk, model, **kw)
    except ConvergenceError as exc:
        res = exc.partial
    dt = time.perf_counter() - t
    r = res.residuals
    e = np.hypot(r.sample_res, r.line_res)
    return res, dt, error_stats(e), error_stats(e[~r.rejected])


def _row(name: str, st_all, st_inl=None, sigma0=None, rej=None, it=None, dt=None,
         note: str = "") -> str:
    def f(v, k=3):
        return "" if v is None else f"{v:.{k}f}"

    return (f"| {name} | {f(st_all.median)} | {f(st_all.rms)} | {f(st_all.p90)} | "
            f"{f(None if st_inl is None else st_inl.median)} | {f(sigma0)} | "
            f"{'' if rej is None else rej} | {'' if it is None else it} | {f(dt, 1)} | {note} |")


HEAD = ["| model | median all (px) | RMS all | p90 all | median inl | sigma0 (px) | rejected | "
        "iter | time (s) | note |", "|---|---|---|---|---|---|---|---|---|---|"]
HO_HEAD = ["| held-out (10%, >= 3 views) | evaluated pts / errors (weak geometry dropped) | "
           "median (seed 0) | RMS | p90 | median, mean of 5 seeds | raw RPC median | "
           "reference median |", "|---|---|---|---|---|---|---|---|"]


def _held_out_rows(blk, model: str, compare: dict, label: str = "", **kw) -> str:
    meds, raw_meds, ref_meds = [], [], []
    first = None
    t = time.perf_counter()
    for s in SEEDS:
        ho = held_out_evaluation(blk, fraction=0.1, seed=s, model=model, compare=compare, **kw)
        first = first or ho
        meds.append(ho.stats.median)
        raw_meds.append(ho.baseline["raw RPC"].median)
        if "reference" in ho.baseline:
            ref_meds.append(ho.baseline["reference"].median)
    dt = time.perf_counter() - t
    ref = (f"{first.baseline['reference'].median:.3f} (mean {np.mean(ref_meds):.3f})"
           if ref_meds else "")
    return (f"| {model}{label} ({dt:.0f} s for 5 seeds) | {first.n_evaluated_points} / "
            f"{first.stats.n} ({first.n_weak_geometry}) | {first.stats.median:.3f} | "
            f"{first.stats.rms:.3f} | {first.stats.p90:.3f} | "
            f"{np.mean(meds):.3f} (+- {np.std(meds):.3f}) | "
            f"{first.baseline['raw RPC'].median:.3f} (mean {np.mean(raw_meds):.3f}) | {ref} |")


def _jax() -> list[str]:
    out = [f"### WorldView-3 JAX_068 (Sat-NeRF / DFC2019), `{JAX.relative_to(DATA)}`", ""]
    blk = read_satnerf_block(JAX)
    ref = read_satnerf_reference(JAX)
    raw = {im.image_id: im.rpc for im in blk.images}
    n_pts = np.unique(blk.obs_point).size
    cnt = np.bincount(np.unique(blk.obs_point, return_counts=True)[1])
    out += [f"{len(blk.images)} images, {n_pts} tie points, {blk.n_observations} observations "
            f"(views per point: {', '.join(f'{k}: {v}' for k, v in enumerate(cnt) if v)}).", ""]
    out += HEAD
    idx = {p: k for k, p in enumerate(ref.point_id)}
    k = np.array([idx[p] for p in blk.obs_point])

    def proj(models):
        e = np.full(blk.n_observations, np.nan)
        for iid in np.unique(blk.obs_image):
            m = blk.obs_image == iid
            s, l_ = models[iid].project(ref.lon[k[m]], ref.lat[k[m]], ref.h[k[m]])
            e[m] = np.hypot(s - blk.obs_sample[m], l_ - blk.obs_line[m])
        return error_stats(e)

    out.append(_row("raw RPC, published points", proj(raw), note="issue: 1.46 px"))
    e_raw, _ = tie_residuals(raw, blk)
    out.append(_row("raw RPC, re-triangulated", error_stats(e_raw)))
    out.append(_row("reference adjustment (rpcs_ba_v2 + pts3d)", proj(ref.rpcs),
                    note="published: 0.14 px"))
    e_ref, _ = tie_residuals(ref.rpcs, blk)
    out.append(_row("reference RPCs, re-triangulated", error_stats(e_ref)))
    cases = [("rfm-affine full, robust", "rfm-affine", {}),
             ("rfm-affine full, robust + Huber weights", "rfm-affine", {"robust": "huber"}),
             ("rfm-affine full, not robust", "rfm-affine", {"robust": False}),
             ("rfm-affine shift, robust", "rfm-affine", {"affine": "shift"}),
             ("egsm self-calibration (defaults)", "egsm", {}),
             ("egsm self-calibration, Huber weights", "egsm", {"robust": "huber"}),
             ("egsm, attitude order 2, no AP", "egsm",
              {"attitude_order": 2, "ccd_segments": "none", "pass_shared": False})]
    for name, model, kw in cases:
        try:
            res, dt, sa, si = _adjust(blk, model, **kw)
        except InputError as exc:
            out.append(f"| {name} | refused: {exc} |||||||||")
            continue
        note = "" if res.converged else f"NOT converged: {res.reason}"
        if model == "egsm":
            note += f" recovery {res.timings.get('models', float('nan')):.1f} s"
        out.append(_row(name, sa, si, res.sigma0, int(res.residuals.rejected.sum()),
                        res.iterations, dt, note.strip()))
    out += ["", *HO_HEAD]
    comp = {"raw RPC": raw, "reference": ref.rpcs}
    out.append(_held_out_rows(blk, "rfm-affine", comp))
    out.append(_held_out_rows(blk, "rfm-affine", comp, ", Huber weights", robust="huber"))
    out.append(_held_out_rows(blk, "egsm", comp))
    out.append("")
    return out


def _skysat(aoi: str) -> list[str]:
    folder = SKY / aoi
    out = [f"### SkySat `{folder.relative_to(DATA)}`", ""]
    t = time.perf_counter()
    blk = read_sat_bundleadjust_block(folder)
    dt = time.perf_counter() - t
    cnt = np.bincount(np.unique(blk.obs_point, return_counts=True)[1])
    out += [f"{len(blk.images)} frames, {np.unique(blk.obs_point).size} tracks, "
            f"{blk.n_observations} observations (views per track: "
            f"{', '.join(f'{k}: {v}' for k, v in enumerate(cnt) if v)}); read in {dt:.1f} s; "
            f"dropped: {blk.drops}.", ""]
    out += HEAD
    raw = {im.image_id: im.rpc for im in blk.images}
    e_raw, _ = tie_residuals(raw, blk)
    out.append(_row("raw RPC, re-triangulated", error_stats(e_raw)))
    for name, model, kw in (("rfm-affine full, robust", "rfm-affine", {}),
                            ("rfm-affine full, robust + Huber weights", "rfm-affine",
                             {"robust": "huber"}),
                            ("rfm-affine full, not robust", "rfm-affine", {"robust": False}),
                            ("rfm-affine shift, robust", "rfm-affine", {"affine": "shift"})):
        res, dt, sa, si = _adjust(blk, model, **kw)
        note = "" if res.converged else f"NOT converged: {res.reason}"
        out.append(_row(name, sa, si, res.sigma0, int(res.residuals.rejected.sum()),
                        res.iterations, dt, note))
    try:
        adjust_block(blk, "egsm")
    except InputError as exc:
        msg = str(exc).split(": ", 1)[-1][:110]
        out.append(f"| egsm | refused (expected: frame camera) |||||||| {msg}... |")
    out += ["", *HO_HEAD, _held_out_rows(blk, "rfm-affine", {"raw RPC": raw}), ""]
    return out


def run() -> str:
    out = ["## Real blocks: WorldView-3 and SkySat tie points (bench/bench_realblocks.py)", ""]
    if not (JAX / "rpcs_ba_v2").is_dir():
        return "\n".join(out + [f"skipped: {JAX} not present", ""])
    out += [
        "Tie-point reprojection residual norms (px) of every observation; the points "
        "triangulated with the models of each row; no GCPs (free network: the datum is the raw "
        "RPCs' through the affine pseudo-observations). Targets (issue 5): WV3 median <= 0.12 "
        "px (reference 0.14, raw 1.46), held-out median ~0.30 px or better. Huber weights "
        "(`robust=\"huber\"`, k = 2 robust sigmas on the standardised 2-D residual, sigma0 "
        "corrected for the weights): matched tie points have heavier tails than a Gaussian.", ""]
    out += _jax()
    for aoi in SKY_AOIS:
        if (SKY / aoi / "tiepoints.csv").is_file():
            out += _skysat(aoi)
    return "\n".join(out)


if __name__ == "__main__":
    print(run())
