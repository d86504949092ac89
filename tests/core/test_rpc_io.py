"""RPC readers against GDAL and against independent truth, on every file of ../shared/data/rpc.

Truth used here (never our own output):
- GDAL 3.6's own reading (``GetMetadata('RPC')``) of every raster, and of every sidecar through a
  dummy raster built *by this test* (naming rules of GDAL's metadata readers);
- GDAL's Pleiades metadata reader (``IMG_<x>_R1C1.tif`` + ``RPC_<x>.XML``) for every DIMAP RPC;
- the RPC files' own direct (image->ground) models, and CNES localisation grids (rigorous model
  sampled at several heights) for DIMAP;
- the DIMAP v3 product file's corner vertices (``PIXEL_ORIGIN`` 1) for Pleiades Neo;
- other files of the same image in another format (DIMAP XML vs .geom vs Euclidium vs GeoTIFF,
  rpcm JSON vs GeoTIFF, orthority YAML vs GeoTIFF, VisSat JSON vs rpcm JSON);
- hand-checked values read off the files.
"""

from __future__ import annotations

import csv
import fnmatch
import os
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest

gdal = pytest.importorskip("osgeo.gdal")

from egsm.core.errors import EgsmError, InputError, RPCFormatError  # noqa: E402
from egsm.core.rpc.io import (  # noqa: E402
    SUPPORTED_FORMATS,
    UNSUPPORTED,
    read_rpc_source,
    read_rpc_sources,
)

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "rpc"
HAVE_DATA = (DATA / "VERIFY.tsv").is_file()
needs_data = pytest.mark.skipif(not HAVE_DATA, reason="../shared/data/rpc is not present")

SCALARS = ("LINE_OFF", "SAMP_OFF", "LAT_OFF", "LONG_OFF", "HEIGHT_OFF",
           "LINE_SCALE", "SAMP_SCALE", "LAT_SCALE", "LONG_SCALE", "HEIGHT_SCALE")
COEFFS = ("LINE_NUM_COEFF", "LINE_DEN_COEFF", "SAMP_NUM_COEFF", "SAMP_DEN_COEFF")

# B = GDAL/RPC00B term order, written out independently of the production tables.
B_TERMS = ["1", "L", "P", "H", "LP", "LH", "PH", "LL", "PP", "HH", "PLH", "LLL", "LPP", "LHH",
           "LLP", "PPP", "PHH", "LLH", "PPH", "HHH"]


def _verify_rows() -> list[dict[str, str]]:
    if not HAVE_DATA:
        return []
    with open(DATA / "VERIFY.tsv", newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f, delimiter="\t"))


ROWS = _verify_rows()
ALL_FILES = sorted(
    str(p.relative_to(DATA)) for p in DATA.rglob("*")
    if p.is_file() and p.name not in ("SOURCES.md", "VERIFY.tsv")
) if HAVE_DATA else []


def _carries_rpc(row: dict[str, str]) -> bool:
    return row["gdal"].startswith("RPC ok") or row["ours"].strip() != ""


RPC_FILES = {r["path"] for r in ROWS if _carries_rpc(r)}


def _unsupported(rel: str) -> bool:
    return any(fnmatch.fnmatch(rel, pat) for pat in UNSUPPORTED)


# ---------------------------------------------------------------------- independent helpers
_NUM = re.compile(r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)")


def num(value: str) -> float:
    """GDAL's CPLAtof on a metadata value: the leading number (units such as 'pixels' ignored)."""
    m = _NUM.match(value)
    assert m, value
    return float(m.group(1))


def floats(md: dict[str, str]) -> dict[str, np.ndarray]:
    out = {}
    for k, v in md.items():
        if k in COEFFS:
            out[k] = np.array([num(t) for t in v.split()], dtype=float)
        else:
            out[k] = np.array([num(v)])
    return out


def assert_same_rpc(ours: dict[str, str], ref: dict[str, str], rel: float = 0.0,
                    keys: tuple[str, ...] | None = None) -> None:
    a, b = floats(ours), floats(ref)
    for k in keys or sorted(set(a) | set(b)):
        assert k in a and k in b, f"{k}: ours {k in a}, reference {k in b}"
        assert a[k].shape == b[k].shape, k
        tol = rel * np.maximum(np.abs(b[k]), 1e-300)
        assert np.all(np.abs(a[k] - b[k]) <= tol), (k, a[k], b[k])


