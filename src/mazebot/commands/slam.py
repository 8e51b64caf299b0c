"""``mazebot slam LOG --out DIR``: offline SLAM over an LCM, CARMEN or CMU Wean log.

Inputs (detected by content):

- **LCM logs** with LIDAR and an odometry source (``--odometry``): by default gyrodometry from
  MBOT_ENCODERS and MBOT_IMU when the log has both (seed §II-A-3: the gyro corrects wheel slip; in
  lcmlog-2017-12-08 the wheels turn the robot by 0.9 rad in one second while gyro, lidar and motion
  capture see it still), else the MBOT_ODOMETRY (current MBot) or ODOMETRY (2017) channel, else wheel
  odometry. TRUE_POSE, when present, is the ground truth for ATE and the known poses of ``--mode map``.
- **CARMEN** ``.log`` / ``.log.gz`` (corrected logs): the FLASER poses are the ground truth; the
  odometry is those poses with seeded synthetic noise (:func:`synthetic_odometry`).
- **CMU Wean** ``robotdata*.log``: raw odometry; ``--mode localize`` (the default for these) on
  ``--map`` (default ``wean.dat.gz`` beside the log).

**Clocks.** The trajectory is stamped with each scan's ``utime`` (seconds): the lidar's clock. In the
2017 logs different machines stamp different channels; each channel's clock is put on the lidar's by the
difference of their minimum ``event time − utime`` (the one-way-latency lower envelope, as NTP does),
which moves the 2017-12-08 robot odometry by +0.294 s and drive_square's by +0.001 s. What latency
remains between odometry and lidar is measured from the scans (``--sync auto``,
:mod:`mazebot.slam.sync`) and removed when it is significant (2017-12-08: 0.055 s). ATE is reported
several ways: ``ate`` associates TRUE_POSE by its raw ``utime`` (the convention of the data README's
figures: odometry 0.123 / 0.082 m), ``ate_clock_corrected`` after putting TRUE_POSE on the lidar clock by
the latency envelope, ``ate_truth_synced`` after moving TRUE_POSE by its lag against the odometry
(``truth_lag``: heading increments of the two tracks, never the estimate; drive_square's truth is stamped
~0.21 s late, 2017-12-08's ~0.11 s), and ``ate_fitted_time_offset`` after fitting a constant truth time
offset to the estimate itself (a diagnostic only).

Outputs in DIR (each written atomically): ``trajectory.tum``, ``map.map``, ``map.png``, ``summary.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError, InputError, LogFormatError, file_error
from ..grid import OccupancyGrid
from ..slam.config import SensorModelKind, SlamConfig, SlamMode, carmen_profile, wean_profile
from ..slam.offline import RawScan, RunResult, Sequence, run, timing_summary
from ._common import positive_int

FloatArray = NDArray[np.float64]

# Synthetic odometry noise for CARMEN corrected logs: the RTR model with the seed's Table IV constants
# (k1 rotation, k2 translation) plus heading noise per metre (see synthetic_odometry).
CARMEN_NOISE = (0.05, 0.025, 0.05)


# ---------------------------------------------------------------------------------------------- inputs


def _clock_offset(rows: list[tuple[float, int]]) -> float:
    """Lower envelope of ``event time − utime`` (seconds) over a channel's messages."""
    if not rows:
        return 0.0
    return float(min(ev - ut * 1e-6 for ev, ut in rows))


def _odometry_from_log() -> Any:
    """The odometry package's ``odometry_from_log`` (None if this build lacks it)."""
    try:
        from ..io.odometry_log import odometry_from_log
    except ImportError:  # pragma: no cover - part of mazebot; guarded while the package is assembled
        return None
    return odometry_from_log


def _wheel_odometry(path: Path, gyro: bool) -> tuple[FloatArray, FloatArray]:
    """Wheel odometry or gyrodometry of a log from the odometry package (encoder utime, poses)."""
    fn = _odometry_from_log()
    if fn is None:
        raise file_error(LogFormatError, path, "wheel odometry is not available in this build")
    t, p = fn(path, gyro=gyro)
    return np.asarray(t, dtype=np.float64), np.asarray(p, dtype=np.float64)


ODOMETRY_SOURCES = ("auto", "channel", "gyro", "wheels")


