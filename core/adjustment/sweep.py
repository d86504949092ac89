"""GCP-count sweep: check-point statistics for 0, 1, 4, ..., all GCPs (seed Tables I and IV).

:func:`gcp_sweep` adjusts one block again and again with :func:`~.core.adjust_block`, each time
with a different number ``n`` of ground control points chosen among the candidate GCPs, for each
model asked (RFM affine and EGSM by default), and tabulates the check-point differences like the
seed's Table I (RFM) and Table IV (EGSM): mean, standard deviation and RMSE of X (east), Y
(north), XY (planimetric) and Z (height), metres (:func:`.stats.check_table`).

Which points are GCPs (the **selection rule**, deterministic, in a local plane: east/north metres
of an equirectangular projection about the candidates' mean latitude):

- ``n = 0``: none (tie points only; plus the DEM as tie-point height control when ``dem`` is
  given. Without GCPs and without a DEM the block's datum rests on the pseudo-observations of the
  initial models alone: the vendor orientation, seed Table I row 0);
- ``n = 1``: the candidate nearest the centre of the candidates' bounding box;
- ``n = 2 .. 4``: the candidates nearest the bounding-box corners, in the order south-west,
  north-east, north-west, south-east (each corner takes the nearest candidate not taken yet), so
  two GCPs lie on a diagonal;
- ``n > 4``: those four, then greedy farthest-point sampling (each next GCP is the candidate
  farthest from the GCPs chosen so far; ties: the first in candidate order);
- ``"all"`` (or ``n`` = number of candidates): every candidate.

So the sets for ``n >= 2`` are nested (each contains the smaller ones); ``n = 1`` is the central
point (the seed's single GCP removes the datum offset, Section III).

Check points: in each adjustment every ``points.csv`` point that is not a GCP of that row is a
check point (unused candidates included), but the tables report one **fixed** check set for all
rows, so that rows are comparable: the block's check-role points that are not candidates
(``check``); the statistics over all non-GCP points are kept too (``check_all``).
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..errors import ConvergenceError, InputError
from ..feedback import Feedback, ensure_feedback
from ..fileio import atomic_write_text
from . import stats as st
from .block import Block, as_block

__all__ = ["gcp_sweep", "SweepResult", "SweepRow", "spread_points", "DEFAULT_COUNTS"]

#: Default GCP counts of a sweep (seed Tables I / IV use 0, 1, 4, 5, 8, 9, 19 = all).
DEFAULT_COUNTS: tuple[int | str, ...] = (0, 1, 4, 8, "all")
#: Models of a sweep by default (seed Table I: RFM affine; Table IV: EGSM).
DEFAULT_MODELS: tuple[str, ...] = ("rfm-affine", "egsm")
#: Mean Earth radius (m) of the local plane of the selection rule (ranks only, not accuracy).
_R_EARTH_M = 6371008.8
_COMPONENTS = ("X", "Y", "XY", "Z")
_STATS = ("mean", "std", "rmse")
#: options of adjust_block the sweep sets itself
_OWN_OPTIONS = ("control", "compare", "model", "feedback")


# ------------------------------------------------------------------------------------------------
# selection rule
# ------------------------------------------------------------------------------------------------
def _local_plane(lon: np.ndarray, lat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """East/north (m) of an equirectangular projection about the mean position."""
    lon = np.asarray(lon, float)
    lat = np.asarray(lat, float)
    lat0 = math.radians(float(np.mean(lat)))
    x = np.radians(lon - float(np.mean(lon))) * _R_EARTH_M * math.cos(lat0)
    y = np.radians(lat - float(np.mean(lat))) * _R_EARTH_M
    return x, y


def spread_points(lon: Any, lat: Any, n: int) -> np.ndarray:
    """Indices of ``n`` well-spread points among (lon, lat) degrees (the module's selection
    rule: 1 = nearest the bounding-box centre; 2..4 = nearest the corners SW, NE, NW, SE; then
    farthest-point sampling). ``n >= len(lon)`` gives every index in order."""
    x, y = _local_plane(lon, lat)
    m = x.size
    n = int(n)
    if n <= 0:
        return np.zeros(0, int)
    if n >= m:
        return np.arange(m)
    if n == 1:
        cx, cy = 0.5 * (x.min() + x.max()), 0.5 * (y.min() + y.max())
        return np.array([int(np.argmin(np.hypot(x - cx, y - cy)))])
    corners = ((x.min(), y.min()), (x.max(), y.max()), (x.min(), y.max()), (x.max(), y.min()))
    chosen: list[int] = []
    taken = np.zeros(m, bool)
    for cx, cy in corners[:min(n, 4)]:
        d = np.where(taken, np.inf, np.hypot(x - cx, y - cy))
        j = int(np.argmin(d))
        chosen.append(j)
        taken[j] = True
    dmin = np.min(np.hypot(x[:, None] - x[chosen][None, :], y[:, None] - y[chosen][None, :]),
                  axis=1)
    while len(chosen) < n:
        j = int(np.argmax(np.where(taken, -1.0, dmin)))
        chosen.append(j)
        taken[j] = True
        dmin = np.minimum(dmin, np.hypot(x - x[j], y - y[j]))
    return np.array(chosen, int)


# ------------------------------------------------------------------------------------------------
# results
# ------------------------------------------------------------------------------------------------
@dataclass
class SweepRow:
    """One adjustment of the sweep.

    ``model``; ``requested`` (the count asked: an int or "all"); ``n_gcp`` (GCPs used);
    ``control`` (their ids); ``check`` (:func:`.stats.check_table` of the fixed check set, m);
    ``check_all`` (the same over every non-GCP point of ``points.csv``); ``sigma0`` (px);
    ``converged``/``reason`` (the solver's; a ConvergenceError's message when it failed);
    ``iterations``; ``seconds`` (wall time); ``note`` (e.g. the datum defect of 0 GCPs, no DEM).
    """

    model: str
    requested: int | str
    n_gcp: int
    control: list[str]
    check: dict[str, dict[str, float]]
    check_all: dict[str, dict[str, float]]
    sigma0: float
    converged: bool
    reason: str
    iterations: int = 0
    seconds: float = math.nan
    note: str = ""

    @property
    def label(self) -> str:
        """``"all (19)"`` or ``"4"``: the row's GCP count as shown in the tables."""
        return f"all ({self.n_gcp})" if self.requested == "all" else str(self.n_gcp)


