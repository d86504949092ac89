"""Multi-view tracks: RPC triangulation with per-image affine bias compensation, robust filter.

Triangulation
    Each track (one ground point seen in ``n >= 2`` images) gets the ground point ``X = (lon,
    lat, h)`` minimising ``sum_k w_k |RPC_k(X) - o_k'|^2`` over its observations ``o_k'``: the
    core's multi-image forward intersection (:mod:`egsm.core.intersection`: Gauss-Newton on ECEF
    points, vectorised over tracks, Jacobians by central differences of the RPCs along east,
    north, up; a few iterations from the matcher's own ground estimate).

Bias compensation (the RFM affine model of Grodecki & Dial 2003, as the paper's RFM block
adjustment, Section III)
    The observations of image ``k`` are corrected by ``o' = o + Delta_k(o)`` with
    ``Delta_k = c0 + c1 s_n + c2 l_n`` per coordinate (``s_n, l_n``: image coordinates centred on
    the image and divided by half its larger side); one image (the one with the most
    observations) is held fixed as the gauge, images with fewer than :data:`MIN_OBS_AFFINE`
    observations get a shift only. ``Delta`` and the ground points are solved by alternation:
    triangulate, fit each image's ``Delta`` increment to its residuals by weighted least squares
    (Huber weights), repeat until the corrections change by less than 1e-4 px. Between two
    images only the component across the epipolar lines is observable; the along-epipolar part
    is absorbed by the heights (and left at 0).

Robust filter
    Satellite RPCs also carry smooth non-affine errors (attitude jitter, CCD deformation: the
    reason for the EGSM). A mismatch is therefore judged against its neighbours, not against 0:
    per image, the residual vector of each observation minus the component-wise median of its
    ``n_neighbours`` nearest observations (a local smooth error field) must stay within
    ``k_sigma`` robust standard deviations (1.4826 MAD of these differences, over the block)
    and ``min_px`` (whichever is larger), and the residual itself within ``max_residual_px``.
    Each round removes one observation per failing track: the one whose leave-one-out
    triangulation leaves clearly the smallest residual of the others (a two-view track, or one
    whose wrong observation cannot be identified, is dropped); the block is then re-solved,
    until nothing fails.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .. import intersection
from ..geodesy import ecef_to_geodetic, geodetic_to_ecef
from ..rpc.model import RPCModel

#: Images with fewer observations than this get a shift-only bias correction.
MIN_OBS_AFFINE = 12

#: Huber threshold of the bias fit, in robust standard deviations.
HUBER_K = 2.0


def triangulate(
    models: Sequence[RPCModel],
    track: np.ndarray,
    image: np.ndarray,
    s: np.ndarray,
    l: np.ndarray,  # noqa: E741
    lon0: np.ndarray,
    lat0: np.ndarray,
    h0: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    n_iter: int = 6,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares ground points of tracks (module docstring): the core's multi-image forward
    intersection (:func:`egsm.core.intersection.triangulate`) in geodetic coordinates.

    Args:
        models: the RPC of every image; track, image: (m,) track and image index of each
            observation; s, l: (m,) observations (GDAL px); lon0, lat0, h0: (n_tracks,) start
            (WGS84 deg, ellipsoidal m).
        weights: (m,) observation weights (default 1).
        n_iter: at most this many Gauss-Newton steps (stops earlier below 0.1 mm).

    Returns:
        (lon, lat, h, res_s, res_l): ground points (tracks with < 2 observations keep their
        start) and residuals ``RPC(X) - observation`` (px).
    """
    x, y, z = geodetic_to_ecef(lon0, lat0, h0)
    X0 = np.stack([np.ravel(x), np.ravel(y), np.ravel(z)], axis=1)
    X, res = intersection.triangulate(models, track, image, s, l, X0=X0, weights=weights,
                                      n_iter=n_iter, tol_m=1e-4)
    lon, lat, h = ecef_to_geodetic(X[:, 0], X[:, 1], X[:, 2])
    return np.asarray(lon), np.asarray(lat), np.asarray(h), res[:, 0].copy(), res[:, 1].copy()


