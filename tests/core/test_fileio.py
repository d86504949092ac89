"""The one atomic-output convention of the core (egsm.core.fileio)."""

from __future__ import annotations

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