@dataclass
class SweepResult:
    """Output of :func:`gcp_sweep`: ``rows`` (model-major, counts ascending), the ``counts``
    and ``models`` swept, the ``candidates`` (GCP candidate ids), the fixed ``check_ids`` and
    the adjustment ``options`` passed through."""

    rows: list[SweepRow]
    counts: list[int | str]
    models: list[str]
    candidates: list[str]
    check_ids: list[str]
    options: dict[str, Any] = field(default_factory=dict)

    def row(self, model: str, n_gcp: int | str) -> SweepRow:
        """The row of ``model`` with ``n_gcp`` GCPs (``"all"`` = every candidate)."""
        n = len(self.candidates) if n_gcp == "all" else int(n_gcp)
        for r in self.rows:
            if r.model == model and r.n_gcp == n:
                return r
        raise KeyError(f"no sweep row for model {model!r} with {n_gcp} GCPs")

    def table(self) -> list[dict[str, Any]]:
        """One flat dict per row: ``model``, ``n_gcp``, ``requested``, ``control`` (ids joined
        by ``;``), ``n_check``, ``<X|Y|XY|Z>_<mean|std|rmse>`` (m, fixed check set),
        ``n_check_all``, ``all_XY_rmse``, ``all_Z_rmse`` (m, every non-GCP point),
        ``sigma0_px``, ``converged``, ``iterations``, ``seconds``, ``reason``, ``note``."""
        out = []
        for r in self.rows:
            d: dict[str, Any] = {"model": r.model, "n_gcp": r.n_gcp,
                                 "requested": str(r.requested), "control": ";".join(r.control),
                                 "n_check": int(r.check["XY"]["n"])}
            for c in _COMPONENTS:
                for s in _STATS:
                    d[f"{c}_{s}"] = r.check[c][s]
            d.update(n_check_all=int(r.check_all["XY"]["n"]),
                     all_XY_rmse=r.check_all["XY"]["rmse"], all_Z_rmse=r.check_all["Z"]["rmse"],
                     sigma0_px=r.sigma0, converged=bool(r.converged), iterations=r.iterations,
                     seconds=r.seconds, reason=r.reason, note=r.note)
            out.append(d)
        return out

    def to_csv(self, path: str | os.PathLike[str]) -> str:
        """Write :meth:`table` as CSV (header line; floats with ``repr`` precision, NaN
        empty); atomic. Returns the path."""
        rows = self.table()
        buf = io.StringIO()
        cols = list(rows[0]) if rows else ["model", "n_gcp"]
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(cols)
        for d in rows:
            w.writerow(["" if isinstance(v, float) and not math.isfinite(v) else
                        (repr(v) if isinstance(v, float) else v) for v in (d[c] for c in cols)])
        atomic_write_text(path, buf.getvalue())
        return os.fspath(path)

    def write_report(self, path: str | os.PathLike[str]) -> str:
        """HTML report: per model a table laid out like the seed's Table I / IV (rows = number
        of GCPs; mean, std, RMSE of X, Y, XY, Z over the fixed check set), the models side by
        side, a plot of check RMSE XY and Z against the number of GCPs per model (cf. seed
        Fig. 8) and the GCP ids per row. Atomic; returns the path."""
        return _write_report(self, path)


