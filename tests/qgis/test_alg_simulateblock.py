"""egsm:simulateblock through Processing: outputs, the files it writes (checked with GDAL and the
truth API), parameter validation, cancel and the toolbox's background-thread path."""

from __future__ import annotations

import csv
import os
import time

import numpy as np
import pytest
from osgeo import gdal
from qgis.core import (
    QgsApplication,
    QgsProcessingContext,
    QgsProcessingException,
    QgsProcessingFeedback,
)

ALG = "egsm:simulateblock"


@pytest.fixture(scope="module")
def alg_registered(provider):
    """The algorithm, as the egsm provider registers it."""
    registry = QgsApplication.processingRegistry()
    assert registry.algorithmById(ALG) is not None
    return ALG


def _rows(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_run_small_block(processing, alg_registered, tmp_path):
    out = str(tmp_path / "block")
    t = time.perf_counter()
    res = processing.run(ALG, {"SCENARIO": 2, "SEED": 4, "NOISE_PX": 0.5,
                               "OUTLIER_FRACTION": 0.01, "N_TIE": 300, "OUTPUT_FOLDER": out})
    print(f"egsm:simulateblock worldview2 300 ties: {time.perf_counter() - t:.2f} s")
    assert set(res) == {"OUTPUT_FOLDER", "IMAGES_CSV", "N_OBSERVATIONS"}
    assert res["OUTPUT_FOLDER"] == out
    assert os.path.samefile(res["IMAGES_CSV"], os.path.join(out, "images.csv"))
    images = _rows(res["IMAGES_CSV"])
    assert [r["image_id"] for r in images] == ["WV2_1", "WV2_2"]
    obs = _rows(os.path.join(out, "observations.csv"))
    assert res["N_OBSERVATIONS"] == len(obs)
    assert len({r["point_id"] for r in obs if r["point_id"].startswith("T")}) == 300
    points = _rows(os.path.join(out, "points.csv"))
    assert sum(r["role"] == "control" for r in points) == 20
    for r in images:
        ds = gdal.Open(os.path.join(out, r["path"]))
        assert ds is not None and ds.GetMetadata("RPC")

    # the noise-free truth reproduces the measured coordinates within the simulated noise
    from egsm.core.simulate import load_truth

    block = load_truth(out)
    ob = block.observations
    good = ~ob.outlier
    e = np.r_[ob.sample[good] - ob.sample_true[good], ob.line[good] - ob.line_true[good]]
    assert e.std() == pytest.approx(0.5, rel=0.1)
    assert ob.outlier.sum() == round(0.01 * np.char.startswith(ob.point_id, "T").sum())


def test_same_seed_same_files(processing, alg_registered, tmp_path):
    outs = []
    for k in range(2):
        out = str(tmp_path / f"b{k}")
        processing.run(ALG, {"SCENARIO": 1, "SEED": 9, "N_TIE": 200, "OUTPUT_FOLDER": out})
        outs.append(out)
    for name in ("observations.csv", "points.csv", "images.csv"):
        with open(os.path.join(outs[0], name)) as a, open(os.path.join(outs[1], name)) as b:
            assert a.read() == b.read(), name


def test_scenario_enum_matches_the_core():
    from egsm.core.simulate import SCENARIO_TITLES, SCENARIOS
    from egsm.processing_provider import alg_simulateblock

    assert alg_simulateblock.SCENARIOS == SCENARIOS
    assert list(alg_simulateblock._TITLES) == [SCENARIO_TITLES[s] for s in SCENARIOS]


def test_invalid_parameters(provider, alg_registered, tmp_path):
    alg = QgsApplication.processingRegistry().createAlgorithmById(ALG)
    context = QgsProcessingContext()
    ok, _ = alg.checkParameterValues({"OUTLIER_FRACTION": 0.9,
                                      "OUTPUT_FOLDER": str(tmp_path / "x")}, context)
    assert not ok
    ok, _ = alg.checkParameterValues({"SCENARIO": 7, "OUTPUT_FOLDER": str(tmp_path / "x")},
                                     context)
    assert not ok
    ok, msg = alg.checkParameterValues({"OUTPUT_FOLDER": str(tmp_path / "x")}, context)
    assert ok, msg


def test_cancel(provider, alg_registered, tmp_path):
    alg = QgsApplication.processingRegistry().createAlgorithmById(ALG)
    context, feedback = QgsProcessingContext(), QgsProcessingFeedback()
    feedback.progressChanged.connect(lambda p: feedback.cancel() if p > 10 else None)
    with pytest.raises(QgsProcessingException, match="Cancel"):
        alg.processAlgorithm(
            {"SCENARIO": 0, "SEED": 0, "NOISE_PX": 0.3, "OUTLIER_FRACTION": 0.0, "N_TIE": 200,
             "OUTPUT_FOLDER": str(tmp_path / "c")}, context, feedback)


def test_background_task(provider, alg_registered, task_runner, tmp_path):
    """The toolbox dialog's path: processAlgorithm on a worker thread of the task manager."""
    out = str(tmp_path / "bg")
    params = {"SCENARIO": 1, "SEED": 1, "N_TIE": 100, "OUTPUT_FOLDER": out}
    done = task_runner(ALG, params, timeout_s=120)
    assert done.get("ok") is True, done
    assert done["results"]["N_OBSERVATIONS"] >= 200
    ds = gdal.Open(os.path.join(out, "images", "PHR_1.tif"))
    assert (ds.RasterXSize, ds.RasterYSize) == (6000, 6000) and ds.GetMetadata("RPC")
