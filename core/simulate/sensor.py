"""The rigorous push-broom sensor model of the simulator (exact ground <-> image, vectorized).

The generic machinery (ground <-> image, lines of sight) is :mod:`egsm.core.sensor.pushbroom`;
this module adds the simulator's physical orbit, attitude and timing.

Collinearity (the paper's eq. (1), pixels)::

    [-x0 + dx(s), s - y0 + dy(s), -f]^T = lambda * R_s(l) @ R_o(l) @ (X - Xs(l)),   lambda > 0

- ``X``: ground point, ECEF (EPSG:4978) metres; ``Xs(l)``: projection centre of line ``l`` (ECEF);
  ``R_o(l)``: orbital frame (ECEF -> orbital, :func:`.attitude.orbital_frame`, from the ECEF
  position and Earth-fixed velocity); ``R_s(l) = R_mount @ R_att(t(l))`` (orbital -> camera,
  :mod:`.attitude`); ``f``, ``x0``, ``y0``, ``dx``, ``dy``: :mod:`.camera` (pixels).
- Line ``l`` is the GDAL line coordinate (continuous): scan line ``l`` is acquired at
  ``t(l) = t0 + l * dt`` seconds since the pass epoch; the pixel-centre row ``i`` is
  ``l = i + 0.5``.
  Sample ``s`` is the GDAL sample coordinate = the physical detector coordinate (centre of
  detector ``j`` at ``s = j + 0.5``).
- Ground geodetic coordinates: WGS84 lon/lat degrees, ellipsoidal metres. No atmospheric
  refraction, light time or aberration (the simulated "truth" is purely geometric).
- Nominal models (what a vendor would compute) use the same parameters without jitter and CCD
  deformation, plus constant position (m, orbital frame: along, across(+y_o), radial) and attitude
  (rad) biases.

Ground <-> image, lines of sight, ``rotation(line)``: :mod:`egsm.core.sensor.pushbroom`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..sensor.pushbroom import (
    HeightSource,
    PushbroomSensor,
    intersect_surface,
    ray_height_intersection,
)
from .attitude import AttitudeProfile, orbital_frame, rotation_matrix
from .camera import Camera
from .orbit import CircularOrbit

__all__ = ["PushbroomModel", "HeightSource", "intersect_surface", "ray_height_intersection"]


@dataclass(frozen=True, eq=False)
class PushbroomModel(PushbroomSensor):
    """A rigorous push-broom model of one image (see the module docstring for all conventions).

    Attributes:
        image_id: image identifier.
        camera: :class:`.camera.Camera` (focal length, principal point, CCD segments).
        orbit: :class:`.orbit.CircularOrbit` of the pass.
        attitude: :class:`.attitude.AttitudeProfile` of the platform for this image.
        t0: time of line 0 (the top edge of the image), seconds since the pass epoch.
        dt: line period, seconds per line.
        height: number of lines (px); ``width`` comes from the camera.
        position_bias: constant position offset (m) in the orbital frame (x_o along track, y_o
            left, z_o radial) added to the orbit (nominal models; 0 for the truth).
        pass_id, epoch_utc: pass identifier and its epoch (ISO-8601 UTC, informative).
        kind: "true" or "nominal" (informative).
    """

    image_id: str
    camera: Camera
    orbit: CircularOrbit
    attitude: AttitudeProfile
    t0: float
    dt: float
    height: int
    position_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pass_id: str = "pass"
    epoch_utc: str = "2022-01-01T03:00:00Z"
    kind: str = "true"
    _mount: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_mount", rotation_matrix(*self.camera.mount)[0])

    # -- exterior ----------------------------------------------------------------------------------
    def line_time(self, line: Any) -> np.ndarray:
        """Acquisition time of GDAL line coordinate ``line``: seconds since the pass epoch."""
        return self.t0 + np.asarray(line, float) * self.dt

    def time_line(self, t: Any) -> np.ndarray:
        """Inverse of :meth:`line_time`."""
        return (np.asarray(t, float) - self.t0) / self.dt

    def _state(self, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = self.line_time(np.atleast_1d(np.asarray(line, float)).ravel())
        p, v = self.orbit.state_ecef(t)
        if any(self.position_bias):
            ro = orbital_frame(p, v)
            p = p + np.einsum("nji,j->ni", ro, np.asarray(self.position_bias, float))
        return p, v

    def sensor_rotation(self, line: Any) -> np.ndarray:
        """``R_s(l) = R_mount @ R_att(t(l))``, (n, 3, 3): orbital -> camera frame."""
        t = self.line_time(np.atleast_1d(np.asarray(line, float)).ravel())
        return self._mount[None] @ self.attitude.matrix(t)

    def attitude_angles(self, line: Any) -> np.ndarray:
        """Platform (roll, pitch, yaw) of ``R_att`` (rad) at the lines, (n, 3)."""
        return self.attitude.angles(self.line_time(np.atleast_1d(np.asarray(line, float)).ravel()))

    def _pose(self, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p, v = self._state(line)
        t = self.line_time(line)
        r = self._mount[None] @ self.attitude.matrix(t) @ orbital_frame(p, v)
        return p, r

    # -- serialisation -----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-able parameters (enough to rebuild the model with :meth:`from_dict`)."""
        return {
            "image_id": self.image_id,
            "kind": self.kind,
            "pass_id": self.pass_id,
            "epoch_utc": self.epoch_utc,
            "width_px": self.width,
            "height_px": self.height,
            "t0_s": self.t0,
            "dt_s": self.dt,
            "line_time": "t(l) = t0 + l * dt, seconds since epoch_utc; l = GDAL line coordinate",
            "position_bias_m_orbital": list(self.position_bias),
            "camera": self.camera.to_dict(),
            "orbit": self.orbit.to_dict(),
            "attitude": self.attitude.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PushbroomModel:
        """Inverse of :meth:`to_dict`."""
        return cls(
            image_id=str(d["image_id"]),
            camera=Camera.from_dict(d["camera"]),
            orbit=CircularOrbit.from_dict(d["orbit"]),
            attitude=AttitudeProfile.from_dict(d["attitude"]),
            t0=float(d["t0_s"]),
            dt=float(d["dt_s"]),
            height=int(d["height_px"]),
            position_bias=tuple(float(v) for v in d["position_bias_m_orbital"]),  # type: ignore
            pass_id=str(d.get("pass_id", "pass")),
            epoch_utc=str(d.get("epoch_utc", "")),
            kind=str(d.get("kind", "true")),
        )

    def __repr__(self) -> str:
        return (
            f"PushbroomModel({self.image_id!r}, {self.kind}, camera={self.camera.name!r}, "
            f"{self.width}x{self.height}, f={self.focal_length:.1f} px)"
        )
