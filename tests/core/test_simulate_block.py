"""Simulated blocks: exchange-format files, observation statistics, vendor RPCs read back through
GDAL, the truth API round trip, determinism, and that jitter and CCD deformation reach the
observations."""

from __future__ import annotations

import csv
import time

import numpy as np
import pyproj
import pytest
from osgeo import gdal

from egsm.core.dem import DemHeightSource
from egsm.core.errors import Cancelled, InputError
from egsm.core.feedback import Feedback
from egsm.core.rpc.model import RPCModel
from egsm.core.simulate import load_truth, simulate_block

NOISE = 0.3
OUTLIERS = 0.02


def _read(path):
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


@pytest.fixture(scope="module")
def zy3(tmp_path_factory):
    out = tmp_path_factory.mktemp("zy3")
    t = time.perf_counter()
    block = simulate_block("zy3", out, seed=0, noise_px=NOISE, outlier_fraction=OUTLIERS,
                           geoid_dem=True)
    dt = time.perf_counter() - t
    print(f"\nZY-3-like block, {len(block.observations)} observations: {dt:.2f} s "
          f"({block.timings})")
    return block


def test_files_and_headers(zy3):
    d = zy3.block_dir
    h, rows = _read(f"{d}/images.csv")
    assert h == ["image_id", "path", "sensor"]
    assert [r[0] for r in rows] == zy3.image_ids == ["S1_FWD", "S1_NAD", "S1_BWD", "S2_FWD",
                                                     "S2_NAD", "S2_BWD"]
    assert [r[2] for r in rows] == ["ZY3-FWD", "ZY3-NAD", "ZY3-BWD"] * 2
    h, obs = _read(f"{d}/observations.csv")
    assert h == ["point_id", "image_id", "sample", "line", "sigma"]
    assert len(obs) == zy3.n_observations
    h, pts = _read(f"{d}/points.csv")
    assert h == ["point_id", "lon", "lat", "height", "role", "sigma_xy", "sigma_h"]
    roles = [r[4] for r in pts]
    assert roles.count("control") == 20 and roles.count("check") == 20
    ids = {r[0] for r in rows}
    pids = {r[0] for r in pts}
    obs_p = [r[0] for r in obs]
    assert {r[1] for r in obs} <= ids
    assert pids <= set(obs_p)  # every control/check point is observed
    n_tie = len({p for p in obs_p if p.startswith("T")})
    assert n_tie == 5000
    counts = {}
    for p in obs_p:
        counts[p] = counts.get(p, 0) + 1
    assert min(counts.values()) >= 2  # a tie point is seen by two images at least
    for key in ("dem", "dem_egm96", "truth_json", "truth_points_csv", "truth_observations_csv"):
        assert key in zy3.files


def test_observation_noise_and_outliers(zy3):
    ob = zy3.observations
    good = ~ob.outlier
    e = np.r_[ob.sample[good] - ob.sample_true[good], ob.line[good] - ob.line_true[good]]
    print(f"noise: mean {e.mean():.4f} px, std {e.std():.4f} px (simulated {NOISE})")
    assert abs(e.mean()) < 0.01
    assert e.std() == pytest.approx(NOISE, rel=0.03)
    tie = np.char.startswith(ob.point_id, "T")
    assert ob.outlier.sum() == round(OUTLIERS * tie.sum())
    assert not np.any(ob.outlier & ~tie)
    big = np.hypot(ob.sample - ob.sample_true, ob.line - ob.line_true)[ob.outlier]
    assert np.median(big) > 5.0
    for im in zy3.image_ids:
        o = ob.of_image(im)
        w, h = zy3.true_model(im).width, zy3.true_model(im).height
        assert np.all((o.sample > 0) & (o.sample < w) & (o.line > 0) & (o.line < h))