def load_lcm(path: Path, mode: SlamMode, odometry: str = "auto") -> Sequence:
    """An LCM log as a :class:`~mazebot.slam.offline.Sequence` on the lidar's clock.

    Args:
        path: the log.
        mode: map mode takes TRUE_POSE (when present) as the known poses.
        odometry: ``channel`` (MBOT_ODOMETRY, else ODOMETRY), ``gyro`` (gyrodometry from MBOT_ENCODERS
            and MBOT_IMU, seed §II-A-3), ``wheels`` (MBOT_ENCODERS only), or ``auto``: gyrodometry when
            the log has encoders and an IMU, else the odometry channel, else wheel odometry.
    """
    from .. import channels as ch
    from ..io.lcmlog import LogReader

    reader = LogReader(path, [ch.LIDAR, ch.ODOMETRY, ch.MBOT_ODOMETRY, ch.TRUE_POSE, ch.MBOT_ENCODERS, ch.MBOT_IMU])
    scans: list[RawScan] = []
    lidar_rows: list[tuple[float, int]] = []
    poses: dict[str, list[tuple[float, int, float, float, float]]] = {ch.ODOMETRY: [], ch.MBOT_ODOMETRY: [],
                                                                     ch.TRUE_POSE: []}
    stamps: dict[str, list[tuple[float, int]]] = {ch.MBOT_ENCODERS: [], ch.MBOT_IMU: []}
    bad_lidar = 0
    t_first = t_last = None
    for ev in reader:
        m = ev.msg
        t_first = ev.time_s if t_first is None else t_first
        t_last = ev.time_s
        if ev.channel == ch.LIDAR:
            if m is None or not hasattr(m, "ranges"):
                bad_lidar += 1
                continue
            lidar_rows.append((ev.time_s, int(m.utime)))
            scans.append(RawScan(int(m.utime), np.asarray(m.ranges, dtype=np.float64),
                                 np.asarray(m.thetas, dtype=np.float64),
                                 np.asarray(m.times, dtype=np.int64) if len(m.times) else None))
        elif ev.channel in stamps:
            if m is not None and hasattr(m, "utime"):
                stamps[ev.channel].append((ev.time_s, int(m.utime)))
        elif m is not None and hasattr(m, "theta") and hasattr(m, "utime"):
            poses[ev.channel].append((ev.time_s, int(m.utime), float(m.x), float(m.y), float(m.theta)))
    if not scans:
        raise file_error(LogFormatError, path, f"no {ch.LIDAR} messages (lidar_t) in the log")
    off_lidar = _clock_offset(lidar_rows)

    def track(rows: list[tuple[float, int, float, float, float]]) -> tuple[FloatArray, FloatArray, float]:
        off = _clock_offset([(r[0], r[1]) for r in rows])
        a = np.array([(r[1] * 1e-6, r[2], r[3], r[4]) for r in rows], dtype=np.float64).reshape(-1, 4)
        a = a[np.argsort(a[:, 0], kind="stable")]
        return a[:, 0], a[:, 1:4], off

    info: dict[str, Any] = {"format": "lcm", "lidar_clock_offset_s": off_lidar, "bad_lidar_messages": bad_lidar}
    channel_src = ch.MBOT_ODOMETRY if poses[ch.MBOT_ODOMETRY] else (ch.ODOMETRY if poses[ch.ODOMETRY] else None)
    has_enc = len(stamps[ch.MBOT_ENCODERS]) >= 2
    has_imu = len(stamps[ch.MBOT_IMU]) >= 2
    src = odometry
    if src == "auto" and channel_src is None and not has_enc:
        raise file_error(LogFormatError, path, f"no odometry channel ({ch.MBOT_ODOMETRY} or {ch.ODOMETRY}) and no "
                                               f"{ch.MBOT_ENCODERS} for wheel odometry")
    if src == "auto":
        wheel_ok = has_enc and _odometry_from_log() is not None
        src = "gyro" if wheel_ok and has_imu else ("channel" if channel_src else "wheels")
    if src == "channel" and channel_src is None:
        raise file_error(LogFormatError, path, f"no odometry channel ({ch.MBOT_ODOMETRY} or {ch.ODOMETRY})")
    if src in ("gyro", "wheels") and not has_enc:
        raise file_error(LogFormatError, path, f"no {ch.MBOT_ENCODERS} messages for wheel odometry")
    if src == "gyro" and not has_imu:
        raise file_error(LogFormatError, path, f"no {ch.MBOT_IMU} messages for gyrodometry")
    if src == "channel":
        assert channel_src is not None
        ot, op, off_o = track(poses[channel_src])
        info["odometry"] = channel_src
    else:
        ot, op = _wheel_odometry(path, gyro=(src == "gyro"))
        off_o = _clock_offset(stamps[ch.MBOT_ENCODERS])
        info["odometry"] = f"{'gyrodometry' if src == 'gyro' else 'wheel odometry'} from {ch.MBOT_ENCODERS}" + (
            f" and {ch.MBOT_IMU}" if src == "gyro" else "")
    ot = ot + (off_o - off_lidar)
    info["odometry_clock_shift_s"] = off_o - off_lidar
    if channel_src is not None:
        ct, cp, off_c = track(poses[channel_src])
        info["odometry_channel"] = channel_src
        channel_track = (ct + (off_c - off_lidar), cp, ct)
    else:
        channel_track = None
    truth_t = truth = None
    if poses[ch.TRUE_POSE]:
        tt, tp, off_t = track(poses[ch.TRUE_POSE])
        truth_t, truth = tt, tp
        info["truth"] = ch.TRUE_POSE
        info["truth_clock_shift_s"] = off_t - off_lidar
    if mode is SlamMode.MAP:
        if truth is None or truth_t is None:
            info["known_poses"] = "odometry (the log has no TRUE_POSE)"
        else:
            ot, op = truth_t + info["truth_clock_shift_s"], truth
            info["known_poses"] = ch.TRUE_POSE
    if reader.damage:
        info["damage"] = reader.damage
    duration = (t_last - t_first) if t_first is not None and t_last is not None else 0.0
    seq = Sequence(path.name, scans, ot, op, truth_t, truth, duration, info)
    if channel_track is not None:
        # The logged odometry channel, on the lidar clock and on its own raw utime (the data README's
        # convention for its odometry figures).
        seq.extra_odometry = {"channel": (channel_track[0], channel_track[1]),
                              "channel_raw_utime": (channel_track[2], channel_track[1])}
    return seq