@dataclass(frozen=True)
class TrackSolution:
    """Result of :func:`solve_tracks`.

    Per track: ``lon``, ``lat``, ``h`` (WGS84 deg, ellipsoidal m), ``keep``. Per observation:
    ``res_s``, ``res_l`` residuals ``RPC(X) - (o + Delta(o))`` after the bias compensation (px),
    ``local_s``, ``local_l`` the same minus the median of the neighbours, ``keep``. ``bias``:
    (n_images, 2, 3) affine corrections ``Delta`` (rows sample, line; columns c0, c1, c2, px);
    ``gauge``: index of the fixed image; ``sigma_local``: robust standard deviation of the local
    residual components (px); ``rounds``: filter rounds; ``removed``: observations removed.
    """

    lon: np.ndarray
    lat: np.ndarray
    h: np.ndarray
    track_keep: np.ndarray
    res_s: np.ndarray
    res_l: np.ndarray
    local_s: np.ndarray
    local_l: np.ndarray
    obs_keep: np.ndarray
    bias: np.ndarray
    gauge: int
    sigma_local: float
    rounds: int
    removed: int


def _normalised(models: Sequence[RPCModel], image: np.ndarray, s: np.ndarray, l: np.ndarray):  # noqa: E741
    w = np.array([m.raster_size()[0] for m in models], float)[image]
    hh = np.array([m.raster_size()[1] for m in models], float)[image]
    half = 0.5 * np.maximum(w, hh)
    return (s - 0.5 * w) / half, (l - 0.5 * hh) / half


def _apply_bias(bias: np.ndarray, image: np.ndarray, sn: np.ndarray, ln: np.ndarray):
    b = bias[image]
    ds = b[:, 0, 0] + b[:, 0, 1] * sn + b[:, 0, 2] * ln
    dl = b[:, 1, 0] + b[:, 1, 1] * sn + b[:, 1, 2] * ln
    return ds, dl


def _local_residuals(image, s, l, rs, rl, n_img, k):  # noqa: E741
    """Residual minus the component-wise median of its k nearest neighbours (same image)."""
    out_s = np.full(s.size, np.nan)
    out_l = np.full(s.size, np.nan)
    for im in range(n_img):
        g = np.flatnonzero(image == im)
        if g.size == 0:
            continue
        if g.size <= 3:
            out_s[g] = rs[g] - np.median(rs[g])
            out_l[g] = rl[g] - np.median(rl[g])
            continue
        kk = min(k, g.size - 1)
        tree = cKDTree(np.column_stack([s[g], l[g]]))
        _, nb = tree.query(np.column_stack([s[g], l[g]]), k=kk + 1)
        nb = nb[:, 1:]  # drop the point itself
        out_s[g] = rs[g] - np.median(rs[g][nb], axis=1)
        out_l[g] = rl[g] - np.median(rl[g][nb], axis=1)
    return out_s, out_l


