"""Evaluation helpers that need no ground truth: the best scan match on a known map.

For logs without ground truth (CMU Wean) the reference pose of a scan is the pose near the estimate
whose scan fits the known map best: an exhaustive search of the likelihood-field score over a window
(independent of the filter and of its Gauss–Newton refinement), then a Gauss–Newton polish of the
winner. The distance between the filter's estimate and this reference says how far the estimate is from
the map's best explanation of the scan.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .config import RefineConfig
from .refine import candidate_grid, refine_pose
from .sensor_model import LikelihoodField, _field_loglik

FloatArray = NDArray[np.float64]


def best_match(pose: ArrayLike, points: ArrayLike, field: LikelihoodField, *, half_xy_m: float = 0.5,
               half_th_rad: float = 0.25) -> tuple[FloatArray, bool]:
    """The pose near ``pose`` whose endpoints ``points`` (m, 2, robot frame) score best on ``field``.

    Search: every pose on a grid of half a cell in x and y and 0.01 rad in theta within the window,
    scored with the likelihood-field lookup; then Gauss–Newton from the best candidate.

    Returns:
        The reference pose (3,), and whether it is *unambiguous*: the best candidate lies inside the
        window, not on its edge (on the edge the scan fits somewhere else better, and the window does not
        define a reference).
    """
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
    p0 = np.asarray(pose, dtype=np.float64).reshape(3)
    if pts.shape[0] == 0:
        return p0.copy(), False
    step = field.spec.meters_per_cell / 2
    cands = candidate_grid(p0, half_xy_m, step, half_th_rad, 0.01)
    out = np.empty(cands.shape[0])
    s = field.spec
    _field_loglik(cands, pts, field.loglik, s.origin_x, s.origin_y, 1.0 / s.meters_per_cell, field.far_loglik, out)
    best = cands[int(np.argmax(out))]
    d = best - p0
    d[2] = (d[2] + np.pi) % (2 * np.pi) - np.pi
    inside = abs(d[0]) < half_xy_m - step / 2 and abs(d[1]) < half_xy_m - step / 2 and abs(d[2]) < half_th_rad - 0.005
    res = refine_pose(best, pts, field, RefineConfig(max_correction_m=step * 2, max_correction_rad=0.02))
    return res.pose, bool(inside)
