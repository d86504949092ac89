"""Compiled RPC kernels (numba, parallel over points) with a numpy fallback.

Measured on the 2-core target (bench/bench_rpc.py): the numpy path projects ~3 M points/s, the
numba path several times more, which is what the throughput targets against GDAL need. numba is an
optional dependency (Debian ``python3-numba``): without it, or with ``EGSM_NO_NUMBA=1`` in the
environment, :func:`kernels` returns ``None`` and :mod:`egsm.core.rpc.model` uses numpy.

Inputs are normalised coordinates; ``c`` is the (4, 20) coefficient matrix (line num, line den,
samp num, samp den) in RPC00B term order (see :func:`egsm.core.rpc.model.rpc_terms`).
"""

from __future__ import annotations

import os
from types import SimpleNamespace

import numpy as np

try:  # optional accelerator
    from numba import njit, prange
except Exception:  # pragma: no cover - numba missing
    njit = None

#: parallel=True uses numba's threading layer; see module docstring.
_PARALLEL = os.environ.get("EGSM_NUMBA_PARALLEL", "0") == "1"

if njit is not None:

    @njit(cache=True)
    def _terms_eval(c, x, y, z):
        xx = x * x
        yy = y * y
        zz = z * z
        xy = x * y
        xz = x * z
        yz = y * z
        t = (1.0, x, y, z, xy, xz, yz, xx, yy, zz,
             xy * z, xx * x, x * yy, x * zz, xx * y, yy * y, y * zz, xx * z, yy * z, zz * z)
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        for k in range(20):
            tk = t[k]
            a0 += c[0, k] * tk
            a1 += c[1, k] * tk
            a2 += c[2, k] * tk
            a3 += c[3, k] * tk
        return a0, a1, a2, a3

    @njit(cache=True)
    def _poly_d(c, r, x, y, z, xx, yy, zz, xy, xz, yz):
        """Value and d/dx, d/dy of RPC polynomial row ``r`` (explicit, unrolled)."""
        v = (c[r, 0] + c[r, 1] * x + c[r, 2] * y + c[r, 3] * z + c[r, 4] * xy + c[r, 5] * xz
             + c[r, 6] * yz + c[r, 7] * xx + c[r, 8] * yy + c[r, 9] * zz + c[r, 10] * xy * z
             + c[r, 11] * xx * x + c[r, 12] * x * yy + c[r, 13] * x * zz + c[r, 14] * xx * y
             + c[r, 15] * yy * y + c[r, 16] * y * zz + c[r, 17] * xx * z + c[r, 18] * yy * z
             + c[r, 19] * zz * z)
        dx = (c[r, 1] + c[r, 4] * y + c[r, 5] * z + 2.0 * c[r, 7] * x + c[r, 10] * yz
              + 3.0 * c[r, 11] * xx + c[r, 12] * yy + c[r, 13] * zz + 2.0 * c[r, 14] * xy
              + 2.0 * c[r, 17] * xz)
        dy = (c[r, 2] + c[r, 4] * x + c[r, 6] * z + 2.0 * c[r, 8] * y + c[r, 10] * xz
              + 2.0 * c[r, 12] * xy + c[r, 14] * xx + 3.0 * c[r, 15] * yy + c[r, 16] * zz
              + 2.0 * c[r, 18] * yz)
        return v, dx, dy

    @njit(cache=True)
    def _terms_eval_d(c, x, y, z):
        xx = x * x
        yy = y * y
        zz = z * z
        xy = x * y
        xz = x * z
        yz = y * z
        v0, x0, y0 = _poly_d(c, 0, x, y, z, xx, yy, zz, xy, xz, yz)
        v1, x1, y1 = _poly_d(c, 1, x, y, z, xx, yy, zz, xy, xz, yz)
        v2, x2, y2 = _poly_d(c, 2, x, y, z, xx, yy, zz, xy, xz, yz)
        v3, x3, y3 = _poly_d(c, 3, x, y, z, xx, yy, zz, xy, xz, yz)
        ln = v0 / v1
        sn = v2 / v3
        return (ln, sn, (x0 - ln * x1) / v1, (y0 - ln * y1) / v1,
                (x2 - sn * x3) / v3, (y2 - sn * y3) / v3)

    @njit(cache=True, parallel=_PARALLEL)
    def project(x, y, z, c, out_l, out_s):
        for i in prange(x.size):
            a0, a1, a2, a3 = _terms_eval(c, x[i], y[i], z[i])
            out_l[i] = a0 / a1
            out_s[i] = a2 / a3

    @njit(cache=True, parallel=_PARALLEL)
    def project_ground(lon, lat, h, norm, c, shift, out_s, out_l):
        """Ground -> GDAL pixel. ``norm`` = (lon_off, lon_scale, lat_off, lat_scale, h_off,
        h_scale, line_off, line_scale, samp_off, samp_scale); ``shift`` the pixel-centre shift."""
        for i in prange(lon.size):
            d = lon[i] - norm[0]
            if d > 180.0:
                d -= 360.0
            elif d < -180.0:
                d += 360.0
            x = d / norm[1]
            y = (lat[i] - norm[2]) / norm[3]
            z = (h[i] - norm[4]) / norm[5]
            a0, a1, a2, a3 = _terms_eval(c, x, y, z)
            out_l[i] = a0 / a1 * norm[7] + norm[6] + shift
            out_s[i] = a2 / a3 * norm[9] + norm[8] + shift

    @njit(cache=True, parallel=_PARALLEL)
    def localize(ln_t, sn_t, z, c, inv, tol_x, tol_y, max_iter, out_x, out_y, out_ok):
        n = ln_t.size
        for i in prange(n):
            lt = ln_t[i]
            st = sn_t[i]
            zi = z[i]
            # first guess: cubic inverse polynomial in (line, sample, height), normalised
            g0, g1, g2, g3 = _terms_eval(inv, lt, st, zi)
            x = g0
            y = g2
            ok = False
            if np.isfinite(x) and np.isfinite(y):
                for _ in range(max_iter):
                    ln, sn, a, b, cc, d = _terms_eval_d(c, x, y, zi)
                    rl = lt - ln
                    rs = st - sn
                    det = a * d - b * cc
                    dx = (d * rl - b * rs) / det
                    dy = (a * rs - cc * rl) / det
                    if not (np.isfinite(dx) and np.isfinite(dy)):
                        break
                    step = max(abs(dx), abs(dy))
                    damp = 1.0
                    if step > 0.5:
                        damp = 0.5 / step
                    # backtracking: never accept a step that increases the image residual
                    # (keeps Newton stable near folds of wild frame-camera RPCs)
                    r0 = rl * rl + rs * rs
                    if abs(dx) <= tol_x and abs(dy) <= tol_y:
                        # the full Newton step estimates the distance to the root: converged
                        x += dx
                        y += dy
                        ok = True
                        break
                    # (skipped in the quadratic regime, where a full step always improves)
                    for _bt in range(30 if step > 1e-4 else 0):
                        e0, e1, e2, e3 = _terms_eval(c, x + damp * dx, y + damp * dy, zi)
                        tl = lt - e0 / e1
                        ts = st - e2 / e3
                        if tl * tl + ts * ts <= r0 or r0 == 0.0:
                            break
                        damp *= 0.5
                    x += damp * dx
                    y += damp * dy
            out_x[i] = x
            out_y[i] = y
            out_ok[i] = ok


def kernels() -> SimpleNamespace | None:
    """The compiled kernels, or ``None`` when numba is unavailable or disabled."""
    if njit is None or os.environ.get("EGSM_NO_NUMBA"):
        return None
    return SimpleNamespace(project=project, project_ground=project_ground, localize=localize)
