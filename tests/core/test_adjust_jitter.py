"""Pass-shared jitter model: the recovered roll and pitch jitter match the simulated ones."""

from __future__ import annotations

import math

import numpy as np

from egsm.core.adjustment import adjust_block
from egsm.core.simulate import simulate_block


def test_pass_shared_roll_jitter_recovered():
    sim = simulate_block("zy3", None, seed=1, n_tie=2500)
    res = adjust_block(sim, "egsm", dem=True, pass_shared=True, jitter_frequencies=[0.6, 0.2])
    assert res.converged and res.jitter
    f_nad = sim.true_model("S1_NAD").focal_length
    for g, ids in sim.passes().items():
        # the 1 px roll at 0.6 Hz and the 0.3 px pitch at 0.2 Hz (seen weakly by the ties)
        for axis, f in (("roll", 0.6), ("pitch", 0.2)):
            true = [s for s in sim.true_model(ids[0]).attitude.jitter.terms
                    if s.axis == axis and abs(s.frequency - f) < 1e-9][0]
            est = [t for t in res.jitter[g] if t["axis"] == axis and t["frequency_hz"] == f][0]
            t = np.linspace(-40.0, 40.0, 2001)
            w = 2 * math.pi * f * t
            truth = true.amplitude * np.sin(w + true.phase)
            mine = est["sin_rad"] * np.sin(w) + est["cos_rad"] * np.cos(w)
            # within 0.05 px of image effect in the nadir camera
            assert np.max(np.abs(mine - truth)) * f_nad < 0.05, (g, axis)
    # the adjusted models carry the jitter as periodic terms
    assert any(m.periodic for m in res.models.values())
