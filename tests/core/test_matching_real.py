"""Tie points on real images with RPCs (read-only data in ../shared/data/rpc; skipped if absent).

- Pleiades tri-stereo (Marseille) and stereo pair (La Reunion, ~2600 m of relief in the RPC
  box): s2p's crops, no DEM (the matcher seeds its own heights).
- WorldView-3 JAX_068 (Sat-NeRF crops, multi-date, urban): the Sat-NeRF bundle-adjusted RPCs
  of the same crops (``rpcs_ba_v2``, an adjustment with its own tie points) are an independent
  oracle: our matches, triangulated with those RPCs *without* any bias correction, must agree
  to about a tenth of a pixel, while the raw RPCs show their relative bias.

Sub-pixel consistency of the RFM affine adjustment of the points (``solve_tracks``) is checked
with GDAL's own RPC transformer (an independent RPC implementation), and the written block
(observations.csv + images.csv) goes through the block adjustment of
:mod:`egsm.core.adjustment` (RFM affine, tie points only): it must converge with sub-pixel
residuals.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from osgeo import gdal

from egsm.core import RPCModel
from egsm.core.matching import MatchOptions, extract_tie_points
from egsm.core.matching.tracks import solve_tracks

RPC_DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "rpc"
MARSEILLE = RPC_DATA / "pleiades" / "s2p_tests" / "triplet_marseille"
REUNION = RPC_DATA / "pleiades" / "s2p_tests" / "pair_reunion"
JAX = RPC_DATA / "worldview3" / "dfc2019_jax068_satnerf"


def need(path: Path) -> None:
    if not path.exists():
        pytest.skip(f"real test data not found at {path}")


def gdal_residuals(res) -> np.ndarray:
    """|GDAL_RPC(X) - (o + bias(o))| per observation (px), X = the tie points' ground points."""
    ob = res.observations
    pidx = {p: k for k, p in enumerate(res.tracks.point_id)}
    k = np.array([pidx[p] for p in ob.point_id])
    out = np.full(len(ob), np.nan)
    for iid, path in zip(res.image_ids, res.image_paths, strict=True):
        m = np.flatnonzero(ob.image_id == iid)
        ds = gdal.Open(path)
        tr = gdal.Transformer(ds, None, ["METHOD=RPC"])
        xyz = np.column_stack([res.tracks.lon[k[m]], res.tracks.lat[k[m]], res.tracks.h[k[m]]])
        pix, ok = tr.TransformPoints(1, xyz.tolist())
        pix = np.asarray(pix)
        w, h = ds.RasterXSize, ds.RasterYSize
        half = 0.5 * max(w, h)
        sn, ln = (ob.sample[m] - 0.5 * w) / half, (ob.line[m] - 0.5 * h) / half
        b = np.asarray(res.bias[iid])
        s_c = ob.sample[m] + b[0, 0] + b[0, 1] * sn + b[0, 2] * ln
        l_c = ob.line[m] + b[1, 0] + b[1, 1] * sn + b[1, 2] * ln
        out[m] = np.where(ok, np.hypot(pix[:, 0] - s_c, pix[:, 1] - l_c), np.nan)
    return out


def summary(name, res, r_gdal):
    hist = res.stats["views_histogram"]
    print(f"\n{name}: {res.n_points} tie points {hist} in {res.timings['total']:.1f} s, median "
          f"score {res.median_score:.3f}; RFM affine residuals (GDAL RPC) RMS "
          f"{np.sqrt(np.nanmean(r_gdal ** 2)):.3f} px, median {np.nanmedian(r_gdal):.3f}, "
          f"max {np.nanmax(r_gdal):.3f}; heights {np.percentile(res.tracks.h, [5, 50, 95])}")


@pytest.fixture(scope="module")
def marseille(tmp_path_factory):
    need(MARSEILLE)
    paths = sorted(str(p) for p in MARSEILLE.glob("img_0*.tif"))
    out = tmp_path_factory.mktemp("marseille")
    return extract_tie_points(paths, out, options=MatchOptions(grid_cells=28)), out


