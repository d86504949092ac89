"""Tests of egsm.core.geodesy against pyproj (EPSG:4979 <-> EPSG:4978) and a 50-digit reference."""

from __future__ import annotations

import threading
import time

import numpy as np
import pyproj
import pytest

from egsm.core.geodesy import (
    ecef_to_geodetic,
    enu_frame,
    geodetic_to_ecef,
    transformer,
    utm_epsg_for,
)


def _points(n: int, h_min: float, h_max: float, seed: int) -> tuple[np.ndarray, ...]:
    """Random geodetic points (uniform on the sphere) plus poles / antimeridian / equator cases."""
    rng = np.random.default_rng(seed)
    lon = rng.uniform(-180.0, 180.0, n)
    lat = np.degrees(np.arcsin(rng.uniform(-1.0, 1.0, n)))
    h = rng.uniform(h_min, h_max, n)
    special_lat = [90.0, -90.0, 89.99999999, -89.9999999, 0.0, 0.0, 45.0, -45.0, 89.9, -89.9]
    special_lon = [0.0, 0.0, 180.0, -180.0, 180.0, -180.0, 179.99999999, -179.99999999, 90.0, -90.0]
    k = len(special_lat)
    lat[:k] = special_lat
    lon[:k] = special_lon
    h[:k] = np.linspace(h_min, h_max, k)
    return lon, lat, h


def _dlon_m(lon_a: np.ndarray, lon_b: np.ndarray, lat: np.ndarray) -> np.ndarray:
    """Longitude difference as an arc length on a unit sphere, in degrees (wrap-safe)."""
    d = (lon_a - lon_b + 180.0) % 360.0 - 180.0
    return np.abs(d) * np.cos(np.radians(lat))


def test_forward_matches_pyproj_ground_to_orbit() -> None:
    lon, lat, h = _points(20000, -100.0, 900e3, seed=1)
    x, y, z = geodetic_to_ecef(lon, lat, h)
    px, py, pz = transformer(4979, 4978).transform(lon, lat, h)
    err = np.max(np.abs(np.stack([x - px, y - py, z - pz])))
    assert err <= 1e-6, err


def test_inverse_matches_pyproj_near_ground() -> None:
    # PROJ 9.1's own inverse (one Bowring step) is itself only good to 1e-6 m below ~10 km height
    # (5.8 mm at 900 km, see test_inverse_recovers_pyproj_forward_to_orbit for the full range).
    lon, lat, h = _points(20000, -100.0, 9000.0, seed=2)
    x, y, z = transformer(4979, 4978).transform(lon, lat, h)
    a_lon, a_lat, a_h = ecef_to_geodetic(x, y, z)
    b_lon, b_lat, b_h = transformer(4978, 4979).transform(x, y, z)
    assert np.max(np.abs(a_h - b_h)) <= 1e-6
    assert np.max(np.abs(a_lat - b_lat)) <= 1e-10
    assert np.max(_dlon_m(a_lon, b_lon, a_lat)) <= 1e-10


def test_inverse_recovers_pyproj_forward_to_orbit() -> None:
    lon, lat, h = _points(20000, -100.0, 900e3, seed=3)
    x, y, z = transformer(4979, 4978).transform(lon, lat, h)
    a_lon, a_lat, a_h = ecef_to_geodetic(x, y, z)
    assert np.max(np.abs(a_h - h)) <= 1e-6
    assert np.max(np.abs(a_lat - lat)) <= 1e-10
    assert np.max(_dlon_m(a_lon, lon, lat)) <= 1e-10
    assert np.all((a_lon > -180.0) & (a_lon <= 180.0))


def test_inverse_against_50_digit_reference() -> None:
    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 50
    a = mp.mpf(6378137)
    f = 1 / mp.mpf("298.257223563")
    e2 = f * (2 - f)
    lon, lat, h = _points(150, -100.0, 1000e3, seed=4)
    ecef = []
    for lo, la, hh in zip(lon, lat, h, strict=True):
        lam, phi = mp.radians(mp.mpf(lo)), mp.radians(mp.mpf(la))
        n = a / mp.sqrt(1 - e2 * mp.sin(phi) ** 2)
        ecef.append(
            [
                float((n + hh) * mp.cos(phi) * mp.cos(lam)),
                float((n + hh) * mp.cos(phi) * mp.sin(lam)),
                float((n * (1 - e2) + hh) * mp.sin(phi)),
            ]
        )
    ecef_a = np.array(ecef)
    x, y, z = geodetic_to_ecef(lon, lat, h)
    assert np.max(np.abs(np.stack([x, y, z], axis=1) - ecef_a)) <= 1e-8
    r_lon, r_lat, r_h = ecef_to_geodetic(ecef_a[:, 0], ecef_a[:, 1], ecef_a[:, 2])
    assert np.max(np.abs(r_h - h)) <= 1e-8  # nanometre level
    assert np.max(np.abs(r_lat - lat)) <= 1e-12
    assert np.max(_dlon_m(r_lon, lon, lat)) <= 1e-12


