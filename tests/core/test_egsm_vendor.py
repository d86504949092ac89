"""Vendor physical-model metadata vs the recovered EGSM (seed Fig. 7) on real files.

Truth: the vendor ephemeris / camera / line time read from the files (checked against the
numbers in the file text, parsed here independently with regular expressions), and the RPC
(the vendor camera model must hit the RPC's ground points). The EGSM's equivalent orbit is
compared with the ephemeris; the bounds are the physics of the recovery stated in issue 4:
along/across-track within metres, the depth along the line of sight weakly determined (and on
WorldView shifted by the refraction in the RPC: 0.1..0.6 km), WorldView f 150..530 ppm long.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from egsm.core.egsm import recover_egsm
from egsm.core.egsm.vendor_meta import (
    compare_with_vendor,
    find_vendor_metadata,
    read_vendor_metadata,
)
from egsm.core.errors import InputError
from egsm.core.rpc.model import RPCModel

RPC_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "rpc"
WV = RPC_DIR / "worldview2/asp_stereo_pair_20140619/wv_mvp_1.xml"
PHR = RPC_DIR / "pleiades/shareloc/dimap_v1_full_metadata/PHRDIMAP_P1BP--2018122638935449CP.XML"


def _tag(text: str, name: str) -> float:
    return float(re.search(rf"<{name}>([^<]+)</{name}>", text).group(1))


@pytest.fixture(scope="module")
def wv():
    if not WV.exists():
        pytest.skip("WorldView-2 XML not present")
    rpc = RPCModel.read(WV)
    return rpc, recover_egsm(rpc), read_vendor_metadata(WV)


def test_maxar_xml_is_read_as_written(wv):
    _, _, meta = wv
    text = WV.read_text()
    assert meta.kind == "maxar-xml" and meta.satellite == "WV02"
    assert meta.eph_t.size == int(_tag(text, "NUMPOINTS"))
    assert meta.focal_px == pytest.approx(_tag(text, "PD") / _tag(text, "DETPITCH"), rel=1e-12)
    # line period: the slope of the TLC (row, time) list, 1 / AVGLINERATE to rounding
    tlc = [[float(v) for v in m.split()] for m in re.findall(r"<TLCLIST>([^<]+)</TLCLIST>", text)]
    (l0, t0), (l1, t1) = tlc[0], tlc[-1]
    assert meta.line_dt == pytest.approx((t1 - t0) / (l1 - l0), rel=1e-9)
    assert meta.line_dt == pytest.approx(1.0 / _tag(text, "AVGLINERATE"), rel=1e-6)
    first = re.search(r"<EPHEMLIST>([^<]+)</EPHEMLIST>", text).group(1).split()
    np.testing.assert_allclose(meta.eph_pos[0], [float(v) for v in first[1:4]], rtol=0, atol=1e-6)
    # the interpolation passes through the nodes and its derivative is the listed velocity
    k = meta.eph_t.size // 2
    np.testing.assert_allclose(meta.position_at(meta.eph_t[k:k + 1])[0], meta.eph_pos[k],
                               atol=1e-6)
    np.testing.assert_allclose(meta.velocity_at(meta.eph_t[k:k + 1])[0], meta.eph_vel[k],
                               atol=1e-6)
    assert find_vendor_metadata(str(WV)) == str(WV)


def test_worldview_egsm_against_the_vendor_model(wv):
    rpc, model, meta = wv
    # the recovery took its time axis from the XML
    assert model.meta["recovery"]["time_source"].startswith("vendor metadata")
    assert model.dt == pytest.approx(meta.line_dt) and model.t0 == pytest.approx(meta.line_t0)
    c = compare_with_vendor(model, meta, rpc)
    # the vendor camera model (ephemeris, quaternions, detector mounting) lands on the RPC's
    # ground points: tens of metres at most (velocity aberration, exposure-time convention)
    assert c.vendor_vs_rpc_m < 50.0
    assert 100.0 < c.f_diff_ppm < 600.0
    along, across, radial = c.position_rms_aca_m
    assert along < 2.0 and across < 2.0
    assert 50.0 < abs(c.position_mean_aca_m[2]) < 700.0
    assert all(math.isfinite(v) and v < 60.0 for v in c.attitude_rms_arcsec)
    assert c.n_lines == 101 and len(c.d_attitude_arcsec) == 101
    d = c.to_dict()
    assert d["kind"] == "maxar-xml" and isinstance(d["position_rms_aca_m"], list)


def test_pleiades_egsm_orbit_against_the_dimap_ephemeris():
    if not PHR.exists():
        pytest.skip("Pleiades DIMAP v1 metadata not present")
    rpc = RPCModel.read(PHR)
    model = recover_egsm(rpc)
    meta = read_vendor_metadata(PHR)
    text = PHR.read_text()
    assert meta.kind == "dimap" and meta.eph_t.size >= 4
    # ECEF positions of the point list (m), velocities replaced by the positions' derivative
    assert 6.9e6 < np.linalg.norm(meta.eph_pos[0]) < 7.2e6
    assert any("velocities" in n for n in meta.notes)
    period_ms = float(re.search(r'<PA_LINE_PERIOD unit="ms">([^<]+)<', text).group(1))
    assert meta.line_dt == pytest.approx(period_ms * 1e-3, rel=1e-12)
    c = compare_with_vendor(model, meta, rpc)
    assert "fitted" in c.timing
    along, across, radial = c.position_rms_aca_m
    assert along < 2.0 and across < 2.0 and radial < 50.0
    # the fitted line period of this resampled system product: positive, below the raw one
    assert 0.0 < c.line_dt_used_s < meta.line_dt


def test_reverse_scan_time_axis():
    """WorldView-1 scanning backwards (TLC times decreasing with the row): negative line
    period; with it the EGSM's along-track position matches the ephemeris."""
    path = RPC_DIR / "worldview1/cosicorr3d/WV1.XML"
    if not path.exists():
        pytest.skip("WV1 XML not present")
    meta = read_vendor_metadata(path)
    assert meta.line_dt < 0
    rpc = RPCModel.read(path)
    c = compare_with_vendor(recover_egsm(rpc), meta, rpc)
    assert c.position_rms_aca_m[0] < 10.0 and c.vendor_vs_rpc_m < 50.0


def test_missing_or_wrong_metadata(tmp_path):
    assert find_vendor_metadata(None) is None
    bad = tmp_path / "x.xml"
    bad.write_text("<root><a>1</a></root>")
    with pytest.raises(InputError, match="no ephemeris"):
        read_vendor_metadata(bad)
    with pytest.raises(InputError, match="cannot read"):
        read_vendor_metadata(tmp_path / "missing.xml")
