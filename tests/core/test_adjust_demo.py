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
    # the searched terms: the 1 px roll at 0.6 Hz, and the weak 0.3 px pitch at 0.2 Hz on the
    # fringe family of the 29.45 s between the views (0.2 + k / 29.45 s: the cost tells these
    # apart by < 0.02 %); the weak one on pitch alone
    kept: dict[float, set[str]] = {}
    for a in egsm.jitter_axes:
        if a["kept"]:
            kept.setdefault(a["frequency_hz"], set()).add(a["axis"])
    assert len(kept) == 2, egsm.messages
    f1, f2 = sorted(kept, reverse=True)
    assert abs(f1 - 0.6) < 0.004 and "roll" in kept[f1], kept
    k = round((f2 - 0.2) * 29.45)
    assert abs(f2 - (0.2 + k / 29.45)) < 0.004 and abs(k) <= 1, kept
    assert kept[f2] == {"pitch"}, kept
    # the models' own ground error (noise-free check observations, same adjusted models up to
    # the check points, which do not enter the adjustment)
    freqs = {g: sorted({t["frequency_hz"] for t in terms}) for g, terms in egsm.jitter.items()}
    e2 = adjust_block(exact, "egsm", dem=True, jitter_frequencies=freqs)
    r2 = adjust_block(exact, "rfm-affine", dem=True)
    for comp in ("XY", "Z"):
        assert e2.check_stats[comp]["rmse"] < 0.9 * r2.check_stats[comp]["rmse"], comp


def test_per_image_paper_model_beats_rfm_affine(demo):
    """The paper's per-image model (no pass-shared term; per-axis adaptive attitude orders):
    sigma0 at the simulated noise, better than RFM affine at the check points in XY and Z with
    their noise-free observations (the models' own ground error; with the 20 noisy check
    observations the intersection noise, ~0.6 m, is the same lottery for both models), and the
    adaptive orders follow the simulated jitter (1 px roll at 0.6 Hz, 0.3 px pitch at 0.2 Hz)."""
    sim, blk, exact = demo
    pi = adjust_block(exact, "egsm", dem=True, pass_shared=False)
    rf = adjust_block(exact, "rfm-affine", dem=True)
    assert not pi.jitter
    assert abs(pi.sigma0 - 0.3) / 0.3 < 0.05, pi.sigma0
    for comp in ("XY", "Z"):
        assert pi.check_stats[comp]["rmse"] < rf.check_stats[comp]["rmse"], comp
    rpy = np.array([o["attitude_orders_rpy"] for o in pi.orders.values()])
    assert np.all(rpy[:, 0] > rpy[:, 1]) and np.all(rpy[:, 0] >= 4), rpy
    assert sim.truth_rms(pi.models) < 0.4 * sim.truth_rms(rf.models)


def test_per_image_beats_rfm_affine_on_many_noisy_check_points():
    """The same comparison with noisy check observations, over 200 check points (20 GCPs) so
    that the check-point noise averages out."""
    sim = simulate_block("zy3", None, seed=1, noise_px=0.3, outlier_fraction=0.01, n_tie=4000,
                         n_check=200)
    pi = adjust_block(sim, "egsm", dem=True, pass_shared=False)
    rf = adjust_block(sim, "rfm-affine", dem=True)
    assert pi.check_stats["XY"]["n"] == 200
    for comp in ("XY", "Z"):
        assert pi.check_stats[comp]["rmse"] < rf.check_stats[comp]["rmse"], comp
