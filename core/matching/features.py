"""Image pyramids and evenly spread interest points (Foerstner operator, one point per grid cell).

Pixel convention (:mod:`egsm.core.conventions`): GDAL image coordinates ``(sample, line)``,
(0, 0) = top-left corner of the top-left pixel; array element ``[i, j]`` is the pixel whose centre
is ``(j + 0.5, i + 0.5)``.

Pyramid
    Level ``k`` is level ``k - 1`` averaged over 2 x 2 blocks (odd last rows/columns dropped), so a
    level-``k`` pixel covers ``2^k x 2^k`` full-resolution pixels and **GDAL coordinates scale
    exactly**: ``(s_k, l_k) = (s_0, l_0) / 2^k`` (the block mean of pixel centres ``2J + 0.5`` and
    ``2J + 1.5`` is ``2J + 1 = 2 (J + 0.5)``).

Interest points (Foerstner & Guelch 1987)
    Structure tensor ``N = G_sigma * [gx^2, gx gy; gx gy, gy^2]`` of the central-difference
    gradients
    (``sigma`` = :data:`INTEGRATION_SIGMA` px); precision measure ``w = det N / trace N`` (the
    inverse size of the point's error ellipse: large for corners and blobs, small along edges and
    in flat areas), roundness ``q = 4 det N / trace(N)^2`` in [0, 1] (1 = isotropic error ellipse).
    The image is cut into ``cells_x x cells_y`` cells; in each cell the pixel with the largest
    ``w`` among those with ``q >= min_roundness`` becomes the cell's point, at its pixel centre,
    if the grey-value standard deviation over the matching window around it is
    ``>= min_contrast`` (else the cell has none). One point
    per cell spreads the points evenly whatever the texture contrast does across the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

#: Gaussian integration scale of the structure tensor, px.
INTEGRATION_SIGMA = 1.5


def build_pyramid(image: np.ndarray, levels: int) -> list[np.ndarray]:
    """``levels + 1`` images: ``[full, 1/2, 1/4, ...]`` as float32 (2 x 2 block means)."""
    out = [np.ascontiguousarray(image, dtype=np.float32)]
    for _ in range(levels):
        a = out[-1]
        h, w = (a.shape[0] // 2) * 2, (a.shape[1] // 2) * 2
        if h < 2 or w < 2:
            break
        b = a[:h, :w]
        out.append(0.25 * (b[0::2, 0::2] + b[1::2, 0::2] + b[0::2, 1::2] + b[1::2, 1::2]))
    return out


def foerstner(image: np.ndarray, sigma: float = INTEGRATION_SIGMA) -> tuple[np.ndarray, np.ndarray]:
    """Foerstner precision ``w = det N / tr N`` (grey value^2 / px^2) and roundness ``q``."""
    img = np.asarray(image, dtype=np.float32)
    gx = np.zeros_like(img)
    gy = np.zeros_like(img)
    gx[:, 1:-1] = 0.5 * (img[:, 2:] - img[:, :-2])  # central differences, grey values / px
    gy[1:-1] = 0.5 * (img[2:] - img[:-2])
    nxx = ndimage.gaussian_filter(gx * gx, sigma, truncate=3.0)
    nyy = ndimage.gaussian_filter(gy * gy, sigma, truncate=3.0)
    nxy = ndimage.gaussian_filter(gx * gy, sigma, truncate=3.0)
    det = nxx * nyy - nxy * nxy
    tr = nxx + nyy
    tiny = np.float32(1e-12)
    w = np.where(tr > tiny, det / np.maximum(tr, tiny), 0.0).astype(np.float32)
    q = np.where(tr > tiny, 4.0 * det / np.maximum(tr * tr, tiny), 0.0).astype(np.float32)
    return w, q


@dataclass(frozen=True)
class InterestPoints:
    """Interest points of one image (1-D arrays of equal length).

    ``sample``, ``line``: GDAL pixel coordinates of the point (a pixel centre); ``strength``:
    Foerstner ``w``; ``cell``: flat index ``cy * cells_x + cx`` of the grid cell holding it.
    """

    sample: np.ndarray
    line: np.ndarray
    strength: np.ndarray
    cell: np.ndarray
    cells_x: int
    cells_y: int

    def __len__(self) -> int:
        return int(self.sample.size)

    def select(self, mask: np.ndarray) -> InterestPoints:
        """The points where ``mask`` is True."""
        return InterestPoints(self.sample[mask], self.line[mask], self.strength[mask],
                              self.cell[mask], self.cells_x, self.cells_y)


def grid_shape(width: int, height: int, grid_cells: int) -> tuple[int, int]:
    """(cells_x, cells_y): ``grid_cells`` cells along the longer side, square cells."""
    n = max(1, int(grid_cells))
    size = max(width, height) / n
    return max(1, int(round(width / size))), max(1, int(round(height / size)))


def interest_points(
    image: np.ndarray,
    grid_cells: int,
    *,
    margin: int,
    window: int,
    min_contrast: float,
    min_roundness: float = 0.3,
    valid: np.ndarray | None = None,
) -> InterestPoints:
    """The strongest Foerstner point of every grid cell (see the module docstring).

    Args:
        image: 2-D grey values.
        grid_cells: number of cells along the longer image side (square cells).
        margin: points keep at least this many pixels from the image border.
        window: matching window size (px), the footprint of the contrast test.
        min_contrast: minimum grey-value standard deviation over the window (grey values).
        min_roundness: minimum Foerstner roundness ``q`` (0..1).
        valid: optional boolean mask of usable pixels (e.g. no-data excluded).
    """
    h, w = image.shape
    cx, cy = grid_shape(w, h, grid_cells)
    wmap, qmap = foerstner(image)
    ok = qmap >= min_roundness
    if valid is not None:
        # the whole window must be valid
        ok &= ndimage.minimum_filter(valid.astype(np.uint8), window, mode="constant") > 0
    m = int(margin)
    ok[:m] = False
    ok[h - m:] = False
    ok[:, :m] = False
    ok[:, w - m:] = False
    score = np.where(ok, wmap, -1.0).astype(np.float32)
    # cell index of every pixel; pad to whole cells and reduce per cell
    ch = int(np.ceil(h / cy))
    cw = int(np.ceil(w / cx))
    pad = np.full((cy * ch, cx * cw), -1.0, np.float32)
    pad[:h, :w] = score
    blocks = pad.reshape(cy, ch, cx, cw).transpose(0, 2, 1, 3).reshape(cy, cx, ch * cw)
    arg = np.argmax(blocks, axis=2)
    best = np.take_along_axis(blocks, arg[..., None], axis=2)[..., 0]
    keep = best > 0.0
    iy, ix = np.nonzero(keep)
    a = arg[iy, ix]
    rows = iy * ch + a // cw
    cols = ix * cw + a % cw
    if rows.size and min_contrast > 0:
        hw = window // 2
        rr = np.clip(rows[:, None] + np.arange(-hw, hw + 1), 0, h - 1)
        cc = np.clip(cols[:, None] + np.arange(-hw, hw + 1), 0, w - 1)
        patches = np.asarray(image, np.float64)[rr[:, :, None], cc[:, None, :]]
        contrast = patches.reshape(rows.size, -1).std(axis=1) >= min_contrast
        iy, ix, rows, cols = iy[contrast], ix[contrast], rows[contrast], cols[contrast]
    return InterestPoints(
        sample=cols.astype(float) + 0.5,
        line=rows.astype(float) + 0.5,
        strength=best[iy, ix].astype(float),
        cell=(iy * cx + ix).astype(np.int64),
        cells_x=cx,
        cells_y=cy,
    )
