"""Issue 8 end to end: rendered images -> extract_tie_points -> EGSM block adjustment gives
models as close to the truth as the simulator's own tie points do (within 20 %).

Truth: the simulator's true ground points (``truth/points.csv``) and their noise-free image
coordinates (``truth/observations.csv``); the matched block keeps the simulator's GCP / check
observations (as ``scripts/demo.sh`` builds ``pair_block``) and replaces its tie points by the
extracted ones.
"""

from __future__ import annotations

import csv
import os

import numpy as np
import pytest

from egsm.core.adjustment import adjust_block
from egsm.core.matching import extract_tie_points
from egsm.core.simulate import simulate_block


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _write(path, rows, fields):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)


@pytest.fixture(scope="module")
def blocks(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e")
    sim_dir, ties, matched = root / "pair", root / "ties", root / "matched"
    simulate_block("rendered_pair", sim_dir, seed=4, width=640, lines=640, n_tie=300,
                   render=True)
    extract_tie_points(sim_dir, ties, dem=sim_dir / "dem.tif")
    matched.mkdir()
    pts = _rows(sim_dir / "points.csv")
    gc = {r["point_id"] for r in pts if r["role"] in ("control", "check")}
    obs = _rows(ties / "observations.csv")
    obs += [r for r in _rows(sim_dir / "observations.csv") if r["point_id"] in gc]
    _write(matched / "observations.csv", obs, ["point_id", "image_id", "sample", "line",
                                               "sigma"])
    _write(matched / "points.csv", pts, list(pts[0]))
    imgs = _rows(sim_dir / "images.csv")
    for r in imgs:
        r["path"] = os.path.abspath(sim_dir / r["path"])
    _write(matched / "images.csv", imgs, list(imgs[0]))
    os.symlink(sim_dir / "dem.tif", matched / "dem.tif")
    return sim_dir, matched


def _truth_rms(sim_dir, models) -> float:
    """RMS (px) of model(true ground) - noise-free true image coordinates over all images."""
    tp = {r["point_id"]: r for r in _rows(sim_dir / "truth" / "points.csv")}
    ob = _rows(sim_dir / "truth" / "observations.csv")
    d2 = []
    for iid, m in models.items():
        rows = [r for r in ob if r["image_id"] == iid]
        lon = np.array([float(tp[r["point_id"]]["lon"]) for r in rows])
        lat = np.array([float(tp[r["point_id"]]["lat"]) for r in rows])
        h = np.array([float(tp[r["point_id"]]["height"]) for r in rows])
        s, l_ = m.project(lon, lat, h)
        d2.append((s - np.array([float(r["sample"]) for r in rows])) ** 2
                  + (l_ - np.array([float(r["line"]) for r in rows])) ** 2)
    return float(np.sqrt(np.mean(np.concatenate(d2))))


def test_matched_ties_as_good_as_the_simulators(blocks):
    sim_dir, matched = blocks
    ref = adjust_block(sim_dir, "egsm", dem=True)
    got = adjust_block(matched, "egsm", dem=True)
    assert got.converged and ref.converged
    # the robust step must leave every control observation in (their image noise is 3x the
    # matching noise, which a common tie-point rule would call gross)
    r = got.residuals
    assert not np.any(r.rejected & (r.role == "control"))
    tie = r.role == "tie"
    assert np.mean(r.rejected[tie]) < 0.05
    e_ref, e_got = _truth_rms(sim_dir, ref.models), _truth_rms(sim_dir, got.models)
    assert _truth_rms(sim_dir, ref.initial_models) > 3 * e_ref  # (unadjusted start models)
    assert e_got < 1.2 * e_ref, (e_got, e_ref)
    for comp in ("XY", "Z"):
        a, b = ref.check_stats[comp]["rmse"], got.check_stats[comp]["rmse"]
        assert b < 1.2 * a, (comp, b, a)