def synthetic_odometry(truth: FloatArray, rng: np.random.Generator, k1: float, k2: float,
                       k_rot_trans: float) -> FloatArray:
    """Odometry from ground-truth poses (M, 3): each step's RTR parts perturbed with Gaussian noise.

    Per step i → i+1 of the truth: decompose into (rot1, trans, rot2) and add noise of std
    ``k1|rot1| + k_rot_trans|trans|``, ``k2|trans|``, ``k1|rot2| + k_rot_trans|trans|`` (the action
    model's form, seed Table I), then compose the noisy step onto the previous odometry pose. The
    odometry starts at the first truth pose.
    """
    from ..slam import action_model
    from ..slam.config import ActionModelConfig

    cfg = ActionModelConfig(k1=k1, k2=k2, k_rot_trans=k_rot_trans)
    out = np.empty_like(truth)
    out[0] = truth[0]
    for i in range(1, truth.shape[0]):
        step = action_model.decompose(truth[i - 1], truth[i], cfg)
        s1, st, s2 = action_model.noise_std(step, cfg)
        e = rng.standard_normal(3)
        # Apply the noisy step in the odometry's own frame (heading errors accumulate, as real ones do).
        moved = action_model.apply_step(out[i - 1 : i], step.rot1 + s1 * e[0], step.trans + st * e[1],
                                        step.rot2 + s2 * e[2])
        out[i] = moved[0]
    return out


def load_carmen(path: Path, seed: int, noise: tuple[float, float, float]) -> Sequence:
    from ..io.carmen import beam_angles, read_carmen

    log = read_carmen(path)
    if not log.scans:
        raise file_error(LogFormatError, path, "no FLASER messages in the CARMEN log")
    truth = log.laser_poses
    t = log.t
    synthesized = None
    dup = int(np.sum(np.diff(t) <= 0)) if t.size > 1 else 0
    if 0 < dup <= 0.05 * t.size:
        # A few repeated stamps: keep the file order and move each repeat 1 µs after its predecessor.
        for i in range(1, t.size):
            t[i] = max(t[i], t[i - 1] + 1e-6)
        synthesized = f"{dup} repeated or decreasing stamps moved 1 µs after the previous scan"
    elif dup:
        # Some logs print stamps with 6 significant digits (csail: "1.13486e+09" for 365 scans), so the
        # order is the file's. Space the scans evenly over the logged span (1 s apart if it is zero).
        span = float(t.max() - t.min())
        step = span / (t.size - 1) if span > 0 else 1.0
        t = np.asarray(float(t.min()) + step * np.arange(t.size), dtype=np.float64)
        synthesized = f"stamps not increasing; scans spaced {step:.3f} s apart in file order"
    scans_all = log.scans
    rng = np.random.default_rng([seed, 0xCA])
    odom = synthetic_odometry(truth, rng, *noise)
    scans = []
    for s, ts in zip(scans_all, t, strict=True):
        th = beam_angles(s.ranges_m.shape[0])
        scans.append(RawScan(round(ts * 1e6), s.ranges_m, th, None))
    info: dict[str, Any] = {
        "format": "carmen", "truth": "FLASER poses (corrected log)",
        "odometry": "synthetic: FLASER poses with RTR noise", "odometry_noise": {
            "k1": noise[0], "k2": noise[1], "k_rot_trans": noise[2], "seed": [seed, 0xCA]},
        "skipped_messages": dict(log.skipped),
    }
    if synthesized:
        info["timestamps"] = synthesized
    # Stamps rounded to µs: use the rounded times for odometry and truth too.
    ts = np.array([sc.utime for sc in scans], dtype=np.float64) * 1e-6
    return Sequence(path.name, scans, ts, odom, ts.copy(), truth, float(ts[-1] - ts[0]) if len(ts) > 1 else 0.0,
                    info)


def load_wean(path: Path) -> Sequence:
    from ..io.wean import WeanLog, read_wean_log

    log = read_wean_log(path)
    # Odometry: the O samples and the robot poses logged with each scan, merged by time.
    t = np.concatenate([log.odom_t, log.laser_t])
    p = np.concatenate([log.odom, log.laser_robot_pose])
    order = np.argsort(t, kind="stable")
    t, p = t[order], p[order]
    angles = WeanLog.beam_angles()
    scans = [RawScan(round(ts * 1e6), r, angles, None) for ts, r in zip(log.laser_t, log.ranges_m, strict=True)]
    # Scan stamps were rounded to µs; odometry keeps full precision.
    info: dict[str, Any] = {"format": "wean", "odometry": "O lines + L robot poses", "truth": None}
    dur = float(max(t[-1], log.laser_t[-1]) - min(t[0], log.laser_t[0]))
    return Sequence(path.name, scans, t, p, None, None, dur, info)


