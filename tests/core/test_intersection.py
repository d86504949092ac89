"""Multi-image forward intersection (``egsm.core.intersection``) against independent truth.

Truth: ground points chosen here, converted to ECEF by pyproj (EPSG:4979 -> 4978) and projected
into real WorldView-3 images (the JAX_068 crops of ``<repo>/../shared/data/rpc``, vendor RPCs
read by ``core.rpc.io``) by GDAL's own RPC transformer; the expected scatter of noisy solutions
comes from GDAL-derived Jacobians (chi-square bands), the kernel's weighted solution on a linear
problem from numpy's least squares.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyproj
import pytest
from scipy import stats

from egsm.core import RPCModel
from egsm.core.errors import InputError
from egsm.core.intersection import intersect_points, triangulate

JAX = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "rpc" / "worldview3" \
    / "dfc2019_jax068_satnerf"
IMAGES = ("JAX_068_001_RGB", "JAX_068_005_RGB", "JAX_068_011_RGB", "JAX_068_016_RGB")
needs_jax = pytest.mark.skipif(not (JAX / "rpcs_raw").is_dir(),
                               reason="../shared/data/rpc (WV3 JAX_068 set) is not present")

TO_ECEF = pyproj.Transformer.from_crs(4979, 4978, always_xy=True)
TO_GEO = pyproj.Transformer.from_crs(4978, 4979, always_xy=True)


class _Gdal:
    """GDAL's RPC transformer for one RPC (ground lon/lat/h -> GDAL pixel)."""

    def __init__(self, rpc: RPCModel) -> None:
        from osgeo import gdal

        w, h = rpc.raster_size()
        self.ds = gdal.GetDriverByName("MEM").Create("", w, h, 1)
        self.ds.SetMetadata(rpc.to_gdal_metadata(), "RPC")
        self.tr = gdal.Transformer(self.ds, None, ["METHOD=RPC"])

    def project(self, lon, lat, h) -> tuple[np.ndarray, np.ndarray]:
        out, ok = self.tr.TransformPoints(1, np.column_stack([lon, lat, h]).tolist())
        assert all(ok)
        out = np.asarray(out)
        return out[:, 0], out[:, 1]


@pytest.fixture(scope="module")
def scene():
    """Four real RPCs, their GDAL transformers and 200 ground points in the crops' footprint."""
    rpcs = {iid: RPCModel.read(JAX / "rpcs_raw" / f"{iid}.json") for iid in IMAGES}
    gd = {iid: _Gdal(m) for iid, m in rpcs.items()}
    # footprint of the first crop at its height offset, by GDAL's inverse, shrunk to the middle
    first = rpcs[IMAGES[0]]
    w, h = first.raster_size()
    from osgeo import gdal

    inv = gdal.Transformer(gd[IMAGES[0]].ds, None,
                           ["METHOD=RPC", f"RPC_HEIGHT={first.height_off}"])
    corners, ok = inv.TransformPoints(0, [(0.2 * w, 0.2 * h, 0), (0.8 * w, 0.8 * h, 0)])
    assert all(ok)
    (lo0, la0, _), (lo1, la1, _) = corners
    rng = np.random.default_rng(3)
    n = 200
    lon = rng.uniform(min(lo0, lo1), max(lo0, lo1), n)
    lat = rng.uniform(min(la0, la1), max(la0, la1), n)
    hh = first.height_off + rng.uniform(-25.0, 25.0, n)
    X = np.column_stack(TO_ECEF.transform(lon, lat, hh))
    return rpcs, gd, (lon, lat, hh), X


def _observe(gd, ground, images, pts):
    """Observations (point index, image id, s, l) of points ``pts`` in ``images`` by GDAL."""
    lon, lat, h = ground
    op, oi, s, l_ = [], [], [], []
    for iid in images:
        ps, pl = gd[iid].project(lon[pts], lat[pts], h[pts])
        op.append(np.arange(pts.size))
        oi += [iid] * pts.size
        s.append(ps)
        l_.append(pl)
    return np.concatenate(op), np.array(oi), np.concatenate(s), np.concatenate(l_)


