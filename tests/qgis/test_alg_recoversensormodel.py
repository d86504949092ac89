"""egsm:recoversensormodel through Processing: JSON per image checked against the input RPC,
the HTML report, numeric outputs, refused frame inputs and clean errors."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from qgis.core import (
    QgsApplication,
    QgsProcessingContext,
    QgsProcessingException,
    QgsProcessingFeedback,
)

RPC_DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "rpc"

ALG = "egsm:recoversensormodel"
SKYSAT = "skysat/rpcm/20191015_073816_ssc1d3_0011_basic_l1a_panchromatic_dn_RPC.TXT"


@pytest.fixture(scope="module")
def alg_registered(provider):
    assert QgsApplication.processingRegistry().algorithmById(ALG) is not None
    return ALG


@pytest.fixture(scope="module")
def rpc_files(tmp_path_factory):
    """Two simulated vendor RPCs written as _RPC.TXT files (independent of the shared data)."""
    from egsm.core.simulate import simulate_block

    block = simulate_block("zy3", None, seed=2, n_tie=20, n_gcp=2, n_check=2, n_strips=1)
    d = tmp_path_factory.mktemp("rpcs")
    out = {}
    for iid in ("S1_NAD", "S1_FWD"):
        p = str(d / f"{iid}_RPC.TXT")
        block.vendor_rpc(iid).write(p)
        out[iid] = p
    return out


def _run(params):
    alg = QgsApplication.processingRegistry().createAlgorithmById(ALG)
    context, feedback = QgsProcessingContext(), QgsProcessingFeedback()
    ok, msg = alg.checkParameterValues(params, context)
    assert ok, msg
    return alg.run(params, context, feedback)


def _process(params):
    """processAlgorithm directly: core errors must surface as QgsProcessingException."""
    alg = QgsApplication.processingRegistry().createAlgorithmById(ALG)
    alg.initAlgorithm()
    return alg.processAlgorithm(params, QgsProcessingContext(), QgsProcessingFeedback())


def test_recover_two_images(alg_registered, rpc_files, tmp_path):
    from egsm.core.egsm import EgsmModel
    from egsm.core.rpc.model import RPCModel

    out = str(tmp_path / "out")
    report = str(tmp_path / "out" / "report.html")
    inputs = list(rpc_files.values())
    if (RPC_DATA / SKYSAT).exists():
        inputs.append(str(RPC_DATA / SKYSAT))  # a frame camera: refused, listed in the report
    res, ok = _run({"INPUT": inputs, "OUTPUT_FOLDER": out, "REPORT": report})
    assert ok, res
    assert res["N_MODELS"] == 2
    assert 0 <= res["RMSE_LINE_MAX"] < 1e-3 and 0 <= res["RMSE_SAMPLE_MAX"] < 1e-3
    for iid, path in rpc_files.items():
        js = os.path.join(out, f"{iid}_RPC_egsm.json")
        with open(js, encoding="utf-8") as fh:
            assert json.load(fh)["format"] == "egsm-model/1"
        model = EgsmModel.read_json(js)
        rpc = RPCModel.read(path)
        w, h = rpc.raster_size()
        s, line = np.meshgrid(np.linspace(1, w - 1, 9), np.linspace(1, h - 1, 9))
        lon, lat = rpc.localize(s, line, 500.0)
        s2, l2 = model.project(lon, lat, 500.0)
        assert np.max(np.abs(s2 - s)) < 1e-3 and np.max(np.abs(l2 - line)) < 1e-3
    html = open(report, encoding="utf-8").read()
    assert "Table III" in html and "data:image/png;base64," in html
    if len(inputs) == 3:
        assert "frame camera" in html


def test_only_frames_is_a_clean_error(alg_registered, tmp_path):
    path = RPC_DATA / SKYSAT
    if not path.exists():
        pytest.skip("SkySat RPC not present")
    with pytest.raises(QgsProcessingException, match="frame camera"):
        _process({"INPUT": [str(path)], "OUTPUT_FOLDER": str(tmp_path / "o"), "REPORT": ""})


def test_missing_input_is_a_clean_error(alg_registered, tmp_path):
    with pytest.raises(QgsProcessingException, match="not found"):
        _process({"INPUT": [str(tmp_path / "nope_RPC.TXT")],
                  "OUTPUT_FOLDER": str(tmp_path / "o")})


def test_line_delay_option_on_a_refined_zy3_rpc(alg_registered, tmp_path):
    """LINE_DELAY (advanced enum): automatic finds the delay of a WHU-TLC ZY-3 RPC (rows whose
    rays miss by ~20 m), None leaves it out and the Table III RMSE gets worse."""
    from egsm.core.egsm import EgsmModel

    path = RPC_DATA / "zy3_tlc/whu_tlc_satmvs_re/rpc/0/base0126block0066.rpc"
    if not path.exists():
        pytest.skip("ZY-3 RPC not present")
    alg = QgsApplication.processingRegistry().algorithmById(ALG)
    assert alg.parameterDefinition("LINE_DELAY").defaultValue() == 0
    rmse = {}
    for opt in (0, 2):
        out = str(tmp_path / f"o{opt}")
        res, ok = _run({"INPUT": [str(path)], "OUTPUT_FOLDER": out, "REPORT": "",
                        "LINE_DELAY": opt})
        assert ok, res
        model = EgsmModel.read_json(os.path.join(out, "base0126block0066_egsm.json"))
        assert model.has_line_delay == (opt == 0)
        rmse[opt] = res["RMSE_LINE_MAX"]
    assert rmse[0] < 0.005 < rmse[2]
