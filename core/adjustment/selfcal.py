"""EGSM self-calibration block adjustment (seed Section V, eqs. (6)-(10)).

Unknowns (all scaled by their a priori sigma, so the pseudo-observations of the paper are
``z ~ N(0, 1)``):

- per image: position offsets ``dXs(l)`` (orbital frame x_o, y_o, z_o; Chebyshev in the EGSM's
  normalised line ``u``, order ``pos_order``; eq. (6), ``EgsmModel.position_correction``) and
  attitude deflections ``d(roll, pitch, yaw)(l)`` (Chebyshev order ``att_order``; eq. (7)'s
  ``D_ori``, ``EgsmModel.attitude_correction``); sigma 20 m and 0.01 deg by default;
- per sensor: piecewise quadratic additional parameters per CCD segment (eq. (8)), ``dx``
  (across the CCD) and ``dy`` (along it), coefficients in ``q = (s - mid) / half``; sigma 1 px;
- optionally per pass: platform jitter shared by the images of a pass (:mod:`.jitter`):
  sine/cosine coefficients of given frequencies on the three body axes, on the pass time axis.

Observation equations: the collinearity of the EGSM evaluated at the *measured* line (its pose
is the pose of the measured time, as in eq. (7)); the image-plane misclosure ``F = (x + x0 -
dx(s), y - (s - y0 + dy(s)))`` is turned into pixel residuals ``r = -M^-1 F`` with ``M = dF /
d(s, l)`` (so residuals, weights and sigma0 are in pixels of sample and line).

Coupling constraints (eq. (9)): along track an offset ``dXs`` and a pitch ``dphi`` move the
image alike (``a_x dX + a_phi dphi``, with ``k = a_phi / a_x`` ~ +-Hs); the pseudo-observation
``dX - k dphi ~ 0`` (sigma ``coupling_m``, per Chebyshev coefficient) removes the unobservable
combination ``dX = -k dphi`` and leaves the observable one free; likewise ``dYs`` / roll.
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.polynomial import chebyshev as C

from ..egsm.model import EgsmModel, PeriodicTerm
from ..sensor.camera import Camera, CCDSegment
from ..sensor.frames import angles_from_matrix, rotation_matrix
from .solver import ImageLin, inv2

#: Worker threads of :meth:`EgsmProblem.linearize` (per image; same result for any count).
LIN_THREADS = max(1, min(4, os.cpu_count() or 1))

#: Default a priori sigmas (paper Section V-D) and other defaults.
DEFAULT_SIGMAS = {
    "position_m": 20.0,
    "attitude_deg": 0.01,
    "ap_px": 1.0,
    "coupling_m": 2.0,
    "gcp_xy_m": 2.0,
    "gcp_h_m": 1.0,
    "dem_m": 5.0,
    "jitter_rad": 2e-5,
    "affine_shift_px": 100.0,
    "affine_linear_px": 10.0,
}


def _chebvander_deriv(u: np.ndarray, order: int) -> np.ndarray:
    """(n, order + 1) derivatives d T_k(u) / du of the Chebyshev polynomials."""
    out = np.zeros((u.size, order + 1))
    for k in range(1, order + 1):
        e = np.zeros(k + 1)
        e[k] = 1.0
        out[:, k] = C.chebval(u, C.chebder(e))
    return out


def _rows_times(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` for stacks (n, 2, 3) @ (n, 3, 3) (row-wise broadcasting, faster than einsum)."""
    out = np.empty((A.shape[0], 2, 3))
    for i in range(2):
        out[:, i, :] = (A[:, i, 0, None] * B[:, 0, :] + A[:, i, 1, None] * B[:, 1, :]
                        + A[:, i, 2, None] * B[:, 2, :])
    return out


def body_to_angles(model: EgsmModel, line: float) -> np.ndarray:
    """3x3 ``M``: EGSM angle increments of a small body-frame rotation ``w`` (R_s -> R_s (I +
    [w]x)) at ``line`` (rad / rad)."""
    a = model.attitude_angles(np.array([line]))[0]
    R = rotation_matrix(*a)[0]
    M = np.zeros((3, 3))
    h = 1e-7
    for k in range(3):
        w = np.zeros(3)
        w[k] = h
        Wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        Rp = R @ (np.eye(3) + Wx)
        u, _, vt = np.linalg.svd(Rp)
        ang = np.array([v[0] for v in angles_from_matrix((u @ vt)[None])])
        M[:, k] = (ang - a) / h
    return M


def resegment(camera: Camera, nodes: list[float]) -> Camera:
    """The camera with CCD segments at ``nodes`` (interior boundaries, px), each segment's
    quadratic fitted to the existing deformation over it (exact when the layout is kept)."""
    edges = [0.0] + sorted(float(n) for n in nodes) + [float(camera.width)]
    old = [(s.first, s.last) for s in camera.segments]
    new = list(zip(edges[:-1], edges[1:], strict=True))
    if [tuple(map(float, o)) for o in old] == new:
        return camera
    segs = []
    for a, b in new:
        s = np.linspace(a, np.nextafter(b, a), 64)
        dx, dy = camera.deformation(s)
        q = (s - 0.5 * (a + b)) / (0.5 * (b - a))
        V = np.vander(q, 3, increasing=True)
        cx = np.linalg.lstsq(V, dx, rcond=None)[0]
        cy = np.linalg.lstsq(V, dy, rcond=None)[0]
        segs.append(CCDSegment(a, b, tuple(cx.tolist()), tuple(cy.tolist())))
    return replace(camera, segments=tuple(segs))


