"""Near-circular (sun-synchronous) satellite orbits: inertial propagation, rotation into ECEF.

Frames, units, time
    - Time ``t``: seconds since the **pass epoch** (``epoch_utc``, an ISO-8601 UTC string carried
      by the models for information; nothing here depends on its value).
    - ECI of a pass: the ECEF (EPSG:4978) axes *frozen at the epoch* (t = 0). This is a true
      inertial frame for our purposes (no precession/nutation/polar motion over a pass).
    - ECEF at time ``t``: ``r_ecef = Rz(-omega_E t) r_eci`` (the Earth has turned by ``omega_E t``
      about +z since the epoch; ``Rz(a)`` is the active right-hand rotation by ``a``), and
      ``v_ecef = Rz(-omega_E t) v_eci - omega x r_ecef`` with ``omega = (0, 0, omega_E)``,
      ``omega_E = 7.2921150e-5 rad/s``.
    - Metres, metres/second, radians.

Orbit model
    A circular orbit of radius ``a`` (semi-major axis) with inclination ``i``, right ascension of
    the ascending node ``raan`` (in the pass ECI frame) and argument of latitude ``u`` (angle from
    the ascending node in the orbit plane, ``u(0) = arg_latitude``)::

        r_eci(t) = a * [cos W cos u - sin W sin u cos i,
                        sin W cos u + cos W sin u cos i,
                        sin u sin i]

    Two-body Kepler: ``du/dt = n = sqrt(GM / a^3)``, ``W`` constant. With ``j2_secular=True`` the
    secular J2 rates of a circular orbit are added (mean elements; no short-periodic terms, the
    radius stays ``a``): ``dW/dt = -3/2 n J2 (Re/a)^2 cos i`` and
    ``du/dt = n [1 + 3/4 J2 (Re/a)^2 (3 cos^2 i - 1)] + 3/4 n J2 (Re/a)^2 (5 cos^2 i - 1)``.
    The sun-synchronous inclination makes ``dW/dt`` equal to the mean motion of the Sun,
    2 pi / 365.2422 days. Over a pass of seconds to minutes J2 changes positions by < 1 m against
    Kepler with the same initial state; it is on by default for realism, off in the Kepler tests.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..conventions import GM_EARTH, J2_EARTH, OMEGA_EARTH, WGS84_A, WGS84_E2

#: Mean motion of the Sun (one tropical year), rad/s: the RAAN rate of a sun-synchronous orbit.
SUN_SYNC_RATE = 2.0 * math.pi / (365.2422 * 86400.0)


def sun_synchronous_inclination(altitude: float) -> float:
    """Inclination (rad, > 90 deg) of a circular sun-synchronous orbit at ``altitude`` m.

    Altitude is above the equatorial radius (semi-major axis = WGS84 a + altitude).
    """
    a = WGS84_A + altitude
    n = math.sqrt(GM_EARTH / a**3)
    cos_i = -SUN_SYNC_RATE / (1.5 * n * J2_EARTH * (WGS84_A / a) ** 2)
    return math.acos(cos_i)


def _rot_z_minus(theta: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``Rz(-theta) v`` for (n,) angles and (n, 3) vectors (pass ECI -> ECEF)."""
    c, s = np.cos(theta), np.sin(theta)
    out = np.empty_like(v)
    out[:, 0] = c * v[:, 0] + s * v[:, 1]
    out[:, 1] = -s * v[:, 0] + c * v[:, 1]
    out[:, 2] = v[:, 2]
    return out


