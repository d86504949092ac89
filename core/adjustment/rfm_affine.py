"""RFM affine bias compensation (Grodecki & Dial 2003): the baseline of the seed's Table I.

Per image, an image-space correction of the RPC projection ``(s_r, l_r) = RPC(lon, lat, h)``::

    sample = s_r + a0 + a1 qs + a2 ql        qs = (s_r - W/2) / (W/2), ql = (l_r - H/2) / (H/2)
    line   = l_r + b0 + b1 qs + b2 ql

(``a1, a2, b1, b2`` are pixels at the image edge; "shift" keeps only ``a0, b0``). Pseudo-
observations: shifts sigma 100 px, linear terms 10 px (weak; the tie points and GCPs decide).
Ground Jacobians of the RPC: central differences of 1 m along each point's east/north/up.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..fileio import atomic_write_text
from ..geodesy import ecef_to_geodetic
from .solver import ImageLin, enu_frames


@dataclass(frozen=True)
class RpcAffineModel:
    """An RPC with an image-space affine correction (module docstring); ``coef`` = (a0, a1, a2,
    b0, b1, b2) px."""

    image_id: str
    rpc: Any
    coef: tuple[float, float, float, float, float, float]
    width: int
    height: int

    def _q(self, s: np.ndarray, l_: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (s - 0.5 * self.width) / (0.5 * self.width), (l_ - 0.5 * self.height) / (
            0.5 * self.height)

    def project(self, lon: Any, lat: Any, h: Any) -> tuple[np.ndarray, np.ndarray]:
        """Ground (WGS84 deg, ellipsoidal m) -> corrected (sample, line) GDAL px."""
        s, l_ = self.rpc.project(lon, lat, h)
        qs, ql = self._q(s, l_)
        a = self.coef
        return s + a[0] + a[1] * qs + a[2] * ql, l_ + a[3] + a[4] * qs + a[5] * ql

    def folded_rpc(self) -> Any | None:
        """The RPC with the affine folded into its coefficients when that is exact (shift only,
        or equal line/sample denominators), else None."""
        a0, a1, a2, b0, b1, b2 = self.coef
        r = self.rpc
        ws, hs = 0.5 * self.width, 0.5 * self.height
        # sample = s_r (1 + a1/ws) + l_r a2/hs + const ; s_r = S ss + so + 0.5
        if a1 == a2 == b1 == b2 == 0.0:
            return replace(r, samp_off=r.samp_off + a0, line_off=r.line_off + b0)
        if not np.allclose(r.line_den, r.samp_den, rtol=0, atol=1e-15):
            return None
        ks, kl = 1.0 + a1 / ws, a2 / hs  # sample = ks s_r + kl l_r + cs
        cs = a0 - a1 - a2
        ms, ml = b1 / ws, 1.0 + b2 / hs
        cl = b0 - b1 - b2
        so, lo = r.samp_off + 0.5, r.line_off + 0.5
        ss, ls = r.samp_scale, r.line_scale
        den = r.samp_den
        # keep offsets/scales: new S' = (sample - so)/ss as a ratio over the same denominator
        s_num = (ks * ss * r.samp_num + kl * ls * r.line_num
                 + (ks * so + kl * lo + cs - so) * den) / ss
        l_num = (ms * ss * r.samp_num + ml * ls * r.line_num
                 + (ms * so + ml * lo + cl - lo) * den) / ls
        return replace(r, samp_num=s_num, line_num=l_num)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able: the RPC metadata and the affine coefficients."""
        return {"format": "egsm-rpc-affine/1", "image_id": self.image_id,
                "affine": {"a": list(self.coef[:3]), "b": list(self.coef[3:]),
                           "definition": "sample = s_rpc + a0 + a1 qs + a2 ql; line = l_rpc + "
                                         "b0 + b1 qs + b2 ql; qs = (s_rpc - W/2)/(W/2), "
                                         "ql = (l_rpc - H/2)/(H/2)"},
                "width": self.width, "height": self.height,
                "rpc": self.rpc.to_gdal_metadata()}

    def write(self, out_dir: str) -> str:
        """``<id>_RPC.TXT`` (folded, exact) or ``<id>_rpc_affine.json``; returns the path."""
        folded = self.folded_rpc()
        if folded is not None:
            p = os.path.join(out_dir, f"{self.image_id}_RPC.TXT")
            folded.write(p)
            return p
        p = os.path.join(out_dir, f"{self.image_id}_rpc_affine.json")
        atomic_write_text(p, json.dumps(self.to_dict(), indent=1))
        return p


