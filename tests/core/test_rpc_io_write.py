"""RPC writers (round trips through GDAL), validation errors and format corner cases.

Self-contained: synthetic RPCs only (no ../shared data needed). GDAL reads every written file
back; the numbers must be identical (GeoTIFF: GDAL 3.6 reads RPC tags back with ``%.15g``).
"""

from __future__ import annotations

import hashlib
import json
import math
import os

import numpy as np
import pytest

gdal = pytest.importorskip("osgeo.gdal")

from egsm.core.errors import InputError, RPCFormatError  # noqa: E402
from egsm.core.rpc.io import (  # noqa: E402
    read_rpc_source,
    read_rpc_sources,
    validate_rpc_metadata,
    write_raster_with_rpc,
    write_rpb,
    write_rpc_txt,
)

SCALARS = ("LINE_OFF", "SAMP_OFF", "LAT_OFF", "LONG_OFF", "HEIGHT_OFF",
           "LINE_SCALE", "SAMP_SCALE", "LAT_SCALE", "LONG_SCALE", "HEIGHT_SCALE")
COEFFS = ("LINE_NUM_COEFF", "LINE_DEN_COEFF", "SAMP_NUM_COEFF", "SAMP_DEN_COEFF")
ERRS = ("ERR_BIAS", "ERR_RAND")
BOX = ("MIN_LONG", "MIN_LAT", "MAX_LONG", "MAX_LAT")


def synthetic_rpc(seed: int = 3) -> dict[str, str]:
    """A plausible RPC00B with full-precision (17 significant digit) numbers."""
    rng = np.random.default_rng(seed)

    def poly(main: int, sign: float) -> list[float]:
        c = rng.normal(0.0, 1e-4, 20)
        c[main] = sign * (1.0 + rng.normal(0, 0.01))
        return list(c)

    den = list(rng.normal(0.0, 1e-4, 20))
    den[0] = 1.0
    md = {
        "LINE_OFF": 5000.123456789012, "SAMP_OFF": 6000.987654321098, "LAT_OFF": 43.6012345678901,
        "LONG_OFF": 7.201234567890123, "HEIGHT_OFF": 512.3456789, "LINE_SCALE": 5001.0000000003,
        "SAMP_SCALE": 6001.5, "LAT_SCALE": 0.0512345678901234, "LONG_SCALE": 0.0712345678901234,
        "HEIGHT_SCALE": 612.0, "ERR_BIAS": 1.25, "ERR_RAND": 0.3333333333333333,
        "MIN_LONG": 7.13, "MIN_LAT": 43.55, "MAX_LONG": 7.27, "MAX_LAT": 43.65,
    }
    out = {k: repr(float(v)) for k, v in md.items()}
    out["LINE_NUM_COEFF"] = " ".join(repr(float(v)) for v in poly(2, -1.0))
    out["LINE_DEN_COEFF"] = " ".join(repr(float(v)) for v in den)
    out["SAMP_NUM_COEFF"] = " ".join(repr(float(v)) for v in poly(1, 1.0))
    den2 = list(rng.normal(0.0, 1e-4, 20))
    den2[0] = 1.0
    out["SAMP_DEN_COEFF"] = " ".join(repr(float(v)) for v in den2)
    return out


def as_floats(md: dict[str, str], keys) -> dict[str, np.ndarray]:
    return {k: np.array([float(t) for t in md[k].split()]) for k in keys}


def assert_identical(got: dict[str, str], want: dict[str, str], keys, rel: float = 0.0) -> None:
    a, b = as_floats(got, keys), as_floats(want, keys)
    for k in keys:
        assert a[k].shape == b[k].shape, k
        assert np.all(np.abs(a[k] - b[k]) <= rel * np.abs(b[k])), (k, a[k], b[k])


def dummy(path) -> None:
    ds = gdal.GetDriverByName("GTiff").Create(str(path), 8, 8, 1, gdal.GDT_Byte)
    del ds  # close


def gdal_rpc(path) -> dict[str, str]:
    ds = gdal.Open(str(path))
    assert ds is not None
    md = dict(ds.GetMetadata("RPC") or {})
    ds = None
    return md


# ====================================================================== writers


@pytest.mark.parametrize("with_errs", [True, False])
def test_rpc_txt_round_trip(tmp_path, with_errs: bool) -> None:
    md = synthetic_rpc()
    if not with_errs:
        md = {k: v for k, v in md.items() if k not in ERRS}
    dummy(tmp_path / "img.tif")
    write_rpc_txt(tmp_path / "img_RPC.TXT", md)
    text = (tmp_path / "img_RPC.TXT").read_text()
    assert "SAMP_DEN_COEFF_20: " in text and "MIN_LONG" not in text
    back = gdal_rpc(tmp_path / "img.tif")
    keys = SCALARS + COEFFS + (ERRS if with_errs else ())
    assert set(back) == set(keys)
    assert_identical(back, md, keys)
    ours = read_rpc_source(tmp_path / "img_RPC.TXT")
    assert ours.fmt == "rpc_txt"
    assert_identical(ours.metadata, md, keys)


