"""The equivalent geometric sensor model (EGSM): a perfect push-broom camera (seed Section IV).

Parameterisation (every convention of :mod:`egsm.core.sensor.pushbroom` applies: GDAL pixel
coordinates, ECEF metres, ``R(l) = R_s(l) @ R_o(l)`` maps ECEF -> camera)::

    u(l)    = (l - line_center) / line_half                   normalised line, [-1, 1] over the
                                                              RPC's line validity domain
    P(l)    = sum_k orbit[k] T_k(u)                           Chebyshev orbit, ECEF m (eq. (5))
    R_o(l)  = orbital_frame(orbit[0] + orbit[1] u, orbit[1])  frame of the *linear* part of the
                                                              orbit (z radial, x along the motion)
    a(l)    = sum_k attitude[k] T_k(u)                        (roll, pitch, yaw) rad, Chebyshev
            + sum_k attitude_correction[k] T_k(u)             (adjustment: eq. (7) deflections)
            + sum_j periodic_j(t(l))                          (adjustment: pass-shared jitter)
    R_s(l)  = rotation_matrix(a(l)) = Rx(roll) Ry(pitch) Rz(yaw)    orbital -> camera
    Xs(l)   = P(l) + R_o(l)^T sum_k position_correction[k] T_k(u)   (eq. (6) offsets, orbital
                                                              frame components x_o, y_o, z_o)

The interior orientation is the :class:`~egsm.core.sensor.camera.Camera`: focal length ``f``,
principal point ``(x0, y0)`` and CCD segments whose quadratic ``dx``/``dy`` polynomials hold a
recovered low-order CCD distortion and the adjustment's per-segment additional parameters
(eq. (8)).

Why the orbital frame of the linear part: decimetre wiggles of a recovered orbit would tilt a
frame built from the derivative of the full polynomial by up to 1e-4 rad, and the attitude
would have to follow them; the frame only has to be a smooth reference, the attitude
polynomials hold the pointing (so this model is exactly as general, and better conditioned).

Why Chebyshev roll/pitch/yaw instead of the paper's quaternion with Chebyshev angular rates:
over one image the angles relative to the orbital frame stay far from gimbal lock (|pitch| <
60 deg for every agile sensor), both represent the same smooth rotations to far below 1e-9
rad, and angle polynomials are linear in their coefficients, which keeps the recovery and the
adjustment's Jacobians simple.

Line time: ``t(l) = t0 + l * dt`` seconds since ``epoch_utc`` when known (metadata or a
common time axis of a pass), else NaN (the periodic terms then cannot be used).

Per-detector line delay (optional, default none: ``line_delay = ()``): detector ``s`` of image
line ``l`` is acquired at the line-time ``l + delta(s)``, i.e. with the pose (position, ``R_o``,
``R_s``) of line ``l + delta(s)``::

    delta(s) = sum_k line_delay[k] q^k     (lines),   q = (s - width / 2) / (width / 2)

It models a CCD whose detectors do not all integrate at the same instant (staggered CCD
segments, a CCD read out along the line) and RPCs refined by an image-space affine correction
(``line += a1 sample``: Grodecki & Dial's bias compensation), whose image rows are then no
longer scan lines: their lines of sight do not meet in one point. With a delay,
:meth:`project`, :meth:`localize` and :meth:`lines_of_sight` use the acquisition line of each
pixel; :meth:`position`, :meth:`rotation` and the other per-line queries stay the pose *at*
line-time ``l``. A constant term is a plain time shift (kept for the re-normalisation of a
recovered polynomial).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.polynomial import chebyshev as C

from ..errors import InputError
from ..fileio import atomic_write_text
from ..sensor.camera import Camera
from ..sensor.frames import angles_from_matrix, orbital_frame, rotation_matrix
from ..sensor.pushbroom import PushbroomSensor

#: Identifier of the JSON layout written by :meth:`EgsmModel.to_dict`.
JSON_FORMAT = "egsm-model/1"
AXES = ("roll", "pitch", "yaw")


def _coeffs(a: Any, name: str) -> np.ndarray:
    arr = np.asarray(a, float)
    if arr.ndim == 1 and arr.size == 3:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 1:
        raise InputError(f"EGSM {name}: expected (order + 1, 3) coefficients, got {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"EGSM {name}: coefficients must be finite.")
    return arr


@dataclass(frozen=True)
class PeriodicTerm:
    """``sin_coef sin(2 pi frequency t) + cos_coef cos(2 pi frequency t)`` (rad) on one angle.

    ``axis``: 0 roll, 1 pitch, 2 yaw; ``frequency``: Hz; ``t``: seconds since ``epoch_utc``.
    """

    axis: int
    frequency: float
    sin_coef: float
    cos_coef: float

    def to_dict(self) -> dict[str, Any]:
        return {"axis": AXES[self.axis], "frequency_hz": self.frequency,
                "sin_rad": self.sin_coef, "cos_rad": self.cos_coef}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PeriodicTerm:
        return cls(AXES.index(str(d["axis"])), float(d["frequency_hz"]), float(d["sin_rad"]),
                   float(d["cos_rad"]))


@dataclass(frozen=True, eq=False)
class EgsmModel(PushbroomSensor):
    """An equivalent push-broom sensor model of one image (conventions: module docstring).

    Attributes:
        image_id: image identifier.
        camera: interior orientation (f, x0, y0 px; CCD segments with dx/dy polynomials).
        height: number of image lines (px); ``width`` comes from the camera.
        line_center, line_half: normalisation of the polynomial line domain (px).
        orbit: (n_o + 1, 3) Chebyshev coefficients of the ECEF projection centre, m.
        attitude: (n_a + 1, 3) Chebyshev coefficients of (roll, pitch, yaw), rad.
        position_correction: (k + 1, 3) Chebyshev coefficients, m, orbital-frame components.
        attitude_correction: (k + 1, 3) Chebyshev coefficients, rad.
        periodic: pass-shared periodic attitude terms (need ``t0``/``dt``).
        t0, dt: line time ``t(l) = t0 + l dt`` (s since ``epoch_utc``), NaN when unknown.
        epoch_utc, pass_id: time axis and pass identifiers (informative / grouping).
        line_delay: per-detector line delay coefficients (lines; module docstring), ``()``
            when all detectors of a line are acquired together (the default).
        meta: JSON-able provenance and diagnostics (recovery report, source RPC, ...).
    """

    image_id: str
    camera: Camera
    height: int
    line_center: float
    line_half: float
    orbit: np.ndarray
    attitude: np.ndarray
    position_correction: np.ndarray = field(default_factory=lambda: np.zeros((1, 3)))
    attitude_correction: np.ndarray = field(default_factory=lambda: np.zeros((1, 3)))
    periodic: tuple[PeriodicTerm, ...] = ()
    t0: float = math.nan
    dt: float = math.nan
    epoch_utc: str = ""
    pass_id: str = ""
    meta: dict[str, Any] = field(default_factory=dict)
    line_delay: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for name in ("orbit", "attitude", "position_correction", "attitude_correction"):
            object.__setattr__(self, name, _coeffs(getattr(self, name), name))
        delay = tuple(float(v) for v in np.atleast_1d(np.asarray(self.line_delay, float)))
        if not all(math.isfinite(v) for v in delay):
            raise InputError(f"EGSM {self.image_id}: line_delay must be finite.")
        while delay and delay[-1] == 0.0:
            delay = delay[:-1]
        object.__setattr__(self, "line_delay", delay)
        if not (self.line_half > 0 and math.isfinite(self.line_center)):
            raise InputError(f"EGSM {self.image_id}: line_half must be > 0 (got "
                             f"{self.line_half}).")
        if self.periodic and not (math.isfinite(self.t0) and math.isfinite(self.dt)):
            raise InputError(f"EGSM {self.image_id}: periodic attitude terms need the line time "
                             "(t0, dt).")

    # -- time and line normalisation ----------------------------------------------------------
    def normalised_line(self, line: Any) -> np.ndarray:
        """``u = (l - line_center) / line_half`` (1-D array)."""
        return (np.atleast_1d(np.asarray(line, float)).ravel() - self.line_center) / self.line_half

    def line_time(self, line: Any) -> np.ndarray:
        """``t(l) = t0 + l dt`` seconds since ``epoch_utc`` (NaN when the time is unknown)."""
        return self.t0 + np.atleast_1d(np.asarray(line, float)).ravel() * self.dt

    @property
    def has_time(self) -> bool:
        """True when the line time ``t0``, ``dt`` is known."""
        return math.isfinite(self.t0) and math.isfinite(self.dt)

    # -- per-detector line delay ---------------------------------------------------------------
    @property
    def has_line_delay(self) -> bool:
        """True when the detectors of a line are not all acquired at the line's time."""
        return bool(self.line_delay)

    def line_delay_px(self, sample: Any) -> np.ndarray:
        """``delta(s)`` (lines) of the detectors at GDAL samples ``s`` (same shape; 0 without a
        delay)."""
        s = np.asarray(sample, float)
        if not self.line_delay:
            return np.zeros_like(s)
        half = 0.5 * self.width
        return np.polynomial.polynomial.polyval((s - half) / half, self.line_delay)

    def acquisition_line(self, sample: Any, line: Any) -> np.ndarray:
        """Line-time at which pixel ``(sample, line)`` was acquired: ``line + delta(sample)``
        (broadcast shape)."""
        s, l_ = np.broadcast_arrays(np.asarray(sample, float), np.asarray(line, float))
        return l_ + self.line_delay_px(s)

    def _scan_residual(self, xyz: np.ndarray, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scan-plane residual of image line ``line`` (base class), with the line delay: the
        point is seen from the pose of line ``line + delta(s)``, ``s`` its own sample (a
        fixed-point iteration; ``delta`` varies slowly along the CCD)."""
        g, s = super()._scan_residual(xyz, line)
        if not self.line_delay:
            return g, s
        for _ in range(3):
            g, s = super()._scan_residual(xyz, line + self.line_delay_px(np.nan_to_num(s)))
        return g, s

    def lines_of_sight(self, sample: Any, line: Any) -> tuple[np.ndarray, np.ndarray]:
        """(origin, direction) of pixels (base class), from each pixel's acquisition line."""
        if not self.line_delay:
            return super().lines_of_sight(sample, line)
        s, l_ = np.broadcast_arrays(np.asarray(sample, float), np.asarray(line, float))
        return super().lines_of_sight(s, self.acquisition_line(s, l_))

    def lines_of_sight_grid(
        self, samples: np.ndarray, lines: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Lines of sight of a grid (base class); with a line delay the origins differ along a
        line, so this refuses (use :meth:`lines_of_sight`)."""
        if self.line_delay:
            raise InputError(f"EGSM {self.image_id}: lines_of_sight_grid has one origin per "
                             "line; this model has a per-detector line delay, use "
                             "lines_of_sight(sample, line).")
        return super().lines_of_sight_grid(samples, lines)

    # -- exterior orientation -----------------------------------------------------------------
    def orbit_position(self, line: Any) -> np.ndarray:
        """Orbit polynomial ``P(l)`` (without the adjustment's offsets), (n, 3) ECEF m."""
        return C.chebval(self.normalised_line(line), self.orbit).T

    def orbital_rotation(self, line: Any) -> np.ndarray:
        """``R_o(l)`` (n, 3, 3) from the linear part of the orbit (module docstring)."""
        u = self.normalised_line(line)
        c1 = self.orbit[1] if self.orbit.shape[0] > 1 else np.array([0.0, 0.0, 0.0])
        p = self.orbit[0][None, :] + u[:, None] * c1[None, :]
        return orbital_frame(p, np.broadcast_to(c1, p.shape))

    def attitude_angles(self, line: Any) -> np.ndarray:
        """(roll, pitch, yaw) rad of ``R_s`` at the lines, (n, 3), corrections included."""
        u = self.normalised_line(line)
        a = C.chebval(u, self.attitude).T + C.chebval(u, self.attitude_correction).T
        if self.periodic:
            t = self.line_time(line)
            for term in self.periodic:
                w = 2.0 * math.pi * term.frequency * t
                a[:, term.axis] += term.sin_coef * np.sin(w) + term.cos_coef * np.cos(w)
        return a

    def sensor_rotation(self, line: Any) -> np.ndarray:
        """``R_s(l)`` (n, 3, 3): orbital -> camera."""
        a = self.attitude_angles(line)
        return rotation_matrix(a[:, 0], a[:, 1], a[:, 2])

    def position_offset(self, line: Any) -> np.ndarray:
        """Adjustment offsets of the projection centre, (n, 3) m in the orbital frame."""
        return C.chebval(self.normalised_line(line), self.position_correction).T

    def _state(self, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(position ECEF m, velocity ECEF m per line) of the lines."""
        u = self.normalised_line(line)
        p = C.chebval(u, self.orbit).T
        v = C.chebval(u, C.chebder(self.orbit) if self.orbit.shape[0] > 1
                      else np.zeros((1, 3))).T / self.line_half
        if np.any(self.position_correction):
            ro = self.orbital_rotation(line)
            p = p + np.einsum("nji,nj->ni", ro, self.position_offset(line))
        return p, v

    def _pose(self, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        line = np.atleast_1d(np.asarray(line, float)).ravel()
        u = self.normalised_line(line)
        ro = self.orbital_rotation(line)
        p = C.chebval(u, self.orbit).T
        if np.any(self.position_correction):
            p = p + np.einsum("nji,nj->ni", ro, C.chebval(u, self.position_correction).T)
        return p, self.sensor_rotation(line) @ ro

    # -- derived ------------------------------------------------------------------------------
    @property
    def sensor(self) -> str:
        return self.camera.name

    def with_corrections(self, **changes: Any) -> EgsmModel:
        """A copy with some fields replaced (e.g. ``position_correction=...``, ``camera=...``)."""
        return replace(self, **changes)

    def smooth(self) -> EgsmModel:
        """The same model without periodic terms (what an RPC can hold, jitter aside)."""
        return replace(self, periodic=())

    # -- serialisation ------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-able parameters (documented layout ``egsm-model/1``)."""
        return {
            "format": JSON_FORMAT,
            "image_id": self.image_id,
            "sensor": self.camera.name,
            "conventions": {
                "pixel": "GDAL: (sample, line), (0, 0) = top-left corner of the top-left pixel",
                "ground": "ECEF EPSG:4978 metres; lon/lat WGS84 degrees, ellipsoidal heights",
                "collinearity": "(-x0 + dx(s), s - y0 + dy(s), -f) = lambda R_s(l) R_o(l) "
                                "(X - Xs(l)), lambda > 0",
                "line_domain": "u = (line - line_center) / line_half; Chebyshev T_k(u)",
                "orbital_frame": "from orbit[0] + orbit[1] u and orbit[1]: z radial, "
                                 "y = z x v / |.|, x = y x z",
                "attitude": "R_s = Rx(roll) Ry(pitch) Rz(yaw), orbital -> camera; angles = "
                            "cheb(attitude) + cheb(attitude_correction) + periodic(t)",
                "position": "Xs = cheb(orbit) + R_o^T cheb(position_correction)",
                "time": "t(line) = t0 + line dt, seconds since epoch_utc",
                "line_delay": "pixel (s, l) acquired at line-time l + sum_k line_delay[k] q^k, "
                              "q = (s - width / 2) / (width / 2); [] = none",
            },
            "width_px": self.width,
            "height_px": self.height,
            "line_center_px": self.line_center,
            "line_half_px": self.line_half,
            "camera": self.camera.to_dict(),
            "orbit_ecef_m": self.orbit.tolist(),
            "attitude_rad": self.attitude.tolist(),
            "position_correction_m": self.position_correction.tolist(),
            "attitude_correction_rad": self.attitude_correction.tolist(),
            "periodic": [p.to_dict() for p in self.periodic],
            "t0_s": None if not math.isfinite(self.t0) else self.t0,
            "dt_s": None if not math.isfinite(self.dt) else self.dt,
            "epoch_utc": self.epoch_utc,
            "pass_id": self.pass_id,
            "line_delay_px": list(self.line_delay),
            "meta": self.meta,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EgsmModel:
        """Inverse of :meth:`to_dict` (InputError on a wrong layout)."""
        if d.get("format") != JSON_FORMAT:
            raise InputError(f"not an egsm model JSON (format {d.get('format')!r}, expected "
                             f"{JSON_FORMAT!r}).")
        try:
            return cls(
                image_id=str(d["image_id"]),
                camera=Camera.from_dict(d["camera"]),
                height=int(d["height_px"]),
                line_center=float(d["line_center_px"]),
                line_half=float(d["line_half_px"]),
                orbit=np.asarray(d["orbit_ecef_m"], float),
                attitude=np.asarray(d["attitude_rad"], float),
                position_correction=np.asarray(d.get("position_correction_m", [[0, 0, 0]]),
                                               float),
                attitude_correction=np.asarray(d.get("attitude_correction_rad", [[0, 0, 0]]),
                                               float),
                periodic=tuple(PeriodicTerm.from_dict(p) for p in d.get("periodic", [])),
                t0=math.nan if d.get("t0_s") is None else float(d["t0_s"]),
                dt=math.nan if d.get("dt_s") is None else float(d["dt_s"]),
                epoch_utc=str(d.get("epoch_utc", "")),
                pass_id=str(d.get("pass_id", "")),
                meta=dict(d.get("meta", {})),
                line_delay=tuple(float(v) for v in d.get("line_delay_px", []) or []),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"egsm model JSON: missing or bad field ({exc}).") from exc

    def write_json(self, path: str | os.PathLike[str]) -> str:
        """Write :meth:`to_dict` atomically; returns the path."""
        atomic_write_text(os.fspath(path), json.dumps(self.to_dict(), indent=1))
        return os.fspath(path)

    @classmethod
    def read_json(cls, path: str | os.PathLike[str]) -> EgsmModel:
        """Read a model written by :meth:`write_json`."""
        try:
            with open(path, encoding="utf-8") as fh:
                d = json.load(fh)
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(
                f"{os.fspath(path)}: cannot read the egsm model JSON ({exc})."
            ) from exc
        return cls.from_dict(d)

    def __repr__(self) -> str:
        return (f"EgsmModel({self.image_id!r}, {self.width}x{self.height}, "
                f"f={self.focal_length:.1f} px, orbit order {self.orbit.shape[0] - 1}, "
                f"attitude order "
                f"{self.attitude.shape[0] - 1}"
                f"{', line delay' if self.line_delay else ''})")


def from_pushbroom(
    model: PushbroomSensor,
    *,
    orbit_order: int = 5,
    attitude_order: int = 7,
    line_domain: tuple[float, float] | None = None,
    camera: Camera | None = None,
    n_lines: int = 401,
) -> EgsmModel:
    """Least-squares EGSM of any push-broom model (oracles for tests, and a starting model).

    Fits Chebyshev polynomials to the model's projection centres and to the roll/pitch/yaw of
    ``R(l) R_o(l)^T`` (``R_o`` of the fitted orbit's linear part) over ``line_domain`` (default
    ``(0, height)``). ``camera`` defaults to the model's own camera. Time (``t0``, ``dt``) is
    copied when the model has a line time.
    """
    lo, hi = line_domain if line_domain is not None else (0.0, float(model.height))
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    lines = centre + half * np.cos(np.linspace(math.pi, 0.0, n_lines))  # Chebyshev nodes
    u = (lines - centre) / half
    pos, rot = model._pose(lines)
    orbit = C.chebfit(u, pos, orbit_order)
    proto = EgsmModel(model.image_id, camera or model.camera, int(model.height), centre, half,
                      orbit, np.zeros((1, 3)))
    rs = rot @ np.transpose(proto.orbital_rotation(lines), (0, 2, 1))
    ang = np.stack(angles_from_matrix(rs), axis=1)
    ang = np.unwrap(ang, axis=0)
    att = C.chebfit(u, ang, attitude_order)
    t0 = float(getattr(model, "t0", math.nan))
    dt = float(getattr(model, "dt", math.nan))
    return replace(proto, attitude=att, t0=t0, dt=dt,
                   epoch_utc=str(getattr(model, "epoch_utc", "")),
                   pass_id=str(getattr(model, "pass_id", "")))
