"""Robust step and a posteriori statistics: standardised residuals (redundancy numbers), control
points never rejected by the tie-point rule but tested on their own, sigma0 over the redundancy
of the image observations."""

from __future__ import annotations

import numpy as np
import pytest

from egsm.core.adjustment import Block, adjust_block
from egsm.core.errors import InputError
from egsm.core.simulate import simulate_block

NOISE = 0.3


def test_two_view_outliers_found_and_good_observations_kept():
    """A stereo pair: the residuals of two-view points are one-dimensional and shrunk (two
    observations share one redundancy); standardised, the good ones stay in."""
    sim = simulate_block("rendered_pair", None, seed=4, width=640, lines=640, n_tie=1500,
                         outlier_fraction=0.03, noise_px=NOISE)
    res = adjust_block(sim, "egsm", dem=True)
    out = sim.observations.outlier
    rej = res.residuals.rejected
    pid = sim.observations.point_id
    bad_pts = np.isin(pid, pid[out])
    assert out.sum() > 30
    # (an error along the epipolar direction of a two-view point only moves its height: the
    # DEM constraint (5 m) is all that can see it)
    assert np.mean(rej[out]) > 0.85
    assert np.sum(rej & ~bad_pts) <= 0.005 * np.sum(~bad_pts)
    assert abs(res.sigma0 - NOISE) / NOISE < 0.05


def test_sigma0_counts_the_redundancy_of_the_image_observations():
    """Many parameters (attitude order 8) for few tie points: sigma0 over the image
    observations' redundancy numbers stays an unbiased estimate of the simulated noise."""
    sims = [simulate_block("zy3", None, seed=s, n_tie=300, noise_px=NOISE) for s in (3, 7)]
    s0 = [adjust_block(s, "egsm", dem=True, pass_shared=False, attitude_order=8).sigma0
          for s in sims]
    assert abs(np.mean(s0) - NOISE) / NOISE < 0.04, s0


def test_huber_weights_keep_sigma0_and_accuracy_on_gaussian_noise():
    """robust="huber": on Gaussian noise the down-weighting shrinks v^T P v by a known factor
    (chi2 expectation, 4 % in sigma at k = 2 for 2-D residuals) that sigma0 divides out; the
    models stay as close to the truth as with rejection alone."""
    sim = simulate_block("zy3", None, seed=3, n_tie=600, noise_px=NOISE, outlier_fraction=0.02)
    rej = adjust_block(sim, "egsm", dem=True, pass_shared=False)
    hub = adjust_block(sim, "egsm", dem=True, pass_shared=False, robust="huber")
    assert hub.converged and hub.options["robust"] == "huber"
    assert abs(hub.sigma0 - rej.sigma0) / rej.sigma0 < 0.025, (hub.sigma0, rej.sigma0)
    assert abs(hub.sigma0 - NOISE) / NOISE < 0.05
    assert sim.truth_rms(hub.models) < 1.1 * sim.truth_rms(rej.models)
    out = sim.observations.outlier
    assert out.sum() > 30
    key = {(p, i): k for k, (p, i) in enumerate(zip(hub.residuals.point_id,
                                                     hub.residuals.image_id, strict=True))}
    rows = [key[(p, i)] for p, i in zip(sim.observations.point_id[out],
                                        sim.observations.image_id[out], strict=True)
            if (p, i) in key]
    assert np.mean(hub.residuals.rejected[rows]) > 0.85
    with pytest.raises(InputError, match="robust"):
        adjust_block(sim, "egsm", robust="tukey")


@pytest.fixture(scope="module")
def gcp_blocks():
    sim = simulate_block("zy3", None, seed=3, n_tie=600, noise_px=NOISE)
    blk = Block.from_simulated(sim)
    k = int(np.flatnonzero(blk.pt_role == "control")[3])
    lat = blk.pt_lat.copy()
    lat[k] += 25.0 / 111_320.0  # a control point published 25 m north of its true place
    bad = Block(blk.images, blk.obs_point, blk.obs_image, blk.obs_sample, blk.obs_line,
                blk.obs_sigma, blk.pt_id, blk.pt_lon, lat, blk.pt_h, blk.pt_role,
                blk.pt_sigma_xy, blk.pt_sigma_h, dem=blk.dem)
    return blk, bad, str(blk.pt_id[k])


def test_wrong_control_point_reported_not_rejected(gcp_blocks):
    clean, bad, pid = gcp_blocks
    kw = dict(dem=True, pass_shared=False, attitude_order=4)
    a = adjust_block(clean, "egsm", **kw)
    b = adjust_block(bad, "egsm", **kw)
    assert a.suspicious_control == {}
    assert next(iter(b.suspicious_control)) == pid  # the worst first
    assert b.suspicious_control[pid] > 3.0
    assert any(pid in m and "suspicious" in m for m in b.messages)
    for r in (a, b):
        assert not np.any(r.residuals.rejected & (r.residuals.role == "control"))