def test_images_carry_the_vendor_rpc(zy3):
    for im in zy3.image_ids[:2]:
        path = zy3.files[f"image:{im}"]
        ds = gdal.Open(path)
        m = zy3.true_model(im)
        assert (ds.RasterXSize, ds.RasterYSize) == (m.width, m.height)
        rpc = RPCModel.from_gdal_metadata(ds.GetMetadata("RPC"), width=m.width, height=m.height)
        o = zy3.observations.of_image(im)
        idx = zy3.points.index()
        r = np.array([idx[p] for p in o.point_id[:300]])
        lon, lat, h = zy3.points.lon[r], zy3.points.lat[r], zy3.points.height[r]
        a = np.column_stack(rpc.project(lon, lat, h))
        b = np.column_stack(zy3.vendor_rpc(im).project(lon, lat, h))
        assert np.max(np.abs(a - b)) < 1e-7  # GDAL re-formats the TIFF RPC tag's doubles
        tr = gdal.Transformer(ds, None, ["METHOD=RPC"])
        pts, ok = tr.TransformPoints(1, list(zip(lon.tolist(), lat.tolist(), h.tolist(),
                                                 strict=True)))
        assert all(ok)
        assert np.max(np.abs(np.array(pts)[:, :2] - b)) < 1e-6
        # vendor RPC = nominal model (to ~1e-6 px) but several px from the truth
        nom = np.column_stack(zy3.nominal_model(im).project(lon, lat, h))
        true = np.column_stack([o.sample_true[:300], o.line_true[:300]])
        assert np.max(np.abs(b - nom)) < 0.01
        off = np.sqrt(np.mean(np.sum((b - true) ** 2, axis=1)))
        print(f"{im}: vendor RPC vs true image coordinates RMS {off:.2f} px")
        assert off > 1.0


def test_dem_files(zy3):
    pt = zy3.points
    sel = slice(0, 2000)
    ell = DemHeightSource(zy3.files["dem"], "ellipsoid")
    geo = DemHeightSource(zy3.files["dem_egm96"], "egm96")
    h_true = pt.height[sel]
    d1 = ell.heights(pt.lon[sel], pt.lat[sel]) - h_true
    d2 = geo.heights(pt.lon[sel], pt.lat[sel]) - h_true
    print(f"DEM minus terrain: ellipsoid {np.abs(d1).max():.3f} m, egm96 {np.abs(d2).max():.3f} m")
    assert np.abs(d1).max() < 0.5 and np.abs(d1).mean() < 0.05
    assert np.abs(d2).max() < 0.5 and np.abs(d2).mean() < 0.06


def test_load_truth_round_trip(zy3):
    back = load_truth(zy3.block_dir)
    assert back.image_ids == zy3.image_ids
    assert back.name == "zy3" and back.seed == 0
    rng = np.random.default_rng(0)
    for im in zy3.image_ids:
        for kind in ("true_model", "nominal_model"):
            a, b = getattr(zy3, kind)(im), getattr(back, kind)(im)
            s = rng.uniform(0, a.width, 50)
            l_ = rng.uniform(0, a.height, 50)
            assert np.array_equal(np.column_stack(a.localize(s, l_, 300.0)),
                                  np.column_stack(b.localize(s, l_, 300.0)))
            assert b.focal_length == a.focal_length
            assert b.principal_point == a.principal_point
            assert np.array_equal(a.line_time([0.0, 10.5]), b.line_time([0.0, 10.5]))
        lon, lat = zy3.points.lon[:50], zy3.points.lat[:50]
        assert np.array_equal(np.column_stack(back.vendor_rpc(im).project(lon, lat, 500.0)),
                              np.column_stack(zy3.vendor_rpc(im).project(lon, lat, 500.0)))
    assert np.array_equal(back.points.point_id, zy3.points.point_id)
    assert np.allclose(back.points.lon, zy3.points.lon, atol=1e-11, rtol=0)
    assert np.allclose(back.observations.sample_true, zy3.observations.sample_true, atol=1e-8,
                       rtol=0)
    assert np.allclose(back.observations.line, zy3.observations.line, atol=1e-6, rtol=0)
    assert np.array_equal(back.observations.outlier, zy3.observations.outlier)
    # the truth observations are the true model's projections of the true ground points
    o = back.observations.of_image("S2_BWD")
    idx = back.points.index()
    r = np.array([idx[p] for p in o.point_id])
    s, l_ = back.true_model("S2_BWD").project(back.points.lon[r], back.points.lat[r],
                                              back.points.height[r])
    assert np.max(np.abs(s - o.sample_true)) < 1e-6 and np.max(np.abs(l_ - o.line_true)) < 1e-6


