"""Gauss-Newton / Levenberg-Marquardt on the reduced normal equations (seed eq. (10)).

Unknowns: the *model parameters* ``z`` (scaled so that their pseudo-observation is ``z ~ N(0,
1)`` in units of the a priori sigma; layout owned by a :class:`Problem`) and the ground points
``X`` (ECEF metres). Observations: image coordinates (px, weight ``sigma_ref^2 / sigma_obs^2``
so that the a posteriori sigma0 is in pixels), point priors (control points: published
coordinates with their sigmas in the local east/north/up frame; optional DEM heights for tie
points) and the problem's pseudo-observations / linear constraints.

Elimination (the paper's "reduced normal system"). The problem returns its observations in
*groups* (an image, or one CCD segment of an image) whose rows share the local parameter
columns ``gidx``; every observation o of point p has ``J_o`` (2 x n_loc) and ``Jx_o`` (2 x 3).
With ``N_p`` the 3x3 normal block of point p (vectorised closed-form inverse), the reduced
matrix is ``S = N_zz - sum_p N_zp N_p^-1 N_pz``. Written over observation pairs of a point,
``N_zp N_p^-1 N_pz = sum_{o1, o2} J_o1^T G_o1o2 J_o2`` with the 2x2 ``G_o1o2 = w1 w2 Jx_o1
N_p^-1 Jx_o2^T`` (rank 2 per pair, not 3). The diagonal pairs fold into each group's own block
``J^T (w I - G_oo) J``; the other pairs are sorted by group pair (cached while the set of active
observations does not change) and every group pair costs one BLAS product. ``S`` is dense up to
:data:`DENSE_MAX` parameters, else scipy.sparse (CHOLMOD when scikit-sparse is installed, else
SuperLU in symmetric mode without pivoting), its sparsity pattern and the slot of every block
entry computed once per layout (:class:`_SparsePattern`). Points are back-substituted, ``dX_p =
N_p^-1 (b_p - N_pz dz)``.

Iteration: Levenberg-Marquardt with the true cost (a step that raises it is undone and the
damping raised; damping 0 while steps succeed, i.e. Gauss-Newton). Convergence: relative cost
change and the predicted (quadratic model) reduction below ``ftol``, or parameter and point
steps below ``tol`` / 0.1 mm.

Robust reweighting (data snooping on standardised residuals): once the relative cost change
is below ``reject_rtol``, each image observation gets its redundancy number ``r_o`` (the point
share ``2 - tr(w Jx N_p^-1 Jx^T)`` exact, the parameters' share ``n_par - tr(S^-1 (P_z + C^T W
C))`` spread over the observations, :func:`_obs_redundancy`) and the statistic ``u_o = d_o w
|v_o|^2 / r_o``, ``sigma^2 chi2(d_o)`` under the model with ``d_o`` = 1 for a point of two views
(its residual space is one-dimensional) and 2 otherwise. The robust ``sigma^2`` is the median
of ``u_o / median(chi2(d_o))``; an observation is rejected when ``u_o`` exceeds the ``chi2(d_o)``
quantile of the tail probability of a 2-D Rayleigh at ``reject_k`` sigmas (4.3: 1e-4). Control
points (points with priors) are never rejected by this rule: their image noise may differ from
the tie points' (matched ties 0.05 px, hand-measured GCPs 0.3 px); they get their own test
(:func:`_suspicious_control`, reported in ``SolveResult.suspicious``). Rejected observations
get weight 0 and may come back in a later round. At most ``max_reject_rounds`` rounds; the set
is frozen after that, or as soon as a round changes it by at most max(2, 1e-4 n_obs)
observations, and the adjustment converges on the frozen set. With ``huber_k`` the kept
observations are also down-weighted in each round by Huber weights ``h = min(1, k / t)``,
``t = sqrt(u_o / sigma^2)`` (control points excepted); sigma0 then divides out their known
shrink of ``v^T P v`` under the model, ``E[h t^2] / E[t^2]`` with ``t^2 ~ chi2(d_o)``.

A posteriori sigma0 (px): ``sqrt(v^T P v / r)`` over the image observations with ``r`` the sum
of their redundancy numbers; pseudo-observations and point priors are left out of both (a weak
prior keeps almost all of its redundancy but adds almost nothing to ``v^T P v``, which would
bias sigma0 low by ~n_par / r).

Variance components (optional, ``vce_groups``): after convergence the a posteriori variance of
the image observations of each group (an image) is ``sigma_i^2 = v_i^T P v_i / r_i`` with the
redundancy ``r_i = sum_o (2 - tr(w Jx_o N_p^-1 Jx_o^T)) - n_i`` (point share exact, ``n_i`` the
group's own parameters); weights are multiplied by ``sigma_all^2 / sigma_i^2`` (the paper's
``p_i = sigma_0^2 / sigma_i^2``; the common level is kept, so sigma0 stays in pixels) and the
adjustment continues, up to 6 rounds, until the factors change by less than 2%.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import ConvergenceError
from ..feedback import ensure_feedback
from ..geodesy import ecef_to_geodetic
from ..intersection import inv3

#: Largest parameter count solved with a dense Cholesky factorisation.
DENSE_MAX = 3000

_BLAS: list[Any] = []  # [ctypes library with openblas_{get,set}_num_threads, or None]


def _openblas() -> Any:
    """The already loaded OpenBLAS (its thread-count functions) or None (another BLAS, or
    none found: then nothing is changed). Libraries are looked up with RTLD_NOLOAD: none is
    loaded by this lookup."""
    if not _BLAS:
        lib = None
        try:
            import ctypes

            mode = getattr(os, "RTLD_NOLOAD", None)
            names = ("libopenblas.so.0", "libblas.so.3", "libopenblas.dylib")
            for name in names if mode is not None else ():
                try:
                    cand = ctypes.CDLL(name, mode=mode | getattr(os, "RTLD_LAZY", 1))
                except OSError:
                    continue
                if hasattr(cand, "openblas_set_num_threads") and hasattr(
                        cand, "openblas_get_num_threads"):
                    lib = cand
                    break
        except Exception:  # pragma: no cover - ctypes unavailable
            lib = None
        _BLAS.append(lib)
    return _BLAS[0]


@contextlib.contextmanager
def _blas_single_thread() -> Any:
    """Run the block with one OpenBLAS thread (restored after): the reduced system is many
    small products (tens of columns) where OpenBLAS' threads cost more than they give
    (measured: 36 images x 40k ties, 2 cores, 15% slower with 2 threads, twice the CPU)."""
    try:  # threadpoolctl knows every BLAS build (optional)
        from threadpoolctl import threadpool_limits  # type: ignore[import-not-found]
    except ImportError:
        threadpool_limits = None
    if threadpool_limits is not None:
        with threadpool_limits(limits=1, user_api="blas"):
            yield
        return
    lib = _openblas()
    old = lib.openblas_get_num_threads() if lib is not None else 1
    if old > 1:
        lib.openblas_set_num_threads(1)
    try:
        yield
    finally:
        if old > 1:
            lib.openblas_set_num_threads(old)


@dataclass
class ImageLin:
    """Linearisation of one group of observations (an image or one CCD segment of it).

    ``obs``: observation row indices (n,); ``r``: residuals predicted - observed (n, 2) px
    (sample, line); ``J``: d r / d z_local (n, 2, n_loc) or None (points only); ``Jx``: d r / d
    X ECEF (n, 2, 3); ``gidx``: global parameter index of each local column (n_loc,).
    """

    obs: np.ndarray
    r: np.ndarray
    J: np.ndarray | None
    Jx: np.ndarray
    gidx: np.ndarray


class Problem(Protocol):
    """What the solver needs from a model (RFM affine, EGSM self-calibration)."""

    n_par: int
    prior_w: np.ndarray  # (n_par,) weights of the pseudo-observations z = 0

    def linearize(self, z: np.ndarray, X: np.ndarray, jac: bool = True) -> list[ImageLin]: ...

    def constraints(self) -> list[tuple[np.ndarray, np.ndarray, float]]:
        """Linear pseudo-observations ``sum(coef * z[idx]) ~ 0`` with weight (idx, coef, w)."""
        ...


@dataclass
class PointPriors:
    """A priori ground coordinates: ECEF target (n, 3) and ENU weights (n, 3) (0 = free)."""

    target: np.ndarray
    weight: np.ndarray


@dataclass
class SolveResult:
    """Solver output (see :func:`solve`)."""

    z: np.ndarray
    X: np.ndarray
    rejected: np.ndarray
    residuals: np.ndarray  # (n_obs, 2) px, predicted - observed
    sigma0: float
    redundancy: float
    iterations: int
    converged: bool
    reason: str
    point_cov: np.ndarray  # (n_pts, 3, 3) ENU m^2 (sigma0^2 N_xx^-1)
    point_active: np.ndarray
    history: list[dict[str, float]] = field(default_factory=list)
    lins: list[ImageLin] = field(default_factory=list)
    weight_factors: np.ndarray | None = None  # per vce group (None without VCE)
    group_sigma: np.ndarray | None = None  # a posteriori sigma (px) per vce group
    cost: float = math.nan
    #: control points failing the outlier test of :func:`_suspicious_control`: point index ->
    #: ratio of the point's standardised misfit to the test threshold (> 1)
    suspicious: dict[int, float] = field(default_factory=dict)
    #: (n_obs,) redundancy number of each 2-D image observation (sum of its two rows)
    obs_redundancy: np.ndarray | None = None


def enu_frames(X: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rows east, north, up (ECEF components) at ECEF points X (n, 3)."""
    lon, lat, _ = ecef_to_geodetic(X[:, 0], X[:, 1], X[:, 2])
    lam, phi = np.radians(lon), np.radians(lat)
    sl, cl, sf, cf = np.sin(lam), np.cos(lam), np.sin(phi), np.cos(phi)
    e = np.stack([-sl, cl, np.zeros_like(sl)], axis=1)
    n = np.stack([-sf * cl, -sf * sl, cf], axis=1)
    u = np.stack([cf * cl, cf * sl, sf], axis=1)
    return np.stack([e, n, u], axis=1)


