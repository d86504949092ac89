"""Attitude of a push-broom platform: orbital frame, roll/pitch/yaw, drift and jitter.

Frames and rotation order: :mod:`egsm.core.sensor.frames` (re-exported here).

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

from ..sensor.frames import angles_from_matrix, orbital_frame, rotation_matrix

__all__ = ["rotation_matrix", "angles_from_matrix", "orbital_frame", "AttitudeProfile", "Jitter",
           "Sinusoid", "AXES", "ARCSEC"]

AXES = ("roll", "pitch", "yaw")
#: One arc second in radians.
ARCSEC = math.pi / (180.0 * 3600.0)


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