def test_determinism():
    kw = dict(seed=5, n_tie=400, n_strips=1, nadir_lines=2048, fb_lines=1280)
    a = simulate_block("zy3", None, **kw)
    b = simulate_block("zy3", None, **kw)
    c = simulate_block("zy3", None, **{**kw, "seed": 6})
    assert np.array_equal(a.observations.sample, b.observations.sample)
    assert np.array_equal(a.observations.point_id, b.observations.point_id)
    assert np.array_equal(a.points.lat, b.points.lat)
    im = a.image_ids[0]
    assert a.vendor_rpc(im).to_gdal_metadata() == b.vendor_rpc(im).to_gdal_metadata()
    assert a.true_model(im).to_dict() == b.true_model(im).to_dict()
    assert not np.array_equal(a.points.lat[:100], c.points.lat[:100])
    assert a.true_model(im).to_dict() != c.true_model(im).to_dict()


@pytest.fixture(scope="module")
def long_strip():
    """One ZY-3-like pass with a long strip (~12 s) so that the 0.2 Hz pitch jitter shows."""
    return simulate_block("zy3", None, seed=1, noise_px=0.0, n_tie=12000, n_strips=1,
                          nadir_lines=40000, fb_lines=24000)


def _true_minus_nominal_after_affine(block, im):
    o = block.observations.of_image(im)
    idx = block.points.index()
    r = np.array([idx[p] for p in o.point_id])
    sn, ln = block.nominal_model(im).project(block.points.lon[r], block.points.lat[r],
                                             block.points.height[r])
    a = np.column_stack([np.ones_like(sn), sn, ln])
    out = []
    for d in (o.sample_true - sn, o.line_true - ln):
        c, *_ = np.linalg.lstsq(a, d, rcond=None)
        out.append(d - a @ c)
    return o, out[0], out[1]


def test_jitter_reaches_the_observations(long_strip):
    b = long_strip
    for im in ("S1_NAD", "S1_FWD"):
        m = b.true_model(im)
        o, ds, dl = _true_minus_nominal_after_affine(b, im)
        nb = 512
        edges = np.linspace(0, m.height, nb + 1)
        k = np.clip(np.digitize(o.line_true, edges) - 1, 0, nb - 1)
        step_s = (m.height / nb) * m.dt  # seconds per bin
        for res, expect in ((ds, 0.6), (dl, 0.2)):
            cnt = np.bincount(k, minlength=nb)
            mean = np.bincount(k, weights=res, minlength=nb) / np.maximum(cnt, 1)
            spec = np.abs(np.fft.rfft((mean - mean.mean()) * np.hanning(nb), n=64 * nb))
            freq = np.fft.rfftfreq(64 * nb, d=step_s)
            peak = freq[np.argmax(spec[1:]) + 1]
            print(f"{im}: {'sample' if res is ds else 'line'} residual spectrum peak "
                  f"{peak:.3f} Hz (simulated {expect} Hz)")
            assert peak == pytest.approx(expect, rel=0.05)


def test_ccd_segments_reach_the_observations(long_strip):
    b = long_strip
    for im in ("S1_NAD", "S1_FWD"):
        m = b.true_model(im)
        cam = m.camera
        o, ds, dl = _true_minus_nominal_after_affine(b, im)
        # remove the (line-only) jitter signal: subtract the running mean over lines
        nb = 256
        edges = np.linspace(0, m.height, nb + 1)
        k = np.clip(np.digitize(o.line_true, edges) - 1, 0, nb - 1)
        cnt = np.maximum(np.bincount(k, minlength=nb), 1)
        res_s = ds - (np.bincount(k, weights=ds, minlength=nb) / cnt)[k]
        res_l = dl - (np.bincount(k, weights=dl, minlength=nb) / cnt)[k]
        # piecewise-quadratic fit per CCD segment, steps at the joints vs the truth
        seg = cam.segment_index(o.sample_true)
        cols = []
        for j, sg in enumerate(cam.segments):
            q = (o.sample_true - sg.mid) / sg.half
            on = (seg == j).astype(float)
            cols += [on, on * q, on * q * q]
        a = np.column_stack(cols)
        for res, comp, sign in ((res_s, 1, -1.0), (res_l, 0, -1.0)):
            c, *_ = np.linalg.lstsq(a, res, rcond=None)
            for j in range(len(cam.segments) - 1):
                left = c[3 * j] + c[3 * j + 1] + c[3 * j + 2]
                right = c[3 * j + 3] - c[3 * j + 4] + c[3 * j + 5]
                joint = cam.segments[j].last
                d_left = cam.deformation(np.array([joint - 1e-9]))[comp][0]
                d_right = cam.deformation(np.array([joint]))[comp][0]
                expect = sign * (d_right - d_left)  # s_true - s_nominal ~ -dy, line ~ -dx
                got = right - left
                print(f"{im} joint {joint:.0f}: {'sample' if comp else 'line'} step "
                      f"{got:+.3f} px (truth {expect:+.3f})")
                assert got == pytest.approx(expect, abs=0.03)


