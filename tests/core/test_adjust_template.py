"""EgsmProblem.with_jitter: a copy with another pass-shared jitter spec is the problem built
from scratch with that spec (same layout, residuals, Jacobians, constraints), and leaves the
template untouched."""

from __future__ import annotations

import numpy as np

from egsm.core.adjustment import Block
from egsm.core.adjustment.core import egsm_models
from egsm.core.adjustment.jitter import pass_groups
from egsm.core.adjustment.selfcal import EgsmProblem, JitterSpec
from egsm.core.intersection import triangulate
from egsm.core.simulate import simulate_block


def _problem(models, blk, ip, jspec):
    ids = list(models)
    p = EgsmProblem(models, blk.obs_image, blk.obs_sample, blk.obs_line,
                    {im.image_id: im.sensor for im in blk.images},
                    pos_order={i: 0 for i in ids}, att_order={i: 1 for i in ids},
                    jitter=jspec)
    p.bind(ip)
    p.set_weights(0.3)
    return p


def test_with_jitter_equals_a_fresh_problem():
    sim = simulate_block("zy3", None, seed=2, n_tie=300, noise_px=0.3)
    blk = Block.from_simulated(sim)
    models = egsm_models(blk)
    groups = pass_groups(models)
    assert len(groups) == 2
    pids, ip = np.unique(blk.obs_point, return_inverse=True)
    X, _ = triangulate(models, ip, blk.obs_image, blk.obs_sample, blk.obs_line)
    spec_a = JitterSpec({g: [0.6] for g in groups})
    spec_b = JitterSpec({g: [0.6, 0.21] for g in groups}, dropped={g: {(1, 0)} for g in groups})
    template = _problem(models, blk, ip, spec_a)
    template.set_reference_points(X)
    cons_a = template.constraints()
    copy_b = template.with_jitter(spec_b)
    fresh_b = _problem(models, blk, ip, spec_b)
    fresh_b.set_reference_points(X)
    assert copy_b.n_par == fresh_b.n_par == template.n_par + len(groups) * 6
    rng = np.random.default_rng(0)
    z = rng.normal(0.0, 0.3, copy_b.n_par)
    for la, lb in zip(copy_b.linearize(z, X), fresh_b.linearize(z, X), strict=True):
        assert np.array_equal(la.obs, lb.obs) and np.array_equal(la.gidx, lb.gidx)
        np.testing.assert_allclose(la.r, lb.r, rtol=0, atol=1e-9)
        np.testing.assert_allclose(la.J, lb.J, rtol=1e-12, atol=1e-12)
    for (ia, ca, wa), (ib, cb, wb) in zip(copy_b.constraints(), fresh_b.constraints(),
                                          strict=True):
        assert np.array_equal(ia, ib) and wa == wb
        np.testing.assert_allclose(ca, cb, rtol=1e-12)
    # the template keeps its own jitter block
    assert template.jitter is spec_a and template.n_par == copy_b.n_par - len(groups) * 6
    z_a = rng.normal(0.0, 0.3, template.n_par)
    fresh_a = _problem(models, blk, ip, spec_a)
    for la, lb in zip(template.linearize(z_a, X), fresh_a.linearize(z_a, X), strict=True):
        np.testing.assert_allclose(la.J, lb.J, rtol=1e-12, atol=1e-12)
    assert template.constraints() is cons_a  # cached for the same reference points
