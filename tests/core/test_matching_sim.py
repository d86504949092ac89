"""Tie-point extraction on the simulator's rendered stereo pair, checked against the true models.

Truth of a tie observation: the point's observation in the first image is localized with that
image's TRUE push-broom model on the TRUE terrain and projected with the other image's true
model. The matcher only sees the rendered pixels and the vendor RPCs (fitted to the nominal
models: biased by a few px and without the jitter).

"Textured ground" excludes the windows crossed by a border of the simulator's quantised
"fields": the renderer point-samples the radiance (no pixel integration, no PSF), so those step
edges are aliased and their sub-pixel position differs between two views; no area matcher can
recover it to 0.05 px (measured here: RMS ~0.15 px at such edges, see the report).
"""

from __future__ import annotations

import csv
import hashlib
import os

import numpy as np
import pytest
from osgeo import ogr

from egsm.core.errors import Cancelled, InputError
from egsm.core.feedback import Feedback
from egsm.core.matching import MatchOptions, extract_tie_points
from egsm.core.simulate import simulate_block
from egsm.core.simulate.block import texture_for
from egsm.core.simulate.render import Texture

SIZE = 640


@pytest.fixture(scope="module")
def block(tmp_path_factory):
    out = tmp_path_factory.mktemp("rendered_pair")
    return simulate_block("rendered_pair", out, seed=4, width=SIZE, lines=SIZE, n_tie=20,
                          render=True)


def truth_errors(res, blk, window):
    """(error px, on-edge flag, anchor image, anchor s, l) per non-anchor observation."""
    ob = res.observations
    order = {k: n for n, k in enumerate(res.image_ids)}
    rank = np.array([order[i] for i in ob.image_id])
    # observations are grouped by point then image order: the anchor = first row of each point
    first = np.r_[True, ob.point_id[1:] != ob.point_id[:-1]]
    anchor_row = np.maximum.accumulate(np.where(first, np.arange(len(ob)), 0))
    other = ~first
    a_row = anchor_row[other]
    assert np.all(rank[a_row] < rank[other])
    err = np.full(other.sum(), np.nan)
    edge = np.zeros(other.sum(), bool)
    tex = texture_for(blk.scenario)
    # the quantised fields are the first three octaves: a 3-octave texture with the same seed
    # draws the same lattice tables (row-major random stream) and so equals that low part
    low_tex = Texture(seed=tex.seed, octaves=3, coarsest=tex.coarsest,
                      persistence=tex.persistence)
    h = window // 2
    uu, vv = np.meshgrid(np.arange(-h, h + 1), np.arange(-h, h + 1))
    a_im = ob.image_id[a_row]
    for aid in np.unique(a_im):
        ma = blk.true_model(aid)
        m = np.flatnonzero(a_im == aid)
        s_a, l_a = ob.sample[a_row[m]], ob.line[a_row[m]]
        lon, lat = ma.localize(s_a, l_a, blk.terrain)
        hh = blk.terrain.heights(lon, lat)
        lo2, la2 = ma.localize((s_a[:, None] + uu.ravel()).ravel(),
                               (l_a[:, None] + vv.ravel()).ravel(), blk.terrain)
        x, y = blk.terrain.local_xy(lo2, la2)
        low = low_tex.noise(x, y)
        fields = np.floor(np.clip(0.5 + 2.0 * (low - 0.5), 0.0, 0.999) * 5.0).reshape(m.size, -1)
        edge[m] = fields.min(axis=1) != fields.max(axis=1)
        o_id = ob.image_id[other][m]
        for oid in np.unique(o_id):
            sel = o_id == oid
            ts, tl = blk.true_model(oid).project(lon[sel], lat[sel], hh[sel])
            rows = np.flatnonzero(other)[m[sel]]
            err[m[sel]] = np.hypot(ob.sample[rows] - ts, ob.line[rows] - tl)
    return err, edge


