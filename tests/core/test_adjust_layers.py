"""Result layers of the project contract (points / tie_points / residuals GeoPackages)."""

from __future__ import annotations

import csv
import os

import numpy as np
import pytest
from osgeo import ogr

from egsm.core.adjustment import adjust_block
from egsm.core.adjustment.layers import VECTOR_SCALE
from egsm.core.simulate import simulate_block


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    sim = simulate_block("zy3", None, seed=5, n_tie=400, n_gcp=8, n_check=8)
    res = adjust_block(sim, "egsm", dem=True, pass_shared=False, attitude_order=2)
    out = tmp_path_factory.mktemp("layers")
    files = res.write(out, report=False)
    return res, out, files


def _features(path):
    ds = ogr.Open(str(path))
    lyr = ds.GetLayer(0)
    rows = []
    for f in lyr:
        g = f.GetGeometryRef()
        rows.append(({k: f.GetField(k) for k in f.keys()},
                     [g.GetPoint_2D(i) for i in range(g.GetPointCount())]))
    return lyr.GetName(), rows


def test_files_and_fields(written):
    res, out, files = written
    assert {os.path.basename(files[k]) for k in ("points_gpkg", "tie_points_gpkg",
                                                 "residuals_gpkg")} == {
        "points.gpkg", "tie_points.gpkg", "residuals.gpkg"}
    assert not [f for f in os.listdir(out) if f.startswith(".")]  # no temporaries left
    name, pts = _features(files["points_gpkg"])
    assert name == "points"
    with open(out / "points.csv", newline="") as fh:
        table = {r["point_id"]: r for r in csv.DictReader(fh)}
    assert len(pts) == sum(r["role"] != "tie" for r in table.values()) == 16
    with open(out / "residuals.csv", newline="") as fh:
        obs = list(csv.DictReader(fh))
    for attrs, _ in pts:
        r = table[attrs["point_id"]]
        assert attrs["role"] == r["role"]
        assert attrs["error_xy_m"] == pytest.approx(np.hypot(float(r["d_e_m"]),
                                                             float(r["d_n_m"])), abs=1e-3)
        mine = [float(o["res_sample_px"]) ** 2 + float(o["res_line_px"]) ** 2 for o in obs
                if o["point_id"] == attrs["point_id"] and o["rejected"] == "0"]
        assert attrs["residual_px"] == pytest.approx(np.sqrt(np.mean(mine)), abs=1e-4)
    name, ties = _features(files["tie_points_gpkg"])
    assert name == "tie_points" and len(ties) == sum(r["role"] == "tie" for r in table.values())
    for attrs, _ in ties[:50]:
        r = table[attrs["point_id"]]
        assert attrs["n_views"] == int(r["n_rays"])
        assert attrs["height"] == pytest.approx(float(r["height"]), abs=1e-3)
        assert attrs["sigma_m"] > 0


def test_residual_vectors_point_along_the_image_residual(written):
    """Round trip: the model projects the vector's end point ``VECTOR_SCALE x`` the image
    residual away from its start (at the point's adjusted height)."""
    res, out, files = written
    name, vec = _features(files["residuals_gpkg"])
    assert name == "residuals" and len(vec) == len(res.residuals)
    p = res.points
    checked = 0
    for attrs, ((lon0, lat0), (lon1, lat1)) in vec[::7]:
        m = res.models[attrs["image_id"]]
        h = p[attrs["point_id"]]["h"]
        s0, l0 = m.project(np.array([lon0]), np.array([lat0]), np.array([h]))
        s1, l1 = m.project(np.array([lon1]), np.array([lat1]), np.array([h]))
        got = np.array([s1[0] - s0[0], l1[0] - l0[0]]) / VECTOR_SCALE
        want = np.array([attrs["dx_px"], attrs["dy_px"]])
        # (the local Jacobian is linear over the drawn length: a few percent)
        assert np.allclose(got, want, atol=0.02 * max(np.hypot(*want), 0.05)), (got, want)
        assert attrs["residual_px"] == pytest.approx(np.hypot(*want), abs=1e-9)
        checked += 1
    assert checked > 100
