"""The one atomic-output convention of the core (egsm.core.fileio)."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import pytest

from egsm.core.errors import InputError
from egsm.core.fileio import TEMP_MARKER, atomic_write_text, temp_path


def test_temp_path_is_hidden_beside_and_keeps_the_extension(tmp_path):
    t = temp_path(tmp_path / "scene_grid.tif")
    assert t.parent == tmp_path and t.name.startswith(".scene_grid" + TEMP_MARKER)
    assert t.suffix == ".tif" and t != temp_path(tmp_path / "scene_grid.tif")


def test_atomic_write_replaces_and_leaves_no_temp(tmp_path):
    target = tmp_path / "a_RPC.TXT"
    target.write_text("old\n")
    atomic_write_text(target, "LINE_OFF: 1\n", encoding="ascii")
    assert target.read_bytes() == b"LINE_OFF: 1\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a_RPC.TXT"]


def test_atomic_write_errors_name_the_file_and_clean_up(tmp_path):
    missing = tmp_path / "no_such_folder" / "x.csv"
    with pytest.raises(InputError, match="no_such_folder/x.csv: cannot write"):
        atomic_write_text(missing, "a\n")
    target = tmp_path / "b.txt"
    with pytest.raises(UnicodeEncodeError):
        atomic_write_text(target, "h\u00e9ight\n", encoding="ascii")
    assert list(tmp_path.iterdir()) == []


def test_atomic_gpkg_layer_writes_or_leaves_nothing(tmp_path):
    from osgeo import ogr

    from egsm.core.fileio import atomic_gpkg_layer

    path = tmp_path / "pts.gpkg"
    with atomic_gpkg_layer(path, "pts", ogr.wkbPoint, [("v", ogr.OFTReal)]) as lyr:
        for k in range(3):
            f = ogr.Feature(lyr.GetLayerDefn())
            f.SetField("v", float(k))
            g = ogr.Geometry(ogr.wkbPoint)
            g.AddPoint_2D(10.0 + k, 45.0)
            f.SetGeometry(g)
            lyr.CreateFeature(f)
    ds = ogr.Open(str(path))
    layer = ds.GetLayer("pts")
    assert layer.GetFeatureCount() == 3
    assert layer.GetExtent() == (10.0, 12.0, 45.0, 45.0)  # lon/lat axis order
    del layer, ds
    bad = tmp_path / "bad.gpkg"
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_gpkg_layer(bad, "pts", ogr.wkbPoint, []):
            raise RuntimeError("boom")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pts.gpkg"]


def test_atomic_output_moves_declared_sidecars_and_cleans_up(tmp_path):
    from osgeo import gdal

    from egsm.core.fileio import atomic_output

    target = tmp_path / "grid.tif"
    with atomic_output(target, sidecars=(".aux.xml",)) as tmp:
        # a baseline TIFF has no GDAL metadata tag: GDAL puts the item in a PAM .aux.xml
        ds = gdal.GetDriverByName("GTiff").Create(tmp, 4, 3, 1, gdal.GDT_Float32,
                                                  ["PROFILE=BASELINE"])
        ds.GetRasterBand(1).Fill(2.5)
        ds.SetMetadataItem("NOTE", "in the PAM sidecar", "egsm_domain")
        ds = None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.tif", "grid.tif.aux.xml"]
    ds = gdal.Open(str(target))
    assert ds.GetMetadataItem("NOTE", "egsm_domain") == "in the PAM sidecar"
    assert ds.GetRasterBand(1).ReadAsArray().min() == 2.5
    ds = None
    # without sidecars the output is renamed alone; on error main file and sidecars are removed
    with atomic_output(tmp_path / "a.txt") as tmp:
        open(tmp, "w").write("a\n")
    bad = tmp_path / "bad.tif"
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_output(bad, sidecars=(".aux.xml", ".ovr")) as tmp:
            for suffix in ("", ".aux.xml", ".ovr"):
                open(tmp + suffix, "w").write("partial\n")
            raise RuntimeError("boom")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "grid.tif", "grid.tif.aux.xml"]


def _open_files() -> set[str]:
    """Paths this process holds open (Linux /proc)."""
    fd = Path("/proc/self/fd")
    out = set()
    for f in fd.iterdir():
        with contextlib.suppress(OSError):
            out.add(os.readlink(f))
    return out


def test_atomic_gpkg_several_layers_closed_before_the_rename(tmp_path, monkeypatch):
    from osgeo import ogr

    from egsm.core import fileio
    from egsm.core.fileio import atomic_gpkg, wgs84_lonlat_srs

    renamed = []
    if Path("/proc/self/fd").is_dir():  # the GeoPackage must be closed when it is renamed
        real_replace = os.replace

        def replace(src, dst):
            renamed.append(os.fspath(src) in _open_files())
            real_replace(src, dst)

        monkeypatch.setattr(fileio.os, "replace", replace)
    path = tmp_path / "two.gpkg"
    with atomic_gpkg(path) as ds:
        held = ds  # a reference the caller keeps: the GeoPackage is closed all the same
        for name, n in (("a", 2), ("b", 5)):
            lyr = ds.CreateLayer(name, wgs84_lonlat_srs(), ogr.wkbPoint)
            lyr.CreateField(ogr.FieldDefn("k", ogr.OFTInteger))
            ds.StartTransaction()
            for k in range(n):
                f = ogr.Feature(lyr.GetLayerDefn())
                f.SetField("k", k)
                g = ogr.Geometry(ogr.wkbPoint)
                g.AddPoint_2D(-81.6 + k, 30.3)
                f.SetGeometry(g)
                lyr.CreateFeature(f)
            ds.CommitTransaction()
    assert renamed in ([], [False])
    del held, lyr, ds
    assert [p.name for p in tmp_path.iterdir()] == ["two.gpkg"]
    out = ogr.Open(str(path))
    assert [out.GetLayer(i).GetName() for i in range(out.GetLayerCount())] == ["a", "b"]
    assert out.GetLayer("b").GetFeatureCount() == 5
    assert out.GetLayer("b").GetExtent() == (-81.6, -77.6, 30.3, 30.3)  # lon/lat order
    del out
    with pytest.raises(ValueError, match="half-way"):
        with atomic_gpkg(tmp_path / "bad.gpkg") as ds:
            ds.CreateLayer("a", wgs84_lonlat_srs(), ogr.wkbPoint)
            raise ValueError("half-way")
    assert [p.name for p in tmp_path.iterdir()] == ["two.gpkg"]