def test_rendered_pair(tmp_path):
    t = time.perf_counter()
    b = simulate_block("rendered_pair", tmp_path, seed=3, width=400, lines=400, n_tie=300)
    print(f"rendered 2 x 400x400 block in {time.perf_counter() - t:.2f} s ({b.timings})")
    ortho_ds = gdal.Open(b.files["orthophoto"])
    ortho = ortho_ds.ReadAsArray().astype(float)
    gt = ortho_ds.GetGeoTransform()
    idx = b.points.index()
    for im in b.image_ids:
        ds = gdal.Open(b.files[f"image:{im}"])
        img = ds.ReadAsArray().astype(float)
        assert img.shape == (400, 400) and img.std() > 10
        assert ds.GetMetadata("RPC")["LINE_OFF"]
        # the image seen through the TRUE model matches the truth orthophoto at the tie points
        o = b.observations.of_image(im)
        r = np.array([idx[p] for p in o.point_id])
        col = ((b.points.lon[r] - gt[0]) / gt[1]).astype(int)
        row = ((b.points.lat[r] - gt[3]) / gt[5]).astype(int)
        v_ortho = ortho[row, col]
        v_img = img[np.floor(o.line_true).astype(int), np.floor(o.sample_true).astype(int)]
        cc = np.corrcoef(v_ortho, v_img)[0, 1]
        print(f"{im}: image vs truth orthophoto at the tie points: correlation {cc:.3f}")
        assert cc > 0.9
    # the truth orthophoto on another grid (UTM 50N, 2 m): its pixel centres, brought to lon/lat
    # by pyproj and projected through the true model, see the same radiance in the image
    e0, n0 = pyproj.Transformer.from_crs(4326, 32650, always_xy=True).transform(
        b.terrain.lon0, b.terrain.lat0)
    gt_utm = (e0 - 200.0, 2.0, 0.0, n0 + 200.0, 0.0, -2.0)
    utm = b.truth_orthophoto(gt_utm, (200, 200), "EPSG:32650").astype(float)
    jj, ii = np.meshgrid(np.arange(0, 200, 7) + 0.5, np.arange(0, 200, 7) + 0.5)
    lon, lat = pyproj.Transformer.from_crs(32650, 4326, always_xy=True).transform(
        gt_utm[0] + 2.0 * jj, gt_utm[3] - 2.0 * ii)
    m = b.true_model(b.image_ids[0])
    s, l_ = m.project(lon, lat, b.terrain)
    img = gdal.Open(b.files[f"image:{b.image_ids[0]}"]).ReadAsArray().astype(float)
    ok = (s > 1) & (s < 399) & (l_ > 1) & (l_ < 399)
    cc = np.corrcoef(utm[ii.astype(int), jj.astype(int)][ok],
                     img[l_[ok].astype(int), s[ok].astype(int)])[0, 1]
    print(f"UTM truth orthophoto vs image through the true model: correlation {cc:.3f}")
    assert ok.sum() > 100 and cc > 0.9


def test_bad_arguments_and_cancel():
    with pytest.raises(InputError, match="unknown scenario"):
        simulate_block("spot", None)
    with pytest.raises(InputError, match="unknown parameter"):
        simulate_block("zy3", None, nadir_linez=10)
    with pytest.raises(InputError, match="outlier_fraction"):
        simulate_block("zy3", None, outlier_fraction=0.9)

    class Stop(Feedback):
        def __init__(self):
            self.p = 0.0

        def set_progress(self, percent):
            self.p = percent

        def is_cancelled(self):
            return self.p >= 10

    with pytest.raises(Cancelled):
        simulate_block("zy3", None, n_tie=100, feedback=Stop())


def test_truth_rms_measures_model_error():
    """truth_rms: 0 for the true models (noise-free coordinates are theirs), px-level for the
    vendor RPCs (fitted to the biased, jitter-free nominal models)."""
    b = simulate_block("zy3", None, seed=7, n_tie=30, n_gcp=2, n_check=2)
    true = {i: b.true_model(i) for i in b.image_ids}
    assert b.truth_rms(true) < 1e-6
    assert b.truth_rms({i: b.vendor_rpc(i) for i in b.image_ids}) > 1.0
    assert b.truth_rms({}) != b.truth_rms({})  # NaN when no image is given
