"""Simulator camera helpers: CCD segment layouts and random segment deformations.

The camera itself (:class:`Camera`, :class:`CCDSegment`) lives in :mod:`egsm.core.sensor.camera`.
"""

from __future__ import annotations

import numpy as np

from ..sensor.camera import Camera, CCDSegment

__all__ = ["Camera", "CCDSegment", "segment_layout", "random_deformation"]


def segment_layout(width: int, n_segments: int) -> list[tuple[float, float]]:
    """Equal-length segment boundaries ``[(first, last), ...]`` covering ``[0, width)`` px."""
    edges = np.linspace(0.0, float(width), n_segments + 1)
    return [(float(edges[k]), float(edges[k + 1])) for k in range(n_segments)]


def random_deformation(
    width: int,
    n_segments: int,
    rng: np.random.Generator,
    max_px: float = 0.6,
) -> tuple[CCDSegment, ...]:
    """Segments of equal length with random deformations reaching up to ~``max_px`` at their ends.

    Offsets ``U(-0.4, 0.4) max_px``, rotation/scale terms ``U(-0.4, 0.4) max_px``, bending
    ``U(-0.2, 0.2) max_px`` (so |dx|, |dy| <= max_px everywhere, of the order of the paper's
    Fig. 2 with the default 0.6 px). The along-CCD deformations are redrawn until ``dy`` never
    decreases across a joint: every joint is then a gap (a strip of ground directions of width
    ``dy(joint+) - dy(joint-)`` px seen by no detector), never an overlap, so that each ground
    direction has at most one detector and image -> ground -> image is exact everywhere.
    """
    layout = segment_layout(width, n_segments)
    scale = np.array([0.4, 0.4, 0.2]) * max_px
    cx = rng.uniform(-1.0, 1.0, size=(n_segments, 3)) * scale
    cy = rng.uniform(-1.0, 1.0, size=(n_segments, 3)) * scale
    for _ in range(10000):
        end = cy[:, 0] + cy[:, 1] + cy[:, 2]  # dy at q = +1
        start = cy[:, 0] - cy[:, 1] + cy[:, 2]  # dy at q = -1
        if np.all(start[1:] >= end[:-1]):
            break
        cy = rng.uniform(-1.0, 1.0, size=(n_segments, 3)) * scale
    else:  # pragma: no cover - practically unreachable for a handful of segments
        cy[:] = 0.0
    return tuple(
        CCDSegment(f, la, tuple(map(float, cx[k])), tuple(map(float, cy[k])))  # type: ignore
        for k, (f, la) in enumerate(layout)
    )