def detect_format(path: Path) -> str:
    """``lcm``, ``carmen`` or ``wean`` by content; raises LogFormatError otherwise."""
    from ..io.carmen import looks_like_carmen
    from ..io.lcmlog import LCM_MAGIC
    from ..io.wean import looks_like_wean_log

    if not path.exists():
        raise file_error(LogFormatError, path, "no such file")
    if not path.is_file():
        raise file_error(LogFormatError, path, "not a file")
    with open(path, "rb") as f:
        head = f.read(4)
    if head == LCM_MAGIC:
        return "lcm"
    if looks_like_carmen(path):
        return "carmen"
    if looks_like_wean_log(path):
        return "wean"
    if not head:
        raise file_error(LogFormatError, path, "empty file")
    raise file_error(LogFormatError, path, "not an LCM, CARMEN or CMU Wean log")


def load_map(path: Path) -> OccupancyGrid:
    from ..io.mapfile import load_grid
    from ..io.wean import looks_like_wean_map, read_wean_map

    if not path.exists():
        raise file_error(LogFormatError, path, "no such file")
    if looks_like_wean_map(path):
        return read_wean_map(path)
    return load_grid(path)


# ---------------------------------------------------------------------------------------------- evaluation


def _ate_dict(t: FloatArray, est: FloatArray, tr: FloatArray, ref: FloatArray, max_gap_s: float = 0.1) -> dict[str, Any] | None:
    from ..metrics import ate

    try:
        r = ate(t, est, tr, ref, max_gap_s=max_gap_s)
    except ValueError:
        return None
    return {"rmse_m": r.rmse_m, "mean_m": r.mean_m, "median_m": r.median_m, "max_m": r.max_m, "n": r.n}


def _ate_fitted_offset(t: FloatArray, est: FloatArray, tr: FloatArray, ref: FloatArray) -> dict[str, Any] | None:
    """ATE after also fitting a constant time offset of the truth (±0.5 s, 10 ms grid), for clock diagnostics.

    Not the headline figure: it says how much of the ATE is a timing mismatch between the truth's clock
    and the lidar's (the same offset is fitted for the odometry baseline).
    """
    best: tuple[float, float] | None = None
    for s in np.arange(-0.5, 0.5001, 0.01):
        d = _ate_dict(t, est, tr + s, ref)
        if d is not None and (best is None or d["rmse_m"] < best[0]):
            best = (d["rmse_m"], float(s))
    if best is None:
        return None
    d = _ate_dict(t, est, tr + best[1], ref)
    assert d is not None
    return {**d, "truth_time_offset_s": round(best[1], 3)}


def evaluate(seq: Sequence, res: RunResult) -> dict[str, Any]:
    """ATE (and for CARMEN the consecutive-scan relation errors) against the sequence's truth."""
    from ..geometry import interpolate_poses
    from ..metrics import relative_errors

    out: dict[str, Any] = {}
    if seq.truth is None or seq.truth_t is None or len(res.t_s) < 2:
        return out
    out["ate"] = _ate_dict(res.t_s, res.poses, seq.truth_t, seq.truth)
    odo = interpolate_poses(res.t_s, seq.odom_t, seq.odom)
    out["odometry_ate"] = _ate_dict(res.t_s, odo, seq.truth_t, seq.truth)
    shift = seq.info.get("truth_clock_shift_s")
    if isinstance(shift, float):
        out["ate_clock_corrected"] = _ate_dict(res.t_s, res.poses, seq.truth_t + shift, seq.truth)
        out["odometry_ate_clock_corrected"] = _ate_dict(res.t_s, odo, seq.truth_t + shift, seq.truth)
    if "channel" in seq.extra_odometry:
        ct, cp = seq.extra_odometry["channel"]
        out["odometry_channel_ate"] = _ate_dict(res.t_s, interpolate_poses(res.t_s, ct, cp), seq.truth_t, seq.truth)
    if "channel_raw_utime" in seq.extra_odometry:
        # Every logged odometry message against TRUE_POSE, both by raw utime (as the data README).
        ct, cp = seq.extra_odometry["channel_raw_utime"]
        out["odometry_channel_ate_raw_utime"] = _ate_dict(ct, cp, seq.truth_t, seq.truth)
    if seq.info.get("format") == "lcm":
        # The truth's stamp lag against the odometry (from those two tracks only; see truth_lag), and the
        # ATE with TRUE_POSE moved onto the robot's clock by it.
        from ..slam.evaluate import truth_lag

        lag = truth_lag(seq.odom_t, seq.odom, seq.truth_t, seq.truth)
        if lag is not None:
            out["truth_lag"] = lag
            out["ate_truth_synced"] = _ate_dict(res.t_s, res.poses, seq.truth_t - lag["lag_s"], seq.truth)
            out["odometry_ate_truth_synced"] = _ate_dict(res.t_s, odo, seq.truth_t - lag["lag_s"], seq.truth)
            # What a perfect estimate would score on the raw stamps: the truth itself, at each scan's
            # time on the robot's clock (lag_s later on the truth's), against the truth as stamped.
            tp = res.t_s + lag["lag_s"]
            span = (tp >= seq.truth_t[0]) & (tp <= seq.truth_t[-1])
            if span.sum() >= 2:
                perfect = interpolate_poses(tp[span], seq.truth_t, seq.truth)
                out["perfect_estimate_ate"] = _ate_dict(res.t_s[span], perfect, seq.truth_t, seq.truth)
        # Recorded truth on its own clock: how much of the ATE is timing (see _ate_fitted_offset).
        out["ate_fitted_time_offset"] = _ate_fitted_offset(res.t_s, res.poses, seq.truth_t, seq.truth)
        out["odometry_ate_fitted_time_offset"] = _ate_fitted_offset(res.t_s, odo, seq.truth_t, seq.truth)
    if seq.info.get("format") == "carmen":
        ref = interpolate_poses(res.t_s, seq.truth_t, seq.truth)
        pairs = np.stack([np.arange(len(res.t_s) - 1), np.arange(1, len(res.t_s))], axis=1)
        for name, est in (("relations", res.poses), ("odometry_relations", odo)):
            et, er = relative_errors(est, ref, pairs)
            out[name] = {"pairs": len(pairs), "trans_mean_m": float(et.mean()), "trans_std_m": float(et.std()),
                         "rot_mean_rad": float(er.mean()), "rot_std_rad": float(er.std()),
                         "rot_mean_deg": float(np.degrees(er.mean()))}
    return out