def solve_tracks(
    models: Sequence[RPCModel],
    track: np.ndarray,
    image: np.ndarray,
    s: np.ndarray,
    l: np.ndarray,  # noqa: E741
    lon0: np.ndarray,
    lat0: np.ndarray,
    h0: np.ndarray,
    *,
    k_sigma: float = 4.0,
    min_px: float = 0.5,
    max_residual_px: float = 5.0,
    n_neighbours: int = 8,
    max_rounds: int = 6,
    compensate: bool = True,
) -> TrackSolution:
    """Triangulate tracks with bias compensation and remove mismatches (module docstring).

    Args:
        models: RPC per image; track, image, s, l: observations (m,); lon0, lat0, h0: (n,) start.
        k_sigma, min_px: local-consistency threshold ``max(k_sigma * sigma_local, min_px)``.
        max_residual_px: absolute residual limit after the bias compensation.
        n_neighbours: neighbours defining the local error field.
        max_rounds: filter rounds.
        compensate: solve the per-image affine bias (False: plain RPC triangulation).
    """
    n_img = len(models)
    n_t = lon0.size
    track = np.asarray(track, np.int64)
    image = np.asarray(image, np.int64)
    sn, ln = _normalised(models, image, s, l)
    counts = np.bincount(image, minlength=n_img)
    gauge = int(np.argmax(counts))
    keep = np.ones(track.size, bool)
    bias = np.zeros((n_img, 2, 3))
    lon, lat, h = lon0.astype(float), lat0.astype(float), h0.astype(float)
    removed = 0
    rounds = 0
    rs = rl = loc_s = loc_l = np.full(track.size, np.nan)
    sigma_local = float("nan")
    for rounds in range(1, max_rounds + 1):  # noqa: B007 - reported
        # tracks with < 2 kept observations are dropped
        nv = np.bincount(track[keep], minlength=n_t)
        keep &= nv[track] >= 2
        idx = np.flatnonzero(keep)
        if idx.size == 0:
            break
        weights = np.ones(idx.size)
        for _outer in range(12):
            ds, dl = _apply_bias(bias, image[idx], sn[idx], ln[idx])
            lon, lat, h, r_s, r_l = triangulate(
                models, track[idx], image[idx], s[idx] + ds, l[idx] + dl, lon, lat, h,
                weights=weights, n_iter=4)
            if not compensate:
                break
            # residual r = RPC(X) - o'; the increment delta makes o' + delta closer to RPC(X)
            mag = np.hypot(r_s, r_l)
            fin = np.isfinite(mag)
            scale = 1.4826 * np.median(mag[fin]) + 1e-6 if fin.any() else 1.0
            weights = np.where(fin, np.minimum(1.0, HUBER_K * scale / np.maximum(mag, 1e-12)), 0.0)
            change = 0.0
            for im in range(n_img):
                if im == gauge:
                    continue
                g = np.flatnonzero((image[idx] == im) & fin)
                if g.size == 0:
                    continue
                w = weights[g]
                if g.size >= MIN_OBS_AFFINE:
                    a = np.column_stack([np.ones(g.size), sn[idx][g], ln[idx][g]])
                else:
                    a = np.ones((g.size, 1))
                aw = a * w[:, None]
                nmat = aw.T @ a + 1e-9 * np.eye(a.shape[1])
                cs = np.linalg.solve(nmat, aw.T @ r_s[g])
                cl = np.linalg.solve(nmat, aw.T @ r_l[g])
                bias[im, 0, : a.shape[1]] += cs
                bias[im, 1, : a.shape[1]] += cl
                change = max(change, float(np.max(np.abs(np.r_[cs, cl]))))
            if change < 1e-4:
                break
        ds, dl = _apply_bias(bias, image[idx], sn[idx], ln[idx])
        lon, lat, h, r_s, r_l = triangulate(models, track[idx], image[idx], s[idx] + ds,
                                            l[idx] + dl, lon, lat, h, n_iter=3)
        rs = np.full(track.size, np.nan)
        rl = np.full(track.size, np.nan)
        rs[idx], rl[idx] = r_s, r_l
        loc_s = np.full(track.size, np.nan)
        loc_l = np.full(track.size, np.nan)
        loc_s[idx], loc_l[idx] = _local_residuals(image[idx], s[idx], l[idx], r_s, r_l, n_img,
                                                  n_neighbours)
        bad_mag = np.hypot(loc_s, loc_l)
        mags = bad_mag[idx][np.isfinite(bad_mag[idx])]
        # 1.4826 x median length: exact for residuals along one direction (two-view tracks:
        # across the epipolar lines), 1.75x conservative for isotropic 2-D residuals
        sigma_local = float(1.4826 * np.median(mags)) if mags.size else 0.0
        thr = max(k_sigma * sigma_local, min_px)
        too_far = np.hypot(rs, rl) > max_residual_px
        bad = keep & (~np.isfinite(bad_mag) | (bad_mag > thr) | too_far)
        if not bad.any():
            break
        worst = _worst_observations(models, track, image, s, l, keep, bad, bias, sn, ln,
                                    lon, lat, h, thr)
        keep[worst] = False
        removed += int(worst.size)
    nv = np.bincount(track[keep], minlength=n_t)
    keep &= nv[track] >= 2
    track_keep = np.bincount(track[keep], minlength=n_t) >= 2
    lon = np.where(track_keep, lon, np.nan)
    lat = np.where(track_keep, lat, np.nan)
    h = np.where(track_keep, h, np.nan)
    return TrackSolution(lon, lat, h, track_keep, rs, rl, loc_s, loc_l, keep, bias, gauge,
                         sigma_local, rounds, removed)


