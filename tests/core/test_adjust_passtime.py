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
            # one time scale for the pass (Kepler rate; within a few % of the Earth-fixed one)
            scale = m.dt / n.dt
            assert 0.95 < scale < 1.05
            # relative timing of the cameras (what the shared jitter needs: ~10 ms, the issue)
            lines = np.array([0.0, 0.5 * n.height, float(n.height)])
            d_est = m.line_time(lines) - out[ref].line_time(np.zeros(1))
            d_true = (n.line_time(lines) - nref.line_time(np.zeros(1))) * scale
            assert np.max(np.abs(d_est - d_true)) < 0.01


def test_models_with_time_are_kept(block):
    from egsm.core.egsm import from_pushbroom

    models = {i: from_pushbroom(block.nominal_model(i)) for i in block.image_ids[:3]}
    out, msgs = assign_pass_times(models)
    assert msgs == [] and all(out[i] is models[i] for i in models)