def localization_report(res: RunResult, grid: OccupancyGrid, cfg: SlamConfig,
                        reference: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, Any]:
    """Localize mode: when the cloud converged, and the pose error after it.

    ``after_convergence`` is a local check only: the reference for scan k is the best scan match on the
    known map near the estimate (:func:`mazebot.slam.evaluate.best_match`: an exhaustive search of the
    likelihood-field score over ±0.5 m and ±0.25 rad, then Gauss–Newton refinement). It says how well the
    estimate sits on the map where it is, not whether it is in the right place: a cloud converged on the
    wrong corridor scores as well. ``vs_reference`` (with ``reference``, a trajectory in the map's frame,
    e.g. a run from a known start) is the position and heading error against it, without alignment.
    Scans whose best match lies on the window's edge have no local reference and count as ambiguous.
    """
    from ..slam.evaluate import best_match
    from ..slam.sensor_model import LikelihoodField

    slam = res.slam
    out: dict[str, Any] = {"converged": slam.converged, "converged_at_update": slam.converged_at,
                           "first_converged_at_update": slam.first_converged_at,
                           "relocalizations": slam.relocalizations}
    if slam.converged_at is None:
        return out
    k0 = int(slam.converged_at)
    # The filter's own field of the given map (localize mode), or one built the same way.
    field = slam.field if slam.field is not None else LikelihoodField(
        grid, cfg.sensor, occupied_min=cfg.localize.map_occupied_above)
    errs_xy, errs_th = [], []
    ambiguous = 0
    stride = max(1, (len(res.updates) - k0) // 200)
    for u, local in list(zip(res.updates, res.scans, strict=False))[k0::stride]:
        ref, clear = best_match(u.pose, local.hit_points(), field)
        if not clear:
            ambiguous += 1
            continue
        errs_xy.append(math.hypot(ref[0] - u.pose[0], ref[1] - u.pose[1]))
        errs_th.append(abs(math.remainder(ref[2] - u.pose[2], 2 * math.pi)))
    after: dict[str, Any] = {"scans_checked": len(errs_xy) + ambiguous, "ambiguous_reference": ambiguous}
    if errs_xy:
        a, b = np.array(errs_xy), np.array(errs_th)
        after.update({"xy_err_mean_m": float(a.mean()), "xy_err_median_m": float(np.median(a)),
                      "xy_err_p95_m": float(np.percentile(a, 95)), "theta_err_mean_rad": float(b.mean()),
                      "theta_err_p95_rad": float(np.percentile(b, 95))})
    out["after_convergence"] = after
    if reference is not None:
        out["vs_reference"] = _vs_reference(res.t_s[k0:], res.poses[k0:], *reference)
    return out


def _vs_reference(t: np.ndarray, est: np.ndarray, ref_t: np.ndarray, ref: np.ndarray) -> dict[str, Any]:
    """Errors of ``est`` against ``ref`` (same frame, no alignment) where the reference covers them."""
    from ..geometry import interpolate_poses, wrap_angle

    inside = (t >= ref_t[0]) & (t <= ref_t[-1])
    if not inside.any():
        return {"n": 0}
    r = interpolate_poses(t[inside], ref_t, ref)
    e = est[inside]
    dxy = np.hypot(e[:, 0] - r[:, 0], e[:, 1] - r[:, 1])
    dth = np.abs(wrap_angle(e[:, 2] - r[:, 2]))
    return {"n": int(dxy.size), "xy_err_median_m": float(np.median(dxy)), "xy_err_p95_m": float(np.percentile(dxy, 95)),
            "xy_err_max_m": float(dxy.max()), "frac_over_0_5m": float(np.mean(dxy > 0.5)),
            "theta_err_median_rad": float(np.median(dth)), "theta_err_p95_rad": float(np.percentile(dth, 95))}


# ---------------------------------------------------------------------------------------------- command


def build_config(fmt: str, mode: SlamMode, particles: int | None, sensor: str | None, refine: bool) -> SlamConfig:
    cfg = SlamConfig(mode=mode)
    if fmt == "carmen":
        cfg = carmen_profile(cfg)
    elif fmt == "wean":
        cfg = wean_profile(cfg).replace(mode=mode)
    if particles is not None:
        cfg = cfg.with_particles(particles)
    if sensor is not None:
        cfg = cfg.replace(sensor=dataclasses.replace(cfg.sensor, kind=SensorModelKind(sensor)))
    if not refine:
        cfg = cfg.replace(refine=dataclasses.replace(cfg.refine, enabled=False))
    return cfg


def register(sub: Any) -> None:
    p = sub.add_parser("slam", help="offline SLAM over an LCM, CARMEN or CMU Wean log",
                       description="Run SLAM over a log and write trajectory.tum, map.map, map.png and summary.json.")
    p.add_argument("log", help="an LCM log, a CARMEN .log/.log.gz, or a CMU Wean robotdata*.log")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--mode", choices=[m.value for m in SlamMode], default=None,
                   help="full SLAM (default), localize on --map, or map with known poses (default for Wean: localize)")
    p.add_argument("--map", default=None, help="map for localize mode (.map, ROS .yaml, or a Wean .dat[.gz])")
    p.add_argument("--particles", type=positive_int, default=None, help="particle count (default: 300)")
    p.add_argument("--seed", type=int, default=0, help="random seed (filter and synthetic odometry)")
    p.add_argument("--sensor-model", choices=[k.value for k in SensorModelKind], default=None,
                   help="likelihood field (default) or the seed's ray-endpoint model")
    p.add_argument("--no-refine", action="store_true", help="disable scan-to-map refinement")
    p.add_argument("--odom-noise", default=None, metavar="K1,K2,KRT",
                   help="CARMEN synthetic odometry noise (default 0.05,0.025,0.05)")
    p.add_argument("--odometry", choices=ODOMETRY_SOURCES, default="auto",
                   help="LCM logs: odometry source (auto: gyrodometry from MBOT_ENCODERS+MBOT_IMU when present, "
                        "else the MBOT_ODOMETRY/ODOMETRY channel)")
    p.add_argument("--sync", default="auto", metavar="auto|off|SECONDS",
                   help="LCM logs: odometry-lidar lag (auto: measured from turning scans, see mazebot.slam.sync)")
    p.add_argument("--max-scans", type=positive_int, default=None, help="process only the first N scans")
    p.add_argument("--initial-pose", default=None, metavar="X,Y,THETA",
                   help="start pose in the map frame (localize: track from it instead of a global start)")
    p.add_argument("--reference", default=None, metavar="FILE.tum",
                   help="localize: a trajectory in the map's frame (e.g. a run with --initial-pose) to measure "
                        "the pose error after convergence against")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_slam)


