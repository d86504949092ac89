"""Block scenarios: ZY-3-like three-line camera, Pleiades-like tri-stereo, WorldView-2-like pair,
and a small rendered stereo pair. Each builds the true and nominal sensor models of every image.

A scenario is built by :func:`build_scenario` (``name`` + keyword overrides of its parameters,
listed in :data:`SCENARIO_DEFAULTS`) into a :class:`Scenario`: the terrain, and per image the
**true** model (platform jitter, CCD deformation) and the **nominal** model (what the vendor's RPC
is fitted to: no jitter, no deformation, plus constant position/attitude biases of a few m /
arcsec). Everything random is drawn from ``numpy.random.default_rng([seed, stream])`` streams, so
a seed fixes the whole block.

Geometry recipes
    - Passes: a circular sun-synchronous descending orbit (:meth:`.orbit.CircularOrbit.over_point`)
      whose radial direction passes over the pass's ground reference point at its epoch.
    - Fixed cameras (ZY-3): the platform is nadir-stabilised (pointing 0), the cameras are mounted
      with pitch +22 deg (forward), 0 (nadir), -22 deg (backward). Each image's start time is chosen
      so that the scene centre is imaged at its middle line: the forward image is taken ~30 s
      before the nadir one, the backward one ~30 s after (same ground, different times, so
      different jitter phases).
    - Agile views (Pleiades, WorldView-2, rendered pair): one camera, the platform points at the
      target with the along-track angle of the view (time found by a scalar root search) and the
      roll that brings the target to the centre sample.
    - Line period ``dt = gsd_along / v_ground`` (``v_ground``: speed of the sub-satellite point).
    - Jitter amplitudes are given in pixels of image effect for the pass's reference camera (the
      nadir or the only camera): angle = px / f.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from datetime import UTC
from typing import Any

import numpy as np

from ..conventions import WGS84_A, WGS84_B
from ..errors import InputError
from ..geodesy import geodetic_to_ecef
from .attitude import ARCSEC, AttitudeProfile, Jitter, orbital_frame
from .camera import Camera, random_deformation
from .orbit import CircularOrbit
from .sensor import PushbroomModel
from .terrain import Terrain, _radii

#: Random streams (second element of the seed sequence).
_S_TERRAIN, _S_JITTER, _S_CCD, _S_DRIFT, _S_BIAS, _S_POINTS, _S_NOISE, _S_TEXTURE = range(8)

SCENARIOS = ("zy3", "pleiades", "worldview2", "rendered_pair")

#: Human-readable titles (used by the Processing algorithm's enum).
SCENARIO_TITLES = {
    "zy3": "ZY-3-like three-line camera, two overlapping strips (6 images)",
    "pleiades": "Pleiades-like agile tri-stereo (3 images)",
    "worldview2": "WorldView-2-like off-nadir stereo pair (2 images)",
    "rendered_pair": "Small rendered stereo pair with pixels (2 images)",
}

_COMMON: dict[str, Any] = {
    "epoch_utc": "2022-03-01T03:00:00Z",
    "drift_arcsec_per_s": 0.3,  # 1-sigma linear attitude drift per axis
    "drift2_arcsec_per_s2": 0.05,  # 1-sigma quadratic drift per axis
    "bias_position_m": 5.0,  # 1-sigma per axis and pass (orbital frame)
    "bias_attitude_arcsec": 3.0,  # 1-sigma per axis and pass
    "bias_attitude_image_arcsec": 1.0,  # extra 1-sigma per axis and image
    "j2_secular": True,
    "terrain_base_m": 300.0,
    "terrain_hills": 14,
    "n_tie": 5000,
    "n_gcp": 20,
    "n_check": 20,
    "render": False,
}

#: Default parameters of every scenario (override any of them through build_scenario(**kw)).
SCENARIO_DEFAULTS: dict[str, dict[str, Any]] = {
    "zy3": {
        **_COMMON,
        "lon": 115.95, "lat": 39.95, "altitude_m": 505_980.0,
        "n_strips": 2, "strip_offset": 0.6, "strip_shift_along": 0.15, "strip_days": 3.0,
        "nadir_width": 8192, "nadir_lines": 8192, "nadir_f": 242_857.0, "nadir_gsd": 2.1,
        "nadir_segments": 3,
        "fb_width": 5120, "fb_lines": 5120, "fb_f": 170_000.0, "fb_gsd": 3.5, "fb_segments": 4,
        "fb_pitch_deg": 22.0,
        "jitter": [("roll", 0.6, 1.0), ("pitch", 0.2, 0.3)],
        "ccd_max_px": 0.6,
        "relief_m": 900.0, "dem_spacing_deg": 1.0 / 1200.0,
    },
    "pleiades": {
        **_COMMON,
        "lon": 5.45, "lat": 43.55, "altitude_m": 694_000.0,
        "width": 6000, "lines": 6000, "f": 991_400.0, "gsd": 0.7, "segments": 5,
        "view_angles_deg": [15.0, 0.0, -15.0], "cross_track_km": 15.0,
        "jitter": [("roll", 1.5, 0.3), ("pitch", 0.8, 0.2)],
        "ccd_max_px": 0.3,
        "relief_m": 350.0, "dem_spacing_deg": 1.0 / 7200.0,
        "terrain_base_m": 250.0,
    },
    "worldview2": {
        **_COMMON,
        "lon": -105.2, "lat": 39.75, "altitude_m": 770_000.0,
        "width": 6000, "lines": 6000, "f": 1_674_000.0, "gsd": 0.46, "segments": 6,
        "view_angles_deg": [20.0, -20.0], "cross_track_km": 60.0,
        "jitter": [("roll", 2.0, 0.25), ("pitch", 1.2, 0.15)],
        "ccd_max_px": 0.3,
        "relief_m": 300.0, "dem_spacing_deg": 1.0 / 7200.0,
        "terrain_base_m": 1700.0,
    },
    "rendered_pair": {
        **_COMMON,
        "lon": 116.2, "lat": 40.05, "altitude_m": 500_000.0,
        "width": 2000, "lines": 2000, "f": 333_333.0, "gsd": 1.5, "segments": 2,
        "view_angles_deg": [12.0, -12.0], "cross_track_km": 0.0,
        "jitter": [("roll", 4.0, 0.5), ("pitch", 2.5, 0.3)],
        "ccd_max_px": 0.4,
        "relief_m": 250.0, "dem_spacing_deg": 1.0 / 36000.0,
        "n_tie": 2000,
        "terrain_hills": 8,
        "render": True,
        "texture_octaves": 7,
    },
}


@dataclass(frozen=True)
class SimImage:
    """One simulated image: id, sensor (camera) name, true and nominal models."""

    image_id: str
    sensor: str
    true_model: PushbroomModel
    nominal_model: PushbroomModel

    @property
    def width(self) -> int:
        """Samples, px."""
        return self.true_model.width

    @property
    def height(self) -> int:
        """Lines, px."""
        return self.true_model.height


@dataclass(frozen=True)
class Scenario:
    """A built scenario (models + terrain), before observations are drawn."""

    name: str
    seed: int
    params: Mapping[str, Any]
    terrain: Terrain
    images: tuple[SimImage, ...]
    region: tuple[float, float, float, float]
    height_range: tuple[float, float]
    render: bool = False
    extras: Mapping[str, Any] = field(default_factory=dict)

    def image(self, image_id: str) -> SimImage:
        """The image with this id (KeyError naming the known ids otherwise)."""
        for im in self.images:
            if im.image_id == image_id:
                return im
        raise KeyError(f"unknown image {image_id!r}; images: {[i.image_id for i in self.images]}")


def _rng(seed: int, stream: int, *extra: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), stream, *extra])


def _ground_speed(orbit: CircularOrbit, t: float) -> float:
    """Speed (m/s) of the sub-satellite point (geocentric approximation)."""
    p, v = orbit.state_ecef(np.array([t]))
    r = float(np.linalg.norm(p))
    sin_c = float(p[0, 2]) / r  # geocentric latitude of the satellite
    # geocentric radius of the ellipsoid under the satellite
    r_e = WGS84_A * WGS84_B / math.hypot(WGS84_B * math.sqrt(1 - sin_c**2), WGS84_A * sin_c)
    return float(np.linalg.norm(v)) * r_e / r


def _look_angles(orbit: CircularOrbit, t: float, target: np.ndarray) -> tuple[float, float]:
    """(roll, pitch) of the platform pointing its -z at ``target`` (ECEF) at time ``t``."""
    p, v = orbit.state_ecef(np.array([t]))
    ro = orbital_frame(p, v)[0]
    u = ro @ (target - p[0])
    u /= np.linalg.norm(u)
    return float(math.asin(-u[1])), float(math.atan2(u[0], -u[2]))


def _time_for_view(orbit: CircularOrbit, target: np.ndarray, angle: float) -> float:
    """Pass time (s) at which the target is seen at along-track angle ``angle`` (rad)."""
    t = 0.0
    for _ in range(60):
        _, p0 = _look_angles(orbit, t, target)
        _, p1 = _look_angles(orbit, t + 1.0, target)
        step = (angle - p0) / (p1 - p0)
        t += step
        if abs(step) < 1e-9:
            break
    return t


def _place_in_time(model: PushbroomModel, target_llh: tuple[float, float, float]) -> PushbroomModel:
    """Shift ``t0`` (and the attitude's ``t_ref``) so the target is imaged at the middle line."""
    for _ in range(8):
        _, line = model.project(*target_llh)
        line = float(line)
        if not math.isfinite(line):
            raise InputError(f"scenario: {model.image_id} cannot see its target")
        shift = (line - model.height / 2.0) * model.dt
        t0 = model.t0 + shift
        att = replace(model.attitude, t_ref=t0 + 0.5 * model.height * model.dt)
        model = replace(model, t0=t0, attitude=att)
        if abs(shift) < 1e-9:
            break
    return model


def _drift(rng: np.random.Generator, p: Mapping[str, Any]) -> tuple[tuple[float, float], ...]:
    d1 = rng.normal(0.0, p["drift_arcsec_per_s"], 3) * ARCSEC
    d2 = rng.normal(0.0, p["drift2_arcsec_per_s2"], 3) * ARCSEC
    return tuple((float(d1[k]), float(d2[k])) for k in range(3))


def _offset_point(lon: float, lat: float, east_m: float, north_m: float) -> tuple[float, float]:
    kx, ky = _radii(lat)
    return lon + east_m / kx, lat + north_m / ky


def _ecef1(lon: float, lat: float, h: float) -> np.ndarray:
    return np.array([float(c) for c in geodetic_to_ecef(lon, lat, h)])


def _finish(
    name: str,
    seed: int,
    p: Mapping[str, Any],
    terrain: Terrain,
    images: list[SimImage],
    extras: Mapping[str, Any] | None = None,
) -> Scenario:
    # region = union of the true footprints over the terrain's height span (+ 3 % margin);
    # the terrain's area of interest is set to it
    lons, lats = [], []
    relief = float(p.get("relief_m", 0.0))
    for im in images:
        m = im.true_model
        s = np.array([0, m.width, m.width, 0, m.width / 2], float)
        l_ = np.array([0, 0, m.height, m.height, m.height / 2], float)
        for hh in (terrain.base - 0.4 * relief, terrain.base + 1.2 * relief):
            lo, la = m.localize(s, l_, hh)
            lons.append(lo)
            lats.append(la)
    lo = np.concatenate(lons)
    la = np.concatenate(lats)
    dlo, dla = 0.03 * (lo.max() - lo.min()), 0.03 * (la.max() - la.min())
    region = (float(lo.min() - dlo), float(la.min() - dla), float(lo.max() + dlo),
              float(la.max() + dla))
    terrain = terrain.with_bounds(region)
    h0, h1 = terrain.height_range()
    margin = max(100.0, 0.2 * (h1 - h0))
    return Scenario(name, seed, dict(p), terrain, tuple(images), region,
                    (h0 - margin, h1 + margin), bool(p.get("render", False)), dict(extras or {}))


def _nominal(
    true: PushbroomModel, pos_bias: np.ndarray, att_bias: np.ndarray
) -> PushbroomModel:
    att = AttitudeProfile(true.attitude.pointing, true.attitude.drift, true.attitude.t_ref,
                          Jitter(), tuple(float(v) for v in att_bias))  # type: ignore[arg-type]
    return replace(true, camera=true.camera.nominal(), attitude=att,
                   position_bias=tuple(float(v) for v in pos_bias),  # type: ignore[arg-type]
                   kind="nominal")


def _pass_biases(seed: int, pass_index: int, p: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    rb = _rng(seed, _S_BIAS, pass_index)
    return (rb.normal(0.0, p["bias_position_m"], 3),
            rb.normal(0.0, p["bias_attitude_arcsec"], 3) * ARCSEC)


def _image_bias(seed: int, k: int, p: Mapping[str, Any]) -> np.ndarray:
    return _rng(seed, _S_BIAS, 1000 + k).normal(0.0, p["bias_attitude_image_arcsec"], 3) * ARCSEC


def _epoch(base: str, days: float) -> str:
    from datetime import datetime, timedelta

    t = datetime.strptime(base, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=UTC)
    return (t + timedelta(days=days)).strftime("%Y-%m-%dT%H:%M:%SZ")


# ------------------------------------------------------------------------------------------------
# ZY-3
# ------------------------------------------------------------------------------------------------
def _build_zy3(seed: int, p: Mapping[str, Any]) -> Scenario:
    lon0, lat0 = float(p["lon"]), float(p["lat"])
    swath = p["nadir_width"] * p["nadir_gsd"]
    along = p["nadir_lines"] * p["nadir_gsd"]
    n_strips = int(p["n_strips"])
    extent = max(swath * (1 + p["strip_offset"] * (n_strips - 1)), along) * 1.3
    terrain = Terrain.random(lon0, lat0, extent, p["relief_m"], _rng(seed, _S_TERRAIN),
                             base=p["terrain_base_m"], n_hills=int(p["terrain_hills"]))
    rc = _rng(seed, _S_CCD)
    cams = {
        "FWD": Camera("ZY3-FWD", p["fb_f"], int(p["fb_width"]),
                      mount=(0.0, math.radians(p["fb_pitch_deg"]), 0.0),
                      segments=random_deformation(int(p["fb_width"]), int(p["fb_segments"]), rc,
                                                  p["ccd_max_px"])),
        "NAD": Camera("ZY3-NAD", p["nadir_f"], int(p["nadir_width"]),
                      segments=random_deformation(int(p["nadir_width"]),
                                                  int(p["nadir_segments"]), rc, p["ccd_max_px"])),
        "BWD": Camera("ZY3-BWD", p["fb_f"], int(p["fb_width"]),
                      mount=(0.0, -math.radians(p["fb_pitch_deg"]), 0.0),
                      segments=random_deformation(int(p["fb_width"]), int(p["fb_segments"]), rc,
                                                  p["ccd_max_px"])),
    }
    images: list[SimImage] = []
    k_img = 0
    for strip in range(n_strips):
        # strip centres: across-track offsets (east for a ~southbound track) and a small shift
        east = (strip - 0.5 * (n_strips - 1)) * p["strip_offset"] * swath
        north = (strip - 0.5 * (n_strips - 1)) * p["strip_shift_along"] * along
        clon, clat = _offset_point(lon0, lat0, east, north)
        ch = float(terrain.heights(clon, clat))
        orbit = CircularOrbit.over_point(clon, clat, p["altitude_m"], descending=True,
                                         j2_secular=bool(p["j2_secular"]))
        epoch = _epoch(p["epoch_utc"], strip * p["strip_days"])
        jit = Jitter.from_pixels(p["jitter"], p["nadir_f"], _rng(seed, _S_JITTER, strip))
        pos_b, att_b = _pass_biases(seed, strip, p)
        v_g = _ground_speed(orbit, 0.0)
        for key in ("FWD", "NAD", "BWD"):
            cam = cams[key]
            gsd = p["nadir_gsd"] if key == "NAD" else p["fb_gsd"]
            lines = int(p["nadir_lines"] if key == "NAD" else p["fb_lines"])
            dt = gsd / v_g
            pitch = cam.mount[1]
            t_guess = -p["altitude_m"] * math.tan(pitch) / v_g
            t0 = t_guess - 0.5 * lines * dt
            att = AttitudeProfile((0.0, 0.0, 0.0), _drift(_rng(seed, _S_DRIFT, k_img), p),
                                  t0 + 0.5 * lines * dt, jit)
            image_id = f"S{strip + 1}_{key}"
            m = PushbroomModel(image_id, cam, orbit, att, t0, dt, lines,
                               pass_id=f"pass{strip + 1}", epoch_utc=epoch)
            m = _place_in_time(m, (clon, clat, ch))
            nom = _nominal(m, pos_b, att_b + _image_bias(seed, k_img, p))
            images.append(SimImage(image_id, cam.name, m, nom))
            k_img += 1
    return _finish("zy3", seed, p, terrain, images)


# ------------------------------------------------------------------------------------------------
# agile scenarios (one camera, one pass, several views)
# ------------------------------------------------------------------------------------------------
def _build_agile(name: str, prefix: str, sensor: str, seed: int, p: Mapping[str, Any]) -> Scenario:
    lon0, lat0 = float(p["lon"]), float(p["lat"])
    width, lines = int(p["width"]), int(p["lines"])
    extent = max(width, lines) * p["gsd"] * 1.6
    terrain = Terrain.random(lon0, lat0, extent, p["relief_m"], _rng(seed, _S_TERRAIN),
                             base=p["terrain_base_m"], n_hills=int(p["terrain_hills"]))
    cam = Camera(sensor, p["f"], width,
                 segments=random_deformation(width, int(p["segments"]), _rng(seed, _S_CCD),
                                             p["ccd_max_px"]))
    # the orbit passes cross_track_km west of the target (descending: the target is on the left)
    olon, olat = _offset_point(lon0, lat0, -1000.0 * p["cross_track_km"], 0.0)
    orbit = CircularOrbit.over_point(olon, olat, p["altitude_m"], descending=True,
                                     j2_secular=bool(p["j2_secular"]))
    h_t = float(terrain.heights(lon0, lat0))
    target = _ecef1(lon0, lat0, h_t)
    jit = Jitter.from_pixels(p["jitter"], p["f"], _rng(seed, _S_JITTER, 0))
    pos_b, att_b = _pass_biases(seed, 0, p)
    v_g = _ground_speed(orbit, 0.0)
    dt = p["gsd"] / v_g
    images: list[SimImage] = []
    for k, ang in enumerate(p["view_angles_deg"]):
        t_c = _time_for_view(orbit, target, math.radians(ang))
        roll, pitch = _look_angles(orbit, t_c, target)
        t0 = t_c - 0.5 * lines * dt
        att = AttitudeProfile((roll, pitch, 0.0), _drift(_rng(seed, _S_DRIFT, k), p), t_c, jit)
        image_id = f"{prefix}{k + 1}"
        m = PushbroomModel(image_id, cam, orbit, att, t0, dt, lines, pass_id="pass1",
                           epoch_utc=p["epoch_utc"])
        m = _place_in_time(m, (lon0, lat0, h_t))
        nom = _nominal(m, pos_b, att_b + _image_bias(seed, k, p))
        images.append(SimImage(image_id, sensor, m, nom))
    return _finish(name, seed, p, terrain, images)


def build_scenario(name: str, seed: int = 0, **overrides: Any) -> Scenario:
    """Build a scenario's models and terrain.

    Args:
        name: one of :data:`SCENARIOS`.
        seed: random seed (terrain, jitter phases, CCD deformation, drifts, biases).
        overrides: any key of ``SCENARIO_DEFAULTS[name]`` (e.g. ``nadir_lines=32768``,
            ``jitter=[("roll", 0.6, 1.0)]``, ``ccd_max_px=0``, ``n_strips=1``).

    Raises:
        InputError: unknown scenario or parameter.
    """
    if name not in SCENARIO_DEFAULTS:
        raise InputError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}.")
    params = dict(SCENARIO_DEFAULTS[name])
    unknown = sorted(set(overrides) - set(params))
    if unknown:
        raise InputError(
            f"scenario {name!r}: unknown parameter(s) {unknown}; known: {sorted(params)}."
        )
    params.update(overrides)
    if name == "zy3":
        return _build_zy3(seed, params)
    if name == "pleiades":
        return _build_agile(name, "PHR_", "PHR-LIKE", seed, params)
    if name == "worldview2":
        return _build_agile(name, "WV2_", "WV2-LIKE", seed, params)
    return _build_agile(name, "IMG_", "AGILE-1", seed, params)