def _rmse_figure(res: SweepResult) -> Any:
    """Check RMSE XY and Z (m) against the number of GCPs, one line per model (seed Fig. 8)."""
    from ..report import new_figure

    fig = new_figure(figsize=(9, 3.4))
    styles = {"rfm-affine": ("tab:blue", "s", "--"), "egsm": ("tab:red", "o", "-")}
    for k, (comp, title) in enumerate((("XY", "(a) horizontal"), ("Z", "(b) vertical"))):
        ax = fig.add_subplot(1, 2, k + 1)
        for model in res.models:
            rr = [r for r in res.rows if r.model == model]
            col, mk, ls = styles.get(model, ("0.3", "^", ":"))
            ax.plot([r.n_gcp for r in rr], [r.check[comp]["rmse"] for r in rr], color=col,
                    marker=mk, ls=ls, label=model)
        ax.set_xlabel("number of GCPs")
        ax.set_ylabel(f"check RMSE {comp} (m)")
        ax.set_title(title, fontsize=9)
        ax.grid(True, color="0.85", lw=0.5)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _write_report(res: SweepResult, path: str | os.PathLike[str]) -> str:
    from ..report import HtmlReport

    rep = HtmlReport("egsm GCP sweep", subtitle=" vs ".join(res.models))
    n_chk = len(res.check_ids)
    rep.paragraph(
        f"Check-point differences estimated - published (X east, Y north, XY planimetric, Z "
        f"ellipsoidal height; metres) over one fixed check set of {n_chk} point(s) (the "
        f"block's check-role points), for {', '.join(str(c) for c in res.counts)} GCP(s) "
        f"chosen among {len(res.candidates)} candidate(s): 1 = nearest the centre, 2-4 = "
        "nearest the corners of the candidates' bounding box, then farthest-point sampling. "
        "XY mean = mean length of the planimetric differences, XY std = their standard "
        "deviation.", note=True)
    head = (["GCPs"] + [f"mean {c}" for c in _COMPONENTS] + [f"std {c}" for c in _COMPONENTS]
            + [f"RMSE {c}" for c in _COMPONENTS] + ["check points", "sigma0 (px)",
                                                    "converged"])
    paper = {"rfm-affine": "seed Table I", "egsm": "seed Table IV"}
    for model in res.models:
        rows = []
        for r in (r for r in res.rows if r.model == model):
            rows.append([r.label] + [r.check[c]["mean"] for c in _COMPONENTS]
                        + [r.check[c]["std"] for c in _COMPONENTS]
                        + [r.check[c]["rmse"] for c in _COMPONENTS]
                        + [int(r.check["XY"]["n"]), r.sigma0, r.converged])
        rep.heading(f"{model} block adjustment results (unit: m)")
        rep.table(head, rows, caption=f"{model}: check points vs number of GCPs (cf. "
                                      f"{paper.get(model, 'seed Tables I / IV')})", digits=3)
    if len(res.models) > 1:
        rep.heading("Models side by side")
        counts = sorted({r.n_gcp for r in res.rows})
        lab = {r.n_gcp: r.label for r in res.rows}
        rows = []
        for n in counts:
            row: list[Any] = [lab[n]]
            for model in res.models:
                rr = [r for r in res.rows if r.model == model and r.n_gcp == n]
                row += ([rr[0].check["XY"]["rmse"], rr[0].check["Z"]["rmse"]] if rr
                        else [math.nan, math.nan])
            rows.append(row)
        rep.table(["GCPs"] + [f"{m} RMSE {c}" for m in res.models for c in ("XY", "Z")], rows,
                  caption="Check RMSE (m) of both models on the same GCPs and check points",
                  digits=3)
    rep.figure(_rmse_figure(res), caption="Check RMSE against the number of GCPs, per model "
                                          "(cf. seed Fig. 8)")
    rep.heading("GCPs and all non-GCP points", 3)
    rep.table(["model", "GCPs", "GCP ids", "non-GCP points", "RMSE XY (m)", "RMSE Z (m)",
               "iterations", "time (s)", "reason"],
              [[r.model, r.label, " ".join(r.control) or "\u2013",
                int(r.check_all["XY"]["n"]), r.check_all["XY"]["rmse"],
                r.check_all["Z"]["rmse"], r.iterations, r.seconds,
                r.reason + (f" ({r.note})" if r.note else "")] for r in res.rows],
              caption="Every point of points.csv that is not a GCP of the row is a check "
                      "point of that adjustment (unused candidates included)", digits=3)
    if res.options:
        rep.paragraph("Adjustment options: " + ", ".join(f"{k}={v}" for k, v in
                                                         sorted(res.options.items())),
                      note=True)
    return rep.write(path)