def _apply_sync(seq: Sequence, cfg: SlamConfig, sync: str) -> dict[str, Any]:
    """Measure (``auto``) or take (a number, seconds) the odometry–lidar lag and move odometry by −lag."""
    from ..slam.offline import measure_lag

    if sync == "off":
        return {"mode": "off", "lag_s": 0.0, "applied": False}
    if sync == "auto":
        est = measure_lag(seq, cfg)
        d: dict[str, Any] = {"mode": "auto", **est.as_dict()}
        if est.applied:
            seq.odom_t = seq.odom_t - est.lag_s
        return d
    try:
        lag = float(sync)
    except ValueError:
        raise ConfigError(f"--sync: expected auto, off or a number of seconds, got {sync!r}") from None
    if not (math.isfinite(lag) and abs(lag) < 5.0):
        raise ConfigError(f"--sync: lag must be finite and under 5 s, got {sync}")
    seq.odom_t = seq.odom_t - lag
    return {"mode": "given", "lag_s": lag, "applied": True}


def _parse_pose(s: str) -> np.ndarray:
    try:
        v = [float(x) for x in s.split(",")]
    except ValueError:
        raise ConfigError(f"--initial-pose: expected X,Y,THETA (metres, radians), got {s!r}") from None
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise ConfigError(f"--initial-pose: expected three finite numbers X,Y,THETA, got {s!r}")
    return np.array(v)


def _read_reference(path: Path) -> tuple[np.ndarray, np.ndarray]:
    from ..io.tum import read_tum

    t, poses = read_tum(path)  # a missing or malformed file is a one-line error naming it
    if len(t) < 2:
        raise file_error(LogFormatError, path, "a reference trajectory needs at least two poses")
    return t, poses


def _parse_noise(s: str | None) -> tuple[float, float, float]:
    if s is None:
        return CARMEN_NOISE
    try:
        v = tuple(float(x) for x in s.split(","))
    except ValueError:
        raise ConfigError(f"--odom-noise: expected three numbers K1,K2,KRT, got {s!r}") from None
    if len(v) != 3 or not all(math.isfinite(x) and x >= 0 for x in v):
        raise ConfigError(f"--odom-noise: expected three non-negative numbers K1,K2,KRT, got {s!r}")
    return (v[0], v[1], v[2])