def _worst_observations(models, track, image, s, l, keep, bad, bias, sn, ln, lon, lat, h,  # noqa: E741
                        thr):
    """One observation to remove per failing track (a track with a ``bad`` observation).

    Two-view tracks lose both (a mismatch cannot be told from its partner). With three views
    or more, the observation whose removal leaves the smallest RMS residual of the others
    (leave-one-out triangulation, all candidate subsets at once) goes: least-squares residuals
    spread an error over the track, so the largest residual is not always the wrong one. If
    another subset is within ``thr / 2`` of the best, the wrong observation is not identifiable
    and the track goes.
    """
    n_t = lon.size
    nv = np.bincount(track[keep], minlength=n_t)
    failing = np.zeros(n_t, bool)
    failing[track[bad]] = True
    two = failing & (nv <= 2)
    out = [np.flatnonzero(keep & two[track])]
    multi = np.flatnonzero(failing & (nv >= 3))
    if multi.size:
        rows = np.flatnonzero(keep & np.isin(track, multi))
        rows = rows[np.argsort(track[rows], kind="stable")]
        tr = track[rows]
        # candidate c excludes row rows[c]; its sub-track holds the other rows of the track
        start = np.r_[0, np.flatnonzero(tr[1:] != tr[:-1]) + 1]
        counts = np.diff(np.r_[start, tr.size])
        cand_track = np.repeat(np.arange(start.size), counts)  # index into `start`
        sub_obs, sub_id = [], []
        for c in range(rows.size):  # sizes are small (views per track), vectorise below
            g = cand_track[c]
            members = np.arange(start[g], start[g] + counts[g])
            members = members[members != c]
            sub_obs.append(members)
            sub_id.append(np.full(members.size, c))
        so = np.concatenate(sub_obs)
        sid = np.concatenate(sub_id)
        r_rows = rows[so]
        ds, dl = _apply_bias(bias, image[r_rows], sn[r_rows], ln[r_rows])
        t_of = track[rows]
        _, _, _, rs, rl = triangulate(models, sid, image[r_rows], s[r_rows] + ds, l[r_rows] + dl,
                                      lon[t_of], lat[t_of], h[t_of], n_iter=4)
        e2 = np.nan_to_num(rs * rs + rl * rl, nan=1e12)
        rms = np.sqrt(np.bincount(sid, weights=e2, minlength=rows.size)
                      / np.maximum(np.bincount(sid, minlength=rows.size), 1))
        # per track, the candidate with the smallest remaining RMS, if it stands out: when
        # the second best is as good, the error is not identifiable (e.g. an error along the
        # epipolar lines of a three-view along-track stereo: every two-view remainder absorbs
        # it) and the whole track goes
        order = np.lexsort((rms, cand_track))
        ct = cand_track[order]
        first = np.flatnonzero(np.r_[True, ct[1:] != ct[:-1]])
        best = rms[order[first]]
        second = rms[order[first + 1]]  # every track here has >= 3 candidates
        clear = second - best > 0.5 * thr
        out.append(rows[order[first[clear]]])
        ambiguous = np.unique(track[rows[order[first[~clear]]]])
        out.append(rows[np.isin(track[rows], ambiguous)])
    return np.concatenate(out)


def track_rms(track: np.ndarray, keep: np.ndarray, rs: np.ndarray, rl: np.ndarray,
              n_tracks: int) -> np.ndarray:
    """RMS residual (px) of each track's kept observations (NaN for empty tracks)."""
    e2 = np.where(keep, rs * rs + rl * rl, 0.0)
    num = np.bincount(track, weights=np.nan_to_num(e2), minlength=n_tracks)
    cnt = np.bincount(track, weights=keep.astype(float), minlength=n_tracks)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, np.sqrt(num / np.maximum(cnt, 1.0)), math.nan)
