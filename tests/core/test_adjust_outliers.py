"""Robust reweighting: 2% gross tie-point errors change the EGSM figures by less than 10%."""

from __future__ import annotations

import numpy as np
import pytest

from egsm.core.adjustment import adjust_block
from egsm.core.simulate import simulate_block


@pytest.fixture(scope="module")
def pair():
    clean = simulate_block("zy3", None, seed=2, n_tie=2500)
    dirty = simulate_block("zy3", None, seed=2, n_tie=2500, outlier_fraction=0.02)
    return clean, dirty


def test_outliers_rejected_and_figures_stable(pair):
    clean, dirty = pair
    a = adjust_block(clean, "egsm", dem=True, pass_shared=False, attitude_order=6)
    b = adjust_block(dirty, "egsm", dem=True, pass_shared=False, attitude_order=6)
    out = dirty.observations.outlier
    rej = b.residuals.rejected
    assert out.sum() > 100
    assert np.mean(rej[out]) > 0.95  # the gross errors are found
    # good observations lost, apart from the partners of a rejected ray of a two-ray point
    # (left with one ray, they cannot be used either)
    pid = dirty.observations.point_id
    bad_pts = np.isin(pid, pid[out])
    assert np.sum(rej & ~bad_pts) < 0.005 * np.sum(~bad_pts)
    assert abs(b.sigma0 - a.sigma0) / a.sigma0 < 0.10
    for comp in ("XY", "Z"):
        ra, rb = a.check_stats[comp]["rmse"], b.check_stats[comp]["rmse"]
        assert abs(rb - ra) / ra < 0.10, (comp, ra, rb)