def run_log(log: str | Path, out: str | Path, *, mode: str | None = None, map_path: str | None = None,
            particles: int | None = None, seed: int = 0, sensor: str | None = None, refine: bool = True,
            odom_noise: str | None = None, odometry: str = "auto", sync: str = "auto",
            max_scans: int | None = None, progress: bool = False, initial_pose: str | None = None,
            reference: str | None = None) -> dict[str, Any]:
    """The whole ``mazebot slam`` job; returns the summary (also written to ``out/summary.json``)."""
    from ..io.atomic import atomic_write_json
    from ..io.mapfile import write_map
    from ..io.tum import write_tum

    t0 = time.perf_counter()
    path = Path(log)
    fmt = detect_format(path)
    m = SlamMode(mode) if mode else (SlamMode.LOCALIZE if fmt == "wean" else SlamMode.FULL)
    grid = None
    if m is SlamMode.LOCALIZE:
        mp = Path(map_path) if map_path else (path.parent / "wean.dat.gz" if fmt == "wean" else None)
        if mp is None:
            raise ConfigError("--mode localize needs --map FILE")
        grid = load_map(mp)
    elif map_path:
        grid = load_map(Path(map_path))
    cfg = build_config(fmt, m, particles, sensor, refine)
    start = _parse_pose(initial_pose) if initial_pose is not None else None
    ref = _read_reference(Path(reference)) if reference is not None else None
    if fmt == "carmen":
        # The synthetic odometry's noise is known exactly: the action model uses the same constants.
        k1, k2, krt = _parse_noise(odom_noise)
        cfg = cfg.replace(action=dataclasses.replace(cfg.action, k1=k1, k2=k2, k_rot_trans=krt))
    lag: dict[str, Any] | None = None
    if fmt == "lcm":
        seq = load_lcm(path, m, odometry)
        if m is not SlamMode.MAP:
            lag = _apply_sync(seq, cfg, sync)
    elif fmt == "carmen":
        seq = load_carmen(path, seed, _parse_noise(odom_noise))
        if m is SlamMode.MAP:
            seq.odom, seq.info["known_poses"] = seq.truth.copy() if seq.truth is not None else seq.odom, "FLASER poses"
    else:
        seq = load_wean(path)
    if max_scans is not None and len(seq.scans) > max_scans:
        seq.scans = seq.scans[:max_scans]
        seq.duration_s = (seq.scans[-1].utime - seq.scans[0].utime) * 1e-6
    t_load = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    bar = _Progress(len(seq.scans), path.name) if progress else None
    try:
        res = run(seq, cfg, rng, grid=grid, keep_scans=(m is SlamMode.LOCALIZE), initial_pose=start,
                  progress=bar.update if bar else None)
    finally:
        if bar:
            bar.close()
    if len(res.t_s) == 0:
        raise file_error(LogFormatError, path, "no scan could be processed (no odometry over the scans' times?)")
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    write_tum(outdir / "trajectory.tum", res.t_s, res.poses)
    final_grid = res.slam.grid if res.slam.grid is not None else grid
    assert final_grid is not None
    write_map(outdir / "map.map", final_grid)
    wall = time.perf_counter() - t0
    tot = res.update_seconds("total")
    summary: dict[str, Any] = {
        "log": str(path), "format": fmt, "mode": m.value, "seed": seed,
        "scans": len(seq.scans), "scans_processed": len(res.t_s),
        "particles": 0 if m is SlamMode.MAP else cfg.filter.particles, "sensor_model": cfg.sensor.kind.value, "refine": cfg.refine.enabled,
        "update_time": timing_summary(tot), "filter_update_time": timing_summary(res.update_seconds("filter")),
        "phase_time_ms_total": {k: 1e3 * v for k, v in res.slam.phase_seconds.items()},
        "load_s": t_load, "slam_s": res.wall_s, "wall_s": wall, "log_duration_s": seq.duration_s,
        "real_time_factor": seq.duration_s / res.wall_s if res.wall_s > 0 else None,
        "real_time_factor_with_load": seq.duration_s / (t_load + res.wall_s) if t_load + res.wall_s > 0 else None,
        "scan_period_s": res.pipeline.period_s, "scan_stats": res.pipeline.stats.as_dict(),
        "slam_stats": res.slam.stats(), "input": seq.info, "sync": lag,
        "map": {"origin": [final_grid.spec.origin_x, final_grid.spec.origin_y], "width": final_grid.spec.width,
                "height": final_grid.spec.height, "meters_per_cell": final_grid.spec.meters_per_cell,
                **final_grid.counts()},
    }
    summary.update(evaluate(seq, res))
    if m is SlamMode.LOCALIZE:
        summary["localization"] = localization_report(res, final_grid, cfg, ref)
    if start is not None:
        summary["initial_pose"] = [float(v) for v in start]
    if reference is not None:
        summary["reference"] = str(reference)
    _render(outdir / "map.png", final_grid, res, seq, summary, ref)
    summary["wall_s"] = time.perf_counter() - t0
    atomic_write_json(outdir / "summary.json", summary)
    return summary


