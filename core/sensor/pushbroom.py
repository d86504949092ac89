"""Generic push-broom sensor machinery: collinearity, ground -> image, image -> ground.

One implementation for every push-broom model of egsm: the simulator's rigorous
:class:`egsm.core.simulate.PushbroomModel`, the recovered :class:`egsm.core.egsm.EgsmModel` and
the adjusted models of the block adjustment. Collinearity (the paper's eq. (1), pixels)::

    [-x0 + dx(s), s - y0 + dy(s), -f]^T = lambda * R(l) @ (X - Xs(l)),   lambda > 0

- ``X``: ground point, ECEF (EPSG:4978) metres; ``Xs(l)``: projection centre of line ``l``;
  ``R(l) = R_s(l) @ R_o(l)``: ECEF -> camera (rows = camera axes in ECEF), ``R_o`` the orbital
  frame (:mod:`.frames`), ``R_s`` orbital -> camera; ``f``, ``x0``, ``y0``, ``dx``, ``dy``: the
  camera (:mod:`.camera`, pixels).
- ``l`` is the GDAL line coordinate (continuous; pixel-centre row ``i`` at ``l = i + 0.5``),
  ``s`` the GDAL sample coordinate (detector ``j`` centre at ``s = j + 0.5``).
- Ground geodetic coordinates: WGS84 lon/lat degrees, ellipsoidal metres.

A subclass provides ``image_id``, ``camera`` (:class:`.camera.Camera`), ``height`` (lines),
``_state(line) -> (position, velocity)`` (ECEF m, m per second or per line: only its direction
is used by the default orbital frame) and ``sensor_rotation(line)`` (orbital -> camera); it may
override ``orbital_rotation`` and ``_pose`` (position and ``R``) for speed or another frame.

Ground -> image: solve ``G(l) = x_img(l) + x0 - dx(s(l)) = 0`` for the line by a vectorized
secant/Newton iteration (``x_img``, ``y_img`` = image-plane coordinates of the point seen from
line ``l``; ``s(l)`` from ``y_img`` by :meth:`.camera.Camera.sample_from_image_y`), then the
sample. Image -> ground: the line of sight of (s, l) intersected with the ellipsoid raised by
``h`` (closed form on the ``(a + h, b + h)`` ellipsoid, then Newton along the ray to the exact
ellipsoidal height), or with a height source such as a DEM (secant along the ray).
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..conventions import WGS84_A, WGS84_B
from ..errors import EgsmWarning
from ..geodesy import ecef_to_geodetic, geodetic_to_ecef
from .camera import Camera
from .frames import orbital_frame

_CHUNK = 1 << 17


@runtime_checkable
class HeightSource(Protocol):
    """WGS84 ellipsoidal heights (m) at lon/lat (deg); NaN where unknown."""

    def heights(self, lon: np.ndarray, lat: np.ndarray) -> np.ndarray: ...


def _ecef(lon: Any, lat: Any, h: Any) -> np.ndarray:
    x, y, z = geodetic_to_ecef(lon, lat, h)
    return np.stack([np.ravel(x), np.ravel(y), np.ravel(z)], axis=1)


def _geodetic(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return ecef_to_geodetic(xyz[:, 0], xyz[:, 1], xyz[:, 2])


def _up(lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
    lam, phi = np.radians(lon), np.radians(lat)
    return np.stack([np.cos(phi) * np.cos(lam), np.cos(phi) * np.sin(lam), np.sin(phi)], axis=1)


def ray_height_intersection(
    origin: np.ndarray, direction: np.ndarray, h: np.ndarray, iterations: int = 6
) -> tuple[np.ndarray, np.ndarray]:
    """Distance along unit rays to the surface of ellipsoidal height ``h`` and the ECEF point.

    Closed form on the ``(a + h, b + h)`` ellipsoid (nearest intersection), then Newton steps
    along the ray on the exact geodetic height. ``origin``, ``direction``: (n, 3) ECEF m / unit;
    ``h``: (n,) m. Rays missing the surface give NaN.
    """
    h = np.broadcast_to(np.asarray(h, float), origin.shape[:1])
    ax = WGS84_A + h
    bz = WGS84_B + h
    scale = np.stack([ax, ax, bz], axis=1)
    o = origin / scale
    d = direction / scale
    qa = np.einsum("ij,ij->i", d, d)
    qb = np.einsum("ij,ij->i", o, d)
    qc = np.einsum("ij,ij->i", o, o) - 1.0
    disc = qb * qb - qa * qc
    with np.errstate(invalid="ignore"):
        t = (-qb - np.sqrt(disc)) / qa
    t = np.where(disc >= 0, t, np.nan)
    for _ in range(iterations):
        p = origin + t[:, None] * direction
        lon, lat, hp = _geodetic(p)
        cosang = -np.einsum("ij,ij->i", direction, _up(lon, lat))
        step = (hp - h) / cosang
        t = t + step
        if np.nanmax(np.abs(step), initial=0.0) < 1e-7:
            break
    return t, origin + t[:, None] * direction


def intersect_surface(
    origin: np.ndarray,
    direction: np.ndarray,
    surface: HeightSource,
    *,
    tol_m: float = 1e-6,
    max_iter: int = 50,
    h_start: float | None = None,
    t_start: np.ndarray | None = None,
    return_distance: bool = False,
) -> tuple[np.ndarray, ...]:
    """Intersect unit rays (n, 3) with a height surface: (lon, lat, h, converged[, t]).

    Secant iteration along the ray on ``g(t) = h(X(t)) - surface(lon, lat)`` (``t``: distance
    from the origin, m) starting from ``t_start`` when given, else from the intersection with the
    height ``h_start`` (default: the surface's ``mean_height()`` when it has one, else the surface
    height under the ray's 0 m intersection). Converged when ``|g| <= tol_m``; non-converged rays
    give NaN. With ``return_distance`` the distances ``t`` are returned too.
    """
    n = origin.shape[0]
    if t_start is not None:
        t0 = np.asarray(t_start, float).ravel().copy()
    else:
        if h_start is None:
            mh = getattr(surface, "mean_height", None)
            h_start = float(mh()) if callable(mh) else None
        if h_start is None or not math.isfinite(h_start):
            _, p0 = ray_height_intersection(origin, direction, np.zeros(n), iterations=2)
            lon0, lat0, _ = _geodetic(p0)
            hs = np.asarray(surface.heights(lon0, lat0), float)
            hs = np.where(np.isfinite(hs), hs, 0.0)
        else:
            hs = np.full(n, h_start)
        t0, _ = ray_height_intersection(origin, direction, hs, iterations=2)

    def g(t: np.ndarray, idx: np.ndarray):
        p = origin[idx] + t[:, None] * direction[idx]
        lon, lat, hp = _geodetic(p)
        return hp - np.asarray(surface.heights(lon, lat), float), lon, lat, hp

    g0, lon_o, lat_o, h_o = g(t0, np.arange(n))
    t_o = t0.copy()
    conv = np.abs(g0) <= tol_m
    active = ~conv & np.isfinite(g0)
    # first step: flat-surface Newton step (slope -cos(incidence)), then secant
    cosang = -np.einsum("ij,ij->i", direction, _up(lon_o, lat_o))
    ta, ga = t0.copy(), g0.copy()
    tb, gb = t0.copy(), g0.copy()
    first = True
    for _ in range(max_iter):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        if first:
            tn = tb[idx] + gb[idx] / cosang[idx]
            first = False
        else:
            den = gb[idx] - ga[idx]
            ok = np.abs(den) > 1e-12
            tn = np.where(ok, tb[idx] - gb[idx] * (tb[idx] - ta[idx]) / np.where(ok, den, 1.0),
                          tb[idx] + gb[idx] / cosang[idx])
        gn, lo, la, hn = g(tn, idx)
        ta[idx], ga[idx] = tb[idx], gb[idx]
        tb[idx], gb[idx] = tn, gn
        lon_o[idx], lat_o[idx], h_o[idx], t_o[idx] = lo, la, hn, tn
        done = np.abs(gn) <= tol_m
        conv[idx[done]] = True
        active[idx[done | ~np.isfinite(gn)]] = False
    lon_o = np.where(conv, lon_o, np.nan)
    lat_o = np.where(conv, lat_o, np.nan)
    h_o = np.where(conv, h_o, np.nan)
    if return_distance:
        return lon_o, lat_o, h_o, conv, np.where(conv, t_o, np.nan)
    return lon_o, lat_o, h_o, conv


class PushbroomSensor:
    """Base class of the push-broom models (see the module docstring for all conventions)."""

    image_id: str
    camera: Camera
    height: int

    def _state(self, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
        raise NotImplementedError

    def sensor_rotation(self, line: Any) -> np.ndarray:  # pragma: no cover
        """``R_s(l)``, (n, 3, 3): orbital -> camera frame."""
        raise NotImplementedError

    # -- interior ----------------------------------------------------------------------------------
    @property
    def width(self) -> int:
        """Number of samples (detectors), px."""
        return int(self.camera.width)

    @property
    def focal_length(self) -> float:
        """Focal length, pixels."""
        return float(self.camera.focal_length)

    @property
    def principal_point(self) -> tuple[float, float]:
        """``(x0, y0)`` pixels: along-track offset of the CCD line, GDAL sample of the principal
        point (see :mod:`.camera`)."""
        return self.camera.principal_point

    @property
    def sensor(self) -> str:
        """Camera (sensor) name."""
        return self.camera.name

    # -- exterior ----------------------------------------------------------------------------------
    def position(self, line: Any) -> np.ndarray:
        """Projection centre ``Xs(l)`` of the lines, ECEF metres, shape (n, 3)."""
        return self._state(np.atleast_1d(np.asarray(line, float)).ravel())[0]

    def velocity(self, line: Any) -> np.ndarray:
        """Velocity of the projection centre (ECEF; units of the subclass), shape (n, 3)."""
        return self._state(np.atleast_1d(np.asarray(line, float)).ravel())[1]

    def orbital_rotation(self, line: Any) -> np.ndarray:
        """``R_o(l)``, (n, 3, 3): ECEF -> orbital frame (rows x_o, y_o, z_o in ECEF)."""
        return orbital_frame(*self._state(np.atleast_1d(np.asarray(line, float)).ravel()))

    def rotation(self, line: Any) -> np.ndarray:
        """``R_s(l) @ R_o(l)``, (n, 3, 3): ECEF -> camera (rows = camera axes in ECEF)."""
        return self._pose(np.atleast_1d(np.asarray(line, float)).ravel())[1]

    def _pose(self, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(position (n, 3) ECEF m, R (n, 3, 3) ECEF -> camera) of the lines."""
        line = np.atleast_1d(np.asarray(line, float)).ravel()
        return self.position(line), self.sensor_rotation(line) @ self.orbital_rotation(line)

    # -- ground -> image ---------------------------------------------------------------------------
    def _camera_coords(self, xyz: np.ndarray, line: np.ndarray) -> np.ndarray:
        """Camera-frame components (n, 3) of ``xyz - Xs(l)`` (ECEF points, one line each)."""
        pos, rot = self._pose(line)
        return np.einsum("nij,nj->ni", rot, xyz - pos)

    def _image_plane(self, xyz: np.ndarray, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Image-plane (x_img, y_img) px of ECEF points seen from lines ``line`` (n each)."""
        p = self._camera_coords(xyz, line)
        with np.errstate(divide="ignore", invalid="ignore"):
            k = np.where(p[:, 2] < 0, -self.focal_length / p[:, 2], np.nan)
        return p[:, 0] * k, p[:, 1] * k

    def _scan_residual(self, xyz: np.ndarray, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xi, yi = self._image_plane(xyz, line)
        s, seg = self.camera.sample_from_image_y(yi)
        dx = self.camera.deformation(s, seg)[0] if self.camera.deformed else 0.0
        return xi + self.camera.x0 - dx, s

    def project_ecef(
        self, xyz: np.ndarray, *, tol: float = 1e-8, max_iter: int = 30
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ECEF points (n, 3) -> (sample, line, converged) GDAL px; non-converged are NaN."""
        xyz = np.asarray(xyz, float).reshape(-1, 3)
        n = xyz.shape[0]
        s_out = np.full(n, np.nan)
        l_out = np.full(n, np.nan)
        conv = np.zeros(n, bool)
        for i0 in range(0, n, _CHUNK):
            sl = slice(i0, i0 + _CHUNK)
            s_out[sl], l_out[sl], conv[sl] = self._project_chunk(xyz[sl], tol, max_iter)
        return s_out, l_out, conv

    def _project_chunk(self, xyz, tol, max_iter):
        """Chord/secant iteration on the line for one chunk of ECEF points."""
        n = xyz.shape[0]
        mid = 0.5 * self.height
        # slope of the scan-plane residual from two well separated lines (it is ~linear in l)
        la = np.full(n, mid)
        lb = np.full(n, mid + max(1.0, 0.25 * self.height))
        ga, _ = self._scan_residual(xyz, la)
        gb, _ = self._scan_residual(xyz, lb)
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = (gb - ga) / (lb - la)
            line = la - ga / slope
        ok = np.isfinite(line) & (slope != 0)
        line = np.where(ok, line, np.nan)
        prev_l, prev_g = la, ga
        active = ok.copy()
        conv = np.zeros(n, bool)
        last = np.full(n, np.inf)
        s = np.full(n, np.nan)
        lim = max(1e3, 2.0 * self.height)
        for _ in range(max_iter):
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            lc = line[idx]
            g, sc = self._scan_residual(xyz[idx], lc)
            s[idx] = sc
            # secant update of the slope while the steps are large (rounding-safe), else keep it
            dl = lc - prev_l[idx]
            with np.errstate(divide="ignore", invalid="ignore"):
                sec = (g - prev_g[idx]) / dl
            upd = (np.abs(dl) > 1e-2) & np.isfinite(sec) & (sec != 0)
            slope[idx] = np.where(upd, sec, slope[idx])
            prev_l[idx], prev_g[idx] = lc, g
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.clip(-g / slope[idx], -lim, lim)
            bad = ~np.isfinite(step)
            line[idx] = np.where(bad, lc, lc + step)
            last[idx] = np.abs(step)
            done = np.abs(step) < tol
            conv[idx[done]] = True
            active[idx[done | bad]] = False
        # accept the ones that only stalled at rounding level; the sample of the last evaluation
        # is exact to |step| * ds/dl (< 1e-9 px)
        conv |= active & (last < 1e-6)
        line = np.where(conv, line, np.nan)
        s = np.where(conv, s, np.nan)
        return s, line, conv

    def project(self, lon: Any, lat: Any, h: Any) -> tuple[np.ndarray, np.ndarray]:
        """Ground (lon, lat deg; h ellipsoidal m, or a height source) -> (sample, line) GDAL px.

        Output arrays have the broadcast shape of the inputs; NaN where the point is behind the
        camera or the iteration failed.
        """
        if isinstance(h, HeightSource):
            lon_a, lat_a = np.broadcast_arrays(np.asarray(lon, float), np.asarray(lat, float))
            h = h.heights(lon_a, lat_a)
            lon, lat = lon_a, lat_a
        lon_a, lat_a, h_a = np.broadcast_arrays(
            np.asarray(lon, float), np.asarray(lat, float), np.asarray(h, float)
        )
        shape = lon_a.shape
        s, l_, _ = self.project_ecef(_ecef(lon_a.ravel(), lat_a.ravel(), h_a.ravel()))
        return s.reshape(shape), l_.reshape(shape)

    # -- image -> ground ---------------------------------------------------------------------------
    def lines_of_sight(self, sample: Any, line: Any) -> tuple[np.ndarray, np.ndarray]:
        """(origin, direction): projection centres (n, 3) ECEF m and unit ECEF look directions."""
        s, l_ = np.broadcast_arrays(np.asarray(sample, float), np.asarray(line, float))
        s, l_ = s.ravel(), l_.ravel()
        uniq, inv = np.unique(l_, return_inverse=True)
        if uniq.size < 0.5 * l_.size:  # grids: one pose per distinct line
            c, r = self._pose(uniq)
            c, r = c[inv], r[inv]
        else:
            c, r = self._pose(l_)
        u = self.camera.look_vectors(s)
        d = np.einsum("nji,nj->ni", r, u)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return c, d

    def lines_of_sight_grid(
        self, samples: np.ndarray, lines: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Lines of sight of a (lines x samples) pixel grid, one pose per line.

        Returns origins (n_lines, 3) ECEF m and unit directions (n_lines, n_samples, 3).
        """
        samples = np.atleast_1d(np.asarray(samples, float)).ravel()
        lines = np.atleast_1d(np.asarray(lines, float)).ravel()
        c, r = self._pose(lines)
        u = self.camera.look_vectors(samples)  # (ns, 3)
        d = np.einsum("lji,sj->lsi", r, u)
        d /= np.linalg.norm(d, axis=2, keepdims=True)
        return c, d

    def localize_full(
        self, sample: Any, line: Any, h: Any, *, tol_m: float = 1e-6, max_iter: int = 50
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Image -> ground: (lon, lat, h, converged) arrays of the broadcast shape.

        ``h``: ellipsoidal height(s) in metres, or a height source (ray / surface intersection).
        """
        if isinstance(h, HeightSource):
            s, l_ = np.broadcast_arrays(np.asarray(sample, float), np.asarray(line, float))
            shape = s.shape
            out = [np.empty(s.size) for _ in range(3)]
            conv = np.zeros(s.size, bool)
            sr, lr = s.ravel(), l_.ravel()
            for i0 in range(0, s.size, _CHUNK):
                sl = slice(i0, i0 + _CHUNK)
                o, d = self.lines_of_sight(sr[sl], lr[sl])
                lo, la, hh, cv = intersect_surface(o, d, h, tol_m=tol_m, max_iter=max_iter)
                out[0][sl], out[1][sl], out[2][sl], conv[sl] = lo, la, hh, cv
            return (out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape),
                    conv.reshape(shape))
        s, l_, hh = np.broadcast_arrays(
            np.asarray(sample, float), np.asarray(line, float), np.asarray(h, float)
        )
        shape = s.shape
        o, d = self.lines_of_sight(s.ravel(), l_.ravel())
        _, p = ray_height_intersection(o, d, hh.ravel())
        lon, lat, hp = _geodetic(p)
        conv = np.isfinite(lon)
        return lon.reshape(shape), lat.reshape(shape), hp.reshape(shape), conv.reshape(shape)

    def localize(self, sample: Any, line: Any, h: Any) -> tuple[np.ndarray, np.ndarray]:
        """Image (sample, line; GDAL px) + height (m, or a height source) -> (lon, lat) degrees.

        NaN (with an :class:`EgsmWarning`) where the ray misses the surface or does not converge.
        """
        lon, lat, _, conv = self.localize_full(sample, line, h)
        inputs = np.isfinite(np.asarray(sample, float)) & np.isfinite(np.asarray(line, float))
        bad = int(np.count_nonzero(~conv & np.broadcast_to(inputs, conv.shape)))
        if bad:
            warnings.warn(
                f"{self.image_id}: {bad} of {conv.size} points did not intersect the surface.",
                EgsmWarning, stacklevel=2,
            )
        return lon, lat

    # -- summaries ---------------------------------------------------------------------------------
    def ground_sample_distance(self) -> float:
        """Ground sampling distance (m, at h = 0) along the CCD at the image centre, ignoring the
        CCD deformation (a segment joint may sit at the centre)."""
        line = np.full(2, 0.5 * self.height)
        c, r = self._pose(line)
        u = self.camera.nominal().look_vectors(np.array([-0.5, 0.5]) + self.camera.y0)
        d = np.einsum("nji,nj->ni", r, u)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        _, p = ray_height_intersection(c, d, np.zeros(2))
        return float(np.linalg.norm(p[1] - p[0]))

