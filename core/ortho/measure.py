"""Local misregistration between two co-gridded rasters (orthophoto accuracy checks).

Method (per window): the integer shift from the peak of the phase correlation (normalised
cross-power spectrum of the Hann-windowed window pair), then a Gauss-Newton (Lucas-Kanade)
refinement of the sub-pixel translation: ``b(x + d) = gain * a(x) + offset`` in the least-squares
sense over the window interior, ``b`` interpolated by cubic splines
(:func:`scipy.ndimage.map_coordinates`), the gain and offset solved along with the shift (two
rasters made by different resampling differ slightly in contrast). A synthetic shift of a
textured window is recovered to ~1e-3 px.

Sign: ``(dx, dy)`` is where the content of ``a`` at ``x`` is found in ``b``: ``b(x + d) ~ a(x)``,
in pixels of the grids (dx along columns, dy along rows).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..errors import InputError

__all__ = ["Misregistration", "measure_misregistration"]


@dataclass(frozen=True)
class Misregistration:
    """Shifts per window: ``dx``, ``dy`` (px), window centres ``col``, ``row`` (px), and the
    summary: 2-D ``rms`` / ``max`` over the windows, ``mean_dx`` / ``mean_dy``, ``n``."""

    dx: np.ndarray
    dy: np.ndarray
    col: np.ndarray
    row: np.ndarray

    @property
    def n(self) -> int:
        """Number of measured windows."""
        return int(self.dx.size)

    @property
    def rms(self) -> float:
        """2-D RMS of the shifts, px."""
        return float(np.sqrt(np.mean(self.dx ** 2 + self.dy ** 2))) if self.n else float("nan")

    @property
    def max(self) -> float:
        """Largest 2-D shift, px."""
        return float(np.max(np.hypot(self.dx, self.dy))) if self.n else float("nan")

    @property
    def mean_dx(self) -> float:
        """Mean column shift, px."""
        return float(np.mean(self.dx)) if self.n else float("nan")

    @property
    def mean_dy(self) -> float:
        """Mean row shift, px."""
        return float(np.mean(self.dy)) if self.n else float("nan")


def _phase_peak(a: np.ndarray, b: np.ndarray) -> tuple[int, int]:
    win = np.outer(np.hanning(a.shape[0]), np.hanning(a.shape[1]))
    fa = np.fft.fft2((a - a.mean()) * win)
    fb = np.fft.fft2((b - b.mean()) * win)
    cp = np.conj(fa) * fb
    cp /= np.maximum(np.abs(cp), 1e-12)
    r = np.real(np.fft.ifft2(cp))
    iy, ix = np.unravel_index(int(np.argmax(r)), r.shape)
    if iy > a.shape[0] // 2:
        iy -= a.shape[0]
    if ix > a.shape[1] // 2:
        ix -= a.shape[1]
    return int(ix), int(iy)


def _refine(a_full: np.ndarray, gx_full: np.ndarray, gy_full: np.ndarray, b_coef: np.ndarray,
            r0: int, c0: int, win: int, margin: int, dx: float, dy: float,
            iters: int = 20) -> tuple[float, float, bool]:
    """Gauss-Newton on (dx, dy, gain, offset) for ``b(x + d) = gain * a(x) + offset`` over the
    window interior; the Jacobian uses the gradient of ``a`` (fixed, computed once)."""
    sl = (slice(r0 + margin, r0 + win - margin), slice(c0 + margin, c0 + win - margin))
    av = a_full[sl].ravel()
    rr, cc = np.mgrid[sl].astype(float)
    jac = np.column_stack([gx_full[sl].ravel(), gy_full[sl].ravel(), -av, -np.ones_like(av)])
    pinv = np.linalg.pinv(jac)
    gain, off = 1.0, 0.0
    step = np.inf
    for _ in range(iters):
        bv = ndimage.map_coordinates(b_coef, [(rr + dy).ravel(), (cc + dx).ravel()], order=3,
                                     prefilter=False)
        sol = -pinv @ (bv - gain * av - off)
        # b(x + d + delta) ~ b(x + d) + grad(b) delta, grad(b) ~ gain * grad(a)
        dx += sol[0] / gain
        dy += sol[1] / gain
        gain += sol[2]
        off += sol[3]
        step = max(abs(sol[0]), abs(sol[1]))
        if step < 1e-5:
            return dx, dy, True
    return dx, dy, step < 1e-3


def measure_misregistration(
    a: np.ndarray,
    b: np.ndarray,
    window: int = 64,
    *,
    step: int | None = None,
    nodata: float | None = 0,
    min_std: float = 2.0,
    max_shift: float = 8.0,
    smooth_sigma: float = 0.0,
) -> Misregistration:
    """Local shifts of ``b`` against ``a`` over a grid of windows (module docstring).

    Args:
        a, b: 2-D arrays of the same shape (same grid).
        window: window size, px (>= 16).
        step: distance between window origins (default ``window``: adjacent windows).
        nodata: value marking no data in either raster (windows touching it are skipped);
            ``None``: every pixel is valid.
        min_std: skip windows of ``a`` whose standard deviation is below this (no texture).
        max_shift: skip windows whose shift exceeds this (px; a failed match).
        smooth_sigma: Gaussian low-pass (px) applied to both rasters first. Resampling errors
            of near-Nyquist texture (an interpolation kernel's phase error depends on the
            sub-pixel position, which varies slowly over two nearly aligned grids) show up as
            local shifts of ~0.1 px; a sigma of ~1 px removes them and keeps the geometry.

    Returns:
        :class:`Misregistration`.
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    if a.shape != b.shape or a.ndim != 2:
        raise InputError(f"measure_misregistration: shapes {a.shape} and {b.shape} differ.")
    window = int(window)
    if window < 16:
        raise InputError("measure_misregistration: window must be >= 16 px.")
    step = int(step or window)
    valid = np.ones(a.shape, bool) if nodata is None else (a != nodata) & (b != nodata)
    if smooth_sigma > 0:
        # fill nodata with the local mean before filtering (windows touching it are skipped)
        fill_a, fill_b = (np.where(valid, x, float(np.mean(x[valid])) if valid.any() else 0.0)
                          for x in (a, b))
        a = ndimage.gaussian_filter(fill_a, smooth_sigma)
        b = ndimage.gaussian_filter(fill_b, smooth_sigma)
        valid = ndimage.binary_erosion(valid, iterations=int(math.ceil(3 * smooth_sigma)),
                                       border_value=1)
    b_coef = ndimage.spline_filter(b, order=3)
    gy_full, gx_full = np.gradient(a)
    margin = int(np.ceil(max_shift)) + 2
    out_dx, out_dy, out_c, out_r = [], [], [], []
    ny, nx = a.shape
    for r0 in range(0, ny - window + 1, step):
        for c0 in range(0, nx - window + 1, step):
            if not valid[r0:r0 + window, c0:c0 + window].all():
                continue
            wa = a[r0:r0 + window, c0:c0 + window]
            if wa.std() < min_std:
                continue
            ix, iy = _phase_peak(wa, b[r0:r0 + window, c0:c0 + window])
            if abs(ix) > max_shift or abs(iy) > max_shift:
                continue
            # the refinement samples b around the window: stay inside the valid area
            rs, cs = r0 + iy, c0 + ix
            if rs < 0 or cs < 0 or rs + window > ny or cs + window > nx:
                continue
            if not valid[rs:rs + window, cs:cs + window].all():
                continue
            dx, dy, ok = _refine(a, gx_full, gy_full, b_coef, r0, c0, window, margin,
                                 float(ix), float(iy))
            if not ok or abs(dx) > max_shift or abs(dy) > max_shift:
                continue
            out_dx.append(dx)
            out_dy.append(dy)
            out_c.append(c0 + 0.5 * window)
            out_r.append(r0 + 0.5 * window)
    return Misregistration(np.array(out_dx), np.array(out_dy), np.array(out_c), np.array(out_r))
