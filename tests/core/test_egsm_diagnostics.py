"""RPC self-consistency diagnostics and classification.

- A simulator vendor RPC (fitted to a perfect push-broom model) has rays that meet per scan line
  and are straight: class ``pushbroom-l1``.
- The same RPC with a twist (line depends on lon x height: the rays of a scan line no longer
  meet) or a bend (sample depends on height^2: curved rays), of a size computed here from the
  RPC's scales, is ``inconsistent``; the recovery can refuse it.
- SkySat frames: ``frame``; a map-projected product (IKONOS "Geo" in GDAL's autotest data):
  ``map-projected``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from egsm.core.egsm import recover_egsm, rpc_diagnostics
from egsm.core.errors import InputError
from egsm.core.rpc.model import RPCModel
from egsm.core.simulate import simulate_block

RPC_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "rpc"


@pytest.fixture(scope="module")
def rpc():
    return simulate_block("pleiades", None, seed=2, n_tie=20, n_gcp=2, n_check=2).vendor_rpc(
        "PHR_2")


def test_clean_pushbroom(rpc):
    d = rpc_diagnostics(rpc)
    assert d.classification == "pushbroom-l1"
    assert d.los_miss_max_m < 0.01  # 1e-6 px fit error x 0.7 m GSD, far below 1 cm
    assert d.ray_curvature_max_px < 1e-3
    assert 0.9 < d.centre_travel_ratio < 3.0
    # across the rays the centres travel as much as in total (near-nadir scan: the depth
    # scatter of the intersections is along the rays)
    assert d.centre_travel_perp_ratio == pytest.approx(d.centre_travel_ratio, rel=0.2)
    assert d.gsd_sample_m == pytest.approx(0.7, rel=0.2)
    assert not d.crop_refit
    assert d.to_dict()["classification"] == "pushbroom-l1"


def _twisted(rpc, eps):
    """line += eps * L * H (normalised lon x height): the rays of a scan line no longer meet."""
    num = rpc.line_num.copy()
    num[5] += eps * rpc.line_den[0]
    return replace(rpc, line_num=num)


def test_twisted_rays_are_inconsistent(rpc):
    # a twist of 2e-4 px per unit L*H displaces the corner rays of a line along track by
    # ~+-2e-4 * LINE_SCALE px between the box's lowest and highest heights: metres here
    bad = _twisted(rpc, 2e-4)
    d = rpc_diagnostics(bad)
    assert d.classification == "inconsistent"
    assert d.los_miss_max_m > 1.0
    assert any("do not meet" in n for n in d.notes)
    with pytest.raises(InputError, match="not a consistent"):
        recover_egsm(bad, allow_inconsistent=False)
    model = recover_egsm(bad)  # allowed, but it says so
    assert model.meta["recovery"]["class"] == "inconsistent"
    # a gross twist: no push-broom model reproduces it, the recovery refuses it
    with pytest.raises(InputError, match="no push-broom EGSM"):
        recover_egsm(_twisted(rpc, 0.05))


def test_curved_rays_are_inconsistent(rpc):
    num = rpc.samp_num.copy()
    num[9] += 0.1 / rpc.samp_scale * rpc.samp_den[0]  # sample += 0.1 px * H^2
    d = rpc_diagnostics(replace(rpc, samp_num=num))
    assert d.classification == "inconsistent"
    assert d.ray_curvature_max_px == pytest.approx(0.1, rel=0.1)


def _read(rel: str) -> RPCModel:
    path = RPC_DIR / rel
    if not path.exists():
        pytest.skip(f"{path} not present")
    return RPCModel.read(path)


@pytest.mark.parametrize("rel", [
    "skysat/rpcm/20191015_073816_ssc1d3_0011_basic_l1a_panchromatic_dn_RPC.TXT",
    "skysat/sat_bundleadjust/morenci_mine/rpcs/20190128_204710_ssc6d2_0008_basic_panchromatic_dn.rpc",
])
def test_skysat_is_frame(rel):
    d = rpc_diagnostics(_read(rel))
    assert d.classification == "frame", d
    assert d.centre_travel_ratio < 0.2


def test_map_projected_product():
    d = rpc_diagnostics(_read("ikonos/gdal_autotest_md_ge/md_ge_rgb_0010000_rpc.txt"))
    assert d.classification == "map-projected", d
    assert abs(d.axis_angle_deg - 90.0) < 0.05 and abs(d.gsd_ratio - 1.0) < 2e-3


def test_real_pleiades_is_pushbroom():
    d = rpc_diagnostics(_read(
        "pleiades/s2p_history/calanques/RPC_PHR1A_P_201304171037198_SEN_616226101-001.XML"))
    assert d.classification == "pushbroom-l1"
    assert np.isfinite(d.intersection_eig_ratio) and d.intersection_eig_ratio > 10


def test_crop_raster_gets_its_own_nodes():
    """A 500x500 crop in the corner of a 42000x36000 validity domain: the diagnostics' grid
    has lines and samples inside the raster (the recovery weights them)."""
    from egsm.core.egsm.diagnostics import analyse_rpc

    path = RPC_DIR / "worldview3/shareloc_buenos_aires/wv3_20.NTF"
    if not path.exists():
        pytest.skip("crop not present")
    rpc = RPCModel.read(path)
    _, grid, _ = analyse_rpc(rpc)
    w, h = rpc.raster_size()
    assert np.count_nonzero((grid.samples >= 0) & (grid.samples <= w)) >= 9
    assert np.count_nonzero((grid.lines >= 0) & (grid.lines <= h)) >= 9