@dataclass
class JitterSpec:
    """Pass-shared jitter: frequencies (Hz) per pass id (body-frame roll/pitch/yaw terms).

    ``dropped``: per pass id, the (frequency index, axis) terms held at zero (the axes a
    frequency does not act on, :func:`.jitter.select_axes`); the problem keeps their columns,
    the adjustment fixes them (:class:`FixedParameters`).
    """

    frequencies: dict[str, list[float]] = field(default_factory=dict)
    axes: tuple[int, ...] = (0, 1, 2)
    dropped: dict[str, set[tuple[int, int]]] = field(default_factory=dict)

    def without(self, terms: set[tuple[int, int]]) -> JitterSpec:
        """The same spec with ``terms`` (frequency index, axis) dropped in every pass."""
        return JitterSpec({g: list(f) for g, f in self.frequencies.items()}, self.axes,
                          {g: set(self.dropped.get(g, set())) | {
                              (j, a) for j, a in terms if j < len(f)}
                           for g, f in self.frequencies.items()})

    def term_index(self, j: int, sc: int, axis: int) -> int:
        """Offset of a coefficient (frequency ``j``, sine 0 / cosine 1, body ``axis``) in a
        pass's jitter block (the same layout for every pass)."""
        na = len(self.axes)
        return j * 2 * na + sc * na + self.axes.index(axis)


@dataclass
class _Img:
    model: EgsmModel
    obs: np.ndarray
    s: np.ndarray
    l: np.ndarray  # noqa: E741 - the line coordinate
    pos_order: int
    att_order: int
    sensor: int
    off_pos: int = 0
    off_att: int = 0
    gidx: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    pass_key: str | None = None
    M_body: np.ndarray | None = None
    cache: dict[str, Any] = field(default_factory=dict)


