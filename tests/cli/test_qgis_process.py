"""egsm through headless qgis_process (scripts/qgis_process.sh), as CI and users run it."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
from osgeo import ogr

REPO = Path(__file__).resolve().parents[2]
WRAPPER = REPO / "scripts" / "qgis_process.sh"
RPC_DATA = REPO.parent / "shared" / "data" / "rpc"
ALOS_TIF = RPC_DATA / "alos_avnir2" / "gdal_autotest" / "IMG-md_alos.tif"
WV3_RPB = RPC_DATA / "worldview3" / "gdal_autotest" / "md_dg.RPB"

pytestmark = pytest.mark.skipif(
    not Path("/usr/bin/qgis_process.bin").exists(), reason="qgis_process.bin not installed"
)


@pytest.fixture(scope="module")
def qgis_env(tmp_path_factory):
    """Environment with a fresh private QGIS profile for this module."""
    env = dict(os.environ)
    env["QGIS_CUSTOM_CONFIG_PATH"] = str(tmp_path_factory.mktemp("qgis-profile"))
    return env


@pytest.fixture(scope="module")
def rpc_files():
    if not (ALOS_TIF.is_file() and WV3_RPB.is_file()):
        pytest.skip(f"shared RPC test data not found under {RPC_DATA}")
    return [ALOS_TIF, WV3_RPB]


def qgis_process(env, *args, timeout=300):
    return subprocess.run(["bash", str(WRAPPER), *map(str, args)], env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_list_shows_provider(qgis_env):
    proc = qgis_process(qgis_env, "list")
    assert proc.returncode == 0, proc.stderr
    assert "egsm:rpcfootprint" in proc.stdout
    ini = Path(qgis_env["QGIS_CUSTOM_CONFIG_PATH"]) / "profiles/default/QGIS/QGIS3.ini"
    assert "egsm=true" in ini.read_text()  # enabled once, in the private profile only


def test_help(qgis_env):
    proc = qgis_process(qgis_env, "help", "egsm:rpcfootprint")
    assert proc.returncode == 0, proc.stderr
    for name in ("INPUT", "HEIGHT", "DEM", "DEM_DATUM", "OUTPUT"):
        assert f"{name}:" in proc.stdout


def test_json_run(qgis_env, rpc_files, tmp_path):
    out = tmp_path / "footprints.gpkg"
    proc = qgis_process(qgis_env, "--json", "run", "egsm:rpcfootprint", "--",
                        *(f"INPUT={p}" for p in rpc_files), "HEIGHT=100", f"OUTPUT={out}")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["algorithm_details"]["id"] == "egsm:rpcfootprint"
    assert Path(report["results"]["OUTPUT"]) == out

    ds = ogr.Open(str(out))
    assert ds is not None
    layer = ds.GetLayer(0)
    assert layer.GetFeatureCount() == 2
    assert layer.GetGeomType() in (ogr.wkbPolygon, ogr.wkbPolygon25D)
    assert layer.GetSpatialRef().GetAuthorityCode(None) == "4326"
    sources = sorted(f.GetField("source") for f in layer)
    assert sources == sorted(str(p) for p in rpc_files)
    for feat in layer:
        assert feat.GetField("h_ref") == pytest.approx(100.0)


def _bad_input(tmp_path, kind):
    bad = tmp_path / ("missing.tif" if kind == "missing" else "plain.txt")
    if kind == "not_rpc":
        bad.write_text("not an RPC\n")
    return bad


@pytest.mark.parametrize("kind", ["missing", "not_rpc"])
def test_bad_input_is_a_clean_error(qgis_env, tmp_path, kind):
    bad = _bad_input(tmp_path, kind)
    proc = qgis_process(qgis_env, "run", "egsm:rpcfootprint", "--", f"INPUT={bad}",
                        f"OUTPUT={tmp_path / 'fp.gpkg'}")
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    error_lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("ERROR:")]
    assert error_lines and bad.name in error_lines[0], proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    assert not (tmp_path / "fp.gpkg").exists()


@pytest.mark.parametrize("kind", ["missing", "not_rpc"])
def test_bad_input_json_mode(qgis_env, tmp_path, kind):
    """With --json, 3.22 prints the bare message (no ERROR: prefix) on stderr, nothing on stdout."""
    bad = _bad_input(tmp_path, kind)
    proc = qgis_process(qgis_env, "--json", "run", "egsm:rpcfootprint", "--", f"INPUT={bad}",
                        f"OUTPUT={tmp_path / 'fp.gpkg'}")
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    assert proc.stdout.strip() == ""
    assert bad.name in proc.stderr
    assert "Traceback" not in proc.stderr
