"""Issue 5 target on the demo block: the EGSM (default options, i.e. the pass-shared jitter
model where the images of a pass share a time axis) beats the RFM affine baseline at the check
points in XY and Z and in image space against the simulator's truth.

Block: ``simulate_block("zy3", seed=1, noise_px=0.3, outlier_fraction=0.01)`` with 5000 tie
points, 20 GCPs, 20 check points and the DEM as tie-point height control (what
``scripts/demo.sh`` adjusts). Check-point figures are given twice: with the check points'
noisy image observations (the demo's and the paper's Table I figures; their own intersection
noise is common to both models) and with their noise-free true image coordinates (the models'
own error on the ground).
"""

from __future__ import annotations

import numpy as np
import pytest

from egsm.core.adjustment import Block, adjust_block
from egsm.core.simulate import simulate_block


@pytest.fixture(scope="module")
def demo():
    sim = simulate_block("zy3", None, seed=1, noise_px=0.3, outlier_fraction=0.01, n_tie=5000)
    blk = Block.from_simulated(sim)
    # the same block with the check points measured without noise
    ob = sim.observations
    key = {(p, i): k for k, (p, i) in enumerate(zip(ob.point_id, ob.image_id, strict=True))}
    row = np.array([key[(p, i)] for p, i in zip(blk.obs_point, blk.obs_image, strict=True)])
    chk = np.isin(blk.obs_point, blk.pt_id[blk.pt_role != "control"])
    s, l_ = blk.obs_sample.copy(), blk.obs_line.copy()
    s[chk], l_[chk] = ob.sample_true[row[chk]], ob.line_true[row[chk]]
    exact = Block(blk.images, blk.obs_point, blk.obs_image, s, l_, blk.obs_sigma, blk.pt_id,
                  blk.pt_lon, blk.pt_lat, blk.pt_h, blk.pt_role, blk.pt_sigma_xy,
                  blk.pt_sigma_h, dem=blk.dem)
    return sim, blk, exact


def truth_rms(sim, models):
    """RMS (px) of model(true ground) - noise-free true image coordinates (the simulator's)."""
    return sim.truth_rms(models)


def test_egsm_beats_rfm_affine(demo):
    sim, blk, exact = demo
    egsm = adjust_block(blk, "egsm", dem=True)
    rfm = adjust_block(blk, "rfm-affine", dem=True)
    assert egsm.jitter, egsm.messages  # the default found the pass-shared model
    for comp in ("XY", "Z"):
        assert egsm.check_stats[comp]["rmse"] < rfm.check_stats[comp]["rmse"], comp
    te, tr = truth_rms(sim, egsm.models), truth_rms(sim, rfm.models)
    assert te < 0.5 * tr, (te, tr)
    # the models' own ground error (noise-free check observations, same adjusted models up to
    # the check points, which do not enter the adjustment)
    freqs = {g: sorted({t["frequency_hz"] for t in terms}) for g, terms in egsm.jitter.items()}
    e2 = adjust_block(exact, "egsm", dem=True, jitter_frequencies=freqs)
    r2 = adjust_block(exact, "rfm-affine", dem=True)
    for comp in ("XY", "Z"):
        assert e2.check_stats[comp]["rmse"] < 0.9 * r2.check_stats[comp]["rmse"], comp
