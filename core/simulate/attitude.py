"""Attitude of a push-broom platform: orbital frame, roll/pitch/yaw, drift and jitter.

Orbital frame R_o (the paper's Section IV-B-5)
    From the ECEF position ``p`` and the **Earth-fixed** velocity ``v`` of the projection centre:
    ``z_o = p / |p|`` (radial, Earth centre -> satellite), ``y_o = (p x v) / |p x v|``
    (= ``z_o x x_o``, left of the track), ``x_o = y_o x z_o`` (in the (p, v) plane, towards the
    motion). ``R_o`` has the rows ``x_o, y_o, z_o`` (ECEF components): it maps ECEF vectors to
    orbital-frame components, ``d_orb = R_o @ d_ecef``. Using the Earth-fixed velocity is what an
    EGSM recovered from RPCs does (orbit polynomial in ECEF and its derivative), and it makes
    ``x_o`` follow the ground track (an implicitly yaw-steered platform).

Rotation order
    ``rotation_matrix(roll, pitch, yaw) = Rx(roll) @ Ry(pitch) @ Rz(yaw)`` with the active
    right-hand rotations ``Rx(a) = [[1,0,0],[0,c,-s],[0,s,c]]``, ``Ry(a) = [[c,0,s],[0,1,0],
    [-s,0,c]]``, ``Rz(a) = [[c,-s,0],[s,c,0],[0,0,1]]``. It maps orbital-frame components to
    sensor components. The viewing direction (sensor ``-z``) in the orbital frame is, with yaw 0,
    ``(sin(pitch) cos(roll), -sin(roll), -cos(pitch) cos(roll))``: **positive pitch looks forward**
    (along the motion), **positive roll looks to the right of the track** (towards ``-y_o``).
    A small roll ``d`` moves the image by ``+f d`` pixels in sample, a small pitch ``d`` by about
    ``-f d`` along the scan-plane normal (i.e. in line).

Sensor rotation of an image
    ``R_s(t) = R_mount @ R_att(t)``: ``R_mount = rotation_matrix(*camera.mount)`` is the fixed
    camera mounting on the platform (e.g. the +-22 deg pitch of ZY-3's forward/backward cameras),
    ``R_att(t) = rotation_matrix(roll(t), pitch(t), yaw(t))`` the platform attitude relative to
    the orbital frame: per-image nominal pointing (an agile satellite's off-nadir roll/pitch), a
    slow polynomial drift in ``t - t_ref`` and the platform **jitter** (a sum of sinusoids of the
    absolute pass time, shared by every image of the pass), plus a constant bias in nominal models.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

AXES = ("roll", "pitch", "yaw")
#: One arc second in radians.
ARCSEC = math.pi / (180.0 * 3600.0)


def rotation_matrix(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """``Rx(roll) @ Ry(pitch) @ Rz(yaw)`` for arrays of angles (rad); shape ``(n, 3, 3)``."""
    r, p, y = (np.atleast_1d(np.asarray(a, dtype=float)).ravel() for a in (roll, pitch, yaw))
    r, p, y = np.broadcast_arrays(r, p, y)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    m = np.empty((r.size, 3, 3))
    # Rx @ Ry
    # Rx = [[1,0,0],[0,cr,-sr],[0,sr,cr]], Ry = [[cp,0,sp],[0,1,0],[-sp,0,cp]]
    # Rx@Ry = [[cp,0,sp],[sr*sp,cr,-sr*cp],[-cr*sp,sr,cr*cp]]
    # (Rx@Ry)@Rz, Rz = [[cy,-sy,0],[sy,cy,0],[0,0,1]]
    m[:, 0, 0] = cp * cy
    m[:, 0, 1] = -cp * sy
    m[:, 0, 2] = sp
    m[:, 1, 0] = sr * sp * cy + cr * sy
    m[:, 1, 1] = -sr * sp * sy + cr * cy
    m[:, 1, 2] = -sr * cp
    m[:, 2, 0] = -cr * sp * cy + sr * sy
    m[:, 2, 1] = cr * sp * sy + sr * cy
    m[:, 2, 2] = cr * cp
    return m


def angles_from_matrix(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`rotation_matrix` (|pitch| < 90 deg): (roll, pitch, yaw) radians."""
    m = np.asarray(m, float).reshape(-1, 3, 3)
    pitch = np.arcsin(np.clip(m[:, 0, 2], -1.0, 1.0))
    roll = np.arctan2(-m[:, 1, 2], m[:, 2, 2])
    yaw = np.arctan2(-m[:, 0, 1], m[:, 0, 0])
    return roll, pitch, yaw


def orbital_frame(position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """``R_o`` (n, 3, 3), rows x_o, y_o, z_o in ECEF (maps ECEF -> orbital), from (n, 3) p, v."""
    p = np.asarray(position, float).reshape(-1, 3)
    v = np.asarray(velocity, float).reshape(-1, 3)
    z = p / np.linalg.norm(p, axis=1, keepdims=True)
    y = np.cross(p, v)
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=1)


