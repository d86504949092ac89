"""Matcher building blocks against independent truth: scipy's interpolation, known shifts and
affine warps, pyramid coordinates, interest-point spreading, option checks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from egsm.core.errors import InputError
from egsm.core.matching import MatchOptions
from egsm.core.matching import _kernels as mk
from egsm.core.matching.correlate import (
    lsm,
    match_points,
    ncc_peak,
    ncc_surface,
    sample_affine,
    spline_coefficients,
)
from egsm.core.matching.features import build_pyramid, interest_points


def band_limited(shape, seed, sigma=2.0):
    """Smooth random texture (Gaussian-filtered white noise: negligible energy above Nyquist/2)."""
    rng = np.random.default_rng(seed)
    img = ndimage.gaussian_filter(rng.normal(0.0, 1.0, shape), sigma)
    return (100.0 + 40.0 * img / img.std()).astype(np.float32)


def scipy_grid(image, s, l_, a, off, order):
    """Reference sampling with scipy.ndimage.map_coordinates (array coords = GDAL - 0.5)."""
    uu, vv = np.meshgrid(off, off)
    ss = s[:, None, None] + a[:, 0, 0, None, None] * uu + a[:, 0, 1, None, None] * vv
    ll = l_[:, None, None] + a[:, 1, 0, None, None] * uu + a[:, 1, 1, None, None] * vv
    return ndimage.map_coordinates(image, [ll.ravel() - 0.5, ss.ravel() - 0.5], order=order,
                                   prefilter=False, mode="mirror").reshape(ss.shape)


@pytest.mark.parametrize("numba_off", [False, True])
@pytest.mark.parametrize("order", [1, 3])
def test_sample_affine_matches_scipy(monkeypatch, numba_off, order):
    if numba_off:
        monkeypatch.setenv("EGSM_NO_NUMBA", "1")
    elif mk.kernels() is None:
        pytest.skip("numba not installed")
    rng = np.random.default_rng(1)
    img = rng.random((120, 150)).astype(np.float32)
    src = spline_coefficients(img) if order == 3 else img
    n = 40
    s = rng.uniform(20, 130, n)
    l_ = rng.uniform(20, 100, n)
    a = np.eye(2) + rng.normal(0.0, 0.3, (n, 2, 2))
    off = np.arange(-6, 7, dtype=float)
    got, inside = sample_affine(src, s, l_, a, off, order)
    ref = scipy_grid(src, s, l_, a, off, order)
    ins = inside
    assert ins.sum() > 20
    np.testing.assert_allclose(got[ins], ref[ins], atol=2e-5)
    # a cubic spline interpolates: at pixel centres it returns the pixel values
    if order == 3:
        v, _ = sample_affine(src, np.array([40.5]), np.array([30.5]), np.eye(2)[None], off, 3)
        np.testing.assert_allclose(v[0], img[24:37, 34:47], atol=1e-4)


@pytest.mark.parametrize("numba_off", [False, True])
def test_ncc_finds_known_shift(monkeypatch, numba_off):
    if numba_off:
        monkeypatch.setenv("EGSM_NO_NUMBA", "1")
    img = band_limited((200, 200), 2, sigma=1.5)
    rng = np.random.default_rng(3)
    n, w = 30, 15
    du_true = rng.integers(-3, 4, n)
    dv_true = rng.integers(-3, 4, n)
    ci = rng.integers(40, 160, (n, 2))
    h = w // 2
    tpl = np.stack([img[y - h:y + h + 1, x - h:x + h + 1] for y, x in ci])
    r = 4  # search radius <= 7: the direct (numba) path
    sch = np.stack([img[y - dv - h - r:y - dv + h + r + 1, x - du - h - r:x - du + h + r + 1]
                    for (y, x), du, dv in zip(ci, du_true, dv_true, strict=True)])
    surf = ncc_surface(tpl, sch)
    du, dv, peak, interior = ncc_peak(surf)
    # the template sits at offset (du, dv) of a search area centred du, dv before it: the
    # integer peak is exact, the parabola vertex stays within 0.1 px of it
    np.testing.assert_array_equal(np.rint(du), du_true)
    np.testing.assert_array_equal(np.rint(dv), dv_true)
    assert np.abs(du - du_true).max() < 0.1 and np.abs(dv - dv_true).max() < 0.1
    np.testing.assert_allclose(peak, 1.0, atol=1e-9)
    assert interior.all()
    # the FFT path (large search) gives the same surface
    monkeypatch.setenv("EGSM_NO_NUMBA", "1")
    np.testing.assert_allclose(ncc_surface(tpl, sch), surf, atol=1e-9)


def warped_pair(shift, amat, seed=5, size=220):
    """A band-limited image and its exact affine warp: target(t) = ref(p) with
    t = c + amat (p - c) + shift (GDAL coordinates, c = image centre)."""
    ref = band_limited((size, size), seed, sigma=1.6).astype(np.float64)
    co = ndimage.spline_filter(ref, 3, mode="mirror")
    c = size / 2.0
    inv = np.linalg.inv(amat)
    jj, ii = np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5)
    t = np.stack([jj.ravel(), ii.ravel()])
    p = inv @ (t - c - np.asarray(shift)[:, None]) + c
    tgt = ndimage.map_coordinates(co, [p[1] - 0.5, p[0] - 0.5], order=3, prefilter=False,
                                  mode="mirror").reshape(size, size)
    return ref.astype(np.float32), tgt.astype(np.float32), c


def test_lsm_recovers_affine_shift():
    shift = np.array([2.37, -1.62])
    amat = np.array([[1.03, 0.05], [-0.04, 0.97]])
    ref, tgt, c = warped_pair(shift, amat)
    rng = np.random.default_rng(7)
    n = 40
    ps = np.floor(rng.uniform(70, 150, n)) + 0.5
    pl = np.floor(rng.uniform(70, 150, n)) + 0.5
    true = amat @ (np.stack([ps, pl]) - c) + c + shift[:, None]
    off = np.arange(-10, 11, dtype=float)
    eye = np.broadcast_to(np.eye(2), (n, 2, 2))
    tpl, _ = sample_affine(spline_coefficients(ref), ps, pl, eye, off, 3)
    # start 0.6 px off with the identity shape
    s0, l0 = true[0] + 0.6, true[1] - 0.4
    s, l_, a, corr, sigma, conv = lsm(tpl, spline_coefficients(tgt), s0, l0, eye.copy())
    assert conv.all()
    err = np.hypot(s - true[0], l_ - true[1])
    print(f"LSM on an exact affine warp: max error {err.max():.4f} px, max |A - A_true| "
          f"{np.abs(a - amat).max():.4f}, min correlation {corr.min():.5f}")
    assert err.max() < 0.01
    np.testing.assert_allclose(a, np.broadcast_to(amat, a.shape), atol=0.01)
    assert corr.min() > 0.999 and np.all(sigma < 0.02)


def test_match_points_coarse_to_fine_from_far_prediction():
    shift = np.array([17.3, -11.8])  # far beyond the LSM pull-in range: the pyramid must find it
    amat = np.array([[0.98, 0.02], [0.03, 1.02]])
    ref, tgt, c = warped_pair(shift, amat, seed=11, size=320)
    rng = np.random.default_rng(8)
    n = 30
    ps = np.floor(rng.uniform(100, 220, n)) + 0.5
    pl = np.floor(rng.uniform(100, 220, n)) + 0.5
    true = amat @ (np.stack([ps, pl]) - c) + c + shift[:, None]
    pr, pt = build_pyramid(ref, 2), build_pyramid(tgt, 2)
    out = match_points(pr, spline_coefficients(ref), pt, spline_coefficients(tgt), ps, pl,
                       ps.copy(), pl.copy(), np.broadcast_to(np.eye(2), (n, 2, 2)), window=17,
                       search_px=24.0, levels=2, min_correlation=0.8, coarse_correlation=0.5)
    assert out.ok.all(), np.bincount(out.stage)
    err = np.hypot(out.s - true[0], out.l - true[1])
    assert err.max() < 0.01


def test_pyramid_scales_gdal_coordinates():
    img = band_limited((64, 96), 4)
    pyr = build_pyramid(img, 2)
    assert [p.shape for p in pyr] == [(64, 96), (32, 48), (16, 24)]
    # level-2 pixel (I, J) = mean of the 4x4 block; its centre (J + 0.5, I + 0.5) * 4 in GDAL px
    np.testing.assert_allclose(pyr[2][3, 5], img[12:16, 20:24].mean(), rtol=1e-6)
    # a linear ramp sampled at GDAL (s, l) / f gives the same value at every level
    ramp = np.add.outer(np.arange(64) * 0.5, np.arange(96) * 1.0).astype(np.float32) + 0.75
    pr = build_pyramid(ramp, 2)
    s, l_ = np.array([37.3]), np.array([21.9])
    vals = [sample_affine(p, s / 2**k, l_ / 2**k, np.eye(2)[None], np.zeros(1), 1)[0][0, 0, 0]
            for k, p in enumerate(pr)]
    np.testing.assert_allclose(vals, ((s - 0.5) + 0.5 * (l_ - 0.5) + 0.75)[0], atol=1e-4)


def test_interest_points_one_per_cell_and_textured():
    img = band_limited((300, 400), 9, sigma=1.2)
    img[:, 300:] = 50.0  # flat right quarter: no texture, no points
    ip = interest_points(img, 8, margin=12, window=15, min_contrast=1.0)
    assert (ip.cells_x, ip.cells_y) == (8, 6)
    assert np.unique(ip.cell).size == len(ip)
    # every textured cell (columns 0..5) has its one point; in the flat part only windows
    # reaching back over the texture border (at most half a window in) can hold one
    cx = ip.cell % ip.cells_x
    assert set(range(6)) <= set(np.unique(cx)) and len(ip) >= 6 * 6
    assert ip.sample.max() < 300 + 7 and ip.sample.min() >= 12 and ip.line.min() >= 12
    # points sit at pixel centres
    np.testing.assert_allclose(ip.sample % 1.0, 0.5)
    none = interest_points(np.full((100, 100), 7.0, np.float32), 4, margin=5, window=11,
                           min_contrast=1.0)
    assert len(none) == 0


@pytest.mark.parametrize("field, value", [("window", 8), ("window", 5), ("grid_cells", 0),
                                          ("search_px", 0.0), ("min_correlation", 1.0),
                                          ("levels", -1), ("max_fb_px", 0.0),
                                          ("smooth_sigma", -1.0)])
def test_options_are_checked(field, value):
    with pytest.raises(InputError, match=field):
        MatchOptions(**{field: value})


def test_auto_levels():
    o = MatchOptions(search_px=40.0, window=21)
    assert o.pyramid_levels(2000) == 2  # 40 / 4 = 10 <= 12 px at level 2
    assert o.pyramid_levels(120) == 0  # 120 / 2^L >= 3 windows
    assert MatchOptions(search_px=100.0).pyramid_levels(2000) == 4  # 100 / 16 <= 12
    assert MatchOptions(search_px=5.0).pyramid_levels(2000) == 0
    assert MatchOptions(levels=2).pyramid_levels(2000) == 2
