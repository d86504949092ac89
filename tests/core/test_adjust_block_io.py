"""Block I/O of the adjustment: exchange-format folder, in-memory block, clear errors, drops."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from egsm.core.adjustment import Block, adjust_block, read_block
from egsm.core.adjustment.rfm_affine import RpcAffineModel
from egsm.core.errors import InputError
from egsm.core.simulate import simulate_block


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    out = tmp_path_factory.mktemp("blk")
    return simulate_block("zy3", out, seed=3, n_tie=400, n_gcp=6, n_check=6)


def test_read_block_matches_simulator(sim):
    blk = read_block(sim.block_dir)
    assert blk.image_ids == sim.image_ids
    assert blk.n_observations == sim.n_observations
    np.testing.assert_allclose(blk.obs_sample, sim.observations.sample, atol=1e-6)
    assert set(blk.pt_role) == {"control", "check"}
    assert int(np.sum(blk.pt_role == "control")) == 6
    # the RPC of each image projects the true points near the true coordinates (vendor biases
    # of a few px only)
    ob = sim.observations
    pi = sim.points.index()
    r = np.array([pi[p] for p in ob.point_id])
    for im in blk.images:
        m = ob.image_id == im.image_id
        s, l_ = im.rpc.project(sim.points.lon[r[m]], sim.points.lat[r[m]],
                               sim.points.height[r[m]])
        assert np.median(np.hypot(s - ob.sample_true[m], l_ - ob.line_true[m])) < 20.0


def test_missing_column_is_named(sim, tmp_path):
    import shutil

    d = tmp_path / "b"
    shutil.copytree(sim.block_dir, d)
    text = (d / "observations.csv").read_text().replace("point_id,", "pid,", 1)
    (d / "observations.csv").write_text(text)
    with pytest.raises(InputError, match="point_id"):
        read_block(d)


def test_drops_are_counted(sim):
    blk = Block.from_simulated(sim)
    n = blk.n_observations
    extra = Block(blk.images,
                  np.r_[blk.obs_point, ["X1", "X2", "X3", "X3"]],
                  np.r_[blk.obs_image, ["NOPE", blk.images[0].image_id,
                                        blk.images[0].image_id, blk.images[1].image_id]],
                  np.r_[blk.obs_sample, [10.0, 10.0, -50.0, 10.0]],
                  np.r_[blk.obs_line, [10.0, 10.0, 10.0, 10.0]],
                  np.r_[blk.obs_sigma, [0.3] * 4], blk.pt_id, blk.pt_lon, blk.pt_lat,
                  blk.pt_h, blk.pt_role, blk.pt_sigma_xy, blk.pt_sigma_h)
    v = extra.validated()
    assert v.drops["unknown_image"] == 1
    assert v.drops["outside_image"] == 1
    # X2 alone in one image, X3 left with one valid observation
    assert v.drops["single_image_point"] == 2
    assert v.n_observations == n
    assert any("unknown" in m for m in v.messages)


def test_unknown_control_id(sim):
    with pytest.raises(InputError, match="not in the block"):
        adjust_block(sim, "rfm-affine", control=["NOPE"])


def test_rfm_affine_folding_is_exact(sim):
    iid = sim.image_ids[0]
    rpc = sim.vendor_rpc(iid)
    w, h = sim.true_model(iid).width, sim.true_model(iid).height
    lon = np.linspace(*sim.scenario.region[0::2], 50)
    lat = np.linspace(*sim.scenario.region[1::2], 50)
    hh = np.full(50, 400.0)
    shift = RpcAffineModel(iid, rpc, (3.2, 0, 0, -7.5, 0, 0), w, h)
    s0, l0 = shift.project(lon, lat, hh)
    s1, l1 = shift.folded_rpc().project(lon, lat, hh)
    np.testing.assert_allclose(np.c_[s1, l1], np.c_[s0, l0], atol=1e-7)
    same_den = dataclasses.replace(rpc, samp_den=rpc.line_den)
    full = RpcAffineModel(iid, same_den, (3.2, 1.5, -0.7, -7.5, 0.4, 2.1), w, h)
    s0, l0 = full.project(lon, lat, hh)
    s1, l1 = full.folded_rpc().project(lon, lat, hh)
    np.testing.assert_allclose(np.c_[s1, l1], np.c_[s0, l0], atol=1e-6)
    if not np.allclose(rpc.line_den, rpc.samp_den):
        assert RpcAffineModel(iid, rpc, (1, 1, 1, 1, 1, 1), w, h).folded_rpc() is None
