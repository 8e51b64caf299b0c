"""Odometry–lidar time alignment from the data: scan-to-scan rotations against odometry rotations.

Recorded logs stamp odometry and lidar on different clocks and with different latencies (the 2017 MBot
logs: odometry on the BeagleBone, the lidar on the Raspberry Pi). A clock offset from message latencies
(the lower envelope of event time − utime) removes most of it, but not the latency of the data *before*
it is stamped. This module measures the remaining lag directly: for consecutive scans during turns, the
rotation between them is found by point-to-point ICP (Besl & McKay 1992) on the raw scans, and compared
with the odometry's rotation between the scans' mid times shifted by a lag δ; the δ with the least
squared difference is the lag. Only ground-truth-free data are used (lidar and odometry).

The scans' mid times come from the ray-timing model (:mod:`mazebot.slam.scan`), so δ also absorbs an
error in where the model puts the revolution. The result is applied by moving odometry stamps by −δ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .poses import PoseBuffer
from .scan import CleanScan

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class LagEstimate:
    """The measured lag (s; odometry stamps move by −lag_s), how many scan pairs it rests on, RMS fits."""

    lag_s: float
    pairs: int
    rms_at_zero_rad: float
    rms_at_lag_rad: float
    applied: bool

    def as_dict(self) -> dict[str, object]:
        return {"lag_s": self.lag_s, "pairs": self.pairs, "rms_at_zero_rad": self.rms_at_zero_rad,
                "rms_at_lag_rad": self.rms_at_lag_rad, "applied": self.applied}


def scan_points(scan: CleanScan) -> FloatArray:
    """Hit endpoints (m, 2) of a cleaned scan in the sensor frame (no deskew)."""
    h = scan.hit
    r = scan.ranges_m[h]
    a = scan.angles_rad[h]
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def icp_rotation(target: FloatArray, source: FloatArray, theta0: float = 0.0, iterations: int = 25,
                 max_pair_m: float = 0.15, sample: int = 120) -> tuple[float, float]:
    """Rotation (rad) of the rigid motion mapping ``source`` points onto ``target``, and the inlier fraction.

    Point-to-point ICP with a closed-form 2-D Kabsch step; ``source`` is subsampled to ``sample`` points.
    """
    if target.shape[0] < 10 or source.shape[0] < 10:
        return math.nan, 0.0
    tree = cKDTree(target)
    idx = np.linspace(0, source.shape[0] - 1, min(sample, source.shape[0])).astype(np.int64)
    src = source[idx]
    th, t = theta0, np.zeros(2)
    frac = 0.0
    for _ in range(iterations):
        c, s = math.cos(th), math.sin(th)
        moved = src @ np.array([[c, -s], [s, c]]).T + t
        d, j = tree.query(moved)
        ok = d < max_pair_m
        frac = float(ok.mean())
        if ok.sum() < 10:
            return math.nan, frac
        a, b = target[j[ok]], src[ok]
        ma, mb = a.mean(axis=0), b.mean(axis=0)
        hm = (b - mb).T @ (a - ma)
        th_new = math.atan2(hm[0, 1] - hm[1, 0], hm[0, 0] + hm[1, 1])
        c, s = math.cos(th_new), math.sin(th_new)
        t = ma - np.array([[c, -s], [s, c]]) @ mb
        if abs(th_new - th) < 1e-6:
            th = th_new
            break
        th = th_new
    return th, frac


def estimate_odometry_lag(scans: list[CleanScan], odom: PoseBuffer, *, max_pairs: int = 60,
                          min_rot_rad: float = 0.03, max_rot_rad: float = 0.6, search_s: float = 0.5,
                          min_pairs: int = 8, min_gain: float = 0.1) -> LagEstimate:
    """Lag (s) of the odometry behind the scans' modelled mid times, from turning scan pairs.

    Args:
        scans: cleaned scans in time order.
        odom: the odometry (already on the scans' clock as far as clock offsets go).
        max_pairs: at most this many pairs (the turning pairs with the largest odometry rotation).
        min_rot_rad: pairs whose odometry rotation is below this carry too little signal.
        max_rot_rad: pairs rotating more than this may be too far apart for ICP.
        search_s: the lag is searched in [-search_s, search_s].
        min_pairs: with fewer usable pairs the lag is 0 and not applied.
        min_gain: the lag is marked applicable only if it cuts the RMS rotation misfit by this fraction.
    """
    if len(scans) < 3 or len(odom) < 2:
        return LagEstimate(0.0, 0, math.nan, math.nan, False)
    mids = np.array([float(np.mean(s.times_s)) for s in scans])
    th_odom = odom.poses[:, 2]  # unwrapped
    t_odom = odom.t

    def yaw(tq: FloatArray) -> FloatArray:
        return np.interp(tq, t_odom, th_odom)

    gaps = np.diff(mids)
    period = float(np.median(gaps[gaps > 0])) if np.any(gaps > 0) else 0.1
    rot0 = yaw(mids[1:]) - yaw(mids[:-1])
    cand = np.flatnonzero((np.abs(rot0) >= min_rot_rad) & (np.abs(rot0) <= max_rot_rad) & (gaps > 0)
                          & (gaps < 3 * period) & (mids[:-1] > t_odom[0] + search_s)
                          & (mids[1:] < t_odom[-1] - search_s))
    if cand.size > max_pairs:
        cand = cand[np.argsort(-np.abs(rot0[cand]))[:max_pairs]]
    meas, keep = [], []
    for k in cand:
        r, frac = icp_rotation(scan_points(scans[k]), scan_points(scans[k + 1]), float(rot0[k]))
        if math.isfinite(r) and frac > 0.5:
            meas.append(r)
            keep.append(k)
    if len(keep) < min_pairs:
        return LagEstimate(0.0, len(keep), math.nan, math.nan, False)
    kk = np.array(keep)
    m = np.array(meas)
    lags = np.arange(-search_s, search_s + 1e-9, 0.005)
    cost = np.array([np.mean((yaw(mids[kk + 1] + d) - yaw(mids[kk] + d) - m) ** 2) for d in lags])
    i = int(np.argmin(cost))
    best = float(lags[i])
    if 0 < i < len(lags) - 1:
        # Parabolic interpolation of the minimum.
        c0, c1, c2 = cost[i - 1], cost[i], cost[i + 1]
        den = c0 - 2 * c1 + c2
        if den > 0:
            best += 0.5 * (c0 - c2) / den * 0.005
    rms0 = math.sqrt(float(np.mean((yaw(mids[kk + 1]) - yaw(mids[kk]) - m) ** 2)))
    rms1 = math.sqrt(float(cost[i]))
    on_edge = i in (0, len(lags) - 1)
    # Apply only a lag that explains the rotations clearly better than none: at least 10 % less RMS
    # misfit, and not at the edge of the search (which would mean no minimum was found).
    significant = rms1 < (1.0 - min_gain) * rms0
    return LagEstimate(best, len(keep), rms0, rms1, significant and not on_edge)