@dataclass(frozen=True)
class CircularOrbit:
    """A circular orbit in the pass ECI frame (see the module docstring for frames and formulas).

    Attributes:
        semi_major_axis: orbit radius ``a``, metres.
        inclination: ``i``, radians.
        raan: right ascension of the ascending node in the pass ECI frame at t = 0, radians.
        arg_latitude: argument of latitude ``u`` at t = 0, radians.
        j2_secular: add the secular J2 rates of RAAN and argument of latitude.
    """

    semi_major_axis: float
    inclination: float
    raan: float
    arg_latitude: float
    j2_secular: bool = True

    # -- rates ---------------------------------------------------------------------------------
    @property
    def mean_motion(self) -> float:
        """Keplerian mean motion ``n = sqrt(GM / a^3)``, rad/s."""
        return math.sqrt(GM_EARTH / self.semi_major_axis**3)

    @property
    def raan_rate(self) -> float:
        """dW/dt, rad/s (0 without J2)."""
        if not self.j2_secular:
            return 0.0
        k = J2_EARTH * (WGS84_A / self.semi_major_axis) ** 2
        return -1.5 * self.mean_motion * k * math.cos(self.inclination)

    @property
    def arg_latitude_rate(self) -> float:
        """du/dt, rad/s (``n`` without J2)."""
        n = self.mean_motion
        if not self.j2_secular:
            return n
        k = J2_EARTH * (WGS84_A / self.semi_major_axis) ** 2
        c2 = math.cos(self.inclination) ** 2
        return n * (1.0 + 0.75 * k * (3.0 * c2 - 1.0)) + 0.75 * n * k * (5.0 * c2 - 1.0)

    @property
    def period(self) -> float:
        """Nodal period ``2 pi / (du/dt)``, seconds."""
        return 2.0 * math.pi / self.arg_latitude_rate

    # -- states --------------------------------------------------------------------------------
    def state_eci(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Position (m) and velocity (m/s) in the pass ECI frame at times ``t`` (s); (n, 3) each."""
        t = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
        a, ci, si = self.semi_major_axis, math.cos(self.inclination), math.sin(self.inclination)
        w_dot, u_dot = self.raan_rate, self.arg_latitude_rate
        w = self.raan + w_dot * t
        u = self.arg_latitude + u_dot * t
        cw, sw, cu, su = np.cos(w), np.sin(w), np.cos(u), np.sin(u)
        pos = a * np.stack([cw * cu - sw * su * ci, sw * cu + cw * su * ci, su * si], axis=1)
        d_du = a * np.stack([-cw * su - sw * cu * ci, -sw * su + cw * cu * ci, cu * si], axis=1)
        d_dw = a * np.stack([-sw * cu - cw * su * ci, cw * cu - sw * su * ci, 0.0 * cu], axis=1)
        vel = d_du * u_dot + d_dw * w_dot
        return pos, vel

    def state_ecef(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Position (m) and velocity (m/s, Earth-fixed) in ECEF at times ``t`` (s); (n, 3) each."""
        t = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
        p_i, v_i = self.state_eci(t)
        theta = OMEGA_EARTH * t
        p = _rot_z_minus(theta, p_i)
        v = _rot_z_minus(theta, v_i)
        v[:, 0] += OMEGA_EARTH * p[:, 1]
        v[:, 1] -= OMEGA_EARTH * p[:, 0]
        return p, v

    # -- construction --------------------------------------------------------------------------
    @classmethod
    def over_point(
        cls,
        lon: float,
        lat: float,
        altitude: float,
        *,
        descending: bool = True,
        inclination: float | None = None,
        j2_secular: bool = True,
    ) -> CircularOrbit:
        """The orbit whose radial direction at t = 0 passes through the ground point (lon, lat).

        ``lon``, ``lat``: WGS84 degrees (geodetic; converted to the geocentric direction of the
        surface point so that a nadir-looking camera at t = 0 sees it). ``altitude``: above the
        equatorial radius, m. ``inclination``: radians, default sun-synchronous. ``descending``:
        the satellite moves towards the equator from the north (a morning SSO pass).
        """
        inc = sun_synchronous_inclination(altitude) if inclination is None else inclination
        phi = math.radians(lat)
        # geocentric latitude of the surface point
        phi_c = math.atan((1.0 - WGS84_E2) * math.tan(phi))
        s = math.sin(phi_c) / math.sin(inc)
        if abs(s) > 1.0:
            raise ValueError(
                f"latitude {lat} deg is not reachable with inclination {math.degrees(inc):.3f} deg"
            )
        u = math.asin(s)
        if descending:
            u = math.pi - u
        lam = math.radians(lon)
        raan = lam - math.atan2(math.cos(inc) * math.sin(u), math.cos(u))
        return cls(WGS84_A + altitude, inc, raan, u, j2_secular)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able parameters (radians, metres)."""
        return {"type": "circular", **asdict(self)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CircularOrbit:
        """Inverse of :meth:`to_dict`."""
        return cls(
            float(d["semi_major_axis"]), float(d["inclination"]), float(d["raan"]),
            float(d["arg_latitude"]), bool(d.get("j2_secular", True)),
        )