@pytest.fixture(scope="module")
def reunion(tmp_path_factory):
    need(REUNION)
    paths = sorted(str(p) for p in REUNION.glob("img_0*.tif"))
    out = tmp_path_factory.mktemp("reunion")
    return extract_tie_points(paths, out, options=MatchOptions(grid_cells=28)), out


def test_pleiades_tristereo_marseille(marseille):
    res, _ = marseille
    r = gdal_residuals(res)
    summary("Marseille tri-stereo", res, r)
    assert res.n_points >= 600
    assert res.stats["views_histogram"].get("3", 0) >= 300  # one point, three views
    assert np.all(np.isfinite(r))
    assert np.sqrt(np.mean(r ** 2)) < 0.3 and r.max() < 1.0
    # the heights are plausible for the Marseille hills (ellipsoidal, RPC box 40..1090 m)
    assert 0.0 < np.median(res.tracks.h) < 600.0


def test_pleiades_pair_reunion_large_relief(reunion):
    res, _ = reunion
    r = gdal_residuals(res)
    summary("Reunion pair", res, r)
    assert res.stats["seed_points"] >= 20
    assert res.n_points >= 400
    assert np.sqrt(np.mean(r ** 2)) < 0.3
    # far from the RPC height offset (1295 m): the seeds found the terrain
    assert abs(np.median(res.tracks.h) - 1295.0) > 300.0


def test_worldview3_jax_against_independent_bundle_adjustment():
    need(JAX / "images")
    paths = sorted(str(p) for p in (JAX / "images").glob("JAX_068_*_RGB.tif"))
    res = extract_tie_points(paths, None, options=MatchOptions(grid_cells=28))
    r = gdal_residuals(res)
    summary("WV3 JAX_068", res, r)
    assert res.n_points >= 400
    assert np.sqrt(np.mean(r ** 2)) < 0.3
    ob = res.observations
    ids = list(res.image_ids)
    pidx = {p: k for k, p in enumerate(res.tracks.point_id)}
    track = np.array([pidx[p] for p in ob.point_id])
    image = np.array([ids.index(i) for i in ob.image_id])
    stats = {}
    for kind in ("rpcs_raw", "rpcs_ba_v2"):
        models = [RPCModel.read(JAX / kind / f"{i}.json") for i in ids]
        sol = solve_tracks(models, track, image, ob.sample, ob.line, res.tracks.lon,
                           res.tracks.lat, res.tracks.h, compensate=False, k_sigma=1e3,
                           min_px=1e3, max_residual_px=1e3)
        e = np.hypot(sol.res_s, sol.res_l)
        stats[kind] = (float(np.nanmedian(e)), float(np.sqrt(np.nanmean(e ** 2))))
    print(f"plain RPC triangulation of our points, median / RMS px: raw {stats['rpcs_raw']}, "
          f"Sat-NeRF bundle-adjusted {stats['rpcs_ba_v2']}")
    assert stats["rpcs_ba_v2"][0] < 0.15 and stats["rpcs_ba_v2"][1] < 0.3
    assert stats["rpcs_raw"][0] > 2.0 * stats["rpcs_ba_v2"][0]


@pytest.mark.parametrize("name", ["marseille", "reunion"])
def test_rfm_affine_block_adjustment_of_the_tie_points(request, name):
    adjustment = pytest.importorskip("egsm.core.adjustment")
    res, out = request.getfixturevalue(name)
    adj = adjustment.adjust_block(str(out), "rfm-affine")
    s = adj.summary()
    print(f"\n{name}: RFM affine adjustment of {res.n_points} tie points: converged "
          f"{adj.converged} in {adj.iterations} iterations, sigma0 {adj.sigma0:.3f} px, median "
          f"residual {s['median_residual_px']:.3f} px, {s['n_rejected']} rejected")
    assert adj.converged
    assert adj.sigma0 < 0.3 and s["median_residual_px"] < 0.2
    r = adj.residuals
    kept = ~r.rejected
    assert np.max(np.hypot(r.sample_res[kept], r.line_res[kept])) < 1.0  # sub-pixel
    # the adjustment's robust step trims the tail (a few sigma0 of ~0.05 px, i.e. ~0.2 px),
    # not gross errors: a minority of the observations
    assert s["n_rejected"] < 0.2 * len(res.observations)
