"""Block adjustment timing: EGSM self-calibration and RFM affine on simulated ZY-3-like blocks.

Paper scale: 36 images (12 strips x 3 cameras), 40,000 tie points, 20 GCPs, noise 0.3 px;
EGSM with attitude order 6 (fixed, no adaptive rounds), no pass-shared jitter. Reported: wall
time of the solve, iterations, time per Gauss-Newton iteration, sigma0, peak memory (RSS).
"""

from __future__ import annotations

import resource
import time

from egsm.core.adjustment import adjust_block
from egsm.core.errors import ConvergenceError
from egsm.core.simulate import simulate_block


def _case(n_strips: int, n_tie: int, model: str) -> dict:
    sim = simulate_block("zy3", None, seed=7, n_tie=n_tie, n_strips=n_strips,
                         strip_offset=0.8)
    kw = {"attitude_order": 6, "pass_shared": False} if model == "egsm" else {}
    t = time.perf_counter()
    try:
        res = adjust_block(sim, model, max_iter=15, **kw)
    except ConvergenceError as exc:
        res = exc.partial
    dt = time.perf_counter() - t
    return {"images": len(sim.image_ids), "ties": n_tie, "obs": sim.n_observations,
            "model": model, "time_s": dt, "iterations": res.iterations,
            "per_iter_s": res.timings.get("solve", dt) / max(res.iterations, 1),
            "sigma0": res.sigma0, "converged": res.converged,
            "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def run() -> str:
    rows = [_case(2, 5000, "rfm-affine"), _case(2, 5000, "egsm"),
            _case(12, 40000, "rfm-affine"), _case(12, 40000, "egsm")]
    out = ["## Block adjustment (bench/bench_adjustment.py)", "",
           "| images | tie points | observations | model | time (s) | iterations | s / iter "
           "| sigma0 (px) | converged | peak RSS (MB) |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['images']} | {r['ties']:,} | {r['obs']:,} | {r['model']} | "
                   f"{r['time_s']:.1f} | {r['iterations']} | {r['per_iter_s']:.2f} | "
                   f"{r['sigma0']:.4f} | {r['converged']} | {r['rss_mb']:.0f} |")
    out.append("")
    return "\n".join(out)


if __name__ == "__main__":
    print(run())