def gdal_read_beside_dummy(tmp: Path, sidecar: Path, image_name: str, sidecar_name: str,
                           extra: dict[str, Path] | None = None) -> dict[str, str]:
    """GDAL's RPC domain of a 1x1 GeoTIFF ``image_name`` beside ``sidecar`` (``sidecar_name``)."""
    tmp.mkdir(parents=True, exist_ok=True)
    ds = gdal.GetDriverByName("GTiff").Create(str(tmp / image_name), 1, 1, 1, gdal.GDT_Byte)
    ds = None
    os.symlink(sidecar, tmp / sidecar_name)
    for name, target in (extra or {}).items():
        if isinstance(target, Path):
            os.symlink(target, tmp / name)
        else:
            (tmp / name).write_text(target)
    ds = gdal.Open(str(tmp / image_name))
    md = dict(ds.GetMetadata("RPC") or {})
    ds = None
    return md


def gdal_sidecar_reading(tmp: Path, rel: str, fmt_col: str) -> dict[str, str]:
    """GDAL's reading of a standalone sidecar listed in VERIFY.tsv (naming chosen by format)."""
    p = DATA / rel
    name = p.name.lower()
    if fmt_col.startswith("ALOS"):
        extra = {"summary.txt": p.parent / "summary.txt"} if (p.parent / "summary.txt").exists() \
            else {"HDR-test.txt": ""}
        return gdal_read_beside_dummy(tmp, p, "IMG-test.tif", "RPC-test.txt", extra)
    if fmt_col.startswith("RPB"):
        return gdal_read_beside_dummy(tmp, p, "test.tif", "test.RPB")
    if fmt_col.startswith("DigitalGlobe"):
        return gdal_read_beside_dummy(tmp, p, "test.tif", "test.XML")
    if name.endswith(".rpc"):
        return gdal_read_beside_dummy(tmp, p, "test.tif", "test.rpc")
    return gdal_read_beside_dummy(tmp, p, "test.tif", "test_rpc.txt")


def transformer(md: dict[str, str], width: int = 10, height: int = 10):
    mem = gdal.GetDriverByName("MEM").Create("", width, height, 1)
    mem.SetMetadata(md, "RPC")
    return gdal.Transformer(mem, None, ["METHOD=RPC", "RPC_HEIGHT=0"]), mem


def project(md: dict[str, str], lon, lat, h) -> np.ndarray:
    """Ground -> GDAL pixel (sample, line) with GDAL's RPC transformer (independent of egsm)."""
    tr, _mem = transformer(md)
    pts = np.column_stack([lon, lat, h]).astype(float)
    out, ok = tr.TransformPoints(1, pts)
    assert all(ok)
    return np.asarray(out)[:, :2]


