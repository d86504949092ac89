"""Real tie-point blocks: readers of published tie-point sets and an honest held-out evaluation.

Readers (each returns a :class:`~.block.Block` ready for :func:`~.core.adjust_block`):

- :func:`read_satnerf_block`: a Sat-NeRF / DFC2019 crop set (``rpcs_raw/*.json`` vendor RPCs
  shifted to each crop, ``rpcs_ba_v2/*.json`` the published bundle-adjusted RPCs whose
  ``keypoints`` (``2d_coordinates`` ``[x, y]`` + ``pts3d_indices``) are the tie observations,
  ``rpcs_ba_v2/pts3d.npy`` the published ECEF tie points). :func:`read_satnerf_reference`
  gives the published adjustment (RPCs + points) to compare with.
- :func:`read_pairwise_matches` / :func:`read_sat_bundleadjust_block`: pairwise matches
  ``img_i,x_i,y_i,img_j,x_j,y_j`` (sat-bundleadjust ``predefined_matches`` joined with their
  keypoints) chained into multi-image tracks (connected components of the match graph over
  keypoints identified by image and coordinates); tracks holding two different keypoints of
  one image are inconsistent and dropped (counted in ``Block.drops``).

Pixel convention of both sources: ``x`` = column, ``y`` = row, 0-based pixel *centres* (OpenCV
keypoints, the rpcm/s2p convention, the same as raw RPC offsets), so GDAL pixel = value +
:data:`~egsm.core.conventions.RPC_PIXEL_SHIFT`.

Evaluation (no ground truth needed):

- :func:`triangulate`: multi-image forward intersection with any models having
  ``project(lon, lat, h) -> (sample, line)`` (:func:`egsm.core.intersection.triangulate`,
  re-exported).
- :func:`tie_residuals`: every tie point triangulated with given models (raw or reference
  RPCs, adjusted models), residual norms per observation.
- :func:`held_out_evaluation`: adjust without a random ``fraction`` of the tie points, then
  triangulate each left-out point from all but one of its images and measure the reprojection
  error in the remaining one (each of its images in turn; points seen by >= 3 images;
  evaluations whose remaining rays converge by less than ``min_angle_deg`` are counted and
  dropped: :func:`ray_angles`).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from ..conventions import RPC_PIXEL_SHIFT
from ..errors import InputError
from ..feedback import Feedback, ensure_feedback
from ..geodesy import ecef_to_geodetic
from ..intersection import project_lin_models, project_models, triangulate
from .block import Block, BlockImage, _floats, _read_csv

__all__ = [
    "ErrorStats", "HeldOutErrors", "HeldOutResult", "SatnerfReference", "error_stats",
    "held_out_errors", "held_out_evaluation", "ray_angles", "read_pairwise_matches",
    "read_sat_bundleadjust_block", "read_satnerf_block", "read_satnerf_reference",
    "subsample_points", "tie_residuals", "triangulate",
]

#: Sub-folders of a Sat-NeRF crop set: vendor RPCs and the published bundle adjustment.
SATNERF_RPC_DIRS = {"raw": "rpcs_raw", "ba": "rpcs_ba_v2"}


# ------------------------------------------------------------------------------------------------
# statistics
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ErrorStats:
    """Statistics of reprojection error norms (px): count, median, RMS, 90th percentile, mean,
    max."""

    n: int
    median: float
    rms: float
    p90: float
    mean: float
    max: float

    def as_dict(self) -> dict[str, float]:
        """JSON-able."""
        return {"n": self.n, "median_px": self.median, "rms_px": self.rms, "p90_px": self.p90,
                "mean_px": self.mean, "max_px": self.max}


def error_stats(err: np.ndarray) -> ErrorStats:
    """:class:`ErrorStats` of the finite values of ``err`` (px)."""
    e = np.asarray(err, float).ravel()
    e = e[np.isfinite(e)]
    if e.size == 0:
        return ErrorStats(0, math.nan, math.nan, math.nan, math.nan, math.nan)
    return ErrorStats(int(e.size), float(np.median(e)), float(np.sqrt(np.mean(e * e))),
                      float(np.percentile(e, 90)), float(np.mean(e)), float(np.max(e)))


# ------------------------------------------------------------------------------------------------
# Sat-NeRF / DFC2019 crop sets
# ------------------------------------------------------------------------------------------------
def _load_json(path: str) -> dict[str, Any]:
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot read the Sat-NeRF JSON ({exc}).") from exc
    if not isinstance(data, dict) or "rpc" not in data:
        raise InputError(f"{path}: not a Sat-NeRF/rpcm image JSON (no 'rpc' entry).")
    return data


def _rpc_dir(folder: str, rpcs: str) -> str:
    sub = SATNERF_RPC_DIRS.get(rpcs, rpcs)
    path = sub if os.path.isabs(sub) else os.path.join(folder, sub)
    if not os.path.isdir(path):
        raise InputError(f"{folder}: no RPC folder {sub!r} (rpcs={rpcs!r}); a Sat-NeRF crop set "
                         f"has {sorted(SATNERF_RPC_DIRS.values())}.")
    return path


def _json_files(path: str) -> list[str]:
    files = sorted(f for f in os.listdir(path) if f.lower().endswith(".json"))
    if not files:
        raise InputError(f"{path}: no image JSON (*.json) in the folder.")
    return files


def read_satnerf_block(
    folder: str | os.PathLike[str],
    *,
    rpcs: str = "raw",
    keypoints: str = "ba",
    sigma_px: float = 1.0,
    sensor: str = "WV03",
) -> Block:
    """A Sat-NeRF / DFC2019 crop set as a tie-point block (module docstring).

    Args:
        folder: the set (e.g. ``worldview3/dfc2019_jax068_satnerf``).
        rpcs: RPCs attached to the images: "raw" (vendor, ``rpcs_raw``), "ba" (the published
            adjustment, ``rpcs_ba_v2``) or a sub-folder name.
        keypoints: folder whose JSONs hold the ``keypoints`` (default the "ba" folder, the only
            one that has them); must name the same images.
        sigma_px: a priori sigma of every image observation (px).
        sensor: camera name of every image (one camera: shared additional parameters).

    Returns:
        A :class:`Block` with tie points only (ids ``t<index into pts3d.npy>``), images named by
        the JSON file stem, sizes from the JSONs; observations in GDAL pixels (x + 0.5, y + 0.5).

    Raises:
        InputError: missing folders/files, JSONs without keypoints, images of the keypoint
        folder without an RPC, malformed keypoint arrays.
    """
    from ..rpc.model import RPCModel

    folder = os.fspath(folder)
    if not os.path.isdir(folder):
        raise InputError(f"{folder}: not a Sat-NeRF crop set folder (expected "
                         f"{sorted(SATNERF_RPC_DIRS.values())} inside).")
    rdir = _rpc_dir(folder, rpcs)
    kdir = _rpc_dir(folder, keypoints)
    images: list[BlockImage] = []
    for f in _json_files(rdir):
        p = os.path.join(rdir, f)
        meta = _load_json(p)
        rpc = RPCModel.read(p)
        w, h = int(meta.get("width") or rpc.width), int(meta.get("height") or rpc.height)
        images.append(BlockImage(os.path.splitext(f)[0], sensor, p, rpc, None, w, h))
    known = {im.image_id for im in images}
    pts, ims, xs, ys = [], [], [], []
    for f in _json_files(kdir):
        iid = os.path.splitext(f)[0]
        p = os.path.join(kdir, f)
        kp = _load_json(p).get("keypoints")
        if not isinstance(kp, dict) or "2d_coordinates" not in kp or "pts3d_indices" not in kp:
            raise InputError(f"{p}: no 'keypoints' with '2d_coordinates' and 'pts3d_indices'; "
                             f"give keypoints= the folder of the adjusted JSONs.")
        if iid not in known:
            raise InputError(f"{p}: image {iid!r} has keypoints but no RPC in {rdir}.")
        xy = np.asarray(kp["2d_coordinates"], float).reshape(-1, 2) if kp[
            "2d_coordinates"] else np.zeros((0, 2))
        idx = np.asarray(kp["pts3d_indices"], dtype=np.int64).ravel()
        if xy.shape[0] != idx.size:
            raise InputError(f"{p}: {xy.shape[0]} keypoints but {idx.size} pts3d_indices.")
        pts.append(idx)
        ims.append(np.full(idx.size, iid, dtype=object))
        xs.append(xy[:, 0])
        ys.append(xy[:, 1])
    idx = np.concatenate(pts) if pts else np.zeros(0, np.int64)
    if idx.size == 0:
        raise InputError(f"{kdir}: the JSONs hold no keypoint.")
    pid = np.char.add("t", idx.astype(str))
    blk = Block(images, pid, np.concatenate(ims), np.concatenate(xs) + RPC_PIXEL_SHIFT,
                np.concatenate(ys) + RPC_PIXEL_SHIFT, float(sigma_px), folder=folder)
    blk.messages.append(f"Sat-NeRF set {os.path.basename(folder)}: {len(images)} images "
                        f"({rpcs} RPCs), {np.unique(idx).size} tie points, {idx.size} "
                        "observations")
    return blk


@dataclass
class SatnerfReference:
    """The published adjustment of a Sat-NeRF set: adjusted RPCs per image and the tie points
    (``point_id`` as in :func:`read_satnerf_block`, WGS84 lon/lat deg, ellipsoidal h m,
    ``ecef`` (n, 3) m)."""

    rpcs: dict[str, Any]
    point_id: np.ndarray
    lon: np.ndarray
    lat: np.ndarray
    h: np.ndarray
    ecef: np.ndarray


def read_satnerf_reference(folder: str | os.PathLike[str], *, rpcs: str = "ba",
                           points: str = "pts3d.npy") -> SatnerfReference:
    """The published bundle adjustment of a Sat-NeRF set (RPCs of ``rpcs`` and its
    ``pts3d.npy``: (n, 3) ECEF metres, row k = tie point ``t<k>``)."""
    from ..rpc.model import RPCModel

    folder = os.fspath(folder)
    rdir = _rpc_dir(folder, rpcs)
    models = {os.path.splitext(f)[0]: RPCModel.read(os.path.join(rdir, f))
              for f in _json_files(rdir)}
    p = os.path.join(rdir, points)
    try:
        X = np.load(p)
    except (OSError, ValueError) as exc:
        raise InputError(f"{p}: cannot read the published tie points ({exc}).") from exc
    X = np.asarray(X, float)
    if X.ndim != 2 or X.shape[1] != 3:
        raise InputError(f"{p}: expected an (n, 3) ECEF array, got shape {X.shape}.")
    lon, lat, h = (np.asarray(v) for v in ecef_to_geodetic(X[:, 0], X[:, 1], X[:, 2]))
    ids = np.char.add("t", np.arange(X.shape[0]).astype(str))
    return SatnerfReference(models, ids, lon, lat, h, X)


# ------------------------------------------------------------------------------------------------
# pairwise matches (sat-bundleadjust)
# ------------------------------------------------------------------------------------------------
MATCH_COLUMNS = ("img_i", "x_i", "y_i", "img_j", "x_j", "y_j")


def _image_stem(name: str) -> str:
    base = os.path.basename(name.strip())
    for ext in (".tif", ".tiff", ".ntf", ".rpc", ".txt", ".json"):
        if base.lower().endswith(ext):
            return base[: -len(ext)]
    return base


def _sensor_of(stem: str) -> str:
    """Camera of a Planet/SkySat scene name ``YYYYMMDD_HHMMSS_ssc<N>d<D>_<frame>_...``:
    ``ssc<N>d<D>`` (satellite + detector), else "sensor"."""
    for tok in stem.split("_"):
        if tok.startswith("ss") and "d" in tok[2:]:
            return tok
    return "sensor"


def _tracks(keys_i: np.ndarray, keys_j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Connected components of the match graph: (unique keypoint keys, component label)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    uniq, inv = np.unique(np.concatenate([keys_i, keys_j]), return_inverse=True)
    n = keys_i.size
    g = coo_matrix((np.ones(n), (inv[:n], inv[n:])), shape=(uniq.size, uniq.size))
    _, lab = connected_components(g, directed=False)
    return uniq, lab


def read_pairwise_matches(
    path: str | os.PathLike[str],
    rpc_dir: str | os.PathLike[str],
    *,
    rpc_suffix: str = ".rpc",
    sigma_px: float = 1.0,
    decimals: int = 3,
    image_size: tuple[int, int] | dict[str, tuple[int, int]] | None = None,
) -> Block:
    """Pairwise matches ``img_i,x_i,y_i,img_j,x_j,y_j`` chained into a tie-point block.

    Args:
        path: the CSV (``#`` comment lines allowed; header with :data:`MATCH_COLUMNS`);
            coordinates 0-based pixel centres (x = column, y = row).
        rpc_dir: folder of the RPC files, ``<image><rpc_suffix>`` for every image named in the
            CSV (names may carry a path or a raster extension).
        sigma_px: a priori sigma of every observation (px).
        decimals: coordinates are rounded to this many decimals to identify a keypoint seen in
            several matches (the CSV prints 3).
        image_size: raster (width, height) px of every image, or a dict image -> size; None =
            the smallest size holding both the RPC normalisation box and every keypoint (the
            rasters are not part of such sets; SkySat L1A super-resolution panchromatic frames
            are 3200 x 1350 px, their RPC boxes ~3080 x 1433).

    Returns:
        A :class:`Block` of tie tracks (``m<k>``); ``drops`` counts duplicated matches
        (``duplicate_match``), self-matches (``self_match``) and observations of inconsistent
        tracks (``inconsistent_track``: two different keypoints of one image).
    """
    from ..rpc.model import RPCModel

    path, rpc_dir = os.fspath(path), os.fspath(rpc_dir)
    cols = _read_csv(path, MATCH_COLUMNS, "match table")
    if not cols["img_i"]:
        raise InputError(f"{path}: the match table has a header but no match.")
    im_i = np.array([_image_stem(v) for v in cols["img_i"]], dtype=object)
    im_j = np.array([_image_stem(v) for v in cols["img_j"]], dtype=object)
    xy = np.stack([_floats(cols[c], path, c) for c in ("x_i", "y_i", "x_j", "y_j")], axis=1)
    if not np.all(np.isfinite(xy)):
        raise InputError(f"{path}: {int((~np.isfinite(xy)).any(axis=1).sum())} match(es) with "
                         "missing or non-finite coordinates.")
    names = sorted(set(im_i.tolist()) | set(im_j.tolist()))
    images = []
    for iid in names:
        p = os.path.join(rpc_dir, iid + rpc_suffix)
        if not os.path.isfile(p):
            raise InputError(f"{path}: image {iid!r} has no RPC file {p}.")
        rpc = RPCModel.read(p)
        size = image_size.get(iid) if isinstance(image_size, dict) else image_size
        if size is None:
            w, h = rpc.raster_size()
            xs = np.concatenate([xy[im_i == iid, 0], xy[im_j == iid, 2]])
            ys = np.concatenate([xy[im_i == iid, 1], xy[im_j == iid, 3]])
            size = (max(int(w), int(math.ceil(xs.max() + 1.0))),
                    max(int(h), int(math.ceil(ys.max() + 1.0))))
        w, h = (int(v) for v in size)
        if w <= 0 or h <= 0:
            raise InputError(f"read_pairwise_matches: image_size {size} of {iid} must be "
                             "positive.")
        images.append(BlockImage(iid, _sensor_of(iid), p, rpc, None, w, h))
    drops: dict[str, int] = {}
    msgs: list[str] = []
    q = np.round(xy, decimals)

    def key(im: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.char.add(np.char.add(np.char.add(np.char.add(im.astype(str), "|"),
                                                   x.astype(str)), "|"), y.astype(str))

    ki, kj = key(im_i, q[:, 0], q[:, 1]), key(im_j, q[:, 2], q[:, 3])
    selfm = im_i == im_j
    lo, hi = np.where(ki < kj, ki, kj), np.where(ki < kj, kj, ki)
    _, first = np.unique(np.char.add(np.char.add(lo, "#"), hi), return_index=True)
    dup = np.ones(ki.size, bool)
    dup[first] = False
    for mask, k, text in ((dup, "duplicate_match", "match listed twice"),
                          (selfm & ~dup, "self_match", "both keypoints in one image")):
        n = int(mask.sum())
        if n:
            drops[k] = n
            msgs.append(f"{n} match(es) dropped: {text}")
    keep = ~dup & ~selfm
    uniq, lab = _tracks(ki[keep], kj[keep])
    parts = np.array([u.split("|") for u in uniq.tolist()], dtype=object)
    node_im = parts[:, 0].astype(str)
    # a track with two different keypoints of one image is inconsistent
    tk = np.char.add(np.char.add(lab.astype(str), "|"), node_im)
    _, inv, cnt = np.unique(tk, return_inverse=True, return_counts=True)
    bad_lab = np.unique(lab[cnt[inv] > 1])
    bad = np.isin(lab, bad_lab)
    if np.any(bad):
        drops["inconsistent_track"] = int(bad.sum())
        msgs.append(f"{int(bad.sum())} keypoint observation(s) of {bad_lab.size} track(s) "
                    "dropped: two different keypoints of one image in one track")
    ok = ~bad
    # ids by order of appearance of the labels (stable)
    _, relab = np.unique(lab[ok], return_inverse=True)
    blk = Block(images, np.char.add("m", relab.astype(str)), node_im[ok],
                parts[ok, 1].astype(float) + RPC_PIXEL_SHIFT,
                parts[ok, 2].astype(float) + RPC_PIXEL_SHIFT, float(sigma_px),
                folder=os.path.dirname(path), drops=drops, messages=msgs)
    n_tr = int(np.unique(relab).size)
    blk.messages.append(f"{os.path.basename(path)}: {int(keep.sum())} matches -> {n_tr} tracks, "
                        f"{int(ok.sum())} observations in {len(images)} images")
    return blk


def read_sat_bundleadjust_block(folder: str | os.PathLike[str], *, sigma_px: float = 1.0,
                                image_size: tuple[int, int] | None = None) -> Block:
    """A sat-bundleadjust test AOI folder: ``tiepoints.csv`` + ``rpcs/<image>.rpc`` (see
    :func:`read_pairwise_matches`)."""
    folder = os.fspath(folder)
    p = os.path.join(folder, "tiepoints.csv")
    if not os.path.isfile(p):
        raise InputError(f"{folder}: no tiepoints.csv (pairwise matches) in the AOI folder.")
    return read_pairwise_matches(p, os.path.join(folder, "rpcs"), sigma_px=sigma_px,
                                 image_size=image_size)


def subsample_points(block: Block, n_points: int, seed: int = 0) -> Block:
    """A copy keeping ``n_points`` randomly chosen points (all their observations)."""
    pids = np.unique(block.obs_point)
    if n_points >= pids.size:
        return block
    keep = np.random.default_rng(seed).choice(pids, size=int(n_points), replace=False)
    out = block.select_observations(np.isin(block.obs_point, keep))
    out.messages.append(f"subsampled to {n_points} of {pids.size} points (seed {seed})")
    return out


# ------------------------------------------------------------------------------------------------
# triangulation with arbitrary models: egsm.core.intersection (triangulate re-exported above)
# ------------------------------------------------------------------------------------------------
def tie_residuals(models: dict[str, Any], block: Block, *, h0: float | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate every point of ``block`` with ``models``; (residual norm per observation px,
    ECEF points (n_pts, 3) in ``np.unique(block.obs_point)`` order)."""
    pids, ip = np.unique(block.obs_point, return_inverse=True)
    if h0 is None:
        h0 = float(np.mean([getattr(im.rpc, "height_off", 0.0) or 0.0 for im in block.images]))
    init = {im.image_id: im.rpc for im in block.images if im.rpc is not None}
    X, r = triangulate(models, ip, block.obs_image, block.obs_sample, block.obs_line,
                       init_models=init, h0=h0)
    return np.hypot(r[:, 0], r[:, 1]), X


# ------------------------------------------------------------------------------------------------
# held-out evaluation
# ------------------------------------------------------------------------------------------------
@dataclass
class HeldOutResult:
    """Output of :func:`held_out_evaluation`.

    ``stats``: :class:`ErrorStats` of the held-out reprojection errors (px) of the adjusted
    models over the kept evaluations; ``baseline``: the same, on the same evaluations, for every
    model set in ``compare`` (e.g. the raw RPCs); per kept evaluation: ``point_id``,
    ``image_id`` (left-out image), ``error`` px, ``sample_err``/``line_err`` (predicted -
    observed px), ``angle_deg`` (convergence of the remaining rays); ``fit``: the
    :class:`~.core.AdjustmentResult` on the kept points; ``n_held_out`` points removed,
    ``n_evaluated_points`` of them seen by >= ``min_views`` images, ``n_weak_geometry``
    evaluations dropped because their remaining rays converge by less than ``min_angle_deg``;
    ``per_point``: statistics of one left-out image per point (drawn with ``seed``).
    """

    stats: ErrorStats
    fit: Any
    point_id: np.ndarray
    image_id: np.ndarray
    error: np.ndarray
    sample_err: np.ndarray
    line_err: np.ndarray
    angle_deg: np.ndarray
    n_held_out: int
    n_evaluated_points: int
    n_weak_geometry: int
    fraction: float
    seed: int
    model: str
    min_angle_deg: float
    baseline: dict[str, ErrorStats] = field(default_factory=dict)
    per_point: ErrorStats | None = None

    def summary(self) -> dict[str, Any]:
        """Key figures (JSON-able)."""
        return {"model": self.model, "fraction": self.fraction, "seed": self.seed,
                "n_held_out": self.n_held_out, "n_evaluated_points": self.n_evaluated_points,
                "n_weak_geometry": self.n_weak_geometry, "min_angle_deg": self.min_angle_deg,
                "held_out": self.stats.as_dict(),
                "held_out_one_image_per_point": None if self.per_point is None
                else self.per_point.as_dict(),
                "baseline": {k: v.as_dict() for k, v in self.baseline.items()},
                "fit_sigma0_px": getattr(self.fit, "sigma0", math.nan)}


def _leave_one_out(block: Block, pts: np.ndarray, min_views: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Virtual problems "point p without its observation k": (virtual obs rows into block,
    virtual point index per row, left-out row per virtual point, point id per virtual point,
    evaluated point ids)."""
    sel = np.flatnonzero(np.isin(block.obs_point, pts))
    order = sel[np.argsort(block.obs_point[sel], kind="stable")]
    pid = block.obs_point[order]
    u, start, cnt = np.unique(pid, return_index=True, return_counts=True)
    good = cnt >= min_views
    rows_v, vpt, left = [], [], []
    v = 0
    for m in np.unique(cnt[good]):  # vectorised per track length
        st = start[good & (cnt == m)]
        g = order[st[:, None] + np.arange(m)[None, :]]  # (n_tracks, m) rows
        for k in range(m):
            others = np.delete(g, k, axis=1)  # (n_tracks, m-1)
            nt = g.shape[0]
            rows_v.append(others.ravel())
            vpt.append(np.repeat(np.arange(v, v + nt), m - 1))
            left.append(g[:, k])
            v += nt
    if not rows_v:
        z = np.zeros(0, np.int64)
        return z, z, z, np.zeros(0, dtype=object), u[good]
    left_a = np.concatenate(left)
    return (np.concatenate(rows_v), np.concatenate(vpt), left_a, block.obs_point[left_a],
            u[good])


class HeldOutErrors(NamedTuple):
    """Leave-one-image-out errors of held-out points (see :func:`held_out_errors`)."""

    point_id: np.ndarray  # (n,) point of each evaluation
    image_id: np.ndarray  # (n,) left-out image
    residual: np.ndarray  # (n, 2) predicted - observed px (sample, line)
    angle_deg: np.ndarray  # (n,) convergence angle of the remaining rays (deg)
    evaluated: np.ndarray  # ids of the points with >= min_views images


def ray_angles(models: dict[str, Any], obs_point: np.ndarray, obs_image: np.ndarray,
               X: np.ndarray) -> np.ndarray:
    """Convergence angle (deg) of the rays of each point: with ``d_o`` the unit line of sight of
    observation o (the null vector of its 2 x 3 projection Jacobian) and ``lambda_2`` the middle
    eigenvalue of ``mean_o d_o d_o^T``, ``2 asin(sqrt(lambda_2))`` (exactly the angle between
    two rays; the spread of several)."""
    obs_point = np.asarray(obs_point, np.int64)
    _, J = project_lin_models(models, np.asarray(obs_image).astype(str), X[obs_point])
    d = np.cross(J[:, 0], J[:, 1])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    n = X.shape[0]
    M = np.zeros((n, 3, 3))
    np.add.at(M, obs_point, np.einsum("ni,nj->nij", d, d))
    M /= np.maximum(np.bincount(obs_point, minlength=n), 1)[:, None, None]
    lam = np.linalg.eigvalsh(M)[:, 1]
    return np.degrees(2.0 * np.arcsin(np.sqrt(np.clip(lam, 0.0, 1.0))))


def held_out_errors(models: dict[str, Any], block: Block, points: np.ndarray, *,
                    min_views: int = 3, init_models: dict[str, Any] | None = None
                    ) -> HeldOutErrors:
    """For each point of ``points`` seen by >= ``min_views`` images and each of its images:
    triangulate from the other images with ``models``, reproject into the left-out one.

    ``init_models``: RPC-like models for the first localization (default: the block's RPCs).
    """
    rows, vpt, left, vpid, evaluated = _leave_one_out(block, np.asarray(points), min_views)
    if left.size == 0:
        return HeldOutErrors(vpid, np.zeros(0, dtype=object), np.zeros((0, 2)), np.zeros(0),
                             evaluated)
    init = init_models or {im.image_id: im.rpc for im in block.images if im.rpc is not None}
    h0 = float(np.mean([getattr(im.rpc, "height_off", 0.0) or 0.0 for im in block.images]))
    im_r = block.obs_image[rows]
    X, _ = triangulate(models, vpt, im_r, block.obs_sample[rows], block.obs_line[rows],
                       init_models=init, h0=h0)
    im_l = block.obs_image[left]
    pr = project_models(models, im_l, X)
    r = pr - np.stack([block.obs_sample[left], block.obs_line[left]], axis=1)
    return HeldOutErrors(vpid, im_l, r, ray_angles(models, vpt, im_r, X), evaluated)


def held_out_evaluation(
    block: Block,
    fraction: float = 0.1,
    seed: int = 0,
    model: str = "rfm-affine",
    *,
    min_views: int = 3,
    min_angle_deg: float = 2.0,
    compare: dict[str, dict[str, Any]] | None = None,
    feedback: Feedback | None = None,
    **adjust_options: Any,
) -> HeldOutResult:
    """Honest accuracy of an adjustment without ground truth (cross-validation on tie points).

    A random ``fraction`` of the tie points (all of their observations) is removed, the rest is
    adjusted with :func:`~.core.adjust_block` (``model`` and ``adjust_options``); each removed
    point seen by at least ``min_views`` images is then triangulated with the adjusted models
    from all but one of its images and reprojected into the remaining one, for each of its
    images in turn. The errors (px, norm of the sample/line difference) measure how well the
    adjusted models transfer a point between images it was not adjusted with: relative
    accuracy plus the matching noise of the left-out observation and of the triangulation
    (for ``n`` well-spread views and per-axis noise sigma, an RMS of about
    ``sigma sqrt(2 (1 + 1/(n-1)))``).

    Evaluations whose remaining rays converge by less than ``min_angle_deg`` (e.g. two
    consecutive frames of one SkySat pass, 0.3 deg apart) are dropped and counted: there the
    height of the triangulated point is undetermined and the transfer error measures the
    geometry, not the models (tens of px for a 0.2 px matching error).

    Args:
        block: a tie-point block (e.g. :func:`read_satnerf_block`).
        fraction: share of the points held out (0 < fraction < 1).
        seed: random generator seed of the selection.
        model: "rfm-affine" or "egsm".
        min_views: smallest number of images of an evaluated point (>= 3: two remain).
        min_angle_deg: smallest convergence angle of the remaining rays (:func:`ray_angles`,
            with the adjusted models); 0 keeps every evaluation.
        compare: other model sets (name -> image id -> model) evaluated on the same
            evaluations (e.g. {"raw RPC": raw RPCs}); their figures go to ``baseline``.
        feedback: progress / cancel.
        adjust_options: passed to :func:`~.core.adjust_block`.

    Returns:
        :class:`HeldOutResult`.

    Raises:
        InputError: bad fraction/min_views/min_angle_deg, no evaluation left;
        ConvergenceError: from :func:`~.core.adjust_block` (``.partial`` = its result).
    """
    from .core import adjust_block

    fb = ensure_feedback(feedback)
    if not 0.0 < float(fraction) < 1.0:
        raise InputError(f"held_out_evaluation: fraction {fraction} must be within (0, 1).")
    if int(min_views) < 3:
        raise InputError(f"held_out_evaluation: min_views {min_views} must be >= 3 (a point "
                         "needs two images left to be triangulated).")
    if not 0.0 <= float(min_angle_deg) < 90.0:
        raise InputError(f"held_out_evaluation: min_angle_deg {min_angle_deg} must be within "
                         "[0, 90).")
    ctrl = set(block.pt_id.tolist())
    pids = np.unique(block.obs_point)
    ties = pids[~np.isin(pids, list(ctrl))] if ctrl else pids
    rng = np.random.default_rng(seed)
    n_out = max(1, int(round(fraction * ties.size)))
    held = np.sort(rng.choice(ties, size=n_out, replace=False))
    is_held = np.isin(block.obs_point, held)
    fb.set_progress(1)
    fit = adjust_block(block.select_observations(~is_held), model,
                       feedback=fb.scaled(1, 85), **adjust_options)
    fb.check_cancel()
    vb = block.select_observations(is_held).validated()
    he = held_out_errors(fit.models, vb, held, min_views=min_views)
    keep = he.angle_deg >= float(min_angle_deg)
    if not np.any(keep):
        raise InputError(f"held_out_evaluation: no evaluation left of the {n_out} held-out "
                         f"points ({he.evaluated.size} seen by >= {min_views} images, "
                         f"{he.point_id.size} evaluations, none with rays converging by >= "
                         f"{min_angle_deg} deg); raise fraction or lower min_views / "
                         "min_angle_deg.")
    r = he.residual[keep]
    vpid = he.point_id[keep]
    err = np.hypot(r[:, 0], r[:, 1])
    # one left-out image per point (seeded)
    _, inv = np.unique(vpid, return_inverse=True)
    order = np.lexsort((rng.random(vpid.size), inv))
    _, firsts = np.unique(inv[order], return_index=True)
    pick = order[firsts]
    out = HeldOutResult(error_stats(err), fit, vpid, he.image_id[keep], err, r[:, 0], r[:, 1],
                        he.angle_deg[keep], n_out, int(np.unique(vpid).size),
                        int(np.count_nonzero(~keep)), float(fraction), int(seed), model,
                        float(min_angle_deg), per_point=error_stats(err[pick]))
    for name, models in (compare or {}).items():
        fb.check_cancel()
        rb = held_out_errors(models, vb, held, min_views=min_views).residual[keep]
        out.baseline[name] = error_stats(np.hypot(rb[:, 0], rb[:, 1]))
    fb.set_progress(100)
    return out