def test_broadcast_scalar_and_nan() -> None:
    x, y, z = geodetic_to_ecef(0.0, 0.0, 0.0)
    assert x.shape == () and float(x) == 6378137.0 and float(y) == 0.0 and float(z) == 0.0
    lon = np.array([[10.0, 20.0, np.nan]])
    x, y, z = geodetic_to_ecef(lon, 45.0, np.zeros((2, 1)))
    assert x.shape == (2, 3)
    assert np.isnan(x[:, 2]).all()
    lo, la, hh = ecef_to_geodetic(x, y, z)
    assert lo.shape == (2, 3) and np.isnan(hh[:, 2]).all()
    np.testing.assert_allclose(lo[:, :2], [[10.0, 20.0]] * 2, atol=1e-12)
    # polar axis: lon 0, lat +-90, h = |z| - b
    lo, la, hh = ecef_to_geodetic(0.0, 0.0, [-6356852.314245179, 6356752.314245179 + 1000.0])
    np.testing.assert_allclose(la, [-90.0, 90.0], atol=1e-12)
    np.testing.assert_allclose(hh, [100.0, 1000.0], atol=1e-8)


def test_enu_frame_matches_pyproj_derivatives() -> None:
    lon, lat, _ = _points(500, 0.0, 0.0, seed=5)
    lat = np.clip(lat, -89.9, 89.9)  # east/north directions undefined at the poles themselves
    r = enu_frame(lon, lat)
    assert r.shape == (lon.size, 3, 3)
    np.testing.assert_allclose(r @ r.transpose(0, 2, 1), np.broadcast_to(np.eye(3), r.shape),
                               atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-14)
    tr = transformer(4979, 4978)

    def ecef(lo: np.ndarray, la: np.ndarray, hh: np.ndarray) -> np.ndarray:
        return np.stack(tr.transform(lo, la, hh), axis=-1)

    d = 1e-6  # degrees / metres, central differences through pyproj
    zero = np.zeros_like(lon)
    dirs = {
        0: ecef(lon + d, lat, zero) - ecef(lon - d, lat, zero),  # east
        1: ecef(lon, lat + d, zero) - ecef(lon, lat - d, zero),  # north
        2: ecef(lon, lat, zero + 1.0) - ecef(lon, lat, zero - 1.0),  # up
    }
    for row, v in dirs.items():
        v = v / np.linalg.norm(v, axis=1, keepdims=True)
        np.testing.assert_allclose(r[:, row, :], v, atol=1e-7)


@pytest.mark.parametrize(
    ("lon", "lat", "epsg"),
    [
        (15.0, 45.0, 32633),  # central meridian of zone 33
        (-177.0, -10.0, 32701),
        (179.9, 10.0, 32660),
        (180.0, 10.0, 32601),  # 180 E == 180 W, the first zone
        (-180.0, -1.0, 32701),
        (0.0, 0.0, 32631),
        (5.0, 60.0, 32632),  # Norway exception (32V)
        (2.0, 60.0, 32631),
        (10.0, 78.0, 32633),  # Svalbard exceptions (31X/33X/35X/37X)
        (8.0, 78.0, 32631),
        (25.0, 80.0, 32635),
        (40.0, 75.0, 32637),
        (45.0, 75.0, 32638),
        (0.0, 85.0, 32661),  # UPS north
        (0.0, -81.0, 32761),  # UPS south
    ],
)
def test_utm_epsg_for_known_zones(lon: float, lat: float, epsg: int) -> None:
    assert utm_epsg_for(lon, lat) == epsg


def test_utm_epsg_for_random_points_inside_pyproj_area_of_use() -> None:
    rng = np.random.default_rng(6)
    for lon, lat in zip(rng.uniform(-180, 180, 200), rng.uniform(-79.9, 55.9, 200), strict=True):
        code = utm_epsg_for(lon, lat)
        area = pyproj.CRS.from_epsg(code).area_of_use
        assert area is not None
        assert area.west - 1e-9 <= lon <= area.east + 1e-9, (lon, lat, code, area)
        assert area.south - 1e-9 <= lat <= area.north + 1e-9, (lon, lat, code, area)
        # the projection is well inside its zone: scale factor close to 0.9996
        factors = pyproj.Proj(pyproj.CRS.from_epsg(code)).get_factors(lon, lat)
        assert abs(factors.meridional_scale - 0.9996) < 1.5e-3


def test_utm_epsg_for_rejects_bad_points() -> None:
    with pytest.raises(ValueError, match="lat"):
        utm_epsg_for(0.0, 91.0)
    with pytest.raises(ValueError):
        utm_epsg_for(float("nan"), 0.0)


def test_transformer_always_xy_and_cached_per_thread() -> None:
    t = transformer(4326, 32633)
    assert transformer("EPSG:4326", "EPSG:32633") is t
    assert transformer(pyproj.CRS.from_epsg(4326), 32633) is not None
    e, n = t.transform(15.0, 0.0)  # lon first even though EPSG:4326 is (lat, lon)
    assert abs(e - 500000.0) < 1e-6 and abs(n) < 1e-6
    other: list[pyproj.Transformer] = []
    th = threading.Thread(target=lambda: other.append(transformer(4326, 32633)))
    th.start()
    th.join()
    assert other and other[0] is not t


def test_throughput_vectorized() -> None:
    lon, lat, h = _points(1_000_000, -100.0, 900e3, seed=7)
    t0 = time.perf_counter()
    x, y, z = geodetic_to_ecef(lon, lat, h)
    ecef_to_geodetic(x, y, z)
    dt = time.perf_counter() - t0
    # ~0.5 s on the 2-core reference machine; a per-point loop would take > 10 s
    assert dt < 5.0, dt