def eval_terms(c: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Cubic polynomial in B_TERMS order with L=x, P=y, H=z (written out independently)."""
    var = {"L": x, "P": y, "H": z}
    out = np.zeros_like(x, dtype=float)
    for ci, name in zip(c, B_TERMS, strict=True):
        t = np.ones_like(x, dtype=float)
        for ch in name:
            if ch != "1":
                t = t * var[ch]
        out = out + ci * t
    return out


def direct_localize(md: dict[str, str], direct: dict, samp_raw, line_raw, h):
    """Image (raw 0-based pixel centres) -> ground with a DIMAP-style direct model."""
    m = {k: num(md[k]) for k in SCALARS}
    for k in SCALARS:
        if k in direct:
            m[k] = float(direct[k])
    x = (np.asarray(samp_raw) - m["SAMP_OFF"]) / m["SAMP_SCALE"]
    y = (np.asarray(line_raw) - m["LINE_OFF"]) / m["LINE_SCALE"]
    z = (np.asarray(h) - m["HEIGHT_OFF"]) / m["HEIGHT_SCALE"]
    c = {k: np.asarray(v, float) for k, v in direct.items() if k.endswith("COEFF")}
    lon = eval_terms(c["LON_NUM_COEFF"], x, y, z) / eval_terms(c["LON_DEN_COEFF"], x, y, z)
    lat = eval_terms(c["LAT_NUM_COEFF"], x, y, z) / eval_terms(c["LAT_DEN_COEFF"], x, y, z)
    return lon * m["LONG_SCALE"] + m["LONG_OFF"], lat * m["LAT_SCALE"] + m["LAT_OFF"]


# ====================================================================== the whole tree


@needs_data
@pytest.mark.parametrize("rel", ALL_FILES)
def test_every_file_reads_or_fails_cleanly(rel: str) -> None:
    path = DATA / rel
    try:
        sources = read_rpc_sources(path)
    except (RPCFormatError, InputError) as exc:
        assert str(path) in str(exc), exc  # the message names the file
        assert rel not in RPC_FILES or _unsupported(rel), f"VERIFY says {rel} has an RPC: {exc}"
        return
    assert sources
    for s in sources:
        assert s.fmt in SUPPORTED_FORMATS
        assert s.path == str(path)
        for k in SCALARS:
            float(s.metadata[k])
        for k in COEFFS:
            assert len(s.metadata[k].split()) == 20
        assert set(s.metadata) <= set(SCALARS + COEFFS + (
            "ERR_BIAS", "ERR_RAND", "MIN_LONG", "MIN_LAT", "MAX_LONG", "MAX_LAT"))
        for v in (s.width, s.height):
            assert v is None or (isinstance(v, int) and v > 0)


@needs_data
def test_every_rpc_file_of_verify_is_read_and_counts() -> None:
    fmts: dict[str, int] = {}
    for rel in sorted(RPC_FILES):
        if _unsupported(rel):
            continue
        s = read_rpc_sources(DATA / rel)
        fmts[s[0].fmt] = fmts.get(s[0].fmt, 0) + 1
    # every format family of the data set is reached
    for f in ("geotiff", "nitf", "vrt", "rpc_txt", "kompsat_rpc", "rpb", "dg_xml", "alos",
              "dimap_v1", "dimap_v2", "dimap_v3", "geom", "euclidium", "json_rpcm",
              "json_vissat", "enmap"):
        assert fmts.get(f, 0) >= 1, (f, fmts)


@needs_data
def test_no_temporary_folder_left(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    for rel in ("ikonos/rpcm/rpc_IKONOS.txt", "skysat/asp/sample.RPB",
                "worldview1/rpcm/rpc_WV1.xml", "alos_avnir2/gdal_autotest/RPC-md_alos.txt",
                "orbview3/gdal_autotest/md_ov.pvl"):
        try:
            read_rpc_source(DATA / rel)
        except RPCFormatError:
            pass
    assert list(tmp_path.iterdir()) == []


# ====================================================================== GDAL-readable files

GDAL_ROWS = [r for r in ROWS if r["gdal"].startswith("RPC ok")]


@needs_data
@pytest.mark.parametrize("row", GDAL_ROWS, ids=[r["path"] for r in GDAL_ROWS])
def test_matches_gdal_exactly(row: dict[str, str], tmp_path) -> None:
    rel = row["path"]
    ours = read_rpc_source(DATA / rel)
    if row["fmt"].startswith(("GeoTIFF", "NITF", "VRT", "GDAL VRT")):
        ds = gdal.Open(str(DATA / rel))
        ref = dict(ds.GetMetadata("RPC"))
        assert (ours.width, ours.height) == (ds.RasterXSize, ds.RasterYSize)
        ds = None
    else:
        ref = gdal_sidecar_reading(tmp_path, rel, row["fmt"])
    assert ref, "GDAL itself read nothing"
    assert len(ref) == int(re.search(r"\((\d+) keys\)", row["gdal"]).group(1))
    assert_same_rpc(ours.metadata, ref, rel=0.0)  # bit-identical numbers, same key set


@needs_data
def test_gdal_units_and_signs_are_parsed_like_gdal() -> None:
    # "LINE_OFF: +003577.86 pixels" (EROS-B): GDAL keeps the string, CPLAtof reads 3577.86
    s = read_rpc_source(DATA / "erosb/gdal_autotest/md_eros.rpc")
    assert s.metadata["LINE_OFF"] == "3577.86"
    assert s.metadata["LONG_OFF"] == "30.92821397"
    assert s.metadata["ERR_BIAS"] == "0.0"
    assert s.fmt == "kompsat_rpc"
    k = read_rpc_source(DATA / "kompsat2/gdal_autotest/md_kompsat.rpc")
    assert k.metadata["SAMP_SCALE"] == "1874.88" and "ERR_BIAS" not in k.metadata


@needs_data
def test_sizes_and_sensors_from_the_files() -> None:
    import xml.etree.ElementTree as ET

    p = DATA / "worldview2/asp_stereo_pair_20140619/wv_mvp_1.xml"
    s = read_rpc_source(p)
    imd = ET.parse(p).getroot().find("IMD")
    assert (s.width, s.height) == (int(imd.findtext("NUMCOLUMNS")), int(imd.findtext("NUMROWS")))
    assert s.sensor == "WV02" and s.fmt == "dg_xml"
    assert {"EPH", "ATT", "GEO"} <= set(s.extras["dg_sections"])
    g = read_rpc_source(DATA / "pleiades/shareloc/ventoux_pair_20130805/left_image.geom")
    assert (g.width, g.height) == (39182, 41801) and g.sensor == "PHR1B"
    d = read_rpc_source(DATA / "pleiades/s2p_history/calanques/"
                        "RPC_PHR1A_P_201304171037198_SEN_616226101-001.XML")
    # standalone DIMAP RPC: no raster size (its validity domain is not the image: FIRST_COL<0)
    assert (d.width, d.height) == (None, None) and d.sensor == "PHR1A"
    assert d.extras["image_validity"]["FIRST_COL"] == -1341
    n = read_rpc_source(DATA / "worldview3/shareloc_buenos_aires/wv3_20.NTF")
    assert (n.width, n.height) == (500, 500) and n.fmt == "nitf"
    t = read_rpc_source(DATA / "ikonos/rpcm/rpc_IKONOS.txt")
    assert (t.width, t.height) == (None, None) and t.fmt == "rpc_txt"
    j = read_rpc_source(DATA / "worldview3/dfc2019_jax068_satnerf/rpcs_raw/JAX_068_001_RGB.json")
    assert (j.width, j.height) == (746, 815)


# ====================================================================== DIMAP

DIMAP_ROWS = [r for r in ROWS if r["fmt"].startswith("DIMAP RPC XML")]
NICE = DATA / "pleiades/shareloc/nice_pair_20170928"
NICE9 = "PHR1B_P_201709281038393_SEN_PRG_FC_178609-001"


def _gdal_pleiades(tmp: Path, rel: str) -> dict[str, str]:
    return gdal_read_beside_dummy(tmp, DATA / rel, "IMG_test_R1C1.tif", "RPC_test.XML")


@needs_data
@pytest.mark.parametrize("row", DIMAP_ROWS, ids=[r["path"] for r in DIMAP_ROWS])
def test_dimap_matches_gdal_pleiades_reader(row: dict[str, str], tmp_path) -> None:
    rel = row["path"]
    ours = read_rpc_source(DATA / rel)
    ref = _gdal_pleiades(tmp_path, rel)
    assert ref, "GDAL's Pleiades reader read nothing"
    raw = ours.extras["original_offsets"]
    if "PNEO" in row["fmt"]:
        assert ours.fmt == "dimap_v3"
        first_col = ours.extras["image_validity"]["FIRST_COL"]
        # GDAL 3.6 subtracts ImagetoGround_Validity_Domain/FIRST_COL from both offsets
        assert num(ref["LINE_OFF"]) == raw["LINE_OFF"] - first_col
        assert num(ref["SAMP_OFF"]) == raw["SAMP_OFF"] - first_col
        # egsm (= GDAL >= 3.7 and Airbus): PNEO offsets are 0-based already
        assert float(ours.metadata["LINE_OFF"]) == raw["LINE_OFF"]
        others = tuple(k for k in SCALARS + COEFFS if k not in ("LINE_OFF", "SAMP_OFF"))
        assert_same_rpc(ours.metadata, ref, rel=0.0, keys=others)
        if first_col == 0:
            assert_same_rpc(ours.metadata, ref, rel=0.0)
    else:
        assert ours.fmt == "dimap_v2"
        # 1-based: GDAL subtracts 1 (and prints the result with "%.15g")
        assert num(ref["LINE_OFF"]) == pytest.approx(raw["LINE_OFF"] - 1, rel=1e-15, abs=0)
        assert num(ref["SAMP_OFF"]) == pytest.approx(raw["SAMP_OFF"] - 1, rel=1e-15, abs=0)
        assert_same_rpc(ours.metadata, ref, rel=1e-15)
    assert set(ours.metadata) == set(ref)


@needs_data
@pytest.mark.parametrize("rel", [
    "pleiades_neo/asp_plot_pair_20211107/RPC_PNEO3_202111071029126_PAN_trimmed.XML",
    "pleiades_neo/gdal_autotest/RPC_md_pneo.XML",
    f"pleiades/shareloc/nice_pair_20170928/RPC_{NICE9}.XML",
])
def test_image_beside_its_dimap_rpc(rel: str, tmp_path) -> None:
    """An IMG_*_R1C1 image next to its RPC_*.XML is read through GDAL; GDAL 3.6's PNEO offset
    error (FIRST_COL subtracted) is undone, everything else is GDAL's."""
    ref = _gdal_pleiades(tmp_path, rel)
    img = read_rpc_source(tmp_path / "IMG_test_R1C1.tif")
    xml = read_rpc_source(DATA / rel)
    assert img.fmt == "geotiff" and (img.width, img.height) == (1, 1)
    assert_same_rpc(img.metadata, xml.metadata, rel=1e-15)
    others = tuple(k for k in SCALARS + COEFFS if k not in ("LINE_OFF", "SAMP_OFF"))
    assert_same_rpc(img.metadata, ref, keys=others)


@needs_data
def test_pneo_product_vertices_prove_zero_based_offsets() -> None:
    """DIM_*.XML corners (PIXEL_ORIGIN=1, pixel centres) project to COL-1/ROW-1 raw RPC values."""
    import xml.etree.ElementTree as ET

    dim = DATA / "pleiades_neo/asp_plot_pair_20211107/DIM_PNEO3_202111071029126_PAN_trimmed.XML"
    root = ET.parse(dim).getroot()
    assert root.find(".//Raster_CRS/PIXEL_ORIGIN").text == "1"
    s = read_rpc_source(dim)
    assert s.fmt == "dimap_v3" and s.sensor == "PNEO3"
    assert (s.width, s.height) == (int(root.find(".//NCOLS").text), int(root.find(".//NROWS").text))
    v = [(float(e.findtext("LON")), float(e.findtext("LAT")), float(e.findtext("H")),
          float(e.findtext("COL")), float(e.findtext("ROW")))
         for e in root.iter("Vertex")]
    assert len(v) == 4
    a = np.array(v)
    px = project(s.metadata, a[:, 0], a[:, 1], a[:, 2])
    expected = a[:, 3:5] - 1 + 0.5  # 1-based centre -> 0-based raw -> GDAL pixel (+0.5)
    err = np.abs(px - expected)
    assert err[:2].max() < 0.01  # first line: exact to the vertex precision
    assert err.max() < 0.25  # a 1-pixel (1-based) or 4900-pixel (GDAL 3.6) error is excluded


@needs_data
def test_dim_product_matches_gdal_dimap_driver(tmp_path) -> None:
    """GDAL's DIMAP driver opens the DIM (with a fake tile) and its RPC file: same size, RPC."""
    folder = DATA / "pleiades_neo/asp_plot_pair_20211107"
    dim = folder / "DIM_PNEO3_202111071029126_PAN_trimmed.XML"
    import xml.etree.ElementTree as ET

    root = ET.parse(dim).getroot()
    rpc_href = next(c.find("COMPONENT_PATH").get("href") for c in root.iter("Component")
                    if "RPC" in c.findtext("COMPONENT_TITLE", ""))
    tile = root.find(".//Data_File/DATA_FILE_PATH").get("href")
    os.symlink(dim, tmp_path / "DIM_test.XML")
    os.symlink(folder / "RPC_PNEO3_202111071029126_PAN_trimmed.XML", tmp_path / rpc_href)
    gdal.GetDriverByName("GTiff").Create(str(tmp_path / tile), 8, 8, 1)
    ds = gdal.Open(str(tmp_path / "DIM_test.XML"))
    assert ds is not None and ds.GetDriver().ShortName == "DIMAP"
    ours = read_rpc_source(dim)
    assert (ours.width, ours.height) == (ds.RasterXSize, ds.RasterYSize)
    ref = ds.GetMetadata("RPC")
    others = tuple(k for k in SCALARS + COEFFS if k not in ("LINE_OFF", "SAMP_OFF"))
    assert_same_rpc(ours.metadata, ref, keys=others)


@needs_data
def test_dim_product_without_its_rpc_file_is_a_clean_error() -> None:
    dim = DATA / "pleiades_neo/asp_plot_pair_20211107/DIM_PNEO3_202111071029456_PAN_trimmed.XML"
    with pytest.raises(RPCFormatError, match="RPC_PNEO3_202111071029456"):
        read_rpc_source(dim)


DIRECT_FILES = [r["path"] for r in DIMAP_ROWS] + [
    r["path"] for r in ROWS if r["fmt"].startswith("PHR DIMAP v1")]
#: direct and inverse models of this file disagree by 7-127 px (SOURCES.md): intrinsic to the data
ROUND_TRIP_EXCEPTIONS = {"pleiades/shareloc/oise_20250319/"
                         "RPC_PHR1A_P_202503191043438_SEN_7342362101-1.XML"}
#: files whose own direct/inverse models differ by a near-constant bias (SOURCES.md: 0.14 px)
ROUND_TRIP_MEDIAN = {"pleiades/s2p_history/new_york/"
                     "RPC_PHR1A_P_201202211524145_SEN_IPU_20120302_1590-004.XML": 0.15}


@needs_data
@pytest.mark.parametrize("rel", DIRECT_FILES)
def test_dimap_direct_then_inverse_round_trip(rel: str) -> None:
    """Image -> ground with the file's direct model, ground -> image with GDAL on our RPC."""
    s = read_rpc_source(DATA / rel)
    m = {k: float(s.metadata[k]) for k in SCALARS}
    u = np.linspace(-0.95, 0.95, 9)
    su, lu, hu = np.meshgrid(u, u, np.array([-0.8, 0.0, 0.8]))
    samp = m["SAMP_OFF"] + su.ravel() * m["SAMP_SCALE"]
    line = m["LINE_OFF"] + lu.ravel() * m["LINE_SCALE"]
    h = m["HEIGHT_OFF"] + hu.ravel() * m["HEIGHT_SCALE"]
    lon, lat = direct_localize(s.metadata, s.extras["direct_model"], samp, line, h)
    px = project(s.metadata, lon, lat, h)
    err = np.hypot(px[:, 0] - (samp + 0.5), px[:, 1] - (line + 0.5))
    if rel in ROUND_TRIP_EXCEPTIONS:
        assert np.median(err) > 1.0  # documented inconsistency of the file, still read
    else:
        # SOURCES.md: < 0.05 px for 92 of 95 files, worst regular file 0.14 px (New York);
        # sampled here up to the corners of the normalisation box, that file reaches 0.28 px
        assert np.median(err) < ROUND_TRIP_MEDIAN.get(rel, 0.05), np.median(err)
        assert err.max() < 0.3, err.max()


def _grid_check(grid: Path, model: dict[str, str]) -> np.ndarray:
    """CNES localisation grid (lon/lat band pairs at ALTITUDE_B<i>, node i at GDAL pixel
    origin + i*step) interpolated to HEIGHT_OFF, projected with GDAL: pixel errors."""
    ds = gdal.Open(str(grid))
    gt, md, arr = ds.GetGeoTransform(), ds.GetMetadata(), ds.ReadAsArray()
    alts = [float(md[f"ALTITUDE_B{b}"]) for b in range(0, arr.shape[0], 2)]
    h0 = float(model["HEIGHT_OFF"])
    i = int(np.clip(np.searchsorted(alts, h0) - 1, 0, len(alts) - 2))
    t = (h0 - alts[i]) / (alts[i + 1] - alts[i])
    lon = arr[2 * i] + (arr[2 * i + 2] - arr[2 * i]) * t
    lat = arr[2 * i + 1] + (arr[2 * i + 3] - arr[2 * i + 1]) * t
    jj, ii = np.mgrid[0:arr.shape[1], 0:arr.shape[2]]
    x, y = gt[0] + ii * gt[1], gt[3] + jj * gt[5]
    px = project(model, lon.ravel(), lat.ravel(), np.full(lon.size, h0))
    return np.hypot(px[:, 0] - x.ravel(), px[:, 1] - y.ravel())


@needs_data
@pytest.mark.parametrize("grid,rpc", [
    ("nice_pair_20170928/GRID_P1BP--2017092838284574CP.tif",
     "nice_pair_20170928/RPC_PHR1B_P_201709281038045_SEN_PRG_FC_178608-001.XML"),
    ("dimap_v1_full_metadata/GRID_P1BP--2018122638935449CP.tif",
     "dimap_v1_full_metadata/PHRDIMAP_P1BP--2018122638935449CP.XML"),
])
def test_dimap_against_rigorous_localisation_grid(grid: str, rpc: str) -> None:
    """Independent truth for the 1-based DIMAP v2 *and* v1 offsets (a 1 px error would show)."""
    base = DATA / "pleiades/shareloc"
    s = read_rpc_source(base / rpc)
    err = _grid_check(base / grid, s.metadata)
    assert np.median(err) < 0.05 and err.max() < 0.1, (np.median(err), err.max())


@needs_data
def test_dimap_v1_hand_checked_values() -> None:
    s = read_rpc_source(DATA / "pleiades/shareloc/dimap_v1_full_metadata/"
                        "PHRDIMAP_P1BP--2017030824934340CP.XML")
    assert s.fmt == "dimap_v1" and s.sensor == "PHR1B"
    assert (s.width, s.height) == (39951, 49826)  # Raster_Dimensions NCOLS/NROWS
    # RFM_Validity Col B=19976, Row B=24913.5 (1-based) -> 0-based; A = scales
    assert float(s.metadata["SAMP_OFF"]) == 19975.0
    assert float(s.metadata["LINE_OFF"]) == 24912.5
    assert float(s.metadata["SAMP_SCALE"]) == 19975.0
    assert float(s.metadata["HEIGHT_OFF"]) == 200.0 and float(s.metadata["HEIGHT_SCALE"]) == 40.0
    # F_COL: first 20 = numerator, next 20 = denominator
    assert s.metadata["SAMP_NUM_COEFF"].split()[0] == "0.000571359522062809"
    assert s.metadata["SAMP_DEN_COEFF"].split()[:2] == ["1.0", "-0.0016244385994237"]
    assert s.metadata["LINE_NUM_COEFF"].split()[1] == "1.10710077979811"


# ====================================================================== same image, other formats

@needs_data
@pytest.mark.parametrize("geom,xml", [
    (f"nice_pair_20170928/{NICE9}.geom", f"nice_pair_20170928/RPC_{NICE9}.XML"),
    ("nice_pair_20170928/PHR1B_P_201709281038045_SEN_PRG_FC_178608-001.geom",
     "nice_pair_20170928/RPC_PHR1B_P_201709281038045_SEN_PRG_FC_178608-001.XML"),
    ("ventoux_pair_20130805/left_image.geom",
     "ventoux_pair_20130805/RPC_PHR1B_P_201308051042194_SEN_690908101-001.XML"),
])
def test_geom_equals_dimap_of_same_image(geom: str, xml: str, tmp_path) -> None:
    base = DATA / "pleiades/shareloc"
    g = read_rpc_source(base / geom)
    ref = _gdal_pleiades(tmp_path, f"pleiades/shareloc/{xml}")  # GDAL's reading of the DIMAP
    assert g.fmt == "geom"
    # .geom values are printed with 15 significant digits
    assert_same_rpc(g.metadata, ref, rel=1e-14, keys=SCALARS + COEFFS)


@needs_data
def test_euclidium_matches_dimap_of_same_image(tmp_path) -> None:
    """Euclidium refit of the Nice view vs GDAL's reading of its DIMAP RPC: same projection.
    Without the corner->centre 0.5 px shift the median error would be 0.5 px."""
    e = read_rpc_source(NICE / f"{NICE9}_inv.txt")
    assert e.fmt == "euclidium"
    ref = _gdal_pleiades(tmp_path, f"pleiades/shareloc/nice_pair_20170928/RPC_{NICE9}.XML")
    rng = np.random.default_rng(1)
    m = {k: num(ref[k]) for k in SCALARS}
    n = 400
    lon = m["LONG_OFF"] + rng.uniform(-0.9, 0.9, n) * m["LONG_SCALE"]
    lat = m["LAT_OFF"] + rng.uniform(-0.9, 0.9, n) * m["LAT_SCALE"]
    h = rng.uniform(0.0, 1300.0, n)
    a, b = project(e.metadata, lon, lat, h), project(ref, lon, lat, h)
    err = np.hypot(*(a - b).T)
    assert np.median(err) < 0.02 and err.max() < 0.2, (np.median(err), err.max())
    # the pair is read together: the direct file gives the same RPC plus its direct model
    d = read_rpc_source(NICE / f"{NICE9}_dir.txt")
    assert d.metadata == e.metadata and "direct_model" in d.extras


@needs_data
@pytest.mark.parametrize("name", [f"pleiades/shareloc/nice_pair_20170928/{NICE9}_inv.txt",
                                  "unknown/shareloc_euclidium/rpc_inv.euc"])
def test_euclidium_direct_inverse_consistency(name: str) -> None:
    s = read_rpc_source(DATA / name)
    dm = s.extras["direct_model"]
    m = {k: float(dm[k]) for k in SCALARS}
    u = np.linspace(-0.9, 0.9, 7)
    su, lu, hu = np.meshgrid(u, u, np.array([-0.5, 0.5]))
    samp = m["SAMP_OFF"] + su.ravel() * m["SAMP_SCALE"]
    line = m["LINE_OFF"] + lu.ravel() * m["LINE_SCALE"]
    h = m["HEIGHT_OFF"] + hu.ravel() * m["HEIGHT_SCALE"]
    lon, lat = direct_localize(s.metadata, dm, samp, line, h)
    px = project(s.metadata, lon, lat, h)
    err = np.hypot(px[:, 0] - (samp + 0.5), px[:, 1] - (line + 0.5))
    fit = s.extras["fit_error_px"]
    assert err.max() < 3 * max(fit["MAX_ERR_X"], fit["MAX_ERR_Y"]) + 0.05, err.max()


@needs_data
def test_rpcm_json_equals_geotiff_of_same_image() -> None:
    j = read_rpc_source(DATA / "worldview3/dfc2019_jax068_satnerf/rpcs_raw/JAX_068_001_RGB.json")
    ds = gdal.Open(str(DATA / "worldview3/dfc2019_jax068_satnerf/images/JAX_068_001_RGB.tif"))
    assert j.fmt == "json_rpcm"
    assert_same_rpc(j.metadata, dict(ds.GetMetadata("RPC")), keys=SCALARS + COEFFS)
    assert (j.width, j.height) == (ds.RasterXSize, ds.RasterYSize)


@needs_data
def test_orthority_yaml_equals_geotiff_of_same_image() -> None:
    y = read_rpc_source(DATA / "quickbird2/orthority/rpc_param.yaml", entry="qb2_basic1b.tif")
    ds = gdal.Open(str(DATA / "quickbird2/orthority/qb2_basic1b.tif"))
    assert y.fmt == "orthority_yaml"
    assert_same_rpc(y.metadata, dict(ds.GetMetadata("RPC")))
    assert (y.width, y.height) == (ds.RasterXSize, ds.RasterYSize)


@needs_data
def test_vissat_json_same_terms_as_rpcm_json_and_dg_fields() -> None:
    v = read_rpc_source(DATA / "worldview3/dfc2019_jax_vissat_track/000_20141005160138.json")
    r = read_rpc_source(DATA / "worldview3/dfc2019_jax068_satnerf/rpcs_raw/JAX_068_001_RGB.json")
    assert v.fmt == "json_vissat"
    for k in COEFFS:  # same acquisition: the same 80 coefficients in the same order
        assert v.metadata[k] == r.metadata[k]
    assert float(v.metadata["LINE_OFF"]) == 9614.0 and float(v.metadata["SAMP_OFF"]) == -5237.0
    assert (v.width, v.height) == (43008, 38912)


@needs_data
def test_vissat_metas_is_a_container() -> None:
    p = DATA / "worldview3/iarpa_mvs3dm_vissat/metas.json"
    all_ = read_rpc_sources(p)
    assert len(all_) == 40 and all(s.sensor == "WV03" for s in all_)
    names = [s.extras["entry"] for s in all_]
    with pytest.raises(InputError, match="40 RPC models") as exc:
        read_rpc_source(p)
    assert names[0] in str(exc.value)
    one = read_rpc_source(p, entry=names[3])
    assert one.metadata == all_[3].metadata and (one.width, one.height) == (
        all_[3].width, all_[3].height)
    with pytest.raises(InputError, match="no entry"):
        read_rpc_source(p, entry="nope.png")


@needs_data
def test_enmap_per_band() -> None:
    p = next((DATA / "enmap/rpcm").glob("*METADATA.XML"))
    all_ = read_rpc_sources(p)
    assert len(all_) == 224
    with pytest.raises(InputError, match="band_1"):
        read_rpc_source(p)
    b1 = read_rpc_source(p, band=1)
    assert b1.fmt == "enmap" and b1.extras["detector"] == "VNIR"
    assert (b1.width, b1.height) == (1000, 1024)
    # hand-checked from the file (bandID number="1")
    assert float(b1.metadata["LINE_OFF"]) == 512.0 and float(b1.metadata["SAMP_OFF"]) == 500.0
    assert b1.metadata["LINE_NUM_COEFF"].split()[0] == "-0.004459781356966484"
    assert b1.metadata["SAMP_NUM_COEFF"].split()[1] == "1.161715358206099"
    swir = read_rpc_source(p, entry="band_224")
    assert swir.extras["detector"] == "SWIR" and swir.metadata != b1.metadata


@needs_data
def test_raster_band_argument(tmp_path) -> None:
    p = DATA / "worldview3/dfc2019_jax068_satnerf/images/JAX_068_001_RGB.tif"
    assert read_rpc_source(p, band=3).metadata == read_rpc_source(p).metadata
    with pytest.raises(InputError, match="band 4 does not exist"):
        read_rpc_source(p, band=4)


@needs_data
def test_non_rpc_inputs_give_clean_errors() -> None:
    for rel, pattern in [
        ("worldview3/dfc2019_jax068_satnerf/truth/JAX_068_DSM.tif", "carries no RPC"),
        ("worldview3/asp_plot_stereo_pair_20220417/1040010074793300.csm_state.json", "CSM"),
        ("skysat/sat_bundleadjust/miami_university/AOI.json", "JSON without an RPC"),
        ("spot2/cosicorr3d/SP2_METADATA.DIM", "without an RPC"),
        ("orbview3/gdal_autotest/md_ov.pvl", "no complete RPC"),
    ]:
        with pytest.raises(RPCFormatError, match=pattern):
            read_rpc_source(DATA / rel)
    with pytest.raises(InputError, match="not found"):
        read_rpc_source(DATA / "no_such_file.xml")
    with pytest.raises(InputError, match="folder"):
        read_rpc_source(DATA)
    assert issubclass(RPCFormatError, EgsmError)
