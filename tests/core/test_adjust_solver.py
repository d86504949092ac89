"""Solver internals: analytic EGSM Jacobians against central differences, dense vs sparse
reduced normal equations, eq. (9) coupling coefficients against the viewing geometry, and a
robust adjustment that converges without stalling."""

from __future__ import annotations

import numpy as np
import pytest

from egsm.core.adjustment import adjust_block, solver
from egsm.core.adjustment.block import Block
from egsm.core.adjustment.selfcal import EgsmProblem, JitterSpec
from egsm.core.geodesy import geodetic_to_ecef
from egsm.core.simulate import simulate_block


@pytest.fixture(scope="module")
def small():
    sim = simulate_block("zy3", None, seed=4, n_tie=300)
    blk = Block.from_simulated(sim).validated()
    models = {im.image_id: im.model for im in blk.images}
    sensors = {im.image_id: im.sensor for im in blk.images}
    pids, obs_point = np.unique(blk.obs_point, return_inverse=True)
    pi = sim.points.index()
    r = np.array([pi[p] for p in pids])
    X = np.stack(geodetic_to_ecef(sim.points.lon[r], sim.points.lat[r], sim.points.height[r]),
                 axis=1)
    return sim, blk, models, sensors, obs_point, X


def _dense(lins, n_obs, n_par):
    R = np.zeros((n_obs, 2))
    J = np.zeros((n_obs, 2, n_par))
    for li in lins:
        R[li.obs] = li.r
        J[li.obs[:, None], :, li.gidx[None, :]] = li.J.transpose(0, 2, 1)
    return R, J


def test_jacobian_matches_central_differences(small):
    sim, blk, models, sensors, obs_point, X = small
    p = EgsmProblem(models, blk.obs_image, blk.obs_sample, blk.obs_line, sensors,
                    pos_order={i: 1 for i in models}, att_order={i: 3 for i in models},
                    jitter=JitterSpec({g: [0.6, 0.2] for g in sim.passes()}))
    p.bind(obs_point)
    z = np.random.default_rng(0).normal(0.0, 0.01, p.n_par)
    n = blk.n_observations
    R, J = _dense(p.linearize(z, X), n, p.n_par)
    eps = 1e-4
    worst = 0.0
    for k in range(p.n_par):
        zp, zm = z.copy(), z.copy()
        zp[k] += eps
        zm[k] -= eps
        fd = (_dense(p.linearize(zp, X), n, p.n_par)[0]
              - _dense(p.linearize(zm, X), n, p.n_par)[0]) / (2 * eps)
        scale = max(float(np.abs(J[:, :, k]).max()), 1e-3)
        worst = max(worst, float(np.abs(fd - J[:, :, k]).max()) / scale)
    # neglected: second-order terms of the yaw axes (n_k x pc with n_k depending on the angles)
    assert worst < 3e-3, worst
    # point Jacobian: 1 cm along north of one point
    k = 7
    Xp = X.copy()
    Xp[k, 1] += 0.01
    Rp = _dense(p.linearize(z, Xp), n, p.n_par)[0]
    JX = np.zeros((n, 2, 3))
    for li in p.linearize(z, X):
        JX[li.obs] = li.Jx
    rows = obs_point == k
    np.testing.assert_allclose((Rp - R)[rows] / 0.01, JX[rows][:, :, 1], rtol=0, atol=2e-5)


def test_sparse_and_dense_reduced_systems_agree(small, monkeypatch):
    sim, blk, models, sensors, obs_point, X = small
    res = {}
    for name, dmax in (("dense", 10 ** 9), ("sparse", 0)):
        monkeypatch.setattr(solver, "DENSE_MAX", dmax)
        res[name] = adjust_block(blk, "egsm", pass_shared=False, attitude_order=2,
                                 variance_components=False)
    a, b = res["dense"], res["sparse"]
    assert a.iterations == b.iterations
    assert abs(a.sigma0 - b.sigma0) < 1e-9
    for iid in a.models:
        lon, lat, h = a.points.lon[:40], a.points.lat[:40], a.points.h[:40]
        sa, la = a.models[iid].project(lon, lat, h)
        sb, lb = b.models[iid].project(lon, lat, h)
        ok = np.isfinite(sa)
        np.testing.assert_allclose(np.c_[sb, lb][ok], np.c_[sa, la][ok], atol=1e-6)


def test_coupling_coefficients_follow_the_geometry(small):
    """eq. (9): k = image-equivalent position offset per radian: +Hs / cos^2(view) for pitch
    (positive pitch looks forward), -Hs for roll (positive roll looks right), Hs the slant
    range's vertical (the orbit height above the ground)."""
    sim, blk, models, sensors, obs_point, X = small
    p = EgsmProblem(models, blk.obs_image, blk.obs_sample, blk.obs_line, sensors,
                    pos_order={i: 1 for i in models}, att_order={i: 2 for i in models})
    p.bind(obs_point)
    p.set_reference_points(X)
    p.constraints()
    hs = sim.scenario.params["altitude_m"] - float(np.mean(sim.points.height))
    for iid, (k_pitch, k_roll) in p.coupling_k.items():
        view = np.radians(sim.scenario.params["fb_pitch_deg"]) if "NAD" not in iid else 0.0
        assert k_pitch / (hs / np.cos(view) ** 2) == pytest.approx(1.0, abs=0.08), iid
        assert k_roll / (-hs / np.cos(view)) == pytest.approx(1.0, abs=0.08), iid


def test_robust_adjustment_converges_quickly():
    sim = simulate_block("zy3", None, seed=6, n_tie=1500, outlier_fraction=0.02)
    res = adjust_block(sim, "egsm", pass_shared=False, attitude_order=4,
                       variance_components=False)
    assert res.converged
    # Gauss-Newton: no damping needed, a few iterations including the rejection rounds
    assert res.iterations <= 8, res.history
    assert all(h["damping"] == 0.0 for h in res.history)
    assert res.history[-1]["rel_change"] < 1e-6
