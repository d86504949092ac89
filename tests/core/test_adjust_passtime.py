"""A common pass time axis from RPC-recovered orbits (no vendor times), against the simulator."""

from __future__ import annotations

import numpy as np
import pytest

from egsm.core import recover_egsm
from egsm.core.adjustment.jitter import assign_pass_times, pass_groups
from egsm.core.simulate import simulate_block


@pytest.fixture(scope="module")
def block():
    return simulate_block("zy3", None, seed=5, n_tie=20, n_gcp=2, n_check=2)


def test_passes_and_relative_timing(block):
    models = {i: recover_egsm(block.vendor_rpc(i), image_id=i) for i in block.image_ids}
    assert not any(m.has_time for m in models.values())  # an RPC holds no time
    out, msgs = assign_pass_times(models)
    groups = pass_groups(out)
    # the simulator's two strips are two passes of three cameras each
    truth = {}
    for i in block.image_ids:
        truth.setdefault(block.nominal_model(i).pass_id, set()).add(i)
    assert sorted(map(sorted, groups.values())) == sorted(map(sorted, truth.values()))
    assert len(msgs) == 2
    for ids in groups.values():
        ref = ids[0]
        nref = block.nominal_model(ref)
        for i in ids:
            m, n = out[i], block.nominal_model(i)
            # the time scale itself: the inertial orbit angle (Earth rotation turned back) over
            # the J2 secular rate; the Earth-fixed angle over the Kepler rate was ~0.9 % off,
            # and so would be given platform frequencies (Hz)
            scale = m.dt / n.dt
            assert abs(scale - 1.0) < 2e-4, scale
            # relative timing of the cameras, in the true seconds (the issue: ~10 ms)
            lines = np.array([0.0, 0.5 * n.height, float(n.height)])
            d_est = m.line_time(lines) - out[ref].line_time(np.zeros(1))
            d_true = n.line_time(lines) - nref.line_time(np.zeros(1))
            assert np.max(np.abs(d_est - d_true)) < 0.005


def test_models_with_time_are_kept(block):
    from egsm.core.egsm import from_pushbroom

    models = {i: from_pushbroom(block.nominal_model(i)) for i in block.image_ids[:3]}
    out, msgs = assign_pass_times(models)
    assert msgs == [] and all(out[i] is models[i] for i in models)


def test_given_platform_frequencies_on_rpc_recovered_models():
    """The vendor-RPC path (EGSM recovered from each RPC, time axis from the orbits) with the
    platform's jitter frequencies in Hz reaches the accuracy of the same adjustment on the
    simulator's own nominal models (which carry the true line times): the time axis is in
    seconds, not just up to a scale."""
    from dataclasses import replace

    from egsm.core.adjustment import Block, adjust_block

    sim = simulate_block("zy3", None, seed=1, noise_px=0.3, n_tie=2500)
    blk = Block.from_simulated(sim)
    rpc_only = replace(blk, images=[replace(im, model=None) for im in blk.images])
    # both with the cameras' CCD segment counts (the simulator's true layout)
    ccd = {im.sensor: len(sim.true_model(im.image_id).camera.segments) for im in blk.images}
    kw = dict(dem=True, jitter_frequencies=[0.6, 0.2], attitude_order=0, orbit_order=0,
              ccd_segments=ccd)
    e_rpc = sim.truth_rms(adjust_block(rpc_only, "egsm", **kw).models)
    e_nom = sim.truth_rms(adjust_block(blk, "egsm", **kw).models)
    assert e_rpc < 1.1 * e_nom + 0.01, (e_rpc, e_nom)