def coverage_gaps(res, blk, grid=10, window=21):
    """Cells of a grid x grid partition of the overlap (in the first image) fully inside the
    overlap but without a tie observation."""
    a, b = res.image_ids[:2]
    ma, mb = blk.true_model(a), blk.true_model(b)
    w, hgt = ma.width, ma.height
    margin = window // 2 + 2
    xs = np.linspace(0.5, w - 0.5, 121)
    ss, ll = np.meshgrid(xs, xs)
    lon, lat = ma.localize(ss.ravel(), ll.ravel(), blk.terrain)
    ts, tl = mb.project(lon, lat, blk.terrain.heights(lon, lat))
    ins = ((ts >= margin) & (ts <= mb.width - margin) & (tl >= margin)
           & (tl <= mb.height - margin)).reshape(ss.shape)
    ins &= (ss >= margin) & (ss <= w - margin) & (ll >= margin) & (ll <= hgt - margin)
    s0, s1 = ss[ins].min(), ss[ins].max()
    l0, l1 = ll[ins].min(), ll[ins].max()
    ob = res.observations
    m = ob.image_id == a
    cs = np.clip(((ob.sample[m] - s0) / (s1 - s0) * grid).astype(int), 0, grid - 1)
    cl = np.clip(((ob.line[m] - l0) / (l1 - l0) * grid).astype(int), 0, grid - 1)
    have = np.zeros((grid, grid), bool)
    inside_pts = (ob.sample[m] >= s0) & (ob.sample[m] <= s1) & (ob.line[m] >= l0) & (
        ob.line[m] <= l1)
    have[cl[inside_pts], cs[inside_pts]] = True
    gaps = []
    for i in range(grid):
        for j in range(grid):
            q = ((ss >= s0 + (s1 - s0) * j / grid) & (ss <= s0 + (s1 - s0) * (j + 1) / grid)
                 & (ll >= l0 + (l1 - l0) * i / grid) & (ll <= l0 + (l1 - l0) * (i + 1) / grid))
            if q.any() and ins[q].all() and not have[i, j]:
                gaps.append((i, j))
    return gaps


def report(name, res, err, edge):
    tex = ~edge
    gross = np.count_nonzero(err > 1.0)
    print(f"\n{name}: {res.n_points} tie points, {len(res.observations)} observations, "
          f"time {res.timings['total']:.2f} s; truth error RMS {np.sqrt(np.mean(err ** 2)):.4f} "
          f"px (all), {np.sqrt(np.mean(err[tex] ** 2)):.4f} px on textured ground "
          f"({tex.sum()} points), {np.sqrt(np.mean(err[edge] ** 2)):.4f} px at aliased field "
          f"edges ({edge.sum()}); max {err.max():.3f} px; > 0.5 px: "
          f"{np.count_nonzero(err > 0.5)}; > 1 px: {gross}; median score "
          f"{res.median_score:.4f}; median residual {res.stats['median_residual_px']:.4f} px")


@pytest.mark.parametrize("use_dem", [True, False], ids=["dem", "mean-height+seeds"])
def test_rendered_pair_accuracy_and_coverage(block, tmp_path, use_dem):
    dem = block.files["dem"] if use_dem else None
    res = extract_tie_points(block.block_dir, tmp_path / "out", dem=dem)
    err, edge = truth_errors(res, block, res.options.window)
    report("DEM" if use_dem else "no DEM", res, err, edge)
    assert res.n_points > 500
    assert np.all(res.tracks.n_views == 2)
    # accuracy against the true models
    assert np.sqrt(np.mean(err[~edge] ** 2)) <= 0.05
    assert np.count_nonzero(~edge) > 100
    assert np.count_nonzero(err > 1.0) < 0.005 * err.size
    assert np.sqrt(np.mean(err ** 2)) < 0.2  # aliased edges included
    # coverage: every cell of a 10 x 10 grid over the overlap holds a point
    gaps = coverage_gaps(res, block, 10, res.options.window)
    assert not gaps, f"empty cells {gaps}"
    # the RPC bias of the second image (relative to the first, the gauge) is found: a few px,
    # and the residuals after the affine compensation are small (jitter left, by design)
    assert res.stats["median_residual_px"] < 0.2
    if not use_dem:
        assert res.stats["seed_points"] >= 20


