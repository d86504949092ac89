"""Tie-point extraction speed and accuracy: a 2000 x 2000 rendered stereo pair and real crops.

Simulated: ``simulate_block("rendered_pair", width=2000, lines=2000)`` (render time not
counted); extraction with the block's DEM and without (seed heights), default options, best of
2 after a warm-up (numba kernels are cached on disk after the first run). Accuracy against the
true models (the first image's observation localized with its true model on the true terrain,
projected with the other's): RMS over all points and over "textured ground" (windows without a
border of the renderer's quantised fields, whose point-sampled step edges are aliased).

Real: Pleiades tri-stereo / pair crops of s2p and WorldView-3 JAX_068 crops (no DEM), residuals
of the RFM affine compensation (``solve_tracks``) of the extracted tracks.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from egsm.core.matching import extract_tie_points
from egsm.core.simulate import simulate_block
from egsm.core.simulate.block import texture_for
from egsm.core.simulate.render import Texture

HERE = Path(__file__).resolve().parent
SHARED = HERE.parent.parent / "shared" / "data" / "rpc"
REAL = [
    ("Pleiades tri-stereo Marseille", "pleiades/s2p_tests/triplet_marseille", "img_0*.tif"),
    ("Pleiades pair La Reunion", "pleiades/s2p_tests/pair_reunion", "img_0*.tif"),
    ("WorldView-3 JAX_068 (4 dates)", "worldview3/dfc2019_jax068_satnerf/images", "*.tif"),
]


def _truth_errors(res, blk, window: int) -> tuple[np.ndarray, np.ndarray]:
    """(error px, on a field edge) of every non-first observation of each tie point."""
    ob = res.observations
    first = np.r_[True, ob.point_id[1:] != ob.point_id[:-1]]
    anchor = np.maximum.accumulate(np.where(first, np.arange(len(ob)), 0))
    rows = np.flatnonzero(~first)
    a_rows = anchor[rows]
    err = np.full(rows.size, np.nan)
    edge = np.zeros(rows.size, bool)
    tex = texture_for(blk.scenario)
    low = Texture(seed=tex.seed, octaves=3, coarsest=tex.coarsest, persistence=tex.persistence)
    h = window // 2
    uu, vv = np.meshgrid(np.arange(-h, h + 1), np.arange(-h, h + 1))
    for aid in np.unique(ob.image_id[a_rows]):
        m = np.flatnonzero(ob.image_id[a_rows] == aid)
        ma = blk.true_model(aid)
        s, l_ = ob.sample[a_rows[m]], ob.line[a_rows[m]]
        lon, lat = ma.localize(s, l_, blk.terrain)
        hh = blk.terrain.heights(lon, lat)
        lo2, la2 = ma.localize((s[:, None] + uu.ravel()).ravel(),
                               (l_[:, None] + vv.ravel()).ravel(), blk.terrain)
        x, y = blk.terrain.local_xy(lo2, la2)
        f = np.floor(np.clip(0.5 + 2.0 * (low.noise(x, y) - 0.5), 0.0, 0.999) * 5.0)
        f = f.reshape(m.size, -1)
        edge[m] = f.min(axis=1) != f.max(axis=1)
        for oid in np.unique(ob.image_id[rows[m]]):
            sel = ob.image_id[rows[m]] == oid
            ts, tl = blk.true_model(oid).project(lon[sel], lat[sel], hh[sel])
            r = rows[m[sel]]
            err[m[sel]] = np.hypot(ob.sample[r] - ts, ob.line[r] - tl)
    return err, edge


def _best_of(fn, repeat: int = 2):
    best, out = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def run(size: int = 2000) -> str:
    lines = [
        "## Tie-point extraction (bench/bench_matching.py)",
        "",
        f"Simulated: rendered stereo pair {size} x {size} px (+-12 deg, 1.5 m GSD, 250 m relief, "
        "vendor RPCs biased by a few px, jitter), default options, best of 2; errors against "
        "the true models. Real crops: no DEM; residuals after the RFM affine compensation. "
        "2-core machine (shared).",
        "",
        "| case | images | time (s) | tie points | views (n: count) | median score | "
        "RMS error all / textured (px) | max error (px) | residual median / RMS (px) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        warm = simulate_block("rendered_pair", Path(tmp) / "warm", seed=1, width=300, lines=300,
                              n_tie=10, render=True)
        extract_tie_points(warm.block_dir, None, dem=warm.files["dem"])  # JIT warm-up
        blk = simulate_block("rendered_pair", Path(tmp) / "pair", seed=1, width=size,
                             lines=size, n_tie=10, render=True)
        for label, dem in (("with DEM", blk.files["dem"]), ("no DEM (seed heights)", None)):
            dt, res = _best_of(lambda dem=dem: extract_tie_points(blk.block_dir, None, dem=dem))
            err, edge = _truth_errors(res, blk, res.options.window)
            r = np.hypot(res.observations.residual_sample, res.observations.residual_line)
            lines.append(
                f"| rendered pair {size} px, {label} | 2 | {dt:.2f} | {res.n_points} | "
                f"{res.stats['views_histogram']} | {res.median_score:.4f} | "
                f"{np.sqrt(np.mean(err ** 2)):.3f} / {np.sqrt(np.mean(err[~edge] ** 2)):.3f} "
                f"({np.count_nonzero(~edge)} pts) | {err.max():.2f} | "
                f"{np.median(r):.3f} / {np.sqrt(np.mean(r ** 2)):.3f} |")
    for label, rel, pattern in REAL:
        folder = SHARED / rel
        paths = sorted(str(p) for p in folder.glob(pattern))
        if len(paths) < 2:
            continue
        dt, res = _best_of(lambda paths=paths: extract_tie_points(paths, None), repeat=1)
        r = np.hypot(res.observations.residual_sample, res.observations.residual_line)
        lines.append(
            f"| {label} | {len(paths)} | {dt:.2f} | {res.n_points} | "
            f"{res.stats['views_histogram']} | {res.median_score:.4f} | - | - | "
            f"{np.median(r):.3f} / {np.sqrt(np.mean(r ** 2)):.3f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(run())