class EgsmProblem:
    """The EGSM self-calibration problem (see module docstring) for :func:`.solver.solve`."""

    def __init__(
        self,
        models: dict[str, EgsmModel],
        obs_image: np.ndarray,
        obs_sample: np.ndarray,
        obs_line: np.ndarray,
        sensors: dict[str, str],
        *,
        pos_order: dict[str, int],
        att_order: dict[str, int],
        ccd_nodes: dict[str, list[float]] | None = None,
        sigmas: dict[str, float] | None = None,
        jitter: JitterSpec | None = None,
        ap_order: int = 2,
    ) -> None:
        self._obs = (np.asarray(obs_image), np.asarray(obs_sample, float),
                     np.asarray(obs_line, float))
        # copies: the caller may change its dicts later (subset() must rebuild this layout)
        self._args = (dict(models), dict(sensors), dict(
            pos_order=dict(pos_order), att_order=dict(att_order),
            ccd_nodes=None if ccd_nodes is None else {k: list(v) for k, v in ccd_nodes.items()},
            sigmas=sigmas, jitter=jitter, ap_order=ap_order))
        self.sig = {**DEFAULT_SIGMAS, **(sigmas or {})}
        self.sp = float(self.sig["position_m"])
        self.sa = math.radians(float(self.sig["attitude_deg"]))
        self.sap = float(self.sig["ap_px"])
        self.sj = float(self.sig["jitter_rad"])
        self.ap_order = int(ap_order)
        self.image_ids = list(models)
        self.sensor_names = sorted(set(sensors[i] for i in self.image_ids))
        # CCD segment layout per sensor (first image's camera, or the given nodes)
        self.cameras: dict[str, Camera] = {}
        self.nodes: dict[str, list[float]] = {}
        for sname in self.sensor_names:
            first = next(models[i] for i in self.image_ids if sensors[i] == sname)
            cam = first.camera
            if ccd_nodes and sname in ccd_nodes:
                cam = resegment(cam, ccd_nodes[sname])
            self.cameras[sname] = cam
            self.nodes[sname] = [float(sg.first) for sg in cam.segments[1:]]
        self.sensors = dict(sensors)
        self.jitter = jitter or JitterSpec()
        n = 0
        self.imgs: dict[str, _Img] = {}
        for iid in self.image_ids:
            m = obs_image == iid
            im = _Img(models[iid], np.flatnonzero(m), obs_sample[m], obs_line[m],
                      int(pos_order[iid]), int(att_order[iid]),
                      self.sensor_names.index(sensors[iid]))
            im.off_pos = n
            n += 3 * (im.pos_order + 1)
            im.off_att = n
            n += 3 * (im.att_order + 1)
            self.imgs[iid] = im
        self.off_ap: dict[str, int] = {}
        for sname in self.sensor_names:
            self.off_ap[sname] = n
            n += len(self.cameras[sname].segments) * 2 * (self.ap_order + 1)
        self.n_base = n  # the pass-shared jitter block comes last (see with_jitter)
        self.sigma_ref = 1.0
        for im in self.imgs.values():
            self._precompute(im)
        self._layout_jitter()
        # eq. (9) rows for the reference points and weights they were made for; one dict shared
        # by the with_jitter() copies (their rows are the same)
        self._cons_cache: dict[str, Any] = {}

    def _layout_jitter(self) -> None:
        """Offsets, parameter count, per-image columns and caches of the jitter block."""
        n = self.n_base
        self.off_jit: dict[str, int] = {}
        for key, freqs in self.jitter.frequencies.items():
            self.off_jit[key] = n
            n += len(freqs) * 2 * len(self.jitter.axes)
        self.n_par = n
        self.prior_w = np.full(n, self.sigma_ref ** 2)  # z ~ N(0, 1) scaled pseudo-obs
        for im in self.imgs.values():
            pk = im.model.pass_id
            im.pass_key = pk if pk in self.off_jit else None
            if im.pass_key is not None and im.M_body is None:
                im.M_body = body_to_angles(im.model, im.model.line_center)
            sname = self.sensor_names[im.sensor]
            nap = self.ap_order + 1
            base = [np.arange(im.off_pos, im.off_pos + 3 * (im.pos_order + 1)),
                    np.arange(im.off_att, im.off_att + 3 * (im.att_order + 1))]
            jit = []
            c = im.cache
            if im.pass_key is not None:
                k0 = self.off_jit[im.pass_key]
                jit = [np.arange(k0, k0 + len(self.jitter.frequencies[im.pass_key]) * 2
                                 * len(self.jitter.axes))]
                om = 2.0 * math.pi * np.asarray(self.jitter.frequencies[im.pass_key])[None, :]
                w = om * c["t"][:, None]
                c["sc"] = np.stack([np.sin(w), np.cos(w)], axis=2)  # (n, n_f, 2)
                c["dsc"] = np.stack([np.cos(w), -np.sin(w)], axis=2) * (
                    om * im.model.dt)[:, :, None]
            a0 = self.off_ap[sname]
            im.gidx = np.concatenate(base + [np.arange(
                a0, a0 + len(self.cameras[sname].segments) * 2 * nap)] + jit)
            # observation groups: one per CCD segment (its own additional parameters)
            c["groups"] = [(rows, np.concatenate(base + [np.arange(
                a0 + g * 2 * nap, a0 + (g + 1) * 2 * nap)] + jit)) for rows, g in c["seg_rows"]]

    def with_jitter(self, jitter: JitterSpec | None) -> EgsmProblem:
        """The same problem with another pass-shared jitter spec, without recomputing the
        per-image geometry or the constraints (the jitter block is the last of the layout, so
        every other offset and the eq. (9) rows stay valid); bound like ``self``."""
        new = copy.copy(self)
        new.jitter = jitter or JitterSpec()
        models, sensors, kw = self._args
        new._args = (models, sensors, {**kw, "jitter": new.jitter})
        new.imgs = {}
        for iid, im in self.imgs.items():
            im2 = copy.copy(im)
            im2.cache = {k: v for k, v in im.cache.items() if k not in ("sc", "dsc")}
            new.imgs[iid] = im2
        new._layout_jitter()
        if hasattr(self, "_obs_point"):
            new.bind(self._obs_point)
        return new

    def set_weights(self, sigma_ref: float) -> None:
        """Weights of the pseudo-observations relative to image observations of sigma_ref px."""
        self.sigma_ref = float(sigma_ref)
        self.prior_w = np.full(self.n_par, self.sigma_ref ** 2)

    # -- geometry --------------------------------------------------------------------------------
    def _precompute(self, im: _Img) -> None:
        m = im.model
        cam = resegment(m.camera, self.nodes[self.sensor_names[im.sensor]])
        im.cache["camera"] = cam
        c = im.cache
        # rows sorted by CCD segment: every segment group is a contiguous slice (views)
        order = np.argsort(cam.segment_index(im.s), kind="stable")
        im.obs, im.s, im.l = im.obs[order], im.s[order], im.l[order]
        # acquisition line of each observation (per-detector line delay of the EGSM)
        delay = m.line_delay_px(im.s) if getattr(m, "line_delay", ()) else np.zeros(im.s.size)
        c["ddelay"] = (m.line_delay_px(im.s + 0.5) - m.line_delay_px(im.s - 0.5)
                       if getattr(m, "line_delay", ()) else np.zeros(im.s.size))
        lines = im.l + delay
        u = m.normalised_line(lines)
        c["P"] = C.chebval(u, m.orbit).T
        c["Ro"] = m.orbital_rotation(lines)
        c["a"] = m.attitude_angles(lines)
        c["pc"] = C.chebval(u, m.position_correction).T
        c["Tp"] = C.chebvander(u, im.pos_order)
        c["Ta"] = C.chebvander(u, im.att_order)
        # line derivatives (per line) of the fixed parts (central differences of +-0.5 line)
        # and of the Chebyshev bases (analytic)
        lp, lm = lines + 0.5, lines - 0.5
        c["dP"] = m.orbit_position(lp) - m.orbit_position(lm)
        c["dRo"] = m.orbital_rotation(lp) - m.orbital_rotation(lm)
        c["da"] = m.attitude_angles(lp) - m.attitude_angles(lm)
        c["dpc"] = m.position_offset(lp) - m.position_offset(lm)
        c["dTp"] = _chebvander_deriv(u, im.pos_order) / m.line_half
        c["dTa"] = _chebvander_deriv(u, im.att_order) / m.line_half
        if m.has_time:
            c["t"] = m.line_time(lines)
        seg = cam.segment_index(im.s)
        mids = np.array([sg.mid for sg in cam.segments])
        halfs = np.array([sg.half for sg in cam.segments])
        q = (im.s - mids[seg]) / halfs[seg]
        dx0, dy0 = cam.deformation(im.s)
        # derivative of the base deformation along s (for M = dF/ds)
        ex, ey = cam.deformation(im.s + 0.5)
        fx, fy = cam.deformation(im.s - 0.5)
        nap = self.ap_order + 1
        V = np.vander(q, nap, increasing=True)
        dV = np.zeros_like(V)
        for k in range(1, nap):
            dV[:, k] = k * q ** (k - 1) / halfs[seg]
        nseg = len(cam.segments)
        bounds = np.searchsorted(seg, np.arange(nseg + 1))
        seg_rows = [(slice(int(bounds[g]), int(bounds[g + 1])), g) for g in range(nseg)
                    if bounds[g + 1] > bounds[g]]
        c.update(seg=seg, q=q, dx0=dx0, dy0=dy0, ddx0=ex - fx, ddy0=ey - fy, V=V, dV=dV,
                 halfs=halfs[seg], nseg=nseg, cam=cam, seg_rows=seg_rows)

    def _jitter_coef(self, im: _Img, z: np.ndarray) -> np.ndarray:
        """(n_f, 2, n_axes) sine/cosine coefficients (rad) of the pass of ``im``."""
        freqs = self.jitter.frequencies[im.pass_key]  # type: ignore[index]
        na = len(self.jitter.axes)
        k0 = self.off_jit[im.pass_key]  # type: ignore[index]
        return (z[k0: k0 + len(freqs) * 2 * na] * self.sj).reshape(len(freqs), 2, na)

    def _angles(self, im: _Img, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """EGSM angles (n, 3) rad at the observation lines and their line derivative (rad per
        line): base, corrections and pass-shared jitter (mapped by ``M_body``)."""
        c = im.cache
        sa_ = z[im.off_att: im.off_att + 3 * (im.att_order + 1)].reshape(-1, 3) * self.sa
        a = c["a"] + c["Ta"] @ sa_
        da = c["da"] + c["dTa"] @ sa_
        if im.pass_key is not None:
            cj = self._jitter_coef(im, z)
            ax = list(self.jitter.axes)
            wb = np.zeros((a.shape[0], 3))
            wb[:, ax] = np.einsum("nfk,fka->na", c["sc"], cj)
            a = a + wb @ im.M_body.T  # type: ignore[union-attr]
            wb[:, ax] = np.einsum("nfk,fka->na", c["dsc"], cj)
            da = da + wb @ im.M_body.T  # type: ignore[union-attr]
        return a, da

    def _camera_point(self, im: _Img, z: np.ndarray, X: np.ndarray):
        """Rs, Ro (n, 3, 3), angles a (n, 3), pc = Rs Ro (X - Xs) (n, 3), its line derivative
        dpc (n, 3) and the attitude derivatives n_k x pc (n, 3 angles, 3)."""
        c = im.cache
        sp_ = z[im.off_pos: im.off_pos + 3 * (im.pos_order + 1)].reshape(-1, 3) * self.sp
        dpos = c["pc"] + c["Tp"] @ sp_
        ddpos = c["dpc"] + c["dTp"] @ sp_
        a, da = self._angles(im, z)
        Ro, dRo = c["Ro"], c["dRo"]
        Rs = rotation_matrix(a[:, 0], a[:, 1], a[:, 2])
        d = X - c["P"] - np.einsum("nji,nj->ni", Ro, dpos)
        dXs = c["dP"] + np.einsum("nji,nj->ni", dRo, dpos) + np.einsum("nji,nj->ni", Ro, ddpos)
        qv = np.einsum("nij,nj->ni", Ro, d)
        dqv = np.einsum("nij,nj->ni", dRo, d) - np.einsum("nij,nj->ni", Ro, dXs)
        pc = np.einsum("nij,nj->ni", Rs, qv)
        # attitude: d pc / d a_k = n_k x pc with the sensor-frame axes n_k of Rx Ry Rz
        n = a.shape[0]
        cr, sr = np.cos(a[:, 0]), np.sin(a[:, 0])
        cp, sp = np.cos(a[:, 1]), np.sin(a[:, 1])
        # n_0 = (1, 0, 0), n_1 = (0, cr, sr), n_2 = (sp, -sr cp, cr cp); cross = n_k x pc,
        # written out (np.cross is slow on stacks of small vectors)
        px, py, pz = pc[:, 0], pc[:, 1], pc[:, 2]
        n2x, n2y, n2z = sp, -sr * cp, cr * cp
        cross = np.empty((n, 3, 3))  # (n, 3 angles, 3)
        cross[:, 0, 0] = 0.0
        cross[:, 0, 1] = -pz
        cross[:, 0, 2] = py
        cross[:, 1, 0] = cr * pz - sr * py
        cross[:, 1, 1] = sr * px
        cross[:, 1, 2] = -cr * px
        cross[:, 2, 0] = n2y * pz - n2z * py
        cross[:, 2, 1] = n2z * px - n2x * pz
        cross[:, 2, 2] = n2x * py - n2y * px
        dpc = np.einsum("nk,nkj->nj", da, cross) + np.einsum("nij,nj->ni", Rs, dqv)
        return Rs, Ro, pc, dpc, cross

    def _image_core(self, im: _Img, z: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, ...]:
        """The part of :meth:`_image_lin` shared with :meth:`_geometry_jacobians`: residuals
        ``r`` (n, 2) px, point Jacobians ``Jx`` (n, 2, 3), d r / d position offset ``A`` (n,
        2, 3 orbital m), ``Dm = M^-1 d(x, y)/d pc`` (n, 2, 3), ``M^-1`` (n, 2, 2) and the
        attitude derivatives ``cross`` (n, 3 angles, 3) of one image's observations."""
        c = im.cache
        cam = c["cam"]
        f = cam.focal_length
        x0, y0 = cam.principal_point
        sname = self.sensor_names[im.sensor]
        nap = self.ap_order + 1
        ap = (z[self.off_ap[sname]: self.off_ap[sname] + c["nseg"] * 2 * nap] * self.sap
              ).reshape(c["nseg"], 2, nap)
        aps = ap[c["seg"]]  # (n, 2, nap)
        dx = c["dx0"] + np.einsum("nk,nk->n", c["V"], aps[:, 0])
        dy = c["dy0"] + np.einsum("nk,nk->n", c["V"], aps[:, 1])
        ddx = c["ddx0"] + np.einsum("nk,nk->n", c["dV"], aps[:, 0])
        ddy = c["ddy0"] + np.einsum("nk,nk->n", c["dV"], aps[:, 1])
        Rs, Ro, pc, dpc, cross = self._camera_point(im, z, X)
        iz = 1.0 / pc[:, 2]
        xi, yi = -f * pc[:, 0] * iz, -f * pc[:, 1] * iz
        F = np.stack([xi + x0 - dx, yi - (im.s - y0 + dy)], axis=1)
        n = im.s.size
        # M = dF / d(s, l): analytic (along s: the CCD model; along l: the pose motion)
        Mm = np.empty((n, 2, 2))
        Mm[:, 0, 0] = -ddx
        Mm[:, 1, 0] = -1.0 - ddy
        Mm[:, 0, 1] = -f * (dpc[:, 0] - pc[:, 0] * iz * dpc[:, 2]) * iz
        Mm[:, 1, 1] = -f * (dpc[:, 1] - pc[:, 1] * iz * dpc[:, 2]) * iz
        if np.any(c["ddelay"]):  # the pose moves with s too: d(l + delta(s))/ds = delta'(s)
            Mm[:, :, 0] += c["ddelay"][:, None] * Mm[:, :, 1]
        Minv = inv2(Mm)
        r = -np.einsum("nij,nj->ni", Minv, F)
        # d(x, y)/d pc and Dm = M^-1 D
        D0 = np.stack([-f * iz, np.zeros(n), f * pc[:, 0] * iz * iz], axis=1)
        D1 = np.stack([np.zeros(n), -f * iz, f * pc[:, 1] * iz * iz], axis=1)
        Dm = Minv[:, :, 0, None] * D0[:, None, :] + Minv[:, :, 1, None] * D1[:, None, :]
        A = _rows_times(Dm, Rs)  # d r / d(position offset, orbital m)
        Jx = -_rows_times(A, Ro)
        return r, Jx, A, Dm, Minv, cross

    def _image_lin(self, im: _Img, z: np.ndarray, X: np.ndarray, jac: bool = True
                   ) -> list[ImageLin]:
        """Residuals (px) and analytic Jacobians of one image's observations, one
        :class:`ImageLin` per CCD segment (the local parameters of a segment: the image's
        position/attitude coefficients, the segment's additional parameters, the pass jitter).

        ``jac=False``: residuals and point Jacobians only (``J`` is None).
        """
        c = im.cache
        r, Jx, A, Dm, Minv, cross = self._image_core(im, z, X)
        if not jac:
            return [ImageLin(im.obs[rows], r[rows], None, Jx[rows], gidx)
                    for rows, gidx in c["groups"]]
        n = im.s.size
        nap = self.ap_order + 1
        Jang = -np.matmul(Dm, cross.transpose(0, 2, 1))  # (n, 2, 3 angles) px / rad
        npos, natt = 3 * (im.pos_order + 1), 3 * (im.att_order + 1)
        n_j = 0
        if im.pass_key is not None:
            n_j = len(self.jitter.frequencies[im.pass_key]) * 2 * len(self.jitter.axes)
        nl = npos + natt + 2 * nap + n_j
        # the bases at the *predicted* image position (l + r_l, s + r_s): r = -M^-1 F with M
        # depending on the parameters through the attitude/position rates and the AP slope;
        # d r / d z = -M^-1 (dF/dz + dM/dz r) = the F-Jacobian with the bases moved by r
        rl, rs = r[:, 1, None], r[:, 0, None]
        Tp = c["Tp"] + c["dTp"] * rl
        Ta = c["Ta"] + c["dTa"] * rl
        Vs = c["V"] + c["dV"] * rs
        J = np.empty((n, 2, nl))
        # the blocks are written in place (views of J; no temporaries of the block size)
        np.multiply(Tp[:, None, :, None], (A * self.sp)[:, :, None, :],
                    out=J[:, :, :npos].reshape(n, 2, im.pos_order + 1, 3))
        np.multiply(Ta[:, None, :, None], (Jang * self.sa)[:, :, None, :],
                    out=J[:, :, npos:npos + natt].reshape(n, 2, im.att_order + 1, 3))
        k0 = npos + natt
        # AP of the observation's segment: F_x has -dx, F_y has -dy, r = -M^-1 F
        Ms = Minv * self.sap
        np.multiply(Ms[:, :, 0, None], Vs[:, None, :], out=J[:, :, k0:k0 + nap])
        np.multiply(Ms[:, :, 1, None], Vs[:, None, :], out=J[:, :, k0 + nap:k0 + 2 * nap])
        if n_j:
            Jb = (Jang.reshape(-1, 3) @ im.M_body).reshape(n, 2, 3)[:, :, list(self.jitter.axes)]
            sc = c["sc"] + c["dsc"] * rl[:, :, None]  # (n, n_f, 2)
            J[:, :, k0 + 2 * nap:] = (sc[:, None, :, :, None] * Jb[:, :, None, None, :]
                                      ).reshape(n, 2, n_j) * self.sj
        return [ImageLin(im.obs[rows], r[rows], J[rows], Jx[rows], gidx)
                for rows, gidx in c["groups"]]

    def _geometry_jacobians(self, im: _Img, z: np.ndarray, X: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray]:
        """Mean d r / d position offset (2, 3) px/m and d r / d angle (2, 3) px/rad of an image
        (order-0 columns, unscaled) at its observations."""
        # the order-0 Chebyshev basis is 1 (line derivative 0): these columns of J are A and
        # Jang themselves, no need to assemble the whole Jacobian
        _, _, A, Dm, _, cross = self._image_core(im, z, X)
        Jang = -np.matmul(Dm, cross.transpose(0, 2, 1))
        return A.mean(axis=0), Jang.mean(axis=0)

    def linearize(self, z: np.ndarray, X: np.ndarray, jac: bool = True) -> list[ImageLin]:
        """Per-segment residuals and Jacobians at parameters ``z`` and ECEF points ``X`` (one
        row per point; bound by :meth:`bind`)."""
        raise NotImplementedError  # bound by bind() (needs the point index)

    def bind(self, obs_point: np.ndarray) -> None:
        """Attach the point index of every observation row (for :meth:`linearize`)."""
        self._obs_point = obs_point

        def lin(z: np.ndarray, X: np.ndarray, jac: bool = True) -> list[ImageLin]:
            ims = [im for im in self.imgs.values() if im.obs.size]

            def one(im: _Img) -> list[ImageLin]:
                return self._image_lin(im, z, X[obs_point[im.obs]], jac)

            # images in worker threads (numpy releases the GIL), results in image order
            n_work = LIN_THREADS if len(ims) > 1 and obs_point.size >= 20000 else 1
            if n_work > 1:
                from concurrent.futures import ThreadPoolExecutor

                with ThreadPoolExecutor(n_work) as ex:
                    parts = list(ex.map(one, ims))
            else:
                parts = [one(im) for im in ims]
            return [li for part in parts for li in part]

        self.linearize = lin  # type: ignore[method-assign]

    def transfer(self, z_other: np.ndarray, other: EgsmProblem) -> np.ndarray:
        """``z`` of this problem from the solution ``z_other`` of ``other`` (same images and
        sensors; orders, segments or jitter terms may differ): common coefficients copied,
        new ones 0 (warm start of a re-run)."""
        z = np.zeros(self.n_par)
        for iid, im in self.imgs.items():
            jm = other.imgs.get(iid)
            if jm is None:
                continue
            k = 3 * (min(im.pos_order, jm.pos_order) + 1)
            z[im.off_pos:im.off_pos + k] = z_other[jm.off_pos:jm.off_pos + k] * (
                other.sp / self.sp)
            k = 3 * (min(im.att_order, jm.att_order) + 1)
            z[im.off_att:im.off_att + k] = z_other[jm.off_att:jm.off_att + k] * (
                other.sa / self.sa)
        nap = self.ap_order + 1
        for sname in self.sensor_names:
            a, b = self.cameras[sname], other.cameras.get(sname)
            if b is None or other.ap_order != self.ap_order or [
                    (sg.first, sg.last) for sg in a.segments] != [
                    (sg.first, sg.last) for sg in b.segments]:
                continue
            n_ap = len(a.segments) * 2 * nap
            z[self.off_ap[sname]:self.off_ap[sname] + n_ap] = z_other[
                other.off_ap[sname]:other.off_ap[sname] + n_ap] * (other.sap / self.sap)
        na = len(self.jitter.axes)
        for g, freqs in self.jitter.frequencies.items():
            of = other.jitter.frequencies.get(g, [])
            if other.jitter.axes != self.jitter.axes:
                continue
            for j, f in enumerate(freqs):
                if f in of:
                    jo = of.index(f)
                    z[self.off_jit[g] + j * 2 * na:self.off_jit[g] + (j + 1) * 2 * na] = \
                        z_other[other.off_jit[g] + jo * 2 * na:
                                other.off_jit[g] + (jo + 1) * 2 * na] * (other.sj / self.sj)
        return z

    def own_parameters(self, free: np.ndarray | None = None) -> np.ndarray:
        """Number of parameters owned by each image (position + attitude), in image order;
        with ``free`` (n_par bool, :class:`FixedParameters`) only the free ones."""
        spans = [(im.off_pos, im.off_att + 3 * (im.att_order + 1)) for im in self.imgs.values()]
        if free is None:
            return np.array([b - a for a, b in spans], float)
        return np.array([np.count_nonzero(free[a:b]) for a, b in spans], float)

    def subset(self, rows: np.ndarray) -> _Subset:
        """The same problem (same parameter layout) on the observation rows ``rows`` only;
        its ``linearize`` returns global row indices (needs :meth:`bind` first)."""
        models, sensors, kw = self._args
        rows = np.asarray(rows, int)
        o_img, o_s, o_l = self._obs
        obs_image, s, l_ = o_img[rows], o_s[rows], o_l[rows]
        sub = EgsmProblem(models, obs_image, s, l_, sensors, **kw)
        sub.bind(self._obs_point[rows])
        sub.set_weights(self.sigma_ref)
        if sub.n_par != self.n_par:  # pragma: no cover - same arguments, same layout
            raise RuntimeError("EgsmProblem.subset: parameter layout changed")
        return _Subset(sub, rows)

    # -- constraints (eq. (9)) ---------------------------------------------------------------------
    def constraints(self) -> list[tuple[np.ndarray, np.ndarray, float]]:
        """Coupling pseudo-observations of eq. (9), per Chebyshev order up to min(orders).

        Along track an offset ``dXs`` (x_o) and a pitch ``dphi`` shift the image alike: image
        effect ``a_x dXs + a_phi dphi`` with ``a_x`` px/m and ``a_phi`` px/rad (mean analytic
        Jacobians at the reference points). ``k = a_x . a_phi / |a_x|^2`` (m/rad) is the
        position offset with the image effect of a unit pitch; the pseudo-observation
        ``dXs - k dphi ~ 0`` (sigma ``coupling_m``) leaves the image-equivalent combination
        ``dXs = k dphi`` free and removes the image-neutral one ``dXs = -k dphi`` (the
        correlation the paper's eq. (9) breaks). With this module's angle conventions
        (:mod:`egsm.core.sensor.frames`: positive pitch looks forward, positive roll to the right
        of the track) ``k ~ +Hs / cos^2(view)`` for pitch and ``k ~ -Hs`` for roll, i.e. the
        paper's ``dXs + Hs dphi``, ``dYs - Hs domega`` with the opposite angle signs; the
        coefficients are taken from the Jacobians so that any view geometry gets the right
        ratio.
        """
        X = getattr(self, "_Xref", None)
        cc = self._cons_cache
        if cc and cc["X"] is X and cc["sigma_ref"] == self.sigma_ref:
            self.coupling_k = cc["k"]
            return cc["cons"]
        cons = []
        wc = (self.sigma_ref / float(self.sig["coupling_m"])) ** 2
        self.coupling_k: dict[str, tuple[float, float]] = {}
        for iid, im in self.imgs.items():
            if X is None or im.obs.size == 0:
                continue
            a_pos, a_ang = self._geometry_jacobians(im, np.zeros(self.n_par),
                                                    X[self._obs_point[im.obs]])
            ks = []
            for (pc, ac) in ((0, 1), (1, 0)):  # (x_o, pitch), (y_o, roll)
                a_x, a_f = a_pos[:, pc], a_ang[:, ac]
                kk = float(a_x @ a_f) / max(float(a_x @ a_x), 1e-30)  # m per rad
                ks.append(kk)
                for order in range(min(im.pos_order, im.att_order) + 1):
                    ip = im.off_pos + 3 * order + pc
                    ia = im.off_att + 3 * order + ac
                    # dX - k dphi, in metres of the scaled unknowns
                    cons.append((np.array([ip, ia]), np.array([self.sp, -kk * self.sa]), wc))
            self.coupling_k[iid] = (ks[0], ks[1])
        cc.update(X=X, sigma_ref=self.sigma_ref, cons=cons, k=self.coupling_k)
        return cons

    def set_reference_points(self, X: np.ndarray) -> None:
        """Points used to evaluate the coupling coefficients of eq. (9)."""
        self._Xref = X

    # -- results -----------------------------------------------------------------------------------
    def adjusted_models(self, z: np.ndarray) -> dict[str, EgsmModel]:
        """The adjusted EgsmModel of every image (corrections folded into its fields)."""
        out = {}
        nap = self.ap_order + 1
        cams = {}
        for sname in self.sensor_names:
            cam = self.cameras[sname]
            ap = (z[self.off_ap[sname]: self.off_ap[sname] + len(cam.segments) * 2 * nap]
                  * self.sap).reshape(len(cam.segments), 2, nap)
            segs = []
            for k, sg in enumerate(cam.segments):
                dx = np.zeros(3)
                dy = np.zeros(3)
                dx[:nap] += ap[k, 0]
                dy[:nap] += ap[k, 1]
                segs.append(CCDSegment(sg.first, sg.last, tuple(dx.tolist()),
                                       tuple(dy.tolist())))
            cams[sname] = replace(cam, segments=tuple(segs))  # AP only (added to each image's)
        for iid, im in self.imgs.items():
            m = im.model
            base_cam = im.cache["camera"]
            sname = self.sensor_names[im.sensor]
            apc = cams[sname].segments
            segs = []
            for sg, sa in zip(base_cam.segments, apc, strict=True):
                segs.append(CCDSegment(sg.first, sg.last,
                                       tuple((np.add(sg.dx, sa.dx)).tolist()),
                                       tuple((np.add(sg.dy, sa.dy)).tolist())))
            cam_i = replace(base_cam, segments=tuple(segs))
            sp_ = z[im.off_pos: im.off_pos + 3 * (im.pos_order + 1)].reshape(-1, 3) * self.sp
            sa_ = z[im.off_att: im.off_att + 3 * (im.att_order + 1)].reshape(-1, 3) * self.sa
            pc = _add_cheb(m.position_correction, sp_)
            ac = _add_cheb(m.attitude_correction, sa_)
            periodic = list(m.periodic)
            if im.pass_key is not None:
                freqs = self.jitter.frequencies[im.pass_key]
                na = len(self.jitter.axes)
                k0 = self.off_jit[im.pass_key]
                cj = (z[k0: k0 + len(freqs) * 2 * na] * self.sj).reshape(len(freqs), 2, na)
                for j, f in enumerate(freqs):
                    wb_s = np.zeros(3)
                    wb_c = np.zeros(3)
                    for k, ax in enumerate(self.jitter.axes):
                        wb_s[ax] = cj[j, 0, k]
                        wb_c[ax] = cj[j, 1, k]
                    es, ec = im.M_body @ wb_s, im.M_body @ wb_c
                    for ax in range(3):
                        if es[ax] or ec[ax]:
                            periodic.append(PeriodicTerm(ax, float(f), float(es[ax]),
                                                         float(ec[ax])))
            meta = dict(m.meta)
            meta["adjustment"] = {"model": "egsm-selfcal", "position_order": im.pos_order,
                                  "attitude_order": im.att_order,
                                  "pass_shared_jitter": im.pass_key is not None}
            out[iid] = m.with_corrections(position_correction=pc, attitude_correction=ac,
                                          camera=cam_i, periodic=tuple(periodic),
                                          meta=meta)
        return out


class _Subset:
    """A problem restricted to some observation rows (global row indices in its output)."""

    def __init__(self, prob: Any, rows: np.ndarray) -> None:
        self.prob, self.rows = prob, rows
        self.n_par = prob.n_par

    def linearize(self, z: np.ndarray, X: np.ndarray, jac: bool = True) -> list[ImageLin]:
        out = self.prob.linearize(z, X, jac)
        return [replace(li, obs=self.rows[li.obs]) for li in out]


def _add_cheb(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    n = max(a.shape[0], b.shape[0])
    out = np.zeros((n, 3))
    out[:a.shape[0]] += a
    out[:b.shape[0]] += b
    return out


class FixedParameters:
    """A problem with some of its parameters held at zero, for :func:`.solver.solve`.

    The solver sees only the free parameters (``n_par`` = their count; columns of fixed ones
    are dropped from every :class:`.solver.ImageLin` and constraint), so a fixed parameter
    costs nothing and does not enter the normal equations: holding it by a huge prior weight
    instead leaves an ill-conditioned system that Gauss-Newton creeps through. Used for the
    per-axis attitude orders (coefficients above an axis's own order are fixed).
    :meth:`expand` maps a free vector back to the full layout of ``problem``.
    """

    def __init__(self, problem: Any, free: np.ndarray) -> None:
        self.problem = problem
        self.free = np.asarray(free, bool)
        self.index = np.full(self.free.size, -1)
        self.index[self.free] = np.arange(int(self.free.sum()))
        self.n_par = int(self.free.sum())
        self.prior_w = np.asarray(problem.prior_w)[self.free]

    def expand(self, z: np.ndarray) -> np.ndarray:
        out = np.zeros(self.free.size)
        out[self.free] = z
        return out

    def reduce(self, z: np.ndarray) -> np.ndarray:
        return np.asarray(z)[self.free]

    def linearize(self, z: np.ndarray, X: np.ndarray, jac: bool = True) -> list[ImageLin]:
        out = []
        for li in self.problem.linearize(self.expand(z), X, jac):
            keep = self.free[li.gidx]
            out.append(replace(li, J=None if li.J is None else li.J[:, :, keep],
                               gidx=self.index[li.gidx[keep]]))
        return out

    def constraints(self) -> list[tuple[np.ndarray, np.ndarray, float]]:
        out = []
        for idx, coef, w in self.problem.constraints():
            keep = self.free[idx]
            if np.any(keep):
                out.append((self.index[idx[keep]], coef[keep], w))
        return out
