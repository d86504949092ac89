"""The shipped model resources/models/egsm_pipeline.model3 (recovery -> adjustment -> regeneration
-> ortho) runs headless through qgis_process and its ortho lands on the truth orthophoto."""

from __future__ import annotations

import csv
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
QP = REPO / "scripts" / "qgis_process.sh"
MODEL = REPO / "resources" / "models" / "egsm_pipeline.model3"


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    from egsm.core.simulate import simulate_block

    out = tmp_path_factory.mktemp("pair")
    simulate_block("rendered_pair", out, seed=2, width=640, lines=640, n_tie=300, n_gcp=8,
                   n_check=8, noise_px=0.1, render=True)
    return out


def test_model_file_is_the_generated_one(tmp_path):
    """The committed .model3 is what scripts/make_model.py generates (no hand edits drift)."""
    out = tmp_path / "m.model3"
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    r = subprocess.run([str(REPO / ".venv" / "bin" / "python"), str(REPO / "scripts" /
                        "make_model.py"), str(out)], capture_output=True, text=True, env=env,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    # Qt writes XML attributes in hash order: compare canonical XML (C14N sorts attributes)
    from xml.etree.ElementTree import canonicalize

    assert canonicalize(from_file=str(out), strip_text=True) == canonicalize(
        from_file=str(MODEL), strip_text=True)


def test_model_runs_through_qgis_process(pair, tmp_path):
    with open(pair / "images.csv", newline="") as fh:
        images = [str(pair / r["path"]) for r in csv.DictReader(fh)]
    args = [str(QP), "run", str(MODEL), "--json", "--"]
    args += [f"images={p}" for p in images]
    ortho = tmp_path / "ortho.tif"
    args += [f"block={pair}", f"image={images[0]}", f"dem={pair / 'dem.tif'}",
             f"recover:recovered_models={tmp_path / 'rec'}",
             f"adjust:adjusted_models={tmp_path / 'adj'}",
             f"regen:refined_rpcs={tmp_path / 'rpc'}", f"ortho:orthoimage={ortho}"]
    r = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout)["results"]
    assert Path(res["ortho:orthoimage"]).exists()
    assert sorted(p.name for p in (tmp_path / "rec").glob("*_egsm.json")) == \
        sorted(Path(p).stem + "_egsm.json" for p in images)
    assert (tmp_path / "rpc" / (Path(images[0]).stem + "_RPC.TXT")).exists()
    # the ortho made with the adjusted geometry sits on the truth orthophoto (independent truth)
    from osgeo import gdal

    from egsm.core.ortho.measure import measure_misregistration

    truth_ds = gdal.Open(str(pair / "truth" / "orthophoto.tif"))
    warped = gdal.Warp("", str(ortho), format="MEM", outputBounds=_bounds(truth_ds),
                       width=truth_ds.RasterXSize, height=truth_ds.RasterYSize,
                       dstSRS=truth_ds.GetProjection(), resampleAlg="cubic")
    a = truth_ds.ReadAsArray().astype(float)
    b = warped.ReadAsArray().astype(float)
    m = measure_misregistration(a, b, window=96, smooth_sigma=1.0)
    assert m.n >= 4
    # the vendor RPC of this pair is ~7 px off (measured the same way); the model's chain must
    # bring the ortho to a few tenths of a pixel (two resamplings here: ortho + test warp)
    assert m.rms < 0.3 and m.max < 0.6, (m.rms, m.max)
    assert np.isfinite(m.max)


def _bounds(ds):
    g = ds.GetGeoTransform()
    return (g[0], g[3] + g[5] * ds.RasterYSize, g[0] + g[1] * ds.RasterXSize, g[3])
