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

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.polynomial import chebyshev as C

from ..egsm.model import EgsmModel, PeriodicTerm
from ..sensor.camera import Camera, CCDSegment
from ..sensor.frames import angles_from_matrix, rotation_matrix
from .solver import ImageLin, inv2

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


def _dR(a: np.ndarray, h: float = 1e-6) -> list[np.ndarray]:
    """d rotation_matrix / d (roll, pitch, yaw) at angles a (n, 3): three (n, 3, 3)."""
    out = []
    for m in range(3):
        e = np.zeros(3)
        e[m] = h
        rp = rotation_matrix(*(a + e).T)
        rm = rotation_matrix(*(a - e).T)
        out.append((rp - rm) / (2 * h))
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
    """Pass-shared jitter: frequencies (Hz) per pass id (body-frame roll/pitch/yaw terms)."""

    frequencies: dict[str, list[float]] = field(default_factory=dict)
    axes: tuple[int, ...] = (0, 1, 2)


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
        self.off_jit: dict[str, int] = {}
        for key, freqs in self.jitter.frequencies.items():
            self.off_jit[key] = n
            n += len(freqs) * 2 * len(self.jitter.axes)
        for im in self.imgs.values():
            pk = im.model.pass_id
            if pk in self.off_jit:
                im.pass_key = pk
                im.M_body = body_to_angles(im.model, im.model.line_center)
        self.n_par = n
        self.prior_w = np.ones(n)  # z ~ N(0, 1) scaled pseudo-observations
        self.sigma_ref = 1.0
        for im in self.imgs.values():
            sname = self.sensor_names[im.sensor]
            cols = [np.arange(im.off_pos, im.off_pos + 3 * (im.pos_order + 1)),
                    np.arange(im.off_att, im.off_att + 3 * (im.att_order + 1)),
                    np.arange(self.off_ap[sname], self.off_ap[sname] + len(
                        self.cameras[sname].segments) * 2 * (self.ap_order + 1))]
            if im.pass_key is not None:
                k0 = self.off_jit[im.pass_key]
                nj = len(self.jitter.frequencies[im.pass_key]) * 2 * len(self.jitter.axes)
                cols.append(np.arange(k0, k0 + nj))
            im.gidx = np.concatenate(cols)
            self._precompute(im)
        self._cons: list[tuple[np.ndarray, np.ndarray, float]] | None = None

    def set_weights(self, sigma_ref: float) -> None:
        """Weights of the pseudo-observations relative to image observations of sigma_ref px."""
        self.sigma_ref = float(sigma_ref)
        self.prior_w = np.full(self.n_par, self.sigma_ref ** 2)
        self._cons = None

    # -- geometry --------------------------------------------------------------------------------
    def _precompute(self, im: _Img) -> None:
        m = im.model
        cam = resegment(m.camera, self.nodes[self.sensor_names[im.sensor]])
        im.cache["camera"] = cam
        for tag, lines in (("0", im.l), ("1", im.l + 1.0)):
            u = m.normalised_line(lines)
            c = im.cache
            c["P" + tag] = C.chebval(u, m.orbit).T
            c["Ro" + tag] = m.orbital_rotation(lines)
            c["a" + tag] = m.attitude_angles(lines)
            c["pc" + tag] = C.chebval(u, m.position_correction).T
            c["Tp" + tag] = C.chebvander(u, im.pos_order)
            c["Ta" + tag] = C.chebvander(u, im.att_order)
            if im.pass_key is not None:
                c["t" + tag] = m.line_time(lines)
        seg = cam.segment_index(im.s)
        mids = np.array([sg.mid for sg in cam.segments])
        halfs = np.array([sg.half for sg in cam.segments])
        q = (im.s - mids[seg]) / halfs[seg]
        dx0, dy0 = cam.deformation(im.s)
        # derivative of the base deformation along s (for M = dF/ds)
        ex, ey = cam.deformation(im.s + 0.5)
        fx, fy = cam.deformation(im.s - 0.5)
        im.cache.update(seg=seg, q=q, dx0=dx0, dy0=dy0, ddx0=ex - fx, ddy0=ey - fy,
                        halfs=halfs[seg], nseg=len(cam.segments), cam=cam)

    def _angles_jitter(self, im: _Img, z: np.ndarray, tag: str) -> np.ndarray:
        if im.pass_key is None:
            return 0.0  # type: ignore[return-value]
        freqs = self.jitter.frequencies[im.pass_key]
        na = len(self.jitter.axes)
        c = (z[self.off_jit[im.pass_key]: self.off_jit[im.pass_key] + len(freqs) * 2 * na]
             * self.sj).reshape(len(freqs), 2, na)
        t = im.cache["t" + tag]
        wb = np.zeros((t.size, 3))
        for j, f in enumerate(freqs):
            sn, cs = np.sin(2 * math.pi * f * t), np.cos(2 * math.pi * f * t)
            for k, ax in enumerate(self.jitter.axes):
                wb[:, ax] += c[j, 0, k] * sn + c[j, 1, k] * cs
        return wb @ im.M_body.T  # type: ignore[union-attr]

    def _misclosure(self, im: _Img, z: np.ndarray, X: np.ndarray, tag: str, full: bool):
        """F (n, 2) and, when ``full``, its derivatives (D R_s R_o, pos, att Jacobians)."""
        c = im.cache
        m = im.model
        sp_ = z[im.off_pos: im.off_pos + 3 * (im.pos_order + 1)].reshape(-1, 3) * self.sp
        sa_ = z[im.off_att: im.off_att + 3 * (im.att_order + 1)].reshape(-1, 3) * self.sa
        dpos = c["pc" + tag] + c["Tp" + tag] @ sp_
        a = c["a" + tag] + c["Ta" + tag] @ sa_ + self._angles_jitter(im, z, tag)
        Ro = c["Ro" + tag]
        Rs = rotation_matrix(a[:, 0], a[:, 1], a[:, 2])
        Xs = c["P" + tag] + np.einsum("nji,nj->ni", Ro, dpos)
        qv = np.einsum("nij,nj->ni", Ro, X - Xs)
        pc = np.einsum("nij,nj->ni", Rs, qv)
        f = m.camera.focal_length
        x0, y0 = m.camera.principal_point
        xi = -f * pc[:, 0] / pc[:, 2]
        yi = -f * pc[:, 1] / pc[:, 2]
        sname = self.sensor_names[im.sensor]
        nap = self.ap_order + 1
        ap = (z[self.off_ap[sname]: self.off_ap[sname] + c["nseg"] * 2 * nap] * self.sap
              ).reshape(c["nseg"], 2, nap)
        V = np.vander(c["q"], nap, increasing=True)
        dx = c["dx0"] + np.einsum("nk,nk->n", V, ap[c["seg"], 0])
        dy = c["dy0"] + np.einsum("nk,nk->n", V, ap[c["seg"], 1])
        F = np.stack([xi + x0 - dx, yi - (im.s - y0 + dy)], axis=1)
        if not full:
            return F, None
        D = np.zeros((im.s.size, 2, 3))
        D[:, 0, 0] = -f / pc[:, 2]
        D[:, 0, 2] = f * pc[:, 0] / pc[:, 2] ** 2
        D[:, 1, 1] = -f / pc[:, 2]
        D[:, 1, 2] = f * pc[:, 1] / pc[:, 2] ** 2
        DRs = D @ Rs
        Jx = DRs @ Ro
        Jpos = -DRs  # per unit orbital offset (m)
        dRs = _dR(a)
        Jang = np.stack([(D @ (dR @ qv[:, :, None]))[:, :, 0] for dR in dRs], axis=2)
        # derivative of dx, dy along s (AP + base), px per px
        dq = 1.0 / c["halfs"]
        dV = np.zeros_like(V)
        for k in range(1, nap):
            dV[:, k] = k * c["q"] ** (k - 1) * dq
        ddx = c["ddx0"] + np.einsum("nk,nk->n", dV, ap[c["seg"], 0])
        ddy = c["ddy0"] + np.einsum("nk,nk->n", dV, ap[c["seg"], 1])
        return F, {"Jx": Jx, "Jpos": Jpos, "Jang": Jang, "V": V, "ddx": ddx, "ddy": ddy,
                   "Rs": Rs}

    def _image_lin(self, im: _Img, z: np.ndarray, X: np.ndarray) -> ImageLin:
        F, d = self._misclosure(im, z, X, "0", True)
        F1, _ = self._misclosure(im, z, X, "1", False)
        n = im.s.size
        Mm = np.empty((n, 2, 2))
        Mm[:, 0, 0] = -d["ddx"]
        Mm[:, 1, 0] = -1.0 - d["ddy"]
        Mm[:, :, 1] = F1 - F
        Minv = inv2(Mm)
        r = -np.einsum("nij,nj->ni", Minv, F)
        # local Jacobian columns
        c = im.cache
        npos = 3 * (im.pos_order + 1)
        natt = 3 * (im.att_order + 1)
        nap = self.ap_order + 1
        nseg = c["nseg"]
        n_ap = nseg * 2 * nap
        n_j = 0
        if im.pass_key is not None:
            n_j = len(self.jitter.frequencies[im.pass_key]) * 2 * len(self.jitter.axes)
        JF = np.zeros((n, 2, npos + natt + n_ap + n_j))
        JF[:, :, :npos] = (c["Tp0"][:, None, :, None] * d["Jpos"][:, :, None, :]).reshape(
            n, 2, npos) * self.sp
        JF[:, :, npos:npos + natt] = (c["Ta0"][:, None, :, None] * d["Jang"][:, :, None, :]
                                      ).reshape(n, 2, natt) * self.sa
        base = npos + natt
        rows = np.arange(n)
        for k in range(nap):
            JF[rows, 0, base + c["seg"] * 2 * nap + k] = -d["V"][:, k] * self.sap
            JF[rows, 1, base + c["seg"] * 2 * nap + nap + k] = -d["V"][:, k] * self.sap
        if n_j:
            freqs = self.jitter.frequencies[im.pass_key]
            na = len(self.jitter.axes)
            t = c["t0"]
            Jb = d["Jang"] @ im.M_body  # d F / d body rotation (n, 2, 3)
            col = base + n_ap
            for f in freqs:
                sn, cs = np.sin(2 * math.pi * f * t), np.cos(2 * math.pi * f * t)
                for w in (sn, cs):
                    for ax in self.jitter.axes:
                        JF[:, :, col] = Jb[:, :, ax] * w[:, None] * self.sj
                        col += 1
            assert col == base + n_ap + n_j
            del na
        J = -(Minv @ JF)
        Jx = -(Minv @ d["Jx"])
        return ImageLin(im.obs, r, J, Jx, im.gidx)

    def linearize(self, z: np.ndarray, X: np.ndarray) -> list[ImageLin]:
        """Per-image residuals and Jacobians at parameters ``z`` and ECEF points ``X`` (per
        observation rows)."""
        raise NotImplementedError  # bound by make_linearizer (needs the point index)

    def bind(self, obs_point: np.ndarray) -> None:
        """Attach the point index of every observation row (for :meth:`linearize`)."""
        self._obs_point = obs_point

        def lin(z: np.ndarray, X: np.ndarray) -> list[ImageLin]:
            return [self._image_lin(im, z, X[obs_point[im.obs]]) for im in self.imgs.values()]

        self.linearize = lin  # type: ignore[method-assign]

    # -- constraints (eq. (9)) ---------------------------------------------------------------------
    def constraints(self) -> list[tuple[np.ndarray, np.ndarray, float]]:
        if self._cons is not None:
            return self._cons
        cons = []
        wc = (self.sigma_ref / float(self.sig["coupling_m"])) ** 2
        X = getattr(self, "_Xref", None)
        for im in self.imgs.values():
            if X is None or im.obs.size == 0:
                continue
            li = self._image_lin(im, np.zeros(self.n_par), X[self._obs_point[im.obs]])
            npos = 3 * (im.pos_order + 1)
            for (pc, ac) in ((0, 1), (1, 0)):  # (x_o, pitch), (y_o, roll)
                a_x = li.J[:, :, pc].mean(axis=0) / self.sp  # px per m
                a_f = li.J[:, :, npos + ac].mean(axis=0) / self.sa  # px per rad
                kk = float(a_x @ a_f) / max(float(a_x @ a_x), 1e-30)  # m per rad
                for order in range(min(im.pos_order, im.att_order) + 1):
                    ip = im.off_pos + 3 * order + pc
                    ia = im.off_att + 3 * order + ac
                    # dX - k dphi, in metres of the scaled unknowns
                    cons.append((np.array([ip, ia]), np.array([self.sp, -kk * self.sa]), wc))
        self._cons = cons
        return cons

    def set_reference_points(self, X: np.ndarray) -> None:
        """Points used to evaluate the coupling coefficients of eq. (9)."""
        self._Xref = X
        self._cons = None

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


def _add_cheb(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    n = max(a.shape[0], b.shape[0])
    out = np.zeros((n, 3))
    out[:a.shape[0]] += a
    out[:b.shape[0]] += b
    return out