@pytest.mark.parametrize("with_errs", [True, False])
def test_rpb_round_trip(tmp_path, with_errs: bool) -> None:
    md = synthetic_rpc(5)
    if not with_errs:
        md = {k: v for k, v in md.items() if k not in ERRS}
    dummy(tmp_path / "img.tif")
    write_rpb(tmp_path / "img.RPB", md)
    back = gdal_rpc(tmp_path / "img.tif")
    keys = SCALARS + COEFFS + (ERRS if with_errs else ())
    assert set(back) == set(keys)
    assert_identical(back, md, keys)
    ours = read_rpc_source(tmp_path / "img.RPB")
    assert ours.fmt == "rpb"
    assert_identical(ours.metadata, md, keys)


def test_geotiff_size_only(tmp_path) -> None:
    md = synthetic_rpc(7)
    out = tmp_path / "rpc_only.tif"
    write_raster_with_rpc(out, md, width=12001, height=10003)
    ds = gdal.Open(str(out))
    assert (ds.RasterXSize, ds.RasterYSize, ds.RasterCount) == (12001, 10003, 1)
    ds = None
    assert out.stat().st_size < 64 * 1024  # sparse: no pixel blocks written
    back = gdal_rpc(out)
    # GDAL 3.6 reads the (exact double) RPC tag back with "%.15g"; the tag has no MIN/MAX box
    assert_identical(back, md, SCALARS + COEFFS + ERRS, rel=1e-14)
    assert not set(BOX) & set(back)
    src = read_rpc_source(out)
    assert (src.fmt, src.width, src.height) == ("geotiff", 12001, 10003)
    assert_identical(src.metadata, back, SCALARS + COEFFS + ERRS)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rpc_only.tif"]


def _source_raster(path, w=64, h=48) -> np.ndarray:
    rng = np.random.default_rng(0)
    pix = rng.integers(0, 4000, (h, w)).astype(np.uint16)
    ds = gdal.GetDriverByName("GTiff").Create(str(path), w, h, 1, gdal.GDT_UInt16)
    ds.GetRasterBand(1).WriteArray(pix)
    ds.SetMetadata(synthetic_rpc(11), "RPC")  # a different RPC, to be replaced
    ds = None
    return pix


def test_geotiff_copy_of_source(tmp_path) -> None:
    src_path = tmp_path / "src.tif"
    pix = _source_raster(src_path)
    before = hashlib.sha256(src_path.read_bytes()).hexdigest()
    md = synthetic_rpc(1)
    write_raster_with_rpc(tmp_path / "copy.tif", md, width=64, height=48, source_raster=src_path)
    ds = gdal.Open(str(tmp_path / "copy.tif"))
    assert np.array_equal(ds.ReadAsArray(), pix)
    ds = None
    assert_identical(gdal_rpc(tmp_path / "copy.tif"), md, SCALARS + COEFFS + ERRS, rel=1e-14)
    assert hashlib.sha256(src_path.read_bytes()).hexdigest() == before


def test_vrt_size_only_and_referencing_source(tmp_path) -> None:
    md = synthetic_rpc(2)
    write_raster_with_rpc(tmp_path / "a.vrt", md, width=300, height=200, fmt="VRT")
    back = gdal_rpc(tmp_path / "a.vrt")
    assert set(back) == set(md)
    assert_identical(back, md, tuple(md))  # VRT keeps every key exactly, box included
    src_path = tmp_path / "src.tif"
    pix = _source_raster(src_path)
    write_raster_with_rpc(tmp_path / "b.vrt", md, width=64, height=48, source_raster=src_path,
                          fmt="VRT")
    ds = gdal.Open(str(tmp_path / "b.vrt"))
    assert np.array_equal(ds.ReadAsArray(), pix)  # the original pixels, not a copy
    ds = None
    assert "src.tif" in (tmp_path / "b.vrt").read_text()
    assert_identical(gdal_rpc(tmp_path / "b.vrt"), md, tuple(md))
    r = read_rpc_source(tmp_path / "b.vrt")
    assert (r.fmt, r.width, r.height) == ("vrt", 64, 48)