# ------------------------------------------------------------------------------------------------
# the sweep
# ------------------------------------------------------------------------------------------------
def _resolve_counts(counts: Any, n_cand: int) -> list[tuple[int | str, int]]:
    """(requested, n) per count, ascending in n, duplicates removed; InputError naming
    ``counts``."""
    if isinstance(counts, (str, int)):
        counts = [counts]
    try:
        items = list(counts)
    except TypeError:
        raise InputError(f"gcp_sweep: counts {counts!r}; give a list of GCP counts (integers "
                         ">= 0) and/or 'all'.") from None
    if not items:
        raise InputError("gcp_sweep: counts is empty; give e.g. (0, 1, 4, 8, 'all').")
    out: dict[int, int | str] = {}
    for c in items:
        if isinstance(c, str) and c.strip().lower() == "all":
            req: int | str = "all"
            n = n_cand
        else:
            try:
                if isinstance(c, bool) or float(c) != int(float(c)):
                    raise ValueError
                n = int(float(c))
            except (TypeError, ValueError):
                raise InputError(f"gcp_sweep: counts contains {c!r}; every count must be an "
                                 "integer >= 0 or 'all'.") from None
            if n < 0:
                raise InputError(f"gcp_sweep: counts contains {n}; a GCP count must be >= 0.")
            if n > n_cand:
                raise InputError(f"gcp_sweep: counts contains {n} but the block has only "
                                 f"{n_cand} candidate GCP(s); use at most {n_cand} or 'all'.")
            req = n
        if n not in out or req == "all":
            out[n] = req
    return [(out[n], n) for n in sorted(out)]


def _with_recovered_models(blk: Block, fb: Feedback) -> Block:
    """The block with an EGSM attached to every image (recovered from its RPC once, instead of
    once per adjustment of the sweep; :func:`.core.egsm_models`)."""
    if all(hasattr(im.model, "attitude_correction") for im in blk.images):
        return blk
    from .core import egsm_models

    models = egsm_models(blk, fb)
    images = [replace(im, model=models[im.image_id]) for im in blk.images]
    return replace(blk, images=images, drops=dict(blk.drops), messages=list(blk.messages))


