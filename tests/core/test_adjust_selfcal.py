"""EGSM self-calibration vs the RFM affine baseline on the simulator's ZY-3-like block.

Truth: the simulator's true sensors (noise-free image coordinates of the true ground points)
and the published check-point coordinates. Both models get the same inputs (tie points, 20
GCPs, the block DEM as tie-point height control).
"""

from __future__ import annotations

import numpy as np
import pytest

from egsm.core.adjustment import adjust_block
from egsm.core.adjustment.stats import binned_means
from egsm.core.egsm.model import EgsmModel
from egsm.core.simulate import simulate_block

NOISE = 0.3


@pytest.fixture(scope="module")
def sim():
    return simulate_block("zy3", None, seed=1, n_tie=3000, noise_px=NOISE)


@pytest.fixture(scope="module")
def egsm(sim):
    return adjust_block(sim, "egsm", dem=True, pass_shared=False)


@pytest.fixture(scope="module")
def rfm(sim):
    return adjust_block(sim, "rfm-affine", dem=True)


def truth_rms(sim, models):
    """RMS (px) of model(true ground) - true image coordinates, per image."""
    ob, pt = sim.observations, sim.points
    pi = pt.index()
    r = np.array([pi[p] for p in ob.point_id])
    out = {}
    for iid in sim.image_ids:
        m = ob.image_id == iid
        s, l_ = models[iid].project(pt.lon[r[m]], pt.lat[r[m]], pt.height[r[m]])
        out[iid] = float(np.sqrt(np.mean((s - ob.sample_true[m]) ** 2
                                         + (l_ - ob.line_true[m]) ** 2)))
    return out


def test_sigma0_matches_noise(egsm):
    assert egsm.converged
    assert abs(egsm.sigma0 - NOISE) / NOISE < 0.05


def test_no_systematic_residual_left(sim, egsm):
    r = egsm.residuals
    used = ~r.rejected & (r.role != "check")
    means = []
    for iid in sim.image_ids:
        m = used & (r.image_id == iid)
        w, h = sim.true_model(iid).width, sim.true_model(iid).height
        for coord, hi in ((r.line, h), (r.sample, w)):
            for comp in (r.sample_res, r.line_res):
                _, mean, cnt = binned_means(coord[m], comp[m], 0.0, hi, 8)
                means.append(mean[cnt > 0])
    rms = float(np.sqrt(np.mean(np.concatenate(means) ** 2)))
    assert rms <= 0.03, rms


def test_check_points_beat_rfm_affine(egsm, rfm):
    for comp in ("XY", "Z"):
        assert egsm.check_stats[comp]["rmse"] < rfm.check_stats[comp]["rmse"], comp
    assert egsm.check_stats["XY"]["n"] == 20


def test_models_closer_to_truth_than_rfm(sim, egsm, rfm):
    te, tr = truth_rms(sim, egsm.models), truth_rms(sim, rfm.models)
    vendor = truth_rms(sim, {i: sim.vendor_rpc(i) for i in sim.image_ids})
    assert min(vendor.values()) > 1.0  # the vendor RPCs are several px off
    assert max(te.values()) < 0.3
    assert np.mean(list(te.values())) < 0.5 * np.mean(list(tr.values()))


def test_write_and_read_back(sim, egsm, tmp_path):
    files = egsm.write(tmp_path)
    iid = sim.image_ids[1]
    m = EgsmModel.read_json(files[f"model:{iid}"])
    lon, lat, h = egsm.points.lon[:50], egsm.points.lat[:50], egsm.points.h[:50]
    s0, l0 = egsm.models[iid].project(lon, lat, h)
    s1, l1 = m.project(lon, lat, h)
    ok = np.isfinite(s0)
    np.testing.assert_allclose(np.c_[s1, l1][ok], np.c_[s0, l0][ok], atol=1e-9)
    lines = (tmp_path / "residuals.csv").read_text().splitlines()
    assert len(lines) == len(egsm.residuals) + 1
    html = (tmp_path / "report.html").read_text()
    assert "check" in html and "data:image/png;base64" in html
    from osgeo import ogr

    ds = ogr.Open(files["gpkg"])
    assert ds.GetLayerByName("points").GetFeatureCount() == len(egsm.points)
