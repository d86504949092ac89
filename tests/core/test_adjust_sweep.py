"""GCP-count sweep (seed Tables I / IV) on a small simulated ZY-3-like block.

Truth: each sweep row must equal a direct ``adjust_block`` with the same control ids, its
check-point statistics recomputed here from the adjusted and published coordinates through
pyproj (ECEF EPSG:4978) and a local east/north/up frame; the GCP choice is checked against the
documented rule with geodesic distances (pyproj.Geod), not the module's local plane.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pyproj
import pytest

from egsm.core.adjustment import Block, SweepResult, adjust_block, gcp_sweep
from egsm.core.adjustment.sweep import spread_points
from egsm.core.errors import Cancelled, InputError
from egsm.core.feedback import Feedback
from egsm.core.report import fmt
from egsm.core.simulate import simulate_block

COUNTS = (0, 1, 4, "all")
MODELS = ("rfm-affine", "egsm")
GEOD = pyproj.Geod(ellps="WGS84")
TO_ECEF = pyproj.Transformer.from_crs(4979, 4978, always_xy=True)


@pytest.fixture(scope="module")
def sim():
    return simulate_block("zy3", None, seed=4, n_tie=300, n_gcp=10, n_check=12)


@pytest.fixture(scope="module")
def blk(sim):
    return Block.from_simulated(sim)


@pytest.fixture(scope="module")
def sweep(sim):
    return gcp_sweep(sim, COUNTS, MODELS, dem=True)


def ids_of(blk, role):
    return [str(p) for p, r in zip(blk.pt_id, blk.pt_role, strict=True) if r == role]


def independent_stats(res, blk, ids):
    """Mean / std / RMSE of ENU differences (adjusted - published) of the points ``ids``."""
    pub = {str(p): (lo, la, h) for p, lo, la, h in zip(blk.pt_id, blk.pt_lon, blk.pt_lat,
                                                          blk.pt_h, strict=True)}
    k = [i for i, p in enumerate(res.points.point_id) if str(p) in set(ids)]
    lo0, la0, h0 = (np.array([pub[str(res.points.point_id[i])][j] for i in k]) for j in range(3))
    xe = np.array(TO_ECEF.transform(res.points.lon[k], res.points.lat[k], res.points.h[k])).T
    xp = np.array(TO_ECEF.transform(lo0, la0, h0)).T
    lam, phi = np.radians(lo0), np.radians(la0)
    e = np.stack([-np.sin(lam), np.cos(lam), np.zeros_like(lam)], 1)
    n = np.stack([-np.sin(phi) * np.cos(lam), -np.sin(phi) * np.sin(lam), np.cos(phi)], 1)
    u = np.stack([np.cos(phi) * np.cos(lam), np.cos(phi) * np.sin(lam), np.sin(phi)], 1)
    d = xe - xp
    dx, dy, dz = (np.sum(v * d, axis=1) for v in (e, n, u))
    out = {}
    for c, v in (("X", dx), ("Y", dy), ("Z", dz)):
        out[c] = {"mean": v.mean(), "std": v.std(ddof=1), "rmse": math.sqrt(np.mean(v ** 2)),
                  "n": v.size}
    r = np.hypot(dx, dy)
    out["XY"] = {"mean": r.mean(), "std": r.std(ddof=1), "rmse": math.sqrt(np.mean(r ** 2)),
                 "n": r.size}
    return out


def test_rows_equal_direct_adjustments(sweep, blk):
    check = ids_of(blk, "check")
    assert sorted(sweep.check_ids) == sorted(check)
    assert isinstance(sweep, SweepResult) and len(sweep.rows) == len(COUNTS) * len(MODELS)
    for row in sweep.rows:
        direct = adjust_block(blk, row.model, control=row.control, dem=True)
        truth = independent_stats(direct, blk, check)
        assert row.sigma0 == pytest.approx(direct.sigma0, rel=1e-9), row.label
        assert row.converged == direct.converged
        for c in ("X", "Y", "XY", "Z"):
            assert row.check[c]["n"] == truth[c]["n"] == len(check)
            for s in ("mean", "std", "rmse"):
                # pyproj vs the core's ECEF/ENU: agreement to 1e-6 m (float64 at 6.4e6 m)
                assert row.check[c][s] == pytest.approx(truth[c][s], abs=1e-6), (row.label, c,
                                                                                  s)
        # every non-GCP point of points.csv is a check point of that adjustment
        n_all = len(blk.pt_id) - row.n_gcp
        assert row.check_all["XY"]["n"] == n_all
        assert direct.check_stats["XY"]["rmse"] == pytest.approx(row.check_all["XY"]["rmse"],
                                                                 abs=1e-9)


def test_more_gcps_do_not_hurt(sweep):
    for model in MODELS:
        one, full = sweep.row(model, 1), sweep.row(model, "all")
        assert full.check["XY"]["rmse"] <= one.check["XY"]["rmse"], model
        # no GCP: the vendor datum (metres off) stays; GCPs remove it
        assert sweep.row(model, 0).check["XY"]["rmse"] > 2 * full.check["XY"]["rmse"], model
    assert sweep.row("rfm-affine", 0).note.startswith("no GCP: tie points and the DEM")


def test_control_sets_follow_the_rule(sweep, blk):
    cand = ids_of(blk, "control")
    assert sweep.candidates == cand
    k = {p: i for i, p in enumerate(blk.pt_id)}
    lon = np.array([blk.pt_lon[k[c]] for c in cand])
    lat = np.array([blk.pt_lat[k[c]] for c in cand])
    by_n = {r.n_gcp: r.control for r in sweep.rows if r.model == "egsm"}
    assert {n: len(c) for n, c in by_n.items()} == {0: 0, 1: 1, 4: 4, len(cand): len(cand)}
    assert by_n == {r.n_gcp: r.control for r in sweep.rows if r.model == "rfm-affine"}
    assert sorted(by_n[len(cand)]) == sorted(cand)

    def dist(i, lo, la):
        return GEOD.inv(lon[i], lat[i], np.full(np.size(i), lo), np.full(np.size(i), la))[2]

    allidx = np.arange(len(cand))
    # 1 GCP: the candidate nearest the bounding-box centre (geodesic, 1 % + 1 m margin)
    cx, cy = 0.5 * (lon.min() + lon.max()), 0.5 * (lat.min() + lat.max())
    j = cand.index(by_n[1][0])
    assert dist(j, cx, cy) <= 1.01 * dist(allidx, cx, cy).min() + 1.0
    # 4 GCPs: one near each corner of the bounding box
    four = [cand.index(c) for c in by_n[4]]
    for lo, la in ((lon.min(), lat.min()), (lon.max(), lat.max()), (lon.min(), lat.max()),
                   (lon.max(), lat.min())):
        near = dist(np.array(four), lo, la).min()
        assert near <= 1.01 * dist(allidx, lo, la).min() + 1.0
    # 8 GCPs (direct call): nested over the 4, and each added point is (nearly) the farthest
    # from the points chosen before it
    eight = spread_points(lon, lat, 8)
    assert list(eight[:4]) == four and len(set(eight)) == 8
    for m in range(4, 8):
        prev = eight[:m]
        d_min = np.array([min(dist(np.array([i]), lon[p], lat[p])[0] for p in prev)
                          for i in allidx])
        free = np.setdiff1d(allidx, prev)
        assert d_min[eight[m]] >= 0.99 * d_min[free].max()


def test_csv_and_report(sweep, tmp_path):
    path = sweep.to_csv(str(tmp_path / "gcp_sweep.csv"))
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    need = ["model", "n_gcp", "requested", "control", "n_check"] + [
        f"{c}_{s}" for c in ("X", "Y", "XY", "Z") for s in ("mean", "std", "rmse")] + [
        "n_check_all", "sigma0_px", "converged", "reason"]
    assert all(c in rows[0] for c in need)
    assert len(rows) == len(sweep.rows)
    for d, r in zip(rows, sweep.rows, strict=True):
        assert d["model"] == r.model and int(d["n_gcp"]) == r.n_gcp
        assert float(d["XY_rmse"]) == r.check["XY"]["rmse"]  # repr precision
        assert d["control"].split(";") == (r.control or [""])
    html_path = sweep.write_report(str(tmp_path / "gcp_sweep.html"))
    html = open(html_path, encoding="utf-8").read()
    for model in MODELS:
        assert f"{model} block adjustment results" in html
    assert "<th>RMSE XY</th>" in html and "<th>std XY</th>" in html
    assert "data:image/png;base64," in html
    r = sweep.row("egsm", "all")
    assert f"<td>{r.label}</td>" in html
    assert f"<td>{fmt(r.check['Z']['rmse'], 3)}</td>" in html


def test_bad_counts_and_options(sim):
    n = 10
    for bad in ((-1,), (n + 1,), ("three",), (2.5,), ()):
        with pytest.raises(InputError, match="counts"):
            gcp_sweep(sim, bad, ("rfm-affine",))
    with pytest.raises(InputError, match="models"):
        gcp_sweep(sim, (0,), ("bundle",))
    with pytest.raises(InputError, match="control"):
        gcp_sweep(sim, (0,), ("rfm-affine",), control=["G001"])
    with pytest.raises(InputError, match="candidates"):
        gcp_sweep(sim, (0,), ("rfm-affine",), candidates=["nope"])


def test_no_gcp_no_dem_does_not_crash_and_cancel(sim):
    res = gcp_sweep(sim, (0, 1), ("rfm-affine",))
    r0 = res.row("rfm-affine", 0)
    assert "datum-defective" in r0.note
    assert r0.converged or r0.reason  # a result or the recorded reason, never an exception
    assert math.isfinite(r0.check["XY"]["rmse"]) or not r0.converged

    class Stop(Feedback):
        def __init__(self):
            self.progress = []

        def set_progress(self, p):
            self.progress.append(p)

        def is_cancelled(self):
            return bool(self.progress) and max(self.progress) >= 50.0

    fb = Stop()
    with pytest.raises(Cancelled):
        gcp_sweep(sim, (0, 1, 4), ("rfm-affine",), feedback=fb)
    assert fb.progress == sorted(fb.progress) and max(fb.progress) < 100.0