class RfmAffineProblem:
    """Per-image affine corrections of RPCs for :func:`.solver.solve`."""

    def __init__(self, rpcs: dict[str, Any], sizes: dict[str, tuple[int, int]],
                 obs_image: np.ndarray, obs_point: np.ndarray, *, affine: str = "full",
                 sigmas: dict[str, float] | None = None) -> None:
        from .selfcal import DEFAULT_SIGMAS

        sig = {**DEFAULT_SIGMAS, **(sigmas or {})}
        self.rpcs = rpcs
        self.sizes = sizes
        self.image_ids = list(rpcs)
        self.full = affine == "full"
        self.n_loc = 6 if self.full else 2
        self.n_par = self.n_loc * len(self.image_ids)
        sc = np.array([sig["affine_shift_px"], sig["affine_linear_px"], sig["affine_linear_px"]]
                      * 2) if self.full else np.array([sig["affine_shift_px"]] * 2)
        self.scale = sc
        self.obs_point = obs_point
        self.rows = {iid: np.flatnonzero(obs_image == iid) for iid in self.image_ids}
        self.prior_w = np.ones(self.n_par)

    def set_weights(self, sigma_ref: float) -> None:
        """Pseudo-observation weights relative to image observations of sigma_ref px."""
        self.prior_w = np.full(self.n_par, float(sigma_ref) ** 2)

    def constraints(self) -> list[tuple[np.ndarray, np.ndarray, float]]:
        return []

    def coef(self, z: np.ndarray, k: int) -> np.ndarray:
        """(a0, a1, a2, b0, b1, b2) px of image k."""
        c = z[k * self.n_loc:(k + 1) * self.n_loc] * self.scale
        if self.full:
            return c
        return np.array([c[0], 0.0, 0.0, c[1], 0.0, 0.0])

    def models(self, z: np.ndarray) -> dict[str, RpcAffineModel]:
        """The adjusted models."""
        return {iid: RpcAffineModel(iid, self.rpcs[iid], tuple(self.coef(z, k).tolist()),
                                    *self.sizes[iid]) for k, iid in enumerate(self.image_ids)}

    def linearize(self, z: np.ndarray, X: np.ndarray, jac: bool = True, *,
                  obs: dict[str, np.ndarray] | None = None) -> list[ImageLin]:
        """Per-image residuals (px) and Jacobians (``jac=False``: point Jacobians only)."""
        out = []
        rows_d = obs or self.rows
        for k, iid in enumerate(self.image_ids):
            rows = rows_d.get(iid, np.zeros(0, int))
            if rows.size == 0:
                continue
            Xi = X[self.obs_point[rows]]
            m = RpcAffineModel(iid, self.rpcs[iid], tuple(self.coef(z, k).tolist()),
                               *self.sizes[iid])
            E = enu_frames(Xi)
            pts = [Xi] + [Xi + sgn * E[:, j, :] for j in range(3) for sgn in (1.0, -1.0)]
            allp = np.concatenate(pts)
            lon, lat, h = ecef_to_geodetic(allp[:, 0], allp[:, 1], allp[:, 2])
            s_r, l_r = self.rpcs[iid].project(lon, lat, h)
            n = rows.size
            s_r, l_r = s_r.reshape(7, n), l_r.reshape(7, n)
            qs, ql = m._q(s_r[0], l_r[0])
            a = m.coef
            ps = s_r[0] + a[0] + a[1] * qs + a[2] * ql
            pl = l_r[0] + a[3] + a[4] * qs + a[5] * ql
            r = np.stack([ps - self._s[rows], pl - self._l[rows]], axis=1)
            # d(s_r, l_r)/d ENU
            dsr = np.stack([(s_r[1 + 2 * j] - s_r[2 + 2 * j]) / 2.0 for j in range(3)], axis=1)
            dlr = np.stack([(l_r[1 + 2 * j] - l_r[2 + 2 * j]) / 2.0 for j in range(3)], axis=1)
            ws, hs = 0.5 * m.width, 0.5 * m.height
            A = np.array([[1 + a[1] / ws, a[2] / hs], [a[4] / ws, 1 + a[5] / hs]])
            J_enu = np.einsum("ij,njk->nik", A, np.stack([dsr, dlr], axis=1))
            Jx = np.einsum("nik,nkj->nij", J_enu, E)  # d / d ECEF (E rows = ENU axes)
            if self.full:
                J = np.zeros((n, 2, 6))
                J[:, 0, 0] = 1.0
                J[:, 0, 1] = qs
                J[:, 0, 2] = ql
                J[:, 1, 3] = 1.0
                J[:, 1, 4] = qs
                J[:, 1, 5] = ql
            else:
                J = np.zeros((n, 2, 2))
                J[:, 0, 0] = 1.0
                J[:, 1, 1] = 1.0
            J = J * self.scale[None, None, :]
            out.append(ImageLin(rows, r, J, Jx, np.arange(k * self.n_loc, (k + 1) * self.n_loc)))
        return out

    def subset(self, rows: np.ndarray) -> Any:
        """The same problem on the observation rows ``rows`` only (global row indices)."""
        rows = np.asarray(rows, int)
        sel = {iid: np.intersect1d(r, rows) for iid, r in self.rows.items()}
        outer = self

        class _Sub:
            n_par = outer.n_par

            def linearize(self, z: np.ndarray, X: np.ndarray, jac: bool = True
                          ) -> list[ImageLin]:
                return outer.linearize(z, X, jac, obs=sel)

        return _Sub()

    def bind_obs(self, sample: np.ndarray, line: np.ndarray) -> None:
        """Attach the measured coordinates of every observation row."""
        self._s = np.asarray(sample, float)
        self._l = np.asarray(line, float)