@dataclass(frozen=True)
class Sinusoid:
    """One jitter term ``amplitude * sin(2 pi frequency t + phase)`` on a platform angle.

    ``axis``: "roll" | "pitch" | "yaw"; ``frequency``: Hz; ``amplitude``: radians; ``phase``:
    radians; ``t``: seconds since the pass epoch.
    """

    axis: str
    frequency: float
    amplitude: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        if self.axis not in AXES:
            raise ValueError(f"jitter axis {self.axis!r} must be one of {AXES}")


@dataclass(frozen=True)
class Jitter:
    """Platform jitter: a sum of sinusoids of the absolute pass time (shared by a whole pass)."""

    terms: tuple[Sinusoid, ...] = ()

    def angles(self, t: np.ndarray) -> np.ndarray:
        """(n, 3) roll, pitch, yaw jitter angles (rad) at pass times ``t`` (s)."""
        t = np.atleast_1d(np.asarray(t, float)).ravel()
        out = np.zeros((t.size, 3))
        for term in self.terms:
            k = AXES.index(term.axis)
            out[:, k] += term.amplitude * np.sin(2.0 * math.pi * term.frequency * t + term.phase)
        return out

    @classmethod
    def from_pixels(
        cls,
        terms: Iterable[tuple[str, float, float]],
        focal_length: float,
        rng: np.random.Generator | None = None,
        phases: Sequence[float] | None = None,
    ) -> Jitter:
        """Jitter from ``(axis, frequency_hz, amplitude_px)`` triples.

        The amplitude is the image effect in pixels of a camera of focal length ``focal_length``
        (px) looking along the platform ``-z``: angle = ``amplitude_px / focal_length``. Phases are
        drawn uniformly from ``rng`` unless given (radians).
        """
        out = []
        for k, (axis, freq, amp_px) in enumerate(terms):
            if phases is not None:
                ph = float(phases[k])
            elif rng is not None:
                ph = float(rng.uniform(0.0, 2.0 * math.pi))
            else:
                ph = 0.0
            out.append(Sinusoid(axis, float(freq), float(amp_px) / float(focal_length), ph))
        return cls(tuple(out))

    def to_dict(self) -> list[dict[str, Any]]:
        """JSON-able list of terms (Hz, rad, rad)."""
        return [
            {"axis": s.axis, "frequency_hz": s.frequency, "amplitude_rad": s.amplitude,
             "phase_rad": s.phase}
            for s in self.terms
        ]

    @classmethod
    def from_dict(cls, d: Sequence[dict[str, Any]]) -> Jitter:
        """Inverse of :meth:`to_dict`."""
        return cls(tuple(
            Sinusoid(x["axis"], float(x["frequency_hz"]), float(x["amplitude_rad"]),
                     float(x["phase_rad"]))
            for x in d
        ))


@dataclass(frozen=True)
class AttitudeProfile:
    """Platform attitude of one image relative to the orbital frame, as a function of pass time.

    ``angle_k(t) = pointing[k] + bias[k] + sum_j drift[k][j] * (t - t_ref)^(j+1) + jitter_k(t)``
    for k = roll, pitch, yaw (radians; ``t`` seconds since the pass epoch; ``drift[k][j]`` in
    rad/s^(j+1)). ``jitter=None`` or an empty :class:`Jitter` gives a smooth attitude.
    """

    pointing: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drift: tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]] = ((), (), ())
    t_ref: float = 0.0
    jitter: Jitter = field(default_factory=Jitter)
    bias: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def angles(self, t: np.ndarray) -> np.ndarray:
        """(n, 3) roll, pitch, yaw (rad) at pass times ``t`` (s)."""
        t = np.atleast_1d(np.asarray(t, float)).ravel()
        tau = t - self.t_ref
        out = np.empty((t.size, 3))
        for k in range(3):
            v = np.full(t.size, self.pointing[k] + self.bias[k])
            pw = np.ones_like(tau)
            for c in self.drift[k]:
                pw = pw * tau
                v += c * pw
            out[:, k] = v
        if self.jitter.terms:
            out += self.jitter.angles(t)
        return out

    def matrix(self, t: np.ndarray) -> np.ndarray:
        """``R_att(t)`` (n, 3, 3), orbital -> platform components."""
        a = self.angles(t)
        return rotation_matrix(a[:, 0], a[:, 1], a[:, 2])

    def smooth(self) -> AttitudeProfile:
        """The same attitude without jitter."""
        return AttitudeProfile(self.pointing, self.drift, self.t_ref, Jitter(), self.bias)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able parameters."""
        return {
            "rotation_order": "R_att = Rx(roll) @ Ry(pitch) @ Rz(yaw), orbital -> platform",
            "pointing_rad": list(self.pointing),
            "drift_rad_per_s_power": [list(d) for d in self.drift],
            "t_ref_s": self.t_ref,
            "bias_rad": list(self.bias),
            "jitter": self.jitter.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> AttitudeProfile:
        """Inverse of :meth:`to_dict`."""
        drift = tuple(tuple(float(c) for c in row) for row in d["drift_rad_per_s_power"])
        return cls(
            tuple(float(v) for v in d["pointing_rad"]),  # type: ignore[arg-type]
            drift,  # type: ignore[arg-type]
            float(d["t_ref_s"]),
            Jitter.from_dict(d.get("jitter", [])),
            tuple(float(v) for v in d.get("bias_rad", (0.0, 0.0, 0.0))),  # type: ignore[arg-type]
        )