def test_writers_are_atomic_and_validate(tmp_path) -> None:
    md = synthetic_rpc()
    target = tmp_path / "x_RPC.TXT"
    target.write_text("old content\n")
    bad = dict(md, LINE_SCALE="0")
    for writer in (write_rpc_txt, write_rpb):
        with pytest.raises(RPCFormatError, match=r"x_RPC\.TXT.*LINE_SCALE"):
            writer(target, bad)
    assert target.read_text() == "old content\n"  # untouched on error
    with pytest.raises(RPCFormatError, match="LINE_SCALE"):
        write_raster_with_rpc(tmp_path / "y.tif", bad, width=10, height=10)
    assert not (tmp_path / "y.tif").exists()
    write_rpc_txt(target, md)  # replaces the old file
    assert target.read_text().startswith("ERR_BIAS: ")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x_RPC.TXT"]
    with pytest.raises(InputError, match="does not exist"):
        write_rpb(tmp_path / "missing_dir" / "a.RPB", md)
    src = tmp_path / "src.tif"
    _source_raster(src)
    with pytest.raises(InputError, match="64 x 48"):
        write_raster_with_rpc(tmp_path / "z.tif", md, width=65, height=48, source_raster=src)
    with pytest.raises(InputError, match="fmt"):
        write_raster_with_rpc(tmp_path / "z.img", md, width=64, height=48, fmt="HFA")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["src.tif", "x_RPC.TXT"]


# ====================================================================== validation


def _mutate(md, key, value):
    out = dict(md)
    if value is None:
        out.pop(key)
    else:
        out[key] = value
    return out


@pytest.mark.parametrize("key,value,pattern", [
    ("LINE_OFF", None, "LINE_OFF missing"),
    ("SAMP_DEN_COEFF", None, "SAMP_DEN_COEFF missing"),
    ("LAT_OFF", "nan", "LAT_OFF is NaN"),
    ("HEIGHT_OFF", "inf", "HEIGHT_OFF is infinite"),
    ("LONG_OFF", "east", "LONG_OFF is not a number"),
    ("SAMP_SCALE", "0.0", "SAMP_SCALE is 0"),
    ("HEIGHT_SCALE", "0 meters", "HEIGHT_SCALE is 0"),
    ("LINE_NUM_COEFF", " ".join(["0.5"] * 19), "LINE_NUM_COEFF has 19 coefficients"),
    ("SAMP_NUM_COEFF", " ".join(["0.5"] * 21), "SAMP_NUM_COEFF has 21 coefficients"),
    ("LINE_DEN_COEFF", " ".join(["0"] * 20), "LINE_DEN_COEFF is all zeros"),
    ("SAMP_DEN_COEFF", "0 " + " ".join(["1e-3"] * 19), "SAMP_DEN_COEFF has constant term 0"),
    ("LINE_NUM_COEFF", " ".join(["1"] * 5 + ["nan"] + ["1"] * 14), "LINE_NUM_COEFF term 6"),
    ("ERR_BIAS", "nan", "ERR_BIAS is NaN"),
])
def test_validation_names_file_and_field(key, value, pattern) -> None:
    md = _mutate(synthetic_rpc(), key, value)
    with pytest.raises(RPCFormatError, match=pattern) as exc:
        validate_rpc_metadata(md, "some/file_RPC.TXT")
    assert str(exc.value).startswith("some/file_RPC.TXT: ")


def test_validation_accepts_gdal_strings_and_rejects_bad_sizes() -> None:
    md = synthetic_rpc()
    md["LINE_OFF"] = "+003577.86 pixels"
    md["HEIGHT_SCALE"] = "+0800.000 meters"
    validate_rpc_metadata(md, "f")
    validate_rpc_metadata({k.lower(): v for k, v in md.items()}, "f")
    with pytest.raises(RPCFormatError, match="raster width 0"):
        validate_rpc_metadata(md, "f", width=0, height=10)


def test_reading_an_invalid_file_names_it(tmp_path) -> None:
    md = synthetic_rpc()
    bad = tmp_path / "bad_rpc.txt"
    lines = [f"{k}: {md[k]}" for k in SCALARS if k != "LAT_SCALE"] + ["LAT_SCALE: 0"]
    for k in COEFFS:
        lines += [f"{k}_{i}: {c}" for i, c in enumerate(md[k].split(), 1)]
    bad.write_text("\n".join(lines) + "\n")
    with pytest.raises(RPCFormatError, match=r"bad_rpc\.txt: RPC field LAT_SCALE is 0"):
        read_rpc_source(bad)
    short = tmp_path / "short_rpc.txt"
    short.write_text("\n".join(lines[:-25]) + "\n")  # coefficients missing: GDAL rejects it
    with pytest.raises(RPCFormatError, match=r"short_rpc\.txt"):
        read_rpc_source(short)


# ====================================================================== formats & robustness