def test_outputs(block, tmp_path):
    before = {n: hashlib.sha256(open(os.path.join(block.block_dir, n), "rb").read()).hexdigest()
              for n in ("images.csv", "observations.csv")}
    out = tmp_path / "ties"
    res = extract_tie_points(block.block_dir, out, dem=block.files["dem"],
                             options=MatchOptions(grid_cells=16))
    after = {n: hashlib.sha256(open(os.path.join(block.block_dir, n), "rb").read()).hexdigest()
             for n in before}
    assert before == after  # inputs untouched
    # observations.csv: exchange format, same numbers as the result
    with open(out / "observations.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["point_id", "image_id", "sample", "line", "sigma"]
    assert len(rows) == len(res.observations)
    np.testing.assert_allclose([float(r["sample"]) for r in rows], res.observations.sample,
                               atol=1e-6)
    assert min(float(r["sigma"]) for r in rows) >= 0.1  # MIN_SIGMA_PX
    # images.csv written (the folder had none), paths relative to it and readable
    with open(out / "images.csv", newline="") as fh:
        imgs = list(csv.DictReader(fh))
    assert [r["image_id"] for r in imgs] == list(res.image_ids)
    for r in imgs:
        assert os.path.exists(os.path.join(out, r["path"]))
    # GeoPackage point layer
    ds = ogr.Open(str(out / "tie_points.gpkg"))
    lyr = ds.GetLayerByName("tie_points")
    assert lyr.GetFeatureCount() == res.n_points
    names = [lyr.GetLayerDefn().GetFieldDefn(k).GetName()
             for k in range(lyr.GetLayerDefn().GetFieldCount())]
    assert names == ["point_id", "n_views", "score", "residual_px", "height_m", "images"]
    assert lyr.GetSpatialRef().GetAuthorityCode(None) == "4326"
    f = lyr.GetNextFeature()
    k = list(res.tracks.point_id).index(f.GetField("point_id"))
    assert f.GetGeometryRef().GetX() == pytest.approx(res.tracks.lon[k], abs=1e-9)
    assert f.GetField("n_views") == res.tracks.n_views[k]
    ds = None
    assert (out / "tie_points.json").exists()
    assert not [p for p in os.listdir(out) if ".egsm-tmp-" in p]
    # the input block folder holds observations.csv: refuse to write there
    with pytest.raises(InputError, match="never overwritten"):
        extract_tie_points(block.block_dir, block.block_dir)
    # a list of images gives the same points (same ids from the file names)
    res2 = extract_tie_points([block.files[f"image:{i}"] for i in block.image_ids], None,
                              dem=block.files["dem"], options=MatchOptions(grid_cells=16))
    assert res2.image_ids == res.image_ids and res2.n_points == res.n_points


class _CancelAfter(Feedback):
    def __init__(self, at: float) -> None:
        self.at, self.last = at, 0.0

    def set_progress(self, percent: float) -> None:
        self.last = max(self.last, percent)

    def is_cancelled(self) -> bool:
        return self.last >= self.at


def test_cancel_writes_nothing(block, tmp_path):
    out = tmp_path / "cancelled"
    with pytest.raises(Cancelled):
        extract_tie_points(block.block_dir, out, dem=block.files["dem"],
                           feedback=_CancelAfter(20.0), options=MatchOptions(grid_cells=8))
    assert not out.exists() or not os.listdir(out)


def test_bad_inputs(block, tmp_path):
    with pytest.raises(InputError, match="images.csv"):
        extract_tie_points(str(tmp_path), None)
    with pytest.raises(InputError, match="at least two"):
        extract_tie_points([block.files[f"image:{block.image_ids[0]}"]], None)
    with pytest.raises(InputError, match="unknown image id"):
        extract_tie_points(block.block_dir, None, pairs=[("IMG_1", "nope")])
    # an output folder holding another block's images.csv is refused before any work
    other = tmp_path / "other"
    other.mkdir()
    (other / "images.csv").write_text("image_id,path,sensor\nX,x.tif,S\n")
    with pytest.raises(InputError, match="lacks the image"):
        extract_tie_points(block.block_dir, other)
    assert sorted(os.listdir(other)) == ["images.csv"]
