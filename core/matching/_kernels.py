"""Compiled window sampling for the matcher (numba) with :mod:`scipy.ndimage` as the fallback.

Measured on the 2-core target: ``scipy.ndimage.map_coordinates`` samples ~10 M points/s
bilinear and ~5 M/s cubic B-spline (it is generic: per-point coordinate arrays and callbacks),
which made window sampling ~60 % of the matching time; these loops compute the affine grid
positions themselves and reach several times that. Same numbers as ``map_coordinates`` with
``prefilter=False`` inside the image (checked in the tests); outside, indices are clamped to the
border (the matcher only uses windows inside the image, except mirrored coarse-level windows
that reach over the border). numba is optional (Debian ``python3-numba``); ``EGSM_NO_NUMBA=1``
disables it like the RPC kernels (:mod:`egsm.core.rpc._kernels`).

Grid: ``out[n, iv, iu]`` samples the image at GDAL ``(s[n], l[n]) + a[n] @ (off[iu], off[iv])``,
i.e. array coordinates ``(row, col) = (l - 0.5, s - 0.5)``.
"""

from __future__ import annotations

import math
import os
from types import SimpleNamespace

import numpy as np

try:  # optional accelerator
    from numba import njit
except Exception:  # pragma: no cover - numba missing
    njit = None

if njit is not None:

    @njit(cache=True)
    def _clamp(i, n):
        if i < 0:
            return 0
        if i > n - 1:
            return n - 1
        return i

    @njit(cache=True)
    def sample_grid(img, s, l, a, off, order, out, inside):  # noqa: E741
        h, w = img.shape
        m = off.size
        for n in range(s.size):
            a00 = a[n, 0, 0]
            a01 = a[n, 0, 1]
            a10 = a[n, 1, 0]
            a11 = a[n, 1, 1]
            ok = True
            for iv in range(m):
                v = off[iv]
                for iu in range(m):
                    u = off[iu]
                    x = s[n] + a00 * u + a01 * v - 0.5
                    y = l[n] + a10 * u + a11 * v - 0.5
                    if not (x >= 0.0 and x <= w - 1.0 and y >= 0.0 and y <= h - 1.0):
                        ok = False
                    if not (math.isfinite(x) and math.isfinite(y)):
                        out[n, iv, iu] = math.nan
                        ok = False
                        continue
                    fx = math.floor(x)
                    fy = math.floor(y)
                    tx = x - fx
                    ty = y - fy
                    ix = int(fx)
                    iy = int(fy)
                    if order == 1:
                        x0 = _clamp(ix, w)
                        x1 = _clamp(ix + 1, w)
                        y0 = _clamp(iy, h)
                        y1 = _clamp(iy + 1, h)
                        top = img[y0, x0] * (1.0 - tx) + img[y0, x1] * tx
                        bot = img[y1, x0] * (1.0 - tx) + img[y1, x1] * tx
                        out[n, iv, iu] = top * (1.0 - ty) + bot * ty
                    else:
                        # cubic B-spline weights of the nodes ix-1 .. ix+2
                        tx2 = tx * tx
                        tx3 = tx2 * tx
                        ty2 = ty * ty
                        ty3 = ty2 * ty
                        wx0 = (1.0 - tx) ** 3 / 6.0
                        wx1 = (3.0 * tx3 - 6.0 * tx2 + 4.0) / 6.0
                        wx2 = (-3.0 * tx3 + 3.0 * tx2 + 3.0 * tx + 1.0) / 6.0
                        wx3 = tx3 / 6.0
                        wy0 = (1.0 - ty) ** 3 / 6.0
                        wy1 = (3.0 * ty3 - 6.0 * ty2 + 4.0) / 6.0
                        wy2 = (-3.0 * ty3 + 3.0 * ty2 + 3.0 * ty + 1.0) / 6.0
                        wy3 = ty3 / 6.0
                        c0 = _clamp(ix - 1, w)
                        c1 = _clamp(ix, w)
                        c2 = _clamp(ix + 1, w)
                        c3 = _clamp(ix + 2, w)
                        acc = 0.0
                        for k in range(4):
                            r = _clamp(iy - 1 + k, h)
                            if k == 0:
                                wy = wy0
                            elif k == 1:
                                wy = wy1
                            elif k == 2:
                                wy = wy2
                            else:
                                wy = wy3
                            acc += wy * (wx0 * img[r, c0] + wx1 * img[r, c1] + wx2 * img[r, c2]
                                         + wx3 * img[r, c3])
                        out[n, iv, iu] = acc
            inside[n] = ok


    @njit(cache=True, fastmath=True)
    def ncc_surface(tpl, sch, out):
        """NCC of (N, w, w) templates over (N, w + 2r, w + 2r) search areas -> (N, M, M)."""
        n, w, _ = tpl.shape
        mm = out.shape[1]
        cnt = w * w
        tz = np.empty((w, w))
        for p in range(n):
            mean = 0.0
            for i in range(w):
                for j in range(w):
                    mean += tpl[p, i, j]
            mean /= cnt
            tn = 0.0
            for i in range(w):
                for j in range(w):
                    v = tpl[p, i, j] - mean
                    tz[i, j] = v
                    tn += v * v
            tn = math.sqrt(tn)
            for di in range(mm):
                for dj in range(mm):
                    s1 = 0.0
                    s2 = 0.0
                    num = 0.0
                    for i in range(w):
                        for j in range(w):
                            g = sch[p, di + i, dj + j]
                            s1 += g
                            s2 += g * g
                            num += g * tz[i, j]
                    var = s2 - s1 * s1 / cnt
                    den = tn * math.sqrt(var) if var > 0.0 else 0.0
                    if den > 1e-9 * (1.0 + tn * tn):
                        out[p, di, dj] = num / den
                    else:
                        out[p, di, dj] = 0.0


def kernels() -> SimpleNamespace | None:
    """The compiled kernels, or ``None`` when numba is unavailable or disabled."""
    if njit is None or os.environ.get("EGSM_NO_NUMBA"):
        return None
    return SimpleNamespace(sample_grid=sample_grid, ncc_surface=ncc_surface)
