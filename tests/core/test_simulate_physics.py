"""Physics of the push-broom simulator against independent truth: Kepler/numerical integration,
scipy rotations, pyproj geodesy, exact round trips, and the documented frame conventions."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pyproj
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from egsm.core.simulate import SCENARIOS, build_scenario
from egsm.core.simulate.attitude import (
    ARCSEC,
    AttitudeProfile,
    Jitter,
    angles_from_matrix,
    rotation_matrix,
)
from egsm.core.simulate.orbit import (
    GM_EARTH,
    OMEGA_EARTH,
    SUN_SYNC_RATE,
    CircularOrbit,
    sun_synchronous_inclination,
)

ECEF = pyproj.Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
ECEF_INV = pyproj.Transformer.from_crs("EPSG:4978", "EPSG:4979", always_xy=True)


@pytest.fixture(scope="module")
def scenarios():
    return {name: build_scenario(name, seed=2) for name in SCENARIOS}


# ------------------------------------------------------------------------------------------------
# rotations and frames
# ------------------------------------------------------------------------------------------------
def test_rotation_order_is_rx_ry_rz():
    rng = np.random.default_rng(0)
    ang = rng.uniform(-0.6, 0.6, (50, 3))
    ours = rotation_matrix(ang[:, 0], ang[:, 1], ang[:, 2])
    # scipy: intrinsic "XYZ" = Rx(a) @ Ry(b) @ Rz(c)
    ref = Rotation.from_euler("XYZ", ang).as_matrix()
    assert np.max(np.abs(ours - ref)) < 1e-14
    r, p, y = angles_from_matrix(ours)
    assert np.max(np.abs(np.column_stack([r, p, y]) - ang)) < 1e-12


def test_positive_pitch_looks_forward_positive_roll_looks_right():
    d = math.radians(10.0)
    look = np.array([0.0, 0.0, -1.0])  # camera -z
    b_pitch = rotation_matrix(0.0, d, 0.0)[0].T @ look
    b_roll = rotation_matrix(d, 0.0, 0.0)[0].T @ look
    assert b_pitch[0] == pytest.approx(math.sin(d))  # +x_o: along the motion
    assert b_roll[1] == pytest.approx(-math.sin(d))  # -y_o: right of the track


def test_orbital_frame_axes(scenarios):
    m = scenarios["zy3"].images[1].true_model
    lines = np.array([0.0, 4000.0, 8000.0])
    ro = m.orbital_rotation(lines)
    p, v = m.position(lines), m.velocity(lines)
    assert np.allclose(ro @ ro.transpose(0, 2, 1), np.eye(3), atol=1e-14)
    assert np.allclose(np.linalg.det(ro), 1.0)
    assert np.allclose(ro[:, 2], p / np.linalg.norm(p, axis=1, keepdims=True))  # z radial
    assert np.all(np.einsum("ij,ij->i", ro[:, 0], v) > 0.999 * np.linalg.norm(v, axis=1))
    # y = z x x: left of the motion
    assert np.allclose(ro[:, 1], np.cross(ro[:, 2], ro[:, 0]))


# ------------------------------------------------------------------------------------------------
# orbit
# ------------------------------------------------------------------------------------------------
def test_kepler_orbit_against_numerical_integration():
    orb = CircularOrbit.over_point(115.9, 39.9, 505_980.0, j2_secular=False)
    a = orb.semi_major_axis
    t = np.linspace(-300.0, 300.0, 61)
    p, v = orb.state_eci(t)
    assert np.allclose(np.linalg.norm(p, axis=1), a, rtol=0, atol=1e-6)
    assert np.allclose(np.linalg.norm(v, axis=1), math.sqrt(GM_EARTH / a), rtol=1e-13)
    assert orb.period == pytest.approx(2 * math.pi * math.sqrt(a**3 / GM_EARTH), rel=1e-13)

    def rhs(_t, y):
        r = y[:3]
        return np.r_[y[3:], -GM_EARTH * r / np.linalg.norm(r) ** 3]

    sol = solve_ivp(rhs, (0.0, 300.0), np.r_[p[30], v[30]], t_eval=t[30:], rtol=1e-12,
                    atol=1e-6, method="DOP853")
    err = np.max(np.linalg.norm(sol.y[:3].T - p[30:], axis=1))
    print(f"Kepler vs numerical integration over 300 s: {err * 1e3:.3f} mm")
    assert err < 1e-2


def test_ecef_state_and_earth_rotation():
    orb = CircularOrbit.over_point(5.4, 43.5, 694_000.0)
    t = np.linspace(-50, 50, 11)
    p, v = orb.state_ecef(t)
    h = 1e-3
    dp = (orb.state_ecef(t + h)[0] - orb.state_ecef(t - h)[0]) / (2 * h)
    assert np.max(np.abs(dp - v)) < 1e-5  # Earth-fixed velocity = d/dt of the ECEF position
    pi, _ = orb.state_eci(t)
    theta = OMEGA_EARTH * t
    # ECEF = Rz(-theta) ECI: the longitude of the satellite decreases by theta w.r.t. inertial
    lon_i = np.arctan2(pi[:, 1], pi[:, 0])
    lon_e = np.arctan2(p[:, 1], p[:, 0])
    assert np.allclose(np.angle(np.exp(1j * (lon_i - lon_e))), theta, atol=1e-12)
    # at the epoch the radial direction passes through the reference point
    lon, lat, _ = ECEF_INV.transform(*orb.state_ecef(0.0)[0][0])
    assert lon == pytest.approx(5.4, abs=1e-9)
    assert lat == pytest.approx(43.5, abs=0.25)  # geocentric vs geodetic radial


def test_sun_synchronous():
    inc = sun_synchronous_inclination(505_980.0)
    assert math.degrees(inc) == pytest.approx(97.42, abs=0.02)  # published ZY-3 inclination
    orb = CircularOrbit(6378137.0 + 505_980.0, inc, 0.0, 0.0)
    assert orb.raan_rate == pytest.approx(SUN_SYNC_RATE, rel=1e-12)
    assert orb.period / 60 == pytest.approx(94.8, abs=0.3)  # ~94.8 min for ZY-3


# ------------------------------------------------------------------------------------------------
# image geometry
# ------------------------------------------------------------------------------------------------
def test_descending_pass_gives_non_mirrored_north_up_image(scenarios):
    m = scenarios["zy3"].images[1].true_model  # nadir of strip 1
    w, h = m.width, m.height
    s = np.array([w / 2, w / 2 + 100, w / 2])
    l_ = np.array([h / 2, h / 2, h / 2 + 100])
    lon, lat = m.localize(s, l_, 500.0)
    utm = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32650", always_xy=True)
    e, n = utm.transform(lon, lat)
    de_ds, dn_ds = (e[1] - e[0]) / 100, (n[1] - n[0]) / 100
    de_dl, dn_dl = (e[2] - e[0]) / 100, (n[2] - n[0]) / 100
    assert de_ds > 1.5 and dn_dl < -1.5  # sample ~ east, line ~ south (GSD ~2.1 m)
    assert abs(dn_ds) < 0.5 and abs(de_dl) < 0.5
    # orientation of a north-up raster (geotransform a > 0, e < 0): det < 0, i.e. not mirrored
    assert de_ds * dn_dl - dn_ds * de_dl < 0
    # descending: the satellite moves south while the lines increase
    lat_sat = ECEF_INV.transform(*m.position([0.0, float(h)]).T)[1]
    assert lat_sat[1] < lat_sat[0]
    # a ground point left of the track (east for a southbound pass) has s > y0
    c = m.position([h / 2])[0]
    lon_c, lat_c, _ = ECEF_INV.transform(*c)
    s_e, _ = m.project(lon_c + 0.05, lat_c, 500.0)
    assert float(s_e) > m.principal_point[1]


def test_localize_lies_on_the_line_of_sight_pyproj(scenarios):
    rng = np.random.default_rng(1)
    for name in ("zy3", "worldview2"):
        m = scenarios[name].images[0].true_model
        s = rng.uniform(0, m.width, 200)
        l_ = rng.uniform(0, m.height, 200)
        h = rng.uniform(-100, 3000, 200)
        lon, lat = m.localize(s, l_, h)
        x, y, z = ECEF.transform(lon, lat, h)
        xyz = np.column_stack([x, y, z])
        o, d = m.lines_of_sight(s, l_)
        v = xyz - o
        miss = np.linalg.norm(v - np.einsum("ij,ij->i", v, d)[:, None] * d, axis=1)
        print(f"{name}: max distance of pyproj ECEF point from the ray {miss.max():.2e} m")
        assert miss.max() < 1e-5
        assert np.all(np.einsum("ij,ij->i", v, d) > 0)  # in front of the camera


def test_collinearity_with_the_accessors(scenarios):
    """Eq. (1) holds with position(), rotation(), focal_length, principal_point, CCD model."""
    rng = np.random.default_rng(2)
    for im in scenarios["zy3"].images[:3]:
        m = im.true_model
        s = rng.uniform(0, m.width, 300)
        l_ = rng.uniform(0, m.height, 300)
        lon, lat = m.localize(s, l_, 800.0)
        xyz = np.column_stack(ECEF.transform(lon, lat, np.full(300, 800.0)))
        r = m.rotation(l_)
        assert np.allclose(r @ r.transpose(0, 2, 1), np.eye(3), atol=1e-13)
        assert np.allclose(r, m.sensor_rotation(l_) @ m.orbital_rotation(l_), atol=1e-15)
        p = np.einsum("nij,nj->ni", r, xyz - m.position(l_))
        f = m.focal_length
        x0, y0 = m.principal_point
        dx, dy = m.camera.deformation(s)
        assert np.max(np.abs(-f * p[:, 0] / p[:, 2] - (-x0 + dx))) < 1e-5
        assert np.max(np.abs(-f * p[:, 1] / p[:, 2] - (s - y0 + dy))) < 1e-5
        assert np.all(p[:, 2] < 0)  # lambda > 0: the ground is at camera -z


@pytest.mark.parametrize("name", SCENARIOS)
def test_round_trips_1e4_px(name, scenarios):
    sc = scenarios[name]
    h0, h1 = sc.height_range
    worst = 0.0
    for im in sc.images:
        for m in (im.true_model, im.nominal_model):
            w, h = m.width, m.height
            cs = np.array([0.0, w, w, 0.0, 0.5 * w, 0.5, w - 0.5])
            cl = np.array([0.0, 0.0, h, h, 0.5 * h, 0.5, h - 0.5])
            rng = np.random.default_rng(3)
            s = np.r_[np.tile(cs, 4), rng.uniform(0, w, 400)]
            l_ = np.r_[np.tile(cl, 4), rng.uniform(0, h, 400)]
            hh = np.r_[np.repeat([h0 - 500, 0.0, 0.5 * (h0 + h1), h1 + 500], cs.size),
                       rng.uniform(h0, h1, 400)]
            lon, lat = m.localize(s, l_, hh)
            s2, l2 = m.project(lon, lat, hh)
            err = np.hypot(s2 - s, l2 - l_)
            worst = max(worst, float(err.max()))
            assert err.max() <= 1e-4, (im.image_id, m.kind, err.max())
            # ground -> image -> ground (metres, relative to the GSD)
            gsd = m.ground_sample_distance()
            s3, l3 = m.project(lon, lat, hh)
            lo3, la3 = m.localize(s3, l3, hh)
            xyz = np.column_stack(ECEF.transform(lon, lat, hh))
            xyz3 = np.column_stack(ECEF.transform(lo3, la3, hh))
            assert np.max(np.linalg.norm(xyz3 - xyz, axis=1)) / gsd <= 1e-4
    print(f"{name}: worst image->ground->image round trip {worst:.1e} px")


def test_ray_terrain_intersection_round_trip(scenarios):
    sc = scenarios["rendered_pair"]
    m = sc.images[0].true_model
    rng = np.random.default_rng(4)
    s = rng.uniform(0, m.width, 500)
    l_ = rng.uniform(0, m.height, 500)
    lon, lat, h, ok = m.localize_full(s, l_, sc.terrain)
    assert ok.all()
    assert np.max(np.abs(h - sc.terrain.heights(lon, lat))) < 1e-5
    s2, l2 = m.project(lon, lat, sc.terrain)
    assert np.max(np.hypot(s2 - s, l2 - l_)) < 1e-4


def test_jitter_amplitude_in_pixels(scenarios):
    """A roll jitter of A px moves the sample by A px, a pitch jitter the line by ~A px."""
    m0 = scenarios["zy3"].images[1].true_model
    f = m0.focal_length
    flat = replace(m0, camera=m0.camera.nominal(),
                   attitude=AttitudeProfile(t_ref=m0.attitude.t_ref))
    lines = np.linspace(0, m0.height, 400)
    s = np.full(lines.size, m0.width / 2 + 17.3)
    lon, lat = flat.localize(s, lines, 500.0)
    # period of 0.5 s (~1700 lines) so that the max over the image is the amplitude
    for axis, amp_px in (("roll", 1.0), ("pitch", 0.3)):
        jit = Jitter.from_pixels([(axis, 2.0, amp_px)], f, phases=[0.3])
        mj = replace(flat, attitude=AttitudeProfile(t_ref=m0.attitude.t_ref, jitter=jit))
        s2, l2 = mj.project(lon, lat, 500.0)
        moved = (s2 - s) if axis == "roll" else (l2 - lines)
        other = (l2 - lines) if axis == "roll" else (s2 - s)
        assert np.max(np.abs(moved)) == pytest.approx(amp_px, rel=0.03)
        assert np.max(np.abs(other)) < 0.02 * amp_px
    # the stored jitter of the scenario: amplitude / f rad
    terms = m0.attitude.jitter.terms
    assert {t.axis for t in terms} == {"roll", "pitch"}
    assert terms[0].amplitude * f == pytest.approx(1.0)
    assert terms[0].amplitude / ARCSEC == pytest.approx(1.0 / f / ARCSEC)


def test_ccd_deformation_shifts_the_image_point(scenarios):
    """Detector s images where the ideal detector s + dy(s) would: sample shift -dy, line -dx."""
    for im in scenarios["zy3"].images[:3]:
        m = im.true_model
        ideal = replace(m, camera=m.camera.nominal())
        seg = m.camera.segments
        s = np.concatenate([np.linspace(g.first + 5, g.last - 5, 9) for g in seg])
        l_ = np.full(s.size, 0.5 * m.height)
        lon, lat = ideal.localize(s, l_, 700.0)
        s2, l2 = m.project(lon, lat, 700.0)
        dx, dy = m.camera.deformation(s2)
        assert np.max(np.abs((s2 - s) + dy)) < 5e-3
        # one line ~ one pixel along track (square-ish pixels): line shift ~ -dx
        k = -(l2 - l_) / np.where(np.abs(dx) > 0.05, dx, np.nan)
        assert np.nanmax(np.abs(k - 1.0)) < 0.05
        assert np.max(np.abs(np.r_[dx, dy])) <= 0.6 + 1e-12