def _render(png: Path, grid: OccupancyGrid, res: RunResult, seq: Sequence, summary: dict[str, Any],
            reference: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    from ..metrics import associate, umeyama_se2
    from ..render import render_grid_png

    trajs: list[tuple[str, np.ndarray]] = [("SLAM", res.poses)]
    points: list[tuple[str, np.ndarray]] = []
    loc = summary.get("localization")
    if loc and loc.get("converged_at_update") and int(loc["converged_at_update"]) > 1:
        # A global start: before convergence the estimate is the mean of a cloud spread over the map.
        k = min(int(loc["converged_at_update"]), len(res.poses)) - 1
        trajs = [("cloud mean, before convergence", res.poses[: k + 1]), ("localized", res.poses[k:])]
        points = [(f"converged (scan {k + 1})", res.poses[k : k + 1, :2])]
    if reference is not None:
        trajs.insert(0, ("reference", reference[1]))  # under the estimate
    if summary["mode"] == "map":
        trajs = [("known poses", res.poses)]  # the truth itself: nothing to compare
    elif seq.truth is not None and seq.truth_t is not None:
        e, r = associate(res.t_s, res.poses, seq.truth_t, seq.truth)
        if len(e) >= 2:
            # Truth drawn in the map frame: the inverse of the ATE alignment.
            rot, t = umeyama_se2(r[:, :2], e[:, :2])
            trajs.append(("truth (aligned)", r[:, :2] @ rot.T + t))
    ate = summary.get("ate")
    title = f"{seq.name}: {summary['mode']}"
    if summary["mode"] == "map":
        title = f"{seq.name}: mapped with known poses"
    elif ate:
        title += f", ATE {ate['rmse_m']:.3f} m"
    bounds = None
    if summary["mode"] == "localize" and len(res.poses):
        # A building map: show the part the robot was in (5 m around everything drawn).
        xy = np.concatenate([t[:, :2] for _, t in trajs])
        lo, hi = xy.min(axis=0) - 5.0, xy.max(axis=0) + 5.0
        bounds = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
    if summary["mode"] == "map":
        # Mapping: show what was mapped (the grid grows in steps and holds unknown margins).
        iy, ix = np.nonzero(grid.cells != 0)
        if ix.size:
            x0, y0 = grid.spec.cell_to_world(int(ix.min()), int(iy.min()))
            x1, y1 = grid.spec.cell_to_world(int(ix.max()), int(iy.max()))
            bounds = (float(x0) - 1.0, float(x1) + 1.0, float(y0) - 1.0, float(y1) + 1.0)
    render_grid_png(grid, png, title=title, trajectories=trajs, points=points, bounds=bounds,
                    line_width=0.6 if summary["mode"] == "map" else 1.5)


class _Progress:
    """A rich progress bar on stderr."""

    def __init__(self, total: int, name: str) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self._p = Progress(TextColumn("slam {task.description}"), BarColumn(), MofNCompleteColumn(),
                           TimeRemainingColumn(), console=Console(stderr=True), transient=True)
        self._p.start()
        self._task = self._p.add_task(name, total=total)
        self._last = 0.0

    def update(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if done == total or now - self._last > 0.1:
            self._p.update(self._task, completed=done)
            self._last = now

    def close(self) -> None:
        self._p.stop()


def cmd_slam(args: argparse.Namespace) -> int:
    try:
        s = run_log(args.log, args.out, mode=args.mode, map_path=args.map, particles=args.particles, seed=args.seed,
                    sensor=args.sensor_model, refine=not args.no_refine, odom_noise=args.odom_noise,
                    odometry=args.odometry, sync=args.sync, max_scans=args.max_scans,
                    initial_pose=args.initial_pose, reference=args.reference, progress=not args.no_progress and sys.stderr.isatty())
    except OSError as e:
        raise InputError(f"{args.log}: {e.strerror or e}") from None
    line = (f"{Path(args.log).name}: {s['scans_processed']}/{s['scans']} scans, {s['mode']}, "
            f"{s['particles']} particles, {s['update_time']['mean_ms']:.2f} ms/update, "
            f"{s['real_time_factor']:.0f}x real time")
    if s.get("ate"):
        line += f", ATE {s['ate']['rmse_m']:.4f} m (odometry {s['odometry_ate']['rmse_m']:.4f} m)"
    if s.get("ate_truth_synced") and s.get("odometry_ate_truth_synced"):
        line += (f"; truth {s['truth_lag']['lag_s']:+.3f} s late: ATE {s['ate_truth_synced']['rmse_m']:.4f} m "
                 f"(odometry {s['odometry_ate_truth_synced']['rmse_m']:.4f} m)")
        if s.get("perfect_estimate_ate"):
            line += f"; a perfect estimate scores {s['perfect_estimate_ate']['rmse_m']:.4f} m on the raw stamps"
    if s.get("relations"):
        line += f", relation error {s['relations']['trans_mean_m']:.4f} m"
    loc = s.get("localization")
    if loc:
        line += f", converged at update {loc.get('converged_at_update')}"
        vs = loc.get("vs_reference")
        if vs and vs.get("n"):
            line += (f" (then {vs['xy_err_median_m']:.3f} m median, {vs['xy_err_p95_m']:.3f} m p95 from the reference, "
                     f"{vs['frac_over_0_5m']:.1%} over 0.5 m)")
    print(line)
    print(f"  -> {Path(args.out) / 'summary.json'}")
    damage = s["input"].get("damage")
    if damage:
        print(f"mazebot: warning: {damage}; every whole event before it was used", file=sys.stderr)
    return 0