def inv2(A: np.ndarray) -> np.ndarray:
    """Closed-form inverse of a stack of 2x2 matrices (n, 2, 2)."""
    det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
    out = np.empty_like(A)
    out[:, 0, 0] = A[:, 1, 1]
    out[:, 1, 1] = A[:, 0, 0]
    out[:, 0, 1] = -A[:, 0, 1]
    out[:, 1, 0] = -A[:, 1, 0]
    return out / det[:, None, None]


class PointSum:
    """Sum of per-observation rows into their points: ``out[p] = sum_{o: point(o) = p} v[o]``
    (one sparse product instead of ``np.add.at``)."""

    def __init__(self, obs_point: np.ndarray, n_pts: int) -> None:
        n = obs_point.size
        self.n_pts = n_pts
        self.M = sp.csr_matrix((np.ones(n), (obs_point, np.arange(n))), shape=(n_pts, n))

    def __call__(self, v: np.ndarray) -> np.ndarray:
        shp = v.shape[1:]
        return np.asarray(self.M @ v.reshape(v.shape[0], -1)).reshape((self.n_pts,) + shp)


def _pairs(pt: np.ndarray, n_pts: int) -> tuple[np.ndarray, np.ndarray]:
    """All ordered pairs (o1, o2) of entries of ``pt`` with the same point (incl. o1 == o2)."""
    order = np.argsort(pt, kind="stable")
    cnt = np.bincount(pt, minlength=n_pts)
    start = np.concatenate([[0], np.cumsum(cnt)[:-1]])
    c_o = cnt[pt[order]]
    o1 = np.repeat(order, c_o)
    base = np.repeat(start[pt[order]], c_o)
    blk = np.repeat(np.cumsum(c_o) - c_o, c_o)
    o2 = order[base + (np.arange(o1.size) - blk)]
    return o1, o2


def _runs(g: np.ndarray) -> list[tuple[int, int, int]]:
    """Contiguous runs of an index vector: (first, end, offset in ``g``)."""
    cut = np.flatnonzero(np.diff(g) != 1) + 1
    starts = np.r_[0, cut].astype(int)
    ends = np.r_[cut, g.size].astype(int)
    return [(int(g[a]), int(g[e - 1]) + 1, int(a)) for a, e in zip(starts, ends, strict=True)]