def gcp_sweep(
    block: Any,
    counts: Any = DEFAULT_COUNTS,
    models: Any = DEFAULT_MODELS,
    *,
    candidates: list[str] | None = None,
    feedback: Feedback | None = None,
    **options: Any,
) -> SweepResult:
    """Adjust ``block`` with 0, 1, 4, ..., all GCPs per model and tabulate the check points.

    Args:
        block: block folder (exchange format), :class:`~.block.Block` or SimulatedBlock.
        counts: GCP counts (integers >= 0 and/or ``"all"``); sorted, duplicates removed.
        models: models of :func:`~.core.adjust_block` ("rfm-affine", "egsm").
        candidates: ids of the points GCPs are chosen from (default: every ``points.csv``
            point with role control, in file order).
        feedback: progress over the rows (each adjustment a scaled part), cancel.
        options: passed to every :func:`~.core.adjust_block` call (``dem``, ``ccd_segments``,
            ``jitter_frequencies``, ``pass_shared``, ``affine``, ``sigmas``, ...); not
            ``control``, ``compare`` or ``model`` (the sweep sets them).

    Returns:
        :class:`SweepResult`; a row whose adjustment did not converge carries the partial
        result's statistics (NaN when there is none), ``converged=False`` and the reason.

    Raises:
        InputError: bad ``counts`` (negative, not an integer, more than the candidates),
        ``models``, ``candidates`` or options; Cancelled.

    The GCP selection rule and the fixed check set are described in the module docstring.
    """
    from .core import MODELS, adjust_block

    fb = ensure_feedback(feedback)
    own = sorted(set(options) & set(_OWN_OPTIONS))
    if own:
        raise InputError(f"gcp_sweep: option(s) {own} are set by the sweep itself; remove "
                         "them (counts and candidates choose the control points).")
    if isinstance(models, str):
        models = [models]
    models = list(dict.fromkeys(models))
    bad = [m for m in models if m not in MODELS]
    if bad or not models:
        raise InputError(f"gcp_sweep: models {bad or models!r}; choose among {list(MODELS)}.")
    blk = as_block(block)
    pt_ids = [str(p) for p in blk.pt_id]
    if candidates is None:
        cand = [p for p, r in zip(pt_ids, blk.pt_role, strict=True) if r == "control"]
    else:
        cand = list(dict.fromkeys(str(c) for c in candidates))
        missing = [c for c in cand if c not in set(pt_ids)]
        if missing:
            raise InputError(f"gcp_sweep: candidates {missing[:8]} are not points of the "
                             "block's points.csv.")
    resolved = _resolve_counts(counts, len(cand))
    row_of = {p: k for k, p in enumerate(pt_ids)}
    ci = np.array([row_of[c] for c in cand], int)
    cand_set = set(cand)
    check_ids = [p for p, r in zip(pt_ids, blk.pt_role, strict=True)
                 if r == "check" and p not in cand_set]
    if not check_ids:
        fb.warning("gcp_sweep: no check-role point outside the candidates; the fixed check "
                   "set is empty (only the all-non-GCP statistics are filled).")
    if "egsm" in models:
        blk = _with_recovered_models(blk, fb)
    dem = options.get("dem")
    n_total = len(models) * len(resolved)
    rows: list[SweepRow] = []
    for mi, model in enumerate(models):
        for ki, (req, n) in enumerate(resolved):
            fb.check_cancel()
            k = mi * len(resolved) + ki
            sub = fb.scaled(100.0 * k / n_total, 100.0 * (k + 1) / n_total)
            sel = spread_points(blk.pt_lon[ci], blk.pt_lat[ci], n) if n else np.zeros(0, int)
            control = [cand[j] for j in sel]
            note = ""
            if n == 0:
                note = ("no GCP: tie points and the DEM as height control" if dem not in
                        (None, False) else "no GCP and no DEM: the datum rests on the "
                        "pseudo-observations of the initial models only (datum-defective)")
            t0 = time.perf_counter()
            try:
                res = adjust_block(blk, model, control=control, feedback=sub, **options)
                reason = res.reason
            except ConvergenceError as exc:
                res = exc.partial
                reason = str(exc)
            secs = time.perf_counter() - t0
            if res is None:
                nan = st.check_table(np.zeros((0, 3)))
                rows.append(SweepRow(model, req, n, control, nan, nan, math.nan, False, reason,
                                     0, secs, note))
            else:
                p = res.points
                fixed = np.isin(p.point_id, check_ids) & (p.role == "check")
                rows.append(SweepRow(model, req, n, control, st.check_table(p.d_enu[fixed]),
                                     st.check_table(p.d_enu[p.role == "check"]),
                                     float(res.sigma0), bool(res.converged), reason,
                                     int(res.iterations), secs, note))
            r = rows[-1]
            fb.info(f"GCP sweep {model}, {r.label} GCP(s): check RMSE XY "
                    f"{r.check['XY']['rmse']:.3f} m, Z {r.check['Z']['rmse']:.3f} m "
                    f"({r.check['XY']['n']} check points), sigma0 {r.sigma0:.3f} px")
    fb.set_progress(100)
    opts = {k: (v if isinstance(v, (int, float, str, bool, type(None), list, tuple, dict))
                else type(v).__name__) for k, v in options.items()}
    return SweepResult(rows, [req for req, _ in resolved], models, cand, check_ids, opts)
