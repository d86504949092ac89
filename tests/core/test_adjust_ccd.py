"""CCD joints from residuals (core.adjustment.ccd): the free step search and the a-priori
positions of equal-chip layouts, on synthetic residuals with known steps."""

from __future__ import annotations

import numpy as np

from egsm.core.adjustment import ccd

W = 5120.0


def residuals(steps: dict[float, float], n: int = 20000, seed: int = 0):
    """Samples uniform over the CCD; residuals N(0, 0.3) plus a line-residual step of each
    size at each joint (a cumulative staircase, as a butted CCD gives)."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(0.0, W, n)
    r = rng.normal(0.0, 0.3, (n, 2))
    for j, h in steps.items():
        r[s >= j, 1] += h
    return s, r


def test_layouts_through_a_joint():
    lays = ccd.equal_layouts([1280.0], W)
    assert [1280.0, 2560.0, 3840.0] in lays  # 4 chips
    assert all(min(abs(np.array(lay) - 1280.0)) <= 8.0 for lay in lays)
    assert [2560.0] not in lays  # 2 chips do not have a joint at 1280
    assert ccd.equal_layouts([1280.0, 2000.0], W) == []
    assert ccd.equal_layouts([], W) == []


def test_weak_joints_confirmed_at_layout_positions():
    s, r = residuals({1280.0: 0.5, 2560.0: 0.08, 3840.0: 0.08})
    free, stats = ccd.detect_joints(s, r, W, threshold=20.0)
    assert len(free) == 1 and abs(free[0] - 1280.0) <= 2.0, stats  # the weak ones are missed
    conf = ccd.confirm_joints(s, r, [2560.0, 3840.0], W)
    assert [round(j / 10) * 10 for j, _ in conf] == [2560, 3840], conf
    assert all(c > 9.0 for _, c in conf)


def test_no_joint_confirmed_in_noise():
    s, r = residuals({}, seed=3)
    assert ccd.detect_joints(s, r, W, threshold=20.0)[0] == []
    assert ccd.confirm_joints(s, r, [1280.0, 2560.0, 3840.0], W) == []