# OSSIM's RPC00A polynomial (ossimRpcModel::polynomial, thePolyType == A), as term names
A_TERMS = ["1", "L", "P", "H", "LP", "LH", "PH", "LPH", "LL", "PP", "HH", "LLL", "LLP", "LLH",
           "LPP", "PPP", "PPH", "LHH", "PHH", "HHH"]
B_TERMS = ["1", "L", "P", "H", "LP", "LH", "PH", "LL", "PP", "HH", "PLH", "LLL", "LPP", "LHH",
           "LLP", "PPP", "PHH", "LLH", "PPH", "HHH"]


def _geom_text(md: dict[str, str], fmt: str) -> str:
    lines = ["type:  ossimRpcModel", f"polynomial_format:  {fmt}", "number_samples:  12000",
             "number_lines:  10000", "sensor:  PHR 1A"]
    for k in SCALARS:
        lines.append(f"{k.lower()}:  {md[k]}")
    for k in COEFFS:
        vals = md[k].split()
        if fmt == "A":  # B-ordered values placed at their monomial's RPC00A position
            by_term = {"".join(sorted(t)): v for t, v in zip(B_TERMS, vals, strict=True)}
            vals = [by_term["".join(sorted(t))] for t in A_TERMS]
        axis, nd = k.split("_")[0].lower(), k.split("_")[1].lower()
        lines += [f"{axis}_{nd}_coeff_{j:02d}:  {v}" for j, v in enumerate(vals)]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("fmt", ["A", "B"])
def test_geom_polynomial_formats(tmp_path, fmt: str) -> None:
    md = synthetic_rpc()
    p = tmp_path / "x.geom"
    p.write_text(_geom_text(md, fmt))
    s = read_rpc_source(p)
    assert (s.fmt, s.width, s.height, s.sensor) == ("geom", 12000, 10000, "PHR1A")
    assert_identical(s.metadata, md, SCALARS + COEFFS)


def test_json_variants(tmp_path) -> None:
    md = synthetic_rpc()
    gd = tmp_path / "gdal.json"
    gd.write_text(json.dumps({"rpc": {k: md[k] for k in SCALARS + COEFFS}, "width": 100,
                              "height": 50}))
    s = read_rpc_source(gd)
    assert (s.fmt, s.width, s.height) == ("json_gdal", 100, 50)
    assert_identical(s.metadata, md, SCALARS + COEFFS)
    (tmp_path / "list.json").write_text("[1, 2, 3]")
    with pytest.raises(RPCFormatError, match="JSON without an RPC"):
        read_rpc_source(tmp_path / "list.json")
    (tmp_path / "broken.json").write_text("{not json")
    with pytest.raises(RPCFormatError, match="not a readable JSON"):
        read_rpc_source(tmp_path / "broken.json")


def test_garbage_inputs_are_clean_errors(tmp_path) -> None:
    (tmp_path / "bin.dat").write_bytes(bytes(range(256)) * 8)
    (tmp_path / "notes.txt").write_text("hello\nworld\n")
    (tmp_path / "bad.xml").write_text("<a><b></a>")
    (tmp_path / "other.xml").write_text("<root><x>1</x></root>")
    (tmp_path / "empty.txt").write_text("")
    for name in ("bin.dat", "notes.txt", "bad.xml", "other.xml", "empty.txt"):
        with pytest.raises(RPCFormatError, match=name.replace(".", r"\.")):
            read_rpc_sources(tmp_path / name)


def test_works_with_gdal_exceptions_enabled(tmp_path) -> None:
    md = synthetic_rpc()
    dummy(tmp_path / "img.tif")
    write_rpc_txt(tmp_path / "img_RPC.TXT", md)
    (tmp_path / "junk_rpc.txt").write_text("LINE_OFF: 1\n")
    was = gdal.GetUseExceptions()
    gdal.UseExceptions()
    try:
        s = read_rpc_source(tmp_path / "img_RPC.TXT")
        assert_identical(s.metadata, md, SCALARS + COEFFS + ERRS)
        assert read_rpc_source(tmp_path / "img.tif").fmt == "geotiff"
        with pytest.raises(RPCFormatError):
            read_rpc_source(tmp_path / "junk_rpc.txt")
        write_raster_with_rpc(tmp_path / "w.tif", md, width=10, height=10)
    finally:
        if not was:
            gdal.DontUseExceptions()
    assert gdal.GetUseExceptions() == was


def test_metadata_strings_are_lossless() -> None:
    md = synthetic_rpc()
    from egsm.core.rpc.io import _normalise  # noqa: PLC2701 - internal, checked on purpose

    out = _normalise(md, "x")
    for k in SCALARS:
        assert float(out[k]) == float(md[k]) and not math.isnan(float(out[k]))
    assert os.linesep not in out["LINE_NUM_COEFF"]