@needs_jax
def test_noise_free_rays_meet_at_the_truth(scene):
    rpcs, gd, ground, X_true = scene
    pts = np.arange(X_true.shape[0])
    op, oi, s, l_ = _observe(gd, ground, IMAGES, pts)
    X, r = triangulate(rpcs, op, oi, s, l_, h0=0.0)  # start: first ray at h = 0
    # GDAL's and egsm's RPC evaluations agree to <= 1e-6 px (test_rpc_model); at 0.3 m GSD and
    # a few px per metre of parallax that is micrometres: 0.1 mm leaves a wide margin
    assert np.linalg.norm(X - X_true, axis=1).max() < 1e-4
    assert np.abs(r).max() < 1e-5
    # two rays suffice, and the models may be a sequence indexed by image number
    two = np.isin(oi, IMAGES[1:3])
    k = np.array([IMAGES.index(i) for i in oi[two]])
    X2, _ = triangulate([rpcs[i] for i in IMAGES], op[two], k, s[two], l_[two], init_models={
        1: rpcs[IMAGES[1]], 2: rpcs[IMAGES[2]]}, h0=50.0)
    assert np.linalg.norm(X2 - X_true, axis=1).max() < 1e-4


@needs_jax
def test_noisy_rays_scatter_as_their_covariance(scene):
    """Gaussian noise of sigma px: the point errors follow ``N(0, sigma^2 (J^T J)^-1)`` and the
    residuals ``sigma^2 chi2(2 n_obs - 3 n_pts)`` (two-sided 1e-4 bands), J from GDAL."""
    rpcs, gd, ground, X_true = scene
    lon, lat, h = ground
    sigma = 0.3
    pts = np.arange(X_true.shape[0])
    op, oi, s, l_ = _observe(gd, ground, IMAGES, pts)
    rng = np.random.default_rng(8)
    X, r = triangulate(rpcs, op, oi, s + rng.normal(0, sigma, s.size),
                       l_ + rng.normal(0, sigma, s.size), h0=0.0)
    # errors in (lon deg, lat deg, h m) and GDAL's Jacobian in the same coordinates
    lo, la, hh = TO_GEO.transform(X[:, 0], X[:, 1], X[:, 2])
    e = np.column_stack([lo - lon, la - lat, hh - h])
    N = np.zeros((pts.size, 3, 3))
    steps = (1e-6, 1e-6, 1.0)
    for iid in IMAGES:
        J = np.zeros((pts.size, 2, 3))
        for j, d in enumerate(steps):
            off = [np.zeros(pts.size), np.zeros(pts.size), np.zeros(pts.size)]
            off[j] = np.full(pts.size, d)
            p = gd[iid].project(lon + off[0], lat + off[1], h + off[2])
            m = gd[iid].project(lon - off[0], lat - off[1], h - off[2])
            J[:, 0, j] = (p[0] - m[0]) / (2 * d)
            J[:, 1, j] = (p[1] - m[1]) / (2 * d)
        N += np.einsum("nki,nkj->nij", J, J)
    maha = float(np.einsum("ni,nij,nj->", e, N, e)) / sigma**2
    print(f"\nMahalanobis {maha:.1f} (dof {3 * pts.size}), residual chi2 "
          f"{float(np.sum(r**2)) / sigma**2:.1f} (dof {2 * op.size - 3 * pts.size})")
    dof = 3 * pts.size
    assert stats.chi2.ppf(1e-4, dof) < maha < stats.chi2.ppf(1 - 1e-4, dof)
    ssr = float(np.sum(r**2)) / sigma**2
    dof_r = 2 * op.size - 3 * pts.size
    assert stats.chi2.ppf(1e-4, dof_r) < ssr < stats.chi2.ppf(1 - 1e-4, dof_r)
    # and the noise-free solution is far inside that scatter (the errors are the noise's)
    assert np.median(np.linalg.norm(e[:, 2:], axis=1)) > 1e-3


