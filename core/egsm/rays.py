"""Lines of sight of an RPC and their least-squares intersection (seed Section IV-B steps 1, 3).

Shared by the recovery (:mod:`.recover`) and the RPC self-consistency diagnostics
(:mod:`.diagnostics`). Frames: ECEF (EPSG:4978) metres; pixels in GDAL's convention.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..geodesy import geodetic_to_ecef


@dataclass(frozen=True)
class RayGrid:
    """Ground points of a (lines x samples) pixel grid at several heights, from the RPC.

    Attributes:
        lines: (n_l,) GDAL line coordinates of the reference lines.
        samples: (n_s,) GDAL sample coordinates.
        heights: (n_h,) ellipsoidal heights, m, increasing.
        xyz: (n_l, n_s, n_h, 3) ECEF m (NaN where the RPC localization failed).
        valid: (n_l, n_s) True where every height converged.
    """

    lines: np.ndarray
    samples: np.ndarray
    heights: np.ndarray
    xyz: np.ndarray
    valid: np.ndarray


def sampling_domain(rpc) -> tuple[float, float, float, float, float, float]:
    """(s0, l0, s1, l1, h0, h1) sampled by the recovery: the RPC's validity box (its
    normalisation box), extended to the raster when the raster reaches beyond it (crop-shifted
    offsets), GDAL px / ellipsoidal m."""
    s0, l0, s1, l1, h0, h1 = rpc.validity_box()
    if rpc.width is not None and rpc.height is not None:
        s0, l0 = min(s0, 0.0), min(l0, 0.0)
        s1, l1 = max(s1, float(rpc.width)), max(l1, float(rpc.height))
    return s0, l0, s1, l1, h0, h1


def chebyshev_nodes(lo: float, hi: float, n: int) -> np.ndarray:
    """``n`` Chebyshev-Lobatto nodes over ``[lo, hi]`` (ends included), increasing."""
    return 0.5 * (lo + hi) + 0.5 * (hi - lo) * np.cos(np.linspace(np.pi, 0.0, n))


def sample_rays(
    rpc, lines: np.ndarray, samples: np.ndarray, heights: np.ndarray
) -> RayGrid:
    """Localize a pixel grid at each height with the RPC (step 1: virtual lines of sight)."""
    lines = np.asarray(lines, float)
    samples = np.asarray(samples, float)
    heights = np.asarray(heights, float)
    ss, ll, hh = np.meshgrid(samples, lines, heights)  # (n_l, n_s, n_h)
    r = rpc.localize_full(ss, ll, hh)
    x, y, z = geodetic_to_ecef(r.lon, r.lat, hh)
    xyz = np.stack([x, y, z], axis=-1)
    valid = np.all(np.asarray(r.converged, bool), axis=2) & np.all(np.isfinite(xyz), axis=(2, 3))
    if np.count_nonzero(valid) < 0.5 * valid.size:
        raise InputError(
            f"{rpc.source or 'RPC'}: the RPC localization failed on "
            f"{valid.size - np.count_nonzero(valid)} of {valid.size} grid points of its validity "
            "domain; the RPC is not usable for an EGSM (check the file).")
    return RayGrid(lines, samples, heights, xyz, valid)


def intersect_lines(
    origin: np.ndarray, direction: np.ndarray, weight: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares intersection of the rays of each line (step 3, plain form).

    Minimises ``sum_i w_i |(I - d_i d_i^T)(C - o_i)|^2`` per line. ``origin``, ``direction``:
    (n_l, n_s, 3) ECEF m / unit vectors; ``weight``: (n_l, n_s) (0 = unused ray).
    Returns ``(C (n_l, 3), miss (n_l, n_s) distance of each ray from C (m), eig_ratio (n_l,)
    largest / smallest eigenvalue of the normal matrix: the depth conditioning)``.
    """
    w = weight[..., None, None]
    eye = np.eye(3)
    proj = eye - direction[..., :, None] * direction[..., None, :]
    m = np.sum(w * proj, axis=1)
    b = np.sum(w * np.einsum("lsij,lsj->lsi", proj, origin)[..., None], axis=1)[..., 0]
    c = np.linalg.solve(m, b[..., None])[..., 0]
    off = c[:, None, :] - origin
    res = np.einsum("lsij,lsj->lsi", proj, off)
    miss = np.linalg.norm(res, axis=2)
    ev = np.linalg.eigvalsh(m)
    with np.errstate(divide="ignore"):
        ratio = ev[:, -1] / ev[:, 0]
    return c, miss, ratio