class _SparsePattern:
    """CSC sparsity pattern of a sparse reduced matrix and the data slot of every value of
    its dense blocks, in the order :func:`_build_system` adds them: the prior diagonal, the
    constraint entries (``cons_rows``/``cons_cols``, COO order of ``C^T W C``), each group's own
    block (``gidx`` x ``gidx``; None = no parameters), then each group pair's block ``B`` at
    (gidx_a, gidx_b) and ``B^T`` at (gidx_b, gidx_a) (row-major order of ``B``).

    The structure is the union of the blocks, found as the sparse boolean product ``G (I + P +
    P^T) G^T`` (``G`` parameter x group incidence, ``P`` group pairs): no array as long as all
    block entries together (which repeat each matrix entry ~5 times) is ever built, except
    the int32 slots themselves."""

    def __init__(self, n: int, gidx: list[np.ndarray | None], ga: np.ndarray, gb: np.ndarray,
                 cons_rows: np.ndarray, cons_cols: np.ndarray) -> None:
        m = len(gidx)
        own = [k for k, g in enumerate(gidx) if g is not None]
        G = sp.csr_matrix((np.ones(sum(gidx[k].size for k in own)),  # type: ignore[union-attr]
                           (np.concatenate([gidx[k] for k in own]) if own else np.zeros(0, int),
                            np.concatenate([np.full(gidx[k].size, k)  # type: ignore[union-attr]
                                            for k in own]) if own else np.zeros(0, int))),
                          shape=(n, m))
        Q = sp.csr_matrix((np.ones(len(own) + 2 * ga.size),
                           (np.r_[own, ga, gb].astype(int), np.r_[own, gb, ga].astype(int))),
                          shape=(m, m))
        idx = np.arange(n)
        struct = (G @ Q @ G.T + sp.csr_matrix((np.ones(n), (idx, idx)), shape=(n, n))
                  + sp.csr_matrix((np.ones(cons_rows.size), (cons_rows, cons_cols)),
                                  shape=(n, n))).tocsc()
        struct.sum_duplicates()
        struct.sort_indices()
        self.indices = struct.indices.astype(np.int32)
        self.indptr = struct.indptr.astype(np.int32)
        cols = np.repeat(np.arange(n, dtype=np.int64), np.diff(struct.indptr))
        self._keys = cols * n + struct.indices  # sorted: CSC order is (column, row)
        self.n = n
        self.diag = self._slots(idx, idx)
        self.cons = self._slots(cons_rows, cons_cols)
        self.own = [None if g is None else self._slots(np.repeat(g, g.size), np.tile(g, g.size))
                    for g in gidx]
        self.pair = []
        for a, b in zip(ga, gb, strict=True):
            gi, gj = gidx[a], gidx[b]
            r, c = np.repeat(gi, gj.size), np.tile(gj, gi.size)  # type: ignore[union-attr]
            self.pair.append((self._slots(r, c), self._slots(c, r)))
        del self._keys

    def _slots(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        return np.searchsorted(self._keys, np.asarray(cols, np.int64) * self.n
                               + np.asarray(rows, np.int64)).astype(np.int32)


class _Accum:
    """Dense or sparse accumulation of the reduced normal matrix (sparse: into the data array
    of a :class:`_SparsePattern`, block by block in its order)."""

    def __init__(self, n: int, pattern: _SparsePattern | None = None) -> None:
        self.n = n
        self.dense = n <= DENSE_MAX
        self.pattern = pattern
        if self.dense:
            self.S = np.zeros((n, n))
        else:
            if pattern is None:
                raise ValueError("_Accum: a sparse matrix needs its pattern")
            self.data = np.zeros(pattern.indices.size)

    def _dense_add(self, gi: np.ndarray, gj: np.ndarray, B: np.ndarray,
                   ri: list[tuple[int, int, int]] | None,
                   rj: list[tuple[int, int, int]] | None) -> None:
        """``S[gi, gj] += B`` by slices over the contiguous runs ``ri``, ``rj`` of the index
        vectors (:func:`_runs`; a group's columns are a few runs: its image's coefficients,
        its segment's additional parameters), fancy indexing without them or when many."""
        if ri is None or rj is None or len(ri) * len(rj) > 16:
            self.S[np.ix_(gi, gj)] += B
            return
        for a0, a1, la in ri:
            for b0, b1, lb in rj:
                self.S[a0:a1, b0:b1] += B[la:la + a1 - a0, lb:lb + b1 - b0]

    def add_own(self, k: int, gi: np.ndarray, B: np.ndarray,
                runs: list[tuple[int, int, int]] | None = None) -> None:
        """Group ``k``'s own block ``B`` at (gi, gi) (``runs``: those of ``gi``)."""
        if self.dense:
            self._dense_add(gi, gi, B, runs, runs)
        else:
            self.data[self.pattern.own[k]] += np.ravel(B)  # type: ignore[union-attr]

    def add_pair(self, k: int, gi: np.ndarray, gj: np.ndarray, B: np.ndarray,
                 ri: list[tuple[int, int, int]] | None = None,
                 rj: list[tuple[int, int, int]] | None = None) -> None:
        """Group pair ``k``: ``B`` at (gi, gj) and ``B^T`` at (gj, gi)."""
        if self.dense:
            self._dense_add(gi, gj, B, ri, rj)
            self._dense_add(gj, gi, B.T, rj, ri)
        else:
            fwd, bwd = self.pattern.pair[k]  # type: ignore[union-attr]
            v = np.ravel(B)
            self.data[fwd] += v
            self.data[bwd] += v

    def add_diag(self, d: np.ndarray) -> None:
        if self.dense:
            idx = np.arange(self.n)
            self.S[idx, idx] += d
        else:
            self.data[self.pattern.diag] += np.asarray(d, float)  # type: ignore[union-attr]

    def add_sparse(self, A: sp.spmatrix) -> None:
        """``A`` (the constraints' ``C^T W C``, the pattern's COO order)."""
        A = A.tocoo()
        if self.dense:
            np.add.at(self.S, (A.row, A.col), A.data)
        else:
            np.add.at(self.data, self.pattern.cons, A.data)  # type: ignore[union-attr]

    def matrix(self) -> Any:
        if self.dense:
            return self.S
        pat = self.pattern
        return sp.csc_matrix((self.data, pat.indices, pat.indptr),  # type: ignore[union-attr]
                             shape=(self.n, self.n))


def _factor(S: Any, damping: float) -> Any:
    """A solver ``b -> (S + damping diag(S))^-1 b`` (dense Cholesky, CHOLMOD or SuperLU)."""
    if isinstance(S, np.ndarray):
        A = S.copy()
        d = np.diag(A).copy()
        A[np.diag_indices_from(A)] += damping * d + 1e-12 * max(float(d.max()), 1.0)
        try:
            cf = sla.cho_factor(A, lower=False, check_finite=False)

            def chol_solve(b: np.ndarray) -> np.ndarray:
                return sla.cho_solve(cf, b, check_finite=False)

            chol_solve.chol = cf  # type: ignore[attr-defined]  # reused by _prior_share
            return chol_solve
        except np.linalg.LinAlgError:
            return lambda b: sla.lstsq(A, b)[0]
    d = S.diagonal()
    A = (S + sp.diags(damping * d + 1e-12 * max(float(d.max()), 1.0))).tocsc()
    try:  # pragma: no cover - optional dependency
        from sksparse.cholmod import cholesky  # type: ignore[import-not-found]

        return cholesky(A)
    except ImportError:
        pass
    # S is symmetric positive definite: LU without pivoting in symmetric mode (a Cholesky in
    # effect; partial pivoting filled L and U ~10x on the growth blocks, 5x slower); COLAMD
    # orders 1,000-image chains 5x faster than MMD(A^T + A) for the same fill. Pivoting only
    # if that fails.
    try:
        lu = spla.splu(A, permc_spec="COLAMD", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
        u = lu.U.diagonal()
        if np.all(np.isfinite(u)) and np.all(u > 0):
            return lu.solve
    except RuntimeError:
        pass
    lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A")
    return lu.solve


@dataclass
class _System:
    """Reduced normal equations at one state (see module docstring)."""

    S: Any
    b: np.ndarray  # reduced right-hand side (parameters)
    bz: np.ndarray  # unreduced right-hand side (parameters)
    bx: np.ndarray  # (n_pts, 3)
    Ninv: np.ndarray
    weak: np.ndarray
    tr_pt: np.ndarray  # (n_obs,) tr(w Jx N^-1 Jx^T): the point share of each row's redundancy
    fac0: Any = None  # the solver of S at zero damping once made (:func:`_factor`), reused


class _Pairs:
    """Observation pairs of the same point sorted by group pair (cached per active set).

    Built once over all observations (:meth:`restricted` then filters a new active set: the
    filter keeps the order, so the result equals a fresh build on that set)."""

    def __init__(self, active: np.ndarray, grp: np.ndarray, obs_point: np.ndarray,
                 n_pts: int, n_groups: int) -> None:
        act = np.flatnonzero(active & (grp >= 0))
        o1, o2 = _pairs(obs_point[act], n_pts)
        o1, o2 = act[o1], act[o2]
        keep = grp[o1] < grp[o2]
        o1, o2 = o1[keep], o2[keep]
        key = grp[o1].astype(np.int64) * n_groups + grp[o2]
        srt = np.argsort(key, kind="stable")
        self.grp, self.n_groups = grp.copy(), n_groups
        self._set(o1[srt], o2[srt], key[srt], active)

    def _set(self, o1: np.ndarray, o2: np.ndarray, key: np.ndarray, active: np.ndarray) -> None:
        self.o1, self.o2, self.key = o1, o2, key
        b = np.flatnonzero(np.diff(key)) + 1
        n_groups = self.n_groups
        self.starts = np.r_[0, b].astype(int)
        self.ends = np.r_[b, key.size].astype(int)
        self.ga = (key[self.starts] // n_groups).astype(int) if key.size else np.zeros(0, int)
        self.gb = (key[self.starts] % n_groups).astype(int) if key.size else np.zeros(0, int)
        self.active = active.copy()

    def restricted(self, active: np.ndarray) -> _Pairs:
        """The pairs of the observations in ``active`` (a subset of this object's set)."""
        keep = active[self.o1] & active[self.o2]
        out = object.__new__(_Pairs)
        out.grp, out.n_groups = self.grp, self.n_groups
        out._set(self.o1[keep], self.o2[keep], self.key[keep], active)
        return out


def _cost_terms(problem: Any, z: np.ndarray, X: np.ndarray, res: np.ndarray, w: np.ndarray,
                priors: PointPriors, C: sp.csr_matrix | None, wc: np.ndarray, dem: Any,
                dem_weight: float, tie_mask: np.ndarray | None
                ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray | None]:
    """Total cost and the pieces reused by the normal equations: ENU frames ``E`` (n, 3, 3)
    and ``dE = E (X - target)`` (zero rows where neither a prior nor the DEM term uses them),
    DEM height residuals."""
    ok = w > 0
    cost = float(np.sum(w[ok] * np.sum(res[ok] ** 2, axis=1)))
    cost += float(np.sum(problem.prior_w * z * z))
    if C is not None:
        cz = C @ z
        cost += float(np.sum(wc * cz * cz))
    use_dem = dem is not None and dem_weight > 0 and tie_mask is not None
    if use_dem:  # the DEM term needs every point's up direction
        E = enu_frames(X)
        dE = np.einsum("nij,nj->ni", E, X - priors.target)
    else:  # only the control points' frames are used (the other rows have weight 0)
        pp = np.flatnonzero(np.any(priors.weight > 0, axis=1))
        E = np.zeros((X.shape[0], 3, 3))
        dE = np.zeros((X.shape[0], 3))
        if pp.size:
            E[pp] = enu_frames(X[pp])
            dE[pp] = np.einsum("nij,nj->ni", E[pp], X[pp] - priors.target[pp])
    cost += float(np.sum(priors.weight * dE * dE))
    dem_res = None
    if use_dem:
        lon, lat, h = ecef_to_geodetic(X[:, 0], X[:, 1], X[:, 2])
        hd = np.asarray(dem.heights(np.asarray(lon), np.asarray(lat)), float)
        dem_res = np.where(tie_mask & np.isfinite(hd), np.asarray(h) - hd, 0.0)
        cost += dem_weight * float(np.sum(dem_res ** 2))
    return cost, E, dE, dem_res


def _gather(lins: list[ImageLin], n_obs: int) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                        np.ndarray]:
    """Per observation row: residuals (n, 2), Jx (n, 2, 3), group index and position in it."""
    res = np.full((n_obs, 2), np.nan)
    JX = np.zeros((n_obs, 2, 3))
    grp = np.full(n_obs, -1)
    pos = np.full(n_obs, -1)
    for k, li in enumerate(lins):
        res[li.obs] = li.r
        JX[li.obs] = li.Jx
        grp[li.obs] = k
        pos[li.obs] = np.arange(li.obs.size)
    return res, JX, grp, pos


def _ata2(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A^T B`` for stacks (n, 2, k) x (n, 2, m) -> (n, k, m)."""
    return A[:, 0, :, None] * B[:, 0, None, :] + A[:, 1, :, None] * B[:, 1, None, :]


def _rows_times23(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` for stacks (n, 2, 3) @ (n, 3, 3) -> (n, 2, 3)."""
    out = A[:, :, 0, None] * B[:, None, 0, :]
    out += A[:, :, 1, None] * B[:, None, 1, :]
    out += A[:, :, 2, None] * B[:, None, 2, :]
    return out


def _abt(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A B^T`` for stacks (n, 2, 3) x (n, 2, 3) -> (n, 2, 2)."""
    out = A[:, :, None, 0] * B[:, None, :, 0]
    out += A[:, :, None, 1] * B[:, None, :, 1]
    out += A[:, :, None, 2] * B[:, None, :, 2]
    return out


def _point_normals(JX: np.ndarray, w: np.ndarray, psum: PointSum, E: np.ndarray,
                   priors: PointPriors, dem_res: np.ndarray | None, dem_weight: float,
                   tie_mask: np.ndarray | None, WJx: np.ndarray | None = None) -> np.ndarray:
    """(n_pts, 3, 3) point normal blocks: image rays, control priors, DEM heights."""
    if WJx is None:
        WJx = w[:, None, None] * JX
    iu, ju = np.triu_indices(3)
    # the 6 distinct entries of w Jx^T Jx per observation, summed per point
    up6 = WJx[:, 0, iu] * JX[:, 0, ju] + WJx[:, 1, iu] * JX[:, 1, ju]
    n6 = psum(up6)
    Nxx = np.empty((n6.shape[0], 3, 3))
    Nxx[:, iu, ju] = n6
    Nxx[:, ju, iu] = n6
    pp = np.flatnonzero(np.any(priors.weight > 0, axis=1))
    if pp.size:
        Nxx[pp] += np.einsum("nki,nk,nkj->nij", E[pp], priors.weight[pp], E[pp])
    if dem_res is not None and tie_mask is not None:
        up = E[:, 2, :]
        wd = dem_weight * tie_mask.astype(float)
        Nxx += wd[:, None, None] * np.einsum("ni,nj->nij", up, up)
    return Nxx


def _build_system(problem: Any, lins: list[ImageLin], z: np.ndarray, X: np.ndarray,
                  res: np.ndarray, JX: np.ndarray, w: np.ndarray, pos: np.ndarray,
                  pairs: _Pairs, psum: PointSum, obs_point: np.ndarray, priors: PointPriors,
                  E: np.ndarray, dE: np.ndarray, dem_res: np.ndarray | None, dem_weight: float,
                  tie_mask: np.ndarray | None, C: sp.csr_matrix | None, wc: np.ndarray,
                  pt_ok: np.ndarray, has_prior: np.ndarray,
                  pattern_cache: dict[str, Any] | None = None) -> _System:
    """The reduced normal equations at one state (module docstring). ``pattern_cache``: the
    sparse matrix's sparsity pattern kept between calls of one solve (same problem)."""
    n_par = problem.n_par
    r0 = np.where(np.isfinite(res), res, 0.0)
    WJx = w[:, None, None] * JX
    # point blocks
    Nxx = _point_normals(JX, w, psum, E, priors, dem_res, dem_weight, tie_mask, WJx)
    bx = -psum(np.einsum("nki,nk->ni", WJx, r0))
    pp = np.flatnonzero(np.any(priors.weight > 0, axis=1))  # control points (priors)
    bx[pp] -= np.einsum("nji,nj->ni", E[pp], priors.weight[pp] * dE[pp])
    if dem_res is not None and tie_mask is not None:
        bx -= (dem_weight * tie_mask.astype(float) * dem_res)[:, None] * E[:, 2, :]
    weak = ~pt_ok & ~has_prior
    Nxx[weak] += np.eye(3) * 1e6
    tr = np.trace(Nxx, axis1=1, axis2=2)
    Nxx += (1e-12 * np.maximum(tr, 1e-30))[:, None, None] * np.eye(3)
    Ninv = inv3(Nxx)
    if not np.all(np.isfinite(Ninv)):
        raise ConvergenceError("block adjustment: singular point normal matrix; check for "
                               "points with nearly parallel rays.")
    H = _rows_times23(WJx, Ninv[obs_point])  # w Jx N^-1 (n_obs, 2, 3)
    Goo = _abt(H, WJx)  # w^2 Jx N^-1 Jx^T
    tr_pt = np.where(w > 0, (Goo[:, 0, 0] + Goo[:, 1, 1]) / np.where(w > 0, w, 1.0), 0.0)
    u_pt = np.einsum("nij,nj->ni", Ninv, bx)
    # c_o = w r + w Jx u_p: the reduced right-hand side is -J^T c
    c_o = w[:, None] * r0 + np.einsum("nki,ni->nk", WJx, u_pt[obs_point])
    Q = Goo
    Q *= -1.0
    Q[:, 0, 0] += w
    Q[:, 1, 1] += w  # w I - G_oo
    bz = -problem.prior_w * z
    CtWC = None
    if C is not None:
        CtW = C.T.multiply(wc[None, :]).tocsr()
        CtWC = (CtW @ C).tocoo()
        bz = bz - CtW @ (C @ z)
    pat = None
    if n_par > DENSE_MAX:
        # the block sequence (own blocks of the groups with parameters, then one per group
        # pair) fixes the sparse pattern: made once per layout (cached by the caller)
        sig = (n_par, tuple(li.gidx.size if li.J is not None else -1 for li in lins),
               pairs.ga.tobytes(), pairs.gb.tobytes(),
               None if CtWC is None else (CtWC.row.tobytes(), CtWC.col.tobytes()))
        cache = pattern_cache if pattern_cache is not None else {}
        if cache.get("sig") != sig:
            empty = np.zeros(0, int)
            cache["pattern"] = _SparsePattern(
                n_par, [li.gidx if li.J is not None else None for li in lins], pairs.ga,
                pairs.gb, empty if CtWC is None else CtWC.row,
                empty if CtWC is None else CtWC.col)
            cache["sig"] = sig
        pat = cache["pattern"]
    acc = _Accum(n_par, pat)
    acc.add_diag(problem.prior_w.astype(float))
    if CtWC is not None:
        acc.add_sparse(CtWC)
    b = bz.copy()
    wr = w[:, None] * r0
    with _blas_single_thread():
        _add_blocks(acc, lins, pairs, Q, c_o, wr, H, WJx, pos, b, bz)
    S = acc.matrix()
    return _System(S, b, bz, bx, Ninv, weak, tr_pt)


#: Worker threads of :func:`_add_blocks` (numpy and BLAS release the GIL; results are
#: applied in a fixed order, so they do not depend on the thread count).
BLOCK_THREADS = max(1, min(4, os.cpu_count() or 1))
#: Fewest observation rows for which :func:`_add_blocks` uses the worker threads.
BLOCK_THREADS_MIN_OBS = 20000


def _add_blocks(acc: _Accum, lins: list[ImageLin], pairs: _Pairs, Q: np.ndarray,
                c_o: np.ndarray, wr: np.ndarray, H: np.ndarray, WJx: np.ndarray,
                pos: np.ndarray, b: np.ndarray, bz: np.ndarray) -> None:
    """The groups' own blocks ``J^T (w I - G_oo) J`` and right-hand sides (``b``, ``bz`` in
    place), then the group pairs' blocks (module docstring).

    The blocks are computed in chunks by :data:`BLOCK_THREADS` worker threads and added by
    this thread in their order (the same sums whatever the thread count). Per-group and
    per-pair temporaries live in per-thread work buffers (fresh arrays of this size cost ~3x
    more than the arithmetic on them)."""
    own = [k for k, li in enumerate(lins) if li.J is not None]
    if not own:
        return
    nl_max = max(lins[k].J.shape[2] for k in own)  # type: ignore[union-attr]
    n_max = max(lins[k].obs.size for k in own)
    if pairs.o1.size:
        n_max = max(n_max, int(np.max(pairs.ends - pairs.starts)))
    size = 2 * n_max * nl_max
    local = threading.local()

    def buffers() -> list[np.ndarray]:
        if getattr(local, "wk", None) is None:
            local.wk = [np.empty(size) for _ in range(4)]
        return local.wk

    def mul22(A: np.ndarray, B: np.ndarray, wk: list[np.ndarray]) -> np.ndarray:
        """``A @ B`` for (n, 2, 2) @ (n, 2, k) into the work buffers 1, 2."""
        n, k = B.shape[0], B.shape[2]
        out = wk[1][:2 * n * k].reshape(n, 2, k)
        tmp = wk[2][:2 * n * k].reshape(n, 2, k)
        np.multiply(A[:, :, 0, None], B[:, None, 0, :], out=out)
        np.multiply(A[:, :, 1, None], B[:, None, 1, :], out=tmp)
        out += tmp
        return out

    def own_blocks(ks: list[int]) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
        wk = buffers()
        out = []
        for k in ks:
            li = lins[k]
            o = li.obs
            nl = li.J.shape[2]  # type: ignore[union-attr]
            Jf = li.J.reshape(-1, nl)  # type: ignore[union-attr]
            QJ = mul22(Q[o], li.J, wk).reshape(-1, nl)
            out.append((k, Jf.T @ QJ, Jf.T @ c_o[o].ravel(), Jf.T @ wr[o].ravel()))
        return out

    G = p1 = p2 = None
    if pairs.o1.size:
        G = _abt(H[pairs.o1], WJx[pairs.o2])  # (P, 2, 2)
        p1, p2 = pos[pairs.o1], pos[pairs.o2]

    def pair_blocks(ks: list[int]) -> list[tuple[int, np.ndarray]]:
        wk = buffers()
        out = []
        for k in ks:
            s0, s1 = int(pairs.starts[k]), int(pairs.ends[k])
            la, lb = lins[pairs.ga[k]], lins[pairs.gb[k]]
            m, nla, nlb = s1 - s0, la.J.shape[2], lb.J.shape[2]  # type: ignore[union-attr]
            A1 = wk[0][:2 * m * nla].reshape(m, 2, nla)
            np.take(la.J, p1[s0:s1], axis=0, out=A1)  # type: ignore[index]
            J2 = wk[3][:2 * m * nlb].reshape(m, 2, nlb)
            np.take(lb.J, p2[s0:s1], axis=0, out=J2)  # type: ignore[index]
            C2 = mul22(G[s0:s1], J2, wk)  # type: ignore[index]
            out.append((k, A1.reshape(-1, nla).T @ C2.reshape(-1, nlb)))
        return out

    def chunks(ks: list[int], n_chunk: int) -> list[list[int]]:
        return [ks[i:i + n_chunk] for i in range(0, len(ks), n_chunk)]

    runs = [_runs(li.gidx) if acc.dense else None for li in lins]
    n_work = BLOCK_THREADS if len(Q) >= BLOCK_THREADS_MIN_OBS else 1  # small: not worth it
    pk = list(range(pairs.starts.size)) if pairs.o1.size else []
    own_c, pair_c = chunks(own, 8), chunks(pk, 16)
    if n_work > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(n_work) as ex:
            # windows of chunks: finished blocks wait for this thread at most one window
            win = 16 * n_work
            for i in range(0, len(own_c), win):
                _apply_blocks(acc, lins, pairs, ex.map(own_blocks, own_c[i:i + win]), (),
                              b, bz, runs)
            for i in range(0, len(pair_c), win):
                _apply_blocks(acc, lins, pairs, (), ex.map(pair_blocks, pair_c[i:i + win]),
                              b, bz, runs)
    else:
        _apply_blocks(acc, lins, pairs, map(own_blocks, own_c), map(pair_blocks, pair_c),
                      b, bz, runs)


def _apply_blocks(acc: _Accum, lins: list[ImageLin], pairs: _Pairs, own_res: Any,
                  pair_res: Any, b: np.ndarray, bz: np.ndarray,
                  runs: list[Any]) -> None:
    """Add the blocks of :func:`_add_blocks` in their order (``runs``: per lin, the runs
    of its ``gidx``, for the dense matrix)."""
    for chunk in own_res:
        for k, blk, rb, rbz in chunk:
            gidx = lins[k].gidx
            acc.add_own(k, gidx, blk, runs[k])
            b[gidx] -= rb
            bz[gidx] -= rbz
    for chunk in pair_res:
        for k, B in chunk:
            a, bb = pairs.ga[k], pairs.gb[k]
            acc.add_pair(k, lins[a].gidx, lins[bb].gidx, -B, runs[a], runs[bb])


def _back_substitute(lins: list[ImageLin], sysm: _System, dz: np.ndarray, WJx: np.ndarray,
                     psum: PointSum, n_obs: int) -> np.ndarray:
    t = np.zeros((n_obs, 2))
    for li in lins:
        if li.J is not None:
            t[li.obs] = np.einsum("nka,a->nk", li.J, dz[li.gidx])
    rhs = sysm.bx - psum(np.einsum("nki,nk->ni", WJx, t))
    dX = np.einsum("nij,nj->ni", sysm.Ninv, rhs)
    dX[sysm.weak] = 0.0
    return dX


def solve(
    problem: Problem,
    X0: np.ndarray,
    obs_point: np.ndarray,
    obs_w: np.ndarray,
    priors: PointPriors,
    *,
    dem: Any = None,
    dem_weight: float = 0.0,
    tie_mask: np.ndarray | None = None,
    robust: bool = True,
    reject_k: float = 4.3,
    huber_k: float | None = None,
    max_iter: int = 30,
    tol: float = 2e-5,
    ftol: float = 1e-6,
    reject_rtol: float = 1e-3,
    max_reject_rounds: int = 4,
    vce_groups: np.ndarray | None = None,
    vce_local_params: np.ndarray | None = None,
    z0: np.ndarray | None = None,
    rejected0: np.ndarray | None = None,
    feedback: Any = None,
    raise_on_failure: bool = True,
    predict_only: bool = False,
) -> SolveResult:
    """Adjust ``problem`` parameters and ground points (see module docstring).

    Args:
        problem: the model (parameter layout, linearisation, pseudo-observations).
        X0: (n_pts, 3) initial ECEF points (forward intersections).
        obs_point: (n_obs,) point index of each observation row.
        obs_w: (n_obs,) weights ``sigma_ref^2 / sigma_obs^2``.
        priors: control-point priors (ECEF target, ENU weights).
        dem, dem_weight: height source constraining the tie points' heights (``tie_mask``).
        robust: reject gross errors (module docstring); reject_k: threshold in robust sigmas.
        huber_k: with ``robust``, also down-weight the kept observations whose standardised
            residual exceeds ``huber_k`` robust sigmas (Huber weights, module docstring).
        max_iter: most accepted Gauss-Newton / LM steps.
        tol: parameter step (scaled units) below which (with point steps < 0.1 mm) the
            solution has converged; ftol: relative cost change / predicted reduction likewise.
        reject_rtol: relative cost change below which a rejection round is made.
        max_reject_rounds: rejection rounds before the set is frozen.
        vce_groups: (n_obs,) group index (>= 0) of each observation for variance-component
            estimation (module docstring), or None; vce_local_params: parameters owned by each
            group (for its redundancy).
        z0, rejected0: warm start (parameters, rejected observations).
        feedback: progress / cancel.
        raise_on_failure: raise ConvergenceError (``.partial`` = the result) when not converged.
        predict_only: one Gauss-Newton step without moving: the result's ``cost`` is the
            quadratic model's prediction after the step (scoring candidate models, e.g. jitter
            frequencies), ``z``/``X`` are the stepped values, statistics are those of the start.
    """
    fb = ensure_feedback(feedback)
    n_pts = X0.shape[0]
    n_obs = obs_point.size
    X = X0.copy()
    z = np.zeros(problem.n_par) if z0 is None else z0.copy()
    rejected = np.zeros(n_obs, bool) if rejected0 is None else rejected0.copy()
    frozen = not robust
    psum = PointSum(obs_point, n_pts)
    has_prior = np.any(priors.weight > 0, axis=1)
    gcp_obs = has_prior[obs_point]
    n_views = np.bincount(obs_point[obs_w > 0], minlength=n_pts)[obs_point]
    alpha = math.exp(-0.5 * reject_k ** 2)  # the tail of a 2-D Rayleigh at reject_k sigma
    cons = problem.constraints()
    if cons:
        rows = np.concatenate([np.full(len(idx), k) for k, (idx, _, _) in enumerate(cons)])
        cols = np.concatenate([idx for idx, _, _ in cons])
        vals = np.concatenate([coef for _, coef, _ in cons])
        C = sp.csr_matrix((vals, (rows, cols)), shape=(len(cons), problem.n_par))
        wc = np.array([cw for _, _, cw in cons], float)
    else:
        C, wc = None, np.zeros(0)
    n_groups_vce = 0 if vce_groups is None else int(np.max(vce_groups)) + 1
    factors = None if vce_groups is None else np.ones(n_groups_vce)
    vce_rounds = 0
    obs_w_eff = obs_w.astype(float).copy()
    w_base = obs_w_eff.copy()  # obs_w times the variance factors (no Huber weights)
    hub = np.ones(n_obs)  # Huber weights of the kept observations (huber_k)
    hist: list[dict[str, float]] = []
    pairs: _Pairs | None = None
    all_pairs: _Pairs | None = None  # over every observation (filtered per active set)
    pattern_cache: dict[str, Any] = {}  # sparse reduced matrix: its sparsity pattern
    lam = 0.0
    converged = False
    reason = f"no convergence in {max_iter} iterations"
    rounds = 0

    def weigh(st_: dict[str, Any], z_: np.ndarray, X_: np.ndarray) -> dict[str, Any]:
        res_ = st_["res"]
        act = ~rejected & np.all(np.isfinite(res_), axis=1) & (obs_w_eff > 0)
        cnt = np.bincount(obs_point[act], minlength=n_pts)
        ok = (cnt >= 2) | (has_prior & (cnt >= 1))
        act &= ok[obs_point]
        w_ = np.where(act, obs_w_eff, 0.0)
        cost_, E_, dE_, dres_ = _cost_terms(problem, z_, X_, res_, w_, priors, C, wc, dem,
                                            dem_weight, tie_mask)
        st_.update(active=act, pt_ok=ok, w=w_, cost=cost_, E=E_, dE=dE_, dem_res=dres_)
        return st_

    def evaluate(z_: np.ndarray, X_: np.ndarray) -> dict[str, Any]:
        lins_ = problem.linearize(z_, X_)
        res_, JX_, grp_, pos_ = _gather(lins_, n_obs)
        return weigh(dict(lins=lins_, res=res_, JX=JX_, grp=grp_, pos=pos_), z_, X_)

    st = evaluate(z, X)
    if not np.isfinite(st["cost"]):
        raise ConvergenceError("block adjustment: non-finite residuals (a point projects "
                               "outside an image model's domain).")
    it = 0
    n_lin = 1
    sysm: _System | None = None
    while it < max_iter:
        fb.check_cancel()
        if pairs is None or not np.array_equal(pairs.active, st["active"]):
            if (all_pairs is None or all_pairs.n_groups != len(st["lins"])
                    or not np.array_equal(all_pairs.grp, st["grp"])):
                all_pairs = _Pairs(np.ones(n_obs, bool), st["grp"], obs_point, n_pts,
                                   len(st["lins"]))
            pairs = all_pairs.restricted(st["active"])
        sysm = _build_system(problem, st["lins"], z, X, st["res"], st["JX"], st["w"],
                             st["pos"], pairs, psum, obs_point, priors, st["E"], st["dE"],
                             st["dem_res"], dem_weight, tie_mask, C, wc, st["pt_ok"],
                             has_prior, pattern_cache)
        WJx = st["w"][:, None, None] * st["JX"]
        if predict_only:
            dz = np.asarray(_factor(sysm.S, 0.0)(sysm.b)).ravel()
            dX = _back_substitute(st["lins"], sysm, dz, WJx, psum, n_obs)
            pred = float(sysm.bz @ dz + np.sum(sysm.bx * dX))
            return SolveResult(z + dz, X + dX, ~st["active"], st["res"], math.nan, math.nan, 1,
                               True, "prediction", np.zeros((n_pts, 3, 3)), st["pt_ok"], [],
                               [], None, None, float(st["cost"] - pred))
        accepted = False
        for _try in range(8):
            solve_fn = _factor(sysm.S, lam)
            if lam == 0.0:
                sysm.fac0 = solve_fn
            dz = np.asarray(solve_fn(sysm.b)).ravel()
            dX = _back_substitute(st["lins"], sysm, dz, WJx, psum, n_obs)
            new = evaluate(z + dz, X + dX)
            n_lin += 1
            # accept unless the cost rises by more than the convergence tolerance
            if np.isfinite(new["cost"]) and new["cost"] <= st["cost"] * (1 + ftol) + 1e-12:
                accepted = True
                break
            lam = max(lam * 10.0, 1e-5)
        it += 1
        pred = float(sysm.bz @ dz + np.sum(sysm.bx * dX))
        if not accepted:
            reason = f"no cost-reducing step found (damping up to {lam:.0e})"
            hist.append({"iteration": it, "cost": st["cost"], "rejected": int(rejected.sum()),
                         "damping": lam})
            break
        old_cost = st["cost"]
        z, X, st = z + dz, X + dX, new
        lam = lam / 10.0 if lam > 1e-9 else 0.0
        rel = (old_cost - st["cost"]) / max(st["cost"], 1e-300)
        step_z = float(np.max(np.abs(dz))) if dz.size else 0.0
        step_x = float(np.max(np.abs(dX))) if dX.size else 0.0
        hist.append({"iteration": it, "cost": st["cost"], "rejected": int(rejected.sum()),
                     "damping": lam, "rel_change": rel, "step_z": step_z, "step_x_m": step_x,
                     "predicted_rel": pred / max(st["cost"], 1e-300)})
        fb.set_progress(min(95.0, 100.0 * it / max_iter))
        small = (rel < ftol and pred < ftol * st["cost"]) or (step_z < tol and step_x < 1e-4)
        # robust rejection rounds (standardised residuals; control points never rejected)
        if not frozen and rel < reject_rtol:
            s = st["res"]
            ok = (st["active"] | (rejected & np.all(np.isfinite(s), axis=1))) & ~gcp_obs
            red_o, dof_o, _ = _obs_redundancy(problem, sysm, st, C, wc, obs_point, n_views)
            u = _standardised(s, w_base, red_o, dof_o, st["active"])
            s2 = _robust_scale2(u, dof_o, st["active"] & ~gcp_obs)
            # (floor: 0.01 px at sigma_ref, so that noise-free data keep their observations)
            s2 = max(s2, 1e-4)
            new_rej = (u > s2 * _chi2_isf(alpha, dof_o)) & ok
            n_change = int(np.count_nonzero(new_rej != rejected))
            rounds += 1
            if huber_k is not None:
                t = np.sqrt(np.maximum(u, 0.0) / s2)
                h_new = np.where(ok & (t > huber_k), huber_k / np.maximum(t, 1e-12), 1.0)
                if np.max(np.abs(h_new - hub)) > 0.02:
                    n_change = max(n_change, 1)
                hub = h_new
                obs_w_eff = w_base * hub
            if n_change:
                rejected = new_rej
                st = weigh(st, z, X)
            if n_change <= max(2, int(1e-4 * n_obs)) or rounds >= max_reject_rounds:
                frozen = True
            hist[-1]["rejection_round"] = rounds
            hist[-1]["rejection_changes"] = n_change
            hist[-1]["robust_sigma"] = math.sqrt(s2)
            if n_change:
                continue
        if not small:
            continue
        if not frozen:
            continue
        if factors is not None and vce_rounds < 6:
            f_new, _ = _variance_factors(st, sysm, vce_groups, vce_local_params, factors,
                                         n_groups_vce)
            vce_rounds += 1
            if np.max(np.abs(f_new / factors - 1.0)) > 0.02:
                factors = f_new
                w_base = obs_w * factors[vce_groups]
                obs_w_eff = w_base * hub
                st = weigh(st, z, X)
                hist[-1]["vce_round"] = vce_rounds
                continue
        converged = True
        reason = f"converged in {it} iterations"
        break
    # -- final statistics at the current state -------------------------------------------------
    res, w, active, pt_ok = st["res"], st["w"], st["active"], st["pt_ok"]
    r0 = np.where(np.isfinite(res), res, 0.0)
    vtpv = float(np.sum(w * np.sum(r0 ** 2, axis=1)))
    if sysm is not None:
        red_o, dof_o, red_img = _obs_redundancy(problem, sysm, st, C, wc, obs_point, n_views)
    else:  # no iteration made (max_iter 0): the counting estimate
        n_unk = 3 * int(pt_ok.sum()) + problem.n_par
        red_img = float(2 * int(active.sum()) - n_unk)
        red_o = np.where(active, 2.0, 0.0)
        dof_o = np.where(n_views <= 2, 1.0, 2.0)
    # sigma0 of the image observations (px): their v^T P v over their redundancy (the sum of
    # their redundancy numbers). The pseudo-observations and point priors are left out of
    # both: a weak prior keeps almost all of its redundancy but, its sigma being generous,
    # contributes almost nothing to v^T P v, which would bias sigma0 low.
    red = max(red_img, 1.0)
    if huber_k is not None and np.any(hub < 1.0):
        # Huber weights shrink v^T P v under the model by E[h t^2] / E[t^2] (t^2 ~ chi2(d)):
        # divide it out so that sigma0 stays the scale of the observations
        sel = active & (red_o > 0)
        if np.any(sel):
            vals, inv = np.unique(dof_o[sel], return_inverse=True)  # a few distinct values
            per = np.array([_huber_shrink(huber_k, float(d)) for d in vals])[inv]
            red *= float(np.sum(red_o[sel] * per)) / max(float(np.sum(red_o[sel])), 1e-12)
    sigma0 = math.sqrt(vtpv / red)
    suspicious = _suspicious_control(r0, w, st["dE"], priors, has_prior, obs_point, red_o,
                                     dof_o, active, gcp_obs, sigma0 ** 2)
    E = enu_frames(X)  # every point's frame (st["E"] may hold the control points' only)
    Nxx = _point_normals(st["JX"], w, psum, E, priors, st["dem_res"], dem_weight, tie_mask)
    Nxx[~pt_ok] += np.eye(3)
    cov_ecef = inv3(Nxx + 1e-12 * np.eye(3)) * sigma0 ** 2
    cov = np.einsum("nij,njk,nlk->nil", E, cov_ecef, E)
    gsig = None
    if vce_groups is not None and factors is not None and sysm is not None:
        _, gsig = _variance_factors(st, sysm, vce_groups, vce_local_params, factors,
                                    n_groups_vce)
    out = SolveResult(z, X, ~active, res.copy(), sigma0, float(red), it, converged, reason,
                      cov, pt_ok, hist, st["lins"], factors, gsig, float(st["cost"]),
                      suspicious, red_o)
    if not converged and raise_on_failure:
        raise ConvergenceError(f"block adjustment did not converge: {reason} (last steps: "
                               f"parameters {hist[-1].get('step_z', float('nan')):.2e} sigma, "
                               f"points {hist[-1].get('step_x_m', float('nan')):.2e} m).", out)
    return out


def _variance_factors(st: dict[str, Any], sysm: _System, groups: np.ndarray,
                      local_params: np.ndarray | None, factors: np.ndarray, n_groups: int
                      ) -> tuple[np.ndarray, np.ndarray]:
    """New weight factors per group and the group sigmas (px) (module docstring)."""
    res, w, active = st["res"], st["w"], st["active"]
    r0 = np.where(np.isfinite(res), res, 0.0)
    vpv = np.bincount(groups, weights=w * np.sum(r0 ** 2, axis=1), minlength=n_groups)
    red = np.bincount(groups, weights=np.where(active, 2.0 - sysm.tr_pt, 0.0),
                      minlength=n_groups)
    if local_params is not None:
        red = red - local_params
    red = np.maximum(red, 1.0)
    var = vpv / red  # in units of the current weights
    var_all = float(np.sum(vpv) / np.sum(red))
    f_new = factors * var_all / np.maximum(var, 1e-30)
    return f_new, np.sqrt(var / factors)



# -- redundancy numbers, standardised residuals, outlier tests ------------------------------------
def _chi2_isf(alpha: float, dof: np.ndarray) -> np.ndarray:
    """Upper ``alpha`` quantile of chi2 with ``dof`` degrees of freedom (elementwise)."""
    from scipy.stats import chi2

    u, inv = np.unique(np.asarray(dof, float), return_inverse=True)  # a few distinct values
    return np.asarray(chi2.isf(alpha, u), float)[inv].reshape(np.shape(dof))


def _prior_share(S: Any, prior_w: np.ndarray, C: sp.csr_matrix | None, wc: np.ndarray,
                 fac0: Any = None) -> float:
    """``tr(S^-1 (P_z + C^T W_c C))``: the summed leverage of the parameter pseudo-observations
    and constraints in the reduced system (so ``n_par - share`` is the parameters' share of
    the redundancy taken from the image observations). Exact (inverse) for dense systems and
    sparse ones up to 2000 parameters, else a Hutchinson estimate with 32 fixed probes (a
    correction term: its ~1% scatter is far below the sampling scatter of sigma0)."""
    n = int(prior_w.size)
    if n == 0:
        return 0.0
    M = sp.diags(np.asarray(prior_w, float))
    if C is not None and C.shape[0]:
        M = M + (C.T.multiply(wc[None, :]).tocsr() @ C)
    M = sp.csr_matrix(M)
    if isinstance(S, np.ndarray):
        # S = R^T R (the matrix of _factor at no damping): S^-1 = Z Z^T with Z = R^-1, and
        # only the entries of S^-1 at the non-zeros of M are needed (row dot products of Z)
        cf = getattr(fac0, "chol", None)
        try:
            if cf is not None and not cf[1]:
                R = np.triu(cf[0])  # cho_factor leaves the other triangle unset
            else:
                A = S.copy()
                d = np.diag(A).copy()
                A[np.diag_indices_from(A)] += 1e-12 * max(float(d.max()), 1.0)
                R = sla.cholesky(A, lower=False, check_finite=False)
            Z, info = sla.lapack.dtrtri(R, lower=0)
            Z = np.triu(Z)
        except np.linalg.LinAlgError:
            info = -1
        if info == 0:
            Mc = M.tocoo()
            return float(np.sum(Mc.data * np.einsum("ij,ij->i", Z[Mc.row], Z[Mc.col])))
    solve_fn = fac0 if fac0 is not None else _factor(S, 0.0)
    if isinstance(S, np.ndarray) or n <= 2000:
        Sinv = np.asarray(solve_fn(np.eye(n)))
        return float(np.sum(M.multiply(Sinv.T)))
    rng = np.random.default_rng(0)
    V = rng.choice([-1.0, 1.0], size=(n, 32))
    SV = np.asarray(solve_fn(V)).reshape(n, 32)  # the 32 probes in one solve
    return float(np.mean(np.sum(SV * (M @ V), axis=0)))


def _obs_redundancy(problem: Any, sysm: _System, st: dict[str, Any], C: sp.csr_matrix | None,
                    wc: np.ndarray, obs_point: np.ndarray, n_views: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, float]:
    """Redundancy numbers of the 2-D image observations.

    ``r_o = 2 - tr(w Jx_o N_p^-1 Jx_o^T) - h_o^z``: the point share is exact (the 3x3 blocks);
    the parameter share ``h^z``, whose sum over the image observations is ``n_par - tr(S^-1
    (P_z + C^T W C))`` (:func:`_prior_share`), is spread over the observations in proportion
    to their point-reduced redundancy. Returns ``(r_o (n_obs,), dof_o (n_obs,), sum r_o)``;
    ``dof_o`` is the dimension of the observation's residual (1 for a point of two views, whose
    residual space is one-dimensional, else 2). Inactive observations get ``r_o = dof_o``
    (their residual is not shrunk by the adjustment)."""
    active = st["active"]
    pt_red = np.where(active, np.clip(2.0 - sysm.tr_pt, 0.0, 2.0), 0.0)
    tot = float(np.sum(pt_red))
    par = problem.n_par - _prior_share(sysm.S, problem.prior_w, C, wc, sysm.fac0)
    red_img = max(tot - max(par, 0.0), 1.0)
    f = red_img / tot if tot > 0 else 1.0
    dof = np.where(n_views <= 2, 1.0, 2.0)
    red_o = np.where(active, pt_red * f, dof)
    return red_o, dof, red_img


def _standardised(res: np.ndarray, w: np.ndarray, red_o: np.ndarray, dof: np.ndarray,
                  active: np.ndarray) -> np.ndarray:
    """``u_o = dof_o w_o |v_o|^2 / r_o``: under the model ``sigma^2 chi2(dof_o)`` (the squared
    standardised residual ``v / (sigma sqrt(r))`` of the paper's data snooping, in 2-D)."""
    r0 = np.where(np.isfinite(res), res, np.inf)
    v2 = w * np.sum(r0 ** 2, axis=1)
    return np.where(red_o > 1e-6, dof * v2 / np.maximum(red_o, 1e-6), 0.0)


def _huber_shrink(k: float, dof: float) -> float:
    """``E[h(t) t^2] / E[t^2]`` for ``t^2 ~ chi2(dof)``, ``h = min(1, k / t)``."""
    from scipy import integrate
    from scipy.stats import chi2

    k2 = k * k
    inner = integrate.quad(lambda x: x * chi2.pdf(x, dof), 0.0, k2)[0]
    outer = integrate.quad(lambda x: k * math.sqrt(x) * chi2.pdf(x, dof), k2, np.inf)[0]
    return (inner + outer) / float(dof)


def _robust_scale2(u: np.ndarray, dof: np.ndarray, sel: np.ndarray) -> float:
    """Robust ``sigma^2`` from standardised residuals: median of ``u / median(chi2(dof))``."""
    from scipy.stats import chi2

    if not np.any(sel):
        return 1.0
    vals, inv = np.unique(dof[sel], return_inverse=True)  # a few distinct values
    med = np.asarray(chi2.median(vals), float)[inv]
    return float(np.median(u[sel] / med))


def _suspicious_control(res: np.ndarray, w: np.ndarray, dE: np.ndarray, priors: PointPriors,
                        has_prior: np.ndarray, obs_point: np.ndarray, red_o: np.ndarray,
                        dof: np.ndarray, active: np.ndarray, gcp_obs: np.ndarray, s2: float,
                        alpha: float = 1e-3) -> dict[int, float]:
    """Control points whose misfit fails a global test (they are reported, never rejected).

    Per control point ``T_p = sum_o w |v_o|^2 + sum_k p_k dE_k^2`` (its image residuals and its
    departure from the published coordinates) over ``sigma^2`` with ``sigma^2`` the larger of
    the a posteriori variance and the robust variance of the control points themselves (so
    image observations of control points that are all noisier than the tie points do not flag
    every one); flagged when ``T_p`` exceeds the chi2 quantile of its redundancy at a
    Bonferroni level ``alpha / n_control`` (stricter than the tie-point rule)."""
    from scipy.stats import chi2

    n_pts = has_prior.size
    sel = active & gcp_obs
    if not np.any(sel):
        return {}
    r0 = np.where(np.isfinite(res), res, 0.0)
    T = np.bincount(obs_point[sel], weights=w[sel] * np.sum(r0[sel] ** 2, axis=1),
                    minlength=n_pts)
    T += np.sum(priors.weight * dE ** 2, axis=1)
    R = np.bincount(obs_point[sel], weights=red_o[sel], minlength=n_pts)
    pts = np.flatnonzero(has_prior & (R > 0.5))
    if pts.size == 0:
        return {}
    Tp, Rp = T[pts], R[pts]
    s2_c = float(np.median(Tp / chi2.median(Rp))) if pts.size >= 3 else 0.0
    scale = max(s2, s2_c, 1e-12)
    thr = chi2.isf(alpha / pts.size, Rp)
    ratio = Tp / scale / thr
    return {int(p): float(q) for p, q in zip(pts, ratio, strict=True) if q > 1.0}