@needs_jax
def test_weights_pull_of_a_wrong_ray(scene):
    rpcs, gd, ground, X_true = scene
    pts = np.arange(40)
    op, oi, s, l_ = _observe(gd, ground, IMAGES[:3], pts)
    wrong = oi == IMAGES[2]
    s = s + np.where(wrong, 3.0, 0.0)  # a 3 px mismatch in the third image
    err = {}
    for w_bad in (1.0, 0.01, 0.0):
        w = np.where(wrong, w_bad, 1.0)
        X, _ = triangulate(rpcs, op, oi, s, l_, weights=w, h0=0.0)
        err[w_bad] = np.linalg.norm(X - X_true[pts], axis=1)
    assert np.all(err[1.0] > 0.1)  # metres: the wrong ray moves the point
    # down-weighted 100x, it pulls ~100x less; at weight 0 the point is the good rays' own
    assert np.all(err[0.01] < 0.05 * err[1.0]) and np.all(err[0.01] > 1e-4 * err[1.0])
    assert err[0.0].max() < 1e-3
    with pytest.raises(ValueError, match="weights"):
        triangulate(rpcs, op, oi, s, l_, weights=np.ones(3), h0=0.0)


@needs_jax
def test_points_with_fewer_than_two_rays_keep_their_start(scene):
    rpcs, gd, ground, X_true = scene
    pts = np.arange(6)
    op, oi, s, l_ = _observe(gd, ground, IMAGES[:2], pts)
    single = (op >= 3) & (oi == IMAGES[1])  # points 3..5 keep only their first-image ray
    op, oi, s, l_ = op[~single], oi[~single], s[~single], l_[~single]
    X0 = X_true[np.r_[pts, 0]] + np.array([5.0, -3.0, 8.0])  # 7 points: the last has no ray
    X, r = triangulate(rpcs, op, oi, s, l_, X0=X0)
    assert np.array_equal(X[3:], X0[3:])
    assert np.linalg.norm(X[:3] - X_true[:3], axis=1).max() < 1e-3
    assert r.shape == (op.size, 2) and np.all(np.isfinite(r))
    one = np.isin(op, [3, 4, 5])
    assert np.abs(r[one]).max() > 1.0  # reported at the (wrong) start, not hidden
    # the start from localization needs a model that can localize
    with pytest.raises(InputError, match="cannot localize"):
        triangulate({i: _Gdal(rpcs[i]) for i in IMAGES[:2]}, op, oi, s, l_)
    with pytest.raises(InputError, match="no model for image"):
        triangulate({IMAGES[0]: rpcs[IMAGES[0]]}, op, oi, s, l_, X0=X0)


def test_kernel_solves_the_weighted_linear_problem():
    """Linear rays ``r_o = A_o X_p - m_o``: one step is the weighted least-squares point (numpy
    ``lstsq`` per point); the second step is below ``tol`` and ends the iteration."""
    rng = np.random.default_rng(1)
    n_pts, per = 50, 4
    obs_point = np.repeat(np.arange(n_pts), per)
    A = rng.normal(0.0, 2.0, (obs_point.size, 2, 3))
    m = rng.normal(0.0, 100.0, (obs_point.size, 2))
    w = rng.uniform(0.1, 3.0, obs_point.size)
    calls = []

    def plin(X):
        calls.append(1)
        return np.einsum("nij,nj->ni", A, X[obs_point]) - m, A

    X0 = rng.normal(0.0, 10.0, (n_pts, 3))
    X0_copy = X0.copy()
    X = intersect_points(plin, X0, obs_point, n_iter=8, tol=1e-4, weights=w)
    assert len(calls) == 2 and np.array_equal(X0, X0_copy)
    for p in range(n_pts):
        o = obs_point == p
        sw = np.sqrt(w[o])[:, None, None]
        x, *_ = np.linalg.lstsq((A[o] * sw).reshape(-1, 3), (m[o] * sw[:, :, 0]).ravel(),
                                rcond=None)
        assert np.allclose(X[p], x, rtol=0, atol=1e-6 * (1 + np.abs(x).max()))
    # non-finite rows are left out (here: one of each point's four rays)
    bad = np.arange(obs_point.size) % per == 0

    def plin_nan(X):
        r, J = plin(X)
        return np.where(bad[:, None], np.nan, r), J

    Xb = intersect_points(plin_nan, X0, obs_point, weights=w)
    Xg = intersect_points(lambda X: tuple(a[~bad] for a in plin(X)), X0, obs_point[~bad],
                          weights=w[~bad])
    assert np.allclose(Xb, Xg, rtol=0, atol=1e-9)
