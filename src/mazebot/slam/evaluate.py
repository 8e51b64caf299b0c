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


def truth_lag(odom_t: ArrayLike, odom: ArrayLike, truth_t: ArrayLike, truth: ArrayLike, *, window_s: float = 0.2,
              step_s: float = 0.02, search_s: float = 0.5, resolution_s: float = 0.005) -> dict[str, float] | None:
    """How late a ground-truth track is stamped against the odometry: the lag of its heading increments.

    Over a uniform grid of times t, the heading change of each track over ``[t − w/2, t + w/2]`` is
    compared; the lag δ minimising the mean squared difference between truth(t + δ) and odometry(t) is
    the truth's lag (its stamps move by −δ). Only the truth and the odometry are used — never the SLAM
    estimate — so the correction is the same for every estimator evaluated against the truth. A heading
    scale error of the odometry (the 2017 gyro's 5–9 %) does not move the minimum, only its depth.

    Returns ``{"lag_s", "rms_at_lag_rad", "rms_at_zero_rad"}``, or None when the tracks overlap by less
    than ten windows or the odometry does not turn.
    """
    ot = np.asarray(odom_t, dtype=np.float64)
    tt = np.asarray(truth_t, dtype=np.float64)
    oth = np.unwrap(np.asarray(odom, dtype=np.float64).reshape(-1, 3)[:, 2])
    tth = np.unwrap(np.asarray(truth, dtype=np.float64).reshape(-1, 3)[:, 2])
    if ot.size < 2 or tt.size < 2:
        return None
    lo = max(ot[0], tt[0]) + search_s + window_s
    hi = min(ot[-1], tt[-1]) - search_s - window_s
    if hi - lo < 10 * window_s:
        return None
    g = np.arange(lo, hi, step_s)
    h = window_s / 2

    def inc(t: FloatArray, th: FloatArray, q: FloatArray) -> FloatArray:
        return np.interp(q + h, t, th) - np.interp(q - h, t, th)

    wo = inc(ot, oth, g)
    if not np.any(np.abs(wo) > 0.01):
        return None
    lags = np.arange(-search_s, search_s + resolution_s / 2, resolution_s)
    cost = np.array([np.mean((inc(tt, tth, g + d) - wo) ** 2) for d in lags])
    i = int(np.argmin(cost))
    zero = float(np.mean((inc(tt, tth, g) - wo) ** 2))
    return {"lag_s": round(float(lags[i]), 4), "rms_at_lag_rad": float(np.sqrt(cost[i])),
            "rms_at_zero_rad": float(np.sqrt(zero))}
