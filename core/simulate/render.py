"""Rendering: a procedural ground texture seen through the true sensor model, and a truth ortho.

Ground radiance
    A function of the ground position only (so an orthophoto of the rendered images must equal
    :func:`render_orthophoto` exactly, up to resampling): multi-octave value noise (deterministic
    from the seed: lattice values from seeded random tables, quintic interpolation) in the
    terrain's local metric frame (metres east/north), plus a patchwork of flat "fields" (its low
    octaves quantised to 5 levels: sharp borders for matching), mixed with a Lambertian hillshade
    of the analytic terrain (sun azimuth 135 deg, elevation 45 deg). The finest octave has a
    wavelength of ``coarsest / 2^(octaves-1)`` metres (keep it >= 3 ground pixels: no aliasing).
    Values 0..255 (``uint8``).

Images
    Pixel ``(i, j)`` (row, column) is the radiance at the ground point of its centre
    ``(sample, line) = (j + 0.5, i + 0.5)``, localized through the **true** model on the analytic
    terrain (exact per-pixel ray / terrain intersection, vectorized in chunks of lines). No blur,
    no noise: a point-sampled image.

Orthophoto
    The radiance at the centres of any grid (GDAL geotransform + CRS), heights from the terrain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..feedback import Feedback, ensure_feedback
from ..geodesy import ecef_to_geodetic, transformer
from .sensor import PushbroomModel, intersect_surface
from .terrain import Terrain

#: Period (lattice cells) of the random value tables of each octave.
_PERIOD = 512


def _fade(t: np.ndarray) -> np.ndarray:
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


@dataclass(frozen=True)
class Texture:
    """Procedural ground texture (see module doc).

    Attributes:
        seed: hash seed (an int).
        octaves: number of octaves.
        coarsest: wavelength of the first octave, metres.
        persistence: amplitude ratio between successive octaves.
        shade_weight: weight of the hillshade in the final radiance (0..1).
    """

    seed: int = 0
    octaves: int = 7
    coarsest: float = 400.0
    persistence: float = 0.7
    shade_weight: float = 0.35

    def _tables(self) -> np.ndarray:
        tab = getattr(self, "_tab", None)
        if tab is None:
            rng = np.random.default_rng([int(self.seed), 7919])
            tab = rng.random((self.octaves, _PERIOD * _PERIOD), dtype=np.float32)
            object.__setattr__(self, "_tab", tab)
        return tab

    def noise(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Multi-octave value noise in [0, 1] at local metric coordinates (m).

        Octave ``k`` has wavelength ``coarsest / 2^k``; its lattice values come from a random
        table of ``512 x 512`` cells (seeded), so each octave repeats after 512 wavelengths.
        """
        return self._noise(x, y)[0]

    def _noise(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(all octaves, first three octaves) value noise, each in [0, 1]."""
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        tab = self._tables()
        total = np.zeros(np.broadcast(x, y).shape)
        low = total
        amp, norm, norm_low = 1.0, 0.0, 1.0
        mask = _PERIOD - 1
        shift = _PERIOD.bit_length() - 1
        for k in range(self.octaves):
            inv_lam = (2.0**k) / self.coarsest
            u = x * inv_lam
            v = y * inv_lam
            iu = np.floor(u)
            iv = np.floor(v)
            fu = _fade(u - iu)
            fv = _fade(v - iv)
            i0 = iu.astype(np.int64) & mask  # two's complement: a true modulo for negatives
            j0 = iv.astype(np.int64) & mask
            i1 = (i0 + 1) & mask
            j1 = (j0 + 1) & mask
            i0 <<= shift
            i1 <<= shift
            t = tab[k]
            v00 = t.take(i0 | j0)
            v10 = t.take(i1 | j0)
            v01 = t.take(i0 | j1)
            v11 = t.take(i1 | j1)
            a = v00 + (v10 - v00) * fu
            a += (v01 + (v11 - v01) * fu - a) * fv
            total += amp * a
            norm += amp
            amp *= self.persistence
            if k == min(2, self.octaves - 1):
                low, norm_low = total.copy(), norm
        return total / norm, low / norm_low

    def radiance(self, terrain: Terrain, lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
        """Ground radiance 0..255 (float) at WGS84 lon/lat (deg); NaN for NaN input."""
        x, y = terrain.local_xy(lon, lat)
        gx, gy = terrain.gradient_xy(x, y)
        return self.radiance_xy(x, y, gx, gy)

    def radiance_xy(
        self, x: np.ndarray, y: np.ndarray, gx: np.ndarray, gy: np.ndarray
    ) -> np.ndarray:
        """Radiance 0..255 at local metric coordinates with the terrain gradient there."""
        full, low = self._noise(x, y)
        # contrast-stretched fractal detail + a patchwork of flat "fields" with sharp borders
        # (the low octaves quantised to 5 levels)
        detail = np.clip(0.5 + 2.0 * (full - 0.5), 0.0, 1.0)
        fields = np.floor(np.clip(0.5 + 2.0 * (low - 0.5), 0.0, 0.999) * 5.0) / 4.0
        tex = 0.55 * detail + 0.45 * fields
        az, el = math.radians(135.0), math.radians(45.0)
        sun = np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])
        norm = np.sqrt(gx * gx + gy * gy + 1.0)
        shade = np.clip((-gx * sun[0] - gy * sun[1] + sun[2]) / norm, 0.0, 1.0)
        w = self.shade_weight
        return 255.0 * ((1.0 - w) * tex + w * shade)

    def to_dict(self) -> dict[str, float | int]:
        """JSON-able parameters."""
        return {"seed": self.seed, "octaves": self.octaves, "coarsest_m": self.coarsest,
                "persistence": self.persistence, "shade_weight": self.shade_weight}


def render_image(
    model: PushbroomModel,
    terrain: Terrain,
    texture: Texture,
    *,
    chunk_lines: int = 64,
    coarse: int = 8,
    feedback: Feedback | None = None,
) -> np.ndarray:
    """Render the image of ``model`` over ``terrain``: ``uint8`` array (height, width).

    Every pixel centre is intersected exactly with the terrain (to 0.1 mm): the distance along its
    ray is first interpolated from an exact intersection on a grid of every ``coarse``-th pixel
    (one pose per line), then refined per pixel by the secant iteration of
    :func:`.sensor.intersect_surface`. Pixels whose ray does not converge are 0.
    """
    fb = ensure_feedback(feedback)
    w, h = model.width, model.height
    out = np.zeros((h, w), np.uint8)
    samples = np.arange(w) + 0.5
    cs = np.unique(np.r_[np.arange(0, w, coarse), w - 1])  # coarse sample indices
    h_mean = terrain.mean_height()
    for r0 in range(0, h, chunk_lines):
        fb.check_cancel()
        r1 = min(h, r0 + chunk_lines)
        lines = np.arange(r0, r1) + 0.5
        o, d = model.lines_of_sight_grid(samples, lines)  # (nl, 3), (nl, w, 3)
        nl = r1 - r0
        cl = np.unique(np.r_[np.arange(0, nl, coarse), nl - 1])
        oc = np.repeat(o[cl], cs.size, axis=0)
        dc = d[np.ix_(cl, cs)].reshape(-1, 3)
        *_, tc = intersect_surface(oc, dc, terrain, tol_m=1e-4, h_start=h_mean,
                                   return_distance=True)
        tc = tc.reshape(cl.size, cs.size)
        # bilinear interpolation of the distances onto every pixel (separable)
        t_rows = np.empty((cl.size, w))
        for k in range(cl.size):
            t_rows[k] = np.interp(np.arange(w), cs, tc[k])
        kk = np.clip(np.searchsorted(cl, np.arange(nl), side="right") - 1, 0, max(cl.size - 2, 0))
        if cl.size > 1:
            wgt = ((np.arange(nl) - cl[kk]) / (cl[kk + 1] - cl[kk]))[:, None]
            t_all = t_rows[kk] * (1.0 - wgt) + t_rows[kk + 1] * wgt
        else:
            t_all = np.repeat(t_rows, nl, axis=0)
        val, ok = _refine_radiance(np.repeat(o, w, axis=0), d.reshape(-1, 3), t_all.ravel(),
                                   terrain, texture)
        val = np.where(ok, val, 0.0)
        out[r0:r1] = np.clip(np.rint(val), 0, 255).astype(np.uint8).reshape(nl, w)
        fb.set_progress(100.0 * r1 / h)
    return out


def _refine_radiance(
    origin: np.ndarray,
    direction: np.ndarray,
    t: np.ndarray,
    terrain: Terrain,
    texture: Texture,
    tol_m: float = 1e-4,
    max_steps: int = 8,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact ray/terrain intersection from close distances ``t`` (m), and the radiance there.

    Newton steps along the rays on ``g(t) = h(X(t)) - terrain(lon, lat)`` with the analytic
    terrain gradient; each evaluation also gives what the radiance needs (the gradient), so a
    pixel whose first Newton step lands within ``tol_m`` costs two terrain evaluations.
    Returns (radiance 0..255, converged); non-converged pixels have radiance NaN.
    """
    n = t.size
    val = np.full(n, np.nan)
    conv = np.zeros(n, bool)
    idx = np.arange(n)
    t = t.copy()
    for step in range(max_steps + 1):
        p = origin[idx] + t[idx, None] * direction[idx]
        lon, lat, hp = ecef_to_geodetic(p[:, 0], p[:, 1], p[:, 2])
        x, y = terrain.local_xy(lon, lat)
        hz, gx, gy = terrain.height_and_gradient_xy(x, y)
        g = hp - hz
        done = np.abs(g) <= tol_m
        if step > 0 or np.all(done):
            # converged pixels: radiance from this evaluation
            k = idx[done]
            val[k] = texture.radiance_xy(x[done], y[done], gx[done], gy[done])
            conv[k] = True
        else:
            done = np.zeros(idx.size, bool)  # always take one Newton step first
        keep = ~done & np.isfinite(g)
        if not np.any(keep):
            break
        d = direction[idx[keep]]
        lam, phi = np.radians(lon[keep]), np.radians(lat[keep])
        sl, cl, sp, cp = np.sin(lam), np.cos(lam), np.sin(phi), np.cos(phi)
        de = -sl * d[:, 0] + cl * d[:, 1]
        dn = -sp * cl * d[:, 0] - sp * sl * d[:, 1] + cp * d[:, 2]
        du = cp * cl * d[:, 0] + cp * sl * d[:, 1] + sp * d[:, 2]
        idx = idx[keep]
        t[idx] = t[idx] - g[keep] / (du - gx[keep] * de - gy[keep] * dn)
    return val, conv


def render_orthophoto(
    terrain: Terrain,
    texture: Texture,
    geotransform: tuple[float, float, float, float, float, float],
    shape: tuple[int, int],
    crs: int | str = 4326,
    *,
    feedback: Feedback | None = None,
) -> np.ndarray:
    """Truth orthophoto ``uint8`` (rows, cols) on a grid: radiance at the pixel centres.

    ``geotransform``: GDAL (pixel-is-area), ``shape``: (rows, cols), ``crs``: the grid's CRS
    (EPSG code or string; converted to WGS84 lon/lat with pyproj). Computed in row blocks.
    """
    fb = ensure_feedback(feedback)
    rows, cols = shape
    g = geotransform
    out = np.empty((rows, cols), np.uint8)
    geographic = crs in (4326, "EPSG:4326", 4979, "EPSG:4979")
    tr = None if geographic else transformer(crs, 4326)
    step = max(1, (1 << 17) // max(cols, 1))
    jj = np.arange(cols) + 0.5
    for r0 in range(0, rows, step):
        fb.check_cancel()
        r1 = min(rows, r0 + step)
        j2, i2 = np.meshgrid(jj, np.arange(r0, r1) + 0.5)
        x = g[0] + j2 * g[1] + i2 * g[2]
        y = g[3] + j2 * g[4] + i2 * g[5]
        if tr is None:
            lon, lat = x, y
        else:
            lon, lat = (np.asarray(v) for v in tr.transform(x, y))
        val = texture.radiance(terrain, lon, lat)
        out[r0:r1] = np.clip(np.rint(val), 0, 255).astype(np.uint8)
        fb.set_progress(100.0 * r1 / rows)
    return out


def ortho_grid(
    bounds: tuple[float, float, float, float], gsd_m: float
) -> tuple[tuple[float, float, float, float, float, float], tuple[int, int]]:
    """EPSG:4326 grid over ``bounds`` (min_lon, min_lat, max_lon, max_lat) with pixels of about
    ``gsd_m`` metres in both directions: (geotransform, (rows, cols))."""
    lo0, la0, lo1, la1 = bounds
    lat_c = 0.5 * (la0 + la1)
    dlat = gsd_m / 111_132.0
    dlon = gsd_m / (111_320.0 * math.cos(math.radians(lat_c)))
    cols = max(1, int(math.ceil((lo1 - lo0) / dlon)))
    rows = max(1, int(math.ceil((la1 - la0) / dlat)))
    return (lo0, dlon, 0.0, la1, 0.0, -dlat), (rows, cols)
